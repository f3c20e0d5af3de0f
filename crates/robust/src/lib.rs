//! Data-dependent perception-error model of *Robust Guarantees for Perception-Based Control*
//! (Dean, Matni, Recht, Ye), Sections 3 and 4.
//!
//! (Module overview: see the module docs.)
#![warn(missing_docs)]

pub mod certificate;
pub mod error;

pub use certificate::{certify, Certificate, CertificateInputs, NominalCloseness, Verdict};
pub use error::RobustError;
