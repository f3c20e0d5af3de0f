//! The `sightline` command-line tool, as a library: configuration files, presets, commands.
//!
//! The binary (`src/main.rs`) only parses arguments, calls a command, prints and maps the
//! outcome to an exit code ([`exit`]). Everything here returns typed errors.

pub mod commands;
pub mod config;
pub mod error;
pub mod exit;
pub mod fsutil;
pub mod presets;

pub use error::CliError;
