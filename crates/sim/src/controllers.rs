//! Stage 3: the four controllers of Section 5 on the waypoint-tracking plant.
//!
//! Plant: the 2-D double integrator in tracking-error form (`H = -C^T`, the controller is fed
//! `y - r`), `Q = I`, `R = I`, FIR horizon `T`, strictly proper by default.
//!
//! * **robust L1 / robust LQG**: `robust_synthesis` with the L1 / squared-H2 objective of
//!   `Z(gamma)` under the robustness and `gamma` rows (Section 4.3), `gamma` searched;
//! * **nominal L1**: minimise `||Z(eps_e)||_L1` without the robustness rows;
//! * **nominal LQG**: the Riccati LQG for sensor noise `eps_e` (state-space controller).
//!
//! `eps_e = R0` by default: the nominal designs assume the map is as accurate everywhere as on
//! its training data. Each controller gets the certificate of Theorem 4.1 for its response under
//! the error model `(S, R0, r)`. Nominal LQG is not FIR: its certificate uses the closed loop's
//! infinite-horizon norms with a proven tail bound ([`sightline_lti::closed_loop_norms`]), never
//! the response truncated at `T` (which is kept for display only). Every design carries the
//! verified status of its own solve (nominal L1: the synthesis status, not `optimal` by default).

use serde::{Deserialize, Serialize};
use sightline_lti::{Controller, StateSpaceController};
use sightline_robust::synthesis::{
    nominal_l1, nominal_lqg, robust_synthesis, ErrorModel, RobustObjective, SearchPoint,
};
use sightline_robust::Certificate;
use sightline_sls::{FirResponse, SynthesisStatus};

use crate::config::DesignSettings;
use crate::error::SimError;
use crate::error_model::{
    position_certificate, robust_problem, tracked_phi_xe_l1, ErrorModelStage,
};
use crate::two_dof::CertificateForm;
use sightline_sls::fast_fir::{ChannelStructure, FastFirController};

/// The four designs, in report order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// Robust L1 (Section 4.3, L1 objective).
    RobustL1,
    /// Robust LQG (Section 4.3, squared-H2 objective).
    RobustLqg,
    /// Nominal L1 (no robustness rows).
    NominalL1,
    /// Nominal LQG (Riccati).
    NominalLqg,
}

impl ControllerKind {
    /// All four, in report order.
    pub const ALL: [ControllerKind; 4] = [
        ControllerKind::RobustL1,
        ControllerKind::RobustLqg,
        ControllerKind::NominalL1,
        ControllerKind::NominalLqg,
    ];
    /// Human-readable label.
    pub fn label(self) -> &'static str {
        match self {
            ControllerKind::RobustL1 => "robust L1",
            ControllerKind::RobustLqg => "robust LQG",
            ControllerKind::NominalL1 => "nominal L1",
            ControllerKind::NominalLqg => "nominal LQG",
        }
    }
    /// File-name friendly key.
    pub fn key(self) -> &'static str {
        match self {
            ControllerKind::RobustL1 => "robust_l1",
            ControllerKind::RobustLqg => "robust_lqg",
            ControllerKind::NominalL1 => "nominal_l1",
            ControllerKind::NominalLqg => "nominal_lqg",
        }
    }
}

/// A runnable controller (cloned per rollout).
#[derive(Debug, Clone)]
pub enum LoopController {
    /// An SLS controller from an FIR response (fast step).
    Fir(Box<FastFirController>),
    /// A state-space controller (nominal LQG).
    StateSpace(StateSpaceController),
    /// A two-degree-of-freedom controller: `u = u_ff(k) + K(y - q_k)` (fed `y - r_k`)
    /// ([`crate::two_dof`]); the rollout starts at the plan's start state.
    TwoDof(Box<LoopController>, crate::two_dof::Feedforward),
}

impl LoopController {
    /// `u_k` from `y_k`.
    #[inline]
    pub fn step(&mut self, y: &[f64], u: &mut [f64]) {
        match self {
            LoopController::Fir(c) => c.step(y, u),
            LoopController::StateSpace(c) => c.step(y, u),
            LoopController::TwoDof(c, ff) => {
                let o = ff.plan_offset[ff.k % ff.plan_offset.len()];
                if o == [0.0, 0.0] {
                    c.step(y, u);
                } else {
                    c.step(&[y[0] - o[0], y[1] - o[1]], u);
                }
                let v = ff.u_ff[ff.k % ff.u_ff.len()];
                u[0] += v[0];
                u[1] += v[1];
                ff.k += 1;
            }
        }
    }
    /// The plan's start state of a two-degree-of-freedom controller (plant coordinates).
    pub fn plan_start(&self) -> Option<[f64; 4]> {
        match self {
            LoopController::TwoDof(_, ff) => Some(ff.start),
            _ => None,
        }
    }
    /// Zero internal state.
    pub fn reset(&mut self) {
        match self {
            LoopController::Fir(c) => c.reset(),
            LoopController::StateSpace(c) => c.reset(),
            LoopController::TwoDof(c, ff) => {
                c.reset();
                ff.k = 0;
            }
        }
    }
}

/// One designed controller with its certificate.
#[derive(Debug, Clone)]
pub struct Design {
    /// Which design.
    pub kind: ControllerKind,
    /// Serialisable record.
    pub record: DesignRecord,
    /// The controller (`None` when the synthesis produced none, e.g. infeasible).
    pub controller: Option<LoopController>,
    /// Its FIR response (truncated for LQG).
    pub response: Option<FirResponse>,
}

/// Serialisable record of a design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignRecord {
    /// Which design.
    pub kind: ControllerKind,
    /// Synthesis status (`optimal` for Riccati designs).
    pub status: SynthesisStatus,
    /// The objective value (L1 norm, squared H2 norm, or LQG cost).
    pub objective: Option<f64>,
    /// The chosen `gamma` (robust designs).
    pub gamma_searched: Option<f64>,
    /// `gamma_min` (robust designs).
    pub gamma_min: Option<f64>,
    /// Theorem 4.1 for the response.
    pub certificate: Option<Certificate>,
    /// `||[I 0] Phi_xe||_L1`, the position rows (the norm the robust program constrains and the
    /// certificate uses).
    pub phi_xe_l1: Option<f64>,
    /// The full `||Phi_xe||_L1`, velocity rows included (for comparison).
    #[serde(default)]
    pub phi_xe_full_l1: Option<f64>,
    /// Every evaluation of the `gamma` search (robust designs): `gamma`, objective, status,
    /// interior-point iterations, solver attempts, seconds.
    #[serde(default)]
    pub search: Vec<SearchPoint>,
    /// Conic solves of the robust synthesis (search, `gamma_min`, polish, diagnosis).
    #[serde(default)]
    pub solves: Option<usize>,
    /// `eps_e` assumed (nominal designs).
    pub eps_e: Option<f64>,
    /// Channel structure of the fast FIR step (FIR designs).
    pub structure: Option<ChannelStructure>,
    /// Diagnosis when no controller was produced.
    pub diagnosis: Option<String>,
    /// Synthesis wall time (seconds).
    pub seconds: f64,
    /// Which certificate form `certificate` is (`waypoint` by default).
    #[serde(default)]
    pub form: crate::two_dof::CertificateForm,
    /// The known-reference or two-degree-of-freedom `nu` and its terms (`None` for the
    /// waypoint form); `certificate.nominal_closeness` is `nu`, `certificate.radius_bound` is
    /// the certified state bound `B`.
    #[serde(default)]
    pub closeness: Option<sightline_robust::ClosenessBound>,
    /// The map-failure rule ([`crate::summary::MapFailureCheck`]): a certificate whose state
    /// bound `B` reaches an observed failure of the map is withdrawn. `None` when not applied
    /// (no certificate).
    #[serde(default)]
    pub map_failures: Option<crate::summary::MapFailureCheck>,
    /// The adversarial audit of a certified two-degree-of-freedom FIR design
    /// ([`sightline_robust::audit_plan_certificate`]: start-box corners, errors at the edge of
    /// the error model aimed at spread target steps). `None` otherwise.
    #[serde(default)]
    pub audit: Option<sightline_robust::PlanAuditReport>,
}

impl DesignRecord {
    /// The certified `gamma` (Theorem 4.1), if the certificate holds: the theorem's condition
    /// holds and no map failure was observed within its state bound.
    pub fn certified_gamma(&self) -> Option<f64> {
        if self.map_failures.as_ref().is_some_and(|m| !m.holds) {
            return None;
        }
        self.certificate.as_ref().and_then(|c| c.gamma)
    }

    /// The certified state bound `B` (`certificate.radius_bound`), if the certificate holds
    /// ([`DesignRecord::certified_gamma`]).
    pub fn certified_radius_bound(&self) -> Option<f64> {
        self.certified_gamma()?;
        self.certificate.as_ref().and_then(|c| c.radius_bound)
    }
}

fn fir(resp: &FirResponse) -> Result<(LoopController, ChannelStructure), SimError> {
    let c = FastFirController::new(resp)?;
    let s = c.structure();
    Ok((LoopController::Fir(Box::new(c)), s))
}

/// Designs one controller.
pub fn design(
    cfg: &DesignSettings,
    em: &ErrorModelStage,
    kind: ControllerKind,
    eps_e: f64,
) -> Result<Design, SimError> {
    design_form(cfg, em, kind, eps_e, &FormTask::Waypoint)
}

/// The certificate form of a run with what it needs ([`crate::two_dof`]).
#[derive(Debug, Clone)]
pub enum FormTask {
    /// The paper's waypoint form.
    Waypoint,
    /// The known reference: waypoint designs, known-reference certificates.
    Known {
        /// The loop's reference (one period).
        reference: Vec<[f64; 2]>,
        /// Start position box half-width.
        start: f64,
        /// Reference noise bound.
        noise: f64,
        /// Reference offset bound.
        offset: f64,
    },
    /// Two degrees of freedom.
    TwoDof(Box<crate::two_dof::TwoDofTask>),
}

struct Periodic<'a>(&'a [[f64; 2]]);
impl crate::pipeline::Reference for Periodic<'_> {
    fn at(&self, k: usize) -> crate::pipeline::Position {
        self.0[k % self.0.len()]
    }
    fn period(&self) -> usize {
        self.0.len()
    }
}

fn slope_training(em: &ErrorModelStage) -> Vec<Vec<f64>> {
    let d = em.safe_set.data();
    (0..d.len()).map(|i| d.state(i).to_vec()).collect()
}

/// Target steps of the two-degree-of-freedom audit ([`sightline_robust::audit_plan_certificate`]).
pub const AUDIT_TARGETS: usize = 40;
/// Relative tolerance of its violation test (rounding of the sums).
pub const AUDIT_TOLERANCE: f64 = 1e-9;

/// Replace a design's certificate by that of `form` and wrap a two-degree-of-freedom
/// controller; the robust designs of the two-degree-of-freedom form come from its own program.
fn apply_form(
    mut d: Design,
    problem: &sightline_robust::synthesis::RobustProblem,
    form: &FormTask,
    em: &ErrorModelStage,
) -> Result<Design, SimError> {
    use crate::two_dof as td;
    match form {
        FormTask::Waypoint => return Ok(d),
        FormTask::Known {
            reference,
            start,
            noise,
            offset,
        } => {
            d.record.form = CertificateForm::Known;
            d.record.certificate = None;
            d.record.closeness = None;
            // IIR designs: the known-reference nominal trajectory is computed from the FIR
            // response only (not certified otherwise).
            if let (Some(r), None) = (&d.response, d.controller.as_ref().and_then(state_space)) {
                let c = td::known_certificate_fir(
                    problem,
                    r,
                    &Periodic(reference),
                    *start,
                    *noise,
                    *offset,
                    &slope_training(em),
                )?;
                d.record.certificate = Some(c.certificate);
                d.record.closeness = Some(c.closeness);
            } else if d.controller.is_some() {
                let why = "known-reference certificate of a state-space controller not computed (FIR responses only)";
                d.record.diagnosis = Some(match d.record.diagnosis.take() {
                    Some(m) => format!("{why}; {m}"),
                    None => why.into(),
                });
            }
        }
        FormTask::TwoDof(task) => {
            d.record.form = CertificateForm::TwoDof;
            let cert = match (&d.controller, &d.response) {
                (Some(LoopController::StateSpace(c)), _) => {
                    td::two_dof_certificate_iir(problem, c, task)?
                }
                (Some(_), Some(r)) => Some(td::two_dof_certificate_fir(problem, r, task)?),
                _ => None,
            };
            d.record.audit = match (&d.controller, &d.response, &cert) {
                (Some(LoopController::Fir(_)), Some(r), Some(c)) => {
                    sightline_robust::audit_plan_certificate(
                        problem,
                        r,
                        &task.plan,
                        &task.start,
                        &task.assignment,
                        c,
                        AUDIT_TARGETS,
                        AUDIT_TOLERANCE,
                    )?
                }
                _ => None,
            };
            d.record.certificate = cert.as_ref().map(|c| c.certificate.clone());
            d.record.closeness = cert.map(|c| c.closeness);
            d.controller = d
                .controller
                .map(|c| LoopController::TwoDof(Box::new(c), td::Feedforward::of(task)));
        }
    }
    Ok(d)
}

fn state_space(c: &LoopController) -> Option<&StateSpaceController> {
    match c {
        LoopController::StateSpace(s) => Some(s),
        _ => None,
    }
}

/// [`design`] for a certificate form (the robust designs of the two-degree-of-freedom form come
/// from [`sightline_robust::reference::two_dof_synthesis`]).
pub fn design_form(
    cfg: &DesignSettings,
    em: &ErrorModelStage,
    kind: ControllerKind,
    eps_e: f64,
    form: &FormTask,
) -> Result<Design, SimError> {
    let objective = match kind {
        ControllerKind::RobustLqg => RobustObjective::H2,
        _ => RobustObjective::L1,
    };
    let problem = robust_problem(cfg, em.model, &em.task, objective)?;
    let d = match (form, kind) {
        (FormTask::TwoDof(task), ControllerKind::RobustL1 | ControllerKind::RobustLqg) => {
            two_dof_design(cfg, em, kind, &problem, task)?
        }
        _ => design_waypoint(cfg, em, kind, eps_e)?,
    };
    apply_form(d, &problem, form, em)
}

fn two_dof_design(
    cfg: &DesignSettings,
    em: &ErrorModelStage,
    kind: ControllerKind,
    problem: &sightline_robust::synthesis::RobustProblem,
    task: &crate::two_dof::TwoDofTask,
) -> Result<Design, SimError> {
    let eta = cfg.synthesis.design_margin;
    let model = if eta > 0.0 {
        ErrorModel {
            slope: em.model.slope * (1.0 + eta),
            r0: em.model.r0 * (1.0 + eta),
            radius: em.model.radius * (1.0 - eta),
        }
    } else {
        em.model
    };
    let mut design_problem = problem.clone();
    design_problem.model = model;
    let out = sightline_robust::reference::two_dof_synthesis(
        &design_problem,
        &task.plan,
        &task.start,
        &task.assignment,
    )?;
    let s = out.synthesis;
    let (controller, structure) = match &s.response {
        Some(r) => {
            let (c, st) = fir(r)?;
            (Some(c), Some(st))
        }
        None => (None, None),
    };
    Ok(Design {
        kind,
        record: DesignRecord {
            kind,
            status: s.status,
            objective: s.objective,
            gamma_searched: s.gamma,
            gamma_min: s.gamma_min,
            phi_xe_l1: s.response.as_ref().map(|r| tracked_phi_xe_l1(problem, r)),
            phi_xe_full_l1: s.response.as_ref().map(|r| r.phi_xe_l1()),
            search: s.search,
            solves: Some(s.solves),
            certificate: None,
            eps_e: None,
            structure,
            diagnosis: s.diagnosis,
            seconds: s.seconds,
            form: CertificateForm::TwoDof,
            closeness: None,
            map_failures: None,
            audit: None,
        },
        controller,
        response: s.response,
    })
}

fn design_waypoint(
    cfg: &DesignSettings,
    em: &ErrorModelStage,
    kind: ControllerKind,
    eps_e: f64,
) -> Result<Design, SimError> {
    let objective = match kind {
        ControllerKind::RobustLqg => RobustObjective::H2,
        _ => RobustObjective::L1,
    };
    let problem = robust_problem(cfg, em.model, &em.task, objective)?;
    match kind {
        ControllerKind::RobustL1 | ControllerKind::RobustLqg => {
            // The robust program imposes its robustness row with a margin
            // (`SearchSettings::condition_margin`), so the honest model is used by default;
            // `design_margin > 0` optionally designs for a pessimistic model. The certificate
            // always uses the honest model and the position rows of `Phi_xe`.
            let eta = cfg.synthesis.design_margin;
            let model = if eta > 0.0 {
                ErrorModel {
                    slope: em.model.slope * (1.0 + eta),
                    r0: em.model.r0 * (1.0 + eta),
                    radius: em.model.radius * (1.0 - eta),
                }
            } else {
                em.model
            };
            // The search is capped at the robust crate's gamma_cap (RobustProblem::gamma_cap).
            let design_problem = robust_problem(cfg, model, &em.task, objective)?;
            let mut s = robust_synthesis(&design_problem)?;
            if let Some(r) = &s.response {
                s.certificate = Some(position_certificate(&problem, r)?);
            }
            let (controller, structure) = match &s.response {
                Some(r) => {
                    let (c, st) = fir(r)?;
                    (Some(c), Some(st))
                }
                None => (None, None),
            };
            Ok(Design {
                kind,
                record: DesignRecord {
                    kind,
                    status: s.status,
                    objective: s.objective,
                    gamma_searched: s.gamma,
                    gamma_min: s.gamma_min,
                    phi_xe_l1: s.response.as_ref().map(|r| tracked_phi_xe_l1(&problem, r)),
                    phi_xe_full_l1: s.norms.map(|n| n.phi_xe_l1),
                    search: s.search,
                    solves: Some(s.solves),
                    certificate: s.certificate,
                    eps_e: None,
                    structure,
                    diagnosis: s.diagnosis,
                    seconds: s.seconds,
                    form: CertificateForm::Waypoint,
                    closeness: None,
                    map_failures: None,
                    audit: None,
                },
                controller,
                response: s.response,
            })
        }
        ControllerKind::NominalL1 | ControllerKind::NominalLqg => {
            let d = if kind == ControllerKind::NominalL1 {
                nominal_l1(&problem, eps_e)?
            } else {
                nominal_lqg(&problem, eps_e)?
            };
            let (controller, structure) = match (&d.state_space, &d.response) {
                (Some(c), _) => (Some(LoopController::StateSpace(c.clone())), None),
                (None, Some(r)) => {
                    let (c, st) = fir(r)?;
                    (Some(c), Some(st))
                }
                (None, None) => (None, None),
            };
            // The certificate's norms: FIR norms of the L1 response, proven infinite-horizon
            // upper bounds for LQG (its truncated response is for display only).
            let norms = d.certificate_norms(&problem);
            let full_l1 = match (&d.infinite_norms, &d.response) {
                (Some(n), _) => Some(n.phi_xe.upper),
                (None, Some(r)) => Some(r.phi_xe_l1()),
                _ => None,
            };
            let mut diagnosis = d.diagnosis.clone();
            if d.regularization > 0.0 {
                let tail = match &d.infinite_norms {
                    Some(n) => format!(
                        "certified with infinite-horizon norms summed to N = {} (proven tail bound {:.1e}; the response kept for display is truncated at T with last-tap entries up to {:.3e})",
                        n.horizon,
                        n.phi_xe_tracked.tail_bound.max(n.phi_xw_h_tracked.tail_bound),
                        d.truncation_tail
                    ),
                    None => String::new(),
                };
                let reg = format!(
                    "Kalman process noise regularised by {:.3e} I (H = -C^T does not excite the velocities); {tail}",
                    d.regularization
                );
                diagnosis = Some(match diagnosis {
                    Some(m) => format!("{reg}; {m}"),
                    None => reg,
                });
            }
            Ok(Design {
                kind,
                record: DesignRecord {
                    kind,
                    status: d.status,
                    objective: d.objective.is_finite().then_some(d.objective),
                    gamma_searched: None,
                    gamma_min: None,
                    phi_xe_l1: norms.map(|n| n.phi_xe_l1),
                    phi_xe_full_l1: full_l1,
                    search: Vec::new(),
                    solves: None,
                    certificate: d.certificate.clone(),
                    eps_e: Some(eps_e),
                    structure,
                    diagnosis,
                    seconds: d.seconds,
                    form: CertificateForm::Waypoint,
                    closeness: None,
                    map_failures: None,
                    audit: None,
                },
                controller,
                response: d.response,
            })
        }
    }
}

/// Designs all four (in [`ControllerKind::ALL`] order, in parallel on the current rayon pool;
/// each synthesis is itself thread-count independent); `progress` is called after each.
pub fn design_all(
    cfg: &DesignSettings,
    em: &ErrorModelStage,
    progress: &(dyn Fn(ControllerKind) + Sync),
) -> Result<Vec<Design>, SimError> {
    design_all_form(cfg, em, &FormTask::Waypoint, progress)
}

/// [`design_all`] for a certificate form ([`design_form`]).
pub fn design_all_form(
    cfg: &DesignSettings,
    em: &ErrorModelStage,
    form: &FormTask,
    progress: &(dyn Fn(ControllerKind) + Sync),
) -> Result<Vec<Design>, SimError> {
    let eps_e = cfg.synthesis.nominal_eps_e.unwrap_or(em.model.r0);
    if cfg.synthesis.fixed_bound.is_none() && !(eps_e.is_finite() && eps_e > 0.0) {
        return Err(SimError::Stage {
            stage: "synthesis",
            message: format!(
                "the nominal designs need eps_e > 0 but R0 = {eps_e} (the map fits its training \
                 data exactly); set synthesis.nominal_eps_e"
            ),
        });
    }
    use rayon::prelude::*;
    ControllerKind::ALL
        .par_iter()
        .map(|&kind| {
            let d = match (&cfg.synthesis.fixed_bound, cfg.synthesis.fixed_alpha) {
                (Some(_), _) => crate::fixed_bound::design(cfg, em, kind),
                (None, Some(alpha))
                    if matches!(kind, ControllerKind::RobustL1 | ControllerKind::RobustLqg) =>
                {
                    crate::figure3::alpha::design(cfg, em, kind, alpha, eps_e)
                }
                _ => design_form(cfg, em, kind, eps_e, form),
            };
            progress(kind);
            d
        })
        .collect()
}
