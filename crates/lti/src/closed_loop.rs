//! The interconnection of a plant and a state-space controller, and its H2 (LQG) cost.
//!
//! Plant `x+ = A x + B u + H w`, `y = C x + e`; controller `xi+ = A_K xi + B_K y`,
//! `u = C_K xi + D_K y`. Eliminating `y` and `u` gives, with closed-loop state `s = [x; xi]`,
//! inputs `[w; e]` and outputs `[x; u]`,
//!
//! ```text
//! s+     = [A + B D_K C   B C_K] s + [H   B D_K] [w]
//!          [B_K C         A_K  ]     [0   B_K  ] [e]
//!
//! [x; u] = [I        0  ] s + [0   0  ] [w]
//!          [D_K C    C_K]     [0   D_K] [e]
//! ```

use crate::controller::StateSpaceController;
use crate::error::LtiError;
use crate::matrix::Mat;
use crate::riccati::{check_symmetric, solve_dlyap, spectral_radius};
use crate::system::StateSpace;
use crate::Controller;
use serde::{Deserialize, Serialize};

/// Closed-loop state-space matrices `(A_cl, B_cl, C_cl, D_cl)` from `[w; e]` to `[x; u]` with
/// state `[x; xi]` (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClosedLoop {
    /// `A_cl` (`(n + n_K) x (n + n_K)`).
    #[serde(with = "crate::matrix::rows")]
    pub a: Mat,
    /// `B_cl` (`(n + n_K) x (n_w + p)`), columns ordered `[w, e]`.
    #[serde(with = "crate::matrix::rows")]
    pub b: Mat,
    /// `C_cl` (`(n + m) x (n + n_K)`), rows ordered `[x, u]`.
    #[serde(with = "crate::matrix::rows")]
    pub c: Mat,
    /// `D_cl` (`(n + m) x (n_w + p)`): only the `u`-from-`e` block `D_K` is non-zero.
    #[serde(with = "crate::matrix::rows")]
    pub d: Mat,
    /// Plant state dimension `n`.
    pub n: usize,
    /// Controller order `n_K`.
    pub nk: usize,
    /// Input dimension `m`.
    pub m: usize,
    /// Output / measurement-error dimension `p`.
    pub p: usize,
    /// Disturbance dimension `n_w`.
    pub nw: usize,
}

/// Check that the controller maps `p` measurements to `m` inputs.
pub(crate) fn check_controller_dims(
    sys: &StateSpace,
    ctrl: &StateSpaceController,
) -> Result<(), LtiError> {
    if ctrl.input_dim() != sys.m() || ctrl.output_dim() != sys.p() {
        return Err(LtiError::DimensionMismatch {
            what: "controller (D_K)".into(),
            expected: format!(
                "{} x {} (m inputs x p measurements of the plant)",
                sys.m(),
                sys.p()
            ),
            got_rows: ctrl.input_dim(),
            got_cols: ctrl.output_dim(),
        });
    }
    Ok(())
}

/// Assemble the closed loop of `sys` and `ctrl` (see the module docs).
///
/// `h` overrides the plant's disturbance matrix (used by [`crate::closed_loop_responses`] with
/// `H = I`).
pub(crate) fn assemble(
    sys: &StateSpace,
    ctrl: &StateSpaceController,
    h: &Mat,
) -> Result<ClosedLoop, LtiError> {
    check_controller_dims(sys, ctrl)?;
    let (a, b, c) = (sys.a(), sys.b(), sys.c());
    let (n, m, p, nw, nk) = (sys.n(), sys.m(), sys.p(), h.ncols(), ctrl.order());
    let (ak, bk, ck, dk) = (&ctrl.ak, &ctrl.bk, &ctrl.ck, &ctrl.dk);
    let mut acl = Mat::zeros(n + nk, n + nk);
    acl.view_mut((0, 0), (n, n)).copy_from(&(a + b * dk * c));
    acl.view_mut((0, n), (n, nk)).copy_from(&(b * ck));
    acl.view_mut((n, 0), (nk, n)).copy_from(&(bk * c));
    acl.view_mut((n, n), (nk, nk)).copy_from(ak);
    let mut bcl = Mat::zeros(n + nk, nw + p);
    bcl.view_mut((0, 0), (n, nw)).copy_from(h);
    bcl.view_mut((0, nw), (n, p)).copy_from(&(b * dk));
    bcl.view_mut((n, nw), (nk, p)).copy_from(bk);
    let mut ccl = Mat::zeros(n + m, n + nk);
    ccl.view_mut((0, 0), (n, n)).fill_with_identity();
    ccl.view_mut((n, 0), (m, n)).copy_from(&(dk * c));
    ccl.view_mut((n, n), (m, nk)).copy_from(ck);
    let mut dcl = Mat::zeros(n + m, nw + p);
    dcl.view_mut((n, nw), (m, p)).copy_from(dk);
    Ok(ClosedLoop {
        a: acl,
        b: bcl,
        c: ccl,
        d: dcl,
        n,
        nk,
        m,
        p,
        nw,
    })
}

/// Closed loop of the plant `sys` and the controller `ctrl`, inputs `[w; e]`, outputs `[x; u]`,
/// state `[x; xi]`.
///
/// Errors: the controller's dimensions do not match the plant (`m x p`).
pub fn closed_loop(sys: &StateSpace, ctrl: &StateSpaceController) -> Result<ClosedLoop, LtiError> {
    assemble(sys, ctrl, sys.h())
}

impl ClosedLoop {
    /// Spectral radius of `A_cl`; the loop is internally stable iff it is below one.
    pub fn spectral_radius(&self) -> Result<f64, LtiError> {
        spectral_radius(&self.a)
    }

    /// Steady-state `E[x'Qx + u'Ru]` for `w_k ~ N(0, S_w)`, `e_k ~ N(0, V)` i.i.d. and independent:
    ///
    /// ```text
    /// Sigma_s = A_cl Sigma_s A_cl' + B_cl S B_cl',    S = blkdiag(S_w, V),
    /// cost    = tr( blkdiag(Q, R) (C_cl Sigma_s C_cl' + D_cl S D_cl') ),
    /// ```
    ///
    /// the last term being the feedthrough `u_k ∋ D_K e_k` (`s_k` is independent of the current
    /// inputs). This equals `sum_t || blkdiag(Q, R)^{1/2} T(t) S^{1/2} ||_F^2` over the impulse
    /// response taps `T(t)` of the closed loop.
    ///
    /// Errors: shapes, `Q`, `S_w` not symmetric PSD, `R`, `V` not symmetric PSD, and
    /// [`LtiError::NotStable`] when the closed loop is unstable (infinite cost).
    pub fn h2_cost(&self, q: &Mat, r: &Mat, sw: &Mat, v: &Mat) -> Result<f64, LtiError> {
        let (n, m, p, nw) = (self.n, self.m, self.p, self.nw);
        check_symmetric("Q", q, n, false)?;
        check_symmetric("R", r, m, false)?;
        check_symmetric("S_w", sw, nw, false)?;
        check_symmetric("V", v, p, false)?;
        let rho = self.spectral_radius()?;
        if rho >= 1.0 {
            return Err(LtiError::NotStable {
                what: "closed-loop A_cl".into(),
                spectral_radius: rho,
                hint: "the controller does not stabilise the plant, so the steady-state cost is infinite".into(),
            });
        }
        let s = crate::matrix::block_diag(&[sw, v]);
        let wout = crate::matrix::block_diag(&[q, r]);
        let sigma = solve_dlyap(&self.a, &(&self.b * &s * self.b.transpose()))?;
        let out_cov = &self.c * sigma * self.c.transpose() + &self.d * s * self.d.transpose();
        Ok((wout * out_cov).trace())
    }
}

/// Spectral radius of the closed loop of `sys` and `ctrl` (below one iff internally stable).
pub fn closed_loop_spectral_radius(
    sys: &StateSpace,
    ctrl: &StateSpaceController,
) -> Result<f64, LtiError> {
    closed_loop(sys, ctrl)?.spectral_radius()
}

/// Steady-state LQG cost `E[x'Qx + u'Ru]` of `ctrl` on `sys` for `w ~ N(0, S_w)`, `e ~ N(0, V)`
/// i.i.d.; see [`ClosedLoop::h2_cost`].
pub fn h2_cost(
    sys: &StateSpace,
    ctrl: &StateSpaceController,
    q: &Mat,
    r: &Mat,
    sw: &Mat,
    v: &Mat,
) -> Result<f64, LtiError> {
    closed_loop(sys, ctrl)?.h2_cost(q, r, sw, v)
}
