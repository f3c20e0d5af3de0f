//! The crate's error type.

use std::path::PathBuf;

/// Everything that can go wrong in `sightline-vision`.
///
/// Bad input (dimensions, non-finite numbers, invalid settings) and I/O are errors; every variant
/// names the offending value and says what would fix it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VisionError {
    /// A size that must be positive is zero.
    #[error("{what} must be at least 1, got {value}")]
    ZeroSize {
        /// Which size (for example `"camera width"`).
        what: &'static str,
        /// The value given.
        value: usize,
    },
    /// A product of sizes overflows `usize`.
    #[error("{what} overflows: {a} * {b} does not fit in usize; use smaller sizes")]
    TooLarge {
        /// Which product.
        what: &'static str,
        /// First factor.
        a: usize,
        /// Second factor.
        b: usize,
    },
    /// A number that must be finite is NaN or infinite.
    #[error("{what} must be finite, got {value}")]
    NotFinite {
        /// Which quantity.
        what: &'static str,
        /// The value given.
        value: f64,
    },
    /// A number that must be strictly positive is not.
    #[error("{what} must be > 0, got {value}")]
    NotPositive {
        /// Which quantity.
        what: &'static str,
        /// The value given.
        value: f64,
    },
    /// A number that must be non-negative is negative.
    #[error("{what} must be >= 0, got {value}")]
    Negative {
        /// Which quantity.
        what: &'static str,
        /// The value given.
        value: f64,
    },
    /// An interval `[min, max]` is empty or degenerate (`min >= max`).
    #[error("{what} must satisfy min < max, got [{min}, {max}]")]
    EmptyInterval {
        /// Which interval (for example `"field of view x"`).
        what: &'static str,
        /// Lower end given.
        min: f64,
        /// Upper end given.
        max: f64,
    },
    /// A slice or matrix has the wrong length or shape.
    #[error("{what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// Which argument.
        what: &'static str,
        /// The size it must have.
        expected: usize,
        /// The size it has.
        got: usize,
    },
    /// The camera adds pixel noise but no random number generator was passed.
    #[error(
        "camera has pixel_noise_std = {pixel_noise_std} > 0 but no RNG was passed to render; \
         pass Some(rng) or set pixel_noise_std = 0"
    )]
    MissingNoiseRng {
        /// The configured noise standard deviation.
        pixel_noise_std: f64,
    },
    /// A state-feedback gain does not stabilise the plant.
    #[error(
        "gain K does not stabilise A + B K (spectral radius {spectral_radius} >= 1); \
         note the convention u = K (x - x_ref): an LQR gain from u = -K x must be negated"
    )]
    UnstableGain {
        /// Spectral radius of `A + B K`.
        spectral_radius: f64,
    },
    /// Two data splits were asked to use the same seed, which would make them identical.
    #[error(
        "splits `{first}` and `{second}` use the same seed {seed}; give each split its own seed"
    )]
    DuplicateSeed {
        /// One split.
        first: &'static str,
        /// The other split.
        second: &'static str,
        /// The shared seed.
        seed: u64,
    },
    /// A collection that must be non-empty is empty.
    #[error("{what} must not be empty")]
    Empty {
        /// Which collection.
        what: &'static str,
    },
    /// A Cholesky factorisation failed: the regularised Gram matrix is not numerically positive
    /// definite.
    #[error(
        "Cholesky factorisation of the {form} ridge system failed at lambda = {lambda}; \
         use a larger lambda"
    )]
    NotPositiveDefinite {
        /// `"dual"` or `"primal"`.
        form: &'static str,
        /// The regularisation weight.
        lambda: f64,
    },
    /// An I/O operation failed.
    #[error("I/O error on {path}: {source}")]
    Io {
        /// The file involved.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A `.npz` archive could not be read or written, or lacks an array.
    #[error("npz error on {path}: {message}")]
    Npz {
        /// The file involved.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// JSON (de)serialisation failed.
    #[error("JSON error on {path}: {source}")]
    Json {
        /// The file involved.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: serde_json::Error,
    },
}

/// Checks that `value` is finite.
pub(crate) fn check_finite(what: &'static str, value: f64) -> Result<(), VisionError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(VisionError::NotFinite { what, value })
    }
}

/// Checks that `value` is finite and strictly positive.
pub(crate) fn check_positive(what: &'static str, value: f64) -> Result<(), VisionError> {
    check_finite(what, value)?;
    if value > 0.0 {
        Ok(())
    } else {
        Err(VisionError::NotPositive { what, value })
    }
}

/// Checks that `value` is finite and non-negative.
pub(crate) fn check_nonnegative(what: &'static str, value: f64) -> Result<(), VisionError> {
    check_finite(what, value)?;
    if value >= 0.0 {
        Ok(())
    } else {
        Err(VisionError::Negative { what, value })
    }
}

/// `a * b`, or an error if it overflows.
pub(crate) fn checked_product(
    what: &'static str,
    a: usize,
    b: usize,
) -> Result<usize, VisionError> {
    a.checked_mul(b).ok_or(VisionError::TooLarge { what, a, b })
}

/// Checks that a slice has the expected length.
pub(crate) fn check_len(
    what: &'static str,
    expected: usize,
    got: usize,
) -> Result<(), VisionError> {
    if expected == got {
        Ok(())
    } else {
        Err(VisionError::DimensionMismatch {
            what,
            expected,
            got,
        })
    }
}
