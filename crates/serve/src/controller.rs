//! The served controller: a state-space system stepped with sparse (CSR) matrices.
//!
//! `xi_{k+1} = A_K xi_k + B_K y_k`, `u_k = C_K xi_k + D_K y_k`, `xi_0 = 0`. The SLS realisation of
//! an FIR response (order `(n + p) T`) is mostly shifts, so a step costs about the number of
//! non-zeros (a few thousand for the paper's controller); a reduced controller is small and
//! dense, and runs through the same code. Rows that are at least half full (every row of a
//! reduced controller) are stored densely and multiplied
//! with four independent accumulators (contiguous loads the compiler vectorises, instead of
//! one gather per non-zero).
//!
//! A two-degree-of-freedom controller ([`ServedController::with_plan`]) carries a feedforward
//! plan and applies `u_k = u_ff(i) + C_K xi_k + D_K (y_k - q(i))`,
//! `xi_{k+1} = A_K xi_k + B_K (y_k - q(i))`, with `i` the plan index of step `k`
//! ([`FeedforwardPlan::index`]: `k mod P` for a periodic plan, else `min(k, L - 1)`) and `k`
//! the steps since the last reset (or the `k` of a restored checkpoint), as
//! [`sightline_lti::TwoDofController`] does.

use crate::ServeError;
use serde::{Deserialize, Serialize};
use sightline_lti::{Controller, FeedforwardPlan, Mat};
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
    /// Rows stored densely (their CSR ranges are empty), in increasing order.
    dense_rows: Vec<usize>,
    /// Their values, `dense_rows.len() x cols`, row-major.
    dense_val: Vec<f64>,
}

/// `sum_j a_j b_j` with four accumulators (a fixed summation order).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut rest = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        rest += x * y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + rest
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
        let mut count = vec![0usize; rows];
        for &(i, _, _) in &merged {
            count[i] += 1;
        }
        let is_dense: Vec<bool> = count.iter().map(|&c| cols >= 8 && 2 * c >= cols).collect();
        let dense_rows: Vec<usize> = (0..rows).filter(|&i| is_dense[i]).collect();
        let mut slot = vec![usize::MAX; rows];
        for (k, &i) in dense_rows.iter().enumerate() {
            slot[i] = k;
        }
        let mut dense_val = vec![0.0; dense_rows.len() * cols];
        let mut start = vec![0usize; rows + 1];
        let (mut col, mut val) = (Vec::new(), Vec::new());
        for &(i, j, v) in &merged {
            if is_dense[i] {
                dense_val[slot[i] * cols + j] = v;
            } else {
                start[i + 1] += 1;
                col.push(j);
                val.push(v);
            }
        }
        for i in 0..rows {
            start[i + 1] += start[i];
        }
        Ok(Self {
            rows,
            cols,
            start,
            col,
            val,
            dense_rows,
            dense_val,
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
        for (k, &i) in self.dense_rows.iter().enumerate() {
            for j in 0..self.cols {
                out[(i, j)] = self.dense_val[k * self.cols + j];
            }
        }
        out
    }

    /// `out[i] (+)= (M x)[i]`: sparse rows summed in stored (column) order, dense rows by
    /// [`dot`].
    #[inline]
    fn mul_into(&self, x: &[f64], out: &mut [f64], add: bool) {
        let (out, x) = (&mut out[..self.rows], &x[..self.cols]);
        for (i, o) in out.iter_mut().enumerate() {
            let (a, b) = (self.start[i], self.start[i + 1]);
            let mut s = 0.0;
            for (v, &j) in self.val[a..b].iter().zip(&self.col[a..b]) {
                s += v * x[j];
            }
            if add {
                *o += s;
            } else {
                *o = s;
            }
        }
        for (row, &i) in self
            .dense_val
            .chunks_exact(self.cols.max(1))
            .zip(&self.dense_rows)
        {
            out[i] += dot(row, x);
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
    plan: Option<Arc<FeedforwardPlan>>,
    xi: Vec<f64>,
    next: Vec<f64>,
    /// `y - q(i)` of a two-degree-of-freedom step.
    dy: Vec<f64>,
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
            plan: None,
            xi: vec![0.0; nk],
            next: vec![0.0; nk],
            dy: vec![0.0; p],
            k: 0,
        })
    }

    /// The two-degree-of-freedom controller of this feedback and `plan` (module docs).
    ///
    /// # Errors
    /// [`ServeError::Shape`] when the plan's widths are not `m` (inputs `u_ff`) and `p`
    /// (outputs `q`).
    pub fn with_plan(mut self, plan: FeedforwardPlan) -> Result<Self, ServeError> {
        let (m, p) = (self.m(), self.p());
        let (wu, wq) = (
            plan.u.first().map_or(0, Vec::len),
            plan.y.first().map_or(0, Vec::len),
        );
        if wu != m || wq != p || plan.u.len() != plan.y.len() {
            return Err(ServeError::Shape {
                matrix: "feedforward plan (u_ff width x q width)",
                rows: wu,
                cols: wq,
                expected: format!("{m} x {p} (the feedback's m inputs and p measurements)"),
            });
        }
        self.plan = Some(Arc::new(plan));
        Ok(self)
    }

    /// The feedforward plan of a two-degree-of-freedom controller.
    pub fn plan(&self) -> Option<&FeedforwardPlan> {
        self.plan.as_deref()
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
        let (y, ff) = match &self.plan {
            Some(plan) => {
                let i = plan.index(usize::try_from(self.k).unwrap_or(usize::MAX));
                for ((d, yj), qj) in self.dy.iter_mut().zip(y).zip(&plan.y[i]) {
                    *d = yj - qj;
                }
                (&self.dy[..], Some(&plan.u[i]))
            }
            None => (y, None),
        };
        mm.c.mul_into(&self.xi, u, false);
        mm.d.mul_into(y, u, true);
        mm.a.mul_into(&self.xi, &mut self.next, false);
        mm.b.mul_into(y, &mut self.next, true);
        if let Some(ff) = ff {
            for (ui, f) in u.iter_mut().zip(ff) {
                *ui += f;
            }
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The hybrid sparse/dense step equals a plain dense state-space step (nalgebra products) to
    /// rounding, for matrices with full, half-full, sparse and empty rows.
    #[test]
    fn hybrid_step_matches_dense_products() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (nk, p, m) = (37, 9, 3);
        let mut fill = |r: usize, c: usize| {
            Mat::from_fn(r, c, |i, _| {
                let keep = match i % 4 {
                    0 => true,
                    1 => rng.random::<f64>() < 0.55,
                    2 => rng.random::<f64>() < 0.1,
                    _ => false,
                };
                if keep {
                    rng.random::<f64>() * 0.4 - 0.2
                } else {
                    0.0
                }
            })
        };
        let (a, b, c, d) = (fill(nk, nk), fill(nk, p), fill(m, nk), fill(m, p));
        let mut k = ServedController::from_dense(&a, &b, &c, &d).unwrap();
        let (a2, b2, c2, d2) = k.dense();
        assert_eq!(
            (a2, b2, c2, d2),
            (a.clone(), b.clone(), c.clone(), d.clone())
        );
        let mut xi = nalgebra::DVector::zeros(nk);
        let mut u = vec![0.0; m];
        for _ in 0..50 {
            let y = nalgebra::DVector::from_fn(p, |_, _| rng.random::<f64>() - 0.5);
            k.advance(y.as_slice(), &mut u);
            let want = &c * &xi + &d * &y;
            xi = &a * &xi + &b * &y;
            for (got, w) in u.iter().zip(want.iter()) {
                assert!((got - w).abs() <= 1e-12 * (1.0 + w.abs()), "{got} vs {w}");
            }
            for (got, w) in k.state().xi.iter().zip(xi.iter()) {
                assert!((got - w).abs() <= 1e-12 * (1.0 + w.abs()), "{got} vs {w}");
            }
        }
    }
}
