//! The oracle map: the true position read from the frame's pose, plus a seeded, smooth,
//! slope-bounded error. It exercises the whole dashboard pipeline on rendered frames before a
//! real map exists, with an error model whose true values are known.
//!
//! With `J` components, amplitude `A` and slope `S`, each output is
//!
//! ```text
//! e_i(p) = sum_j (A / J) sin(w_ij . p + phi_ij),   ||w_ij||_1 = S / A,
//! ```
//!
//! with directions and phases drawn from the seed. So `|e_i| <= A` and
//! `|e_i(p) - e_i(q)| <= sum_j (A/J) ||w_ij||_1 ||p - q||_inf = S ||p - q||_inf`: the error is
//! Lipschitz with constant `S` in the inf-norm (Lemma 3.1's slope), and the estimated slope
//! `S_hat` can only come out below `S` (a test checks it does, and comes close).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use sightline_scene::Frame;

use super::{DashboardContext, DashboardMap, MapBuild};
use crate::error::{invalid, SimError};
use crate::types::{Measurement, PerceptionMap, Position};

/// Settings of the oracle map (`[map.oracle]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OracleSettings {
    /// Largest error per axis `A` (state units) \[0.005, i.e. 0.2 m at 40 m per unit\].
    pub amplitude: f64,
    /// Slope bound `S` in the inf-norm \[0.1\].
    pub slope: f64,
    /// Sinusoidal components `J` per axis \[6\].
    pub components: usize,
}

impl Default for OracleSettings {
    fn default() -> Self {
        Self {
            amplitude: 0.005,
            slope: 0.1,
            components: 6,
        }
    }
}

impl OracleSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SimError> {
        if !(self.amplitude.is_finite() && self.amplitude >= 0.0) {
            return Err(invalid(
                "map.oracle.amplitude",
                self.amplitude,
                "a finite number >= 0 (state units)",
            ));
        }
        if !(self.slope.is_finite() && self.slope >= 0.0) {
            return Err(invalid(
                "map.oracle.slope",
                self.slope,
                "a finite number >= 0",
            ));
        }
        if !(1..=64).contains(&self.components) {
            return Err(invalid(
                "map.oracle.components",
                self.components,
                "an integer in 1..=64",
            ));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Wave {
    a: f64,
    w: [f64; 2],
    phase: f64,
}

/// The oracle map (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct OracleMap {
    metres_per_unit: f64,
    waves: [Vec<Wave>; 2],
}

impl OracleMap {
    /// The map for `settings`, with components drawn from `seed`; poses are converted to state
    /// units with `metres_per_unit`.
    pub fn new(
        settings: &OracleSettings,
        metres_per_unit: f64,
        seed: u64,
    ) -> Result<Self, SimError> {
        settings.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let j = settings.components;
        let waves = std::array::from_fn(|_| {
            (0..j)
                .map(|_| {
                    let theta: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                    let phase = rng.random_range(0.0..std::f64::consts::TAU);
                    let (s, c) = theta.sin_cos();
                    let l1 = s.abs() + c.abs();
                    let norm = if settings.amplitude > 0.0 {
                        settings.slope / settings.amplitude / l1
                    } else {
                        0.0
                    };
                    Wave {
                        a: settings.amplitude / j as f64,
                        w: [norm * c, norm * s],
                        phase,
                    }
                })
                .collect()
        });
        Ok(Self {
            metres_per_unit,
            waves,
        })
    }

    /// The error `e(p)` at a position (state units).
    pub fn error_at(&self, p: Position) -> [f64; 2] {
        std::array::from_fn(|i| {
            self.waves[i]
                .iter()
                .map(|w| w.a * (w.w[0] * p[0] + w.w[1] * p[1] + w.phase).sin())
                .sum()
        })
    }

    /// The position (state units) of a frame's pose.
    pub fn position_of(&self, frame: &Frame) -> Position {
        [
            frame.pose.x / self.metres_per_unit,
            frame.pose.y / self.metres_per_unit,
        ]
    }
}

impl PerceptionMap<Frame> for OracleMap {
    type Scratch = ();

    fn scratch(&self) {}

    fn perceive(&self, frame: &Frame, _: &mut ()) -> Result<Measurement, SimError> {
        let p = self.position_of(frame);
        let e = self.error_at(p);
        Ok(Measurement::Estimate([p[0] + e[0], p[1] + e[1]]))
    }
}

/// What building the oracle did (nothing is fitted).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OracleSummary {
    /// The settings.
    pub settings: OracleSettings,
    /// The seed of its components.
    pub seed: u64,
}

impl DashboardMap for OracleMap {
    type Summary = OracleSummary;

    fn build(ctx: &DashboardContext<'_>) -> Result<MapBuild<Self>, SimError> {
        let settings = &ctx.config.map.oracle;
        let seed = ctx.map_seed();
        let map = OracleMap::new(settings, ctx.config.plant.metres_per_unit, seed)?;
        Ok(MapBuild {
            map,
            summary: OracleSummary {
                settings: settings.clone(),
                seed,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The error stays within `A` and its inf-norm difference quotient within `S` on random pairs,
    /// and comes within 30 % of `S` somewhere (the bound is not vacuous).
    #[test]
    fn oracle_error_is_bounded_and_slope_bounded() {
        let s = OracleSettings {
            amplitude: 0.01,
            slope: 0.2,
            components: 6,
        };
        let m = OracleMap::new(&s, 40.0, 3).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut worst = 0.0f64;
        for _ in 0..20_000 {
            let p = [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)];
            let d = rng.random_range(1e-4..0.05);
            let q = [
                p[0] + rng.random_range(-d..=d),
                p[1] + rng.random_range(-d..=d),
            ];
            let (ep, eq) = (m.error_at(p), m.error_at(q));
            assert!(ep[0].abs() <= 0.01 + 1e-15 && ep[1].abs() <= 0.01 + 1e-15);
            let dist = (p[0] - q[0]).abs().max((p[1] - q[1]).abs());
            if dist > 0.0 {
                let ratio = (ep[0] - eq[0]).abs().max((ep[1] - eq[1]).abs()) / dist;
                assert!(ratio <= 0.2 * (1.0 + 1e-9), "ratio {ratio}");
                worst = worst.max(ratio);
            }
        }
        assert!(worst > 0.2 * 0.7, "largest difference quotient {worst}");
        // Zero amplitude: an exact oracle.
        let exact = OracleMap::new(
            &OracleSettings {
                amplitude: 0.0,
                ..s
            },
            40.0,
            3,
        )
        .unwrap();
        assert_eq!(exact.error_at([0.3, -0.7]), [0.0, 0.0]);
    }
}
