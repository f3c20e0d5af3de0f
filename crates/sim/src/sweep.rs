//! A map of the regimes: the synthetic experiment over a grid of one or two settings.
//!
//! A sweep file names a base experiment config, optional settings applied to every cell, and one
//! or two axes, each a config field (dotted path, e.g. `camera.sigma_fraction`) with a list of
//! values:
//!
//! ```toml
//! base = "authors-v1.toml"          # relative to the sweep file; omitted: the defaults
//! fail_distance = 0.1               # optional, see below
//! [set]                             # optional: every cell
//! rollouts.count = 50
//! [[axes]]
//! name = "camera.sigma_fraction"
//! values = [0.04, 0.06, 0.08]
//! [[axes]]
//! name = "reference.speed"          # derived axis: world units per second
//! values = [0.2, 0.4]
//! ```
//!
//! Besides every field of [`SyntheticConfig`], the derived axis `reference.speed` (world units
//! per second along the circle) sets `reference.period_steps = 2 pi radius / (speed dt)`.
//!
//! Every cell's config is built and validated before any work starts ([`SweepPlan::load`]):
//! an unknown axis, an empty list, a value the config rejects, a bad shard are errors naming the
//! field. Cells are numbered row-major (the first axis varies slowest); `--shard I/N` runs the
//! cells with `index % N == I - 1`. Each cell runs stages 1-4 of the experiment
//! ([`crate::run_experiment`], thread-count independent), cells in parallel on the rayon pool.
//!
//! Per cell: the error model (`R0`, `S` at each candidate radius and `gamma_min`), whether the
//! data-derived robust program is feasible at some candidate radius (`gamma_min` exists) and the
//! smallest `gamma_min`, the smallest achievable left-hand side of its robustness row over the
//! candidates when it is not ([`min_robustness_lhs`]: how far the condition is missed); per
//! controller its certificate under the data-derived model, the median worst tracking error
//! and the share of rollouts that **fail**: leave the camera's field of view, diverge, or leave
//! the training data's neighbourhood: get farther from every training position (inf-norm) than
//! where they started plus `fail_distance` (world units; default a tenth of the field of view's
//! x-width). The start is discounted because random initial states may begin away from the
//! data; what fails is a loop that drives the state *away* from it.
//!
//! `cells.csv` holds no timing, so a run, and shards merged by [`merge`], give byte-identical
//! files.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sightline_report::heatmap::{HeatCategory, HeatCell, HeatMap};
use sightline_report::{Manifest, OutputDir, RunInfo};
use sightline_robust::synthesis::RobustObjective;
use sightline_sls::problem::{Objective, SynthesisProblem};
use sightline_sls::synthesize;

use crate::config::SyntheticConfig;
use crate::controllers::ControllerKind;
use crate::error::SimError;
use crate::error_model::{robust_problem, solver_settings};

/// The derived axis setting the reference speed (world units per second).
pub const SPEED_AXIS: &str = "reference.speed";

/// One axis of a sweep file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// Dotted config path (or [`SPEED_AXIS`]).
    pub name: String,
    /// Values, in order.
    pub values: Vec<toml::Value>,
}

/// A sweep file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// Base experiment config (relative to the sweep file) [omitted: the defaults].
    pub base: Option<PathBuf>,
    /// Settings applied to every cell (a TOML table like the config's).
    #[serde(default)]
    pub set: toml::Table,
    /// Failure distance from the training data (inf-norm) [omitted: 0.1 x the field's width].
    pub fail_distance: Option<f64>,
    /// One or two axes.
    pub axes: Vec<Axis>,
}

/// A shard `I/N` (1-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// `I`, in `1..=N`.
    pub index: usize,
    /// `N >= 1`.
    pub count: usize,
}

impl Shard {
    /// Parses `I/N` (`1 <= I <= N`).
    pub fn parse(text: &str) -> Result<Self, SimError> {
        let bad = || SimError::InvalidConfig {
            field: "--shard",
            value: text.to_string(),
            fix: "I/N with integers 1 <= I <= N, e.g. 1/4".into(),
        };
        let (a, b) = text.split_once('/').ok_or_else(bad)?;
        let index: usize = a.trim().parse().map_err(|_| bad())?;
        let count: usize = b.trim().parse().map_err(|_| bad())?;
        if count == 0 || index == 0 || index > count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }

    /// Whether cell `i` belongs to this shard.
    pub fn contains(&self, i: usize) -> bool {
        i % self.count == self.index - 1
    }
}

/// One cell: its index, the axis values (as text) and the validated config.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedCell {
    /// Row-major index.
    pub index: usize,
    /// Position on each axis.
    pub coords: Vec<usize>,
    /// The axis values as written.
    pub labels: Vec<String>,
    /// The cell's validated config.
    pub config: SyntheticConfig,
}

/// A validated sweep: every cell's config built and checked.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepPlan {
    /// The file as read.
    pub file: SweepFile,
    /// The base config (after `set`).
    pub base: SyntheticConfig,
    /// The failure distance used.
    pub fail_distance: f64,
    /// All cells.
    pub cells: Vec<PlannedCell>,
}

/// The identity of a sweep recorded in `sweep.json` (shards of one sweep share it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepIdentity {
    /// Axis names.
    pub axes: Vec<String>,
    /// Axis values as text.
    pub values: Vec<Vec<String>>,
    /// The base config (after `set`).
    pub base: SyntheticConfig,
    /// Failure distance.
    pub fail_distance: f64,
    /// Number of cells.
    pub cells: usize,
}

/// `sweep.json`: the identity plus which cells this directory holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepRecord {
    /// The sweep.
    pub sweep: SweepIdentity,
    /// Shard run (`None`: all cells, or a merge).
    pub shard: Option<Shard>,
    /// Cell indices held.
    pub cells: Vec<usize>,
}

fn invalid_axis(field: &'static str, value: impl Into<String>, fix: impl Into<String>) -> SimError {
    SimError::InvalidConfig {
        field,
        value: value.into(),
        fix: fix.into(),
    }
}

fn label_of(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Sets the dotted `path` in `root` to `value`; `Err(())` when a parent table does not exist.
fn set_path(root: &mut toml::Table, path: &str, value: toml::Value) -> Result<(), ()> {
    let parts: Vec<&str> = path.split('.').collect();
    let (last, parents) = parts.split_last().ok_or(())?;
    let mut t = root;
    for p in parents {
        t = match t.get_mut(*p) {
            Some(toml::Value::Table(sub)) => sub,
            _ => return Err(()),
        };
    }
    // An integer given for a float field is meant as that float.
    let value = match (t.get(*last), value) {
        (Some(toml::Value::Float(_)), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
        (_, v) => v,
    };
    t.insert((*last).to_string(), value);
    Ok(())
}

fn merge_tables(dst: &mut toml::Table, src: &toml::Table) {
    for (k, v) in src {
        match (dst.get_mut(k), v) {
            (Some(toml::Value::Table(d)), toml::Value::Table(s)) => merge_tables(d, s),
            (Some(toml::Value::Float(_)), toml::Value::Integer(i)) => {
                dst.insert(k.clone(), toml::Value::Float(*i as f64));
            }
            _ => {
                dst.insert(k.clone(), v.clone());
            }
        }
    }
}

fn to_table(cfg: &SyntheticConfig) -> Result<toml::Table, SimError> {
    toml::Table::try_from(cfg).map_err(|e| SimError::ConfigParse {
        message: format!("could not express the base config as TOML: {e}"),
    })
}

fn from_table(t: toml::Table) -> Result<SyntheticConfig, String> {
    t.try_into::<SyntheticConfig>().map_err(|e| e.to_string())
}

impl SweepPlan {
    /// Reads and validates a sweep file (and its base config): every cell's config is built and
    /// validated here, before any work.
    pub fn load(path: &Path) -> Result<Self, SimError> {
        let text = std::fs::read_to_string(path).map_err(|e| SimError::ConfigParse {
            message: format!("cannot read sweep file {}: {e}", path.display()),
        })?;
        let file: SweepFile = toml::from_str(&text).map_err(|e| SimError::ConfigParse {
            message: format!("sweep file {}: {e}", path.display()),
        })?;
        let base = match &file.base {
            Some(b) => {
                let p = path.parent().unwrap_or(Path::new(".")).join(b);
                let t = std::fs::read_to_string(&p).map_err(|e| SimError::InvalidConfig {
                    field: "base",
                    value: p.display().to_string(),
                    fix: format!("a readable experiment config ({e})"),
                })?;
                toml::from_str::<SyntheticConfig>(&t).map_err(|e| SimError::InvalidConfig {
                    field: "base",
                    value: p.display().to_string(),
                    fix: format!("a valid experiment config: {e}"),
                })?
            }
            None => SyntheticConfig::default(),
        };
        Self::from_parts(file, base)
    }

    /// Validates a parsed sweep file against a base config.
    pub fn from_parts(file: SweepFile, base: SyntheticConfig) -> Result<Self, SimError> {
        let mut table = to_table(&base)?;
        merge_tables(&mut table, &file.set);
        let base = from_table(table.clone()).map_err(|e| SimError::InvalidConfig {
            field: "set",
            value: toml::Value::Table(file.set.clone()).to_string(),
            fix: format!("settings the experiment config accepts: {e}"),
        })?;
        base.validate().map_err(|e| SimError::InvalidConfig {
            field: "set",
            value: toml::Value::Table(file.set.clone()).to_string(),
            fix: e.to_string(),
        })?;
        if file.axes.is_empty() || file.axes.len() > 2 {
            return Err(invalid_axis(
                "axes",
                format!("{} axes", file.axes.len()),
                "one or two [[axes]] tables, each with a name and a list of values",
            ));
        }
        if file.axes.len() == 2 && file.axes[0].name == file.axes[1].name {
            return Err(invalid_axis(
                "axes",
                file.axes[0].name.clone(),
                "two different fields",
            ));
        }
        for a in &file.axes {
            if a.values.is_empty() {
                return Err(SimError::InvalidConfig {
                    field: "axes.values",
                    value: format!("{} = []", a.name),
                    fix: "at least one value".into(),
                });
            }
            if a.values.len() > 1000 {
                return Err(SimError::InvalidConfig {
                    field: "axes.values",
                    value: format!("{} ({} values)", a.name, a.values.len()),
                    fix: "at most 1000 values per axis".into(),
                });
            }
        }
        let fov = base.camera.fov_x[1] - base.camera.fov_x[0];
        let fail_distance = file.fail_distance.unwrap_or(0.1 * fov);
        if !(fail_distance.is_finite() && fail_distance > 0.0) {
            return Err(invalid_axis(
                "fail_distance",
                fail_distance.to_string(),
                "a finite distance > 0 (world units, inf-norm)",
            ));
        }
        let sizes: Vec<usize> = file.axes.iter().map(|a| a.values.len()).collect();
        let total: usize = sizes.iter().product();
        let mut cells = Vec::with_capacity(total);
        for index in 0..total {
            let coords = if sizes.len() == 2 {
                vec![index / sizes[1], index % sizes[1]]
            } else {
                vec![index]
            };
            let mut t = table.clone();
            let mut speed = None;
            for (a, &c) in file.axes.iter().zip(&coords) {
                let v = a.values[c].clone();
                if a.name == SPEED_AXIS {
                    speed = Some(v);
                    continue;
                }
                set_path(&mut t, &a.name, v).map_err(|()| unknown_axis(&a.name))?;
            }
            let mut cfg = from_table(t).map_err(|e| {
                if e.contains("unknown field") {
                    unknown_axis_with(&file.axes, &e)
                } else {
                    SimError::InvalidConfig {
                        field: "axes.values",
                        value: cell_label(&file.axes, &coords),
                        fix: format!("a value of the field's type: {e}"),
                    }
                }
            })?;
            if let Some(v) = speed {
                let s = v
                    .as_float()
                    .or_else(|| v.as_integer().map(|i| i as f64))
                    .filter(|s| s.is_finite() && *s > 0.0)
                    .ok_or_else(|| SimError::InvalidConfig {
                        field: "axes.values",
                        value: format!("{SPEED_AXIS} = {v}"),
                        fix: "a speed > 0 (world units per second)".into(),
                    })?;
                let r = cfg.reference.radius;
                cfg.reference.period_steps =
                    Some(2.0 * std::f64::consts::PI * r / (s * cfg.training.dt));
            }
            cfg.validate().map_err(|e| SimError::InvalidConfig {
                field: "axes.values",
                value: cell_label(&file.axes, &coords),
                fix: format!("a value the experiment config accepts: {e}"),
            })?;
            let labels = file
                .axes
                .iter()
                .zip(&coords)
                .map(|(a, &c)| label_of(&a.values[c]))
                .collect();
            cells.push(PlannedCell {
                index,
                coords,
                labels,
                config: cfg,
            });
        }
        Ok(Self {
            file,
            base,
            fail_distance,
            cells,
        })
    }

    /// The sweep's identity (for `sweep.json`).
    pub fn identity(&self) -> SweepIdentity {
        SweepIdentity {
            axes: self.file.axes.iter().map(|a| a.name.clone()).collect(),
            values: self
                .file
                .axes
                .iter()
                .map(|a| a.values.iter().map(label_of).collect())
                .collect(),
            base: self.base.clone(),
            fail_distance: self.fail_distance,
            cells: self.cells.len(),
        }
    }
}

fn cell_label(axes: &[Axis], coords: &[usize]) -> String {
    axes.iter()
        .zip(coords)
        .map(|(a, &c)| format!("{} = {}", a.name, label_of(&a.values[c])))
        .collect::<Vec<_>>()
        .join(", ")
}

fn unknown_axis(name: &str) -> SimError {
    SimError::InvalidConfig {
        field: "axes.name",
        value: name.to_string(),
        fix: format!(
            "a field of the experiment config as a dotted path (e.g. camera.sigma, \
             reference.period_steps, training.state_noise_std; see `sightline reproduce synthetic \
             --print-config`) or {SPEED_AXIS}"
        ),
    }
}

fn unknown_axis_with(axes: &[Axis], message: &str) -> SimError {
    // The parser names the unknown key; report the axis that introduced it.
    let name = axes
        .iter()
        .map(|a| a.name.as_str())
        .find(|n| {
            n.rsplit('.')
                .next()
                .is_some_and(|leaf| message.contains(&format!("`{leaf}`")))
        })
        .unwrap_or_else(|| axes.first().map(|a| a.name.as_str()).unwrap_or(""));
    unknown_axis(name)
}

/// One row of `cells.csv`: one cell and one controller.
#[derive(Debug, Clone, PartialEq)]
pub struct CellRow {
    /// Cell index.
    pub cell: usize,
    /// Axis values as text (one or two).
    pub values: Vec<String>,
    /// `R0`.
    pub r0: f64,
    /// `r:S:gamma_min` per candidate radius, `;`-separated (`gamma_min = inf`: infeasible).
    pub candidates: String,
    /// Whether the data-derived robust program is feasible at some candidate radius.
    pub robust_feasible: bool,
    /// The smallest `gamma_min` over the candidates (`inf` if infeasible).
    pub gamma_min: f64,
    /// The smallest achievable robustness-row left-hand side over the candidates (feasible iff
    /// `< 1`; computed when the program is infeasible, `nan` otherwise).
    pub robust_min_lhs: f64,
    /// `(Delta_ref, r_ref)`.
    pub delta_ref: f64,
    /// `r_ref`.
    pub r_ref: f64,
    /// Controller key.
    pub controller: String,
    /// Synthesis status.
    pub status: String,
    /// Certified `gamma` under the data-derived model at the chosen radius (`nan`: not certified).
    pub certified_gamma: f64,
    /// The certificate's robustness-condition left-hand side (`< 1` to certify).
    pub condition_lhs: f64,
    /// Median over rollouts of the worst tracking error.
    pub worst_tracking_median: f64,
    /// Median over rollouts of the worst perception error.
    pub worst_perception_median: f64,
    /// Share of rollouts that fail (view, divergence, or `fail_distance` farther from the data
    /// than at the start).
    pub fail_share: f64,
    /// Share of rollouts that leave the field of view.
    pub left_view_share: f64,
}

/// The columns of `cells.csv` after the axis columns.
pub const COLUMNS: [&str; 15] = [
    "r0",
    "candidates",
    "robust_feasible",
    "gamma_min",
    "robust_min_lhs",
    "delta_ref",
    "r_ref",
    "controller",
    "status",
    "certified_gamma",
    "condition_lhs",
    "worst_tracking_median",
    "worst_perception_median",
    "fail_share",
    "left_view_share",
];

fn header(axes: &[String]) -> String {
    let mut h = vec!["cell".to_string()];
    h.extend(axes.iter().cloned());
    h.extend(COLUMNS.iter().map(|s| s.to_string()));
    h.join(",")
}

fn num(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{v}")
    }
}

fn parse_num(s: &str) -> f64 {
    match s {
        "nan" => f64::NAN,
        "inf" => f64::INFINITY,
        "-inf" => f64::NEG_INFINITY,
        _ => s.parse().unwrap_or(f64::NAN),
    }
}

impl CellRow {
    fn to_line(&self) -> String {
        let mut f = vec![self.cell.to_string()];
        f.extend(self.values.iter().cloned());
        f.extend([
            num(self.r0),
            self.candidates.clone(),
            self.robust_feasible.to_string(),
            num(self.gamma_min),
            num(self.robust_min_lhs),
            num(self.delta_ref),
            num(self.r_ref),
            self.controller.clone(),
            self.status.clone(),
            num(self.certified_gamma),
            num(self.condition_lhs),
            num(self.worst_tracking_median),
            num(self.worst_perception_median),
            num(self.fail_share),
            num(self.left_view_share),
        ]);
        f.join(",")
    }

    fn from_line(line: &str, n_axes: usize) -> Option<Self> {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 1 + n_axes + 15 {
            return None;
        }
        let g = |k: usize| f[1 + n_axes + k];
        Some(Self {
            cell: f[0].parse().ok()?,
            values: f[1..1 + n_axes].iter().map(|s| s.to_string()).collect(),
            r0: parse_num(g(0)),
            candidates: g(1).to_string(),
            robust_feasible: g(2) == "true",
            gamma_min: parse_num(g(3)),
            robust_min_lhs: parse_num(g(4)),
            delta_ref: parse_num(g(5)),
            r_ref: parse_num(g(6)),
            controller: g(7).to_string(),
            status: g(8).to_string(),
            certified_gamma: parse_num(g(9)),
            condition_lhs: parse_num(g(10)),
            worst_tracking_median: parse_num(g(11)),
            worst_perception_median: parse_num(g(12)),
            fail_share: parse_num(g(13)),
            left_view_share: parse_num(g(14)),
        })
    }
}

/// The smallest achievable left-hand side of the robust program's robustness row,
/// `min_Phi (S + R0/r) ||[I 0] Phi_xe|| + (Delta_ref/r) ||[I 0] Phi_xw H|| + r_ref/r` over
/// achievable FIR responses (one conic solve; the program is feasible iff this is below
/// `1 - margin`). Recomputed from the returned response. `None` when the solve returns none.
pub fn min_robustness_lhs(
    cfg: &SyntheticConfig,
    model: sightline_robust::synthesis::ErrorModel,
    task: &crate::error_model::TaskBounds,
) -> Result<Option<f64>, SimError> {
    let cfg = &cfg.design_settings();
    let rp = robust_problem(cfg, model, task, RobustObjective::L1)?;
    let row = rp.robustness_constraint();
    let sp = SynthesisProblem::new(
        rp.system.clone(),
        rp.horizon,
        rp.feedthrough,
        Objective::L1Sum {
            terms: row.terms.clone(),
            constant: row.constant,
        },
        vec![],
    )?;
    let s = synthesize(&sp, &solver_settings(cfg))?;
    Ok(s.response
        .as_ref()
        .map(|r| sightline_sls::synthesis::evaluate_constraint(&row, r).lhs))
}

/// Runs one cell and returns its rows (one per controller, in [`ControllerKind::ALL`] order).
pub fn run_cell(cell: &PlannedCell, fail_distance: f64) -> Result<Vec<CellRow>, SimError> {
    let cfg = &cell.config;
    let exp = crate::run_experiment(cfg, false)?;
    let em = &exp.summary.error_model;
    let candidates = em
        .candidates
        .iter()
        .map(|c| {
            format!(
                "{}:{}:{}",
                num(c.radius),
                num(c.slope),
                num(c.gamma_min.unwrap_or(f64::INFINITY))
            )
        })
        .collect::<Vec<_>>()
        .join(";");
    let gamma_min = em
        .candidates
        .iter()
        .filter_map(|c| c.gamma_min)
        .fold(f64::INFINITY, f64::min);
    let robust_feasible = gamma_min.is_finite();
    let robust_min_lhs = if robust_feasible || !em.radius_auto {
        f64::NAN
    } else {
        let mut best = f64::INFINITY;
        for c in &em.candidates {
            let model = sightline_robust::synthesis::ErrorModel {
                slope: c.slope,
                r0: em.model.r0,
                radius: c.radius,
            };
            if let Some(v) = min_robustness_lhs(cfg, model, &em.task)? {
                best = best.min(v);
            }
        }
        best
    };
    let mut rows = Vec::new();
    for kind in ControllerKind::ALL {
        let design = exp.summary.designs.iter().find(|d| d.kind == kind);
        let traces = exp
            .runs
            .iter()
            .find(|(k, _)| *k == kind)
            .map(|(_, t)| t.as_slice())
            .unwrap_or(&[]);
        let n = traces.len().max(1) as f64;
        let fails = traces
            .iter()
            .filter(|t| {
                let start = t.distance.first().copied().unwrap_or(0.0);
                t.left_view_at.is_some()
                    || t.stopped_at.is_some()
                    || t.worst_distance() > start + fail_distance
            })
            .count();
        let left = traces.iter().filter(|t| t.left_view_at.is_some()).count();
        let median = |mut v: Vec<f64>| {
            if v.is_empty() {
                return f64::NAN;
            }
            v.sort_by(f64::total_cmp);
            crate::summary::quantile_sorted(&v, 0.5)
        };
        let cert = design.and_then(|d| d.certificate.as_ref());
        rows.push(CellRow {
            cell: cell.index,
            values: cell.labels.clone(),
            r0: em.model.r0,
            candidates: candidates.clone(),
            robust_feasible,
            gamma_min,
            robust_min_lhs,
            delta_ref: em.task.delta_ref,
            r_ref: em.task.r_ref,
            controller: kind.key().to_string(),
            status: design.map_or("none", |d| d.status.as_str()).to_string(),
            certified_gamma: cert.and_then(|c| c.gamma).unwrap_or(f64::NAN),
            condition_lhs: cert.map_or(f64::NAN, |c| c.condition_lhs),
            worst_tracking_median: median(traces.iter().map(|t| t.worst_tracking()).collect()),
            worst_perception_median: median(traces.iter().map(|t| t.worst_perception()).collect()),
            fail_share: if traces.is_empty() {
                f64::NAN
            } else {
                fails as f64 / n
            },
            left_view_share: if traces.is_empty() {
                f64::NAN
            } else {
                left as f64 / n
            },
        });
    }
    Ok(rows)
}

/// What a sweep run or a merge wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepOutcome {
    /// Cells held by the output directory.
    pub cells: usize,
    /// Rows of `cells.csv`.
    pub rows: Vec<CellRow>,
    /// Wall time (seconds).
    pub seconds: f64,
    /// Cells computed by this run.
    pub computed: usize,
    /// Finished cells of an earlier run kept (`--resume`: verified by hash, not recomputed).
    pub kept: usize,
    /// Cell files of an earlier run that were discarded: half-written (temporary files of an
    /// interrupted write) or failing their hash.
    pub discarded: usize,
}

fn io(op: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> SimError {
    let path = path.to_path_buf();
    move |source| SimError::Report(sightline_report::ReportError::Io { op, path, source })
}

/// Subdirectory of a sweep's output holding one finished-cell file per cell (`--resume`).
pub const CELLS_DIR: &str = "cells";

/// File in [`CELLS_DIR`] naming the sweep and shard the cell files belong to.
const CELLS_SWEEP: &str = "sweep.json";

/// One finished cell, as written to `cells/cell-NNNNNN.json` as soon as it is computed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct CellFile {
    /// Cell index.
    cell: usize,
    /// Its `cells.csv` lines (one per controller).
    lines: Vec<String>,
    /// SHA-256 of the lines, each followed by a newline.
    sha256: String,
}

fn cell_file_name(index: usize) -> String {
    format!("cell-{index:06}.json")
}

fn lines_hash(lines: &[String]) -> String {
    let mut text = String::new();
    for l in lines {
        text.push_str(l);
        text.push('\n');
    }
    sightline_report::manifest::sha256_hex(text.as_bytes())
}

/// The text of `cells/sweep.json`: the sweep's identity and the shard.
fn cells_sweep_text(plan: &SweepPlan, shard: Option<Shard>) -> Result<String, SimError> {
    let v = serde_json::json!({ "sweep": plan.identity(), "shard": shard });
    let mut t = serde_json::to_string_pretty(&v).map_err(|source| SimError::Json {
        what: "sweep record",
        source,
    })?;
    t.push('\n');
    Ok(t)
}

/// Loads the finished cells in `cells/` (resume), removing half-written and corrupt files.
/// Returns the rows of each verified cell and the number of files discarded.
fn load_finished_cells(
    cells_dir: &Path,
    wanted: &[&PlannedCell],
    n_axes: usize,
) -> Result<(BTreeMap<usize, Vec<CellRow>>, usize), SimError> {
    let mut kept = BTreeMap::new();
    let mut discarded = 0;
    let entries = std::fs::read_dir(cells_dir).map_err(io("read directory", cells_dir))?;
    let mut names: Vec<PathBuf> = Vec::new();
    for e in entries {
        names.push(e.map_err(io("read directory", cells_dir))?.path());
    }
    names.sort();
    for p in names {
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if name.contains(sightline_report::atomic::TEMP_MARKER) {
            // A write that was interrupted: the cell is computed again.
            std::fs::remove_file(&p).map_err(io("remove half-written cell", &p))?;
            discarded += 1;
            continue;
        }
        if !(name.starts_with("cell-") && name.ends_with(".json")) {
            continue;
        }
        let parsed = std::fs::read(&p)
            .ok()
            .and_then(|b| serde_json::from_slice::<CellFile>(&b).ok());
        let verified = parsed.and_then(|f| {
            let ok = name == cell_file_name(f.cell)
                && wanted.iter().any(|c| c.index == f.cell)
                && lines_hash(&f.lines) == f.sha256;
            let rows: Option<Vec<CellRow>> = f
                .lines
                .iter()
                .map(|l| CellRow::from_line(l, n_axes).filter(|r| r.cell == f.cell))
                .collect();
            match rows {
                Some(rows) if ok && rows.len() == ControllerKind::ALL.len() => Some((f.cell, rows)),
                _ => None,
            }
        });
        match verified {
            Some((cell, rows)) => {
                kept.insert(cell, rows);
            }
            None => {
                std::fs::remove_file(&p).map_err(io("remove corrupt cell", &p))?;
                discarded += 1;
            }
        }
    }
    Ok((kept, discarded))
}

/// Runs the cells of `shard` (all with `None`) into `out`.
pub fn run_sweep(
    plan: &SweepPlan,
    shard: Option<Shard>,
    out: &Path,
    force: bool,
    command_line: Vec<String>,
) -> Result<SweepOutcome, SimError> {
    run_sweep_resumable(plan, shard, out, force, false, command_line)
}

/// As [`run_sweep`], with `resume`.
///
/// Every finished cell is written at once to `OUT/cells/cell-NNNNNN.json` (atomically: a
/// killed run leaves each cell file complete or as a temporary file) with the SHA-256 of its
/// rows. With `resume`, a directory of an interrupted (or finished) run of the same sweep and
/// shard is continued: cells whose files verify are kept, not recomputed; temporary and
/// corrupt cell files are removed and those cells computed; the outputs are then written from
/// all cells, byte-identical to an uninterrupted run (`manifest.json` records the times and
/// differs). Without `resume` or `force`, a directory holding cell files of an earlier run is
/// refused; `force` discards them.
pub fn run_sweep_resumable(
    plan: &SweepPlan,
    shard: Option<Shard>,
    out: &Path,
    force: bool,
    resume: bool,
    command_line: Vec<String>,
) -> Result<SweepOutcome, SimError> {
    let started = SystemTime::now();
    let t0 = Instant::now();
    let cells_dir = out.join(CELLS_DIR);
    let marker = cells_dir.join(CELLS_SWEEP);
    let identity = cells_sweep_text(plan, shard)?;
    let previous = cells_dir.is_dir();
    if previous && !resume && !force {
        return Err(SimError::InvalidConfig {
            field: "--out",
            value: out.display().to_string(),
            fix: "an empty or new directory: this one holds the cells of an earlier sweep run; \
                  add --resume to continue it or --force to start over"
                .into(),
        });
    }
    if previous && resume {
        match std::fs::read_to_string(&marker) {
            Ok(t) if t == identity => {}
            Ok(_) => {
                return Err(SimError::InvalidConfig {
                    field: "--resume",
                    value: out.display().to_string(),
                    fix: "the same sweep file and --shard as the run being resumed (its cells/sweep.json differs)".into(),
                })
            }
            // Killed before the marker was written: nothing finished yet.
            Err(_) => {}
        }
    }
    let dir = OutputDir::create(out, force || resume)?;
    if previous && !resume {
        std::fs::remove_dir_all(&cells_dir).map_err(io("remove old cells", &cells_dir))?;
    }
    let todo: Vec<&PlannedCell> = plan
        .cells
        .iter()
        .filter(|c| shard.is_none_or(|s| s.contains(c.index)))
        .collect();
    let n_axes = plan.file.axes.len();
    std::fs::create_dir_all(&cells_dir).map_err(io("create directory", &cells_dir))?;
    let (kept, discarded) = if resume {
        load_finished_cells(&cells_dir, &todo, n_axes)?
    } else {
        (BTreeMap::new(), 0)
    };
    sightline_report::atomic::write_atomic(&marker, identity.as_bytes())?;
    let remaining: Vec<&PlannedCell> = todo
        .iter()
        .copied()
        .filter(|c| !kept.contains_key(&c.index))
        .collect();
    let computed: Vec<(usize, Vec<CellRow>)> = remaining
        .par_iter()
        .map(|c| {
            let rows = run_cell(c, plan.fail_distance)?;
            let lines: Vec<String> = rows.iter().map(CellRow::to_line).collect();
            let file = CellFile {
                cell: c.index,
                sha256: lines_hash(&lines),
                lines,
            };
            let bytes = serde_json::to_vec_pretty(&file).map_err(|source| SimError::Json {
                what: "sweep cell",
                source,
            })?;
            sightline_report::atomic::write_atomic(
                cells_dir.join(cell_file_name(c.index)),
                &bytes,
            )?;
            Ok((c.index, rows))
        })
        .collect::<Result<_, SimError>>()?;
    let n_computed = computed.len();
    let n_kept = kept.len();
    let mut by_cell = kept;
    by_cell.extend(computed);
    let rows: Vec<CellRow> = by_cell.into_values().flatten().collect();
    let record = SweepRecord {
        sweep: plan.identity(),
        shard,
        cells: todo.iter().map(|c| c.index).collect(),
    };
    write_outputs(&dir, &record, &rows, started, t0, command_line)?;
    Ok(SweepOutcome {
        cells: record.cells.len(),
        rows,
        seconds: t0.elapsed().as_secs_f64(),
        computed: n_computed,
        kept: n_kept,
        discarded,
    })
}

fn read_record(dir: &Path) -> Result<(SweepRecord, Vec<CellRow>), SimError> {
    let bad = |what: String| SimError::InvalidConfig {
        field: "merge input",
        value: dir.display().to_string(),
        fix: what,
    };
    let rec_text = std::fs::read_to_string(dir.join("sweep.json"))
        .map_err(|e| bad(format!("a sweep output directory with sweep.json ({e})")))?;
    let record: SweepRecord =
        serde_json::from_str(&rec_text).map_err(|e| bad(format!("a readable sweep.json ({e})")))?;
    let csv = std::fs::read_to_string(dir.join("cells.csv"))
        .map_err(|e| bad(format!("a sweep output directory with cells.csv ({e})")))?;
    let mut lines = csv.lines();
    let h = lines.next().unwrap_or("");
    if h != header(&record.sweep.axes) {
        return Err(bad("cells.csv with the header of this version".into()));
    }
    let n_axes = record.sweep.axes.len();
    let rows = lines
        .map(|l| CellRow::from_line(l, n_axes).ok_or_else(|| bad(format!("a valid row: {l}"))))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((record, rows))
}

/// Merges shard outputs (or any disjoint sweep outputs of one sweep) into `out`. The inputs
/// must come from the same sweep (same `sweep.json` identity) and hold disjoint cells.
pub fn merge(
    inputs: &[PathBuf],
    out: &Path,
    force: bool,
    command_line: Vec<String>,
) -> Result<SweepOutcome, SimError> {
    let started = SystemTime::now();
    let t0 = Instant::now();
    if inputs.is_empty() {
        return Err(SimError::InvalidConfig {
            field: "merge inputs",
            value: "none".into(),
            fix: "one or more sweep output directories".into(),
        });
    }
    let mut identity: Option<SweepIdentity> = None;
    let mut by_cell: BTreeMap<usize, Vec<CellRow>> = BTreeMap::new();
    for d in inputs {
        let (rec, rows) = read_record(d)?;
        match &identity {
            None => identity = Some(rec.sweep.clone()),
            Some(id) if *id != rec.sweep => {
                return Err(SimError::InvalidConfig {
                    field: "merge inputs",
                    value: d.display().to_string(),
                    fix: format!(
                        "outputs of one sweep (its sweep.json differs from {}'s)",
                        inputs[0].display()
                    ),
                })
            }
            Some(_) => {}
        }
        for r in rows {
            let entry = by_cell.entry(r.cell).or_default();
            if entry.iter().any(|e| e.controller == r.controller) {
                return Err(SimError::InvalidConfig {
                    field: "merge inputs",
                    value: d.display().to_string(),
                    fix: format!("disjoint shards (cell {} appears twice)", r.cell),
                });
            }
            entry.push(r);
        }
    }
    let identity = identity.expect("at least one input");
    let dir = OutputDir::create(out, force)?;
    let order = |k: &str| {
        ControllerKind::ALL
            .iter()
            .position(|c| c.key() == k)
            .unwrap_or(usize::MAX)
    };
    let mut rows = Vec::new();
    for (_, mut rs) in by_cell {
        rs.sort_by_key(|r| order(&r.controller));
        rows.extend(rs);
    }
    let mut cells: Vec<usize> = rows.iter().map(|r| r.cell).collect();
    cells.dedup();
    let record = SweepRecord {
        sweep: identity,
        shard: None,
        cells,
    };
    write_outputs(&dir, &record, &rows, started, t0, command_line)?;
    Ok(SweepOutcome {
        cells: record.cells.len(),
        rows,
        seconds: t0.elapsed().as_secs_f64(),
        computed: 0,
        kept: 0,
        discarded: 0,
    })
}

const GREEN: [u8; 3] = [0, 158, 115];
const ORANGE: [u8; 3] = [230, 159, 0];
const VERMILLION: [u8; 3] = [213, 94, 0];
const BLUE: [u8; 3] = [86, 180, 233];
const PURPLE: [u8; 3] = [204, 121, 167];

/// Per cell: (robust feasible, gamma_min or min lhs, worst nominal fail share, per-nominal shares).
struct CellView {
    feasible: bool,
    gamma_min: f64,
    min_lhs: f64,
    nominal_l1_fail: f64,
    nominal_lqg_fail: f64,
}

fn views(rows: &[CellRow]) -> BTreeMap<usize, CellView> {
    let mut m: BTreeMap<usize, CellView> = BTreeMap::new();
    for r in rows {
        let v = m.entry(r.cell).or_insert(CellView {
            feasible: r.robust_feasible,
            gamma_min: r.gamma_min,
            min_lhs: r.robust_min_lhs,
            nominal_l1_fail: f64::NAN,
            nominal_lqg_fail: f64::NAN,
        });
        if r.controller == ControllerKind::NominalL1.key() {
            v.nominal_l1_fail = r.fail_share;
        }
        if r.controller == ControllerKind::NominalLqg.key() {
            v.nominal_lqg_fail = r.fail_share;
        }
    }
    m
}

fn pct(v: f64) -> String {
    if v.is_nan() {
        "-".into()
    } else {
        format!("{:.0}", 100.0 * v)
    }
}

fn write_heatmaps(
    dir: &OutputDir,
    id: &SweepIdentity,
    rows: &[CellRow],
) -> Result<Vec<PathBuf>, SimError> {
    let v = views(rows);
    let (x_ticks, y_ticks, x_label, y_label) = if id.axes.len() == 2 {
        (
            id.values[1].clone(),
            id.values[0].clone(),
            id.axes[1].clone(),
            id.axes[0].clone(),
        )
    } else {
        (
            id.values[0].clone(),
            vec![String::new()],
            id.axes[0].clone(),
            String::new(),
        )
    };
    let nx = x_ticks.len();
    let ny = y_ticks.len();
    let mut files = Vec::new();
    let mut draw = |stem: &str,
                    title: &str,
                    categories: Vec<HeatCategory>,
                    f: &dyn Fn(&CellView) -> (usize, String)|
     -> Result<(), SimError> {
        let cells = (0..ny * nx)
            .map(|k| {
                // Heat-map cell k = (row i from the bottom, column j) = sweep cell i * nx + j.
                match v.get(&k) {
                    Some(cv) => {
                        let (c, text) = f(cv);
                        HeatCell {
                            category: Some(c),
                            text,
                        }
                    }
                    None => HeatCell {
                        category: None,
                        text: String::new(),
                    },
                }
            })
            .collect();
        let map = HeatMap {
            title: title.into(),
            x_label: x_label.clone(),
            y_label: y_label.clone(),
            x_ticks: x_ticks.clone(),
            y_ticks: y_ticks.clone(),
            cells,
            categories,
        };
        let pf = map.write(dir.join(stem))?;
        files.extend(pf.paths());
        Ok(())
    };
    let cat = |label: &str, rgb| HeatCategory {
        label: label.into(),
        rgb,
    };
    draw(
        "robust_certified",
        "Data-derived robust program (text: gamma_min, or min robustness LHS)",
        vec![cat("feasible", GREEN), cat("infeasible", VERMILLION)],
        &|c| {
            if c.feasible {
                (0, format!("{:.3}", c.gamma_min))
            } else if c.min_lhs.is_finite() {
                (1, format!("{:.2}", c.min_lhs))
            } else {
                (1, String::new())
            }
        },
    )?;
    draw(
        "nominal_fails",
        "Nominal controllers: % of rollouts failing (L1 / LQG)",
        vec![
            cat("a nominal fails in most", VERMILLION),
            cat("a nominal fails in some", ORANGE),
            cat("no nominal failure", BLUE),
        ],
        &|c| {
            let w = c.nominal_l1_fail.max(c.nominal_lqg_fail);
            let k = if w > 0.5 {
                0
            } else if w > 0.0 {
                1
            } else {
                2
            };
            (
                k,
                format!("{}/{}", pct(c.nominal_l1_fail), pct(c.nominal_lqg_fail)),
            )
        },
    )?;
    draw(
        "regimes",
        "Regimes: robust certificate and nominal failure",
        vec![
            cat("certified, nominal fails", GREEN),
            cat("certified, nominal ok", BLUE),
            cat("not certified, nominal fails", VERMILLION),
            cat("not certified, nominal ok", PURPLE),
        ],
        &|c| {
            let fails = c.nominal_l1_fail.max(c.nominal_lqg_fail) > 0.5;
            let k = match (c.feasible, fails) {
                (true, true) => 0,
                (true, false) => 1,
                (false, true) => 2,
                (false, false) => 3,
            };
            (k, String::new())
        },
    )?;
    Ok(files)
}

fn write_outputs(
    dir: &OutputDir,
    record: &SweepRecord,
    rows: &[CellRow],
    started: SystemTime,
    t0: Instant,
    command_line: Vec<String>,
) -> Result<(), SimError> {
    let mut csv = header(&record.sweep.axes);
    csv.push('\n');
    for r in rows {
        csv.push_str(&r.to_line());
        csv.push('\n');
    }
    let mut files = vec![dir.write_file("cells.csv", csv.as_bytes())?];
    let mut js = serde_json::to_string_pretty(record).map_err(|source| SimError::Json {
        what: "sweep record",
        source,
    })?;
    js.push('\n');
    files.push(dir.write_file("sweep.json", js.as_bytes())?);
    files.extend(write_heatmaps(dir, &record.sweep, rows)?);
    let run = RunInfo {
        tool: "sightline".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        command_line,
        config: serde_json::to_value(record).map_err(|source| SimError::Json {
            what: "sweep record",
            source,
        })?,
        seeds: serde_json::json!({ "base": record.sweep.base.seed }),
    };
    let manifest = Manifest::build(dir, run, started, t0.elapsed(), &files)?;
    manifest.write(dir)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(text: &str) -> SweepFile {
        toml::from_str(text).unwrap()
    }

    fn field_of(e: SimError) -> &'static str {
        match e {
            SimError::InvalidConfig { field, .. } => field,
            other => panic!("not an InvalidConfig: {other}"),
        }
    }

    #[test]
    fn bad_sweeps_name_the_field() {
        let base = SyntheticConfig::default();
        let plan = |t: &str| SweepPlan::from_parts(file(t), base.clone());
        let e = plan("[[axes]]\nname = \"camera.blob\"\nvalues = [0.1]").unwrap_err();
        assert_eq!(field_of(e), "axes.name");
        let e = plan("[[axes]]\nname = \"nosuch.table\"\nvalues = [0.1]").unwrap_err();
        assert_eq!(field_of(e), "axes.name");
        let e = plan("[[axes]]\nname = \"camera.sigma\"\nvalues = []").unwrap_err();
        assert_eq!(field_of(e), "axes.values");
        let e = plan("[[axes]]\nname = \"camera.sigma\"\nvalues = [0.3, -1.0]").unwrap_err();
        assert!(e.to_string().contains("camera.sigma"), "{e}");
        assert_eq!(field_of(e), "axes.values");
        let e = plan("[[axes]]\nname = \"reference.speed\"\nvalues = [0.0]").unwrap_err();
        assert_eq!(field_of(e), "axes.values");
        let e = plan("axes = []").unwrap_err();
        assert_eq!(field_of(e), "axes");
        let e =
            plan("[set]\nrollouts.count = 0\n[[axes]]\nname = \"camera.sigma\"\nvalues = [0.3]")
                .unwrap_err();
        assert_eq!(field_of(e), "set");
        for s in ["3/2", "0/2", "1/0", "x", "1/2/3"] {
            assert_eq!(field_of(Shard::parse(s).unwrap_err()), "--shard", "{s}");
        }
    }

    #[test]
    fn cells_are_row_major_with_integer_values_as_floats_and_the_speed_axis() {
        let base = SyntheticConfig::default();
        let p = SweepPlan::from_parts(
            file(
                "[set]\nrollouts.count = 3\n[[axes]]\nname = \"camera.sigma\"\nvalues = [1, 0.5]\n\
                 [[axes]]\nname = \"reference.speed\"\nvalues = [0.5, 1.0, 2.0]",
            ),
            base,
        )
        .unwrap();
        assert_eq!(p.cells.len(), 6);
        let c = &p.cells[4];
        assert_eq!(c.coords, vec![1, 1]);
        assert_eq!(c.config.camera.sigma, 0.5);
        assert_eq!(c.config.rollouts.count, 3);
        assert_eq!(p.cells[0].config.camera.sigma, 1.0);
        // 2 pi r / (v dt) = 2 pi / (1.0 * 0.1) steps per revolution.
        let ps = c.config.reference.period_steps.unwrap();
        assert!((ps - 2.0 * std::f64::consts::PI / 0.1).abs() < 1e-9);
        let s = Shard::parse("2/4").unwrap();
        let mine: Vec<usize> = (0..6).filter(|&i| s.contains(i)).collect();
        assert_eq!(mine, vec![1, 5]);
    }

    #[test]
    fn rows_round_trip_through_csv_lines() {
        let r = CellRow {
            cell: 3,
            values: vec!["0.06".into(), "0.5".into()],
            r0: 0.0123,
            candidates: "0.1:1.5:inf;0.2:0.7:0.31".into(),
            robust_feasible: true,
            gamma_min: 0.31,
            robust_min_lhs: f64::NAN,
            delta_ref: 0.05,
            r_ref: 0.02,
            controller: "nominal_l1".into(),
            status: "optimal".into(),
            certified_gamma: f64::NAN,
            condition_lhs: 1.7,
            worst_tracking_median: 2.5,
            worst_perception_median: 3.0,
            fail_share: 0.98,
            left_view_share: 0.9,
        };
        let line = r.to_line();
        let back = CellRow::from_line(&line, 2).unwrap();
        assert_eq!(back.to_line(), line);
        assert!(back.robust_min_lhs.is_nan());
        assert_eq!(back.gamma_min, 0.31);
    }
}
