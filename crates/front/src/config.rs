//! The synthesis configuration file (TOML) and its validation.
//!
//! ```toml
//! [system]
//! a = [[1.0, 0.5], [0.0, 1.0]]
//! b = [[0.0], [1.0]]
//! c = [[1.0, 0.0], [0.0, 1.0]]
//! h = [[1.0, 0.0], [0.0, 1.0]]   # optional, identity by default
//! [cost]
//! q = [[1.0, 0.0], [0.0, 1.0]]   # symmetric positive semidefinite
//! r = [[1.0]]                    # symmetric positive definite
//! [noise]
//! eps_w = 1.0
//! eps_e = 1.0
//! [synthesis]
//! objective = "h2"               # or "l1"
//! horizon = 200
//! feedthrough = false            # true: u_k may use y_k
//! phi_xe_l1_max = 3.0            # optional bound on ||phi_xe||_L1
//! ```
//!
//! A `[robust]` table (`slope`, `r0`, `radius`, `delta_ref`, `r_ref`, optional
//! `tracking_states`) selects the robust waypoint program of Section 4.3; there the noise scales
//! are `delta_ref` on `w` and the searched `gamma` on `e`, so `[noise]` must be absent.
//! Unknown keys are rejected. Every value is checked before any work starts.

use crate::CliError;
use serde::{Deserialize, Serialize};
use sightline_lti::{matrix::from_rows, Mat, StateSpace};
use sightline_sls::problem::psd_sqrt;

/// The raw file, as parsed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfigFile {
    /// The plant.
    pub system: SystemTable,
    /// The cost weights.
    pub cost: CostTable,
    /// Noise scales of the nominal problem.
    pub noise: Option<NoiseTable>,
    /// Horizon, objective, controller convention, optional bound.
    #[serde(default)]
    pub synthesis: SynthesisTable,
    /// The robust waypoint program (Section 4.3).
    pub robust: Option<RobustTable>,
    /// Solver settings (all optional).
    pub solver: Option<sightline_sls::SolverSettings>,
}

/// `[system]`: matrices as arrays of rows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemTable {
    /// `A` (`n x n`).
    pub a: Vec<Vec<f64>>,
    /// `B` (`n x m`).
    pub b: Vec<Vec<f64>>,
    /// `C` (`p x n`).
    pub c: Vec<Vec<f64>>,
    /// `H` (`n x n_w`), identity when absent.
    pub h: Option<Vec<Vec<f64>>>,
}

/// `[cost]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostTable {
    /// `Q` (`n x n`), symmetric positive semidefinite.
    pub q: Vec<Vec<f64>>,
    /// `R` (`m x m`), symmetric positive definite.
    pub r: Vec<Vec<f64>>,
}

/// `[noise]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseTable {
    /// Scale of the process disturbance `w` (default: 1.0).
    #[serde(default = "one")]
    pub eps_w: f64,
    /// Scale of the perception error `e` (default: 1.0).
    #[serde(default = "one")]
    pub eps_e: f64,
}

fn one() -> f64 {
    1.0
}

/// Objective names accepted in `[synthesis] objective`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ObjectiveName {
    /// Squared H2 norm (LQG-like).
    H2,
    /// L1 norm (induced l_inf -> l_inf).
    #[default]
    L1,
}

/// `[synthesis]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SynthesisTable {
    /// `"l1"` or `"h2"` (default: `"l1"`).
    #[serde(default)]
    pub objective: ObjectiveName,
    /// FIR horizon `T` (default: 200).
    #[serde(default = "default_horizon")]
    pub horizon: usize,
    /// Controller feedthrough (default: false).
    #[serde(default)]
    pub feedthrough: bool,
    /// Optional bound on `||Phi_xe||_L1`.
    pub phi_xe_l1_max: Option<f64>,
}

fn default_horizon() -> usize {
    200
}

impl Default for SynthesisTable {
    fn default() -> Self {
        Self {
            objective: ObjectiveName::L1,
            horizon: 200,
            feedthrough: false,
            phi_xe_l1_max: None,
        }
    }
}

/// `[robust]`: the perception error model and the waypoint task (Sections 3 and 4.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobustTable {
    /// Slope bound `S >= 0` of the perception error (Prop. 3.2).
    pub slope: f64,
    /// Training error `R0 >= 0`.
    pub r0: f64,
    /// Radius `r > 0` of the balls around training points where the slope bound holds.
    pub radius: f64,
    /// Bound `Delta_ref >= 0` on waypoint increments `||r_{k+1} - r_k||`.
    pub delta_ref: f64,
    /// Distance `r_ref >= 0` of the reference from the training data.
    pub r_ref: f64,
    /// States counted in the tracking error `[I 0] x` (zero-based); all states by default.
    pub tracking_states: Option<Vec<usize>>,
    /// Largest `gamma` the search may consider (default: no limit: found automatically).
    pub gamma_max: Option<f64>,
    /// The certificate form (default `"waypoint"`, the paper's Proposition 4.3); `"known"`: the
    /// known reference of `reference_file`; `"two_dof"`: the plan of `reference_file` with
    /// feedforward (see [`crate::reference`]).
    #[serde(default, skip_serializing_if = "ReferenceForm::is_waypoint")]
    pub reference: ReferenceForm,
    /// The reference (`known`: one column per tracked state) or plan (`two_dof`: one column per
    /// state) as CSV, relative to the config file's directory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_file: Option<std::path::PathBuf>,
    /// The file's rows repeat (default false).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub periodic: bool,
    /// Rows per period with `periodic = true` (default: the file's length); must divide it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub period: Option<usize>,
    /// Half-widths of the start box around the first row (one per state; default zeros).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_half_width: Option<Vec<f64>>,
    /// The plant's start state (`two_dof`): must be the plan's first row.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_state: Option<Vec<f64>>,
    /// `known`: bound on the per-step reference noise (default 0).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub reference_noise: f64,
    /// `known`: bound on a constant reference offset (default 0).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub reference_offset: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// `[robust] reference`: which certificate form the robust synthesis uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceForm {
    /// Proposition 4.3 over all waypoint sequences (default).
    #[default]
    Waypoint,
    /// The known reference of `reference_file`.
    Known,
    /// A feedforward plan (`reference_file`) plus feedback.
    TwoDof,
}

impl ReferenceForm {
    /// `true` for the default.
    pub fn is_waypoint(&self) -> bool {
        *self == ReferenceForm::Waypoint
    }
}

/// A validated configuration, ready to build synthesis problems from.
#[derive(Debug, Clone)]
pub struct Config {
    /// Where it came from (`file.toml` or `preset NAME`).
    pub source: String,
    /// The plant.
    pub system: StateSpace,
    /// `Q`.
    pub q: Mat,
    /// `R`.
    pub r: Mat,
    /// `Q^1/2`.
    pub q_sqrt: Mat,
    /// `R^1/2`.
    pub r_sqrt: Mat,
    /// `(eps_w, eps_e)` of the nominal problem.
    pub eps_w: f64,
    /// See `eps_w`.
    pub eps_e: f64,
    /// The `[synthesis]` table.
    pub synthesis: SynthesisTable,
    /// The `[robust]` table, validated.
    pub robust: Option<RobustTable>,
    /// Solver settings.
    pub solver: sightline_sls::SolverSettings,
    /// The file as parsed (for manifests and `--save`).
    pub raw: ConfigFile,
}

fn matrix(field: &str, rows: &[Vec<f64>]) -> Result<Mat, CliError> {
    if rows.is_empty() || rows[0].is_empty() {
        return Err(CliError::invalid(
            field,
            "is empty; give a non-empty array of rows, e.g. [[1.0, 0.0], [0.0, 1.0]]",
        ));
    }
    let m = from_rows(rows).ok_or_else(|| {
        let lens: Vec<usize> = rows.iter().map(|r| r.len()).collect();
        CliError::invalid(
            field,
            format!(
                "rows have different lengths {lens:?}; every row needs the same number of entries"
            ),
        )
    })?;
    for (i, row) in rows.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            if !v.is_finite() {
                return Err(CliError::invalid(
                    field,
                    format!("entry [{i}][{j}] = {v} is not a finite number"),
                ));
            }
        }
    }
    Ok(m)
}

fn shape(field: &str, m: &Mat, rows: usize, cols: usize, meaning: &str) -> Result<(), CliError> {
    if m.nrows() != rows || m.ncols() != cols {
        return Err(CliError::invalid(
            field,
            format!(
                "has shape {}x{}, expected {rows}x{cols} ({meaning})",
                m.nrows(),
                m.ncols()
            ),
        ));
    }
    Ok(())
}

fn nonneg(field: &str, v: f64) -> Result<(), CliError> {
    if !(v.is_finite() && v >= 0.0) {
        return Err(CliError::invalid(
            field,
            format!("= {v}; expected a finite number >= 0"),
        ));
    }
    Ok(())
}

impl Config {
    /// Parse and validate TOML text; `source` names it in errors.
    pub fn from_toml(text: &str, source: &str) -> Result<Self, CliError> {
        let raw: ConfigFile = toml::from_str(text).map_err(|e| CliError::Parse {
            path: source.to_string(),
            message: e.to_string(),
        })?;
        Self::from_raw(raw, source)
    }

    /// Read, parse and validate a TOML file.
    pub fn from_path(path: &std::path::Path) -> Result<Self, CliError> {
        let text = std::fs::read_to_string(path).map_err(|source| CliError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// Validate a parsed file.
    pub fn from_raw(raw: ConfigFile, source: &str) -> Result<Self, CliError> {
        let a = matrix("system.a", &raw.system.a)?;
        let n = a.nrows();
        shape("system.a", &a, n, n, "A must be square")?;
        let b = matrix("system.b", &raw.system.b)?;
        if b.nrows() != n {
            return Err(CliError::invalid(
                "system.b",
                format!(
                    "has {} rows, expected {n} (one per state, like A)",
                    b.nrows()
                ),
            ));
        }
        let m = b.ncols();
        let c = matrix("system.c", &raw.system.c)?;
        let p = c.nrows();
        if c.ncols() != n {
            return Err(CliError::invalid(
                "system.c",
                format!(
                    "has {} columns, expected {n} (one per state, like A)",
                    c.ncols()
                ),
            ));
        }
        let h = match &raw.system.h {
            Some(h) => {
                let h = matrix("system.h", h)?;
                if h.nrows() != n {
                    return Err(CliError::invalid(
                        "system.h",
                        format!(
                            "has {} rows, expected {n} (one per state, like A)",
                            h.nrows()
                        ),
                    ));
                }
                Some(h)
            }
            None => None,
        };
        let system = StateSpace::new(a, b, c, h)?;
        let q = matrix("cost.q", &raw.cost.q)?;
        shape("cost.q", &q, n, n, "Q weighs the n states")?;
        let r = matrix("cost.r", &raw.cost.r)?;
        shape("cost.r", &r, m, m, "R weighs the m inputs")?;
        let q_sqrt = psd_sqrt("cost.q", &q, false)?;
        let r_sqrt = psd_sqrt("cost.r", &r, true)?;
        if raw.synthesis.horizon == 0 {
            return Err(CliError::invalid(
                "synthesis.horizon",
                "= 0; expected an integer >= 1 (the paper uses 200)",
            ));
        }
        if let Some(b) = raw.synthesis.phi_xe_l1_max {
            if !(b.is_finite() && b > 0.0) {
                return Err(CliError::invalid(
                    "synthesis.phi_xe_l1_max",
                    format!("= {b}; expected a finite bound > 0"),
                ));
            }
        }
        let (eps_w, eps_e) = match (&raw.noise, &raw.robust) {
            (Some(_), Some(_)) => {
                return Err(CliError::invalid(
                    "noise",
                    "a [noise] table cannot be combined with [robust]: the robust program scales w by robust.delta_ref and e by the searched gamma; remove [noise]",
                ))
            }
            (Some(nz), None) => {
                nonneg("noise.eps_w", nz.eps_w)?;
                nonneg("noise.eps_e", nz.eps_e)?;
                (nz.eps_w, nz.eps_e)
            }
            (None, _) => (1.0, 1.0),
        };
        if let Some(rb) = &raw.robust {
            nonneg("robust.slope", rb.slope)?;
            nonneg("robust.r0", rb.r0)?;
            if !(rb.radius.is_finite() && rb.radius > 0.0) {
                return Err(CliError::invalid(
                    "robust.radius",
                    format!("= {}; expected a finite radius > 0", rb.radius),
                ));
            }
            nonneg("robust.delta_ref", rb.delta_ref)?;
            nonneg("robust.r_ref", rb.r_ref)?;
            if rb.r_ref >= rb.radius {
                return Err(CliError::invalid(
                    "robust.r_ref",
                    format!("= {} is not below robust.radius = {}: the reference must lie strictly inside the region where the error model holds", rb.r_ref, rb.radius),
                ));
            }
            if let Some(ts) = &rb.tracking_states {
                if ts.is_empty() {
                    return Err(CliError::invalid(
                        "robust.tracking_states",
                        "is empty; list at least one state index, or omit it to track every state",
                    ));
                }
                if let Some(bad) = ts.iter().find(|&&i| i >= n) {
                    return Err(CliError::invalid(
                        "robust.tracking_states",
                        format!("contains {bad}, but states are numbered 0..{}", n - 1),
                    ));
                }
            }
            if let Some(g) = rb.gamma_max {
                if !(g.is_finite() && g > rb.r0 + rb.r_ref) {
                    return Err(CliError::invalid(
                        "robust.gamma_max",
                        format!("= {g}; gamma is at least r0 + r_ref = {}, so gamma_max must be a finite number above that", rb.r0 + rb.r_ref),
                    ));
                }
            }
            if raw.synthesis.phi_xe_l1_max.is_some() {
                return Err(CliError::invalid(
                    "synthesis.phi_xe_l1_max",
                    "cannot be combined with [robust]: the robust program bounds ||Phi_xe|| through the robustness condition",
                ));
            }
        }
        let per_tap = (n + m) * (n + p);
        let horizon = raw.synthesis.horizon;
        if horizon > sightline_sls::problem::MAX_HORIZON
            || horizon as f64 * per_tap as f64 > sightline_sls::problem::MAX_RESPONSE_VARIABLES
        {
            let limit = (sightline_sls::problem::MAX_RESPONSE_VARIABLES / per_tap as f64)
                .min(sightline_sls::problem::MAX_HORIZON as f64)
                .floor();
            return Err(CliError::invalid(
                "synthesis.horizon",
                format!(
                    "= {horizon} is too large for this plant: at most {limit} (the paper uses 200)"
                ),
            ));
        }
        let solver = raw.solver.clone().unwrap_or_default();
        if !(solver.tolerance > 0.0 && solver.tolerance < 1.0) {
            return Err(CliError::invalid(
                "solver.tolerance",
                format!(
                    "= {}; expected a number in (0, 1), for example 1e-9",
                    solver.tolerance
                ),
            ));
        }
        if !(solver.verify_tolerance > 0.0 && solver.verify_tolerance.is_finite()) {
            return Err(CliError::invalid(
                "solver.verify_tolerance",
                format!(
                    "= {}; expected a finite number > 0, for example 1e-6",
                    solver.verify_tolerance
                ),
            ));
        }
        if solver.max_iter == 0 {
            return Err(CliError::invalid(
                "solver.max_iter",
                "= 0; expected an integer >= 1 (default 200)",
            ));
        }
        if let Some(t) = solver.time_limit {
            if t.is_nan() || t <= 0.0 {
                return Err(CliError::invalid(
                    "solver.time_limit",
                    format!("= {t}; expected seconds > 0 (omit it for no limit)"),
                ));
            }
        }
        Ok(Self {
            source: source.to_string(),
            system,
            q,
            r,
            q_sqrt,
            r_sqrt,
            eps_w,
            eps_e,
            synthesis: raw.synthesis.clone(),
            robust: raw.robust.clone(),
            solver,
            raw,
        })
    }

    /// The tracking selection `[I 0]` (rows of the identity for the tracked states).
    pub fn tracking_selection(&self) -> Mat {
        let n = self.system.n();
        let states: Vec<usize> = self
            .robust
            .as_ref()
            .and_then(|r| r.tracking_states.clone())
            .unwrap_or_else(|| (0..n).collect());
        Mat::from_fn(
            states.len(),
            n,
            |i, j| if states[i] == j { 1.0 } else { 0.0 },
        )
    }
}
