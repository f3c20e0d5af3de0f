//! Theorem 4.1 (robust generalization) as arithmetic on norms.
//!
//! Inputs, in the paper's notation (all norms are the `(l_inf, l_inf, L1)` triple of the paper, see
//! `docs/CONVENTIONS.md`):
//!
//! * `S` — local slope bound of the error `e(x) = p(q(x)) - Cx` around training points
//!   (Lemma 3.1, estimated by Proposition 3.2);
//! * `R0` — training error, `||p(z_d) - C x_d|| <= R0` for every training pair;
//! * `r` — radius of the balls around training points within which the slope bound holds;
//! * `||Phi_xe||_L1` — the closed-loop response from perception error to state;
//! * `||xhat - x_d||` — the *nominal closeness* (Lemma 4.2), deviation from the training
//!   trajectory without perception error. Either given, or bounded for waypoint tracking by
//!   Proposition 4.3: `||xhat - x_d|| <= Delta_ref ||[I 0] Phi_xw H||_L1 + r_ref`.
//!
//! The robustness condition, eq. (9), and its equivalent "synthesis" form:
//!
//! ```text
//! ||Phi_xe|| <= (1 - ||xhat - x_d|| / r) / (S + R0 / r)
//!   <=>  (S + R0/r) ||Phi_xe|| + ||xhat - x_d|| / r <= 1.                      (9)
//! ```
//!
//! Under (9) (with loop gain `S ||Phi_xe|| < 1`) the proof of Theorem 4.1 gives
//!
//! ```text
//! ||x - x_d|| <= (||xhat - x_d|| + R0 ||Phi_xe||) / (1 - S ||Phi_xe||)  <= r,
//! ||e||       <= S ||x - x_d|| + R0
//!              = (S ||xhat - x_d|| + R0) / (1 - S ||Phi_xe||)  =: gamma,
//! ```
//!
//! and the closed-loop trajectory stays in the safe set `X_gamma` of Lemma 3.1. The radius bound
//! is `<= r` exactly when (9) holds.
//!
//! **Erratum.** The paper prints eq. (10) as `gamma = (||xhat - x_d|| + R0) / (1 - S ||Phi_xe||)`,
//! i.e. without the factor `S` on the nominal closeness. Substituting the radius bound into
//! eq. (e_norm) of the proof gives the form above. The printed value is an upper bound on the
//! derived one when `S <= 1` (so it is then still valid, only looser) but *smaller* than the
//! true bound when `S > 1`: the scalar loop `x_{k+1} = n + phi (R0 + S|x_k|)` converges to
//! `||e|| = (S n + R0)/(1 - S phi)`, which exceeds the printed value for `S > 1, n > 0`
//! (tested in `tests/certificate.rs`). [`Certificate::gamma`] is the derived bound;
//! [`Certificate::gamma_eq10`] is the printed formula, kept to reproduce the paper's numbers.

use serde::{Deserialize, Serialize};

use crate::error::{check_nonneg, check_pos, RobustError};

/// How the nominal closeness `||xhat - x_d||` (Lemma 4.2) is obtained.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NominalCloseness {
    /// The value `||xhat - x_d||` itself.
    Given {
        /// `||xhat - x_d|| >= 0`.
        nominal_closeness: f64,
    },
    /// Waypoint tracking, Proposition 4.3:
    /// `||xhat - x_d|| <= delta_ref * ||[I 0] Phi_xw H||_L1 + r_ref`.
    Tracking {
        /// `Delta_ref >= ||r_{k+1} - r_k||`, the largest waypoint step.
        delta_ref: f64,
        /// `r_ref`: the reference trajectory lies within this distance of the training data.
        r_ref: f64,
        /// `||[I 0] Phi_xw H||_L1`, the tracking-error block of the disturbance response.
        phi_xw_h_tracking_l1: f64,
    },
}

impl NominalCloseness {
    /// The value of `||xhat - x_d||` used by the certificate (the Prop. 4.3 bound for
    /// [`NominalCloseness::Tracking`]), after validating every field.
    pub fn value(&self) -> Result<f64, RobustError> {
        match *self {
            NominalCloseness::Given { nominal_closeness } => {
                check_nonneg("nominal_closeness", nominal_closeness)
            }
            NominalCloseness::Tracking {
                delta_ref,
                r_ref,
                phi_xw_h_tracking_l1,
            } => {
                let d = check_nonneg("delta_ref", delta_ref)?;
                let rr = check_nonneg("r_ref", r_ref)?;
                let p = check_nonneg("phi_xw_h_tracking_l1", phi_xw_h_tracking_l1)?;
                Ok(d * p + rr)
            }
        }
    }
}

/// Everything Theorem 4.1 needs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CertificateInputs {
    /// `S >= 0`: local slope bound of the perception error around training points (Lemma 3.1).
    pub slope: f64,
    /// `R0 >= 0`: training error bound, `max_d ||e_d||`.
    pub r0: f64,
    /// `r > 0`: radius of validity of the slope bound.
    pub radius: f64,
    /// `||Phi_xe||_L1 >= 0`: closed-loop map from perception error to state.
    pub phi_xe_l1: f64,
    /// The nominal closeness `||xhat - x_d||` (given, or by Proposition 4.3).
    pub closeness: NominalCloseness,
}

/// Outcome of the robustness test (an outcome, not an error).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "status")]
pub enum Verdict {
    /// Condition (9) holds with loop gain `S ||Phi_xe|| < 1`: the bounds (10) are guarantees.
    Certified {
        /// `1 - [(S + R0/r) ||Phi_xe|| + ||xhat - x_d|| / r] >= 0`.
        margin: f64,
    },
    /// Condition (9) fails (margin `< 0`), or holds only with equality at loop gain exactly 1
    /// (margin `= 0`, which happens only when `||xhat - x_d|| = 0` and `R0 ||Phi_xe|| = 0`).
    ConditionFails {
        /// `1 - [(S + R0/r) ||Phi_xe|| + ||xhat - x_d|| / r] <= 0`.
        margin: f64,
    },
}

impl Verdict {
    /// `true` for [`Verdict::Certified`].
    pub fn is_certified(&self) -> bool {
        matches!(self, Verdict::Certified { .. })
    }
}

/// A serialisable record of Theorem 4.1 applied to given inputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Certificate {
    /// The inputs, as received.
    pub inputs: CertificateInputs,
    /// `||xhat - x_d||` as used (Proposition 4.3 bound for tracking inputs).
    pub nominal_closeness: f64,
    /// Loop gain `S ||Phi_xe||_L1` of the small-gain argument.
    pub loop_gain: f64,
    /// Left side of the normalised condition: `(S + R0/r) ||Phi_xe|| + ||xhat - x_d|| / r`.
    pub condition_lhs: f64,
    /// `1 - condition_lhs`; non-negative when (9) holds.
    pub margin: f64,
    /// Right side of eq. (9), the largest admissible `||Phi_xe||`:
    /// `(1 - ||xhat - x_d||/r) / (S + R0/r)`; `None` when `S = R0 = 0` (no limit on `Phi_xe`).
    pub phi_xe_max: Option<f64>,
    /// `gamma = (S ||xhat - x_d|| + R0) / (1 - S ||Phi_xe||)`: the guaranteed bound on `||e||`
    /// that the proof of Theorem 4.1 yields (see the erratum in the module docs). `Some` only when
    /// certified.
    pub gamma: Option<f64>,
    /// `(||xhat - x_d|| + R0) / (1 - S ||Phi_xe||)`, eq. (10) as printed in the paper. A valid
    /// bound on `||e||` only when `S <= 1` (then `>= gamma`). `Some` only when certified.
    pub gamma_eq10: Option<f64>,
    /// `(||xhat - x_d|| + R0 ||Phi_xe||) / (1 - S ||Phi_xe||)`: the guaranteed bound on
    /// `||x - x_d||` (at most `r`). `Some` only when certified.
    pub radius_bound: Option<f64>,
    /// Whether the guarantees hold.
    pub verdict: Verdict,
}

/// Apply Theorem 4.1 to `inputs`.
///
/// Errors when any input is NaN or infinite, `slope`, `r0`, `phi_xe_l1` or a closeness field is
/// negative, or `radius <= 0`. A failing condition is not an error: see [`Certificate::verdict`].
pub fn certify(inputs: &CertificateInputs) -> Result<Certificate, RobustError> {
    let s = check_nonneg("slope", inputs.slope)?;
    let r0 = check_nonneg("r0", inputs.r0)?;
    let r = check_pos("radius", inputs.radius)?;
    let phi = check_nonneg("phi_xe_l1", inputs.phi_xe_l1)?;
    let nominal = inputs.closeness.value()?;

    let loop_gain = s * phi;
    let condition_lhs = (s + r0 / r) * phi + nominal / r;
    let margin = 1.0 - condition_lhs;
    let denom = s + r0 / r;
    let phi_xe_max = (denom > 0.0).then(|| (1.0 - nominal / r) / denom);

    let certified = margin >= 0.0 && loop_gain < 1.0;
    let (gamma, gamma_eq10, radius_bound, verdict) = if certified {
        let g = (s * nominal + r0) / (1.0 - loop_gain);
        let g10 = (nominal + r0) / (1.0 - loop_gain);
        let rb = (nominal + r0 * phi) / (1.0 - loop_gain);
        (Some(g), Some(g10), Some(rb), Verdict::Certified { margin })
    } else {
        (None, None, None, Verdict::ConditionFails { margin })
    };
    Ok(Certificate {
        inputs: *inputs,
        nominal_closeness: nominal,
        loop_gain,
        condition_lhs,
        margin,
        phi_xe_max,
        gamma,
        gamma_eq10,
        radius_bound,
        verdict,
    })
}
