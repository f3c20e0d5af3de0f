//! The subcommands.

pub mod bench;
pub mod certify;
pub mod necessity;
pub mod render;
pub mod robust;
pub mod synth;
