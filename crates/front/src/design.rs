//! `sightline design`: a user's plant and logged perception data in, a certified robust
//! controller out (issue 12, part 1).
//!
//! ```text
//! sightline design --system SYSTEM.toml --data TRAIN.npz [--samples SAMPLES.npz] \
//!     [--reference REF.csv | --delta-ref D --r-ref RR] [--radius R | --radius auto] \
//!     [--objective l1|lqg] [--horizon T] --out DIR [--force]
//! ```
//!
//! The stages are the library code of `reproduce synthetic`: the error model from plain data
//! ([`sightline_robust::fit`]: `R0`, `S` per candidate radius, the radius rule), the waypoint
//! task of Prop. 4.3 ([`sightline_robust::fit::reference_task`], the formula of the synthetic
//! pipeline), the robust program with its `gamma` search ([`robust_synthesis`]), the certificate
//! of Theorem 4.1, and on infeasibility the limits of the program
//! ([`sightline_robust::limits`]). Everything is validated before any work starts, and `DIR` is
//! written as a temporary sibling and renamed into place: it is complete or absent.
//!
//! **Coordinates of the error model.** Distances between states are measured on the tracked
//! states `[I 0] x` (`[design] tracking_states`, default: all states), the coordinates the
//! perception error is assumed to depend on and the rows of `Phi_xe` the certificate uses (for
//! the waypoint plant of Section 5, the positions: `tracking_states = [0, 2]`).

use crate::config::{Config, ConfigFile, CostTable, ObjectiveName, SynthesisTable, SystemTable};
use crate::{export, robust::RobustReport, synth};
use crate::{CliError, Verdict};
use ndarray::{ArrayD, IxDyn};
use serde::{Deserialize, Serialize};
use sightline_robust::fit::{
    centres_with_samples, fit_radius, reference_task, slope_from_centred_samples,
    slope_from_neighbours, FittedRadius, RadiusCandidate, RadiusReason, RadiusRule, TaskBounds,
};
use sightline_robust::limits::{feasibility_limits, FeasibilityLimits};
use sightline_robust::synthesis::{
    robust_synthesis, ErrorModel, RobustObjective, RobustProblem, RobustSynthesis, SearchSettings,
    WaypointTask,
};
use sightline_robust::{
    bin_profile, Certificate, CertificateSpec, ErrorDataset, Norm, ProfilePoint, SafeSet,
    SlopeEstimate,
};
use sightline_sls::SynthesisStatus;
use std::path::{Path, PathBuf};

/// The radius candidates of `--radius auto` (those of `reproduce synthetic`,
/// `error_model.radius_candidates`), in the units of the tracked states.
pub const DEFAULT_RADIUS_CANDIDATES: [f64; 5] = [0.1, 0.2, 0.3, 0.5, 0.75];

/// The radius `r` of the error model: chosen by the radius rule, or given.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Radius {
    /// The candidate of `[design] radius_candidates` with the smallest `gamma_min`.
    #[default]
    Auto,
    /// This radius (a finite number > 0, in the units of the tracked states).
    Given(f64),
}

/// # Examples
///
/// ```
/// use sightline_front::design::Radius;
///
/// assert_eq!("auto".parse::<Radius>()?, Radius::Auto);
/// assert_eq!("0.3".parse::<Radius>()?, Radius::Given(0.3));
/// assert!("large".parse::<Radius>().is_err());
/// # Ok::<(), sightline_front::Error>(())
/// ```
impl std::str::FromStr for Radius {
    type Err = CliError;
    /// `auto` or a number (`--radius`); the number is checked when the design starts.
    fn from_str(s: &str) -> Result<Self, CliError> {
        match s {
            "auto" => Ok(Radius::Auto),
            _ => s.parse::<f64>().map(Radius::Given).map_err(|_| {
                bad(
                    "--radius",
                    format!("= {s}; expected a finite radius > 0 or `auto`"),
                )
            }),
        }
    }
}

impl Serialize for Radius {
    /// `"auto"` or the number.
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Radius::Auto => s.serialize_str("auto"),
            Radius::Given(r) => s.serialize_f64(*r),
        }
    }
}

/// The objective of `--objective`: `l1` (robust L1) or `lqg` (robust LQG, squared H2; `h2` is
/// accepted as well).
///
/// # Errors
///
/// Any other name, as [`CliError::Usage`].
pub fn parse_objective(name: &str) -> Result<RobustObjective, CliError> {
    match name {
        "l1" => Ok(RobustObjective::L1),
        "lqg" | "h2" => Ok(RobustObjective::H2),
        o => Err(CliError::Usage(format!(
            "--objective {o}: expected l1 (robust L1) or lqg (robust LQG, squared H2)"
        ))),
    }
}

/// What `design` is asked for (the `sightline design` command line, typed).
#[derive(Debug, Clone)]
pub struct DesignArgs {
    /// SYSTEM.toml.
    pub system: PathBuf,
    /// TRAIN.npz.
    pub data: PathBuf,
    /// SAMPLES.npz.
    pub samples: Option<PathBuf>,
    /// REF.csv.
    pub reference: Option<PathBuf>,
    /// `--delta-ref`.
    pub delta_ref: Option<f64>,
    /// `--r-ref`.
    pub r_ref: Option<f64>,
    /// The radius `r` of the error model (`--radius R` or `auto`; default [`Radius::Auto`]).
    pub radius: Radius,
    /// Robust L1 or robust LQG (default: `[synthesis] objective` of SYSTEM.toml, `h2` meaning
    /// LQG); [`parse_objective`] reads `l1` / `lqg`.
    pub objective: Option<RobustObjective>,
    /// `--horizon T` (default `[synthesis] horizon`).
    pub horizon: Option<usize>,
    /// Output directory.
    pub out: PathBuf,
    /// Replace an existing `DIR`.
    pub force: bool,
    /// The command line (for the manifest).
    pub command_line: Vec<String>,
}

/// `[design]` in SYSTEM.toml: settings of the error model and the search (all optional).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DesignTable {
    /// States the error model measures distances on and the certificate tracks (zero-based;
    /// default: all).
    pub tracking_states: Option<Vec<usize>>,
    /// Candidates of `--radius auto` (default `[0.1, 0.2, 0.3, 0.5, 0.75]`, as `reproduce
    /// synthetic`).
    pub radius_candidates: Vec<f64>,
    /// The reference may be offset by up to this (inf-norm) from REF.csv at run time: added to
    /// `r_ref` \[0\] (`rollouts.reference_offset` of `reproduce synthetic`).
    pub reference_offset: f64,
    /// The loop may start up to this far from the first waypoint (at rest): `Delta_ref >= it`
    /// and `r_ref >= dist(r_0) + offset + it` \[0\] (`rollouts.initial_position_perturbation`).
    pub start_offset: f64,
    /// The `gamma` search stops when its bracket in `log10(gamma/gamma_min - 1)` is narrower
    /// than this \[1e-4, as `synth`\].
    pub search_log_width: f64,
    /// ... or when the objective varies by less than this (relative) over it \[1e-8\].
    pub search_flatness: f64,
    /// Largest `gamma` the search may consider \[none\].
    pub gamma_max: Option<f64>,
}

impl Default for DesignTable {
    fn default() -> Self {
        let s = SearchSettings::default();
        Self {
            tracking_states: None,
            radius_candidates: DEFAULT_RADIUS_CANDIDATES.to_vec(),
            reference_offset: 0.0,
            start_offset: 0.0,
            search_log_width: s.log_width,
            search_flatness: s.objective_flatness,
            gamma_max: None,
        }
    }
}

/// SYSTEM.toml as parsed: `synth`'s tables plus `[design]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SystemFile {
    system: SystemTable,
    cost: CostTable,
    #[serde(default)]
    synthesis: SynthesisTable,
    solver: Option<sightline_sls::SolverSettings>,
    #[serde(default)]
    design: DesignTable,
    // Accepted only to refuse them with a message that says why.
    robust: Option<toml::Value>,
    noise: Option<toml::Value>,
}

/// Where the slope came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SlopeSource {
    /// SAMPLES.npz: samples drawn around each training point (Prop. 3.2 per ball).
    Samples,
    /// Pairs of training points within the radius (no cover argument).
    TrainingPairs,
}

/// Where `(Delta_ref, r_ref)` came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum TaskSource {
    /// REF.csv.
    Reference {
        /// The file.
        path: String,
        /// Its waypoints.
        waypoints: usize,
        /// `[design] reference_offset`.
        reference_offset: f64,
        /// `[design] start_offset`.
        start_offset: f64,
    },
    /// `--delta-ref` and `--r-ref`.
    Given,
}

/// One candidate radius in `error_model.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidateRecord {
    /// The radius rule's record.
    #[serde(flatten)]
    pub candidate: RadiusCandidate,
    /// Samples (or training pairs) inside the balls at this radius, over all balls.
    pub samples_used: usize,
}

/// `error_model.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorModelFile {
    /// Always `"sightline-error-model"`.
    pub format: String,
    /// `R0 = max_d ||e_d||_inf` over every training point.
    pub r0: f64,
    /// The slope `S` at the chosen radius.
    pub slope: f64,
    /// The chosen radius `r`.
    pub radius: f64,
    /// Whether the radius rule ran (`--radius auto`).
    pub radius_auto: bool,
    /// Why this radius (`rule`: `given`, `smallest_gamma_min`, `none_feasible`).
    pub radius_reason: RadiusReason,
    /// The same in words.
    pub radius_reason_text: String,
    /// Every candidate: `radius`, `slope`, `slope_estimated`, `gamma_min`, `status`,
    /// `samples_used`.
    pub candidates: Vec<CandidateRecord>,
    /// `samples` or `training_pairs`.
    pub slope_source: SlopeSource,
    /// Per-ball slope quantiles at the chosen radius (nearest rank): median, 90 %, 99 %.
    pub slope_median: f64,
    /// 90 % quantile.
    pub slope_q90: f64,
    /// 99 % quantile.
    pub slope_q99: f64,
    /// Training point (index into TRAIN.npz) whose ball attains `S`.
    pub slope_argmax: usize,
    /// Training points (all enter `R0`).
    pub training_points: usize,
    /// Samples in SAMPLES.npz (0 without it).
    pub samples: usize,
    /// States the distances are measured on (zero-based).
    pub tracking_states: Vec<usize>,
    /// Vector norm of distances and errors.
    pub norm: String,
    /// `(Delta_ref, r_ref)` and their ingredients (`null` ingredients when given as flags).
    pub task: TaskBounds,
    /// Where the task came from.
    pub task_source: TaskSource,
    /// The safe set of Lemma 3.1.
    pub safe_set: SafeSetRecord,
}

/// The safe set, described.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SafeSetRecord {
    /// In words, with the numbers.
    pub description: String,
    /// Training points in it (those whose balls were sampled; all of them without SAMPLES.npz).
    pub points: usize,
    /// Their indices into TRAIN.npz when not all of them.
    pub excluded_points: Vec<usize>,
    /// `S`.
    pub slope: f64,
    /// `r`.
    pub radius: f64,
    /// The certified `gamma` (the level of `X_gamma` the loop stays in), when certified.
    pub gamma: Option<f64>,
}

/// Limits of the robust program at one radius (infeasible designs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagnosisAt {
    /// The radius.
    pub radius: f64,
    /// The measured slope there.
    pub slope: f64,
    /// The program's limits (`slope_max`, `slope_max_upper`, `r_ref_max`, the row minima).
    pub limits: FeasibilityLimits,
}

/// Why no controller exists and what to change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnosis {
    /// In words a user can act on.
    pub message: String,
    /// The radius the message is about (the candidate closest to feasibility).
    pub radius: f64,
    /// The program's limits at every radius considered.
    pub per_radius: Vec<DiagnosisAt>,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DesignSummary {
    /// `certified`, `not_certified`, `infeasible` or `not_solved`.
    pub outcome: String,
    /// The synthesis status.
    pub status: SynthesisStatus,
    /// `l1` or `lqg`.
    pub objective_kind: String,
    /// FIR horizon.
    pub horizon: usize,
    /// Controller feedthrough.
    pub feedthrough: bool,
    /// `R0`, `S`, `r`.
    pub model: ErrorModel,
    /// Why this radius, in words.
    pub radius_reason: String,
    /// `Delta_ref`.
    pub delta_ref: f64,
    /// `r_ref`.
    pub r_ref: f64,
    /// The chosen `gamma` of the search.
    pub gamma: Option<f64>,
    /// `gamma_min`.
    pub gamma_min: Option<f64>,
    /// The objective at `gamma` (L1 norm, or squared H2 norm for `lqg`).
    pub objective: Option<f64>,
    /// Theorem 4.1 for the controller.
    pub certificate: Option<Certificate>,
    /// Certified error bound (`certificate.gamma`).
    pub certified_gamma: Option<f64>,
    /// Certified distance to the training data (`certificate.radius_bound`).
    pub certified_radius: Option<f64>,
    /// When infeasible: the diagnosis.
    pub diagnosis: Option<Diagnosis>,
    /// Conic solves of the synthesis.
    pub solves: usize,
    /// Wall time of the whole design (seconds).
    pub seconds: f64,
    /// Files written (relative to DIR), the manifest excluded.
    pub files: Vec<String>,
}

// ---------------------------------------------------------------------------------------------
// Input files.
// ---------------------------------------------------------------------------------------------

fn bad(field: impl Into<String>, message: impl Into<String>) -> CliError {
    CliError::invalid(field, message)
}

/// An npz file's arrays by name.
struct Npz {
    path: String,
    reader: ndarray_npy::NpzReader<std::fs::File>,
    names: Vec<String>,
}

impl Npz {
    fn open(path: &Path) -> Result<Self, CliError> {
        let f = std::fs::File::open(path).map_err(|source| CliError::Read {
            path: path.display().to_string(),
            source,
        })?;
        let mut reader = ndarray_npy::NpzReader::new(f).map_err(|e| CliError::Parse {
            path: path.display().to_string(),
            message: format!("not a readable .npz file ({e}); write it with numpy.savez"),
        })?;
        let names = reader.names().map_err(|e| CliError::Parse {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Ok(Self {
            path: path.display().to_string(),
            reader,
            names,
        })
    }

    fn field(&self, name: &str) -> String {
        format!("{}: array `{name}`", self.path)
    }

    fn require(&self, name: &str) -> Result<(), CliError> {
        if self.names.iter().any(|n| n == name) {
            return Ok(());
        }
        Err(bad(
            self.field(name),
            format!(
                "is missing (the file has {}); save it as numpy.savez(FILE, {name}=...)",
                if self.names.is_empty() {
                    "no arrays".to_string()
                } else {
                    format!("arrays {}", self.names.join(", "))
                }
            ),
        ))
    }

    /// A 2-D float array (float64, or float32 widened) with `cols` columns, every entry finite.
    fn matrix(
        &mut self,
        name: &str,
        cols: usize,
        meaning: &str,
    ) -> Result<Vec<Vec<f64>>, CliError> {
        self.require(name)?;
        let a: ArrayD<f64> = match self.reader.by_name::<ndarray::OwnedRepr<f64>, IxDyn>(name) {
            Ok(a) => a,
            Err(_) => match self.reader.by_name::<ndarray::OwnedRepr<f32>, IxDyn>(name) {
                Ok(a) => a.mapv(f64::from),
                Err(e) => {
                    return Err(bad(
                        self.field(name),
                        format!("cannot be read as float64 or float32 ({e}); convert it with .astype(numpy.float64)"),
                    ))
                }
            },
        };
        if a.ndim() != 2 || a.shape()[1] != cols {
            return Err(bad(
                self.field(name),
                format!(
                    "has shape {:?}, expected (N, {cols}) ({meaning})",
                    a.shape()
                ),
            ));
        }
        let rows: Vec<Vec<f64>> = a
            .outer_iter()
            .map(|r| r.iter().copied().collect())
            .collect();
        for (i, r) in rows.iter().enumerate() {
            if let Some(j) = r.iter().position(|v| !v.is_finite()) {
                return Err(bad(
                    self.field(name),
                    format!(
                        "entry [{i}, {j}] = {} is not a finite number; drop or fix that row",
                        r[j]
                    ),
                ));
            }
        }
        Ok(rows)
    }

    /// A 1-D integer array (any numpy integer dtype).
    fn indices(&mut self, name: &str) -> Result<Vec<i128>, CliError> {
        self.require(name)?;
        macro_rules! try_int {
            ($($t:ty),*) => {
                $(
                    if let Ok(a) = self.reader.by_name::<ndarray::OwnedRepr<$t>, IxDyn>(name) {
                        if a.ndim() != 1 {
                            return Err(bad(
                                self.field(name),
                                format!("has shape {:?}, expected (M,): one training-point index per sample", a.shape()),
                            ));
                        }
                        return Ok(a.iter().map(|&v| v as i128).collect());
                    }
                )*
            };
        }
        try_int!(i64, i32, u64, u32, i16, u16, i8, u8);
        Err(bad(
            self.field(name),
            "is not an integer array; give the index of the training point each sample was drawn \
             around, e.g. numpy.int64",
        ))
    }
}

/// The reference of REF.csv: one waypoint per row, one column per tracked state (the reference
/// for those states; for the waypoint plant the positions, i.e. what the controller subtracts
/// from `y`). A first row that does not parse as numbers is a header (column names). Blank lines
/// and lines starting with `#` are skipped.
pub fn read_reference(path: &Path, cols: usize) -> Result<Vec<Vec<f64>>, CliError> {
    let text = std::fs::read_to_string(path).map_err(|source| CliError::Read {
        path: path.display().to_string(),
        source,
    })?;
    let field = |line: usize| format!("{} line {line}", path.display());
    let mut rows = Vec::new();
    let mut first = true;
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let cells: Vec<&str> = t.split(',').map(str::trim).collect();
        let parsed: Result<Vec<f64>, _> = cells.iter().map(|c| c.parse::<f64>()).collect();
        let row = match parsed {
            Ok(r) => r,
            Err(_) if first => {
                first = false;
                if cells.len() != cols {
                    return Err(bad(
                        field(i + 1),
                        format!(
                            "the header names {} columns, expected {cols} (one per tracked state)",
                            cells.len()
                        ),
                    ));
                }
                continue;
            }
            Err(_) => {
                return Err(bad(
                    field(i + 1),
                    format!("'{t}' is not a row of {cols} comma-separated numbers"),
                ))
            }
        };
        first = false;
        if row.len() != cols {
            return Err(bad(
                field(i + 1),
                format!(
                    "has {} values, expected {cols} (one per tracked state)",
                    row.len()
                ),
            ));
        }
        if let Some(j) = row.iter().position(|v| !v.is_finite()) {
            return Err(bad(
                field(i + 1),
                format!("column {j} = {} is not a finite number", row[j]),
            ));
        }
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(bad(
            path.display().to_string(),
            "has no waypoints; give one row per step",
        ));
    }
    Ok(rows)
}

/// SAMPLES.npz: the centre of each sample, its tracked coordinates and its error.
type Samples = (Vec<usize>, Vec<Vec<f64>>, Vec<Vec<f64>>);

/// A controller found: the problem and its synthesis.
type Found = (RobustProblem, RobustSynthesis);

/// Everything read and validated, before any computation.
struct Inputs {
    cfg: Config,
    design: DesignTable,
    objective: RobustObjective,
    tracked: Vec<usize>,
    /// Training points in the tracked coordinates and their errors.
    points: Vec<Vec<f64>>,
    errors: Vec<Vec<f64>>,
    /// SAMPLES.npz: centres, points (tracked), errors.
    samples: Option<Samples>,
    reference: Option<Vec<Vec<f64>>>,
    task_flags: Option<(f64, f64)>,
    rule: RadiusRule,
}

fn errors_of(c: &sightline_lti::Mat, states: &[Vec<f64>], meas: &[Vec<f64>]) -> Vec<Vec<f64>> {
    states
        .iter()
        .zip(meas)
        .map(|(x, y)| {
            (0..c.nrows())
                .map(|i| y[i] - (0..c.ncols()).map(|j| c[(i, j)] * x[j]).sum::<f64>())
                .collect()
        })
        .collect()
}

fn select(x: &[f64], idx: &[usize]) -> Vec<f64> {
    idx.iter().map(|&i| x[i]).collect()
}

fn check_out(out: &Path, force: bool) -> Result<(), CliError> {
    if out.exists() {
        if !out.is_dir() {
            return Err(bad(
                "--out",
                format!("{} exists and is not a directory", out.display()),
            ));
        }
        let empty = std::fs::read_dir(out)
            .map(|mut d| d.next().is_none())
            .unwrap_or(false);
        if !empty && !force {
            return Err(bad(
                "--out",
                format!(
                    "{} exists and is not empty; pass --force to replace it",
                    out.display()
                ),
            ));
        }
    }
    Ok(())
}

fn read_inputs(a: &DesignArgs) -> Result<Inputs, CliError> {
    check_out(&a.out, a.force)?;
    let src = a.system.display().to_string();
    let text = std::fs::read_to_string(&a.system).map_err(|source| CliError::Read {
        path: src.clone(),
        source,
    })?;
    let file: SystemFile = toml::from_str(&text).map_err(|e| CliError::Parse {
        path: src.clone(),
        message: e.to_string(),
    })?;
    if file.robust.is_some() {
        return Err(bad(
            "robust",
            "design computes the error model (S, R0, r) and the task from the data; remove the \
             [robust] table from SYSTEM.toml (or run `sightline synth` with it)",
        ));
    }
    if file.noise.is_some() {
        return Err(bad(
            "noise",
            "the robust program scales w by Delta_ref and e by the searched gamma; remove [noise]",
        ));
    }
    if file.synthesis.phi_xe_l1_max.is_some() {
        return Err(bad(
            "synthesis.phi_xe_l1_max",
            "cannot be combined with design: the robust program bounds ||Phi_xe|| through the \
             robustness condition; remove it",
        ));
    }
    let mut synthesis = file.synthesis.clone();
    if let Some(t) = a.horizon {
        synthesis.horizon = t;
    }
    let objective = match a.objective {
        None => match synthesis.objective {
            ObjectiveName::L1 => RobustObjective::L1,
            ObjectiveName::H2 => RobustObjective::H2,
        },
        Some(o) => o,
    };
    synthesis.objective = match objective {
        RobustObjective::L1 => ObjectiveName::L1,
        RobustObjective::H2 => ObjectiveName::H2,
    };
    let raw = ConfigFile {
        system: file.system.clone(),
        cost: file.cost.clone(),
        noise: None,
        synthesis,
        robust: None,
        solver: file.solver.clone(),
    };
    let horizon_field = if a.horizon.is_some() {
        "--horizon"
    } else {
        "synthesis.horizon"
    };
    let cfg = Config::from_raw(raw, &src).map_err(|e| match e {
        CliError::Invalid { field, message } if field == "synthesis.horizon" => CliError::Invalid {
            field: horizon_field.into(),
            message,
        },
        other => other,
    })?;
    let (n, p) = (cfg.system.n(), cfg.system.p());
    let d = file.design.clone();
    let tracked: Vec<usize> = match &d.tracking_states {
        Some(ts) => {
            if ts.is_empty() {
                return Err(bad(
                    "design.tracking_states",
                    "is empty; list at least one state index, or omit it to use every state",
                ));
            }
            if let Some(b) = ts.iter().find(|&&i| i >= n) {
                return Err(bad(
                    "design.tracking_states",
                    format!("contains {b}, but states are numbered 0..{}", n - 1),
                ));
            }
            ts.clone()
        }
        None => (0..n).collect(),
    };
    for (name, v) in [
        ("design.reference_offset", d.reference_offset),
        ("design.start_offset", d.start_offset),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(bad(name, format!("= {v}; expected a finite number >= 0")));
        }
    }
    if !(d.search_log_width.is_finite() && d.search_log_width > 0.0) {
        return Err(bad(
            "design.search_log_width",
            format!("= {}; expected a width > 0 (decades)", d.search_log_width),
        ));
    }
    if !(d.search_flatness.is_finite() && (0.0..1.0).contains(&d.search_flatness)) {
        return Err(bad(
            "design.search_flatness",
            format!("= {}; expected a number in [0, 1)", d.search_flatness),
        ));
    }
    if let Some(g) = d.gamma_max {
        if !(g.is_finite() && g > 0.0) {
            return Err(bad(
                "design.gamma_max",
                format!("= {g}; expected a finite gamma > 0"),
            ));
        }
    }
    let rule = match a.radius {
        Radius::Auto => {
            if d.radius_candidates.is_empty() {
                return Err(bad(
                    "design.radius_candidates",
                    "is empty; give at least one radius",
                ));
            }
            if let Some(r) = d
                .radius_candidates
                .iter()
                .find(|r| !(r.is_finite() && **r > 0.0))
            {
                return Err(bad(
                    "design.radius_candidates",
                    format!("contains {r}; every radius must be a finite number > 0"),
                ));
            }
            RadiusRule::Auto(d.radius_candidates.clone())
        }
        Radius::Given(r) if r.is_finite() && r > 0.0 => RadiusRule::Given(r),
        Radius::Given(r) => {
            return Err(bad(
                "--radius",
                format!("= {r}; expected a finite radius > 0 or `auto`"),
            ))
        }
    };
    // The task: a reference file, or both numbers.
    let task_flags = match (&a.reference, a.delta_ref, a.r_ref) {
        (Some(_), None, None) => None,
        (None, Some(dr), Some(rr)) => {
            for (name, v) in [("--delta-ref", dr), ("--r-ref", rr)] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(bad(name, format!("= {v}; expected a finite number >= 0")));
                }
            }
            Some((dr, rr))
        }
        _ => {
            return Err(CliError::Usage(
                "give either --reference REF.csv or both --delta-ref D and --r-ref RR".into(),
            ))
        }
    };
    // TRAIN.npz.
    let mut train = Npz::open(&a.data)?;
    let states = train.matrix(
        "states",
        n,
        "one row per training state x_d, n columns as [system] a",
    )?;
    let meas = train.matrix(
        "measurements",
        p,
        "one row per training state: the perception output p(z_d), p columns as the rows of [system] c",
    )?;
    if meas.len() != states.len() {
        return Err(bad(
            train.field("measurements"),
            format!(
                "has {} rows but `states` has {}: one measurement per state",
                meas.len(),
                states.len()
            ),
        ));
    }
    if states.len() < n {
        return Err(bad(
            train.field("states"),
            format!(
                "has {} rows, fewer than the {n} states of the plant; collect at least n training points",
                states.len()
            ),
        ));
    }
    let errors = errors_of(cfg.system.c(), &states, &meas);
    let points: Vec<Vec<f64>> = states.iter().map(|x| select(x, &tracked)).collect();
    // SAMPLES.npz.
    let samples = match &a.samples {
        None => None,
        Some(path) => {
            let mut s = Npz::open(path)?;
            let centers = s.indices("centers")?;
            let sx = s.matrix("states", n, "one row per sample state, n columns")?;
            let sy = s.matrix("measurements", p, "one row per sample: p(z) at that state")?;
            if sx.len() != centers.len() || sy.len() != centers.len() {
                return Err(bad(
                    s.field("states"),
                    format!(
                        "`centers`, `states` and `measurements` need one row per sample; they have {}, {} and {}",
                        centers.len(),
                        sx.len(),
                        sy.len()
                    ),
                ));
            }
            if centers.is_empty() {
                return Err(bad(
                    s.field("centers"),
                    "is empty; give at least one sample",
                ));
            }
            let nt = states.len() as i128;
            let mut idx = Vec::with_capacity(centers.len());
            for (j, &c) in centers.iter().enumerate() {
                if c < 0 || c >= nt {
                    return Err(bad(
                        s.field("centers"),
                        format!(
                            "entry {j} = {c} is out of range: TRAIN.npz has {nt} training points (indices 0..{})",
                            nt - 1
                        ),
                    ));
                }
                idx.push(c as usize);
            }
            let se = errors_of(cfg.system.c(), &sx, &sy);
            let sp: Vec<Vec<f64>> = sx.iter().map(|x| select(x, &tracked)).collect();
            Some((idx, sp, se))
        }
    };
    let reference = match &a.reference {
        Some(p) => Some(read_reference(p, tracked.len())?),
        None => None,
    };
    Ok(Inputs {
        cfg,
        design: d,
        objective,
        tracked,
        points,
        errors,
        samples,
        reference,
        task_flags,
        rule,
    })
}

// ---------------------------------------------------------------------------------------------
// The design.
// ---------------------------------------------------------------------------------------------

/// Everything `design` computed.
pub struct Outcome {
    /// `summary.json`.
    pub summary: DesignSummary,
    /// `error_model.json`.
    pub error_model: ErrorModelFile,
    /// Certified, not certified, infeasible or not solved.
    pub verdict: Verdict,
}

fn robust_problem(inp: &Inputs, model: ErrorModel, task: &TaskBounds) -> RobustProblem {
    let cfg = &inp.cfg;
    RobustProblem {
        system: cfg.system.clone(),
        q_sqrt: cfg.q_sqrt.clone(),
        r_sqrt: cfg.r_sqrt.clone(),
        horizon: cfg.synthesis.horizon,
        feedthrough: cfg.synthesis.feedthrough,
        objective: inp.objective,
        model,
        task: WaypointTask {
            delta_ref: task.delta_ref,
            r_ref: task.r_ref,
            tracking_states: inp.design.tracking_states.clone(),
        },
        search: SearchSettings {
            gamma_max: inp.design.gamma_max,
            log_width: inp.design.search_log_width,
            objective_flatness: inp.design.search_flatness,
            ..SearchSettings::default()
        },
        solver: cfg.solver.clone(),
    }
}

fn gamma_min(p: &RobustProblem) -> Result<(SynthesisStatus, Option<f64>), CliError> {
    let sol = p.gamma_min()?;
    let v = (sol.status.has_solution() && sol.value.is_finite()).then_some(sol.value);
    Ok((sol.status, v))
}

/// Runs the design (no files written): returns the results and, when a controller was found,
/// the synthesis.
fn compute(inp: &Inputs) -> Result<(Outcome, Option<Found>, Profile), CliError> {
    let t0 = std::time::Instant::now();
    let all = ErrorDataset::new(&inp.points, &inp.errors, Norm::Inf)?;
    let r0 = all.r0();
    let n_train = inp.points.len();
    // The safe set uses the training points whose balls were sampled (all without samples).
    let (keep, excluded): (Vec<usize>, Vec<usize>) = match &inp.samples {
        Some((centers, _, _)) => {
            let has = centres_with_samples(n_train, centers);
            (0..n_train).partition(|&i| has[i])
        }
        None => ((0..n_train).collect(), Vec::new()),
    };
    let safe_data = if excluded.is_empty() {
        all.clone()
    } else {
        let pts: Vec<Vec<f64>> = keep.iter().map(|&i| inp.points[i].clone()).collect();
        let es: Vec<Vec<f64>> = keep.iter().map(|&i| inp.errors[i].clone()).collect();
        ErrorDataset::new(&pts, &es, Norm::Inf)?
    };
    // The task (Prop. 4.3), as reproduce synthetic computes it.
    let (task, task_source, far_row) = match (&inp.reference, inp.task_flags) {
        (Some(wp), _) => {
            let nominal = reference_task(wp, &safe_data, wp.len())?;
            let far = wp
                .iter()
                .enumerate()
                .map(|(k, w)| {
                    (
                        k,
                        safe_data.nearest(w).map(|n| n.distance).unwrap_or(f64::NAN),
                    )
                })
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(k, _)| k);
            (
                TaskBounds::with_margins(
                    nominal,
                    inp.design.reference_offset,
                    0.0,
                    inp.design.start_offset,
                ),
                TaskSource::Reference {
                    path: String::new(),
                    waypoints: wp.len(),
                    reference_offset: inp.design.reference_offset,
                    start_offset: inp.design.start_offset,
                },
                far,
            )
        }
        (None, Some((dr, rr))) => (
            TaskBounds {
                nominal_step: f64::NAN,
                nominal_distance: f64::NAN,
                start_distance: f64::NAN,
                delta_ref: dr,
                r_ref: rr,
            },
            TaskSource::Given,
            None,
        ),
        (None, None) => unreachable!("validated in read_inputs"),
    };
    // The reference must lie inside the region the error model covers.
    let r_max = match &inp.rule {
        RadiusRule::Given(r) => *r,
        RadiusRule::Auto(c) => c.iter().copied().fold(0.0, f64::max),
    };
    if task.r_ref >= r_max {
        let (field, what) = match (&inp.reference, far_row) {
            (Some(_), Some(k)) => (
                "--reference".to_string(),
                format!(
                    "the reference lies r_ref = {:.6} from the training data (farthest at waypoint {k}, distance {:.6}, plus the offsets)",
                    task.r_ref, task.nominal_distance
                ),
            ),
            _ => ("--r-ref".to_string(), format!("r_ref = {}", task.r_ref)),
        };
        return Err(bad(
            field,
            format!(
                "{what}, at or beyond the largest radius r = {r_max} within which the error model \
                 holds: the data do not reach the reference. Collect training data along the \
                 reference (within r of every waypoint), or give a larger --radius / \
                 design.radius_candidates if the perception error is slope-bounded that far"
            ),
        ));
    }
    // The slope per radius.
    let samples_ds = match &inp.samples {
        Some((_, sp, se)) => Some(ErrorDataset::new(sp, se, Norm::Inf)?),
        None => None,
    };
    // Samples inside the balls at each radius, recorded as the rule estimates the slopes.
    let used = std::cell::RefCell::new(Vec::<(f64, usize)>::new());
    let slope_at = |r: f64| -> Result<(SlopeEstimate, f64), CliError> {
        let s = match &inp.samples {
            Some((centers, sp, se)) => slope_from_centred_samples(&all, centers, sp, se, r)?,
            None => slope_from_neighbours(&all, &all, r)?,
        };
        used.borrow_mut()
            .push((r, s.samples_per_point.iter().sum()));
        let m = s.max;
        Ok((s, m))
    };
    let fitted: FittedRadius = fit_radius(
        r0,
        &inp.rule,
        &slope_at,
        &|model| gamma_min(&robust_problem(inp, model, &task)),
        &|| {},
    )?;
    let used = used.into_inner();
    let candidates: Vec<CandidateRecord> = fitted
        .candidates
        .iter()
        .zip(&used)
        .map(|(c, &(_, n))| CandidateRecord {
            candidate: c.clone(),
            samples_used: n,
        })
        .collect();
    let model = fitted.model;
    let safe_set = SafeSet::new(safe_data.clone(), model.slope, model.radius)?;
    let problem = robust_problem(inp, model, &task);
    let syn = robust_synthesis(&problem)?;

    let certificate = syn.certificate.clone();
    let certified = certificate
        .as_ref()
        .is_some_and(|c| c.verdict.is_certified());
    let (outcome, verdict) = match syn.status {
        SynthesisStatus::Optimal if certified => ("certified", Verdict::Ok),
        SynthesisStatus::Optimal => ("not_certified", Verdict::NotCertified),
        SynthesisStatus::Infeasible | SynthesisStatus::Unbounded => {
            ("infeasible", Verdict::Infeasible)
        }
        _ => ("not_solved", Verdict::NotSolved),
    };
    let diagnosis = if verdict == Verdict::Infeasible {
        Some(diagnose(inp, &fitted, &task)?)
    } else {
        None
    };
    let gamma_cert = certificate.as_ref().and_then(|c| c.gamma);
    let slope_source = if inp.samples.is_some() {
        SlopeSource::Samples
    } else {
        SlopeSource::TrainingPairs
    };
    let description = format!(
        "X_gamma = union over the {} training points x_d of {{x : ||[I 0](x - x_d)||_inf <= r, \
         ||e_d||_inf + S ||[I 0](x - x_d)||_inf <= gamma}} with S = {:.6}, r = {}, [I 0] the \
         states {:?} (Lemma 3.1: ||e(x)||_inf <= gamma on it if e is S-slope bounded within r of \
         every x_d){}",
        safe_data.len(),
        model.slope,
        model.radius,
        inp.tracked,
        match gamma_cert {
            Some(g) => format!("; the certified loop stays in X_gamma with gamma = {g:.6}"),
            None => String::new(),
        }
    );
    let error_model = ErrorModelFile {
        format: "sightline-error-model".into(),
        r0,
        slope: model.slope,
        radius: model.radius,
        radius_auto: fitted.radius_auto,
        radius_reason: fitted.reason,
        radius_reason_text: fitted.reason.describe(model.radius),
        candidates,
        slope_source,
        slope_median: fitted.slope.median,
        slope_q90: fitted.slope.q90,
        slope_q99: fitted.slope.q99,
        slope_argmax: fitted.slope.argmax,
        training_points: n_train,
        samples: inp.samples.as_ref().map_or(0, |s| s.0.len()),
        tracking_states: inp.tracked.clone(),
        norm: "inf".into(),
        task,
        task_source,
        safe_set: SafeSetRecord {
            description,
            points: safe_data.len(),
            excluded_points: excluded,
            slope: model.slope,
            radius: model.radius,
            gamma: gamma_cert,
        },
    };
    let summary = DesignSummary {
        outcome: outcome.into(),
        status: syn.status,
        objective_kind: match inp.objective {
            RobustObjective::L1 => "l1".into(),
            RobustObjective::H2 => "lqg".into(),
        },
        horizon: problem.horizon,
        feedthrough: problem.feedthrough,
        model,
        radius_reason: error_model.radius_reason_text.clone(),
        delta_ref: task.delta_ref,
        r_ref: task.r_ref,
        gamma: syn.gamma,
        gamma_min: syn.gamma_min,
        objective: syn.objective,
        certified_gamma: gamma_cert,
        certified_radius: certificate.as_ref().and_then(|c| c.radius_bound),
        certificate,
        diagnosis,
        solves: syn.solves,
        seconds: t0.elapsed().as_secs_f64(),
        files: Vec::new(),
    };
    // The error profile: samples (distance to the nearest training point of the safe set) and
    // the training points (distance to the nearest other training point).
    let sample_profile = match &samples_ds {
        Some(ds) => safe_set.error_profile(ds)?,
        None => Vec::new(),
    };
    let mut training_profile = Vec::new();
    for i in 0..all.len() {
        let near = all.within(all.state(i), model.radius)?;
        if let Some(nb) = near.iter().find(|nb| nb.index != i && nb.distance > 0.0) {
            training_profile.push(ProfilePoint {
                distance_to_nearest: nb.distance,
                nearest_index: nb.index,
                error_norm: all.error_norm(i),
                bound: Some(all.error_norm(nb.index) + model.slope * nb.distance),
            });
        }
    }
    let profile = Profile {
        samples: sample_profile,
        training: training_profile,
    };
    let synthesis = syn.response.is_some().then_some((problem, syn));
    Ok((
        Outcome {
            summary,
            error_model,
            verdict,
        },
        synthesis,
        profile,
    ))
}

/// The limits of the program at every radius considered, and the message.
fn diagnose(inp: &Inputs, fitted: &FittedRadius, task: &TaskBounds) -> Result<Diagnosis, CliError> {
    let mut per = Vec::new();
    for c in &fitted.candidates {
        if task.r_ref >= c.radius {
            continue;
        }
        let p = robust_problem(
            inp,
            ErrorModel {
                slope: c.slope,
                r0: fitted.model.r0,
                radius: c.radius,
            },
            task,
        );
        per.push(DiagnosisAt {
            radius: c.radius,
            slope: c.slope,
            limits: feasibility_limits(&p, 1e-6, 40)?,
        });
    }
    // The radius closest to feasibility: the smallest left-hand side.
    let best = per
        .iter()
        .min_by(|a, b| a.limits.at_model.lhs.total_cmp(&b.limits.at_model.lhs))
        .cloned()
        .ok_or_else(|| bad("--radius", "no candidate radius exceeds r_ref"))?;
    let l = &best.limits;
    let r = best.radius;
    let mut msg = format!(
        "no robust controller exists for this data: at r = {r} the robustness condition's smallest \
         achievable left-hand side is {:.6} > 1 (S = {:.6}, R0 = {:.3e}, Delta_ref = {:.6}, r_ref = {:.6}). \
         Any one of these would make it feasible: ",
        l.at_model.lhs, best.slope, fitted.model.r0, task.delta_ref, task.r_ref
    );
    let mut options = Vec::new();
    match l.slope_max {
        Some(x) => options.push(format!(
            "the perception error must grow at most {x:.6} per unit of distance (measured S = {:.6} \
             at r = {r}; a map whose error varies less away from its training data, or more \
             training data so that every ball is smaller)",
            best.slope
        )),
        None => options.push(format!(
            "no slope is small enough at r = {r}: even S = 0 leaves {:.6} > 1 from R0 and the \
             waypoint steps alone",
            l.at_zero_slope.lhs
        )),
    }
    if l.r_ref_max > 0.0 {
        options.push(format!(
            "collect training data within {:.6} of the reference (now r_ref = {:.6}: the reference's \
             farthest point from the training data, plus the offsets)",
            l.r_ref_max, task.r_ref
        ));
    } else {
        options.push(
            "no reference distance is small enough: even a reference on the training data \
             (r_ref = 0) is infeasible"
                .to_string(),
        );
    }
    msg.push_str(&options.join("; or "));
    msg.push('.');
    Ok(Diagnosis {
        message: msg,
        radius: r,
        per_radius: per,
    })
}

/// Error-profile points.
pub struct Profile {
    /// SAMPLES.npz points.
    pub samples: Vec<ProfilePoint>,
    /// Training points against their nearest other training point.
    pub training: Vec<ProfilePoint>,
}

// ---------------------------------------------------------------------------------------------
// Outputs.
// ---------------------------------------------------------------------------------------------

fn werr(path: &Path) -> impl Fn(sightline_report::ReportError) -> CliError + '_ {
    move |e| CliError::Write {
        path: path.display().to_string(),
        source: std::io::Error::other(e.to_string()),
    }
}

fn json_text<T: Serialize>(v: &T) -> Vec<u8> {
    let mut s = serde_json::to_string_pretty(v).expect("plain data serialises");
    s.push('\n');
    s.into_bytes()
}

fn write_profile(
    dir: &Path,
    model: &ErrorModel,
    prof: &Profile,
    files: &mut Vec<PathBuf>,
) -> Result<(), CliError> {
    use sightline_report::{scatter_plot, write_csv, LineSeries, ScatterSeries};
    let split = |pts: &[ProfilePoint]| {
        (
            pts.iter()
                .map(|p| p.distance_to_nearest)
                .collect::<Vec<_>>(),
            pts.iter().map(|p| p.error_norm).collect::<Vec<_>>(),
        )
    };
    let (sd, se) = split(&prof.samples);
    let (td, te) = split(&prof.training);
    let mut scatter = Vec::new();
    if !sd.is_empty() {
        scatter.push(ScatterSeries {
            label: "samples (SAMPLES.npz)".into(),
            x: sd.clone(),
            y: se.clone(),
        });
    }
    if !td.is_empty() {
        scatter.push(ScatterSeries {
            label: "training points (nearest other training point)".into(),
            x: td.clone(),
            y: te.clone(),
        });
    }
    let all: Vec<ProfilePoint> = prof.samples.iter().chain(&prof.training).copied().collect();
    let bins = bin_profile(&all, model.radius / 10.0)?;
    let (bx, by): (Vec<f64>, Vec<f64>) = bins
        .iter()
        .filter_map(|b| b.max_error.map(|m| (0.5 * (b.lo + b.hi), m)))
        .unzip();
    let mut lines = Vec::new();
    if !bx.is_empty() {
        lines.push(LineSeries::new("binned max", bx, by).with_markers());
    }
    lines.push(
        LineSeries::new(
            "Lemma 3.1 bound R0 + S d, d <= r",
            vec![0.0, model.radius],
            vec![model.r0, model.r0 + model.slope * model.radius],
        )
        .dashed(),
    );
    let stem = dir.join("error_profile");
    let f = scatter_plot(
        &stem,
        &format!(
            "Perception error profile (R0 = {:.1e}, S = {:.3}, r = {})",
            model.r0, model.slope, model.radius
        ),
        "distance to nearest training point ||[I 0](x - x_d)||_inf",
        "perception error ||p(z) - Cx||_inf",
        &scatter,
        &lines,
    )
    .map_err(werr(&stem))?;
    files.extend(f.paths());
    let src: Vec<f64> = std::iter::repeat_n(0.0, sd.len())
        .chain(std::iter::repeat_n(1.0, td.len()))
        .collect();
    let dist: Vec<f64> = all.iter().map(|p| p.distance_to_nearest).collect();
    let err: Vec<f64> = all.iter().map(|p| p.error_norm).collect();
    let bound: Vec<f64> = all.iter().map(|p| p.bound.unwrap_or(f64::NAN)).collect();
    let p = dir.join("error_profile_points.csv");
    write_csv(
        &p,
        &[
            "source_samples0_training1",
            "distance",
            "error_inf",
            "lemma31_bound_or_nan",
        ],
        &[&src, &dist, &err, &bound],
    )
    .map_err(werr(&p))?;
    files.push(p);
    Ok(())
}

/// The human-readable summary (stdout and `summary.md`).
pub fn summary_text(s: &DesignSummary, em: &ErrorModelFile) -> String {
    use std::fmt::Write;
    let mut t = String::new();
    let kind = if s.objective_kind == "l1" {
        "robust L1"
    } else {
        "robust LQG (squared H2)"
    };
    let conv = if s.feedthrough {
        "with feedthrough"
    } else {
        "strictly proper"
    };
    let _ = writeln!(t, "# sightline design\n");
    let _ = writeln!(
        t,
        "- outcome: **{}** ({kind}, horizon T = {}, {conv}; status {})",
        s.outcome, s.horizon, s.status
    );
    let _ = writeln!(
        t,
        "- error model: R0 = {:.6e}, S = {:.6} (from {}), r = {}",
        s.model.r0,
        s.model.slope,
        match em.slope_source {
            SlopeSource::Samples => format!("{} samples around the training points", em.samples),
            SlopeSource::TrainingPairs =>
                "pairs of training points within r (no SAMPLES.npz: weaker, see README)".into(),
        },
        s.model.radius
    );
    let _ = writeln!(t, "- radius: {}", s.radius_reason);
    if em.radius_auto {
        for c in &em.candidates {
            let _ = writeln!(
                t,
                "  - r = {}: S = {:.6}, gamma_min = {}",
                c.candidate.radius,
                c.candidate.slope,
                c.candidate
                    .gamma_min
                    .map_or("infeasible".to_string(), |g| format!("{g:.6}"))
            );
        }
    }
    let _ = writeln!(
        t,
        "- task: Delta_ref = {:.6}, r_ref = {:.6} ({} training points in the safe set)",
        s.delta_ref, s.r_ref, em.safe_set.points
    );
    if let (Some(g), Some(o)) = (s.gamma, s.objective) {
        let _ = writeln!(
            t,
            "- synthesis: gamma = {g:.6} (gamma_min {:.6}), objective = {o:.8}, {} solves",
            s.gamma_min.unwrap_or(f64::NAN),
            s.solves
        );
    }
    if let Some(c) = &s.certificate {
        match (c.gamma, c.radius_bound) {
            (Some(g), Some(rb)) => {
                let _ = writeln!(
                    t,
                    "- certificate (Theorem 4.1): ||e|| <= {g:.6} and the tracked state stays within {rb:.6} of the training data (margin {:.6}, ||[I 0] Phi_xe||_L1 = {:.6})",
                    c.margin, c.inputs.phi_xe_l1
                );
            }
            _ => {
                let _ = writeln!(
                    t,
                    "- certificate: the robustness condition FAILS (margin {:.6})",
                    c.margin
                );
            }
        }
    }
    if let Some(d) = &s.diagnosis {
        let _ = writeln!(t, "- diagnosis: {}", d.message);
    }
    let _ = writeln!(t, "- time: {:.2} s", s.seconds);
    t
}

/// Runs `design` and writes `DIR` (complete or absent). Returns the summary and the verdict.
///
/// # Errors
///
/// Bad input, each naming the offending file or value and the fix (an unreadable SYSTEM.toml,
/// arrays of the wrong shape or with non-finite entries in TRAIN.npz, a radius <= 0, an
/// existing `DIR` without `force`, ...), or an output that cannot be written. Infeasible, not
/// solved and not certified designs are verdicts, with `DIR` written.
///
/// # Examples
///
/// ```no_run
/// use sightline_front::design::{self, DesignArgs, Radius};
/// use sightline_robust::synthesis::RobustObjective;
///
/// let o = design::run(&DesignArgs {
///     system: "examples/design/SYSTEM.toml".into(),
///     data: "examples/design/TRAIN.npz".into(),
///     samples: None,
///     reference: None,
///     delta_ref: Some(0.01),
///     r_ref: Some(0.05),
///     radius: Radius::Auto,
///     objective: Some(RobustObjective::L1),
///     horizon: Some(50),
///     out: "out/design".into(),
///     force: true,
///     command_line: Vec::new(),
/// })?;
/// println!("{:?}: gamma = {:?}", o.verdict, o.summary.gamma);
/// # Ok::<(), sightline_front::Error>(())
/// ```
pub fn run(a: &DesignArgs) -> Result<Outcome, CliError> {
    let started = std::time::SystemTime::now();
    let t0 = std::time::Instant::now();
    let inp = read_inputs(a)?;
    let (mut outcome, synthesis, profile) = compute(&inp)?;
    if let TaskSource::Reference { path, .. } = &mut outcome.error_model.task_source {
        *path = a
            .reference
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_default();
    }
    // Write into a temporary sibling, then rename into place.
    let out = &a.out;
    let parent = sightline_atomic::parent_dir(out);
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .ok_or_else(|| bad("--out", "the directory needs a name"))?;
    let io = |path: &Path| {
        let p = path.display().to_string();
        move |source| CliError::Write { path: p, source }
    };
    std::fs::create_dir_all(&parent).map_err(io(&parent))?;
    let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir(&tmp).map_err(io(&tmp))?;
    let written = (|| -> Result<(), CliError> {
        let mut files: Vec<PathBuf> = Vec::new();
        if let Some((problem, syn)) = &synthesis {
            let resp = syn.response.as_ref().expect("kept only with a response");
            let rep = RobustReport {
                source: a.system.display().to_string(),
                status: syn.status,
                objective_kind: inp.cfg.synthesis.objective,
                gamma: syn.gamma,
                gamma_min: syn.gamma_min,
                objective: syn.objective,
                horizon: problem.horizon,
                feedthrough: problem.feedthrough,
                norms: syn.norms,
                certificate: syn.certificate.clone(),
                search: syn.search.clone(),
                constraint_violation: syn.constraint_violation,
                solve_seconds: syn.seconds,
                solves: syn.solves,
                diagnosis: syn.diagnosis.clone(),
                certificate_spec: Some(problem.certificate_spec()),
                reference_form: Default::default(),
                reference_certificate: None,
                reference_file: None,
            };
            let json = tmp.join("controller.json");
            let value = serde_json::to_value(&rep).expect("report serialises");
            synth::save_controller(&json, &inp.cfg.system, resp, value)?;
            let npz = tmp.join("controller.npz");
            export::save_npz_beside(&json, &npz)?;
            files.push(json.clone());
            files.push(npz);
            // The certificate, recomputed from the saved file as `certify` does.
            let spec: CertificateSpec = problem.certificate_spec();
            let cert = crate::certify::run(&json, Some(spec))?;
            let p = tmp.join("certificate.json");
            crate::fsutil::write_atomic(&p, &json_text(&cert))?;
            files.push(p);
        }
        write_profile(&tmp, &outcome.summary.model, &profile, &mut files)?;
        let p = tmp.join("error_model.json");
        crate::fsutil::write_atomic(&p, &json_text(&outcome.error_model))?;
        files.push(p);
        let mut names: Vec<String> = files
            .iter()
            .map(|f| {
                f.strip_prefix(&tmp)
                    .unwrap_or(f)
                    .to_string_lossy()
                    .into_owned()
            })
            .collect();
        names.push("summary.md".into());
        names.push("summary.json".into());
        outcome.summary.files = names;
        outcome.summary.seconds = t0.elapsed().as_secs_f64();
        let p = tmp.join("summary.md");
        crate::fsutil::write_atomic(
            &p,
            summary_text(&outcome.summary, &outcome.error_model).as_bytes(),
        )?;
        files.push(p);
        let p = tmp.join("summary.json");
        crate::fsutil::write_atomic(&p, &json_text(&outcome.summary))?;
        files.push(p);
        let dir = sightline_report::OutputDir::create(&tmp, false).map_err(werr(&tmp))?;
        let run = sightline_report::RunInfo {
            tool: "sightline".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            command_line: a.command_line.clone(),
            config: serde_json::json!({
                "system": a.system.display().to_string(),
                "data": a.data.display().to_string(),
                "samples": a.samples.as_ref().map(|p| p.display().to_string()),
                "reference": a.reference.as_ref().map(|p| p.display().to_string()),
                "delta_ref": a.delta_ref,
                "r_ref": a.r_ref,
                "radius": a.radius,
                "objective": outcome.summary.objective_kind,
                "horizon": inp.cfg.synthesis.horizon,
                "system_file": inp.cfg.raw,
                "design": inp.design,
            }),
            seeds: serde_json::json!({}),
        };
        let m = sightline_report::Manifest::build(&dir, run, started, t0.elapsed(), &files)
            .map_err(werr(&tmp))?;
        m.write(&dir).map_err(werr(&tmp))?;
        sightline_atomic::replace_dir(&tmp, out).map_err(io(out))?;
        Ok(())
    })();
    if written.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    written?;
    Ok(outcome)
}
