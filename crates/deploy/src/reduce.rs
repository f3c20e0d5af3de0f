//! Balanced truncation of a stable state-space controller (square-root method).
//!
//! For `xi+ = A xi + B y`, `u = C xi + D y` with `rho(A) < 1`, the Gramians solve the Stein
//! equations
//!
//! ```text
//! P = A P A' + B B',        Q = A' Q A + C' C.
//! ```
//!
//! They are computed by squared Smith iteration (doubling): `P_0 = B B'`, `A_0 = A`,
//! `P_{j+1} = P_j + A_j P_j A_j'`, `A_{j+1} = A_j^2`, so `P_j = sum_{k < 2^j} A^k B B' A'^k`;
//! it stops when the added term is below `gramian_tolerance * ||P||_F` (exactly zero after
//! `log2` of the index for a nilpotent `A`) and refuses an `A` whose powers do not decay (an
//! unstable or marginally stable controller has no Gramians). The Stein residuals are recomputed
//! afterwards and reported.
//!
//! Square roots `P = Lc Lc'`, `Q = Lo Lo'` come from the symmetric eigendecompositions (faer;
//! the Gramians of a non-minimal realisation such as the SLS one are singular, so a Cholesky
//! factorisation would fail; eigenvalues below zero by rounding are dropped). The singular
//! value decomposition `Lo' Lc = W Sigma V'` gives the Hankel singular values
//! `sigma_1 >= sigma_2 >= ...`, and for order `r`
//!
//! ```text
//! T_r = Lc V_r Sigma_r^{-1/2},   T_l = Lo W_r Sigma_r^{-1/2}   (T_l' T_r = I_r),
//! A_r = T_l' A T_r,  B_r = T_l' B,  C_r = C T_r,  D_r = D.
//! ```
//!
//! The reduced system is balanced, stable, and `||K - K_r||_Hinf <= 2 sum_{i > r} sigma_i`
//! (Enns; Glover), the a-priori bound reported as [`Reduction::error_bound`]. That is a bound on
//! the *controller*; what the closed loop does with the reduced controller has to be checked
//! separately (closed-loop stability and infinite-horizon norms), which `sightline reduce` does.

use crate::DeployError;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat as FMat, MatRef, Par, Side};
use serde::{Deserialize, Serialize};
use sightline_lti::{Mat, StateSpaceController};

/// Settings of [`BalancedTruncation::new`] (defaults in brackets).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReduceSettings {
    /// Stop the doubling when the added term is below this fraction of `||P||_F` (1e-15).
    pub gramian_tolerance: f64,
    /// Largest number of doublings (`2^max_doublings` terms of the series; 50).
    pub max_doublings: usize,
}

impl Default for ReduceSettings {
    fn default() -> Self {
        Self {
            gramian_tolerance: 1e-15,
            max_doublings: 50,
        }
    }
}

/// How the reduced order is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReduceTarget {
    /// Exactly this order.
    Order(usize),
    /// The smallest order with `2 sum_{i > r} sigma_i <= tolerance`.
    Tolerance(f64),
}

/// The factorisation of a controller that every truncation order reuses.
#[derive(Debug, Clone)]
pub struct BalancedTruncation {
    a: FMat<f64>,
    b: FMat<f64>,
    c: FMat<f64>,
    d: Mat,
    /// `Lc V` (columns scaled later), `n x k`.
    lc_v: FMat<f64>,
    /// `Lo W`, `n x k`.
    lo_w: FMat<f64>,
    /// Hankel singular values, nonincreasing.
    sigma: Vec<f64>,
    /// Relative Stein residuals of `P` and `Q`.
    residuals: [f64; 2],
    /// Doublings used for `P` and `Q`.
    doublings: [usize; 2],
}

/// A reduced controller and what the reduction knows about it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Reduction {
    /// The reduced (balanced) controller.
    pub controller: StateSpaceController,
    /// Order of the controller that was reduced.
    pub full_order: usize,
    /// Order kept `r`.
    pub order: usize,
    /// All Hankel singular values `sigma_1 >= sigma_2 >= ...` of the full controller.
    pub hankel_singular_values: Vec<f64>,
    /// `2 sum_{i > r} sigma_i`: the a-priori bound on `||K - K_r||_Hinf`.
    pub error_bound: f64,
    /// Relative Stein residuals `||A P A' + B B' - P||_F / ||P||_F` and the same for `Q`,
    /// recomputed after the doubling.
    pub gramian_residuals: [f64; 2],
    /// `||T_l' T_r - I||_max`: how exactly the projection is oblique (rounding only).
    pub projection_residual: f64,
}

fn to_faer(m: &Mat) -> FMat<f64> {
    FMat::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

fn to_na(m: MatRef<'_, f64>) -> Mat {
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

fn mul(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> FMat<f64> {
    let mut out = FMat::zeros(a.nrows(), b.ncols());
    // Sequential: results must not depend on the thread count.
    matmul(out.as_mut(), Accum::Replace, a, b, 1.0, Par::Seq);
    out
}

fn frob(m: MatRef<'_, f64>) -> f64 {
    m.norm_l2()
}

fn symmetrise(m: &mut FMat<f64>) {
    for i in 0..m.nrows() {
        for j in 0..i {
            let s = 0.5 * (m[(i, j)] + m[(j, i)]);
            m[(i, j)] = s;
            m[(j, i)] = s;
        }
    }
}

/// Solve `P = A P A' + B B'` by squared Smith iteration; returns `(P, doublings, residual)`.
fn stein(
    which: &'static str,
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    settings: &ReduceSettings,
) -> Result<(FMat<f64>, usize, f64), DeployError> {
    let mut p = mul(b, b.transpose());
    let mut ak = a.to_owned();
    let mut doublings = 0;
    loop {
        let ap = mul(ak.as_ref(), p.as_ref());
        let term = mul(ap.as_ref(), ak.transpose());
        let (tn, pn) = (frob(term.as_ref()), frob(p.as_ref()));
        if !(tn.is_finite() && pn.is_finite()) {
            return Err(DeployError::Unstable {
                gramian: which,
                doublings,
            });
        }
        p += &term;
        doublings += 1;
        if tn <= settings.gramian_tolerance * frob(p.as_ref()) {
            break;
        }
        if doublings >= settings.max_doublings {
            return Err(DeployError::Unstable {
                gramian: which,
                doublings,
            });
        }
        ak = mul(ak.as_ref(), ak.as_ref());
    }
    symmetrise(&mut p);
    // Independent check: the Stein residual.
    let apa = mul(mul(a, p.as_ref()).as_ref(), a.transpose());
    let bb = mul(b, b.transpose());
    let res = &apa + &bb - &p;
    let rel = frob(res.as_ref()) / frob(p.as_ref()).max(f64::MIN_POSITIVE);
    Ok((p, doublings, rel))
}

/// A square root `L` with `P = L L'` of a positive semidefinite `P`, from its eigenvalues
/// (eigenvalues `<= 0`, from rounding, are dropped).
fn sqrt_factor(which: &'static str, p: &FMat<f64>) -> Result<FMat<f64>, DeployError> {
    let evd = p
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| DeployError::Numerical {
            what: format!("eigendecomposition of the {which} Gramian"),
            reason: format!("{e:?}"),
        })?;
    let u = evd.U();
    let lambda: Vec<f64> = evd.S().column_vector().iter().copied().collect();
    let lmax = lambda.iter().fold(0.0f64, |a, &b| a.max(b));
    let keep: Vec<usize> = (0..lambda.len())
        .filter(|&i| lambda[i] > lmax * 1e-300_f64.max(f64::EPSILON * 1e-6))
        .collect();
    Ok(FMat::from_fn(p.nrows(), keep.len(), |i, j| {
        u[(i, keep[j])] * lambda[keep[j]].sqrt()
    }))
}

impl BalancedTruncation {
    /// Gramians, square roots and Hankel singular values of `k` (module docs). Errors: a
    /// controller whose state matrix is not stable, or a failed decomposition.
    pub fn new(k: &StateSpaceController, settings: &ReduceSettings) -> Result<Self, DeployError> {
        let bad = |what: &str, value: f64| DeployError::InvalidSetting {
            what: what.to_string(),
            value,
        };
        if !(settings.gramian_tolerance.is_finite() && settings.gramian_tolerance > 0.0) {
            return Err(bad("gramian_tolerance", settings.gramian_tolerance));
        }
        if settings.max_doublings == 0 {
            return Err(bad("max_doublings", 0.0));
        }
        for (name, m) in [
            ("A_K", &k.ak),
            ("B_K", &k.bk),
            ("C_K", &k.ck),
            ("D_K", &k.dk),
        ] {
            if let Some(v) = m.iter().find(|v| !v.is_finite()) {
                return Err(DeployError::NonFinite {
                    matrix: name,
                    value: *v,
                });
            }
        }
        let (a, b, c) = (to_faer(&k.ak), to_faer(&k.bk), to_faer(&k.ck));
        let (p, dp, rp) = stein("controllability", a.as_ref(), b.as_ref(), settings)?;
        let (q, dq, rq) = stein("observability", a.transpose(), c.transpose(), settings)?;
        let lc = sqrt_factor("controllability", &p)?;
        let lo = sqrt_factor("observability", &q)?;
        let m = mul(lo.transpose(), lc.as_ref());
        let (sigma, w, v) = if m.nrows() == 0 || m.ncols() == 0 {
            (
                Vec::new(),
                FMat::zeros(m.nrows(), 0),
                FMat::zeros(m.ncols(), 0),
            )
        } else {
            let svd = m.thin_svd().map_err(|e| DeployError::Numerical {
                what: "singular value decomposition of Lo' Lc".into(),
                reason: format!("{e:?}"),
            })?;
            let s: Vec<f64> = svd.S().column_vector().iter().copied().collect();
            (s, svd.U().to_owned(), svd.V().to_owned())
        };
        // faer sorts the singular values nonincreasingly; check rather than trust.
        if sigma.windows(2).any(|w| w[0] < w[1]) || sigma.iter().any(|s| !s.is_finite()) {
            return Err(DeployError::Numerical {
                what: "Hankel singular values".into(),
                reason: "not finite or not sorted".into(),
            });
        }
        Ok(Self {
            lc_v: mul(lc.as_ref(), v.as_ref()),
            lo_w: mul(lo.as_ref(), w.as_ref()),
            a,
            b,
            c,
            d: k.dk.clone(),
            sigma,
            residuals: [rp, rq],
            doublings: [dp, dq],
        })
    }

    /// Hankel singular values, nonincreasing.
    pub fn hankel_singular_values(&self) -> &[f64] {
        &self.sigma
    }

    /// Doublings the two Stein solves took.
    pub fn doublings(&self) -> [usize; 2] {
        self.doublings
    }

    /// The largest order a truncation can keep: the number of Hankel singular values above
    /// `1e-13 sigma_1` (below that, `Sigma^{-1/2}` amplifies rounding).
    pub fn max_order(&self) -> usize {
        let s1 = self.sigma.first().copied().unwrap_or(0.0);
        self.sigma.iter().filter(|&&s| s > 1e-13 * s1).count()
    }

    /// `2 sum_{i > r} sigma_i`.
    pub fn error_bound(&self, r: usize) -> f64 {
        2.0 * self.sigma.iter().skip(r).sum::<f64>()
    }

    /// The order a target asks for. Errors on an order above [`Self::max_order`] or a
    /// tolerance that is not a positive number.
    pub fn order_for(&self, target: ReduceTarget) -> Result<usize, DeployError> {
        match target {
            ReduceTarget::Order(r) => {
                if r > self.max_order() {
                    Err(DeployError::OrderTooLarge {
                        order: r,
                        max: self.max_order(),
                        full: self.a.nrows(),
                    })
                } else {
                    Ok(r)
                }
            }
            ReduceTarget::Tolerance(t) => {
                if !(t.is_finite() && t > 0.0) {
                    return Err(DeployError::InvalidSetting {
                        what: "tolerance".into(),
                        value: t,
                    });
                }
                Ok((0..=self.max_order())
                    .find(|&r| self.error_bound(r) <= t)
                    .unwrap_or(self.max_order()))
            }
        }
    }

    /// The balanced truncation of order `r` (at most [`Self::max_order`]).
    pub fn truncate(&self, r: usize) -> Result<Reduction, DeployError> {
        let r = self.order_for(ReduceTarget::Order(r))?;
        let n = self.a.nrows();
        let scale: Vec<f64> = self.sigma[..r].iter().map(|s| 1.0 / s.sqrt()).collect();
        let tr = FMat::from_fn(n, r, |i, j| self.lc_v[(i, j)] * scale[j]);
        let tl = FMat::from_fn(n, r, |i, j| self.lo_w[(i, j)] * scale[j]);
        let ar = mul(mul(tl.transpose(), self.a.as_ref()).as_ref(), tr.as_ref());
        let br = mul(tl.transpose(), self.b.as_ref());
        let cr = mul(self.c.as_ref(), tr.as_ref());
        let eye = mul(tl.transpose(), tr.as_ref());
        let projection_residual = (0..r)
            .flat_map(|i| (0..r).map(move |j| (i, j)))
            .map(|(i, j)| (eye[(i, j)] - if i == j { 1.0 } else { 0.0 }).abs())
            .fold(0.0, f64::max);
        let controller = StateSpaceController::new(
            to_na(ar.as_ref()),
            to_na(br.as_ref()),
            to_na(cr.as_ref()),
            self.d.clone(),
        )
        .map_err(|e| DeployError::Numerical {
            what: "reduced controller".into(),
            reason: e.to_string(),
        })?;
        Ok(Reduction {
            controller,
            full_order: n,
            order: r,
            hankel_singular_values: self.sigma.clone(),
            error_bound: self.error_bound(r),
            gramian_residuals: self.residuals,
            projection_residual,
        })
    }
}

/// Balanced truncation of `k` to `target` in one call.
pub fn balanced_truncation(
    k: &StateSpaceController,
    target: ReduceTarget,
    settings: &ReduceSettings,
) -> Result<Reduction, DeployError> {
    let bt = BalancedTruncation::new(k, settings)?;
    let r = bt.order_for(target)?;
    bt.truncate(r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn ctrl(a: Mat, b: Mat, c: Mat) -> StateSpaceController {
        let (m, p) = (c.nrows(), b.ncols());
        StateSpaceController::new(a, b, c, Mat::zeros(m, p)).unwrap()
    }

    /// A first-order system `xi+ = a xi + b y`, `u = c xi`: `P = b^2/(1-a^2)`,
    /// `Q = c^2/(1-a^2)`, so its one Hankel singular value is `|b c| / (1 - a^2)`.
    #[test]
    fn scalar_hankel_singular_value_is_closed_form() {
        for (a, b, c) in [(0.5, 1.0, 1.0), (-0.9, 0.3, 2.0), (0.99, 0.1, 0.1)] {
            let k = ctrl(
                Mat::from_element(1, 1, a),
                Mat::from_element(1, 1, b),
                Mat::from_element(1, 1, c),
            );
            let bt = BalancedTruncation::new(&k, &ReduceSettings::default()).unwrap();
            let want = (b * c).abs() / (1.0 - a * a);
            let got = bt.hankel_singular_values()[0];
            assert!((got - want).abs() <= 1e-12 * want, "{got} vs {want}");
            // Order 1 of a first-order system: the same transfer function (balanced).
            let r = bt.truncate(1).unwrap();
            let (ar, br, cr) = (
                r.controller.ak[(0, 0)],
                r.controller.bk[(0, 0)],
                r.controller.ck[(0, 0)],
            );
            assert!((ar - a).abs() < 1e-12 && (br * cr - b * c).abs() < 1e-12);
            assert!(
                (br.abs() - cr.abs()).abs() < 1e-12 * br.abs().max(1.0),
                "balanced: |b| = |c|"
            );
            assert_eq!(r.error_bound, 0.0);
        }
    }

    fn random_stable(rng: &mut ChaCha8Rng, n: usize, p: usize, m: usize) -> StateSpaceController {
        let a = Mat::from_fn(n, n, |_, _| rng.random::<f64>() - 0.5);
        // Scale to spectral norm 0.9 (bounded by the Frobenius norm): stable.
        let a = &a * (0.9 / a.norm());
        let b = Mat::from_fn(n, p, |_, _| rng.random::<f64>() - 0.5);
        let c = Mat::from_fn(m, n, |_, _| rng.random::<f64>() - 0.5);
        ctrl(a, b, c)
    }

    /// Hankel singular values against an independent dense computation: Gramians as plain
    /// series summed to convergence (nalgebra), `sigma_i^2 = eig(R' Q R)` with `P = R R'` a
    /// Cholesky factor (nalgebra), compared with faer's doubling + eigen + SVD path.
    #[test]
    fn hankel_singular_values_match_an_independent_computation() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for (n, p, m) in [(6, 2, 1), (12, 3, 2)] {
            let k = random_stable(&mut rng, n, p, m);
            let (mut pg, mut qg) = (Mat::zeros(n, n), Mat::zeros(n, n));
            let (mut ab, mut ca) = (k.bk.clone(), k.ck.clone());
            for _ in 0..2000 {
                pg += &ab * ab.transpose();
                qg += ca.transpose() * &ca;
                ab = &k.ak * ab;
                ca = &ca * &k.ak;
            }
            let r = pg
                .clone()
                .cholesky()
                .expect("P > 0 for a random system")
                .l();
            let h = r.transpose() * &qg * &r;
            let mut want: Vec<f64> = h
                .symmetric_eigen()
                .eigenvalues
                .iter()
                .map(|v| v.max(0.0).sqrt())
                .collect();
            want.sort_by(|a, b| b.total_cmp(a));
            let bt = BalancedTruncation::new(&k, &ReduceSettings::default()).unwrap();
            let got = bt.hankel_singular_values();
            assert!(got.len() >= m.min(p));
            for (i, w) in want.iter().enumerate().take(m.min(p).max(got.len())) {
                let g = got.get(i).copied().unwrap_or(0.0);
                assert!((g - w).abs() <= 1e-9 * want[0], "sigma_{i}: {g} vs {w}");
            }
            let rel = bt.residuals;
            assert!(rel[0] < 1e-12 && rel[1] < 1e-12, "{rel:?}");
        }
    }

    /// `H(z) = C (zI - A)^{-1} B + D` at `z = e^{i w}` (complex, via nalgebra).
    fn freq(k: &StateSpaceController, w: f64) -> nalgebra::DMatrix<nalgebra::Complex<f64>> {
        use nalgebra::Complex;
        let n = k.order();
        let z = Complex::new(w.cos(), w.sin());
        let cx = |m: &Mat| m.map(|v| Complex::new(v, 0.0));
        let zi_a = nalgebra::DMatrix::<Complex<f64>>::identity(n, n) * z - cx(&k.ak);
        let x = zi_a.lu().solve(&cx(&k.bk)).expect("z is not an eigenvalue");
        cx(&k.ck) * x + cx(&k.dk)
    }

    /// The a-priori bound holds on a frequency grid (`max over the grid of the largest singular
    /// value of K - K_r` is a lower bound on the H-infinity norm, so it must be below the bound),
    /// the reduced systems are stable, and keeping every state reproduces the transfer function.
    #[test]
    fn truncation_error_is_below_the_a_priori_bound() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let k = random_stable(&mut rng, 14, 2, 2);
        let bt = BalancedTruncation::new(&k, &ReduceSettings::default()).unwrap();
        for r in [1, 3, 6, 10, bt.max_order()] {
            let red = bt.truncate(r).unwrap();
            let rho = red
                .controller
                .ak
                .complex_eigenvalues()
                .iter()
                .map(|z| z.norm())
                .fold(0.0, f64::max);
            assert!(rho < 1.0, "order {r}: rho {rho}");
            let mut worst = 0.0f64;
            for i in 0..400 {
                let w = std::f64::consts::PI * i as f64 / 399.0;
                let d = freq(&k, w) - freq(&red.controller, w);
                worst = worst.max(d.singular_values()[0]);
            }
            if r == bt.max_order() {
                assert!(worst < 1e-8, "full order: {worst}");
            } else {
                assert!(
                    worst <= red.error_bound * (1.0 + 1e-9),
                    "order {r}: {worst} > {}",
                    red.error_bound
                );
                assert!(worst > 0.0);
            }
            // Sigma^{-1/2} amplifies rounding for the smallest kept values (the full order).
            let tol = if r < bt.max_order() { 1e-8 } else { 1e-4 };
            assert!(
                red.projection_residual < tol,
                "order {r}: {}",
                red.projection_residual
            );
        }
        // Orders from a tolerance: the smallest with the bound below it.
        let r = bt
            .order_for(ReduceTarget::Tolerance(bt.error_bound(5)))
            .unwrap();
        assert!(r <= 5 && bt.error_bound(r) <= bt.error_bound(5));
        assert!(r == 0 || bt.error_bound(r - 1) > bt.error_bound(5));
        assert!(matches!(
            bt.order_for(ReduceTarget::Order(bt.max_order() + 1)),
            Err(DeployError::OrderTooLarge { .. })
        ));
    }

    #[test]
    fn unstable_controllers_are_refused() {
        let k = ctrl(
            Mat::from_element(1, 1, 1.2),
            Mat::from_element(1, 1, 1.0),
            Mat::from_element(1, 1, 1.0),
        );
        assert!(matches!(
            BalancedTruncation::new(&k, &ReduceSettings::default()),
            Err(DeployError::Unstable { .. })
        ));
        let k = ctrl(
            Mat::from_element(1, 1, 1.0),
            Mat::from_element(1, 1, 1.0),
            Mat::from_element(1, 1, 1.0),
        );
        assert!(matches!(
            BalancedTruncation::new(&k, &ReduceSettings::default()),
            Err(DeployError::Unstable { .. })
        ));
    }
}
