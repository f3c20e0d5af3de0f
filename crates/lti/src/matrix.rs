//! Dense matrix type used throughout Sightline and small helpers around it.
//!
//! Matrices are `nalgebra::DMatrix<f64>`: the systems Sightline synthesises for are small
//! (tens of states), where a plain column-major dense matrix is the right tool. On disk and in
//! JSON, matrices are written as **arrays of rows** (`[[a11, a12], [a21, a22]]`), see [`rows`].

/// Dense column-major `f64` matrix.
pub type Mat = nalgebra::DMatrix<f64>;

/// Build a matrix from rows. Returns `None` when the rows are ragged.
pub fn from_rows(rows: &[Vec<f64>]) -> Option<Mat> {
    let nrows = rows.len();
    let ncols = rows.first().map_or(0, |r| r.len());
    if rows.iter().any(|r| r.len() != ncols) {
        return None;
    }
    Some(Mat::from_fn(nrows, ncols, |i, j| rows[i][j]))
}

/// The rows of a matrix, for serialisation.
pub fn to_rows(m: &Mat) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

/// Position `(row, col)` and value of the first non-finite entry, if any.
pub fn first_non_finite(m: &Mat) -> Option<(usize, usize, f64)> {
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            let v = m[(i, j)];
            if !v.is_finite() {
                return Some((i, j, v));
            }
        }
    }
    None
}

/// Largest absolute entry (0 for an empty matrix). NaN if any entry is NaN (`f64::max` would
/// silently drop it), `+inf` if an entry is infinite: a non-finite entry never disappears.
pub fn max_abs(m: &Mat) -> f64 {
    nan_max(m.iter().map(|v| v.abs()))
}

/// `max` of the values, propagating NaN (0 for an empty iterator): any NaN gives NaN.
///
/// `f64::max` returns the other operand when one is NaN, so a fold with it makes a NaN entry
/// disappear; every norm helper of Sightline folds with this instead.
pub fn nan_max(values: impl IntoIterator<Item = f64>) -> f64 {
    values.into_iter().fold(0.0_f64, |acc, v| {
        if acc.is_nan() || v.is_nan() {
            f64::NAN
        } else {
            acc.max(v)
        }
    })
}

/// `value > limit`, with NaN counting as exceeding: the test a verification must use (a plain
/// `value > limit` is `false` for NaN, so a NaN residual would pass).
pub fn exceeds(value: f64, limit: f64) -> bool {
    value.is_nan() || limit.is_nan() || value > limit
}

/// Two-argument `max` that propagates NaN.
pub fn max_nan(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

/// Block-diagonal matrix from blocks.
pub fn block_diag(blocks: &[&Mat]) -> Mat {
    let r: usize = blocks.iter().map(|b| b.nrows()).sum();
    let c: usize = blocks.iter().map(|b| b.ncols()).sum();
    let mut out = Mat::zeros(r, c);
    let (mut i0, mut j0) = (0, 0);
    for b in blocks {
        out.view_mut((i0, j0), (b.nrows(), b.ncols())).copy_from(b);
        i0 += b.nrows();
        j0 += b.ncols();
    }
    out
}

/// Serde adapter writing a [`Mat`] as an array of rows: use with `#[serde(with = "rows")]`.
pub mod rows {
    use super::{from_rows, to_rows, Mat};
    use serde::{de::Error, Deserialize, Deserializer, Serialize, Serializer};

    /// Serialise as `[[row 0], [row 1], ...]`.
    pub fn serialize<S: Serializer>(m: &Mat, s: S) -> Result<S::Ok, S::Error> {
        to_rows(m).serialize(s)
    }

    /// Deserialise from `[[row 0], [row 1], ...]`; ragged rows are an error.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Mat, D::Error> {
        let rows: Vec<Vec<f64>> = Vec::deserialize(d)?;
        from_rows(&rows)
            .ok_or_else(|| D::Error::custom("ragged matrix: all rows must have the same length"))
    }

    /// The same for a list of matrices (FIR taps).
    pub mod vec {
        use super::super::{from_rows, to_rows, Mat};
        use serde::{de::Error, Deserialize, Deserializer, Serialize, Serializer};

        /// Serialise a list of matrices, each as an array of rows.
        pub fn serialize<S: Serializer>(ms: &[Mat], s: S) -> Result<S::Ok, S::Error> {
            ms.iter().map(to_rows).collect::<Vec<_>>().serialize(s)
        }

        /// Deserialise a list of matrices, each from an array of rows.
        pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Mat>, D::Error> {
            let all: Vec<Vec<Vec<f64>>> = Vec::deserialize(d)?;
            all.iter()
                .map(|r| from_rows(r).ok_or_else(|| D::Error::custom("ragged matrix in list")))
                .collect()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression: `max_abs` used `f64::max`, which drops NaN (`0.max(NaN) = 0`).
    #[test]
    fn max_abs_propagates_non_finite_entries() {
        let mut m = Mat::from_row_slice(2, 2, &[1.0, -3.0, 2.0, 0.5]);
        assert_eq!(max_abs(&m), 3.0);
        for pos in [(0, 0), (1, 1), (0, 1)] {
            let mut x = m.clone();
            x[pos] = f64::NAN;
            assert!(max_abs(&x).is_nan(), "NaN at {pos:?} dropped");
        }
        m[(1, 0)] = f64::NEG_INFINITY;
        assert_eq!(max_abs(&m), f64::INFINITY);
        assert_eq!(max_abs(&Mat::zeros(0, 0)), 0.0);
        assert!(nan_max([1.0, f64::NAN, 2.0]).is_nan());
        assert!(max_nan(f64::NAN, 1.0).is_nan() && max_nan(1.0, f64::NAN).is_nan());
        assert!(exceeds(f64::NAN, 1.0) && exceeds(2.0, 1.0) && !exceeds(1.0, 1.0));
    }
}
