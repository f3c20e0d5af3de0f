//! Ridge regression from features to targets, the regularisation chosen on a validation set.
//!
//! With training features `F` (`n x m`, standardised column-wise to `X = (F - 1 mu^T) diag(1/sigma)`;
//! a constant feature gets `1/sigma = 0`) and centred targets `Yc = Y - 1 ybar^T` (`n x q`), each
//! grid value `lambda` gives
//!
//! ```text
//! W(lambda) = (X^T X / n + lambda I)^{-1} X^T Yc / n         (faer Cholesky, m x m),
//! ```
//!
//! so `lambda` is relative to the unit diagonal of the standardised Gram matrix. Every output
//! (column of `Y`) picks its own `lambda` by the mean squared error on the validation set, which
//! costs nothing extra (the outputs are independent ridge problems sharing one factorisation per
//! `lambda`). Each solve is checked afterwards: the relative residual
//! `||(X^T X / n + lambda I) W - X^T Yc / n||_F / ||X^T Yc / n||_F` is recomputed and reported.
//!
//! The deployed readout folds the standardisation in: `y = b + A f` with `A = W^T diag(1/sigma)`
//! and `b = ybar - A mu`, evaluated in `f64`. Validation errors reported for the chosen `lambda`
//! are recomputed with the deployed readout.

use faer::linalg::matmul::matmul;
use faer::prelude::Solve;
use faer::{Accum, Mat, Par, Side};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{
    check_finite_f32, check_finite_f64, check_len, check_positive_size, ConvFeatError,
};
use crate::linalg::ROW_BLOCK;

/// Settings of [`fit_readout`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReadoutSettings {
    /// Grid of relative regularisation weights `lambda > 0` (default: 10 values, one per decade,
    /// `1e-7 .. 1e2`).
    pub lambdas: Vec<f64>,
}

impl Default for ReadoutSettings {
    fn default() -> Self {
        Self {
            lambdas: (0..10).map(|k| 10f64.powi(k - 7)).collect(),
        }
    }
}

impl ReadoutSettings {
    /// Checks the grid (non-empty, every value finite and `> 0`).
    pub fn validate(&self) -> Result<(), ConvFeatError> {
        if self.lambdas.is_empty() {
            return Err(ConvFeatError::OutOfRange {
                what: "readout.lambdas",
                value: "[]".into(),
                expected: "at least one value > 0".into(),
            });
        }
        if let Some(&l) = self.lambdas.iter().find(|l| !(l.is_finite() && **l > 0.0)) {
            return Err(ConvFeatError::OutOfRange {
                what: "readout.lambdas entry",
                value: l.to_string(),
                expected: "a finite number > 0".into(),
            });
        }
        Ok(())
    }
}

/// Validation scores of one grid point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LambdaScore {
    /// The regularisation weight.
    pub lambda: f64,
    /// Validation mean squared error per output; `None` when the factorisation failed.
    pub validation_mse: Option<Vec<f64>>,
    /// Relative residual of the solve (see the module docs); `None` when it failed.
    pub solve_residual: Option<f64>,
}

/// A linear readout `y = b + A f` (`A` is `q x m`, row-major).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ReadoutData")]
pub struct LinearReadout {
    input_dim: usize,
    output_dim: usize,
    weights: Vec<f64>,
    intercept: Vec<f64>,
    /// The `lambda` chosen per output.
    lambdas: Vec<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ReadoutData {
    input_dim: usize,
    output_dim: usize,
    weights: Vec<f64>,
    intercept: Vec<f64>,
    lambdas: Vec<f64>,
}

impl TryFrom<ReadoutData> for LinearReadout {
    type Error = ConvFeatError;
    fn try_from(d: ReadoutData) -> Result<Self, ConvFeatError> {
        check_positive_size("readout input_dim", d.input_dim)?;
        check_positive_size("readout output_dim", d.output_dim)?;
        check_len(
            "readout weights length (output_dim * input_dim)",
            d.input_dim * d.output_dim,
            d.weights.len(),
        )?;
        check_len("readout intercept length", d.output_dim, d.intercept.len())?;
        check_len("readout lambdas length", d.output_dim, d.lambdas.len())?;
        check_finite_f64("readout weight", &d.weights)?;
        check_finite_f64("readout intercept", &d.intercept)?;
        Ok(Self {
            input_dim: d.input_dim,
            output_dim: d.output_dim,
            weights: d.weights,
            intercept: d.intercept,
            lambdas: d.lambdas,
        })
    }
}

impl LinearReadout {
    /// Feature dimension `m`.
    pub fn input_dim(&self) -> usize {
        self.input_dim
    }

    /// Output dimension `q`.
    pub fn output_dim(&self) -> usize {
        self.output_dim
    }

    /// `A`, row-major `q x m`.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// `b`.
    pub fn intercept(&self) -> &[f64] {
        &self.intercept
    }

    /// The `lambda` chosen for each output.
    pub fn lambdas(&self) -> &[f64] {
        &self.lambdas
    }

    /// `y = b + A f` into `out` (`q` entries). Lengths are the caller's responsibility in release
    /// builds (checked by [`crate::ConvMap::predict`]).
    #[inline]
    pub fn apply(&self, features: &[f32], out: &mut [f64]) {
        debug_assert_eq!(features.len(), self.input_dim);
        for (q, o) in out.iter_mut().enumerate().take(self.output_dim) {
            let row = &self.weights[q * self.input_dim..(q + 1) * self.input_dim];
            let mut acc = [0.0f64; 4];
            let mut rc = row.chunks_exact(4);
            let mut fc = features.chunks_exact(4);
            for (r, f) in (&mut rc).zip(&mut fc) {
                for l in 0..4 {
                    acc[l] += r[l] * f[l] as f64;
                }
            }
            let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
            for (r, f) in rc.remainder().iter().zip(fc.remainder()) {
                s += r * *f as f64;
            }
            *o = self.intercept[q] + s;
        }
    }
}

/// The result of [`fit_readout`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReadoutFit {
    /// The deployed readout.
    pub readout: LinearReadout,
    /// Every grid point's validation scores.
    pub scores: Vec<LambdaScore>,
    /// Validation mean squared error per output of the deployed readout.
    pub validation_mse: Vec<f64>,
    /// Training mean squared error per output of the deployed readout.
    pub training_mse: Vec<f64>,
    /// Features with zero training variance (left out of the fit).
    pub constant_features: usize,
}

/// A feature matrix: `n` rows of `dim` `f32` features (row-major).
#[derive(Debug, Clone, Copy)]
pub struct FeatureRows<'a> {
    /// Row-major `n x dim`.
    pub values: &'a [f32],
    /// Features per row.
    pub dim: usize,
}

impl FeatureRows<'_> {
    fn rows(&self) -> usize {
        self.values.len() / self.dim
    }
}

fn validate_pair(
    what: &'static str,
    x: &FeatureRows<'_>,
    y: &[f64],
    q: usize,
) -> Result<usize, ConvFeatError> {
    check_positive_size("feature dimension", x.dim)?;
    let n = x.rows();
    check_len("features length (n * dim)", n * x.dim, x.values.len())?;
    check_len("targets length (n * outputs)", n * q, y.len())?;
    if n < 2 {
        return Err(ConvFeatError::TooFewSamples {
            what,
            needed: 2,
            got: n,
        });
    }
    check_finite_f32("feature value", x.values)?;
    check_finite_f64("target value", y)?;
    Ok(n)
}

/// Standardised block `rows x m` of `x` starting at row `r0`, in `f64`.
fn standardized_block(
    x: &FeatureRows<'_>,
    r0: usize,
    rows: usize,
    mu: &[f64],
    inv: &[f64],
) -> Mat<f64> {
    let m = x.dim;
    Mat::<f64>::from_fn(rows, m, |i, j| {
        (x.values[(r0 + i) * m + j] as f64 - mu[j]) * inv[j]
    })
}

/// Fits the readout from training features/targets, choosing `lambda` per output on validation.
///
/// `train_y` and `val_y` are row-major `n x outputs`.
pub fn fit_readout(
    train_x: &FeatureRows<'_>,
    train_y: &[f64],
    val_x: &FeatureRows<'_>,
    val_y: &[f64],
    outputs: usize,
    settings: &ReadoutSettings,
) -> Result<ReadoutFit, ConvFeatError> {
    settings.validate()?;
    check_positive_size("outputs", outputs)?;
    let n = validate_pair("readout training set", train_x, train_y, outputs)?;
    let nv = validate_pair("readout validation set", val_x, val_y, outputs)?;
    check_len("validation feature dimension", train_x.dim, val_x.dim)?;
    let (m, q) = (train_x.dim, outputs);

    // Column means and scales (f64, sequential: a fixed summation order).
    let mut mu = vec![0.0f64; m];
    for row in train_x.values.chunks_exact(m) {
        for (a, &v) in mu.iter_mut().zip(row) {
            *a += v as f64;
        }
    }
    mu.iter_mut().for_each(|a| *a /= n as f64);
    let mut var = vec![0.0f64; m];
    for row in train_x.values.chunks_exact(m) {
        for ((a, &v), &u) in var.iter_mut().zip(row).zip(&mu) {
            let c = v as f64 - u;
            *a += c * c;
        }
    }
    let inv: Vec<f64> = var
        .iter()
        .map(|&v| {
            let sd = (v / n as f64).sqrt();
            if sd > 1e-12 {
                1.0 / sd
            } else {
                0.0
            }
        })
        .collect();
    let constant_features = inv.iter().filter(|&&v| v == 0.0).count();
    let mut ybar = vec![0.0f64; q];
    for row in train_y.chunks_exact(q) {
        for (a, &v) in ybar.iter_mut().zip(row) {
            *a += v;
        }
    }
    ybar.iter_mut().for_each(|a| *a /= n as f64);

    // Gram X^T X / n and X^T Yc / n, blocks in parallel, summed in block order.
    let blocks = n.div_ceil(ROW_BLOCK);
    let partials: Vec<(Mat<f64>, Mat<f64>)> = (0..blocks)
        .into_par_iter()
        .map(|b| {
            let r0 = b * ROW_BLOCK;
            let rows = ROW_BLOCK.min(n - r0);
            let xb = standardized_block(train_x, r0, rows, &mu, &inv);
            let yb = Mat::<f64>::from_fn(rows, q, |i, j| train_y[(r0 + i) * q + j] - ybar[j]);
            let mut g = Mat::<f64>::zeros(m, m);
            matmul(
                g.as_mut(),
                Accum::Replace,
                xb.transpose(),
                xb.as_ref(),
                1.0,
                Par::Seq,
            );
            let mut c = Mat::<f64>::zeros(m, q);
            matmul(
                c.as_mut(),
                Accum::Replace,
                xb.transpose(),
                yb.as_ref(),
                1.0,
                Par::Seq,
            );
            (g, c)
        })
        .collect();
    let mut gram = Mat::<f64>::zeros(m, m);
    let mut rhs = Mat::<f64>::zeros(m, q);
    for (g, c) in &partials {
        gram += g;
        rhs += c;
    }
    drop(partials);
    let scale = 1.0 / n as f64;
    gram *= faer::Scale(scale);
    rhs *= faer::Scale(scale);
    for i in 0..m {
        for j in 0..i {
            let s = 0.5 * (gram[(i, j)] + gram[(j, i)]);
            gram[(i, j)] = s;
            gram[(j, i)] = s;
        }
    }
    let rhs_norm = rhs.norm_l2().max(f64::MIN_POSITIVE);
    let xv = standardized_block(val_x, 0, nv, &mu, &inv);

    let solves: Vec<Option<(Mat<f64>, f64)>> = settings
        .lambdas
        .par_iter()
        .map(|&lambda| {
            let mut a = gram.clone();
            for i in 0..m {
                a[(i, i)] += lambda;
            }
            let llt = a.llt(Side::Lower).ok()?;
            let w = llt.solve(&rhs);
            let mut r = rhs.clone();
            matmul(
                r.as_mut(),
                Accum::Add,
                a.as_ref(),
                w.as_ref(),
                -1.0,
                Par::Seq,
            );
            let residual = r.norm_l2() / rhs_norm;
            (residual.is_finite() && w.norm_l2().is_finite()).then_some((w, residual))
        })
        .collect();

    let mut scores = Vec::with_capacity(settings.lambdas.len());
    let mut best: Vec<Option<(usize, f64)>> = vec![None; q];
    for (li, (&lambda, sol)) in settings.lambdas.iter().zip(&solves).enumerate() {
        let Some((w, residual)) = sol else {
            scores.push(LambdaScore {
                lambda,
                validation_mse: None,
                solve_residual: None,
            });
            continue;
        };
        let mut pred = Mat::<f64>::zeros(nv, q);
        matmul(
            pred.as_mut(),
            Accum::Replace,
            xv.as_ref(),
            w.as_ref(),
            1.0,
            Par::Seq,
        );
        let mse: Vec<f64> = (0..q)
            .map(|j| {
                (0..nv)
                    .map(|i| {
                        let e = ybar[j] + pred[(i, j)] - val_y[i * q + j];
                        e * e
                    })
                    .sum::<f64>()
                    / nv as f64
            })
            .collect();
        for j in 0..q {
            if best[j].is_none_or(|(_, b)| mse[j] < b) {
                best[j] = Some((li, mse[j]));
            }
        }
        scores.push(LambdaScore {
            lambda,
            validation_mse: Some(mse),
            solve_residual: Some(*residual),
        });
    }
    let mut weights = vec![0.0f64; q * m];
    let mut intercept = vec![0.0f64; q];
    let mut lambdas = vec![0.0f64; q];
    for j in 0..q {
        let (li, _) = best[j].ok_or_else(|| ConvFeatError::Numerical {
            what: "ridge readout",
            reason: "the Cholesky factorisation failed at every lambda of the grid; \
                     use larger lambdas"
                .into(),
        })?;
        let (w, _) = solves[li]
            .as_ref()
            .expect("scored grid points have a solution");
        lambdas[j] = settings.lambdas[li];
        let row = &mut weights[j * m..(j + 1) * m];
        for (a, r) in row.iter_mut().enumerate() {
            *r = w[(a, j)] * inv[a];
        }
        intercept[j] = ybar[j] - row.iter().zip(&mu).map(|(r, u)| r * u).sum::<f64>();
    }
    let readout = LinearReadout {
        input_dim: m,
        output_dim: q,
        weights,
        intercept,
        lambdas,
    };
    let validation_mse = readout_mse(&readout, val_x, val_y);
    let training_mse = readout_mse(&readout, train_x, train_y);
    Ok(ReadoutFit {
        readout,
        scores,
        validation_mse,
        training_mse,
        constant_features,
    })
}

/// Mean squared error per output of `readout` on `(x, y)`.
pub fn readout_mse(readout: &LinearReadout, x: &FeatureRows<'_>, y: &[f64]) -> Vec<f64> {
    let q = readout.output_dim();
    let n = x.rows();
    let sums = x
        .values
        .par_chunks(x.dim)
        .zip(y.par_chunks(q))
        .map(|(f, t)| {
            let mut p = vec![0.0; q];
            readout.apply(f, &mut p);
            p.iter()
                .zip(t)
                .map(|(a, b)| (a - b) * (a - b))
                .collect::<Vec<f64>>()
        })
        .collect::<Vec<_>>();
    let mut out = vec![0.0; q];
    for s in &sums {
        for (o, v) in out.iter_mut().zip(s) {
            *o += v;
        }
    }
    out.iter().map(|v| v / n.max(1) as f64).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    #[test]
    fn recovers_a_linear_function_and_matches_the_normal_equations() {
        let (n, nv, m) = (3000, 500, 6);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let truth = [0.5, -1.0, 2.0, 0.0, 0.25, 3.0];
        let mut gen = |k: usize| {
            let x: Vec<f32> = (0..k * m)
                .map(|i| {
                    let g: f64 = StandardNormal.sample(&mut rng);
                    (g * (1.0 + (i % m) as f64) + 5.0) as f32
                })
                .collect();
            let y: Vec<f64> = x
                .chunks(m)
                .flat_map(|r| {
                    let lin: f64 = r.iter().zip(&truth).map(|(a, b)| *a as f64 * b).sum();
                    let noise: f64 = StandardNormal.sample(&mut rng);
                    [lin + 1.0 + 0.01 * noise, -lin]
                })
                .collect();
            (x, y)
        };
        let (xt, yt) = gen(n);
        let (xv, yv) = gen(nv);
        let fit = fit_readout(
            &FeatureRows {
                values: &xt,
                dim: m,
            },
            &yt,
            &FeatureRows {
                values: &xv,
                dim: m,
            },
            &yv,
            2,
            &ReadoutSettings::default(),
        )
        .unwrap();
        let a = fit.readout.weights();
        for j in 0..m {
            assert!((a[j] - truth[j]).abs() < 2e-3, "{j}: {}", a[j]);
            assert!((a[m + j] + truth[j]).abs() < 1e-6, "{j}: {}", a[m + j]);
        }
        assert!(fit.validation_mse[0] < 2e-4);
        for s in &fit.scores {
            assert!(s.solve_residual.unwrap() < 1e-10);
        }
    }

    #[test]
    fn constant_features_are_ignored_and_bad_grids_rejected() {
        let m = 3;
        let xt: Vec<f32> = (0..40)
            .flat_map(|i| [i as f32, 7.0, (i * i % 5) as f32])
            .collect();
        let yt: Vec<f64> = (0..40).map(|i| 2.0 * i as f64).collect();
        let rows = FeatureRows {
            values: &xt,
            dim: m,
        };
        let fit = fit_readout(&rows, &yt, &rows, &yt, 1, &ReadoutSettings::default()).unwrap();
        assert_eq!(fit.constant_features, 1);
        assert_eq!(fit.readout.weights()[1], 0.0);
        assert!(fit.training_mse[0] < 1e-6);
        let bad = ReadoutSettings {
            lambdas: vec![1.0, -1.0],
        };
        assert!(matches!(
            fit_readout(&rows, &yt, &rows, &yt, 1, &bad),
            Err(ConvFeatError::OutOfRange { .. })
        ));
    }
}
