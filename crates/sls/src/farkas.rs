//! An independent check of a claimed primal infeasibility (a Farkas certificate).
//!
//! The conic program is `A x + s = b`, `s in K = {0}^{n_eq} x R_+^{n_ineq}`. If some `y` in the
//! dual cone `K* = R^{n_eq} x R_+^{n_ineq}` has `A'y = 0` and `b'y < 0`, no `x` is feasible: for a
//! feasible `x`, `y'(b - A x) = y's >= 0`, i.e. `b'y >= (A'y)'x = 0`. Clarabel returns such a `y`
//! (its `z`) with an infeasibility verdict; the check below recomputes everything from the
//! problem data `A, b` and the cones, trusting nothing the solver computed except `y` itself.
//!
//! In floating point `A'y` is never exactly zero, so the check is quantitative. After projecting
//! `y` onto `K*` (negative inequality entries set to zero: the projection is exactly in the cone)
//! and scaling it to `b'y = -1`, the residual `rho = ||A'y||_inf` gives, for every feasible `x`,
//! `-1 = b'y >= (A'y)'x >= -rho ||x||_1`, so
//!
//! ```text
//! every feasible x has ||x||_1 >= 1 / rho.
//! ```
//!
//! The verdict is accepted when `rho <= tolerance` ([`crate::SolverSettings::farkas_tolerance`],
//! default `1e-7`): no point with `||x||_1 < 1e7` is feasible, which for these programs (response
//! entries and norm epigraph variables of order one to a few hundred) is infeasibility. Otherwise
//! the solver's verdict is not believed and the synthesis reports
//! [`crate::SynthesisStatus::NotSolved`].

use clarabel::algebra::CscMatrix;
use serde::{Deserialize, Serialize};

/// The recomputed Farkas certificate of an infeasibility verdict.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FarkasCheck {
    /// `||A'y||_inf` after projecting `y` onto the dual cone and scaling to `b'y = -1` (`NaN`
    /// when there is no usable `y`: non-finite, or `b'y >= 0` after projection).
    pub residual: f64,
    /// `b'y` of the projected certificate before scaling (must be `< 0`).
    pub b_dot_y: f64,
    /// Largest violation of the dual cone by the solver's `y` before projection,
    /// `max(0, -min_i y_ineq_i)`, relative to `||y||_inf`.
    pub cone_violation: f64,
    /// The tolerance `rho` was compared with.
    pub tolerance: f64,
    /// `1 / rho`: every feasible point would need `||x||_1` at least this.
    pub min_feasible_l1: f64,
    /// Whether the certificate proves infeasibility (`residual <= tolerance`).
    pub verified: bool,
}

/// Check `y` as a certificate of infeasibility of `A x + s = b`, `s in {0}^{n_eq} x R_+^rest`.
pub(crate) fn check(
    a: &CscMatrix<f64>,
    b: &[f64],
    n_eq: usize,
    y: &[f64],
    tolerance: f64,
) -> FarkasCheck {
    let fail = |b_dot_y: f64, cone_violation: f64| FarkasCheck {
        residual: f64::NAN,
        b_dot_y,
        cone_violation,
        tolerance,
        min_feasible_l1: 0.0,
        verified: false,
    };
    if y.len() != b.len() || y.len() != a.m || y.iter().any(|v| !v.is_finite()) {
        return fail(f64::NAN, f64::NAN);
    }
    let ymax = y.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    if ymax == 0.0 {
        return fail(0.0, 0.0);
    }
    let cone_violation = y[n_eq..].iter().fold(0.0_f64, |m, v| m.max(-v)) / ymax;
    // Projection onto K*: the zero cone's dual is free, the nonnegative orthant is self-dual.
    let proj: Vec<f64> = y
        .iter()
        .enumerate()
        .map(|(i, &v)| if i >= n_eq { v.max(0.0) } else { v })
        .collect();
    let by: f64 = proj.iter().zip(b).map(|(y, b)| y * b).sum();
    if by.is_nan() || by >= 0.0 {
        return fail(by, cone_violation);
    }
    let scale = -1.0 / by;
    // A'y column by column (CSC: column j holds rows rowval[colptr[j]..colptr[j+1]]).
    let mut rho = 0.0_f64;
    for j in 0..a.n {
        let mut s = 0.0;
        for k in a.colptr[j]..a.colptr[j + 1] {
            s += a.nzval[k] * proj[a.rowval[k]];
        }
        rho = rho.max((s * scale).abs());
    }
    FarkasCheck {
        residual: rho,
        b_dot_y: by,
        cone_violation,
        tolerance,
        min_feasible_l1: if rho > 0.0 { 1.0 / rho } else { f64::INFINITY },
        verified: rho <= tolerance,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `x = 1` and `x <= 0` (as `x + s = 0`, `s >= 0`), i.e. `A = [1; 1]`, `b = [1; 0]`,
    /// `n_eq = 1`: `y = (-1, 1)` gives `A'y = 0`, `b'y = -1`.
    fn tiny() -> (CscMatrix<f64>, Vec<f64>) {
        (
            CscMatrix::new(2, 1, vec![0, 2], vec![0, 1], vec![1.0, 1.0]),
            vec![1.0, 0.0],
        )
    }

    #[test]
    fn exact_certificate_is_verified() {
        let (a, b) = tiny();
        let c = check(&a, &b, 1, &[-1.0, 1.0], 1e-9);
        assert!(c.verified, "{c:?}");
        assert_eq!(c.residual, 0.0);
        assert_eq!(c.b_dot_y, -1.0);
        // Scaling does not matter; a tiny cone violation is projected away.
        let c = check(&a, &b, 1, &[-3.0, 3.0], 1e-9);
        assert!(c.verified);
    }

    #[test]
    fn forged_certificates_fail() {
        let (a, b) = tiny();
        // b'y < 0 but A'y = -1 + 0.5 != 0.
        let c = check(&a, &b, 1, &[-1.0, 0.5], 1e-9);
        assert!(!c.verified && (c.residual - 0.5).abs() < 1e-15, "{c:?}");
        // y outside the dual cone: after projection (-1, 0), A'y = -1.
        let c = check(&a, &b, 1, &[-1.0, -1.0], 1e-9);
        assert!(!c.verified && c.cone_violation > 0.0);
        // b'y >= 0: no certificate at all.
        let c = check(&a, &b, 1, &[1.0, 1.0], 1e-9);
        assert!(!c.verified && c.residual.is_nan());
        // Non-finite, zero, or wrongly sized y.
        for y in [vec![f64::NAN, 1.0], vec![0.0, 0.0], vec![-1.0]] {
            assert!(!check(&a, &b, 1, &y, 1e-9).verified);
        }
    }
}
