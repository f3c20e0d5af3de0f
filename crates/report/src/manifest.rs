//! The run manifest: what was run, with which settings and seeds, when, and which files it wrote.
//!
//! `manifest.json` is written last and atomically, so its presence in an output directory marks a
//! complete run; each listed file carries its size and SHA-256 digest so a later reader can check
//! that the results were not altered or truncated.

use std::fs;
use std::path::{Component, Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::atomic::{write_atomic, OutputDir, MANIFEST_FILE};
use crate::ReportError;

/// One file written by the run.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileEntry {
    /// Path relative to the output directory, with `/` separators.
    pub path: String,
    /// Size in bytes.
    pub bytes: u64,
    /// SHA-256 digest of the contents, lower-case hex (64 characters).
    pub sha256: String,
}

impl FileEntry {
    /// Reads `path` (absolute, or relative to the output directory `root`) and records its size
    /// and SHA-256 digest. Fails if the file lies outside `root`.
    pub fn from_file(root: &Path, path: impl AsRef<Path>) -> Result<Self, ReportError> {
        let path = path.as_ref();
        let full = if path.is_absolute() || path.starts_with(root) {
            path.to_path_buf()
        } else {
            root.join(path)
        };
        let rel = full
            .strip_prefix(root)
            .ok()
            .filter(|r| r.components().all(|c| matches!(c, Component::Normal(_))))
            .ok_or_else(|| ReportError::OutsideOutputDir {
                path: full.clone(),
                dir: root.to_path_buf(),
            })?;
        let rel = rel
            .components()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect::<Vec<_>>()
            .join("/");
        let bytes = fs::read(&full).map_err(ReportError::io("read", &full))?;
        Ok(Self {
            path: rel,
            bytes: bytes.len() as u64,
            sha256: sha256_hex(&bytes),
        })
    }
}

/// SHA-256 of `bytes` as 64 lower-case hex digits.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Everything needed to reproduce and check one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Program name (e.g. `"sightline"`).
    pub tool: String,
    /// Program version (e.g. `env!("CARGO_PKG_VERSION")` of the binary).
    pub version: String,
    /// The command line, program name first.
    pub command_line: Vec<String>,
    /// The validated configuration the run used.
    pub config: serde_json::Value,
    /// Every seed the run used, by purpose.
    pub seeds: serde_json::Value,
    /// Start time, RFC 3339 in UTC with second resolution (`YYYY-MM-DDTHH:MM:SSZ`).
    pub started_utc: String,
    /// Wall-clock duration of the run in seconds.
    pub duration_seconds: f64,
    /// The files the run wrote (the manifest itself excluded).
    pub files: Vec<FileEntry>,
}

/// Identity and settings of a run, the part of a [`Manifest`] known before it starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// Program name.
    pub tool: String,
    /// Program version.
    pub version: String,
    /// The command line, program name first.
    pub command_line: Vec<String>,
    /// The validated configuration.
    pub config: serde_json::Value,
    /// Every seed, by purpose.
    pub seeds: serde_json::Value,
}

impl Manifest {
    /// Builds the manifest of a run that started at `started` and took `duration`, hashing each of
    /// `files` (paths absolute or relative to `out`, all inside `out`).
    pub fn build<P: AsRef<Path>>(
        out: &OutputDir,
        run: RunInfo,
        started: SystemTime,
        duration: Duration,
        files: &[P],
    ) -> Result<Self, ReportError> {
        let files = files
            .iter()
            .map(|p| FileEntry::from_file(out.path(), p))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            tool: run.tool,
            version: run.version,
            command_line: run.command_line,
            config: run.config,
            seeds: run.seeds,
            started_utc: rfc3339_utc(started),
            duration_seconds: duration.as_secs_f64(),
            files,
        })
    }

    /// Writes `DIR/manifest.json` atomically (pretty-printed JSON). Call it last.
    pub fn write(&self, out: &OutputDir) -> Result<PathBuf, ReportError> {
        let path = out.join(MANIFEST_FILE);
        let mut text = serde_json::to_string_pretty(self).map_err(|source| ReportError::Json {
            path: path.clone(),
            source,
        })?;
        text.push('\n');
        write_atomic(&path, text.as_bytes())?;
        Ok(path)
    }

    /// Reads a manifest back.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, ReportError> {
        let path = path.as_ref();
        let text = fs::read_to_string(path).map_err(ReportError::io("read", path))?;
        serde_json::from_str(&text).map_err(|source| ReportError::Json {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Re-hashes every listed file under `out` and returns the entries that no longer match
    /// (missing files are reported as an I/O error).
    pub fn changed_files(&self, out: &OutputDir) -> Result<Vec<FileEntry>, ReportError> {
        let mut changed = Vec::new();
        for f in &self.files {
            let now = FileEntry::from_file(out.path(), &f.path)?;
            if now != *f {
                changed.push(now);
            }
        }
        Ok(changed)
    }
}

/// Formats `t` as RFC 3339 UTC with second resolution, e.g. `2023-11-14T22:13:20Z`.
///
/// Times before 1970 are clamped to the epoch. The civil date comes from the day count by the
/// standard proleptic-Gregorian conversion (400-year eras of 146 097 days).
pub fn rfc3339_utc(t: SystemTime) -> String {
    let secs = t
        .duration_since(UNIX_EPOCH)
        .unwrap_or(Duration::ZERO)
        .as_secs();
    let days = (secs / 86_400) as i64;
    let sod = secs % 86_400;
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        sod / 3600,
        (sod / 60) % 60,
        sod % 60
    )
}

/// Days since 1970-01-01 to (year, month, day) in the proleptic Gregorian calendar.
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    // Shift the epoch to 0000-03-01 so that leap days fall at the end of each year.
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097); // day of era, [0, 146096]
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365; // [0, 399]
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100); // [0, 365], from March 1
    let mp = (5 * doy + 2) / 153; // March = 0
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}
