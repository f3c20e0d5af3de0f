//! The FIR designs of a run with the known-reference or two-degree-of-freedom certificate, as
//! controller files (`design_<key>.json`, the `sightline-controller` format that `synth --save`
//! writes: `format_version` 1, or 3 with the feedforward plan), so that `sightline certify` and
//! `sightline audit` check the very design the rollouts ran. The stored specification
//! (`synthesis.certificate_spec`) is the error model with the form's `nu` as a given nominal
//! closeness; `synthesis.design` is the design record.
//!
//! The plant stored is the synthesis plant (tracking-error form, velocities scaled by
//! `synthesis.velocity_scale`); the plan's states are in the same coordinates, its inputs in
//! the plant's.

use serde::Serialize;
use sightline_lti::StateSpace;
use sightline_robust::{CertificateSpec, ClosenessSpec};
use sightline_sls::FirResponse;

use crate::controllers::{Design, LoopController};
use crate::error::SimError;
use crate::two_dof::TwoDofTask;

/// The index conventions stored in the file (as `synth --save`).
pub const CONVENTIONS: &str = "taps t = 0..=T are coefficients of z^-t; x_k = sum_{t>=1} phi_xw[t] H w_{k-t} + phi_xe[t] e_{k-t}; u_k = sum_{t>=0} phi_uw[t] H w_{k-t} + phi_ue[t] e_{k-t}; phi_ue[0] = D (feedthrough), all other tap-0 entries zero; matrices are arrays of rows; state_space matrices are {rows, cols, entries: [[row, col, value], ...]} zero-based; controller state = [beta_k..beta_{k-T+1}, y_{k-1}..y_{k-T}]";

#[derive(Serialize)]
struct Feedforward<'a> {
    u_ff: Vec<Vec<f64>>,
    q: Vec<Vec<f64>>,
    period: Option<usize>,
    x_start: &'a [f64],
}

#[derive(Serialize)]
struct File<'a> {
    format: &'static str,
    format_version: u32,
    #[serde(skip_serializing_if = "Option::is_none")]
    kind: Option<&'static str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    feedforward: Option<Feedforward<'a>>,
    conventions: &'static str,
    system: &'a StateSpace,
    response: &'a FirResponse,
    state_space: sightline_sls::realize::SparseStateSpace,
    synthesis: serde_json::Value,
}

/// The controller file of `design` (`None` unless it is an FIR design with a certificate record
/// of the known or two-degree-of-freedom form).
pub fn design_file(
    system: &StateSpace,
    design: &Design,
    plan: Option<&TwoDofTask>,
) -> Result<Option<(String, Vec<u8>)>, SimError> {
    let (Some(resp), Some(cl)) = (&design.response, &design.record.closeness) else {
        return Ok(None);
    };
    let fir = match &design.controller {
        Some(LoopController::Fir(_)) => true,
        Some(LoopController::TwoDof(inner, _)) => matches!(**inner, LoopController::Fir(_)),
        _ => false,
    };
    let Some(cert) = design.record.certificate.as_ref().filter(|_| fir) else {
        return Ok(None);
    };
    let spec = CertificateSpec {
        slope: cert.inputs.slope,
        r0: cert.inputs.r0,
        radius: cert.inputs.radius,
        closeness: ClosenessSpec::Given {
            nominal_closeness: cl.nu,
        },
        tracking_states: Some(vec![0, 2]),
    };
    let feedforward = plan.map(|t| Feedforward {
        u_ff: t.u_ff.iter().map(|u| u.to_vec()).collect(),
        q: t.plan.states.iter().map(|x| vec![x[0], x[2]]).collect(),
        period: Some(t.plan.states.len()),
        x_start: &t.plan.states[0],
    });
    let file = File {
        format: "sightline-controller",
        format_version: if feedforward.is_some() { 3 } else { 1 },
        kind: feedforward.as_ref().map(|_| "fir"),
        feedforward,
        conventions: CONVENTIONS,
        system,
        response: resp,
        state_space: sightline_sls::realize::realize(resp),
        synthesis: serde_json::json!({
            "certificate_spec": spec,
            "design": design.record,
        }),
    };
    let bytes = serde_json::to_vec(&file).map_err(|source| SimError::Json {
        what: "design file",
        source,
    })?;
    Ok(Some((format!("design_{}.json", design.kind.key()), bytes)))
}
