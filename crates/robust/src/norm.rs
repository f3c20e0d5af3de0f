//! Vector norms used for state distances and error magnitudes.

use serde::{Deserialize, Serialize};

/// The vector norm used throughout the error model, for both state distances `||x - x_d||` and
/// error magnitudes `||e||`. The paper works with the infinity norm.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Norm {
    /// `||v||_inf = max_i |v_i|` (Chebyshev distance); the paper's choice. Balls are cubes.
    #[default]
    Inf,
    /// `||v||_2 = sqrt(sum_i v_i^2)` (Euclidean distance).
    Two,
    /// `||v||_1 = sum_i |v_i|` (Manhattan distance).
    One,
}

impl Norm {
    /// `||v||` in this norm. A NaN entry gives NaN and an infinite one `+inf` in every norm
    /// (the infinity norm does not drop NaN as a fold with `f64::max` would).
    pub fn of(self, v: &[f64]) -> f64 {
        match self {
            Norm::Inf => sightline_lti::matrix::nan_max(v.iter().map(|a| a.abs())),
            Norm::Two => v.iter().map(|a| a * a).sum::<f64>().sqrt(),
            Norm::One => v.iter().map(|a| a.abs()).sum(),
        }
    }

    /// `||a - b||` in this norm (NaN-propagating like [`Norm::of`]; `a` and `b` of equal length; extra entries of the longer one are
    /// ignored).
    pub fn dist(self, a: &[f64], b: &[f64]) -> f64 {
        let d = a.iter().zip(b).map(|(x, y)| x - y);
        match self {
            Norm::Inf => sightline_lti::matrix::nan_max(d.map(f64::abs)),
            Norm::Two => d.map(|v| v * v).sum::<f64>().sqrt(),
            Norm::One => d.map(f64::abs).sum(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Norm;

    /// Regression: the infinity norm folded with `f64::max`, so `||[NaN, 1]||_inf` was 1.
    #[test]
    fn non_finite_entries_propagate() {
        for norm in [Norm::Inf, Norm::Two, Norm::One] {
            assert!(norm.of(&[f64::NAN, 1.0]).is_nan(), "{norm:?}");
            assert!(norm.of(&[1.0, f64::NAN]).is_nan(), "{norm:?}");
            assert!(
                norm.dist(&[0.0, f64::NAN], &[1.0, 0.0]).is_nan(),
                "{norm:?}"
            );
            assert_eq!(
                norm.of(&[f64::NEG_INFINITY, 1.0]),
                f64::INFINITY,
                "{norm:?}"
            );
        }
        assert_eq!(Norm::Inf.of(&[-3.0, 2.0]), 3.0);
        assert_eq!(Norm::Inf.of(&[]), 0.0);
    }
}
