//! LQR, the steady-state Kalman filter and LQG, in the paper's conventions (Appendix A).
//!
//! **LQR** (Example A.1): `u_k = K x_k` with
//! `K = -(B'PB + R)^{-1} B'PA` (note the sign: `u = K x`, not `u = -K x`), `P` the stabilising
//! solution of the DARE `(A, B, Q, R)`.
//!
//! **Kalman filter** (by duality): with process-noise covariance `W = H S_w H'` and
//! measurement-noise covariance `V`, `Sigma` (the covariance of `x_k - xhat_{k|k-1}`) is the
//! stabilising solution of the DARE `(A', C', W, V)`, and
//!
//! ```text
//! M = Sigma C' (C Sigma C' + V)^{-1},     L = A M,
//! predictor:         xhat_{k+1|k} = A xhat_{k|k-1} + B u_k + L (y_k - C xhat_{k|k-1}),
//! current estimate:  xhat_{k|k}   = xhat_{k|k-1} + M (y_k - C xhat_{k|k-1}),
//!                    xhat_{k+1|k} = A xhat_{k|k} + B u_k.
//! ```
//!
//! **LQG** (Example A.2) as a [`StateSpaceController`] with state `xi_k = xhat_{k|k-1}`:
//!
//! ```text
//! predictor (strictly proper), u_k = K xhat_{k|k-1}:
//!     A_K = A + B K - L C,   B_K = L,   C_K = K,   D_K = 0;
//! current estimate (feedthrough), u_k = K xhat_{k|k}:
//!     A_K = (A + B K)(I - M C),   B_K = (A + B K) M,   C_K = K (I - M C),   D_K = K M.
//! ```
//!
//! The current-estimate controller is the LQG optimum over all causal controllers that may use
//! `y_k` in `u_k`; the predictor is the optimum over strictly proper ones.

use crate::closed_loop::check_controller_dims;
use crate::controller::StateSpaceController;
use crate::error::LtiError;
use crate::matrix::Mat;
use crate::riccati::{check_symmetric, solve_dare, DareSolution};
use crate::system::StateSpace;
use serde::{Deserialize, Serialize};

/// Infinite-horizon LQR gain in the paper's sign convention, `u = K x`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Lqr {
    /// `K = -(B'PB + R)^{-1} B'PA` (`m x n`); `A + B K` is stable.
    #[serde(with = "crate::matrix::rows")]
    pub k: Mat,
    /// The DARE `(A, B, Q, R)` solution and its diagnostics (`dare.gain = -k`).
    pub dare: DareSolution,
}

/// LQR for the plant `sys` with state cost `Q >= 0` and input cost `R > 0`.
///
/// Errors: those of [`solve_dare`] (shapes, `Q`/`R` definiteness, no stabilising solution).
pub fn lqr(sys: &StateSpace, q: &Mat, r: &Mat) -> Result<Lqr, LtiError> {
    let dare = solve_dare(sys.a(), sys.b(), q, r)?;
    Ok(Lqr {
        k: -&dare.gain,
        dare,
    })
}

/// Steady-state Kalman filter gains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Kalman {
    /// Predictor gain `L = A Sigma C' (C Sigma C' + V)^{-1}` (`n x p`); `A - L C` is stable.
    #[serde(with = "crate::matrix::rows")]
    pub l: Mat,
    /// Current-estimate (measurement-update) gain `M = Sigma C' (C Sigma C' + V)^{-1}` (`n x p`).
    #[serde(with = "crate::matrix::rows")]
    pub m: Mat,
    /// A-priori error covariance `Sigma = Cov(x_k - xhat_{k|k-1})` (`n x n`).
    #[serde(with = "crate::matrix::rows")]
    pub sigma: Mat,
    /// A-posteriori error covariance `Cov(x_k - xhat_{k|k}) = Sigma - M C Sigma` (`n x n`).
    #[serde(with = "crate::matrix::rows")]
    pub sigma_filtered: Mat,
    /// The dual DARE `(A', C', H S_w H', V)` solution and its diagnostics (`dare.gain = L'`).
    pub dare: DareSolution,
}

/// Steady-state Kalman filter for `sys` with `w ~ (0, S_w)` (`n_w x n_w`, PSD) and
/// `e ~ (0, V)` (`p x p`, PD), by duality.
///
/// Errors: shapes, definiteness, and [`LtiError::NoStabilizingSolution`] when `(A, C)` is not
/// detectable or a unit-circle mode of `A` is not excited by `H S_w H'`. The latter is the case
/// of the waypoint tracking-error form ([`crate::tracking_error_form`], `H = -C^T`) of the double
/// integrator: the noise moves positions only, so the velocity modes (at 1) are never excited and
/// the Riccati limit filter is only marginally stable. A classical LQG baseline for that plant
/// needs some process noise on the velocities too (for example `H = I` with a small `S_w`).
pub fn kalman(sys: &StateSpace, sw: &Mat, v: &Mat) -> Result<Kalman, LtiError> {
    let (a, c, h) = (sys.a(), sys.c(), sys.h());
    check_symmetric("S_w", sw, sys.nw(), false)?;
    check_symmetric("V", v, sys.p(), true)?;
    let w = crate::riccati::symmetrize(&(h * sw * h.transpose()));
    let dare = solve_dare(&a.transpose(), &c.transpose(), &w, v).map_err(|e| match e {
        LtiError::NoStabilizingSolution { reason } => LtiError::NoStabilizingSolution {
            reason: format!(
                "Kalman filter: in filter terms (A, C) must be detectable and every mode of A on the \
                 unit circle must be excited by the process noise H S_w H' (the dual DARE with A', C', \
                 H S_w H', V reported: {reason})"
            ),
        },
        other => other,
    })?;
    let sigma = dare.p.clone();
    let l = dare.gain.transpose();
    let s = crate::riccati::symmetrize(&(c * &sigma * c.transpose() + v));
    // M' = S^{-1} C Sigma  (S symmetric PD).
    let m = s
        .lu()
        .solve(&(c * &sigma))
        .ok_or_else(|| LtiError::NoStabilizingSolution {
            reason: "C Sigma C' + V is singular".into(),
        })?
        .transpose();
    let sigma_filtered = crate::riccati::symmetrize(&(&sigma - &m * c * &sigma));
    Ok(Kalman {
        l,
        m,
        sigma,
        sigma_filtered,
        dare,
    })
}

/// Which state estimate the LQG controller feeds back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum EstimatorForm {
    /// `u_k = K xhat_{k|k-1}`: strictly proper (`D_K = 0`).
    Predictor,
    /// `u_k = K xhat_{k|k}`: uses `y_k` (`D_K = K M`).
    Current,
}

/// An LQG controller: LQR gain, Kalman gains, and their realisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Lqg {
    /// Which estimate is fed back.
    pub form: EstimatorForm,
    /// The LQR part (`u = K xhat`).
    pub lqr: Lqr,
    /// The Kalman part.
    pub kalman: Kalman,
    controller: StateSpaceController,
}

impl Lqg {
    /// The controller `(A_K, B_K, C_K, D_K)` (see the module docs), with zero internal state.
    pub fn controller(&self) -> StateSpaceController {
        let mut c = self.controller.clone();
        crate::Controller::reset(&mut c);
        c
    }
}

fn lqg(
    sys: &StateSpace,
    q: &Mat,
    r: &Mat,
    sw: &Mat,
    v: &Mat,
    form: EstimatorForm,
) -> Result<Lqg, LtiError> {
    let lqr = lqr(sys, q, r)?;
    let kalman = kalman(sys, sw, v)?;
    let (a, b, c) = (sys.a(), sys.b(), sys.c());
    let k = &lqr.k;
    let n = sys.n();
    let (ak, bk, ck, dk) = match form {
        EstimatorForm::Predictor => (
            a + b * k - &kalman.l * c,
            kalman.l.clone(),
            k.clone(),
            Mat::zeros(sys.m(), sys.p()),
        ),
        EstimatorForm::Current => {
            let abk = a + b * k;
            let i_mc = Mat::identity(n, n) - &kalman.m * c;
            (&abk * &i_mc, &abk * &kalman.m, k * &i_mc, k * &kalman.m)
        }
    };
    let controller = StateSpaceController::new(ak, bk, ck, dk)?;
    check_controller_dims(sys, &controller)?;
    Ok(Lqg {
        form,
        lqr,
        kalman,
        controller,
    })
}

/// Predictor-form LQG (`u_k = K xhat_{k|k-1}`, strictly proper) for state cost `Q`, input cost
/// `R`, disturbance covariance `S_w` (of `w`, so the process noise is `H S_w H'`) and
/// measurement-noise covariance `V`. The paper uses `S_w = eps_w^2 I`, `V = eps_e^2 I`.
pub fn lqg_predictor(
    sys: &StateSpace,
    q: &Mat,
    r: &Mat,
    sw: &Mat,
    v: &Mat,
) -> Result<Lqg, LtiError> {
    lqg(sys, q, r, sw, v, EstimatorForm::Predictor)
}

/// Current-estimate LQG (`u_k = K xhat_{k|k}`, with feedthrough `D_K = K M`); arguments as in
/// [`lqg_predictor`].
pub fn lqg_current(sys: &StateSpace, q: &Mat, r: &Mat, sw: &Mat, v: &Mat) -> Result<Lqg, LtiError> {
    lqg(sys, q, r, sw, v, EstimatorForm::Current)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closed_loop::{closed_loop, h2_cost};
    use crate::models::{double_integrator, InputScaling};
    use crate::riccati::spectral_radius;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn scalar(v: f64) -> Mat {
        Mat::from_element(1, 1, v)
    }

    fn random_mat(rng: &mut ChaCha8Rng, r: usize, c: usize, s: f64) -> Mat {
        Mat::from_fn(r, c, |_, _| rng.random_range(-s..s))
    }

    fn random_spd(rng: &mut ChaCha8Rng, n: usize, floor: f64) -> Mat {
        let l = random_mat(rng, n, n, 1.0);
        &l * l.transpose() + Mat::identity(n, n) * floor
    }

    /// Positive root of the scalar DARE `p = a^2 p - a^2 b^2 p^2 / (r + b^2 p) + q`.
    fn scalar_dare(a: f64, b: f64, q: f64, r: f64) -> f64 {
        let bb = b * b;
        let lin = r - q * bb - a * a * r;
        (-lin + (lin * lin + 4.0 * bb * q * r).sqrt()) / (2.0 * bb)
    }

    /// Scalar LQG: gains and costs from closed forms. The costs use the separation identity
    /// `J = tr(P W) + tr(K'(R + B'PB)K Sigma_est)` with `Sigma_est` the a-priori (predictor) or
    /// a-posteriori (current) error variance: an algebraic route independent of the closed-loop
    /// Lyapunov equation used by `h2_cost`.
    #[test]
    fn scalar_lqg_closed_form() {
        for &(a, b, c, h, q, r, sw, v) in &[
            (1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0),
            (1.2, 0.5, 2.0, 1.0, 1.0, 0.1, 0.3, 2.0),
            (0.7, 1.0, 1.0, 0.5, 2.0, 1.0, 1.0, 0.01),
            (-1.5, 2.0, 0.5, 1.0, 0.5, 3.0, 2.0, 0.5),
        ] {
            let sys = StateSpace::new(scalar(a), scalar(b), scalar(c), Some(scalar(h))).unwrap();
            let p = scalar_dare(a, b, q, r);
            let w = h * h * sw;
            let sig = scalar_dare(a, c, w, v);
            let k = -a * b * p / (r + b * b * p);
            let mgain = sig * c / (c * c * sig + v);
            let l = a * mgain;
            let sig_f = sig - mgain * c * sig;
            let pred =
                lqg_predictor(&sys, &scalar(q), &scalar(r), &scalar(sw), &scalar(v)).unwrap();
            let cur = lqg_current(&sys, &scalar(q), &scalar(r), &scalar(sw), &scalar(v)).unwrap();
            // Closed forms lose a few digits to cancellation: 1e-10 relative.
            let close = |x: f64, y: f64| (x - y).abs() <= 1e-10 * y.abs().max(1.0);
            assert!(close(pred.lqr.k[(0, 0)], k));
            assert!(close(pred.kalman.l[(0, 0)], l));
            assert!(close(pred.kalman.m[(0, 0)], mgain));
            assert!(close(pred.kalman.sigma_filtered[(0, 0)], sig_f));
            let weight = k * k * (r + b * b * p);
            let j_pred = p * w + weight * sig;
            let j_cur = p * w + weight * sig_f;
            let jp = h2_cost(
                &sys,
                &pred.controller(),
                &scalar(q),
                &scalar(r),
                &scalar(sw),
                &scalar(v),
            )
            .unwrap();
            let jc = h2_cost(
                &sys,
                &cur.controller(),
                &scalar(q),
                &scalar(r),
                &scalar(sw),
                &scalar(v),
            )
            .unwrap();
            // Lyapunov solve vs closed form: both near machine precision; 1e-9 relative.
            assert!((jp - j_pred).abs() <= 1e-9 * j_pred, "{jp} vs {j_pred}");
            assert!((jc - j_cur).abs() <= 1e-9 * j_cur, "{jc} vs {j_cur}");
            assert!(jc <= jp);
        }
    }

    fn di_problem() -> (StateSpace, Mat, Mat, Mat, Mat) {
        let sys = double_integrator(2, 0.1, InputScaling::Unit).unwrap();
        let q = Mat::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 0.1, 2.0, 0.1]));
        let r = Mat::identity(2, 2) * 0.5;
        let sw = Mat::identity(4, 4) * 0.01;
        let v = Mat::identity(2, 2) * 0.04;
        (sys, q, r, sw, v)
    }

    #[test]
    fn lqr_and_lqg_stabilise() {
        let (sys, q, r, sw, v) = di_problem();
        let l = lqr(&sys, &q, &r).unwrap();
        assert!(spectral_radius(&(sys.a() + sys.b() * &l.k)).unwrap() < 1.0);
        for g in [
            lqg_predictor(&sys, &q, &r, &sw, &v).unwrap(),
            lqg_current(&sys, &q, &r, &sw, &v).unwrap(),
        ] {
            assert!(spectral_radius(&(sys.a() - &g.kalman.l * sys.c())).unwrap() < 1.0);
            let cl = closed_loop(&sys, &g.controller()).unwrap();
            assert!(cl.spectral_radius().unwrap() < 1.0);
            // Separation: the closed-loop eigenvalues are those of A + B K and A - L C.
            let mut expect: Vec<f64> = (sys.a() + sys.b() * &l.k)
                .complex_eigenvalues()
                .iter()
                .chain(
                    (sys.a() - &g.kalman.l * sys.c())
                        .complex_eigenvalues()
                        .iter(),
                )
                .map(|z| z.norm())
                .collect();
            let mut got: Vec<f64> =
                cl.a.complex_eigenvalues()
                    .iter()
                    .map(|z| z.norm())
                    .collect();
            expect.sort_by(f64::total_cmp);
            got.sort_by(f64::total_cmp);
            for (x, y) in got.iter().zip(&expect) {
                // Eigenvalue moduli of a well-conditioned 8x8 problem: 1e-6 absolute.
                assert!((x - y).abs() < 1e-6, "{got:?} vs {expect:?}");
            }
        }
    }

    /// Optimality without the formula under test: random perturbations of every controller
    /// matrix never lower the Lyapunov-computed cost. Predictor LQG is optimal among strictly
    /// proper controllers (so `D_K` stays 0), current-estimate LQG among all causal ones.
    #[test]
    fn lqg_beats_perturbed_controllers() {
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        let (sys, q, r, sw, v) = di_problem();
        let mut problems = vec![(sys, q, r, sw, v)];
        for _ in 0..3 {
            let n = 3;
            let a = random_mat(&mut rng, n, n, 0.8);
            let b = random_mat(&mut rng, n, 2, 1.0);
            let c = random_mat(&mut rng, 2, n, 1.0);
            let h = random_mat(&mut rng, n, 2, 1.0);
            let sys = StateSpace::new(a, b, c, Some(h)).unwrap();
            problems.push((
                sys,
                random_spd(&mut rng, n, 0.1),
                random_spd(&mut rng, 2, 0.1),
                random_spd(&mut rng, 2, 0.1),
                random_spd(&mut rng, 2, 0.1),
            ));
        }
        for (sys, q, r, sw, v) in &problems {
            let pred = lqg_predictor(sys, q, r, sw, v).unwrap();
            let cur = lqg_current(sys, q, r, sw, v).unwrap();
            let jp = h2_cost(sys, &pred.controller(), q, r, sw, v).unwrap();
            let jc = h2_cost(sys, &cur.controller(), q, r, sw, v).unwrap();
            // The optimum over a larger class: cost can only go down (up to rounding, 1e-12).
            assert!(jc <= jp * (1.0 + 1e-12), "current {jc} > predictor {jp}");
            for (g, j0) in [(&pred, jp), (&cur, jc)] {
                let base = g.controller();
                let mut tried = 0;
                for trial in 0..20 {
                    let eps = [1e-1, 3e-2, 1e-2][trial % 3];
                    let pert = |m: &Mat, rng: &mut ChaCha8Rng| {
                        m + random_mat(
                            rng,
                            m.nrows(),
                            m.ncols(),
                            eps * (1.0 + crate::matrix::max_abs(m)),
                        )
                    };
                    let dk = if g.form == EstimatorForm::Predictor {
                        base.dk.clone()
                    } else {
                        pert(&base.dk, &mut rng)
                    };
                    let ctrl = StateSpaceController::new(
                        pert(&base.ak, &mut rng),
                        pert(&base.bk, &mut rng),
                        pert(&base.ck, &mut rng),
                        dk,
                    )
                    .unwrap();
                    match h2_cost(sys, &ctrl, q, r, sw, v) {
                        Ok(j) => {
                            tried += 1;
                            // A perturbation of size eps raises the cost by O(eps^2) relative
                            // (observed >= 2e-5 here) while both costs are accurate to ~1e-12: a
                            // 1e-10 relative slack cannot hide a non-optimal controller.
                            assert!(
                                j >= j0 * (1.0 - 1e-10),
                                "{:?}: perturbed cost {j} < LQG cost {j0}",
                                g.form
                            );
                        }
                        Err(LtiError::NotStable { .. }) => {}
                        Err(e) => panic!("{e}"),
                    }
                }
                assert!(
                    tried >= 10,
                    "most small perturbations must stay stabilising"
                );
            }
        }
    }

    #[test]
    fn lqg_serde_round_trip() {
        let (sys, q, r, sw, v) = di_problem();
        let g = lqg_current(&sys, &q, &r, &sw, &v).unwrap();
        // Exact equality needs serde_json's `float_roundtrip` feature (enabled in
        // dev-dependencies): the default float parser may be off by one ulp.
        let json = serde_json::to_string(&g).unwrap();
        let back: Lqg = serde_json::from_str(&json).unwrap();
        assert_eq!(back.form, g.form);
        assert_eq!(back.lqr, g.lqr);
        assert_eq!(back.kalman, g.kalman);
        let (c0, c1) = (g.controller(), back.controller());
        assert_eq!(
            (&c0.ak, &c0.bk, &c0.ck, &c0.dk),
            (&c1.ak, &c1.bk, &c1.ck, &c1.dk)
        );
    }

    #[test]
    fn kalman_rejects_undetectable_and_bad_noise() {
        // Velocity-only measurement of a double integrator: the position mode is undetectable.
        let a = Mat::from_row_slice(2, 2, &[1.0, 0.1, 0.0, 1.0]);
        let b = Mat::from_row_slice(2, 1, &[0.0, 1.0]);
        let c = Mat::from_row_slice(1, 2, &[0.0, 1.0]);
        let sys = StateSpace::new(a, b, c, None).unwrap();
        let e = kalman(&sys, &Mat::identity(2, 2), &Mat::identity(1, 1)).unwrap_err();
        assert!(
            matches!(e, LtiError::NoStabilizingSolution { ref reason } if reason.starts_with("Kalman")),
            "{e}"
        );
        let sys = double_integrator(1, 0.1, InputScaling::Unit).unwrap();
        // Tracking-error form: H = -C^T excites positions only, velocities (eigenvalue 1) are
        // never excited, so no stabilising filter exists.
        let te = crate::models::tracking_error_form(&sys).unwrap();
        let e = kalman(&te, &Mat::identity(1, 1), &Mat::identity(1, 1)).unwrap_err();
        assert!(matches!(e, LtiError::NoStabilizingSolution { .. }), "{e}");
        let e = kalman(&sys, &Mat::identity(2, 2), &Mat::zeros(1, 1)).unwrap_err();
        assert!(matches!(e, LtiError::NotPositive { ref what, .. } if what == "V"));
        let e = kalman(&sys, &Mat::identity(3, 3), &Mat::identity(1, 1)).unwrap_err();
        assert!(matches!(e, LtiError::DimensionMismatch { .. }));
    }
}
