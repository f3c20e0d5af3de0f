//! Sightline's front door: the library behind the `sightline` command.
//!
//! Everything a front end (the command line, a Python binding, a user's own program) needs to go
//! from a plant and perception data to a certified controller: the synthesis config schema
//! ([`config`]), the `design` pipeline ([`design`]), the controller and state-space file formats
//! ([`synth`], [`controller_file`], [`ss_file`], [`export`]), certificate specifications
//! ([`spec`]), and the `certify`, `audit` and `reduce` runs. Everything here returns typed
//! errors; nothing prints or exits.

pub mod audit;
pub mod certify;
pub mod config;
pub mod controller_file;
pub mod design;
pub mod error;
pub mod export;
pub mod fsutil;
pub mod presets;
pub mod reduce;
pub mod robust;
pub mod spec;
pub mod ss_file;
pub mod synth;

pub use error::{CliError, Error, ErrorKind, Verdict};
