//! `sightline certify`: Theorem 4.1 for a saved controller and an error model.

use crate::commands::synth::load_controller;
use crate::CliError;
use serde::{Deserialize, Serialize};
use sightline_lti::Mat;
use sightline_robust::{certify, Certificate, CertificateInputs, NominalCloseness};
use sightline_sls::norms;

/// The error model and task given on the command line or in a config's `[robust]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CertifyInputs {
    /// Slope bound `S`.
    pub slope: f64,
    /// Training error `R0`.
    pub r0: f64,
    /// Radius `r`.
    pub radius: f64,
    /// `Delta_ref` (with `r_ref`: Proposition 4.3).
    pub delta_ref: Option<f64>,
    /// `r_ref`.
    pub r_ref: Option<f64>,
    /// `||xhat - x_d||` given directly (instead of `delta_ref`, `r_ref`).
    pub nominal_closeness: Option<f64>,
    /// Tracked states (all by default).
    pub tracking_states: Option<Vec<usize>>,
}

/// `--json` output of `certify`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CertifyReport {
    /// The controller file.
    pub controller: String,
    /// `true` when Theorem 4.1's condition holds.
    pub certified: bool,
    /// The full certificate record.
    pub certificate: Certificate,
}

/// Certify a saved controller.
pub fn run(path: &std::path::Path, inputs: &CertifyInputs) -> Result<CertifyReport, CliError> {
    let file = load_controller(path)?;
    let sys = &file.system;
    let resp = &file.response;
    let n = sys.n();
    let closeness = match (inputs.delta_ref, inputs.r_ref, inputs.nominal_closeness) {
        (Some(d), Some(r), None) => {
            let states: Vec<usize> = inputs.tracking_states.clone().unwrap_or_else(|| (0..n).collect());
            if let Some(bad) = states.iter().find(|&&i| i >= n) {
                return Err(CliError::invalid("tracking-states", format!("contains {bad}, but the plant has states 0..{}", n - 1)));
            }
            let sel = Mat::from_fn(states.len(), n, |i, j| if states[i] == j { 1.0 } else { 0.0 });
            let trk: Vec<Mat> = resp.phi_xw.iter().map(|f| &sel * f * sys.h()).collect();
            NominalCloseness::Tracking { delta_ref: d, r_ref: r, phi_xw_h_tracking_l1: norms::l1(&trk) }
        }
        (None, None, Some(c)) => NominalCloseness::Given { nominal_closeness: c },
        _ => {
            return Err(CliError::Usage(
                "give either --delta-ref and --r-ref (waypoint tracking, Prop. 4.3) or --nominal-closeness".into(),
            ))
        }
    };
    let certificate = certify(&CertificateInputs {
        slope: inputs.slope,
        r0: inputs.r0,
        radius: inputs.radius,
        phi_xe_l1: resp.phi_xe_l1(),
        closeness,
    })?;
    Ok(CertifyReport {
        controller: path.display().to_string(),
        certified: certificate.verdict.is_certified(),
        certificate,
    })
}

/// Human-readable summary.
pub fn print_human(r: &CertifyReport) -> String {
    let c = &r.certificate;
    let mut s = format!("Sightline certificate (Theorem 4.1) for {}\n", r.controller);
    s.push_str(&format!(
        "  ||Phi_xe||_L1 = {:.6}, condition margin = {:.6}\n",
        c.inputs.phi_xe_l1, c.margin
    ));
    match (c.gamma, c.radius_bound) {
        (Some(g), Some(rad)) if r.certified => s.push_str(&format!(
            "  CERTIFIED: perception errors stay below gamma = {g:.6}; the state stays within {rad:.6} of the training data\n"
        )),
        _ => s.push_str("  NOT CERTIFIED: the robustness condition (9) fails for this controller and error model\n"),
    }
    s
}
