//! Posed synthetic images for tests and benchmarks (not the experiment's data).
//!
//! Image `i` shows a textured background (a sum of sinusoids) and a bright Gaussian blob whose
//! centre moves with a random "pose" `(a, b) ∈ [-1, 1]^2`:
//! `I(v, u) = clamp(100 + 40 sin(0.5 u + 0.3 v) + 30 cos(0.21 u - 0.37 v)
//!   + 120 exp(-((u - u_c)^2 + (v - v_c)^2) / (2 (0.12 W)^2)), 0, 255)` with
//! `u_c = (0.5 + 0.3 a) W`, `v_c = (0.5 + 0.3 b) H`. The targets are `(a, b)`.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// `n` images of `height x width` (row-major, 0-255) and their targets (row-major `n x 2`);
/// pose `i` is drawn from `ChaCha8Rng::seed_from_u64(seed)` on stream `i`.
pub fn blob_images(n: usize, height: usize, width: usize, seed: u64) -> (Vec<f32>, Vec<f64>) {
    let len = height * width;
    let mut images = vec![0.0f32; n * len];
    let mut targets = vec![0.0f64; n * 2];
    images
        .par_chunks_mut(len.max(1))
        .zip(targets.par_chunks_mut(2))
        .enumerate()
        .for_each(|(i, (img, t))| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(i as u64);
            let a: f64 = rng.random_range(-1.0..=1.0);
            let b: f64 = rng.random_range(-1.0..=1.0);
            t[0] = a;
            t[1] = b;
            let (w, h) = (width as f64, height as f64);
            let (uc, vc) = ((0.5 + 0.3 * a) * w, (0.5 + 0.3 * b) * h);
            let s2 = 2.0 * (0.12 * w) * (0.12 * w);
            for (k, p) in img.iter_mut().enumerate() {
                let (v, u) = ((k / width) as f64, (k % width) as f64);
                let bg =
                    100.0 + 40.0 * (0.5 * u + 0.3 * v).sin() + 30.0 * (0.21 * u - 0.37 * v).cos();
                let blob = 120.0 * (-((u - uc).powi(2) + (v - vc).powi(2)) / s2).exp();
                *p = (bg + blob).clamp(0.0, 255.0) as f32;
            }
        });
    (images, targets)
}
