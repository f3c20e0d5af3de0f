//! The subcommands.

pub mod bench;
pub mod cnn;
pub mod necessity;
pub mod regimes;
pub mod render;
pub mod serve;

pub use sightline_front::{
    audit, certify, controller_file, design, export, reduce, robust, ss_file, synth,
};
