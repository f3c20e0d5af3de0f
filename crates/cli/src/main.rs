//! `sightline`: perception-based control with guarantees.
//!
//! Parses the command line and hands each subcommand to its module in [`sightline::cmd`];
//! errors are printed here and mapped to exit codes by their kind ([`sightline::exit`]).

use clap::{Parser, Subcommand};
use sightline::{cmd, exit, CliError};

#[derive(Parser)]
#[command(
    name = "sightline",
    version,
    about = "Perception-based control with guarantees (Dean, Matni, Recht, Ye)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Solve a synthesis problem (nominal, or robust with a [robust] table) and print a summary.
    Synth(cmd::synth::Args),
    /// Your plant and perception data in, a certified robust controller out: the error model
    /// (R0, S per candidate radius, the radius rule), the robust synthesis, the certificate, the
    /// error profile, summary and manifest in DIR (complete or absent).
    Design(cmd::design::Args),
    /// Certify a saved controller against a perception-error model (Theorem 4.1).
    Certify(cmd::certify::Args),
    /// Adversarial search for disturbance and perception-error sequences inside Theorem 4.1's
    /// assumptions that try to break a saved controller's certificate (exit 6 on a violation).
    Audit(cmd::audit::Args),
    /// Reduce a controller by balanced truncation, then close the loop, bound its
    /// infinite-horizon norms and recompute the certificate (writes a state-space controller
    /// file and the .npz beside it).
    Reduce(cmd::reduce::Args),
    /// The Section 4.4 example: the robustness condition is necessary as well as sufficient.
    Necessity(cmd::necessity::Args),
    /// Reproduce an experiment of Section 5 (figures, tables, data, manifest).
    Reproduce {
        #[command(subcommand)]
        experiment: cmd::reproduce::Experiment,
    },
    /// A map of the regimes: the synthetic experiment over one or two config axes (cells.csv,
    /// heat maps, manifest). `sightline sweep merge DIR... --out DIR` merges shards.
    Sweep(cmd::sweep::Args),
    /// Time the syntheses (medians of repeated runs) and print a Markdown table; `bench render`,
    /// `bench vo`, `bench cnn`, `bench serve`, ... time the other stages.
    Bench(cmd::bench::Args),
    /// Serve a saved controller to another program's loop over line-delimited JSON.
    Serve(cmd::serve::Args),
    /// Render dashboard camera frames of the built-in street scene (PNG, depth, frame folders).
    Render(cmd::render::Args),
    /// List the built-in configs, or print one.
    Presets(cmd::presets::Args),
}

fn run(command: Command) -> Result<i32, CliError> {
    match command {
        Command::Synth(a) => cmd::synth::run(a),
        Command::Design(a) => cmd::design::run(a),
        Command::Certify(a) => cmd::certify::run(a),
        Command::Audit(a) => cmd::audit::run(a),
        Command::Reduce(a) => cmd::reduce::run(a),
        Command::Necessity(a) => cmd::necessity::run(a),
        Command::Reproduce { experiment } => cmd::reproduce::run(experiment),
        Command::Sweep(a) => cmd::sweep::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Serve(a) => cmd::serve::run(a),
        Command::Render(a) => cmd::render::run(a),
        Command::Presets(a) => cmd::presets::run(a),
    }
}

fn main() {
    let cli = Cli::parse();
    let code = match run(cli.command) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            exit::of_error(e.kind())
        }
    };
    std::process::exit(code);
}
