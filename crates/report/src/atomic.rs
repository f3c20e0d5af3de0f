//! Atomic file writes and the run's output directory.
//!
//! Every file this crate writes is first written to a temporary sibling in the destination
//! directory (`.NAME.tmp-PID-N.EXT`, same file system) and then renamed into place, so an
//! interrupted run leaves each file either complete or absent, never truncated. The run's
//! `manifest.json` is written last ([`crate::Manifest::write`]); its presence marks a complete run.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::ReportError;

/// File name of the run manifest inside an [`OutputDir`].
pub const MANIFEST_FILE: &str = "manifest.json";

/// Marker that every temporary file name contains (`.NAME.tmp-PID-N.EXT`).
pub const TEMP_MARKER: &str = ".tmp-";

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// The temporary sibling of `dest` used while writing it: `DIR/.NAME.tmp-PID-N.EXT`.
///
/// The extension of `dest` is kept (plotters picks the image encoder from it); `PID` and the
/// per-process counter `N` keep concurrent writers apart.
pub fn temp_sibling(dest: &Path) -> Result<PathBuf, ReportError> {
    let stem = dest
        .file_stem()
        .and_then(|s| s.to_str())
        .filter(|s| !s.is_empty())
        .ok_or(ReportError::InvalidPath {
            path: dest.to_path_buf(),
            reason: "it has no (UTF-8) file name",
        })?;
    let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    let pid = std::process::id();
    let name = match dest.extension().and_then(|e| e.to_str()) {
        Some(ext) => format!(".{stem}{TEMP_MARKER}{pid}-{n}.{ext}"),
        None => format!(".{stem}{TEMP_MARKER}{pid}-{n}"),
    };
    Ok(parent_dir(dest).join(name))
}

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

/// The directory `dest` lives in (`.` for a bare file name).
fn parent_dir(dest: &Path) -> PathBuf {
    match dest.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Writes `bytes` to `path` atomically: temporary sibling, `fsync`, rename into place.
///
/// The destination directory must exist. On failure the temporary file is removed and `path` is
/// left as it was.
pub fn write_atomic(path: impl AsRef<Path>, bytes: &[u8]) -> Result<(), ReportError> {
    let path = path.as_ref();
    let tmp = temp_sibling(path)?;
    let written = (|| {
        let mut f = fs::File::create(&tmp).map_err(ReportError::io("create", &tmp))?;
        f.write_all(bytes).map_err(ReportError::io("write", &tmp))?;
        f.sync_all().map_err(ReportError::io("sync", &tmp))?;
        Ok(())
    })();
    if let Err(e) = written {
        // Best effort: the temporary may not even exist; the original error is what matters.
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    commit_temp(&tmp, path)
}

/// Renames a finished temporary file into place (removing it if the rename fails) and syncs the
/// directory entry on Unix.
pub(crate) fn commit_temp(tmp: &Path, dest: &Path) -> Result<(), ReportError> {
    if let Err(source) = fs::rename(tmp, dest) {
        let _ = fs::remove_file(tmp);
        return Err(ReportError::Io {
            op: "rename temporary file onto",
            path: dest.to_path_buf(),
            source,
        });
    }
    sync_dir(&parent_dir(dest))
}

#[cfg(unix)]
fn sync_dir(dir: &Path) -> Result<(), ReportError> {
    fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(ReportError::io("sync directory", dir))
}

#[cfg(not(unix))]
fn sync_dir(_dir: &Path) -> Result<(), ReportError> {
    Ok(())
}

/// Runs `render` on a temporary sibling of `dest`, then syncs it and renames it into place.
///
/// Used for writers (such as the plotters bitmap backend) that insist on writing a path
/// themselves. If `render` fails the temporary file is removed.
pub(crate) fn render_atomic<F>(dest: &Path, render: F) -> Result<(), ReportError>
where
    F: FnOnce(&Path) -> Result<(), ReportError>,
{
    let tmp = temp_sibling(dest)?;
    let done = render(&tmp).and_then(|()| {
        fs::File::open(&tmp)
            .and_then(|f| f.sync_all())
            .map_err(ReportError::io("sync", &tmp))
    });
    if let Err(e) = done {
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    commit_temp(&tmp, dest)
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

    #[test]
    fn temp_sibling_keeps_directory_and_extension() {
        let t = temp_sibling(Path::new("out/fig3.png")).unwrap();
        assert_eq!(t.parent(), Some(Path::new("out")));
        assert_eq!(t.extension().and_then(|e| e.to_str()), Some("png"));
        let name = t.file_name().unwrap().to_str().unwrap();
        assert!(
            name.starts_with(".fig3") && name.contains(TEMP_MARKER),
            "{name}"
        );
        assert!(temp_sibling(Path::new("/")).is_err());
    }
}
