//! The `sightline` command-line tool, as a library: the subcommands ([`cmd`], one file each)
//! over the front door ([`sightline_front`], which holds the configuration files, presets,
//! file formats and runs), the work the CLI does itself ([`commands`]: benchmarks, rendering,
//! serving), the shared argument groups ([`args`]), the one print-or-JSON path ([`output`]) and
//! every exit code ([`exit`]).

pub mod args;
pub mod cmd;
pub mod commands;
pub mod exit;
pub mod output;

pub use sightline_front::{config, error, fsutil, presets, CliError};
