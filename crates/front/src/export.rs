//! `--save`: the controller JSON file and, next to it, `controller.npz` for numpy /
//! python-control (see `sightline_deploy::export` for the arrays).

use crate::fsutil::write_atomic;
use crate::synth::ControllerFile;
use crate::CliError;
use sightline_deploy::export::{controller_npz_with_plan, DenseRealisation};
use std::path::{Path, PathBuf};

/// Where `--save PATH` puts the JSON file and the npz file: `PATH` itself for the kind its
/// extension names, the other one beside it with the other extension (`ctl.json` and `ctl.npz`).
pub fn save_paths(path: &Path) -> (PathBuf, PathBuf) {
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npz"))
    {
        (path.with_extension("json"), path.to_path_buf())
    } else {
        (path.to_path_buf(), path.with_extension("npz"))
    }
}

/// Write the npz export of a controller file (atomically).
///
/// # Errors
///
/// The realisation cannot be densified ([`CliError::Deploy`]), or [`CliError::Write`].
pub fn save_npz(path: &Path, file: &ControllerFile) -> Result<(), CliError> {
    let ss = &file.state_space;
    let (a, b, c, d) = (
        ss.ak.to_dense(),
        ss.bk.to_dense(),
        ss.ck.to_dense(),
        ss.dk.to_dense(),
    );
    let bytes = controller_npz_with_plan(
        DenseRealisation {
            a: &a,
            b: &b,
            c: &c,
            d: &d,
        },
        &file.system,
        Some(&file.response),
        file.feedforward.as_ref(),
    )?;
    write_atomic(path, &bytes)
}

/// Write the npz export of the controller file just saved at `json` to `npz`: the npz is made
/// from the file as any reader sees it (loaded and checked by `load_controller`).
pub fn save_npz_beside(json: &Path, npz: &Path) -> Result<(), CliError> {
    let file = crate::synth::load_controller(json)?;
    save_npz(npz, &file)
}
