//! Argument groups shared by several subcommands (flattened into their `Args`).

use std::path::PathBuf;

/// `--json`: print one JSON object instead of the human-readable summary.
#[derive(clap::Args, Debug, Clone, Copy, Default)]
pub struct JsonArg {
    /// Print one JSON object instead of the summary.
    #[arg(long)]
    pub json: bool,
}

/// `--force`: replace existing results.
#[derive(clap::Args, Debug, Clone, Copy, Default)]
pub struct ForceArg {
    /// Overwrite an output directory (or files) that already holds results.
    #[arg(long)]
    pub force: bool,
}

/// `--out DIR` (required) and `--force`.
#[derive(clap::Args, Debug, Clone)]
pub struct OutDir {
    /// Output directory (written as a temporary sibling, then renamed into place).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub force: ForceArg,
}

/// The error model and waypoint task on the command line (instead of `--config`).
#[derive(clap::Args, Debug, Clone)]
pub struct ModelArgs {
    /// Slope bound S.
    #[arg(long, allow_negative_numbers = true, conflicts_with = "config")]
    pub slope: Option<f64>,
    /// Training error R0.
    #[arg(long, allow_negative_numbers = true, conflicts_with = "config")]
    pub r0: Option<f64>,
    /// Radius r of the balls around training points.
    #[arg(long, allow_negative_numbers = true, conflicts_with = "config")]
    pub radius: Option<f64>,
    /// Largest waypoint step Delta_ref (with --r-ref).
    #[arg(
        long,
        allow_negative_numbers = true,
        conflicts_with = "config",
        requires = "r_ref"
    )]
    pub delta_ref: Option<f64>,
    /// Distance r_ref of the reference from the training data (with --delta-ref).
    #[arg(
        long,
        allow_negative_numbers = true,
        conflicts_with = "config",
        requires = "delta_ref"
    )]
    pub r_ref: Option<f64>,
    /// Tracked states (zero-based, comma-separated; default: all), as `tracking_states`.
    #[arg(long, value_delimiter = ',', conflicts_with = "config")]
    pub tracking_states: Option<Vec<usize>>,
}

impl ModelArgs {
    /// The values as the front door takes them.
    pub fn values(&self) -> sightline_front::spec::ModelArgs {
        sightline_front::spec::ModelArgs {
            slope: self.slope,
            r0: self.r0,
            radius: self.radius,
            delta_ref: self.delta_ref,
            r_ref: self.r_ref,
            tracking_states: self.tracking_states.clone(),
        }
    }
}

/// The arguments both `reproduce` experiments take.
#[derive(clap::Args, Debug, Clone)]
pub struct ExperimentArgs {
    /// Number of closed-loop rollouts per controller (default from the config: 200).
    #[arg(long)]
    pub rollouts: Option<usize>,
    /// Base seed of every random choice (default from the config).
    #[arg(long)]
    pub seed: Option<u64>,
    /// TOML config of the experiment (`--print-config` shows the defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub force: ForceArg,
    /// Continue in an interrupted run's directory: a complete run of this config whose
    /// files verify is kept; otherwise the run is redone (deterministic: the same files).
    #[arg(long, conflicts_with = "force")]
    pub resume: bool,
    /// Print the (default or given) experiment config as TOML and exit.
    #[arg(long)]
    pub print_config: bool,
}

/// The command line, program name first (recorded in manifests).
pub fn command_line() -> Vec<String> {
    std::env::args().collect()
}
