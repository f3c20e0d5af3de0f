//! Certificates for a known reference and for two-degree-of-freedom plans, and the structural
//! lower bounds of the double integrator that make the waypoint form of Proposition 4.3
//! infeasible at practical step sizes.
//!
//! # Why the waypoint term is too large: two closed-form lower bounds
//!
//! Take the double integrator, one axis (the axes decouple), `A = [[1, dt], [0, 1]]`,
//! `B = [0; b]`, `C = [1 0]`, and a strictly proper FIR controller (`D = Phi_ue(0) = 0`). Write
//! `g(t) = Phi_xw(t)_{pp}` (position from a position disturbance) and
//! `h(t) = Phi_xe(t)_{pp}` (position from a position-measurement error). The achievability
//! equations (see [`sightline_sls::FirResponse`]) give
//!
//! * `Phi_xw(1) = I`, so `g(1) = 1`; `Phi_uw(1) = D C = 0`, so `Phi_xw(2) = A`, `g(2) = 1`;
//!   `Phi_xw(3) = A^2 + B Phi_uw(2)` and the position row of `B` is zero, so `g(3) = (A^2)_pp = 1`.
//! * The column family `Phi_xw(t+1) = Phi_xw(t) A + Phi_xe(t) C`, entry `(p, v)`:
//!   `Phi_xw(t+1)_pv = dt g(t) + Phi_xw(t)_pv` (the `(p, v)` entry of `Phi_xe C` is zero). Summed
//!   over `t = 1..T` with `Phi_xw(1)_pv = 0` and `Phi_xw(T+1) = 0`: `sum_t g(t) = 0`.
//! * Entry `(p, p)` of the same family: `g(t+1) = g(t) + h(t)`, so `h(t) = g(t+1) - g(t)`.
//!
//! Hence `sum_t |g(t)| >= 3 + |sum_{t>=4} g(t)| = 6`: **`||[I 0] Phi_xw H||_L1 >= 6`** for every
//! achievable FIR response (`H = -C^T`, the waypoint form), whatever the controller. The row of
//! Proposition 4.3 then needs `Delta_ref < r / 6`. And `sum_t |h(t)|` is the total variation of
//! `g` from `g(3) = 1` to `g(T+1) = 0` through `T - 3` values `g(4..T)` that sum to `-3`, so their
//! minimum is at most `-3/(T-3)` and **`||C Phi_xe||_L1 >= 1 + 6/(T-3)`** whenever the
//! perception error is measured in position only. [`WAYPOINT_LAG_LOWER_BOUND`] and
//! [`position_error_gain_lower_bound`] state them; `tests/reference.rs` checks both against
//! synthesised responses and a Riccati (LQG) closed loop.
//!
//! # The known reference (one degree of freedom)
//!
//! Tracking-error form `x_k = xi_k - C^T r_k`, `x_{k+1} = A x_k + B u_k + H w_k`, `H = -C^T`,
//! `w_k = r_{k+1} - r_k`. The rollout's reference is `r_k = c_k + o + n_k`: a known centre line
//! `c_k`, a per-rollout offset `||o|| <= rho` and noise `||n_k|| <= eps`; the start is
//! `x_0 in x0 + box(b)`. With `x_0` entering as `w_{-1}` (index convention of
//! [`sightline_sls::FirResponse`]), the nominal (error-free) trajectory is
//!
//! ```text
//! x_hat_k = Phi_xw(k+1) x_0 + sum_{j=0}^{k-1} Phi_xw(k-j) H w_j,
//! ```
//!
//! linear in `Phi`. The tracked position is `P xi_k = r_k + P x_k` (`P = [I 0]`, the tracked
//! rows). Given training points `x_{d,k}` assigned to the steps *before the run*,
//!
//! ```text
//! ||P xi_hat_k - x_{d,k}|| <= max_i |c_k - x_{d,k} + P x_hat_k|_i         (x_hat from x0 and c)
//!                             + sum_j |P Phi_xw(k+1)|_ij b_j              (start box, worst case)
//!                             + eps sum_s sum_j |G(s)|_ij + rho           (noise and offset)
//! ```
//!
//! where `G(0) = I + P Phi_xw(1) H`, `G(s) = P (Phi_xw(s+1) - Phi_xw(s)) H` is the response of
//! the position to the noise `n` (which enters both `r_k` and `w`). The maximum over `k` and `i`
//! of this sum is `nu(Phi)`. Each term is the exact worst case of its own input; their sum bounds
//! the worst case of the total.
//!
//! # Two degrees of freedom
//!
//! A plan `x_plan` that the plant follows exactly (`x_plan(k+1) = A x_plan(k) + B u_ff(k)`), and
//! the feedback `K` on `y - C x_plan`. With `dx = x - x_plan` the loop is the ordinary one,
//! `dx_{k+1} = A dx_k + B K(C dx_k + e_k)`, `dx_0 in d0 + box(b)`: the reference does not drive
//! it. So `P x_k - x_{d,k} = (P x_plan(k) - x_{d,k}) + P Phi_xw(k+1) dx_0 + (P Phi_xe e)_k`, and
//!
//! ```text
//! nu(Phi) = max_{k,i} |P x_plan(k) - x_{d,k} + P Phi_xw(k+1) d0|_i + sum_j |P Phi_xw(k+1)|_ij b_j.
//! ```
//!
//! # The variant of Theorem 4.1
//!
//! Let `x_{d,k}` be fixed before the run, `e` be `S`-slope bounded on `B_r(x_{d,k})` with
//! `||e(x_{d,k})|| <= R0` (Lemma 3.1), and `(S + R0/r) ||P Phi_xe|| + nu/r <= 1`, `S ||P Phi_xe||
//! < 1`. Claim: for every `k`, `||P x_k - x_{d,k}|| <= B := (nu + R0 ||P Phi_xe||) / (1 - S
//! ||P Phi_xe||) <= r` and `||e_k|| <= gamma := (S nu + R0) / (1 - S ||P Phi_xe||)`.
//! *Proof (induction on `k`).* Suppose `||e_j|| <= gamma` for `j < k`. Then
//! `||P x_k - x_{d,k}|| <= nu + ||P Phi_xe|| sup_{j<k} ||e_j|| <= nu + ||P Phi_xe|| gamma = B`
//! (`e_j` enters `x_k` only for `j < k`: the response is strictly causal in `e`, `Phi_xe(0) = 0`).
//! By the row, `B <= r`, so `P x_k` lies in `B_r(x_{d,k})` and
//! `||e_k|| <= R0 + S ||P x_k - x_{d,k}|| <= R0 + S B = gamma`, the last equality being
//! `R0 (1 - S X) + S nu + S R0 X = S nu + R0` over `1 - S X` (`X = ||P Phi_xe||`). The base case
//! is the same argument with no past errors. Only `nu` (the worst case over the start box, the
//! noise and the offset) and the fixed assignment enter; the alias-free slope is used only inside
//! `B_r(x_{d,k})`. The printed eq. (10), `(nu + R0)/(1 - S X)`, is looser when `S < 1` and not
//! a bound when `S > 1` (see [`crate::certificate`]). [`Certificate::gamma`] and
//! [`Certificate::radius_bound`] are these `gamma` and `B`.
//!
//! # The periodic case
//!
//! For an FIR response of horizon `T` and a reference (or plan) of period `L`, the start terms
//! vanish for `k >= T` (`Phi_xw(k+1) = 0`) and `x_hat_k` depends only on `w_{k-T..k-1}`, which is
//! `L`-periodic for `k >= T`: steps `k < T + L` cover every step of an unbounded run.

use serde::{Deserialize, Serialize};
use sightline_lti::{Mat, StateSpace};
use sightline_sls::FirResponse;

use crate::certificate::{certify, tracking_selection, Certificate, CertificateInputs};
use crate::certificate::{NominalCloseness, RobustNorms};
use crate::error::RobustError;
use crate::synthesis::{robust_synthesis, ErrorModel, RobustProblem, RobustSynthesis};

/// `||[I 0] Phi_xw H||_L1 >= 6` for the double integrator in waypoint form with a strictly
/// proper FIR controller (module docs).
pub const WAYPOINT_LAG_LOWER_BOUND: f64 = 6.0;

/// `1 + 6/(T - 3)`: the lower bound on `||C Phi_xe||_L1` of the double integrator with a
/// strictly proper FIR controller of horizon `T >= 4` (module docs); `None` for `T < 4`.
pub fn position_error_gain_lower_bound(horizon: usize) -> Option<f64> {
    (horizon >= 4).then(|| 1.0 + 6.0 / (horizon as f64 - 3.0))
}

/// The start set: `x_0` (tracking error, or deviation from the plan's start) in
/// `centre + box(half_width)`, entrywise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartSet {
    /// The nominal start `x0` (`n` entries).
    pub centre: Vec<f64>,
    /// Half-widths `b >= 0` of the box (`n` entries).
    pub half_width: Vec<f64>,
}

impl StartSet {
    /// The box `centre + [-b, b]`.
    pub fn new(centre: Vec<f64>, half_width: Vec<f64>) -> Result<Self, RobustError> {
        let s = Self { centre, half_width };
        s.validate(s.centre.len())?;
        Ok(s)
    }

    fn validate(&self, n: usize) -> Result<(), RobustError> {
        for (what, v) in [
            ("start_set.centre", &self.centre),
            ("start_set.half_width", &self.half_width),
        ] {
            if v.len() != n {
                return Err(RobustError::DimensionMismatch {
                    what,
                    expected: n,
                    got: v.len(),
                });
            }
        }
        if let Some(v) = self.centre.iter().find(|v| !v.is_finite()) {
            return Err(RobustError::InvalidParameter {
                name: "start_set.centre",
                value: *v,
                expected: "finite entries",
            });
        }
        if let Some(v) = self
            .half_width
            .iter()
            .find(|v| !(v.is_finite() && **v >= 0.0))
        {
            return Err(RobustError::InvalidParameter {
                name: "start_set.half_width",
                value: *v,
                expected: "finite entries >= 0",
            });
        }
        Ok(())
    }
}

/// A known reference: the centre line `c_k` in the tracked coordinates, and the bounds of what
/// the run adds to it (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KnownReference {
    /// `c_k`, one row per step, each with one entry per tracked state (and per column of `H`).
    pub points: Vec<Vec<f64>>,
    /// `true`: `c_{k} = c_{k mod L}` for every `k` (`L = points.len()`).
    pub periodic: bool,
    /// `eps >= 0`: `||n_k||_inf <= eps`.
    pub noise: f64,
    /// `rho >= 0`: `||o||_inf <= rho`.
    pub offset: f64,
}

/// A two-degree-of-freedom plan as the certificate sees it: the plant states it follows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanTrajectory {
    /// `x_plan(k)`, one full state (`n` entries) per step.
    pub states: Vec<Vec<f64>>,
    /// `true`: the plan repeats with period `states.len()`.
    pub periodic: bool,
}

/// `nu(Phi)` and where it comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClosenessBound {
    /// `nu = max_{k,i}` of the sum of the terms below (module docs).
    pub nu: f64,
    /// Step `k` attaining it.
    pub worst_step: usize,
    /// Largest nominal term `|c_k - x_{d,k} + P x_hat_k|` (1-DOF) or `|P x_plan(k) - x_{d,k} +
    /// P Phi_xw(k+1) d0|` (2-DOF) over all steps.
    pub nominal: f64,
    /// Largest start-box term over all steps.
    pub start: f64,
    /// `eps ||G||_L1` (0 for a plan).
    pub noise: f64,
    /// `rho` (0 for a plan).
    pub offset: f64,
    /// Steps evaluated (`T + L` periodic, the reference's length otherwise).
    pub steps: usize,
}

fn mat_vec(m: &Mat, v: &[f64]) -> Vec<f64> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)] * v[j]).sum())
        .collect()
}

fn check_rows(what: &'static str, rows: &[Vec<f64>], width: usize) -> Result<(), RobustError> {
    if rows.is_empty() {
        return Err(RobustError::Empty {
            what,
            fix: "give at least one step",
        });
    }
    for (k, row) in rows.iter().enumerate() {
        if row.len() != width {
            return Err(RobustError::SampleDimension {
                what,
                index: k,
                expected: width,
                got: row.len(),
            });
        }
        if let Some((j, v)) = row.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(RobustError::NonFiniteSample {
                what,
                index: k,
                component: j,
                value: *v,
            });
        }
    }
    Ok(())
}

/// `P Phi_xw(t)` for `t = 0..=T` (zero past `T`).
fn tracked_xw(sel: &Mat, response: &FirResponse, t: usize) -> Option<Mat> {
    response.phi_xw.get(t).map(|f| sel * f)
}

/// Steps to evaluate: `T + L` for a periodic sequence of length `L`, `L` otherwise.
fn eval_steps(horizon: usize, len: usize, periodic: bool) -> usize {
    if periodic {
        horizon + len
    } else {
        len
    }
}

/// The start-box term of row `i` at step `k`: `sum_j |P Phi_xw(k+1)|_ij b_j`, and the nominal
/// start response `P Phi_xw(k+1) x0`.
fn start_terms(
    sel: &Mat,
    response: &FirResponse,
    start: &StartSet,
    k: usize,
) -> (Vec<f64>, Vec<f64>) {
    match tracked_xw(sel, response, k + 1) {
        Some(m) => {
            let box_term = (0..m.nrows())
                .map(|i| {
                    (0..m.ncols())
                        .map(|j| m[(i, j)].abs() * start.half_width[j])
                        .sum()
                })
                .collect();
            (mat_vec(&m, &start.centre), box_term)
        }
        None => (vec![0.0; sel.nrows()], vec![0.0; sel.nrows()]),
    }
}

/// The nominal tracked positions of the known-reference loop, `c_k + P x_hat_k` for
/// `k < steps` (module docs), from the start `x0`. These are the points a training assignment
/// is made for.
pub fn known_reference_nominal(
    system: &StateSpace,
    response: &FirResponse,
    tracking_states: Option<&[usize]>,
    reference: &KnownReference,
    x0: &[f64],
) -> Result<Vec<Vec<f64>>, RobustError> {
    let sel = tracking_selection(system.n(), tracking_states)?;
    let s = sel.nrows();
    if system.nw() != s {
        return Err(RobustError::DimensionMismatch {
            what: "columns of H (the reference's coordinates, one per tracked state)",
            expected: s,
            got: system.nw(),
        });
    }
    check_rows("reference point", &reference.points, s)?;
    if x0.len() != system.n() {
        return Err(RobustError::DimensionMismatch {
            what: "start state x0",
            expected: system.n(),
            got: x0.len(),
        });
    }
    let len = reference.points.len();
    let steps = eval_steps(response.horizon, len, reference.periodic);
    let c = |k: usize| -> &[f64] {
        if reference.periodic {
            &reference.points[k % len]
        } else {
            &reference.points[k.min(len - 1)]
        }
    };
    // P Phi_xw(t) H for t = 1..=T.
    let ph: Vec<Mat> = (0..=response.horizon)
        .map(|t| &sel * &response.phi_xw[t] * system.h())
        .collect();
    let w: Vec<Vec<f64>> = (0..steps)
        .map(|j| c(j + 1).iter().zip(c(j)).map(|(a, b)| a - b).collect())
        .collect();
    let mut out = Vec::with_capacity(steps);
    for k in 0..steps {
        let mut p: Vec<f64> = c(k).to_vec();
        if let Some(m) = tracked_xw(&sel, response, k + 1) {
            for (pi, v) in p.iter_mut().zip(mat_vec(&m, x0)) {
                *pi += v;
            }
        }
        // sum_{j = k-T}^{k-1} Phi_xw(k-j) H w_j.
        for j in k.saturating_sub(response.horizon)..k {
            let v = mat_vec(&ph[k - j], &w[j]);
            for (pi, vi) in p.iter_mut().zip(v) {
                *pi += vi;
            }
        }
        out.push(p);
    }
    Ok(out)
}

/// The nearest training point (inf-norm) to each of `points`: an assignment fixed before the
/// run. Brute force over `training` (`steps x points` distance evaluations).
pub fn assign_nearest(
    training: &[Vec<f64>],
    points: &[Vec<f64>],
) -> Result<Vec<Vec<f64>>, RobustError> {
    let Some(first) = training.first() else {
        return Err(RobustError::Empty {
            what: "training points",
            fix: "give the training positions the certificate is measured against",
        });
    };
    check_rows("training point", training, first.len())?;
    points
        .iter()
        .map(|p| {
            if p.len() != first.len() {
                return Err(RobustError::DimensionMismatch {
                    what: "point to assign",
                    expected: first.len(),
                    got: p.len(),
                });
            }
            let best = training
                .iter()
                .min_by(|a, b| dist_inf(a, p).total_cmp(&dist_inf(b, p)))
                .expect("non-empty");
            Ok(best.clone())
        })
        .collect()
}

fn dist_inf(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// `nu(Phi)` of the known-reference form (module docs) for the assignment `x_{d,k}` (one row per
/// evaluated step, e.g. from [`assign_nearest`] on [`known_reference_nominal`]).
pub fn known_reference_closeness(
    system: &StateSpace,
    response: &FirResponse,
    tracking_states: Option<&[usize]>,
    reference: &KnownReference,
    start: &StartSet,
    assignment: &[Vec<f64>],
) -> Result<ClosenessBound, RobustError> {
    start.validate(system.n())?;
    for (name, v) in [
        ("reference.noise", reference.noise),
        ("reference.offset", reference.offset),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(RobustError::InvalidParameter {
                name,
                value: v,
                expected: "a finite bound >= 0",
            });
        }
    }
    let nominal =
        known_reference_nominal(system, response, tracking_states, reference, &start.centre)?;
    let sel = tracking_selection(system.n(), tracking_states)?;
    let s = sel.nrows();
    check_assignment(assignment, nominal.len(), s)?;
    // The noise response G(0) = I + P Phi_xw(1) H, G(t) = P (Phi_xw(t+1) - Phi_xw(t)) H.
    let ph = |t: usize| -> Mat {
        match response.phi_xw.get(t) {
            Some(f) => &sel * f * system.h(),
            None => Mat::zeros(s, s),
        }
    };
    let mut g_rows = vec![0.0; s];
    for t in 0..=response.horizon {
        let g = if t == 0 {
            Mat::identity(s, s) + ph(1)
        } else {
            ph(t + 1) - ph(t)
        };
        for (i, acc) in g_rows.iter_mut().enumerate() {
            *acc += (0..s).map(|j| g[(i, j)].abs()).sum::<f64>();
        }
    }
    let mut out = ClosenessBound {
        nu: 0.0,
        worst_step: 0,
        nominal: 0.0,
        start: 0.0,
        noise: reference.noise * g_rows.iter().copied().fold(0.0, f64::max),
        offset: reference.offset,
        steps: nominal.len(),
    };
    for (k, (p, xd)) in nominal.iter().zip(assignment).enumerate() {
        let (_, box_term) = start_terms(&sel, response, start, k);
        for i in 0..s {
            let nom = (p[i] - xd[i]).abs();
            let total = nom + box_term[i] + reference.noise * g_rows[i] + reference.offset;
            out.nominal = out.nominal.max(nom);
            out.start = out.start.max(box_term[i]);
            if total > out.nu {
                out.nu = total;
                out.worst_step = k;
            }
        }
    }
    Ok(out)
}

fn check_assignment(assignment: &[Vec<f64>], steps: usize, s: usize) -> Result<(), RobustError> {
    if assignment.len() < steps {
        return Err(RobustError::DimensionMismatch {
            what: "training assignment (one point per evaluated step)",
            expected: steps,
            got: assignment.len(),
        });
    }
    check_rows("assigned training point", &assignment[..steps], s)
}

/// The tracked plan positions `P x_plan(k)` for `k < steps` (`T + L` periodic, `L` otherwise).
pub fn plan_positions(
    system: &StateSpace,
    horizon: usize,
    tracking_states: Option<&[usize]>,
    plan: &PlanTrajectory,
) -> Result<Vec<Vec<f64>>, RobustError> {
    let sel = tracking_selection(system.n(), tracking_states)?;
    check_rows("plan state", &plan.states, system.n())?;
    let len = plan.states.len();
    let steps = eval_steps(horizon, len, plan.periodic);
    Ok((0..steps)
        .map(|k| {
            let x = if plan.periodic {
                &plan.states[k % len]
            } else {
                &plan.states[k.min(len - 1)]
            };
            mat_vec(&sel, x)
        })
        .collect())
}

/// `nu(Phi)` of the two-degree-of-freedom form (module docs): the plan's distance from its
/// assigned training points plus the transient from the start set (deviation from the plan's
/// start).
pub fn plan_closeness(
    system: &StateSpace,
    response: &FirResponse,
    tracking_states: Option<&[usize]>,
    plan: &PlanTrajectory,
    start: &StartSet,
    assignment: &[Vec<f64>],
) -> Result<ClosenessBound, RobustError> {
    start.validate(system.n())?;
    let pos = plan_positions(system, response.horizon, tracking_states, plan)?;
    let sel = tracking_selection(system.n(), tracking_states)?;
    let s = sel.nrows();
    check_assignment(assignment, pos.len(), s)?;
    let mut out = ClosenessBound {
        nu: 0.0,
        worst_step: 0,
        nominal: 0.0,
        start: 0.0,
        noise: 0.0,
        offset: 0.0,
        steps: pos.len(),
    };
    for (k, (p, xd)) in pos.iter().zip(assignment).enumerate() {
        let (centre_resp, box_term) = start_terms(&sel, response, start, k);
        for i in 0..s {
            let nom = (p[i] - xd[i] + centre_resp[i]).abs();
            out.nominal = out.nominal.max(nom);
            out.start = out.start.max(box_term[i]);
            let total = nom + box_term[i];
            if total > out.nu {
                out.nu = total;
                out.worst_step = k;
            }
        }
    }
    Ok(out)
}

/// A certificate of the known-reference or two-degree-of-freedom form: Theorem 4.1's variant
/// (module docs) with `nu` in place of the waypoint bound.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferenceCertificate {
    /// `nu(Phi)` and its terms.
    pub closeness: ClosenessBound,
    /// Theorem 4.1 with `||xhat - x_d|| = nu`: `condition_lhs` is the row's left-hand side,
    /// `radius_bound` is `B`, `gamma` the error bound.
    pub certificate: Certificate,
}

/// Theorem 4.1's variant from `||P Phi_xe||_L1` and `nu`.
pub fn certify_closeness(
    model: &ErrorModel,
    phi_xe_l1: f64,
    closeness: ClosenessBound,
) -> Result<ReferenceCertificate, RobustError> {
    let certificate = certify(&CertificateInputs {
        slope: model.slope,
        r0: model.r0,
        radius: model.radius,
        phi_xe_l1,
        closeness: NominalCloseness::Given {
            nominal_closeness: closeness.nu,
        },
    })?;
    Ok(ReferenceCertificate {
        closeness,
        certificate,
    })
}

/// The surrogate waypoint problem whose robustness row bounds the two-degree-of-freedom row from
/// above: `H := diag(|d0| + b)`, `Delta_ref := 1`, `r_ref := plan_distance`. Since
/// `max_k sum_j |P Phi_xw(k+1)|_ij (|d0_j| + b_j) <= ||P Phi_xw diag(|d0| + b)||_L1` (a maximum
/// over steps is at most the sum over them) and `|P x_plan(k) - x_{d,k}| <= plan_distance`,
/// every response the surrogate's program accepts satisfies the exact row; the certificate is
/// then computed exactly by [`plan_closeness`]. The weighted objective takes the start box as its
/// disturbance scale.
pub fn two_dof_surrogate(
    base: &RobustProblem,
    plan_distance: f64,
    start: &StartSet,
) -> Result<RobustProblem, RobustError> {
    let n = base.system.n();
    start.validate(n)?;
    if !(plan_distance.is_finite() && plan_distance >= 0.0) {
        return Err(RobustError::InvalidParameter {
            name: "plan_distance",
            value: plan_distance,
            expected: "a finite distance >= 0",
        });
    }
    let mut h = Mat::zeros(n, n);
    for j in 0..n {
        h[(j, j)] = start.centre[j].abs() + start.half_width[j];
    }
    let sys = StateSpace::new(
        base.system.a().clone(),
        base.system.b().clone(),
        base.system.c().clone(),
        Some(h),
    )?;
    let mut p = base.clone();
    p.system = sys;
    p.task.delta_ref = 1.0;
    p.task.r_ref = plan_distance;
    Ok(p)
}

/// A two-degree-of-freedom robust synthesis and its exact certificate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TwoDofSynthesis {
    /// The synthesis of [`two_dof_surrogate`] (its certificate is the conservative surrogate's).
    pub synthesis: RobustSynthesis,
    /// The exact certificate of the returned response ([`plan_closeness`]), when one was found.
    pub certificate: Option<ReferenceCertificate>,
}

/// The robust program for a plan (module docs, [`two_dof_surrogate`]); the response found is
/// re-certified with the exact `nu`. `assignment` is as for [`plan_closeness`] (at least
/// `T + L` rows for a periodic plan).
pub fn two_dof_synthesis(
    base: &RobustProblem,
    plan: &PlanTrajectory,
    start: &StartSet,
    assignment: &[Vec<f64>],
) -> Result<TwoDofSynthesis, RobustError> {
    let tracking = base.task.tracking_states.as_deref();
    let pos = plan_positions(&base.system, base.horizon, tracking, plan)?;
    check_assignment(assignment, pos.len(), pos[0].len())?;
    let plan_distance = pos
        .iter()
        .zip(assignment)
        .map(|(p, x)| dist_inf(p, x))
        .fold(0.0, f64::max);
    let surrogate = two_dof_surrogate(base, plan_distance, start)?;
    let synthesis = robust_synthesis(&surrogate)?;
    let certificate = match &synthesis.response {
        Some(resp) => Some(certify_response_two_dof(
            base, resp, plan, start, assignment,
        )?),
        None => None,
    };
    Ok(TwoDofSynthesis {
        synthesis,
        certificate,
    })
}

/// The exact two-degree-of-freedom certificate of any FIR response under `base`'s error model
/// and tracked states.
pub fn certify_response_two_dof(
    base: &RobustProblem,
    response: &FirResponse,
    plan: &PlanTrajectory,
    start: &StartSet,
    assignment: &[Vec<f64>],
) -> Result<ReferenceCertificate, RobustError> {
    let tracking = base.task.tracking_states.as_deref();
    let nr: RobustNorms = crate::certificate::tracked_norms(&base.system, response, tracking)?;
    let cl = plan_closeness(&base.system, response, tracking, plan, start, assignment)?;
    certify_closeness(&base.model, nr.phi_xe_l1, cl)
}

/// What an adversarial audit of a two-degree-of-freedom certificate found
/// ([`audit_plan_certificate`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanAuditReport {
    /// Sequences simulated (start corners x target steps x tracked rows x signs).
    pub runs: usize,
    /// Steps of the longest sequence (`T + L` for a periodic plan).
    pub steps: usize,
    /// The certificate's state bound `B`.
    pub radius_bound: f64,
    /// The certificate's error bound `gamma`.
    pub gamma: f64,
    /// `max_k ||P x_k - x_{d,k}||_inf` over every sequence and step.
    pub worst_distance: f64,
    /// `worst_distance / B`.
    pub worst_over_bound: f64,
    /// `max_k ||e_k||_inf` over every sequence and step.
    pub worst_error: f64,
    /// `worst_error / gamma`.
    pub worst_error_over_gamma: f64,
    /// The step and tracked row the worst sequence aimed at.
    pub worst_target: (usize, usize),
    /// Whether a sequence left `B_r(x_{d,k})` (the error model's region).
    pub escaped: bool,
    /// `worst_distance > B (1 + tol)` or `worst_error > gamma (1 + tol)` or an escape: a
    /// sequence inside the certificate's assumptions broke its bound (a bug).
    pub violation: bool,
}

/// An adversarial audit of the two-degree-of-freedom certificate `cert` of `response`: the
/// deviation loop `dx_k = Phi_xw(k+1) dx_0 + sum_t Phi_xe(t) e_{k-t}` is simulated from every
/// corner of the start box, with the plan's own distances `P x_plan(k) - x_{d,k}` (not their
/// bound), and the perception errors chosen causally at the edge of the error model:
/// `e_k = (R0 + S ||P x_k - x_{d,k}||) s_k` with a sign vector `s_k` (Lemma 3.1's premise: the
/// training error `||e_d|| <= R0` of any sign, plus the slope bound). The signs are aimed at a
/// target step `K` and tracked row `i` (`s_k = sigma sign(row i of P Phi_xe(K - k))`, the
/// maximiser of the convolution at `K`), for targets spread over the `T + L` steps that cover
/// every step of a periodic run, the step where `nu` is largest, both signs `sigma` and, for
/// each, the box corner aligned with `sigma sign(row i of P Phi_xw(K + 1))` plus all other
/// corners for the worst target. Every sequence is allowed by the theorem's assumptions; when
/// the certificate holds none may exceed `B` or `gamma`.
#[allow(clippy::too_many_arguments)]
pub fn audit_plan_certificate(
    base: &RobustProblem,
    response: &FirResponse,
    plan: &PlanTrajectory,
    start: &StartSet,
    assignment: &[Vec<f64>],
    cert: &ReferenceCertificate,
    targets: usize,
    tolerance: f64,
) -> Result<Option<PlanAuditReport>, RobustError> {
    let (Some(big_b), Some(gamma)) = (cert.certificate.radius_bound, cert.certificate.gamma) else {
        return Ok(None);
    };
    let sys = &base.system;
    let n = sys.n();
    start.validate(n)?;
    let tracking = base.task.tracking_states.as_deref();
    let sel = tracking_selection(n, tracking)?;
    let s = sel.nrows();
    let pos = plan_positions(sys, response.horizon, tracking, plan)?;
    check_assignment(assignment, pos.len(), s)?;
    let steps = pos.len();
    let horizon = response.horizon;
    let p_dim = response.phi_xe[0].ncols();
    let pxe: Vec<Mat> = response.phi_xe.iter().map(|f| &sel * f).collect();
    let pxw = |t: usize| -> Option<Mat> { response.phi_xw.get(t).map(|f| &sel * f) };
    let slope = base.model.slope;
    let r0 = base.model.r0;
    let radius = base.model.radius;
    let sign = |v: f64| if v < 0.0 { -1.0 } else { 1.0 };

    // One sequence: start deviation dx0, target (K, row i, sigma).
    let simulate = |dx0: &[f64], k_target: usize, row: usize, sigma: f64| -> (f64, f64, bool) {
        let mut errs: Vec<Vec<f64>> = Vec::with_capacity(k_target + 1);
        let (mut worst_d, mut worst_e, mut escaped) = (0.0_f64, 0.0_f64, false);
        for k in 0..=k_target {
            // P dx_k.
            let mut pdx = match pxw(k + 1) {
                Some(m) => mat_vec(&m, dx0),
                None => vec![0.0; s],
            };
            for t in 1..=horizon.min(k) {
                let e = &errs[k - t];
                for (i, v) in pdx.iter_mut().enumerate() {
                    *v += (0..p_dim).map(|j| pxe[t][(i, j)] * e[j]).sum::<f64>();
                }
            }
            let d = (0..s)
                .map(|i| (pos[k][i] - assignment[k][i] + pdx[i]).abs())
                .fold(0.0, f64::max);
            worst_d = worst_d.max(d);
            if d > radius * (1.0 + tolerance) {
                escaped = true;
            }
            let mag = r0 + slope * d;
            worst_e = worst_e.max(mag);
            let lag = k_target - k;
            let e: Vec<f64> = (0..p_dim)
                .map(|j| {
                    let w = if (1..=horizon).contains(&lag) {
                        pxe[lag][(row, j)]
                    } else {
                        0.0
                    };
                    mag * sigma * sign(w)
                })
                .collect();
            errs.push(e);
        }
        (worst_d, worst_e, escaped)
    };
    let corner_aligned = |k_target: usize, row: usize, sigma: f64| -> Vec<f64> {
        let m = pxw(k_target + 1);
        (0..n)
            .map(|j| {
                let w = m.as_ref().map_or(1.0, |m| m[(row, j)]);
                start.centre[j] + start.half_width[j] * sigma * sign(w)
            })
            .collect()
    };
    let mut ks: Vec<usize> = (0..targets.max(1))
        .map(|i| ((i + 1) * steps / targets.max(1)).saturating_sub(1))
        .collect();
    ks.push(cert.closeness.worst_step.min(steps - 1));
    ks.sort_unstable();
    ks.dedup();
    let mut report = PlanAuditReport {
        runs: 0,
        steps,
        radius_bound: big_b,
        gamma,
        worst_distance: 0.0,
        worst_over_bound: 0.0,
        worst_error: 0.0,
        worst_error_over_gamma: 0.0,
        worst_target: (0, 0),
        escaped: false,
        violation: false,
    };
    let record = |r: &mut PlanAuditReport, (d, e, esc): (f64, f64, bool), k, i| {
        r.runs += 1;
        r.escaped |= esc;
        if d > r.worst_distance {
            r.worst_distance = d;
            r.worst_target = (k, i);
        }
        r.worst_error = r.worst_error.max(e);
    };
    for &k in &ks {
        for i in 0..s {
            for sigma in [1.0, -1.0] {
                let dx0 = corner_aligned(k, i, sigma);
                let out = simulate(&dx0, k, i, sigma);
                record(&mut report, out, k, i);
            }
        }
    }
    // Every corner of the start box for the worst target.
    let free: Vec<usize> = (0..n).filter(|&j| start.half_width[j] > 0.0).collect();
    if free.len() <= 12 {
        let (k, i) = report.worst_target;
        for mask in 0..(1u32 << free.len()) {
            let mut dx0 = start.centre.clone();
            for (bit, &j) in free.iter().enumerate() {
                let sg = if mask & (1 << bit) != 0 { 1.0 } else { -1.0 };
                dx0[j] += sg * start.half_width[j];
            }
            for sigma in [1.0, -1.0] {
                let out = simulate(&dx0, k, i, sigma);
                record(&mut report, out, k, i);
            }
        }
    }
    report.worst_over_bound = report.worst_distance / big_b.max(f64::MIN_POSITIVE);
    report.worst_error_over_gamma = report.worst_error / gamma.max(f64::MIN_POSITIVE);
    report.violation = report.escaped
        || report.worst_distance > big_b * (1.0 + tolerance) + tolerance * f64::EPSILON
        || report.worst_error > gamma * (1.0 + tolerance) + tolerance * f64::EPSILON;
    Ok(Some(report))
}
