//! Robust waypoint-tracking synthesis (Section 4.3) with its search over `gamma`, and the
//! nominal comparison controllers of Section 5.
//!
//! # The program
//!
//! With `Z(gamma) = diag(Q^1/2, R^1/2) Phi diag(Delta_ref H, gamma I)`, the tracking block
//! `T = [I 0] Phi_xw H` and the error model `(S, R0, r)`,
//!
//! ```text
//! f(gamma) = min_Phi  ||Z(gamma)||            (L1, or the squared H2 norm: robust LQG)
//!   s.t.  Phi achievable, FIR of horizon T,
//!         (S + R0/r) ||[I 0] Phi_xe|| + (Delta_ref/r) ||T|| + r_ref/r <= 1        (robustness)
//!         c (Delta_ref ||T|| + r_ref) + R0 <= gamma (1 - S ||[I 0] Phi_xe||)        (gamma)
//! ```
//!
//! `[I 0]` selects the tracked states (`tracking_states`; all by default: in the tracking-error
//! form the whole state is the tracking error). They are the states in which the distance to the
//! training data is measured and on which the perception error depends: when `e` depends on the
//! positions only (an image of a position), Lemma 3.1 and Theorem 4.1 hold with every distance
//! measured on the positions, so only the position rows of `Phi_xe` and `Phi_xw H` enter. (The
//! paper's augmented state `[xi - r; r]` has `[I 0] Phi_xe = Phi_xe`, the reference rows being zero.)
//!
//! with `c = max(1, S)`. The paper writes `c = 1`; the proof of Theorem 4.1 gives the error bound
//! `gamma* = (S ||xhat - x_d|| + R0) / (1 - S ||Phi_xe||)`, which the `gamma` row implies for
//! `c >= S`. For `S <= 1` (every case of the paper) the program is exactly the paper's.
//!
//! For fixed `gamma` this is a convex program; the result is minimised over `gamma >= gamma_min`.
//!
//! # The search
//!
//! `gamma_min`, the smallest `gamma` for which the `gamma` row can hold together with the
//! robustness row, is the optimum of a linear-fractional program,
//! `min (c Delta_ref ||T|| + c r_ref + R0) / (1 - S ||Phi_xe||)` subject to the robustness row,
//! solved exactly as one LP ([`sightline_sls::minimize_ratio`]). Above it the feasible set grows
//! with `gamma` while the objective's `e`-columns grow linearly, so `f` falls steeply just above
//! `gamma_min` and then rises. The search works in `u = log10(gamma/gamma_min - 1)`: a coarse grid
//! (`u = -3, -2.2, ..., 1`, limited to `gamma <= gamma_cap = c r + R0`, above which the `gamma`
//! row is implied by the robustness row, and extended downwards while its best point is the
//! lowest one), then refinement around the best point: each round evaluates the
//! vertex of the parabola through the best point and its neighbours and the midpoint of the
//! wider side (two solves, in parallel), until the bracket or the objective's variation over it
//! is below tolerance. Every evaluated `(gamma, objective)` is returned.
//! The sequence of evaluations is fixed, so results do not depend on the number of threads.

pub use crate::certificate::RobustNorms;
use crate::certificate::{
    certify_norms, certify_response, tracked_norms, tracking_selection, Certificate,
    CertificateSpec, ClosenessSpec,
};
use crate::error::RobustError;
use serde::{Deserialize, Serialize};
use sightline_lti::{Mat, StateSpace};
use sightline_sls::problem::{Block, NormConstraint, Objective, SynthesisProblem};
use sightline_sls::{minimize_ratio, synthesize, FirResponse, SolverSettings, SynthesisStatus};
use std::time::Instant;

/// The perception-error model of Section 3: slope bound `S`, training error `R0`, radius `r`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorModel {
    /// `S >= 0`.
    pub slope: f64,
    /// `R0 >= 0`.
    pub r0: f64,
    /// `r > 0`.
    pub radius: f64,
}

/// The waypoint task of Proposition 4.3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointTask {
    /// `Delta_ref >= ||r_{k+1} - r_k||`.
    pub delta_ref: f64,
    /// The reference lies within `r_ref` of the training data.
    pub r_ref: f64,
    /// States counted in the tracking error (zero-based); `None`: all states.
    pub tracking_states: Option<Vec<usize>>,
}

/// Which norm of `Z(gamma)` is minimised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobustObjective {
    /// `||Z||_L1` (robust L1).
    L1,
    /// `||Z||_H2^2` (robust LQG).
    H2,
}

/// Settings of the `gamma` search. Defaults in brackets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SearchSettings {
    /// Largest `gamma` considered (default: none: the search extends the grid until the objective rises).
    pub gamma_max: Option<f64>,
    /// Stop when the bracket in `log10(gamma/gamma_min - 1)` is narrower than this (default: 1e-4).
    pub log_width: f64,
    /// ... or when the objective varies by less than this (relative) over the bracket, a finite
    /// number in `[0, 1)` (default: 1e-8).
    pub objective_flatness: f64,
    /// Hard cap on the number of evaluations (default: 60).
    pub max_evaluations: usize,
    /// Evaluate the two points of a round in parallel (default: true).
    pub parallel: bool,
    /// The robustness row is imposed as `<= 1 - condition_margin` (default: 1e-6), so that the
    /// returned response satisfies Theorem 4.1's condition although the solver meets active rows
    /// only to its tolerance.
    pub condition_margin: f64,
}

impl Default for SearchSettings {
    fn default() -> Self {
        Self {
            gamma_max: None,
            log_width: 1e-4,
            objective_flatness: 1e-8,
            max_evaluations: 60,
            parallel: true,
            condition_margin: 1e-6,
        }
    }
}

/// A robust waypoint-tracking synthesis problem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustProblem {
    /// The plant, in tracking-error form (`H = -C^T` for position waypoints).
    pub system: StateSpace,
    /// `Q^1/2` (`n x n`).
    #[serde(with = "sightline_lti::matrix::rows")]
    pub q_sqrt: Mat,
    /// `R^1/2` (`m x m`).
    #[serde(with = "sightline_lti::matrix::rows")]
    pub r_sqrt: Mat,
    /// FIR horizon.
    pub horizon: usize,
    /// Controller feedthrough.
    pub feedthrough: bool,
    /// L1 or robust LQG.
    pub objective: RobustObjective,
    /// `(S, R0, r)`.
    pub model: ErrorModel,
    /// `(Delta_ref, r_ref)` and the tracked states.
    pub task: WaypointTask,
    /// The `gamma` search.
    pub search: SearchSettings,
    /// Settings of every conic solve.
    pub solver: SolverSettings,
}

fn bad(name: &'static str, value: f64, expected: &'static str) -> RobustError {
    RobustError::InvalidParameter {
        name,
        value,
        expected,
    }
}

impl RobustProblem {
    /// Validate every field (shapes, ranges); errors name the offending value.
    pub fn validate(&self) -> Result<(), RobustError> {
        let (n, m) = (self.system.n(), self.system.m());
        let nonneg = |name: &'static str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(bad(name, v, "a finite number >= 0"))
            }
        };
        nonneg("slope", self.model.slope)?;
        nonneg("r0", self.model.r0)?;
        if !(self.model.radius.is_finite() && self.model.radius > 0.0) {
            return Err(bad("radius", self.model.radius, "a finite radius > 0"));
        }
        nonneg("delta_ref", self.task.delta_ref)?;
        nonneg("r_ref", self.task.r_ref)?;
        if self.q_sqrt.nrows() != n || self.q_sqrt.ncols() != n {
            return Err(RobustError::DimensionMismatch {
                what: "Q^1/2",
                expected: n,
                got: self.q_sqrt.nrows(),
            });
        }
        if self.r_sqrt.nrows() != m || self.r_sqrt.ncols() != m {
            return Err(RobustError::DimensionMismatch {
                what: "R^1/2",
                expected: m,
                got: self.r_sqrt.nrows(),
            });
        }
        if let Some(ts) = &self.task.tracking_states {
            if ts.is_empty() {
                return Err(RobustError::Empty {
                    what: "tracking_states",
                    fix: "list at least one state, or omit it to track all",
                });
            }
            if let Some(&bad_i) = ts.iter().find(|&&i| i >= n) {
                return Err(bad(
                    "tracking_states entry",
                    bad_i as f64,
                    "a state index below n",
                ));
            }
        }
        if let Some(g) = self.search.gamma_max {
            if !(g.is_finite() && g > 0.0) {
                return Err(bad("gamma_max", g, "a finite gamma > 0"));
            }
        }
        if !(self.search.log_width.is_finite() && self.search.log_width > 0.0) {
            return Err(bad(
                "log_width",
                self.search.log_width,
                "a finite width > 0 (decades)",
            ));
        }
        let fl = self.search.objective_flatness;
        if !(fl.is_finite() && (0.0..1.0).contains(&fl)) {
            return Err(bad(
                "objective_flatness",
                fl,
                "a relative tolerance in [0, 1), for example 1e-8",
            ));
        }
        let cm = self.search.condition_margin;
        if !(cm.is_finite() && (0.0..0.5).contains(&cm)) {
            return Err(bad(
                "condition_margin",
                cm,
                "a number in [0, 0.5), for example 1e-6",
            ));
        }
        if self.search.max_evaluations < 4 {
            return Err(bad(
                "max_evaluations",
                self.search.max_evaluations as f64,
                "at least 4",
            ));
        }
        if self.horizon == 0 {
            return Err(bad("horizon", 0.0, "an integer >= 1"));
        }
        Ok(())
    }

    /// The tracking selection `[I 0]` (all states when `tracking_states` is invalid; `validate`
    /// rejects that case).
    pub fn selection(&self) -> Mat {
        let n = self.system.n();
        tracking_selection(n, self.task.tracking_states.as_deref())
            .unwrap_or_else(|_| Mat::identity(n, n))
    }

    /// The LP `min_Phi` of the robustness row's left-hand side over the achievable responses
    /// (no other constraint): the row's smallest value, used by the infeasibility diagnosis and
    /// [`crate::limits`].
    pub fn row_minimum_program(&self) -> Result<SynthesisProblem, RobustError> {
        let rob = self.robustness_constraint();
        Ok(SynthesisProblem::new(
            self.system.clone(),
            self.horizon,
            self.feedthrough,
            Objective::L1Sum {
                terms: rob.terms.clone(),
                constant: rob.constant,
            },
            vec![],
        )?)
    }

    /// The error model and task of this problem as a certificate specification.
    pub fn certificate_spec(&self) -> CertificateSpec {
        CertificateSpec {
            slope: self.model.slope,
            r0: self.model.r0,
            radius: self.model.radius,
            closeness: ClosenessSpec::Waypoint {
                delta_ref: self.task.delta_ref,
                r_ref: self.task.r_ref,
            },
            tracking_states: self.task.tracking_states.clone(),
        }
    }

    /// The program's blocks `[I 0] Phi_xe` and `[I 0] Phi_xw H`, with `[I 0]` the tracked states.
    pub fn blocks(&self) -> (Block, Block) {
        let (n, m, p) = (self.system.n(), self.system.m(), self.system.p());
        let sel = self.selection();
        let mut left = Mat::zeros(sel.nrows(), n + m);
        left.view_mut((0, 0), (sel.nrows(), n)).copy_from(&sel);
        let mut right = Mat::zeros(n + p, p);
        right.view_mut((n, 0), (p, p)).fill_with_identity();
        (
            Block::new("phi_xe", left, right),
            Block::phi_xw_h(&sel, self.system.h(), m, p),
        )
    }

    /// The weighted response `Z(gamma)`.
    pub fn weighted(&self, gamma: f64) -> Block {
        let p = self.system.p();
        Block::weighted(
            &self.q_sqrt,
            &self.r_sqrt,
            &(self.system.h() * self.task.delta_ref),
            &(Mat::identity(p, p) * gamma),
        )
    }

    /// `gamma_cap = c r + R0`: for `gamma >= gamma_cap` the `gamma` row is implied by the
    /// robustness row, so the search never needs to look higher.
    ///
    /// With `X = ||[I 0] Phi_xe||`, `T = ||[I 0] Phi_xw H||`, the robustness row gives
    /// `Delta_ref T + r_ref <= r (1 - S X) - R0 X`, hence
    /// `c (Delta_ref T + r_ref) + R0 <= c r (1 - S X) + R0 (1 - c X)
    /// <= (c r + R0)(1 - S X)` because `c >= S` and `1 - S X > 0`: the `gamma` row holds at
    /// every `gamma >= c r + R0`. Above it the feasible set is constant while the objective is
    /// nondecreasing in `gamma`.
    pub fn gamma_cap(&self) -> f64 {
        self.closeness_coefficient() * self.model.radius + self.model.r0
    }

    /// `c = max(1, S)`, the coefficient of the nominal closeness in the `gamma` row.
    pub fn closeness_coefficient(&self) -> f64 {
        self.model.slope.max(1.0)
    }

    /// The robustness row (eq. 9 rearranged for synthesis).
    pub fn robustness_constraint(&self) -> NormConstraint {
        let (xe, trk) = self.blocks();
        let ErrorModel { slope, r0, radius } = self.model;
        NormConstraint {
            name: "robustness".into(),
            terms: vec![
                (slope + r0 / radius, xe),
                (self.task.delta_ref / radius, trk),
            ],
            constant: self.task.r_ref / radius,
            bound: 1.0 - self.search.condition_margin,
        }
    }

    /// The `gamma` row: `c Delta_ref ||T|| + gamma S ||Phi_xe|| + c r_ref + R0 <= gamma`.
    pub fn gamma_constraint(&self, gamma: f64) -> NormConstraint {
        let (xe, trk) = self.blocks();
        let c = self.closeness_coefficient();
        NormConstraint {
            name: "gamma".into(),
            terms: vec![
                (c * self.task.delta_ref, trk),
                (gamma * self.model.slope, xe),
            ],
            constant: c * self.task.r_ref + self.model.r0,
            bound: gamma,
        }
    }

    /// `gamma_min`, the smallest `gamma` for which the `gamma` row can hold together with the
    /// robustness row: the linear-fractional program
    /// `min (c Delta_ref ||T|| + c r_ref + R0) / (1 - S ||[I 0] Phi_xe||)` subject to the
    /// robustness row, solved exactly as one LP ([`sightline_sls::minimize_ratio`]). The first
    /// step of [`robust_synthesis`].
    pub fn gamma_min(&self) -> Result<sightline_sls::synthesis::RatioSolution, RobustError> {
        let (xe, trk) = self.blocks();
        let c = self.closeness_coefficient();
        let numerator = [(c * self.task.delta_ref, trk)];
        let denominator = [(self.model.slope, xe)];
        let robustness = self.robustness_constraint();
        Ok(minimize_ratio(
            &self.system,
            self.horizon,
            self.feedthrough,
            (&numerator, c * self.task.r_ref + self.model.r0),
            (1.0, &denominator),
            std::slice::from_ref(&robustness),
            &self.solver,
        )?)
    }

    /// The convex program at fixed `gamma`.
    pub fn at_gamma(&self, gamma: f64) -> Result<SynthesisProblem, RobustError> {
        let z = self.weighted(gamma);
        let objective = match self.objective {
            RobustObjective::L1 => Objective::L1(z),
            RobustObjective::H2 => Objective::H2Squared(z),
        };
        Ok(SynthesisProblem::new(
            self.system.clone(),
            self.horizon,
            self.feedthrough,
            objective,
            vec![self.robustness_constraint(), self.gamma_constraint(gamma)],
        )?)
    }

    /// The norms the certificate needs, recomputed from a response (NaN when the response does
    /// not fit the plant or has non-finite entries).
    pub fn norms(&self, r: &FirResponse) -> RobustNorms {
        tracked_norms(&self.system, r, self.task.tracking_states.as_deref()).unwrap_or(
            RobustNorms {
                phi_xe_l1: f64::NAN,
                phi_xw_h_tracking_l1: f64::NAN,
            },
        )
    }

    /// Theorem 4.1 for a response (any controller's, e.g. a truncated LQG response): the one
    /// certificate function [`certify_response`] with this problem's specification.
    pub fn certificate(&self, r: &FirResponse) -> Result<Certificate, RobustError> {
        certify_response(&self.system, r, &self.certificate_spec())
    }
}

/// One evaluation of the search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SearchPoint {
    /// The `gamma` evaluated.
    pub gamma: f64,
    /// The optimal objective at this `gamma` (`None` if not solved).
    pub objective: Option<f64>,
    /// Status of that solve.
    pub status: SynthesisStatus,
    /// Interior-point iterations (summed over retries).
    pub iterations: u32,
    /// Solver runs (1, or more after retries).
    pub attempts: u32,
    /// Wall time of that solve (seconds).
    pub seconds: f64,
}

/// Result of [`robust_synthesis`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustSynthesis {
    /// Status of the chosen solve (`infeasible` when no `gamma` is feasible).
    pub status: SynthesisStatus,
    /// The chosen `gamma`.
    pub gamma: Option<f64>,
    /// The smallest feasible `gamma`.
    pub gamma_min: Option<f64>,
    /// The objective at the chosen `gamma` (L1 norm, or squared H2 norm).
    pub objective: Option<f64>,
    /// The response at the chosen `gamma`.
    pub response: Option<FirResponse>,
    /// Its norms.
    pub norms: Option<RobustNorms>,
    /// Theorem 4.1 for the chosen response.
    pub certificate: Option<Certificate>,
    /// Every evaluated `(gamma, objective)`, in evaluation order.
    pub search: Vec<SearchPoint>,
    /// What is wrong and what to change, when infeasible or not solved.
    pub diagnosis: Option<String>,
    /// Largest violation `max(lhs - bound, 0)` of the two rows by the returned response
    /// (recomputed from it; the objective is accurate to about this times the rows' duals).
    pub constraint_violation: Option<f64>,
    /// Wall time of the whole synthesis (seconds).
    pub seconds: f64,
    /// Number of conic solves (including `gamma_min`, the final polish and diagnoses).
    pub solves: usize,
}

struct Eval {
    point: SearchPoint,
    response: Option<FirResponse>,
    /// Largest constraint violation `max(lhs - bound, 0)` of the solve.
    violation: f64,
}

/// Solver tolerance of the search solves: the objective is very sensitive to the `gamma` row
/// near the optimum (a violation of `1e-9` of that row, within the default tolerance, lowers the
/// L1 objective of the paper's problem by about `5e-6`, relative), so the search solves to at
/// least `1e-10` and the chosen point is re-solved to `1e-11`.
pub const SEARCH_TOLERANCE: f64 = 1e-10;

/// Tolerance of the final solve at the chosen `gamma` (see [`SEARCH_TOLERANCE`]).
pub const POLISH_TOLERANCE: f64 = 1e-11;

fn evaluate(problem: &RobustProblem, gamma: f64) -> Result<Eval, RobustError> {
    evaluate_with(
        problem,
        gamma,
        problem.solver.tolerance.min(SEARCH_TOLERANCE),
    )
}

fn evaluate_with(problem: &RobustProblem, gamma: f64, tolerance: f64) -> Result<Eval, RobustError> {
    let settings = SolverSettings {
        tolerance,
        ..problem.solver.clone()
    };
    let s = synthesize(&problem.at_gamma(gamma)?, &settings)?;
    let violation = s
        .constraints
        .iter()
        .map(|c| (c.lhs - c.bound).max(0.0))
        .fold(0.0, f64::max);
    let objective = s.status.has_solution().then_some(s.objective);
    Ok(Eval {
        point: SearchPoint {
            gamma,
            objective,
            status: s.status,
            iterations: s.diagnostics.iterations,
            attempts: s.diagnostics.attempts,
            seconds: s.diagnostics.total_seconds,
        },
        response: s.response,
        violation,
    })
}

/// Objective used to compare points: unsolved points are worst; inaccurate ones are kept (their
/// status is reported) but only optimal ones can win over optimal ones at equal value.
fn score(e: &Eval) -> f64 {
    match (e.point.status, e.point.objective) {
        (SynthesisStatus::Optimal, Some(v)) => v,
        (SynthesisStatus::Inaccurate, Some(v)) => v * (1.0 + 1e-9),
        _ => f64::INFINITY,
    }
}

/// Solve the robust waypoint program with the search over `gamma`.
pub fn robust_synthesis(problem: &RobustProblem) -> Result<RobustSynthesis, RobustError> {
    let t0 = Instant::now();
    problem.validate()?;
    let mut out = RobustSynthesis {
        status: SynthesisStatus::Infeasible,
        gamma: None,
        gamma_min: None,
        objective: None,
        response: None,
        norms: None,
        certificate: None,
        search: Vec::new(),
        diagnosis: None,
        constraint_violation: None,
        seconds: 0.0,
        solves: 0,
    };

    // 1. gamma_min as a linear-fractional program.
    let gm = problem.gamma_min()?;
    out.solves += 1;
    if !gm.status.has_solution() || !gm.value.is_finite() {
        out.status = gm.status;
        out.diagnosis = Some(diagnose(problem, &mut out.solves)?);
        out.seconds = t0.elapsed().as_secs_f64();
        return Ok(out);
    }
    let gamma_min = gm.value;
    out.gamma_min = Some(gamma_min);
    if let Some(gmax) = problem.search.gamma_max {
        if gmax <= gamma_min {
            out.diagnosis = Some(format!(
                "gamma_max = {gmax} is below the smallest feasible gamma {gamma_min:.6}; raise gamma_max above it or drop it"
            ));
            out.seconds = t0.elapsed().as_secs_f64();
            return Ok(out);
        }
    }

    // 2. Search in u = log10(gamma/gamma_min - 1), on [gamma_min, min(gamma_cap, gamma_max)]:
    // above gamma_cap the gamma row is implied by the robustness row, the feasible set stops
    // growing and the objective can only grow (see `RobustProblem::gamma_cap`).
    let cap = problem.gamma_cap();
    let g_hi = problem.search.gamma_max.map_or(cap, |g| g.min(cap));
    let capped = g_hi == cap;
    let u_max = Some(if g_hi > gamma_min * (1.0 + 1e-6) {
        (g_hi / gamma_min - 1.0).log10()
    } else {
        -6.0
    });
    let gamma_of = |u: f64| gamma_min * (1.0 + 10f64.powf(u));
    let mut evals: Vec<(f64, Eval)> = Vec::new();
    let run_batch = |us: &[f64]| -> Result<Vec<Eval>, RobustError> {
        if problem.search.parallel && us.len() == 2 {
            let (a, b) = rayon::join(
                || evaluate(problem, gamma_of(us[0])),
                || evaluate(problem, gamma_of(us[1])),
            );
            Ok(vec![a?, b?])
        } else {
            us.iter().map(|&u| evaluate(problem, gamma_of(u))).collect()
        }
    };
    // Coarse grid, 0.8 decades apart from d = 1e-3 to d = 10. Points much closer to gamma_min
    // are slow to solve (the feasible set shrinks to a point) and rarely optimal; they are
    // visited only when the best grid point is the lowest one.
    let mut grid: Vec<f64> = (0..6).map(|i| -3.0 + 0.8 * f64::from(i)).collect();
    if let Some(um) = u_max {
        grid.retain(|&u| u < um);
        grid.push(um);
    }
    for pair in grid.chunks(2) {
        let res = run_batch(pair)?;
        evals.extend(pair.iter().copied().zip(res));
    }
    // Extend downwards while the best point is the lowest one (the range is capped above).
    while evals.len() + 2 <= problem.search.max_evaluations {
        let (ibest, _) = best(&evals);
        let ub = evals[ibest].0;
        let ulo = evals.iter().map(|(u, _)| *u).fold(f64::INFINITY, f64::min);
        let next = if ub == ulo && ulo > -9.0 {
            [ulo - 1.0, ulo - 2.0]
        } else {
            break;
        };
        let res = run_batch(&next)?;
        evals.extend(next.iter().copied().zip(res));
    }
    // Refinement around the best point: each round evaluates the vertex of the parabola through
    // the best point and its two neighbours (when it is a valid interior minimum) and the
    // midpoint of the wider side, or both midpoints.
    while evals.len() + 2 <= problem.search.max_evaluations {
        let (ibest, fbest) = best(&evals);
        if !fbest.is_finite() {
            break;
        }
        let mut pts: Vec<(f64, f64)> = evals.iter().map(|(u, e)| (*u, score(e))).collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let ub = evals[ibest].0;
        let k = pts
            .iter()
            .position(|p| p.0 == ub)
            .expect("the best point is in the list");
        let lo = pts[k.saturating_sub(1)];
        let hi = pts[(k + 1).min(pts.len() - 1)];
        if hi.0 - lo.0 < problem.search.log_width {
            break;
        }
        // The best point is gamma_cap itself (the kink where the feasible set stops growing):
        // look once just below it; if that is not better, the optimum is the cap.
        if capped && k + 1 == pts.len() && Some(ub) == u_max {
            let probe = (g_hi * (1.0 - 1e-3) / gamma_min - 1.0).log10();
            if probe.is_finite() && probe > lo.0 && !pts.iter().any(|p| p.0 == probe) {
                let res = run_batch(&[probe])?;
                evals.extend([probe].into_iter().zip(res));
                continue;
            }
            break;
        }
        let spread = [lo.1, hi.1]
            .into_iter()
            .fold(0.0_f64, |m, f| m.max(f - fbest));
        if spread.is_finite()
            && spread <= problem.search.objective_flatness * fbest.abs().max(1e-12)
        {
            break;
        }
        let min_gap = problem.search.log_width / 4.0;
        let fresh = |u: f64, taken: &[f64]| {
            u > lo.0 + min_gap
                && u < hi.0 - min_gap
                && pts
                    .iter()
                    .map(|p| p.0)
                    .chain(taken.iter().copied())
                    .all(|v| (v - u).abs() > min_gap)
        };
        let mut next: Vec<f64> = Vec::new();
        if k > 0 && k + 1 < pts.len() && lo.1.is_finite() && hi.1.is_finite() {
            // Vertex of the parabola through (lo, best, hi).
            let (a, b, c) = (lo, pts[k], hi);
            let num = (b.0 - a.0).powi(2) * (b.1 - c.1) - (b.0 - c.0).powi(2) * (b.1 - a.1);
            let den = (b.0 - a.0) * (b.1 - c.1) - (b.0 - c.0) * (b.1 - a.1);
            if den.abs() > 0.0 {
                let v = b.0 - 0.5 * num / den;
                if v.is_finite() && fresh(v, &next) {
                    next.push(v);
                }
            }
        }
        let mids = if ub - lo.0 >= hi.0 - ub {
            [0.5 * (lo.0 + ub), 0.5 * (ub + hi.0)]
        } else {
            [0.5 * (ub + hi.0), 0.5 * (lo.0 + ub)]
        };
        for m in mids {
            if next.len() < 2 && fresh(m, &next) {
                next.push(m);
            }
        }
        if next.is_empty() {
            break;
        }
        let res = run_batch(&next)?;
        evals.extend(next.iter().copied().zip(res));
    }
    out.solves += evals.len();

    // 3. The chosen point.
    let (ibest, fbest) = best(&evals);
    out.search = evals.iter().map(|(_, e)| e.point.clone()).collect();
    if !fbest.is_finite() {
        out.status = evals[ibest].1.point.status;
        out.diagnosis = Some(format!(
            "no gamma in [{:.6}, {:.6}] gave a solved program (last status: {}); check the solver settings",
            gamma_min,
            gamma_of(evals.iter().map(|(u, _)| *u).fold(f64::NEG_INFINITY, f64::max)),
            out.search.last().map(|p| p.status.as_str()).unwrap_or("none")
        ));
        out.seconds = t0.elapsed().as_secs_f64();
        return Ok(out);
    }
    let (_, mut chosen) = evals.swap_remove(ibest);
    // Polish: re-solve the chosen gamma more tightly; keep it if it solved.
    let polished = evaluate_with(
        problem,
        chosen.point.gamma,
        problem.solver.tolerance.min(POLISH_TOLERANCE),
    )?;
    out.solves += 1;
    if polished.point.status == SynthesisStatus::Optimal {
        chosen = polished;
    }
    out.constraint_violation = Some(chosen.violation);
    let resp = chosen.response.expect("a finite score has a response");
    out.status = chosen.point.status;
    out.gamma = Some(chosen.point.gamma);
    out.objective = chosen.point.objective;
    out.norms = Some(problem.norms(&resp));
    out.certificate = Some(problem.certificate(&resp)?);
    out.response = Some(resp);
    out.seconds = t0.elapsed().as_secs_f64();
    Ok(out)
}

/// Index and score of the best evaluation (ties: the earliest).
fn best(evals: &[(f64, Eval)]) -> (usize, f64) {
    let mut ib = 0;
    let mut fb = f64::INFINITY;
    for (i, (_, e)) in evals.iter().enumerate() {
        let f = score(e);
        if f < fb {
            fb = f;
            ib = i;
        }
    }
    (ib, fb)
}

/// Explain why no `gamma` is feasible: the smallest achievable left-hand side of the robustness
/// row, and the smallest achievable `||Phi_xe||`.
fn diagnose(problem: &RobustProblem, solves: &mut usize) -> Result<String, RobustError> {
    let lhs = problem.row_minimum_program()?;
    let s = synthesize(&lhs, &problem.solver)?;
    *solves += 1;
    if !s.status.has_solution() {
        return Ok(format!(
            "no FIR response of horizon {} exists (status {}): {}",
            problem.horizon,
            s.status,
            s.diagnosis.unwrap_or_default()
        ));
    }
    let (xe, _) = problem.blocks();
    let minxe = SynthesisProblem::new(
        problem.system.clone(),
        problem.horizon,
        problem.feedthrough,
        Objective::L1(xe),
        vec![],
    )?;
    let sx = synthesize(&minxe, &problem.solver)?;
    *solves += 1;
    let ErrorModel { slope, r0, radius } = problem.model;
    let mut msg = format!(
        "the robustness condition cannot be met: the smallest achievable (S + R0/r)||Phi_xe|| + (Delta_ref/r)||[I 0] Phi_xw H|| + r_ref/r is {:.6} > 1 (S = {slope}, R0 = {r0}, r = {radius})",
        s.objective
    );
    if sx.status.has_solution() && sx.objective > 0.0 {
        let need = (1.0 - problem.task.r_ref / radius) / sx.objective;
        msg.push_str(&format!(
            "; the smallest achievable ||Phi_xe||_L1 is {:.6}, so even with perfect tracking the perception map needs S + R0/r < {:.6} (now {:.6}): reduce the slope or training error, or enlarge the radius",
            sx.objective,
            need,
            slope + r0 / radius
        ));
    }
    Ok(msg)
}

/// A nominal controller (Section 5's comparison): designed as if the perception error were an
/// ordinary bounded (L1) or Gaussian (LQG) sensor noise of size `eps_e`, ignoring that it grows
/// away from the training data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NominalDesign {
    /// How the design ended: the verified solver status for nominal L1 (`optimal` only when the
    /// solve succeeded and passed the post-solve verification), `optimal` for the Riccati LQG.
    pub status: SynthesisStatus,
    /// Its FIR system response (`None` when the nominal L1 program was not solved; for LQG: the
    /// closed-loop impulse responses truncated at `horizon`, for display and simulation only:
    /// the certificate uses [`NominalDesign::infinite_norms`]).
    pub response: Option<FirResponse>,
    /// The state-space controller (LQG), when the design has one.
    pub state_space: Option<sightline_lti::StateSpaceController>,
    /// The design's objective value: the L1 norm, or the steady-state LQG cost (`NaN` when not
    /// solved).
    pub objective: f64,
    /// Theorem 4.1 for this controller under the problem's error model; `None` when there is
    /// no response, or (LQG) when no proven infinite-horizon norm could be computed (see
    /// `diagnosis`).
    pub certificate: Option<Certificate>,
    /// LQG: the infinite-horizon norms of the closed loop with their proven tail bounds
    /// ([`sightline_lti::closed_loop_norms`]); the certificate uses their upper bounds.
    pub infinite_norms: Option<sightline_lti::InfiniteHorizonNorms>,
    /// Why there is no response or no certificate.
    pub diagnosis: Option<String>,
    /// Process-noise regularisation added for LQG (see [`nominal_lqg`]).
    pub regularization: f64,
    /// Largest entry of the last tap of the truncated response (LQG only; 0 for FIR designs).
    pub truncation_tail: f64,
    /// Wall time of the design (seconds).
    pub seconds: f64,
}

impl NominalDesign {
    /// The certificate's norms: `||[I 0] Phi_xe||_L1` and `||[I 0] Phi_xw H||_L1`, over the
    /// infinite horizon (upper bounds) for LQG, of the FIR response otherwise.
    pub fn certificate_norms(&self, problem: &RobustProblem) -> Option<RobustNorms> {
        match (&self.infinite_norms, &self.response) {
            (Some(n), _) => Some(RobustNorms {
                phi_xe_l1: n.phi_xe_tracked.upper,
                phi_xw_h_tracking_l1: n.phi_xw_h_tracked.upper,
            }),
            (None, Some(r)) if self.state_space.is_none() => Some(problem.norms(r)),
            _ => None,
        }
    }
}

/// Nominal L1: minimise `||diag(Q^1/2, R^1/2) Phi diag(Delta_ref H, eps_e I)||_L1` without the
/// robustness constraints. The solver's verified status is returned as is: a program that was
/// not solved gives `response = None` with the status and the synthesis layer's diagnosis.
pub fn nominal_l1(problem: &RobustProblem, eps_e: f64) -> Result<NominalDesign, RobustError> {
    let t0 = Instant::now();
    if !(eps_e.is_finite() && eps_e >= 0.0) {
        return Err(bad("eps_e", eps_e, "a finite noise scale >= 0"));
    }
    let sp = SynthesisProblem::new(
        problem.system.clone(),
        problem.horizon,
        problem.feedthrough,
        Objective::L1(problem.weighted(eps_e)),
        vec![],
    )?;
    let s = synthesize(&sp, &problem.solver)?;
    let response = if s.status.has_solution() {
        s.response
    } else {
        None
    };
    let certificate = match &response {
        Some(r) => Some(problem.certificate(r)?),
        None => None,
    };
    Ok(NominalDesign {
        status: s.status,
        certificate,
        diagnosis: s.diagnosis.or_else(|| {
            response.is_none().then(|| {
                format!(
                    "the nominal L1 program ended with status {} and no response",
                    s.status
                )
            })
        }),
        response,
        state_space: None,
        objective: if s.status.has_solution() {
            s.objective
        } else {
            f64::NAN
        },
        infinite_norms: None,
        regularization: 0.0,
        truncation_tail: 0.0,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Nominal LQG from the Riccati equations: LQR with `(Q, R)` and a steady-state Kalman filter
/// for process noise `w ~ N(0, Delta_ref^2 I)` through `H` and sensor noise `e ~ N(0, eps_e^2 I)`
/// (predictor form for a strictly proper problem, current-estimate form with feedthrough).
///
/// In the waypoint tracking-error form `H = -C^T` excites the positions only: the velocity modes
/// (on the unit circle) are never driven, and the Kalman DARE has no stabilising solution (the
/// infimum is not attained). A regularisation `delta * I` is then added to the process-noise
/// covariance, starting at `1e-9 * max(Delta_ref^2, eps_e^2, 1e-12)` and growing tenfold until the
/// DARE is solvable; the value used is reported.
pub fn nominal_lqg(problem: &RobustProblem, eps_e: f64) -> Result<NominalDesign, RobustError> {
    use sightline_lti::lqg::{lqg_current, lqg_predictor};
    let t0 = Instant::now();
    if !(eps_e.is_finite() && eps_e > 0.0) {
        return Err(bad(
            "eps_e",
            eps_e,
            "a finite noise scale > 0 (the Kalman filter needs sensor noise)",
        ));
    }
    let sys = &problem.system;
    let (n, p) = (sys.n(), sys.p());
    let q = &problem.q_sqrt * &problem.q_sqrt;
    let r = &problem.r_sqrt * &problem.r_sqrt;
    let sw0 = Mat::identity(sys.nw(), sys.nw()) * problem.task.delta_ref.powi(2);
    let v = Mat::identity(p, p) * eps_e.powi(2);
    let scale = problem.task.delta_ref.powi(2).max(eps_e.powi(2)).max(1e-12);
    let mut reg = 0.0;
    let mut last_err = None;
    for k in 0..=12 {
        // With regularisation the plant's disturbance matrix becomes [H, I] and the covariance
        // blkdiag(Sw, delta I).
        let (plant, sw) = if k == 0 {
            (sys.clone(), sw0.clone())
        } else {
            reg = scale * 1e-9 * 10f64.powi(k - 1);
            let mut haug = Mat::zeros(n, sys.nw() + n);
            haug.view_mut((0, 0), (n, sys.nw())).copy_from(sys.h());
            haug.view_mut((0, sys.nw()), (n, n)).fill_with_identity();
            let plant = StateSpace::new(
                sys.a().clone(),
                sys.b().clone(),
                sys.c().clone(),
                Some(haug),
            )?;
            let sw = sightline_lti::matrix::block_diag(&[&sw0, &(Mat::identity(n, n) * reg)]);
            (plant, sw)
        };
        let lqg = if problem.feedthrough {
            lqg_current(&plant, &q, &r, &sw, &v)
        } else {
            lqg_predictor(&plant, &q, &r, &sw, &v)
        };
        match lqg {
            Ok(l) => {
                let ctrl = l.controller();
                let cost = sightline_lti::closed_loop::h2_cost(sys, &ctrl, &q, &r, &sw0, &v)?;
                let cl =
                    sightline_lti::response::closed_loop_responses(sys, &ctrl, problem.horizon)?;
                let response = FirResponse {
                    horizon: problem.horizon,
                    feedthrough: problem.feedthrough,
                    phi_xw: cl.phi_xw,
                    phi_xe: cl.phi_xe,
                    phi_uw: cl.phi_uw,
                    phi_ue: cl.phi_ue,
                };
                let tail = [
                    &response.phi_xw,
                    &response.phi_xe,
                    &response.phi_uw,
                    &response.phi_ue,
                ]
                .iter()
                .map(|v| sightline_lti::matrix::max_abs(&v[problem.horizon]))
                .fold(0.0, f64::max);
                // The closed loop is IIR: certify with infinite-horizon norms (proven tail
                // bound), never with the truncated response.
                let settings = sightline_lti::NormSettings {
                    tracking_states: problem.task.tracking_states.clone(),
                    ..sightline_lti::NormSettings::default()
                };
                let (infinite_norms, certificate, diagnosis) =
                    match sightline_lti::closed_loop_norms(sys, &ctrl, &settings) {
                        Ok(nrm) => {
                            // The one certificate function, with the infinite-horizon upper
                            // bounds in place of the FIR norms.
                            let cert = certify_norms(
                                &problem.certificate_spec(),
                                &RobustNorms {
                                    phi_xe_l1: nrm.phi_xe_tracked.upper,
                                    phi_xw_h_tracking_l1: nrm.phi_xw_h_tracked.upper,
                                },
                            )?;
                            (Some(nrm), Some(cert), None)
                        }
                        Err(e) => (
                            None,
                            None,
                            Some(format!(
                                "not certified: no proven infinite-horizon norm: {e}"
                            )),
                        ),
                    };
                return Ok(NominalDesign {
                    status: SynthesisStatus::Optimal,
                    certificate,
                    infinite_norms,
                    diagnosis,
                    response: Some(response),
                    state_space: Some(ctrl),
                    objective: cost,
                    regularization: reg,
                    truncation_tail: tail,
                    seconds: t0.elapsed().as_secs_f64(),
                });
            }
            Err(e) => last_err = Some(e),
        }
    }
    Err(last_err.expect("at least one attempt").into())
}
