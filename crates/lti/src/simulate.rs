//! Closed-loop simulation of a plant and any [`Controller`].
//!
//! ```text
//! y_k = C x_k + e_k,     u_k = controller.step(y_k),     x_{k+1} = A x_k + B u_k + H w_k,
//! ```
//!
//! for `k = 0..steps-1`, starting from `x_0` and the controller's reset (zero) state.

use crate::controller::Controller;
use crate::error::LtiError;
use crate::system::StateSpace;
use serde::{Deserialize, Serialize};

/// A simulated trajectory (plain data).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// States `x_0, ..., x_steps` (`steps + 1` vectors of length `n`).
    pub x: Vec<Vec<f64>>,
    /// Inputs `u_0, ..., u_{steps-1}` (length `m` each).
    pub u: Vec<Vec<f64>>,
    /// Measurements `y_0, ..., y_{steps-1}` (length `p` each), `y_k = C x_k + e_k`.
    pub y: Vec<Vec<f64>>,
}

fn check_sequence(what: &str, seq: &[Vec<f64>], steps: usize, dim: usize) -> Result<(), LtiError> {
    if seq.len() != steps {
        return Err(LtiError::LengthMismatch {
            what: what.into(),
            expected: steps,
            got: seq.len(),
        });
    }
    for (k, v) in seq.iter().enumerate() {
        if v.len() != dim {
            return Err(LtiError::LengthMismatch {
                what: format!("{what}[{k}]"),
                expected: dim,
                got: v.len(),
            });
        }
        if let Some((i, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(LtiError::NonFinite {
                what: what.into(),
                row: k,
                col: i,
                value,
            });
        }
    }
    Ok(())
}

/// Simulate `steps` steps of `sys` in feedback with `controller` (which is reset first).
///
/// `w` holds `w_0..w_{steps-1}` (length `n_w` each) and `e` holds `e_0..e_{steps-1}`
/// (length `p` each); both must have exactly `steps` entries.
///
/// Errors: [`LtiError::LengthMismatch`] for wrong lengths of `x0`, `w`, `e` or their entries,
/// [`LtiError::DimensionMismatch`] when the controller's `m`/`p` differ from the plant's,
/// [`LtiError::NonFinite`] for non-finite inputs.
pub fn simulate(
    sys: &StateSpace,
    controller: &mut dyn Controller,
    x0: &[f64],
    w: &[Vec<f64>],
    e: &[Vec<f64>],
    steps: usize,
) -> Result<Trajectory, LtiError> {
    let (n, m, p, nw) = (sys.n(), sys.m(), sys.p(), sys.nw());
    if controller.input_dim() != m || controller.output_dim() != p {
        return Err(LtiError::DimensionMismatch {
            what: "controller (inputs x measurements)".into(),
            expected: format!("{m} x {p} (m x p of the plant)"),
            got_rows: controller.input_dim(),
            got_cols: controller.output_dim(),
        });
    }
    if x0.len() != n {
        return Err(LtiError::LengthMismatch {
            what: "x0".into(),
            expected: n,
            got: x0.len(),
        });
    }
    if let Some((i, &value)) = x0.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(LtiError::NonFinite {
            what: "x0".into(),
            row: i,
            col: 0,
            value,
        });
    }
    check_sequence("w", w, steps, nw)?;
    check_sequence("e", e, steps, p)?;
    controller.reset();
    let mut xs = Vec::with_capacity(steps + 1);
    let mut us = Vec::with_capacity(steps);
    let mut ys = Vec::with_capacity(steps);
    xs.push(x0.to_vec());
    for k in 0..steps {
        let x = &xs[k];
        let mut y = vec![0.0; p];
        sys.output(x, &mut y);
        for (yi, ei) in y.iter_mut().zip(&e[k]) {
            *yi += ei;
        }
        let mut u = vec![0.0; m];
        controller.step(&y, &mut u);
        let mut x_next = vec![0.0; n];
        sys.step(x, &u, &w[k], &mut x_next);
        xs.push(x_next);
        us.push(u);
        ys.push(y);
    }
    Ok(Trajectory {
        x: xs,
        u: us,
        y: ys,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closed_loop::closed_loop;
    use crate::lqg::lqg_current;
    use crate::matrix::Mat;
    use crate::models::{double_integrator, InputScaling};
    use nalgebra::DVector;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The simulator agrees with propagating the assembled closed-loop matrices
    /// `s+ = A_cl s + B_cl [w; e]`, `[x; u] = C_cl s + D_cl [w; e]` from `s_0 = [x_0; 0]`.
    #[test]
    fn simulate_matches_closed_loop_matrices() {
        let sys = double_integrator(2, 0.1, InputScaling::Dt).unwrap();
        let (q, r) = (Mat::identity(4, 4), Mat::identity(2, 2));
        let g = lqg_current(
            &sys,
            &q,
            &r,
            &(Mat::identity(4, 4) * 0.1),
            &(Mat::identity(2, 2) * 0.1),
        )
        .unwrap();
        let mut ctrl = g.controller();
        let cl = closed_loop(&sys, &ctrl).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let steps = 40;
        let w: Vec<Vec<f64>> = (0..steps)
            .map(|_| (0..4).map(|_| rng.random_range(-1.0..1.0)).collect())
            .collect();
        let e: Vec<Vec<f64>> = (0..steps)
            .map(|_| (0..2).map(|_| rng.random_range(-1.0..1.0)).collect())
            .collect();
        let x0 = vec![1.0, -0.5, 0.3, 0.2];
        // Run twice: the controller is reset, so the result does not depend on prior use.
        let _ = simulate(&sys, &mut ctrl, &x0, &w, &e, steps).unwrap();
        let traj = simulate(&sys, &mut ctrl, &x0, &w, &e, steps).unwrap();
        assert_eq!(traj.x.len(), steps + 1);
        assert_eq!(traj.u.len(), steps);
        assert_eq!(traj.y.len(), steps);
        let mut s = DVector::zeros(cl.n + cl.nk);
        s.rows_mut(0, 4).copy_from_slice(&x0);
        for k in 0..steps {
            let mut we = w[k].clone();
            we.extend_from_slice(&e[k]);
            let we = DVector::from_vec(we);
            let out = &cl.c * &s + &cl.d * &we;
            // Same arithmetic in a different association order; states stay O(10): 1e-10.
            for i in 0..4 {
                assert!((out[i] - traj.x[k][i]).abs() < 1e-10);
            }
            for i in 0..2 {
                assert!((out[4 + i] - traj.u[k][i]).abs() < 1e-10);
                let yk = traj.x[k][2 * i] + e[k][i];
                assert!((traj.y[k][i] - yk).abs() < 1e-12);
            }
            s = &cl.a * &s + &cl.b * &we;
        }
        let json = serde_json::to_string(&traj).unwrap();
        let back: Trajectory = serde_json::from_str(&json).unwrap();
        assert_eq!(back.x.len(), traj.x.len());
    }

    #[test]
    fn simulate_rejects_bad_lengths() {
        let sys = double_integrator(1, 0.1, InputScaling::Unit).unwrap();
        let g = lqg_current(
            &sys,
            &Mat::identity(2, 2),
            &Mat::identity(1, 1),
            &Mat::identity(2, 2),
            &Mat::identity(1, 1),
        )
        .unwrap();
        let mut ctrl = g.controller();
        let w = vec![vec![0.0; 2]; 3];
        let e = vec![vec![0.0; 1]; 3];
        assert!(simulate(&sys, &mut ctrl, &[0.0, 0.0], &w, &e, 3).is_ok());
        assert!(matches!(
            simulate(&sys, &mut ctrl, &[0.0], &w, &e, 3),
            Err(LtiError::LengthMismatch { .. })
        ));
        assert!(matches!(
            simulate(&sys, &mut ctrl, &[0.0, 0.0], &w, &e, 4),
            Err(LtiError::LengthMismatch { .. })
        ));
        let mut wbad = w.clone();
        wbad[1] = vec![0.0; 3];
        assert!(matches!(
            simulate(&sys, &mut ctrl, &[0.0, 0.0], &wbad, &e, 3),
            Err(LtiError::LengthMismatch { ref what, .. }) if what == "w[1]"
        ));
        let mut ebad = e.clone();
        ebad[2][0] = f64::NAN;
        assert!(matches!(
            simulate(&sys, &mut ctrl, &[0.0, 0.0], &w, &ebad, 3),
            Err(LtiError::NonFinite { .. })
        ));
    }
}
