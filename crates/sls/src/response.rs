//! FIR system responses and their achievability residuals.
//!
//! Index convention (see `docs/CONVENTIONS.md`): tap `t` of every response is the coefficient of
//! `z^-t`; the vectors have length `T + 1` and are indexed by the delay `t = 0..=T`. Taps at delay 0
//! are zero except `phi_ue[0] = D`, the controller feedthrough (zero for a strictly proper
//! controller). With `Phi(T+1) = 0`,
//!
//! ```text
//! x_k = sum_{t=1..T} Phi_xw(t) H w_{k-t} + Phi_xe(t) e_{k-t}
//! u_k = sum_{t=0..T} Phi_uw(t) H w_{k-t} + Phi_ue(t) e_{k-t}
//! ```
//!
//! and the response is achievable by a causal linear controller exactly when (eq. (8) of the paper,
//! coefficient by coefficient)
//!
//! ```text
//! Phi_xw(1) = I,    Phi_xw(t+1) = A Phi_xw(t) + B Phi_uw(t) = Phi_xw(t) A + Phi_xe(t) C
//! Phi_xe(1) = B D,  Phi_xe(t+1) = A Phi_xe(t) + B Phi_ue(t)
//! Phi_uw(1) = D C,  Phi_uw(t+1) = Phi_uw(t) A + Phi_ue(t) C
//! ```

use crate::norms;
use serde::{Deserialize, Serialize};
use sightline_lti::{Mat, StateSpace};

/// The four FIR system responses `{Phi_xw, Phi_xe, Phi_uw, Phi_ue}` of a closed loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FirResponse {
    /// Horizon `T`: taps at delays `1..=T` (and `phi_ue[0]` with feedthrough).
    pub horizon: usize,
    /// Whether the controller has feedthrough (`phi_ue[0] = D` may be nonzero).
    pub feedthrough: bool,
    /// `Phi_xw(t)`, `n x n`, `t = 0..=T` (`[0] = 0`).
    #[serde(with = "sightline_lti::matrix::rows::vec")]
    pub phi_xw: Vec<Mat>,
    /// `Phi_xe(t)`, `n x p`, `t = 0..=T` (`[0] = 0`).
    #[serde(with = "sightline_lti::matrix::rows::vec")]
    pub phi_xe: Vec<Mat>,
    /// `Phi_uw(t)`, `m x n`, `t = 0..=T` (`[0] = 0`).
    #[serde(with = "sightline_lti::matrix::rows::vec")]
    pub phi_uw: Vec<Mat>,
    /// `Phi_ue(t)`, `m x p`, `t = 0..=T` (`[0] = D`).
    #[serde(with = "sightline_lti::matrix::rows::vec")]
    pub phi_ue: Vec<Mat>,
}

/// Largest violation of each family of achievability equations (absolute, max over entries).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AchievabilityResiduals {
    /// `Phi_xw(t+1) - A Phi_xw(t) - B Phi_uw(t)`, with `Phi_xw(1) - I`.
    pub row_xw: f64,
    /// `Phi_xe(t+1) - A Phi_xe(t) - B Phi_ue(t)`, with `Phi_xe(1) - B D`.
    pub row_xe: f64,
    /// `Phi_xw(t+1) - Phi_xw(t) A - Phi_xe(t) C`, with `Phi_xw(1) - I`.
    pub col_xw: f64,
    /// `Phi_uw(t+1) - Phi_uw(t) A - Phi_ue(t) C`, with `Phi_uw(1) - D C`.
    pub col_uw: f64,
    /// Taps that must be zero by convention (`Phi_xw(0)`, `Phi_xe(0)`, `Phi_uw(0)`, and
    /// `Phi_ue(0)` without feedthrough).
    pub structural: f64,
}

impl AchievabilityResiduals {
    /// The largest of all residuals (NaN if any is NaN).
    pub fn max(&self) -> f64 {
        sightline_lti::matrix::nan_max([
            self.row_xw,
            self.row_xe,
            self.col_xw,
            self.col_uw,
            self.structural,
        ])
    }
}

impl FirResponse {
    /// All-zero response of the given sizes (`n` states, `m` inputs, `p` outputs).
    pub fn zeros(n: usize, m: usize, p: usize, horizon: usize, feedthrough: bool) -> Self {
        let k = horizon + 1;
        Self {
            horizon,
            feedthrough,
            phi_xw: vec![Mat::zeros(n, n); k],
            phi_xe: vec![Mat::zeros(n, p); k],
            phi_uw: vec![Mat::zeros(m, n); k],
            phi_ue: vec![Mat::zeros(m, p); k],
        }
    }

    /// State dimension `n`.
    pub fn n(&self) -> usize {
        self.phi_xw[0].nrows()
    }
    /// Input dimension `m`.
    pub fn m(&self) -> usize {
        self.phi_uw[0].nrows()
    }
    /// Output dimension `p`.
    pub fn p(&self) -> usize {
        self.phi_xe[0].ncols()
    }

    /// The controller feedthrough `D = Phi_ue(0)`.
    pub fn feedthrough_matrix(&self) -> &Mat {
        &self.phi_ue[0]
    }

    /// Tap `t` of the full response `[Phi_xw Phi_xe; Phi_uw Phi_ue](t)`, `(n+m) x (n+p)`.
    pub fn full_tap(&self, t: usize) -> Mat {
        let (n, m, p) = (self.n(), self.m(), self.p());
        let mut f = Mat::zeros(n + m, n + p);
        f.view_mut((0, 0), (n, n)).copy_from(&self.phi_xw[t]);
        f.view_mut((0, n), (n, p)).copy_from(&self.phi_xe[t]);
        f.view_mut((n, 0), (m, n)).copy_from(&self.phi_uw[t]);
        f.view_mut((n, n), (m, p)).copy_from(&self.phi_ue[t]);
        f
    }

    /// Taps of `L Phi(t) R` for `t = 0..=T`, with `Phi(t)` the full response tap.
    pub fn block_taps(&self, left: &Mat, right: &Mat) -> Vec<Mat> {
        (0..=self.horizon)
            .map(|t| left * self.full_tap(t) * right)
            .collect()
    }

    /// Taps of `Phi_xw H` (`t = 0..=T`).
    pub fn phi_xw_h(&self, h: &Mat) -> Vec<Mat> {
        self.phi_xw.iter().map(|f| f * h).collect()
    }

    /// The first non-finite entry of any response, as `(response, tap, row, col, value)`.
    pub fn first_non_finite(&self) -> Option<(&'static str, usize, usize, usize, f64)> {
        for (name, taps) in [
            ("phi_xw", &self.phi_xw),
            ("phi_xe", &self.phi_xe),
            ("phi_uw", &self.phi_uw),
            ("phi_ue", &self.phi_ue),
        ] {
            for (t, f) in taps.iter().enumerate() {
                if let Some((i, j, v)) = sightline_lti::matrix::first_non_finite(f) {
                    return Some((name, t, i, j, v));
                }
            }
        }
        None
    }

    /// `||Phi_xe||_L1`.
    pub fn phi_xe_l1(&self) -> f64 {
        norms::l1(&self.phi_xe)
    }

    /// Recompute every achievability equation for the plant `sys` (independently of any solver).
    pub fn achievability_residuals(&self, sys: &StateSpace) -> AchievabilityResiduals {
        let (a, b, c) = (sys.a(), sys.b(), sys.c());
        let t_max = self.horizon;
        let d = &self.phi_ue[0];
        let n = self.n();
        let next = |v: &Vec<Mat>, t: usize| -> Mat {
            if t <= t_max {
                v[t].clone()
            } else {
                Mat::zeros(v[0].nrows(), v[0].ncols())
            }
        };
        let mx = sightline_lti::matrix::max_abs;
        let mxn = sightline_lti::matrix::max_nan;
        let mut r = AchievabilityResiduals {
            row_xw: mx(&(&self.phi_xw[1] - Mat::identity(n, n))),
            row_xe: mx(&(&self.phi_xe[1] - b * d)),
            col_xw: mx(&(&self.phi_xw[1] - Mat::identity(n, n))),
            col_uw: mx(&(&self.phi_uw[1] - d * c)),
            structural: mxn(
                mxn(mx(&self.phi_xw[0]), mx(&self.phi_xe[0])),
                mx(&self.phi_uw[0]),
            ),
        };
        if !self.feedthrough {
            r.structural = mxn(r.structural, mx(d));
        }
        for t in 1..=t_max {
            let xw1 = next(&self.phi_xw, t + 1);
            let xe1 = next(&self.phi_xe, t + 1);
            let uw1 = next(&self.phi_uw, t + 1);
            r.row_xw = mxn(
                r.row_xw,
                mx(&(&xw1 - a * &self.phi_xw[t] - b * &self.phi_uw[t])),
            );
            r.row_xe = mxn(
                r.row_xe,
                mx(&(&xe1 - a * &self.phi_xe[t] - b * &self.phi_ue[t])),
            );
            r.col_xw = mxn(
                r.col_xw,
                mx(&(&xw1 - &self.phi_xw[t] * a - &self.phi_xe[t] * c)),
            );
            r.col_uw = mxn(
                r.col_uw,
                mx(&(&uw1 - &self.phi_uw[t] * a - &self.phi_ue[t] * c)),
            );
        }
        r
    }

    /// Closed-loop `(x_k, u_k)` for `k = 0..steps` by convolution of the responses with `H w` and
    /// `e` (zero initial state). `w[k]` has length `n_w`, `e[k]` length `p`.
    pub fn convolve(
        &self,
        h: &Mat,
        w: &[Vec<f64>],
        e: &[Vec<f64>],
        steps: usize,
    ) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let (n, m) = (self.n(), self.m());
        let hw: Vec<nalgebra::DVector<f64>> = w
            .iter()
            .map(|wk| h * nalgebra::DVector::from_column_slice(wk))
            .collect();
        let ev: Vec<nalgebra::DVector<f64>> = e
            .iter()
            .map(|ek| nalgebra::DVector::from_column_slice(ek))
            .collect();
        let mut xs = Vec::with_capacity(steps);
        let mut us = Vec::with_capacity(steps);
        for k in 0..steps {
            let mut x = nalgebra::DVector::zeros(n);
            let mut u = nalgebra::DVector::zeros(m);
            for t in 0..=self.horizon.min(k) {
                let j = k - t;
                x += &self.phi_xw[t] * &hw[j] + &self.phi_xe[t] * &ev[j];
                u += &self.phi_uw[t] * &hw[j] + &self.phi_ue[t] * &ev[j];
            }
            xs.push(x.iter().copied().collect());
            us.push(u.iter().copied().collect());
        }
        (xs, us)
    }
}
