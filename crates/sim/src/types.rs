//! The plain types of the pipeline ([`crate::pipeline`] runs them): the plant's state, the
//! waypoint [`Reference`], a perception map's answer ([`Measurement`], [`PerceptionFailure`],
//! [`FailurePolicy`]), the [`Camera`] and [`PerceptionMap`] traits, the data of stage 1
//! ([`Trained`]) and the [`StateErrorOracle`] the error model measures slopes through. They
//! import nothing from the stages, so every stage can use them.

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
    /// Positions of the training and hold-out images on which the map failed (the error model
    /// measures their distance from the training data: a certificate holds only if no failure
    /// was observed within its state bound).
    pub failed_positions: Vec<Position>,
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
    measure_errors_recording(camera, map, states, noise_seed, failures, &mut Vec::new())
}

/// [`measure_errors`], also appending the position of every state where the map failed to
/// `failed` (in the order of `states`).
pub fn measure_errors_recording<C: Camera, M: PerceptionMap<C::Image>>(
    camera: &C,
    map: &M,
    states: &[State],
    noise_seed: u64,
    failures: &mut FailureCounts,
    failed: &mut Vec<Position>,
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
            Err(f) => {
                *failures.entry(f.key().to_string()).or_insert(0) += 1;
                failed.push(position_of(x));
            }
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
