//! L1 norms of closed-loop responses over the **infinite** horizon, with a proven tail bound.
//!
//! A controller whose closed loop is not FIR (an LQG controller, a reduced-order or imported
//! state-space controller) has infinitely many nonzero response taps. Truncating them at some `T`
//! under-estimates every norm, which is unsafe for a certificate. [`closed_loop_norms`] sums the
//! taps to a horizon `N` at which a *proven* bound on the remaining tail is below a stated
//! tolerance, and reports `truncated + tail` as a rigorous upper bound.
//!
//! # The tail bound
//!
//! Take the closed loop `s+ = A s + B v`, `z = C s + D v` (see [`crate::closed_loop`](mod@crate::closed_loop); here with
//! `H = I`, so the columns are `[d; e]` for a state disturbance `d = H w`), a block `L T R` of its
//! response (`L` selects/combines outputs, `R` inputs; tap `t` is `L C A^{t-1} B R` for `t >= 1`
//! and `L D R` for `t = 0`). Write `c_i` for the rows of `L C` and `b_j` for the columns of `B R`.
//! The L1 row sum of row `i` beyond tap `N` is
//!
//! ```text
//! tail_i(N) = sum_{t >= N+1} sum_j |c_i A^{t-1} b_j| = sum_{k >= N} sum_j |c_i A^k b_j|.
//! ```
//!
//! Suppose `||A^m||_2 <= q < 1` for some power `m >= 1` (such an `m` exists iff `rho(A) < 1`,
//! by Gelfand's formula `||A^m||^{1/m} -> rho(A)`). Every `k >= N` is uniquely
//! `k = N + l + m j` with `0 <= l < m`, `j >= 0`, and by Cauchy–Schwarz and submultiplicativity
//!
//! ```text
//! |c_i A^k b_j| = |c_i (A^m)^j A^{N+l} b_j| <= ||c_i||_2 q^j ||A^{N+l} b_j||_2,
//! ```
//!
//! so, summing the geometric series over `j`,
//!
//! ```text
//! tail_i(N) <= ||c_i||_2 / (1 - q) * sum_{l=0}^{m-1} sum_j ||A^{N+l} b_j||_2  =: bound_i(N).
//! ```
//!
//! The vectors `A^{N+l} b_j` are the columns of `A^{N+l} B R`, which the tap recursion computes
//! anyway, so the bound costs `m` look-ahead steps. `||A^m||_2` is bounded by the Frobenius norm
//! `||A^m||_F >= ||A^m||_2` (no eigen/SVD iteration involved); `m` is the smallest power with
//! `||A^m||_F <= q_target` ([`NormSettings::contraction_target`]). The bound decays like
//! `rho(A)^N`, so `N` grows like `log(tol) / log(rho)`.
//!
//! [`closed_loop_norms`] stops at the first `N` with `max_i bound_i(N) <= tail_tolerance` for
//! every block, and reports per block `upper = max_i (sum_{t<=N} row_i + bound_i(N))` (computed
//! row by row, so it is never larger than `truncated + tail_bound`), inflated by a floating-point
//! allowance `(N + dim) * 4 eps` relative (the sums are of nonnegative terms: their relative
//! rounding error is below `(N + dim) eps`). It refuses, with the reason, an unstable closed loop
//! (`rho(A) >= 1`), a loop for which no contraction power is found within the limit, and a tail
//! bound that is not below the tolerance by [`NormSettings::max_horizon`].
//!
//! ```
//! use sightline_lti::{Mat, StateSpace, StateSpaceController};
//! use sightline_lti::infinite_horizon::{closed_loop_norms, NormSettings};
//! // x+ = 1.5 x + u + w, y = x + e, static controller u = -0.9 y: A_cl = 0.6.
//! let sys = StateSpace::new(Mat::from_element(1, 1, 1.5), Mat::from_element(1, 1, 1.0),
//!     Mat::from_element(1, 1, 1.0), None).unwrap();
//! let k = StateSpaceController::new(Mat::zeros(0, 0), Mat::zeros(0, 1), Mat::zeros(1, 0),
//!     Mat::from_element(1, 1, -0.9)).unwrap();
//! let norms = closed_loop_norms(&sys, &k, &NormSettings::default()).unwrap();
//! // Phi_xw(t) = 0.6^(t-1): ||Phi_xw||_L1 = 1 / (1 - 0.6) = 2.5.
//! assert!(norms.phi_xw.upper >= 2.5 && norms.phi_xw.upper - 2.5 < 1e-8);
//! ```

use crate::closed_loop::assemble;
use crate::controller::StateSpaceController;
use crate::error::LtiError;
use crate::matrix::{exceeds, nan_max, Mat};
use crate::system::StateSpace;
use serde::{Deserialize, Serialize};

/// Settings of [`closed_loop_norms`] (defaults in brackets).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NormSettings {
    /// Largest accepted tail bound of every block, absolute (1e-9).
    pub tail_tolerance: f64,
    /// Largest horizon `N` summed before refusing (100 000).
    pub max_horizon: usize,
    /// The contraction power `m` is the smallest with `||A_cl^m||_F <= contraction_target`
    /// (0.5); must lie in `(0, 1)`.
    pub contraction_target: f64,
    /// Tracked states `[I 0]` for the tracked blocks (zero-based; `None`: all states).
    pub tracking_states: Option<Vec<usize>>,
}

impl Default for NormSettings {
    fn default() -> Self {
        Self {
            tail_tolerance: 1e-9,
            max_horizon: 100_000,
            contraction_target: 0.5,
            tracking_states: None,
        }
    }
}

/// An infinite-horizon L1 norm: taps summed to the horizon plus a proven tail bound.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoundedNorm {
    /// `max_i` of the row sums over taps `0..=N` (a lower bound on the norm).
    pub truncated: f64,
    /// `max_i bound_i(N)`: the proven bound on the neglected tail of any row.
    pub tail_bound: f64,
    /// `max_i (row sum + bound_i)`, with the rounding allowance: a rigorous upper bound on the
    /// infinite-horizon L1 norm. Use this value in certificates.
    pub upper: f64,
}

/// The four closed-loop responses' infinite-horizon L1 norms, and the tracked blocks a
/// certificate needs (`docs/CONVENTIONS.md` for the responses).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InfiniteHorizonNorms {
    /// Horizon `N` summed (taps `0..=N`).
    pub horizon: usize,
    /// `rho(A_cl)`.
    pub spectral_radius: f64,
    /// The contraction power `m` of the tail bound.
    pub contraction_power: usize,
    /// `q >= ||A_cl^m||_2` (its Frobenius norm), below one.
    pub contraction: f64,
    /// `||Phi_xw||_L1` (`n x n`, the response to the state disturbance `H w`).
    pub phi_xw: BoundedNorm,
    /// `||Phi_xe||_L1`.
    pub phi_xe: BoundedNorm,
    /// `||Phi_uw||_L1`.
    pub phi_uw: BoundedNorm,
    /// `||Phi_ue||_L1` (tap 0 is the feedthrough `D_K`).
    pub phi_ue: BoundedNorm,
    /// `||[I 0] Phi_xe||_L1` on the tracked states.
    pub phi_xe_tracked: BoundedNorm,
    /// `||[I 0] Phi_xw H||_L1` on the tracked states, with the plant's `H`.
    pub phi_xw_h_tracked: BoundedNorm,
}

/// Why [`closed_loop_norms`] refuses to give a bound.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ClosedLoopNormError {
    /// Bad input (shapes, non-finite entries, settings).
    #[error(transparent)]
    Lti(#[from] LtiError),
    /// The closed loop is not internally stable: the norms are infinite.
    #[error(
        "the closed loop is unstable (spectral radius {spectral_radius} >= 1): its responses do not \
         decay, so no finite norm or certificate exists; use a stabilising controller"
    )]
    Unstable {
        /// `rho(A_cl)`.
        spectral_radius: f64,
    },
    /// No power `m <= max_horizon` with `||A_cl^m||_F <= contraction_target` was found.
    #[error(
        "no contraction power found: ||A_cl^m||_F > {target} for every m <= {limit} (smallest \
         {best}; spectral radius {spectral_radius}); the loop is too close to instability for a \
         proven tail bound: raise max_horizon or stabilise the loop further"
    )]
    NoContraction {
        /// `rho(A_cl)`.
        spectral_radius: f64,
        /// The target `q`.
        target: f64,
        /// The largest power tried.
        limit: usize,
        /// The smallest `||A_cl^m||_F` seen.
        best: f64,
    },
    /// The tail bound did not fall below the tolerance within the horizon limit.
    #[error(
        "the proven tail bound of {block} is still {tail_bound:.3e} > {tolerance:.1e} at the horizon \
         limit N = {max_horizon} (spectral radius {spectral_radius}); raise max_horizon or the \
         tail tolerance"
    )]
    HorizonLimit {
        /// The block whose tail is too large.
        block: String,
        /// Its tail bound at the limit.
        tail_bound: f64,
        /// The tolerance.
        tolerance: f64,
        /// The limit.
        max_horizon: usize,
        /// `rho(A_cl)`.
        spectral_radius: f64,
    },
}

/// One block `L T R` of the closed-loop response (`L` on `[x; u]`, `R` on `[d; e]`).
#[derive(Debug, Clone, PartialEq)]
pub struct ResponseBlock {
    /// A name for messages.
    pub name: String,
    /// `L`, `r x (n + m)`.
    pub left: Mat,
    /// `R`, `(n + p) x c`.
    pub right: Mat,
}

/// Result of [`block_norms`].
#[derive(Debug, Clone, PartialEq)]
pub struct BlockNorms {
    /// Horizon `N` summed.
    pub horizon: usize,
    /// `rho(A_cl)`.
    pub spectral_radius: f64,
    /// Contraction power `m`.
    pub contraction_power: usize,
    /// `q`.
    pub contraction: f64,
    /// One bounded norm per block, in order.
    pub norms: Vec<BoundedNorm>,
}

fn validate(settings: &NormSettings) -> Result<(), LtiError> {
    let bad = |what: &str, value: f64, expected: &str| LtiError::InvalidParameter {
        what: what.into(),
        value,
        expected: expected.into(),
    };
    if !(settings.tail_tolerance.is_finite() && settings.tail_tolerance > 0.0) {
        return Err(bad(
            "tail_tolerance",
            settings.tail_tolerance,
            "a finite number > 0, for example 1e-9",
        ));
    }
    let q = settings.contraction_target;
    if !(q.is_finite() && q > 0.0 && q < 1.0) {
        return Err(bad(
            "contraction_target",
            q,
            "a number in (0, 1), for example 0.5",
        ));
    }
    if settings.max_horizon == 0 {
        return Err(bad("max_horizon", 0.0, "an integer >= 1"));
    }
    Ok(())
}

/// Euclidean norms of the columns of `m`.
fn column_norms(m: &Mat) -> Vec<f64> {
    m.column_iter().map(|c| c.norm()).collect()
}

/// Infinite-horizon L1 norms of arbitrary blocks of the closed loop of `sys` and `ctrl` (with
/// `H = I`: input columns `[d; e]`, `d = H w` the state disturbance). See the module docs for the
/// bound.
pub fn block_norms(
    sys: &StateSpace,
    ctrl: &StateSpaceController,
    blocks: &[ResponseBlock],
    settings: &NormSettings,
) -> Result<BlockNorms, ClosedLoopNormError> {
    validate(settings)?;
    let n = sys.n();
    let cl = assemble(sys, ctrl, &Mat::identity(n, n))?;
    let (nout, nin) = (cl.c.nrows(), cl.b.ncols());
    for b in blocks {
        crate::system::check_matrix(
            &format!("{} (left)", b.name),
            &b.left,
            b.left.nrows(),
            nout,
            "r x (n + m)",
        )?;
        crate::system::check_matrix(
            &format!("{} (right)", b.name),
            &b.right,
            nin,
            b.right.ncols(),
            "(n + p) x c",
        )?;
    }
    let rho = cl.spectral_radius()?;
    if !rho.is_finite() || rho >= 1.0 {
        return Err(ClosedLoopNormError::Unstable {
            spectral_radius: rho,
        });
    }
    // Contraction power: smallest m with ||A^m||_F <= target.
    let ns = cl.a.nrows();
    let (m, q) = if ns == 0 {
        (1, 0.0)
    } else {
        let mut p = cl.a.clone();
        let mut best = f64::INFINITY;
        let mut found = None;
        for k in 1..=settings.max_horizon {
            let f = p.norm();
            best = best.min(f);
            if f <= settings.contraction_target {
                found = Some((k, f));
                break;
            }
            if !f.is_finite() {
                break;
            }
            p = &cl.a * p;
        }
        found.ok_or(ClosedLoopNormError::NoContraction {
            spectral_radius: rho,
            target: settings.contraction_target,
            limit: settings.max_horizon,
            best,
        })?
    };
    // Per block: rows `c_i = (L C)_i` with their norms, the tap-0 row sums `|L D R|`, and the
    // look-ahead window of `sum_j ||A^k (B R)_j||_2` for `k = N .. N+m-1`.
    struct Acc {
        lc: Mat,
        row_norms: Vec<f64>,
        right: Mat,
        sums: Vec<f64>,
        window: std::collections::VecDeque<f64>,
    }
    let mut acc: Vec<Acc> = blocks
        .iter()
        .map(|b| {
            let lc = &b.left * &cl.c;
            let d0 = &b.left * &cl.d * &b.right;
            Acc {
                row_norms: (0..lc.nrows()).map(|i| lc.row(i).norm()).collect(),
                sums: (0..d0.nrows())
                    .map(|i| d0.row(i).iter().map(|v| v.abs()).sum())
                    .collect(),
                lc,
                right: b.right.clone(),
                window: std::collections::VecDeque::with_capacity(m),
            }
        })
        .collect();
    // `powers` holds G_k = A^k B for k = N .. N+m-1; tap t = k + 1 of a block is L C G_k R.
    let mut powers: std::collections::VecDeque<Mat> = std::collections::VecDeque::with_capacity(m);
    let push = |g: Mat, acc: &mut Vec<Acc>, powers: &mut std::collections::VecDeque<Mat>| {
        for a in acc.iter_mut() {
            a.window
                .push_back(column_norms(&(&g * &a.right)).iter().sum());
        }
        powers.push_back(g);
    };
    let mut g = cl.b.clone();
    for _ in 0..m {
        let next = &cl.a * &g;
        push(std::mem::replace(&mut g, next), &mut acc, &mut powers);
    }
    // `g` is now G_{N+m}.
    let bounds_of = |a: &Acc| -> Vec<f64> {
        let w: f64 = a.window.iter().sum();
        a.row_norms.iter().map(|c| c * w / (1.0 - q)).collect()
    };
    let mut horizon = 0usize; // N: taps 0..=N are in `sums`
    loop {
        let mut worst: Option<(usize, f64)> = None;
        for (ib, a) in acc.iter().enumerate() {
            let t = nan_max(bounds_of(a));
            if exceeds(t, settings.tail_tolerance) && worst.is_none_or(|(_, w)| t > w || t.is_nan())
            {
                worst = Some((ib, t));
            }
        }
        match worst {
            None => break,
            Some((ib, t)) if horizon >= settings.max_horizon || t.is_nan() => {
                return Err(ClosedLoopNormError::HorizonLimit {
                    block: blocks[ib].name.clone(),
                    tail_bound: t,
                    tolerance: settings.tail_tolerance,
                    max_horizon: settings.max_horizon,
                    spectral_radius: rho,
                });
            }
            Some(_) => {}
        }
        // Move G_N out of the window into the sums (tap N + 1), bring G_{N+m} in.
        let gn = powers.pop_front().expect("the window holds m >= 1 powers");
        for a in acc.iter_mut() {
            a.window.pop_front();
            let tap = &a.lc * &gn * &a.right;
            for (i, s) in a.sums.iter_mut().enumerate() {
                *s += tap.row(i).iter().map(|v| v.abs()).sum::<f64>();
            }
        }
        let next = &cl.a * &g;
        push(std::mem::replace(&mut g, next), &mut acc, &mut powers);
        horizon += 1;
    }
    let allowance = 4.0 * f64::EPSILON * (horizon + ns + nin + nout) as f64;
    let norms = acc
        .iter()
        .map(|a| {
            let bounds = bounds_of(a);
            BoundedNorm {
                truncated: nan_max(a.sums.iter().copied()),
                tail_bound: nan_max(bounds.iter().copied()),
                upper: nan_max(a.sums.iter().zip(&bounds).map(|(s, b)| s + b)) * (1.0 + allowance),
            }
        })
        .collect();
    Ok(BlockNorms {
        horizon,
        spectral_radius: rho,
        contraction_power: m,
        contraction: q,
        norms,
    })
}

/// Infinite-horizon L1 norms of the responses of the loop `sys` + `ctrl`: `Phi_xw`, `Phi_xe`,
/// `Phi_uw`, `Phi_ue`, and the tracked blocks `[I 0] Phi_xe`, `[I 0] Phi_xw H` (the ones
/// Theorem 4.1's certificate uses), each with a proven tail bound (module docs).
///
/// Errors: shapes or settings ([`ClosedLoopNormError::Lti`]); refusals: an unstable loop, no
/// contraction power, or no horizon within the limit.
pub fn closed_loop_norms(
    sys: &StateSpace,
    ctrl: &StateSpaceController,
    settings: &NormSettings,
) -> Result<InfiniteHorizonNorms, ClosedLoopNormError> {
    let (n, m, p) = (sys.n(), sys.m(), sys.p());
    let states: Vec<usize> = match &settings.tracking_states {
        None => (0..n).collect(),
        Some(ts) => {
            if ts.is_empty() {
                return Err(LtiError::InvalidParameter {
                    what: "tracking_states".into(),
                    value: 0.0,
                    expected: "at least one state index (omit it to track all)".into(),
                }
                .into());
            }
            if let Some(&i) = ts.iter().find(|&&i| i >= n) {
                return Err(LtiError::InvalidParameter {
                    what: "tracking_states entry".into(),
                    value: i as f64,
                    expected: format!("a state index below n = {n}"),
                }
                .into());
            }
            ts.clone()
        }
    };
    let sel_rows = |rows: &[usize], offset: usize| {
        Mat::from_fn(rows.len(), n + m, |i, j| {
            if j == offset + rows[i] {
                1.0
            } else {
                0.0
            }
        })
    };
    let sel_cols = |ncols: usize, offset: usize| {
        Mat::from_fn(n + p, ncols, |i, j| if i == offset + j { 1.0 } else { 0.0 })
    };
    let all_x: Vec<usize> = (0..n).collect();
    let all_u: Vec<usize> = (0..m).collect();
    let (lx, lu, lt) = (
        sel_rows(&all_x, 0),
        sel_rows(&all_u, n),
        sel_rows(&states, 0),
    );
    let (rw, re) = (sel_cols(n, 0), sel_cols(p, n));
    let rh = &rw * sys.h();
    let blocks = vec![
        ResponseBlock {
            name: "phi_xw".into(),
            left: lx.clone(),
            right: rw.clone(),
        },
        ResponseBlock {
            name: "phi_xe".into(),
            left: lx,
            right: re.clone(),
        },
        ResponseBlock {
            name: "phi_uw".into(),
            left: lu.clone(),
            right: rw,
        },
        ResponseBlock {
            name: "phi_ue".into(),
            left: lu,
            right: re.clone(),
        },
        ResponseBlock {
            name: "[I 0] phi_xe".into(),
            left: lt.clone(),
            right: re,
        },
        ResponseBlock {
            name: "[I 0] phi_xw H".into(),
            left: lt,
            right: rh,
        },
    ];
    let b = block_norms(sys, ctrl, &blocks, settings)?;
    Ok(InfiniteHorizonNorms {
        horizon: b.horizon,
        spectral_radius: b.spectral_radius,
        contraction_power: b.contraction_power,
        contraction: b.contraction,
        phi_xw: b.norms[0],
        phi_xe: b.norms[1],
        phi_uw: b.norms[2],
        phi_ue: b.norms[3],
        phi_xe_tracked: b.norms[4],
        phi_xw_h_tracked: b.norms[5],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lqg::lqg_predictor;
    use crate::models::{double_integrator, InputScaling};
    use crate::response::closed_loop_responses;

    fn static_gain(k: Mat) -> StateSpaceController {
        let (m, p) = (k.nrows(), k.ncols());
        StateSpaceController::new(Mat::zeros(0, 0), Mat::zeros(0, p), Mat::zeros(m, 0), k).unwrap()
    }

    fn scalar(v: f64) -> Mat {
        Mat::from_element(1, 1, v)
    }

    /// Scalar loop `x+ = a x + b u + w`, `y = x + e`, `u = -k y`: `A_cl = a - b k =: f` and
    /// `Phi_xw(t) = f^{t-1}`, `Phi_xe(t) = -b k f^{t-1}`, `Phi_uw(t) = -k f^{t-1}`,
    /// `Phi_ue(0) = -k`, `Phi_ue(t) = b k^2 f^{t-1}`: geometric series in closed form.
    #[test]
    fn scalar_loop_matches_closed_form() {
        for (a, b, k) in [(1.5, 1.0, 0.9), (0.4, 2.0, 0.6), (1.2, 0.5, 3.9)] {
            let f: f64 = a - b * k;
            assert!(f.abs() < 1.0);
            let sys = StateSpace::new(scalar(a), scalar(b), scalar(1.0), None).unwrap();
            let nrm = closed_loop_norms(&sys, &static_gain(scalar(-k)), &NormSettings::default())
                .unwrap();
            let g = 1.0 / (1.0 - f.abs());
            let exact = [
                (nrm.phi_xw, g),
                (nrm.phi_xe, (b * k).abs() * g),
                (nrm.phi_uw, k.abs() * g),
                (nrm.phi_ue, k.abs() + b.abs() * k * k * g),
                (nrm.phi_xe_tracked, (b * k).abs() * g),
                (nrm.phi_xw_h_tracked, g),
            ];
            for (i, (bn, want)) in exact.iter().enumerate() {
                assert!(
                    bn.upper >= *want,
                    "block {i}: upper {} < exact {want}",
                    bn.upper
                );
                // tail <= 1e-9 and the rounding allowance of a few thousand ulps.
                assert!(
                    bn.upper - want <= 1e-9 + 1e-12 * want,
                    "block {i}: {} vs {want}",
                    bn.upper
                );
                assert!(bn.truncated <= *want + 1e-12 * want);
                assert!(bn.tail_bound <= 1e-9);
            }
            // N is about log(1e-9) / log|f| (the bound's constants add a few steps).
            let expect_n = (1e-9f64.ln() / f.abs().ln()).ceil() as usize;
            assert!(nrm.horizon >= expect_n / 2 && nrm.horizon <= 3 * expect_n + 20);
        }
    }

    /// A Jordan block `[[l, 1], [0, l]]` is non-normal (`||A|| > 1` for `l = 0.95`), so the
    /// contraction power is `m > 1`. With `B = C = I` and `K = 0`, `Phi_xw(t) = A^{t-1}` and
    /// `A^k = [[l^k, k l^{k-1}], [0, l^k]]`: row 0 sums to `1/(1-l) + 1/(1-l)^2`.
    #[test]
    fn jordan_block_matches_closed_form() {
        let l: f64 = 0.95;
        let a = Mat::from_row_slice(2, 2, &[l, 1.0, 0.0, l]);
        let sys = StateSpace::new(a, Mat::identity(2, 2), Mat::identity(2, 2), None).unwrap();
        let settings = NormSettings {
            tracking_states: Some(vec![1]),
            ..NormSettings::default()
        };
        let nrm = closed_loop_norms(&sys, &static_gain(Mat::zeros(2, 2)), &settings).unwrap();
        assert!(nrm.contraction_power > 1, "m = {}", nrm.contraction_power);
        let row0 = 1.0 / (1.0 - l) + 1.0 / (1.0 - l).powi(2); // 420
        let row1 = 1.0 / (1.0 - l);
        assert!(nrm.phi_xw.upper >= row0 && nrm.phi_xw.upper - row0 < 1e-9 + 1e-11 * row0);
        let t = nrm.phi_xw_h_tracked.upper; // row 1 of Phi_xw H, H = I
        assert!(t >= row1 && t - row1 < 1e-9 + 1e-11 * row1, "{t} vs {row1}");
        assert_eq!(nrm.phi_xe.upper, 0.0);
        assert_eq!(nrm.phi_ue.upper, 0.0);
    }

    /// The tail bound is a bound: with a loose tolerance (short N), the actual tail, computed by
    /// a truncation 40x longer, is positive and below the reported bound, row by row.
    #[test]
    fn tail_bound_exceeds_actual_tail_of_lqg_loop() {
        let sys = double_integrator(2, 0.2, InputScaling::Unit).unwrap();
        let g = lqg_predictor(
            &sys,
            &Mat::identity(4, 4),
            &Mat::identity(2, 2),
            &(Mat::identity(4, 4) * 0.05),
            &(Mat::identity(2, 2) * 0.1),
        )
        .unwrap();
        let ctrl = g.controller();
        for tol in [1e-2, 1e-5, 1e-10] {
            let settings = NormSettings {
                tail_tolerance: tol,
                ..NormSettings::default()
            };
            let nrm = closed_loop_norms(&sys, &ctrl, &settings).unwrap();
            let long = closed_loop_responses(&sys, &ctrl, 40 * nrm.horizon + 200).unwrap();
            let short = closed_loop_responses(&sys, &ctrl, nrm.horizon).unwrap();
            let l1 = |taps: &[Mat]| {
                let mut rows = vec![0.0; taps[0].nrows()];
                for f in taps {
                    for (i, acc) in rows.iter_mut().enumerate() {
                        *acc += f.row(i).iter().map(|v| v.abs()).sum::<f64>();
                    }
                }
                rows
            };
            for (name, bn, lt, st) in [
                ("phi_xw", nrm.phi_xw, &long.phi_xw, &short.phi_xw),
                ("phi_xe", nrm.phi_xe, &long.phi_xe, &short.phi_xe),
                ("phi_uw", nrm.phi_uw, &long.phi_uw, &short.phi_uw),
                ("phi_ue", nrm.phi_ue, &long.phi_ue, &short.phi_ue),
            ] {
                let (lr, sr) = (l1(lt), l1(st));
                let long_norm = lr.iter().fold(0.0_f64, |a, b| a.max(*b));
                let short_norm = sr.iter().fold(0.0_f64, |a, b| a.max(*b));
                let actual_tail = lr.iter().zip(&sr).map(|(a, b)| a - b).fold(0.0, f64::max);
                assert!(
                    (bn.truncated - short_norm).abs() <= 1e-12 * short_norm.max(1.0),
                    "{name}"
                );
                assert!(
                    bn.upper >= long_norm,
                    "{name} tol {tol}: {} < {long_norm}",
                    bn.upper
                );
                assert!(
                    actual_tail <= bn.tail_bound + 1e-12,
                    "{name}: {actual_tail} > {}",
                    bn.tail_bound
                );
                assert!(bn.tail_bound <= tol);
                if tol >= 1e-5 {
                    assert!(actual_tail > 0.0, "{name}: the loop is IIR");
                }
            }
        }
    }

    #[test]
    fn refuses_unstable_loops_and_short_limits() {
        // a - b k = 1.5 - 0.2 = 1.3: unstable.
        let sys = StateSpace::new(scalar(1.5), scalar(1.0), scalar(1.0), None).unwrap();
        let e = closed_loop_norms(&sys, &static_gain(scalar(-0.2)), &NormSettings::default())
            .unwrap_err();
        assert!(
            matches!(e, ClosedLoopNormError::Unstable { spectral_radius } if (spectral_radius - 1.3).abs() < 1e-12)
        );
        // Marginal: a - b k = 1.
        let e = closed_loop_norms(&sys, &static_gain(scalar(-0.5)), &NormSettings::default())
            .unwrap_err();
        assert!(matches!(e, ClosedLoopNormError::Unstable { .. }));
        // Stable (0.99) but the tail needs ~2000 taps: refused at a limit of 100.
        let short = NormSettings {
            max_horizon: 100,
            ..NormSettings::default()
        };
        let e = closed_loop_norms(&sys, &static_gain(scalar(-0.51)), &short).unwrap_err();
        match e {
            ClosedLoopNormError::HorizonLimit {
                tail_bound,
                max_horizon,
                ..
            } => {
                assert_eq!(max_horizon, 100);
                assert!(tail_bound > 1e-9);
            }
            other => panic!("{other:?}"),
        }
        // Bad settings and tracking states are input errors.
        for s in [
            NormSettings {
                tail_tolerance: f64::NAN,
                ..NormSettings::default()
            },
            NormSettings {
                contraction_target: 1.0,
                ..NormSettings::default()
            },
            NormSettings {
                tracking_states: Some(vec![3]),
                ..NormSettings::default()
            },
            NormSettings {
                tracking_states: Some(vec![]),
                ..NormSettings::default()
            },
        ] {
            let e = closed_loop_norms(&sys, &static_gain(scalar(-0.9)), &s).unwrap_err();
            assert!(matches!(e, ClosedLoopNormError::Lti(_)), "{e:?}");
        }
    }
}
