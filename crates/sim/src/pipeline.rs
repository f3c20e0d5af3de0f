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

use crate::error::SimError;
pub use crate::types::*;

impl Reference for crate::config::ReferenceSettings {
    fn at(&self, k: usize) -> Position {
        crate::config::ReferenceSettings::at(self, k)
    }
    fn period(&self) -> usize {
        self.repeat_steps()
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
    /// Controller files of the FIR designs of the known-reference and two-degree-of-freedom
    /// forms (`design_<key>.json`, [`crate::design_file`]); empty for the waypoint form.
    pub design_files: Vec<(String, Vec<u8>)>,
}

/// Stages 1-4 of `scenario` on the current rayon pool (no files written).
pub fn run_stages<S: Scenario>(scenario: &S, progress: bool) -> Result<StagesOf<S>, SimError> {
    use crate::controllers::ControllerKind;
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
        failed_positions: &trained.failed_positions,
    };
    let em = build_error_model(&inputs, &oracle, &|| bar.inc(1))?;
    bar.finish();
    let t_em = t0.elapsed().as_secs_f64();

    let bar = pg.bar(
        4,
        "synthesis (robust L1, robust LQG, nominal L1, nominal LQG)",
    );
    let form = form_task(scenario, &core, &em)?;
    let mut designs =
        crate::controllers::design_all_form(&core.design, &em, &form, &|_| bar.inc(1))?;
    bar.finish();
    // Lemma 3.1 covers measured errors only: a certificate whose state bound reaches an
    // observed map failure is withdrawn (`summary::MapFailureCheck`).
    for d in &mut designs {
        crate::summary::apply_map_failure_rule(
            &mut d.record,
            em.failed_positions.len(),
            em.first_failure_distance,
        );
    }
    let t_syn = t0.elapsed().as_secs_f64();

    let mut design_files = Vec::new();
    if !matches!(form, crate::controllers::FormTask::Waypoint) {
        let sys = crate::error_model::robust_problem(
            &core.design,
            em.model,
            &em.task,
            sightline_robust::synthesis::RobustObjective::L1,
        )?
        .system;
        let plan = match &form {
            crate::controllers::FormTask::TwoDof(t) => Some(t.as_ref()),
            _ => None,
        };
        for d in &designs {
            design_files.extend(crate::design_file::design_file(&sys, d, plan)?);
        }
    }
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
    let rolled = |k: ControllerKind| {
        core.rollouts
            .designs
            .as_ref()
            .is_none_or(|list| list.contains(&k))
    };
    let active = designs
        .iter()
        .filter(|d| d.controller.is_some() && rolled(d.kind))
        .count();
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
            Some(c) if rolled(d.kind) => run_rollouts(&setup, c, gamma, &|| bar.inc(1))?,
            _ => Vec::new(),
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
        design_files,
    })
}

/// What the configured certificate form needs ([`crate::two_dof`]).
fn form_task<S: Scenario>(
    scenario: &S,
    core: &CoreSettings<'_>,
    em: &crate::error_model::ErrorModelStage,
) -> Result<crate::controllers::FormTask, SimError> {
    use crate::controllers::FormTask;
    use crate::two_dof::CertificateForm;
    let ro = core.rollouts;
    let reference = scenario.reference();
    Ok(match core.design.synthesis.certificate {
        CertificateForm::Waypoint => FormTask::Waypoint,
        CertificateForm::Known => FormTask::Known {
            reference: (0..reference.period()).map(|k| reference.at(k)).collect(),
            start: ro.initial_position_perturbation,
            noise: ro.reference_noise,
            offset: ro.reference_offset,
        },
        CertificateForm::TwoDof => {
            crate::two_dof::check_rollouts(CertificateForm::TwoDof, ro)?;
            let d = em.safe_set.data();
            let training: Vec<Vec<f64>> = (0..d.len()).map(|i| d.state(i).to_vec()).collect();
            FormTask::TwoDof(Box::new(crate::two_dof::two_dof_task(
                reference,
                core.design.synthesis.plan,
                core.design.dt,
                core.design.input_scaling.gain(core.design.dt),
                core.design.synthesis.velocity_scale,
                core.design.synthesis.horizon,
                ro.initial_position_perturbation,
                &training,
            )?))
        }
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
    for (name, bytes) in &stages.design_files {
        files.push(dir.write_file(name, bytes)?);
    }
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
        let circle = sightline_vision::CircleReference::default();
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
