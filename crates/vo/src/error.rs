//! The error type of the visual-odometry layer.

/// Why a visual-odometry step failed. Every failure is typed; nothing in this crate panics on
/// bad input or on an image it cannot localise.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum VoError {
    /// A parameter is NaN, infinite or out of its admissible range.
    #[error("parameter `{name}` = {value} is invalid: expected {expected}")]
    InvalidParameter {
        /// Name of the parameter (as in the settings struct).
        name: &'static str,
        /// The value received.
        value: f64,
        /// What an admissible value looks like.
        expected: &'static str,
    },
    /// An image buffer does not match its stated size.
    #[error("{what}: a {width} x {height} image with {channels} channel(s) needs {expected} values, got {got}")]
    ImageSize {
        /// Which image.
        what: &'static str,
        /// Stated width.
        width: usize,
        /// Stated height.
        height: usize,
        /// Channels per pixel.
        channels: usize,
        /// Values expected.
        expected: usize,
        /// Values received.
        got: usize,
    },
    /// An image is too small for the feature pyramid.
    #[error("image of {width} x {height} is too small: ORB needs at least {min} x {min} pixels")]
    ImageTooSmall {
        /// Width.
        width: usize,
        /// Height.
        height: usize,
        /// Smallest admissible side.
        min: usize,
    },
    /// Fewer putative matches than a pose needs (ratio test and Hamming threshold applied).
    #[error("too few matches: {matches} (at least {required} are needed to try a pose)")]
    TooFewMatches {
        /// Matches found.
        matches: usize,
        /// The setting `min_matches`.
        required: usize,
    },
    /// RANSAC + refinement found a pose, but too few matches agree with it.
    #[error("too few inliers: {inliers} of {matches} matches (at least {required} are needed to accept a pose)")]
    TooFewInliers {
        /// Inliers of the best pose.
        inliers: usize,
        /// Putative matches.
        matches: usize,
        /// The setting `min_inliers`.
        required: usize,
    },
    /// The correspondences do not determine a pose (collinear points, points behind the camera,
    /// singular normal equations).
    #[error("degenerate geometry: {reason}")]
    DegenerateGeometry {
        /// What is degenerate.
        reason: &'static str,
    },
    /// The database has no frame (or no frame with features).
    #[error("the image database is empty; build it from at least one posed frame")]
    EmptyDatabase,
    /// A vector or set has the wrong length.
    #[error("{what} has length {got}, expected {expected}")]
    DimensionMismatch {
        /// What.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Length received.
        got: usize,
    },
}

impl VoError {
    /// `true` for the failures of localisation proper (too few matches or inliers, degenerate
    /// geometry, no database frame): the closed loop's failure policy applies to them. Bad input
    /// (wrong sizes, invalid parameters) is not a localisation failure.
    pub fn is_localisation_failure(&self) -> bool {
        matches!(
            self,
            VoError::TooFewMatches { .. }
                | VoError::TooFewInliers { .. }
                | VoError::DegenerateGeometry { .. }
                | VoError::EmptyDatabase
        )
    }
}

pub(crate) fn check_positive(name: &'static str, value: f64) -> Result<(), VoError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(VoError::InvalidParameter {
            name,
            value,
            expected: "a finite number > 0",
        })
    }
}
