//! Rough timings of the vision hot paths (render, predict, separable predict) and of ridge fits.
//!
//! Run with `cargo run -p sightline-vision --example hot_paths --release [-- --no-ridge]`.
//! Each hot path is timed over 30 batches of 10,000 calls and the fastest batch is reported
//! (the minimum is the least disturbed by other processes on a shared machine).

use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sightline_vision::ridge::{fit_ridge, RegressionData, RidgeSettings};
use sightline_vision::{BlurryCircleCamera, Camera, CameraConfig, LinearMap, VisionError};

/// Fastest per-call time in microseconds of `f` over 30 batches of 10,000 calls.
fn best_of(mut f: impl FnMut(usize) -> Result<(), VisionError>) -> Result<f64, VisionError> {
    let batch = 10_000;
    let mut best = f64::INFINITY;
    for b in 0..30 {
        let t = Instant::now();
        for k in 0..batch {
            f(b * batch + k)?;
        }
        best = best.min(t.elapsed().as_secs_f64() / batch as f64);
    }
    Ok(best * 1e6)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cam = BlurryCircleCamera::new(CameraConfig::default())?;
    let pix = cam.image_len();
    let mut z = vec![0.0f32; pix];
    let mut checksum = 0.0f64;
    let pos = |k: usize| {
        let s = k as f64 * 1e-5;
        [s.sin(), s.cos()]
    };
    let render = best_of(|k| {
        cam.render(&pos(k), None, &mut z)?;
        checksum += z[2080] as f64;
        Ok(())
    })?;

    let noisy = BlurryCircleCamera::new(CameraConfig {
        pixel_noise_std: 0.01,
        ..CameraConfig::default()
    })?;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let render_noisy = best_of(|k| {
        noisy.render(&pos(k), Some(&mut rng), &mut z)?;
        checksum += z[2080] as f64;
        Ok(())
    })?;

    let w: Vec<f32> = (0..2 * pix)
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect();
    let map = LinearMap::new(2, pix, w, vec![0.0, 0.0])?;
    let mut y = [0.0; 2];
    let predict = best_of(|_| {
        map.predict(&z, &mut y)?;
        checksum += y[0];
        Ok(())
    })?;

    let (mut gx, mut gy) = (vec![0.0; 64], vec![0.0; 64]);
    let separable = best_of(|k| {
        cam.separable_factors(&pos(k), &mut gx, &mut gy)?;
        map.predict_separable(&gx, &gy, &mut y)?;
        checksum += y[1];
        Ok(())
    })?;
    println!("64x64 image, p = 2 (fastest batch, per call):");
    println!("  render (noiseless)            {render:.2} us");
    println!("  render (pixel noise)          {render_noisy:.2} us");
    println!("  predict                       {predict:.2} us");
    println!("  separable factors + predict   {separable:.2} us");
    println!("  (checksum {checksum})");

    if std::env::args().any(|a| a == "--no-ridge") {
        return Ok(());
    }
    for &n in &[500usize, 2000] {
        let mut images = vec![0.0f32; n * pix];
        let mut labels = vec![0.0; n * 2];
        for i in 0..n {
            let p = [rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5)];
            cam.render(&p, None, &mut images[i * pix..(i + 1) * pix])?;
            labels[2 * i..2 * i + 2].copy_from_slice(&p);
        }
        let nv = n / 4;
        let (ti, vi) = images.split_at((n - nv) * pix);
        let (tl, vl) = labels.split_at((n - nv) * 2);
        let train = RegressionData {
            images: ti,
            labels: tl,
            image_len: pix,
            output_dim: 2,
        };
        let val = RegressionData {
            images: vi,
            labels: vl,
            image_len: pix,
            output_dim: 2,
        };
        let t = Instant::now();
        let fit = fit_ridge(&train, &val, &RidgeSettings::default())?;
        println!(
            "ridge N = {} ({:?}, {} lambdas): {:.2} s, chosen lambda {:.3e}, val mse {:.3e}",
            n - nv,
            fit.form,
            fit.scores.len(),
            t.elapsed().as_secs_f64(),
            fit.lambda,
            fit.scores
                .iter()
                .find(|s| s.lambda == fit.lambda)
                .and_then(|s| s.validation_mse)
                .unwrap_or(f64::NAN)
        );
    }
    Ok(())
}
