//! State-space controller files (format `sightline-controller`, `format_version` 2,
//! `kind = "state_space"`): a controller given by a dense realisation
//! `xi+ = A_K xi + B_K y`, `u = C_K xi + D_K y` and no FIR taps, as `sightline reduce` writes.
//!
//! Its closed loop with the stored plant is not FIR, so every command that certifies one uses
//! the infinite-horizon norms with a proven tail bound
//! ([`sightline_lti::infinite_horizon::closed_loop_norms`]). Validation on load: the stored
//! plant (shapes, finiteness), the realisation's shapes against it (`B_K` `n_K x p`, `C_K`
//! `m x n_K`, `D_K` `m x p`), finite entries. Failures are exit code 2 naming the field.
//!
//! Either kind may carry a feedforward plan (a two-degree-of-freedom controller): the file then
//! has `format_version` 3 and its `kind` (`"fir"` or `"state_space"`); see
//! `sightline_deploy::feedforward` for the section and its checks.

use crate::fsutil::write_atomic;
use crate::synth::{ControllerFile, CONVENTIONS};
use crate::CliError;
use serde::{Deserialize, Serialize};
use sightline_deploy::feedforward::{FeedforwardSection, TWO_DOF_VERSION};
use sightline_lti::infinite_horizon::{
    closed_loop_norms, ClosedLoopNormError, InfiniteHorizonNorms, NormSettings,
};
use sightline_lti::{StateSpace, StateSpaceController};
use sightline_robust::{certify_norms, Certificate, CertificateSpec, RobustNorms};
use std::path::Path;

/// `format_version` of state-space controller files.
pub const STATE_SPACE_VERSION: u32 = 2;

/// A state-space controller file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateSpaceFile {
    /// Always `"sightline-controller"`.
    pub format: String,
    /// 2.
    pub format_version: u32,
    /// Always `"state_space"`.
    pub kind: String,
    /// Index conventions, in words.
    pub conventions: String,
    /// The plant the controller was designed for.
    pub system: StateSpace,
    /// The realisation (dense matrices, arrays of rows).
    pub controller: StateSpaceController,
    /// The certificate specification the controller was certified against when written
    /// (`certify` and `audit` without flags use it).
    #[serde(default)]
    pub certificate_spec: Option<CertificateSpec>,
    /// Where it came from (the reduction's record, for `reduce`).
    #[serde(default)]
    pub provenance: serde_json::Value,
    /// The feedforward plan of a two-degree-of-freedom controller (version 3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feedforward: Option<FeedforwardSection>,
}

/// A controller file of either kind.
#[derive(Debug, Clone)]
pub enum AnyController {
    /// An FIR controller (`synth --save`, version 1).
    Fir(Box<ControllerFile>),
    /// A state-space controller (version 2).
    StateSpace(Box<StateSpaceFile>),
}

impl AnyController {
    /// The stored plant.
    pub fn system(&self) -> &StateSpace {
        match self {
            AnyController::Fir(f) => &f.system,
            AnyController::StateSpace(f) => &f.system,
        }
    }

    /// The certificate specification stored in the file by the synthesis that wrote it (a
    /// robust `synth --save` or `design` stores it under `synthesis.certificate_spec`, `reduce`
    /// at the top level); `None` for a nominal design or a file of an older version.
    pub fn stored_spec(&self) -> Option<CertificateSpec> {
        match self {
            AnyController::Fir(f) => f
                .synthesis
                .get("certificate_spec")
                .cloned()
                .and_then(|v| serde_json::from_value::<Option<CertificateSpec>>(v).ok())
                .flatten(),
            AnyController::StateSpace(f) => f.certificate_spec.clone(),
        }
    }

    /// `given` when there is one, else [`Self::stored_spec`], else a usage error saying which
    /// flags to give. The second value says where the specification came from.
    pub fn spec_or_stored(
        &self,
        given: Option<CertificateSpec>,
    ) -> Result<(CertificateSpec, SpecSource), CliError> {
        if let Some(s) = given {
            return Ok((s, SpecSource::Given));
        }
        self.stored_spec()
            .map(|s| (s, SpecSource::StoredInFile))
            .ok_or_else(|| {
                CliError::Usage(
                    "the controller file stores no certificate specification (it was not written by a robust \
                     synthesis of this version): give --config F or --slope S --r0 R0 --radius R --delta-ref D --r-ref RR"
                        .into(),
                )
            })
    }

    /// The feedforward plan of a two-degree-of-freedom controller (validated on load).
    pub fn feedforward(&self) -> Option<&FeedforwardSection> {
        match self {
            AnyController::Fir(f) => f.feedforward.as_ref(),
            AnyController::StateSpace(f) => f.feedforward.as_ref(),
        }
    }

    /// The dense realisation.
    pub fn realisation(&self) -> StateSpaceController {
        match self {
            AnyController::Fir(f) => f.state_space.to_dense(),
            AnyController::StateSpace(f) => f.controller.clone(),
        }
    }
}

/// Where the certificate specification of `certify` / `audit` / `reduce` came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpecSource {
    /// The command line (`--config` or the model flags).
    Given,
    /// The controller file's own record of the specification it was designed for. The
    /// certificate is still recomputed from the stored response; only the error model and task
    /// are taken from the file.
    StoredInFile,
}

fn invalid(field: impl Into<String>, message: impl Into<String>) -> CliError {
    CliError::invalid(field, message)
}

/// Check a state-space file (module docs).
pub fn validate(file: &StateSpaceFile) -> Result<(), CliError> {
    if file.kind != "state_space" {
        return Err(invalid(
            "kind",
            format!(
                "is '{}'; a format_version 2 (or 3) state-space file has kind \"state_space\"",
                file.kind
            ),
        ));
    }
    let s0 = &file.system;
    let sys = StateSpace::new(
        s0.a().clone(),
        s0.b().clone(),
        s0.c().clone(),
        Some(s0.h().clone()),
    )
    .map_err(|e| invalid("system", format!("the stored plant is invalid: {e}")))?;
    let (m, p) = (sys.m(), sys.p());
    let k = &file.controller;
    let nk = k.ak.nrows();
    for (field, mat, rows, cols, what) in [
        (
            "controller.ak",
            &k.ak,
            nk,
            nk,
            "n_K x n_K (square)".to_string(),
        ),
        (
            "controller.bk",
            &k.bk,
            nk,
            p,
            format!("n_K x p = {nk} x {p}"),
        ),
        (
            "controller.ck",
            &k.ck,
            m,
            nk,
            format!("m x n_K = {m} x {nk}"),
        ),
        ("controller.dk", &k.dk, m, p, format!("m x p = {m} x {p}")),
    ] {
        if mat.nrows() != rows || mat.ncols() != cols {
            return Err(invalid(
                field,
                format!(
                    "is {} x {}, but the stored plant (m = {m}, p = {p}) needs {what}",
                    mat.nrows(),
                    mat.ncols()
                ),
            ));
        }
        if let Some((idx, v)) = mat.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(invalid(
                field,
                format!(
                    "has the entry {v} at ({}, {}); every entry must be finite",
                    idx % rows.max(1),
                    idx / rows.max(1)
                ),
            ));
        }
    }
    crate::controller_file::check_feedforward(file.format_version, file.feedforward.as_ref(), &sys)
}

/// Read a controller file of either kind and validate it completely.
///
/// # Errors
///
/// [`CliError::Read`] (missing file), [`CliError::Parse`] (not JSON, or an unknown format or
/// version), [`CliError::Invalid`] (a field fails validation, named with the fix).
pub fn load_any(path: &Path) -> Result<AnyController, CliError> {
    let text = std::fs::read_to_string(path).map_err(|source| CliError::Read {
        path: path.display().to_string(),
        source,
    })?;
    let parse = |message: String| CliError::Parse {
        path: path.display().to_string(),
        message,
    };
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| parse(e.to_string()))?;
    let format = value.get("format").and_then(|v| v.as_str()).unwrap_or("");
    let version = value.get("format_version").and_then(|v| v.as_u64());
    if format != "sightline-controller" {
        return Err(parse(format!(
            "not a sightline controller file (format '{format}'; expected \"sightline-controller\")"
        )));
    }
    let kind = value.get("kind").and_then(|v| v.as_str());
    const V3: u64 = TWO_DOF_VERSION as u64;
    match (version, kind) {
        (Some(1), _) | (Some(V3), Some("fir")) => Ok(AnyController::Fir(Box::new(
            crate::synth::load_controller(path)?,
        ))),
        (Some(2), _) | (Some(V3), Some("state_space")) => {
            let mut file: StateSpaceFile =
                serde_json::from_value(value).map_err(|e| parse(e.to_string()))?;
            validate(&file)?;
            // Rebuild (the internal state is not stored).
            let k = &file.controller;
            file.controller =
                StateSpaceController::new(k.ak.clone(), k.bk.clone(), k.ck.clone(), k.dk.clone())?;
            Ok(AnyController::StateSpace(Box::new(file)))
        }
        (Some(V3), other) => Err(invalid(
            "kind",
            format!(
                "is {}; a format_version 3 (two-degree-of-freedom) file has kind \"fir\" or \"state_space\"",
                other.map_or_else(|| "missing".to_string(), |k| format!("'{k}'"))
            ),
        )),
        (other, _) => Err(parse(format!(
            "format_version {} is not known: this version reads 1 (FIR), 2 (state space) and 3 \
             (either, with a feedforward plan)",
            other.map_or_else(|| "missing".to_string(), |v| v.to_string())
        ))),
    }
}

/// Write a state-space controller file atomically.
pub fn save(path: &Path, file: &StateSpaceFile) -> Result<(), CliError> {
    let text = serde_json::to_string(file).map_err(|e| CliError::Write {
        path: path.display().to_string(),
        source: std::io::Error::other(e),
    })?;
    write_atomic(path, text.as_bytes())
}

/// A new state-space file for `controller` and `system`.
pub fn new_file(
    system: &StateSpace,
    controller: StateSpaceController,
    certificate_spec: Option<CertificateSpec>,
    provenance: serde_json::Value,
) -> StateSpaceFile {
    StateSpaceFile {
        format: "sightline-controller".into(),
        format_version: STATE_SPACE_VERSION,
        kind: "state_space".into(),
        conventions: format!(
            "state space: xi_(k+1) = A_K xi_k + B_K y_k, u_k = C_K xi_k + D_K y_k, xi_0 = 0; \
             matrices are arrays of rows; the plant and the responses as in FIR files ({CONVENTIONS})"
        ),
        system: system.clone(),
        controller,
        certificate_spec,
        provenance,
        feedforward: None,
    }
}

/// Infinite-horizon norms (proven tail bound) of the loop and Theorem 4.1 on them. An unstable
/// loop, or one whose tail cannot be bounded within the limits, is a refusal:
/// [`CliError::NotCertified`] with the reason (exit code 5).
pub fn certify_state_space(
    system: &StateSpace,
    controller: &StateSpaceController,
    spec: &CertificateSpec,
) -> Result<(Certificate, InfiniteHorizonNorms), CliError> {
    let settings = NormSettings {
        tracking_states: spec.tracking_states.clone(),
        ..NormSettings::default()
    };
    let norms = closed_loop_norms(system, controller, &settings).map_err(|e| match e {
        ClosedLoopNormError::Lti(e) => CliError::Lti(e),
        other => CliError::NotCertified {
            reason: other.to_string(),
        },
    })?;
    let certificate = certify_norms(
        spec,
        &RobustNorms {
            phi_xe_l1: norms.phi_xe_tracked.upper,
            phi_xw_h_tracking_l1: norms.phi_xw_h_tracked.upper,
        },
    )?;
    Ok((certificate, norms))
}
