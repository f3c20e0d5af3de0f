//! Stage 4: closed-loop rollouts from pixels.
//!
//! Rollout `i` of a controller, `k = 0 .. steps-1`, for any [`Camera`] `q` and
//! [`PerceptionMap`] `p`:
//!
//! ```text
//! r_k   = c_k + o + n_k                       (reference, per-rollout offset, per-step noise)
//! y_k   = p(q(xi_k))                          (image of the TRUE state, through the map)
//! u_k   = K(y_0 - r_0, ..., y_k - r_k)        (the controller sees y - r: tracking-error form)
//! xi_{k+1} = A xi_k + B u_k                   (the true double integrator)
//! ```
//!
//! with `xi_0 = [r_0 + d, 0]` (at rest), `xi_0 = x_plan(0) + [d_1, 0, d_2, 0]` for a
//! two-degree-of-freedom controller (which adds its feedforward `u_ff(k)`), or, with `rollouts.initial_state_std = s > 0`,
//! `xi_0 = clip(x0 + s N(0, I_4), +-c)` (velocities included; `x0 = training.initial_state` or at
//! rest on `r_0`). `B` is `[0; 1]` or `[0; dt]` per axis (`training.input_scaling`).
//! Recorded per step: the tracking error `||C xi_k - r_k||` and the perception error
//! `||y_k - C xi_k||` (inf-norm, or Euclidean with `rollouts.tracking_norm`), the inf-norm distance of
//! `C xi_k` to the nearest training position, and whether `C xi_k` is in the safe set
//! `X_gamma` (Lemma 3.1) for the `gamma` the controller is checked against.
//!
//! **Leaving the view.** When `xi_k` is outside what the camera is meant to see
//! ([`Camera::in_view`]; the synthetic camera: its field of view, where the blob leaves the image,
//! still the true image of that position: mostly black), the map's output is meaningless, and
//! the step is flagged (`left_view_at` is the first such step). The rollout
//! keeps going by default (`stop_on_left_view = false`); it stops when that option is set, or when
//! the state is no longer finite or exceeds `1e6` in magnitude (`stopped_at`). After a stop the
//! recorded series hold their last value (so time-wise quantiles stay defined).
//!
//! **Perception failures.** When the map returns [`Measurement::Failed`], the step is counted
//! (`perception_failures`, `first_failure_at`, `failure_reasons` by kind) and
//! [`FailurePolicy`] decides: hold the last estimate (before the first success: `r_k`, so the
//! controller sees zero tracking error), or stop. The recorded perception error of a held step
//! is that of the value the controller was fed.
//!
//! **Randomness.** Rollout `i` draws `d`, `o` and `n_k` from `ChaCha8Rng::seed_from_u64(seed)` on
//! stream `i`, and pixel noise (if any) from a second generator on stream `i`: every controller
//! sees the same perturbations in rollout `i`, and results do not depend on the thread count.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sightline_robust::SafeSet;

use crate::config::{RolloutSettings, TrackingNorm};
use crate::controllers::LoopController;
use crate::error::SimError;
use crate::types::{Camera, FailureCounts, FailurePolicy, Measurement, PerceptionMap, Reference};

/// Magnitude beyond which a state counts as diverged and the rollout stops.
pub const DIVERGED: f64 = 1e6;

/// Everything a rollout needs besides the controller.
pub struct RolloutSetup<'a, C, M> {
    /// Camera.
    pub camera: &'a C,
    /// Perception map.
    pub map: &'a M,
    /// Safe set (training positions, `S`, `r`).
    pub safe_set: &'a SafeSet,
    /// Nominal reference.
    pub reference: &'a dyn Reference,
    /// Velocity gain of the input (`1` for `B = [0; 1]`, `dt` for `B = [0; dt]`).
    pub input_gain: f64,
    /// Centre `x0` of Gaussian initial states (`None`: at rest on `r_0`).
    pub initial_state: Option<[f64; 4]>,
    /// Rollout settings.
    pub settings: &'a RolloutSettings,
    /// Time step.
    pub dt: f64,
    /// Seed of the perturbations (stream = rollout index).
    pub seed: u64,
    /// Seed of the pixel noise (stream = rollout index).
    pub noise_seed: u64,
}

/// One rollout's record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RolloutTrace {
    /// Rollout index.
    pub index: usize,
    /// `||C xi_k - r_k||_inf`, `k = 0 .. steps-1`.
    pub tracking: Vec<f64>,
    /// `||p(z_k) - C xi_k||_inf`.
    pub perception: Vec<f64>,
    /// Distance of `C xi_k` to the nearest training position.
    pub distance: Vec<f64>,
    /// `C xi_k in X_gamma` (empty when no `gamma` is checked).
    pub in_safe_set: Vec<bool>,
    /// First step whose position is outside the field of view.
    pub left_view_at: Option<usize>,
    /// Step at which the rollout stopped (see the module docs).
    pub stopped_at: Option<usize>,
    /// Realised `max ||w_k||_inf` including `w_{-1} = r_0 - xi_0` (positions).
    pub max_reference_step: f64,
    /// Realised `max_k dist(r_k)` including `r_{-1} = C xi_0`.
    pub max_reference_distance: f64,
    /// Steps at which the map gave no measurement (module docs).
    #[serde(default)]
    pub perception_failures: usize,
    /// First such step.
    #[serde(default)]
    pub first_failure_at: Option<usize>,
    /// Failures by kind ([`crate::types::PerceptionFailure::key`]).
    #[serde(default)]
    pub failure_reasons: FailureCounts,
}

impl RolloutTrace {
    /// `max_k ||C xi_k - r_k||_inf`.
    pub fn worst_tracking(&self) -> f64 {
        self.tracking.iter().copied().fold(0.0, f64::max)
    }
    /// `max_k ||e_k||_inf`.
    pub fn worst_perception(&self) -> f64 {
        self.perception.iter().copied().fold(0.0, f64::max)
    }
    /// `max_k dist(C xi_k)`.
    pub fn worst_distance(&self) -> f64 {
        self.distance.iter().copied().fold(0.0, f64::max)
    }
    /// Whether some step is outside `X_gamma`.
    pub fn left_safe_set(&self) -> bool {
        self.in_safe_set.iter().any(|&b| !b)
    }
}

fn inf_dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).abs().max((a[1] - b[1]).abs())
}

fn err_norm(norm: TrackingNorm, a: [f64; 2], b: [f64; 2]) -> f64 {
    match norm {
        TrackingNorm::Inf => inf_dist(a, b),
        TrackingNorm::Euclidean => (a[0] - b[0]).hypot(a[1] - b[1]),
    }
}

fn item_rng(seed: u64, index: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index as u64);
    rng
}

fn uniform2(rng: &mut ChaCha8Rng, a: f64) -> [f64; 2] {
    if a > 0.0 {
        [rng.random_range(-a..=a), rng.random_range(-a..=a)]
    } else {
        [0.0, 0.0]
    }
}

/// Runs rollout `index` of `controller` (a fresh copy with zero state). `gamma`: the level of
/// the safe set checked at every step (`None`: not checked).
pub fn run_rollout<C: Camera, M: PerceptionMap<C::Image>>(
    setup: &RolloutSetup<'_, C, M>,
    controller: &LoopController,
    gamma: Option<f64>,
    index: usize,
) -> Result<RolloutTrace, SimError> {
    let s = setup.settings;
    let steps = s.steps;
    let mut ctrl = controller.clone();
    ctrl.reset();
    let mut image = setup.camera.blank_image();
    let mut scratch = setup.map.scratch();
    let noisy = setup.camera.is_noisy();
    let mut rng = item_rng(setup.seed, index);
    let mut noise_rng = item_rng(setup.noise_seed, index);
    let d = uniform2(&mut rng, s.initial_position_perturbation);
    let o = uniform2(&mut rng, s.reference_offset);
    let data = setup.safe_set.data();
    let mut tr = RolloutTrace {
        index,
        tracking: Vec::with_capacity(steps),
        perception: Vec::with_capacity(steps),
        distance: Vec::with_capacity(steps),
        in_safe_set: Vec::with_capacity(if gamma.is_some() { steps } else { 0 }),
        left_view_at: None,
        stopped_at: None,
        max_reference_step: 0.0,
        max_reference_distance: 0.0,
        perception_failures: 0,
        first_failure_at: None,
        failure_reasons: FailureCounts::new(),
    };
    let c0 = setup.reference.at(0);
    let n0 = uniform2(&mut rng, s.reference_noise);
    let mut r = [c0[0] + o[0] + n0[0], c0[1] + o[1] + n0[1]];
    let mut x = if let Some(x0) = controller.plan_start() {
        // Two degrees of freedom: from the plan's start, position perturbed (velocity exact).
        [x0[0] + d[0], x0[1], x0[2] + d[1], x0[3]]
    } else if s.initial_state_std > 0.0 {
        let x0 = setup.initial_state.unwrap_or([c0[0], 0.0, c0[1], 0.0]);
        let clip = s.initial_state_clip.unwrap_or(f64::INFINITY);
        x0.map(|v| {
            let z: f64 = StandardNormal.sample(&mut rng);
            (v + s.initial_state_std * z).clamp(-clip, clip)
        })
    } else {
        [r[0] + d[0], 0.0, r[1] + d[1], 0.0]
    };
    let p0 = [x[0], x[2]];
    tr.max_reference_step = inf_dist(r, p0);
    tr.max_reference_distance = data.nearest(&p0)?.distance;
    let mut u = [0.0f64; 2];
    let mut last: Option<[f64; 2]> = None;
    for k in 0..steps {
        let pos = [x[0], x[2]];
        if !(pos[0].is_finite() && pos[1].is_finite()) || pos[0].abs().max(pos[1].abs()) > DIVERGED
        {
            tr.stopped_at = Some(k);
            break;
        }
        let outside = !setup.camera.in_view(&x);
        if outside && tr.left_view_at.is_none() {
            tr.left_view_at = Some(k);
            if s.stop_on_left_view {
                tr.stopped_at = Some(k);
                break;
            }
        }
        tr.max_reference_distance = tr.max_reference_distance.max(data.nearest(&r)?.distance);
        let nrng: Option<&mut dyn rand::Rng> = if noisy { Some(&mut noise_rng) } else { None };
        setup.camera.capture(&x, nrng, &mut image)?;
        let y = match setup.map.perceive(&image, &mut scratch)? {
            Measurement::Estimate(y) => {
                last = Some(y);
                y
            }
            Measurement::Failed(f) => {
                tr.perception_failures += 1;
                tr.first_failure_at.get_or_insert(k);
                *tr.failure_reasons.entry(f.key().to_string()).or_insert(0) += 1;
                if s.failure_policy == FailurePolicy::Stop {
                    tr.stopped_at = Some(k);
                    break;
                }
                last.unwrap_or(r)
            }
        };
        tr.tracking.push(err_norm(s.tracking_norm, pos, r));
        tr.perception.push(err_norm(s.tracking_norm, y, pos));
        tr.distance.push(data.nearest(&pos)?.distance);
        if let Some(g) = gamma {
            tr.in_safe_set.push(setup.safe_set.contains(&pos, g)?);
        }
        ctrl.step(&[y[0] - r[0], y[1] - r[1]], &mut u);
        x = [
            x[0] + setup.dt * x[1],
            x[1] + setup.input_gain * u[0],
            x[2] + setup.dt * x[3],
            x[3] + setup.input_gain * u[1],
        ];
        let c = setup.reference.at(k + 1);
        let nk = uniform2(&mut rng, s.reference_noise);
        let r_next = [c[0] + o[0] + nk[0], c[1] + o[1] + nk[1]];
        tr.max_reference_step = tr.max_reference_step.max(inf_dist(r_next, r));
        r = r_next;
    }
    // Hold the last value after a stop so every series has `steps` entries.
    if tr.stopped_at.is_some() {
        for v in [&mut tr.tracking, &mut tr.perception, &mut tr.distance] {
            let last = v.last().copied().unwrap_or(f64::NAN);
            v.resize(steps, last);
        }
        if gamma.is_some() {
            tr.in_safe_set.resize(steps, false);
        }
    }
    Ok(tr)
}

/// All rollouts of one controller, in parallel on the current rayon pool, in index order.
pub fn run_rollouts<C: Camera, M: PerceptionMap<C::Image>>(
    setup: &RolloutSetup<'_, C, M>,
    controller: &LoopController,
    gamma: Option<f64>,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<RolloutTrace>, SimError> {
    (0..setup.settings.count)
        .into_par_iter()
        .map(|i| {
            let t = run_rollout(setup, controller, gamma, i);
            progress();
            t
        })
        .collect()
}
