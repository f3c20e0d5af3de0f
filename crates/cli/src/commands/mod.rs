//! The subcommands.

pub mod audit;
pub mod bench;
pub mod certify;
pub mod cnn;
pub mod controller_file;
pub mod design;
pub mod export;
pub mod figure3;
pub mod necessity;
pub mod reduce;
pub mod regimes;
pub mod render;
pub mod robust;
pub mod serve;
pub mod ss_file;
pub mod synth;
