//! Errors of the LTI layer.

/// Bad input to an LTI routine, or a Riccati equation without the solution asked for.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LtiError {
    /// A matrix has the wrong shape.
    #[error("{what} has shape {got_rows}x{got_cols}, expected {expected}")]
    DimensionMismatch {
        /// Which matrix.
        what: String,
        /// The expected shape, in words (for example `"4x4 (n x n)"`).
        expected: String,
        /// Rows received.
        got_rows: usize,
        /// Columns received.
        got_cols: usize,
    },
    /// A NaN or infinite entry.
    #[error("{what}[{row}][{col}] = {value} is not finite; every entry must be a finite number")]
    NonFinite {
        /// Which matrix.
        what: String,
        /// Row of the entry.
        row: usize,
        /// Column of the entry.
        col: usize,
        /// The value found.
        value: f64,
    },
    /// A matrix that must be symmetric positive (semi)definite is not.
    #[error("{what} must be symmetric positive {kind}: {detail}")]
    NotPositive {
        /// Which matrix.
        what: String,
        /// `"definite"` or `"semidefinite"`.
        kind: String,
        /// What was found (asymmetry or the smallest eigenvalue).
        detail: String,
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
    /// A matrix that must be stable (spectral radius below one) is not.
    #[error(
        "{what} has spectral radius {spectral_radius} >= 1: a stable matrix (all eigenvalues strictly \
         inside the unit circle) is required; {hint}"
    )]
    NotStable {
        /// Which matrix.
        what: String,
        /// Its spectral radius `max |lambda_i|`.
        spectral_radius: f64,
        /// What would fix it.
        hint: String,
    },
    /// The eigenvalue (real Schur) iteration did not converge.
    #[error("eigenvalues of {what} could not be computed: the Schur iteration did not converge")]
    EigenvalueFailure {
        /// Which matrix.
        what: String,
    },
    /// A plant that is not of the waypoint (position-reference) form was given to
    /// [`crate::tracking_error_form`].
    #[error(
        "plant is not of waypoint-tracking form: {condition} fails with max |entry| = {max_abs_residual} \
         (tolerance {tolerance}); {why}"
    )]
    NotWaypointForm {
        /// The violated identity, for example `"(A - I) C^T = 0"`.
        condition: String,
        /// Largest absolute entry of the residual of that identity.
        max_abs_residual: f64,
        /// The tolerance it was compared with.
        tolerance: f64,
        /// Why the identity is needed.
        why: String,
    },
    /// A sequence (of disturbances, errors, ...) has the wrong length.
    #[error("{what} has length {got}, expected {expected}")]
    LengthMismatch {
        /// Which sequence (for example `"w[3]"` or `"e"`).
        what: String,
        /// The length required.
        expected: usize,
        /// The length received.
        got: usize,
    },
    /// No stabilising solution of a Riccati equation exists (or none was found).
    #[error("Riccati equation has no stabilising solution: {reason}")]
    NoStabilizingSolution {
        /// What went wrong (non-convergence, residual, unstable closed loop, ...).
        reason: String,
    },
}
