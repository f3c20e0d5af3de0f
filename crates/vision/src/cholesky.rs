//! Blocked Cholesky factorisation `A = L L^T` for the ridge systems.
//!
//! nalgebra's `Cholesky` is unblocked (about 3 GFLOP/s here); the ridge Gram matrices are
//! `N x N` with `N` in the thousands and are factorised once per grid point, so this right-looking
//! blocked variant does the bulk of the work (the trailing update `A22 -= L21 L21^T`, `N^3 / 3`
//! flops) in nalgebra's `gemm`, which calls the `matrixmultiply` kernels.
//!
//! For each block column `k` of width `nb`:
//! `L11 = chol(A11)`, `L21 = A21 L11^{-T}`, `A22 <- A22 - L21 L21^T` (lower triangle only,
//! by block columns).

use nalgebra::DMatrix;

/// Block width.
const NB: usize = 64;

/// Overwrites the lower triangle of the symmetric matrix `a` (only the lower triangle is read)
/// with its Cholesky factor `L`. The strict upper triangle is left holding scratch values.
/// Returns `Err(j)` if the `j`-th pivot is not positive (the matrix is not numerically positive
/// definite) or not finite.
pub(crate) fn cholesky_lower_in_place(a: &mut DMatrix<f64>) -> Result<(), usize> {
    let n = a.nrows();
    debug_assert_eq!(n, a.ncols());
    let mut k = 0;
    while k < n {
        let kb = NB.min(n - k);
        let r0 = k + kb;
        {
            let data = a.as_mut_slice();
            // 1. Unblocked factorisation of the diagonal block (already updated).
            for j in k..r0 {
                let mut d = data[j + j * n];
                for l in k..j {
                    let v = data[j + l * n];
                    d -= v * v;
                }
                if !(d > 0.0 && d.is_finite()) {
                    return Err(j);
                }
                let d = d.sqrt();
                data[j + j * n] = d;
                for i in j + 1..r0 {
                    let mut s = data[i + j * n];
                    for l in k..j {
                        s -= data[i + l * n] * data[j + l * n];
                    }
                    data[i + j * n] = s / d;
                }
            }
            // 2. Panel solve L21 L11^T = A21, column by column (contiguous in column-major).
            if r0 < n {
                for j in k..r0 {
                    let (left, right) = data.split_at_mut(j * n);
                    let col_j = &mut right[r0..n];
                    for l in k..j {
                        let ljl = left[j + l * n];
                        let col_l = &left[l * n + r0..l * n + n];
                        for (x, &y) in col_j.iter_mut().zip(col_l) {
                            *x -= y * ljl;
                        }
                    }
                    let inv = 1.0 / right[j];
                    for x in right[r0..n].iter_mut() {
                        *x *= inv;
                    }
                }
            }
        }
        if r0 >= n {
            break;
        }
        // 3. Trailing update of the lower triangle, block column by block column.
        let m = n - r0;
        let panel = a.view((r0, k), (m, kb)).clone_owned();
        let panel_t = panel.transpose();
        let mut j0 = 0;
        while j0 < m {
            let jw = NB.min(m - j0);
            let mut target = a.view_mut((r0 + j0, r0 + j0), (m - j0, jw));
            target.gemm(-1.0, &panel.rows(j0, m - j0), &panel_t.columns(j0, jw), 1.0);
            j0 += jw;
        }
        k = r0;
    }
    Ok(())
}

/// Solves `L L^T X = B` in place (`B` is `n x r`), with `L` the lower triangle of `l` as left by
/// [`cholesky_lower_in_place`].
pub(crate) fn cholesky_solve_in_place(l: &DMatrix<f64>, b: &mut DMatrix<f64>) {
    let n = l.nrows();
    let ld = l.as_slice();
    for mut col in b.column_iter_mut() {
        let x = col.as_mut_slice();
        // Forward: L y = b.
        for j in 0..n {
            let yj = x[j] / ld[j + j * n];
            x[j] = yj;
            for (xi, &lij) in x[j + 1..].iter_mut().zip(&ld[j * n + j + 1..(j + 1) * n]) {
                *xi -= lij * yj;
            }
        }
        // Backward: L^T x = y.
        for j in (0..n).rev() {
            let s: f64 = x[j + 1..]
                .iter()
                .zip(&ld[j * n + j + 1..(j + 1) * n])
                .map(|(a, b)| a * b)
                .sum();
            x[j] = (x[j] - s) / ld[j + j * n];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn spd(n: usize, seed: u64) -> DMatrix<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let m = DMatrix::from_fn(n, n + 3, |_, _| rng.random_range(-1.0..1.0));
        let mut a = &m * m.transpose();
        for i in 0..n {
            a[(i, i)] += 0.1;
        }
        a
    }

    #[test]
    fn matches_nalgebra_cholesky_across_block_boundaries() {
        for (idx, &n) in [1usize, 5, 63, 64, 65, 129, 200].iter().enumerate() {
            let a = spd(n, idx as u64);
            let reference = a.clone().cholesky().expect("spd").l();
            let mut mine = a.clone();
            cholesky_lower_in_place(&mut mine).unwrap();
            let scale = a.diagonal().max().sqrt();
            for j in 0..n {
                for i in j..n {
                    // Both are backward stable; the factors agree to about
                    // n * eps * cond(A)^(1/2) * |L|; cond <= ~1e5 here (the 0.1 shift),
                    // so 1e-9 relative to the largest entry is ample.
                    let d = (mine[(i, j)] - reference[(i, j)]).abs();
                    assert!(d <= 1e-9 * scale, "n={n} ({i},{j}) {d}");
                }
            }
            // Solve against an independent LU solve.
            let mut rng = ChaCha8Rng::seed_from_u64(99);
            let b = DMatrix::from_fn(n, 2, |_, _| rng.random_range(-1.0..1.0));
            let want = a.clone().lu().solve(&b).unwrap();
            let mut x = b.clone();
            cholesky_solve_in_place(&mine, &mut x);
            let err = (&x - &want).abs().max();
            // cond(A) <= ~1e5 for these shifted Gram matrices: errors ~ cond * eps * |x|.
            assert!(
                err <= 1e-8 * want.abs().max().max(1.0),
                "n={n} solve err {err}"
            );
        }
    }

    #[test]
    fn detects_indefinite_matrices() {
        let mut a = spd(100, 7);
        a[(80, 80)] = -5.0;
        assert!(cholesky_lower_in_place(&mut a).is_err());
        let mut z = DMatrix::<f64>::zeros(3, 3);
        assert_eq!(cholesky_lower_in_place(&mut z), Err(0));
        let mut nan = spd(4, 1);
        nan[(2, 2)] = f64::NAN;
        assert!(cholesky_lower_in_place(&mut nan).is_err());
    }
}
