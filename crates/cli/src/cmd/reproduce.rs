//! `sightline reproduce`: the experiments of Section 5 (figures, tables, data, manifest).

use crate::args::{command_line, ExperimentArgs};
use crate::{exit, CliError};
use sightline_sim::dashboard::{DashboardConfig, MapKind};
use sightline_sim::{ExperimentSummary, RunOptions, SyntheticConfig};
use std::path::PathBuf;

/// The experiments.
#[derive(clap::Subcommand, Debug)]
pub enum Experiment {
    /// The synthetic 64x64 blurry-circle camera with a linear pixel map (Figure 3, left).
    Synthetic {
        /// Output directory.
        #[arg(long, default_value = "out/synthetic")]
        out: PathBuf,
        #[command(flatten)]
        common: ExperimentArgs,
    },
    /// The dashboard camera world: the vehicle driven around the street scene's loop, frames
    /// rendered from its state, read by a perception map (Figure 3 (b), (c)).
    Dashboard {
        /// The perception map (overrides `map.kind` of the config): oracle, vo, cnn. Without
        /// `--config`, the run starts from that map's defaults (`--print-config` shows them).
        #[arg(long)]
        map: Option<String>,
        /// Output directory (default: out/dashboard-MAP).
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        common: ExperimentArgs,
    },
    /// Figure 3 as the paper ran it: panels (a) synthetic, (b) visual odometry, (c) CNN, four
    /// controllers each, robust designs with a fixed ||Phi_xe|| <= alpha.
    Figure3(super::figure3::Figure3Args),
}

/// Reads an experiment config (unknown keys are errors), or the defaults.
fn load_experiment<T: serde::de::DeserializeOwned + Default>(
    config: &Option<PathBuf>,
) -> Result<T, CliError> {
    match config {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|source| CliError::Read {
                path: p.display().to_string(),
                source,
            })?;
            toml::from_str::<T>(&text).map_err(|e| CliError::Parse {
                path: p.display().to_string(),
                message: e.to_string(),
            })
        }
        None => Ok(T::default()),
    }
}

/// Prints the config as TOML.
fn print_config<T: serde::Serialize>(cfg: &T) -> Result<i32, CliError> {
    print!(
        "{}",
        toml::to_string(cfg).map_err(|e| CliError::Usage(e.to_string()))?
    );
    Ok(exit::OK)
}

fn options(common: &ExperimentArgs) -> RunOptions {
    RunOptions {
        force: common.force.force || common.resume,
        progress: true,
        command_line: command_line(),
    }
}

/// `reproduce --resume`: the exit code of the earlier run when `out` already holds the
/// complete, verified run of `cfg` (nothing to do); `None` when the run must be done (again).
fn resumed_complete<C: serde::Serialize>(
    out: &std::path::Path,
    cfg: &C,
) -> Result<Option<i32>, CliError> {
    use sightline_sim::resume::{existing_run, Existing};
    match existing_run(out, cfg)? {
        Existing::Complete => {
            println!(
                "{} already holds the complete run of this config; every file matches manifest.json (nothing recomputed)",
                out.display()
            );
            // The exit code of that run: certificate violations are failures.
            let violations = std::fs::read_to_string(out.join("results.json"))
                .ok()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
                .and_then(|v| v["certificate_violations"].as_u64())
                .unwrap_or(0);
            Ok(Some(if violations == 0 {
                exit::OK
            } else {
                exit::FAILURE
            }))
        }
        Existing::Changed(files) => {
            eprintln!(
                "resume: {} files of the earlier run changed or missing ({}); running again",
                files.len(),
                files.join(", ")
            );
            Ok(None)
        }
        Existing::Incomplete => {
            eprintln!(
                "resume: no complete run in {}; running (deterministic: the same files)",
                out.display()
            );
            Ok(None)
        }
    }
}

/// Exit 0 without certificate violations, 1 with one.
fn exit_of<C, D>(s: &ExperimentSummary<C, D>) -> i32 {
    if s.certificate_violations == 0 {
        exit::OK
    } else {
        exit::FAILURE
    }
}

/// Runs `reproduce EXPERIMENT`.
pub fn run(experiment: Experiment) -> Result<i32, CliError> {
    match experiment {
        Experiment::Figure3(args) => super::figure3::run(&args),
        Experiment::Synthetic { out, common } => {
            let mut cfg: SyntheticConfig = load_experiment(&common.config)?;
            if let Some(n) = common.rollouts {
                cfg.rollouts.count = n;
            }
            if let Some(sd) = common.seed {
                cfg.seed = sd;
            }
            if common.print_config {
                return print_config(&cfg);
            }
            if common.resume {
                if let Some(code) = resumed_complete(&out, &cfg)? {
                    return Ok(code);
                }
            }
            let summary = sightline_sim::reproduce_synthetic(&cfg, &out, &options(&common))?;
            print!("{}", summary_text(&summary));
            println!(
                "results written to {} (summary.md, figures, CSV data, manifest.json)",
                out.display()
            );
            Ok(exit_of(&summary))
        }
        Experiment::Dashboard { map, out, common } => {
            // Without a config file, `--map KIND` starts from that map's defaults (the VO
            // map's camera size and radius candidates); with one, the file decides.
            let kind: Option<MapKind> = map.map(|m| m.parse()).transpose()?;
            let mut cfg: DashboardConfig = match (&common.config, kind) {
                (None, Some(k)) => DashboardConfig::for_map(k),
                _ => load_experiment(&common.config)?,
            };
            if let Some(k) = kind {
                cfg.map.kind = k;
            }
            if let Some(n) = common.rollouts {
                cfg.rollouts.count = n;
            }
            if let Some(sd) = common.seed {
                cfg.seed = sd;
            }
            if common.print_config {
                return print_config(&cfg);
            }
            let out = out
                .unwrap_or_else(|| PathBuf::from(format!("out/dashboard-{}", cfg.map.kind.name())));
            if common.resume {
                if let Some(code) = resumed_complete(&out, &cfg)? {
                    return Ok(code);
                }
            }
            let summary =
                sightline_sim::dashboard::reproduce_dashboard(&cfg, &out, &options(&common))?;
            print!("{}", summary_text(&summary));
            let failures: usize = summary
                .controllers
                .iter()
                .map(|c| c.perception_failures)
                .sum();
            println!("perception failures (steps, all controllers): {failures}");
            println!(
                "results written to {} (summary.md, figures, contact_sheet.png, CSV data, manifest.json)",
                out.display()
            );
            Ok(exit_of(&summary))
        }
    }
}

/// The table printed after a run.
pub fn summary_text<C, D>(s: &ExperimentSummary<C, D>) -> String {
    let f = |v: Option<f64>| v.map_or_else(|| "n/a".to_string(), |x| format!("{x:.4}"));
    let mut out = format!(
        "{:<14} {:>9} {:>10} {:>14} {:>12} {:>14}\n",
        "controller", "certified", "gamma", "worst tracking", "left X_gamma", "max |e|"
    );
    for c in &s.controllers {
        out.push_str(&format!(
            "{:<14} {:>9} {:>10} {:>14} {:>12} {:>14}\n",
            c.label,
            if c.certified { "yes" } else { "no" },
            f(c.certified_gamma),
            f(c.worst_tracking_median),
            f(c.safe_set_exit_share),
            f(c.max_perception_error)
        ));
    }
    out.push_str(&format!(
        "certificate violations (a rollout above its certified gamma): {}\n",
        s.certificate_violations
    ));
    let em = &s.error_model;
    out.push_str(&format!(
        "error model check: {} of {} profile points within r = {} exceed the bound R0 + S d{}\n",
        em.profile_points_above_bound,
        em.profile_points_within_radius,
        em.model.radius,
        if em.profile_points_above_bound > 0 {
            " (the slope estimate is too low there: certificates hold under the estimated model only)"
        } else {
            ""
        }
    ));
    out
}
