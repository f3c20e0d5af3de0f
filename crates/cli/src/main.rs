//! `sightline`: perception-based control with guarantees.

use clap::{Parser, Subcommand};
use sightline::commands::{
    audit, bench, certify, design, export, necessity, reduce, render, robust, serve, synth,
};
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
        /// Number of closed-loop rollouts per controller (default from the config: 200).
        #[arg(long)]
        rollouts: Option<usize>,
        /// Base seed of every random choice (default from the config).
        #[arg(long)]
        seed: Option<u64>,
        /// TOML config of the experiment (`sightline reproduce dashboard --print-config` shows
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

/// The error model and waypoint task on the command line (instead of `--config`).
#[derive(clap::Args, Debug, Clone)]
struct ModelArgs {
    /// Slope bound S.
    #[arg(long, allow_negative_numbers = true, conflicts_with = "config")]
    slope: Option<f64>,
    /// Training error R0.
    #[arg(long, allow_negative_numbers = true, conflicts_with = "config")]
    r0: Option<f64>,
    /// Radius r of the balls around training points.
    #[arg(long, allow_negative_numbers = true, conflicts_with = "config")]
    radius: Option<f64>,
    /// Largest waypoint step Delta_ref (with --r-ref).
    #[arg(
        long,
        allow_negative_numbers = true,
        conflicts_with = "config",
        requires = "r_ref"
    )]
    delta_ref: Option<f64>,
    /// Distance r_ref of the reference from the training data (with --delta-ref).
    #[arg(
        long,
        allow_negative_numbers = true,
        conflicts_with = "config",
        requires = "delta_ref"
    )]
    r_ref: Option<f64>,
    /// Tracked states (zero-based, comma-separated; default: all), as `tracking_states`.
    #[arg(long, value_delimiter = ',', conflicts_with = "config")]
    tracking_states: Option<Vec<usize>>,
}

/// The certificate specification of `certify`/`audit`: a config's `[robust]` table, or the flags.
fn certificate_spec(
    config: Option<&PathBuf>,
    model: &ModelArgs,
    nominal_closeness: Option<f64>,
) -> Result<sightline_robust::CertificateSpec, CliError> {
    use sightline_robust::{CertificateSpec, ClosenessSpec};
    if let Some(p) = config {
        let cfg = Config::from_path(p)?;
        let rb = cfg.robust.ok_or_else(|| {
            CliError::invalid(
                "robust",
                format!("{} has no [robust] table with the error model", p.display()),
            )
        })?;
        return Ok(CertificateSpec {
            slope: rb.slope,
            r0: rb.r0,
            radius: rb.radius,
            closeness: ClosenessSpec::Waypoint {
                delta_ref: rb.delta_ref,
                r_ref: rb.r_ref,
            },
            tracking_states: rb.tracking_states,
        });
    }
    let need = |v: Option<f64>, name: &str| {
        v.ok_or_else(|| {
            CliError::Usage(format!(
                "--{name} is required (or give --config with a [robust] table)"
            ))
        })
    };
    let closeness = match (model.delta_ref, model.r_ref, nominal_closeness) {
        (Some(delta_ref), Some(r_ref), None) => ClosenessSpec::Waypoint { delta_ref, r_ref },
        (None, None, Some(c)) => ClosenessSpec::Given {
            nominal_closeness: c,
        },
        _ => {
            return Err(CliError::Usage(
                "give either --delta-ref and --r-ref (waypoint tracking, Prop. 4.3) or --nominal-closeness"
                    .into(),
            ))
        }
    };
    Ok(CertificateSpec {
        slope: need(model.slope, "slope")?,
        r0: need(model.r0, "r0")?,
        radius: need(model.radius, "radius")?,
        closeness,
        tracking_states: model.tracking_states.clone(),
    })
}

/// [`certificate_spec`] when `--config` or any model flag is given; `None` otherwise (the
/// command then uses the specification stored in the controller file).
fn given_spec(
    config: Option<&PathBuf>,
    model: &ModelArgs,
    nominal_closeness: Option<f64>,
) -> Result<Option<sightline_robust::CertificateSpec>, CliError> {
    let given = model.slope.is_some()
        || model.r0.is_some()
        || model.radius.is_some()
        || model.delta_ref.is_some()
        || model.r_ref.is_some()
        || model.tracking_states.is_some()
        || nominal_closeness.is_some();
    if config.is_some() || given {
        certificate_spec(config, model, nominal_closeness).map(Some)
    } else {
        Ok(None)
    }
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
        /// Write the controller to this JSON file and, beside it, the same name with `.npz`
        /// (dense A, B, C, D, dt and the FIR taps for numpy / python-control); both atomically.
        #[arg(long)]
        save: Option<PathBuf>,
    },
    /// Your plant and perception data in, a certified robust controller out: the error model
    /// (R0, S per candidate radius, the radius rule), the robust synthesis, the certificate, the
    /// error profile, summary and manifest in DIR (complete or absent).
    Design {
        /// The plant: the [system] and [cost] tables of `synth` (and [synthesis], [solver],
        /// [design] where given).
        #[arg(long)]
        system: PathBuf,
        /// Training data (.npz): `states` (N x n) and `measurements` (N x p, the perception
        /// output at those states).
        #[arg(long)]
        data: PathBuf,
        /// Slope samples (.npz): `centers` (index of the training point each sample was drawn
        /// around), `states`, `measurements`. Without it: pairs of training points within r.
        #[arg(long)]
        samples: Option<PathBuf>,
        /// The reference the controller will track (CSV: one row per step, one column per
        /// tracked state; optional header row).
        #[arg(long, conflicts_with_all = ["delta_ref", "r_ref"])]
        reference: Option<PathBuf>,
        /// Largest waypoint step Delta_ref (instead of --reference; with --r-ref).
        #[arg(long, allow_negative_numbers = true, requires = "r_ref")]
        delta_ref: Option<f64>,
        /// Distance r_ref of the reference from the training data (with --delta-ref).
        #[arg(long, allow_negative_numbers = true, requires = "delta_ref")]
        r_ref: Option<f64>,
        /// Radius r of the error model, or `auto` (default): the candidate with the smallest
        /// gamma_min.
        #[arg(long, allow_hyphen_values = true)]
        radius: Option<String>,
        /// `l1` (robust L1) or `lqg` (robust LQG, squared H2); default: [synthesis] objective.
        #[arg(long)]
        objective: Option<String>,
        /// FIR horizon T (default: [synthesis] horizon, 200).
        #[arg(long)]
        horizon: Option<usize>,
        /// Output directory (written as a temporary sibling, then renamed into place).
        #[arg(long)]
        out: PathBuf,
        /// Replace an existing output directory.
        #[arg(long)]
        force: bool,
    },
    /// Certify a saved controller against a perception-error model (Theorem 4.1).
    Certify {
        /// A controller file written by `synth --save` (validated before use).
        controller: PathBuf,
        /// Take the error model from this config's [robust] table (no model flags with it).
        /// Without --config and without model flags: the specification stored in the file.
        #[arg(long)]
        config: Option<PathBuf>,
        #[command(flatten)]
        model: ModelArgs,
        /// ||xhat - x_d|| given directly (instead of --delta-ref/--r-ref).
        #[arg(long, allow_negative_numbers = true, conflicts_with_all = ["config", "delta_ref", "r_ref"])]
        nominal_closeness: Option<f64>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Adversarial search for disturbance and perception-error sequences inside Theorem 4.1's
    /// assumptions that try to break a saved controller's certificate (exit 6 on a violation).
    Audit {
        /// A controller file written by `synth --save` (validated before use).
        controller: PathBuf,
        /// Take the error model and task from this config's [robust] table. Without --config
        /// and without model flags: the specification stored in the file.
        #[arg(long)]
        config: Option<PathBuf>,
        #[command(flatten)]
        model: ModelArgs,
        /// Steps per simulated sequence (default: 2 T + 1).
        #[arg(long)]
        steps: Option<usize>,
        /// Seed of the randomised search.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Negative control: compute the certificate with this slope instead of the
        /// specification's, while the adversary keeps the specification's slope. Below the true
        /// slope the certificate is wrong and the audit must report a violation (exit 6).
        #[arg(long)]
        certificate_slope: Option<f64>,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Reduce a controller by balanced truncation, then close the loop, bound its
    /// infinite-horizon norms and recompute the certificate (writes a state-space controller
    /// file and the .npz beside it).
    Reduce {
        /// A controller file (`synth --save`, or an earlier `reduce`).
        controller: PathBuf,
        /// Keep exactly this many states.
        #[arg(
            long,
            conflicts_with = "tolerance",
            required_unless_present = "tolerance"
        )]
        order: Option<usize>,
        /// Keep the fewest states with 2 sum(tail Hankel singular values) <= TOL (the a-priori
        /// bound on ||K - K_r||_Hinf).
        #[arg(long)]
        tolerance: Option<f64>,
        /// The reduced controller file (JSON; the .npz goes beside it).
        #[arg(long)]
        out: PathBuf,
        /// Replace existing output files.
        #[arg(long)]
        force: bool,
        /// Also tabulate order against certificate margin and gamma (orders 1..=40, 50..=100
        /// step 10), and report the smallest certified order.
        #[arg(long)]
        table: bool,
        /// The orders of --table (comma-separated) instead of the default list.
        #[arg(long, value_delimiter = ',', requires = "table")]
        table_orders: Option<Vec<usize>>,
        /// Take the error model from this config's [robust] table (default: the specification
        /// stored in the controller file by the robust synthesis).
        #[arg(long)]
        config: Option<PathBuf>,
        #[command(flatten)]
        model: ModelArgs,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// The Section 4.4 example: the robustness condition is necessary as well as sufficient.
    Necessity {
        /// Sampling time of the double integrator.
        #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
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
        /// Time the dashboard camera renderer (frames along the reference loop) instead of the
        /// syntheses: prints frames_per_second (render only) and frames_per_second_png.
        #[arg(long, conflicts_with = "closed_loop")]
        render: bool,
        /// Image width for --render.
        #[arg(long, default_value_t = 800, requires = "render")]
        width: u32,
        /// Image height for --render.
        #[arg(long, default_value_t = 600, requires = "render")]
        height: u32,
        /// Frames timed by --render (medians over them; at least 100).
        #[arg(long, default_value_t = 200, requires = "render")]
        frames: usize,
        /// With --render: also time image sizes from 200x150 to 1600x1200 and the scene cut to
        /// fewer objects (how the time scales).
        #[arg(long, requires = "render")]
        scaling: bool,
        /// Time `sightline audit` (load, validate, search) of the paper-waypoint-robust robust
        /// L1 controller instead of the syntheses.
        #[arg(long, conflicts_with = "closed_loop")]
        audit: bool,
        /// Time the figures of issue 11 instead: `reproduce synthetic` of the authors-v1 preset
        /// and the committed 8 x 8 sweep (examples/sweeps/blob-speed.toml), each from cold.
        #[arg(long, conflicts_with = "closed_loop")]
        regimes: bool,
        /// Time visual odometry instead: the database build (200 rendered frames) and one
        /// localisation on one thread, at 800 x 600 and at the experiment's resolution.
        #[arg(long, conflicts_with = "closed_loop")]
        vo: bool,
        /// Query frames per resolution of `--vo`.
        #[arg(long, default_value_t = 40, requires = "vo")]
        vo_queries: usize,
        /// Benchmark `sightline serve` over loopback instead: one lock-step client, then
        /// --clients concurrent clients for --seconds, every reply checked against a local run.
        #[arg(long, value_name = "CONTROLLER.json", conflicts_with = "closed_loop")]
        serve: Option<PathBuf>,
        /// --serve: steps of the single-client phase.
        #[arg(long, default_value_t = 100_000, requires = "serve")]
        steps: u64,
        /// --serve: concurrent clients of the second phase.
        #[arg(long, default_value_t = 8, requires = "serve")]
        clients: usize,
        /// --serve: duration of the concurrent phase in seconds.
        #[arg(long, default_value_t = 60.0, requires = "serve")]
        seconds: f64,
        /// --serve: do not pin the single client and its server thread to one CPU.
        #[arg(long, requires = "serve")]
        no_pin: bool,
        /// Time the convolutional perception map (features per second at the working resolution
        /// on all cores, and a whole fit on 30,000 dense dashboard frames; `--quick`: 3,000).
        #[arg(long, conflicts_with = "closed_loop")]
        cnn: bool,
        /// --cnn: instead, the error profile against the distance to the training data for
        /// each filter count of a comma-separated list (e.g. 8,16,32,64).
        #[arg(long, value_name = "K1,K2,..", requires = "cnn")]
        cnn_filters: Option<String>,
        /// --cnn: the map's settings, a `[map.cnn]` table as its own TOML file (the
        /// `reproduce dashboard` defaults when omitted).
        #[arg(long, value_name = "FILE", requires = "cnn")]
        cnn_config: Option<PathBuf>,
        /// --cnn: instead, the diagnosis of the map's error: along / across the loop, by arc,
        /// against the training size, the linear readout against the piecewise one (and the
        /// sector counts of this comma-separated list), and the error oracle's heading rule
        /// against the slope.
        #[arg(long, value_name = "S1,S2,..", requires = "cnn", num_args = 0..=1, default_missing_value = "")]
        cnn_diagnose: Option<String>,
    },
    /// Serve a saved controller to another program's loop over line-delimited JSON.
    Serve {
        /// A controller file (`synth --save`, `design`, `reduce`).
        controller: PathBuf,
        /// Listen on this loopback address (port 0: any free port, printed on stderr).
        #[arg(long, value_name = "127.0.0.1:PORT", conflicts_with = "stdio")]
        listen: Option<String>,
        /// Serve one session on stdin/stdout instead.
        #[arg(long)]
        stdio: bool,
        /// Pin every connection's thread to this CPU (Linux): with a lock-step client pinned
        /// to the same CPU (`taskset -c N`), each round trip avoids two wake-ups of an idle core.
        #[arg(long, requires = "listen")]
        cpu: Option<usize>,
    },
    /// Render dashboard camera frames of the built-in street scene (PNG, depth, frame folders).
    Render {
        /// Vehicle pose X,Y,YAW: metres, metres, degrees in Sightline's right-handed world frame
        /// (x east, y north, yaw counter-clockwise from +x). `0,0,0` is on the reference loop.
        #[arg(long, allow_hyphen_values = true, conflicts_with = "trajectory")]
        pose: Option<String>,
        /// Render every pose of this CSV (header naming x,y,yaw, optionally frame; metres and
        /// degrees) into the directory --out: frame_00000.png ..., poses.csv, intrinsics.json.
        #[arg(long)]
        trajectory: Option<PathBuf>,
        /// Image width in pixels (intrinsics scale for a 90 degree horizontal field of view).
        #[arg(long, default_value_t = 800)]
        width: u32,
        /// Image height in pixels.
        #[arg(long, default_value_t = 600)]
        height: u32,
        /// Seed of the procedural town.
        #[arg(long, default_value_t = 0)]
        scene_seed: u64,
        /// n x n samples per pixel (anti-aliasing; 1 to 8).
        #[arg(long, default_value_t = 1)]
        supersample: u32,
        /// Output PNG (with --pose) or directory (with --trajectory).
        #[arg(long)]
        out: PathBuf,
        /// With --pose: also write the depth map (metres along the optical axis, float32 .npy).
        #[arg(long)]
        depth: Option<PathBuf>,
        /// Replace existing output.
        #[arg(long)]
        force: bool,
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
            let (json, npz) = export::save_paths(&path);
            synth::save_controller(&json, &cfg.system, resp, summary)?;
            export::save_npz_beside(&json, &npz)?;
            if !quiet {
                println!(
                    "saved controller to {} (and {} for numpy / python-control)",
                    json.display(),
                    npz.display()
                );
            }
        }
        _ => eprintln!(
            "not saving {}: the synthesis did not end optimal",
            path.display()
        ),
    }
    Ok(())
}

fn reproduce_summary<C, D>(s: &sightline_sim::ExperimentSummary<C, D>) -> String {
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

/// `bench --audit`: synthesise the paper-waypoint-robust robust L1 controller, save it, and time
/// the whole `audit` command path (read, validate, search) `runs` times.
fn bench_audit(runs: usize, json: bool) -> Result<i32, CliError> {
    let cfg = Config::from_toml(
        presets::preset("paper-waypoint-robust")?,
        "preset paper-waypoint-robust",
    )?;
    let (r, rep) = robust::run(&cfg)?;
    let resp = r
        .response
        .as_ref()
        .ok_or_else(|| CliError::Usage("the robust synthesis did not end optimal".into()))?;
    let dir = std::env::temp_dir().join(format!("sightline-bench-audit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|source| CliError::Write {
        path: dir.display().to_string(),
        source,
    })?;
    let path = dir.join("robust_l1.json");
    let value = serde_json::to_value(&rep).expect("report serialises");
    synth::save_controller(&path, &cfg.system, resp, value)?;
    let spec = certificate_spec(
        None,
        &ModelArgs {
            slope: Some(0.25),
            r0: Some(0.05),
            radius: Some(1.0),
            delta_ref: Some(0.01),
            r_ref: Some(0.05),
            tracking_states: None,
        },
        None,
    )?;
    let settings = sightline_robust::AuditSettings::default();
    let mut times = Vec::with_capacity(runs);
    let mut last = None;
    for _ in 0..runs {
        let t0 = std::time::Instant::now();
        let a = audit::run(&path, Some(spec.clone()), &settings)?;
        times.push(t0.elapsed().as_secs_f64());
        last = Some(a);
    }
    let _ = std::fs::remove_dir_all(&dir);
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    let a = last.expect("runs >= 1");
    if json {
        println!(
            "{}",
            serde_json::json!({"case": "audit paper-waypoint-robust robust L1 (T = 200)", "runs": runs,
                "median_seconds": median, "min_seconds": times[0], "worst_found": a.worst_found,
                "bound": a.bound, "violation": a.violation})
        );
    } else {
        println!(
            "audit of the paper-waypoint-robust robust L1 controller (T = 200, {} steps, read + validate + 3 methods): median {median:.3} s over {runs} runs (min {:.3} s); worst_found / bound = {:.4}",
            a.steps,
            times[0],
            a.worst_found / a.bound.unwrap_or(f64::NAN)
        );
    }
    Ok(audit::exit_code(&a))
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
        Command::Design {
            system,
            data,
            samples,
            reference,
            delta_ref,
            r_ref,
            radius,
            objective,
            horizon,
            out,
            force,
        } => {
            let o = design::run(&design::DesignArgs {
                system,
                data,
                samples,
                reference,
                delta_ref,
                r_ref,
                radius,
                objective,
                horizon,
                out: out.clone(),
                force,
                command_line: std::env::args().collect(),
            })?;
            print!("{}", design::summary_text(&o.summary, &o.error_model));
            println!(
                "results written to {} (error_model.json, {}summary.md, summary.json, error_profile.png, manifest.json)",
                out.display(),
                if o.summary.certificate.is_some() {
                    "controller.json, controller.npz, certificate.json, "
                } else {
                    ""
                }
            );
            Ok(o.code)
        }
        Command::Certify {
            controller,
            config,
            model,
            nominal_closeness,
            json,
        } => {
            let spec = given_spec(config.as_ref(), &model, nominal_closeness)?;
            let rep = certify::run(&controller, spec)?;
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
        Command::Audit {
            controller,
            config,
            model,
            steps,
            seed,
            certificate_slope,
            json,
        } => {
            let spec = given_spec(config.as_ref(), &model, None)?;
            let settings = sightline_robust::AuditSettings {
                steps,
                seed,
                ..Default::default()
            };
            let rep = match certificate_slope {
                None => audit::run(&controller, spec, &settings)?,
                Some(s) => audit::run_with_certificate_slope(&controller, spec, &settings, s)?,
            };
            if json {
                println!("{}", serde_json::to_string_pretty(&rep).expect("json"));
            } else {
                print!("{}", audit::print_human(&controller, &rep));
            }
            Ok(audit::exit_code(&rep))
        }
        Command::Reduce {
            controller,
            order,
            tolerance,
            out,
            force,
            table,
            table_orders,
            config,
            model,
            json,
        } => {
            let target = match (order, tolerance) {
                (Some(k), None) => sightline_deploy::reduce::ReduceTarget::Order(k),
                (None, Some(t)) => sightline_deploy::reduce::ReduceTarget::Tolerance(t),
                _ => {
                    return Err(CliError::Usage(
                        "give exactly one of --order K and --tolerance TOL".into(),
                    ))
                }
            };
            let spec = given_spec(config.as_ref(), &model, None)?;
            let table = if table {
                table_orders.unwrap_or_else(|| reduce::default_table(usize::MAX))
            } else {
                Vec::new()
            };
            let (rep, code) = reduce::run(&reduce::ReduceArgs {
                input: controller.clone(),
                target,
                out,
                force,
                table,
                spec,
            })?;
            if json {
                println!("{}", serde_json::to_string_pretty(&rep).expect("json"));
            } else {
                print!("{}", reduce::print_human(&rep, &controller));
            }
            Ok(code)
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
                let mut cfg: sightline_sim::SyntheticConfig = load_experiment(&config)?;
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
            Experiment::Dashboard {
                map,
                out,
                rollouts,
                seed,
                config,
                force,
                print_config,
            } => {
                // Without a config file, `--map KIND` starts from that map's defaults (the VO
                // map's camera size and radius candidates); with one, the file decides.
                let kind: Option<sightline_sim::dashboard::MapKind> =
                    map.map(|m| m.parse()).transpose()?;
                let mut cfg: sightline_sim::dashboard::DashboardConfig = match (&config, kind) {
                    (None, Some(k)) => sightline_sim::dashboard::DashboardConfig::for_map(k),
                    _ => load_experiment(&config)?,
                };
                if let Some(k) = kind {
                    cfg.map.kind = k;
                }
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
                let out = out.unwrap_or_else(|| {
                    PathBuf::from(format!("out/dashboard-{}", cfg.map.kind.name()))
                });
                let opts = sightline_sim::RunOptions {
                    force,
                    progress: true,
                    command_line: std::env::args().collect(),
                };
                let summary = sightline_sim::dashboard::reproduce_dashboard(&cfg, &out, &opts)?;
                print!("{}", reproduce_summary(&summary));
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
                Ok(if summary.certificate_violations == 0 {
                    exit::OK
                } else {
                    exit::FAILURE
                })
            }
        },
        Command::Render {
            pose,
            trajectory,
            width,
            height,
            scene_seed,
            supersample,
            out,
            depth,
            force,
        } => {
            let msg = render::run(&render::RenderArgs {
                pose,
                trajectory,
                width,
                height,
                supersample,
                scene_seed,
                out,
                depth,
                force,
            })?;
            println!("{msg}");
            Ok(exit::OK)
        }
        Command::Serve {
            controller,
            listen,
            stdio,
            cpu,
        } => {
            serve::run(&controller, listen.as_deref(), stdio, cpu)?;
            Ok(exit::OK)
        }
        Command::Bench {
            runs,
            quick,
            json,
            closed_loop,
            render: render_bench,
            width,
            height,
            frames,
            scaling,
            audit: audit_bench,
            regimes: regimes_bench,
            vo,
            vo_queries,
            serve: serve_file,
            steps,
            clients,
            seconds,
            no_pin,
            cnn,
            cnn_filters,
            cnn_config,
            cnn_diagnose,
        } => {
            if runs == 0 {
                return Err(CliError::Usage("--runs must be at least 1".into()));
            }
            if render_bench {
                return render::bench_command(width, height, frames, scaling, json);
            }
            if let Some(list) = cnn_diagnose {
                return sightline::commands::cnn::diagnose(
                    &list,
                    quick,
                    cnn_config.as_deref(),
                    json,
                );
            }
            if let Some(list) = cnn_filters {
                return sightline::commands::cnn::filters(
                    &list,
                    quick,
                    cnn_config.as_deref(),
                    json,
                );
            }
            if cnn {
                return sightline::commands::cnn::bench(runs, quick, cnn_config.as_deref(), json);
            }
            if audit_bench {
                return bench_audit(runs, json);
            }
            if regimes_bench {
                return sightline::commands::regimes::bench(json);
            }
            if vo {
                return bench::run_vo(vo_queries, json);
            }
            if let Some(file) = serve_file {
                if !(seconds.is_finite() && seconds >= 0.0) {
                    return Err(CliError::Usage(format!(
                        "--seconds {seconds}: give a duration >= 0"
                    )));
                }
                let settings = sightline_serve::bench::ServeBenchSettings {
                    single_steps: steps,
                    clients,
                    seconds,
                    pin_single: !no_pin,
                    ..Default::default()
                };
                let rep = serve::bench(&file, &settings)?;
                if json {
                    println!("{}", serde_json::to_string_pretty(&rep).expect("json"));
                } else {
                    print!("{}", serve::markdown(&rep));
                }
                return Ok(exit::OK);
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
