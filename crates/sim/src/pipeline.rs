//! The experiment pipeline, generic over a [`Camera`] (state -> image) and a [`PerceptionMap`]
//! (image -> position measurement, or a typed [`PerceptionFailure`]).
//!
//! Every experiment of Section 5 is one [`Scenario`]: the synthetic blurry-circle loop
//! ([`crate::SyntheticScenario`]) and the dashboard-camera loops ([`crate::dashboard`]) run the
//! same stages, [`run_stages`]:
//!
//! 1. **map construction** ([`Scenario::train`], the per-experiment extension point): the camera,
//!    the fitted map, and the training states `x_d` with their errors `e_d = p(q(x_d)) - C x_d`
//!    (the data of the safe set), plus hold-out states and errors for the error profile. How a
//!    map is trained differs per map (ridge on trajectories; a posed frame database for visual
//!    odometry; dense frames for convolutional features), so the scenario owns this stage;
//! 2. the error model ([`crate::error_model::build_error_model`]) in position space, its slope
//!    estimated through [`StateErrorOracle`] (the same camera and map as the loop);
//! 3. the four designs ([`crate::controllers::design_all`]);
//! 4. the rollouts ([`crate::rollout`]), in parallel and thread-count independent;
//!
//! and [`write_report`] writes the common outputs (figures, tables, CSV); the caller adds its own
//! files and the manifest last.
//!
//! **Which parts of the state the image depends on.** The error model measures distances on the
//! positions `C x` (the robust program's `tracking_states = [0, 2]`). A camera whose image also
//! depends on the velocity (the dashboard camera: heading `atan2(v2, v1)`) says so with
//! [`Camera::depends_on_velocity`]; the error oracle then evaluates a position `p` at the state
//! `[p_1, v_1, p_2, v_2]` with the velocity of the training state nearest to `p` (the heading the
//! vehicle has there), so the error model stays a function of position as Lemma 3.1 needs, with
//! the heading of the data.
//!
//! **Perception failures.** A map may decline to answer (visual odometry: "localisation failed:
//! too few inliers"). The loop then applies [`FailurePolicy`] (default: hold the last estimate)
//! and counts every failure, per rollout and per reason ([`crate::RolloutTrace`]).

use std::collections::BTreeMap;

use rand::Rng;
use serde::{Deserialize, Serialize};
use sightline_robust::ErrorOracle;
use sightline_vision::CircleReference;

use crate::error::SimError;

/// The plant's state `[p1, v1, p2, v2]` (the 2-D double integrator of Section 5).
pub type State = [f64; 4];

/// A position `C x = [p1, p2]` (state units).
pub type Position = [f64; 2];

/// `C x`.
#[inline]
pub fn position_of(x: &State) -> Position {
    [x[0], x[2]]
}

/// A periodic waypoint sequence `r_k` in state units (the nominal reference of training and
/// rollouts).
pub trait Reference: Sync {
    /// The waypoint `r_k`.
    fn at(&self, k: usize) -> Position;
    /// Steps per period (`r_{k + period} = r_k`).
    fn period(&self) -> usize;
}

impl Reference for crate::config::ReferenceSettings {
    fn at(&self, k: usize) -> Position {
        crate::config::ReferenceSettings::at(self, k)
    }
    fn period(&self) -> usize {
        self.repeat_steps()
    }
}

impl Reference for CircleReference {
    fn at(&self, k: usize) -> Position {
        CircleReference::at(self, k)
    }
    fn period(&self) -> usize {
        self.period
    }
}

/// Why a perception map gave no measurement for an image.
#[derive(
    Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, thiserror::Error,
)]
#[serde(rename_all = "snake_case", tag = "kind")]
#[non_exhaustive]
pub enum PerceptionFailure {
    /// Too few feature matches to attempt a pose.
    #[error("localisation failed: too few matches ({found} < {needed})")]
    TooFewMatches {
        /// Matches found.
        found: usize,
        /// Matches needed.
        needed: usize,
    },
    /// A pose was found but too few matches agree with it.
    #[error("localisation failed: too few inliers ({found} < {needed})")]
    TooFewInliers {
        /// Inliers found.
        found: usize,
        /// Inliers needed.
        needed: usize,
    },
    /// The geometry of the matches does not determine a pose.
    #[error("localisation failed: degenerate geometry ({what})")]
    Degenerate {
        /// What is degenerate.
        what: String,
    },
    /// The image carries nothing the map can use (for example a blank frame).
    #[error("no measurement: {reason}")]
    NoMeasurement {
        /// Why.
        reason: String,
    },
}

impl PerceptionFailure {
    /// A short stable key for counting failures by kind (`too_few_inliers`, ...).
    pub fn key(&self) -> &'static str {
        match self {
            PerceptionFailure::TooFewMatches { .. } => "too_few_matches",
            PerceptionFailure::TooFewInliers { .. } => "too_few_inliers",
            PerceptionFailure::Degenerate { .. } => "degenerate",
            PerceptionFailure::NoMeasurement { .. } => "no_measurement",
        }
    }
}

/// The answer of a perception map for one image.
#[derive(Debug, Clone, PartialEq)]
pub enum Measurement {
    /// A position estimate `p(z)` (state units).
    Estimate(Position),
    /// No estimate, and why.
    Failed(PerceptionFailure),
}

/// What the closed loop does when the map fails on a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailurePolicy {
    /// Feed the controller the last successful estimate again \[default\] (before the first
    /// success: the current waypoint `r_k`, so the controller sees zero tracking error). The
    /// recorded perception error is that of the value the controller was fed.
    #[default]
    HoldLast,
    /// Stop the rollout at the first failure (`stopped_at`).
    Stop,
}

/// A sensor: the image of a state. Images are plain data, reused across steps.
pub trait Camera: Sync {
    /// One image (with whatever buffers it needs).
    type Image: Send;
    /// A buffer for one image.
    fn blank_image(&self) -> Self::Image;
    /// Whether [`Camera::capture`] draws random numbers (pixel noise), so needs an `rng`.
    fn is_noisy(&self) -> bool;
    /// Whether the image depends on the velocity (heading), not only on the position.
    fn depends_on_velocity(&self) -> bool;
    /// Whether the state is inside what the camera is meant to see (the synthetic camera's field
    /// of view, the dashboard world's extent); a step outside is flagged `left_view`.
    fn in_view(&self, x: &State) -> bool;
    /// Renders the image of `x` into `out`; `rng` supplies pixel noise of a noisy camera.
    fn capture(
        &self,
        x: &State,
        rng: Option<&mut dyn Rng>,
        out: &mut Self::Image,
    ) -> Result<(), SimError>;
}

/// A perception map `p`: image -> position measurement (state units) or a typed failure.
pub trait PerceptionMap<I>: Sync {
    /// Per-thread working memory (allocated once per rollout).
    type Scratch: Send;
    /// Fresh working memory.
    fn scratch(&self) -> Self::Scratch;
    /// `p(image)`. An `Err` is a hard error (a bug or bad input); a map that cannot answer for
    /// this image returns `Ok(Measurement::Failed(..))`.
    fn perceive(&self, image: &I, scratch: &mut Self::Scratch) -> Result<Measurement, SimError>;
}

/// Failure counts by [`PerceptionFailure::key`].
pub type FailureCounts = BTreeMap<String, usize>;

/// Stage 1 of any experiment: the camera, the map, and the data of the error model.
#[derive(Debug, Clone)]
pub struct Trained<C, M, D> {
    /// The camera of the loop.
    pub camera: C,
    /// The fitted perception map.
    pub map: M,
    /// Training states `x_d` (the safe set's data), in order.
    pub training_states: Vec<State>,
    /// Their errors `e_d = p(z_d) - C x_d`, measured on the training images.
    pub training_errors: Vec<[f64; 2]>,
    /// Hold-out states (error profile near the data).
    pub holdout_states: Vec<State>,
    /// Their errors.
    pub holdout_errors: Vec<[f64; 2]>,
    /// Training (or hold-out) images on which the map failed, by reason (they carry no error
    /// and are not part of the error model's data).
    pub failures: FailureCounts,
    /// Experiment-specific details (the map's fit, datasets to save).
    pub details: D,
}

impl<C, M, D> Trained<C, M, D> {
    /// Training positions `C x_d`.
    pub fn training_positions(&self) -> Vec<Position> {
        self.training_states.iter().map(position_of).collect()
    }
    /// Hold-out positions.
    pub fn holdout_positions(&self) -> Vec<Position> {
        self.holdout_states.iter().map(position_of).collect()
    }
}

/// Measures `e(x) = p(q(x)) - C x` of `map` on the images of `states`; states where the map fails
/// are left out and counted.
pub fn measure_errors<C: Camera, M: PerceptionMap<C::Image>>(
    camera: &C,
    map: &M,
    states: &[State],
    noise_seed: u64,
    failures: &mut FailureCounts,
) -> Result<(Vec<State>, Vec<[f64; 2]>), SimError> {
    use rayon::prelude::*;
    let out: Vec<Result<Result<[f64; 2], PerceptionFailure>, SimError>> = states
        .par_iter()
        .map_init(
            || (camera.blank_image(), map.scratch()),
            |(img, scratch), x| {
                let mut rng = state_rng(noise_seed, &position_of(x));
                let rng = camera.is_noisy().then_some(&mut rng as &mut dyn Rng);
                camera.capture(x, rng, img)?;
                Ok(match map.perceive(img, scratch)? {
                    Measurement::Estimate(y) => Ok([y[0] - x[0], y[1] - x[2]]),
                    Measurement::Failed(f) => Err(f),
                })
            },
        )
        .collect();
    let mut kept = Vec::with_capacity(states.len());
    let mut errs = Vec::with_capacity(states.len());
    for (x, r) in states.iter().zip(out) {
        match r? {
            Ok(e) => {
                kept.push(*x);
                errs.push(e);
            }
            Err(f) => *failures.entry(f.key().to_string()).or_insert(0) += 1,
        }
    }
    Ok((kept, errs))
}

/// A ChaCha8 generator seeded by `seed` and the bits of a position (reproducible, independent of
/// evaluation order and thread count).
pub fn state_rng(seed: u64, pos: &Position) -> rand_chacha::ChaCha8Rng {
    use rand::SeedableRng;
    let s = seed ^ pos[0].to_bits().rotate_left(17) ^ pos[1].to_bits().rotate_left(41);
    rand_chacha::ChaCha8Rng::seed_from_u64(s)
}

/// `e(pos) = p(q(x(pos))) - pos` as an [`ErrorOracle`] over positions, through the loop's camera
/// and map (module docs: the velocity of `x(pos)` is the nearest training state's when the image
/// depends on it, else zero). A failure of the map gives a non-finite error, which the slope
/// estimate reports with the offending sample. With pixel noise, each evaluation draws its noise
/// from [`state_rng`] (reproducible and thread-count independent).
pub struct StateErrorOracle<'a, C, M> {
    /// Camera.
    pub camera: &'a C,
    /// Map.
    pub map: &'a M,
    /// Training states and their positions' index (for the velocity), if the image depends on it.
    pub velocities: Option<(&'a [State], &'a sightline_robust::ErrorDataset)>,
    /// Seed of the pixel noise (noisy cameras only).
    pub noise_seed: u64,
}

impl<C: Camera, M: PerceptionMap<C::Image>> StateErrorOracle<'_, C, M> {
    /// The state at which the position `pos` is evaluated.
    pub fn state_at(&self, pos: Position) -> State {
        match self.velocities {
            Some((states, index)) => match index.nearest(&pos) {
                Ok(n) => {
                    let s = &states[n.index];
                    [pos[0], s[1], pos[1], s[3]]
                }
                Err(_) => [pos[0], f64::NAN, pos[1], f64::NAN],
            },
            None => [pos[0], 0.0, pos[1], 0.0],
        }
    }

    /// `p(q(x(pos)))`.
    pub fn measure(&self, pos: Position) -> Result<Measurement, SimError> {
        let x = self.state_at(pos);
        let mut img = self.camera.blank_image();
        if self.camera.is_noisy() {
            let mut rng = state_rng(self.noise_seed, &pos);
            self.camera.capture(&x, Some(&mut rng), &mut img)?;
        } else {
            self.camera.capture(&x, None, &mut img)?;
        }
        self.map.perceive(&img, &mut self.map.scratch())
    }
}

impl<C: Camera, M: PerceptionMap<C::Image>> ErrorOracle for StateErrorOracle<'_, C, M> {
    fn state_dim(&self) -> usize {
        2
    }
    fn error_dim(&self) -> usize {
        2
    }
    fn error(&self, x: &[f64], e: &mut [f64]) {
        let pos = [x[0], x[1]];
        match self.measure(pos) {
            Ok(Measurement::Estimate(y)) => {
                e[0] = y[0] - pos[0];
                e[1] = y[1] - pos[1];
            }
            // A non-finite error makes estimate_slope report the offending sample.
            _ => e.iter_mut().for_each(|v| *v = f64::NAN),
        }
    }
}

/// The settings every stage after the map needs (borrowed from an experiment's config).
#[derive(Debug, Clone)]
pub struct CoreSettings<'a> {
    /// Every derived seed.
    pub seeds: crate::config::Seeds,
    /// Plant time step and synthesis settings.
    pub design: crate::config::DesignSettings,
    /// The error model's settings.
    pub error_model: &'a crate::config::ErrorModelSettings,
    /// Rollout settings.
    pub rollouts: &'a crate::config::RolloutSettings,
}

/// One experiment: its camera, its map and how the map is built (stage 1), its reference, and
/// the settings of the generic stages. See the module docs.
pub trait Scenario: Sync {
    /// The loop's camera.
    type Camera: Camera;
    /// The perception map.
    type Map: PerceptionMap<<Self::Camera as Camera>::Image>;
    /// Experiment-specific results of stage 1.
    type Details;
    /// The settings of stages 2-4.
    fn core(&self) -> CoreSettings<'_>;
    /// The nominal reference of the rollouts (and of the task bounds).
    fn reference(&self) -> &dyn Reference;
    /// What the progress bar of stage 1 says.
    fn train_label(&self) -> &'static str {
        "training data and perception map"
    }
    /// Stage 1: camera, map, training states and errors.
    fn train(&self, progress: &crate::progress::Progress) -> Result<TrainedOf<Self>, SimError>;
    /// Far test positions of the error profile (beyond the hold-out data), evaluated through
    /// the camera and map.
    fn test_points(&self) -> Vec<Vec<f64>>;
    /// Measured `(position, error)` samples to estimate the slope from, when the camera cannot
    /// image new positions (recorded frames); `None` (default): a grid in each ball through the
    /// camera and map.
    fn slope_samples(&self, trained: &TrainedOf<Self>) -> Option<Vec<(Position, [f64; 2])>> {
        let _ = trained;
        None
    }
    /// The centre `x0` of Gaussian initial rollout states (`rollouts.initial_state_std > 0`);
    /// `None` (default): at rest on `r_0`.
    fn initial_state(&self) -> Option<State> {
        None
    }
}

/// Stage 1's result of a scenario.
pub type TrainedOf<S> =
    Trained<<S as Scenario>::Camera, <S as Scenario>::Map, <S as Scenario>::Details>;

/// Stages 1-4's result of a scenario.
pub type StagesOf<S> =
    Stages<<S as Scenario>::Camera, <S as Scenario>::Map, <S as Scenario>::Details>;

/// Everything stages 1-4 produced.
#[derive(Debug, Clone)]
pub struct Stages<C, M, D> {
    /// Stage 1.
    pub trained: Trained<C, M, D>,
    /// Stage 2.
    pub error_model: crate::error_model::ErrorModelStage,
    /// Stage 3 records, in [`crate::ControllerKind::ALL`] order.
    pub designs: Vec<crate::DesignRecord>,
    /// Stage 4 statistics per controller.
    pub controllers: Vec<crate::ControllerSummary>,
    /// Rollout traces per controller (empty when no controller was produced).
    pub runs: Vec<(crate::ControllerKind, Vec<crate::RolloutTrace>)>,
    /// Certificate violations over the certified controllers.
    pub certificate_violations: usize,
    /// Wall times (`report = 0`).
    pub times: crate::StageTimes,
    /// The norm of the recorded tracking and perception errors (`rollouts.tracking_norm`).
    pub tracking_norm: crate::config::TrackingNorm,
}

/// Stages 1-4 of `scenario` on the current rayon pool (no files written).
pub fn run_stages<S: Scenario>(scenario: &S, progress: bool) -> Result<StagesOf<S>, SimError> {
    use crate::controllers::{design_all, ControllerKind};
    use crate::error_model::{build_error_model, ErrorModelInputs};
    use crate::rollout::{run_rollouts, RolloutSetup};
    use crate::summary::{summarize_controller, GammaSource};
    use std::time::Instant;

    let t0 = Instant::now();
    let pg = crate::progress::Progress::new(progress);
    let core = scenario.core();

    let trained = scenario.train(&pg)?;
    let t_data = t0.elapsed().as_secs_f64();

    let n_radii = if core.error_model.radius.is_some() {
        1
    } else {
        core.error_model.radius_candidates.len()
    };
    let bar = pg.bar(n_radii as u64, "error model (slope, radius)");
    let training_positions = trained.training_positions();
    let holdout_positions = trained.holdout_positions();
    let index = if trained.camera.depends_on_velocity() {
        let pts: Vec<Vec<f64>> = training_positions.iter().map(|p| p.to_vec()).collect();
        let zeros = vec![vec![0.0; 2]; pts.len()];
        Some(sightline_robust::ErrorDataset::new(
            &pts,
            &zeros,
            sightline_robust::Norm::Inf,
        )?)
    } else {
        None
    };
    let oracle = StateErrorOracle {
        camera: &trained.camera,
        map: &trained.map,
        velocities: index
            .as_ref()
            .map(|ix| (trained.training_states.as_slice(), ix)),
        noise_seed: core.seeds.pixel_noise,
    };
    let test_points = scenario.test_points();
    let slope_samples = scenario.slope_samples(&trained);
    let inputs = ErrorModelInputs {
        settings: core.error_model,
        design: &core.design,
        reference: scenario.reference(),
        rollouts: core.rollouts,
        training_positions: &training_positions,
        training_errors: &trained.training_errors,
        holdout_positions: &holdout_positions,
        holdout_errors: &trained.holdout_errors,
        test_points: &test_points,
        slope_samples: slope_samples.as_deref(),
    };
    let em = build_error_model(&inputs, &oracle, &|| bar.inc(1))?;
    bar.finish();
    let t_em = t0.elapsed().as_secs_f64();

    let bar = pg.bar(
        4,
        "synthesis (robust L1, robust LQG, nominal L1, nominal LQG)",
    );
    let designs = design_all(&core.design, &em, &|_| bar.inc(1))?;
    bar.finish();
    let t_syn = t0.elapsed().as_secs_f64();

    let setup = RolloutSetup {
        camera: &trained.camera,
        map: &trained.map,
        safe_set: &em.safe_set,
        reference: scenario.reference(),
        input_gain: core.design.input_scaling.gain(core.design.dt),
        initial_state: scenario.initial_state(),
        settings: core.rollouts,
        dt: core.design.dt,
        seed: core.seeds.rollouts,
        noise_seed: core.seeds.rollouts ^ 0x5EED_0F9A_1E00_u64,
    };
    let robust_gamma = designs
        .iter()
        .find(|d| d.kind == ControllerKind::RobustL1)
        .and_then(|d| d.record.certified_gamma());
    let active = designs.iter().filter(|d| d.controller.is_some()).count();
    let bar = pg.bar(
        (active * core.rollouts.count) as u64,
        "closed-loop rollouts",
    );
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
    Ok(Stages {
        trained,
        designs: designs.iter().map(|d| d.record.clone()).collect(),
        controllers: rows,
        runs,
        certificate_violations,
        times: crate::StageTimes {
            data: t_data,
            error_model: t_em - t_data,
            synthesis: t_syn - t_em,
            rollouts: t_roll - t_syn,
            report: 0.0,
            total: t_roll,
        },
        error_model: em,
        tracking_norm: core.rollouts.tracking_norm,
    })
}

/// The common outputs of a run: the error profile and tracking figures (PNG + SVG) with their
/// CSV data, per-rollout CSV files, and the summary table (`summary.md`, `summary.json`).
/// `units` names the position unit on the figures' axes.
pub fn write_report<C, M, D>(
    dir: &sightline_report::OutputDir,
    dt: f64,
    stages: &Stages<C, M, D>,
    units: &str,
) -> Result<Vec<std::path::PathBuf>, SimError> {
    let mut files = Vec::new();
    files.extend(crate::report::write_error_profile(
        dir,
        &stages.error_model,
        units,
    )?);
    files.extend(crate::report::write_tracking(
        dir,
        dt,
        &stages.runs,
        units,
        stages.tracking_norm,
    )?);
    files.extend(crate::report::write_summary_table(
        dir,
        &stages.controllers,
    )?);
    Ok(files)
}

/// `count` closed-loop trajectories of the 2-D double integrator (time step `dt`) under the
/// state feedback `u_k = K (x_k - [w_k^(1), 0, w_k^(2), 0])` tracking `w_k = r_k + v_k`, `r` any
/// [`Reference`], `v_k` uniform in `[-b, b]^2` i.i.d.; each starts at rest on `r_0` and has
/// `steps + 1` states. Trajectory `i` draws from `ChaCha8Rng::seed_from_u64(seed)` on stream `i`
/// (thread-count independent).
///
/// The same law as `sightline_vision::generate_trajectories`, which is written for its circle
/// type only; a test checks that both give bit-identical states on the circle.
pub fn tracking_trajectories(
    reference: &dyn Reference,
    dt: f64,
    gain: &sightline_lti::Mat,
    steps: usize,
    perturbation: f64,
    count: usize,
    seed: u64,
) -> Result<Vec<Vec<State>>, SimError> {
    use rand::{RngExt, SeedableRng};
    use rayon::prelude::*;
    if gain.nrows() != 2 || gain.ncols() != 4 {
        return Err(SimError::DimensionMismatch {
            what: "tracking gain K (2 x 4)",
            expected: 8,
            got: gain.nrows() * gain.ncols(),
        });
    }
    let k: [[f64; 4]; 2] = std::array::from_fn(|i| std::array::from_fn(|j| gain[(i, j)]));
    Ok((0..count)
        .into_par_iter()
        .map(|i| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(i as u64);
            let r0 = reference.at(0);
            let mut x = [r0[0], 0.0, r0[1], 0.0];
            let mut out = Vec::with_capacity(steps + 1);
            out.push(x);
            for t in 0..steps {
                let r = reference.at(t);
                let v = if perturbation > 0.0 {
                    [
                        rng.random_range(-perturbation..=perturbation),
                        rng.random_range(-perturbation..=perturbation),
                    ]
                } else {
                    [0.0, 0.0]
                };
                let w = [r[0] + v[0], r[1] + v[1]];
                let err = [x[0] - w[0], x[1], x[2] - w[1], x[3]];
                let mut u = [0.0; 2];
                for (ui, row) in u.iter_mut().zip(&k) {
                    *ui = row.iter().zip(&err).map(|(a, b)| a * b).sum();
                }
                x = [x[0] + dt * x[1], x[1] + u[0], x[2] + dt * x[3], x[3] + u[1]];
                out.push(x);
            }
            out
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The generic generator reproduces the vision crate's circle trajectories bit for bit (an
    /// independent implementation of the same law).
    #[test]
    fn tracking_trajectories_match_the_vision_generator_on_the_circle() {
        let circle = CircleReference::default();
        let gain = crate::data::lqr_tracking_gain(0.1, 1.0, 1.0).unwrap();
        let ours = tracking_trajectories(&circle, 0.1, &gain, 120, 0.1, 3, 42).unwrap();
        let cfg = sightline_vision::TrajectoryConfig {
            dt: 0.1,
            reference: circle,
            perturbation_bound: 0.1,
            steps: 120,
            initial_state: None,
        };
        let theirs = sightline_vision::generate_trajectories(&cfg, &gain, 3, 42).unwrap();
        assert_eq!(ours.len(), 3);
        for (a, b) in ours.iter().zip(&theirs) {
            assert_eq!(a, &b.states);
        }
        // The trajectories differ from each other (per-trajectory streams).
        assert_ne!(ours[0], ours[1]);
    }
}
