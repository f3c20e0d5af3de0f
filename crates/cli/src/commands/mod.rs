//! The work the command line does itself: benchmarks (syntheses, closed loop, audit, CNN map,
//! regimes, visual odometry, serving), rendering frames to files, serving a controller file.
//! The subcommands that call them are in [`crate::cmd`].

pub mod bench;
pub mod cnn;
pub mod regimes;
pub mod render;
pub mod serve;

pub use sightline_front::{
    audit, certify, controller_file, design, export, reduce, robust, ss_file, synth,
};
