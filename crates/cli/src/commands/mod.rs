//! The subcommands.

pub mod audit;
pub mod bench;
pub mod certify;
pub mod controller_file;
pub mod necessity;
pub mod robust;
pub mod synth;
