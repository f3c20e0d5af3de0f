//! Per-controller statistics of the rollouts and the certificate check.
//!
//! **Certificate check.** For a controller whose certificate holds (Theorem 4.1 with the
//! estimated `(S, R0, r)` and the task's `(Delta_ref, r_ref)`), every rollout whose realised
//! reference satisfies the task's assumptions (`max ||w_k|| <= Delta_ref`,
//! `max dist(r_k) <= r_ref`) must keep `||e_k|| <= gamma`, stay inside `X_gamma` and within the
//! certified distance `radius_bound` of the training data at every step. Each failure is counted
//! as a violation (with a relative slack of `1e-9` for rounding). A violation means a bug, or that
//! the sampled slope `S_hat` underestimates the true slope (Prop. 3.2: the grid estimate is a
//! lower bound up to its margin): it is reported, never hidden.

use serde::{Deserialize, Serialize};

use crate::controllers::{ControllerKind, DesignRecord};
use crate::error_model::TaskBounds;
use crate::rollout::RolloutTrace;

/// Relative slack of the certificate check (rounding of the loop's arithmetic).
pub const CHECK_SLACK: f64 = 1e-9;

/// The map-failure rule of a certificate. Lemma 3.1 bounds measured errors only; on a frame where
/// the map returns nothing the loop holds its last estimate, and no bound on the error that adds
/// is proven here. So a certificate (of any form) holds only if no failure of the map was
/// observed within its state bound `B` of the training data: `first_failure_distance > B`, the
/// distance of the nearest observed failure (failed training and hold-out frames, far test
/// points, slope samples; [`crate::error_model::ErrorModelStage::first_failure_distance`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MapFailureCheck {
    /// Positions where the map was seen to fail while the error model was built.
    pub failures_observed: usize,
    /// Inf-norm distance of the nearest of them from the training data (`None`: none).
    pub first_failure_distance: Option<f64>,
    /// The certificate's state bound `B`.
    pub radius_bound: f64,
    /// `first_failure_distance > B` (or no failure observed).
    pub holds: bool,
}

impl MapFailureCheck {
    /// The rule for a certificate with state bound `radius_bound`.
    pub fn new(
        failures_observed: usize,
        first_failure_distance: Option<f64>,
        radius_bound: f64,
    ) -> Self {
        Self {
            failures_observed,
            first_failure_distance,
            radius_bound,
            holds: first_failure_distance.is_none_or(|d| d > radius_bound),
        }
    }
}

/// Applies [`MapFailureCheck`] to a design whose certificate's condition holds (others are left
/// alone); a withdrawn certificate gets a diagnosis that says why.
pub fn apply_map_failure_rule(
    record: &mut DesignRecord,
    failures_observed: usize,
    first_failure_distance: Option<f64>,
) {
    let Some(b) = record.certificate.as_ref().and_then(|c| c.radius_bound) else {
        return;
    };
    let check = MapFailureCheck::new(failures_observed, first_failure_distance, b);
    if !check.holds {
        let why = format!(
            "not certified: the map failed {:.6} (state units) from the training data, within the \
             certificate's state bound B = {b:.6}; Lemma 3.1 does not cover frames without a \
             measurement",
            first_failure_distance.unwrap_or(0.0)
        );
        record.diagnosis = Some(match record.diagnosis.take() {
            Some(m) => format!("{why}; {m}"),
            None => why,
        });
    }
    record.map_failures = Some(check);
}

/// Which `gamma` the safe-set statistics of a controller use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GammaSource {
    /// The controller's own certified `gamma`.
    OwnCertificate,
    /// Uncertified controller: the robust L1 design's certified `gamma`.
    RobustL1Certificate,
    /// No certified `gamma` available: safe-set statistics are n/a.
    None,
}

/// The certificate check of one controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CertificateCheck {
    /// The certified `gamma`.
    pub gamma: f64,
    /// The certified distance bound `||x - x_d|| <= radius_bound`.
    pub radius_bound: f64,
    /// Rollouts checked (their realised reference met the task's assumptions).
    pub rollouts_checked: usize,
    /// Rollouts skipped because their reference violated the task's assumptions.
    pub assumption_violations: usize,
    /// Rollouts with some `||e_k|| > gamma`.
    pub gamma_violations: usize,
    /// Rollouts with some step outside `X_gamma`.
    pub safe_set_violations: usize,
    /// Rollouts with some `dist(C xi_k) > radius_bound`.
    pub radius_violations: usize,
    /// Rollouts in which the map failed at least once: a failure inside the certified bound
    /// (or the state had left it, a radius violation), which the certificate does not cover.
    #[serde(default)]
    pub failure_rollouts: usize,
    /// `max_k ||e_k|| / gamma` over the checked rollouts.
    pub worst_error_over_gamma: f64,
}

impl CertificateCheck {
    /// Total violations (rollouts counted once per kind).
    pub fn violations(&self) -> usize {
        self.gamma_violations
            + self.safe_set_violations
            + self.radius_violations
            + self.failure_rollouts
    }
}

/// Statistics of one controller's rollouts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerSummary {
    /// Which design.
    pub kind: ControllerKind,
    /// Label.
    pub label: String,
    /// Whether Theorem 4.1 certifies it.
    pub certified: bool,
    /// Its certified `gamma`.
    pub certified_gamma: Option<f64>,
    /// The `gamma` of the safe-set statistics and where it comes from.
    pub checked_gamma: Option<f64>,
    /// Source of `checked_gamma`.
    pub gamma_source: GammaSource,
    /// Rollouts run (0 when no controller was produced).
    pub rollouts: usize,
    /// Median over rollouts of `max_k ||C xi_k - r_k||_inf`.
    pub worst_tracking_median: Option<f64>,
    /// Lower quartile.
    pub worst_tracking_q25: Option<f64>,
    /// Upper quartile.
    pub worst_tracking_q75: Option<f64>,
    /// Share of rollouts with some step outside `X_{checked_gamma}`.
    pub safe_set_exit_share: Option<f64>,
    /// `max` over rollouts and steps of `||e_k||_inf`.
    pub max_perception_error: Option<f64>,
    /// `max` over rollouts and steps of the distance to the training data.
    pub max_distance: Option<f64>,
    /// Share of rollouts that left the field of view.
    pub left_view_share: Option<f64>,
    /// Share of rollouts that stopped early.
    pub stopped_share: Option<f64>,
    /// `||Phi_xe||_L1`.
    pub phi_xe_l1: Option<f64>,
    /// Synthesis wall time (seconds).
    pub synthesis_seconds: f64,
    /// The certificate check (certified controllers only).
    pub certificate_check: Option<CertificateCheck>,
    /// Steps, over all rollouts, at which the perception map gave no measurement (the loop then
    /// applied the failure policy).
    #[serde(default)]
    pub perception_failures: usize,
    /// Share of rollouts with at least one perception failure.
    #[serde(default)]
    pub perception_failure_share: Option<f64>,
    /// Failures by kind, over all rollouts.
    #[serde(default)]
    pub failure_reasons: crate::types::FailureCounts,
    /// The map-failure rule of its certificate ([`MapFailureCheck`]; `holds = false`: the
    /// theorem's condition holds but a map failure was observed within `B`, so not certified).
    #[serde(default)]
    pub map_failures: Option<MapFailureCheck>,
}

/// Type-7 quantile of a sorted, non-empty slice.
pub fn quantile_sorted(s: &[f64], q: f64) -> f64 {
    let h = (s.len() - 1) as f64 * q;
    let j = h.floor() as usize;
    if j + 1 >= s.len() {
        return s[s.len() - 1];
    }
    s[j] + (h - j as f64) * (s[j + 1] - s[j])
}

/// Checks the certificate of a certified design against its rollouts.
pub fn certificate_check(
    record: &DesignRecord,
    task: &TaskBounds,
    traces: &[RolloutTrace],
) -> Option<CertificateCheck> {
    let gamma = record.certified_gamma()?;
    let radius_bound = record.certified_radius_bound()?;
    let mut c = CertificateCheck {
        gamma,
        radius_bound,
        rollouts_checked: 0,
        assumption_violations: 0,
        gamma_violations: 0,
        safe_set_violations: 0,
        radius_violations: 0,
        failure_rollouts: 0,
        worst_error_over_gamma: 0.0,
    };
    let tol = |v: f64| v * (1.0 + CHECK_SLACK) + CHECK_SLACK;
    for t in traces {
        if t.max_reference_step > tol(task.delta_ref) || t.max_reference_distance > tol(task.r_ref)
        {
            c.assumption_violations += 1;
            continue;
        }
        c.rollouts_checked += 1;
        let e = t.worst_perception();
        c.worst_error_over_gamma = c.worst_error_over_gamma.max(e / gamma);
        if e > tol(gamma) {
            c.gamma_violations += 1;
        }
        if t.left_safe_set() {
            c.safe_set_violations += 1;
        }
        if t.worst_distance() > tol(radius_bound) {
            c.radius_violations += 1;
        }
        if t.perception_failures > 0 {
            c.failure_rollouts += 1;
        }
    }
    Some(c)
}

/// Statistics of one controller.
pub fn summarize_controller(
    record: &DesignRecord,
    checked_gamma: Option<f64>,
    gamma_source: GammaSource,
    task: &TaskBounds,
    traces: &[RolloutTrace],
) -> ControllerSummary {
    let n = traces.len();
    let share = |f: &dyn Fn(&RolloutTrace) -> bool| {
        (n > 0).then(|| traces.iter().filter(|t| f(t)).count() as f64 / n as f64)
    };
    let mut worst: Vec<f64> = traces.iter().map(RolloutTrace::worst_tracking).collect();
    worst.sort_by(f64::total_cmp);
    let q = |p: f64| (!worst.is_empty()).then(|| quantile_sorted(&worst, p));
    let maxof = |f: &dyn Fn(&RolloutTrace) -> f64| {
        (n > 0).then(|| traces.iter().map(f).fold(0.0, f64::max))
    };
    ControllerSummary {
        kind: record.kind,
        label: record.kind.label().to_string(),
        certified: record.certified_gamma().is_some(),
        certified_gamma: record.certified_gamma(),
        checked_gamma,
        gamma_source,
        rollouts: n,
        worst_tracking_median: q(0.5),
        worst_tracking_q25: q(0.25),
        worst_tracking_q75: q(0.75),
        safe_set_exit_share: if checked_gamma.is_some() {
            share(&|t| t.left_safe_set())
        } else {
            None
        },
        max_perception_error: maxof(&|t| t.worst_perception()),
        max_distance: maxof(&|t| t.worst_distance()),
        left_view_share: share(&|t| t.left_view_at.is_some()),
        stopped_share: share(&|t| t.stopped_at.is_some()),
        phi_xe_l1: record.phi_xe_l1,
        synthesis_seconds: record.seconds,
        certificate_check: certificate_check(record, task, traces),
        perception_failures: traces.iter().map(|t| t.perception_failures).sum(),
        perception_failure_share: share(&|t| t.perception_failures > 0),
        failure_reasons: {
            let mut m = crate::types::FailureCounts::new();
            for t in traces {
                for (k, v) in &t.failure_reasons {
                    *m.entry(k.clone()).or_insert(0) += v;
                }
            }
            m
        },
        map_failures: record.map_failures,
    }
}
