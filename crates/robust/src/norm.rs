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
    /// `||v||` in this norm.
    pub fn of(self, v: &[f64]) -> f64 {
        match self {
            Norm::Inf => v.iter().fold(0.0, |m, a| m.max(a.abs())),
            Norm::Two => v.iter().map(|a| a * a).sum::<f64>().sqrt(),
            Norm::One => v.iter().map(|a| a.abs()).sum(),
        }
    }

    /// `||a - b||` in this norm (`a` and `b` of equal length; extra entries of the longer one are
    /// ignored).
    pub fn dist(self, a: &[f64], b: &[f64]) -> f64 {
        let d = a.iter().zip(b).map(|(x, y)| x - y);
        match self {
            Norm::Inf => d.fold(0.0, |m, v| m.max(v.abs())),
            Norm::Two => d.map(|v| v * v).sum::<f64>().sqrt(),
            Norm::One => d.map(f64::abs).sum(),
        }
    }
}
