//! Training data of the error model: pairs `(x_i, e_i)` of a state `x_i in R^n` and the perception
//! error `e_i = p(z_i) - C x_i in R^p` observed there (Section 3, the set `S_0`).

use serde::{Deserialize, Serialize};

use crate::error::RobustError;
use crate::index::{Neighbour, PointIndex};
use crate::norm::Norm;

/// A validated, indexed set of `(x_i, e_i)` pairs (non-empty, equal dimensions, finite).
///
/// The [`Norm`] is used both for state distances `||x - x_i||` and error magnitudes `||e_i||`.
/// Serialises as `{ norm, states, errors }` (arrays of rows) and re-validates on deserialisation.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "RawDataset", into = "RawDataset")]
pub struct ErrorDataset {
    n: usize,
    p: usize,
    errors: Vec<f64>,
    error_norms: Vec<f64>,
    index: PointIndex,
}

/// Serial form of [`ErrorDataset`].
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDataset {
    #[serde(default)]
    norm: Norm,
    states: Vec<Vec<f64>>,
    errors: Vec<Vec<f64>>,
}

impl TryFrom<RawDataset> for ErrorDataset {
    type Error = RobustError;
    fn try_from(r: RawDataset) -> Result<Self, RobustError> {
        ErrorDataset::new(&r.states, &r.errors, r.norm)
    }
}

impl From<ErrorDataset> for RawDataset {
    fn from(d: ErrorDataset) -> RawDataset {
        RawDataset {
            norm: d.norm(),
            states: (0..d.len()).map(|i| d.state(i).to_vec()).collect(),
            errors: (0..d.len()).map(|i| d.error(i).to_vec()).collect(),
        }
    }
}

fn check_finite(what: &'static str, index: usize, v: &[f64]) -> Result<(), RobustError> {
    match v.iter().position(|a| !a.is_finite()) {
        Some(c) => Err(RobustError::NonFiniteSample {
            what,
            index,
            component: c,
            value: v[c],
        }),
        None => Ok(()),
    }
}

impl ErrorDataset {
    /// Build from per-sample vectors: `states[i] = x_i`, `errors[i] = e_i`.
    ///
    /// Errors: [`RobustError::Empty`] for no samples or zero-length states,
    /// [`RobustError::DimensionMismatch`] when the two lists differ in length,
    /// [`RobustError::SampleDimension`] naming the first sample whose `x` or `e` length differs
    /// from sample 0, [`RobustError::NonFiniteSample`] naming the first NaN/Inf entry.
    pub fn new(states: &[Vec<f64>], errors: &[Vec<f64>], norm: Norm) -> Result<Self, RobustError> {
        if states.is_empty() {
            return Err(RobustError::Empty {
                what: "error dataset",
                fix: "give at least one (x, e) pair",
            });
        }
        if errors.len() != states.len() {
            return Err(RobustError::DimensionMismatch {
                what: "number of error vectors (one per state)",
                expected: states.len(),
                got: errors.len(),
            });
        }
        let n = states[0].len();
        let p = errors[0].len();
        if n == 0 {
            return Err(RobustError::Empty {
                what: "state vector of sample 0",
                fix: "states need n >= 1 entries",
            });
        }
        let mut flat_x = Vec::with_capacity(states.len() * n);
        let mut flat_e = Vec::with_capacity(states.len() * p);
        for (i, (x, e)) in states.iter().zip(errors).enumerate() {
            if x.len() != n {
                return Err(RobustError::SampleDimension {
                    what: "state x",
                    index: i,
                    expected: n,
                    got: x.len(),
                });
            }
            if e.len() != p {
                return Err(RobustError::SampleDimension {
                    what: "error e",
                    index: i,
                    expected: p,
                    got: e.len(),
                });
            }
            check_finite("state x", i, x)?;
            check_finite("error e", i, e)?;
            flat_x.extend_from_slice(x);
            flat_e.extend_from_slice(e);
        }
        Self::from_flat(n, p, flat_x, flat_e, norm)
    }

    /// Build from row-major buffers: `states` is `N x n`, `errors` is `N x p`.
    pub fn from_flat(
        n: usize,
        p: usize,
        states: Vec<f64>,
        errors: Vec<f64>,
        norm: Norm,
    ) -> Result<Self, RobustError> {
        if n == 0 {
            return Err(RobustError::Empty {
                what: "state dimension",
                fix: "states need n >= 1 entries",
            });
        }
        if states.is_empty() {
            return Err(RobustError::Empty {
                what: "error dataset",
                fix: "give at least one (x, e) pair",
            });
        }
        if !states.len().is_multiple_of(n) {
            return Err(RobustError::DimensionMismatch {
                what: "state buffer length (a multiple of n)",
                expected: states.len().div_ceil(n) * n,
                got: states.len(),
            });
        }
        let len = states.len() / n;
        if errors.len() != len * p {
            return Err(RobustError::DimensionMismatch {
                what: "error buffer length (N * p)",
                expected: len * p,
                got: errors.len(),
            });
        }
        for i in 0..len {
            check_finite("state x", i, &states[i * n..(i + 1) * n])?;
            check_finite("error e", i, &errors[i * p..(i + 1) * p])?;
        }
        let error_norms = if p == 0 {
            vec![0.0; len]
        } else {
            errors.chunks_exact(p).map(|e| norm.of(e)).collect()
        };
        let index = PointIndex::new(states, n, norm)?;
        Ok(ErrorDataset {
            n,
            p,
            errors,
            error_norms,
            index,
        })
    }

    /// Number of samples `N`.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// Always `false`: construction rejects empty data.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// State dimension `n`.
    pub fn state_dim(&self) -> usize {
        self.n
    }

    /// Error dimension `p`.
    pub fn error_dim(&self) -> usize {
        self.p
    }

    /// The norm used for distances and error magnitudes.
    pub fn norm(&self) -> Norm {
        self.index.norm()
    }

    /// State `x_i` (panics if `i >= len`, like slice indexing).
    pub fn state(&self, i: usize) -> &[f64] {
        self.index.point(i)
    }

    /// Error `e_i` (panics if `i >= len`).
    pub fn error(&self, i: usize) -> &[f64] {
        &self.errors[i * self.p..(i + 1) * self.p]
    }

    /// `||e_i||` (panics if `i >= len`).
    pub fn error_norm(&self, i: usize) -> f64 {
        self.error_norms[i]
    }

    /// All `||e_i||`, in sample order.
    pub fn error_norms(&self) -> &[f64] {
        &self.error_norms
    }

    /// Training error `R0 = max_i ||e_i||` (Theorem 4.1).
    pub fn r0(&self) -> f64 {
        self.error_norms.iter().fold(0.0, |m, &v| m.max(v))
    }

    /// The spatial index over the states.
    pub fn index(&self) -> &PointIndex {
        &self.index
    }

    /// A training state nearest to `x` (errors on wrong length or non-finite `x`).
    pub fn nearest(&self, x: &[f64]) -> Result<Neighbour, RobustError> {
        self.index.nearest(x)
    }

    /// All training states with `||x - x_i|| <= radius`, sorted by distance then index.
    pub fn within(&self, x: &[f64], radius: f64) -> Result<Vec<Neighbour>, RobustError> {
        self.index.within(x, radius)
    }
}
