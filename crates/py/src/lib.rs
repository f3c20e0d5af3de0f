//! `sightline._sightline`: the compiled core of the `sightline` Python package.
//!
//! A thin layer over the Sightline libraries: numpy arrays are checked (shape, dtype, finite
//! entries, C order) and turned into the libraries' plain data, the library call runs with the
//! Python interpreter lock released ([`Python::detach`]), and results come back as numpy arrays
//! (moved, not copied: `numpy::PyArray::from_owned_array`) or as the same JSON objects the command
//! line prints. The public Python API, its docstrings and its type stubs live in
//! `python/sightline/` (this module is private to it).
//!
//! Errors become the exception classes of the command's exit codes: `BadInput` (2),
//! `Infeasible` (3), `NotSolved` (4), `NotCertified` (5), all subclasses of `SightlineError`;
//! I/O failures are `OSError`. Each carries the offending field as its `field` attribute when the
//! library names one.

use std::path::{Path, PathBuf};

use ndarray::{Array2, Array3};
use numpy::{
    PyArray2, PyArray3, PyArrayDyn, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyException, PyOSError};
use pyo3::prelude::*;

use sightline_front::config::{
    Config, ConfigFile, CostTable, NoiseTable, ObjectiveName, RobustTable, SynthesisTable,
    SystemTable,
};
use sightline_front::ss_file::{certify_state_space, load_any, AnyController};
use sightline_front::{design, export, reduce, robust, synth, CliError, ErrorKind, Verdict};
use sightline_lti::Mat;
use sightline_robust::{certify_response, AuditSettings, CertificateSpec};
use sightline_sls::{FirResponse, SynthesisStatus};

pyo3::create_exception!(
    _sightline,
    SightlineError,
    PyException,
    "Base class of every Sightline error."
);
pyo3::create_exception!(
    _sightline,
    BadInput,
    SightlineError,
    "Bad input (exit code 2 of the command line): the message and `field` name the offending value."
);
pyo3::create_exception!(
    _sightline,
    Infeasible,
    SightlineError,
    "The specification is infeasible (exit code 3): no controller meets it; the message holds the diagnosis."
);
pyo3::create_exception!(
    _sightline,
    NotSolved,
    SightlineError,
    "Not solved to tolerance (exit code 4): iteration or time limit, numerical trouble, failed verification."
);
pyo3::create_exception!(
    _sightline,
    NotCertified,
    SightlineError,
    "Not certified (exit code 5): the robustness condition of Theorem 4.1 does not hold."
);

/// An exception of class `E` with `field` (or `None`) and `report` (JSON text or `None`) set.
fn raise<E: pyo3::type_object::PyTypeInfo>(
    py: Python<'_>,
    message: String,
    field: Option<&str>,
    report: Option<String>,
) -> PyErr {
    let err = PyErr::new::<E, _>(message);
    let value = err.value(py);
    let _ = value.setattr("field", field);
    let _ = value.setattr("report_json", report);
    err
}

fn bad_input(py: Python<'_>, field: &str, message: impl std::fmt::Display) -> PyErr {
    raise::<BadInput>(py, format!("{field}: {message}"), Some(field), None)
}

/// The offending field a library error names, when it names one.
fn field_of(e: &CliError) -> Option<String> {
    match e {
        CliError::Invalid { field, .. } => Some(field.clone()),
        CliError::Parse { path, .. } | CliError::Read { path, .. } => Some(path.clone()),
        CliError::Sim(sightline_sim::SimError::InvalidConfig { field, .. }) => {
            Some((*field).to_string())
        }
        _ => None,
    }
}

/// A library error as the exception of its kind.
fn lib_err(py: Python<'_>, e: CliError) -> PyErr {
    let field = field_of(&e);
    let message = e.to_string();
    match e.kind() {
        ErrorKind::Io => PyOSError::new_err(message),
        ErrorKind::NotCertified => raise::<NotCertified>(py, message, field.as_deref(), None),
        ErrorKind::Infeasible => raise::<Infeasible>(py, message, field.as_deref(), None),
        ErrorKind::NotSolved => raise::<NotSolved>(py, message, field.as_deref(), None),
        _ => raise::<BadInput>(py, message, field.as_deref(), None),
    }
}

/// A verdict's name (`ok`, `infeasible`, `not_solved`, `not_certified`, `violation`).
fn verdict_name(v: Verdict) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_else(|| format!("{v:?}"))
}

/// Any displayable library error of bad input.
fn lib_bad(py: Python<'_>, e: impl Into<CliError>) -> PyErr {
    lib_err(py, e.into())
}

/// A synthesis status other than `optimal` as `Infeasible` or `NotSolved`, with the report.
fn status_err(
    py: Python<'_>,
    status: SynthesisStatus,
    diagnosis: Option<&str>,
    report: String,
) -> PyErr {
    let why = diagnosis.map(|d| format!(": {d}")).unwrap_or_default();
    match status {
        SynthesisStatus::Infeasible | SynthesisStatus::Unbounded => raise::<Infeasible>(
            py,
            format!("the synthesis is {status}{why}"),
            None,
            Some(report),
        ),
        _ => raise::<NotSolved>(
            py,
            format!("the synthesis ended {status}, not optimal{why}"),
            None,
            Some(report),
        ),
    }
}

// ---- numpy in -------------------------------------------------------------------------------

/// `obj` as a finite, C-ordered `float64` array of `ndim` dimensions, or `BadInput` naming `name`.
fn checked<'py>(
    py: Python<'py>,
    name: &str,
    obj: &Bound<'py, PyAny>,
    ndim: usize,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let Ok(untyped) = obj.cast::<PyUntypedArray>() else {
        return Err(bad_input(
            py,
            name,
            format!(
                "expected a numpy.ndarray of float64, got {}",
                obj.get_type().name()?
            ),
        ));
    };
    if untyped.ndim() != ndim {
        return Err(bad_input(
            py,
            name,
            format!(
                "has {} dimensions (shape {:?}), expected {ndim}",
                untyped.ndim(),
                untyped.shape()
            ),
        ));
    }
    let Ok(arr) = obj.cast::<PyArrayDyn<f64>>() else {
        return Err(bad_input(
            py,
            name,
            format!(
                "has dtype {}, expected float64 (convert with {name}.astype(numpy.float64))",
                untyped.dtype()
            ),
        ));
    };
    if !untyped.is_c_contiguous() {
        return Err(bad_input(
            py,
            name,
            format!("is not C-contiguous (a strided view); pass numpy.ascontiguousarray({name})"),
        ));
    }
    let ro = arr.readonly();
    let view = ro.as_array();
    if let Some((idx, v)) = view.indexed_iter().find(|(_, v)| !v.is_finite()) {
        return Err(bad_input(
            py,
            name,
            format!(
                "entry {:?} = {v} is not a finite number",
                ndarray::Dimension::slice(&idx)
            ),
        ));
    }
    Ok(arr.clone())
}

/// A 2-D argument as rows (the config format).
fn rows_arg(py: Python<'_>, name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<Vec<f64>>> {
    let arr = checked(py, name, obj, 2)?;
    let ro = arr.readonly();
    let v = ro.as_array();
    let (r, c) = (v.shape()[0], v.shape()[1]);
    if r == 0 || c == 0 {
        return Err(bad_input(py, name, format!("is empty (shape ({r}, {c}))")));
    }
    Ok((0..r)
        .map(|i| (0..c).map(|j| v[[i, j]]).collect())
        .collect())
}

fn opt_rows(
    py: Python<'_>,
    name: &str,
    obj: Option<&Bound<'_, PyAny>>,
) -> PyResult<Option<Vec<Vec<f64>>>> {
    match obj {
        Some(o) if !o.is_none() => rows_arg(py, name, o).map(Some),
        _ => Ok(None),
    }
}

fn identity_rows(n: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|i| (0..n).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
        .collect()
}

fn json_arg<T: serde::de::DeserializeOwned>(py: Python<'_>, name: &str, text: &str) -> PyResult<T> {
    serde_json::from_str(text).map_err(|e| bad_input(py, name, e))
}

// ---- numpy out ------------------------------------------------------------------------------

fn mat_out<'py>(py: Python<'py>, m: &Mat) -> Bound<'py, PyArray2<f64>> {
    let a = Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]);
    PyArray2::from_owned_array(py, a)
}

fn taps_out<'py>(py: Python<'py>, taps: &[Mat]) -> Bound<'py, PyArray3<f64>> {
    let (r, c) = taps
        .first()
        .map(|m| (m.nrows(), m.ncols()))
        .unwrap_or((0, 0));
    let a = Array3::from_shape_fn((taps.len(), r, c), |(t, i, j)| taps[t][(i, j)]);
    PyArray3::from_owned_array(py, a)
}

// ---- the controller -------------------------------------------------------------------------

/// A controller: an FIR system response with its realisation (`synthesize`, `design`, a
/// `synth --save` file) or a state-space controller (`reduce`).
#[pyclass(module = "sightline._sightline", frozen)]
struct Controller {
    any: AnyController,
    /// The synthesis summary (the command line's `--json` object), JSON text.
    report: String,
}

impl Controller {
    fn fir(&self) -> Option<&FirResponse> {
        match &self.any {
            AnyController::Fir(f) => Some(&f.response),
            AnyController::StateSpace(_) => None,
        }
    }

    fn taps<'py>(
        &self,
        py: Python<'py>,
        pick: fn(&FirResponse) -> &[Mat],
    ) -> Option<Bound<'py, PyArray3<f64>>> {
        self.fir().map(|r| taps_out(py, pick(r)))
    }
}

#[pymethods]
impl Controller {
    /// `"fir"` or `"state_space"`.
    #[getter]
    fn kind(&self) -> &'static str {
        match self.any {
            AnyController::Fir(_) => "fir",
            AnyController::StateSpace(_) => "state_space",
        }
    }

    /// The synthesis summary as JSON text.
    #[getter]
    fn report_json(&self) -> String {
        self.report.clone()
    }

    /// FIR horizon `T` (`None` for a state-space controller).
    #[getter]
    fn horizon(&self) -> Option<usize> {
        self.fir().map(|r| r.horizon)
    }

    /// Whether `u_k` may use `y_k`.
    #[getter]
    fn feedthrough(&self) -> bool {
        match &self.any {
            AnyController::Fir(f) => f.response.feedthrough,
            AnyController::StateSpace(f) => f.controller.dk.iter().any(|v| *v != 0.0),
        }
    }

    #[getter]
    fn phi_xw<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray3<f64>>> {
        self.taps(py, |r| &r.phi_xw)
    }

    #[getter]
    fn phi_xe<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray3<f64>>> {
        self.taps(py, |r| &r.phi_xe)
    }

    #[getter]
    fn phi_uw<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray3<f64>>> {
        self.taps(py, |r| &r.phi_uw)
    }

    #[getter]
    fn phi_ue<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray3<f64>>> {
        self.taps(py, |r| &r.phi_ue)
    }

    /// The plant `(A, B, C, H)` the controller was designed for.
    fn plant<'py>(&self, py: Python<'py>) -> Vec<Bound<'py, PyArray2<f64>>> {
        let s = self.any.system();
        vec![
            mat_out(py, s.a()),
            mat_out(py, s.b()),
            mat_out(py, s.c()),
            mat_out(py, s.h()),
        ]
    }

    /// The dense realisation `(A_K, B_K, C_K, D_K)`.
    fn realisation<'py>(&self, py: Python<'py>) -> Vec<Bound<'py, PyArray2<f64>>> {
        let k = py.detach(|| self.any.realisation());
        vec![
            mat_out(py, &k.ak),
            mat_out(py, &k.bk),
            mat_out(py, &k.ck),
            mat_out(py, &k.dk),
        ]
    }

    /// The certificate specification stored with the controller (JSON text), if any.
    fn stored_spec_json(&self) -> Option<String> {
        self.any
            .stored_spec()
            .and_then(|s| serde_json::to_string(&s).ok())
    }

    /// Save in the command line's formats: `path` (JSON) and the `.npz` beside it.
    fn save(&self, py: Python<'_>, path: PathBuf, force: bool) -> PyResult<()> {
        let (json, npz) = export::save_paths(&path);
        if !force {
            for p in [&json, &npz] {
                if p.exists() {
                    return Err(raise::<BadInput>(
                        py,
                        format!("{} exists; pass force=True to replace it", p.display()),
                        Some("path"),
                        None,
                    ));
                }
            }
        }
        let r = py.detach(|| -> Result<(), CliError> {
            match &self.any {
                AnyController::Fir(f) => {
                    synth::save_controller(&json, &f.system, &f.response, f.synthesis.clone())?;
                    export::save_npz_beside(&json, &npz)
                }
                AnyController::StateSpace(f) => {
                    sightline_front::ss_file::save(&json, f)?;
                    reduce_npz(&npz, f)
                }
            }
        });
        r.map_err(|e| lib_err(py, e))
    }

    /// Theorem 4.1 against `spec_json` (or the stored specification): the `certify --json`
    /// object as JSON text.
    #[pyo3(signature = (spec_json=None))]
    fn certify(&self, py: Python<'_>, spec_json: Option<&str>) -> PyResult<String> {
        let given = spec_json
            .map(|t| json_arg::<CertificateSpec>(py, "error_model", t))
            .transpose()?;
        let (spec, source) = self.any.spec_or_stored(given).map_err(|e| lib_err(py, e))?;
        let out = py.detach(|| -> Result<serde_json::Value, CliError> {
            let (certificate, infinite_horizon) = match &self.any {
                AnyController::Fir(f) => (certify_response(&f.system, &f.response, &spec)?, None),
                AnyController::StateSpace(f) => {
                    let (c, n) = certify_state_space(&f.system, &f.controller, &spec)?;
                    (c, Some(n))
                }
            };
            Ok(serde_json::json!({
                "certified": certificate.verdict.is_certified(),
                "spec": spec,
                "spec_source": source,
                "certificate": certificate,
                "infinite_horizon": infinite_horizon,
            }))
        });
        out.map(|v| v.to_string()).map_err(|e| lib_err(py, e))
    }

    /// The adversarial audit (`audit --json` as JSON text) of this controller, saved at `path`
    /// (the command line's code path reads the file).
    #[staticmethod]
    #[pyo3(signature = (path, spec_json=None, steps=None, seed=0))]
    fn audit_file(
        py: Python<'_>,
        path: PathBuf,
        spec_json: Option<&str>,
        steps: Option<usize>,
        seed: u64,
    ) -> PyResult<String> {
        let spec = spec_json
            .map(|t| json_arg::<CertificateSpec>(py, "error_model", t))
            .transpose()?;
        let settings = AuditSettings {
            steps,
            seed,
            ..AuditSettings::default()
        };
        let r = py.detach(|| sightline_front::audit::run(&path, spec, &settings));
        let r = r.map_err(|e| lib_err(py, e))?;
        Ok(serde_json::to_string(&r).unwrap_or_default())
    }

    /// Load a controller file (either kind), validated completely.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Controller> {
        let any = py.detach(|| load_any(&path)).map_err(|e| lib_err(py, e))?;
        let report = match &any {
            AnyController::Fir(f) => f.synthesis.to_string(),
            AnyController::StateSpace(f) => f.provenance.to_string(),
        };
        Ok(Controller { any, report })
    }
}

/// The `.npz` of a state-space controller, as `reduce` writes it.
fn reduce_npz(npz: &Path, f: &sightline_front::ss_file::StateSpaceFile) -> Result<(), CliError> {
    use sightline_deploy::export::{controller_npz, DenseRealisation};
    let k = &f.controller;
    let bytes = controller_npz(
        DenseRealisation {
            a: &k.ak,
            b: &k.bk,
            c: &k.ck,
            d: &k.dk,
        },
        &f.system,
        None,
    )?;
    sightline_front::fsutil::write_atomic(npz, &bytes)
}

// ---- synthesis ------------------------------------------------------------------------------

/// Options of `synthesize` besides the matrices (JSON from the Python layer).
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SynthOptions {
    objective: String,
    horizon: usize,
    feedthrough: bool,
    eps_w: Option<f64>,
    eps_e: Option<f64>,
    phi_xe_l1_max: Option<f64>,
    robust: Option<RobustTable>,
    solver: Option<sightline_sls::SolverSettings>,
}

/// Build and validate the configuration `synth` would read.
#[allow(clippy::too_many_arguments)]
fn build_config(
    py: Python<'_>,
    a: &Bound<'_, PyAny>,
    b: &Bound<'_, PyAny>,
    c: &Bound<'_, PyAny>,
    h: Option<&Bound<'_, PyAny>>,
    q: Option<&Bound<'_, PyAny>>,
    r: Option<&Bound<'_, PyAny>>,
    options: &str,
) -> PyResult<Config> {
    let a = rows_arg(py, "A", a)?;
    let b = rows_arg(py, "B", b)?;
    let c = rows_arg(py, "C", c)?;
    let h = opt_rows(py, "H", h)?;
    let n = a.len();
    let m = b[0].len();
    let q = opt_rows(py, "Q", q)?.unwrap_or_else(|| identity_rows(n));
    let r = opt_rows(py, "R", r)?.unwrap_or_else(|| identity_rows(m));
    let o: SynthOptions = json_arg(py, "options", options)?;
    let objective = match o.objective.as_str() {
        "l1" => ObjectiveName::L1,
        "h2" | "lqg" => ObjectiveName::H2,
        other => {
            return Err(bad_input(
                py,
                "objective",
                format!("'{other}' is not an objective; use \"l1\" or \"h2\" (\"lqg\")"),
            ))
        }
    };
    let noise = if o.eps_w.is_some() || o.eps_e.is_some() {
        Some(NoiseTable {
            eps_w: o.eps_w.unwrap_or(1.0),
            eps_e: o.eps_e.unwrap_or(1.0),
        })
    } else {
        None
    };
    let raw = ConfigFile {
        system: SystemTable { a, b, c, h },
        cost: CostTable { q, r },
        noise,
        synthesis: SynthesisTable {
            objective,
            horizon: o.horizon,
            feedthrough: o.feedthrough,
            phi_xe_l1_max: o.phi_xe_l1_max,
        },
        robust: o.robust,
        solver: o.solver,
    };
    Config::from_raw(raw, "python").map_err(|e| map_config_err(py, e))
}

/// Config errors name TOML paths (`system.a`); the Python arguments are `A`, `B`, ...
fn map_config_err(py: Python<'_>, e: CliError) -> PyErr {
    if let CliError::Invalid { field, message } = &e {
        let arg = match field.as_str() {
            "system.a" => "A",
            "system.b" => "B",
            "system.c" => "C",
            "system.h" => "H",
            "cost.q" => "Q",
            "cost.r" => "R",
            other => other
                .strip_prefix("synthesis.")
                .or_else(|| other.strip_prefix("noise."))
                .unwrap_or(other),
        };
        return raise::<BadInput>(py, format!("{arg}: {message}"), Some(arg), None);
    }
    lib_err(py, e)
}

/// What a synthesis call computes once its arguments are read, with no Python object involved.
enum Outcome {
    /// An optimal response: the controller file (response, realisation, report) and the report.
    Solved(Box<synth::ControllerFile>, serde_json::Value),
    /// Any other status, with the diagnosis and the report.
    Failed(SynthesisStatus, Option<String>, serde_json::Value),
}

/// The nominal (or, with `[robust]`, the robust) synthesis of `cfg`, and for an optimal response
/// its state-space realisation and controller file: the library calls behind `synthesize`
/// (and exactly what the Rust side of the overhead benchmark times).
fn synthesis_outcome(cfg: &Config) -> Result<Outcome, CliError> {
    let (status, response, diagnosis, report) = if cfg.robust.is_some() {
        let (s, rep) = robust::run(cfg)?;
        let report = serde_json::to_value(&rep).unwrap_or_default();
        (s.status, s.response, s.diagnosis, report)
    } else {
        let (s, rep) = synth::run_nominal(cfg)?;
        let report = serde_json::to_value(&rep).unwrap_or_default();
        (s.status, s.response, s.diagnosis, report)
    };
    Ok(match response {
        Some(resp) if status == SynthesisStatus::Optimal => {
            let state_space = sightline_sls::realize::realize(&resp);
            let file = synth::ControllerFile {
                format: "sightline-controller".into(),
                format_version: 1,
                kind: None,
                feedforward: None,
                conventions: synth::CONVENTIONS.into(),
                system: cfg.system.clone(),
                response: resp,
                state_space,
                synthesis: report.clone(),
            };
            Outcome::Solved(Box::new(file), report)
        }
        _ => Outcome::Failed(status, diagnosis, report),
    })
}

fn config_controller(py: Python<'_>, cfg: &Config) -> PyResult<Controller> {
    match py
        .detach(|| synthesis_outcome(cfg))
        .map_err(|e| lib_err(py, e))?
    {
        Outcome::Solved(file, report) => Ok(Controller {
            any: AnyController::Fir(file),
            report: report.to_string(),
        }),
        Outcome::Failed(status, diagnosis, report) => Err(status_err(
            py,
            status,
            diagnosis.as_deref(),
            report.to_string(),
        )),
    }
}

/// Nominal (or, with `robust` in the options, robust) FIR synthesis, as `sightline synth`.
#[pyfunction]
#[pyo3(signature = (a, b, c, h, q, r, options))]
#[allow(clippy::too_many_arguments)]
fn synthesize(
    py: Python<'_>,
    a: &Bound<'_, PyAny>,
    b: &Bound<'_, PyAny>,
    c: &Bound<'_, PyAny>,
    h: Option<&Bound<'_, PyAny>>,
    q: Option<&Bound<'_, PyAny>>,
    r: Option<&Bound<'_, PyAny>>,
    options: &str,
) -> PyResult<Controller> {
    let cfg = build_config(py, a, b, c, h, q, r, options)?;
    config_controller(py, &cfg)
}

/// Synthesis from a `synth` config file (or a preset's name with `preset=True`).
#[pyfunction]
#[pyo3(signature = (path, preset=false))]
fn synthesize_config(py: Python<'_>, path: &str, preset: bool) -> PyResult<Controller> {
    let cfg = if preset {
        let text = sightline_front::presets::preset(path).map_err(|e| lib_err(py, e))?;
        Config::from_toml(text, &format!("preset {path}"))
    } else {
        Config::from_path(Path::new(path))
    }
    .map_err(|e| lib_err(py, e))?;
    config_controller(py, &cfg)
}

// ---- error model ----------------------------------------------------------------------------

/// Options of `fit_error_model` besides the arrays (JSON from the Python layer).
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FitOptions {
    /// `None`: the automatic rule over `candidates`.
    radius: Option<f64>,
    candidates: Vec<f64>,
    /// For the automatic rule: the robust program's plant, cost and task.
    problem: Option<FitProblem>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FitProblem {
    config: ConfigFile,
}

fn points(py: Python<'_>, name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<Vec<f64>>> {
    let arr = checked(py, name, obj, 2)?;
    let ro = arr.readonly();
    let v = ro.as_array();
    Ok(v.outer_iter()
        .map(|row| row.iter().copied().collect())
        .collect())
}

/// `(R0, S(r), r)` from training points and their errors (`sightline_robust::fit`), with the
/// radius rule; JSON text with `model`, `candidates`, `chosen`, `reason`, `slope_source`.
#[pyfunction]
#[pyo3(signature = (states, errors, centers, sample_states, sample_errors, tracking_states, options))]
#[allow(clippy::too_many_arguments)]
fn fit_error_model(
    py: Python<'_>,
    states: &Bound<'_, PyAny>,
    errors: &Bound<'_, PyAny>,
    centers: Option<Vec<i64>>,
    sample_states: Option<&Bound<'_, PyAny>>,
    sample_errors: Option<&Bound<'_, PyAny>>,
    tracking_states: Option<Vec<usize>>,
    options: &str,
) -> PyResult<String> {
    use sightline_robust::fit::{
        fit_radius, slope_from_centred_samples, slope_from_neighbours, RadiusRule,
    };
    use sightline_robust::{ErrorDataset, Norm};
    let x = points(py, "states", states)?;
    let e = points(py, "errors", errors)?;
    if x.len() != e.len() {
        return Err(bad_input(
            py,
            "errors",
            format!(
                "has {} rows but states has {}; one error per training point",
                e.len(),
                x.len()
            ),
        ));
    }
    if x.is_empty() {
        return Err(bad_input(
            py,
            "states",
            "has no rows; give at least one training point",
        ));
    }
    let o: FitOptions = json_arg(py, "options", options)?;
    let select = |v: &[f64]| -> Vec<f64> {
        match &tracking_states {
            Some(idx) => idx.iter().map(|&i| v[i]).collect(),
            None => v.to_vec(),
        }
    };
    if let Some(idx) = &tracking_states {
        if let Some(&bad) = idx.iter().find(|&&i| i >= x[0].len()) {
            return Err(bad_input(
                py,
                "tracking_states",
                format!(
                    "index {bad} is out of range for states with {} columns",
                    x[0].len()
                ),
            ));
        }
    }
    let xs: Vec<Vec<f64>> = x.iter().map(|v| select(v)).collect();
    let data = ErrorDataset::new(&xs, &e, Norm::Inf).map_err(|e| lib_bad(py, e))?;
    let samples = match (centers, sample_states, sample_errors) {
        (Some(c), Some(s), Some(se)) => {
            let ss = points(py, "samples.states", s)?;
            let se = points(py, "samples.errors", se)?;
            let mut cu = Vec::with_capacity(c.len());
            for (j, &ci) in c.iter().enumerate() {
                if ci < 0 || ci as usize >= x.len() {
                    return Err(bad_input(
                        py,
                        "samples.centers",
                        format!(
                            "entry {j} = {ci} is not the index of a training point (0 <= c < {})",
                            x.len()
                        ),
                    ));
                }
                cu.push(ci as usize);
            }
            let ss: Vec<Vec<f64>> = ss.iter().map(|v| select(v)).collect();
            Some((cu, ss, se))
        }
        (None, None, None) => None,
        _ => {
            return Err(bad_input(
                py,
                "samples",
                "give centers, states and errors together",
            ))
        }
    };
    let rule = match o.radius {
        Some(r) => RadiusRule::Given(r),
        None => RadiusRule::Auto(o.candidates.clone()),
    };
    let cfg = match (&rule, o.problem) {
        (RadiusRule::Auto(_), Some(p)) => {
            Some(Config::from_raw(p.config, "python").map_err(|e| map_config_err(py, e))?)
        }
        (RadiusRule::Auto(_), None) => {
            return Err(bad_input(
                py,
                "radius",
                "radius=\"auto\" compares gamma_min of the robust program at each candidate: \
                 give system=(A, B, C, H) and the task (delta_ref, r_ref), or a radius",
            ))
        }
        _ => None,
    };
    let r0 = data.r0();
    let out = py.detach(|| -> Result<serde_json::Value, CliError> {
        let slope_at = |r: f64| -> Result<(sightline_robust::SlopeEstimate, f64), CliError> {
            let s = match &samples {
                Some((c, ss, se)) => slope_from_centred_samples(&data, c, ss, se, r)?,
                None => slope_from_neighbours(&data, &data, r)?,
            };
            let used = s.max;
            Ok((s, used))
        };
        let gamma_min_at = |model: sightline_robust::synthesis::ErrorModel| {
            let mut cfg = cfg.clone().expect("auto rule has a problem");
            if let Some(rb) = cfg.robust.as_mut() {
                rb.slope = model.slope;
                rb.r0 = model.r0;
                rb.radius = model.radius;
            }
            let p = robust::robust_problem(&cfg)?;
            let sol = p.gamma_min()?;
            let v = (sol.status.has_solution() && sol.value.is_finite()).then_some(sol.value);
            Ok::<_, CliError>((sol.status, v))
        };
        let fitted = fit_radius(r0, &rule, &slope_at, &gamma_min_at, &|| {})?;
        Ok(serde_json::json!({
            "model": {"slope": fitted.model.slope, "r0": fitted.model.r0, "radius": fitted.model.radius},
            "candidates": fitted.candidates,
            "chosen": fitted.chosen,
            "radius_auto": fitted.radius_auto,
            "reason": fitted.reason,
            "reason_text": fitted.reason.describe(fitted.model.radius),
            "slope_source": if samples.is_some() { "samples" } else { "training_pairs" },
            "training_points": data.len(),
        }))
    });
    out.map(|v| v.to_string()).map_err(|e| lib_err(py, e))
}

// ---- design, reduce, sweep ------------------------------------------------------------------

/// `sightline design` on files (the Python layer writes the arrays it is given): returns the
/// verdict and `summary.json` as JSON text; the outputs are in `out`.
#[pyfunction]
#[pyo3(signature = (system, data, samples, reference, delta_ref, r_ref, radius, objective, horizon, out, force))]
#[allow(clippy::too_many_arguments)]
fn design_files(
    py: Python<'_>,
    system: PathBuf,
    data: PathBuf,
    samples: Option<PathBuf>,
    reference: Option<PathBuf>,
    delta_ref: Option<f64>,
    r_ref: Option<f64>,
    radius: Option<String>,
    objective: Option<String>,
    horizon: Option<usize>,
    out: PathBuf,
    force: bool,
) -> PyResult<(String, String)> {
    let radius: design::Radius = match radius {
        Some(r) => r.parse().map_err(|e| lib_err(py, e))?,
        None => design::Radius::Auto,
    };
    let objective = objective
        .as_deref()
        .map(design::parse_objective)
        .transpose()
        .map_err(|e| lib_err(py, e))?;
    let args = design::DesignArgs {
        system,
        data,
        samples,
        reference,
        delta_ref,
        r_ref,
        radius,
        objective,
        horizon,
        out: out.clone(),
        force,
        command_line: vec!["sightline (python) design".into()],
    };
    let outcome = py
        .detach(|| design::run(&args))
        .map_err(|e| lib_err(py, e))?;
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap_or_default();
    Ok((verdict_name(outcome.verdict), summary))
}

/// `sightline reduce` (`order` or `tolerance`): the verdict and `--json` as JSON text.
#[pyfunction]
#[pyo3(signature = (input, out, order=None, tolerance=None, spec_json=None, force=false))]
fn reduce_file(
    py: Python<'_>,
    input: PathBuf,
    out: PathBuf,
    order: Option<usize>,
    tolerance: Option<f64>,
    spec_json: Option<&str>,
    force: bool,
) -> PyResult<(String, String)> {
    use sightline_deploy::reduce::ReduceTarget;
    let target = match (order, tolerance) {
        (Some(k), None) => ReduceTarget::Order(k),
        (None, Some(t)) => ReduceTarget::Tolerance(t),
        _ => {
            return Err(bad_input(
                py,
                "order",
                "give exactly one of order=K or tolerance=TOL",
            ))
        }
    };
    let spec = spec_json
        .map(|t| json_arg::<CertificateSpec>(py, "error_model", t))
        .transpose()?;
    let args = reduce::ReduceArgs {
        input,
        target,
        out,
        force,
        table: Vec::new(),
        spec,
    };
    let (rep, verdict) = py
        .detach(|| reduce::run(&args))
        .map_err(|e| lib_err(py, e))?;
    Ok((
        verdict_name(verdict),
        serde_json::to_string(&rep).unwrap_or_default(),
    ))
}

/// Number of cells of a sweep file (every cell validated, as `sweep` does before any work).
#[pyfunction]
fn sweep_cells(py: Python<'_>, config: PathBuf) -> PyResult<usize> {
    let plan = py
        .detach(|| sightline_sim::sweep::SweepPlan::load(&config))
        .map_err(|e| lib_bad(py, e))?;
    Ok(plan.cells.len())
}

/// `sightline sweep --config CONFIG --out OUT [--shard I/N]`: the number of cells run.
#[pyfunction]
#[pyo3(signature = (config, out, shard=None, force=false))]
fn sweep_run(
    py: Python<'_>,
    config: PathBuf,
    out: PathBuf,
    shard: Option<(usize, usize)>,
    force: bool,
) -> PyResult<usize> {
    use sightline_sim::sweep;
    let shard = shard
        .map(|(i, n)| sweep::Shard::parse(&format!("{i}/{n}")))
        .transpose()
        .map_err(|e| lib_bad(py, e))?;
    let o = py
        .detach(|| -> Result<_, sightline_sim::SimError> {
            let plan = sweep::SweepPlan::load(&config)?;
            sweep::run_sweep(
                &plan,
                shard,
                &out,
                force,
                vec!["sightline (python) sweep".into()],
            )
        })
        .map_err(|e| lib_bad(py, e))?;
    Ok(o.cells)
}

/// `sightline sweep merge DIRS --out OUT`: the number of cells merged.
#[pyfunction]
#[pyo3(signature = (dirs, out, force=false))]
fn sweep_merge(py: Python<'_>, dirs: Vec<PathBuf>, out: PathBuf, force: bool) -> PyResult<usize> {
    let o = py
        .detach(|| {
            sightline_sim::sweep::merge(
                &dirs,
                &out,
                force,
                vec!["sightline (python) sweep merge".into()],
            )
        })
        .map_err(|e| lib_bad(py, e))?;
    Ok(o.cells)
}

/// `sightline reproduce synthetic|dashboard` into `out` (`sightline_sim::reproduce_synthetic`,
/// `sightline_sim::dashboard::reproduce_dashboard`): `results.json`'s object as JSON text and
/// the number of certificate violations.
#[pyfunction]
#[pyo3(signature = (experiment, out, config=None, map=None, rollouts=None, seed=None, force=false))]
#[allow(clippy::too_many_arguments)]
fn reproduce(
    py: Python<'_>,
    experiment: &str,
    out: PathBuf,
    config: Option<PathBuf>,
    map: Option<String>,
    rollouts: Option<usize>,
    seed: Option<u64>,
    force: bool,
) -> PyResult<(String, usize)> {
    use sightline_sim::dashboard::{reproduce_dashboard, DashboardConfig, MapKind};
    use sightline_sim::{reproduce_synthetic, RunOptions, SimError, SyntheticConfig};
    let text = config
        .as_ref()
        .map(|p| {
            std::fs::read_to_string(p)
                .map_err(|e| bad_input(py, "config", format!("{}: {e}", p.display())))
        })
        .transpose()?;
    let opts = RunOptions {
        force,
        progress: false,
        command_line: vec![format!("sightline (python) reproduce {experiment}")],
    };
    let sim = |e: SimError| lib_bad(py, e);
    match experiment {
        "synthetic" => {
            if map.is_some() {
                return Err(bad_input(
                    py,
                    "map",
                    "only the dashboard experiment has a map",
                ));
            }
            let mut cfg = match &text {
                Some(t) => SyntheticConfig::from_toml_str(t).map_err(sim)?,
                None => SyntheticConfig::default(),
            };
            if let Some(n) = rollouts {
                cfg.rollouts.count = n;
            }
            if let Some(s) = seed {
                cfg.seed = s;
            }
            let summary = py
                .detach(|| reproduce_synthetic(&cfg, &out, &opts))
                .map_err(sim)?;
            Ok((
                serde_json::to_string(&summary).unwrap_or_default(),
                summary.certificate_violations,
            ))
        }
        "dashboard" => {
            let kind: Option<MapKind> = map
                .map(|m| m.parse())
                .transpose()
                .map_err(|e: SimError| lib_bad(py, e))?;
            let mut cfg = match (&text, kind) {
                (None, Some(k)) => DashboardConfig::for_map(k),
                (Some(t), _) => DashboardConfig::from_toml_str(t).map_err(sim)?,
                (None, None) => DashboardConfig::default(),
            };
            if let Some(k) = kind {
                cfg.map.kind = k;
            }
            if let Some(n) = rollouts {
                cfg.rollouts.count = n;
            }
            if let Some(s) = seed {
                cfg.seed = s;
            }
            let summary = py
                .detach(|| reproduce_dashboard(&cfg, &out, &opts))
                .map_err(sim)?;
            Ok((
                serde_json::to_string(&summary).unwrap_or_default(),
                summary.certificate_violations,
            ))
        }
        other => Err(bad_input(
            py,
            "experiment",
            format!("'{other}' is not an experiment; use \"synthetic\" or \"dashboard\""),
        )),
    }
}

// ---- perception maps and recorded frames -----------------------------------------------------

/// A perception map of a run directory applied to numpy images: the ridge pixel map
/// (`perception_map.json`) or the convolutional-feature map (`cnn_map.json`).
#[pyclass(module = "sightline._sightline", frozen)]
struct PerceptionMap {
    kind: MapKind,
}

enum MapKind {
    Linear(sightline_vision::LinearMap),
    Conv(Box<sightline_convfeat::ConvMap>),
    Vo(Box<sightline_sim::dashboard::VoMap>),
}

#[pymethods]
impl PerceptionMap {
    /// Read `perception_map.json`, `cnn_map.json` or `vo_map.json` (validated).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<PerceptionMap> {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let kind = if name.starts_with("vo") {
            let m = py
                .detach(|| sightline_sim::dashboard::VoMap::load_json(&path))
                .map_err(|e| bad_input(py, "path", e))?;
            MapKind::Vo(Box::new(m))
        } else if name.starts_with("cnn") {
            let m = py
                .detach(|| sightline_convfeat::ConvMap::load_json(&path))
                .map_err(|e| bad_input(py, "path", e))?;
            MapKind::Conv(Box::new(m))
        } else {
            let m = py
                .detach(|| sightline_vision::LinearMap::load_json(&path))
                .map_err(|e| bad_input(py, "path", e))?;
            MapKind::Linear(m)
        };
        Ok(PerceptionMap { kind })
    }

    /// `"linear"`, `"cnn"` or `"vo"`.
    #[getter]
    fn kind(&self) -> &'static str {
        match self.kind {
            MapKind::Linear(_) => "linear",
            MapKind::Conv(_) => "cnn",
            MapKind::Vo(_) => "vo",
        }
    }

    /// Pixels per image the map takes.
    #[getter]
    fn input_len(&self) -> usize {
        match &self.kind {
            MapKind::Linear(m) => m.input_dim(),
            MapKind::Conv(m) => m.extractor().image_len(),
            MapKind::Vo(m) => 3 * (m.camera().width * m.camera().height) as usize,
        }
    }

    /// `(H, W)` for the convolutional and the visual-odometry map, `None` for the pixel map
    /// (a flat vector).
    #[getter]
    fn image_shape(&self) -> Option<(usize, usize)> {
        match &self.kind {
            MapKind::Linear(_) => None,
            MapKind::Conv(m) => Some(m.extractor().image_shape()),
            MapKind::Vo(m) => Some((m.camera().height as usize, m.camera().width as usize)),
        }
    }

    /// Outputs per image.
    #[getter]
    fn output_dim(&self) -> usize {
        match &self.kind {
            MapKind::Linear(m) => m.output_dim(),
            MapKind::Conv(m) => m.output_dim(),
            MapKind::Vo(_) => 2,
        }
    }

    /// Metres per state unit of the visual-odometry map's positions (`None` for the others).
    #[getter]
    fn metres_per_unit(&self) -> Option<f64> {
        match &self.kind {
            MapKind::Vo(m) => Some(m.metres_per_unit()),
            _ => None,
        }
    }

    /// The visual-odometry map on one `(H, W, 3)` uint8 RGB frame: `(position, None)` with the
    /// vehicle position in state units, or `(None, (key, message))` for a localisation failure
    /// (`too_few_matches`, `too_few_inliers`, `degenerate`, `no_measurement`).
    #[allow(clippy::type_complexity)]
    fn localise(
        &self,
        py: Python<'_>,
        image: &Bound<'_, PyAny>,
    ) -> PyResult<(Option<(f64, f64)>, Option<(String, String)>)> {
        let MapKind::Vo(m) = &self.kind else {
            return Err(bad_input(
                py,
                "map",
                "localise needs a visual-odometry map (vo_map.json)",
            ));
        };
        let (h, w) = (m.camera().height as usize, m.camera().width as usize);
        let rgb = rgb_pixels(py, image, h, w)?;
        let r = py.detach(|| m.localise_rgb(w as u32, h as u32, &rgb));
        match r.map_err(|e| bad_input(py, "image", e))? {
            sightline_sim::Measurement::Estimate(p) => Ok((Some((p[0], p[1])), None)),
            sightline_sim::Measurement::Failed(f) => {
                Ok((None, Some((f.key().to_string(), f.to_string()))))
            }
        }
    }

    /// The map's output for one image (float64, C order, `input_len` pixels in any shape).
    fn predict<'py>(
        &self,
        py: Python<'py>,
        image: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let arr = image_pixels(py, image, self.input_len())?;
        let mut out = vec![0.0; self.output_dim()];
        let r = py.detach(|| -> Result<(), String> {
            match &self.kind {
                MapKind::Linear(m) => {
                    let z: Vec<f32> = arr.iter().map(|&v| v as f32).collect();
                    m.predict(&z, &mut out).map_err(|e| e.to_string())
                }
                MapKind::Conv(m) => {
                    let z: Vec<f32> = arr.iter().map(|&v| v as f32).collect();
                    let mut ws = m.workspace();
                    m.predict(&z, &mut ws, &mut out).map_err(|e| e.to_string())
                }
                MapKind::Vo(_) => {
                    Err("the visual-odometry map takes uint8 RGB frames: use localise".into())
                }
            }
        });
        r.map_err(|e| bad_input(py, "image", e))?;
        Ok(numpy::PyArray1::from_vec(py, out))
    }
}

/// An `(h, w, 3)` uint8 C-ordered RGB frame's bytes, or `BadInput` naming `image`.
fn rgb_pixels(py: Python<'_>, image: &Bound<'_, PyAny>, h: usize, w: usize) -> PyResult<Vec<u8>> {
    let Ok(untyped) = image.cast::<PyUntypedArray>() else {
        return Err(bad_input(
            py,
            "image",
            "expected a numpy.ndarray of uint8 (H, W, 3) RGB",
        ));
    };
    if untyped.shape() != [h, w, 3] {
        return Err(bad_input(
            py,
            "image",
            format!(
                "has shape {:?}; the map takes ({h}, {w}, 3) RGB frames",
                untyped.shape()
            ),
        ));
    }
    let Ok(arr) = image.cast::<PyArray3<u8>>() else {
        return Err(bad_input(
            py,
            "image",
            format!("has dtype {}, expected uint8 (RGB, 0-255)", untyped.dtype()),
        ));
    };
    if !untyped.is_c_contiguous() {
        return Err(bad_input(
            py,
            "image",
            "is not C-contiguous (a strided view); pass numpy.ascontiguousarray(image)",
        ));
    }
    let ro = arr.readonly();
    Ok(ro
        .as_slice()
        .map_err(|e| bad_input(py, "image", e))?
        .to_vec())
}

/// An image's pixels (any shape with `len` entries, float64, finite, C order).
fn image_pixels(py: Python<'_>, image: &Bound<'_, PyAny>, len: usize) -> PyResult<Vec<f64>> {
    let Ok(untyped) = image.cast::<PyUntypedArray>() else {
        return Err(bad_input(
            py,
            "image",
            "expected a numpy.ndarray of float64",
        ));
    };
    let nd = untyped.ndim();
    let arr = checked(py, "image", image, nd)?;
    let ro = arr.readonly();
    let v = ro.as_array();
    if v.len() != len {
        return Err(bad_input(
            py,
            "image",
            format!(
                "has {} pixels (shape {:?}); the map takes {len}",
                v.len(),
                v.shape()
            ),
        ));
    }
    Ok(v.iter().copied().collect())
}

/// Open a recorded frame folder (`sightline_scene::Recording`, checked completely): the camera
/// `(width, height, fx, fy, cx, cy)`, the frame pattern, and per frame `(frame, x, y, yaw)`
/// (the vehicle pose in Sightline's frame: metres, radians).
#[pyfunction]
#[allow(clippy::type_complexity)]
fn open_recording(
    py: Python<'_>,
    dir: PathBuf,
) -> PyResult<(
    (u32, u32, f64, f64, f64, f64),
    String,
    Vec<(u64, f64, f64, f64)>,
)> {
    let rec = py
        .detach(|| sightline_scene::Recording::open(&dir))
        .map_err(|e| bad_input(py, "dir", e))?;
    let c = rec.camera();
    let pattern = rec.frame_pattern().as_str().to_string();
    let poses = rec
        .poses()
        .iter()
        .map(|p| (p.frame, p.pose.x, p.pose.y, p.pose.yaw))
        .collect();
    Ok(((c.width, c.height, c.fx, c.fy, c.cx, c.cy), pattern, poses))
}

/// A dashboard frame of the built-in town (`sightline render --pose X,Y,YAW`): `(H, W, 3)`
/// uint8 RGB and the `(H, W)` float32 depth along the optical axis (metres, `inf` for sky).
#[pyfunction]
#[pyo3(signature = (x, y, yaw_degrees, width=800, height=600, scene_seed=0))]
#[allow(clippy::type_complexity)] // pyo3's return of two arrays, written once
fn render<'py>(
    py: Python<'py>,
    x: f64,
    y: f64,
    yaw_degrees: f64,
    width: u32,
    height: u32,
    scene_seed: u64,
) -> PyResult<(Bound<'py, PyArray3<u8>>, Bound<'py, PyArray2<f32>>)> {
    for (name, v) in [("x", x), ("y", y), ("yaw_degrees", yaw_degrees)] {
        if !v.is_finite() {
            return Err(bad_input(py, name, format!("= {v} is not a finite number")));
        }
    }
    let frame = py
        .detach(|| {
            let scene = sightline_scene::Scene::generate(
                scene_seed,
                &sightline_scene::SceneSettings::default(),
            )?;
            let cam = sightline_scene::CameraSpec::carla_dashboard(width, height);
            cam.validate()?;
            let pose = sightline_scene::Pose::new(x, y, yaw_degrees.to_radians());
            sightline_scene::render(&scene, &cam, &pose)
        })
        .map_err(|e| bad_input(py, "width", e))?;
    let (w, h) = (frame.width as usize, frame.height as usize);
    let rgb =
        Array3::from_shape_vec((h, w, 3), frame.rgb).map_err(|e| bad_input(py, "width", e))?;
    let depth =
        Array2::from_shape_vec((h, w), frame.depth).map_err(|e| bad_input(py, "width", e))?;
    Ok((
        PyArray3::from_owned_array(py, rgb),
        PyArray2::from_owned_array(py, depth),
    ))
}

/// Frame `i` of a recorded folder as an `(H, W, 3)` uint8 RGB array.
#[pyfunction]
fn recording_frame<'py>(
    py: Python<'py>,
    dir: PathBuf,
    i: usize,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let frame = py
        .detach(|| sightline_scene::Recording::open(&dir).and_then(|r| r.load(i)))
        .map_err(|e| bad_input(py, "dir", e))?;
    let (w, h) = (frame.width as usize, frame.height as usize);
    let a = Array3::from_shape_vec((h, w, 3), frame.rgb).map_err(|e| bad_input(py, "dir", e))?;
    Ok(PyArray3::from_owned_array(py, a))
}

/// The Rust reference of the Python-overhead benchmark (`tools/python/bench_overhead.py`):
/// `runs` timed library calls from Rust, with no Python in the loop, of what `synthesize` does
/// once its arguments are read: validate the configuration ([`Config::from_raw`], as
/// `synthesize` builds it from the arrays), the synthesis, the realisation and the controller
/// file ([`synthesis_outcome`]). The config at `path` is read once, untimed. Returns the seconds
/// of each call and the objective of the last.
#[pyfunction]
fn bench_synth_rust(py: Python<'_>, path: PathBuf, runs: usize) -> PyResult<(Vec<f64>, f64)> {
    let raw = Config::from_path(&path).map_err(|e| lib_err(py, e))?.raw;
    py.detach(|| {
        let mut times = Vec::with_capacity(runs);
        let mut objective = f64::NAN;
        for _ in 0..runs {
            let t = std::time::Instant::now();
            let cfg = Config::from_raw(raw.clone(), "bench")?;
            let out = synthesis_outcome(&cfg)?;
            times.push(t.elapsed().as_secs_f64());
            let Outcome::Solved(_, report) = out else {
                return Err(CliError::invalid(
                    "bench",
                    "the synthesis did not end optimal",
                ));
            };
            objective = report["objective"].as_f64().unwrap_or(f64::NAN);
        }
        Ok((times, objective))
    })
    .map_err(|e| lib_err(py, e))
}

#[pymodule]
fn _sightline(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("SightlineError", py.get_type::<SightlineError>())?;
    m.add("BadInput", py.get_type::<BadInput>())?;
    m.add("Infeasible", py.get_type::<Infeasible>())?;
    m.add("NotSolved", py.get_type::<NotSolved>())?;
    m.add("NotCertified", py.get_type::<NotCertified>())?;
    m.add_class::<Controller>()?;
    m.add_class::<PerceptionMap>()?;
    m.add_function(wrap_pyfunction!(open_recording, m)?)?;
    m.add_function(wrap_pyfunction!(recording_frame, m)?)?;
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(synthesize, m)?)?;
    m.add_function(wrap_pyfunction!(synthesize_config, m)?)?;
    m.add_function(wrap_pyfunction!(fit_error_model, m)?)?;
    m.add_function(wrap_pyfunction!(design_files, m)?)?;
    m.add_function(wrap_pyfunction!(reduce_file, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_cells, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_merge, m)?)?;
    m.add_function(wrap_pyfunction!(reproduce, m)?)?;
    m.add_function(wrap_pyfunction!(bench_synth_rust, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
