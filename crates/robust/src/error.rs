//! The error type of the robust layer.

/// Bad input to an error-model routine.
///
/// Numerical *outcomes* (for example "the robustness condition fails") are not errors: they are
/// carried in the result (see [`crate::certificate::Verdict`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RobustError {
    /// A scalar parameter is NaN, infinite or out of its admissible range.
    #[error("parameter `{name}` = {value} is invalid: expected {expected}")]
    InvalidParameter {
        /// Name of the parameter (paper notation where there is one, e.g. `slope`, `r0`).
        name: &'static str,
        /// The value received.
        value: f64,
        /// What an admissible value looks like (e.g. `"a finite number >= 0"`).
        expected: &'static str,
    },
    /// A sample has the wrong length.
    #[error("{what} of sample {index} has length {got}, expected {expected}")]
    SampleDimension {
        /// What vector (`"state x"`, `"error e"`, ...).
        what: &'static str,
        /// Index of the offending sample.
        index: usize,
        /// Expected length.
        expected: usize,
        /// Length received.
        got: usize,
    },
    /// A sample contains a NaN or infinite entry.
    #[error(
        "{what} of sample {index} has entry {component} = {value}; every entry must be finite"
    )]
    NonFiniteSample {
        /// What vector (`"state x"`, `"error e"`, ...).
        what: &'static str,
        /// Index of the offending sample.
        index: usize,
        /// Index of the entry inside the vector.
        component: usize,
        /// The value found.
        value: f64,
    },
    /// A vector (query point, matrix, model output) has the wrong length or shape.
    #[error("{what} has dimension {got}, expected {expected}")]
    DimensionMismatch {
        /// What object.
        what: &'static str,
        /// Expected dimension.
        expected: usize,
        /// Dimension received.
        got: usize,
    },
    /// A collection that must be non-empty is empty.
    #[error("{what} is empty; {fix}")]
    Empty {
        /// What collection.
        what: &'static str,
        /// What would fix it.
        fix: &'static str,
    },
    /// A sampling request asks for more points than the limit allows.
    #[error("{what} needs {requested} points, more than the limit {limit}; {fix}")]
    TooManySamples {
        /// What scheme.
        what: &'static str,
        /// Number of points the request implies.
        requested: u128,
        /// The limit.
        limit: u128,
        /// What would fix it.
        fix: &'static str,
    },
    /// Two data sets that must share a norm do not.
    #[error("norm mismatch: expected {expected:?}, got {got:?}; build both with the same Norm")]
    NormMismatch {
        /// The norm of the reference data.
        expected: crate::norm::Norm,
        /// The norm received.
        got: crate::norm::Norm,
    },
    /// A computation that had to succeed for the result to exist did not (for example the
    /// unconstrained synthesis of the necessity example); the detail says how it ended.
    #[error("{stage} failed: {detail}")]
    Numerical {
        /// Which stage.
        stage: &'static str,
        /// Status and diagnosis.
        detail: String,
    },
    /// Invalid input to the synthesis layer (shapes, weights, horizon).
    #[error(transparent)]
    Synthesis(#[from] sightline_sls::SlsError),
    /// Invalid input to the LTI layer, or a Riccati equation without stabilising solution.
    #[error(transparent)]
    Lti(#[from] sightline_lti::LtiError),
    /// The k-d tree could not be built.
    #[error("spatial index could not be built: {detail}")]
    Index {
        /// The underlying message.
        detail: String,
    },
}

/// `Ok(v)` if `v` is finite and `>= 0`, otherwise [`RobustError::InvalidParameter`].
pub(crate) fn check_nonneg(name: &'static str, value: f64) -> Result<f64, RobustError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(RobustError::InvalidParameter {
            name,
            value,
            expected: "a finite number >= 0",
        })
    }
}

/// `Ok(v)` if `v` is finite and `> 0`, otherwise [`RobustError::InvalidParameter`].
pub(crate) fn check_pos(name: &'static str, value: f64) -> Result<f64, RobustError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(RobustError::InvalidParameter {
            name,
            value,
            expected: "a finite number > 0",
        })
    }
}
