//! `sightline audit`: an adversarial search against the certificate of a saved controller
//! (library: `sightline_robust::audit`).

use crate::ss_file::{certify_state_space, load_any, AnyController};
use crate::{CliError, Verdict};
use sightline_lti::response::closed_loop_responses;
use sightline_robust::{audit, audit_taps, AuditReport, AuditSettings, CertificateSpec};

/// Default steps per sequence for a state-space controller: `2 min(N, 200) + 1`, with `N` the
/// horizon of its infinite-horizon norms (an FIR controller uses `2 T + 1`).
pub fn default_state_space_steps(norm_horizon: usize) -> usize {
    2 * norm_horizon.clamp(1, 200) + 1
}

/// Audit a saved controller (validated first) against `spec`, or, when `None`, against the
/// specification stored in the file: an adversarial search for disturbance and error
/// sequences inside Theorem 4.1's assumptions; [`verdict`] says whether one broke the bound.
///
/// # Errors
///
/// As [`crate::certify::run`].
///
/// # Examples
///
/// ```no_run
/// use sightline_front::{audit, Verdict};
///
/// let rep = audit::run("robust_l1.json".as_ref(), None, &Default::default())?;
/// assert_eq!(audit::verdict(&rep), Verdict::Ok);
/// # Ok::<(), sightline_front::Error>(())
/// ```
pub fn run(
    path: &std::path::Path,
    spec: Option<CertificateSpec>,
    settings: &AuditSettings,
) -> Result<AuditReport, CliError> {
    let any = load_any(path)?;
    let (spec, _) = any.spec_or_stored(spec)?;
    // A given nominal closeness (the known-reference and two-degree-of-freedom files store
    // their nu so) is audited with w = 0 and offsets up to nu (`sightline_robust::audit`).
    let spec = &spec;
    match any {
        AnyController::Fir(file) => Ok(audit(&file.system, &file.response, spec, settings)?),
        AnyController::StateSpace(file) => {
            // The certificate from the infinite-horizon norms; the simulation is the state-space
            // loop itself: from rest, convolving with its taps 1..steps-1 is exact.
            let (certificate, norms) = certify_state_space(&file.system, &file.controller, spec)?;
            let steps = settings
                .steps
                .unwrap_or_else(|| default_state_space_steps(norms.horizon));
            let taps = closed_loop_responses(&file.system, &file.controller, steps.max(2) - 1)?;
            let settings = AuditSettings {
                steps: Some(steps),
                ..settings.clone()
            };
            Ok(audit_taps(
                &file.system,
                &taps.phi_xw,
                &taps.phi_xe,
                certificate,
                spec,
                &settings,
            )?)
        }
    }
}

/// A negative control of the audit: the certificate is computed with `certificate_slope` in
/// place of the specification's slope `S`, while the adversary plays errors of the
/// specification's slope (among them the slope-`S` error functions of `linear_feedback`). With
/// `certificate_slope < S` the certificate is wrong, and an audit that works must report a
/// violation (exit code 6); with `certificate_slope = S` this is [`run`].
pub fn run_with_certificate_slope(
    path: &std::path::Path,
    spec: Option<CertificateSpec>,
    settings: &AuditSettings,
    certificate_slope: f64,
) -> Result<AuditReport, CliError> {
    if !(certificate_slope.is_finite() && certificate_slope >= 0.0) {
        return Err(CliError::invalid(
            "--certificate-slope",
            format!("{certificate_slope}: expected a finite slope >= 0"),
        ));
    }
    let any = load_any(path)?;
    let (spec, _) = any.spec_or_stored(spec)?;
    let claimed = CertificateSpec {
        slope: certificate_slope,
        ..spec.clone()
    };
    match any {
        AnyController::Fir(file) => {
            let r = &file.response;
            let certificate = sightline_robust::certify_response(&file.system, r, &claimed)?;
            // The FIR loop has taps 1..=T; later taps are zero, so padding with zeros to the
            // `2 T + 1` steps of the default audit is exact.
            let steps = settings.steps.unwrap_or(2 * r.horizon + 1);
            let pad = |taps: &[sightline_lti::Mat]| -> Vec<sightline_lti::Mat> {
                let (m, n) = taps[0].shape();
                let mut v = taps.to_vec();
                v.resize(steps.max(taps.len()), sightline_lti::Mat::zeros(m, n));
                v
            };
            let settings = AuditSettings {
                steps: Some(steps),
                ..settings.clone()
            };
            Ok(audit_taps(
                &file.system,
                &pad(&r.phi_xw),
                &pad(&r.phi_xe),
                certificate,
                &spec,
                &settings,
            )?)
        }
        AnyController::StateSpace(file) => {
            let (_, norms) = certify_state_space(&file.system, &file.controller, &spec)?;
            let certificate = sightline_robust::certify_norms(
                &claimed,
                &sightline_robust::RobustNorms {
                    phi_xe_l1: norms.phi_xe_tracked.upper,
                    phi_xw_h_tracking_l1: norms.phi_xw_h_tracked.upper,
                },
            )?;
            let steps = settings
                .steps
                .unwrap_or_else(|| default_state_space_steps(norms.horizon));
            let taps = closed_loop_responses(&file.system, &file.controller, steps.max(2) - 1)?;
            let settings = AuditSettings {
                steps: Some(steps),
                ..settings.clone()
            };
            Ok(audit_taps(
                &file.system,
                &taps.phi_xw,
                &taps.phi_xe,
                certificate,
                &spec,
                &settings,
            )?)
        }
    }
}

/// The verdict of an audit: [`Verdict::Violation`] when it found a sequence that breaks a
/// certified bound (a bug in the certificate), [`Verdict::Ok`] otherwise.
pub fn verdict(r: &AuditReport) -> Verdict {
    if r.violation {
        Verdict::Violation
    } else {
        Verdict::Ok
    }
}

/// Human-readable summary.
pub fn print_human(path: &std::path::Path, r: &AuditReport) -> String {
    use std::fmt::Write;
    let f = |v: Option<f64>| v.map_or_else(|| "n/a".to_string(), |x| format!("{x:.6}"));
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Sightline audit of {} ({} steps per sequence)",
        path.display(),
        r.steps
    );
    let _ = writeln!(
        s,
        "  certificate: {} (gamma = {}, bound on the distance to the training data = {})",
        if r.certified {
            "CERTIFIED"
        } else {
            "not certified"
        },
        f(r.gamma),
        f(r.bound)
    );
    let _ = writeln!(
        s,
        "  {:<16} {:>12} {:>12} {:>8} {:>11}",
        "method", "worst found", "|e|/gamma", "escaped", "sequences"
    );
    for m in &r.methods {
        let _ = writeln!(
            s,
            "  {:<16} {:>12.6} {:>12} {:>8} {:>11}",
            m.name,
            m.worst_found,
            f(m.worst_error_ratio),
            if m.escaped { "yes" } else { "no" },
            m.evaluations
        );
    }
    match (r.bound, r.violation) {
        (Some(b), false) => {
            let _ = writeln!(
                s,
                "  no violation: worst found {:.6} <= bound {b:.6} (worst_found / bound = {:.3})",
                r.worst_found,
                r.worst_found / b
            );
        }
        (Some(b), true) => {
            let _ = writeln!(
                s,
                "  VIOLATION: worst found {:.6} > bound {b:.6} or |e| above gamma: the certificate is wrong (please report it)",
                r.worst_found
            );
        }
        (None, _) => {
            let _ = writeln!(
                s,
                "  no certificate to test; the search {} the radius r",
                if r.escaped { "left" } else { "did not leave" }
            );
        }
    }
    s
}
