//! The subcommands.

pub mod synth;
