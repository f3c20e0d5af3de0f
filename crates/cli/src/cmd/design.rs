//! `sightline design`: a plant and perception data in, a certified robust controller out.

use crate::args::{command_line, OutDir};
use crate::exit;
use sightline_front::design::{self, DesignArgs, Radius};
use sightline_front::CliError;
use std::path::PathBuf;

/// Your plant and perception data in, a certified robust controller out: the error model
/// (R0, S per candidate radius, the radius rule), the robust synthesis, the certificate, the
/// error profile, summary and manifest in DIR (complete or absent).
#[derive(clap::Args, Debug)]
pub struct Args {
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
    #[command(flatten)]
    out: OutDir,
}

/// Runs `design`.
pub fn run(a: Args) -> Result<i32, CliError> {
    let request = DesignArgs {
        radius: a.radius.as_deref().map_or(Ok(Radius::Auto), str::parse)?,
        objective: a
            .objective
            .as_deref()
            .map(design::parse_objective)
            .transpose()?,
        system: a.system,
        data: a.data,
        samples: a.samples,
        reference: a.reference,
        delta_ref: a.delta_ref,
        r_ref: a.r_ref,
        horizon: a.horizon,
        out: a.out.out.clone(),
        force: a.out.force.force,
        command_line: command_line(),
    };
    let o = design::run(&request)?;
    print!("{}", design::summary_text(&o.summary, &o.error_model));
    println!(
        "results written to {} (error_model.json, {}summary.md, summary.json, error_profile.png, manifest.json)",
        a.out.out.display(),
        if o.summary.certificate.is_some() {
            "controller.json, controller.npz, certificate.json, "
        } else {
            ""
        }
    );
    Ok(exit::of_verdict(o.verdict))
}
