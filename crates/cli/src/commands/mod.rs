//! The subcommands.

pub mod bench;
pub mod certify;
pub mod robust;
pub mod synth;
