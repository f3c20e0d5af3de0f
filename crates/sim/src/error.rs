//! The crate's error type.

use sightline_lti::LtiError;
use sightline_report::ReportError;
use sightline_robust::RobustError;
use sightline_sls::SlsError;
use sightline_vision::VisionError;

/// Everything that can go wrong in `sightline-sim`.
///
/// Bad configuration is reported by [`crate::SyntheticConfig::validate`] before any work starts,
/// naming the field, the value and what would fix it. Numerical *outcomes* (an infeasible robust
/// program, a controller that fails its certificate, a rollout that leaves the camera's view) are
/// not errors: they are recorded in the results.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A configuration field has an invalid value.
    #[error("config field `{field}` = {value} is invalid: {fix}")]
    InvalidConfig {
        /// Dotted path of the field, e.g. `rollouts.count`.
        field: &'static str,
        /// The offending value, as text.
        value: String,
        /// What an admissible value looks like.
        fix: String,
    },
    /// The configuration file could not be parsed.
    #[error("config could not be parsed: {message}")]
    ConfigParse {
        /// The parser's message (names the line and the unknown or mistyped key).
        message: String,
    },
    /// A stage could not produce a result the next stage needs.
    #[error("stage `{stage}` failed: {message}")]
    Stage {
        /// Which stage (`data`, `error_model`, `synthesis`, ...).
        stage: &'static str,
        /// What went wrong and what to change.
        message: String,
    },
    /// A dimension mismatch in a controller or response handed to this crate.
    #[error("{what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// Which quantity.
        what: &'static str,
        /// Expected size.
        expected: usize,
        /// Size received.
        got: usize,
    },
    /// An error of the vision layer (camera, trajectories, ridge map, datasets).
    #[error(transparent)]
    Vision(#[from] VisionError),
    /// An error of the robust layer (error model, certificates, robust synthesis).
    #[error(transparent)]
    Robust(#[from] RobustError),
    /// An error of the SLS layer.
    #[error(transparent)]
    Sls(#[from] SlsError),
    /// An error of the LTI layer (LQR, plants).
    #[error(transparent)]
    Lti(#[from] LtiError),
    /// An error of the dashboard world (scene settings, camera, rendering, recorded frames).
    #[error(transparent)]
    Scene(#[from] sightline_scene::SceneError),
    /// An error of the convolutional features or their map.
    #[error(transparent)]
    ConvFeat(#[from] sightline_convfeat::ConvFeatError),
    /// An error writing the report (including refusal to overwrite results without `force`).
    #[error(transparent)]
    Report(#[from] ReportError),
    /// An error of the visual-odometry layer (bad input to it; localisation failures are
    /// perception failures, not errors).
    #[error(transparent)]
    Vo(#[from] sightline_vo::VoError),
    /// JSON serialisation of a result failed.
    #[error("JSON serialisation of {what} failed: {source}")]
    Json {
        /// What was being serialised.
        what: &'static str,
        /// The serde_json error.
        source: serde_json::Error,
    },
}

pub(crate) fn invalid(
    field: &'static str,
    value: impl ToString,
    fix: impl Into<String>,
) -> SimError {
    SimError::InvalidConfig {
        field,
        value: value.to_string(),
        fix: fix.into(),
    }
}
