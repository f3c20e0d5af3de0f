//! Atomic file writing shared by the savers.

use std::fs::File;
use std::path::Path;

use crate::error::VisionError;

/// Writes `path` atomically: `write` fills a temporary file created in the same directory, which
/// is flushed to disk and then renamed over `path`. On any error the temporary file is removed
/// and `path` is left untouched.
pub(crate) fn write_atomically<F>(path: &Path, write: F) -> Result<(), VisionError>
where
    F: FnOnce(&mut File) -> Result<(), VisionError>,
{
    let io_err = |source| VisionError::Io {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let mut tmp = tempfile::Builder::new()
        .prefix(".sightline-tmp-")
        .tempfile_in(dir)
        .map_err(io_err)?;
    write(tmp.as_file_mut())?;
    tmp.as_file().sync_all().map_err(io_err)?;
    tmp.persist(path).map_err(|e| io_err(e.error))?;
    Ok(())
}
