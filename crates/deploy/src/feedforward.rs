//! The feedforward section of a two-degree-of-freedom controller file (`format_version` 3).
//!
//! A two-degree-of-freedom controller applies `u(k) = u_ff(k) + K(y - q)(k)`
//! ([`sightline_lti::TwoDofController`]): the feedback `K` (the FIR realisation or a
//! state-space controller stored beside this section) sees only the deviation of the
//! measurement from the plan. The section stores
//!
//! | key | JSON | meaning |
//! |---|---|---|
//! | `u_ff` | `L` rows of length `m` | the planned inputs `u_ff(0..L)` |
//! | `q` | `L` rows of length `p` | the planned outputs `q(k) = C x_plan(k)` |
//! | `period` | integer or `null` | `P = L` for a periodic plan (step `k` uses entry `k mod P`); `null`: past the end the last entry is held |
//! | `x_start` | `n` numbers | the plan's start state `x_plan(0)`, where the plant must start |
//!
//! with `x_plan(k+1) = A x_plan(k) + B u_ff(k)`. Step `k` counts controller steps since the
//! last reset (in `sightline serve`: since the client's `{"reset": true}` or the connection's
//! start).
//!
//! Validation on load ([`check_section`]): shapes against the stored plant, finite entries,
//! `period` equal to the stored length, and the plan followed by the stored plant:
//! [`FeedforwardPlan::following_error`] (over the stored steps, and one more period for a
//! periodic plan; `n` held steps beyond the end for a plan that is not periodic) at most [`FOLLOWING_TOLERANCE`] `* max(1, max |q|, max |x_start|)`. Each
//! failure names the offending key (`feedforward.q`, ...).
//!
//! Versions: a file with this section has `format_version` 3 (and a `kind`, `"fir"` or
//! `"state_space"`), so that a reader that knows only versions 1 and 2 refuses it instead of
//! serving the feedback without its plan; files without a plan keep versions 1 (FIR) and 2
//! (state space).

use serde::{Deserialize, Serialize};
use sightline_lti::{FeedforwardPlan, LtiError, StateSpace};

/// `format_version` of a controller file with a feedforward section.
pub const TWO_DOF_VERSION: u32 = 3;

/// Relative tolerance of the following check (module docs): a plan computed by simulating the
/// plant, or from a closed form, deviates at rounding level (about `1e-15` per step).
pub const FOLLOWING_TOLERANCE: f64 = 1e-9;

/// The feedforward section of a controller file (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeedforwardSection {
    /// `u_ff(k)`, one row of length `m` per step.
    pub u_ff: Vec<Vec<f64>>,
    /// `q(k)`, one row of length `p` per step.
    pub q: Vec<Vec<f64>>,
    /// `Some(L)` for a periodic plan, `None` to hold the last entry.
    #[serde(default)]
    pub period: Option<usize>,
    /// The plan's start state (length `n`).
    pub x_start: Vec<f64>,
}

/// A feedforward section that fails validation: the offending key and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct FeedforwardError {
    /// The key (`feedforward.q`, `format_version`, ...).
    pub field: String,
    /// What is wrong and how to fix it.
    pub message: String,
}

fn fail(field: &str, message: impl Into<String>) -> FeedforwardError {
    FeedforwardError {
        field: field.to_string(),
        message: message.into(),
    }
}

impl FeedforwardSection {
    /// The section of a plan and its start state.
    pub fn from_plan(plan: &FeedforwardPlan, x_start: &[f64]) -> Self {
        Self {
            u_ff: plan.u.clone(),
            q: plan.y.clone(),
            period: plan.period,
            x_start: x_start.to_vec(),
        }
    }

    /// Validate against the stored plant (module docs) and return the plan.
    ///
    /// # Errors
    /// [`FeedforwardError`] naming the key: `feedforward.u_ff`, `feedforward.q`,
    /// `feedforward.period` or `feedforward.x_start`.
    pub fn validate(&self, plant: &StateSpace) -> Result<FeedforwardPlan, FeedforwardError> {
        let (n, m, p) = (plant.n(), plant.m(), plant.p());
        if self.x_start.len() != n {
            return Err(fail(
                "feedforward.x_start",
                format!(
                    "has {} entries; the stored plant has n = {n} states",
                    self.x_start.len()
                ),
            ));
        }
        if let Some(i) = self.x_start.iter().position(|v| !v.is_finite()) {
            return Err(fail(
                "feedforward.x_start",
                format!(
                    "entry {i} is {}; every entry must be finite",
                    self.x_start[i]
                ),
            ));
        }
        let plan = FeedforwardPlan::new(self.u_ff.clone(), self.q.clone(), self.period, m, p)
            .map_err(|e| {
                let field = match &e {
                    LtiError::InvalidParameter { what, .. } if what.contains("period") => {
                        "feedforward.period"
                    }
                    LtiError::DimensionMismatch { what, .. } | LtiError::NonFinite { what, .. }
                        if what.contains("outputs q") =>
                    {
                        "feedforward.q"
                    }
                    _ => "feedforward.u_ff",
                };
                fail(
                    field,
                    format!("{e} (the stored plant has m = {m} inputs, p = {p} outputs)"),
                )
            })?;
        // A plan that is not periodic holds its last entry: check `n` held steps beyond it as
        // well (if the outputs match for `n + 1` steps of a constant input they match for ever,
        // by Cayley-Hamilton on the increments `x_(k+1) - x_k = A^j (x_1 - x_0)`).
        let checked = match plan.period {
            Some(_) => plan.clone(),
            None => {
                let (mut u, mut y) = (plan.u.clone(), plan.y.clone());
                let (lu, ly) = (u[u.len() - 1].clone(), y[y.len() - 1].clone());
                u.extend(std::iter::repeat_n(lu, n));
                y.extend(std::iter::repeat_n(ly, n));
                FeedforwardPlan { u, y, period: None }
            }
        };
        let err = checked
            .following_error(plant.a(), plant.b(), plant.c(), &self.x_start)
            .map_err(|e| fail("feedforward", e.to_string()))?;
        let scale = self
            .q
            .iter()
            .flatten()
            .chain(&self.x_start)
            .fold(1.0f64, |a, v| a.max(v.abs()));
        if err.is_nan() || err > FOLLOWING_TOLERANCE * scale {
            return Err(fail(
                "feedforward.q",
                format!(
                    "the stored plant cannot follow the plan: from x_start under u_ff its outputs differ \
                     from q by {err:.3e} (accepted: {:.1e}); store q(k) = C x_plan(k) with \
                     x_plan(k+1) = A x_plan(k) + B u_ff(k) from x_plan(0) = x_start{}",
                    FOLLOWING_TOLERANCE * scale,
                    if plan.period.is_some() {
                        ", and for a periodic plan x_plan(P) = x_start"
                    } else {
                        "; a plan that is not periodic holds its last entry, so it must end where \
                         the plant can stay (A x + B u_ff = x at the last step)"
                    }
                ),
            ));
        }
        Ok(plan)
    }
}

/// The version rule and the validation of a file's feedforward section together: version 3
/// needs a section, versions 1 and 2 must not have one; a present section is validated against
/// `plant` ([`FeedforwardSection::validate`]). Returns the plan, if any.
///
/// # Errors
/// [`FeedforwardError`] naming `format_version` or the offending key of the section.
pub fn check_section(
    format_version: u32,
    section: Option<&FeedforwardSection>,
    plant: &StateSpace,
) -> Result<Option<FeedforwardPlan>, FeedforwardError> {
    match (format_version == TWO_DOF_VERSION, section) {
        (true, Some(s)) => s.validate(plant).map(Some),
        (false, None) => Ok(None),
        (true, None) => Err(fail(
            "format_version",
            "is 3 (a two-degree-of-freedom file), but the file has no \"feedforward\" section; \
             a controller without a plan has format_version 1 (FIR) or 2 (state space)",
        )),
        (false, Some(_)) => Err(fail(
            "format_version",
            format!(
                "is {format_version}, but the file has a \"feedforward\" section: a \
                 two-degree-of-freedom file has format_version 3"
            ),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sightline_lti::Mat;

    /// `x+ = [[1, 1], [0, 1]] x + [0; 1] u`, `y = position`.
    fn plant() -> StateSpace {
        StateSpace::new(
            Mat::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]),
            Mat::from_row_slice(2, 1, &[0.0, 1.0]),
            Mat::from_row_slice(1, 2, &[1.0, 0.0]),
            None,
        )
        .unwrap()
    }

    /// From rest at 0, `u = (1, -1, 0)` gives positions 0, 0, 1 and velocities 0, 1, 0
    /// (by hand), so the plan ends at rest at position 1.
    fn good() -> FeedforwardSection {
        FeedforwardSection {
            u_ff: vec![vec![1.0], vec![-1.0], vec![0.0], vec![0.0]],
            q: vec![vec![0.0], vec![0.0], vec![1.0], vec![1.0]],
            period: None,
            x_start: vec![0.0, 0.0],
        }
    }

    fn field_of(s: &FeedforwardSection) -> String {
        s.validate(&plant()).unwrap_err().field
    }

    #[test]
    fn a_followable_plan_is_accepted_and_each_defect_names_its_key() {
        let plan = good().validate(&plant()).unwrap();
        assert_eq!(plan.len(), 4);
        let mut s = good();
        s.q[1][0] = 0.5;
        assert_eq!(field_of(&s), "feedforward.q");
        let mut s = good();
        s.x_start = vec![0.25, 0.0];
        assert_eq!(field_of(&s), "feedforward.q", "another start state");
        let mut s = good();
        s.x_start.push(0.0);
        assert_eq!(field_of(&s), "feedforward.x_start");
        let mut s = good();
        s.u_ff[2][0] = f64::NAN;
        assert_eq!(field_of(&s), "feedforward.u_ff");
        let mut s = good();
        s.q[2] = vec![1.0, 2.0];
        assert_eq!(field_of(&s), "feedforward.q");
        let mut s = good();
        s.q.pop();
        assert_eq!(field_of(&s), "feedforward.q");
        let mut s = good();
        s.period = Some(3);
        assert_eq!(field_of(&s), "feedforward.period");
        // Periodic with the right period: the plan does not return to x_start (it ends at
        // position 1), so the wrap-around is not followed.
        let mut s = good();
        s.period = Some(4);
        assert_eq!(field_of(&s), "feedforward.q");
    }

    #[test]
    fn version_three_and_the_section_go_together() {
        let s = good();
        assert!(check_section(3, Some(&s), &plant()).unwrap().is_some());
        assert!(check_section(1, None, &plant()).unwrap().is_none());
        assert!(check_section(2, None, &plant()).unwrap().is_none());
        for (v, sec) in [(3, None), (1, Some(&s)), (2, Some(&s))] {
            assert_eq!(
                check_section(v, sec, &plant()).unwrap_err().field,
                "format_version"
            );
        }
    }

    #[test]
    fn json_round_trip_and_unknown_keys() {
        let s = good();
        let text = serde_json::to_string(&s).unwrap();
        let back: FeedforwardSection = serde_json::from_str(&text).unwrap();
        assert_eq!(back, s);
        let bad = text.replacen("\"x_start\"", "\"x0\"", 1);
        assert!(serde_json::from_str::<FeedforwardSection>(&bad).is_err());
    }
}
