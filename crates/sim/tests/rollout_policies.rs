//! Stage 4 (`sightline_sim::rollout`) on a toy loop whose every step is recomputed here: the
//! perception-failure policies (hold the last estimate, before the first success the waypoint;
//! stop), the divergence stop, leaving the view, the held series after a stop; and the summary
//! statistics and certificate check of `sightline_sim::summary` on traces built by hand.
//!
//! The toy loop: the camera's image is the true position, the map returns it plus a fixed
//! offset except on the calls listed as failures, the reference is the straight line
//! `r_k = (0.05 k, 0)`, the controller is the static gain `u = -g (y - r)`, and the plant is the
//! double integrator `p+ = p + dt v`, `v+ = v + u` per axis. The expected series come from the
//! recursion written out in [`expected`], not from the code under test.

use rand::Rng;
use sightline_lti::{Mat, StateSpaceController};
use sightline_robust::fit::TaskBounds;
use sightline_robust::{certify, CertificateInputs, ErrorDataset, NominalCloseness, Norm, SafeSet};
use sightline_sim::config::RolloutSettings;
use sightline_sim::controllers::LoopController;
use sightline_sim::rollout::{run_rollout, RolloutSetup};
use sightline_sim::summary::{certificate_check, summarize_controller};
use sightline_sim::types::{
    Camera, FailurePolicy, Measurement, PerceptionFailure, PerceptionMap, Reference, State,
};
use sightline_sim::{ControllerKind, DesignRecord, GammaSource, RolloutTrace, SimError};

const DT: f64 = 0.1;
const OFFSET: [f64; 2] = [0.01, -0.02];

struct PositionCamera {
    view: f64,
}

impl Camera for PositionCamera {
    type Image = [f64; 2];
    fn blank_image(&self) -> [f64; 2] {
        [0.0; 2]
    }
    fn is_noisy(&self) -> bool {
        false
    }
    fn depends_on_velocity(&self) -> bool {
        false
    }
    fn in_view(&self, x: &State) -> bool {
        x[0].abs().max(x[2].abs()) <= self.view
    }
    fn capture(
        &self,
        x: &State,
        _rng: Option<&mut dyn Rng>,
        out: &mut [f64; 2],
    ) -> Result<(), SimError> {
        *out = [x[0], x[2]];
        Ok(())
    }
}

/// Fails on the calls (0-based, per rollout) in `fail`.
struct FlakyMap {
    fail: Vec<usize>,
}

impl PerceptionMap<[f64; 2]> for FlakyMap {
    type Scratch = usize;
    fn scratch(&self) -> usize {
        0
    }
    fn perceive(&self, image: &[f64; 2], calls: &mut usize) -> Result<Measurement, SimError> {
        let k = *calls;
        *calls += 1;
        if self.fail.contains(&k) {
            return Ok(Measurement::Failed(PerceptionFailure::NoMeasurement {
                reason: format!("call {k}"),
            }));
        }
        Ok(Measurement::Estimate([
            image[0] + OFFSET[0],
            image[1] + OFFSET[1],
        ]))
    }
}

struct Line;

impl Reference for Line {
    fn at(&self, k: usize) -> [f64; 2] {
        [0.05 * k as f64, 0.0]
    }
    fn period(&self) -> usize {
        usize::MAX
    }
}

fn gain(g: f64) -> LoopController {
    LoopController::StateSpace(
        StateSpaceController::new(
            Mat::zeros(1, 1),
            Mat::zeros(1, 2),
            Mat::zeros(2, 1),
            Mat::from_row_slice(2, 2, &[-g, 0.0, 0.0, -g]),
        )
        .unwrap(),
    )
}

fn safe_set() -> SafeSet {
    // Training positions along the line, errors 0: the distance to the data is |p2| for p1 in
    // [0, 5] (inf-norm, spacing 0.05).
    let xs: Vec<Vec<f64>> = (0..=100).map(|i| vec![0.05 * i as f64, 0.0]).collect();
    let es = vec![vec![0.0, 0.0]; xs.len()];
    SafeSet::new(ErrorDataset::new(&xs, &es, Norm::Inf).unwrap(), 0.1, 1.0).unwrap()
}

fn settings(steps: usize, policy: FailurePolicy) -> RolloutSettings {
    RolloutSettings {
        count: 1,
        steps,
        initial_position_perturbation: 0.0,
        reference_offset: 0.0,
        reference_noise: 0.0,
        failure_policy: policy,
        ..RolloutSettings::default()
    }
}

struct Expected {
    tracking: Vec<f64>,
    perception: Vec<f64>,
    stopped_at: Option<usize>,
    left_view_at: Option<usize>,
}

/// The loop of the module docs, from rest at `r_0`, with `policy` on the failing calls.
fn expected(
    g: f64,
    steps: usize,
    fail: &[usize],
    policy: FailurePolicy,
    view: f64,
    stop_on_left_view: bool,
) -> Expected {
    let r = |k: usize| [0.05 * k as f64, 0.0];
    let (mut p, mut v) = ([0.0f64, 0.0], [0.0f64, 0.0]);
    let mut last: Option<[f64; 2]> = None;
    let mut e = Expected {
        tracking: vec![],
        perception: vec![],
        stopped_at: None,
        left_view_at: None,
    };
    let inf = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs().max((a[1] - b[1]).abs());
    for k in 0..steps {
        if p[0].abs().max(p[1].abs()) > 1e6 {
            e.stopped_at = Some(k);
            break;
        }
        if p[0].abs().max(p[1].abs()) > view && e.left_view_at.is_none() {
            e.left_view_at = Some(k);
            if stop_on_left_view {
                e.stopped_at = Some(k);
                break;
            }
        }
        let y = if fail.contains(&k) {
            if policy == FailurePolicy::Stop {
                e.stopped_at = Some(k);
                break;
            }
            last.unwrap_or(r(k))
        } else {
            let y = [p[0] + OFFSET[0], p[1] + OFFSET[1]];
            last = Some(y);
            y
        };
        e.tracking.push(inf(p, r(k)));
        e.perception.push(inf(y, p));
        let u = [-g * (y[0] - r(k)[0]), -g * (y[1] - r(k)[1])];
        p = [p[0] + DT * v[0], p[1] + DT * v[1]];
        v = [v[0] + u[0], v[1] + u[1]];
    }
    if e.stopped_at.is_some() {
        for s in [&mut e.tracking, &mut e.perception] {
            let l = *s.last().unwrap();
            s.resize(steps, l);
        }
    }
    e
}

#[allow(clippy::too_many_arguments)]
fn run(
    g: f64,
    steps: usize,
    fail: &[usize],
    policy: FailurePolicy,
    view: f64,
    stop_on_left_view: bool,
    gamma: Option<f64>,
) -> RolloutTrace {
    let camera = PositionCamera { view };
    let map = FlakyMap {
        fail: fail.to_vec(),
    };
    let set = safe_set();
    let mut s = settings(steps, policy);
    s.stop_on_left_view = stop_on_left_view;
    let setup = RolloutSetup {
        camera: &camera,
        map: &map,
        safe_set: &set,
        reference: &Line,
        input_gain: 1.0,
        initial_state: None,
        settings: &s,
        dt: DT,
        seed: 1,
        noise_seed: 2,
    };
    run_rollout(&setup, &gain(g), gamma, 0).unwrap()
}

fn same(a: &[f64], b: &[f64], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= 1e-12 * (1.0 + y.abs()),
            "{what}[{k}]: {x} vs {y}"
        );
    }
}

#[test]
fn hold_last_feeds_the_last_estimate_and_before_any_the_waypoint() {
    let fail = [0, 1, 6, 7, 8];
    let t = run(0.3, 30, &fail, FailurePolicy::HoldLast, 100.0, false, None);
    let e = expected(0.3, 30, &fail, FailurePolicy::HoldLast, 100.0, false);
    same(&t.tracking, &e.tracking, "tracking");
    same(&t.perception, &e.perception, "perception");
    assert_eq!(t.perception_failures, 5);
    assert_eq!(t.first_failure_at, Some(0));
    assert_eq!(t.failure_reasons.get("no_measurement"), Some(&5));
    assert_eq!(t.stopped_at, None);
    // Before the first success the controller is fed r_0 = p_0: zero error recorded.
    assert_eq!(t.perception[0], 0.0);
    // A successful step records the map's offset.
    assert!(
        (t.perception[2] - 0.02).abs() < 1e-15,
        "{}",
        t.perception[2]
    );
    // A held step records the error of the value fed (the estimate of step 5).
    assert!(t.perception[7] > 0.02, "{}", t.perception[7]);
    assert!(t.in_safe_set.is_empty(), "no gamma checked");
}

#[test]
fn stop_ends_the_rollout_at_the_first_failure_and_holds_the_series() {
    let fail = [4, 9];
    let t = run(
        0.3,
        20,
        &fail,
        FailurePolicy::Stop,
        100.0,
        false,
        Some(0.05),
    );
    let e = expected(0.3, 20, &fail, FailurePolicy::Stop, 100.0, false);
    assert_eq!(t.stopped_at, Some(4));
    assert_eq!(e.stopped_at, Some(4));
    same(&t.tracking, &e.tracking, "tracking");
    same(&t.perception, &e.perception, "perception");
    assert_eq!(t.perception_failures, 1, "counted once, then stopped");
    assert_eq!(t.first_failure_at, Some(4));
    assert_eq!(t.tracking.len(), 20);
    assert_eq!(t.distance.len(), 20);
    assert_eq!(t.in_safe_set.len(), 20);
    assert!(
        t.in_safe_set[4..].iter().all(|b| !b),
        "after a stop: outside"
    );
    assert!(t.left_safe_set());
}

#[test]
fn an_unstable_loop_stops_when_it_diverges_and_leaving_the_view_is_flagged() {
    // u = +1.5 (y - r): unstable.
    let t = run(-1.5, 400, &[], FailurePolicy::HoldLast, 2.0, false, None);
    let e = expected(-1.5, 400, &[], FailurePolicy::HoldLast, 2.0, false);
    assert!(e.stopped_at.is_some(), "the recursion diverges");
    assert_eq!(t.stopped_at, e.stopped_at);
    assert_eq!(t.left_view_at, e.left_view_at);
    assert!(t.left_view_at.unwrap() < t.stopped_at.unwrap());
    same(&t.tracking, &e.tracking, "tracking");
    // With stop_on_left_view the rollout ends where it leaves the view.
    let t = run(-1.5, 400, &[], FailurePolicy::HoldLast, 2.0, true, None);
    let e = expected(-1.5, 400, &[], FailurePolicy::HoldLast, 2.0, true);
    assert_eq!(t.stopped_at, e.left_view_at);
    assert_eq!(t.left_view_at, e.left_view_at);
    same(
        &t.tracking,
        &e.tracking,
        "tracking (stopped on leaving the view)",
    );
}

fn trace(tracking: Vec<f64>, perception: Vec<f64>, distance: Vec<f64>) -> RolloutTrace {
    let n = tracking.len();
    RolloutTrace {
        index: 0,
        tracking,
        perception,
        distance,
        in_safe_set: vec![true; n],
        left_view_at: None,
        stopped_at: None,
        max_reference_step: 0.01,
        max_reference_distance: 0.01,
        perception_failures: 0,
        first_failure_at: None,
        failure_reasons: Default::default(),
    }
}

/// A record certified with `gamma = (S n + R0) / (1 - S a)` for `S = 0.1`, `R0 = 0.01`,
/// `r = 1`, `a = ||Phi_xe|| = 2`, nominal closeness `n = 0.05 * 1 + 0.02 = 0.07` (Delta_ref 0.05,
/// r_ref 0.02): `gamma = 0.017 / 0.8 = 0.02125`, radius bound `(n + R0 a) / (1 - S a) = 0.1125`.
fn record() -> DesignRecord {
    let cert = certify(&CertificateInputs {
        slope: 0.1,
        r0: 0.01,
        radius: 1.0,
        phi_xe_l1: 2.0,
        closeness: NominalCloseness::Tracking {
            delta_ref: 0.05,
            r_ref: 0.02,
            phi_xw_h_tracking_l1: 1.0,
        },
    })
    .unwrap();
    assert!((cert.gamma.unwrap() - 0.02125).abs() < 1e-15);
    assert!((cert.radius_bound.unwrap() - 0.1125).abs() < 1e-15);
    let mut v = serde_json::json!({
        "kind": "robust_l1",
        "status": "optimal",
        "objective": 1.0,
        "gamma_searched": 0.02,
        "gamma_min": 0.01,
        "certificate": null,
        "phi_xe_l1": 2.0,
        "phi_xe_full_l1": 2.0,
        "search": [],
        "solves": 1,
        "eps_e": null,
        "structure": null,
        "diagnosis": null,
        "seconds": 0.0,
    });
    v["certificate"] = serde_json::to_value(&cert).unwrap();
    let mut r: DesignRecord = serde_json::from_value(v).expect("a design record");
    r.kind = ControllerKind::RobustL1;
    r
}

fn task(delta_ref: f64, r_ref: f64) -> TaskBounds {
    TaskBounds {
        nominal_step: delta_ref,
        nominal_distance: r_ref,
        start_distance: 0.0,
        delta_ref,
        r_ref,
    }
}

#[test]
fn the_certificate_check_counts_each_kind_of_violation_and_skips_foreign_references() {
    let rec = record();
    let (g, b) = (0.02125, 0.1125);
    let ok = trace(vec![0.1; 3], vec![0.5 * g; 3], vec![0.5 * b; 3]);
    let mut above_gamma = ok.clone();
    above_gamma.perception[1] = g * (1.0 + 1e-6);
    let mut at_gamma = ok.clone();
    at_gamma.perception[2] = g; // exactly at the bound: not a violation
    let mut outside = ok.clone();
    outside.in_safe_set[0] = false;
    let mut far = ok.clone();
    far.distance[2] = b * 1.01;
    let mut foreign = above_gamma.clone();
    foreign.max_reference_step = 0.06; // beyond Delta_ref = 0.05: outside the assumptions
    let traces = vec![ok, above_gamma, at_gamma, outside, far, foreign];
    let c = certificate_check(&rec, &task(0.05, 0.02), &traces).unwrap();
    assert_eq!(c.gamma, g);
    assert_eq!(c.radius_bound, b);
    assert_eq!(c.rollouts_checked, 5);
    assert_eq!(c.assumption_violations, 1);
    assert_eq!(c.gamma_violations, 1);
    assert_eq!(c.safe_set_violations, 1);
    assert_eq!(c.radius_violations, 1);
    assert_eq!(c.violations(), 3);
    assert!((c.worst_error_over_gamma - (1.0 + 1e-6)).abs() < 1e-12);
    // An uncertified record has no check.
    let mut un = rec.clone();
    un.certificate = None;
    assert!(certificate_check(&un, &task(0.05, 0.02), &traces).is_none());
}

#[test]
fn controller_summary_statistics_by_hand() {
    let rec = record();
    // Worst tracking 0.1, 0.4, 0.2, 0.3 (sorted 0.1 0.2 0.3 0.4): type-7 quartiles 0.175,
    // median 0.25, upper quartile 0.325.
    let mut ts: Vec<RolloutTrace> = [0.1, 0.4, 0.2, 0.3]
        .iter()
        .map(|&w| {
            trace(
                vec![0.0, w, 0.5 * w],
                vec![0.001, 0.002, 0.0],
                vec![0.01, 0.03, 0.02],
            )
        })
        .collect();
    ts[1].left_view_at = Some(1);
    ts[1].stopped_at = Some(2);
    ts[2].in_safe_set[1] = false;
    ts[3].perception[0] = 0.004;
    ts[3].perception_failures = 3;
    ts[3].failure_reasons.insert("too_few_inliers".into(), 2);
    ts[3].failure_reasons.insert("no_measurement".into(), 1);
    ts[0].perception_failures = 1;
    ts[0].failure_reasons.insert("no_measurement".into(), 1);
    let s = summarize_controller(
        &rec,
        Some(0.02125),
        GammaSource::OwnCertificate,
        &task(0.05, 0.02),
        &ts,
    );
    assert_eq!(s.rollouts, 4);
    assert!(s.certified);
    assert_eq!(s.certified_gamma, Some(0.02125));
    let close = |a: Option<f64>, b: f64| (a.unwrap() - b).abs() < 1e-12;
    assert!(
        close(s.worst_tracking_median, 0.25),
        "{:?}",
        s.worst_tracking_median
    );
    assert!(
        close(s.worst_tracking_q25, 0.175),
        "{:?}",
        s.worst_tracking_q25
    );
    assert!(
        close(s.worst_tracking_q75, 0.325),
        "{:?}",
        s.worst_tracking_q75
    );
    assert_eq!(s.safe_set_exit_share, Some(0.25));
    assert_eq!(s.left_view_share, Some(0.25));
    assert_eq!(s.stopped_share, Some(0.25));
    assert_eq!(s.max_perception_error, Some(0.004));
    assert_eq!(s.max_distance, Some(0.03));
    assert_eq!(s.perception_failures, 4);
    assert_eq!(s.perception_failure_share, Some(0.5));
    assert_eq!(s.failure_reasons.get("no_measurement"), Some(&2));
    assert_eq!(s.failure_reasons.get("too_few_inliers"), Some(&2));
    assert_eq!(s.phi_xe_l1, Some(2.0));
    let check = s.certificate_check.unwrap();
    assert_eq!(check.safe_set_violations, 1);
    // The certificate does not cover frames the map failed on: each of the two rollouts with a
    // perception failure is a violation of a certified design too.
    assert_eq!(check.failure_rollouts, 2);
    assert_eq!(check.violations(), 3);
    // Without a checked gamma the safe-set share is n/a; without rollouts every share is.
    let s = summarize_controller(&rec, None, GammaSource::None, &task(0.05, 0.02), &ts);
    assert_eq!(s.safe_set_exit_share, None);
    let s = summarize_controller(&rec, None, GammaSource::None, &task(0.05, 0.02), &[]);
    assert_eq!(s.rollouts, 0);
    assert_eq!(s.worst_tracking_median, None);
    assert_eq!(s.left_view_share, None);
    assert_eq!(s.max_perception_error, None);
    assert_eq!(s.perception_failure_share, None);
}
