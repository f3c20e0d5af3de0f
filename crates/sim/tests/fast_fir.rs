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
