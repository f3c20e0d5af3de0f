//! Lemma 3.1 (closeness implies generalization): the safe set around training data.
//!
//! If `e = p∘q - C` is locally `S`-slope bounded with radius `r` around every training point
//! (`||e(x) - e(x_d)|| <= S ||x - x_d||` for `x in B_r(x_d)`), then
//!
//! ```text
//! X_gamma = ∪_{(x_d, e_d)} { x in B_r(x_d) : ||e_d|| + S ||x - x_d|| <= gamma }       (safe set)
//! ```
//!
//! satisfies `||e(x)|| <= gamma` for every `x in X_gamma`. Equivalently, with the *error bound*
//!
//! ```text
//! b(x) = min_{x_d : ||x - x_d|| <= r} ||e_d|| + S ||x - x_d||     (undefined if no x_d within r)
//! ```
//!
//! `x in X_gamma <=> b(x) <= gamma` and `||e(x)|| <= b(x)`.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dataset::ErrorDataset;
use crate::error::{check_nonneg, check_pos, RobustError};

/// The safe set of Lemma 3.1: training data, slope bound `S` and radius `r`, as a value.
///
/// Serialises as `{ data, slope, radius }` and re-validates on deserialisation.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "RawSafeSet", into = "RawSafeSet")]
pub struct SafeSet {
    data: ErrorDataset,
    slope: f64,
    radius: f64,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSafeSet {
    data: ErrorDataset,
    slope: f64,
    radius: f64,
}

impl TryFrom<RawSafeSet> for SafeSet {
    type Error = RobustError;
    fn try_from(r: RawSafeSet) -> Result<Self, RobustError> {
        SafeSet::new(r.data, r.slope, r.radius)
    }
}

impl From<SafeSet> for RawSafeSet {
    fn from(s: SafeSet) -> RawSafeSet {
        RawSafeSet {
            data: s.data,
            slope: s.slope,
            radius: s.radius,
        }
    }
}

/// One test point of an error profile (Figure 3, top: test error against distance to the
/// nearest training point).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProfilePoint {
    /// `min_d ||x - x_d||` over all training points.
    pub distance_to_nearest: f64,
    /// Index of that nearest training point.
    pub nearest_index: usize,
    /// `||e||` of the test point.
    pub error_norm: f64,
    /// The Lemma 3.1 bound `b(x)`; `None` when no training point is within `r`.
    pub bound: Option<f64>,
}

/// Summary of the profile points whose distance falls in `[lo, hi)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProfileBin {
    /// Lower edge (inclusive).
    pub lo: f64,
    /// Upper edge (exclusive).
    pub hi: f64,
    /// Number of points in the bin.
    pub count: usize,
    /// Largest `||e||` in the bin (`None` when empty).
    pub max_error: Option<f64>,
    /// Median `||e||` (mean of the two middle values for an even count; `None` when empty).
    pub median_error: Option<f64>,
}

impl SafeSet {
    /// A safe set from training data, slope bound `slope = S >= 0` and radius `radius = r > 0`.
    pub fn new(data: ErrorDataset, slope: f64, radius: f64) -> Result<SafeSet, RobustError> {
        let slope = check_nonneg("slope", slope)?;
        let radius = check_pos("radius", radius)?;
        Ok(SafeSet {
            data,
            slope,
            radius,
        })
    }

    /// The training data.
    pub fn data(&self) -> &ErrorDataset {
        &self.data
    }

    /// The slope bound `S`.
    pub fn slope(&self) -> f64 {
        self.slope
    }

    /// The radius `r`.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// `b(x) = min_{||x - x_d|| <= r} ||e_d|| + S ||x - x_d||`, or `None` when no training point
    /// is within `r` of `x` (then `x` is outside `X_gamma` for every `gamma`).
    pub fn error_bound(&self, x: &[f64]) -> Result<Option<f64>, RobustError> {
        // Validates x (length, finiteness) once; the visit below reuses the tree.
        self.data.nearest(x)?;
        let mut best: Option<f64> = None;
        let norms = self.data.error_norms();
        self.data.index().for_each_within(x, self.radius, |i, d| {
            let b = norms[i] + self.slope * d;
            best = Some(best.map_or(b, |v: f64| v.min(b)));
        });
        Ok(best)
    }

    /// `x in X_gamma`, i.e. `b(x) <= gamma` (false when `b(x)` is undefined).
    pub fn contains(&self, x: &[f64], gamma: f64) -> Result<bool, RobustError> {
        let gamma = check_nonneg("gamma", gamma)?;
        Ok(self.error_bound(x)?.is_some_and(|b| b <= gamma))
    }

    /// The error profile of test data: for each test pair `(x, e)`, the distance from `x` to the
    /// nearest training state, `||e||` and the bound `b(x)` (computed in parallel; the output is in
    /// test order and independent of the thread count).
    ///
    /// Errors when the test data has another state or error dimension or another norm.
    pub fn error_profile(&self, test: &ErrorDataset) -> Result<Vec<ProfilePoint>, RobustError> {
        if test.state_dim() != self.data.state_dim() {
            return Err(RobustError::DimensionMismatch {
                what: "test state dimension",
                expected: self.data.state_dim(),
                got: test.state_dim(),
            });
        }
        if test.error_dim() != self.data.error_dim() {
            return Err(RobustError::DimensionMismatch {
                what: "test error dimension",
                expected: self.data.error_dim(),
                got: test.error_dim(),
            });
        }
        if test.norm() != self.data.norm() {
            return Err(RobustError::NormMismatch {
                expected: self.data.norm(),
                got: test.norm(),
            });
        }
        (0..test.len())
            .into_par_iter()
            .map(|i| {
                let x = test.state(i);
                let nn = self.data.nearest(x)?;
                Ok(ProfilePoint {
                    distance_to_nearest: nn.distance,
                    nearest_index: nn.index,
                    error_norm: test.error_norm(i),
                    bound: self.error_bound(x)?,
                })
            })
            .collect()
    }
}

/// Bin profile points by `distance_to_nearest` into `[k w, (k+1) w)`, `k = 0..`, up to the bin of
/// the largest distance (empty bins included), with count, max and median of `||e||` per bin.
pub fn bin_profile(
    points: &[ProfilePoint],
    bin_width: f64,
) -> Result<Vec<ProfileBin>, RobustError> {
    let w = check_pos("bin_width", bin_width)?;
    if points.is_empty() {
        return Ok(Vec::new());
    }
    let dmax = points
        .iter()
        .fold(0.0_f64, |m, p| m.max(p.distance_to_nearest));
    let n_bins = (dmax / w).floor() as usize + 1;
    if n_bins > 1_000_000 {
        return Err(RobustError::TooManySamples {
            what: "profile binning",
            requested: n_bins as u128,
            limit: 1_000_000,
            fix: "use a larger bin_width",
        });
    }
    let mut per_bin: Vec<Vec<f64>> = vec![Vec::new(); n_bins];
    for p in points {
        let k = ((p.distance_to_nearest / w).floor() as usize).min(n_bins - 1);
        per_bin[k].push(p.error_norm);
    }
    Ok(per_bin
        .into_iter()
        .enumerate()
        .map(|(k, mut v)| {
            v.sort_by(f64::total_cmp);
            let count = v.len();
            let median_error = match count {
                0 => None,
                c if c % 2 == 1 => Some(v[c / 2]),
                c => Some(0.5 * (v[c / 2 - 1] + v[c / 2])),
            };
            ProfileBin {
                lo: k as f64 * w,
                hi: (k + 1) as f64 * w,
                count,
                max_error: v.last().copied(),
                median_error,
            }
        })
        .collect())
}
