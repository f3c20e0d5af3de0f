//! Discrete algebraic Riccati and Lyapunov equations, and the spectral radius.
//!
//! No mature Rust crate solves the DARE (there is no ordered real Schur / QZ decomposition in
//! the Rust linear-algebra crates either), so it is written here by hand with the **structured
//! doubling algorithm** (SDA) and checked after every solve.
//!
//! # DARE
//!
//! ```text
//! P = A' P A - A' P B (R + B' P B)^{-1} B' P A + Q,     Q = Q' >= 0,  R = R' > 0,
//! ```
//!
//! with the stabilising solution `P = P' >= 0`: `A - B K` is stable for
//! `K = (R + B' P B)^{-1} B' P A`. It exists and is unique when `(A, B)` is stabilisable and
//! `(Q, A)` has no unobservable modes on the unit circle.
//!
//! ## Reference
//! E. K.-W. Chu, H.-Y. Fan, W.-W. Lin, C.-S. Wang, *Structure-preserving algorithms for periodic
//! discrete-time algebraic Riccati equations*, Int. J. Control 77 (2004); W.-W. Lin, S.-F. Xu,
//! *Convergence analysis of structure-preserving doubling algorithms for Riccati-type matrix
//! equations*, SIAM J. Matrix Anal. Appl. 28 (2006). With `G_0 = B R^{-1} B'`, `H_0 = Q`,
//! `A_0 = A`, the iteration
//!
//! ```text
//! W_k     = I + G_k H_k
//! A_{k+1} = A_k W_k^{-1} A_k
//! G_{k+1} = G_k + A_k W_k^{-1} G_k A_k'
//! H_{k+1} = H_k + A_k' H_k W_k^{-1} A_k
//! ```
//!
//! converges quadratically `H_k -> P` when the closed loop has no eigenvalue on the unit circle
//! (`W_k` is always invertible: `G_k, H_k >= 0`).
//!
//! # Lyapunov equation
//!
//! `X = A X A' + Q` for stable `A`, by Smith's doubling iteration
//! `X_{k+1} = X_k + A_k X_k A_k'`, `A_{k+1} = A_k^2`, `X_0 = Q`, so `X_k = sum_{t < 2^k} A^t Q A'^t`.

use crate::error::LtiError;
use crate::matrix::Mat;
use crate::system::check_matrix;
use serde::{Deserialize, Serialize};

/// Settings of [`solve_dare_with`]. The defaults are those of [`solve_dare`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DareOptions {
    /// Iteration cap of the doubling iteration (default 100; quadratic convergence needs about
    /// `log2` of the number of steps the closed loop needs to decay, typically 5-15).
    pub max_iterations: usize,
    /// Stop when `||H_{k+1} - H_k||_F <= tolerance * ||H_{k+1}||_F` (default `1e-13`).
    pub tolerance: f64,
    /// Largest accepted relative residual, see [`DareSolution::residual`] (default `1e-8`).
    pub residual_tolerance: f64,
    /// The closed loop must satisfy `rho(A - B K) <= 1 - stability_margin` (default `1e-9`):
    /// a computed radius within this of 1 is a unit-circle eigenvalue (no stabilising solution).
    pub stability_margin: f64,
}

impl Default for DareOptions {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            tolerance: 1e-13,
            residual_tolerance: 1e-8,
            stability_margin: 1e-9,
        }
    }
}

/// The stabilising solution of a DARE with its diagnostics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DareSolution {
    /// `P = P' >= 0` (`n x n`).
    #[serde(with = "crate::matrix::rows")]
    pub p: Mat,
    /// `K = (R + B' P B)^{-1} B' P A` (`m x n`); `A - B K` is stable. (The LQR input is
    /// `u = -K x`; see [`crate::lqr`] for the paper's sign convention.)
    #[serde(with = "crate::matrix::rows")]
    pub gain: Mat,
    /// `||A'PA - A'PB (R+B'PB)^{-1} B'PA + Q - P||_F / (||A'PA||_F + ||Q||_F + ||P||_F)`
    /// (0 when the denominator is 0).
    pub residual: f64,
    /// `rho(A - B K)`, below one.
    pub closed_loop_spectral_radius: f64,
    /// Doubling iterations used.
    pub iterations: usize,
}

/// Spectral radius `max_i |lambda_i(A)|` of a square matrix, from nalgebra's real Schur form.
pub fn spectral_radius(a: &Mat) -> Result<f64, LtiError> {
    let n = a.nrows();
    check_matrix("A", a, n, n, "square")?;
    if n == 0 {
        return Ok(0.0);
    }
    let schur = nalgebra::linalg::Schur::try_new(a.clone(), f64::EPSILON, 100_000)
        .ok_or_else(|| LtiError::EigenvalueFailure { what: "A".into() })?;
    Ok(schur
        .complex_eigenvalues()
        .iter()
        .fold(0.0_f64, |acc, z| acc.max(z.norm())))
}

/// Largest absolute entry of `M - M'`.
fn asymmetry(m: &Mat) -> f64 {
    let n = m.nrows();
    let mut worst = 0.0_f64;
    for i in 0..n {
        for j in 0..i {
            worst = worst.max((m[(i, j)] - m[(j, i)]).abs());
        }
    }
    worst
}

/// Frobenius norm computed with scaling, so that it does not overflow for entries near `f64::MAX`.
fn fro(m: &Mat) -> f64 {
    let s = crate::matrix::max_abs(m);
    if s == 0.0 || !s.is_finite() {
        return s;
    }
    s * (m / s).norm()
}

/// `(M + M') / 2`.
pub(crate) fn symmetrize(m: &Mat) -> Mat {
    (m + m.transpose()) * 0.5
}

/// Check that `m` is `n x n`, finite, symmetric (to `1e-10` relative) and positive
/// semidefinite (`definite = false`: `lambda_min >= -1e-10 lambda_max`) or definite
/// (`definite = true`: `lambda_min > 1e-13 lambda_max`, i.e. numerically invertible).
/// The tolerances allow for rounding in matrices assembled as products (for example `H S H'`).
pub(crate) fn check_symmetric(
    what: &str,
    m: &Mat,
    n: usize,
    definite: bool,
) -> Result<(), LtiError> {
    check_matrix(what, m, n, n, &format!("{n} x {n}"))?;
    let scale = crate::matrix::max_abs(m);
    let kind = if definite { "definite" } else { "semidefinite" };
    let asym = asymmetry(m);
    if asym > 1e-10 * scale {
        return Err(LtiError::NotPositive {
            what: what.into(),
            kind: kind.into(),
            detail: format!(
                "not symmetric: max |M - M'| = {asym:e} (entries up to {scale:e}); symmetrise it"
            ),
        });
    }
    if n == 0 {
        return Ok(());
    }
    let eig = nalgebra::linalg::SymmetricEigen::try_new(symmetrize(m), f64::EPSILON, 100_000)
        .ok_or_else(|| LtiError::EigenvalueFailure { what: what.into() })?;
    let lmin = eig
        .eigenvalues
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min);
    let lmax = eig
        .eigenvalues
        .iter()
        .cloned()
        .fold(0.0_f64, |a, b| a.max(b.abs()));
    let ok = if definite {
        lmin > 1e-13 * lmax && lmin > 0.0
    } else {
        lmin >= -1e-10 * lmax
    };
    if !ok {
        return Err(LtiError::NotPositive {
            what: what.into(),
            kind: kind.into(),
            detail: format!(
                "smallest eigenvalue is {lmin:e} (largest |eigenvalue| {lmax:e}); {}",
                if definite {
                    "every eigenvalue must be > 0 (add a multiple of the identity)"
                } else {
                    "every eigenvalue must be >= 0"
                }
            ),
        });
    }
    Ok(())
}

/// Stabilising solution of `P = A'PA - A'PB (R + B'PB)^{-1} B'PA + Q` with default
/// [`DareOptions`]. See the module docs.
///
/// Errors: shape or finiteness ([`LtiError::DimensionMismatch`], [`LtiError::NonFinite`]),
/// `Q` not symmetric PSD or `R` not symmetric PD ([`LtiError::NotPositive`], naming the smallest
/// eigenvalue), and [`LtiError::NoStabilizingSolution`] when the iteration diverges or does not
/// converge, the residual is too large, or the closed loop is not stable (for example
/// `(A, B)` not stabilisable, or a unit-circle mode of `A` not seen by `Q`).
pub fn solve_dare(a: &Mat, b: &Mat, q: &Mat, r: &Mat) -> Result<DareSolution, LtiError> {
    solve_dare_with(a, b, q, r, &DareOptions::default())
}

/// [`solve_dare`] with explicit settings.
pub fn solve_dare_with(
    a: &Mat,
    b: &Mat,
    q: &Mat,
    r: &Mat,
    opts: &DareOptions,
) -> Result<DareSolution, LtiError> {
    let n = a.nrows();
    if n == 0 {
        return Err(LtiError::DimensionMismatch {
            what: "A".into(),
            expected: "square and non-empty".into(),
            got_rows: a.nrows(),
            got_cols: a.ncols(),
        });
    }
    check_matrix("A", a, n, n, "square (n x n)")?;
    let m = b.ncols();
    check_matrix("B", b, n, m, &format!("{n} x m"))?;
    if m == 0 {
        return Err(LtiError::DimensionMismatch {
            what: "B".into(),
            expected: format!("{n} x m with m >= 1"),
            got_rows: b.nrows(),
            got_cols: b.ncols(),
        });
    }
    check_symmetric("Q", q, n, false)?;
    check_symmetric("R", r, m, true)?;
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if opts.max_iterations == 0 || !positive(opts.tolerance) || !positive(opts.residual_tolerance) {
        return Err(LtiError::InvalidParameter {
            what: "DareOptions".into(),
            value: opts.tolerance.min(opts.residual_tolerance),
            expected: "max_iterations >= 1, tolerance > 0, residual_tolerance > 0".into(),
        });
    }
    if !(0.0..1.0).contains(&opts.stability_margin) {
        return Err(LtiError::InvalidParameter {
            what: "DareOptions::stability_margin".into(),
            value: opts.stability_margin,
            expected: "in [0, 1)".into(),
        });
    }

    // G_0 = B R^{-1} B' via Cholesky of R (R is PD, checked above).
    let r_sym = symmetrize(r);
    let chol = r_sym
        .clone()
        .cholesky()
        .ok_or_else(|| LtiError::NotPositive {
            what: "R".into(),
            kind: "definite".into(),
            detail: "Cholesky factorisation failed".into(),
        })?;
    let rinv_bt = chol.solve(&b.transpose());
    let mut g = symmetrize(&(b * rinv_bt));
    let mut h = symmetrize(q);
    let mut ak = a.clone();
    let eye = Mat::identity(n, n);
    let mut iterations = 0;
    let mut converged = false;
    let mut last_change = f64::INFINITY;
    while iterations < opts.max_iterations {
        iterations += 1;
        let w = &eye + &g * &h;
        let mut rhs = Mat::zeros(n, 2 * n);
        rhs.view_mut((0, 0), (n, n)).copy_from(&ak);
        rhs.view_mut((0, n), (n, n)).copy_from(&g);
        let sol = w
            .lu()
            .solve(&rhs)
            .ok_or_else(|| LtiError::NoStabilizingSolution {
                reason: format!(
                    "doubling iteration {iterations}: I + G H became singular (diverging iterates)"
                ),
            })?;
        let winv_a = sol.columns(0, n).into_owned();
        let winv_g = sol.columns(n, n).into_owned();
        let h_next = symmetrize(&(&h + ak.transpose() * &h * &winv_a));
        let g_next = symmetrize(&(&g + &ak * winv_g * ak.transpose()));
        let a_next = &ak * &winv_a;
        if h_next
            .iter()
            .chain(g_next.iter())
            .chain(a_next.iter())
            .any(|v| !v.is_finite())
        {
            return Err(LtiError::NoStabilizingSolution {
                reason: format!(
                    "doubling iterates overflowed at iteration {iterations}: the pair (A, B) is probably \
                     not stabilisable (an unstable mode the input cannot reach)"
                ),
            });
        }
        let change = fro(&(&h_next - &h));
        let size = fro(&h_next);
        if !size.is_finite() || !change.is_finite() {
            return Err(LtiError::NoStabilizingSolution {
                reason: format!(
                    "doubling iterates grow without bound (norm overflow at iteration {iterations}): the pair \
                     (A, B) is probably not stabilisable (an unstable mode the input cannot reach)"
                ),
            });
        }
        h = h_next;
        g = g_next;
        ak = a_next;
        last_change = if size > 0.0 { change / size } else { change };
        if change <= opts.tolerance * size {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(LtiError::NoStabilizingSolution {
            reason: format!(
                "doubling iteration did not converge in {} iterations (last relative change {last_change:e}); \
                 this happens when the closed loop would have an eigenvalue on the unit circle: (A, B) not \
                 stabilisable or a unit-circle mode of A unobservable from Q",
                opts.max_iterations
            ),
        });
    }
    let p = h;
    let (gain, residual) = dare_gain_and_residual(a, b, q, r, &p)?;
    let rho = spectral_radius(&(a - b * &gain))?;
    if rho > 1.0 - opts.stability_margin {
        return Err(LtiError::NoStabilizingSolution {
            reason: format!(
                "the solution found leaves rho(A - B K) = {rho} (needs < {}): a mode on or outside the unit \
                 circle is not stabilisable through B or not detectable from Q (penalise it in Q or \
                 actuate it)",
                1.0 - opts.stability_margin
            ),
        });
    }
    if residual.is_nan() || residual > opts.residual_tolerance {
        return Err(LtiError::NoStabilizingSolution {
            reason: format!(
                "relative residual {residual:e} exceeds {:e}: the problem is too ill-conditioned for the \
                 doubling algorithm",
                opts.residual_tolerance
            ),
        });
    }
    Ok(DareSolution {
        p,
        gain,
        residual,
        closed_loop_spectral_radius: rho,
        iterations,
    })
}

/// `K = (R + B'PB)^{-1} B'PA` and the relative DARE residual of `P`.
fn dare_gain_and_residual(
    a: &Mat,
    b: &Mat,
    q: &Mat,
    r: &Mat,
    p: &Mat,
) -> Result<(Mat, f64), LtiError> {
    let pa = p * a;
    let pb = p * b;
    let s = symmetrize(&(r + b.transpose() * &pb));
    let bt_pa = b.transpose() * &pa;
    let gain = s
        .clone()
        .lu()
        .solve(&bt_pa)
        .ok_or_else(|| LtiError::NoStabilizingSolution {
            reason: "R + B' P B is singular".into(),
        })?;
    let at_pa = a.transpose() * &pa;
    let res = &at_pa - (a.transpose() * &pb) * &gain + q - p;
    let denom = at_pa.norm() + q.norm() + p.norm();
    let residual = if denom > 0.0 {
        res.norm() / denom
    } else {
        res.norm()
    };
    Ok((gain, residual))
}

/// Solution of the discrete Lyapunov equation `X = A X A' + Q` for stable `A`
/// (`X = sum_{t >= 0} A^t Q A'^t`), by Smith doubling; the residual is checked.
///
/// Errors: shapes and finiteness; [`LtiError::NotStable`] when `rho(A) >= 1`;
/// [`LtiError::NoStabilizingSolution`] if the iteration fails to converge (not expected for
/// stable `A`).
pub fn solve_dlyap(a: &Mat, q: &Mat) -> Result<Mat, LtiError> {
    let n = a.nrows();
    check_matrix("A", a, n, n, "square (n x n)")?;
    check_matrix("Q", q, n, n, &format!("{n} x {n} (like A)"))?;
    let rho = spectral_radius(a)?;
    if rho >= 1.0 {
        return Err(LtiError::NotStable {
            what: "A".into(),
            spectral_radius: rho,
            hint: "X = A X A' + Q has a (finite, unique) solution only for stable A".into(),
        });
    }
    let mut x = q.clone();
    let mut ak = a.clone();
    let mut converged = false;
    // 2^k steps after k doublings: 200 doublings cover any rho < 1 representable in f64.
    for _ in 0..200 {
        let inc = &ak * &x * ak.transpose();
        let inc_norm = inc.norm();
        x += inc;
        if !x.iter().all(|v| v.is_finite()) {
            break;
        }
        if inc_norm <= 1e-16 * x.norm() {
            converged = true;
            break;
        }
        ak = &ak * &ak;
    }
    if !converged {
        return Err(LtiError::NoStabilizingSolution {
            reason: format!("Lyapunov doubling iteration did not converge (rho(A) = {rho})"),
        });
    }
    let res = &x - a * &x * a.transpose() - q;
    let denom = x.norm() + q.norm();
    let rel = if denom > 0.0 { res.norm() / denom } else { 0.0 };
    // Rounding in the sum of 2^k terms grows like 1/(1 - rho); 1e-8 leaves room for rho
    // close to 1 while catching a wrong solution (residual O(1)).
    if rel > 1e-8 {
        return Err(LtiError::NoStabilizingSolution {
            reason: format!(
                "Lyapunov solution inaccurate: relative residual {rel:e} (rho(A) = {rho})"
            ),
        });
    }
    Ok(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_mat(rng: &mut ChaCha8Rng, r: usize, c: usize, s: f64) -> Mat {
        Mat::from_fn(r, c, |_, _| rng.random_range(-s..s))
    }

    /// Scalar DARE `p = a^2 p - a^2 p^2 b^2 / (r + b^2 p) + q` reduces to the quadratic
    /// `b^2 p^2 + (r - q b^2 - a^2 r) p - q r = 0` with positive root
    /// `p = (-(r - q b^2 - a^2 r) + sqrt((r - q b^2 - a^2 r)^2 + 4 b^2 q r)) / (2 b^2)`.
    #[test]
    fn scalar_dare_closed_form() {
        for &(a, b, q, r) in &[
            (1.0, 1.0, 1.0, 1.0),
            (2.0, 1.0, 1.0, 1.0),
            (0.5, 1.0, 3.0, 0.2),
            (-1.7, 0.3, 0.1, 5.0),
            (1.0, 1.0, 1e-4, 1.0),
            (0.9, 2.0, 0.0, 1.0), // stable, Q = 0: P = 0
        ] {
            let s = solve_dare(
                &Mat::from_element(1, 1, a),
                &Mat::from_element(1, 1, b),
                &Mat::from_element(1, 1, q),
                &Mat::from_element(1, 1, r),
            )
            .unwrap();
            let bb = b * b;
            let lin = r - q * bb - a * a * r;
            let p = (-lin + (lin * lin + 4.0 * bb * q * r).sqrt()) / (2.0 * bb);
            // The quadratic formula loses a few digits to cancellation; 1e-10 relative is
            // well above that and far below any algorithmic error.
            assert!(
                (s.p[(0, 0)] - p).abs() <= 1e-10 * p.max(1e-300).max(1.0),
                "a={a}: {} vs {p}",
                s.p[(0, 0)]
            );
            let k = a * b * p / (r + bb * p);
            assert!((s.gain[(0, 0)] - k).abs() <= 1e-10 * k.abs().max(1.0));
            assert!((s.closed_loop_spectral_radius - (a - b * k).abs()).abs() < 1e-12);
            assert!(s.closed_loop_spectral_radius < 1.0);
        }
        // a = 1, b = 1: p = (q + sqrt(q^2 + 4 q r)) / 2, which is sqrt(q r) to first order for
        // small q (python-control style check).
        let q = 1e-8;
        let s = solve_dare(
            &Mat::identity(1, 1),
            &Mat::identity(1, 1),
            &Mat::from_element(1, 1, q),
            &Mat::identity(1, 1),
        )
        .unwrap();
        assert!((s.p[(0, 0)] / q.sqrt() - 1.0).abs() < 1e-3);
    }

    /// Random stabilisable systems (seeded): the DARE residual, symmetry, PSD-ness and the
    /// stability of the closed loop are checked directly, independently of the solver's own
    /// diagnostics.
    #[test]
    fn random_systems_residual_and_stability() {
        let mut rng = ChaCha8Rng::seed_from_u64(2024);
        for trial in 0..40 {
            let n = 1 + trial % 6;
            let m = 1 + trial % 3;
            let a = random_mat(&mut rng, n, n, 1.0) * 1.3; // often unstable
            let b = random_mat(&mut rng, n, m, 1.0); // generically controllable
            let lq = random_mat(&mut rng, n, n, 1.0);
            let q = &lq * lq.transpose() + Mat::identity(n, n) * 0.1;
            let lr = random_mat(&mut rng, m, m, 1.0);
            let r = &lr * lr.transpose() + Mat::identity(m, m) * 0.5;
            let s = solve_dare(&a, &b, &q, &r).unwrap();
            let p = &s.p;
            // Independent residual: direct evaluation with an explicit inverse.
            let inv = (&r + b.transpose() * p * &b).try_inverse().unwrap();
            let res =
                a.transpose() * p * &a - a.transpose() * p * &b * inv * b.transpose() * p * &a + &q
                    - p;
            // Doubling reaches near machine precision; 1e-9 relative allows for the condition
            // of random problems while any wrong solution has residual O(1).
            assert!(
                res.norm() <= 1e-9 * p.norm().max(1.0),
                "trial {trial}: residual {}",
                res.norm()
            );
            assert!(asymmetry(p) <= 1e-12 * p.norm());
            let eig = p.clone().symmetric_eigenvalues();
            assert!(eig.min() > 0.0, "Q > 0 implies P > 0");
            let acl = &a - &b * &s.gain;
            // Power check of stability, independent of the Schur routine: ||Acl^N|| -> 0.
            let mut pw = Mat::identity(n, n);
            for _ in 0..2000 {
                pw = &pw * &acl;
            }
            assert!(pw.norm() < 1e-6, "trial {trial}: closed loop not stable");
            assert!(s.closed_loop_spectral_radius < 1.0);
        }
    }

    /// Independent algorithm: the Riccati difference equation (value iteration)
    /// `P_{j+1} = A'P_jA - A'P_jB (R + B'P_jB)^{-1} B'P_jA + Q` from `P_0 = 0` converges to the
    /// stabilising solution for stabilisable `(A, B)` and `Q > 0`.
    #[test]
    fn matches_riccati_value_iteration() {
        let mut rng = ChaCha8Rng::seed_from_u64(77);
        for trial in 0..8 {
            let n = 2 + trial % 4;
            let a = random_mat(&mut rng, n, n, 1.0);
            let b = random_mat(&mut rng, n, 1 + trial % 2, 1.0);
            let q = Mat::identity(n, n);
            let r = Mat::identity(b.ncols(), b.ncols());
            let s = solve_dare(&a, &b, &q, &r).unwrap();
            let mut p = Mat::zeros(n, n);
            for _ in 0..5000 {
                let inv = (&r + b.transpose() * &p * &b).try_inverse().unwrap();
                let next = a.transpose() * &p * &a
                    - a.transpose() * &p * &b * inv * b.transpose() * &p * &a
                    + &q;
                let done = (&next - &p).norm() <= 1e-15 * next.norm();
                p = next;
                if done {
                    break;
                }
            }
            // Value iteration converges linearly at rate rho(A - BK)^2; stopped at 1e-15
            // relative change, 1e-9 relative agreement is conservative.
            assert!((&s.p - &p).norm() <= 1e-9 * p.norm(), "trial {trial}");
        }
    }

    #[test]
    fn no_stabilizing_solution_cases() {
        // Unstabilisable: unstable A, B = 0.
        let e = solve_dare(
            &Mat::from_element(1, 1, 2.0),
            &Mat::zeros(1, 1),
            &Mat::identity(1, 1),
            &Mat::identity(1, 1),
        )
        .unwrap_err();
        assert!(
            matches!(e, LtiError::NoStabilizingSolution { ref reason } if reason.contains("stabilisable")),
            "{e}"
        );
        // Unstabilisable mode with a stabilisable one next to it (the iterates overflow or the
        // closed loop keeps the mode at 1.5).
        let a = Mat::from_row_slice(2, 2, &[1.5, 0.0, 0.0, 0.5]);
        let b = Mat::from_row_slice(2, 1, &[0.0, 1.0]);
        let e = solve_dare(&a, &b, &Mat::identity(2, 2), &Mat::identity(1, 1)).unwrap_err();
        assert!(matches!(e, LtiError::NoStabilizingSolution { .. }), "{e}");
        // Unit-circle mode not seen by Q: double integrator with only velocity penalised.
        let a = Mat::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]);
        let b = Mat::from_row_slice(2, 1, &[0.0, 1.0]);
        let q = Mat::from_row_slice(2, 2, &[0.0, 0.0, 0.0, 1.0]);
        let e = solve_dare(&a, &b, &q, &Mat::identity(1, 1)).unwrap_err();
        assert!(matches!(e, LtiError::NoStabilizingSolution { .. }), "{e}");
        // Q = 0 with integrators: P = 0 is the only PSD solution and it is not stabilising.
        let e = solve_dare(&a, &b, &Mat::zeros(2, 2), &Mat::identity(1, 1)).unwrap_err();
        assert!(matches!(e, LtiError::NoStabilizingSolution { .. }), "{e}");
        // Same plant with positions penalised is fine.
        let q = Mat::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]);
        assert!(solve_dare(&a, &b, &q, &Mat::identity(1, 1)).is_ok());
    }

    #[test]
    fn input_validation() {
        let a = Mat::identity(2, 2);
        let b = Mat::from_row_slice(2, 1, &[0.0, 1.0]);
        let q = Mat::identity(2, 2);
        let r = Mat::identity(1, 1);
        let e = solve_dare(&a, &b, &q, &Mat::from_element(1, 1, -0.5)).unwrap_err();
        match e {
            LtiError::NotPositive { what, kind, detail } => {
                assert_eq!(what, "R");
                assert_eq!(kind, "definite");
                assert!(detail.contains("-5e-1"), "{detail}");
            }
            other => panic!("{other}"),
        }
        let qbad = Mat::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -2.0]);
        assert!(
            matches!(solve_dare(&a, &b, &qbad, &r), Err(LtiError::NotPositive { ref what, .. }) if what == "Q")
        );
        let qasym = Mat::from_row_slice(2, 2, &[1.0, 0.5, 0.0, 1.0]);
        assert!(
            matches!(solve_dare(&a, &b, &qasym, &r), Err(LtiError::NotPositive { ref detail, .. }) if detail.contains("symmetric"))
        );
        assert!(matches!(
            solve_dare(&a, &b, &Mat::identity(3, 3), &r),
            Err(LtiError::DimensionMismatch { .. })
        ));
        assert!(matches!(
            solve_dare(&a, &Mat::zeros(3, 1), &q, &r),
            Err(LtiError::DimensionMismatch { .. })
        ));
        let mut an = a.clone();
        an[(0, 1)] = f64::NAN;
        assert!(matches!(
            solve_dare(&an, &b, &q, &r),
            Err(LtiError::NonFinite { .. })
        ));
    }

    #[test]
    fn dlyap_against_series_and_kronecker() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for n in 1..6 {
            let mut a = random_mat(&mut rng, n, n, 1.0);
            let rho = spectral_radius(&a).unwrap();
            a *= 0.95 / rho;
            let l = random_mat(&mut rng, n, n, 1.0);
            let q = &l * l.transpose();
            let x = solve_dlyap(&a, &q).unwrap();
            // Independent: Kronecker solve (I - A (x) A) vec X = vec Q (column-major vec).
            let kron = a.kronecker(&a);
            let lhs = Mat::identity(n * n, n * n) - kron;
            let vq = nalgebra::DVector::from_column_slice(q.as_slice());
            let vx = lhs.lu().solve(&vq).unwrap();
            let xk = Mat::from_column_slice(n, n, vx.as_slice());
            // Both are backward stable; with rho = 0.95 the condition is ~1/(1 - rho^2) ~ 10,
            // so 1e-10 relative is generous.
            assert!((&x - &xk).norm() <= 1e-10 * xk.norm(), "n={n}");
        }
        let e = solve_dlyap(&Mat::from_element(1, 1, 1.0), &Mat::identity(1, 1)).unwrap_err();
        assert!(matches!(e, LtiError::NotStable { .. }));
    }

    #[test]
    fn spectral_radius_known_matrices() {
        // Rotation by 0.3 scaled by 0.8: eigenvalues 0.8 e^{+-0.3i}.
        let (c, s) = (0.3_f64.cos(), 0.3_f64.sin());
        let a = Mat::from_row_slice(2, 2, &[c, -s, s, c]) * 0.8;
        assert!((spectral_radius(&a).unwrap() - 0.8).abs() < 1e-14);
        let j = Mat::from_row_slice(2, 2, &[0.5, 10.0, 0.0, -0.7]);
        assert!((spectral_radius(&j).unwrap() - 0.7).abs() < 1e-14);
    }
}
