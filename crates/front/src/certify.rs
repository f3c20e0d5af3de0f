//! `sightline certify`: Theorem 4.1 for a saved controller and an error model.

use crate::ss_file::{certify_state_space, load_any, AnyController, SpecSource};
use crate::CliError;
use serde::{Deserialize, Serialize};
use sightline_lti::infinite_horizon::InfiniteHorizonNorms;
use sightline_robust::{certify_response, Certificate, CertificateSpec};

/// `--json` output of `certify`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CertifyReport {
    /// The controller file.
    pub controller: String,
    /// `true` when Theorem 4.1's condition holds.
    pub certified: bool,
    /// The specification certified against (error model, closeness, tracked states).
    pub spec: CertificateSpec,
    /// `"given"` (flags or `--config`) or `"stored_in_file"` (no model flags: the file's own
    /// record of the specification it was designed for; the certificate is still recomputed).
    pub spec_source: SpecSource,
    /// The full certificate record.
    pub certificate: Certificate,
    /// For a state-space controller file: the infinite-horizon norms (with their proven tail
    /// bounds) the certificate was computed from; `null` for an FIR file (exact finite sums).
    #[serde(default)]
    pub infinite_horizon: Option<InfiniteHorizonNorms>,
}

/// Certify a saved controller (validated first: a file that fails validation is an error of
/// kind [`crate::ErrorKind::BadInput`], never a certificate) against `spec`, or, when `None`,
/// against the specification stored in the file.
///
/// # Errors
///
/// An unreadable or invalid controller file; `spec` is `None` and the file stores no
/// specification; an invalid specification. "Not certified" is `certified = false` in the
/// report, not an error.
///
/// # Examples
///
/// ```
/// use sightline_front::spec::{certificate_spec, ModelArgs};
/// use sightline_front::{certify, config::Config, presets, synth};
///
/// let mut cfg = Config::from_toml(presets::preset("paper-waypoint")?, "preset paper-waypoint")?;
/// cfg.synthesis.horizon = 20;
/// let (s, report) = synth::run_nominal(&cfg)?;
/// let dir = tempfile::tempdir().unwrap();
/// let path = dir.path().join("k.json");
/// let summary = serde_json::to_value(&report).unwrap();
/// synth::save_controller(&path, &cfg.system, s.response.as_ref().unwrap(), summary)?;
/// let model = ModelArgs {
///     slope: Some(0.01),
///     r0: Some(0.01),
///     radius: Some(1.0),
///     ..Default::default()
/// };
/// let spec = certificate_spec(None, &model, Some(0.05))?;
/// let rep = certify::run(&path, Some(spec))?;
/// // Theorem 4.1 uses ||Phi_xe||_L1 of the saved response (the synthesis reported the same).
/// let l1 = report.norms.unwrap().phi_xe_l1;
/// assert!((rep.certificate.inputs.phi_xe_l1 - l1).abs() <= 1e-9 * l1);
/// assert_eq!(rep.certified, rep.certificate.verdict.is_certified());
/// # Ok::<(), sightline_front::Error>(())
/// ```
pub fn run(
    path: &std::path::Path,
    spec: Option<CertificateSpec>,
) -> Result<CertifyReport, CliError> {
    let any = load_any(path)?;
    let (spec, spec_source) = any.spec_or_stored(spec)?;
    let spec = &spec;
    let (certificate, infinite_horizon) = match any {
        AnyController::Fir(file) => (certify_response(&file.system, &file.response, spec)?, None),
        AnyController::StateSpace(file) => {
            let (c, n) = certify_state_space(&file.system, &file.controller, spec)?;
            (c, Some(n))
        }
    };
    Ok(CertifyReport {
        controller: path.display().to_string(),
        certified: certificate.verdict.is_certified(),
        spec: spec.clone(),
        spec_source,
        certificate,
        infinite_horizon,
    })
}

/// Human-readable summary.
pub fn print_human(r: &CertifyReport) -> String {
    let c = &r.certificate;
    let mut s = format!("Sightline certificate (Theorem 4.1) for {}\n", r.controller);
    if r.spec_source == SpecSource::StoredInFile {
        s.push_str("  error model and task: the ones stored in the controller file (no model flags given)\n");
    }
    let rows = match &r.spec.tracking_states {
        Some(ts) => format!(" (tracked states {ts:?})"),
        None => String::new(),
    };
    s.push_str(&format!(
        "  ||[I 0] Phi_xe||_L1 = {:.6}{rows}, condition margin = {:.6}\n",
        c.inputs.phi_xe_l1, c.margin
    ));
    if let Some(n) = &r.infinite_horizon {
        s.push_str(&format!(
            "  state-space controller: infinite-horizon norms, taps summed to N = {} plus a proven tail bound ({:.1e}); closed-loop spectral radius {:.6}\n",
            n.horizon, n.phi_xe_tracked.tail_bound, n.spectral_radius
        ));
    }
    match (c.gamma, c.radius_bound) {
        (Some(g), Some(rad)) if r.certified => s.push_str(&format!(
            "  CERTIFIED under the error model (S = {}, R0 = {}, r = {}): perception errors stay below gamma = {g:.6}; the state stays within {rad:.6} of the training data\n",
            r.spec.slope, r.spec.r0, r.spec.radius
        )),
        _ => s.push_str("  NOT CERTIFIED: the robustness condition (9) fails for this controller and error model\n"),
    }
    s
}
