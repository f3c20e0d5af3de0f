//! Atomic file writing shared by the savers: the project's one atomic writer,
//! [`sightline_atomic`] (temporary sibling, `persist`, the umask's permissions).

use std::fs::File;
use std::path::Path;

use crate::error::VisionError;

/// Writes `path` atomically: `write` fills a temporary file created in the same directory, which
/// is flushed to disk and then renamed over `path`. On any error the temporary file is removed
/// and `path` is left untouched. The file gets the permissions the umask gives a new file.
pub(crate) fn write_atomically<F>(path: &Path, write: F) -> Result<(), VisionError>
where
    F: FnOnce(&mut File) -> Result<(), VisionError>,
{
    sightline_atomic::write_atomic_map(
        path,
        |source| VisionError::Io {
            path: path.to_path_buf(),
            source,
        },
        write,
    )
}
