//! The controller interface and the state-space controller.

use crate::error::LtiError;
use crate::matrix::Mat;
use crate::system::check_matrix;
use serde::{Deserialize, Serialize};

/// A causal, discrete-time output-feedback controller run one step at a time.
///
/// At step `k` the controller is handed the measurement `y_k` and writes the input `u_k`.
/// A strictly proper controller ignores `y_k` when computing `u_k` (it uses `y_0..y_{k-1}` only);
/// a controller with feedthrough may use it.
pub trait Controller: Send {
    /// Input dimension `m` (length of `u`).
    fn input_dim(&self) -> usize;
    /// Measurement dimension `p` (length of `y`).
    fn output_dim(&self) -> usize;
    /// Return to the initial (zero) internal state.
    fn reset(&mut self);
    /// Consume `y_k`, write `u_k`, advance the internal state.
    fn step(&mut self, y: &[f64], u: &mut [f64]);
}

/// Controller in state-space form:
///
/// ```text
/// xi_{k+1} = A_K xi_k + B_K y_k,     u_k = C_K xi_k + D_K y_k,     xi_0 = 0.
/// ```
///
/// `D_K = 0` means the controller is strictly proper.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateSpaceController {
    /// `A_K` (`n_K x n_K`).
    #[serde(with = "crate::matrix::rows")]
    pub ak: Mat,
    /// `B_K` (`n_K x p`).
    #[serde(with = "crate::matrix::rows")]
    pub bk: Mat,
    /// `C_K` (`m x n_K`).
    #[serde(with = "crate::matrix::rows")]
    pub ck: Mat,
    /// `D_K` (`m x p`).
    #[serde(with = "crate::matrix::rows")]
    pub dk: Mat,
    #[serde(skip)]
    xi: Vec<f64>,
    #[serde(skip)]
    scratch: Vec<f64>,
}

impl StateSpaceController {
    /// Validate shapes and build the controller with zero internal state.
    pub fn new(ak: Mat, bk: Mat, ck: Mat, dk: Mat) -> Result<Self, LtiError> {
        let nk = ak.nrows();
        check_matrix("A_K", &ak, nk, nk, "square")?;
        let p = bk.ncols();
        check_matrix("B_K", &bk, nk, p, "n_K x p")?;
        let m = ck.nrows();
        check_matrix("C_K", &ck, m, nk, "m x n_K")?;
        check_matrix("D_K", &dk, m, p, "m x p")?;
        Ok(Self {
            xi: vec![0.0; nk],
            scratch: vec![0.0; nk],
            ak,
            bk,
            ck,
            dk,
        })
    }

    /// Controller order `n_K`.
    pub fn order(&self) -> usize {
        self.ak.nrows()
    }

    /// Current internal state `xi_k`.
    pub fn state(&self) -> &[f64] {
        &self.xi
    }
}

impl Controller for StateSpaceController {
    fn input_dim(&self) -> usize {
        self.ck.nrows()
    }
    fn output_dim(&self) -> usize {
        self.bk.ncols()
    }
    fn reset(&mut self) {
        let nk = self.ak.nrows();
        self.xi.clear();
        self.xi.resize(nk, 0.0);
        self.scratch.resize(nk, 0.0);
    }
    fn step(&mut self, y: &[f64], u: &mut [f64]) {
        let nk = self.ak.nrows();
        if self.xi.len() != nk {
            self.reset();
        }
        for (i, ui) in u.iter_mut().enumerate() {
            let mut s = 0.0;
            for j in 0..nk {
                s += self.ck[(i, j)] * self.xi[j];
            }
            for (j, yj) in y.iter().enumerate() {
                s += self.dk[(i, j)] * yj;
            }
            *ui = s;
        }
        for i in 0..nk {
            let mut s = 0.0;
            for j in 0..nk {
                s += self.ak[(i, j)] * self.xi[j];
            }
            for (j, yj) in y.iter().enumerate() {
                s += self.bk[(i, j)] * yj;
            }
            self.scratch[i] = s;
        }
        std::mem::swap(&mut self.xi, &mut self.scratch);
    }
}
