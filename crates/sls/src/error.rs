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
    /// No system response satisfies the constraints (certificate of infeasibility found).
    Infeasible,
    /// The objective is unbounded below (cannot happen for norm objectives; kept for completeness).
    Unbounded,
    /// The iteration limit was reached.
    IterationLimit,
    /// The time limit was reached.
    TimeLimit,
    /// The solver stopped on a numerical error or lack of progress.
    NumericalError,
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
        }
    }
}

impl std::fmt::Display for SynthesisStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}
