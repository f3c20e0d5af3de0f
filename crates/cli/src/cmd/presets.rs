//! `sightline presets`: the built-in configs.

use crate::{exit, CliError};
use sightline_front::presets;

/// List the built-in configs, or print one.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Print this preset's TOML.
    name: Option<String>,
}

/// Lists the presets (name and first line), or prints one.
pub fn run(a: Args) -> Result<i32, CliError> {
    match a.name {
        Some(n) => print!("{}", presets::preset(&n)?),
        None => {
            for (n, text) in presets::PRESETS {
                let first = text.lines().next().unwrap_or("").trim_start_matches("# ");
                println!("{n:<24} {first}");
            }
        }
    }
    Ok(exit::OK)
}
