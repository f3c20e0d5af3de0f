//! `sightline sweep`: the synthetic experiment over one or two config axes, and `sweep merge`.

use crate::args::{command_line, ForceArg};
use crate::{exit, CliError};
use sightline_sim::sweep;
use std::path::PathBuf;

/// A map of the regimes: the synthetic experiment over one or two config axes (cells.csv,
/// heat maps, manifest). `sightline sweep merge DIR... --out DIR` merges shards.
#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Args {
    #[command(subcommand)]
    action: Option<Action>,
    /// The sweep file (TOML: base, [set], [[axes]]; see the README).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output directory.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run a deterministic subset: the cells with index % N == I - 1 (1 <= I <= N).
    #[arg(long, value_name = "I/N")]
    shard: Option<String>,
    #[command(flatten)]
    force: ForceArg,
    /// Continue an interrupted run in --out: finished cells (verified by hash) are kept.
    #[arg(long, conflicts_with = "force")]
    resume: bool,
}

/// `sweep` actions.
#[derive(clap::Subcommand, Debug)]
enum Action {
    /// Merge sweep outputs (shards of one sweep) into one directory.
    Merge {
        /// Sweep output directories (each with sweep.json and cells.csv).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        force: ForceArg,
    },
}

/// Runs `sweep` or `sweep merge`.
pub fn run(a: Args) -> Result<i32, CliError> {
    let outcome = match a.action {
        Some(Action::Merge { dirs, out, force }) => {
            let o = sweep::merge(&dirs, &out, force.force, command_line())?;
            println!(
                "merged {} cells from {} directories into {}",
                o.cells,
                dirs.len(),
                out.display()
            );
            o
        }
        None => {
            let usage = || CliError::Usage("sweep needs --config SWEEP.toml and --out DIR".into());
            let config = a.config.ok_or_else(usage)?;
            let out = a.out.ok_or_else(usage)?;
            let shard = a.shard.as_deref().map(sweep::Shard::parse).transpose()?;
            let plan = sweep::SweepPlan::load(&config)?;
            let o = sweep::run_sweep_resumable(
                &plan,
                shard,
                &out,
                a.force.force,
                a.resume,
                command_line(),
            )?;
            if a.resume {
                println!(
                    "resumed: {} finished cells kept, {} computed, {} half-written or corrupt cell files discarded",
                    o.kept, o.computed, o.discarded
                );
            }
            println!(
                "{} cells in {:.1} s written to {} (cells.csv, heat maps, manifest.json)",
                o.cells,
                o.seconds,
                out.display()
            );
            o
        }
    };
    print!("{}", summary_text(&outcome));
    Ok(exit::OK)
}

/// The table printed after a sweep: one row per cell, the failure share per controller.
pub fn summary_text(o: &sweep::SweepOutcome) -> String {
    let mut out = format!(
        "{:>5} {:<24} {:>9} {:>10} {:>13} {:>13} {:>13} {:>13}\n",
        "cell",
        "values",
        "robust",
        "gamma_min",
        "fail rob L1",
        "fail rob LQG",
        "fail nom L1",
        "fail nom LQG"
    );
    for chunk in o.rows.chunks(4) {
        let r = &chunk[0];
        let share = |k: &str| {
            chunk
                .iter()
                .find(|x| x.controller == k)
                .map_or("-".to_string(), |x| {
                    format!("{:.0} %", 100.0 * x.fail_share)
                })
        };
        out.push_str(&format!(
            "{:>5} {:<24} {:>9} {:>10} {:>13} {:>13} {:>13} {:>13}\n",
            r.cell,
            r.values.join(", "),
            if r.robust_feasible { "feasible" } else { "no" },
            if r.gamma_min.is_finite() {
                format!("{:.4}", r.gamma_min)
            } else {
                "-".into()
            },
            share("robust_l1"),
            share("robust_lqg"),
            share("nominal_l1"),
            share("nominal_lqg"),
        ));
    }
    out
}
