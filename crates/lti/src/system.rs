//! The validated plant `(A, B, C, H)`.

use crate::error::LtiError;
use crate::matrix::{first_non_finite, Mat};
use serde::{Deserialize, Serialize};

/// Discrete-time plant `x+ = A x + B u + H w`, `y = C x + e`.
///
/// Constructed only through [`StateSpace::new`], which checks shapes and finiteness, so every
/// value of this type is consistent: `A` is `n x n`, `B` is `n x m`, `C` is `p x n`, `H` is
/// `n x n_w`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateSpace {
    #[serde(with = "crate::matrix::rows")]
    a: Mat,
    #[serde(with = "crate::matrix::rows")]
    b: Mat,
    #[serde(with = "crate::matrix::rows")]
    c: Mat,
    #[serde(with = "crate::matrix::rows")]
    h: Mat,
}

/// Check that `m` has the shape `(rows, cols)` and only finite entries.
pub fn check_matrix(
    what: &str,
    m: &Mat,
    rows: usize,
    cols: usize,
    expected: &str,
) -> Result<(), LtiError> {
    if m.nrows() != rows || m.ncols() != cols {
        return Err(LtiError::DimensionMismatch {
            what: what.to_string(),
            expected: expected.to_string(),
            got_rows: m.nrows(),
            got_cols: m.ncols(),
        });
    }
    check_finite(what, m)
}

/// Check that every entry of `m` is finite.
pub fn check_finite(what: &str, m: &Mat) -> Result<(), LtiError> {
    if let Some((row, col, value)) = first_non_finite(m) {
        return Err(LtiError::NonFinite {
            what: what.to_string(),
            row,
            col,
            value,
        });
    }
    Ok(())
}

impl StateSpace {
    /// Validate and build a plant. `h = None` means `H = I` (then `n_w = n`).
    pub fn new(a: Mat, b: Mat, c: Mat, h: Option<Mat>) -> Result<Self, LtiError> {
        let n = a.nrows();
        if n == 0 || a.ncols() != n {
            return Err(LtiError::DimensionMismatch {
                what: "A".into(),
                expected: "square and non-empty (n x n)".into(),
                got_rows: a.nrows(),
                got_cols: a.ncols(),
            });
        }
        check_finite("A", &a)?;
        if b.ncols() == 0 {
            return Err(LtiError::DimensionMismatch {
                what: "B".into(),
                expected: format!("{n} x m with m >= 1"),
                got_rows: b.nrows(),
                got_cols: b.ncols(),
            });
        }
        check_matrix("B", &b, n, b.ncols(), &format!("{n} x m (n rows, like A)"))?;
        if c.nrows() == 0 {
            return Err(LtiError::DimensionMismatch {
                what: "C".into(),
                expected: format!("p x {n} with p >= 1"),
                got_rows: c.nrows(),
                got_cols: c.ncols(),
            });
        }
        check_matrix(
            "C",
            &c,
            c.nrows(),
            n,
            &format!("p x {n} (n columns, like A)"),
        )?;
        let h = h.unwrap_or_else(|| Mat::identity(n, n));
        if h.ncols() == 0 {
            return Err(LtiError::DimensionMismatch {
                what: "H".into(),
                expected: format!("{n} x n_w with n_w >= 1"),
                got_rows: h.nrows(),
                got_cols: h.ncols(),
            });
        }
        check_matrix(
            "H",
            &h,
            n,
            h.ncols(),
            &format!("{n} x n_w (n rows, like A)"),
        )?;
        Ok(Self { a, b, c, h })
    }

    /// State matrix `A` (`n x n`).
    pub fn a(&self) -> &Mat {
        &self.a
    }
    /// Input matrix `B` (`n x m`).
    pub fn b(&self) -> &Mat {
        &self.b
    }
    /// Output matrix `C` (`p x n`).
    pub fn c(&self) -> &Mat {
        &self.c
    }
    /// Disturbance matrix `H` (`n x n_w`).
    pub fn h(&self) -> &Mat {
        &self.h
    }
    /// State dimension `n`.
    pub fn n(&self) -> usize {
        self.a.nrows()
    }
    /// Input dimension `m`.
    pub fn m(&self) -> usize {
        self.b.ncols()
    }
    /// Output dimension `p` (also the dimension of the perception error `e`).
    pub fn p(&self) -> usize {
        self.c.nrows()
    }
    /// Disturbance dimension `n_w`.
    pub fn nw(&self) -> usize {
        self.h.ncols()
    }

    /// One step of the plant: `A x + B u + H w`.
    pub fn step(&self, x: &[f64], u: &[f64], w: &[f64], x_next: &mut [f64]) {
        let (n, m, nw) = (self.n(), self.m(), self.nw());
        debug_assert_eq!(x.len(), n);
        debug_assert_eq!(u.len(), m);
        debug_assert_eq!(w.len(), nw);
        for (i, xi) in x_next.iter_mut().enumerate().take(n) {
            let mut s = 0.0;
            for (j, xj) in x.iter().enumerate().take(n) {
                s += self.a[(i, j)] * xj;
            }
            for (j, uj) in u.iter().enumerate().take(m) {
                s += self.b[(i, j)] * uj;
            }
            for (j, wj) in w.iter().enumerate().take(nw) {
                s += self.h[(i, j)] * wj;
            }
            *xi = s;
        }
    }

    /// Output without error: `C x`.
    pub fn output(&self, x: &[f64], y: &mut [f64]) {
        for (i, yi) in y.iter_mut().enumerate() {
            *yi = (0..self.n()).map(|j| self.c[(i, j)] * x[j]).sum();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_shapes_and_nan() {
        let a = Mat::identity(2, 2);
        let b = Mat::zeros(2, 1);
        let c = Mat::zeros(1, 2);
        assert!(StateSpace::new(a.clone(), b.clone(), c.clone(), None).is_ok());
        let e = StateSpace::new(Mat::zeros(2, 3), b.clone(), c.clone(), None).unwrap_err();
        assert!(matches!(e, LtiError::DimensionMismatch { ref what, .. } if what == "A"));
        let e = StateSpace::new(a.clone(), Mat::zeros(3, 1), c.clone(), None).unwrap_err();
        assert!(matches!(e, LtiError::DimensionMismatch { ref what, .. } if what == "B"));
        let e = StateSpace::new(a.clone(), b.clone(), Mat::zeros(1, 3), None).unwrap_err();
        assert!(matches!(e, LtiError::DimensionMismatch { ref what, .. } if what == "C"));
        let e =
            StateSpace::new(a.clone(), b.clone(), c.clone(), Some(Mat::zeros(3, 1))).unwrap_err();
        assert!(matches!(e, LtiError::DimensionMismatch { ref what, .. } if what == "H"));
        let mut an = a.clone();
        an[(1, 0)] = f64::NAN;
        let e = StateSpace::new(an, b, c, None).unwrap_err();
        assert!(matches!(e, LtiError::NonFinite { row: 1, col: 0, .. }));
    }
}
