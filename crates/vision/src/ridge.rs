//! Linear perception maps `p(z) = W z + b` fitted by ridge regression.
//!
//! Given training pairs `(z_i, y_i)`, `i = 1..N`, with images `z_i ∈ R^P` and labels
//! `y_i = C x_i ∈ R^p`, ridge regression with an unpenalised intercept solves
//!
//! ```text
//! min_{W, b}  sum_i ||W z_i + b - y_i||_2^2 + lambda ||W||_F^2 .
//! ```
//!
//! Minimising over `b` first gives `b = ybar - W zbar` (means over the training set), so with the
//! centred data `Zc = Z - 1 zbar^T` (`N x P`) and `Yc = Y - 1 ybar^T` (`N x p`) the weights are
//!
//! ```text
//! W^T = (Zc^T Zc + lambda I_P)^{-1} Zc^T Yc        (primal, a P x P system)
//!     = Zc^T (Zc Zc^T + lambda I_N)^{-1} Yc        (dual / kernel, an N x N system),
//! ```
//!
//! the two being equal by the push-through identity `(Zc^T Zc + lambda I) Zc^T = Zc^T (Zc Zc^T + lambda I)`.
//! [`RidgeForm::Auto`] picks the smaller system (dual when `N < P`); both are solved by a blocked
//! Cholesky factorisation whose trailing updates run in nalgebra's `gemm`.
//! Validation predictions need no weights in the dual form: `Yv_hat = ybar + (Zv - 1 zbar^T) Zc^T alpha`
//! with `alpha = (Zc Zc^T + lambda I)^{-1} Yc`, so one cross-Gram matrix serves the whole grid.
//!
//! `lambda` is chosen from a grid (for example [`log_spaced`]) by the mean squared validation
//! error; every grid point's validation errors are reported in [`RidgeFit::scores`]. The chosen
//! map is the one fitted on the training set alone (the validation set is not merged back in, so
//! its errors stay honest estimates).
//!
//! The deployed map [`LinearMap`] stores `W` in `f32` (the precision of the images) and `b` in
//! `f64`; it *is* the perception map `p` of the paper, so errors and slopes must be measured with
//! it, not with the `f64` solution.

use std::path::Path;

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::cholesky::{cholesky_lower_in_place, cholesky_solve_in_place};
use crate::error::{check_len, check_positive, checked_product, VisionError};
use crate::io::write_atomically;

/// Which linear system to solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum RidgeForm {
    /// Dual when `N < P`, primal otherwise (the smaller Cholesky factorisation). Default.
    #[default]
    Auto,
    /// Solve the `N x N` kernel system `(Zc Zc^T + lambda I) alpha = Yc`.
    Dual,
    /// Solve the `P x P` normal equations `(Zc^T Zc + lambda I) W^T = Zc^T Yc`.
    Primal,
}

impl RidgeForm {
    fn resolve(self, n_samples: usize, n_features: usize) -> RidgeForm {
        match self {
            RidgeForm::Auto if n_samples < n_features => RidgeForm::Dual,
            RidgeForm::Auto => RidgeForm::Primal,
            other => other,
        }
    }

    fn name(self) -> &'static str {
        match self {
            RidgeForm::Dual => "dual",
            _ => "primal",
        }
    }
}

/// `count` logarithmically spaced values from `min` to `max` inclusive
/// (`min * (max / min)^(k / (count - 1))`); `count = 1` gives `[min]`.
pub fn log_spaced(min: f64, max: f64, count: usize) -> Result<Vec<f64>, VisionError> {
    check_positive("log_spaced min", min)?;
    check_positive("log_spaced max", max)?;
    if count == 0 {
        return Err(VisionError::ZeroSize {
            what: "log_spaced count",
            value: 0,
        });
    }
    if min > max {
        return Err(VisionError::EmptyInterval {
            what: "log_spaced range",
            min,
            max,
        });
    }
    if count == 1 {
        return Ok(vec![min]);
    }
    let (lo, hi) = (min.ln(), max.ln());
    Ok((0..count)
        .map(|k| {
            if k == count - 1 {
                max
            } else {
                (lo + (hi - lo) * k as f64 / (count - 1) as f64).exp()
            }
        })
        .collect())
}

/// A regression data set in row-major slices: `n` samples of `images` (`n x image_len`, `f32`)
/// and `labels` (`n x output_dim`, `f64`).
#[derive(Debug, Clone, Copy)]
pub struct RegressionData<'a> {
    /// Row-major `n x image_len` images.
    pub images: &'a [f32],
    /// Row-major `n x output_dim` labels.
    pub labels: &'a [f64],
    /// Pixels per image `P`.
    pub image_len: usize,
    /// Label dimension `p`.
    pub output_dim: usize,
}

impl RegressionData<'_> {
    /// Number of samples; checks the slice lengths and that every entry is finite.
    fn validate(&self, what: &'static str) -> Result<usize, VisionError> {
        if self.image_len == 0 {
            return Err(VisionError::ZeroSize {
                what: "image_len",
                value: 0,
            });
        }
        if self.output_dim == 0 {
            return Err(VisionError::ZeroSize {
                what: "output_dim",
                value: 0,
            });
        }
        let n = self.images.len() / self.image_len;
        check_len(
            "images length (n * image_len)",
            n * self.image_len,
            self.images.len(),
        )?;
        let n_labels = checked_product("labels length (n * output_dim)", n, self.output_dim)?;
        check_len(
            "labels length (n * output_dim)",
            n_labels,
            self.labels.len(),
        )?;
        if n == 0 {
            return Err(VisionError::Empty { what });
        }
        if let Some(&v) = self.images.iter().find(|v| !v.is_finite()) {
            return Err(VisionError::NotFinite {
                what: "image pixel",
                value: v as f64,
            });
        }
        if let Some(&v) = self.labels.iter().find(|v| !v.is_finite()) {
            return Err(VisionError::NotFinite {
                what: "label",
                value: v,
            });
        }
        Ok(n)
    }
}

/// The `f64` ridge solution `y = w z + b` before rounding to a [`LinearMap`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RidgeWeights {
    /// `p x P` weights.
    pub w: DMatrix<f64>,
    /// Intercept, length `p`.
    pub b: DVector<f64>,
    /// The regularisation weight used.
    pub lambda: f64,
    /// The form actually solved (never `Auto`).
    pub form: RidgeForm,
}

/// Validation errors of one grid point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LambdaScore {
    /// The regularisation weight.
    pub lambda: f64,
    /// Mean over validation samples and outputs of the squared error; `None` if the Cholesky
    /// factorisation failed at this `lambda`.
    pub validation_mse: Option<f64>,
    /// `max_i ||p(z_i) - y_i||_inf` over the validation set (the paper's error norm); `None` if
    /// the factorisation failed.
    pub validation_max_abs: Option<f64>,
}

/// Settings of [`fit_ridge`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RidgeSettings {
    /// Grid of regularisation weights `lambda > 0`. Default: 9 log-spaced values `1e-6 .. 1e2`
    /// (one per decade; noiseless images favour small weights).
    pub lambdas: Vec<f64>,
    /// Primal, dual or automatic. Default [`RidgeForm::Auto`].
    #[serde(default)]
    pub form: RidgeForm,
}

impl Default for RidgeSettings {
    fn default() -> Self {
        Self {
            lambdas: log_spaced(1e-6, 1e2, 9).unwrap_or_else(|_| vec![1.0]),
            form: RidgeForm::Auto,
        }
    }
}

/// The result of [`fit_ridge`]: the chosen map and the whole validation curve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RidgeFit {
    /// The deployed map fitted on the training set at [`RidgeFit::lambda`].
    pub map: LinearMap,
    /// The chosen regularisation weight (smallest validation MSE; first on ties).
    pub lambda: f64,
    /// The form solved.
    pub form: RidgeForm,
    /// Validation errors per grid point, in grid order.
    pub scores: Vec<LambdaScore>,
    /// Mean squared training error of [`RidgeFit::map`].
    pub train_mse: f64,
    /// `max_i ||p(z_i) - y_i||_inf` over the training set for [`RidgeFit::map`].
    pub train_max_abs: f64,
}

/// Centred training data: `zt` is `P x N` with column `i` equal to `z_i - zbar`.
struct Centred {
    zt: DMatrix<f64>,
    zbar: DVector<f64>,
    yc: DMatrix<f64>,
    ybar: DVector<f64>,
}

fn centre(data: &RegressionData<'_>, n: usize) -> Centred {
    let (pix, p) = (data.image_len, data.output_dim);
    let mut zbar = DVector::<f64>::zeros(pix);
    for img in data.images.chunks_exact(pix) {
        for (m, &v) in zbar.iter_mut().zip(img) {
            *m += v as f64;
        }
    }
    zbar /= n as f64;
    // Column-major P x N: column i is image i, contiguous, so this is a straight copy.
    let mut zt = DMatrix::<f64>::zeros(pix, n);
    for (mut col, img) in zt.column_iter_mut().zip(data.images.chunks_exact(pix)) {
        for ((c, &v), &m) in col.iter_mut().zip(img).zip(zbar.iter()) {
            *c = v as f64 - m;
        }
    }
    let mut ybar = DVector::<f64>::zeros(p);
    for y in data.labels.chunks_exact(p) {
        for (m, &v) in ybar.iter_mut().zip(y) {
            *m += v;
        }
    }
    ybar /= n as f64;
    let yc = DMatrix::from_fn(n, p, |i, k| data.labels[i * p + k] - ybar[k]);
    Centred { zt, zbar, yc, ybar }
}

/// `P x M` matrix of images centred by the training mean.
fn centred_by(images: &[f32], pix: usize, zbar: &DVector<f64>) -> DMatrix<f64> {
    let m = images.len() / pix;
    let mut out = DMatrix::<f64>::zeros(pix, m);
    for (mut col, img) in out.column_iter_mut().zip(images.chunks_exact(pix)) {
        for ((c, &v), &mu) in col.iter_mut().zip(img).zip(zbar.iter()) {
            *c = v as f64 - mu;
        }
    }
    out
}

/// `M + lambda I`.
fn shifted(m: &DMatrix<f64>, lambda: f64) -> DMatrix<f64> {
    let mut s = m.clone();
    for i in 0..s.nrows() {
        s[(i, i)] += lambda;
    }
    s
}

/// The per-lambda solver: holds the Gram matrix of the chosen form.
struct Solver {
    form: RidgeForm,
    c: Centred,
    /// Dual: `Zc Zc^T` (N x N). Primal: `Zc^T Zc` (P x P).
    gram: DMatrix<f64>,
    /// Primal only: `Zc^T Yc` (P x p).
    rhs: Option<DMatrix<f64>>,
}

impl Solver {
    fn new(data: &RegressionData<'_>, form: RidgeForm) -> Result<Self, VisionError> {
        let n = data.validate("training set")?;
        let form = form.resolve(n, data.image_len);
        let c = centre(data, n);
        let (gram, rhs) = match form {
            // `transpose() * ` goes through nalgebra's blocked gemm (matrixmultiply);
            // `tr_mul` is a dot product per entry and about 15x slower at this size.
            RidgeForm::Dual => (c.zt.transpose() * &c.zt, None),
            _ => (&c.zt * c.zt.transpose(), Some(&c.zt * &c.yc)),
        };
        Ok(Self { form, c, gram, rhs })
    }

    /// Dual: `alpha` (N x p). Primal: `W^T` (P x p).
    fn coefficients(&self, lambda: f64) -> Result<DMatrix<f64>, VisionError> {
        let mut factor = shifted(&self.gram, lambda);
        cholesky_lower_in_place(&mut factor).map_err(|_| VisionError::NotPositiveDefinite {
            form: self.form.name(),
            lambda,
        })?;
        let mut x = match &self.rhs {
            None => self.c.yc.clone(),
            Some(rhs) => rhs.clone(),
        };
        cholesky_solve_in_place(&factor, &mut x);
        Ok(x)
    }

    fn weights(&self, lambda: f64, coef: &DMatrix<f64>) -> RidgeWeights {
        // W^T (P x p).
        let wt = match self.form {
            RidgeForm::Dual => &self.c.zt * coef,
            _ => coef.clone(),
        };
        let w = wt.transpose();
        let b = &self.c.ybar - &w * &self.c.zbar;
        RidgeWeights {
            w,
            b,
            lambda,
            form: self.form,
        }
    }
}

/// Solves ridge regression with an unpenalised intercept at one `lambda > 0` (see the module
/// docs for the maths).
pub fn ridge_solve(
    train: &RegressionData<'_>,
    lambda: f64,
    form: RidgeForm,
) -> Result<RidgeWeights, VisionError> {
    check_positive("ridge lambda", lambda)?;
    let solver = Solver::new(train, form)?;
    let coef = solver.coefficients(lambda)?;
    Ok(solver.weights(lambda, &coef))
}

/// Mean squared error and max inf-norm error of `pred` (row-major `m x p`) against `labels`.
fn errors(pred: &[f64], labels: &[f64]) -> (f64, f64) {
    let mut sq = 0.0;
    let mut max_abs: f64 = 0.0;
    for (a, b) in pred.iter().zip(labels) {
        let e = a - b;
        sq += e * e;
        max_abs = max_abs.max(e.abs());
    }
    (sq / pred.len() as f64, max_abs)
}

/// Fits ridge regression for every `lambda` in `settings.lambdas`, scores each on `validation`,
/// and returns the map with the smallest validation mean squared error (fitted on `train`).
pub fn fit_ridge(
    train: &RegressionData<'_>,
    validation: &RegressionData<'_>,
    settings: &RidgeSettings,
) -> Result<RidgeFit, VisionError> {
    if settings.lambdas.is_empty() {
        return Err(VisionError::Empty {
            what: "ridge lambda grid",
        });
    }
    for &l in &settings.lambdas {
        check_positive("ridge lambda", l)?;
    }
    let nv = validation.validate("validation set")?;
    check_len(
        "validation image_len",
        train.image_len,
        validation.image_len,
    )?;
    check_len(
        "validation output_dim",
        train.output_dim,
        validation.output_dim,
    )?;
    let solver = Solver::new(train, settings.form)?;
    let (pix, p) = (train.image_len, train.output_dim);
    let zvt = centred_by(validation.images, pix, &solver.c.zbar);
    // Dual: cross-Gram (Zv - zbar) Zc^T, Nv x N, shared by the whole grid.
    let cross = match solver.form {
        RidgeForm::Dual => Some(zvt.transpose() * &solver.c.zt),
        _ => None,
    };
    // Each grid point is independent: solve them in parallel, then score and select
    // sequentially in grid order (so the result does not depend on the thread count).
    let coefs: Vec<Result<DMatrix<f64>, VisionError>> = settings
        .lambdas
        .par_iter()
        .map(|&lambda| solver.coefficients(lambda))
        .collect();
    let mut scores = Vec::with_capacity(settings.lambdas.len());
    let mut best: Option<(usize, f64, DMatrix<f64>)> = None;
    let mut pred = vec![0.0; nv * p];
    for (idx, (&lambda, coef)) in settings.lambdas.iter().zip(coefs).enumerate() {
        let coef = match coef {
            Ok(c) => c,
            Err(VisionError::NotPositiveDefinite { .. }) => {
                scores.push(LambdaScore {
                    lambda,
                    validation_mse: None,
                    validation_max_abs: None,
                });
                continue;
            }
            Err(e) => return Err(e),
        };
        // Centred validation predictions, Nv x p.
        let centred_pred = match &cross {
            Some(k) => k * &coef,
            None => zvt.tr_mul(&coef),
        };
        for i in 0..nv {
            for k in 0..p {
                pred[i * p + k] = centred_pred[(i, k)] + solver.c.ybar[k];
            }
        }
        let (mse, max_abs) = errors(&pred, validation.labels);
        scores.push(LambdaScore {
            lambda,
            validation_mse: Some(mse),
            validation_max_abs: Some(max_abs),
        });
        if best.as_ref().is_none_or(|(_, m, _)| mse < *m) {
            best = Some((idx, mse, coef));
        }
    }
    let (idx, _, coef) = best.ok_or(VisionError::NotPositiveDefinite {
        form: solver.form.name(),
        lambda: settings.lambdas[settings.lambdas.len() - 1],
    })?;
    let lambda = settings.lambdas[idx];
    let weights = solver.weights(lambda, &coef);
    let map = LinearMap::from_weights(&weights)?;
    let n = train.images.len() / pix;
    let mut train_pred = vec![0.0; n * p];
    for (img, y) in train
        .images
        .chunks_exact(pix)
        .zip(train_pred.chunks_exact_mut(p))
    {
        map.predict(img, y)?;
    }
    let (train_mse, train_max_abs) = errors(&train_pred, train.labels);
    Ok(RidgeFit {
        map,
        lambda,
        form: solver.form,
        scores,
        train_mse,
        train_max_abs,
    })
}

/// A deployed linear perception map `p(z) = W z + b`: `W` is `output_dim x input_dim`,
/// row-major, in `f32`; `b` is in `f64`.
///
/// Serialises as `{output_dim, input_dim, w, b}`; deserialising checks the shapes and finiteness.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LinearMapData")]
pub struct LinearMap {
    output_dim: usize,
    input_dim: usize,
    w: Vec<f32>,
    b: Vec<f64>,
}

/// Unvalidated mirror of [`LinearMap`] for deserialisation.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LinearMapData {
    output_dim: usize,
    input_dim: usize,
    w: Vec<f32>,
    b: Vec<f64>,
}

impl TryFrom<LinearMapData> for LinearMap {
    type Error = VisionError;
    fn try_from(d: LinearMapData) -> Result<Self, VisionError> {
        LinearMap::new(d.output_dim, d.input_dim, d.w, d.b)
    }
}

/// Lanes of the blocked dot product: 32 independent `f32` accumulators (8 SSE or 4 AVX
/// registers), enough independent add chains to hide the floating-point add latency.
const DOT_LANES: usize = 32;
/// Chunks of [`DOT_LANES`] per block: each lane sums `DOT_BLOCK` products before the block sum
/// is added to an `f64` total.
const DOT_BLOCK: usize = 4;

/// `sum_j a_j b_j` with `f32` products summed in 32 independent lanes (so the loop vectorises)
/// within blocks of 128 elements, block sums accumulated in `f64`. Rounding error at most about
/// `12 u_32 sum_j |a_j b_j|` (`u_32 = 2^-24`: the product, 4 additions per lane, 5 pairwise
/// levels, the conversion), far below the `f32` rounding of the pixels themselves.
#[inline]
fn dot_f32(a: &[f32], b: &[f32]) -> f64 {
    let (ca, ra) = a.as_chunks::<DOT_LANES>();
    let (cb, rb) = b.as_chunks::<DOT_LANES>();
    let mut total = 0.0f64;
    for (ba, bb) in ca.chunks(DOT_BLOCK).zip(cb.chunks(DOT_BLOCK)) {
        let mut acc = [0.0f32; DOT_LANES];
        for (xa, xb) in ba.iter().zip(bb) {
            for l in 0..DOT_LANES {
                acc[l] += xa[l] * xb[l];
            }
        }
        // Pairwise reduction of the lanes.
        let mut width = DOT_LANES;
        while width > 1 {
            width /= 2;
            for l in 0..width {
                acc[l] += acc[l + width];
            }
        }
        total += acc[0] as f64;
    }
    for (&x, &y) in ra.iter().zip(rb) {
        total += x as f64 * y as f64;
    }
    total
}

impl LinearMap {
    /// A map from its parts; `w` is row-major `output_dim x input_dim`.
    pub fn new(
        output_dim: usize,
        input_dim: usize,
        w: Vec<f32>,
        b: Vec<f64>,
    ) -> Result<Self, VisionError> {
        if output_dim == 0 {
            return Err(VisionError::ZeroSize {
                what: "linear map output_dim",
                value: 0,
            });
        }
        if input_dim == 0 {
            return Err(VisionError::ZeroSize {
                what: "linear map input_dim",
                value: 0,
            });
        }
        let len = checked_product("linear map output_dim * input_dim", output_dim, input_dim)?;
        check_len("linear map w (output_dim * input_dim)", len, w.len())?;
        check_len("linear map b (output_dim)", output_dim, b.len())?;
        if let Some(&v) = w.iter().find(|v| !v.is_finite()) {
            return Err(VisionError::NotFinite {
                what: "linear map weight",
                value: v as f64,
            });
        }
        if let Some(&v) = b.iter().find(|v| !v.is_finite()) {
            return Err(VisionError::NotFinite {
                what: "linear map intercept",
                value: v,
            });
        }
        Ok(Self {
            output_dim,
            input_dim,
            w,
            b,
        })
    }

    /// Rounds an `f64` ridge solution to a deployed map (`W` to `f32`).
    pub fn from_weights(weights: &RidgeWeights) -> Result<Self, VisionError> {
        let (p, pix) = weights.w.shape();
        let mut w = Vec::with_capacity(p * pix);
        for k in 0..p {
            w.extend(weights.w.row(k).iter().map(|&v| v as f32));
        }
        LinearMap::new(p, pix, w, weights.b.iter().copied().collect())
    }

    /// Output dimension `p`.
    pub fn output_dim(&self) -> usize {
        self.output_dim
    }

    /// Input dimension `P` (pixels).
    pub fn input_dim(&self) -> usize {
        self.input_dim
    }

    /// Row-major `p x P` weights.
    pub fn weights(&self) -> &[f32] {
        &self.w
    }

    /// Intercept `b`.
    pub fn intercept(&self) -> &[f64] {
        &self.b
    }

    /// `y = W z + b` (hot path: one blocked `f32` dot product per output, no allocation).
    pub fn predict(&self, z: &[f32], y: &mut [f64]) -> Result<(), VisionError> {
        check_len("perception input z", self.input_dim, z.len())?;
        check_len("perception output y", self.output_dim, y.len())?;
        for ((out, row), &b) in y
            .iter_mut()
            .zip(self.w.chunks_exact(self.input_dim))
            .zip(&self.b)
        {
            *out = b + dot_f32(row, z);
        }
        Ok(())
    }

    /// `y_k = b_k + sum_i gy[i] sum_j W_k[i, j] gx[j]` for an image given by its separable
    /// factors `z[i * width + j] = gy[i] * gx[j]` (see
    /// [`crate::camera::BlurryCircleCamera::separable_factors`]); equal to
    /// [`LinearMap::predict`] on the noiseless image up to rounding. Requires
    /// `gx.len() * gy.len() == input_dim`.
    pub fn predict_separable(
        &self,
        gx: &[f64],
        gy: &[f64],
        y: &mut [f64],
    ) -> Result<(), VisionError> {
        check_len("gx.len() * gy.len()", self.input_dim, gx.len() * gy.len())?;
        check_len("perception output y", self.output_dim, y.len())?;
        let width = gx.len();
        if width == 0 {
            return Err(VisionError::ZeroSize {
                what: "gx length",
                value: 0,
            });
        }
        for ((out, row), &b) in y
            .iter_mut()
            .zip(self.w.chunks_exact(self.input_dim))
            .zip(&self.b)
        {
            let mut acc = 0.0;
            for (wr, &g) in row.chunks_exact(width).zip(gy) {
                let mut inner = [0.0f64; 4];
                let mut cw = wr.chunks_exact(4);
                let mut cg = gx.chunks_exact(4);
                for (sw, sg) in (&mut cw).zip(&mut cg) {
                    for l in 0..4 {
                        inner[l] += sw[l] as f64 * sg[l];
                    }
                }
                let mut s = (inner[0] + inner[1]) + (inner[2] + inner[3]);
                for (&w, &x) in cw.remainder().iter().zip(cg.remainder()) {
                    s += w as f64 * x;
                }
                acc += g * s;
            }
            *out = b + acc;
        }
        Ok(())
    }

    /// Writes the map as JSON to `path` atomically (temporary file in the same directory, then
    /// rename).
    pub fn save_json(&self, path: &Path) -> Result<(), VisionError> {
        write_atomically(path, |file| {
            let mut writer = std::io::BufWriter::new(file);
            serde_json::to_writer(&mut writer, self).map_err(|source| VisionError::Json {
                path: path.to_path_buf(),
                source,
            })?;
            std::io::Write::flush(&mut writer).map_err(|source| VisionError::Io {
                path: path.to_path_buf(),
                source,
            })
        })
    }

    /// Reads a map written by [`LinearMap::save_json`] (validating it).
    pub fn load_json(path: &Path) -> Result<Self, VisionError> {
        let file = std::fs::File::open(path).map_err(|source| VisionError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        serde_json::from_reader(std::io::BufReader::new(file)).map_err(|source| VisionError::Json {
            path: path.to_path_buf(),
            source,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    struct Owned {
        images: Vec<f32>,
        labels: Vec<f64>,
        pix: usize,
        p: usize,
    }

    impl Owned {
        fn data(&self) -> RegressionData<'_> {
            RegressionData {
                images: &self.images,
                labels: &self.labels,
                image_len: self.pix,
                output_dim: self.p,
            }
        }
    }

    /// Random data with labels from a known affine map plus noise.
    fn random(n: usize, pix: usize, p: usize, noise: f64, seed: u64) -> Owned {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let images: Vec<f32> = (0..n * pix)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect();
        let mut truth = ChaCha8Rng::seed_from_u64(1000);
        let w: Vec<f64> = (0..p * pix)
            .map(|_| truth.random_range(-1.0..1.0))
            .collect();
        let b: Vec<f64> = (0..p).map(|k| 0.5 + k as f64).collect();
        let mut labels = Vec::with_capacity(n * p);
        for img in images.chunks_exact(pix) {
            for k in 0..p {
                let mut y = b[k];
                for j in 0..pix {
                    y += w[k * pix + j] * img[j] as f64;
                }
                labels.push(y + noise * rng.random_range(-1.0..1.0));
            }
        }
        Owned {
            images,
            labels,
            pix,
            p,
        }
    }

    /// Reference: the ridge problem with an explicit unpenalised intercept column, solved by the
    /// augmented normal equations [Z 1]^T [Z 1] + diag(lambda I, 0), in a different
    /// decomposition (LU), without any centring.
    fn augmented_reference(d: &Owned, lambda: f64) -> (DMatrix<f64>, DVector<f64>) {
        let n = d.images.len() / d.pix;
        let a = DMatrix::from_fn(n, d.pix + 1, |i, j| {
            if j < d.pix {
                d.images[i * d.pix + j] as f64
            } else {
                1.0
            }
        });
        let y = DMatrix::from_fn(n, d.p, |i, k| d.labels[i * d.p + k]);
        let mut m = a.transpose() * &a;
        for j in 0..d.pix {
            m[(j, j)] += lambda;
        }
        let sol = m.lu().solve(&(a.transpose() * y)).expect("nonsingular");
        let w = sol.rows(0, d.pix).transpose();
        let b = sol.row(d.pix).transpose();
        (w, b)
    }

    #[test]
    fn dual_and_primal_match_augmented_reference() {
        // Both N < P and N > P, so Auto exercises both forms.
        for &(n, pix) in &[(12, 30), (40, 9)] {
            let d = random(n, pix, 2, 0.1, 5);
            for &lambda in &[1e-3, 0.5, 20.0] {
                let (w_ref, b_ref) = augmented_reference(&d, lambda);
                for form in [RidgeForm::Dual, RidgeForm::Primal, RidgeForm::Auto] {
                    let sol = ridge_solve(&d.data(), lambda, form).unwrap();
                    // Well-conditioned systems of size < 50 (condition number below ~1e6 at
                    // lambda = 1e-3) solved in f64: agreement to 1e-8 absolute.
                    let dw = (&sol.w - &w_ref).abs().max();
                    let db = (&sol.b - &b_ref).abs().max();
                    assert!(
                        dw < 1e-8 && db < 1e-8,
                        "n={n} P={pix} l={lambda} {form:?}: {dw} {db}"
                    );
                }
            }
        }
    }

    #[test]
    fn exact_interpolation_limit() {
        // N <= P generic data: as lambda -> 0 the dual solution interpolates the training
        // labels exactly (minimum-norm interpolant). The residual is lambda * alpha, so at
        // lambda = 1e-9 it is ~1e-9 times |alpha| (alpha ~ Yc / sigma_min^2, a few units here).
        let d = random(10, 50, 2, 0.5, 9);
        let sol = ridge_solve(&d.data(), 1e-9, RidgeForm::Dual).unwrap();
        for (i, img) in d.images.chunks_exact(d.pix).enumerate() {
            let z = DVector::from_iterator(d.pix, img.iter().map(|&v| v as f64));
            let y = &sol.w * z + &sol.b;
            for k in 0..d.p {
                assert!((y[k] - d.labels[i * d.p + k]).abs() < 1e-6, "sample {i}");
            }
        }
    }

    #[test]
    fn intercept_is_not_penalised() {
        // Labels = constant + exactly zero dependence on the images: for any lambda the fit must
        // return W = 0 and b = the constant (a penalised intercept would shrink b towards 0).
        let mut d = random(30, 8, 2, 0.0, 11);
        for (i, y) in d.labels.iter_mut().enumerate() {
            *y = if i % 2 == 0 { 7.5 } else { -3.25 };
        }
        for form in [RidgeForm::Dual, RidgeForm::Primal] {
            let sol = ridge_solve(&d.data(), 100.0, form).unwrap();
            // Centred labels are exactly zero, so W is exactly zero and b = ybar up to the
            // rounding of the label mean.
            assert!(sol.w.abs().max() < 1e-12);
            assert!((sol.b[0] - 7.5).abs() < 1e-12 && (sol.b[1] + 3.25).abs() < 1e-12);
        }
        // Shifting every image by a constant vector changes b but not W or the predictions.
        let d0 = random(25, 6, 1, 0.1, 13);
        let mut d1 = random(25, 6, 1, 0.1, 13);
        for img in d1.images.chunks_exact_mut(6) {
            for (j, v) in img.iter_mut().enumerate() {
                *v += 0.25 * j as f32; // exactly representable shift, exact f32 addition
            }
        }
        let s0 = ridge_solve(&d0.data(), 0.3, RidgeForm::Primal).unwrap();
        let s1 = ridge_solve(&d1.data(), 0.3, RidgeForm::Primal).unwrap();
        assert!((&s0.w - &s1.w).abs().max() < 1e-9);
        let shift: f64 = (0..6).map(|j| s1.w[(0, j)] * 0.25 * j as f64).sum();
        assert!((s0.b[0] - (s1.b[0] + shift)).abs() < 1e-9);
    }

    #[test]
    fn fit_ridge_reports_grid_and_picks_the_minimum() {
        let train = random(60, 20, 2, 0.3, 21);
        let val = random(40, 20, 2, 0.3, 22);
        let settings = RidgeSettings {
            lambdas: log_spaced(1e-3, 1e3, 7).unwrap(),
            form: RidgeForm::Auto,
        };
        let fit = fit_ridge(&train.data(), &val.data(), &settings).unwrap();
        assert_eq!(fit.scores.len(), 7);
        assert_eq!(fit.form, RidgeForm::Primal);
        let best = fit
            .scores
            .iter()
            .map(|s| s.validation_mse.unwrap())
            .fold(f64::INFINITY, f64::min);
        let chosen = fit.scores.iter().find(|s| s.lambda == fit.lambda).unwrap();
        assert_eq!(chosen.validation_mse.unwrap(), best);
        // Independent check of the reported validation error at the chosen lambda: recompute
        // it with the deployed f32 map. Differences come from rounding W to f32 (relative 2^-24
        // of |W||z| ~ 1e-6 here), so the MSEs agree to 1e-4 relative.
        let mut y = [0.0; 2];
        let mut sq = 0.0;
        for (img, lab) in val.images.chunks_exact(20).zip(val.labels.chunks_exact(2)) {
            fit.map.predict(img, &mut y).unwrap();
            sq += (y[0] - lab[0]).powi(2) + (y[1] - lab[1]).powi(2);
        }
        let mse = sq / 80.0;
        assert!((mse / best - 1.0).abs() < 1e-4, "{mse} vs {best}");
        // The data are linear with noise 0.3 / sqrt(3) per label, so the best validation MSE
        // is near the noise variance 0.03, far below the label variance (~ 20 / 3 ~ 6.7).
        assert!(best < 0.2, "best validation mse {best}");
        // Dual on the same data gives the same curve (same maths, other system).
        let dual = fit_ridge(
            &train.data(),
            &val.data(),
            &RidgeSettings {
                form: RidgeForm::Dual,
                ..settings.clone()
            },
        )
        .unwrap();
        for (a, b) in dual.scores.iter().zip(&fit.scores) {
            let (a, b) = (a.validation_mse.unwrap(), b.validation_mse.unwrap());
            assert!((a - b).abs() < 1e-8 * b.max(1.0));
        }
    }

    #[test]
    fn predict_matches_f64_matvec() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for &pix in &[4096usize, 100, 7] {
            let w: Vec<f32> = (0..2 * pix)
                .map(|_| rng.random_range(-1.0f32..1.0))
                .collect();
            let z: Vec<f32> = (0..pix).map(|_| rng.random_range(0.0f32..1.0)).collect();
            let map = LinearMap::new(2, pix, w.clone(), vec![0.5, -0.25]).unwrap();
            let mut y = [0.0; 2];
            map.predict(&z, &mut y).unwrap();
            for k in 0..2 {
                let row = &w[k * pix..(k + 1) * pix];
                let exact: f64 = 0.5 - 0.75 * k as f64
                    + row
                        .iter()
                        .zip(&z)
                        .map(|(&a, &b)| a as f64 * b as f64)
                        .sum::<f64>();
                let abs_sum: f64 = row
                    .iter()
                    .zip(&z)
                    .map(|(&a, &b)| (a * b).abs() as f64)
                    .sum();
                // Blocked f32 summation: each lane adds 8 products, then 3 pairwise levels;
                // error <= ~12 u_32 sum |w z| (u_32 = 2^-24).
                let tol = 12.0 * (f32::EPSILON as f64 / 2.0) * abs_sum + 1e-12;
                assert!((y[k] - exact).abs() <= tol, "P={pix}: {} vs {exact}", y[k]);
            }
        }
    }

    #[test]
    fn predict_separable_matches_rendered_image() {
        use crate::camera::{BlurryCircleCamera, Camera, CameraConfig};
        let cam = BlurryCircleCamera::new(CameraConfig {
            width: 40,
            height: 24,
            ..CameraConfig::default()
        })
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let pix = cam.image_len();
        let w: Vec<f32> = (0..2 * pix)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect();
        let map = LinearMap::new(2, pix, w, vec![1.0, 2.0]).unwrap();
        let (mut gx, mut gy) = (vec![0.0; 40], vec![0.0; 24]);
        let mut z = vec![0.0f32; pix];
        for pos in [[0.1, 0.2], [-1.3, 0.7]] {
            cam.separable_factors(&pos, &mut gx, &mut gy).unwrap();
            cam.render(&pos, None, &mut z).unwrap();
            let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
            map.predict_separable(&gx, &gy, &mut a).unwrap();
            map.predict(&z, &mut b).unwrap();
            // Rendered pixels carry <= 3 u_32 relative rounding and predict adds <= 12 u_32 of
            // sum |w z|; |w| <= 1 so sum |w z| <= sum z.
            let sum_z: f64 = z.iter().map(|&v| v as f64).sum();
            for k in 0..2 {
                assert!((a[k] - b[k]).abs() <= 15.0 * f32::EPSILON as f64 * sum_z + 1e-12);
            }
        }
    }

    #[test]
    fn json_round_trip_is_atomic_and_validated() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("map.json");
        // Awkward values: an f64 that serde_json's default (non-round-trip) parser misreads by
        // one ulp, and f32 with long shortest representations, including a subnormal.
        let map = LinearMap::new(
            2,
            3,
            vec![0.1, 0.2, 1.0 / 3.0, -1.0, 1e-7, f32::MIN_POSITIVE / 3.0],
            vec![0.014555858543984525, 1.0 / 3.0],
        )
        .unwrap();
        map.save_json(&path).unwrap();
        // Regression (issue 7, item 8): the map was written with mode 0600 (tempfile's default);
        // it must get the mode the umask gives a new file, like every other output.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let reference = dir.path().join("reference");
            std::fs::File::create(&reference).unwrap();
            let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode(&path), mode(&reference));
            std::fs::remove_file(&reference).unwrap();
        }
        // Shortest round-trip formatting plus the float_roundtrip parser: exact (structural).
        assert_eq!(LinearMap::load_json(&path).unwrap(), map);
        // No temporary files left behind.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        let bad = r#"{"output_dim":2,"input_dim":3,"w":[1,2,3],"b":[0,0]}"#;
        assert!(serde_json::from_str::<LinearMap>(bad).is_err());
    }

    #[test]
    fn bad_inputs_are_rejected() {
        let d = random(5, 4, 1, 0.0, 1);
        assert!(ridge_solve(&d.data(), 0.0, RidgeForm::Auto).is_err());
        assert!(ridge_solve(&d.data(), f64::NAN, RidgeForm::Auto).is_err());
        let short = RegressionData {
            labels: &d.labels[..4],
            ..d.data()
        };
        assert!(matches!(
            ridge_solve(&short, 1.0, RidgeForm::Auto),
            Err(VisionError::DimensionMismatch { .. })
        ));
        let empty = RegressionData {
            images: &[],
            labels: &[],
            ..d.data()
        };
        assert!(matches!(
            ridge_solve(&empty, 1.0, RidgeForm::Auto),
            Err(VisionError::Empty { .. })
        ));
        let mut nan = random(5, 4, 1, 0.0, 1);
        nan.images[3] = f32::NAN;
        assert!(matches!(
            ridge_solve(&nan.data(), 1.0, RidgeForm::Auto),
            Err(VisionError::NotFinite { .. })
        ));
        assert!(fit_ridge(
            &d.data(),
            &d.data(),
            &RidgeSettings {
                lambdas: vec![],
                form: RidgeForm::Auto
            }
        )
        .is_err());
        assert!(matches!(
            LinearMap::new(usize::MAX, 2, vec![], vec![]),
            Err(VisionError::TooLarge { .. })
        ));
        let map = LinearMap::new(1, 4, vec![0.0; 4], vec![0.0]).unwrap();
        assert!(map.predict(&[0.0; 3], &mut [0.0]).is_err());
        assert!(map
            .predict_separable(&[0.0; 3], &[0.0; 1], &mut [0.0])
            .is_err());
        assert!(log_spaced(1.0, 0.1, 3).is_err());
        let grid = log_spaced(1e-2, 1e2, 5).unwrap();
        for (g, want) in grid.iter().zip([1e-2, 1e-1, 1.0, 1e1, 1e2]) {
            assert!((g / want - 1.0).abs() < 1e-14);
        }
    }
}
