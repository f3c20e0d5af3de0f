//! Shared test systems.
#![allow(dead_code)]

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sightline_lti::{Mat, StateSpace};
use sightline_sls::problem::{Block, Objective, SynthesisProblem};

/// The paper's 2D double integrator in tracking-error form (dt = 0.1, B = [0; 1] per axis).
pub fn paper_waypoint() -> StateSpace {
    use sightline_lti::models::{double_integrator, tracking_error_form, InputScaling};
    let plant = double_integrator(2, 0.1, InputScaling::Unit).unwrap();
    tracking_error_form(&plant).unwrap()
}

/// One-axis double integrator with full state measurement and H = I (noise excites every mode).
pub fn di_full(dt: f64) -> StateSpace {
    let a = Mat::from_row_slice(2, 2, &[1.0, dt, 0.0, 1.0]);
    let b = Mat::from_row_slice(2, 1, &[0.0, 1.0]);
    StateSpace::new(a, b, Mat::identity(2, 2), None).unwrap()
}

/// A seeded random system with spectral radius about `rho`.
pub fn random_system(seed: u64, n: usize, m: usize, p: usize, rho: f64) -> StateSpace {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut r =
        |rows: usize, cols: usize| Mat::from_fn(rows, cols, |_, _| rng.random_range(-1.0..1.0));
    let a0 = r(n, n);
    let b = r(n, m);
    let c = r(p, n);
    let ev = a0.clone().complex_eigenvalues();
    let sr = ev.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let a = a0 * (rho / sr);
    StateSpace::new(a, b, c, None).unwrap()
}

/// `diag(I, I) Phi diag(eps_w H, eps_e I)` block.
pub fn weighted(sys: &StateSpace, eps_w: f64, eps_e: f64) -> Block {
    Block::weighted(
        &Mat::identity(sys.n(), sys.n()),
        &Mat::identity(sys.m(), sys.m()),
        &(sys.h() * eps_w),
        &(Mat::identity(sys.p(), sys.p()) * eps_e),
    )
}

/// Nominal problem with identity weights.
pub fn nominal(sys: &StateSpace, horizon: usize, feedthrough: bool, l1: bool) -> SynthesisProblem {
    let w = weighted(sys, 1.0, 1.0);
    let obj = if l1 {
        Objective::L1(w)
    } else {
        Objective::H2Squared(w)
    };
    SynthesisProblem::new(sys.clone(), horizon, feedthrough, obj, vec![]).unwrap()
}

/// Seeded uniform noise sequence in [-bound, bound].
pub fn noise(seed: u64, steps: usize, dim: usize, bound: f64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..steps)
        .map(|_| (0..dim).map(|_| rng.random_range(-bound..bound)).collect())
        .collect()
}
