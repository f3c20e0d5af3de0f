//! A piecewise-linear readout over angular sectors: one ridge readout per sector of a loop, the
//! sector chosen from the image features alone (a documented extension of the paper's single
//! linear map; off unless asked for).
//!
//! Two of the outputs, `(y_a, y_b)`, are a position in the plane; the loop is parametrised by the
//! angle about a centre `c`, as the fraction of a turn
//!
//! ```text
//! u(y) = atan2(y_b - c_2, y_a - c_1) / (2 pi)  mod 1.
//! ```
//!
//! With `S` sectors, sector `j` is centred at `u_j = j / S` and its readout `y = b_j + A_j f` is
//! fitted (ridge, `lambda` per output on validation, [`crate::fit_readout`]) on the training
//! frames whose **true** `u` lies within `window` sector widths of `u_j` (circularly). At
//! inference the gate is a first estimate `y^0` (the global readout, fitted on every frame); with
//! `s = S u(y^k)`, `j = floor(s)` and `t = s - j`,
//!
//! ```text
//! y^{k+1} = (1 - t) (b_j + A_j f) + t (b_{j+1} + A_{j+1} f)      (indices mod S),
//! ```
//!
//! repeated `refinements` times (the gate is re-evaluated at the refined estimate). If the
//! refined position is more than `trust` sector widths (`2 pi |y^0 - c| / S`, Euclidean: along
//! or across the loop) from the gate's, the map answers the
//! gate's estimate instead (far from the training data a local readout can extrapolate wildly,
//! tens of metres; the global one degrades more gently). The blend
//! makes the output a continuous function of the features wherever the gate is; the true pose
//! is never used at inference. Both sectors of a blend were trained on the frame's true `u` as
//! long as the gate is off by at most `window - 1` sector widths.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{check_finite_f64, check_len, ConvFeatError};
use crate::readout::{fit_readout, FeatureRows, LinearReadout, ReadoutFit, ReadoutSettings};

/// Settings of [`fit_sector_readout`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SectorSettings {
    /// Number of sectors `S`; `0` turns the piecewise readout off (the paper's single linear
    /// map) \[0\].
    pub count: usize,
    /// Half-width of each sector's training window, in sector widths \[1.5\].
    pub window: f64,
    /// Gate refinements at inference \[2\].
    pub refinements: usize,
    /// How far (sector widths at the gate's radius) the refined position may move from the
    /// gate's before the refinement is distrusted and the gate's estimate answered \[1\].
    pub trust: f64,
    /// The `lambda` grid of the sectors' ridge fits \[`1e-4 .. 1e0`, one per decade\].
    pub lambdas: Vec<f64>,
}

impl Default for SectorSettings {
    fn default() -> Self {
        Self {
            count: 0,
            window: 1.5,
            refinements: 2,
            trust: 1.0,
            lambdas: (0..5).map(|k| 10f64.powi(k - 4)).collect(),
        }
    }
}

impl SectorSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConvFeatError> {
        if self.count == 1 || self.count > 4096 {
            return Err(ConvFeatError::OutOfRange {
                what: "sectors.count",
                value: self.count.to_string(),
                expected: "0 (off) or an integer in 2..=4096".into(),
            });
        }
        if !(self.window.is_finite() && (0.5..=64.0).contains(&self.window)) {
            return Err(ConvFeatError::OutOfRange {
                what: "sectors.window",
                value: self.window.to_string(),
                expected: "a number in [0.5, 64] (sector widths)".into(),
            });
        }
        if !(self.trust.is_finite() && self.trust >= 0.0) {
            return Err(ConvFeatError::OutOfRange {
                what: "sectors.trust",
                value: self.trust.to_string(),
                expected: "a finite number >= 0 (sector widths)".into(),
            });
        }
        if !(1..=16).contains(&self.refinements) {
            return Err(ConvFeatError::OutOfRange {
                what: "sectors.refinements",
                value: self.refinements.to_string(),
                expected: "an integer in 1..=16".into(),
            });
        }
        ReadoutSettings {
            lambdas: self.lambdas.clone(),
        }
        .validate()
        .map_err(|_| ConvFeatError::OutOfRange {
            what: "sectors.lambdas",
            value: format!("{:?}", self.lambdas),
            expected: "a non-empty list of finite numbers > 0".into(),
        })
    }
}

/// Where the position is among the outputs and the loop's centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SectorGeometry {
    /// Indices `(a, b)` of the position's outputs.
    pub outputs: [usize; 2],
    /// The centre `c` of the loop, in the outputs' units.
    pub centre: [f64; 2],
}

impl SectorGeometry {
    /// `u(y)` in `[0, 1)` (module docs).
    #[inline]
    pub fn turn_fraction(&self, y: &[f64]) -> f64 {
        let a = y[self.outputs[1]] - self.centre[1];
        let b = y[self.outputs[0]] - self.centre[0];
        let u = a.atan2(b) / std::f64::consts::TAU;
        let u = u.rem_euclid(1.0);
        // rem_euclid can round up to exactly 1.
        if u >= 1.0 {
            0.0
        } else {
            u
        }
    }
}

/// The fitted piecewise-linear readout (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SectorData", into = "SectorData")]
pub struct SectorReadout {
    data: SectorData,
}

/// The defining data of a [`SectorReadout`] (what is saved).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SectorData {
    /// Position outputs and loop centre.
    pub geometry: SectorGeometry,
    /// Training window half-width (sector widths; for the record).
    pub window: f64,
    /// Gate refinements.
    pub refinements: usize,
    /// Largest move of the refined phase from the gate's that is trusted (sector widths).
    pub trust: f64,
    /// One readout per sector, sector `j` centred at `u = j / S`.
    pub sectors: Vec<LinearReadout>,
}

impl TryFrom<SectorData> for SectorReadout {
    type Error = ConvFeatError;
    fn try_from(d: SectorData) -> Result<Self, ConvFeatError> {
        if d.sectors.len() < 2 {
            return Err(ConvFeatError::OutOfRange {
                what: "sector readouts",
                value: d.sectors.len().to_string(),
                expected: "at least 2".into(),
            });
        }
        let (m, q) = (d.sectors[0].input_dim(), d.sectors[0].output_dim());
        for s in &d.sectors {
            check_len("sector readout input dimension", m, s.input_dim())?;
            check_len("sector readout output dimension", q, s.output_dim())?;
        }
        if d.geometry.outputs.iter().any(|&i| i >= q)
            || d.geometry.outputs[0] == d.geometry.outputs[1]
        {
            return Err(ConvFeatError::OutOfRange {
                what: "sector geometry outputs",
                value: format!("{:?}", d.geometry.outputs),
                expected: format!("two distinct output indices below {q}"),
            });
        }
        check_finite_f64("sector centre", &d.geometry.centre)?;
        check_finite_f64("sector trust", &[d.trust])?;
        if !(1..=16).contains(&d.refinements) {
            return Err(ConvFeatError::OutOfRange {
                what: "sector refinements",
                value: d.refinements.to_string(),
                expected: "an integer in 1..=16".into(),
            });
        }
        Ok(Self { data: d })
    }
}

impl From<SectorReadout> for SectorData {
    fn from(s: SectorReadout) -> Self {
        s.data
    }
}

impl SectorReadout {
    /// The defining data.
    pub fn data(&self) -> &SectorData {
        &self.data
    }

    /// Number of sectors `S`.
    pub fn count(&self) -> usize {
        self.data.sectors.len()
    }

    /// Feature dimension.
    pub fn input_dim(&self) -> usize {
        self.data.sectors[0].input_dim()
    }

    /// Output dimension.
    pub fn output_dim(&self) -> usize {
        self.data.sectors[0].output_dim()
    }

    /// The blend of the two sectors around `u(y)` into `out` (module docs); `tmp` has `q`
    /// entries.
    fn blend(&self, features: &[f32], y: &[f64], out: &mut [f64], tmp: &mut [f64]) {
        let n = self.count();
        let s = self.data.geometry.turn_fraction(y) * n as f64;
        let j = (s.floor() as usize).min(n - 1);
        let t = (s - j as f64).clamp(0.0, 1.0);
        self.data.sectors[j].apply(features, out);
        self.data.sectors[(j + 1) % n].apply(features, tmp);
        for (o, b) in out.iter_mut().zip(tmp.iter()) {
            *o = (1.0 - t) * *o + t * b;
        }
    }

    /// Refines the gate estimate `y` (the global readout's output, `q` entries) in place;
    /// `tmp` holds `3 q` entries. When the refined position is more than `trust` sector widths
    /// from the gate's, the refinement is not trusted and `y` is left as the gate's (module
    /// docs).
    pub fn refine(&self, features: &[f32], y: &mut [f64], tmp: &mut [f64]) {
        let q = self.output_dim();
        let (cur, rest) = tmp.split_at_mut(q);
        let (other, gate) = rest.split_at_mut(q);
        gate[..q].copy_from_slice(y);
        for _ in 0..self.data.refinements {
            self.blend(features, y, cur, &mut other[..q]);
            y.copy_from_slice(cur);
        }
        // How far the refinement moved the position, in sector widths at the gate's radius
        // (`2 pi rho / S`), along the loop or across it.
        let [a, b] = self.data.geometry.outputs;
        let c = self.data.geometry.centre;
        let rho = (gate[a] - c[0]).hypot(gate[b] - c[1]);
        let width = std::f64::consts::TAU * rho / self.count() as f64;
        let moved = (y[a] - gate[a]).hypot(y[b] - gate[b]) / width;
        // A non-finite move (a degenerate gate at the centre) is not trusted either.
        if moved.is_nan() || moved > self.data.trust {
            y.copy_from_slice(&gate[..q]);
        }
    }
}

/// What [`fit_sector_readout`] did, per sector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SectorFitReport {
    /// Training frames per sector (inside its window).
    pub training_frames: Vec<usize>,
    /// Validation frames per sector.
    pub validation_frames: Vec<usize>,
    /// The `lambda` chosen per sector and output.
    pub lambdas: Vec<Vec<f64>>,
    /// Largest relative residual of the sectors' verified solves.
    pub max_solve_residual: f64,
}

fn circular_distance(u: f64, v: f64) -> f64 {
    let d = (u - v).rem_euclid(1.0);
    d.min(1.0 - d)
}

fn subset(x: &FeatureRows<'_>, y: &[f64], q: usize, rows: &[usize]) -> (Vec<f32>, Vec<f64>) {
    let m = x.dim;
    let mut fx = Vec::with_capacity(rows.len() * m);
    let mut fy = Vec::with_capacity(rows.len() * q);
    for &i in rows {
        fx.extend_from_slice(&x.values[i * m..(i + 1) * m]);
        fy.extend_from_slice(&y[i * q..(i + 1) * q]);
    }
    (fx, fy)
}

/// Fits one ridge readout per sector (module docs) on the frames whose true turn fraction
/// (from the targets) is inside the sector's window; `lambda` per sector and output on the
/// validation frames of the same window.
pub fn fit_sector_readout(
    train_x: &FeatureRows<'_>,
    train_y: &[f64],
    val_x: &FeatureRows<'_>,
    val_y: &[f64],
    outputs: usize,
    geometry: SectorGeometry,
    settings: &SectorSettings,
) -> Result<(SectorReadout, SectorFitReport), ConvFeatError> {
    settings.validate()?;
    if settings.count == 0 {
        return Err(ConvFeatError::OutOfRange {
            what: "sectors.count",
            value: "0".into(),
            expected: "at least 2 to fit a piecewise readout".into(),
        });
    }
    check_finite_f64("sector centre", &geometry.centre)?;
    let s = settings.count;
    let turns = |y: &[f64]| -> Vec<f64> {
        y.par_chunks(outputs)
            .map(|r| geometry.turn_fraction(r))
            .collect()
    };
    let (ut, uv) = (turns(train_y), turns(val_y));
    let half = settings.window / s as f64;
    let members = |u: &[f64], j: usize| -> Vec<usize> {
        let c = j as f64 / s as f64;
        (0..u.len())
            .filter(|&i| circular_distance(u[i], c) <= half)
            .collect()
    };
    let grid = ReadoutSettings {
        lambdas: settings.lambdas.clone(),
    };
    let mut sectors = Vec::with_capacity(s);
    let mut report = SectorFitReport {
        training_frames: Vec::with_capacity(s),
        validation_frames: Vec::with_capacity(s),
        lambdas: Vec::with_capacity(s),
        max_solve_residual: 0.0,
    };
    for j in 0..s {
        let (rt, rv) = (members(&ut, j), members(&uv, j));
        let (tx, ty) = subset(train_x, train_y, outputs, &rt);
        let (vx, vy) = subset(val_x, val_y, outputs, &rv);
        let fit: ReadoutFit = fit_readout(
            &FeatureRows {
                values: &tx,
                dim: train_x.dim,
            },
            &ty,
            &FeatureRows {
                values: &vx,
                dim: val_x.dim,
            },
            &vy,
            outputs,
            &grid,
        )?;
        let worst = fit
            .scores
            .iter()
            .filter_map(|sc| sc.solve_residual)
            .fold(0.0f64, f64::max);
        report.max_solve_residual = report.max_solve_residual.max(worst);
        report.training_frames.push(rt.len());
        report.validation_frames.push(rv.len());
        report.lambdas.push(fit.readout.lambdas().to_vec());
        sectors.push(fit.readout);
    }
    let readout = SectorReadout::try_from(SectorData {
        geometry,
        window: settings.window,
        refinements: settings.refinements,
        trust: settings.trust,
        sectors,
    })?;
    Ok((readout, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turn_fraction_and_circular_distance() {
        let g = SectorGeometry {
            outputs: [0, 1],
            centre: [0.0, 1.0],
        };
        // Independent: (1, 1) is at angle 0, (0, 2) at a quarter turn, (0, 0) at three quarters.
        assert!(g.turn_fraction(&[1.0, 1.0]).abs() < 1e-15);
        assert!((g.turn_fraction(&[0.0, 2.0]) - 0.25).abs() < 1e-15);
        assert!((g.turn_fraction(&[0.0, 0.0]) - 0.75).abs() < 1e-15);
        assert!((circular_distance(0.95, 0.05) - 0.1).abs() < 1e-12);
        assert!((circular_distance(0.3, 0.1) - 0.2).abs() < 1e-12);
    }

    /// Four sectors that all answer the constant `point`, from JSON (independent of the fit).
    fn constant_sectors(point: [f64; 2]) -> SectorReadout {
        let one = format!(
            r#"{{"input_dim":1,"output_dim":2,"weights":[0,0],"intercept":[{},{}],"lambdas":[1,1]}}"#,
            point[0], point[1]
        );
        let json = format!(
            r#"{{"geometry":{{"outputs":[0,1],"centre":[0,0]}},"window":2.0,"refinements":2,"trust":1.0,"sectors":[{one},{one},{one},{one}]}}"#
        );
        serde_json::from_str(&json).unwrap()
    }

    #[test]
    fn a_refinement_that_leaves_the_gates_window_is_not_trusted() {
        let mut tmp = vec![0.0; 6];
        // Gate (1, 0) on the unit circle, sector width 2 pi / 4 = 1.571. The sectors say
        // (0, 1): moved sqrt(2) = 0.90 widths, within trust = 1.
        let mut y = vec![1.0, 0.0];
        constant_sectors([0.0, 1.0]).refine(&[0.0], &mut y, &mut tmp);
        assert_eq!(y, vec![0.0, 1.0]);
        // (-1, 0) along the loop or (3, 0) across it: moved 2 = 1.27 widths; the gate stands.
        for far in [[-1.0, 0.0], [3.0, 0.0]] {
            let mut y = vec![1.0, 0.0];
            constant_sectors(far).refine(&[0.0], &mut y, &mut tmp);
            assert_eq!(y, vec![1.0, 0.0]);
        }
    }

    fn rows(v: &[f32]) -> FeatureRows<'_> {
        FeatureRows { values: v, dim: 3 }
    }

    /// A target whose gain changes around the circle (`z cos(theta)` from the features
    /// `cos(theta), sin(theta), z`: no single linear map fits it, locally it is nearly linear in
    /// `z`), the angle readable from the features: the piecewise readout fits it, the global one
    /// cannot.
    #[test]
    fn piecewise_readout_fits_what_one_linear_map_cannot() {
        let make = |n: usize, off: f64| {
            let mut x = Vec::new();
            let mut y = Vec::new();
            for i in 0..n {
                let th = std::f64::consts::TAU * (i as f64 + off) / n as f64;
                let z = ((i * 7919) % 97) as f64 / 97.0 - 0.5;
                x.extend([th.cos() as f32, th.sin() as f32, z as f32]);
                y.extend_from_slice(&[th.cos(), th.sin(), z * th.cos()]);
            }
            (x, y)
        };
        let (xt, yt) = make(4000, 0.25);
        let (xv, yv) = make(800, 0.5);
        let global = fit_readout(
            &rows(&xt),
            &yt,
            &rows(&xv),
            &yv,
            3,
            &ReadoutSettings::default(),
        )
        .unwrap();
        let geometry = SectorGeometry {
            outputs: [0, 1],
            centre: [0.0, 0.0],
        };
        let settings = SectorSettings {
            count: 16,
            ..SectorSettings::default()
        };
        let (sec, rep) =
            fit_sector_readout(&rows(&xt), &yt, &rows(&xv), &yv, 3, geometry, &settings).unwrap();
        assert_eq!(rep.training_frames.len(), 16);
        // 3 / 16 of the frames in each window of 1.5 sector widths either side.
        for &c in &rep.training_frames {
            assert!((745..=755).contains(&c), "{c}");
        }
        assert!(rep.max_solve_residual < 1e-8);
        let (mut se_g, mut se_s, mut se_pos) = (0.0f64, 0.0f64, 0.0f64);
        let (mut y, mut tmp) = (vec![0.0; 3], vec![0.0; 9]);
        for (f, t) in xv.chunks(3).zip(yv.chunks(3)) {
            global.readout.apply(f, &mut y);
            se_g += (y[2] - t[2]).powi(2);
            sec.refine(f, &mut y, &mut tmp);
            se_s += (y[2] - t[2]).powi(2);
            se_pos += (y[0] - t[0]).powi(2) + (y[1] - t[1]).powi(2);
        }
        let n = (xv.len() / 3) as f64;
        let (rms_g, rms_s) = ((se_g / n).sqrt(), (se_s / n).sqrt());
        // Independent: the best linear map of (cos, sin, z) to z cos(theta) is 0 (z is
        // independent of the angle and z cos has zero mean against every feature), RMS
        // rms(z) / sqrt(2) = 0.29 / 1.41 = 0.20. Per sector, cos varies by at most
        // sin(1.5 * 22.5 deg) ~ 0.55 over a window, and the fit and the blend remove most of it.
        assert!(rms_g > 0.18, "global {rms_g}");
        assert!(rms_s < 0.2 * rms_g, "sectors {rms_s} vs global {rms_g}");
        // The position outputs are linear in the features: exact in every sector.
        assert!((se_pos / n).sqrt() < 1e-4, "{se_pos}");
        // Saved and loaded bit-exactly.
        let json = serde_json::to_string(&sec).unwrap();
        let back: SectorReadout = serde_json::from_str(&json).unwrap();
        assert_eq!(back, sec);
        // Bad settings are refused, naming the field.
        let bad = SectorSettings {
            count: 1,
            ..SectorSettings::default()
        };
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("sectors.count"), "{e}");
    }
}
