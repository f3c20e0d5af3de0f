//! `sightline synth`: nominal (and, with `[robust]`, robust) FIR synthesis.

use crate::config::{Config, ObjectiveName};
use crate::fsutil::write_atomic;
use crate::CliError;
use serde::{Deserialize, Serialize};
use sightline_deploy::feedforward::{FeedforwardSection, TWO_DOF_VERSION};
use sightline_lti::{Mat, StateSpace};
use sightline_sls::problem::{Block, NormConstraint, Objective, SynthesisProblem};
use sightline_sls::realize::{realize, SparseStateSpace};
use sightline_sls::{norms, synthesize, FirResponse, Synthesis, SynthesisStatus};

/// Norms recomputed from the returned response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NormsReport {
    /// `||Phi_xe||_L1`.
    pub phi_xe_l1: f64,
    /// `||Z||_L1` of the weighted response `Z = diag(Q^1/2,R^1/2) Phi diag(eps_w H, eps_e I)`.
    pub weighted_l1: f64,
    /// `||Z||_H2` (not squared).
    pub weighted_h2: f64,
    /// `||[I 0] Phi_xw H||_L1` (the tracking part; all states unless `tracking_states` is set).
    pub phi_xw_h_tracking_l1: f64,
}

/// The summary printed by `synth` (and its `--json` object).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SynthReport {
    /// Where the problem came from.
    pub source: String,
    /// `"optimal"`, `"infeasible"`, `"inaccurate"`, `"iteration_limit"`, ...
    pub status: SynthesisStatus,
    /// `"l1"` or `"h2"`.
    pub objective_kind: ObjectiveName,
    /// Optimal objective: the L1 norm itself, or the **squared** H2 norm (`null` when unsolved).
    pub objective: Option<f64>,
    /// FIR horizon `T`.
    pub horizon: usize,
    /// Controller feedthrough.
    pub feedthrough: bool,
    /// Norms of the response (`null` when unsolved).
    pub norms: Option<NormsReport>,
    /// Largest achievability residual, recomputed (`null` when unsolved).
    pub residual_max: Option<f64>,
    /// Wall time of the synthesis, from problem data to verified result (seconds).
    pub solve_seconds: f64,
    /// Time inside the conic solver (seconds).
    pub solver_seconds: f64,
    /// Interior-point iterations.
    pub iterations: u32,
    /// The conic solver's own final status (Clarabel's variant name).
    pub solver_status: String,
    /// Identical independent subsystems exploited.
    pub identical_subsystems: usize,
    /// Constraints with their recomputed left-hand sides.
    pub constraints: Vec<sightline_sls::synthesis::ConstraintReport>,
    /// Why it failed and what to change.
    pub diagnosis: Option<String>,
}

/// The weighted-response block of the nominal problem.
pub fn weighted_block(cfg: &Config, w_scale: f64, e_scale: f64) -> Block {
    let p = cfg.system.p();
    Block::weighted(
        &cfg.q_sqrt,
        &cfg.r_sqrt,
        &(cfg.system.h() * w_scale),
        &(Mat::identity(p, p) * e_scale),
    )
}

/// The nominal problem of a config.
pub fn nominal_problem(cfg: &Config) -> Result<SynthesisProblem, CliError> {
    let w = weighted_block(cfg, cfg.eps_w, cfg.eps_e);
    let objective = match cfg.synthesis.objective {
        ObjectiveName::L1 => Objective::L1(w),
        ObjectiveName::H2 => Objective::H2Squared(w),
    };
    let (n, m, p) = (cfg.system.n(), cfg.system.m(), cfg.system.p());
    let constraints = cfg
        .synthesis
        .phi_xe_l1_max
        .map(|b| {
            vec![NormConstraint::l1_bound(
                "phi_xe_l1_max",
                Block::phi_xe(n, m, p),
                b,
            )]
        })
        .unwrap_or_default();
    Ok(SynthesisProblem::new(
        cfg.system.clone(),
        cfg.synthesis.horizon,
        cfg.synthesis.feedthrough,
        objective,
        constraints,
    )?)
}

/// Norms of a response for the report.
pub fn norms_report(cfg: &Config, r: &FirResponse, w_scale: f64, e_scale: f64) -> NormsReport {
    let w = weighted_block(cfg, w_scale, e_scale);
    let z = r.block_taps(&w.left, &w.right);
    let sel = cfg.tracking_selection();
    let trk: Vec<Mat> = r.phi_xw.iter().map(|f| &sel * f * cfg.system.h()).collect();
    NormsReport {
        phi_xe_l1: r.phi_xe_l1(),
        weighted_l1: norms::l1(&z),
        weighted_h2: norms::h2(&z),
        phi_xw_h_tracking_l1: norms::l1(&trk),
    }
}

/// Summarise a nominal synthesis.
pub fn report(cfg: &Config, s: &Synthesis) -> SynthReport {
    SynthReport {
        source: cfg.source.clone(),
        status: s.status,
        objective_kind: cfg.synthesis.objective,
        objective: s.response.as_ref().map(|_| s.objective),
        horizon: cfg.synthesis.horizon,
        feedthrough: cfg.synthesis.feedthrough,
        norms: s
            .response
            .as_ref()
            .map(|r| norms_report(cfg, r, cfg.eps_w, cfg.eps_e)),
        residual_max: s.residuals.map(|r| r.max()),
        solve_seconds: s.diagnostics.total_seconds,
        solver_seconds: s.diagnostics.solver_seconds,
        iterations: s.diagnostics.iterations,
        solver_status: s.diagnostics.solver_status.clone(),
        identical_subsystems: s.diagnostics.identical_subsystems,
        constraints: s.constraints.clone(),
        diagnosis: s.diagnosis.clone(),
    }
}

/// The controller file written by `--save` (format `sightline-controller`, version 1; version 3
/// with a feedforward plan, see `sightline_deploy::feedforward`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ControllerFile {
    /// Always `"sightline-controller"`.
    pub format: String,
    /// Format version (1; 3 with a feedforward plan).
    pub format_version: u32,
    /// `"fir"` in version 3 files (absent in version 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kind: Option<String>,
    /// The feedforward plan of a two-degree-of-freedom controller (version 3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feedforward: Option<FeedforwardSection>,
    /// Index conventions, in words.
    pub conventions: String,
    /// The plant the controller was designed for.
    pub system: StateSpace,
    /// The FIR system response.
    pub response: FirResponse,
    /// State-space realisation `xi+ = A_K xi + B_K y`, `u = C_K xi + D_K y` (sparse triplets).
    pub state_space: SparseStateSpace,
    /// The synthesis summary.
    pub synthesis: serde_json::Value,
}

/// Conventions string stored in controller files.
pub const CONVENTIONS: &str = "taps t = 0..=T are coefficients of z^-t; x_k = sum_{t>=1} phi_xw[t] H w_{k-t} + phi_xe[t] e_{k-t}; u_k = sum_{t>=0} phi_uw[t] H w_{k-t} + phi_ue[t] e_{k-t}; phi_ue[0] = D (feedthrough), all other tap-0 entries zero; matrices are arrays of rows; state_space matrices are {rows, cols, entries: [[row, col, value], ...]} zero-based; controller state = [beta_k..beta_{k-T+1}, y_{k-1}..y_{k-T}]";

/// Write the controller file (format `sightline-controller` v1: the plant, the FIR response,
/// its sparse realisation and `summary`) atomically: the complete file or nothing.
///
/// # Errors
///
/// [`CliError::Write`] when the file cannot be written.
///
/// # Examples
///
/// ```
/// use sightline_front::{config::Config, presets, synth};
///
/// let mut cfg = Config::from_toml(presets::preset("paper-waypoint")?, "preset paper-waypoint")?;
/// cfg.synthesis.horizon = 20;
/// let (s, report) = synth::run_nominal(&cfg)?;
/// let dir = tempfile::tempdir().unwrap();
/// let path = dir.path().join("k.json");
/// let summary = serde_json::to_value(&report).unwrap();
/// synth::save_controller(&path, &cfg.system, s.response.as_ref().unwrap(), summary)?;
/// // Reading validates everything (shapes, finiteness, the realisation against the taps).
/// let file = synth::load_controller(&path)?;
/// assert_eq!(file.response.horizon, 20);
/// # Ok::<(), sightline_front::Error>(())
/// ```
pub fn save_controller(
    path: &std::path::Path,
    system: &StateSpace,
    resp: &FirResponse,
    summary: serde_json::Value,
) -> Result<(), CliError> {
    save_controller_with_plan(path, system, resp, summary, None)
}

/// [`save_controller`] with an optional feedforward plan (a two-degree-of-freedom controller,
/// `format_version` 3, `kind = "fir"`).
pub fn save_controller_with_plan(
    path: &std::path::Path,
    system: &StateSpace,
    resp: &FirResponse,
    summary: serde_json::Value,
    feedforward: Option<FeedforwardSection>,
) -> Result<(), CliError> {
    let file = ControllerFile {
        format: "sightline-controller".into(),
        format_version: if feedforward.is_some() {
            TWO_DOF_VERSION
        } else {
            1
        },
        kind: feedforward.as_ref().map(|_| "fir".to_string()),
        feedforward,
        conventions: CONVENTIONS.into(),
        system: system.clone(),
        response: resp.clone(),
        state_space: realize(resp),
        synthesis: summary,
    };
    let text = serde_json::to_string(&file).map_err(|e| CliError::Write {
        path: path.display().to_string(),
        source: std::io::Error::other(e),
    })?;
    write_atomic(path, text.as_bytes())
}

/// Read a controller file and validate it completely ([`crate::controller_file`]).
///
/// # Errors
///
/// [`CliError::Read`] (missing file), [`CliError::Parse`] (not JSON, or not a
/// `sightline-controller` v1 file), [`CliError::Invalid`] (a field fails validation, named).
pub fn load_controller(path: &std::path::Path) -> Result<ControllerFile, CliError> {
    let text = std::fs::read_to_string(path).map_err(|source| CliError::Read {
        path: path.display().to_string(),
        source,
    })?;
    let file: ControllerFile = serde_json::from_str(&text).map_err(|e| CliError::Parse {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    let two_dof = file.format_version == TWO_DOF_VERSION && file.kind.as_deref() == Some("fir");
    if file.format != "sightline-controller" || !(file.format_version == 1 || two_dof) {
        return Err(CliError::Parse {
            path: path.display().to_string(),
            message: format!(
                "not a sightline-controller v1 file (format '{}', version {}); this version reads \
                 FIR controller files (format_version 1, or 3 with kind \"fir\" and a feedforward \
                 plan) only: a controller whose closed loop is not FIR cannot be certified or \
                 audited from its taps",
                file.format, file.format_version
            ),
        });
    }
    crate::controller_file::validate(&file)?;
    Ok(file)
}

/// Human-readable summary.
pub fn print_human(r: &SynthReport) -> String {
    let mut s = String::new();
    use std::fmt::Write;
    let conv = if r.feedthrough {
        "with feedthrough (u_k uses y_0..y_k)"
    } else {
        "strictly proper (u_k uses y_0..y_{k-1})"
    };
    let _ = writeln!(s, "Sightline synthesis: {}", r.source);
    let _ = writeln!(s, "  horizon T = {}, controller {conv}", r.horizon);
    let kind = match r.objective_kind {
        ObjectiveName::L1 => "L1 norm of the weighted response",
        ObjectiveName::H2 => "squared H2 norm of the weighted response",
    };
    let _ = writeln!(s, "  objective: {kind}");
    let _ = writeln!(s, "status: {}", r.status);
    if let Some(obj) = r.objective {
        let _ = writeln!(s, "  objective value           {obj:.8}");
    }
    if let Some(n) = &r.norms {
        let _ = writeln!(s, "  ||Phi_xe||_L1             {:.8}", n.phi_xe_l1);
        let _ = writeln!(s, "  weighted response L1      {:.8}", n.weighted_l1);
        let _ = writeln!(s, "  weighted response H2      {:.8}", n.weighted_h2);
    }
    for c in &r.constraints {
        let _ = writeln!(
            s,
            "  constraint {:<14} {:.8} <= {:.8}",
            c.name, c.lhs, c.bound
        );
    }
    if let Some(res) = r.residual_max {
        let _ = writeln!(
            s,
            "  achievability residual    {res:.2e} (recomputed after the solve)"
        );
    }
    let _ = writeln!(
        s,
        "  time {:.4} s ({} iterations{})",
        r.solve_seconds,
        r.iterations,
        if r.identical_subsystems > 1 {
            format!(
                ", {} identical subsystems solved once",
                r.identical_subsystems
            )
        } else {
            String::new()
        }
    );
    if let Some(d) = &r.diagnosis {
        let _ = writeln!(s, "diagnosis: {d}");
    }
    s
}

/// Run a nominal synthesis: the problem of `cfg` (no `[robust]` table needed), solved and
/// verified, with its report (the `synth --json` object).
///
/// # Errors
///
/// Invalid problem data ([`CliError::Sls`]: dimensions, horizon, weights). A numerical outcome
/// (infeasible, iteration limit) is not an error: it is `Synthesis::status`
/// ([`crate::Verdict::of_status`]).
///
/// # Examples
///
/// ```
/// use sightline_front::{config::Config, presets, synth, Verdict};
///
/// let mut cfg = Config::from_toml(presets::preset("paper-waypoint")?, "preset paper-waypoint")?;
/// cfg.synthesis.horizon = 20; // a short horizon keeps the example fast
/// let (s, report) = synth::run_nominal(&cfg)?;
/// assert_eq!(Verdict::of_status(s.status), Verdict::Ok);
/// // The L1 objective is the norm of the weighted response, recomputed after the solve.
/// let norms = report.norms.expect("solved");
/// assert!((report.objective.unwrap() - norms.weighted_l1).abs() < 1e-6 * norms.weighted_l1);
/// # Ok::<(), sightline_front::Error>(())
/// ```
pub fn run_nominal(cfg: &Config) -> Result<(Synthesis, SynthReport), CliError> {
    let problem = nominal_problem(cfg)?;
    let s = synthesize(&problem, &cfg.solver)?;
    let rep = report(cfg, &s);
    Ok((s, rep))
}
