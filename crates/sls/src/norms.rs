//! Norms of FIR operators given by their taps.
//!
//! For an FIR operator `F` with taps `F(t) ∈ R^{r x c}` (`t = 0..=T`, the coefficient of `z^-t`):
//!
//! * [`l1`] — the induced `l_inf -> l_inf` norm, `max_i sum_t sum_j |F(t)_ij|`: the largest row sum
//!   of absolute values with all taps laid side by side (the paper's `||F||_{L1}`);
//! * [`peak_tap_inf`] — `max_t ||F(t)||_{inf->inf}`, the largest per-tap induced norm. It is a
//!   different (smaller) quantity than [`l1`]; it is offered for diagnostics only;
//! * [`h2`] / [`h2_squared`] — `sqrt(sum_t ||F(t)||_F^2)` and its square.
//!
//! Empty tap lists have norm zero. All taps must have the same shape. A NaN entry makes every
//! norm NaN and an infinite one makes it infinite: a non-finite value never disappears (the
//! maxima fold with [`sightline_lti::matrix::nan_max`], not `f64::max`, which drops NaN).

use sightline_lti::matrix::nan_max;
use sightline_lti::Mat;

/// `max_i sum_t sum_j |F(t)_ij|` (induced `l_inf -> l_inf` norm of the FIR operator).
pub fn l1(taps: &[Mat]) -> f64 {
    let Some(first) = taps.first() else {
        return 0.0;
    };
    let mut rows = vec![0.0_f64; first.nrows()];
    for f in taps {
        for j in 0..f.ncols() {
            for (i, acc) in rows.iter_mut().enumerate() {
                *acc += f[(i, j)].abs();
            }
        }
    }
    nan_max(rows)
}

/// Row sums `sum_t sum_j |F(t)_ij|` for each row `i` (the quantities [`l1`] maximises over).
pub fn l1_row_sums(taps: &[Mat]) -> Vec<f64> {
    let Some(first) = taps.first() else {
        return Vec::new();
    };
    let mut rows = vec![0.0_f64; first.nrows()];
    for f in taps {
        for j in 0..f.ncols() {
            for (i, acc) in rows.iter_mut().enumerate() {
                *acc += f[(i, j)].abs();
            }
        }
    }
    rows
}

/// `max_t ||F(t)||_{inf->inf}` — the largest per-tap maximum absolute row sum. Not the L1 norm.
pub fn peak_tap_inf(taps: &[Mat]) -> f64 {
    nan_max(taps.iter().map(|f| {
        nan_max((0..f.nrows()).map(|i| (0..f.ncols()).map(|j| f[(i, j)].abs()).sum::<f64>()))
    }))
}

/// `sum_t ||F(t)||_F^2`, the squared H2 norm.
pub fn h2_squared(taps: &[Mat]) -> f64 {
    taps.iter()
        .map(|f| f.iter().map(|v| v * v).sum::<f64>())
        .sum()
}

/// `sqrt(sum_t ||F(t)||_F^2)`, the H2 norm.
pub fn h2(taps: &[Mat]) -> f64 {
    h2_squared(taps).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(rows: &[&[f64]]) -> Mat {
        Mat::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
    }

    #[test]
    fn hand_checked_values() {
        // F(0) = [1 -2; 0 3], F(1) = [-1 0; 4 0.5]
        // row sums: row 0: 1 + 2 + 1 + 0 = 4; row 1: 0 + 3 + 4 + 0.5 = 7.5  => l1 = 7.5
        // per-tap inf norms: tap 0: max(3, 3) = 3; tap 1: max(1, 4.5) = 4.5 => peak = 4.5
        // Frobenius^2: 1 + 4 + 0 + 9 + 1 + 0 + 16 + 0.25 = 31.25
        let taps = vec![
            m(&[&[1.0, -2.0], &[0.0, 3.0]]),
            m(&[&[-1.0, 0.0], &[4.0, 0.5]]),
        ];
        assert_eq!(l1(&taps), 7.5);
        assert_eq!(l1_row_sums(&taps), vec![4.0, 7.5]);
        assert_eq!(peak_tap_inf(&taps), 4.5);
        assert_eq!(h2_squared(&taps), 31.25);
        assert!((h2(&taps) - 31.25_f64.sqrt()).abs() < 1e-15);
        assert_eq!(l1(&[]), 0.0);
    }

    /// Regression: `l1` and `peak_tap_inf` folded with `f64::max`, so a NaN row sum vanished.
    #[test]
    fn non_finite_entries_propagate_to_every_norm() {
        let taps = vec![
            m(&[&[1.0, -2.0], &[0.0, 3.0]]),
            m(&[&[-1.0, 0.0], &[4.0, 0.5]]),
        ];
        for (t, i, j) in [(0, 0, 0), (1, 0, 1), (1, 1, 1)] {
            let mut x = taps.clone();
            x[t][(i, j)] = f64::NAN;
            assert!(l1(&x).is_nan(), "l1 dropped NaN at {t},{i},{j}");
            assert!(peak_tap_inf(&x).is_nan());
            assert!(h2(&x).is_nan());
            assert!(l1_row_sums(&x)[i].is_nan());
            x[t][(i, j)] = f64::INFINITY;
            assert_eq!(l1(&x), f64::INFINITY);
            assert_eq!(peak_tap_inf(&x), f64::INFINITY);
        }
    }

    #[test]
    fn l1_of_geometric_scalar_response_matches_closed_form() {
        // F(t) = a^t, |a| < 1: l1 = sum |a|^t = (1 - |a|^{T+1}) / (1 - |a|), h2^2 = (1 - a^{2(T+1)})/(1 - a^2).
        let a: f64 = -0.7;
        let t_max = 60;
        let taps: Vec<Mat> = (0..=t_max)
            .map(|t| Mat::from_element(1, 1, a.powi(t)))
            .collect();
        let l1_exact = (1.0 - a.abs().powi(t_max + 1)) / (1.0 - a.abs());
        let h2_exact = (1.0 - a.powi(2 * (t_max + 1))) / (1.0 - a * a);
        // Summation error of ~60 terms of size <= 1: a few ulps each.
        assert!((l1(&taps) - l1_exact).abs() < 1e-13);
        assert!((h2_squared(&taps) - h2_exact).abs() < 1e-13);
        assert_eq!(peak_tap_inf(&taps), 1.0);
    }
}
