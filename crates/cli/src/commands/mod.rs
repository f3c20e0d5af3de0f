//! The subcommands.

pub mod bench;
pub mod certify;
pub mod necessity;
pub mod robust;
pub mod synth;
pub mod export;
pub mod serve;
