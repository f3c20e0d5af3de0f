//! Stage 2: the data-dependent error model in position space (Sections 3 and 4.3).
//!
//! The image depends on the position only, so `e(x) = p(q(x)) - C x` is a function of
//! `pos = C x in R^2` and the whole error model lives in position space:
//!
//! * training points `x_d` = the training positions, `R0 = max_d ||e_d||_inf` (all of them);
//! * the slope `S = max_d max_{x in L(B_r(x_d))} ||e(x) - e(x_d)||_inf / ||x - x_d||_inf`
//!   (Prop. 3.2) around **every** training position, with `L` one lattice of spacing `h = r/m`
//!   shared by all balls (an `eps = r/m` cover of each; nearby balls share their samples, so `e` is
//!   evaluated once per lattice point of the union of the balls). With `max_slope_points` set
//!   below the number of training positions, an evenly strided subset is sampled and the safe
//!   set and `r_ref` are restricted to it (Lemma 3.1 needs the slope bound around every point it
//!   uses). With `lipschitz = L`, the slope used is Prop. 3.2's margin-corrected
//!   `S_hat (1 + eps/tau) + L eps/tau`;
//! * the radius `r`: given, or the automatic rule: among the candidates, the one whose robust
//!   program has the smallest `gamma_min` (the smallest certifiable error bound, one exact
//!   linear-fractional solve each, see [`sightline_robust::synthesis`]); if no candidate is
//!   feasible, the largest candidate (the terms `R0/r`, `Delta_ref/r`, `r_ref/r` all shrink with
//!   `r`), reported as infeasible;
//! * the waypoint task of Prop. 4.3 for the rollout reference `r_k = circle(k) + o + n_k`
//!   (`||o||_inf <= a`, `||n_k||_inf <= b`) and initial position `xi_0 = r_0 + d`
//!   (`||d||_inf <= a0`, at rest; the tracking-error form sees it as a waypoint step `w_{-1}`):
//!
//!   ```text
//!   Delta_ref = max( max_k ||c_{k+1} - c_k||_inf + 2 b,  a0 ),
//!   r_ref     = max( max_k dist(c_k) + a + b,  dist(c_0) + a + a0 ),
//!   ```
//!
//!   `c_k` the nominal circle and `dist` the inf-norm distance to the nearest training position
//!   (a k-d tree query).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use sightline_lti::{double_integrator, tracking_error_form, InputScaling, Mat};
use sightline_robust::fit::{fit_radius, FittedRadius, RadiusRule};
use sightline_robust::synthesis::{
    ErrorModel, RobustObjective, RobustProblem, SearchSettings, WaypointTask,
};
use sightline_robust::{
    bin_profile, estimate_slope, margin_corrected_slope, Certificate, ErrorDataset, ErrorOracle,
    Norm, ProfileBin, ProfilePoint, SafeSet, SamplingScheme, SchemeRecord, SlopeEstimate,
};
use sightline_sls::{FirResponse, SolverSettings, SynthesisStatus};

use crate::config::{DesignSettings, ErrorModelSettings, RolloutSettings};
use crate::error::SimError;
use crate::types::{Position, Reference};

pub use sightline_robust::fit::{RadiusCandidate, TaskBounds};

/// Result of stage 2.
#[derive(Debug, Clone)]
pub struct ErrorModelStage {
    /// `R0`, `S`, `r`.
    pub model: ErrorModel,
    /// The safe set of Lemma 3.1 (training positions, `S`, `r`).
    pub safe_set: SafeSet,
    /// The slope estimate at the chosen radius.
    pub slope: SlopeEstimate,
    /// `(Delta_ref, r_ref)`.
    pub task: TaskBounds,
    /// The radius rule's candidates (one entry when the radius is given).
    pub candidates: Vec<RadiusCandidate>,
    /// Whether the radius was chosen automatically.
    pub radius_auto: bool,
    /// Training points used for the slope (indices into the training set); the safe set and
    /// `r_ref` use exactly these.
    pub slope_points: Vec<usize>,
    /// Number of training positions (all enter `R0`).
    pub training_points: usize,
    /// `(L, tau)` of Prop. 3.2 when `lipschitz` is set.
    pub lipschitz: Option<(f64, f64)>,
    /// Error profile of the hold-out positions.
    pub holdout_profile: Vec<ProfilePoint>,
    /// Error profile of the far test points (uniform over the field of view).
    pub test_profile: Vec<ProfilePoint>,
    /// Binned maxima over both profiles.
    pub bins: Vec<ProfileBin>,
    /// Far test points where the map gave no measurement (left out of the profile).
    pub test_failures: usize,
    /// Grid samples of the slope estimate where the map gave no measurement (left out), over
    /// every radius candidate.
    pub slope_failures: usize,
    /// Every position where the map was seen to fail: stage 1's failed frames, the failed far
    /// test points and the failed slope samples.
    pub failed_positions: Vec<Position>,
    /// `min` over [`ErrorModelStage::failed_positions`] of the inf-norm distance to the nearest
    /// training point of the safe set (state units); `None` when no failure was observed.
    /// Lemma 3.1 covers measured errors only, so a certificate whose state bound `B` reaches this
    /// distance is not certified ([`crate::summary::MapFailureCheck`]).
    pub first_failure_distance: Option<f64>,
    /// Wall time (seconds).
    pub seconds: f64,
}

/// Serialisable summary of stage 2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorModelSummary {
    /// `(S, R0, r)`.
    pub model: ErrorModel,
    /// Slope quantiles over training points: median, q90, q99, max.
    pub slope_median: f64,
    /// 90% quantile.
    pub slope_q90: f64,
    /// Grid points per axis per ball.
    pub grid_points_per_axis: usize,
    /// Training points whose balls were sampled (every one of them is in the safe set, and the
    /// safe set has no others).
    pub slope_points: usize,
    /// Training positions (all of them enter `R0`).
    #[serde(default)]
    pub training_points: usize,
    /// `S_hat` at the chosen radius (equal to `model.slope` unless `lipschitz` is set).
    #[serde(default)]
    pub slope_estimated: f64,
    /// The Lipschitz constant `L` given for Prop. 3.2 (null: none, `model.slope = S_hat`).
    #[serde(default)]
    pub lipschitz: Option<f64>,
    /// `tau` of Prop. 3.2 used with `lipschitz`.
    #[serde(default)]
    pub lipschitz_tau: Option<f64>,
    /// Cover radius `eps` of the slope samples (null for measured samples without a cover).
    #[serde(default)]
    pub cover_radius: Option<f64>,
    /// Distinct positions at which `e` was evaluated for the slope at the chosen radius.
    #[serde(default)]
    pub slope_evaluations: Option<usize>,
    /// `(Delta_ref, r_ref)`.
    pub task: TaskBounds,
    /// Radius rule.
    pub radius_auto: bool,
    /// Its candidates.
    pub candidates: Vec<RadiusCandidate>,
    /// Far test points of the error profile where the map gave no measurement (counted, left
    /// out of the profile).
    #[serde(default)]
    pub test_point_failures: usize,
    /// Grid samples of the slope estimate where the map gave no measurement (counted, left
    /// out), over every radius candidate.
    #[serde(default)]
    pub slope_sample_failures: usize,
    /// Positions where the map was seen to fail (failed training and hold-out frames, far test
    /// points and slope samples).
    #[serde(default)]
    pub failures_observed: usize,
    /// Inf-norm distance (state units) from the training data of the nearest observed failure;
    /// `null`: none observed. A certificate holds only if its state bound `B` is below it.
    #[serde(default)]
    pub first_failure_distance: Option<f64>,
    /// Profile points (hold-out and far test points) with a training point within `r`: where
    /// Lemma 3.1's bound `b(x)` applies.
    #[serde(default)]
    pub profile_points_within_radius: usize,
    /// Of those, the points whose error exceeds the bound, `||e(x)|| > b(x)`: data the
    /// estimated error model does not cover (the slope estimate is too low there). Zero is
    /// what the model claims; anything else is evidence against it.
    #[serde(default)]
    pub profile_points_above_bound: usize,
    /// Wall time (seconds).
    pub seconds: f64,
}

impl ErrorModelStage {
    /// The serialisable summary.
    pub fn summary(&self, settings: &ErrorModelSettings) -> ErrorModelSummary {
        ErrorModelSummary {
            model: self.model,
            slope_median: self.slope.median,
            slope_q90: self.slope.q90,
            grid_points_per_axis: settings.grid_points_per_axis,
            slope_points: self.slope_points.len(),
            training_points: self.training_points,
            slope_estimated: self.slope.max,
            lipschitz: self.lipschitz.map(|l| l.0),
            lipschitz_tau: self.lipschitz.map(|l| l.1),
            cover_radius: match self.slope.scheme {
                SchemeRecord::Grid { eps, .. } | SchemeRecord::Lattice { eps, .. } => Some(eps),
                _ => None,
            },
            slope_evaluations: match self.slope.scheme {
                SchemeRecord::Lattice { evaluations, .. } => Some(evaluations),
                _ => None,
            },
            task: self.task,
            radius_auto: self.radius_auto,
            candidates: self.candidates.clone(),
            test_point_failures: self.test_failures,
            slope_sample_failures: self.slope_failures,
            failures_observed: self.failed_positions.len(),
            first_failure_distance: self.first_failure_distance,
            profile_points_within_radius: self
                .holdout_profile
                .iter()
                .chain(&self.test_profile)
                .filter(|p| p.bound.is_some())
                .count(),
            profile_points_above_bound: points_above_bound(
                self.holdout_profile.iter().chain(&self.test_profile),
            ),
            seconds: self.seconds,
        }
    }
}

/// Profile points whose error norm exceeds their Lemma 3.1 bound (points without a training
/// point within `r` have no bound and are not counted).
pub fn points_above_bound<'a>(points: impl IntoIterator<Item = &'a ProfilePoint>) -> usize {
    points
        .into_iter()
        .filter(|p| p.bound.is_some_and(|b| p.error_norm > b))
        .count()
}

/// The state scaling `T = diag(1, s, 1, s)`: velocities measured in units of `1/s`.
pub fn state_scaling(velocity_scale: f64) -> Mat {
    Mat::from_diagonal(&nalgebra::DVector::from_vec(vec![
        1.0,
        velocity_scale,
        1.0,
        velocity_scale,
    ]))
}

/// The waypoint plant in tracking-error form, in scaled coordinates `x' = T x`
/// (`T = diag(1, s, 1, s)`, see [`crate::config::SynthesisSettings::velocity_scale`]):
/// `A' = T A T^-1`, `B' = T B`, `C' = C T^-1 = C`, `H' = T H = -C^T`. With `s = 1` this is the
/// paper's plant. The map `y -> u` of any controller is the same in both coordinates.
pub fn waypoint_plant(dt: f64, velocity_scale: f64) -> Result<sightline_lti::StateSpace, SimError> {
    waypoint_plant_with(dt, velocity_scale, InputScaling::Unit)
}

/// [`waypoint_plant`] with the input matrix `B = [0; 1]` or `[0; dt]` per axis
/// (`training.input_scaling`).
pub fn waypoint_plant_with(
    dt: f64,
    velocity_scale: f64,
    input: InputScaling,
) -> Result<sightline_lti::StateSpace, SimError> {
    let sys = double_integrator(2, dt, input)?;
    let t = state_scaling(velocity_scale);
    let tinv = state_scaling(1.0 / velocity_scale);
    let scaled =
        sightline_lti::StateSpace::new(&t * sys.a() * &tinv, &t * sys.b(), sys.c() * &tinv, None)?;
    Ok(tracking_error_form(&scaled)?)
}

/// The robust problem of Section 4.3 for the error model and task: `R = I`,
/// `tracking_states = [0, 2]` (the positions), and `Q = I` in the original coordinates, i.e.
/// `Q'^1/2 = T^-1` in the scaled ones (so the objective is the paper's for every `s`).
pub fn robust_problem(
    cfg: &DesignSettings,
    model: ErrorModel,
    task: &TaskBounds,
    objective: RobustObjective,
) -> Result<RobustProblem, SimError> {
    let s = cfg.synthesis.velocity_scale;
    Ok(RobustProblem {
        system: waypoint_plant_with(cfg.dt, s, cfg.input_scaling.to_lti())?,
        q_sqrt: state_scaling(1.0 / s),
        r_sqrt: Mat::identity(2, 2),
        horizon: cfg.synthesis.horizon,
        feedthrough: cfg.synthesis.feedthrough,
        objective,
        model,
        task: WaypointTask {
            delta_ref: task.delta_ref,
            r_ref: task.r_ref,
            tracking_states: Some(vec![0, 2]),
        },
        search: SearchSettings {
            log_width: cfg.synthesis.search_log_width,
            objective_flatness: cfg.synthesis.search_flatness,
            ..SearchSettings::default()
        },
        solver: solver_settings(cfg),
    })
}

/// Conic solver settings of every solve.
pub fn solver_settings(cfg: &DesignSettings) -> SolverSettings {
    SolverSettings {
        max_iter: cfg.synthesis.max_iter,
        iterative_refinement: cfg.synthesis.iterative_refinement,
        ..SolverSettings::default()
    }
}

/// `||[I 0] Phi_xe||_L1`: the position rows of the perception-error response, the norm
/// Theorem 4.1 needs when the error depends on the positions only.
pub fn tracked_phi_xe_l1(problem: &RobustProblem, r: &FirResponse) -> f64 {
    problem.norms(r).phi_xe_l1
}

/// Theorem 4.1 for a response with every distance on the positions: `||[I 0] Phi_xe||_L1` and
/// `||[I 0] Phi_xw H||_L1` (Prop. 4.3), the norms the robust program constrains
/// ([`RobustProblem::certificate`], which selects the tracked rows).
pub fn position_certificate(
    problem: &RobustProblem,
    r: &FirResponse,
) -> Result<Certificate, SimError> {
    Ok(problem.certificate(r)?)
}

/// `gamma_min` of the robust program, the smallest `gamma` its two rows admit: the robust
/// crate's [`RobustProblem::gamma_min`] (one exact linear-fractional solve, the same one
/// `robust_synthesis` starts with), as `(status, value when solved)`.
pub fn gamma_min(problem: &RobustProblem) -> Result<(SynthesisStatus, Option<f64>), SimError> {
    let sol = problem.gamma_min()?;
    let v = (sol.status.has_solution() && sol.value.is_finite()).then_some(sol.value);
    Ok((sol.status, v))
}

/// `(Delta_ref, r_ref)` of the rollout reference (module docs).
pub fn task_bounds(
    circle: &dyn Reference,
    ro: &RolloutSettings,
    training: &ErrorDataset,
) -> Result<TaskBounds, SimError> {
    // The reference is periodic: one period (or the rollout length if shorter) covers every step:
    // steps c_{k+1} - c_k and distances of c_k for k = 0..=kmax.
    let kmax = ro.steps.min(circle.period());
    let waypoints: Vec<Vec<f64>> = (0..=kmax + 1).map(|k| circle.at(k).to_vec()).collect();
    let nominal = sightline_robust::fit::reference_task(&waypoints, training, kmax + 1)?;
    // Gaussian initial states (clipped to +-c per entry): the initial position lies in the box
    // [-c, c]^2, so `||r_0 - C xi_0||_inf <= max_i |r_0,i| + c`. Their random initial velocities are outside Prop. 4.3's
    // task (which starts at rest); the certificate check still counts violations.
    let a0 = if ro.initial_state_std > 0.0 {
        let c0 = circle.at(0);
        match ro.initial_state_clip {
            Some(c) => c0[0].abs().max(c0[1].abs()) + c,
            // Refused by the validation (initial_state_clip is required).
            None => f64::INFINITY,
        }
    } else {
        ro.initial_position_perturbation
    };
    Ok(TaskBounds::with_margins(
        nominal,
        ro.reference_offset,
        ro.reference_noise,
        a0,
    ))
}

/// The data of stage 2 (positions and errors from stage 1, the reference, the settings).
#[derive(Clone, Copy)]
pub struct ErrorModelInputs<'a> {
    /// Error-model settings.
    pub settings: &'a ErrorModelSettings,
    /// The synthesis settings (the radius rule solves `gamma_min`).
    pub design: &'a DesignSettings,
    /// The rollouts' nominal reference.
    pub reference: &'a dyn Reference,
    /// Rollout settings (offsets and noise of the reference: the task bounds).
    pub rollouts: &'a RolloutSettings,
    /// Training positions `C x_d`.
    pub training_positions: &'a [Position],
    /// Their errors `e_d`.
    pub training_errors: &'a [[f64; 2]],
    /// Hold-out positions.
    pub holdout_positions: &'a [Position],
    /// Their errors.
    pub holdout_errors: &'a [[f64; 2]],
    /// Far test positions of the error profile (evaluated through `oracle`).
    pub test_points: &'a [Vec<f64>],
    /// Measured `(position, error)` samples to estimate the slope from instead of evaluating
    /// `oracle` on a grid in each ball (frames recorded elsewhere cannot be rendered at new
    /// positions): the samples within `r` of each training point form its group
    /// (`estimate_slope_from_samples`). `None`: the grid through the oracle.
    pub slope_samples: Option<&'a [(Position, [f64; 2])]>,
    /// Positions of the training and hold-out frames on which the map failed (stage 1): their
    /// distance from the training data is part of the error model ([`ErrorModelStage::first_failure_distance`]).
    pub failed_positions: &'a [Position],
}

/// Runs stage 2: `oracle` is `e(pos)` through the loop's camera and map. `progress` is called
/// once per radius candidate.
pub fn build_error_model(
    inputs: &ErrorModelInputs<'_>,
    oracle: &dyn ErrorOracle,
    progress: &(dyn Fn() + Sync),
) -> Result<ErrorModelStage, SimError> {
    let t0 = std::time::Instant::now();
    let em = inputs.settings;
    let cfg = inputs.design;
    let states: Vec<Vec<f64>> = inputs
        .training_positions
        .iter()
        .map(|p| p.to_vec())
        .collect();
    let errs: Vec<Vec<f64>> = inputs.training_errors.iter().map(|e| e.to_vec()).collect();
    let all = ErrorDataset::new(&states, &errs, Norm::Inf)?;
    // R0 over every training point (at least the subset's: sound either way), raised to the
    // floor if one is set (`ErrorModelSettings::r0_floor`).
    let r0 = match em.r0_floor {
        Some(f) => all.r0().max(f),
        None => all.r0(),
    };
    let n = states.len();
    let stride = match em.max_slope_points {
        Some(k) => n.div_ceil(k).max(1),
        None => 1,
    };
    let slope_points: Vec<usize> = (0..n).step_by(stride).collect();
    let centers: Vec<Vec<f64>> = slope_points.iter().map(|&i| states[i].clone()).collect();
    // The safe set and r_ref use exactly the points whose balls are sampled (Lemma 3.1).
    let dataset = if stride == 1 {
        all
    } else {
        let sub_errs: Vec<Vec<f64>> = slope_points.iter().map(|&i| errs[i].clone()).collect();
        ErrorDataset::new(&centers, &sub_errs, Norm::Inf)?
    };
    let task = task_bounds(inputs.reference, inputs.rollouts, &dataset)?;
    let samples_index = match inputs.slope_samples {
        Some(smp) => {
            let pts: Vec<Vec<f64>> = smp.iter().map(|(p, _)| p.to_vec()).collect();
            let es: Vec<Vec<f64>> = smp.iter().map(|(_, e)| e.to_vec()).collect();
            Some(ErrorDataset::new(&pts, &es, Norm::Inf)?)
        }
        None => None,
    };
    // With a floor (`r0_floor`): the slope of the error norm above R0, i.e. the samples'
    // errors shrunk to norm `(||e|| - R0)^+` and measured from zero at the training points.
    let floored = match (em.r0_floor, &samples_index) {
        (Some(_), Some(smp)) => {
            let xs: Vec<Vec<f64>> = (0..dataset.len())
                .map(|d| dataset.state(d).to_vec())
                .collect();
            let zs: Vec<Vec<f64>> = (0..dataset.len())
                .map(|d| vec![0.0; dataset.error(d).len()])
                .collect();
            let ps: Vec<Vec<f64>> = (0..smp.len()).map(|i| smp.state(i).to_vec()).collect();
            let es: Vec<Vec<f64>> = (0..smp.len())
                .map(|i| norm_excess(smp.error(i), r0))
                .collect();
            Some((
                ErrorDataset::new(&xs, &zs, Norm::Inf)?,
                ErrorDataset::new(&ps, &es, Norm::Inf)?,
            ))
        }
        _ => None,
    };
    let slope_failures = std::sync::atomic::AtomicUsize::new(0);
    let slope_failed_at = std::sync::Mutex::new(Vec::<Position>::new());
    let slope_at = |r: f64| -> Result<SlopeEstimate, SimError> {
        if let Some((data0, samples0)) = &floored {
            return Ok(sightline_robust::fit::slope_from_neighbours(
                data0, samples0, r,
            )?);
        }
        if let Some(index) = &samples_index {
            // The samples within r of each training point form its group.
            return Ok(sightline_robust::fit::slope_from_neighbours(
                &dataset, index, r,
            )?);
        }
        if let Some(f) = em.r0_floor {
            return Err(crate::error::invalid(
                "error_model.r0_floor",
                f,
                "omit it for this map: the floor's norm slope is estimated from measured slope \
                 samples only (reproduce dashboard --map vo, recorded data)",
            ));
        }
        let scheme = SamplingScheme::Lattice {
            spacing: r / em.grid_points_per_axis as f64,
        };
        match estimate_slope(oracle, &centers, r, Norm::Inf, scheme) {
            Err(sightline_robust::RobustError::NonFiniteSample { .. }) => {
                // The map failed somewhere in a ball (no measurement, e.g. a localisation
                // failure): a cell-centre grid of the same spacing in every ball, evaluated
                // here, with the failed samples left out and counted instead of aborting.
                let (est, count, failed) = slope_without_failures(oracle, &centers, r, em)?;
                slope_failures.fetch_add(count, std::sync::atomic::Ordering::Relaxed);
                slope_failed_at
                    .lock()
                    .expect("no panic while holding the lock")
                    .extend(failed);
                Ok(est)
            }
            other => Ok(other?),
        }
    };
    // The slope the model uses at radius r: S_hat, Prop. 3.2's bound under `lipschitz`, or the
    // `assumed_slope` of a negative control.
    let slope_used = |s: &SlopeEstimate, r: f64| -> Result<f64, SimError> {
        if let Some(a) = em.assumed_slope {
            return Ok(a);
        }
        let Some(l) = em.lipschitz else {
            return Ok(s.max);
        };
        let tau = em.lipschitz_tau.unwrap_or(r / 2.0);
        let eps = match s.scheme {
            SchemeRecord::Grid { eps, .. } | SchemeRecord::Lattice { eps, .. } => eps,
            _ => {
                return Err(crate::error::invalid(
                    "error_model.lipschitz",
                    l,
                    "omit it for this map: its slope comes from measured samples, which have \
                     no cover radius for Prop. 3.2's margin",
                ))
            }
        };
        if tau > r {
            return Err(crate::error::invalid(
                "error_model.lipschitz_tau",
                tau,
                format!("at most the radius r = {r} (0 < tau <= r)"),
            ));
        }
        Ok(margin_corrected_slope(s.max, eps, tau, r, l)?)
    };
    let rule = match em.radius {
        Some(r) => RadiusRule::Given(r),
        None => RadiusRule::Auto(
            em.radius_candidates
                .iter()
                .copied()
                .filter(|r| em.max_radius.is_none_or(|m| *r <= m))
                .collect(),
        ),
    };
    let fitted = fit_radius(
        r0,
        &rule,
        &|r| {
            let s = slope_at(r)?;
            let used = slope_used(&s, r)?;
            Ok((s, used))
        },
        &|model| gamma_min(&robust_problem(cfg, model, &task, RobustObjective::L1)?),
        progress,
    )?;
    let FittedRadius {
        model,
        slope,
        candidates,
        radius_auto,
        ..
    } = fitted;
    let lipschitz = em
        .lipschitz
        .map(|l| (l, em.lipschitz_tau.unwrap_or(model.radius / 2.0)));
    let safe_set = SafeSet::new(dataset, model.slope, model.radius)?;

    // Error profile: hold-out positions (near the training data) and uniform far test points.
    let hold_states: Vec<Vec<f64>> = inputs
        .holdout_positions
        .iter()
        .map(|p| p.to_vec())
        .collect();
    let hold_errs: Vec<Vec<f64>> = inputs.holdout_errors.iter().map(|e| e.to_vec()).collect();
    let holdout = ErrorDataset::new(&hold_states, &hold_errs, Norm::Inf)?;
    let holdout_profile = safe_set.error_profile(&holdout)?;
    let mut test_failures = 0;
    let mut failed_positions: Vec<Position> = inputs.failed_positions.to_vec();
    let test_profile = if !inputs.test_points.is_empty() {
        let pts = inputs.test_points;
        let mut errs = vec![vec![0.0; 2]; pts.len()];
        use rayon::prelude::*;
        errs.par_iter_mut().zip(pts.par_iter()).for_each(|(e, x)| {
            oracle.error(x, e);
        });
        // A point where the map gave no measurement (non-finite error) is counted, not used.
        let (mut kept_x, mut kept_e) = (Vec::new(), Vec::new());
        for (x, e) in pts.iter().zip(errs) {
            if e.iter().all(|v| v.is_finite()) {
                kept_x.push(x.clone());
                kept_e.push(e);
            } else {
                test_failures += 1;
                failed_positions.push([x[0], x[1]]);
            }
        }
        if kept_x.is_empty() {
            Vec::new()
        } else {
            let test = ErrorDataset::new(&kept_x, &kept_e, Norm::Inf)?;
            safe_set.error_profile(&test)?
        }
    } else {
        Vec::new()
    };
    let all: Vec<ProfilePoint> = holdout_profile
        .iter()
        .chain(test_profile.iter())
        .copied()
        .collect();
    let bins = bin_profile(&all, em.profile_bin_width)?;
    failed_positions.extend(
        slope_failed_at
            .into_inner()
            .expect("no panic while holding the lock"),
    );
    let first_failure_distance = nearest_failure(safe_set.data(), &failed_positions)?;
    Ok(ErrorModelStage {
        model,
        safe_set,
        slope,
        task,
        candidates,
        radius_auto,
        slope_points,
        training_points: n,
        lipschitz,
        holdout_profile,
        test_profile,
        bins,
        test_failures,
        slope_failures: slope_failures.into_inner(),
        failed_positions,
        first_failure_distance,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// `min` over `failed` of the inf-norm distance to the nearest point of `training`; `None` for
/// no failures.
pub fn nearest_failure(
    training: &ErrorDataset,
    failed: &[Position],
) -> Result<Option<f64>, SimError> {
    let mut best: Option<f64> = None;
    for p in failed {
        let d = training.nearest(p)?.distance;
        best = Some(best.map_or(d, |b: f64| b.min(d)));
    }
    Ok(best)
}

/// The slope on the grid of [`estimate_slope`] (inf-norm balls, `grid_points_per_axis` points
/// per axis at cell centres) through `oracle`, leaving out the samples where the map gave no
/// measurement (non-finite error); a centre without a measurement has no ball. Returns the
/// estimate, the number of samples left out (a failed centre counts with its whole grid) and
/// the positions where the map failed (a failed centre alone: its grid is not evaluated).
fn slope_without_failures(
    oracle: &dyn ErrorOracle,
    centers: &[Vec<f64>],
    r: f64,
    em: &ErrorModelSettings,
) -> Result<(SlopeEstimate, usize, Vec<Position>), SimError> {
    use rayon::prelude::*;
    type Group = (Option<sightline_robust::LocalSamples>, usize, Vec<Position>);
    let m = em.grid_points_per_axis.max(1);
    let per: Vec<Group> = centers
        .par_iter()
        .map(|c| {
            let mut e_d = vec![0.0; 2];
            oracle.error(c, &mut e_d);
            if !e_d.iter().all(|v| v.is_finite()) {
                return (None, 1 + m * m, vec![[c[0], c[1]]]);
            }
            let (mut states, mut errors, mut failed) = (Vec::new(), Vec::new(), Vec::new());
            for i in 0..m {
                for j in 0..m {
                    let x = vec![
                        c[0] - r + (2 * i + 1) as f64 * r / m as f64,
                        c[1] - r + (2 * j + 1) as f64 * r / m as f64,
                    ];
                    let mut e = vec![0.0; 2];
                    oracle.error(&x, &mut e);
                    if e.iter().all(|v| v.is_finite()) {
                        states.push(x);
                        errors.push(e);
                    } else {
                        failed.push([x[0], x[1]]);
                    }
                }
            }
            let g = sightline_robust::LocalSamples {
                x_d: c.clone(),
                e_d,
                states,
                errors,
            };
            let n = failed.len();
            (Some(g), n, failed)
        })
        .collect();
    let count = per.iter().map(|p| p.1).sum();
    let mut at = Vec::new();
    let mut groups = Vec::new();
    for (g, _, f) in per {
        at.extend(f);
        groups.extend(g);
    }
    let est = sightline_robust::estimate_slope_from_samples(&groups, r, Norm::Inf)?;
    Ok((est, count, at))
}

/// `count` positions uniform over the box `fov_x x fov_y` (seeded by `seed`; the synthetic
/// experiment's far test points over the camera's field of view, `seeds().test_points`).
pub fn uniform_fov_points(
    [x0, x1]: [f64; 2],
    [y0, y1]: [f64; 2],
    seed: u64,
    count: usize,
) -> Vec<Vec<f64>> {
    use rand::RngExt;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| vec![rng.random_range(x0..=x1), rng.random_range(y0..=y1)])
        .collect()
}

/// `e` scaled to inf-norm `(||e||_inf - r0)^+` (zero at or below `r0`): its distance from zero
/// is the error norm's excess over `r0`.
fn norm_excess(e: &[f64], r0: f64) -> Vec<f64> {
    let n = e.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if n <= r0 || n == 0.0 {
        return vec![0.0; e.len()];
    }
    let k = (n - r0) / n;
    e.iter().map(|v| v * k).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_above_the_bound_are_counted_and_points_without_one_are_not() {
        let p = |e: f64, b: Option<f64>| ProfilePoint {
            distance_to_nearest: 0.1,
            nearest_index: 0,
            error_norm: e,
            bound: b,
        };
        let pts = [
            p(0.2, Some(0.1)),
            p(0.1, Some(0.1)),
            p(0.05, Some(0.1)),
            p(9.0, None),
            p(0.3, Some(0.29)),
        ];
        assert_eq!(points_above_bound(&pts), 2);
        assert_eq!(points_above_bound(&pts[1..4]), 0);
    }

    #[test]
    fn norm_excess_gives_the_slope_of_the_norm_above_the_floor() {
        // By hand: x_d = 0; a sample at inf-distance 0.1 with error norm 0.05 and one at 0.2
        // with 0.02. Above R0 = 0.03: slopes (0.05 - 0.03) / 0.1 = 0.2 and 0, so S = 0.2.
        let r0 = 0.03;
        let e1 = norm_excess(&[0.05, -0.01], r0);
        assert!(
            (e1[0] - 0.02).abs() < 1e-15 && (e1[1] + 0.004).abs() < 1e-15,
            "{e1:?}"
        );
        let e2 = norm_excess(&[0.02, 0.01], r0);
        assert_eq!(e2, vec![0.0, 0.0]);
        let g = sightline_robust::LocalSamples {
            x_d: vec![0.0, 0.0],
            e_d: vec![0.0, 0.0],
            states: vec![vec![0.1, 0.05], vec![-0.2, 0.0]],
            errors: vec![e1, e2],
        };
        let s = sightline_robust::estimate_slope_from_samples(&[g], 0.5, Norm::Inf).unwrap();
        assert!((s.max - 0.2).abs() < 1e-12, "{}", s.max);
    }
    use crate::config::SyntheticConfig;

    fn task(r_ref: f64, delta_ref: f64) -> TaskBounds {
        TaskBounds {
            nominal_step: delta_ref,
            nominal_distance: r_ref,
            start_distance: r_ref,
            delta_ref,
            r_ref,
        }
    }

    /// The program on the position rows does not depend on the velocity scale `s` (config docs):
    /// `gamma_min` (the exact LP of the robustness and `gamma` rows) and the nominal L1 optimum
    /// agree for `s = 1` and `s = 0.1`, while the full `||Phi_xe||_L1` of the `s = 0.1` program
    /// would differ (velocity rows count `s`-fold). Tolerance `1e-6` relative: solver tolerance
    /// `1e-9` on problems with values of order 1-10, with headroom for the different scaling.
    #[test]
    fn the_position_row_program_does_not_depend_on_the_velocity_scale() {
        let model = ErrorModel {
            slope: 0.13,
            r0: 1.6e-5,
            radius: 0.3,
        };
        let t = task(0.0652, 0.0314);
        let solve = |s: f64| {
            let mut cfg = SyntheticConfig::default();
            cfg.synthesis.horizon = 60;
            cfg.synthesis.velocity_scale = s;
            let p = robust_problem(&cfg.design_settings(), model, &t, RobustObjective::L1).unwrap();
            let (status, gm) = gamma_min(&p).unwrap();
            assert_eq!(status, SynthesisStatus::Optimal, "s = {s}");
            let nominal = sightline_robust::synthesis::nominal_l1(&p, 1e-3).unwrap();
            (gm.unwrap(), nominal.objective)
        };
        let (g1, n1) = solve(1.0);
        let (g2, n2) = solve(0.1);
        assert!((g1 - g2).abs() <= 1e-6 * g1, "gamma_min {g1} vs {g2}");
        assert!((n1 - n2).abs() <= 1e-6 * n1, "nominal L1 {n1} vs {n2}");
        // gamma_min lies between the gamma row's constant (`r_ref + R0`, all norms zero) and
        // gamma_cap (where the gamma row is implied by the robustness row).
        let cap = robust_problem(
            &SyntheticConfig::default().design_settings(),
            model,
            &t,
            RobustObjective::L1,
        )
        .unwrap()
        .gamma_cap();
        assert!(
            g1 >= t.r_ref + model.r0 && g1 <= cap,
            "gamma_min {g1}, cap {cap}"
        );
    }
}
