//! The one atomic file writer of Sightline.
//!
//! Every output file is written to a temporary sibling in the destination directory (same file
//! system), flushed to disk, and renamed into place with [`tempfile::NamedTempFile::persist`], so
//! an interrupted run leaves each file either complete or absent, never truncated, and a failed
//! write leaves no temporary behind (the temporary is deleted on drop).
//!
//! **Permissions.** `tempfile` creates its files with mode `0600`, which `persist` keeps; an
//! output would then be readable by its owner only, unlike every file written with
//! `std::fs::File::create`. The temporary is therefore created with the requested mode `0666`,
//! to which the operating system applies the process umask exactly as it does for any new file
//! (`open(2)`), so the result has "the permissions the umask gives a new file" (`0644` under the
//! usual umask `022`). When the destination already exists its permissions are kept instead, as
//! an in-place rewrite would.
//!
//! Hand-written on top of `tempfile` rather than another crate: the permission rule above and
//! the extension-preserving temporary name (plotters chooses its encoder from the extension) are
//! what Sightline needs, and the whole writer is these few functions.
#![warn(missing_docs)]

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Marker every temporary file name contains (`.NAME.tmp-XXXXXX.EXT`).
pub const TEMP_MARKER: &str = ".tmp-";

/// The directory `dest` lives in (`.` for a bare file name).
pub fn parent_dir(dest: &Path) -> PathBuf {
    match dest.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Move the finished directory `tmp` to `dest` (a sibling: same file system). An existing `dest`
/// is first renamed aside to `.NAME.old-PID` and put back if the final rename fails, so `dest`
/// is at every moment either the complete old directory or the complete new one; the old one is
/// deleted afterwards.
pub fn replace_dir(tmp: &Path, dest: &Path) -> std::io::Result<()> {
    if !dest.exists() {
        return std::fs::rename(tmp, dest);
    }
    let name = dest
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let old = parent_dir(dest).join(format!(".{name}.old-{}", std::process::id()));
    std::fs::rename(dest, &old)?;
    if let Err(e) = std::fs::rename(tmp, dest) {
        let _ = std::fs::rename(&old, dest);
        return Err(e);
    }
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// A new temporary sibling of `dest`, `DIR/.STEM.tmp-XXXXXX.EXT`, created with the permissions
/// the umask gives a new file (see the crate docs). The extension of `dest` is kept.
fn temp_for(dest: &Path) -> std::io::Result<tempfile::NamedTempFile> {
    let stem = dest
        .file_stem()
        .and_then(|s| s.to_str())
        .filter(|s| !s.is_empty())
        .ok_or_else(|| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("{} has no (UTF-8) file name", dest.display()),
            )
        })?;
    let prefix = format!(".{stem}{TEMP_MARKER}");
    let suffix = match dest.extension().and_then(|e| e.to_str()) {
        Some(ext) => format!(".{ext}"),
        None => String::new(),
    };
    let mut b = tempfile::Builder::new();
    b.prefix(&prefix).suffix(&suffix);
    #[cfg(unix)]
    let existing = std::fs::metadata(dest).ok().map(|m| m.permissions());
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        // Requested mode 0666: open(2) masks it with the umask, like File::create.
        b.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let tmp = b.tempfile_in(parent_dir(dest))?;
    #[cfg(unix)]
    if let Some(p) = existing {
        tmp.as_file().set_permissions(p)?;
    }
    Ok(tmp)
}

/// Syncs the temporary, renames it onto `dest` and syncs the directory entry (Unix).
fn commit(tmp: tempfile::NamedTempFile, dest: &Path) -> std::io::Result<()> {
    tmp.as_file().sync_all()?;
    tmp.persist(dest).map_err(|e| e.error)?;
    #[cfg(unix)]
    File::open(parent_dir(dest))?.sync_all()?;
    Ok(())
}

/// Writes `bytes` to `path` atomically. The destination directory must exist. On failure
/// `path` is left as it was and no temporary remains.
pub fn write_atomic(path: impl AsRef<Path>, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_with(path, |f| f.write_all(bytes))
}

/// Writes `path` atomically with `write`, which fills the temporary file. Errors of `write`
/// are returned as they are (the temporary is removed).
pub fn write_atomic_with<E, F>(path: impl AsRef<Path>, write: F) -> Result<(), E>
where
    E: From<std::io::Error>,
    F: FnOnce(&mut File) -> Result<(), E>,
{
    write_atomic_map(path, E::from, write)
}

/// [`write_atomic_with`] for error types without `From<io::Error>`: `io_err` converts the
/// writer's own I/O errors (creating, syncing, renaming).
pub fn write_atomic_map<E, F>(
    path: impl AsRef<Path>,
    io_err: impl Fn(std::io::Error) -> E,
    write: F,
) -> Result<(), E>
where
    F: FnOnce(&mut File) -> Result<(), E>,
{
    let path = path.as_ref();
    let mut tmp = temp_for(path).map_err(&io_err)?;
    write(tmp.as_file_mut())?;
    tmp.as_file_mut().flush().map_err(&io_err)?;
    commit(tmp, path).map_err(&io_err)
}

/// Runs `render` on the path of a temporary sibling of `dest` (same extension), then renames
/// it into place: for writers, such as plotters' bitmap backend, that insist on writing a path
/// themselves. If `render` fails, the temporary is removed and `dest` is untouched.
pub fn render_atomic<E, F>(dest: impl AsRef<Path>, render: F) -> Result<(), E>
where
    E: From<std::io::Error>,
    F: FnOnce(&Path) -> Result<(), E>,
{
    render_atomic_map(dest, E::from, render)
}

/// [`render_atomic`] with an explicit conversion of the writer's own I/O errors.
pub fn render_atomic_map<E, F>(
    dest: impl AsRef<Path>,
    io_err: impl Fn(std::io::Error) -> E,
    render: F,
) -> Result<(), E>
where
    F: FnOnce(&Path) -> Result<(), E>,
{
    let dest = dest.as_ref();
    let tmp = temp_for(dest).map_err(&io_err)?;
    render(tmp.path())?;
    // The renderer may have replaced the file (new inode): reopen by path to sync it.
    File::open(tmp.path())
        .and_then(|f| f.sync_all())
        .map_err(&io_err)?;
    commit(tmp, dest).map_err(&io_err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replace_dir_moves_a_new_directory_in_and_replaces_an_old_one() {
        let root = tempfile::tempdir().unwrap();
        let dest = root.path().join("out");
        let tmp = root.path().join(".out.tmp-1");
        std::fs::create_dir(&tmp).unwrap();
        std::fs::write(tmp.join("a"), "new").unwrap();
        replace_dir(&tmp, &dest).unwrap();
        assert_eq!(std::fs::read_to_string(dest.join("a")).unwrap(), "new");
        // Replace: the old content is gone, nothing but `out` is left beside it.
        std::fs::create_dir(&tmp).unwrap();
        std::fs::write(tmp.join("b"), "newer").unwrap();
        replace_dir(&tmp, &dest).unwrap();
        assert!(!dest.join("a").exists());
        assert_eq!(std::fs::read_to_string(dest.join("b")).unwrap(), "newer");
        let names: Vec<_> = std::fs::read_dir(root.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, vec!["out".to_string()]);
        // A missing source fails and leaves the old directory in place.
        assert!(replace_dir(&tmp, &dest).is_err());
        assert_eq!(std::fs::read_to_string(dest.join("b")).unwrap(), "newer");
    }

    #[cfg(unix)]
    fn mode(p: &Path) -> u32 {
        use std::os::unix::fs::PermissionsExt;
        std::fs::metadata(p).unwrap().permissions().mode() & 0o777
    }

    /// Regression (issue 7, item 8): outputs written through `tempfile` alone got mode 0600,
    /// while `File::create` gives the umask's mode. The atomic writer must match `File::create`.
    #[cfg(unix)]
    #[test]
    fn new_files_get_the_permissions_the_umask_gives() {
        let dir = tempfile::tempdir().unwrap();
        let reference = dir.path().join("reference.txt");
        File::create(&reference).unwrap();
        let want = mode(&reference);
        let a = dir.path().join("a.json");
        write_atomic(&a, b"{}").unwrap();
        assert_eq!(
            mode(&a),
            want,
            "write_atomic: {:o} vs File::create {:o}",
            mode(&a),
            want
        );
        let b = dir.path().join("b.npz");
        write_atomic_with(&b, |f| f.write_all(b"x")).unwrap();
        assert_eq!(mode(&b), want);
        let c = dir.path().join("c.png");
        render_atomic::<std::io::Error, _>(&c, |p| std::fs::write(p, b"png")).unwrap();
        assert_eq!(mode(&c), want);
        // A plain tempfile is 0600 (what the old writers produced): the test can fail.
        let t = tempfile::NamedTempFile::new_in(dir.path()).unwrap();
        assert_eq!(mode(t.path()), 0o600);
        assert_ne!(want, 0o600, "the test needs a umask that differs from 077");
    }

    #[cfg(unix)]
    #[test]
    fn rewriting_keeps_existing_permissions() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.txt");
        write_atomic(&p, b"1").unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o640)).unwrap();
        write_atomic(&p, b"2").unwrap();
        assert_eq!(mode(&p), 0o640);
        assert_eq!(std::fs::read(&p).unwrap(), b"2");
    }

    #[test]
    fn failures_leave_neither_destination_nor_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("fig.png");
        let e = render_atomic(&dest, |tmp| {
            std::fs::write(tmp, b"\x89PNG half")?;
            Err(std::io::Error::other("simulated failure"))
        })
        .unwrap_err();
        assert_eq!(e.to_string(), "simulated failure");
        let e: std::io::Error = write_atomic_with(dir.path().join("d.bin"), |f| {
            f.write_all(b"half")?;
            Err(std::io::Error::other("boom"))
        })
        .unwrap_err();
        assert_eq!(e.to_string(), "boom");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        // Missing directory: an error, nothing created.
        assert!(write_atomic(dir.path().join("missing/x"), b"x").is_err());
        // Replacing keeps the whole new content.
        let p = dir.path().join("r.txt");
        write_atomic(&p, b"first version, longer").unwrap();
        write_atomic(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn temporary_keeps_directory_and_extension() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("fig3.png");
        let t = temp_for(&dest).unwrap();
        assert_eq!(t.path().parent(), Some(dir.path()));
        assert_eq!(t.path().extension().and_then(|e| e.to_str()), Some("png"));
        let name = t.path().file_name().unwrap().to_str().unwrap();
        assert!(
            name.starts_with(".fig3") && name.contains(TEMP_MARKER),
            "{name}"
        );
        assert!(temp_for(Path::new("/")).is_err());
    }
}
