//! `sightline certify`: Theorem 4.1 for a saved controller.

use crate::args::{JsonArg, ModelArgs};
use crate::{exit, output};
use sightline_front::{certify, spec, CliError};
use std::path::PathBuf;

/// Certify a saved controller against a perception-error model (Theorem 4.1).
#[derive(clap::Args, Debug)]
pub struct Args {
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
    #[command(flatten)]
    json: JsonArg,
}

/// Runs `certify`: exit 0 when certified, 5 when not.
pub fn run(a: Args) -> Result<i32, CliError> {
    let spec = spec::given_spec(a.config.as_deref(), &a.model.values(), a.nominal_closeness)?;
    let rep = certify::run(&a.controller, spec)?;
    output::emit(a.json.json, &rep, certify::print_human);
    Ok(if rep.certified {
        exit::OK
    } else {
        exit::NOT_CERTIFIED
    })
}
