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
pub mod cnn;
pub mod config;
pub mod controllers;
pub mod dashboard;
pub mod data;
pub mod design_data;
pub mod design_file;
pub mod error;
pub mod error_model;
pub mod explore;
pub mod figure3;
/// The fast FIR step, which lives with the realisation in [`sightline_sls::fast_fir`];
/// re-exported here so `sightline_sim::fir::*` keeps working.
pub mod fir {
    pub use sightline_sls::fast_fir::*;
}
pub mod fixed_bound;
pub mod perception;
pub mod pipeline;
pub mod progress;
pub mod report;
pub mod resume;
pub mod rollout;
pub mod summary;
pub mod sweep;
pub mod types;

pub mod two_dof;
pub mod vo;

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

use crate::data::{train_perception, DataSummary};
use crate::error_model::ErrorModelSummary;
pub use crate::pipeline::{
    run_stages, write_report, Camera, CoreSettings, FailurePolicy, Measurement, PerceptionFailure,
    PerceptionMap, Reference, Scenario, Stages, State, Trained,
};
use crate::progress::Progress;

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

/// Everything a run found (also written as `results.json`), for any experiment: `C` is its
/// configuration, `D` the summary of its stage 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExperimentSummary<C, D> {
    /// The validated configuration.
    pub config: C,
    /// Every seed used.
    pub seeds: Seeds,
    /// Stage 1.
    pub data: D,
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

/// The synthetic experiment's summary.
pub type SyntheticSummary = ExperimentSummary<SyntheticConfig, DataSummary>;

/// The synthetic experiment as a [`Scenario`] of the generic pipeline: the blurry-circle camera,
/// the ridge map trained on LQR trajectories around the circle ([`data::train_perception`]), far
/// test points uniform over the field of view.
pub struct SyntheticScenario<'a> {
    cfg: &'a SyntheticConfig,
}

impl<'a> SyntheticScenario<'a> {
    /// The scenario of a (validated) configuration.
    pub fn new(cfg: &'a SyntheticConfig) -> Result<Self, SimError> {
        cfg.validate()?;
        Ok(Self { cfg })
    }
}

impl Scenario for SyntheticScenario<'_> {
    type Camera = sightline_vision::BlurryCircleCamera;
    type Map = perception::RidgePixelMap;
    type Details = data::SyntheticData;

    fn core(&self) -> CoreSettings<'_> {
        CoreSettings {
            seeds: self.cfg.seeds(),
            design: self.cfg.design_settings(),
            error_model: &self.cfg.error_model,
            rollouts: &self.cfg.rollouts,
        }
    }

    fn reference(&self) -> &dyn Reference {
        &self.cfg.reference
    }

    fn initial_state(&self) -> Option<State> {
        self.cfg.training.initial_state
    }

    fn train_label(&self) -> &'static str {
        "training data and ridge map"
    }

    fn train(&self, pg: &Progress) -> Result<data::TrainedPerception, SimError> {
        let bar = pg.spinner(self.train_label());
        let t = train_perception(self.cfg);
        bar.finish();
        t
    }

    fn test_points(&self) -> Vec<Vec<f64>> {
        let em = &self.cfg.error_model;
        if em.test_points == 0 {
            return Vec::new();
        }
        error_model::uniform_fov_points(
            self.cfg.camera.fov_x,
            self.cfg.camera.fov_y,
            self.cfg.seeds().test_points,
            em.test_points,
        )
    }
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

/// Runs stages 1-4 of the synthetic experiment (no files written) on the current rayon pool.
pub fn run_experiment(cfg: &SyntheticConfig, progress: bool) -> Result<Experiment, SimError> {
    let scenario = SyntheticScenario::new(cfg)?;
    let st = run_stages(&scenario, progress)?;
    let summary = SyntheticSummary {
        config: cfg.clone(),
        seeds: cfg.seeds(),
        data: st.trained.details.summary.clone(),
        error_model: st.error_model.summary(&cfg.error_model),
        designs: st.designs,
        controllers: st.controllers,
        certificate_violations: st.certificate_violations,
        times: st.times,
        files: Vec::new(),
    };
    Ok(Experiment {
        summary,
        runs: st.runs,
        perception: st.trained,
        error_model: st.error_model,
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

/// Writes `results.json` (the summary, with `files` and the report and total times filled in)
/// and `manifest.json` last (config, seeds, versions, file hashes), for any experiment. `times`:
/// the run's start (wall clock and monotonic) and the start of the report.
pub fn finish_run<C: Serialize, D: Serialize>(
    dir: &OutputDir,
    summary: &mut ExperimentSummary<C, D>,
    mut files: Vec<std::path::PathBuf>,
    base_seed: u64,
    opts: &RunOptions,
    (started, t0, t_report): (SystemTime, Instant, Instant),
) -> Result<(), SimError> {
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
    let p = dir.write_file("results.json", &json_bytes("results", &*summary)?)?;
    files.push(p);
    let seeds = serde_json::json!({ "base": base_seed, "derived": summary.seeds });
    let run = RunInfo {
        tool: "sightline".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        command_line: opts.command_line.clone(),
        config: serde_json::to_value(&summary.config).map_err(|source| SimError::Json {
            what: "config",
            source,
        })?,
        seeds,
    };
    let manifest = Manifest::build(dir, run, started, t0.elapsed(), &files)?;
    manifest.write(dir)?;
    Ok(())
}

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
    let scenario = SyntheticScenario::new(cfg)?;
    let st = run_stages(&scenario, opts.progress)?;
    let t_report = Instant::now();
    let mut files = write_report(&dir, cfg.training.dt, &st, "world units")?;
    let details = &st.trained.details;
    if cfg.output.save_map {
        let p = dir.join("perception_map.json");
        st.trained.map.linear.save_json(&p)?;
        files.push(p);
    }
    let ds = &details.training_dataset;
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
    let mut summary = SyntheticSummary {
        config: cfg.clone(),
        seeds: cfg.seeds(),
        data: details.summary.clone(),
        error_model: st.error_model.summary(&cfg.error_model),
        designs: st.designs,
        controllers: st.controllers,
        certificate_violations: st.certificate_violations,
        times: st.times,
        files: Vec::new(),
    };
    finish_run(
        &dir,
        &mut summary,
        files,
        cfg.seed,
        opts,
        (started, t0, t_report),
    )?;
    Ok(summary)
}
