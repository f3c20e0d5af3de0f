//! `sightline reduce`: balanced truncation of a controller, re-certified.

use crate::args::{ForceArg, JsonArg, ModelArgs};
use crate::{exit, output};
use sightline_deploy::reduce::ReduceTarget;
use sightline_front::{reduce, spec, CliError};
use std::path::PathBuf;

/// Reduce a controller by balanced truncation, then close the loop, bound its
/// infinite-horizon norms and recompute the certificate (writes a state-space controller
/// file and the .npz beside it).
#[derive(clap::Args, Debug)]
pub struct Args {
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
    #[command(flatten)]
    force: ForceArg,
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
    #[command(flatten)]
    json: JsonArg,
}

/// Runs `reduce`: exit 0 when the reduced controller is certified, 5 when not.
pub fn run(a: Args) -> Result<i32, CliError> {
    let target = match (a.order, a.tolerance) {
        (Some(k), None) => ReduceTarget::Order(k),
        (None, Some(t)) => ReduceTarget::Tolerance(t),
        _ => {
            return Err(CliError::Usage(
                "give exactly one of --order K and --tolerance TOL".into(),
            ))
        }
    };
    let spec = spec::given_spec(a.config.as_deref(), &a.model.values(), None)?;
    let table = if a.table {
        a.table_orders
            .unwrap_or_else(|| reduce::default_table(usize::MAX))
    } else {
        Vec::new()
    };
    let (rep, verdict) = reduce::run(&reduce::ReduceArgs {
        input: a.controller.clone(),
        target,
        out: a.out,
        force: a.force.force,
        table,
        spec,
    })?;
    output::emit(a.json.json, &rep, |r| reduce::print_human(r, &a.controller));
    Ok(exit::of_verdict(verdict))
}
