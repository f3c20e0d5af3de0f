//! Dense products on `faer` shared by the fits, reduced in a fixed order.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;

/// Rows per block of [`cross_product`]: fixed, so the reduction order (and hence every bit of the
/// result) does not depend on the number of threads.
pub(crate) const ROW_BLOCK: usize = 2048;

/// `A^T B` for `A` (`n x p`) and `B` (`n x q`): blocks of [`ROW_BLOCK`] rows are multiplied in
/// parallel (each by faer's sequential GEMM) and the partial products are summed in block order.
pub(crate) fn cross_product(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    assert_eq!(a.nrows(), b.nrows());
    let n = a.nrows();
    let (p, q) = (a.ncols(), b.ncols());
    let blocks = n.div_ceil(ROW_BLOCK);
    let partials: Vec<Mat<f64>> = (0..blocks)
        .into_par_iter()
        .map(|k| {
            let r0 = k * ROW_BLOCK;
            let rows = ROW_BLOCK.min(n - r0);
            let mut out = Mat::<f64>::zeros(p, q);
            matmul(
                out.as_mut(),
                Accum::Replace,
                a.subrows(r0, rows).transpose(),
                b.subrows(r0, rows),
                1.0,
                Par::Seq,
            );
            out
        })
        .collect();
    let mut total = Mat::<f64>::zeros(p, q);
    for part in &partials {
        total += part;
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cross_product_matches_a_naive_sum() {
        let n = 2 * ROW_BLOCK + 17;
        let a = Mat::<f64>::from_fn(n, 3, |i, j| ((i * 7 + j * 3) % 11) as f64 - 5.0);
        let b = Mat::<f64>::from_fn(n, 2, |i, j| ((i * 5 + j) % 13) as f64 * 0.5);
        let c = cross_product(a.as_ref(), b.as_ref());
        for i in 0..3 {
            for j in 0..2 {
                let naive: f64 = (0..n).map(|k| a[(k, i)] * b[(k, j)]).sum();
                assert!((c[(i, j)] - naive).abs() <= 1e-9 * naive.abs().max(1.0));
            }
        }
    }
}
