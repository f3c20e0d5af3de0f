//! `sightline audit`: an adversarial search against a saved controller's certificate.

use crate::args::{JsonArg, ModelArgs};
use crate::{exit, output};
use sightline_front::{audit, spec, CliError};
use std::path::PathBuf;

/// Adversarial search for disturbance and perception-error sequences inside Theorem 4.1's
/// assumptions that try to break a saved controller's certificate (exit 6 on a violation).
#[derive(clap::Args, Debug)]
pub struct Args {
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
    #[command(flatten)]
    json: JsonArg,
}

/// Runs `audit`: exit 0 without a violation, 6 with one.
pub fn run(a: Args) -> Result<i32, CliError> {
    let spec = spec::given_spec(a.config.as_deref(), &a.model.values(), None)?;
    let settings = sightline_robust::AuditSettings {
        steps: a.steps,
        seed: a.seed,
        ..Default::default()
    };
    let rep = match a.certificate_slope {
        Some(s) => audit::run_with_certificate_slope(&a.controller, spec, &settings, s)?,
        None => audit::run(&a.controller, spec, &settings)?,
    };
    output::emit(a.json.json, &rep, |r| audit::print_human(&a.controller, r));
    Ok(exit::of_verdict(audit::verdict(&rep)))
}
