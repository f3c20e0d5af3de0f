//! Training, validation and hold-out trajectories of the 2D double integrator (Section 5).
//!
//! The plant is two decoupled double integrators with `dt = 0.1` (the paper's `eq:double_int`:
//! per axis `A = [[1, dt], [0, 1]]`, `B = [0; 1]`), state `x = [p1, v1, p2, v2]`, input
//! `u = [u1, u2]`:
//!
//! ```text
//! x_{k+1} = A x_k + B u_k,     C x = [p1, p2]   (positions),
//! ```
//!
//! driven by a state-feedback controller (the measurement is the true state) tracking
//! `w_k = r_k + v_k`, a periodic nominal reference plus a random perturbation:
//!
//! ```text
//! u_k = K (x_k - x_ref,k),   x_ref,k = [w_k^(1), 0, w_k^(2), 0],
//! r_k = center + radius (cos(2 pi k / period), sin(2 pi k / period)),
//! v_k ~ Uniform([-b, b]^2) i.i.d.,   b = 0.1   (so ||v_k||_inf <= 0.1).
//! ```
//!
//! **Gain convention**: `u = +K (x - x_ref)`, so `K` must make `A + B K` Schur stable. An LQR
//! gain computed for `u = -K_lqr x` is passed as `K = -K_lqr`. The gain is validated (spectral
//! radius of `A + B K` below 1), which catches a sign slip.
//!
//! Each trajectory draws its perturbations from `ChaCha8Rng::seed_from_u64(seed)` on stream
//! `index` (the trajectory's index within its split), so every trajectory is reproducible on
//! its own and parallel generation is bit-identical for any thread count.

use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{check_finite, check_nonnegative, check_positive, VisionError};

/// State dimension `n` of the 2D double integrator.
pub const STATE_DIM: usize = 4;
/// Input dimension `m`.
pub const INPUT_DIM: usize = 2;
/// Position (output) dimension `p`.
pub const POSITION_DIM: usize = 2;

/// `(A, B)` of the 2D double integrator with time step `dt`: block-diagonal, per axis
/// `A = [[1, dt], [0, 1]]`, `B = [0; 1]` (the paper's `eq:double_int`), state `[p1, v1, p2, v2]`.
/// The matrices are those of [`sightline_lti::double_integrator`] (two axes, unit input
/// scaling): one definition of the plant for the whole project.
pub fn double_integrator_2d(dt: f64) -> Result<(DMatrix<f64>, DMatrix<f64>), VisionError> {
    check_positive("double integrator dt", dt)?;
    let sys = sightline_lti::double_integrator(2, dt, sightline_lti::InputScaling::Unit).map_err(
        |_| VisionError::NotPositive {
            what: "double integrator dt",
            value: dt,
        },
    )?;
    Ok((sys.a().clone(), sys.b().clone()))
}

/// The sensing matrix `C` (2 x 4) extracting positions: `C x = [x_0, x_2]`.
pub fn position_matrix() -> DMatrix<f64> {
    let mut c = DMatrix::zeros(POSITION_DIM, STATE_DIM);
    c[(0, 0)] = 1.0;
    c[(1, 2)] = 1.0;
    c
}

/// `C x = [p1, p2]` for a state `[p1, v1, p2, v2]`.
pub fn position(x: &[f64; STATE_DIM]) -> [f64; POSITION_DIM] {
    [x[0], x[2]]
}

/// The periodic nominal reference
/// `r_k = center + radius (cos(2 pi k / period), sin(2 pi k / period))`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CircleReference {
    /// Circle centre (world units). Default `[0, 0]`.
    pub center: [f64; 2],
    /// Circle radius, `>= 0`. Default 1.
    pub radius: f64,
    /// Steps per revolution, `>= 1`. Default 100 (10 s at `dt = 0.1`).
    pub period: usize,
}

impl Default for CircleReference {
    fn default() -> Self {
        Self {
            center: [0.0, 0.0],
            radius: 1.0,
            period: 100,
        }
    }
}

impl CircleReference {
    /// Checks finiteness, `radius >= 0` and `period >= 1`.
    pub fn validate(&self) -> Result<(), VisionError> {
        check_finite("reference center x", self.center[0])?;
        check_finite("reference center y", self.center[1])?;
        check_nonnegative("reference radius", self.radius)?;
        if self.period == 0 {
            return Err(VisionError::ZeroSize {
                what: "reference period",
                value: 0,
            });
        }
        Ok(())
    }

    /// The waypoint `r_k`.
    pub fn at(&self, k: usize) -> [f64; 2] {
        // Reduce k modulo the period first so the angle stays accurate for long horizons.
        let phase = 2.0 * std::f64::consts::PI * (k % self.period) as f64 / self.period as f64;
        [
            self.center[0] + self.radius * phase.cos(),
            self.center[1] + self.radius * phase.sin(),
        ]
    }
}

/// Settings of a tracking rollout.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryConfig {
    /// Time step. Default 0.1 (the paper's value).
    pub dt: f64,
    /// Nominal reference `r`.
    pub reference: CircleReference,
    /// Bound `b` on the perturbation, `||v_k||_inf <= b`. Default 0.1 (the paper's value).
    pub perturbation_bound: f64,
    /// Number of steps `T`; a trajectory has `T + 1` states. Default 100 (one revolution).
    pub steps: usize,
    /// Initial state; `None` (default) starts at rest on the first waypoint,
    /// `x_0 = [r_0^(1), 0, r_0^(2), 0]`.
    #[serde(default)]
    pub initial_state: Option<[f64; STATE_DIM]>,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        Self {
            dt: 0.1,
            reference: CircleReference::default(),
            perturbation_bound: 0.1,
            steps: 100,
            initial_state: None,
        }
    }
}

impl TrajectoryConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), VisionError> {
        check_positive("trajectory dt", self.dt)?;
        self.reference.validate()?;
        check_nonnegative("perturbation bound", self.perturbation_bound)?;
        if let Some(x0) = &self.initial_state {
            for &v in x0 {
                check_finite("initial state", v)?;
            }
        }
        Ok(())
    }
}

/// One closed-loop rollout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// States `x_0 .. x_T` (`T + 1` entries).
    pub states: Vec<[f64; STATE_DIM]>,
    /// Inputs `u_0 .. u_{T-1}`.
    pub inputs: Vec<[f64; INPUT_DIM]>,
    /// Nominal waypoints `r_0 .. r_{T-1}`.
    pub nominal: Vec<[f64; 2]>,
    /// Tracked waypoints `w_k = r_k + v_k`, `k = 0 .. T-1`.
    pub tracked: Vec<[f64; 2]>,
}

impl Trajectory {
    /// States as a row-major `(T + 1) x 4` slice-friendly vector.
    pub fn states_flat(&self) -> Vec<f64> {
        self.states.iter().flatten().copied().collect()
    }

    /// Positions `C x_k`, `k = 0 .. T`.
    pub fn positions(&self) -> Vec<[f64; POSITION_DIM]> {
        self.states.iter().map(position).collect()
    }
}

/// A validated `2 x 4` gain with `A + B K` Schur stable, stored row-major.
#[derive(Debug, Clone, Copy)]
struct Gain([[f64; STATE_DIM]; INPUT_DIM]);

fn validate_gain(gain: &DMatrix<f64>, dt: f64) -> Result<Gain, VisionError> {
    if gain.nrows() != INPUT_DIM {
        return Err(VisionError::DimensionMismatch {
            what: "gain K rows (inputs)",
            expected: INPUT_DIM,
            got: gain.nrows(),
        });
    }
    if gain.ncols() != STATE_DIM {
        return Err(VisionError::DimensionMismatch {
            what: "gain K columns (states)",
            expected: STATE_DIM,
            got: gain.ncols(),
        });
    }
    for &v in gain.iter() {
        check_finite("gain K entry", v)?;
    }
    let (a, b) = double_integrator_2d(dt)?;
    let closed = &a + &b * gain;
    // sightline-lti's spectral radius (real Schur form); a failed iteration counts as unstable.
    let rho = sightline_lti::spectral_radius(&closed).unwrap_or(f64::INFINITY);
    if rho.is_nan() || rho >= 1.0 {
        return Err(VisionError::UnstableGain {
            spectral_radius: rho,
        });
    }
    let mut k = [[0.0; STATE_DIM]; INPUT_DIM];
    for (i, row) in k.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = gain[(i, j)];
        }
    }
    Ok(Gain(k))
}

fn rollout(config: &TrajectoryConfig, gain: &Gain, rng: &mut ChaCha8Rng) -> Trajectory {
    let t = config.steps;
    let dt = config.dt;
    let bound = config.perturbation_bound;
    let r0 = config.reference.at(0);
    let mut x = config.initial_state.unwrap_or([r0[0], 0.0, r0[1], 0.0]);
    let mut traj = Trajectory {
        states: Vec::with_capacity(t + 1),
        inputs: Vec::with_capacity(t),
        nominal: Vec::with_capacity(t),
        tracked: Vec::with_capacity(t),
    };
    traj.states.push(x);
    for k in 0..t {
        let r = config.reference.at(k);
        let v = if bound > 0.0 {
            [
                rng.random_range(-bound..=bound),
                rng.random_range(-bound..=bound),
            ]
        } else {
            [0.0, 0.0]
        };
        let w = [r[0] + v[0], r[1] + v[1]];
        let err = [x[0] - w[0], x[1], x[2] - w[1], x[3]];
        let mut u = [0.0; INPUT_DIM];
        for (ui, row) in u.iter_mut().zip(&gain.0) {
            *ui = row.iter().zip(&err).map(|(a, b)| a * b).sum();
        }
        x = [x[0] + dt * x[1], x[1] + u[0], x[2] + dt * x[3], x[3] + u[1]];
        traj.states.push(x);
        traj.inputs.push(u);
        traj.nominal.push(r);
        traj.tracked.push(w);
    }
    traj
}

/// The RNG of item `index` drawn from `seed`: `ChaCha8Rng::seed_from_u64(seed)` on stream `index`.
fn item_rng(seed: u64, index: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index as u64);
    rng
}

/// One rollout of `config` under the gain `K` (`2 x 4`, convention `u = K (x - x_ref)`), with
/// perturbations from `seed` (stream 0).
pub fn generate_trajectory(
    config: &TrajectoryConfig,
    gain: &DMatrix<f64>,
    seed: u64,
) -> Result<Trajectory, VisionError> {
    config.validate()?;
    let gain = validate_gain(gain, config.dt)?;
    Ok(rollout(config, &gain, &mut item_rng(seed, 0)))
}

/// `count` rollouts from `seed`; rollout `i` uses stream `i` (so rollout 0 equals
/// [`generate_trajectory`] with the same seed). Generated in parallel, bit-identical for any
/// thread count.
pub fn generate_trajectories(
    config: &TrajectoryConfig,
    gain: &DMatrix<f64>,
    count: usize,
    seed: u64,
) -> Result<Vec<Trajectory>, VisionError> {
    config.validate()?;
    let gain = validate_gain(gain, config.dt)?;
    Ok((0..count)
        .into_par_iter()
        .map(|i| rollout(config, &gain, &mut item_rng(seed, i)))
        .collect())
}

/// How many rollouts a split has and the seed they are drawn from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitSpec {
    /// Number of rollouts.
    pub count: usize,
    /// Seed of the split's perturbations.
    pub seed: u64,
}

/// The three data splits; their seeds must differ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitsConfig {
    /// Training rollouts (fit the perception map). Default 1 rollout, seed 1.
    pub training: SplitSpec,
    /// Validation rollouts (choose the ridge weight). Default 1 rollout, seed 2.
    pub validation: SplitSpec,
    /// Hold-out rollouts (test errors and slopes). Default 1 rollout, seed 3.
    pub holdout: SplitSpec,
}

impl Default for SplitsConfig {
    fn default() -> Self {
        Self {
            training: SplitSpec { count: 1, seed: 1 },
            validation: SplitSpec { count: 1, seed: 2 },
            holdout: SplitSpec { count: 1, seed: 3 },
        }
    }
}

impl SplitsConfig {
    /// Checks that the three seeds are pairwise different.
    pub fn validate(&self) -> Result<(), VisionError> {
        let named = [
            ("training", self.training.seed),
            ("validation", self.validation.seed),
            ("holdout", self.holdout.seed),
        ];
        for i in 0..named.len() {
            for j in i + 1..named.len() {
                if named[i].1 == named[j].1 {
                    return Err(VisionError::DuplicateSeed {
                        first: named[i].0,
                        second: named[j].0,
                        seed: named[i].1,
                    });
                }
            }
        }
        Ok(())
    }
}

/// Training, validation and hold-out rollouts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectorySplits {
    /// Training rollouts.
    pub training: Vec<Trajectory>,
    /// Validation rollouts.
    pub validation: Vec<Trajectory>,
    /// Hold-out rollouts.
    pub holdout: Vec<Trajectory>,
}

/// Generates the three splits, each by [`generate_trajectories`] from its own seed.
pub fn generate_splits(
    config: &TrajectoryConfig,
    gain: &DMatrix<f64>,
    splits: &SplitsConfig,
) -> Result<TrajectorySplits, VisionError> {
    splits.validate()?;
    let gen = |s: &SplitSpec| generate_trajectories(config, gain, s.count, s.seed);
    Ok(TrajectorySplits {
        training: gen(&splits.training)?,
        validation: gen(&splits.validation)?,
        holdout: gen(&splits.holdout)?,
    })
}

fn check_ball<const D: usize>(center: &[f64; D], radius: f64) -> Result<(), VisionError> {
    for &c in center {
        check_finite("ball center", c)?;
    }
    check_nonnegative("ball radius", radius)
}

fn sample_ball<const D: usize>(
    center: &[f64; D],
    radius: f64,
    n: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<[f64; D]> {
    (0..n)
        .map(|_| {
            let mut x = *center;
            if radius > 0.0 {
                for xi in x.iter_mut() {
                    *xi += rng.random_range(-radius..=radius);
                }
            }
            x
        })
        .collect()
}

/// `n` points uniform in the inf-norm ball `{x : ||x - center||_inf <= radius}` (each coordinate
/// independently uniform on `[c_i - radius, c_i + radius]`), for the slope estimate of
/// Proposition 3.2 (the set `S_{x_d}` sampled densely from `B_r(x_d)`). Seeded by `seed`,
/// stream 0.
pub fn dense_samples_in_ball<const D: usize>(
    center: &[f64; D],
    radius: f64,
    n: usize,
    seed: u64,
) -> Result<Vec<[f64; D]>, VisionError> {
    check_ball(center, radius)?;
    Ok(sample_ball(center, radius, n, &mut item_rng(seed, 0)))
}

/// [`dense_samples_in_ball`] around every centre: entry `i` holds `n` samples around
/// `centers[i]`, drawn from `seed` on stream `i` (so entry 0 equals `dense_samples_in_ball` with
/// the same seed). Parallel, bit-identical for any thread count.
pub fn dense_samples_around<const D: usize>(
    centers: &[[f64; D]],
    radius: f64,
    n: usize,
    seed: u64,
) -> Result<Vec<Vec<[f64; D]>>, VisionError> {
    for c in centers {
        check_ball(c, radius)?;
    }
    Ok(centers
        .par_iter()
        .enumerate()
        .map(|(i, c)| sample_ball(c, radius, n, &mut item_rng(seed, i)))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deadbeat gain, by hand: per axis, for K = [k1, k2] the characteristic polynomial of
    /// A + B K = [[1, dt], [k1, 1 + k2]] is z^2 - (2 + k2) z + (1 + k2 - k1 dt). Deadbeat (z^2)
    /// requires k2 = -2 and 1 - 2 - k1 dt = 0, i.e. k1 = -1/dt.
    fn deadbeat(dt: f64) -> DMatrix<f64> {
        let mut k = DMatrix::zeros(2, 4);
        k[(0, 0)] = -1.0 / dt;
        k[(0, 1)] = -2.0;
        k[(1, 2)] = -1.0 / dt;
        k[(1, 3)] = -2.0;
        k
    }

    #[test]
    fn deadbeat_gain_is_nilpotent() {
        // Independent check of the hand-computed gain: (A + B K)^2 = 0 per axis.
        let (a, b) = double_integrator_2d(0.1).unwrap();
        let m = &a + &b * deadbeat(0.1);
        let m2 = &m * &m;
        // Entries of size 1/dt = 10 multiplied in f64: exact zero up to a few ulps of 10.
        assert!(m2.abs().max() < 1e-13, "{m2}");
    }

    #[test]
    fn dynamics_and_deadbeat_tracking() {
        // With no perturbation and a constant reference (radius 0), a deadbeat controller
        // reaches the reference state exactly after 2 steps per axis, whatever x_0.
        let config = TrajectoryConfig {
            reference: CircleReference {
                center: [0.3, -0.7],
                radius: 0.0,
                period: 10,
            },
            perturbation_bound: 0.0,
            steps: 6,
            initial_state: Some([1.0, 0.5, -2.0, 0.25]),
            ..TrajectoryConfig::default()
        };
        let traj = generate_trajectory(&config, &deadbeat(0.1), 0).unwrap();
        assert_eq!(traj.states.len(), 7);
        for x in &traj.states[2..] {
            // Rounding in a few steps with gains of size 10: 1e-12.
            assert!((x[0] - 0.3).abs() < 1e-12 && x[1].abs() < 1e-12);
            assert!((x[2] + 0.7).abs() < 1e-12 && x[3].abs() < 1e-12);
        }
        // One step by hand: u = K (x - [w1, 0, w2, 0]); x+ = [p + dt v, v + u, ...].
        let x0 = traj.states[0];
        let u0 = [
            -(x0[0] - 0.3) / 0.1 - 2.0 * x0[1],
            -(x0[2] + 0.7) / 0.1 - 2.0 * x0[3],
        ];
        let want = [
            x0[0] + 0.1 * x0[1],
            x0[1] + u0[0],
            x0[2] + 0.1 * x0[3],
            x0[3] + u0[1],
        ];
        for (g, w) in traj.states[1].iter().zip(want) {
            assert!((g - w).abs() < 1e-12);
        }
    }

    #[test]
    fn perturbations_are_bounded_and_reference_is_the_circle() {
        let config = TrajectoryConfig {
            steps: 250,
            ..TrajectoryConfig::default()
        };
        let traj = generate_trajectory(&config, &deadbeat(0.1), 42).unwrap();
        let mut max_v: f64 = 0.0;
        for (k, (r, w)) in traj.nominal.iter().zip(&traj.tracked).enumerate() {
            let angle = 2.0 * std::f64::consts::PI * k as f64 / 100.0;
            assert!((r[0] - angle.cos()).abs() < 1e-12 && (r[1] - angle.sin()).abs() < 1e-12);
            let v = (w[0] - r[0]).abs().max((w[1] - r[1]).abs());
            // w - r recovers v up to one rounding of the sum (|w| <= 1.1).
            assert!(v <= 0.1 + 1e-15);
            max_v = max_v.max(v);
        }
        // 500 uniform draws on [-0.1, 0.1]: P(all |v| < 0.09) = 0.9^500 ~ 1e-23.
        assert!(max_v > 0.09);
        // Deadbeat tracks w with a 2-step delay: by hand, v_{k+1} = -v_k - (p_k - w_k) / dt, so
        // p_{k+2} = p_k + dt v_k + dt v_{k+1} = w_k, whatever w_{k+1}.
        for k in 0..248 {
            let x = traj.states[k + 2];
            let w = traj.tracked[k];
            assert!(
                (x[0] - w[0]).abs() < 1e-11 && (x[2] - w[1]).abs() < 1e-11,
                "k = {k}"
            );
        }
    }

    #[test]
    fn seeds_streams_and_splits() {
        let config = TrajectoryConfig::default();
        let k = deadbeat(0.1);
        let a = generate_trajectory(&config, &k, 5).unwrap();
        let b = generate_trajectory(&config, &k, 5).unwrap();
        let c = generate_trajectory(&config, &k, 6).unwrap();
        assert_eq!(a, b);
        assert_ne!(a.tracked, c.tracked);
        let many = generate_trajectories(&config, &k, 3, 5).unwrap();
        assert_eq!(many[0], a);
        assert_ne!(many[1].tracked, many[0].tracked);
        // Thread-count independence: a single-threaded pool gives the same result.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let single = pool.install(|| generate_trajectories(&config, &k, 3, 5).unwrap());
        assert_eq!(single, many);
        let splits = SplitsConfig::default();
        let s = generate_splits(&config, &k, &splits).unwrap();
        assert_eq!(s.training[0], generate_trajectory(&config, &k, 1).unwrap());
        assert_ne!(s.training[0].tracked, s.holdout[0].tracked);
        let dup = SplitsConfig {
            holdout: SplitSpec { count: 1, seed: 1 },
            ..splits
        };
        assert!(matches!(
            generate_splits(&config, &k, &dup),
            Err(VisionError::DuplicateSeed {
                first: "training",
                second: "holdout",
                seed: 1
            })
        ));
    }

    #[test]
    fn gain_validation() {
        let config = TrajectoryConfig::default();
        // Sign slip: -K_deadbeat makes A + B K unstable.
        assert!(matches!(
            generate_trajectory(&config, &(-deadbeat(0.1)), 0),
            Err(VisionError::UnstableGain { .. })
        ));
        assert!(matches!(
            generate_trajectory(&config, &DMatrix::zeros(2, 4), 0),
            Err(VisionError::UnstableGain { .. })
        ));
        assert!(matches!(
            generate_trajectory(&config, &DMatrix::zeros(4, 2), 0),
            Err(VisionError::DimensionMismatch { .. })
        ));
        // A mild stable gain: per axis char. poly z^2 - (2 + k2) z + (1 + k2 - k1 dt) with
        // k1 = -1, k2 = -0.5: z^2 - 1.5 z + 0.6, roots 0.75 +- 0.19i, |z| = sqrt(0.6) < 1.
        let mut k = DMatrix::zeros(2, 4);
        k[(0, 0)] = -1.0;
        k[(0, 1)] = -0.5;
        k[(1, 2)] = -1.0;
        k[(1, 3)] = -0.5;
        assert!(generate_trajectory(&config, &k, 0).is_ok());
        let bad = TrajectoryConfig { dt: 0.0, ..config };
        assert!(generate_trajectory(&bad, &k, 0).is_err());
        let bad = TrajectoryConfig {
            reference: CircleReference {
                period: 0,
                ..CircleReference::default()
            },
            ..config
        };
        assert!(generate_trajectory(&bad, &k, 0).is_err());
    }

    #[test]
    fn ball_samples() {
        let center = [1.0, -2.0, 0.5, 0.0];
        let pts = dense_samples_in_ball(&center, 0.2, 2000, 9).unwrap();
        assert_eq!(pts.len(), 2000);
        let mut max_dev = [0.0f64; 4];
        for p in &pts {
            for i in 0..4 {
                let d = (p[i] - center[i]).abs();
                // c + U[-r, r] rounds once: within r + 1 ulp of |c| <= 2.
                assert!(d <= 0.2 + 1e-15);
                max_dev[i] = max_dev[i].max(d);
            }
        }
        // Each coordinate fills the ball: P(max |d| < 0.19 over 2000 draws) = 0.95^2000 ~ 0.
        assert!(max_dev.iter().all(|&d| d > 0.19));
        // Mean of each coordinate: standard error r / sqrt(3 * 2000) ~ 2.6e-3; allow 5 s.e.
        for i in 0..4 {
            let mean = pts.iter().map(|p| p[i]).sum::<f64>() / 2000.0;
            assert!((mean - center[i]).abs() < 0.013);
        }
        let again = dense_samples_in_ball(&center, 0.2, 2000, 9).unwrap();
        assert_eq!(pts, again);
        let around = dense_samples_around(&[center, [0.0; 4]], 0.2, 2000, 9).unwrap();
        assert_eq!(around[0], pts);
        assert_ne!(around[1][0], around[0][0]);
        assert_eq!(
            dense_samples_in_ball(&center, 0.0, 3, 1).unwrap(),
            vec![center; 3]
        );
        assert!(dense_samples_in_ball(&center, -1.0, 3, 1).is_err());
        assert!(dense_samples_in_ball(&[f64::NAN], 1.0, 3, 1).is_err());
    }
}
