//! The served controller: a state-space system stepped with sparse (CSR) matrices.
//!
//! `xi_{k+1} = A_K xi_k + B_K y_k`, `u_k = C_K xi_k + D_K y_k`, `xi_0 = 0`. The SLS realisation of
//! an FIR response (order `(n + p) T`) is mostly shifts, so a step costs about the number of
//! non-zeros (a few thousand for the paper's controller); a reduced controller is small and
//! dense, and runs through the same code.

use crate::ServeError;
use serde::{Deserialize, Serialize};
use sightline_lti::{Controller, Mat};
use sightline_sls::realize::{SparseMatrix, SparseStateSpace};
use std::sync::Arc;

/// Compressed sparse rows.
#[derive(Debug, Clone)]
struct Csr {
    rows: usize,
    cols: usize,
    start: Vec<usize>,
    col: Vec<usize>,
    val: Vec<f64>,
}

impl Csr {
    fn from_triplets(
        name: &'static str,
        rows: usize,
        cols: usize,
        entries: impl IntoIterator<Item = (usize, usize, f64)>,
    ) -> Result<Self, ServeError> {
        let mut e: Vec<(usize, usize, f64)> = Vec::new();
        for (i, j, v) in entries {
            if i >= rows || j >= cols {
                return Err(ServeError::Shape {
                    matrix: name,
                    rows,
                    cols,
                    expected: format!("an entry at ({i}, {j}) inside it"),
                });
            }
            if !v.is_finite() {
                return Err(ServeError::NonFinite {
                    matrix: name,
                    row: i,
                    col: j,
                });
            }
            if v != 0.0 {
                e.push((i, j, v));
            }
        }
        e.sort_by_key(|&(i, j, _)| (i, j));
        // Sum duplicates (triplet files may repeat an entry; `to_dense` adds them too).
        let mut merged: Vec<(usize, usize, f64)> = Vec::with_capacity(e.len());
        for (i, j, v) in e {
            match merged.last_mut() {
                Some(last) if last.0 == i && last.1 == j => last.2 += v,
                _ => merged.push((i, j, v)),
            }
        }
        let mut start = vec![0usize; rows + 1];
        for &(i, _, _) in &merged {
            start[i + 1] += 1;
        }
        for i in 0..rows {
            start[i + 1] += start[i];
        }
        Ok(Self {
            rows,
            cols,
            start,
            col: merged.iter().map(|t| t.1).collect(),
            val: merged.iter().map(|t| t.2).collect(),
        })
    }

    fn from_sparse(name: &'static str, m: &SparseMatrix) -> Result<Self, ServeError> {
        Self::from_triplets(name, m.rows, m.cols, m.entries.iter().copied())
    }

    fn from_dense(name: &'static str, m: &Mat) -> Result<Self, ServeError> {
        let (r, c) = m.shape();
        Self::from_triplets(
            name,
            r,
            c,
            (0..r).flat_map(move |i| (0..c).map(move |j| (i, j, m[(i, j)]))),
        )
    }

    fn to_dense(&self) -> Mat {
        let mut out = Mat::zeros(self.rows, self.cols);
        for i in 0..self.rows {
            for k in self.start[i]..self.start[i + 1] {
                out[(i, self.col[k])] = self.val[k];
            }
        }
        out
    }

    /// `out[i] (+)= (M x)[i]`, summing in stored (column) order.
    #[inline]
    fn mul_into(&self, x: &[f64], out: &mut [f64], add: bool) {
        for (i, o) in out.iter_mut().enumerate().take(self.rows) {
            let mut s = 0.0;
            for k in self.start[i]..self.start[i + 1] {
                s += self.val[k] * x[self.col[k]];
            }
            if add {
                *o += s;
            } else {
                *o = s;
            }
        }
    }
}

#[derive(Debug)]
struct Matrices {
    a: Csr,
    b: Csr,
    c: Csr,
    d: Csr,
}

/// A checkpoint of a served controller: the step index `k` and the state `xi_k`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerState {
    /// Steps taken since the last reset.
    pub k: u64,
    /// The controller state `xi_k` (length `n_K`).
    pub xi: Vec<f64>,
}

/// A state-space controller with its own state; clones share the (immutable) matrices.
#[derive(Debug, Clone)]
pub struct ServedController {
    m: Arc<Matrices>,
    xi: Vec<f64>,
    next: Vec<f64>,
    k: u64,
}

impl ServedController {
    fn build(a: Csr, b: Csr, c: Csr, d: Csr) -> Result<Self, ServeError> {
        let nk = a.rows;
        let check = |name, m: &Csr, rows, cols, expected: &str| {
            if m.rows != rows || m.cols != cols {
                Err(ServeError::Shape {
                    matrix: name,
                    rows: m.rows,
                    cols: m.cols,
                    expected: expected.to_string(),
                })
            } else {
                Ok(())
            }
        };
        check("A_K", &a, nk, nk, "square")?;
        let (m, p) = (d.rows, d.cols);
        check("B_K", &b, nk, p, "n_K x p (rows of A_K, columns of D_K)")?;
        check("C_K", &c, m, nk, "m x n_K (rows of D_K, columns of A_K)")?;
        Ok(Self {
            m: Arc::new(Matrices { a, b, c, d }),
            xi: vec![0.0; nk],
            next: vec![0.0; nk],
            k: 0,
        })
    }

    /// From the sparse realisation stored in a controller file.
    pub fn from_sparse(ss: &SparseStateSpace) -> Result<Self, ServeError> {
        Self::build(
            Csr::from_sparse("A_K", &ss.ak)?,
            Csr::from_sparse("B_K", &ss.bk)?,
            Csr::from_sparse("C_K", &ss.ck)?,
            Csr::from_sparse("D_K", &ss.dk)?,
        )
    }

    /// From dense matrices (for example a reduced controller).
    pub fn from_dense(ak: &Mat, bk: &Mat, ck: &Mat, dk: &Mat) -> Result<Self, ServeError> {
        Self::build(
            Csr::from_dense("A_K", ak)?,
            Csr::from_dense("B_K", bk)?,
            Csr::from_dense("C_K", ck)?,
            Csr::from_dense("D_K", dk)?,
        )
    }

    /// Dense `(A_K, B_K, C_K, D_K)`.
    pub fn dense(&self) -> (Mat, Mat, Mat, Mat) {
        (
            self.m.a.to_dense(),
            self.m.b.to_dense(),
            self.m.c.to_dense(),
            self.m.d.to_dense(),
        )
    }

    /// Controller order `n_K`.
    pub fn order(&self) -> usize {
        self.m.a.rows
    }

    /// Length of `y` (`p`).
    pub fn p(&self) -> usize {
        self.m.d.cols
    }

    /// Length of `u` (`m`).
    pub fn m(&self) -> usize {
        self.m.d.rows
    }

    /// Steps since the last reset.
    pub fn k(&self) -> u64 {
        self.k
    }

    /// The checkpoint `(k, xi_k)`.
    pub fn state(&self) -> ControllerState {
        ControllerState {
            k: self.k,
            xi: self.xi.clone(),
        }
    }

    /// Restore a checkpoint; the state must have length `n_K` and finite entries.
    pub fn restore(&mut self, s: &ControllerState) -> Result<(), String> {
        if s.xi.len() != self.order() {
            return Err(format!(
                "restore.xi has length {}, the controller state has {}",
                s.xi.len(),
                self.order()
            ));
        }
        if let Some(i) = s.xi.iter().position(|v| !v.is_finite()) {
            return Err(format!("restore.xi[{i}] is not finite"));
        }
        self.xi.copy_from_slice(&s.xi);
        self.k = s.k;
        Ok(())
    }

    /// One step: write `u_k` for `y_k` and advance (no allocation). `y` must have length `p`
    /// and `u` length `m`.
    pub fn advance(&mut self, y: &[f64], u: &mut [f64]) {
        let mm = &*self.m;
        mm.c.mul_into(&self.xi, u, false);
        mm.d.mul_into(y, u, true);
        mm.a.mul_into(&self.xi, &mut self.next, false);
        mm.b.mul_into(y, &mut self.next, true);
        std::mem::swap(&mut self.xi, &mut self.next);
        self.k += 1;
    }
}

impl Controller for ServedController {
    fn input_dim(&self) -> usize {
        self.m()
    }
    fn output_dim(&self) -> usize {
        self.p()
    }
    fn reset(&mut self) {
        self.xi.iter_mut().for_each(|v| *v = 0.0);
        self.k = 0;
    }
    fn step(&mut self, y: &[f64], u: &mut [f64]) {
        self.advance(y, u);
    }
}
