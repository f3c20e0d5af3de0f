//! The crate's error type.

use std::path::PathBuf;

/// Everything that can go wrong in `sightline-convfeat`.
///
/// Bad input (sizes, non-finite numbers, invalid settings), numerical failures and I/O are
/// errors; every variant names the offending value and says what would fix it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConvFeatError {
    /// A size that must be positive is zero.
    #[error("{what} must be at least 1, got {value}")]
    ZeroSize {
        /// Which size.
        what: &'static str,
        /// The value given.
        value: usize,
    },
    /// A setting is out of its allowed range.
    #[error("{what} = {value} is invalid: {expected}")]
    OutOfRange {
        /// Which setting (for example `"patch"`).
        what: &'static str,
        /// The value given, printed.
        value: String,
        /// What is allowed.
        expected: String,
    },
    /// A number that must be finite is NaN or infinite.
    #[error("{what} must be finite, got {value} (at index {index})")]
    NotFinite {
        /// Which quantity.
        what: &'static str,
        /// The value found.
        value: f64,
        /// Its position in the input.
        index: usize,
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
    /// The image is smaller than one patch.
    #[error(
        "images of {height} x {width} pixels are smaller than one {patch} x {patch} patch; \
         use larger images or a smaller patch"
    )]
    ImageTooSmall {
        /// Image rows.
        height: usize,
        /// Image columns.
        width: usize,
        /// Patch side.
        patch: usize,
    },
    /// The pooling grid has more cells than the convolution output has positions.
    #[error(
        "a {rows} x {cols} pooling grid does not fit the {out_rows} x {out_cols} convolution \
         output; use a coarser grid or larger images"
    )]
    PoolingTooFine {
        /// Grid rows.
        rows: usize,
        /// Grid columns.
        cols: usize,
        /// Convolution output rows.
        out_rows: usize,
        /// Convolution output columns.
        out_cols: usize,
    },
    /// Too few samples for a fit.
    #[error("{what}: need at least {needed} samples, got {got}")]
    TooFewSamples {
        /// Which fit.
        what: &'static str,
        /// The minimum.
        needed: usize,
        /// The number given.
        got: usize,
    },
    /// A dense factorisation failed.
    #[error("{what} failed: {reason}")]
    Numerical {
        /// Which factorisation (for example `"eigendecomposition of the patch covariance"`).
        what: &'static str,
        /// What went wrong and what to change.
        reason: String,
    },
    /// A file could not be read or written.
    #[error("{op} {path}: {source}")]
    Io {
        /// What was being done.
        op: &'static str,
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A file is not a valid saved map.
    #[error("{path}: not a valid sightline-convfeat file: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: serde_json::Error,
    },
    /// A saved map has an unsupported format or version.
    #[error("{path}: format {format:?} version {version} is not supported (expected {expected})")]
    Format {
        /// The file.
        path: PathBuf,
        /// The format name found.
        format: String,
        /// The version found.
        version: u32,
        /// What this build reads.
        expected: &'static str,
    },
}

pub(crate) fn check_positive_size(what: &'static str, value: usize) -> Result<(), ConvFeatError> {
    if value == 0 {
        Err(ConvFeatError::ZeroSize { what, value })
    } else {
        Ok(())
    }
}

pub(crate) fn check_len(
    what: &'static str,
    expected: usize,
    got: usize,
) -> Result<(), ConvFeatError> {
    if expected != got {
        Err(ConvFeatError::DimensionMismatch {
            what,
            expected,
            got,
        })
    } else {
        Ok(())
    }
}

pub(crate) fn check_finite_f32(what: &'static str, values: &[f32]) -> Result<(), ConvFeatError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(ConvFeatError::NotFinite {
            what,
            value: values[index] as f64,
            index,
        }),
        None => Ok(()),
    }
}

pub(crate) fn check_finite_f64(what: &'static str, values: &[f64]) -> Result<(), ConvFeatError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(ConvFeatError::NotFinite {
            what,
            value: values[index],
            index,
        }),
        None => Ok(()),
    }
}
