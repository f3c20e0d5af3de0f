//! Data-dependent perception-error model of *Robust Guarantees for Perception-Based Control*
//! (Dean, Matni, Recht, Ye), Sections 3 and 4.
#![warn(missing_docs)]

pub mod certificate;
pub mod dataset;
pub mod error;
pub mod index;
pub mod norm;
pub mod safe_set;

pub use certificate::{certify, Certificate, CertificateInputs, NominalCloseness, Verdict};
pub use dataset::ErrorDataset;
pub use error::RobustError;
pub use index::{Neighbour, PointIndex};
pub use norm::Norm;
pub use safe_set::{bin_profile, ProfileBin, ProfilePoint, SafeSet};
