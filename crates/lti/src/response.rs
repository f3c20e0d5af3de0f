//! Impulse responses and the closed-loop system responses `Phi`.
//!
//! For a discrete system `s+ = A s + B v`, `z = C s + D v` the impulse response has taps
//! `T(0) = D`, `T(t) = C A^{t-1} B` (`t >= 1`), so `z_k = sum_t T(t) v_{k-t}` from rest.
//!
//! For a plant and a controller the four system responses follow `docs/CONVENTIONS.md`:
//!
//! ```text
//! x_k = sum_{t>=1} Phi_xw(t) H w_{k-t} + Phi_xe(t) e_{k-t}
//! u_k = sum_{t>=0} Phi_uw(t) H w_{k-t} + Phi_ue(t) e_{k-t}      (Phi_uw(0) = 0, Phi_ue(0) = D_K)
//! ```
//!
//! `Phi_xw` and `Phi_uw` multiply `H w`, so they are the responses to an `n`-dimensional state
//! disturbance `d` entering as `x+ = A x + B u + d` (`Phi_xw` is `n x n`, `Phi_uw` is `m x n`);
//! `Phi_xe` is `n x p`, `Phi_ue` is `m x p`.

use crate::closed_loop::{assemble, ClosedLoop};
use crate::controller::StateSpaceController;
use crate::error::LtiError;
use crate::matrix::Mat;
use crate::system::{check_matrix, StateSpace};
use serde::{Deserialize, Serialize};

/// Taps `T(0) = D`, `T(t) = C A^{t-1} B` for `t = 1..=horizon` (`horizon + 1` matrices).
///
/// Errors: inconsistent shapes or non-finite entries.
pub fn impulse_response(
    a: &Mat,
    b: &Mat,
    c: &Mat,
    d: &Mat,
    horizon: usize,
) -> Result<Vec<Mat>, LtiError> {
    let ns = a.nrows();
    check_matrix("A", a, ns, ns, "square")?;
    check_matrix("B", b, ns, b.ncols(), "n_s x n_in (rows like A)")?;
    check_matrix("C", c, c.nrows(), ns, "n_out x n_s (columns like A)")?;
    check_matrix("D", d, c.nrows(), b.ncols(), "n_out x n_in")?;
    let mut taps = Vec::with_capacity(horizon + 1);
    taps.push(d.clone());
    // A^{t-1} B, advanced one step per tap.
    let mut apb = b.clone();
    for _ in 1..=horizon {
        taps.push(c * &apb);
        apb = a * apb;
    }
    Ok(taps)
}

impl ClosedLoop {
    /// Impulse response of the closed loop from `[w; e]` to `[x; u]` (`horizon + 1` taps).
    pub fn impulse_response(&self, horizon: usize) -> Result<Vec<Mat>, LtiError> {
        impulse_response(&self.a, &self.b, &self.c, &self.d, horizon)
    }
}

/// The four closed-loop system responses, each a list of taps indexed by delay
/// `t = 0..=horizon` (see the module docs; taps at `t = 0` are zero except `phi_ue[0] = D_K`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClosedLoopResponses {
    /// `Phi_xw(t)` (`n x n`): state response to the state disturbance `H w`.
    #[serde(with = "crate::matrix::rows::vec")]
    pub phi_xw: Vec<Mat>,
    /// `Phi_xe(t)` (`n x p`): state response to the measurement error `e`.
    #[serde(with = "crate::matrix::rows::vec")]
    pub phi_xe: Vec<Mat>,
    /// `Phi_uw(t)` (`m x n`): input response to `H w`.
    #[serde(with = "crate::matrix::rows::vec")]
    pub phi_uw: Vec<Mat>,
    /// `Phi_ue(t)` (`m x p`): input response to `e`.
    #[serde(with = "crate::matrix::rows::vec")]
    pub phi_ue: Vec<Mat>,
}

/// System responses of the loop `sys` + `ctrl`, taps `t = 0..=horizon`.
///
/// These are the infinite (IIR) responses truncated at `horizon`; for a stabilising controller
/// the neglected tail decays like `rho(A_cl)^horizon`.
pub fn closed_loop_responses(
    sys: &StateSpace,
    ctrl: &StateSpaceController,
    horizon: usize,
) -> Result<ClosedLoopResponses, LtiError> {
    let n = sys.n();
    let cl = assemble(sys, ctrl, &Mat::identity(n, n))?;
    let (m, p) = (sys.m(), sys.p());
    let taps = cl.impulse_response(horizon)?;
    let block = |r0: usize, nr: usize, c0: usize, nc: usize| -> Vec<Mat> {
        taps.iter()
            .map(|t| t.view((r0, c0), (nr, nc)).into_owned())
            .collect()
    };
    Ok(ClosedLoopResponses {
        phi_xw: block(0, n, 0, n),
        phi_xe: block(0, n, n, p),
        phi_uw: block(n, m, 0, n),
        phi_ue: block(n, m, n, p),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closed_loop::closed_loop;
    use crate::lqg::{lqg_current, lqg_predictor};
    use crate::models::{double_integrator, InputScaling};
    use crate::Controller;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn problem() -> (StateSpace, Mat, Mat, Mat, Mat) {
        let sys = double_integrator(2, 0.2, InputScaling::Unit).unwrap();
        let q = Mat::identity(4, 4);
        let r = Mat::identity(2, 2) * 0.3;
        let sw = Mat::identity(4, 4) * 0.05;
        let v = Mat::identity(2, 2) * 0.1;
        (sys, q, r, sw, v)
    }

    /// Independent path for the H2 cost: `sum_t ||W_out^{1/2} T(t) S^{1/2}||_F^2` over the
    /// impulse response equals the Lyapunov-based `h2_cost` (Cholesky factors as square roots).
    #[test]
    fn h2_cost_equals_sum_of_squared_taps() {
        let (sys, q, r, sw, v) = problem();
        for g in [
            lqg_predictor(&sys, &q, &r, &sw, &v).unwrap(),
            lqg_current(&sys, &q, &r, &sw, &v).unwrap(),
        ] {
            let cl = closed_loop(&sys, &g.controller()).unwrap();
            let rho = cl.spectral_radius().unwrap();
            // Tail of the sum beyond T is O(rho^{2T}); choose T with rho^{2T} < 1e-16.
            let horizon = (16.0 * std::f64::consts::LN_10 / (-2.0 * rho.ln())).ceil() as usize + 10;
            let taps = cl.impulse_response(horizon).unwrap();
            let lo = crate::matrix::block_diag(&[&q, &r]).cholesky().unwrap().l();
            let li = crate::matrix::block_diag(&[&sw, &v])
                .cholesky()
                .unwrap()
                .l();
            let sum: f64 = taps
                .iter()
                .map(|t| (lo.transpose() * t * &li).norm_squared())
                .sum();
            let j = cl.h2_cost(&q, &r, &sw, &v).unwrap();
            // Two different summation orders of the same convergent series: 1e-9 relative.
            assert!(
                (sum - j).abs() <= 1e-9 * j,
                "{:?}: taps {sum} vs Lyapunov {j}",
                g.form
            );
        }
    }

    /// The responses of a realised controller satisfy the achievability recursions of
    /// `docs/CONVENTIONS.md` (checked tap by tap, independently of how they were computed).
    #[test]
    fn responses_satisfy_achievability() {
        let (sys, q, r, sw, v) = problem();
        let (a, b, c) = (sys.a(), sys.b(), sys.c());
        for g in [
            lqg_predictor(&sys, &q, &r, &sw, &v).unwrap(),
            lqg_current(&sys, &q, &r, &sw, &v).unwrap(),
        ] {
            let ctrl = g.controller();
            let d = &ctrl.dk;
            let t = 30;
            let ph = closed_loop_responses(&sys, &ctrl, t).unwrap();
            for list in [&ph.phi_xw, &ph.phi_xe, &ph.phi_uw, &ph.phi_ue] {
                assert_eq!(list.len(), t + 1);
            }
            // Structural zeros at delay 0 (built from zero blocks: exact).
            assert_eq!(ph.phi_xw[0].norm(), 0.0);
            assert_eq!(ph.phi_xe[0].norm(), 0.0);
            assert_eq!(ph.phi_uw[0].norm(), 0.0);
            assert_eq!(&ph.phi_ue[0], d);
            let tol = 1e-10; // entries are O(1-10); products of a few O(1) matrices
            let n = sys.n();
            assert!((&ph.phi_xw[1] - Mat::identity(n, n)).amax() < tol);
            assert!((&ph.phi_xe[1] - b * d).amax() < tol);
            assert!((&ph.phi_uw[1] - d * c).amax() < tol);
            for k in 1..t {
                assert!((&ph.phi_xw[k + 1] - (a * &ph.phi_xw[k] + b * &ph.phi_uw[k])).amax() < tol);
                assert!((&ph.phi_xe[k + 1] - (a * &ph.phi_xe[k] + b * &ph.phi_ue[k])).amax() < tol);
                assert!((&ph.phi_uw[k + 1] - (&ph.phi_uw[k] * a + &ph.phi_ue[k] * c)).amax() < tol);
                assert!((&ph.phi_xw[k + 1] - (&ph.phi_xw[k] * a + &ph.phi_xe[k] * c)).amax() < tol);
            }
        }
    }

    /// Convolution with the responses reproduces a time-domain run of the controller
    /// (`x_0 = 0`, random `w`, `e`).
    #[test]
    fn responses_reproduce_time_domain() {
        let (sys, q, r, sw, v) = problem();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let g = lqg_current(&sys, &q, &r, &sw, &v).unwrap();
        let mut ctrl = g.controller();
        let steps = 25;
        let ph = closed_loop_responses(&sys, &ctrl, steps).unwrap();
        let (n, m, p, nw) = (sys.n(), sys.m(), sys.p(), sys.nw());
        let w: Vec<Vec<f64>> = (0..steps)
            .map(|_| (0..nw).map(|_| rng.random_range(-1.0..1.0)).collect())
            .collect();
        let e: Vec<Vec<f64>> = (0..steps)
            .map(|_| (0..p).map(|_| rng.random_range(-1.0..1.0)).collect())
            .collect();
        let mut x = vec![0.0; n];
        let h = sys.h();
        for k in 0..steps {
            let mut y = vec![0.0; p];
            sys.output(&x, &mut y);
            y.iter_mut().zip(&e[k]).for_each(|(a, b)| *a += b);
            let mut u = vec![0.0; m];
            ctrl.step(&y, &mut u);
            // Convolution prediction of x_k and u_k.
            let mut xc = nalgebra::DVector::zeros(n);
            let mut uc = nalgebra::DVector::zeros(m);
            for t in 0..=k {
                let hw = h * nalgebra::DVector::from_column_slice(&w[k - t]);
                let ev = nalgebra::DVector::from_column_slice(&e[k - t]);
                xc += &ph.phi_xw[t] * &hw + &ph.phi_xe[t] * &ev;
                uc += &ph.phi_uw[t] * &hw + &ph.phi_ue[t] * &ev;
            }
            for i in 0..n {
                assert!((xc[i] - x[i]).abs() < 1e-10, "k={k}");
            }
            for i in 0..m {
                assert!((uc[i] - u[i]).abs() < 1e-10, "k={k}");
            }
            let mut xn = vec![0.0; n];
            sys.step(&x, &u, &w[k], &mut xn);
            x = xn;
        }
    }

    #[test]
    fn impulse_response_convention() {
        let a = Mat::from_element(1, 1, 0.5);
        let b = Mat::from_element(1, 1, 2.0);
        let c = Mat::from_element(1, 1, 3.0);
        let d = Mat::from_element(1, 1, 7.0);
        let taps = impulse_response(&a, &b, &c, &d, 4).unwrap();
        // 7, 6, 3, 1.5, 0.75: powers of 1/2 times 6 are exact in binary.
        let expect = [7.0, 6.0, 3.0, 1.5, 0.75];
        assert_eq!(taps.iter().map(|t| t[(0, 0)]).collect::<Vec<_>>(), expect);
        assert!(impulse_response(&a, &b, &c, &Mat::zeros(2, 1), 3).is_err());
    }
}
