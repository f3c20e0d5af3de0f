//! Fitting the data-dependent error model from plain data: training points and errors in, the
//! model `(S, R0, r)` with its radius rule out (Sections 3 and 4.3).
//!
//! This is the part of the error model that does not depend on where the data came from; the
//! synthetic and dashboard experiments (`sightline-sim`) and `sightline design` (a user's logged
//! data) both call it:
//!
//! * `R0 = max_d ||e_d||` (the caller computes it over *all* training points, [`ErrorDataset::r0`]);
//! * the slope `S(r)` at each candidate radius, from a caller-supplied estimator (a lattice in
//!   every ball through an error oracle, measured samples around each training point
//!   ([`slope_from_centred_samples`]), or other training points within the radius
//!   ([`slope_from_neighbours`]));
//! * the **radius rule** ([`fit_radius`]): a given radius, or among the candidates the one whose
//!   robust program has the smallest `gamma_min` (the smallest certifiable error bound; one exact
//!   linear-fractional solve per candidate, [`crate::synthesis::RobustProblem::gamma_min`]); ties
//!   go to the earlier candidate; when no candidate is feasible, the largest candidate (the terms
//!   `R0/r`, `Delta_ref/r`, `r_ref/r` of the robustness row all shrink with `r`), reported as
//!   [`RadiusReason::NoneFeasible`];
//! * the waypoint task of Proposition 4.3 from a sequence of waypoints ([`reference_task`],
//!   [`TaskBounds::with_margins`]).

use serde::{Deserialize, Serialize};
use sightline_sls::SynthesisStatus;

use crate::dataset::ErrorDataset;
use crate::error::RobustError;
use crate::slope::{estimate_slope_from_samples, LocalSamples, SlopeEstimate};
use crate::synthesis::ErrorModel;

/// How the radius `r` is chosen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RadiusRule {
    /// This radius.
    Given(f64),
    /// The automatic rule over these candidates (module docs).
    Auto(Vec<f64>),
}

/// One candidate of the radius rule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RadiusCandidate {
    /// `r`.
    pub radius: f64,
    /// The slope used at `r`: `S_hat(r)`, or a margin-corrected bound (Prop. 3.2).
    pub slope: f64,
    /// `S_hat(r)`, the estimate from the samples.
    #[serde(default)]
    pub slope_estimated: f64,
    /// `gamma_min(r)` (`None`: the robust program is infeasible at this radius, or the radius was
    /// given and no `gamma_min` was needed).
    pub gamma_min: Option<f64>,
    /// Status of the `gamma_min` solve (`optimal` when the radius was given).
    pub status: SynthesisStatus,
}

/// Why the radius was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "rule")]
pub enum RadiusReason {
    /// The radius was given.
    Given,
    /// The candidate with the smallest `gamma_min` (earliest on ties).
    SmallestGammaMin {
        /// Its `gamma_min`.
        gamma_min: f64,
    },
    /// No candidate is feasible: the largest one.
    NoneFeasible,
}

impl RadiusReason {
    /// The reason in words, for summaries.
    pub fn describe(&self, radius: f64) -> String {
        match self {
            RadiusReason::Given => format!("r = {radius} was given"),
            RadiusReason::SmallestGammaMin { gamma_min } => format!(
                "r = {radius} has the smallest gamma_min ({gamma_min:.6}) of the candidates: the \
                 smallest perception-error bound any controller can be certified for"
            ),
            RadiusReason::NoneFeasible => format!(
                "the robust program is infeasible at every candidate; r = {radius} is the largest \
                 candidate (R0/r, Delta_ref/r and r_ref/r all shrink with r)"
            ),
        }
    }
}

/// The result of [`fit_radius`].
#[derive(Debug, Clone)]
pub struct FittedRadius {
    /// `(S, R0, r)` at the chosen radius.
    pub model: ErrorModel,
    /// The slope estimate at the chosen radius.
    pub slope: SlopeEstimate,
    /// Every candidate (one entry when the radius was given).
    pub candidates: Vec<RadiusCandidate>,
    /// Index of the chosen candidate.
    pub chosen: usize,
    /// Whether the rule was automatic.
    pub radius_auto: bool,
    /// Why this radius.
    pub reason: RadiusReason,
}

/// The radius rule (module docs). `slope_at(r)` returns the estimate `S_hat(r)` and the slope
/// the model uses at `r` (the estimate itself, or a margin-corrected bound); `gamma_min_at`
/// solves `gamma_min` of the robust program for a model (`(status, value when solved)`), called
/// only for [`RadiusRule::Auto`]; `progress` is called once per candidate.
pub fn fit_radius<E: From<RobustError>>(
    r0: f64,
    rule: &RadiusRule,
    slope_at: &dyn Fn(f64) -> Result<(SlopeEstimate, f64), E>,
    gamma_min_at: &dyn Fn(ErrorModel) -> Result<(SynthesisStatus, Option<f64>), E>,
    progress: &dyn Fn(),
) -> Result<FittedRadius, E> {
    let (radius_auto, radii) = match rule {
        RadiusRule::Given(r) => (false, vec![*r]),
        RadiusRule::Auto(c) => (true, c.clone()),
    };
    if radii.is_empty() {
        return Err(RobustError::Empty {
            what: "radius candidates",
            fix: "give at least one candidate radius",
        }
        .into());
    }
    for &r in &radii {
        if !(r.is_finite() && r > 0.0) {
            return Err(RobustError::InvalidParameter {
                name: "radius",
                value: r,
                expected: "a finite radius > 0",
            }
            .into());
        }
    }
    let mut candidates = Vec::with_capacity(radii.len());
    let mut estimates = Vec::with_capacity(radii.len());
    for &r in &radii {
        let (s, used) = slope_at(r)?;
        let model = ErrorModel {
            slope: used,
            r0,
            radius: r,
        };
        let (status, gm) = if radius_auto {
            gamma_min_at(model)?
        } else {
            (SynthesisStatus::Optimal, None)
        };
        candidates.push(RadiusCandidate {
            radius: r,
            slope: used,
            slope_estimated: s.max,
            gamma_min: gm,
            status,
        });
        estimates.push(s);
        progress();
    }
    let (chosen, reason) = if radius_auto {
        let best = candidates
            .iter()
            .enumerate()
            .filter_map(|(i, c)| c.gamma_min.map(|g| (i, g)))
            .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        match best {
            Some((i, g)) => (i, RadiusReason::SmallestGammaMin { gamma_min: g }),
            None => (
                candidates
                    .iter()
                    .enumerate()
                    .max_by(|a, b| a.1.radius.total_cmp(&b.1.radius))
                    .map(|(i, _)| i)
                    .unwrap_or(0),
                RadiusReason::NoneFeasible,
            ),
        }
    } else {
        (0, RadiusReason::Given)
    };
    let slope = estimates.swap_remove(chosen);
    Ok(FittedRadius {
        model: ErrorModel {
            slope: candidates[chosen].slope,
            r0,
            radius: candidates[chosen].radius,
        },
        slope,
        candidates,
        chosen,
        radius_auto,
        reason,
    })
}

/// `S_hat(r)` from samples measured around the training points: sample `j` at `states[j]` with
/// error `errors[j]` was drawn around training point `centers[j]` (an index into `data`); ball
/// `d` uses the samples of centre `d` within `r` of `x_d` (Prop. 3.2 per ball:
/// `max_j ||e_j - e_d|| / ||x_j - x_d||`). Training points without any sample get
/// `S_hat_{x_d} = 0` in the estimate: callers must keep them out of the safe set (see
/// [`centres_with_samples`]). Errors: a centre index out of range, lengths that differ.
pub fn slope_from_centred_samples(
    data: &ErrorDataset,
    centers: &[usize],
    states: &[Vec<f64>],
    errors: &[Vec<f64>],
    radius: f64,
) -> Result<SlopeEstimate, RobustError> {
    if centers.len() != states.len() || states.len() != errors.len() {
        return Err(RobustError::DimensionMismatch {
            what: "samples (centers, states and errors need one entry per sample)",
            expected: centers.len(),
            got: states.len().min(errors.len()),
        });
    }
    let mut groups: Vec<LocalSamples> = (0..data.len())
        .map(|d| LocalSamples {
            x_d: data.state(d).to_vec(),
            e_d: data.error(d).to_vec(),
            states: Vec::new(),
            errors: Vec::new(),
        })
        .collect();
    for (j, &c) in centers.iter().enumerate() {
        let g = groups.get_mut(c).ok_or(RobustError::InvalidParameter {
            name: "centers entry",
            value: c as f64,
            expected: "an index of a training point (0 <= c < N)",
        })?;
        g.states.push(states[j].clone());
        g.errors.push(errors[j].clone());
    }
    estimate_slope_from_samples(&groups, radius, data.norm())
}

/// Which training points have at least one sample (`centers` as in
/// [`slope_from_centred_samples`]; out-of-range entries are ignored here).
pub fn centres_with_samples(n: usize, centers: &[usize]) -> Vec<bool> {
    let mut has = vec![false; n];
    for &c in centers {
        if c < n {
            has[c] = true;
        }
    }
    has
}

/// `S_hat(r)` from measured samples near the training points, grouped by proximity: ball `d`
/// uses every sample of `samples` within `r` of `x_d` (`samples` indexed by its own
/// [`ErrorDataset`]). With `samples = data` this is the slope from pairs of training points
/// within the radius (no cover argument: the pairs are wherever the data happen to be).
pub fn slope_from_neighbours(
    data: &ErrorDataset,
    samples: &ErrorDataset,
    radius: f64,
) -> Result<SlopeEstimate, RobustError> {
    let mut groups = Vec::with_capacity(data.len());
    for d in 0..data.len() {
        let near = samples.within(data.state(d), radius)?;
        groups.push(LocalSamples {
            x_d: data.state(d).to_vec(),
            e_d: data.error(d).to_vec(),
            states: near
                .iter()
                .map(|n| samples.state(n.index).to_vec())
                .collect(),
            errors: near
                .iter()
                .map(|n| samples.error(n.index).to_vec())
                .collect(),
        });
    }
    estimate_slope_from_samples(&groups, radius, data.norm())
}

/// The waypoint task of Prop. 4.3 with its ingredients.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TaskBounds {
    /// `max_k ||c_{k+1} - c_k||` of the nominal waypoints.
    pub nominal_step: f64,
    /// `max_k dist(c_k)`: distance of the nominal waypoints from the training points.
    pub nominal_distance: f64,
    /// `dist(c_0)`.
    pub start_distance: f64,
    /// `Delta_ref` used.
    pub delta_ref: f64,
    /// `r_ref` used.
    pub r_ref: f64,
}

/// `(max_k ||c_{k+1} - c_k||, max_k dist(c_k), dist(c_0))` of the waypoints `c_0, c_1, ...`:
/// steps over consecutive pairs, distances to the nearest point of `data` (its norm; a k-d tree
/// query) over `waypoints[..distance_count]` (all of them when `distance_count >= len`).
pub fn reference_task(
    waypoints: &[Vec<f64>],
    data: &ErrorDataset,
    distance_count: usize,
) -> Result<(f64, f64, f64), RobustError> {
    if waypoints.is_empty() {
        return Err(RobustError::Empty {
            what: "reference waypoints",
            fix: "give at least one waypoint",
        });
    }
    let norm = data.norm();
    let mut step = 0.0f64;
    for w in waypoints.windows(2) {
        step = step.max(norm.dist(&w[1], &w[0]));
    }
    let mut dist = 0.0f64;
    for c in waypoints.iter().take(distance_count.max(1)) {
        dist = dist.max(data.nearest(c)?.distance);
    }
    let start = data.nearest(&waypoints[0])?.distance;
    Ok((step, dist, start))
}

impl TaskBounds {
    /// The bounds with the margins of the rollouts of Section 5: a constant offset of the
    /// reference within `offset` (per axis), i.i.d. step noise within `noise`, and an initial
    /// position within `start` of `c_0` (at rest; the tracking-error form sees it as a waypoint
    /// step `w_{-1}`):
    ///
    /// ```text
    /// Delta_ref = max( nominal_step + 2 noise,  start ),
    /// r_ref     = max( nominal_distance + offset + noise,  start_distance + offset + start ).
    /// ```
    pub fn with_margins(
        (nominal_step, nominal_distance, start_distance): (f64, f64, f64),
        offset: f64,
        noise: f64,
        start: f64,
    ) -> TaskBounds {
        TaskBounds {
            nominal_step,
            nominal_distance,
            start_distance,
            delta_ref: (nominal_step + 2.0 * noise).max(start),
            r_ref: (nominal_distance + offset + noise).max(start_distance + offset + start),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::norm::Norm;

    fn data() -> ErrorDataset {
        let x = vec![vec![0.0, 0.0], vec![1.0, 0.0], vec![1.0, 1.0]];
        let e = vec![vec![0.01, 0.0], vec![0.0, -0.02], vec![0.0, 0.0]];
        ErrorDataset::new(&x, &e, Norm::Inf).unwrap()
    }

    /// The task of three waypoints, by hand: steps 0.5 and 0.8 (inf-norm), distances to the
    /// nearest training point 0.1, 0.5 and 0.3; the margins as documented.
    #[test]
    fn reference_task_and_margins_by_hand() {
        let wp = vec![vec![0.1, 0.0], vec![0.5, 0.5], vec![1.0, 1.3]];
        let (step, dist, start) = reference_task(&wp, &data(), wp.len()).unwrap();
        assert!((step - 0.8).abs() < 1e-15, "{step}");
        assert!((dist - 0.5).abs() < 1e-15, "{dist}");
        assert!((start - 0.1).abs() < 1e-15, "{start}");
        // Distances over the first two waypoints only.
        let (_, d2, _) = reference_task(&wp, &data(), 2).unwrap();
        assert!((d2 - 0.5).abs() < 1e-15);
        let t = TaskBounds::with_margins((step, dist, start), 0.02, 0.01, 0.7);
        assert!((t.delta_ref - 0.82).abs() < 1e-15, "max(0.8 + 0.02, 0.7)");
        assert!(
            (t.r_ref - 0.82).abs() < 1e-15,
            "max(0.5 + 0.03, 0.1 + 0.02 + 0.7)"
        );
    }

    /// The rule: the smallest gamma_min, the earliest on ties, the largest radius when none is
    /// feasible; a given radius solves no gamma_min.
    #[test]
    fn radius_rule() {
        let est = |r: f64| -> Result<(SlopeEstimate, f64), RobustError> {
            let s = slope_from_neighbours(&data(), &data(), r)?;
            let m = s.max;
            Ok((s, m))
        };
        let table = |gms: Vec<Option<f64>>| {
            move |m: ErrorModel| -> Result<(SynthesisStatus, Option<f64>), RobustError> {
                let i = [0.5, 1.0, 2.0].iter().position(|&r| r == m.radius).unwrap();
                Ok(match gms[i] {
                    Some(g) => (SynthesisStatus::Optimal, Some(g)),
                    None => (SynthesisStatus::Infeasible, None),
                })
            }
        };
        let auto = RadiusRule::Auto(vec![0.5, 1.0, 2.0]);
        let f = fit_radius(
            0.02,
            &auto,
            &est,
            &table(vec![Some(0.3), Some(0.2), Some(0.2)]),
            &|| {},
        )
        .unwrap();
        assert_eq!((f.chosen, f.model.radius), (1, 1.0));
        assert_eq!(f.reason, RadiusReason::SmallestGammaMin { gamma_min: 0.2 });
        let f = fit_radius(0.02, &auto, &est, &table(vec![None, None, None]), &|| {}).unwrap();
        assert_eq!((f.chosen, f.reason), (2, RadiusReason::NoneFeasible));
        let given = RadiusRule::Given(1.0);
        let never = |_: ErrorModel| -> Result<(SynthesisStatus, Option<f64>), RobustError> {
            panic!("no gamma_min for a given radius")
        };
        let f = fit_radius(0.02, &given, &est, &never, &|| {}).unwrap();
        assert_eq!((f.reason, f.model.radius), (RadiusReason::Given, 1.0));
        // Slope at r = 1 from the pairs: |(0, -0.02) - (0.01, 0)| / 1 = 0.02 between points 0
        // and 1, 0.02 / 1 between 1 and 2; point 0 and 2 are 1 apart too: 0.01.
        assert!((f.model.slope - 0.02).abs() < 1e-15, "{}", f.model.slope);
        assert!(fit_radius(0.02, &RadiusRule::Given(0.0), &est, &never, &|| {}).is_err());
    }
}
