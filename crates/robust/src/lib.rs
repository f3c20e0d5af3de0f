//! Data-dependent perception-error model of *Robust Guarantees for Perception-Based Control*
//! (Dean, Matni, Recht, Ye), Sections 3 and 4.
#![warn(missing_docs)]

pub mod certificate;
pub mod dataset;
pub mod error;
pub mod index;
pub mod norm;
pub mod safe_set;
pub mod slope;

pub use certificate::{certify, Certificate, CertificateInputs, NominalCloseness, Verdict};
pub use dataset::ErrorDataset;
pub use error::RobustError;
pub use index::{Neighbour, PointIndex};
pub use norm::Norm;
pub use safe_set::{bin_profile, ProfileBin, ProfilePoint, SafeSet};
pub use slope::{
    estimate_slope, estimate_slope_from_samples, grid_points_per_ball, margin_corrected_slope,
    ErrorOracle, GenerativeModel, LocalSamples, PerceptionError, PerceptionMap, SamplingScheme,
    SchemeRecord, SlopeEstimate,
};
