//! `sightline`: perception-based control with guarantees.

use clap::{Parser, Subcommand};
use sightline::commands::{bench, certify, necessity, robust, synth};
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
enum Experiment {
    /// The synthetic 64x64 blurry-circle camera with a linear pixel map (Figure 3, left).
    Synthetic {
        /// Output directory.
        #[arg(long, default_value = "out/synthetic")]
        out: PathBuf,
        /// Number of closed-loop rollouts per controller (default from the config: 200).
        #[arg(long)]
        rollouts: Option<usize>,
        /// Base seed of every random choice (default from the config).
        #[arg(long)]
        seed: Option<u64>,
        /// TOML config of the experiment (`sightline reproduce synthetic --print-config` shows
        /// the defaults).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Overwrite an output directory that already holds results.
        #[arg(long)]
        force: bool,
        /// Print the (default or given) experiment config as TOML and exit.
        #[arg(long)]
        print_config: bool,
    },
}

#[derive(Subcommand)]
enum SweepAction {
    /// Merge sweep outputs (shards of one sweep) into one directory.
    Merge {
        /// Sweep output directories (each with sweep.json and cells.csv).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Overwrite an output directory that already holds results.
        #[arg(long)]
        force: bool,
    },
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
    /// Certify a saved controller against a perception-error model (Theorem 4.1).
    Certify {
        /// A controller file written by `synth --save`.
        controller: PathBuf,
        /// Take the error model from this config's [robust] table.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Slope bound S.
        #[arg(long)]
        slope: Option<f64>,
        /// Training error R0.
        #[arg(long)]
        r0: Option<f64>,
        /// Radius r of the balls around training points.
        #[arg(long)]
        radius: Option<f64>,
        /// Largest waypoint step Delta_ref (with --r-ref).
        #[arg(long)]
        delta_ref: Option<f64>,
        /// Distance r_ref of the reference from the training data (with --delta-ref).
        #[arg(long)]
        r_ref: Option<f64>,
        /// ||xhat - x_d|| given directly (instead of --delta-ref/--r-ref).
        #[arg(long)]
        nominal_closeness: Option<f64>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// The Section 4.4 example: the robustness condition is necessary as well as sufficient.
    Necessity {
        /// Sampling time of the double integrator.
        #[arg(long, default_value_t = 0.5)]
        dt: f64,
        /// FIR horizon.
        #[arg(long, default_value_t = 200)]
        horizon: usize,
        /// Controller with feedthrough (default: strictly proper, as in the paper).
        #[arg(long)]
        feedthrough: bool,
        /// Print one JSON object (with `phi_xe_l1`, `slope` and `table`).
        #[arg(long)]
        json: bool,
    },
    /// Reproduce an experiment of Section 5 (figures, tables, data, manifest).
    Reproduce {
        #[command(subcommand)]
        experiment: Experiment,
    },
    /// A map of the regimes: the synthetic experiment over one or two config axes (cells.csv,
    /// heat maps, manifest). `sightline sweep merge DIR... --out DIR` merges shards.
    #[command(args_conflicts_with_subcommands = true)]
    Sweep {
        #[command(subcommand)]
        action: Option<SweepAction>,
        /// The sweep file (TOML: base, [set], [[axes]]; see the README).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Output directory.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Run a deterministic subset: the cells with index % N == I - 1 (1 <= I <= N).
        #[arg(long, value_name = "I/N")]
        shard: Option<String>,
        /// Overwrite an output directory that already holds results.
        #[arg(long)]
        force: bool,
    },
    /// Time the syntheses (medians of repeated runs) and print a Markdown table.
    Bench {
        /// Repetitions per case.
        #[arg(long, default_value_t = 5)]
        runs: usize,
        /// Skip the scaling sweeps over T and the state dimension.
        #[arg(long)]
        quick: bool,
        /// Print JSON instead of Markdown.
        #[arg(long)]
        json: bool,
        /// Time the closed-loop step of the synthetic camera loop (render + perceive + control)
        /// instead of the syntheses.
        #[arg(long)]
        closed_loop: bool,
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

fn save_if_ok(
    save: Option<PathBuf>,
    code: i32,
    cfg: &Config,
    resp: Option<&sightline_sls::FirResponse>,
    summary: serde_json::Value,
    quiet: bool,
) -> Result<(), CliError> {
    let Some(path) = save else { return Ok(()) };
    match resp {
        Some(resp) if code == exit::OK => {
            synth::save_controller(&path, &cfg.system, resp, summary)?;
            if !quiet {
                println!("saved controller to {}", path.display());
            }
        }
        _ => eprintln!(
            "not saving {}: the synthesis did not end optimal",
            path.display()
        ),
    }
    Ok(())
}

fn reproduce_summary(s: &sightline_sim::SyntheticSummary) -> String {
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
    out
}

fn sweep_summary(o: &sightline_sim::sweep::SweepOutcome) -> String {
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

fn run(cli: Cli) -> Result<i32, CliError> {
    match cli.command {
        Command::Sweep {
            action,
            config,
            out,
            shard,
            force,
        } => {
            use sightline_sim::sweep;
            let outcome = match action {
                Some(SweepAction::Merge { dirs, out, force }) => {
                    let o = sweep::merge(&dirs, &out, force, std::env::args().collect())?;
                    println!(
                        "merged {} cells from {} directories into {}",
                        o.cells,
                        dirs.len(),
                        out.display()
                    );
                    o
                }
                None => {
                    let config = config.ok_or_else(|| {
                        CliError::Usage("sweep needs --config SWEEP.toml and --out DIR".into())
                    })?;
                    let out = out.ok_or_else(|| {
                        CliError::Usage("sweep needs --config SWEEP.toml and --out DIR".into())
                    })?;
                    let shard = shard.as_deref().map(sweep::Shard::parse).transpose()?;
                    let plan = sweep::SweepPlan::load(&config)?;
                    let o =
                        sweep::run_sweep(&plan, shard, &out, force, std::env::args().collect())?;
                    println!(
                        "{} cells in {:.1} s written to {} (cells.csv, heat maps, manifest.json)",
                        o.cells,
                        o.seconds,
                        out.display()
                    );
                    o
                }
            };
            print!("{}", sweep_summary(&outcome));
            Ok(exit::OK)
        }
        Command::Synth {
            config,
            preset,
            json,
            save,
        } => {
            let cfg = load_config(config, preset)?;
            if json && cfg.solver.verbose {
                return Err(CliError::invalid(
                    "solver.verbose",
                    "cannot be combined with --json: the solver's log is printed to stdout; drop one of them",
                ));
            }
            if cfg.robust.is_some() {
                let (r, rep) = robust::run(&cfg)?;
                let value = serde_json::to_value(&rep).expect("report serialises");
                if json {
                    println!("{}", serde_json::to_string_pretty(&value).expect("json"));
                } else {
                    print!("{}", robust::print_human(&rep));
                }
                let code = synth::status_exit_code(r.status);
                save_if_ok(save, code, &cfg, r.response.as_ref(), value, json)?;
                return Ok(code);
            }
            let (s, rep) = synth::run_nominal(&cfg)?;
            let value = serde_json::to_value(&rep).expect("report serialises");
            if json {
                println!("{}", serde_json::to_string_pretty(&value).expect("json"));
            } else {
                print!("{}", synth::print_human(&rep));
            }
            let code = synth::status_exit_code(s.status);
            save_if_ok(save, code, &cfg, s.response.as_ref(), value, json)?;
            Ok(code)
        }
        Command::Certify {
            controller,
            config,
            slope,
            r0,
            radius,
            delta_ref,
            r_ref,
            nominal_closeness,
            json,
        } => {
            let mut inputs = match config {
                Some(p) => {
                    let cfg = Config::from_path(&p)?;
                    let rb = cfg.robust.ok_or_else(|| {
                        CliError::invalid(
                            "robust",
                            format!("{} has no [robust] table with the error model", p.display()),
                        )
                    })?;
                    certify::CertifyInputs {
                        slope: rb.slope,
                        r0: rb.r0,
                        radius: rb.radius,
                        delta_ref: Some(rb.delta_ref),
                        r_ref: Some(rb.r_ref),
                        nominal_closeness: None,
                        tracking_states: rb.tracking_states,
                    }
                }
                None => {
                    let need = |v: Option<f64>, name: &str| {
                        v.ok_or_else(|| {
                            CliError::Usage(format!(
                                "--{name} is required (or give --config with a [robust] table)"
                            ))
                        })
                    };
                    certify::CertifyInputs {
                        slope: need(slope, "slope")?,
                        r0: need(r0, "r0")?,
                        radius: need(radius, "radius")?,
                        delta_ref,
                        r_ref,
                        nominal_closeness,
                        tracking_states: None,
                    }
                }
            };
            if let Some(v) = slope {
                inputs.slope = v;
            }
            if let Some(v) = r0 {
                inputs.r0 = v;
            }
            if let Some(v) = radius {
                inputs.radius = v;
            }
            let rep = certify::run(&controller, &inputs)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&rep).expect("json"));
            } else {
                print!("{}", certify::print_human(&rep));
            }
            Ok(if rep.certified {
                exit::OK
            } else {
                exit::NOT_CERTIFIED
            })
        }
        Command::Necessity {
            dt,
            horizon,
            feedthrough,
            json,
        } => {
            let rep = necessity::run(dt, horizon, feedthrough)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&rep).expect("json"));
            } else {
                print!("{}", necessity::print_human(&rep));
            }
            Ok(exit::OK)
        }
        Command::Reproduce { experiment } => match experiment {
            Experiment::Synthetic {
                out,
                rollouts,
                seed,
                config,
                force,
                print_config,
            } => {
                let mut cfg = match &config {
                    Some(p) => {
                        let text = std::fs::read_to_string(p).map_err(|source| CliError::Read {
                            path: p.display().to_string(),
                            source,
                        })?;
                        toml::from_str::<sightline_sim::SyntheticConfig>(&text).map_err(|e| {
                            CliError::Parse {
                                path: p.display().to_string(),
                                message: e.to_string(),
                            }
                        })?
                    }
                    None => sightline_sim::SyntheticConfig::default(),
                };
                if let Some(n) = rollouts {
                    cfg.rollouts.count = n;
                }
                if let Some(sd) = seed {
                    cfg.seed = sd;
                }
                if print_config {
                    print!(
                        "{}",
                        toml::to_string(&cfg).map_err(|e| CliError::Usage(e.to_string()))?
                    );
                    return Ok(exit::OK);
                }
                let opts = sightline_sim::RunOptions {
                    force,
                    progress: true,
                    command_line: std::env::args().collect(),
                };
                let summary = sightline_sim::reproduce_synthetic(&cfg, &out, &opts)?;
                print!("{}", reproduce_summary(&summary));
                println!(
                    "results written to {} (summary.md, figures, CSV data, manifest.json)",
                    out.display()
                );
                Ok(if summary.certificate_violations == 0 {
                    exit::OK
                } else {
                    exit::FAILURE
                })
            }
        },
        Command::Bench {
            runs,
            quick,
            json,
            closed_loop,
        } => {
            if runs == 0 {
                return Err(CliError::Usage("--runs must be at least 1".into()));
            }
            if closed_loop {
                let mut results = Vec::with_capacity(runs);
                for _ in 0..runs {
                    results.push(sightline_sim::bench_closed_loop(
                        &sightline_sim::BenchSettings::default(),
                    )?);
                }
                results.sort_by(|a, b| a.steps_per_second.total_cmp(&b.steps_per_second));
                let median = &results[results.len() / 2];
                if json {
                    println!("{}", serde_json::to_string_pretty(&results).expect("json"));
                } else {
                    println!(
                        "closed-loop step (64x64 render + linear map + FIR controller, T = 200): median {:.0} steps/s over {} runs on {} threads ({} steps per run)",
                        median.steps_per_second,
                        runs,
                        median.threads,
                        median.steps
                    );
                    println!(
                        "  one thread, per stage: perception {:.0}/s, separable predict {:.0}/s, FIR controller {:.0}/s",
                        median.perception_per_second, median.predict_separable_per_second, median.fast_fir_per_second
                    );
                }
                return Ok(exit::OK);
            }
            let rows = bench::run(runs, quick, &mut |case| eprintln!("bench: {case}"))?;
            if json {
                println!("{}", serde_json::to_string_pretty(&rows).expect("json"));
            } else {
                print!("{}", bench::markdown(&rows));
                if let Some(kb) = bench::peak_rss_kb() {
                    println!(
                        "\npeak resident memory of the whole run: {:.1} MB",
                        kb as f64 / 1024.0
                    );
                }
            }
            Ok(exit::OK)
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
