//! ZCA whitening of contrast-normalised patches.
//!
//! From `n` patches `x_i ∈ R^d` (rows of `X`), with mean `m` and covariance
//! `C = (X - 1 m^T)^T (X - 1 m^T) / (n - 1) = V diag(lambda) V^T` (faer's symmetric
//! eigendecomposition), the ZCA transform is
//!
//! ```text
//! P = V diag(1 / sqrt(lambda + eps_z)) V^T = (C + eps_z I)^{-1/2},     x_white = P (x - m),
//! ```
//!
//! with `eps_z = 0.1` by default (Coates and Ng's value for normalised patches). The whitened
//! patches have covariance `P C P = I - eps_z P^2`, the identity up to the regularisation
//! (tested). Contrast-normalised patches always have one zero eigenvalue (their entries sum to
//! zero), which is why `eps_z > 0` is required.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par, Side};
use serde::{Deserialize, Serialize};

use crate::error::{check_finite_f64, check_len, check_positive_size, ConvFeatError};
use crate::linalg::cross_product;

/// Default ZCA regularisation `eps_z` (Coates and Ng).
pub const ZCA_EPSILON: f64 = 0.1;

/// A fitted ZCA whitening transform `x -> P (x - m)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "WhiteningData")]
pub struct Whitening {
    dim: usize,
    epsilon: f64,
    mean: Vec<f64>,
    /// `P`, row-major `dim x dim` (symmetric).
    matrix: Vec<f64>,
    /// Eigenvalues of the patch covariance, nondecreasing (diagnostic).
    eigenvalues: Vec<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WhiteningData {
    dim: usize,
    epsilon: f64,
    mean: Vec<f64>,
    matrix: Vec<f64>,
    eigenvalues: Vec<f64>,
}

impl TryFrom<WhiteningData> for Whitening {
    type Error = ConvFeatError;
    fn try_from(d: WhiteningData) -> Result<Self, ConvFeatError> {
        check_positive_size("whitening dim", d.dim)?;
        check_len("whitening mean length", d.dim, d.mean.len())?;
        check_len("whitening matrix length", d.dim * d.dim, d.matrix.len())?;
        check_len("whitening eigenvalues length", d.dim, d.eigenvalues.len())?;
        check_finite_f64("whitening mean", &d.mean)?;
        check_finite_f64("whitening matrix", &d.matrix)?;
        check_epsilon(d.epsilon)?;
        Ok(Self {
            dim: d.dim,
            epsilon: d.epsilon,
            mean: d.mean,
            matrix: d.matrix,
            eigenvalues: d.eigenvalues,
        })
    }
}

fn check_epsilon(eps: f64) -> Result<(), ConvFeatError> {
    if eps.is_finite() && eps > 0.0 {
        Ok(())
    } else {
        Err(ConvFeatError::OutOfRange {
            what: "whitening epsilon",
            value: eps.to_string(),
            expected: "a finite number > 0 (default 0.1)".into(),
        })
    }
}

impl Whitening {
    /// Fits ZCA whitening to `n` patches, row-major `n x dim` in `patches`.
    pub fn fit(patches: &[f64], dim: usize, epsilon: f64) -> Result<Self, ConvFeatError> {
        check_positive_size("patch dimension", dim)?;
        check_epsilon(epsilon)?;
        let n = patches.len() / dim;
        check_len("patches length (n * dim)", n * dim, patches.len())?;
        if n < 2 {
            return Err(ConvFeatError::TooFewSamples {
                what: "ZCA whitening",
                needed: 2,
                got: n,
            });
        }
        check_finite_f64("patch value", patches)?;
        let x = MatRef::from_row_major_slice(patches, n, dim);
        let mut mean = vec![0.0; dim];
        for i in 0..n {
            for (m, &v) in mean.iter_mut().zip(&patches[i * dim..(i + 1) * dim]) {
                *m += v;
            }
        }
        for m in &mut mean {
            *m /= n as f64;
        }
        let xc = Mat::<f64>::from_fn(n, dim, |i, j| x[(i, j)] - mean[j]);
        let mut cov = cross_product(xc.as_ref(), xc.as_ref());
        cov *= faer::Scale(1.0 / (n - 1) as f64);
        // Exact symmetry (the blocked sum is symmetric up to rounding only).
        for i in 0..dim {
            for j in 0..i {
                let s = 0.5 * (cov[(i, j)] + cov[(j, i)]);
                cov[(i, j)] = s;
                cov[(j, i)] = s;
            }
        }
        let evd = cov
            .self_adjoint_eigen(Side::Lower)
            .map_err(|e| ConvFeatError::Numerical {
                what: "eigendecomposition of the patch covariance",
                reason: format!("{e:?}"),
            })?;
        let v = evd.U();
        let lambda: Vec<f64> = evd.S().column_vector().iter().copied().collect();
        let scale: Vec<f64> = lambda
            .iter()
            .map(|&l| 1.0 / (l.max(0.0) + epsilon).sqrt())
            .collect();
        let vs = Mat::<f64>::from_fn(dim, dim, |i, j| v[(i, j)] * scale[j]);
        let mut p = Mat::<f64>::zeros(dim, dim);
        matmul(
            p.as_mut(),
            Accum::Replace,
            vs.as_ref(),
            v.transpose(),
            1.0,
            Par::Seq,
        );
        let mut matrix = vec![0.0; dim * dim];
        for i in 0..dim {
            for j in 0..dim {
                // Symmetrise: P is symmetric in exact arithmetic.
                matrix[i * dim + j] = 0.5 * (p[(i, j)] + p[(j, i)]);
            }
        }
        check_finite_f64("whitening matrix", &matrix)?;
        Ok(Self {
            dim,
            epsilon,
            mean,
            matrix,
            eigenvalues: lambda,
        })
    }

    /// Patch dimension `d`.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The regularisation `eps_z`.
    pub fn epsilon(&self) -> f64 {
        self.epsilon
    }

    /// The patch mean `m`.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// `P`, row-major `d x d`.
    pub fn matrix(&self) -> &[f64] {
        &self.matrix
    }

    /// Eigenvalues of the patch covariance (nondecreasing).
    pub fn eigenvalues(&self) -> &[f64] {
        &self.eigenvalues
    }

    /// Whitens `n` patches (row-major `n x d`) in place: `x <- P (x - m)`.
    pub fn apply(&self, patches: &mut [f64]) -> Result<(), ConvFeatError> {
        let d = self.dim;
        let n = patches.len() / d;
        check_len("patches length (n * dim)", n * d, patches.len())?;
        let xc = Mat::<f64>::from_fn(n, d, |i, j| patches[i * d + j] - self.mean[j]);
        let p = MatRef::from_row_major_slice(&self.matrix, d, d);
        let mut out = Mat::<f64>::zeros(n, d);
        // P symmetric: rows of the result are (P xc_i)^T = xc_i^T P.
        matmul(out.as_mut(), Accum::Replace, xc.as_ref(), p, 1.0, Par::Seq);
        for i in 0..n {
            for j in 0..d {
                patches[i * d + j] = out[(i, j)];
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    /// Correlated Gaussian data: x = L g with a fixed mixing matrix L.
    fn correlated(n: usize, d: usize, seed: u64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let l: Vec<f64> = (0..d * d)
            .map(|k| {
                let (i, j) = (k / d, k % d);
                if j <= i {
                    1.0 + ((i * 3 + j * 5) % 7) as f64 * 0.3
                } else {
                    0.0
                }
            })
            .collect();
        let mut out = Vec::with_capacity(n * d);
        for _ in 0..n {
            let g: Vec<f64> = (0..d).map(|_| StandardNormal.sample(&mut rng)).collect();
            for i in 0..d {
                out.push(3.0 + (0..d).map(|j| l[i * d + j] * g[j]).sum::<f64>());
            }
        }
        out
    }

    fn covariance(x: &[f64], d: usize) -> Vec<f64> {
        let n = x.len() / d;
        let mean: Vec<f64> = (0..d)
            .map(|j| (0..n).map(|i| x[i * d + j]).sum::<f64>() / n as f64)
            .collect();
        let mut c = vec![0.0; d * d];
        for i in 0..n {
            for a in 0..d {
                for b in 0..d {
                    c[a * d + b] += (x[i * d + a] - mean[a]) * (x[i * d + b] - mean[b]);
                }
            }
        }
        c.iter().map(|v| v / (n - 1) as f64).collect()
    }

    #[test]
    fn whitened_covariance_is_identity_for_tiny_epsilon() {
        let d = 5;
        let x = correlated(4000, d, 3);
        let w = Whitening::fit(&x, d, 1e-12).unwrap();
        let mut y = x.clone();
        w.apply(&mut y).unwrap();
        let c = covariance(&y, d);
        for a in 0..d {
            for b in 0..d {
                let want = if a == b { 1.0 } else { 0.0 };
                assert!(
                    (c[a * d + b] - want).abs() < 1e-8,
                    "{a},{b}: {}",
                    c[a * d + b]
                );
            }
        }
    }

    #[test]
    fn regularised_whitening_satisfies_pcp_plus_eps_p2_equal_identity() {
        // With eps > 0: P C P + eps P^2 = P (C + eps I) P = I, checked with naive products
        // of the naive covariance.
        let d = 4;
        let x = correlated(3000, d, 11);
        let eps = 0.1;
        let w = Whitening::fit(&x, d, eps).unwrap();
        let c = covariance(&x, d);
        let p = w.matrix();
        let mul = |a: &[f64], b: &[f64]| -> Vec<f64> {
            (0..d * d)
                .map(|k| (0..d).map(|t| a[(k / d) * d + t] * b[t * d + k % d]).sum())
                .collect()
        };
        let pcp = mul(&mul(p, &c), p);
        let pp = mul(p, p);
        for k in 0..d * d {
            let want = if k / d == k % d { 1.0 } else { 0.0 };
            assert!((pcp[k] + eps * pp[k] - want).abs() < 1e-9);
        }
    }

    #[test]
    fn bad_epsilon_and_too_few_samples_are_errors() {
        let x = correlated(10, 3, 1);
        assert!(matches!(
            Whitening::fit(&x, 3, 0.0),
            Err(ConvFeatError::OutOfRange { .. })
        ));
        assert!(matches!(
            Whitening::fit(&x[..3], 3, 0.1),
            Err(ConvFeatError::TooFewSamples { .. })
        ));
    }
}
