//! The subcommands: one file each, owning its clap `Args` and its `run` (flags -> typed request
//! -> library call -> report -> exit code).

pub mod audit;
pub mod bench;
pub mod certify;
pub mod design;
pub mod figure3;
pub mod necessity;
pub mod presets;
pub mod reduce;
pub mod render;
pub mod reproduce;
pub mod serve;
pub mod sweep;
pub mod synth;
