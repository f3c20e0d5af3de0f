//! Random patches and their contrast normalisation (Coates and Ng, 2012, Section 3).
//!
//! A patch is a `p x p` window of a greyscale image with values on the 0-255 scale, flattened
//! row-major into `x ∈ R^d`, `d = p^2`. Contrast normalisation subtracts the patch mean and
//! divides by the regularised standard deviation,
//!
//! ```text
//! x_norm = (x - mean(x)) / sqrt(var(x) + eps_c),     eps_c = 10 (on 0-255 values),
//! ```
//!
//! with the unbiased variance `var(x) = sum_j (x_j - mean(x))^2 / (d - 1)` (as MATLAB's `var`,
//! which Coates and Ng's code uses). `eps_c` keeps nearly flat patches from being blown up into
//! noise.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::error::{check_len, check_positive_size, ConvFeatError};

/// Contrast-normalisation constant `eps_c` for 0-255 pixel values (Coates and Ng).
pub const CONTRAST_EPSILON: f64 = 10.0;

/// Normalises one patch in place: `x <- (x - mean) / sqrt(var + eps_c)` (unbiased variance).
/// A patch of one pixel only has its mean removed (its variance is taken as 0).
pub fn normalize_patch(x: &mut [f64], eps_c: f64) {
    let d = x.len();
    if d == 0 {
        return;
    }
    let mean = x.iter().sum::<f64>() / d as f64;
    let ss: f64 = x.iter().map(|v| (v - mean) * (v - mean)).sum();
    let var = if d > 1 { ss / (d - 1) as f64 } else { 0.0 };
    let inv = 1.0 / (var + eps_c).sqrt();
    for v in x.iter_mut() {
        *v = (*v - mean) * inv;
    }
}

/// A greyscale pixel on the 0-255 scale: `u8` (as cameras deliver it; 4x smaller datasets) or
/// `f32` (for example an average of supersamples).
pub trait Pixel: Copy + Send + Sync + 'static {
    /// The value as `f32`.
    fn to_f32(self) -> f32;
    /// Position and value of the first non-finite pixel, if any (never for `u8`).
    fn first_non_finite(pixels: &[Self]) -> Option<(usize, f64)>;
}

impl Pixel for u8 {
    #[inline(always)]
    fn to_f32(self) -> f32 {
        self as f32
    }
    fn first_non_finite(_: &[Self]) -> Option<(usize, f64)> {
        None
    }
}

impl Pixel for f32 {
    #[inline(always)]
    fn to_f32(self) -> f32 {
        self
    }
    fn first_non_finite(pixels: &[Self]) -> Option<(usize, f64)> {
        pixels
            .iter()
            .position(|v| !v.is_finite())
            .map(|i| (i, pixels[i] as f64))
    }
}

/// Checks that every pixel is finite (a typed error naming the first offender).
pub fn check_pixels<P: Pixel>(pixels: &[P]) -> Result<(), ConvFeatError> {
    match P::first_non_finite(pixels) {
        Some((index, value)) => Err(ConvFeatError::NotFinite {
            what: "image pixel",
            value,
            index,
        }),
        None => Ok(()),
    }
}

/// A stack of `n` greyscale images of `height x width` (row-major, 0-255 values).
#[derive(Debug, Clone, Copy)]
pub struct ImageStack<'a, P: Pixel = f32> {
    /// `n * height * width` pixels, image after image.
    pub pixels: &'a [P],
    /// Rows per image.
    pub height: usize,
    /// Columns per image.
    pub width: usize,
}

impl<'a, P: Pixel> ImageStack<'a, P> {
    /// A stack over `pixels`; checks that the length is a multiple of `height * width`.
    pub fn new(pixels: &'a [P], height: usize, width: usize) -> Result<Self, ConvFeatError> {
        check_positive_size("image height", height)?;
        check_positive_size("image width", width)?;
        let len = height * width;
        let n = pixels.len() / len;
        check_len("images length (n * height * width)", n * len, pixels.len())?;
        Ok(Self {
            pixels,
            height,
            width,
        })
    }

    /// Number of images.
    pub fn len(&self) -> usize {
        self.pixels.len() / (self.height * self.width)
    }

    /// Whether the stack holds no image.
    pub fn is_empty(&self) -> bool {
        self.pixels.is_empty()
    }

    /// Pixels of image `i`.
    pub fn image(&self, i: usize) -> &'a [P] {
        let len = self.height * self.width;
        &self.pixels[i * len..(i + 1) * len]
    }
}

/// Draws `count` random `patch x patch` windows from `images` and contrast-normalises each.
///
/// Patch `i` draws its image and its top-left corner uniformly from
/// `ChaCha8Rng::seed_from_u64(seed)` on stream `i`, so the result (row-major, `count x patch^2`,
/// `f64`) does not depend on the number of threads.
pub fn sample_normalized_patches<P: Pixel>(
    images: &ImageStack<'_, P>,
    patch: usize,
    count: usize,
    seed: u64,
    eps_c: f64,
) -> Result<Vec<f64>, ConvFeatError> {
    check_positive_size("patch", patch)?;
    check_positive_size("patch count", count)?;
    if images.is_empty() {
        return Err(ConvFeatError::TooFewSamples {
            what: "patch sampling",
            needed: 1,
            got: 0,
        });
    }
    if images.height < patch || images.width < patch {
        return Err(ConvFeatError::ImageTooSmall {
            height: images.height,
            width: images.width,
            patch,
        });
    }
    let d = patch * patch;
    let n_images = images.len();
    let (max_y, max_x) = (images.height - patch, images.width - patch);
    let mut out = vec![0.0f64; count * d];
    out.par_chunks_mut(d).enumerate().for_each(|(i, row)| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(i as u64);
        let img = images.image(rng.random_range(0..n_images));
        let y0 = rng.random_range(0..=max_y);
        let x0 = rng.random_range(0..=max_x);
        for dy in 0..patch {
            let src = &img[(y0 + dy) * images.width + x0..][..patch];
            for (o, &s) in row[dy * patch..(dy + 1) * patch].iter_mut().zip(src) {
                *o = s.to_f32() as f64;
            }
        }
        normalize_patch(row, eps_c);
    });
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalized_patch_has_zero_mean_and_the_regularised_scale() {
        let mut x: Vec<f64> = (0..36).map(|i| ((i * 37) % 256) as f64).collect();
        let raw = x.clone();
        normalize_patch(&mut x, CONTRAST_EPSILON);
        let mean: f64 = x.iter().sum::<f64>() / 36.0;
        assert!(mean.abs() < 1e-12);
        // Independent: the sum of squares of the normalised patch is (d-1) var / (var + eps_c).
        let m = raw.iter().sum::<f64>() / 36.0;
        let var = raw.iter().map(|v| (v - m).powi(2)).sum::<f64>() / 35.0;
        let ss: f64 = x.iter().map(|v| v * v).sum();
        assert!((ss - 35.0 * var / (var + 10.0)).abs() < 1e-9);
    }

    #[test]
    fn flat_patch_becomes_zero() {
        let mut x = vec![200.0; 36];
        normalize_patch(&mut x, CONTRAST_EPSILON);
        assert!(x.iter().all(|&v| v == 0.0));
    }

    #[test]
    fn sampled_patches_come_from_the_images_and_ignore_threads() {
        let (h, w) = (10, 12);
        let pixels: Vec<f32> = (0..3 * h * w).map(|i| (i % 251) as f32).collect();
        let stack = ImageStack::new(&pixels, h, w).unwrap();
        let a = sample_normalized_patches(&stack, 4, 50, 7, CONTRAST_EPSILON).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let b = pool
            .install(|| sample_normalized_patches(&stack, 4, 50, 7, CONTRAST_EPSILON))
            .unwrap();
        assert_eq!(a, b);
        // Every sampled patch equals the normalisation of some window of some image.
        for row in a.chunks(16) {
            let found = (0..3).any(|n| {
                (0..=h - 4).any(|y| {
                    (0..=w - 4).any(|x| {
                        let mut win: Vec<f64> = (0..16)
                            .map(|j| stack.image(n)[(y + j / 4) * w + x + j % 4] as f64)
                            .collect();
                        normalize_patch(&mut win, CONTRAST_EPSILON);
                        win.iter().zip(row).all(|(p, q)| p == q)
                    })
                })
            });
            assert!(found);
        }
    }

    #[test]
    fn bad_sizes_are_errors() {
        let pixels = vec![0.0f32; 20];
        assert!(matches!(
            ImageStack::new(&pixels, 3, 3),
            Err(ConvFeatError::DimensionMismatch { .. })
        ));
        let stack = ImageStack::new(&pixels, 4, 5).unwrap();
        assert!(matches!(
            sample_normalized_patches(&stack, 6, 10, 0, 10.0),
            Err(ConvFeatError::ImageTooSmall { .. })
        ));
    }
}
