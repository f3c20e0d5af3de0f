//! Training trajectories for settings `sightline_vision::generate_splits` does not cover:
//! `B = [0; dt]`, Gaussian exploration noise on the states, a real-valued reference period, a
//! given initial state, `Q = diag(q, q_v, q, q_v)` (the first version of the paper's public
//! code uses all of them).
//!
//! Trajectory `i` of a split, `k = 0 .. steps-1`:
//!
//! ```text
//! w_k     = r_k + v_k,                  v_k uniform in [-b, b]^2 (b = training.perturbation)
//! u_k     = K [p1 - w_k,1, v1, p2 - w_k,2, v2]   (zero reference velocities, no feedforward)
//! x_{k+1} = A x_k + B u_k + s n_k,      n_k ~ N(0, I_4) (s = training.state_noise_std)
//! ```
//!
//! from `x_0 = training.initial_state` (or at rest on `r_0`). Randomness: `ChaCha8Rng` seeded by
//! the split's seed on stream `i` (reference perturbations and state noise from the same
//! stream, in that order per step), so the result does not depend on the thread count.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use sightline_lti::Mat;

use crate::config::SyntheticConfig;

/// The states `x_0 .. x_steps` of `count` trajectories (concatenated, trajectory by trajectory).
pub fn split_states(cfg: &SyntheticConfig, gain: &Mat, count: usize, seed: u64) -> Vec<[f64; 4]> {
    let t = &cfg.training;
    let dt = t.dt;
    let g = t.input_scaling.gain(dt);
    let r0 = cfg.reference.at(0);
    let x0 = t.initial_state.unwrap_or([r0[0], 0.0, r0[1], 0.0]);
    let mut out = Vec::with_capacity(count * (t.steps + 1));
    for i in 0..count {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(i as u64);
        let mut x = x0;
        out.push(x);
        for k in 0..t.steps {
            let r = cfg.reference.at(k);
            let b = t.perturbation;
            let v = if b > 0.0 {
                [rng.random_range(-b..=b), rng.random_range(-b..=b)]
            } else {
                [0.0, 0.0]
            };
            let err = [x[0] - r[0] - v[0], x[1], x[2] - r[1] - v[1], x[3]];
            let mut u = [0.0; 2];
            for (j, uj) in u.iter_mut().enumerate() {
                *uj = (0..4).map(|c| gain[(j, c)] * err[c]).sum();
            }
            let mut n = [0.0; 4];
            if t.state_noise_std > 0.0 {
                for nj in n.iter_mut() {
                    let z: f64 = StandardNormal.sample(&mut rng);
                    *nj = t.state_noise_std * z;
                }
            }
            x = [
                x[0] + dt * x[1] + n[0],
                x[1] + g * u[0] + n[1],
                x[2] + dt * x[3] + n[2],
                x[3] + g * u[1] + n[3],
            ];
            out.push(x);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::InputScale;

    #[test]
    fn noiseless_trajectory_follows_the_closed_loop_recursion() {
        // With no noise and b = 0 the trajectory is x_{k+1} = (A + B K) x_k - B K [r_k; 0]:
        // compare with the matrix recursion built from sightline_lti's double integrator.
        let mut cfg = SyntheticConfig::default();
        cfg.training.input_scaling = InputScale::Dt;
        cfg.training.perturbation = 0.0;
        cfg.training.steps = 30;
        cfg.training.initial_state = Some([0.4, 0.0, 0.1, 0.0]);
        cfg.reference.period_steps = Some(199.0 / 3.0);
        let dt = cfg.training.dt;
        let sys = sightline_lti::double_integrator(2, dt, sightline_lti::InputScaling::Dt).unwrap();
        let gain = Mat::from_row_slice(2, 4, &[-3.0, -2.0, 0.0, 0.0, 0.0, 0.0, -3.0, -2.0]);
        let xs = split_states(&cfg, &gain, 1, 5);
        let mut x = nalgebra::DVector::from_vec(vec![0.4, 0.0, 0.1, 0.0]);
        for (k, got) in xs.iter().enumerate() {
            for c in 0..4 {
                assert!((got[c] - x[c]).abs() < 1e-12, "step {k} state {c}");
            }
            let r = cfg.reference.at(k);
            let e = &x - nalgebra::DVector::from_vec(vec![r[0], 0.0, r[1], 0.0]);
            x = sys.a() * &x + sys.b() * (&gain * e);
        }
        // The real period: angle 6 pi after 199 steps.
        let r = cfg.reference.at(199);
        assert!((r[0] - 1.0).abs() < 1e-12 && r[1].abs() < 1e-12);
    }

    #[test]
    fn state_noise_has_the_requested_scale() {
        // Zero gain: x_{k+1} - A x_k is the noise; its sample std estimates state_noise_std.
        let mut cfg = SyntheticConfig::default();
        cfg.training.perturbation = 0.0;
        cfg.training.state_noise_std = 0.015;
        cfg.training.steps = 2000;
        let gain = Mat::zeros(2, 4);
        let xs = split_states(&cfg, &gain, 1, 1);
        let dt = cfg.training.dt;
        let mut sq = 0.0;
        for w in xs.windows(2) {
            let (a, b) = (w[0], w[1]);
            let d = [
                b[0] - a[0] - dt * a[1],
                b[1] - a[1],
                b[2] - a[2] - dt * a[3],
                b[3] - a[3],
            ];
            sq += d.iter().map(|v| v * v).sum::<f64>();
        }
        let std = (sq / (4.0 * (xs.len() - 1) as f64)).sqrt();
        assert!((std / 0.015 - 1.0).abs() < 0.05, "{std}");
    }
}
