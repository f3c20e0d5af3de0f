//! `sightline`: perception-based control with guarantees.

use clap::{Parser, Subcommand};
use sightline::commands::synth;
use sightline::config::Config;
use sightline::{exit, presets, CliError};
use std::path::PathBuf;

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
    Synth {
        /// TOML config (see the README for the format).
        config: Option<PathBuf>,
        /// Use a built-in config instead (`sightline presets` lists them).
        #[arg(long, conflicts_with = "config")]
        preset: Option<String>,
        /// Print one JSON object instead of the summary.
        #[arg(long)]
        json: bool,
        /// Write the system response and state-space controller to this JSON file (atomically).
        #[arg(long)]
        save: Option<PathBuf>,
    },
    /// List the built-in configs, or print one.
    Presets {
        /// Print this preset's TOML.
        name: Option<String>,
    },
}

fn load_config(config: Option<PathBuf>, preset: Option<String>) -> Result<Config, CliError> {
    match (config, preset) {
        (Some(p), None) => Config::from_path(&p),
        (None, Some(name)) => Config::from_toml(presets::preset(&name)?, &format!("preset {name}")),
        (None, None) => Err(CliError::Usage(
            "give a CONFIG.toml or --preset NAME (try --preset paper-waypoint)".into(),
        )),
        (Some(_), Some(_)) => Err(CliError::Usage(
            "give either a CONFIG.toml or --preset, not both".into(),
        )),
    }
}

fn run(cli: Cli) -> Result<i32, CliError> {
    match cli.command {
        Command::Synth {
            config,
            preset,
            json,
            save,
        } => {
            let cfg = load_config(config, preset)?;
            let (s, rep) = synth::run_nominal(&cfg)?;
            let value = serde_json::to_value(&rep).expect("report serialises");
            if json {
                println!("{}", serde_json::to_string_pretty(&value).expect("json"));
            } else {
                print!("{}", synth::print_human(&rep));
            }
            let code = synth::status_exit_code(s.status);
            if let (Some(path), Some(resp)) = (save, s.response.as_ref()) {
                if code == exit::OK {
                    synth::save_controller(&path, &cfg.system, resp, value)?;
                    if !json {
                        println!("saved controller to {}", path.display());
                    }
                } else {
                    eprintln!(
                        "not saving {}: the synthesis did not end optimal",
                        path.display()
                    );
                }
            }
            Ok(code)
        }
        Command::Presets { name } => {
            match name {
                Some(n) => print!("{}", presets::preset(&n)?),
                None => {
                    for (n, text) in presets::PRESETS {
                        let first = text.lines().next().unwrap_or("").trim_start_matches("# ");
                        println!("{n:<24} {first}");
                    }
                }
            }
            Ok(exit::OK)
        }
    }
}

fn main() {
    let cli = Cli::parse();
    let code = match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            e.exit_code()
        }
    };
    std::process::exit(code);
}
