//! The subcommands.

pub mod bench;
pub mod certify;
pub mod export;
pub mod necessity;
pub mod robust;
pub mod serve;
pub mod synth;
