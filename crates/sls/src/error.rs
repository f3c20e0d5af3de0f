//! Errors (bad input) and numerical outcomes (status) of the synthesis layer.

use serde::{Deserialize, Serialize};

/// Bad input to the synthesis layer. Numerical outcomes such as infeasibility are not errors:
/// they are a [`SynthesisStatus`] carried in the result.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SlsError {
    /// A matrix of the problem has the wrong shape.
    #[error("{what} has shape {got_rows}x{got_cols}, expected {expected}")]
    DimensionMismatch {
        /// Which matrix.
        what: String,
        /// The expected shape, in words.
        expected: String,
        /// Rows received.
        got_rows: usize,
        /// Columns received.
        got_cols: usize,
    },
    /// A scalar parameter out of range.
    #[error("{what} = {value} is invalid: {expected}")]
    InvalidParameter {
        /// Which parameter.
        what: String,
        /// The value received.
        value: f64,
        /// The accepted range, in words.
        expected: String,
    },
    /// A matrix has a NaN or infinite entry, or is not symmetric positive (semi)definite.
    #[error(transparent)]
    Lti(#[from] sightline_lti::LtiError),
    /// The conic solver rejected the problem data (a bug in the formulation if it happens).
    #[error("the conic solver rejected the problem data: {0}")]
    Solver(String),
}

/// How a synthesis ended, as a type (never a string).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum SynthesisStatus {
    /// Solved to the requested tolerance and verified after the solve.
    Optimal,
    /// Solved to reduced accuracy (the solver's `AlmostSolved`), or the post-solve verification
    /// found residuals above tolerance.
    Inaccurate,
    /// No system response satisfies the constraints: the solver's certificate of infeasibility
    /// was checked independently from the problem data (`A'y ~ 0`, `b'y < 0`, `y` in the dual
    /// cone; see the `farkas` module).
    Infeasible,
    /// The objective is unbounded below (cannot happen for norm objectives; kept for completeness).
    Unbounded,
    /// The iteration limit was reached.
    IterationLimit,
    /// The time limit was reached.
    TimeLimit,
    /// The solver stopped on a numerical error or lack of progress.
    NumericalError,
    /// The solver reported (near) infeasibility, but the independent check of its Farkas
    /// certificate (recomputed from the problem data, see the `farkas` module) failed, also after
    /// a retry at higher accuracy: the problem was not solved, and it is *not* known to be
    /// infeasible.
    NotSolved,
}

impl SynthesisStatus {
    /// `true` for [`SynthesisStatus::Optimal`].
    pub fn is_optimal(self) -> bool {
        self == Self::Optimal
    }
    /// `true` when a usable (possibly inaccurate) solution was returned.
    pub fn has_solution(self) -> bool {
        matches!(self, Self::Optimal | Self::Inaccurate)
    }
    /// A stable lower-case name (`"optimal"`, `"infeasible"`, ...), as in JSON output.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Optimal => "optimal",
            Self::Inaccurate => "inaccurate",
            Self::Infeasible => "infeasible",
            Self::Unbounded => "unbounded",
            Self::IterationLimit => "iteration_limit",
            Self::TimeLimit => "time_limit",
            Self::NumericalError => "numerical_error",
            Self::NotSolved => "not_solved",
        }
    }
}

impl std::fmt::Display for SynthesisStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Why the post-solve verification rejected a response (recomputed from the response alone).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[serde(rename_all = "snake_case", tag = "kind")]
#[non_exhaustive]
pub enum VerificationFailure {
    /// A response entry is NaN or infinite.
    #[error("{response}[{tap}][{row}][{col}] = {value} is not finite")]
    NonFiniteResponse {
        /// Which response (`phi_xw`, `phi_xe`, `phi_uw`, `phi_ue`).
        response: String,
        /// Tap (delay).
        tap: usize,
        /// Row of the entry.
        row: usize,
        /// Column of the entry.
        col: usize,
        /// The value.
        value: f64,
    },
    /// A recomputed quantity (residual, objective, constraint norm) is not finite.
    #[error("the recomputed {what} is {value}, not finite")]
    NonFiniteValue {
        /// What was recomputed.
        what: String,
        /// Its value.
        value: f64,
    },
    /// The response violates achievability beyond the tolerance.
    #[error(
        "the response violates achievability by {residual:.3e} (> {tolerance:.1e}); try a shorter \
         horizon or a looser tolerance"
    )]
    Achievability {
        /// Largest recomputed residual.
        residual: f64,
        /// The tolerance (relative tolerance times the response's scale).
        tolerance: f64,
    },
    /// A norm constraint is violated beyond the tolerance.
    #[error("constraint '{name}' is violated after the solve: {lhs:.6e} > {bound:.6e}")]
    Constraint {
        /// The constraint's name.
        name: String,
        /// Recomputed left-hand side.
        lhs: f64,
        /// Its bound.
        bound: f64,
    },
    /// The response does not have the problem's shape (taps, dimensions).
    #[error("the response does not fit the problem: {detail}")]
    Shape {
        /// What differs.
        detail: String,
    },
}
