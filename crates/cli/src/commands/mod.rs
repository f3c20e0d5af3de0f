//! The subcommands.

pub mod certify;
pub mod robust;
pub mod synth;
