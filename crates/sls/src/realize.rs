//! Controllers from system responses.
//!
//! For achievable responses the controller `K = Phi_ue - Phi_uw Phi_xw^{-1} Phi_xe` is realised
//! without inverting anything by the SLS interconnection (Wang, Matni, Doyle 2019), written here
//! in the tap convention of [`crate::response`] (`beta` is the controller's internal signal,
//! `beta_j = 0` for `j <= 0`):
//!
//! ```text
//! beta_{k+1} = - sum_{t=2..T} Phi_xw(t) beta_{k+2-t} - sum_{t=1..T} Phi_xe(t) y_{k+1-t}
//! u_k        =   sum_{t=1..T} Phi_uw(t) beta_{k+1-t} + sum_{t=0..T} Phi_ue(t) y_{k-t}
//! ```
//!
//! (from `z beta = z(I - z Phi_xw) beta - z Phi_xe y`, `u = z Phi_uw beta + Phi_ue y`).
//! [`FirController`] runs this step by step; [`realize`] writes the same recursion as a
//! state-space system with state `[beta_k, ..., beta_{k-T+1}, y_{k-1}, ..., y_{k-T}]` of order
//! `(n + p) T`, stored sparsely ([`SparseStateSpace`]).

use crate::response::FirResponse;
use serde::{Deserialize, Serialize};
use sightline_lti::{Controller, Mat, StateSpaceController};

/// The SLS controller of a response, run step by step (`u_k` from `y_0..y_k`).
#[derive(Debug, Clone)]
pub struct FirController {
    n: usize,
    m: usize,
    p: usize,
    horizon: usize,
    /// Per tap `t = 1..=T`, row-major: `Phi_uw(t)` (m x n), `Phi_ue(t)` (m x p),
    /// `Phi_xw(t)` (n x n), `Phi_xe(t)` (n x p).
    uw: Vec<f64>,
    ue: Vec<f64>,
    xw: Vec<f64>,
    xe: Vec<f64>,
    /// `Phi_ue(0) = D`, row-major.
    d: Vec<f64>,
    /// Ring buffers over time (`T + 1` slots) of `beta` and `y`.
    beta: Vec<f64>,
    y: Vec<f64>,
    k: usize,
}

fn row_major(m: &Mat) -> Vec<f64> {
    let mut v = Vec::with_capacity(m.len());
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            v.push(m[(i, j)]);
        }
    }
    v
}

impl FirController {
    /// Build the controller of `resp` with zero initial state.
    pub fn new(resp: &FirResponse) -> Self {
        let (n, m, p, t_max) = (resp.n(), resp.m(), resp.p(), resp.horizon);
        let cat = |v: &[Mat]| v[1..].iter().flat_map(row_major).collect::<Vec<f64>>();
        Self {
            n,
            m,
            p,
            horizon: t_max,
            uw: cat(&resp.phi_uw),
            ue: cat(&resp.phi_ue),
            xw: cat(&resp.phi_xw),
            xe: cat(&resp.phi_xe),
            d: row_major(&resp.phi_ue[0]),
            beta: vec![0.0; (t_max + 1) * n],
            y: vec![0.0; (t_max + 1) * p],
            k: 0,
        }
    }

    /// Horizon `T` of the underlying response.
    pub fn horizon(&self) -> usize {
        self.horizon
    }
}

impl Controller for FirController {
    fn input_dim(&self) -> usize {
        self.m
    }
    fn output_dim(&self) -> usize {
        self.p
    }
    fn reset(&mut self) {
        self.beta.iter_mut().for_each(|v| *v = 0.0);
        self.y.iter_mut().for_each(|v| *v = 0.0);
        self.k = 0;
    }
    fn step(&mut self, y: &[f64], u: &mut [f64]) {
        let (n, m, p, t_max) = (self.n, self.m, self.p, self.horizon);
        let slots = t_max + 1;
        let k = self.k;
        // Store y_k.
        let ys = k % slots;
        self.y[ys * p..(ys + 1) * p].copy_from_slice(y);
        // u_k = D y_k + sum_t Phi_uw(t) beta_{k+1-t} + Phi_ue(t) y_{k-t}
        for (i, ui) in u.iter_mut().enumerate().take(m) {
            *ui = (0..p).map(|j| self.d[i * p + j] * y[j]).sum();
        }
        for t in 1..=t_max.min(k + 1) {
            // beta_{k+1-t} exists (nonzero) only for k + 1 - t >= 1.
            if k + 1 > t {
                let s = (k + 1 - t) % slots;
                let b = &self.beta[s * n..(s + 1) * n];
                let tap = &self.uw[(t - 1) * m * n..t * m * n];
                for i in 0..m {
                    let row = &tap[i * n..(i + 1) * n];
                    u[i] += row.iter().zip(b).map(|(a, b)| a * b).sum::<f64>();
                }
            }
            if k >= t {
                let s = (k - t) % slots;
                let yy = &self.y[s * p..(s + 1) * p];
                let tap = &self.ue[(t - 1) * m * p..t * m * p];
                for i in 0..m {
                    let row = &tap[i * p..(i + 1) * p];
                    u[i] += row.iter().zip(yy).map(|(a, b)| a * b).sum::<f64>();
                }
            }
        }
        // beta_{k+1} = - sum_{t=2..T} Phi_xw(t) beta_{k+2-t} - sum_{t=1..T} Phi_xe(t) y_{k+1-t}
        let mut next = [0.0_f64; 64];
        let mut heap;
        let nb: &mut [f64] = if n <= 64 {
            &mut next[..n]
        } else {
            heap = vec![0.0; n];
            &mut heap
        };
        for t in 2..=t_max {
            if k + 2 > t {
                let s = (k + 2 - t) % slots;
                let b = &self.beta[s * n..(s + 1) * n];
                let tap = &self.xw[(t - 1) * n * n..t * n * n];
                for i in 0..n {
                    let row = &tap[i * n..(i + 1) * n];
                    nb[i] -= row.iter().zip(b).map(|(a, b)| a * b).sum::<f64>();
                }
            }
        }
        for t in 1..=t_max {
            if k + 1 >= t {
                let s = (k + 1 - t) % slots;
                let yy = &self.y[s * p..(s + 1) * p];
                let tap = &self.xe[(t - 1) * n * p..t * n * p];
                for i in 0..n {
                    let row = &tap[i * p..(i + 1) * p];
                    nb[i] -= row.iter().zip(yy).map(|(a, b)| a * b).sum::<f64>();
                }
            }
        }
        let s = (k + 1) % slots;
        self.beta[s * n..(s + 1) * n].copy_from_slice(nb);
        self.k += 1;
    }
}

/// A sparse matrix as `(row, col, value)` triplets (zero entries omitted).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SparseMatrix {
    /// Number of rows.
    pub rows: usize,
    /// Number of columns.
    pub cols: usize,
    /// Nonzero entries `[row, col, value]`, zero-based.
    pub entries: Vec<(usize, usize, f64)>,
}

impl SparseMatrix {
    fn new(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            entries: Vec::new(),
        }
    }
    fn put(&mut self, i0: usize, j0: usize, m: &Mat, scale: f64) {
        for i in 0..m.nrows() {
            for j in 0..m.ncols() {
                let v = m[(i, j)] * scale;
                if v != 0.0 {
                    self.entries.push((i0 + i, j0 + j, v));
                }
            }
        }
    }
    /// Dense copy.
    pub fn to_dense(&self) -> Mat {
        let mut out = Mat::zeros(self.rows, self.cols);
        for &(i, j, v) in &self.entries {
            out[(i, j)] += v;
        }
        out
    }
}

/// State-space realisation `(A_K, B_K, C_K, D_K)` of an SLS controller, stored sparsely.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SparseStateSpace {
    /// `A_K`, `(n+p)T x (n+p)T`.
    pub ak: SparseMatrix,
    /// `B_K`, `(n+p)T x p`.
    pub bk: SparseMatrix,
    /// `C_K`, `m x (n+p)T`.
    pub ck: SparseMatrix,
    /// `D_K = Phi_ue(0)`, `m x p`.
    pub dk: SparseMatrix,
}

impl SparseStateSpace {
    /// Controller order.
    pub fn order(&self) -> usize {
        self.ak.rows
    }
    /// Dense [`StateSpaceController`] (order `(n+p)T`; fine for moderate `T`).
    pub fn to_dense(&self) -> StateSpaceController {
        StateSpaceController::new(
            self.ak.to_dense(),
            self.bk.to_dense(),
            self.ck.to_dense(),
            self.dk.to_dense(),
        )
        .expect("shapes are consistent by construction")
    }
}

/// State-space realisation of the SLS controller of `resp`:
/// state `xi_k = [beta_k; ...; beta_{k-T+1}; y_{k-1}; ...; y_{k-T}]`.
pub fn realize(resp: &FirResponse) -> SparseStateSpace {
    let (n, m, p, t_max) = (resp.n(), resp.m(), resp.p(), resp.horizon);
    let nb = n * t_max; // beta part
    let order = (n + p) * t_max;
    let yoff = nb;
    let mut ak = SparseMatrix::new(order, order);
    let mut bk = SparseMatrix::new(order, p);
    let mut ck = SparseMatrix::new(m, order);
    let mut dk = SparseMatrix::new(m, p);
    // beta_{k+1}: -Phi_xw(t) beta_{k+2-t} (block t-2 of beta), -Phi_xe(t) y_{k+1-t} (block t-2 of y)
    for t in 2..=t_max {
        ak.put(0, (t - 2) * n, &resp.phi_xw[t], -1.0);
        ak.put(0, yoff + (t - 2) * p, &resp.phi_xe[t], -1.0);
    }
    bk.put(0, 0, &resp.phi_xe[1], -1.0);
    // shifts
    let eye_n = Mat::identity(n, n);
    let eye_p = Mat::identity(p, p);
    for i in 0..t_max.saturating_sub(1) {
        ak.put((i + 1) * n, i * n, &eye_n, 1.0);
        ak.put(yoff + (i + 1) * p, yoff + i * p, &eye_p, 1.0);
    }
    bk.put(yoff, 0, &eye_p, 1.0);
    // u_k
    for t in 1..=t_max {
        ck.put(0, (t - 1) * n, &resp.phi_uw[t], 1.0);
        ck.put(0, yoff + (t - 1) * p, &resp.phi_ue[t], 1.0);
    }
    dk.put(0, 0, &resp.phi_ue[0], 1.0);
    SparseStateSpace { ak, bk, ck, dk }
}
