//! The `sightline` command-line tool, as a library: the commands that are not part of the
//! front door ([`sightline_front`]), which holds the configuration files, presets and runs.
//!
//! The binary (`src/main.rs`) only parses arguments, calls a command, prints and maps the
//! outcome to an exit code ([`exit`]). Everything here returns typed errors.

pub mod commands;

pub use sightline_front::{config, error, exit, fsutil, presets, CliError};
