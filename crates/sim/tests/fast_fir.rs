//! The fast FIR step against `sightline_sls::realize::FirController` (an independent
//! implementation of the same recursion with ring buffers and per-tap matrix products).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sightline_lti::{Controller, Mat};
use sightline_sim::FastFirController;
use sightline_sls::realize::FirController;
use sightline_sls::FirResponse;

/// A random response with taps of size `scale` (small enough that the controller's internal
/// `beta` recursion stays bounded over the test horizon). With `decoupled`, every block is
/// block diagonal over the two double-integrator axes.
fn random_response(seed: u64, horizon: usize, feedthrough: bool, decoupled: bool) -> FirResponse {
    let (n, m, p) = (4, 2, 2);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut r = FirResponse::zeros(n, m, p, horizon, feedthrough);
    let scale = 0.3 / horizon as f64;
    let state_axis = |i: usize| i / 2;
    let mut fill =
        |mat: &mut Mat, row_axis: &dyn Fn(usize) -> usize, col_axis: &dyn Fn(usize) -> usize| {
            for i in 0..mat.nrows() {
                for j in 0..mat.ncols() {
                    if !decoupled || row_axis(i) == col_axis(j) {
                        mat[(i, j)] = rng.random_range(-scale..scale);
                    }
                }
            }
        };
    let id = |i: usize| i;
    for t in 1..=horizon {
        fill(&mut r.phi_xw[t], &state_axis, &state_axis);
        fill(&mut r.phi_xe[t], &state_axis, &id);
        fill(&mut r.phi_uw[t], &id, &state_axis);
        fill(&mut r.phi_ue[t], &id, &id);
    }
    if feedthrough {
        fill(&mut r.phi_ue[0], &id, &id);
    }
    r
}

/// Steps both controllers on the same random measurements and compares every input.
fn compare(resp: &FirResponse, steps: usize, seed: u64) -> f64 {
    let mut a = FirController::new(resp);
    let mut b = FastFirController::new(resp).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut ua, mut ub) = ([0.0; 2], [0.0; 2]);
    let mut worst = 0.0f64;
    for k in 0..steps {
        let y = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        a.step(&y, &mut ua);
        b.step(&y, &mut ub);
        for i in 0..2 {
            // Both sum the same products in different orders: about T (n + p) terms of size
            // <= 1, so rounding differences are ~1e-15 relative; 1e-10 leaves ample room while
            // any indexing error (a wrong tap or delay) changes u at O(scale) = O(1e-3).
            let err = (ua[i] - ub[i]).abs() / (1.0 + ua[i].abs());
            assert!(err < 1e-10, "step {k} input {i}: {} vs {}", ua[i], ub[i]);
            worst = worst.max(err);
        }
    }
    worst
}

#[test]
fn fast_step_equals_fir_controller_dense_and_decoupled() {
    for (seed, horizon, ft, dec) in [
        (1, 30, false, false),
        (2, 30, true, false),
        (3, 57, false, true),
        (4, 8, true, true),
        (5, 2, false, false),
    ] {
        let r = random_response(seed, horizon, ft, dec);
        let fast = FastFirController::new(&r).unwrap();
        let s = fast.structure();
        assert_eq!(s.axes_decoupled, dec, "seed {seed}");
        // Decoupled: per axis uw 2 + ue 1 + xw 4 + xe 2 channels, doubled; dense: all
        // m n + m p + n n + n p = 8 + 4 + 16 + 8 = 36.
        assert_eq!(s.channels, if dec { 18 } else { 36 }, "seed {seed}");
        // Run past several window shifts of the sliding histories (2 T + a few).
        compare(&r, 3 * horizon + 11, seed + 100);
    }
}

#[test]
fn reset_restarts_from_zero_state() {
    let r = random_response(9, 20, false, true);
    let mut b = FastFirController::new(&r).unwrap();
    let mut u1 = Vec::new();
    let mut u = [0.0; 2];
    for k in 0..50 {
        b.step(&[k as f64 * 0.1, 1.0], &mut u);
        u1.push(u);
    }
    b.reset();
    for (k, want) in u1.iter().enumerate() {
        b.step(&[k as f64 * 0.1, 1.0], &mut u);
        // Identical arithmetic after a reset: exact equality is structural here.
        assert_eq!(&u, want, "step {k}");
    }
}

#[test]
fn short_horizon_is_rejected() {
    let r = FirResponse::zeros(4, 2, 2, 1, false);
    assert!(FastFirController::new(&r).is_err());
}

/// The fused separable predictor against `LinearMap::predict_separable` and against the full
/// rendered image through `LinearMap::predict` (two independent evaluations of `W z + b`).
#[test]
fn separable_map_equals_predict_separable_and_full_render() {
    use sightline_sim::perception::SeparableMap;
    use sightline_vision::{BlurryCircleCamera, Camera, CameraConfig, LinearMap};
    let (h, w) = (24, 40);
    let camera = BlurryCircleCamera::new(CameraConfig {
        width: w,
        height: h,
        sigma: 0.5,
        ..CameraConfig::default()
    })
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let weights: Vec<f32> = (0..2 * h * w)
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect();
    let map = LinearMap::new(2, h * w, weights, vec![0.25, -0.5]).unwrap();
    let sep = SeparableMap::new(&map, h, w).unwrap();
    let (mut gx, mut gy) = (vec![0.0; w], vec![0.0; h]);
    let mut img = vec![0.0f32; h * w];
    for _ in 0..50 {
        let pos = [rng.random_range(-2.5..2.5), rng.random_range(-2.5..2.5)];
        camera.separable_factors(&pos, &mut gx, &mut gy).unwrap();
        let mut a = [0.0; 2];
        let mut b = [0.0; 2];
        sep.predict(&gx, &gy, &mut a);
        map.predict_separable(&gx, &gy, &mut b).unwrap();
        camera.render(&pos, None, &mut img).unwrap();
        let mut c = [0.0; 2];
        map.predict(&img, &mut c).unwrap();
        let scale: f64 = map.weights().iter().map(|v| v.abs() as f64).sum::<f64>() / 2.0;
        for k in 0..2 {
            // Same products in another order (f64): ~1e-16 * sum |W z| <= 1e-13 * scale.
            assert!(
                (a[k] - b[k]).abs() <= 1e-12 * (1.0 + scale),
                "{a:?} vs {b:?}"
            );
            // The rendered image is rounded to f32 per pixel (relative 6e-8 of each pixel,
            // products summed in f32 lanes): allow 1e-5 of the absolute sum.
            assert!(
                (a[k] - c[k]).abs() <= 1e-5 * (1.0 + scale),
                "{a:?} vs {c:?}"
            );
        }
    }
}
