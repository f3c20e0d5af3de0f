//! `sightline bench`: timings, as subcommands (`bench render`, `bench vo`, `bench cnn`,
//! `bench serve`, ...). The flags of the single-command form (`bench --vo`, `bench --render
//! --width W`, ...) still work; two of its modes at once (`bench --cnn --vo`) are refused
//! with exit code 2.

use crate::commands::{bench, cnn, regimes, render_bench, serve};
use crate::{exit, output, CliError};
use std::path::PathBuf;

/// Time the syntheses (medians of repeated runs) and print a Markdown table; the subcommands
/// (or the older mode flags) time the other stages instead.
#[derive(clap::Args, Debug)]
#[command(group(clap::ArgGroup::new("mode").multiple(false)))]
pub struct Args {
    #[command(subcommand)]
    what: Option<What>,
    /// Repetitions per case.
    #[arg(long, default_value_t = 5, global = true)]
    runs: usize,
    /// Skip the scaling sweeps over T and the state dimension (`cnn`: 3,000 training frames).
    #[arg(long, global = true)]
    quick: bool,
    /// Print JSON instead of Markdown.
    #[arg(long, global = true)]
    json: bool,
    #[command(flatten)]
    flags: ModeFlags,
}

/// What to time.
#[derive(clap::Subcommand, Debug, Clone)]
pub enum What {
    /// The syntheses (the default of `bench`).
    Synth,
    /// The closed-loop step of the synthetic camera loop (render + perceive + control).
    ClosedLoop,
    /// The dashboard camera renderer (frames along the reference loop): prints
    /// frames_per_second (render only) and frames_per_second_png.
    Render(RenderArgs),
    /// `sightline audit` (load, validate, search) of the paper-waypoint-robust robust L1
    /// controller.
    Audit,
    /// `reproduce synthetic` of the authors-v1 preset and the committed 8 x 8 sweep
    /// (examples/sweeps/blob-speed.toml), each from cold.
    Regimes,
    /// Visual odometry: the database build (200 rendered frames) and one localisation on one
    /// thread, at 800 x 600 and at the experiment's resolution.
    Vo {
        /// Query frames per resolution.
        #[arg(long, alias = "vo-queries", default_value_t = 40)]
        queries: usize,
    },
    /// `sightline serve` over loopback: one lock-step client, then --clients concurrent
    /// clients for --seconds, every reply checked against a local run.
    Serve(ServeArgs),
    /// The convolutional perception map: features per second at the working resolution on
    /// all cores, and a whole fit on 30,000 dense dashboard frames (`--quick`: 3,000).
    Cnn(CnnArgs),
}

/// `bench render`.
#[derive(clap::Args, Debug, Clone)]
pub struct RenderArgs {
    /// Image width.
    #[arg(long, default_value_t = 800)]
    width: u32,
    /// Image height.
    #[arg(long, default_value_t = 600)]
    height: u32,
    /// Frames timed (medians over them; at least 100).
    #[arg(long, default_value_t = 200)]
    frames: usize,
    /// Also time image sizes from 200x150 to 1600x1200 and the scene cut to fewer objects.
    #[arg(long)]
    scaling: bool,
}

/// `bench serve`.
#[derive(clap::Args, Debug, Clone)]
pub struct ServeArgs {
    /// The controller file served.
    #[arg(value_name = "CONTROLLER.json")]
    controller: PathBuf,
    /// Steps of the single-client phase.
    #[arg(long, default_value_t = 100_000)]
    steps: u64,
    /// Concurrent clients of the second phase.
    #[arg(long, default_value_t = 8)]
    clients: usize,
    /// Duration of the concurrent phase in seconds.
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// Do not pin the single client and its server thread to one CPU.
    #[arg(long)]
    no_pin: bool,
    /// Soak instead for SECONDS: --clients clients connect, run and drop at random (seeded),
    /// every reply checked; memory and descriptors reported.
    #[arg(long, value_name = "SECONDS")]
    soak: Option<f64>,
}

/// `bench cnn`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct CnnArgs {
    /// Instead, the error profile against the distance to the training data for each filter
    /// count of a comma-separated list (e.g. 8,16,32,64).
    #[arg(long, alias = "cnn-filters", value_name = "K1,K2,..")]
    filters: Option<String>,
    /// The map's settings, a `[map.cnn]` table as its own TOML file (the `reproduce
    /// dashboard` defaults when omitted).
    #[arg(long, alias = "cnn-config", value_name = "FILE")]
    config: Option<PathBuf>,
    /// Instead, the diagnosis of the map's error (see `bench --cnn-diagnose`), with the sector
    /// counts of this comma-separated list.
    #[arg(long, alias = "cnn-diagnose", value_name = "S1,S2,..", num_args = 0..=1, default_missing_value = "")]
    diagnose: Option<String>,
}

/// The mode flags of the single-command form, kept as aliases of the subcommands.
#[derive(clap::Args, Debug, Default)]
pub struct ModeFlags {
    /// Same as `bench closed-loop`.
    #[arg(long, group = "mode")]
    closed_loop: bool,
    /// Same as `bench render`.
    #[arg(long, group = "mode")]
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
    /// With --render: also time other image sizes and fewer objects.
    #[arg(long, requires = "render")]
    scaling: bool,
    /// Same as `bench audit`.
    #[arg(long, group = "mode")]
    audit: bool,
    /// Same as `bench regimes`.
    #[arg(long, group = "mode")]
    regimes: bool,
    /// Same as `bench vo`.
    #[arg(long, group = "mode")]
    vo: bool,
    /// Query frames per resolution of `--vo`.
    #[arg(long, default_value_t = 40, requires = "vo")]
    vo_queries: usize,
    /// Same as `bench serve CONTROLLER.json`.
    #[arg(long, value_name = "CONTROLLER.json", group = "mode")]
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
    /// --serve: soak instead for SECONDS: --clients clients connect, run and drop at
    /// random (seeded), every reply checked; memory and descriptors reported.
    #[arg(long, value_name = "SECONDS", requires = "serve")]
    soak: Option<f64>,
    /// Same as `bench cnn`.
    #[arg(long, group = "mode")]
    cnn: bool,
    /// --cnn: the error profile for each filter count of this list.
    #[arg(long, value_name = "K1,K2,..", requires = "cnn")]
    cnn_filters: Option<String>,
    /// --cnn: the map's settings (a `[map.cnn]` table as its own TOML file).
    #[arg(long, value_name = "FILE", requires = "cnn")]
    cnn_config: Option<PathBuf>,
    /// --cnn: instead, the diagnosis of the map's error: along / across the loop, by arc,
    /// against the training size, the linear readout against the piecewise one (and the
    /// sector counts of this comma-separated list), and the error oracle's heading rule
    /// against the slope.
    #[arg(long, value_name = "S1,S2,..", requires = "cnn", num_args = 0..=1, default_missing_value = "")]
    cnn_diagnose: Option<String>,
}

impl ModeFlags {
    /// The subcommand these flags stand for (`None`: the syntheses).
    fn what(self) -> Option<What> {
        let f = self;
        if f.closed_loop {
            Some(What::ClosedLoop)
        } else if f.render {
            Some(What::Render(RenderArgs {
                width: f.width,
                height: f.height,
                frames: f.frames,
                scaling: f.scaling,
            }))
        } else if f.audit {
            Some(What::Audit)
        } else if f.regimes {
            Some(What::Regimes)
        } else if f.vo {
            Some(What::Vo {
                queries: f.vo_queries,
            })
        } else if let Some(controller) = f.serve {
            Some(What::Serve(ServeArgs {
                controller,
                steps: f.steps,
                clients: f.clients,
                seconds: f.seconds,
                no_pin: f.no_pin,
                soak: f.soak,
            }))
        } else if f.cnn {
            Some(What::Cnn(CnnArgs {
                filters: f.cnn_filters,
                config: f.cnn_config,
                diagnose: f.cnn_diagnose,
            }))
        } else {
            None
        }
    }
}

/// Runs the benchmark asked for (a subcommand, or the mode flags).
pub fn run(a: Args) -> Result<i32, CliError> {
    if a.runs == 0 {
        return Err(CliError::Usage("--runs must be at least 1".into()));
    }
    let flagged = a.flags.what();
    let what = match (a.what, flagged) {
        (Some(_), Some(_)) => {
            return Err(CliError::Usage(
                "give either a bench subcommand or a mode flag (--render, --vo, ...), not both"
                    .into(),
            ))
        }
        (w, f) => w.or(f).unwrap_or(What::Synth),
    };
    let (runs, quick, json) = (a.runs, a.quick, a.json);
    match what {
        What::Synth => syntheses(runs, quick, json),
        What::ClosedLoop => bench::closed_loop(runs, json),
        What::Render(r) => {
            render_bench::bench_command(r.width, r.height, r.frames, r.scaling, json)
        }
        What::Audit => bench::audit(runs, json),
        What::Regimes => regimes::bench(json),
        What::Vo { queries } => bench::run_vo(queries, json),
        What::Serve(s) => serve_bench(&s, json),
        What::Cnn(c) => match (c.diagnose, c.filters) {
            (Some(list), _) => cnn::diagnose(&list, quick, c.config.as_deref(), json),
            (None, Some(list)) => cnn::filters(&list, quick, c.config.as_deref(), json),
            (None, None) => cnn::bench(runs, quick, c.config.as_deref(), json),
        },
    }
}

fn syntheses(runs: usize, quick: bool, json: bool) -> Result<i32, CliError> {
    let rows = bench::run(runs, quick, &mut |case| eprintln!("bench: {case}"))?;
    output::emit(json, &rows, |rows| {
        let mut text = bench::markdown(rows);
        if let Some(kb) = bench::peak_rss_kb() {
            text.push_str(&format!(
                "\npeak resident memory of the whole run: {:.1} MB\n",
                kb as f64 / 1024.0
            ));
        }
        text
    });
    Ok(exit::OK)
}

fn serve_bench(s: &ServeArgs, json: bool) -> Result<i32, CliError> {
    if let Some(secs) = s.soak {
        return serve::soak_command(&s.controller, secs, s.clients, json);
    }
    if !(s.seconds.is_finite() && s.seconds >= 0.0) {
        return Err(CliError::Usage(format!(
            "--seconds {}: give a duration >= 0",
            s.seconds
        )));
    }
    let settings = sightline_serve::bench::ServeBenchSettings {
        single_steps: s.steps,
        clients: s.clients,
        seconds: s.seconds,
        pin_single: !s.no_pin,
        ..Default::default()
    };
    let rep = serve::bench(&s.controller, &settings)?;
    output::emit(json, &rep, serve::markdown);
    Ok(exit::OK)
}
