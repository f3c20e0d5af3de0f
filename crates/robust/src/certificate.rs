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

// ---------------------------------------------------------------------------------------------
// The one certificate of a closed-loop response.
// ---------------------------------------------------------------------------------------------

use sightline_lti::{Mat, StateSpace};
use sightline_sls::{norms, FirResponse};

/// How the nominal closeness enters, before the norms of a response are known.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum ClosenessSpec {
    /// Waypoint tracking (Proposition 4.3): `||xhat - x_d|| <= delta_ref ||[I 0] Phi_xw H|| + r_ref`.
    Waypoint {
        /// `Delta_ref >= ||r_{k+1} - r_k||`.
        delta_ref: f64,
        /// The reference lies within `r_ref` of the training data.
        r_ref: f64,
    },
    /// `||xhat - x_d||` given directly.
    Given {
        /// `||xhat - x_d|| >= 0`.
        nominal_closeness: f64,
    },
}

/// The error model and task a response is certified against: everything Theorem 4.1 needs
/// besides the response itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CertificateSpec {
    /// `S >= 0`.
    pub slope: f64,
    /// `R0 >= 0`.
    pub r0: f64,
    /// `r > 0`.
    pub radius: f64,
    /// The nominal closeness.
    pub closeness: ClosenessSpec,
    /// The tracked states `[I 0]` in which distances are measured (zero-based; `None`: all
    /// states). Exactly the rows the robust program constrains.
    pub tracking_states: Option<Vec<usize>>,
}

/// The two norms of a response that the certificate uses, on the tracked rows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobustNorms {
    /// `||[I 0] Phi_xe||_L1` (the tracked rows; all rows by default).
    pub phi_xe_l1: f64,
    /// `||[I 0] Phi_xw H||_L1`.
    pub phi_xw_h_tracking_l1: f64,
}

/// The selection `[I 0]` of the tracked states (`None`: all `n` states). Errors on an empty
/// list or an index `>= n`.
pub fn tracking_selection(n: usize, tracking_states: Option<&[usize]>) -> Result<Mat, RobustError> {
    let states: Vec<usize> = match tracking_states {
        None => (0..n).collect(),
        Some([]) => {
            return Err(RobustError::Empty {
                what: "tracking_states",
                fix: "list at least one state, or omit it to track all",
            })
        }
        Some(ts) => {
            if let Some(&bad) = ts.iter().find(|&&i| i >= n) {
                return Err(RobustError::InvalidParameter {
                    name: "tracking_states entry",
                    value: bad as f64,
                    expected: "a state index below n",
                });
            }
            ts.to_vec()
        }
    };
    Ok(Mat::from_fn(states.len(), n, |i, j| {
        if states[i] == j {
            1.0
        } else {
            0.0
        }
    }))
}

/// `||[I 0] Phi_xe||_L1` and `||[I 0] Phi_xw H||_L1` of an FIR response of `system`. Errors when
/// the shapes do not match the plant or a norm is not finite.
pub fn tracked_norms(
    system: &StateSpace,
    response: &FirResponse,
    tracking_states: Option<&[usize]>,
) -> Result<RobustNorms, RobustError> {
    let n = system.n();
    let sel = tracking_selection(n, tracking_states)?;
    for (what, taps, rows, cols) in [
        ("phi_xw tap", &response.phi_xw, n, n),
        ("phi_xe tap", &response.phi_xe, n, system.p()),
    ] {
        if let Some(f) = taps.iter().find(|f| f.nrows() != rows || f.ncols() != cols) {
            return Err(RobustError::DimensionMismatch {
                what,
                expected: rows * cols,
                got: f.nrows() * f.ncols(),
            });
        }
    }
    let xe: Vec<Mat> = response.phi_xe.iter().map(|f| &sel * f).collect();
    let trk: Vec<Mat> = response
        .phi_xw
        .iter()
        .map(|f| &sel * f * system.h())
        .collect();
    let finite = |name: &'static str, taps: &[Mat]| -> Result<f64, RobustError> {
        if let Some(v) = taps.iter().flat_map(|f| f.iter()).find(|v| !v.is_finite()) {
            return Err(RobustError::InvalidParameter {
                name,
                value: *v,
                expected: "finite response entries",
            });
        }
        Ok(norms::l1(taps))
    };
    Ok(RobustNorms {
        phi_xe_l1: finite("phi_xe", &xe)?,
        phi_xw_h_tracking_l1: finite("phi_xw H", &trk)?,
    })
}

/// Theorem 4.1 from the tracked norms of a response (for responses whose norms come from
/// elsewhere, e.g. infinite-horizon norms with a tail bound).
pub fn certify_norms(spec: &CertificateSpec, nr: &RobustNorms) -> Result<Certificate, RobustError> {
    let closeness = match spec.closeness {
        ClosenessSpec::Waypoint { delta_ref, r_ref } => NominalCloseness::Tracking {
            delta_ref,
            r_ref,
            phi_xw_h_tracking_l1: nr.phi_xw_h_tracking_l1,
        },
        ClosenessSpec::Given { nominal_closeness } => NominalCloseness::Given { nominal_closeness },
    };
    certify(&CertificateInputs {
        slope: spec.slope,
        r0: spec.r0,
        radius: spec.radius,
        phi_xe_l1: nr.phi_xe_l1,
        closeness,
    })
}

/// **The** certificate of an FIR closed-loop response: Theorem 4.1 on the tracked rows of
/// `Phi_xe` and `Phi_xw H` (exactly the rows the robust program constrains). `synth`,
/// `certify`, `reproduce` and `audit` all call this.
pub fn certify_response(
    system: &StateSpace,
    response: &FirResponse,
    spec: &CertificateSpec,
) -> Result<Certificate, RobustError> {
    let nr = tracked_norms(system, response, spec.tracking_states.as_deref())?;
    certify_norms(spec, &nr)
}
