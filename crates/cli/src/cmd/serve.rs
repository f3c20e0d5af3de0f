//! `sightline serve`: a saved controller over line-delimited JSON.

use crate::{commands, exit, CliError};
use std::path::PathBuf;

/// Serve a saved controller to another program's loop over line-delimited JSON.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A controller file (`synth --save`, `design`, `reduce`).
    controller: PathBuf,
    /// Listen on this loopback address (port 0: any free port, printed on stderr).
    #[arg(long, value_name = "127.0.0.1:PORT", conflicts_with = "stdio")]
    listen: Option<String>,
    /// Serve one session on stdin/stdout instead.
    #[arg(long)]
    stdio: bool,
    /// Pin every connection's thread to this CPU (Linux): with a lock-step client pinned
    /// to the same CPU (`taskset -c N`), each round trip avoids two wake-ups of an idle core.
    #[arg(long, requires = "listen")]
    cpu: Option<usize>,
}

/// Serves until the listener fails or stdin closes.
pub fn run(a: Args) -> Result<i32, CliError> {
    commands::serve::run(&a.controller, a.listen.as_deref(), a.stdio, a.cpu)?;
    Ok(exit::OK)
}
