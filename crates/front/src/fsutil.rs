//! Atomic file output: the project's one atomic writer, [`sightline_atomic`].

use crate::CliError;
use std::path::Path;

/// Write `bytes` to `path` atomically: either the complete new file or nothing appears, with
/// the permissions the umask gives a new file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CliError> {
    sightline_atomic::write_atomic(path, bytes).map_err(|source| CliError::Write {
        path: path.display().to_string(),
        source,
    })
}
