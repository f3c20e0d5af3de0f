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

/// Largest absolute entry (0 for an empty matrix).
pub fn max_abs(m: &Mat) -> f64 {
    m.iter().fold(0.0_f64, |acc, v| acc.max(v.abs()))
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
