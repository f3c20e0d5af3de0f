//! `sightline necessity`: the Section 4.4 example (the robustness condition is also necessary).

use crate::args::JsonArg;
use crate::{exit, output, CliError};
use sightline_front::necessity;
use sightline_robust::necessity::{necessity_example, NecessityConfig};

/// The Section 4.4 example: the robustness condition is necessary as well as sufficient.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Sampling time of the double integrator.
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    dt: f64,
    /// FIR horizon.
    #[arg(long, default_value_t = 200)]
    horizon: usize,
    /// Controller with feedthrough (default: strictly proper, as in the paper).
    #[arg(long)]
    feedthrough: bool,
    // `--json`: one object with `phi_xe_l1`, `slope` and `table`.
    #[command(flatten)]
    json: JsonArg,
}

/// Runs the example.
pub fn run(a: Args) -> Result<i32, CliError> {
    let cfg = NecessityConfig {
        dt: a.dt,
        horizon: a.horizon,
        feedthrough: a.feedthrough,
        ..NecessityConfig::default()
    };
    let rep = necessity_example(&cfg)?;
    output::emit(a.json.json, &rep, necessity::print_human);
    Ok(exit::OK)
}
