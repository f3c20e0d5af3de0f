//! `reproduce --resume`: whether an output directory already holds the complete run of a
//! config.
//!
//! A `reproduce` run writes every file atomically and `manifest.json` (with the SHA-256 of
//! every file) last, so a killed run leaves no manifest. Its stages (training, error model,
//! designs, rollouts) hold no checkpoints: an incomplete run is redone from the start, which
//! gives the same files because every stage is seeded and thread-count independent (only the
//! recorded times in `results.json` and `manifest.json` differ). A complete run of the same
//! config whose files all still match the manifest is kept as it is.

use std::path::Path;

use serde::Serialize;
use sightline_report::{FileEntry, Manifest, MANIFEST_FILE};

use crate::error::SimError;

/// What `--resume` found in an output directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Existing {
    /// No complete run (no manifest): the run is done (again) from the start.
    Incomplete,
    /// The complete run of this config, every file verified against the manifest's hashes.
    Complete,
    /// A complete run of this config with these files missing or changed since: redone.
    Changed(Vec<String>),
}

/// Looks at `out` for `--resume`: see [`Existing`]. A complete run of a *different* config is
/// an error (resuming must not replace other results).
pub fn existing_run<C: Serialize>(out: &Path, config: &C) -> Result<Existing, SimError> {
    let path = out.join(MANIFEST_FILE);
    if !path.is_file() {
        return Ok(Existing::Incomplete);
    }
    let manifest = Manifest::read(&path)?;
    let json = |what: &'static str| move |source| SimError::Json { what, source };
    // Both sides through the same text, so float parsing cannot make equal configs differ.
    let mine: serde_json::Value =
        serde_json::from_str(&serde_json::to_string(config).map_err(json("config"))?)
            .map_err(json("config"))?;
    let theirs: serde_json::Value =
        serde_json::from_str(&serde_json::to_string(&manifest.config).map_err(json("config"))?)
            .map_err(json("config"))?;
    if mine != theirs {
        return Err(SimError::InvalidConfig {
            field: "--resume",
            value: out.display().to_string(),
            fix: "the config of the run being resumed: this directory holds the complete run of \
                  another config (use another --out, or --force to replace it)"
                .into(),
        });
    }
    let mut changed = Vec::new();
    for f in &manifest.files {
        match FileEntry::from_file(out, &f.path) {
            Ok(now) if now == *f => {}
            _ => changed.push(f.path.clone()),
        }
    }
    Ok(if changed.is_empty() {
        Existing::Complete
    } else {
        Existing::Changed(changed)
    })
}
