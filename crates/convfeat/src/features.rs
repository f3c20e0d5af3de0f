//! The single-layer convolutional representation of Coates and Ng (2012): contrast-normalised
//! patches, ZCA whitening, a spherical k-means dictionary, convolution, ReLU, max pooling.
//!
//! For an image of `H x W` pixels (0-255) and every patch position `(py, px)` on a grid of stride
//! `s` (`ny = (H - p) / s + 1` rows, `nx = (W - p) / s + 1` columns), with the contrast-normalised
//! patch `x~` (see [`crate::patches`]), the whitening `P, m` and the dictionary `D` (`K x d`),
//! filter `k` responds
//!
//! ```text
//! f_k(py, px) = max(0, D_k^T P (x~ - m) - alpha) = max(0, G_k^T x~ - c_k - alpha),
//!     G = D P (the whitened filters),  c = G m,
//! ```
//!
//! (`alpha = 0` is the ReLU; `alpha > 0` the soft-threshold encoder of Coates and Ng). The
//! feature vector is the maximum of each `f_k` over each cell of an `R x C` grid of regions of the
//! `ny x nx` response map: cell `(i, j)` covers rows `floor(i ny / R) .. floor((i+1) ny / R)` and
//! columns `floor(j nx / C) .. floor((j+1) nx / C)`; entry `k R C + i C + j` (filter-major). As
//! the ReLU is monotone, `max_cell max(0, v - alpha) = max(0, max_cell v - alpha)`: the code pools
//! first.
//!
//! # How it is computed
//! Per image, the patches are laid out as the columns of an `ny nx x d` matrix (im2col, column
//! `dy p + dx` is a strided copy of the image), normalised column-wise in `f32` (two passes: mean,
//! then the centred sum of squares), and multiplied by `G^T` (`d x K`) with faer's GEMM (one image
//! per thread; rayon over images). The result does not depend on the number of threads: each
//! image's features are computed by the same sequential code.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{check_finite_f64, check_len, check_positive_size, ConvFeatError};
use crate::kmeans::{spherical_kmeans, KMeansReport, KMeansSettings};
use crate::patches::{
    check_pixels, sample_normalized_patches, ImageStack, Pixel, CONTRAST_EPSILON,
};
use crate::whiten::{Whitening, ZCA_EPSILON};

/// Settings of [`FeatureExtractor::fit`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FeatureSettings {
    /// Patch side `p` (default 6).
    pub patch: usize,
    /// Number of filters `K` (default 32).
    pub filters: usize,
    /// Convolution stride `s` (default 1).
    pub stride: usize,
    /// Max-pooling grid `[rows, cols]` (default `[4, 4]`).
    pub pooling: [usize; 2],
    /// Encoder threshold `alpha >= 0`: `0` is the ReLU (default), `> 0` the soft threshold.
    pub alpha: f64,
    /// Contrast-normalisation constant on 0-255 values (default 10).
    pub contrast_epsilon: f64,
    /// ZCA regularisation (default 0.1).
    pub whitening_epsilon: f64,
    /// Random patches for the whitening and the dictionary (default 100,000).
    pub dictionary_patches: usize,
    /// Spherical k-means iterations (default 10).
    pub kmeans_iterations: usize,
    /// Seed of the patch sample and of the initial atoms.
    pub seed: u64,
}

impl Default for FeatureSettings {
    fn default() -> Self {
        Self {
            patch: 6,
            filters: 32,
            stride: 1,
            pooling: [4, 4],
            alpha: 0.0,
            contrast_epsilon: CONTRAST_EPSILON,
            whitening_epsilon: ZCA_EPSILON,
            dictionary_patches: 100_000,
            kmeans_iterations: 10,
            seed: 0,
        }
    }
}

impl FeatureSettings {
    /// Checks every field (sizes positive, `alpha >= 0`, epsilons `> 0`, all finite).
    pub fn validate(&self) -> Result<(), ConvFeatError> {
        check_positive_size("features.patch", self.patch)?;
        check_positive_size("features.filters", self.filters)?;
        check_positive_size("features.stride", self.stride)?;
        check_positive_size("features.pooling rows", self.pooling[0])?;
        check_positive_size("features.pooling cols", self.pooling[1])?;
        check_positive_size("features.dictionary_patches", self.dictionary_patches)?;
        check_positive_size("features.kmeans_iterations", self.kmeans_iterations)?;
        if self.patch < 2 {
            return Err(ConvFeatError::OutOfRange {
                what: "features.patch",
                value: self.patch.to_string(),
                expected: "at least 2 (a contrast-normalised 1 x 1 patch is always 0)".into(),
            });
        }
        if !(self.alpha.is_finite() && self.alpha >= 0.0) {
            return Err(ConvFeatError::OutOfRange {
                what: "features.alpha",
                value: self.alpha.to_string(),
                expected: "a finite number >= 0 (0 = ReLU)".into(),
            });
        }
        for (what, v) in [
            ("features.contrast_epsilon", self.contrast_epsilon),
            ("features.whitening_epsilon", self.whitening_epsilon),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConvFeatError::OutOfRange {
                    what,
                    value: v.to_string(),
                    expected: "a finite number > 0".into(),
                });
            }
        }
        if self.dictionary_patches < self.filters.max(2) {
            return Err(ConvFeatError::OutOfRange {
                what: "features.dictionary_patches",
                value: self.dictionary_patches.to_string(),
                expected: format!("at least features.filters = {}", self.filters.max(2)),
            });
        }
        Ok(())
    }
}

/// What fitting the extractor did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureFitReport {
    /// Patches sampled.
    pub patches: usize,
    /// Eigenvalues of the normalised-patch covariance (nondecreasing).
    pub covariance_eigenvalues: Vec<f64>,
    /// The k-means run.
    pub kmeans: KMeansReport,
}

/// A fitted feature extractor for images of one size.
///
/// Serialises its defining data (sizes, whitening, dictionary); the whitened filters are
/// recomputed on load by the same code, so a reloaded extractor gives bit-identical features.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "ExtractorData", into = "ExtractorData")]
pub struct FeatureExtractor {
    data: ExtractorData,
    geometry: Geometry,
    /// `G^T`, `d x K` (column `k` is filter `k`).
    filters_t: Mat<f32>,
    /// `c_k + alpha`.
    offsets: Vec<f32>,
}

impl PartialEq for FeatureExtractor {
    fn eq(&self, other: &Self) -> bool {
        self.data == other.data
    }
}

/// The defining data of a [`FeatureExtractor`] (what is saved).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtractorData {
    /// Image rows `H`.
    pub height: usize,
    /// Image columns `W`.
    pub width: usize,
    /// Patch side `p`.
    pub patch: usize,
    /// Stride `s`.
    pub stride: usize,
    /// Pooling grid `[R, C]`.
    pub pooling: [usize; 2],
    /// Encoder threshold.
    pub alpha: f64,
    /// Contrast-normalisation constant.
    pub contrast_epsilon: f64,
    /// ZCA whitening.
    pub whitening: Whitening,
    /// Dictionary `D`, row-major `K x d`, unit rows.
    pub dictionary: Vec<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Geometry {
    ny: usize,
    nx: usize,
}

impl TryFrom<ExtractorData> for FeatureExtractor {
    type Error = ConvFeatError;
    fn try_from(d: ExtractorData) -> Result<Self, ConvFeatError> {
        FeatureExtractor::from_data(d)
    }
}

impl From<FeatureExtractor> for ExtractorData {
    fn from(e: FeatureExtractor) -> Self {
        e.data
    }
}

fn geometry(
    height: usize,
    width: usize,
    patch: usize,
    stride: usize,
    pooling: [usize; 2],
) -> Result<Geometry, ConvFeatError> {
    check_positive_size("image height", height)?;
    check_positive_size("image width", width)?;
    check_positive_size("patch", patch)?;
    check_positive_size("stride", stride)?;
    if height < patch || width < patch {
        return Err(ConvFeatError::ImageTooSmall {
            height,
            width,
            patch,
        });
    }
    let ny = (height - patch) / stride + 1;
    let nx = (width - patch) / stride + 1;
    if pooling[0] == 0 || pooling[1] == 0 || pooling[0] > ny || pooling[1] > nx {
        return Err(ConvFeatError::PoolingTooFine {
            rows: pooling[0],
            cols: pooling[1],
            out_rows: ny,
            out_cols: nx,
        });
    }
    Ok(Geometry { ny, nx })
}

/// Reusable per-thread buffers of [`FeatureExtractor::extract`].
#[derive(Debug, Clone)]
pub struct Scratch {
    cols: Mat<f32>,
    conv: Mat<f32>,
    mean: Vec<f32>,
    inv: Vec<f32>,
}

impl FeatureExtractor {
    /// Builds an extractor from its defining data (validating it).
    pub fn from_data(d: ExtractorData) -> Result<Self, ConvFeatError> {
        let geometry = geometry(d.height, d.width, d.patch, d.stride, d.pooling)?;
        let dim = d.patch * d.patch;
        check_len("whitening dimension (patch^2)", dim, d.whitening.dim())?;
        let k = d.dictionary.len() / dim;
        check_positive_size("dictionary atoms (K)", k)?;
        check_len(
            "dictionary length (K * patch^2)",
            k * dim,
            d.dictionary.len(),
        )?;
        check_finite_f64("dictionary entry", &d.dictionary)?;
        if !(d.alpha.is_finite() && d.alpha >= 0.0) {
            return Err(ConvFeatError::OutOfRange {
                what: "alpha",
                value: d.alpha.to_string(),
                expected: "a finite number >= 0".into(),
            });
        }
        if !(d.contrast_epsilon.is_finite() && d.contrast_epsilon > 0.0) {
            return Err(ConvFeatError::OutOfRange {
                what: "contrast_epsilon",
                value: d.contrast_epsilon.to_string(),
                expected: "a finite number > 0".into(),
            });
        }
        // G = D P (K x d), in f64; c = G m.
        let dmat = MatRef::from_row_major_slice(&d.dictionary, k, dim);
        let p = MatRef::from_row_major_slice(d.whitening.matrix(), dim, dim);
        let mut g = Mat::<f64>::zeros(k, dim);
        matmul(g.as_mut(), Accum::Replace, dmat, p, 1.0, Par::Seq);
        let m = d.whitening.mean();
        let filters_t = Mat::<f32>::from_fn(dim, k, |a, j| g[(j, a)] as f32);
        let offsets = (0..k)
            .map(|j| ((0..dim).map(|a| g[(j, a)] * m[a]).sum::<f64>() + d.alpha) as f32)
            .collect();
        Ok(Self {
            data: d,
            geometry,
            filters_t,
            offsets,
        })
    }

    /// Learns the whitening and the dictionary from random patches of `images`.
    pub fn fit<P: Pixel>(
        images: &ImageStack<'_, P>,
        settings: &FeatureSettings,
    ) -> Result<(Self, FeatureFitReport), ConvFeatError> {
        settings.validate()?;
        geometry(
            images.height,
            images.width,
            settings.patch,
            settings.stride,
            settings.pooling,
        )?;
        let dim = settings.patch * settings.patch;
        let mut patches = sample_normalized_patches(
            images,
            settings.patch,
            settings.dictionary_patches,
            settings.seed,
            settings.contrast_epsilon,
        )?;
        let whitening = Whitening::fit(&patches, dim, settings.whitening_epsilon)?;
        whitening.apply(&mut patches)?;
        let (dictionary, kmeans) = spherical_kmeans(
            &patches,
            dim,
            &KMeansSettings {
                clusters: settings.filters,
                iterations: settings.kmeans_iterations,
                seed: settings.seed ^ 0x6B6D_6561_6E73,
            },
        )?;
        let report = FeatureFitReport {
            patches: settings.dictionary_patches,
            covariance_eigenvalues: whitening.eigenvalues().to_vec(),
            kmeans,
        };
        let ex = Self::from_data(ExtractorData {
            height: images.height,
            width: images.width,
            patch: settings.patch,
            stride: settings.stride,
            pooling: settings.pooling,
            alpha: settings.alpha,
            contrast_epsilon: settings.contrast_epsilon,
            whitening,
            dictionary,
        })?;
        Ok((ex, report))
    }

    /// The defining data.
    pub fn data(&self) -> &ExtractorData {
        &self.data
    }

    /// Image shape `(H, W)` the extractor takes.
    pub fn image_shape(&self) -> (usize, usize) {
        (self.data.height, self.data.width)
    }

    /// Pixels per image `H W`.
    pub fn image_len(&self) -> usize {
        self.data.height * self.data.width
    }

    /// Number of filters `K`.
    pub fn filters(&self) -> usize {
        self.offsets.len()
    }

    /// Shape `(ny, nx)` of each filter's response map.
    pub fn response_shape(&self) -> (usize, usize) {
        (self.geometry.ny, self.geometry.nx)
    }

    /// Feature vector length `K R C`.
    pub fn feature_len(&self) -> usize {
        self.filters() * self.data.pooling[0] * self.data.pooling[1]
    }

    /// Fresh buffers for [`FeatureExtractor::extract`].
    pub fn scratch(&self) -> Scratch {
        let npos = self.geometry.ny * self.geometry.nx;
        let d = self.data.patch * self.data.patch;
        Scratch {
            cols: Mat::zeros(npos, d),
            conv: Mat::zeros(npos, self.filters()),
            mean: vec![0.0; npos],
            inv: vec![0.0; npos],
        }
    }

    /// Features of one image (`H W` pixels, 0-255) into `out` (`feature_len()` entries).
    pub fn extract<P: Pixel>(
        &self,
        image: &[P],
        scratch: &mut Scratch,
        out: &mut [f32],
    ) -> Result<(), ConvFeatError> {
        check_len("image length (H * W)", self.image_len(), image.len())?;
        check_len("feature buffer length", self.feature_len(), out.len())?;
        check_pixels(image)?;
        if scratch.mean.len() != self.geometry.ny * self.geometry.nx
            || scratch.conv.ncols() != self.filters()
            || scratch.cols.ncols() != self.data.patch * self.data.patch
        {
            *scratch = self.scratch();
        }
        self.extract_unchecked(image, scratch, out);
        Ok(())
    }

    fn extract_unchecked<P: Pixel>(&self, image: &[P], s: &mut Scratch, out: &mut [f32]) {
        let (p, st, w) = (self.data.patch, self.data.stride, self.data.width);
        let (ny, nx) = (self.geometry.ny, self.geometry.nx);
        let d = p * p;
        let npos = ny * nx;
        // im2col: column dy p + dx holds pixel (py s + dy, px s + dx) at row py nx + px.
        for dy in 0..p {
            for dx in 0..p {
                let col = s.cols.col_as_slice_mut(dy * p + dx);
                for py in 0..ny {
                    let src = &image[(py * st + dy) * w + dx..];
                    let dst = &mut col[py * nx..(py + 1) * nx];
                    if st == 1 {
                        for (v, &q) in dst.iter_mut().zip(&src[..nx]) {
                            *v = q.to_f32();
                        }
                    } else {
                        for (px, v) in dst.iter_mut().enumerate() {
                            *v = src[px * st].to_f32();
                        }
                    }
                }
            }
        }
        // Contrast normalisation, column-wise: mean, centred sum of squares, scale.
        s.mean.fill(0.0);
        for j in 0..d {
            for (m, &v) in s.mean.iter_mut().zip(s.cols.col_as_slice(j)) {
                *m += v;
            }
        }
        let inv_d = 1.0 / d as f32;
        for m in &mut s.mean {
            *m *= inv_d;
        }
        s.inv.fill(0.0);
        for j in 0..d {
            for ((q, &v), &m) in s.inv.iter_mut().zip(s.cols.col_as_slice(j)).zip(&s.mean) {
                let c = v - m;
                *q += c * c;
            }
        }
        let (inv_dm1, eps) = (1.0 / (d - 1) as f32, self.data.contrast_epsilon as f32);
        for q in &mut s.inv {
            *q = 1.0 / (*q * inv_dm1 + eps).sqrt();
        }
        for j in 0..d {
            let col = s.cols.col_as_slice_mut(j);
            for ((v, &m), &q) in col.iter_mut().zip(&s.mean).zip(&s.inv) {
                *v = (*v - m) * q;
            }
        }
        matmul(
            s.conv.as_mut(),
            Accum::Replace,
            s.cols.as_ref(),
            self.filters_t.as_ref(),
            1.0f32,
            Par::Seq,
        );
        // Max pooling over the grid, then the encoder.
        let [r, c] = self.data.pooling;
        for k in 0..self.filters() {
            let resp = &s.conv.col_as_slice(k)[..npos];
            let off = self.offsets[k];
            for i in 0..r {
                let (y0, y1) = (i * ny / r, (i + 1) * ny / r);
                for j in 0..c {
                    let (x0, x1) = (j * nx / c, (j + 1) * nx / c);
                    let mut best = f32::NEG_INFINITY;
                    for py in y0..y1 {
                        for &v in &resp[py * nx + x0..py * nx + x1] {
                            best = best.max(v);
                        }
                    }
                    out[k * r * c + i * c + j] = (best - off).max(0.0);
                }
            }
        }
    }

    /// Features of every image of `images` (row-major `n x feature_len()`), in parallel on the
    /// current rayon pool; bit-identical for any number of threads.
    pub fn extract_batch<P: Pixel>(&self, images: &[P]) -> Result<Vec<f32>, ConvFeatError> {
        let len = self.image_len();
        let n = images.len() / len;
        check_len("images length (n * H * W)", n * len, images.len())?;
        check_pixels(images)?;
        let f = self.feature_len();
        let mut out = vec![0.0f32; n * f];
        out.par_chunks_mut(f)
            .zip(images.par_chunks(len))
            .for_each_init(
                || self.scratch(),
                |s, (o, img)| self.extract_unchecked(img, s, o),
            );
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::patches::normalize_patch;

    fn test_images(n: usize, h: usize, w: usize) -> Vec<f32> {
        (0..n * h * w)
            .map(|i| {
                let (img, pix) = (i / (h * w), i % (h * w));
                let (y, x) = ((pix / w) as f32, (pix % w) as f32);
                (127.5
                    + 100.0 * (0.3 * x + 0.2 * y + img as f32).sin()
                    + 20.0 * ((x * y + img as f32) * 0.7).cos())
                .clamp(0.0, 255.0)
            })
            .collect()
    }

    fn small_settings() -> FeatureSettings {
        FeatureSettings {
            patch: 4,
            filters: 6,
            pooling: [2, 3],
            dictionary_patches: 2000,
            seed: 5,
            ..FeatureSettings::default()
        }
    }

    /// Direct evaluation of the definition in f64, patch by patch.
    fn direct_features(ex: &FeatureExtractor, image: &[f32]) -> Vec<f64> {
        let d = ex.data();
        let (p, s, w) = (d.patch, d.stride, d.width);
        let (ny, nx) = ex.response_shape();
        let dim = p * p;
        let k = ex.filters();
        let [r, c] = d.pooling;
        let mut resp = vec![0.0f64; k * ny * nx];
        for py in 0..ny {
            for px in 0..nx {
                let mut x: Vec<f64> = (0..dim)
                    .map(|a| image[(py * s + a / p) * w + px * s + a % p] as f64)
                    .collect();
                normalize_patch(&mut x, d.contrast_epsilon);
                let mut wx = vec![0.0; dim];
                for (i, v) in wx.iter_mut().enumerate() {
                    *v = (0..dim)
                        .map(|j| d.whitening.matrix()[i * dim + j] * (x[j] - d.whitening.mean()[j]))
                        .sum();
                }
                for j in 0..k {
                    let code: f64 = (0..dim).map(|a| d.dictionary[j * dim + a] * wx[a]).sum();
                    resp[j * ny * nx + py * nx + px] = (code - d.alpha).max(0.0);
                }
            }
        }
        let mut out = vec![0.0; k * r * c];
        for j in 0..k {
            for i in 0..r {
                for q in 0..c {
                    let mut best = 0.0f64;
                    for py in i * ny / r..(i + 1) * ny / r {
                        for px in q * nx / c..(q + 1) * nx / c {
                            best = best.max(resp[j * ny * nx + py * nx + px]);
                        }
                    }
                    out[j * r * c + i * c + q] = best;
                }
            }
        }
        out
    }

    #[test]
    fn features_match_the_definition_evaluated_directly() {
        let (h, w) = (14, 17);
        let imgs = test_images(5, h, w);
        let stack = ImageStack::new(&imgs, h, w).unwrap();
        for (stride, alpha) in [(1, 0.0), (2, 0.25)] {
            let settings = FeatureSettings {
                stride,
                alpha,
                ..small_settings()
            };
            let (ex, _) = FeatureExtractor::fit(&stack, &settings).unwrap();
            let feats = ex.extract_batch(&imgs).unwrap();
            for i in 0..5 {
                let want = direct_features(&ex, stack.image(i));
                let got = &feats[i * ex.feature_len()..(i + 1) * ex.feature_len()];
                for (g, w) in got.iter().zip(&want) {
                    assert!((*g as f64 - w).abs() < 1e-4 * (1.0 + w.abs()), "{g} vs {w}");
                }
            }
        }
    }

    #[test]
    fn features_are_identical_for_one_and_two_threads() {
        let (h, w) = (16, 20);
        let imgs = test_images(12, h, w);
        let stack = ImageStack::new(&imgs, h, w).unwrap();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let (ex, _) = FeatureExtractor::fit(&stack, &small_settings()).unwrap();
                (ex.data().clone(), ex.extract_batch(&imgs).unwrap())
            })
        };
        let (d1, f1) = run(1);
        let (d2, f2) = run(2);
        assert_eq!(d1, d2);
        assert_eq!(
            f1.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            f2.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
    }

    #[test]
    fn single_and_batch_extraction_agree_bit_for_bit() {
        let (h, w) = (12, 12);
        let imgs = test_images(3, h, w);
        let stack = ImageStack::new(&imgs, h, w).unwrap();
        let (ex, _) = FeatureExtractor::fit(&stack, &small_settings()).unwrap();
        let batch = ex.extract_batch(&imgs).unwrap();
        let mut s = ex.scratch();
        let mut one = vec![0.0; ex.feature_len()];
        for i in 0..3 {
            ex.extract(stack.image(i), &mut s, &mut one).unwrap();
            assert_eq!(
                one[..],
                batch[i * ex.feature_len()..(i + 1) * ex.feature_len()]
            );
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let (h, w) = (12, 12);
        let imgs = test_images(3, h, w);
        let stack = ImageStack::new(&imgs, h, w).unwrap();
        let bad = FeatureSettings {
            pooling: [20, 2],
            ..small_settings()
        };
        assert!(matches!(
            FeatureExtractor::fit(&stack, &bad),
            Err(ConvFeatError::PoolingTooFine { .. })
        ));
        let bad = FeatureSettings {
            alpha: -1.0,
            ..small_settings()
        };
        assert!(matches!(
            FeatureExtractor::fit(&stack, &bad),
            Err(ConvFeatError::OutOfRange { .. })
        ));
        let (ex, _) = FeatureExtractor::fit(&stack, &small_settings()).unwrap();
        let mut img = stack.image(0).to_vec();
        img[5] = f32::NAN;
        let mut s = ex.scratch();
        let mut out = vec![0.0; ex.feature_len()];
        assert!(matches!(
            ex.extract(&img, &mut s, &mut out),
            Err(ConvFeatError::NotFinite { index: 5, .. })
        ));
        assert!(matches!(
            ex.extract(&img[1..], &mut s, &mut out),
            Err(ConvFeatError::DimensionMismatch { .. })
        ));
    }
}
