//! How far an infeasible robust program is from feasibility, in the user's terms: the largest
//! slope `S` and the largest reference distance `r_ref` for which the robustness row of Section
//! 4.3 can hold, everything else fixed.
//!
//! With `a = ||[I 0] Phi_xe||`, `b = ||[I 0] Phi_xw H||` and the bound `B = 1 - condition_margin`
//! of the robust program, the program is feasible exactly when
//!
//! ```text
//! f(S, r_ref) = min_Phi (S + R0/r) a(Phi) + (Delta_ref/r) b(Phi) + r_ref/r  <=  B
//! ```
//!
//! (the `gamma` row then holds for large enough `gamma`). `f` is one LP (`Objective::L1Sum`).
//!
//! * **`r_ref`** enters as a constant: `r_ref_max = r (B - f(S, 0))`, exact from one solve.
//! * **`S`**: `f(., r_ref)` is a minimum of affine functions of `S`, so it is concave and
//!   nondecreasing, and `a*` of a minimiser at `S_0` is a supergradient there. From a feasible
//!   `S_lo` the tangent step `S' = S_lo + (B - f(S_lo)) / a*(S_lo)` is again feasible (the
//!   function lies below its tangent), and the chord through `(S_lo, f(S_lo))` and an infeasible
//!   `(S_hi, f(S_hi))` lies below `f` on `[S_lo, S_hi]`, so its crossing of `B` bounds `S_max` from
//!   above. Iterating (Dinkelbach's method for the linear-fractional program
//!   `max (B - r_ref/r - (R0/r) a - (Delta_ref/r) b) / a`) gives a bracket
//!   `slope_max <= S_max <= slope_max_upper` in a few solves; every reported lower end was solved
//!   and found feasible.

use serde::{Deserialize, Serialize};
use sightline_sls::synthesize;

use crate::error::RobustError;
use crate::synthesis::{ErrorModel, RobustProblem};

/// The smallest left-hand side of the robustness row and the norms of its minimiser.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RowMinimum {
    /// `min_Phi (S + R0/r) a + (Delta_ref/r) b + r_ref/r`, recomputed from the minimiser's norms.
    pub lhs: f64,
    /// `a = ||[I 0] Phi_xe||_L1` of the minimiser.
    pub phi_xe_l1: f64,
    /// `b = ||[I 0] Phi_xw H||_L1` of the minimiser.
    pub phi_xw_h_tracking_l1: f64,
}

/// The limits of [`feasibility_limits`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeasibilityLimits {
    /// The bound `B = 1 - condition_margin` of the robustness row.
    pub bound: f64,
    /// The row at the problem's own model and task.
    pub at_model: RowMinimum,
    /// `r (B - f(S, 0))`: the program is feasible exactly for `r_ref <= r_ref_max` (with `S`,
    /// `R0`, `r`, `Delta_ref` fixed); `<= 0` when no reference distance is small enough.
    pub r_ref_max: f64,
    /// The row at `S = 0` (the task and `R0` alone).
    pub at_zero_slope: RowMinimum,
    /// The largest slope found feasible (solved; `None` when even `S = 0` is infeasible).
    pub slope_max: Option<f64>,
    /// A proven upper bound on the largest feasible slope (the chord bound; `None` with
    /// `slope_max`, or when the program is feasible at the model's slope).
    pub slope_max_upper: Option<f64>,
    /// LP solves used.
    pub solves: usize,
}

/// `f` at `problem` (module docs): one LP, verified by recomputing the left-hand side from the
/// minimiser's norms. `Ok(None)` when no FIR response of the horizon exists.
pub fn robustness_row_minimum(problem: &RobustProblem) -> Result<Option<RowMinimum>, RobustError> {
    let lhs = problem.row_minimum_program()?;
    let s = synthesize(&lhs, &problem.solver)?;
    let Some(resp) = s.response.as_ref().filter(|_| s.status.has_solution()) else {
        return Ok(None);
    };
    let n = problem.norms(resp);
    let ErrorModel { slope, r0, radius } = problem.model;
    let value = (slope + r0 / radius) * n.phi_xe_l1
        + problem.task.delta_ref / radius * n.phi_xw_h_tracking_l1
        + problem.task.r_ref / radius;
    if !value.is_finite() {
        return Err(RobustError::Numerical {
            stage: "robustness-row minimum",
            detail: format!("the minimiser's left-hand side is {value}"),
        });
    }
    Ok(Some(RowMinimum {
        lhs: value,
        phi_xe_l1: n.phi_xe_l1,
        phi_xw_h_tracking_l1: n.phi_xw_h_tracking_l1,
    }))
}

fn with_slope(problem: &RobustProblem, slope: f64) -> RobustProblem {
    let mut p = problem.clone();
    p.model.slope = slope;
    p
}

fn no_response(problem: &RobustProblem) -> RobustError {
    RobustError::Numerical {
        stage: "feasibility limits",
        detail: format!(
            "no FIR response of horizon {} exists for this plant (the LP of the robustness row \
             has no solution); lengthen the horizon",
            problem.horizon
        ),
    }
}

/// The limits of the robust program (module docs). `rel_tol` is the relative width at which the
/// slope bracket stops (e.g. `1e-6`); at most `max_solves` LPs are used for it.
pub fn feasibility_limits(
    problem: &RobustProblem,
    rel_tol: f64,
    max_solves: usize,
) -> Result<FeasibilityLimits, RobustError> {
    problem.validate()?;
    let bound = 1.0 - problem.search.condition_margin;
    let r = problem.model.radius;
    let at_model = robustness_row_minimum(problem)?.ok_or_else(|| no_response(problem))?;
    let zero = with_slope(problem, 0.0);
    let at_zero = robustness_row_minimum(&zero)?.ok_or_else(|| no_response(problem))?;
    let mut solves = 2;
    // f(S, 0) = f(S, r_ref) - r_ref / r.
    let r_ref_max = r * (bound - (at_model.lhs - problem.task.r_ref / r));
    let s_meas = problem.model.slope;
    let (slope_max, slope_max_upper) = if at_zero.lhs > bound {
        (None, None)
    } else if at_model.lhs <= bound {
        (Some(s_meas), None)
    } else {
        // Bracket [lo, upper] with f(lo) <= bound < f(hi).
        let (mut lo, mut f_lo, mut a_lo) = (0.0, at_zero.lhs, at_zero.phi_xe_l1);
        let (mut hi, mut f_hi) = (s_meas, at_model.lhs);
        let chord = |lo: f64, f_lo: f64, hi: f64, f_hi: f64| {
            lo + (bound - f_lo) * (hi - lo) / (f_hi - f_lo)
        };
        let mut upper = chord(lo, f_lo, hi, f_hi);
        while solves < max_solves && upper - lo > rel_tol * upper.abs().max(1e-12) {
            let newton = if a_lo > 0.0 {
                lo + (bound - f_lo) / a_lo
            } else {
                f64::INFINITY
            };
            // The tangent step (feasible in exact arithmetic); bisect if it leaves the bracket
            // or would not move.
            let next = if newton.is_finite() && newton > lo && newton < upper {
                // Step a hair inside so that rounding in the LP does not put it just outside.
                lo + (newton - lo) * (1.0 - 0.1 * rel_tol)
            } else {
                0.5 * (lo + upper)
            };
            let m = robustness_row_minimum(&with_slope(problem, next))?
                .ok_or_else(|| no_response(problem))?;
            solves += 1;
            if m.lhs <= bound {
                lo = next;
                f_lo = m.lhs;
                a_lo = m.phi_xe_l1;
            } else {
                hi = next;
                f_hi = m.lhs;
            }
            upper = upper.min(chord(lo, f_lo, hi, f_hi)).max(lo);
        }
        (Some(lo), Some(upper))
    };
    Ok(FeasibilityLimits {
        bound,
        at_model,
        r_ref_max,
        at_zero_slope: at_zero,
        slope_max,
        slope_max_upper,
        solves,
    })
}
