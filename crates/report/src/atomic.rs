//! Atomic file writes and the run's output directory.
//!
//! Every file this crate writes is first written to a temporary sibling in the destination
//! directory (`.NAME.tmp-XXXXXX.EXT`, same file system) and then renamed into place by the
//! project's one atomic writer, [`sightline_atomic`], so an
//! interrupted run leaves each file either complete or absent, never truncated. The run's
//! `manifest.json` is written last ([`crate::Manifest::write`]); its presence marks a complete run.

use std::fs;
use std::path::{Path, PathBuf};

use crate::ReportError;

/// File name of the run manifest inside an [`OutputDir`].
pub const MANIFEST_FILE: &str = "manifest.json";

/// Marker that every temporary file name contains (`.NAME.tmp-XXXXXX.EXT`).
pub use sightline_atomic::TEMP_MARKER;

/// `STEM.EXT`: appends `.ext` to the whole stem (`fig.v2` becomes `fig.v2.png`).
pub fn with_suffix(stem: &Path, ext: &str) -> Result<PathBuf, ReportError> {
    if stem.file_name().is_none() {
        return Err(ReportError::InvalidPath {
            path: stem.to_path_buf(),
            reason: "the path stem has no file name",
        });
    }
    let mut s = stem.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    Ok(PathBuf::from(s))
}

/// Writes `bytes` to `path` atomically with the project's one atomic writer
/// ([`sightline_atomic::write_atomic`]: temporary sibling, `fsync`, rename into place, the
/// permissions the umask gives a new file).
///
/// The destination directory must exist. On failure the temporary file is removed and `path` is
/// left as it was.
pub fn write_atomic(path: impl AsRef<Path>, bytes: &[u8]) -> Result<(), ReportError> {
    let path = path.as_ref();
    sightline_atomic::write_atomic(path, bytes).map_err(ReportError::io("write atomically", path))
}

/// Runs `render` on a temporary sibling of `dest` (same extension), then syncs it and renames
/// it into place ([`sightline_atomic::render_atomic_map`]).
///
/// Used for writers (such as the plotters bitmap backend) that insist on writing a path
/// themselves. If `render` fails the temporary file is removed.
pub(crate) fn render_atomic<F>(dest: &Path, render: F) -> Result<(), ReportError>
where
    F: FnOnce(&Path) -> Result<(), ReportError>,
{
    sightline_atomic::render_atomic_map(
        dest,
        |source| ReportError::Io {
            op: "write atomically",
            path: dest.to_path_buf(),
            source,
        },
        render,
    )
}

/// The directory that receives one run's results.
///
/// A directory holding a [`MANIFEST_FILE`] holds a complete earlier run and is protected:
/// [`OutputDir::create`] refuses it unless `force` is set.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OutputDir {
    root: PathBuf,
}

impl OutputDir {
    /// Opens `dir` for a new run, creating it (and its parents) if needed.
    ///
    /// Refuses with [`ReportError::ResultsExist`] when `dir` already holds `manifest.json`,
    /// unless `force`. With `force`, the old manifest is deleted first, so that the directory no
    /// longer claims to hold a complete run until the new manifest is written; other old files
    /// are overwritten as the new run writes them.
    pub fn create(dir: impl AsRef<Path>, force: bool) -> Result<Self, ReportError> {
        let root = dir.as_ref().to_path_buf();
        if root.exists() && !root.is_dir() {
            return Err(ReportError::NotADirectory { path: root });
        }
        let manifest = root.join(MANIFEST_FILE);
        if manifest.exists() {
            if !force {
                return Err(ReportError::ResultsExist { dir: root });
            }
            fs::remove_file(&manifest)
                .map_err(ReportError::io("remove old manifest", &manifest))?;
        }
        fs::create_dir_all(&root).map_err(ReportError::io("create directory", &root))?;
        Ok(Self { root })
    }

    /// The directory itself.
    pub fn path(&self) -> &Path {
        &self.root
    }

    /// `DIR/name`.
    pub fn join(&self, name: impl AsRef<Path>) -> PathBuf {
        self.root.join(name)
    }

    /// Creates the subdirectory `DIR/name` (and parents) and returns its path.
    pub fn subdir(&self, name: impl AsRef<Path>) -> Result<PathBuf, ReportError> {
        let p = self.root.join(name);
        fs::create_dir_all(&p).map_err(ReportError::io("create directory", &p))?;
        Ok(p)
    }

    /// Writes `DIR/name` atomically ([`write_atomic`]) and returns its path.
    pub fn write_file(&self, name: impl AsRef<Path>, bytes: &[u8]) -> Result<PathBuf, ReportError> {
        let p = self.root.join(name);
        write_atomic(&p, bytes)?;
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_render_leaves_neither_destination_nor_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("fig.png");
        let e = render_atomic(&dest, |tmp| {
            // Simulate a backend that wrote half a file and then failed.
            fs::write(tmp, b"\x89PNG half").unwrap();
            Err(ReportError::Plot {
                path: dest.clone(),
                message: "simulated failure".into(),
            })
        })
        .unwrap_err();
        assert!(matches!(e, ReportError::Plot { .. }));
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
