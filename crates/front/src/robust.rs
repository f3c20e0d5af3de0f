//! `sightline synth` with a `[robust]` table: the robust waypoint program of Section 4.3.

use crate::config::{Config, ObjectiveName};
use crate::CliError;
use serde::{Deserialize, Serialize};
use sightline_robust::synthesis::{
    robust_synthesis, ErrorModel, RobustNorms, RobustObjective, RobustProblem, RobustSynthesis,
    SearchPoint, SearchSettings, WaypointTask,
};
use sightline_robust::Certificate;
use sightline_sls::SynthesisStatus;

/// The `--json` object of a robust synthesis.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RobustReport {
    /// Where the problem came from.
    pub source: String,
    /// Status of the chosen solve, or `infeasible`.
    pub status: SynthesisStatus,
    /// `"l1"` (robust L1) or `"h2"` (robust LQG, squared H2 norm).
    pub objective_kind: ObjectiveName,
    /// The chosen `gamma`.
    pub gamma: Option<f64>,
    /// The smallest feasible `gamma`.
    pub gamma_min: Option<f64>,
    /// Objective at the chosen `gamma` (L1 norm, or squared H2 norm).
    pub objective: Option<f64>,
    /// FIR horizon.
    pub horizon: usize,
    /// Controller feedthrough.
    pub feedthrough: bool,
    /// `phi_xe_l1` and `phi_xw_h_tracking_l1`.
    pub norms: Option<RobustNorms>,
    /// Theorem 4.1 for the chosen controller.
    pub certificate: Option<Certificate>,
    /// Every evaluated `(gamma, objective, status)`.
    pub search: Vec<SearchPoint>,
    /// Largest violation of the two rows by the returned response (recomputed).
    pub constraint_violation: Option<f64>,
    /// Wall time of the whole synthesis, search included (seconds).
    pub solve_seconds: f64,
    /// Number of conic solves.
    pub solves: usize,
    /// What to change when infeasible.
    pub diagnosis: Option<String>,
    /// The specification the certificate is computed for (error model, task, tracked states);
    /// `reduce`, `certify` and `audit` reuse it from a saved file.
    #[serde(default)]
    pub certificate_spec: Option<sightline_robust::CertificateSpec>,
    /// `[robust] reference`: the certificate form (`waypoint` unless set).
    #[serde(
        default,
        skip_serializing_if = "crate::config::ReferenceForm::is_waypoint"
    )]
    pub reference_form: crate::config::ReferenceForm,
    /// The known-reference or two-degree-of-freedom certificate of the chosen response
    /// (`certificate` is then the same theorem with `nu` as the nominal closeness).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_certificate: Option<sightline_robust::ReferenceCertificate>,
    /// The reference or plan file read.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_file: Option<String>,
}

/// The robust problem of a config (which must have a `[robust]` table).
pub fn robust_problem(cfg: &Config) -> Result<RobustProblem, CliError> {
    let rb = cfg
        .robust
        .as_ref()
        .ok_or_else(|| CliError::invalid("robust", "missing [robust] table"))?;
    Ok(RobustProblem {
        system: cfg.system.clone(),
        q_sqrt: cfg.q_sqrt.clone(),
        r_sqrt: cfg.r_sqrt.clone(),
        horizon: cfg.synthesis.horizon,
        feedthrough: cfg.synthesis.feedthrough,
        objective: match cfg.synthesis.objective {
            ObjectiveName::L1 => RobustObjective::L1,
            ObjectiveName::H2 => RobustObjective::H2,
        },
        model: ErrorModel {
            slope: rb.slope,
            r0: rb.r0,
            radius: rb.radius,
        },
        task: WaypointTask {
            delta_ref: rb.delta_ref,
            r_ref: rb.r_ref,
            tracking_states: rb.tracking_states.clone(),
        },
        search: SearchSettings {
            gamma_max: rb.gamma_max,
            ..Default::default()
        },
        solver: cfg.solver.clone(),
    })
}

/// Run the robust synthesis of `cfg`'s `[robust]` table (Section 4.3: the `gamma` search,
/// the certificate of Theorem 4.1 for the chosen controller), with its report.
///
/// # Errors
///
/// [`CliError::Invalid`] without a `[robust]` table, [`CliError::Robust`] for invalid problem
/// data. Infeasibility is the report's `status` with a `diagnosis`, not an error.
///
/// # Examples
///
/// ```no_run
/// use sightline_front::{config::Config, presets, robust, Verdict};
///
/// let text = presets::preset("paper-waypoint-robust")?;
/// let cfg = Config::from_toml(text, "preset paper-waypoint-robust")?;
/// let (r, report) = robust::run(&cfg)?;
/// assert_eq!(Verdict::of_status(r.status), Verdict::Ok);
/// assert!(report.gamma.unwrap() >= report.gamma_min.unwrap());
/// # Ok::<(), sightline_front::Error>(())
/// ```
pub fn run(cfg: &Config) -> Result<(RobustSynthesis, RobustReport), CliError> {
    let p = robust_problem(cfg)?;
    // The reference file is read and checked before any solve.
    let data = crate::reference::load(cfg)?;
    let (mut r, reference_certificate) = match &data {
        None => (robust_synthesis(&p)?, None),
        Some(d) if d.form == crate::config::ReferenceForm::TwoDof => {
            crate::reference::synthesize_two_dof(cfg, &p, d)?
        }
        Some(d) => {
            let r = robust_synthesis(&p)?;
            let c = match &r.response {
                Some(resp) => Some(crate::reference::certify_known(cfg, &p, resp, d)?),
                None => None,
            };
            (r, c)
        }
    };
    let mut spec = p.certificate_spec();
    if let Some(c) = &reference_certificate {
        // The theorem with the form's nu: what certify, audit and reduce recompute from a file.
        r.certificate = Some(c.certificate.clone());
        spec.closeness = sightline_robust::ClosenessSpec::Given {
            nominal_closeness: c.closeness.nu,
        };
    }
    let rep = RobustReport {
        source: cfg.source.clone(),
        status: r.status,
        objective_kind: cfg.synthesis.objective,
        gamma: r.gamma,
        gamma_min: r.gamma_min,
        objective: r.objective,
        horizon: cfg.synthesis.horizon,
        feedthrough: cfg.synthesis.feedthrough,
        norms: r.norms,
        certificate: r.certificate.clone(),
        search: r.search.clone(),
        constraint_violation: r.constraint_violation,
        solve_seconds: r.seconds,
        solves: r.solves,
        diagnosis: r.diagnosis.clone(),
        certificate_spec: Some(spec),
        reference_form: cfg
            .robust
            .as_ref()
            .map(|rb| rb.reference)
            .unwrap_or_default(),
        reference_certificate,
        reference_file: data.map(|d| d.path),
    };
    Ok((r, rep))
}

/// Human-readable summary.
pub fn print_human(r: &RobustReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let conv = if r.feedthrough {
        "with feedthrough"
    } else {
        "strictly proper"
    };
    let kind = match r.objective_kind {
        ObjectiveName::L1 => "robust L1",
        ObjectiveName::H2 => "robust LQG (squared H2)",
    };
    let _ = writeln!(s, "Sightline robust synthesis: {}", r.source);
    let _ = writeln!(s, "  {kind}, horizon T = {}, controller {conv}", r.horizon);
    let _ = writeln!(s, "status: {}", r.status);
    if let Some(g) = r.gamma_min {
        let _ = writeln!(s, "  gamma_min                 {g:.8}");
    }
    if let (Some(g), Some(o)) = (r.gamma, r.objective) {
        let _ = writeln!(s, "  gamma                     {g:.8}");
        let _ = writeln!(s, "  objective                 {o:.8}");
    }
    if let Some(n) = &r.norms {
        let _ = writeln!(s, "  ||Phi_xe||_L1             {:.8}", n.phi_xe_l1);
        let _ = writeln!(
            s,
            "  ||[I 0] Phi_xw H||_L1     {:.8}",
            n.phi_xw_h_tracking_l1
        );
    }
    if let Some(c) = &r.certificate {
        match (c.verdict.is_certified(), c.gamma, c.radius_bound) {
            (true, Some(g), Some(rad)) => {
                let _ = writeln!(
                    s,
                    "  certificate: CERTIFIED (Theorem 4.1): ||e|| <= {g:.6} and the state stays within {rad:.6} of the training data"
                );
            }
            _ => {
                let _ = writeln!(s, "  certificate: robustness condition FAILS");
            }
        }
    }
    let _ = writeln!(
        s,
        "  search: {} evaluations of gamma, {} conic solves, {:.3} s",
        r.search.len(),
        r.solves,
        r.solve_seconds
    );
    if let Some(d) = &r.diagnosis {
        let _ = writeln!(s, "diagnosis: {d}");
    }
    s
}
