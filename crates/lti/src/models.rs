//! Standard plants: the double integrator and the waypoint tracking-error form.
//!
//! The paper's experiments (Section 5 and Appendix B of Dean et al.) use a discrete double
//! integrator per axis,
//!
//! ```text
//! [p; v]_{k+1} = [[1, dt], [0, 1]] [p; v]_k + b u_k,     b = [0; 1]  (or [0; dt]),
//! ```
//!
//! observed through its positions, and track waypoints `r_k` given as positions. Because
//! positions are fixed points of the drift, `(A - I) C^T = 0`, the tracking error
//! `delta_k = xi_k - C^T r_k` obeys (see `docs/CONVENTIONS.md`)
//!
//! ```text
//! delta_{k+1} = A delta_k + B u_k - C^T w_k,     w_k = r_{k+1} - r_k,
//! ```
//!
//! i.e. it is the plant `(A, B, C, H = -C^T)` and the controller is fed `y_k - r_k`.

use crate::error::LtiError;
use crate::matrix::{max_abs, Mat};
use crate::system::StateSpace;
use serde::{Deserialize, Serialize};

/// How the input enters each axis of the double integrator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum InputScaling {
    /// `B` per axis `[0; 1]`: the input is a velocity increment (the paper's model).
    #[default]
    Unit,
    /// `B` per axis `[0; dt]`: the input is an acceleration held for one step.
    Dt,
}

/// Double integrator with `axes` independent axes and sampling time `dt`.
///
/// State `[p_1, v_1, p_2, v_2, ...]` (`n = 2 axes`), per-axis block `A_i = [[1, dt], [0, 1]]`,
/// `B_i = [0; 1]` ([`InputScaling::Unit`]) or `[0; dt]` ([`InputScaling::Dt`]) (`m = axes`),
/// `C` selects the positions (`p = axes`, `C = blkdiag([1, 0], ...)`), `H = I` (`n_w = n`).
///
/// Errors: `axes = 0`, or `dt` not finite and positive.
pub fn double_integrator(
    axes: usize,
    dt: f64,
    input: InputScaling,
) -> Result<StateSpace, LtiError> {
    if axes == 0 {
        return Err(LtiError::InvalidParameter {
            what: "axes".into(),
            value: 0.0,
            expected: "at least one axis".into(),
        });
    }
    if !(dt.is_finite() && dt > 0.0) {
        return Err(LtiError::InvalidParameter {
            what: "dt".into(),
            value: dt,
            expected: "a finite sampling time > 0".into(),
        });
    }
    let n = 2 * axes;
    let mut a = Mat::identity(n, n);
    let mut b = Mat::zeros(n, axes);
    let mut c = Mat::zeros(axes, n);
    let b_vel = match input {
        InputScaling::Unit => 1.0,
        InputScaling::Dt => dt,
    };
    for i in 0..axes {
        a[(2 * i, 2 * i + 1)] = dt;
        b[(2 * i + 1, i)] = b_vel;
        c[(i, 2 * i)] = 1.0;
    }
    StateSpace::new(a, b, c, None)
}

/// Relative tolerance of the identities checked by [`tracking_error_form`]: entries of the
/// residual must be below `1e-12 * max(1, max|A|)`, i.e. exact up to rounding of the entries.
const WAYPOINT_TOL: f64 = 1e-12;

/// Tracking-error form `(A, B, C, H = -C^T)` of a plant whose waypoints are positions `C^T r`.
///
/// With `delta_k = xi_k - C^T r_k` and `w_k = r_{k+1} - r_k`, `xi_{k+1} = A xi_k + B u_k` becomes
/// `delta_{k+1} = A delta_k + B u_k + (A - I) C^T r_k - C^T w_k`, which is the returned plant
/// exactly when `(A - I) C^T = 0` (waypoints are fixed points of the drift). The controller is fed
/// `y_k - r_k = C delta_k + (C C^T - I) r_k + e_k`, which equals `C delta_k + e_k` exactly when
/// `C C^T = I` (the waypoint coordinates are the measured coordinates). Both identities are
/// checked; the disturbance matrix `H` of `sys` is replaced by `-C^T`.
pub fn tracking_error_form(sys: &StateSpace) -> Result<StateSpace, LtiError> {
    let (a, c) = (sys.a(), sys.c());
    let n = sys.n();
    let tol = WAYPOINT_TOL * max_abs(a).max(1.0);
    let ct = c.transpose();
    let drift = (a - Mat::identity(n, n)) * &ct;
    let r1 = max_abs(&drift);
    if r1 > tol {
        return Err(LtiError::NotWaypointForm {
            condition: "(A - I) C^T = 0".into(),
            max_abs_residual: r1,
            tolerance: tol,
            why: "the waypoints C^T r must be fixed points of the dynamics (A C^T r = C^T r), otherwise \
                  the tracking error delta = xi - C^T r is driven by r itself and not only by \
                  w = r_{k+1} - r_k"
                .into(),
        });
    }
    let p = sys.p();
    let cct = c * &ct - Mat::identity(p, p);
    let r2 = max_abs(&cct);
    if r2 > tol {
        return Err(LtiError::NotWaypointForm {
            condition: "C C^T = I".into(),
            max_abs_residual: r2,
            tolerance: tol,
            why: "the rows of C must be orthonormal (C picks the waypoint coordinates), otherwise \
                  y - r = C delta + (C C^T - I) r + e depends on r and the controller input is not \
                  C delta + e"
                .into(),
        });
    }
    StateSpace::new(a.clone(), sys.b().clone(), c.clone(), Some(-ct))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn mat_vec(m: &Mat, v: &[f64]) -> Vec<f64> {
        (0..m.nrows())
            .map(|i| (0..m.ncols()).map(|j| m[(i, j)] * v[j]).sum())
            .collect()
    }

    #[test]
    fn double_integrator_structure() {
        let dt = 0.1;
        let s = double_integrator(2, dt, InputScaling::Unit).unwrap();
        // Reference written out by hand from the definition (entries 0, 1, dt: exact).
        #[rustfmt::skip]
        let a = Mat::from_row_slice(4, 4, &[
            1.0, dt, 0.0, 0.0,
            0.0, 1.0, 0.0, 0.0,
            0.0, 0.0, 1.0, dt,
            0.0, 0.0, 0.0, 1.0,
        ]);
        let b = Mat::from_row_slice(4, 2, &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        let c = Mat::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        assert_eq!(s.a(), &a);
        assert_eq!(s.b(), &b);
        assert_eq!(s.c(), &c);
        assert_eq!(s.h(), &Mat::identity(4, 4));
        let s = double_integrator(2, dt, InputScaling::Dt).unwrap();
        assert_eq!(s.b(), &(b * dt));
        assert!(matches!(
            double_integrator(0, dt, InputScaling::Unit),
            Err(LtiError::InvalidParameter { .. })
        ));
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                double_integrator(1, bad, InputScaling::Unit),
                Err(LtiError::InvalidParameter { .. })
            ));
        }
    }

    /// The issue's check: simulate the original system and the tracking-error system with the
    /// same inputs and `w_k = r_{k+1} - r_k`; `delta_k = xi_k - C^T r_k` at every step.
    #[test]
    fn tracking_error_form_matches_original_system() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for (axes, dt, scaling) in [
            (1, 0.1, InputScaling::Unit),
            (2, 0.05, InputScaling::Dt),
            (3, 1.0, InputScaling::Unit),
        ] {
            let sys = double_integrator(axes, dt, scaling).unwrap();
            let te = tracking_error_form(&sys).unwrap();
            assert_eq!(te.h(), &(-sys.c().transpose()));
            let (n, m) = (sys.n(), sys.m());
            let ct = sys.c().transpose();
            let steps = 60;
            let r: Vec<Vec<f64>> = (0..=steps)
                .map(|_| (0..axes).map(|_| rng.random_range(-5.0..5.0)).collect())
                .collect();
            let mut xi: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let ctr0 = mat_vec(&ct, &r[0]);
            let mut delta: Vec<f64> = xi.iter().zip(&ctr0).map(|(a, b)| a - b).collect();
            let zero_w = vec![0.0; sys.nw()];
            for k in 0..steps {
                let u: Vec<f64> = (0..m).map(|_| rng.random_range(-2.0..2.0)).collect();
                let w: Vec<f64> = r[k + 1].iter().zip(&r[k]).map(|(a, b)| a - b).collect();
                let mut xi_next = vec![0.0; n];
                sys.step(&xi, &u, &zero_w, &mut xi_next);
                let mut delta_next = vec![0.0; n];
                te.step(&delta, &u, &w, &mut delta_next);
                xi = xi_next;
                delta = delta_next;
                let ctr = mat_vec(&ct, &r[k + 1]);
                for i in 0..n {
                    let expect = xi[i] - ctr[i];
                    // Both recursions round differently; states stay O(100) over 60 steps, so
                    // 1e-9 absolute is ~1e5 ulps of headroom and far below any modelling error
                    // (a wrong sign of H gives errors O(1)).
                    assert!(
                        (delta[i] - expect).abs() < 1e-9,
                        "k={k} i={i}: {} vs {expect}",
                        delta[i]
                    );
                }
            }
        }
    }

    #[test]
    fn tracking_error_form_rejects_non_waypoint_plants() {
        // A velocity-observed integrator: C^T r is not a fixed point of A.
        let a = Mat::from_row_slice(2, 2, &[1.0, 0.1, 0.0, 1.0]);
        let b = Mat::from_row_slice(2, 1, &[0.0, 1.0]);
        let c = Mat::from_row_slice(1, 2, &[0.0, 1.0]);
        let sys = StateSpace::new(a.clone(), b.clone(), c, None).unwrap();
        let e = tracking_error_form(&sys).unwrap_err();
        assert!(
            matches!(e, LtiError::NotWaypointForm { ref condition, .. } if condition.starts_with("(A - I)"))
        );
        // Positions measured with gain 2: (A - I) C^T = 0 holds but C C^T != I.
        let c2 = Mat::from_row_slice(1, 2, &[2.0, 0.0]);
        let sys = StateSpace::new(a, b, c2, None).unwrap();
        let e = tracking_error_form(&sys).unwrap_err();
        assert!(
            matches!(e, LtiError::NotWaypointForm { ref condition, .. } if condition == "C C^T = I")
        );
    }
}
