//! Proposition 3.2: estimating the local slope bound `S` of the perception error.
//!
//! For each training point `x_d` the slope of `e(x) = p(q(x)) - C x` is estimated from points
//! `x_i` of the ball `B_r(x_d)`:
//!
//! ```text
//! s(x, x') = ||e(x) - e(x')|| / ||x - x'||,    S_hat_{x_d} = max_i s(x_i, x_d),
//! S_hat = max_{x_d} S_hat_{x_d}.
//! ```
//!
//! Points at distance `<= 1e-12 r` from `x_d` are skipped (no division by zero). If `e` is
//! `L`-Lipschitz on `B_r(x_d)`, the true maximal slope `S_{x_d}` is attained at distance
//! `>= tau` from `x_d` (`0 < tau <= r`), and the points form an `eps`-cover of the ball, then
//!
//! ```text
//! S_{x_d} <= S_hat_{x_d} (1 + eps/tau) + L eps / tau.                       (Prop. 3.2)
//! ```
//!
//! Sampling schemes ([`SamplingScheme`]):
//! * **Grid** with cover radius `eps`: a cube grid of `m` points per axis at the cell centres
//!   `x_d - r + (2k + 1) r/m`, `k = 0..m`, so `m^n` points per training point. In the infinity
//!   norm the ball *is* the cube and `m = ceil(r/eps)` gives an `eps`-cover (the paper's footnote,
//!   `(r/eps)^d` points). In the 2-norm, `m = ceil(r sqrt(n)/eps)` and grid points outside the
//!   ball are projected onto it (a Euclidean projection, non-expansive, so the cover radius stays
//!   `<= eps`). In the 1-norm, `m = ceil(2 r n/eps)` and outside points are scaled radially onto
//!   the sphere (which at most doubles the cover radius `eps/2`). [`grid_points_per_ball`] gives
//!   the count.
//! * **Uniform**: `N` points drawn uniformly from `B_r(x_d)` in the chosen norm, from a ChaCha8
//!   stream seeded by `(seed, training index)`, so results do not depend on the thread count.
//!   No cover radius, so no Prop. 3.2 margin applies.
//! * **Lattice** (infinity norm only) with spacing `h`: one lattice `h Z^n` shared by every
//!   ball; ball `B_r(x_d)` uses the lattice points inside it, so nearby training points share
//!   their samples and `e` is evaluated once per lattice point (the union of the balls, not
//!   their sum: with a thousand overlapping balls along a trajectory, tens of times fewer
//!   evaluations than the per-ball grid). Cover radius: for `x` in the ball, each coordinate
//!   `x_j` lies in `[c_j - r, c_j + r]`, whose lattice points are `h` apart and (for `h <= 2r`)
//!   reach within `h` of either end, so some lattice point of the ball is within `h` of `x` in the
//!   infinity norm: an `eps`-cover with `eps = h` (the grid scheme's `m = r/eps` points per axis
//!   correspond to `h = r/m`, four times as many points per ball at the same `eps`).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sightline_lti::Mat;

use crate::error::{check_nonneg, check_pos, RobustError};
use crate::norm::Norm;

/// Distances `<= MIN_REL_DISTANCE * r` from the centre are skipped.
pub const MIN_REL_DISTANCE: f64 = 1e-12;

/// Largest number of grid points per training point accepted by the grid scheme.
pub const MAX_GRID_POINTS: u128 = 50_000_000;

/// The generative model `z = q(x)` (e.g. a camera rendering the state).
pub trait GenerativeModel: Sync {
    /// The observation type (an image, a feature vector, ...).
    type Observation;
    /// `q(x)`.
    fn observe(&self, x: &[f64]) -> Self::Observation;
}

/// A perception map `y = p(z)` estimating `C x` from an observation.
pub trait PerceptionMap<Z>: Sync {
    /// Output dimension `p`.
    fn output_dim(&self) -> usize;
    /// Write `p(z)` into `y` (of length [`PerceptionMap::output_dim`]).
    fn predict(&self, z: &Z, y: &mut [f64]);
}

/// Anything that evaluates a perception error `e(x) in R^p` at a state `x in R^n`.
pub trait ErrorOracle: Sync {
    /// State dimension `n`.
    fn state_dim(&self) -> usize;
    /// Error dimension `p`.
    fn error_dim(&self) -> usize;
    /// Write `e(x)` into `e` (length [`ErrorOracle::error_dim`]).
    fn error(&self, x: &[f64], e: &mut [f64]);
}

/// The perception error `e(x) = p(q(x)) - C x` of a perception map on a generative model.
pub struct PerceptionError<'a, G, P> {
    model: &'a G,
    map: &'a P,
    c: Mat,
}

impl<'a, G, P> PerceptionError<'a, G, P>
where
    G: GenerativeModel,
    P: PerceptionMap<G::Observation>,
{
    /// Compose `q`, `p` and the output matrix `C` (`p x n`, with `p = map.output_dim()`).
    pub fn new(model: &'a G, map: &'a P, c: Mat) -> Result<Self, RobustError> {
        if c.nrows() != map.output_dim() {
            return Err(RobustError::DimensionMismatch {
                what: "rows of C (= perception output dimension)",
                expected: map.output_dim(),
                got: c.nrows(),
            });
        }
        if c.ncols() == 0 {
            return Err(RobustError::Empty {
                what: "output matrix C",
                fix: "C must have n >= 1 columns",
            });
        }
        if let Some((i, j, v)) = sightline_lti::matrix::first_non_finite(&c) {
            return Err(RobustError::NonFiniteSample {
                what: "output matrix C row",
                index: i,
                component: j,
                value: v,
            });
        }
        Ok(PerceptionError { model, map, c })
    }
}

impl<G, P> ErrorOracle for PerceptionError<'_, G, P>
where
    G: GenerativeModel,
    P: PerceptionMap<G::Observation>,
{
    fn state_dim(&self) -> usize {
        self.c.ncols()
    }
    fn error_dim(&self) -> usize {
        self.c.nrows()
    }
    fn error(&self, x: &[f64], e: &mut [f64]) {
        let z = self.model.observe(x);
        self.map.predict(&z, e);
        for (i, ei) in e.iter_mut().enumerate() {
            let cx: f64 = (0..self.c.ncols()).map(|j| self.c[(i, j)] * x[j]).sum();
            *ei -= cx;
        }
    }
}

/// How the points of each ball `B_r(x_d)` are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SamplingScheme {
    /// A grid that is an `eps`-cover of the ball (see the module docs).
    Grid {
        /// Cover radius `eps > 0`.
        eps: f64,
    },
    /// The shared lattice `spacing * Z^n` (infinity norm only; see the module docs): an
    /// `eps`-cover of every ball with `eps = spacing`.
    Lattice {
        /// Lattice spacing `h > 0` (`h <= 2 r`).
        spacing: f64,
    },
    /// `samples_per_point` uniform samples per ball.
    Uniform {
        /// Number of samples per training point (`>= 1`).
        samples_per_point: usize,
        /// Base seed; training point `i` uses a stream derived from `(seed, i)`.
        seed: u64,
    },
}

/// How an estimate was obtained (recorded in [`SlopeEstimate`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum SchemeRecord {
    /// Grid scheme.
    Grid {
        /// Cover radius `eps`.
        eps: f64,
        /// Grid points per axis `m`.
        points_per_axis: usize,
    },
    /// Shared lattice scheme.
    Lattice {
        /// Lattice spacing `h`.
        spacing: f64,
        /// Cover radius `eps = h`.
        eps: f64,
        /// Distinct lattice points evaluated (over all balls).
        evaluations: usize,
    },
    /// Uniform random scheme.
    Uniform,
    /// User-supplied samples ([`estimate_slope_from_samples`]).
    Given,
}

/// The slope estimate and its per-training-point distribution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlopeEstimate {
    /// `S_hat_{x_d}` for each training point, in training order (0 when no usable sample).
    pub per_point: Vec<f64>,
    /// `S_hat = max_d S_hat_{x_d}`.
    pub max: f64,
    /// Index of the first training point attaining `max`.
    pub argmax: usize,
    /// Median of `per_point` (nearest-rank: the `ceil(q N)`-th smallest value, `q = 0.5`).
    pub median: f64,
    /// 90% quantile of `per_point` (nearest rank).
    pub q90: f64,
    /// 99% quantile of `per_point` (nearest rank).
    pub q99: f64,
    /// Samples used (inside the ball, not coincident with the centre) per training point.
    pub samples_per_point: Vec<usize>,
    /// Samples skipped because they are within `1e-12 r` of the centre.
    pub skipped_coincident: usize,
    /// User samples skipped because they lie outside `B_r(x_d)` (always 0 for generated points).
    pub skipped_outside: usize,
    /// The ball radius `r`.
    pub radius: f64,
    /// The norm of distances and errors.
    pub norm: Norm,
    /// The scheme used.
    pub scheme: SchemeRecord,
    /// The base seed of the uniform scheme.
    pub seed: Option<u64>,
}

impl SlopeEstimate {
    /// The Prop. 3.2 bound `max * (1 + eps/tau) + L eps / tau` with the grid's cover radius `eps`.
    /// Errors for non-grid schemes (no cover radius), `lipschitz < 0` or `tau` outside `(0, r]`.
    pub fn corrected(&self, lipschitz: f64, tau: f64) -> Result<f64, RobustError> {
        match self.scheme {
            SchemeRecord::Grid { eps, .. } | SchemeRecord::Lattice { eps, .. } => {
                margin_corrected_slope(self.max, eps, tau, self.radius, lipschitz)
            }
            _ => Err(RobustError::InvalidParameter {
                name: "scheme",
                value: f64::NAN,
                expected:
                    "a grid or lattice (eps-cover) estimate; uniform or given samples have no cover radius",
            }),
        }
    }
}

/// Proposition 3.2: `S <= s_hat (1 + eps/tau) + L eps/tau`, validating `s_hat >= 0`, `eps > 0`,
/// `L >= 0` and `0 < tau <= radius`.
pub fn margin_corrected_slope(
    s_hat: f64,
    eps: f64,
    tau: f64,
    radius: f64,
    lipschitz: f64,
) -> Result<f64, RobustError> {
    let s_hat = check_nonneg("s_hat", s_hat)?;
    let eps = check_pos("eps", eps)?;
    let radius = check_pos("radius", radius)?;
    let l = check_nonneg("lipschitz", lipschitz)?;
    let tau = check_pos("tau", tau)?;
    if tau > radius {
        return Err(RobustError::InvalidParameter {
            name: "tau",
            value: tau,
            expected: "0 < tau <= radius",
        });
    }
    Ok(s_hat * (1.0 + eps / tau) + l * eps / tau)
}

/// Grid points per axis `m` for cover radius `eps` of a ball of radius `r` in `R^n`.
fn points_per_axis(norm: Norm, n: usize, r: f64, eps: f64) -> f64 {
    let scale = match norm {
        Norm::Inf => 1.0,
        Norm::Two => (n as f64).sqrt(),
        Norm::One => 2.0 * n as f64,
    };
    (r * scale / eps).ceil().max(1.0)
}

/// Number of grid points per training point, `m^n`, of the grid scheme (see the module docs);
/// `u128::MAX` when it overflows.
pub fn grid_points_per_ball(
    norm: Norm,
    n: usize,
    radius: f64,
    eps: f64,
) -> Result<u128, RobustError> {
    let r = check_pos("radius", radius)?;
    let eps = check_pos("eps", eps)?;
    let m = points_per_axis(norm, n, r, eps);
    if m >= u64::MAX as f64 {
        return Ok(u128::MAX);
    }
    Ok((m as u128).checked_pow(n as u32).unwrap_or(u128::MAX))
}

fn validate_centers(centers: &[Vec<f64>], n: usize) -> Result<(), RobustError> {
    if centers.is_empty() {
        return Err(RobustError::Empty {
            what: "training points",
            fix: "give at least one centre x_d",
        });
    }
    for (i, c) in centers.iter().enumerate() {
        if c.len() != n {
            return Err(RobustError::SampleDimension {
                what: "training state x_d",
                index: i,
                expected: n,
                got: c.len(),
            });
        }
        if let Some(k) = c.iter().position(|v| !v.is_finite()) {
            return Err(RobustError::NonFiniteSample {
                what: "training state x_d",
                index: i,
                component: k,
                value: c[k],
            });
        }
    }
    Ok(())
}

/// Per-centre accumulator: max slope and counts.
struct Acc {
    norm: Norm,
    r: f64,
    check_outside: bool,
    max: f64,
    used: usize,
    coincident: usize,
    outside: usize,
}

impl Acc {
    fn new(norm: Norm, r: f64, check_outside: bool) -> Acc {
        Acc {
            norm,
            r,
            check_outside,
            max: 0.0,
            used: 0,
            coincident: 0,
            outside: 0,
        }
    }

    fn add(&mut self, x_d: &[f64], e_d: &[f64], x: &[f64], e: &[f64]) {
        let d = self.norm.dist(x, x_d);
        if self.check_outside && d > self.r * (1.0 + 1e-12) {
            self.outside += 1;
            return;
        }
        if d <= MIN_REL_DISTANCE * self.r {
            self.coincident += 1;
            return;
        }
        let s = self.norm.dist(e, e_d) / d;
        self.used += 1;
        if s > self.max {
            self.max = s;
        }
    }
}

/// Seed of the stream of training point `i`: SplitMix64 of `(seed, i)`.
fn stream_seed(seed: u64, i: usize) -> u64 {
    let mut z = seed
        ^ (i as u64)
            .wrapping_add(1)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Fill `out` with a uniform sample of `B_r(c)` in `norm`.
fn uniform_in_ball(rng: &mut ChaCha8Rng, norm: Norm, c: &[f64], r: f64, out: &mut [f64]) {
    let n = c.len();
    match norm {
        Norm::Inf => {
            for (o, ci) in out.iter_mut().zip(c) {
                *o = ci + r * rng.random_range(-1.0..=1.0);
            }
        }
        Norm::Two => {
            // Gaussian direction (Box-Muller) and radius r U^(1/n).
            let mut ss = 0.0;
            for o in out.iter_mut() {
                let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
                let u2: f64 = rng.random();
                let g = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                *o = g;
                ss += g * g;
            }
            let rad =
                r * rng.random::<f64>().powf(1.0 / n as f64) / ss.sqrt().max(f64::MIN_POSITIVE);
            for (o, ci) in out.iter_mut().zip(c) {
                *o = ci + *o * rad;
            }
        }
        Norm::One => {
            // (s_i E_i) / (E_1 + ... + E_{n+1}) with E exponential, s random signs, is uniform in
            // the unit l1 ball (Dirichlet(1, ..., 1) on n+1 coordinates, last one dropped).
            let mut total = 0.0;
            for o in out.iter_mut() {
                let ex = -(1.0 - rng.random::<f64>()).ln();
                total += ex;
                *o = if rng.random_bool(0.5) { ex } else { -ex };
            }
            total += -(1.0 - rng.random::<f64>()).ln();
            for (o, ci) in out.iter_mut().zip(c) {
                *o = ci + r * *o / total;
            }
        }
    }
}

/// Map a cube grid point onto the ball when it lies outside (2-norm: projection; 1-norm: radial).
fn onto_ball(norm: Norm, c: &[f64], r: f64, x: &mut [f64]) {
    let d = norm.dist(x, c);
    if d > r {
        let s = r / d;
        for (xi, ci) in x.iter_mut().zip(c) {
            *xi = ci + (*xi - ci) * s;
        }
    }
}

fn summarize(
    accs: Vec<Acc>,
    radius: f64,
    norm: Norm,
    scheme: SchemeRecord,
    seed: Option<u64>,
) -> SlopeEstimate {
    let per_point: Vec<f64> = accs.iter().map(|a| a.max).collect();
    let (mut argmax, mut max) = (0, per_point[0]);
    for (i, &v) in per_point.iter().enumerate() {
        if v > max {
            max = v;
            argmax = i;
        }
    }
    let mut sorted = per_point.clone();
    sorted.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let k = ((p * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
        sorted[k - 1]
    };
    SlopeEstimate {
        median: q(0.5),
        q90: q(0.9),
        q99: q(0.99),
        max,
        argmax,
        samples_per_point: accs.iter().map(|a| a.used).collect(),
        skipped_coincident: accs.iter().map(|a| a.coincident).sum(),
        skipped_outside: accs.iter().map(|a| a.outside).sum(),
        per_point,
        radius,
        norm,
        scheme,
        seed,
    }
}

/// `index` is the training point whose ball was being sampled.
fn check_error(e: &[f64], index: usize) -> Result<(), RobustError> {
    match e.iter().position(|v| !v.is_finite()) {
        Some(k) => Err(RobustError::NonFiniteSample {
            what: "perception error e(x) at a sample in the ball of training point",
            index,
            component: k,
            value: e[k],
        }),
        None => Ok(()),
    }
}

/// Estimate the slope bound around each of `centers` (training states `x_d`) by evaluating
/// `oracle` on points of `B_radius(x_d)` chosen by `scheme`, in parallel over training points on
/// the current rayon pool. Results are identical for any thread count.
///
/// Errors: bad `radius`/`eps`, empty or malformed centres, a grid larger than
/// [`MAX_GRID_POINTS`] per ball, `samples_per_point = 0`, or a non-finite `e(x)`.
pub fn estimate_slope<O: ErrorOracle + ?Sized>(
    oracle: &O,
    centers: &[Vec<f64>],
    radius: f64,
    norm: Norm,
    scheme: SamplingScheme,
) -> Result<SlopeEstimate, RobustError> {
    let r = check_pos("radius", radius)?;
    let n = oracle.state_dim();
    let p = oracle.error_dim();
    validate_centers(centers, n)?;
    match scheme {
        SamplingScheme::Grid { eps } => {
            let eps = check_pos("eps", eps)?;
            let total = grid_points_per_ball(norm, n, r, eps)?;
            if total > MAX_GRID_POINTS {
                return Err(RobustError::TooManySamples {
                    what: "eps-grid of the ball",
                    requested: total,
                    limit: MAX_GRID_POINTS,
                    fix: "increase eps, reduce the radius, or use uniform sampling",
                });
            }
            let m = points_per_axis(norm, n, r, eps) as usize;
            let accs = centers
                .par_iter()
                .enumerate()
                .map(|(i, c)| {
                    let (mut e_d, mut e, mut x) = (vec![0.0; p], vec![0.0; p], vec![0.0; n]);
                    oracle.error(c, &mut e_d);
                    check_error(&e_d, i)?;
                    let mut acc = Acc::new(norm, r, false);
                    let mut idx = vec![0usize; n];
                    loop {
                        for j in 0..n {
                            x[j] = c[j] - r + (2 * idx[j] + 1) as f64 * r / m as f64;
                        }
                        if norm != Norm::Inf {
                            onto_ball(norm, c, r, &mut x);
                        }
                        oracle.error(&x, &mut e);
                        check_error(&e, i)?;
                        acc.add(c, &e_d, &x, &e);
                        // Odometer increment.
                        let mut j = 0;
                        while j < n {
                            idx[j] += 1;
                            if idx[j] < m {
                                break;
                            }
                            idx[j] = 0;
                            j += 1;
                        }
                        if j == n {
                            break;
                        }
                    }
                    Ok(acc)
                })
                .collect::<Result<Vec<_>, RobustError>>()?;
            Ok(summarize(
                accs,
                r,
                norm,
                SchemeRecord::Grid {
                    eps,
                    points_per_axis: m,
                },
                None,
            ))
        }
        SamplingScheme::Lattice { spacing } => lattice_slope(oracle, centers, r, norm, spacing),
        SamplingScheme::Uniform {
            samples_per_point,
            seed,
        } => {
            if samples_per_point == 0 {
                return Err(RobustError::InvalidParameter {
                    name: "samples_per_point",
                    value: 0.0,
                    expected: "at least 1",
                });
            }
            let accs = centers
                .par_iter()
                .enumerate()
                .map(|(i, c)| {
                    let mut rng = ChaCha8Rng::seed_from_u64(stream_seed(seed, i));
                    let (mut e_d, mut e, mut x) = (vec![0.0; p], vec![0.0; p], vec![0.0; n]);
                    oracle.error(c, &mut e_d);
                    check_error(&e_d, i)?;
                    let mut acc = Acc::new(norm, r, false);
                    for _ in 0..samples_per_point {
                        uniform_in_ball(&mut rng, norm, c, r, &mut x);
                        oracle.error(&x, &mut e);
                        check_error(&e, i)?;
                        acc.add(c, &e_d, &x, &e);
                    }
                    Ok(acc)
                })
                .collect::<Result<Vec<_>, RobustError>>()?;
            Ok(summarize(accs, r, norm, SchemeRecord::Uniform, Some(seed)))
        }
    }
}

/// Lattice indices `k` with `|k h - c| <= r` along one axis: `ceil((c - r)/h) ..= floor((c + r)/h)`,
/// tightened so that every returned point is inside the ball despite rounding.
fn lattice_range(c: f64, r: f64, h: f64) -> (i64, i64) {
    let mut lo = ((c - r) / h).ceil() as i64;
    let mut hi = ((c + r) / h).floor() as i64;
    while (lo as f64 * h - c).abs() > r {
        lo += 1;
    }
    while hi >= lo && (hi as f64 * h - c).abs() > r {
        hi -= 1;
    }
    (lo, hi)
}

/// The points of the shared lattice `spacing * Z^n` inside the inf-norm ball `B_r(c)`, in the
/// order [`SamplingScheme::Lattice`] visits them: the samples that scheme uses for the ball of
/// `c` (for writing them out, e.g. as measured samples of `sightline design`).
pub fn lattice_points_in_ball(c: &[f64], r: f64, spacing: f64) -> Vec<Vec<f64>> {
    let ranges: Vec<(i64, i64)> = c.iter().map(|&cj| lattice_range(cj, r, spacing)).collect();
    let mut out = Vec::new();
    for_each_index(&ranges, |k| {
        out.push(k.iter().map(|&kj| kj as f64 * spacing).collect());
    });
    out
}

/// Calls `f` with every lattice multi-index of the box `ranges` (odometer order).
fn for_each_index(ranges: &[(i64, i64)], mut f: impl FnMut(&[i64])) {
    if ranges.iter().any(|&(lo, hi)| hi < lo) {
        return;
    }
    let mut idx: Vec<i64> = ranges.iter().map(|r| r.0).collect();
    loop {
        f(&idx);
        let mut j = 0;
        while j < idx.len() {
            idx[j] += 1;
            if idx[j] <= ranges[j].1 {
                break;
            }
            idx[j] = ranges[j].0;
            j += 1;
        }
        if j == idx.len() {
            return;
        }
    }
}

/// The shared-lattice scheme (see the module docs): the distinct lattice points of all balls
/// are evaluated once each, in parallel, in a fixed (sorted) order, then each ball reads its
/// points from that table; identical for any thread count.
fn lattice_slope<O: ErrorOracle + ?Sized>(
    oracle: &O,
    centers: &[Vec<f64>],
    r: f64,
    norm: Norm,
    spacing: f64,
) -> Result<SlopeEstimate, RobustError> {
    if norm != Norm::Inf {
        return Err(RobustError::InvalidParameter {
            name: "norm",
            value: f64::NAN,
            expected: "the infinity norm for the lattice scheme (use the grid scheme otherwise)",
        });
    }
    let h = check_pos("spacing", spacing)?;
    if h > 2.0 * r {
        return Err(RobustError::InvalidParameter {
            name: "spacing",
            value: h,
            expected: "a lattice spacing at most twice the radius (h <= 2 r)",
        });
    }
    let n = oracle.state_dim();
    let p = oracle.error_dim();
    let ranges: Vec<Vec<(i64, i64)>> = centers
        .iter()
        .map(|c| c.iter().map(|&cj| lattice_range(cj, r, h)).collect())
        .collect();
    // Per-ball count guard (the union is at most the sum).
    let mut total: u128 = 0;
    for rg in &ranges {
        let per: u128 = rg
            .iter()
            .map(|&(lo, hi)| (hi - lo + 1).max(0) as u128)
            .product();
        total = total.saturating_add(per);
    }
    if total > MAX_GRID_POINTS * 4 {
        return Err(RobustError::TooManySamples {
            what: "lattice points over all balls",
            requested: total,
            limit: MAX_GRID_POINTS * 4,
            fix: "increase the lattice spacing or reduce the radius",
        });
    }
    let mut points: Vec<Vec<i64>> = Vec::new();
    for rg in &ranges {
        for_each_index(rg, |k| points.push(k.to_vec()));
    }
    points.sort_unstable();
    points.dedup();
    let values: Vec<Vec<f64>> = points
        .par_iter()
        .map(|k| {
            let x: Vec<f64> = k.iter().map(|&kj| kj as f64 * h).collect();
            let mut e = vec![0.0; p];
            oracle.error(&x, &mut e);
            e
        })
        .collect();
    let accs = centers
        .par_iter()
        .enumerate()
        .map(|(i, c)| {
            let mut e_d = vec![0.0; p];
            oracle.error(c, &mut e_d);
            check_error(&e_d, i)?;
            let mut acc = Acc::new(norm, r, false);
            let mut x = vec![0.0; n];
            let mut bad = None;
            for_each_index(&ranges[i], |k| {
                if bad.is_some() {
                    return;
                }
                // Present by construction: every ball's indices were inserted above.
                let Ok(at) = points.binary_search_by(|q| q.as_slice().cmp(k)) else {
                    return;
                };
                let e = &values[at];
                if let Err(err) = check_error(e, i) {
                    bad = Some(err);
                    return;
                }
                for (xj, &kj) in x.iter_mut().zip(k) {
                    *xj = kj as f64 * h;
                }
                acc.add(c, &e_d, &x, e);
            });
            match bad {
                Some(err) => Err(err),
                None => Ok(acc),
            }
        })
        .collect::<Result<Vec<_>, RobustError>>()?;
    Ok(summarize(
        accs,
        r,
        norm,
        SchemeRecord::Lattice {
            spacing: h,
            eps: h,
            evaluations: points.len(),
        },
        None,
    ))
}

/// Samples around one training point, for users with their own data: the centre `(x_d, e_d)`
/// and pairs `(x_i, e_i)` measured near it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LocalSamples {
    /// Training state `x_d`.
    pub x_d: Vec<f64>,
    /// Its error `e_d`.
    pub e_d: Vec<f64>,
    /// Nearby states `x_i`.
    pub states: Vec<Vec<f64>>,
    /// Their errors `e_i`.
    pub errors: Vec<Vec<f64>>,
}

/// `S_hat` from user-supplied samples. Samples outside `B_radius(x_d)` are not used (counted in
/// [`SlopeEstimate::skipped_outside`]); samples within `1e-12 r` of `x_d` are skipped.
/// Computed in parallel over groups, identical for any thread count.
pub fn estimate_slope_from_samples(
    groups: &[LocalSamples],
    radius: f64,
    norm: Norm,
) -> Result<SlopeEstimate, RobustError> {
    let r = check_pos("radius", radius)?;
    if groups.is_empty() {
        return Err(RobustError::Empty {
            what: "sample groups",
            fix: "give at least one training point",
        });
    }
    let n = groups[0].x_d.len();
    let p = groups[0].e_d.len();
    if n == 0 {
        return Err(RobustError::Empty {
            what: "x_d of group 0",
            fix: "states need n >= 1 entries",
        });
    }
    for (g, grp) in groups.iter().enumerate() {
        check_sample("x_d", g, &grp.x_d, n)?;
        check_sample("e_d", g, &grp.e_d, p)?;
        if grp.states.len() != grp.errors.len() {
            return Err(RobustError::DimensionMismatch {
                what: "errors of a sample group (one per state)",
                expected: grp.states.len(),
                got: grp.errors.len(),
            });
        }
        for (x, e) in grp.states.iter().zip(&grp.errors) {
            check_sample("sample state x_i of group", g, x, n)?;
            check_sample("sample error e_i of group", g, e, p)?;
        }
    }
    let accs: Vec<Acc> = groups
        .par_iter()
        .map(|g| {
            let mut acc = Acc::new(norm, r, true);
            for (x, e) in g.states.iter().zip(&g.errors) {
                acc.add(&g.x_d, &g.e_d, x, e);
            }
            acc
        })
        .collect();
    Ok(summarize(accs, r, norm, SchemeRecord::Given, None))
}

/// A sample vector of group `index` must have length `len` and finite entries.
fn check_sample(
    what: &'static str,
    index: usize,
    v: &[f64],
    len: usize,
) -> Result<(), RobustError> {
    if v.len() != len {
        return Err(RobustError::SampleDimension {
            what,
            index,
            expected: len,
            got: v.len(),
        });
    }
    if let Some(k) = v.iter().position(|a| !a.is_finite()) {
        return Err(RobustError::NonFiniteSample {
            what,
            index,
            component: k,
            value: v[k],
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Empirical check of the uniform samplers: every sample lies in the ball, and the fraction
    /// inside the half-radius ball is `2^-n` (volume ratio), to 4 standard errors.
    #[test]
    fn uniform_samplers_fill_the_ball() {
        for &norm in &[Norm::Inf, Norm::Two, Norm::One] {
            for &n in &[1usize, 2, 3] {
                let mut rng = ChaCha8Rng::seed_from_u64(3);
                let c = vec![0.5; n];
                let mut x = vec![0.0; n];
                let trials = 20_000;
                let mut inner = 0;
                for _ in 0..trials {
                    uniform_in_ball(&mut rng, norm, &c, 2.0, &mut x);
                    let d = norm.dist(&x, &c);
                    assert!(d <= 2.0 * (1.0 + 1e-12));
                    if d <= 1.0 {
                        inner += 1;
                    }
                }
                let p = 0.5f64.powi(n as i32);
                let se = (p * (1.0 - p) / trials as f64).sqrt();
                let f = inner as f64 / trials as f64;
                assert!((f - p).abs() <= 4.0 * se, "{norm:?} n {n}: {f} vs {p}");
            }
        }
    }

    #[test]
    fn stream_seeds_differ() {
        assert_ne!(stream_seed(0, 0), stream_seed(0, 1));
        assert_ne!(stream_seed(0, 0), stream_seed(1, 0));
    }
}
