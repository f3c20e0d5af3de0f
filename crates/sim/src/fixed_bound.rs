//! The four designs of the first version of the paper's public code
//! (`modestyachts/robust-control-from-vision`): a fixed bound on `||Phi_xe||` instead of the
//! data-derived error model (see [`FixedBoundSettings`]).
//!
//! Plant `x+ = A x + B u + w`, `y = C x + e` (the waypoint plant of
//! [`crate::error_model::waypoint_plant`]: `H` does not enter achievability, only the blocks).
//! With `W = diag(w_w I_4, w_e I_2)` and `L = diag(Q^1/2, R^1/2)`:
//!
//! ```text
//! robust L1:    min ||L Phi W||_L1        s.t. ||Phi_xe||_L1   <= l1_bound   (row sums, all 4 states)
//! robust LQG:   min ||L Phi W||_H2^2      s.t. ||Phi_xe^T||_L1 <= lqg_bound  (column sums)
//! nominal L1:   min ||L Phi W||_L1
//! nominal LQG:  min ||L Phi W||_H2^2     (an FIR design, like the authors')
//! ```
//!
//! `||Phi_xe^T||_L1 = max_j sum_i sum_t |Phi_xe(t)_ij|` is written as one constraint per column
//! `j`, `sum_i ||e_i^T Phi_xe e_j||_L1 <= bound` (one single-entry block per state). The authors'
//! notebook labels its two nominal designs the other way round (`'L1 nominal'` is solved with
//! the H2 norm); here the names say what is minimised. Constraint values are recomputed from the
//! returned response ([`sightline_sls::Synthesis::constraints`]) and reported.

use sightline_lti::Mat;
use sightline_robust::synthesis::RobustObjective;
use sightline_sls::problem::{Block, NormConstraint, Objective, SynthesisProblem};
use sightline_sls::{synthesize, SynthesisStatus};

use crate::config::{DesignSettings, FixedBoundSettings};
use crate::controllers::{ControllerKind, Design, DesignRecord, LoopController};
use crate::error::SimError;
use crate::error_model::{
    position_certificate, robust_problem, solver_settings, tracked_phi_xe_l1, waypoint_plant_with,
    ErrorModelStage,
};
use crate::fir::FastFirController;

const N: usize = 4;
const M: usize = 2;
const P: usize = 2;

fn diag(v: &[f64]) -> Mat {
    Mat::from_diagonal(&nalgebra::DVector::from_column_slice(v))
}

/// The weighted block `diag(Q^1/2, R^1/2) Phi diag(w_w I, w_e I)`.
pub fn weighted_block(fb: &FixedBoundSettings) -> Block {
    let q: Vec<f64> = fb.q_diag.iter().map(|v| v.sqrt()).collect();
    let r = fb.r.sqrt();
    Block::weighted(
        &diag(&q),
        &diag(&[r, r]),
        &(Mat::identity(N, N) * fb.process_weight),
        &(Mat::identity(P, P) * fb.sensor_weight),
    )
}

/// `||Phi_xe^T||_L1 <= bound` as one constraint per column of `Phi_xe`.
pub fn transpose_l1_constraints(bound: f64) -> Vec<NormConstraint> {
    (0..P)
        .map(|j| {
            let terms = (0..N)
                .map(|i| {
                    let mut left = Mat::zeros(1, N + M);
                    left[(0, i)] = 1.0;
                    let mut right = Mat::zeros(N + P, 1);
                    right[(N + j, 0)] = 1.0;
                    (1.0, Block::new(format!("phi_xe[{i},{j}]"), left, right))
                })
                .collect();
            NormConstraint {
                name: format!("column {j} of phi_xe (transpose L1)"),
                terms,
                constant: 0.0,
                bound,
            }
        })
        .collect()
}

/// The synthesis problem of one design.
pub fn problem(cfg: &DesignSettings, kind: ControllerKind) -> Result<SynthesisProblem, SimError> {
    let fb = cfg.synthesis.fixed_bound.clone().unwrap_or_default();
    let system = waypoint_plant_with(cfg.dt, 1.0, cfg.input_scaling.to_lti())?;
    let w = weighted_block(&fb);
    let (objective, constraints) = match kind {
        ControllerKind::RobustL1 => (
            Objective::L1(w),
            vec![NormConstraint::l1_bound(
                "phi_xe (L1)",
                Block::phi_xe(N, M, P),
                fb.l1_bound,
            )],
        ),
        ControllerKind::RobustLqg => (
            Objective::H2Squared(w),
            transpose_l1_constraints(fb.lqg_bound),
        ),
        ControllerKind::NominalL1 => (Objective::L1(w), vec![]),
        ControllerKind::NominalLqg => (Objective::H2Squared(w), vec![]),
    };
    Ok(SynthesisProblem::new(
        system,
        cfg.synthesis.horizon,
        cfg.synthesis.feedthrough,
        objective,
        constraints,
    )?)
}

/// Most problems kept by [`synthesize_once`] (beyond it the store starts afresh).
const STORE_LIMIT: usize = 64;

type Store = std::sync::Mutex<std::collections::HashMap<String, sightline_sls::Synthesis>>;

/// Solved fixed-bound problems, by key (see [`synthesize_once`]).
static STORE: std::sync::OnceLock<Store> = std::sync::OnceLock::new();

/// `synthesize(problem, settings)`, solved once per process for each distinct problem.
///
/// A fixed-bound design does not depend on the data (only on `dt`, `B`, the horizon, the bounds
/// and weights), so a sweep over camera, reference or data settings would otherwise solve the
/// same four problems in every cell. The key is the problem and the solver settings as JSON
/// (every `f64` printed exactly); the solve is deterministic, so a stored result is the result a
/// fresh solve gives. Two threads that miss at once both solve (no waiting inside the rayon
/// pool); failed solves are not stored.
pub fn synthesize_once(
    problem: &SynthesisProblem,
    settings: &sightline_sls::SolverSettings,
) -> Result<sightline_sls::Synthesis, SimError> {
    let key = serde_json::to_string(&(problem, settings)).map_err(|source| SimError::Json {
        what: "fixed-bound synthesis key",
        source,
    })?;
    let store = STORE.get_or_init(Default::default);
    let hit = store
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .get(&key)
        .cloned();
    if let Some(s) = hit {
        return Ok(s);
    }
    let s = synthesize(problem, settings)?;
    let mut m = store.lock().unwrap_or_else(|p| p.into_inner());
    if m.len() >= STORE_LIMIT {
        m.clear();
    }
    m.insert(key, s.clone());
    Ok(s)
}

/// Empties the store of [`synthesize_once`] (so that a benchmark times its syntheses from cold).
pub fn clear_store() {
    if let Some(m) = STORE.get() {
        m.lock().unwrap_or_else(|p| p.into_inner()).clear();
    }
}

/// Designs one controller of the fixed-bound family; its certificate (Theorem 4.1) is the one
/// of the data-derived error model `em`, like every design of the crate.
pub fn design(
    cfg: &DesignSettings,
    em: &ErrorModelStage,
    kind: ControllerKind,
) -> Result<Design, SimError> {
    let t0 = std::time::Instant::now();
    let sp = problem(cfg, kind)?;
    let s = synthesize_once(&sp, &solver_settings(cfg))?;
    let cert_problem = robust_problem(cfg, em.model, &em.task, RobustObjective::L1)?;
    let mut notes = Vec::new();
    for c in &s.constraints {
        notes.push(format!(
            "fixed bound {}: {:.4} <= {} (recomputed)",
            c.name, c.lhs, c.bound
        ));
    }
    if let Some(d) = &s.diagnosis {
        notes.push(d.clone());
    }
    let (controller, structure, certificate, phi_pos, phi_full) = match &s.response {
        Some(r) => {
            let c = FastFirController::new(r)?;
            let st = c.structure();
            (
                Some(LoopController::Fir(Box::new(c))),
                Some(st),
                Some(position_certificate(&cert_problem, r)?),
                Some(tracked_phi_xe_l1(&cert_problem, r)),
                Some(r.phi_xe_l1()),
            )
        }
        None => (None, None, None, None, None),
    };
    let status = if s.response.is_none() && s.status == SynthesisStatus::Optimal {
        SynthesisStatus::NumericalError
    } else {
        s.status
    };
    Ok(Design {
        kind,
        record: DesignRecord {
            kind,
            status,
            objective: s.objective.is_finite().then_some(s.objective),
            gamma_searched: None,
            gamma_min: None,
            certificate,
            phi_xe_l1: phi_pos,
            phi_xe_full_l1: phi_full,
            search: Vec::new(),
            solves: Some(1),
            eps_e: Some(
                cfg.synthesis
                    .fixed_bound
                    .clone()
                    .unwrap_or_default()
                    .sensor_weight,
            ),
            structure,
            diagnosis: (!notes.is_empty()).then(|| notes.join("; ")),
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
    use sightline_sls::FirResponse;

    /// `||Phi_xe^T||_L1` computed directly from the taps (largest column sum).
    fn transpose_l1(r: &FirResponse) -> f64 {
        let mut cols = [0.0f64; P];
        for t in 0..=r.horizon {
            let tap = r.full_tap(t);
            for (j, c) in cols.iter_mut().enumerate() {
                for i in 0..N {
                    *c += tap[(i, N + j)].abs();
                }
            }
        }
        cols.iter().copied().fold(0.0, f64::max)
    }

    #[test]
    fn fixed_bounds_hold_and_bind_on_a_short_horizon() {
        // Short horizon so the test is fast; the bounds are set below the nominal designs'
        // values so that they must bind.
        let mut full = crate::config::SyntheticConfig::default();
        full.synthesis.horizon = 30;
        full.training.dt = 0.05;
        full.training.input_scaling = crate::config::InputScale::Dt;
        let mut cfg = full.design_settings();
        let mut fb = FixedBoundSettings::default();
        let settings = solver_settings(&cfg);
        cfg.synthesis.fixed_bound = Some(fb.clone());
        let nominal = |kind| {
            let s = synthesize(&problem(&cfg, kind).unwrap(), &settings).unwrap();
            s.response.unwrap()
        };
        let n1 = nominal(ControllerKind::NominalL1);
        let n2 = nominal(ControllerKind::NominalLqg);
        fb.l1_bound = 0.9 * n1.phi_xe_l1();
        fb.lqg_bound = 0.9 * transpose_l1(&n2);
        cfg.synthesis.fixed_bound = Some(fb.clone());
        let r1 = synthesize(&problem(&cfg, ControllerKind::RobustL1).unwrap(), &settings)
            .unwrap()
            .response
            .unwrap();
        let r2 = synthesize(
            &problem(&cfg, ControllerKind::RobustLqg).unwrap(),
            &settings,
        )
        .unwrap()
        .response
        .unwrap();
        // Recomputed from the taps, independently of the synthesis' own report.
        assert!(
            r1.phi_xe_l1() <= fb.l1_bound * (1.0 + 1e-6),
            "{}",
            r1.phi_xe_l1()
        );
        assert!(
            r1.phi_xe_l1() >= fb.l1_bound * (1.0 - 1e-3),
            "L1 bound does not bind"
        );
        let t2 = transpose_l1(&r2);
        assert!(t2 <= fb.lqg_bound * (1.0 + 1e-6), "{t2}");
        assert!(
            t2 >= fb.lqg_bound * (1.0 - 1e-3),
            "transpose bound does not bind"
        );
        // A stored solve is the fresh solve (the key holds every number of the problem).
        let p = problem(&cfg, ControllerKind::RobustL1).unwrap();
        let first = synthesize_once(&p, &settings).unwrap();
        let again = synthesize_once(&p, &settings).unwrap();
        assert_eq!(first.response.as_ref(), Some(&r1));
        assert_eq!(again.response, first.response);
        // A different bound is a different problem: twice the bound does not bind (it is
        // above the nominal design's 1/0.9), so its solve is not the stored one.
        let mut other = cfg.clone();
        other.synthesis.fixed_bound = Some(FixedBoundSettings {
            l1_bound: 2.0 * fb.l1_bound,
            ..fb.clone()
        });
        let q = synthesize_once(
            &problem(&other, ControllerKind::RobustL1).unwrap(),
            &settings,
        )
        .unwrap()
        .response
        .unwrap();
        assert!(q.phi_xe_l1() <= 2.0 * fb.l1_bound * (1.0 + 1e-6));
        assert!(q.phi_xe_l1() > fb.l1_bound * 1.01, "{}", q.phi_xe_l1());
    }
}
