//! Closed-loop perception-based control from pixels: the synthetic experiment of Section 5 of
//! Dean, Matni, Recht, Ye, *Robust Guarantees for Perception-Based Control*, end to end.
//!
//! The pipeline, one module per stage (plain data between stages):
//!
//! 1. [`data`]: training / validation / hold-out trajectories of the 2-D double integrator under
//!    LQR state feedback tracking a perturbed circle, rendered by the blurry-circle camera; a
//!    ridge map `p(z) = W z + b` (`lambda` chosen on validation).
//! 2. [`error_model`]: the error model in position space: `R0`, the slope `S` (Prop. 3.2), the
//!    radius `r` (given or chosen), the safe set `X_gamma` (Lemma 3.1), the waypoint task
//!    `(Delta_ref, r_ref)` (Prop. 4.3) and the error profile.
//! 3. [`controllers`]: robust L1, robust LQG, nominal L1, nominal LQG on the tracking-error
//!    plant, each with its Theorem 4.1 certificate.
//! 4. [`rollout`]: closed-loop rollouts from pixels (image of the true state -> map -> `y - r`
//!    -> controller -> true plant), in parallel, thread-count independent.
//! 5. [`summary`] and [`report`]: statistics, the certificate check, Figure 3 (top and bottom),
//!    tables, CSV, and a manifest written last.
//!
//! [`reproduce_synthetic`] runs everything into an output directory; [`bench_closed_loop`]
//! measures the closed-loop step rate.
#![warn(missing_docs)]

pub mod bench;
pub mod config;
pub mod controllers;
pub mod data;
pub mod error;
pub mod error_model;
pub mod explore;
/// The fast FIR step, which lives with the realisation in [`sightline_sls::fast_fir`];
/// re-exported here so `sightline_sim::fir::*` keeps working.
pub mod fir {
    pub use sightline_sls::fast_fir::*;
}
pub mod fixed_bound;
pub mod perception;
mod progress;
pub mod report;
pub mod rollout;
pub mod summary;
pub mod sweep;

use std::path::Path;
use std::time::{Instant, SystemTime};

use serde::{Deserialize, Serialize};
use sightline_report::{Manifest, OutputDir, RunInfo};

pub use bench::{bench_closed_loop, BenchSettings, StepsPerSecond};
pub use config::{SaveDataset, Seeds, SyntheticConfig};
pub use controllers::{ControllerKind, DesignRecord};
pub use error::SimError;
pub use fir::FastFirController;
pub use rollout::RolloutTrace;
pub use summary::{CertificateCheck, ControllerSummary, GammaSource};

use crate::controllers::design_all;
use crate::data::{train_perception, DataSummary};
use crate::error_model::{build_error_model, ErrorModelSummary};
use crate::progress::Progress;
use crate::rollout::{run_rollouts, RolloutSetup};
use crate::summary::summarize_controller;

/// How a run is executed (not part of the experiment's configuration).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunOptions {
    /// Overwrite an output directory that already holds results.
    pub force: bool,
    /// Show progress bars on stderr (they are hidden anyway when stderr is not a terminal).
    pub progress: bool,
    /// The command line, program name first (recorded in the manifest).
    pub command_line: Vec<String>,
}

/// Wall time per stage (seconds).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimes {
    /// Training data and map.
    pub data: f64,
    /// Error model (slope, radius rule, profile).
    pub error_model: f64,
    /// The four syntheses.
    pub synthesis: f64,
    /// All rollouts.
    pub rollouts: f64,
    /// Figures, tables, files.
    pub report: f64,
    /// Whole run.
    pub total: f64,
}

/// Everything a run found (also written as `results.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SyntheticSummary {
    /// The validated configuration.
    pub config: SyntheticConfig,
    /// Every seed used.
    pub seeds: Seeds,
    /// Stage 1.
    pub data: DataSummary,
    /// Stage 2.
    pub error_model: ErrorModelSummary,
    /// Stage 3.
    pub designs: Vec<DesignRecord>,
    /// Stage 4 statistics, per controller in [`ControllerKind::ALL`] order.
    pub controllers: Vec<ControllerSummary>,
    /// Total certificate violations over the certified controllers (0 unless something is
    /// wrong: see [`summary`]).
    pub certificate_violations: usize,
    /// Timings.
    pub times: StageTimes,
    /// Files written (relative to the output directory), the manifest excluded.
    pub files: Vec<String>,
}

/// The in-memory result of the stages before the report (for tests and other front ends).
#[derive(Debug, Clone)]
pub struct Experiment {
    /// The summary (with `files` empty and `times.report = 0`).
    pub summary: SyntheticSummary,
    /// Rollout traces per controller (empty for a controller that was not produced).
    pub runs: Vec<(ControllerKind, Vec<RolloutTrace>)>,
    /// Stage 1 result.
    pub perception: data::TrainedPerception,
    /// Stage 2 result.
    pub error_model: error_model::ErrorModelStage,
}

/// Runs stages 1-4 (no files written) on the current rayon pool.
pub fn run_experiment(cfg: &SyntheticConfig, progress: bool) -> Result<Experiment, SimError> {
    cfg.validate()?;
    let t0 = Instant::now();
    let pg = Progress::new(progress);
    let seeds = cfg.seeds();

    let bar = pg.spinner("training data and ridge map");
    let perception = train_perception(cfg)?;
    bar.finish();
    let t_data = t0.elapsed().as_secs_f64();

    let n_radii = if cfg.error_model.radius.is_some() {
        1
    } else {
        cfg.error_model.radius_candidates.len()
    };
    let bar = pg.bar(n_radii as u64, "error model (slope, radius)");
    let em = build_error_model(cfg, &perception, &|| bar.inc(1))?;
    bar.finish();
    let t_em = t0.elapsed().as_secs_f64();

    let bar = pg.bar(
        4,
        "synthesis (robust L1, robust LQG, nominal L1, nominal LQG)",
    );
    let designs = design_all(cfg, &em, &|_| bar.inc(1))?;
    bar.finish();
    let t_syn = t0.elapsed().as_secs_f64();

    let setup = RolloutSetup {
        camera: &perception.camera,
        map: &perception.map,
        separable: &perception.separable,
        safe_set: &em.safe_set,
        circle: cfg.reference,
        input_gain: cfg.training.input_scaling.gain(cfg.training.dt),
        initial_state: cfg.training.initial_state,
        settings: &cfg.rollouts,
        dt: cfg.training.dt,
        seed: seeds.rollouts,
        noise_seed: seeds.rollouts ^ 0x5EED_0F9A_1E00_u64,
    };
    let robust_gamma = designs
        .iter()
        .find(|d| d.kind == ControllerKind::RobustL1)
        .and_then(|d| d.record.certified_gamma());
    let active = designs.iter().filter(|d| d.controller.is_some()).count();
    let bar = pg.bar((active * cfg.rollouts.count) as u64, "closed-loop rollouts");
    let mut runs = Vec::new();
    let mut rows = Vec::new();
    for d in &designs {
        let (gamma, source) = match (d.record.certified_gamma(), robust_gamma) {
            (Some(g), _) => (Some(g), GammaSource::OwnCertificate),
            (None, Some(g)) => (Some(g), GammaSource::RobustL1Certificate),
            (None, None) => (None, GammaSource::None),
        };
        let traces = match &d.controller {
            Some(c) => run_rollouts(&setup, c, gamma, &|| bar.inc(1))?,
            None => Vec::new(),
        };
        rows.push(summarize_controller(
            &d.record, gamma, source, &em.task, &traces,
        ));
        runs.push((d.kind, traces));
    }
    bar.finish();
    let t_roll = t0.elapsed().as_secs_f64();
    let certificate_violations = rows
        .iter()
        .filter_map(|r| r.certificate_check.map(|c| c.violations()))
        .sum();
    let summary = SyntheticSummary {
        config: cfg.clone(),
        seeds,
        data: perception.summary.clone(),
        error_model: em.summary(cfg),
        designs: designs.iter().map(|d| d.record.clone()).collect(),
        controllers: rows,
        certificate_violations,
        times: StageTimes {
            data: t_data,
            error_model: t_em - t_data,
            synthesis: t_syn - t_em,
            rollouts: t_roll - t_syn,
            report: 0.0,
            total: t_roll,
        },
        files: Vec::new(),
    };
    Ok(Experiment {
        summary,
        runs,
        perception,
        error_model: em,
    })
}

fn json_bytes<T: Serialize>(what: &'static str, v: &T) -> Result<Vec<u8>, SimError> {
    let mut s =
        serde_json::to_string_pretty(v).map_err(|source| SimError::Json { what, source })?;
    s.push('\n');
    Ok(s.into_bytes())
}

/// Size limit of the training images for [`SaveDataset::Auto`] (16 MiB).
pub const AUTO_DATASET_BYTES: usize = 16 << 20;

/// Runs the whole synthetic experiment and writes its report into `out`.
///
/// Refuses an `out` that already holds results (a `manifest.json`) unless `opts.force`. The
/// configuration is validated before any work starts. Files (every one written atomically):
/// `error_profile.{png,svg}` and `tracking_error.{png,svg}` (Figure 3, top and bottom), their
/// data `error_profile_points.csv`, `error_profile_bins.csv`, `tracking_error.csv`, per-rollout
/// `rollouts_<controller>.csv`, the table `summary.{md,json}`, everything in `results.json`,
/// optionally `perception_map.json` and `training_dataset.npz`, and `manifest.json` last.
pub fn reproduce_synthetic(
    cfg: &SyntheticConfig,
    out: &Path,
    opts: &RunOptions,
) -> Result<SyntheticSummary, SimError> {
    cfg.validate()?;
    let started = SystemTime::now();
    let t0 = Instant::now();
    let dir = OutputDir::create(out, opts.force)?;
    let exp = run_experiment(cfg, opts.progress)?;
    let t_report = Instant::now();
    let mut files = Vec::new();
    files.extend(report::write_error_profile(&dir, &exp.error_model)?);
    files.extend(report::write_tracking(&dir, cfg.training.dt, &exp.runs)?);
    files.extend(report::write_summary_table(&dir, &exp.summary.controllers)?);
    if cfg.output.save_map {
        let p = dir.join("perception_map.json");
        exp.perception.map.save_json(&p)?;
        files.push(p);
    }
    let ds = &exp.perception.training_dataset;
    let save_ds = match cfg.output.save_dataset {
        SaveDataset::Always => true,
        SaveDataset::Never => false,
        SaveDataset::Auto => ds.images().len() * 4 <= AUTO_DATASET_BYTES,
    };
    if save_ds {
        let p = dir.join("training_dataset.npz");
        ds.save_npz(&p)?;
        files.push(p);
    }
    let mut summary = exp.summary;
    let root = dir.path().to_path_buf();
    summary.files = files
        .iter()
        .map(|p| {
            p.strip_prefix(&root)
                .unwrap_or(p)
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    summary.files.push("results.json".into());
    summary.times.report = t_report.elapsed().as_secs_f64();
    summary.times.total = t0.elapsed().as_secs_f64();
    let p = dir.write_file("results.json", &json_bytes("results", &summary)?)?;
    files.push(p);
    let seeds = serde_json::json!({ "base": cfg.seed, "derived": summary.seeds });
    let run = RunInfo {
        tool: "sightline".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        command_line: opts.command_line.clone(),
        config: serde_json::to_value(cfg).map_err(|source| SimError::Json {
            what: "config",
            source,
        })?,
        seeds,
    };
    let manifest = Manifest::build(&dir, run, started, t0.elapsed(), &files)?;
    manifest.write(&dir)?;
    Ok(summary)
}
