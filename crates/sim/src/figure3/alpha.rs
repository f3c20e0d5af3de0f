//! The robust designs of the paper's appendix: the nominal objective with a fixed bound
//! `||[I 0] Phi_xe||_L1 <= alpha` instead of the data-derived robustness row.
//!
//! On the waypoint plant of [`crate::error_model::waypoint_plant_with`] (the one the
//! data-derived designs use, `Q = I`, `R = I`, FIR taps `Phi(t)` the coefficients of `z^-t`,
//! strictly proper unless `synthesis.feedthrough`), with `Z(eps) = diag(Q^1/2, R^1/2) Phi
//! diag(Delta_ref H, eps I)` the nominal designs' weighted response (`eps = eps_e`, `R0` by
//! default):
//!
//! ```text
//! robust L1 (alpha):   min ||Z(eps_e)||_L1      s.t. ||[I 0] Phi_xe||_L1 <= alpha
//! robust LQG (alpha):  min ||Z(eps_e)||_H2^2    s.t. ||[I 0] Phi_xe||_L1 <= alpha
//! ```
//!
//! The norm is the `l_inf -> l_inf` induced norm of the appendix (largest row sum of the
//! stacked taps) on the position rows `[I 0]`, the norm of Theorem 4.1's robustness row, so
//! `alpha` compares directly with `1 / S` (a design with `alpha >= 1 / S` cannot be certified:
//! its loop gain `S ||Phi_xe||` is at least 1 once the bound binds). `alpha` below
//! [`alpha_min`], the smallest achievable `||[I 0] Phi_xe||_L1` (an LP on the plant only), is
//! infeasible. Every design still gets its Theorem 4.1 certificate under the data-derived error
//! model, and the constraint is recomputed from the returned taps
//! ([`sightline_robust::synthesis::RobustProblem::norms`]), independently of the solver.

use sightline_lti::Mat;
use sightline_robust::synthesis::{RobustObjective, RobustProblem};
use sightline_sls::problem::{Block, NormConstraint, Objective, SynthesisProblem};
use sightline_sls::{synthesize, SynthesisStatus};

use crate::config::DesignSettings;
use crate::controllers::{ControllerKind, Design, DesignRecord, LoopController};
use crate::error::SimError;
use crate::error_model::{
    position_certificate, robust_problem, solver_settings, waypoint_plant_with, ErrorModelStage,
};
use crate::fir::FastFirController;

/// Relative tolerance of the recomputed bound (`lhs <= alpha (1 + ALPHA_TOL)`).
pub const ALPHA_TOL: f64 = 1e-6;

/// The block `[I 0] Phi_xe` of the waypoint plant (positions `[0, 2]` of the 4 states).
pub fn position_phi_xe() -> Block {
    let (n, m, p) = (4usize, 2usize, 2usize);
    let mut left = Mat::zeros(2, n + m);
    left[(0, 0)] = 1.0;
    left[(1, 2)] = 1.0;
    let mut right = Mat::zeros(n + p, p);
    right[(n, 0)] = 1.0;
    right[(n + 1, 1)] = 1.0;
    Block::new("[I 0] phi_xe", left, right)
}

/// The smallest achievable `||[I 0] Phi_xe||_L1` of the plant of `cfg` (the LP `min ||[I 0]
/// Phi_xe||_L1` over the achievable FIR responses, no other constraint), recomputed from the
/// minimiser's taps. `Err` when the LP does not end optimal.
pub fn alpha_min(cfg: &DesignSettings) -> Result<f64, SimError> {
    let system = waypoint_plant_with(
        cfg.dt,
        cfg.synthesis.velocity_scale,
        cfg.input_scaling.to_lti(),
    )?;
    let sp = SynthesisProblem::new(
        system,
        cfg.synthesis.horizon,
        cfg.synthesis.feedthrough,
        Objective::L1(position_phi_xe()),
        vec![],
    )?;
    let s = crate::fixed_bound::synthesize_once(&sp, &solver_settings(cfg))?;
    match (&s.response, s.status) {
        (Some(r), SynthesisStatus::Optimal) => Ok(position_rows_l1(r)),
        _ => Err(SimError::Stage {
            stage: "synthesis",
            message: format!(
                "the LP for the smallest ||[I 0] Phi_xe||_L1 ended {} ({})",
                s.status,
                s.diagnosis.unwrap_or_default()
            ),
        }),
    }
}

/// `||[I 0] Phi_xe||_L1` from the taps: the largest over the position rows `i in {0, 2}` of
/// `sum_t sum_j |Phi_xe(t)_ij|` (written out here rather than through the synthesis layer).
pub fn position_rows_l1(r: &sightline_sls::FirResponse) -> f64 {
    let mut rows = [0.0f64; 2];
    for t in 0..=r.horizon {
        let tap = r.full_tap(t);
        for (k, &i) in [0usize, 2].iter().enumerate() {
            for j in 0..2 {
                rows[k] += tap[(i, 4 + j)].abs();
            }
        }
    }
    rows[0].max(rows[1])
}

/// The synthesis problem of a fixed-`alpha` robust design (`kind` robust L1 or robust LQG)
/// on the plant, weights and task of `rp` (the data-derived program's).
pub fn problem_of(
    rp: &RobustProblem,
    kind: ControllerKind,
    alpha: f64,
    eps_e: f64,
) -> Result<SynthesisProblem, SimError> {
    let z = rp.weighted(eps_e);
    let objective = match kind {
        ControllerKind::RobustLqg | ControllerKind::NominalLqg => Objective::H2Squared(z),
        _ => Objective::L1(z),
    };
    let (xe, _) = rp.blocks();
    Ok(SynthesisProblem::new(
        rp.system.clone(),
        rp.horizon,
        rp.feedthrough,
        objective,
        vec![NormConstraint::l1_bound(
            "||[I 0] Phi_xe||_L1 <= alpha",
            xe,
            alpha,
        )],
    )?)
}

/// [`problem_of`] for the error model and task of `em`.
pub fn problem(
    cfg: &DesignSettings,
    em: &ErrorModelStage,
    kind: ControllerKind,
    alpha: f64,
    eps_e: f64,
) -> Result<SynthesisProblem, SimError> {
    let rp = robust_problem(cfg, em.model, &em.task, RobustObjective::L1)?;
    problem_of(&rp, kind, alpha, eps_e)
}

/// Designs one fixed-`alpha` robust controller with its Theorem 4.1 certificate under `em`.
/// An infeasible or unsolved program is a record with its status and reason, no controller.
pub fn design(
    cfg: &DesignSettings,
    em: &ErrorModelStage,
    kind: ControllerKind,
    alpha: f64,
    eps_e: f64,
) -> Result<Design, SimError> {
    let t0 = std::time::Instant::now();
    let sp = problem(cfg, em, kind, alpha, eps_e)?;
    let s = synthesize(&sp, &solver_settings(cfg))?;
    let cert_problem = robust_problem(cfg, em.model, &em.task, RobustObjective::L1)?;
    let mut notes = vec![format!("fixed alpha = {alpha}")];
    let mut status = s.status;
    let (controller, structure, certificate, phi_pos, phi_full) = match &s.response {
        Some(r) if s.status.has_solution() => {
            // Recomputed independently of the solver's own report.
            let lhs = position_rows_l1(r);
            notes.push(format!(
                "||[I 0] Phi_xe||_L1 = {lhs:.6} <= alpha (recomputed from the taps)"
            ));
            if lhs > alpha * (1.0 + ALPHA_TOL) + 1e-12 {
                status = SynthesisStatus::NumericalError;
                notes.push(format!(
                    "the returned response violates the bound: {lhs} > {alpha}"
                ));
                (None, None, None, Some(lhs), Some(r.phi_xe_l1()))
            } else {
                let c = FastFirController::new(r)?;
                let st = c.structure();
                (
                    Some(LoopController::Fir(Box::new(c))),
                    Some(st),
                    Some(position_certificate(&cert_problem, r)?),
                    Some(cert_problem.norms(r).phi_xe_l1),
                    Some(r.phi_xe_l1()),
                )
            }
        }
        _ => {
            if status == SynthesisStatus::Optimal {
                status = SynthesisStatus::NumericalError;
            }
            notes.push(match &s.diagnosis {
                Some(d) => format!("no controller: {d}"),
                None => format!("no controller: the program ended {}", s.status),
            });
            (None, None, None, None, None)
        }
    };
    Ok(Design {
        kind,
        record: DesignRecord {
            kind,
            status,
            objective: (controller.is_some() && s.objective.is_finite()).then_some(s.objective),
            gamma_searched: None,
            gamma_min: None,
            certificate,
            phi_xe_l1: phi_pos,
            phi_xe_full_l1: phi_full,
            search: Vec::new(),
            solves: Some(1),
            eps_e: Some(eps_e),
            structure,
            diagnosis: Some(notes.join("; ")),
            seconds: t0.elapsed().as_secs_f64(),
            form: crate::two_dof::CertificateForm::Waypoint,
            closeness: None,
            map_failures: None,
            audit: None,
        },
        controller,
        response: s.response,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error_model::TaskBounds;
    use sightline_robust::synthesis::ErrorModel;

    fn settings(horizon: usize) -> DesignSettings {
        let mut c = crate::config::SyntheticConfig::default();
        c.synthesis.horizon = horizon;
        c.design_settings()
    }

    fn robust(cfg: &DesignSettings) -> RobustProblem {
        let task = TaskBounds {
            nominal_step: 0.03,
            nominal_distance: 0.01,
            start_distance: 0.0,
            delta_ref: 0.04,
            r_ref: 0.03,
        };
        let model = ErrorModel {
            slope: 0.2,
            r0: 1e-3,
            radius: 0.3,
        };
        robust_problem(cfg, model, &task, RobustObjective::L1).unwrap()
    }

    /// `alpha_min` checked from both sides by a different program: the constrained design is
    /// feasible just above it (and meets the bound, recomputed from the taps) and infeasible
    /// just below it; every unconstrained design has a larger norm.
    #[test]
    fn alpha_min_separates_feasible_from_infeasible_bounds() {
        let cfg = settings(30);
        let amin = alpha_min(&cfg).unwrap();
        // Closed-form lower bound: a constant sensor error e moves the double integrator's
        // equilibrium to x = -e (the loop settles where u = 0, i.e. where y - r = 0), so every
        // achievable FIR response has position DC gain sum_t [I 0] Phi_xe(t) = -I and
        // ||[I 0] Phi_xe||_L1 >= 1.
        assert!(amin >= 1.0 - 1e-7 && amin.is_finite(), "{amin}");
        let rp = robust(&cfg);
        let solve = |kind, alpha| {
            synthesize(
                &problem_of(&rp, kind, alpha, 1e-3).unwrap(),
                &solver_settings(&cfg),
            )
            .unwrap()
        };
        for kind in [ControllerKind::RobustL1, ControllerKind::RobustLqg] {
            let above = solve(kind, 1.02 * amin);
            let r = above.response.as_ref().expect("feasible above alpha_min");
            assert!(above.status.has_solution(), "{:?}", above.status);
            let lhs = position_rows_l1(r);
            assert!(lhs <= 1.02 * amin * (1.0 + 1e-6), "{lhs} > {}", 1.02 * amin);
            // The DC gain of the bound above (independent of the solver: summed taps).
            let mut dc = Mat::zeros(2, 2);
            for t in 0..=r.horizon {
                for (k, &i) in [0usize, 2].iter().enumerate() {
                    for j in 0..2 {
                        dc[(k, j)] += r.phi_xe[t][(i, j)];
                    }
                }
            }
            // -I with the row condition [Phi_xw Phi_xe][zI - A; -C] = I at z = 1 ((I - A) has
            // zero position columns); +I if the measurement enters with the other sign.
            let i2 = Mat::identity(2, 2);
            let minus = (&dc + &i2).abs().max();
            let plus = (&dc - &i2).abs().max();
            assert!(minus.min(plus) < 1e-6, "DC gain {dc}");
            // The synthesis layer's own recomputation agrees with the hand-written one.
            assert!((rp.norms(r).phi_xe_l1 - lhs).abs() <= 1e-9 * lhs.max(1.0));
            let below = solve(kind, 0.98 * amin);
            assert!(
                !below.status.has_solution() || below.response.is_none(),
                "{kind:?} solved below alpha_min: {:?}",
                below.status
            );
        }
        // The unconstrained nominal L1 design is achievable, so its norm is at least alpha_min.
        let nominal = sightline_robust::synthesis::nominal_l1(&rp, 1e-3).unwrap();
        let n = position_rows_l1(nominal.response.as_ref().unwrap());
        assert!(n >= amin * (1.0 - 1e-6), "nominal {n} < alpha_min {amin}");
    }

    /// A bound between `alpha_min` and the nominal design's norm: met, at no better objective.
    #[test]
    fn a_bound_below_the_nominal_norm_is_met() {
        let cfg = settings(30);
        let rp = robust(&cfg);
        let nominal = sightline_robust::synthesis::nominal_l1(&rp, 1e-3).unwrap();
        let n = position_rows_l1(nominal.response.as_ref().unwrap());
        let amin = alpha_min(&cfg).unwrap();
        let alpha = 0.5 * (n + amin);
        assert!(alpha < n);
        let s = synthesize(
            &problem_of(&rp, ControllerKind::RobustL1, alpha, 1e-3).unwrap(),
            &solver_settings(&cfg),
        )
        .unwrap();
        let lhs = position_rows_l1(s.response.as_ref().unwrap());
        assert!(lhs <= alpha * (1.0 + 1e-6), "{lhs} > {alpha}");
        // A restriction cannot do better than the unconstrained optimum; where the bound does
        // not bind, the design is another optimum of the nominal program (L1 optima need not be
        // unique), so the objectives agree.
        assert!(s.objective >= nominal.objective * (1.0 - 1e-6));
        if lhs < alpha * (1.0 - 1e-3) {
            assert!((s.objective - nominal.objective).abs() <= 1e-5 * nominal.objective);
        }
    }
}
