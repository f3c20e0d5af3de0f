//! The known-reference and two-degree-of-freedom certificates, and the double integrator's
//! structural lower bounds, against closed forms and time-domain simulation.

use sightline_lti::{
    double_integrator, tracking_error_form, Controller, InputScaling, Mat, StateSpace,
};
use sightline_robust::reference::*;
use sightline_robust::synthesis::*;
use sightline_sls::problem::{Block, Objective, SynthesisProblem};
use sightline_sls::realize::FirController;
use sightline_sls::{synthesize, FirResponse, SolverSettings};

fn plant() -> StateSpace {
    tracking_error_form(&double_integrator(2, 0.1, InputScaling::Dt).unwrap()).unwrap()
}

fn positions() -> Option<Vec<usize>> {
    Some(vec![0, 2])
}

fn sel() -> Mat {
    let mut s = Mat::zeros(2, 4);
    s[(0, 0)] = 1.0;
    s[(1, 2)] = 1.0;
    s
}

fn lp_min(block: Block, horizon: usize) -> (f64, FirResponse) {
    let sp = SynthesisProblem::new(plant(), horizon, false, Objective::L1(block), vec![]).unwrap();
    let s = synthesize(&sp, &SolverSettings::default()).unwrap();
    assert!(s.status.has_solution(), "{:?}", s.status);
    (s.objective, s.response.unwrap())
}

fn l1_rows(taps: &[Mat]) -> f64 {
    // Independent of sightline_sls::norms: max over rows of the sum over taps and columns.
    let rows = taps[0].nrows();
    (0..rows)
        .map(|i| {
            taps.iter()
                .map(|f| (0..f.ncols()).map(|j| f[(i, j)].abs()).sum::<f64>())
                .sum::<f64>()
        })
        .fold(0.0, f64::max)
}

/// g(1) = g(2) = g(3) = 1 and sum_t g(t) = 0 on the position-from-position response.
fn check_g(resp: &FirResponse, tol: f64) {
    for axis in [0, 2] {
        let g: Vec<f64> = resp.phi_xw.iter().map(|f| f[(axis, axis)]).collect();
        for (t, gt) in g.iter().enumerate().take(4).skip(1) {
            assert!((gt - 1.0).abs() < tol, "g({t}) = {gt}");
        }
        let sum: f64 = g.iter().sum();
        assert!(sum.abs() < 1e3 * tol, "sum g = {sum}");
    }
}

#[test]
fn waypoint_lag_is_at_least_six_for_every_design() {
    let sys = plant();
    for horizon in [8, 20, 40] {
        let block = Block::phi_xw_h(&sel(), sys.h(), 2, 2);
        let (v, resp) = lp_min(block, horizon);
        check_g(&resp, 1e-7);
        assert!(v >= WAYPOINT_LAG_LOWER_BOUND - 1e-6, "T = {horizon}: {v}");
        // The minimum is attained (g = 1, 1, 1, then -3 spread out): the bound is tight.
        assert!(v <= WAYPOINT_LAG_LOWER_BOUND + 1e-5, "T = {horizon}: {v}");
        let trk: Vec<Mat> = resp.phi_xw.iter().map(|f| sel() * f * sys.h()).collect();
        assert!((l1_rows(&trk) - v).abs() < 1e-5);
    }
}

#[test]
fn a_riccati_closed_loop_obeys_the_same_bound() {
    // An IIR design found by Riccati equations, not by the programs under test.
    let sys = plant();
    let q = Mat::identity(4, 4);
    let r = Mat::identity(2, 2);
    let sw = Mat::identity(4, 4) * 1e-2;
    let v = Mat::identity(2, 2) * 1e-2;
    let haug = StateSpace::new(
        sys.a().clone(),
        sys.b().clone(),
        sys.c().clone(),
        Some(Mat::identity(4, 4)),
    )
    .unwrap();
    let lqg = sightline_lti::lqg_predictor(&haug, &q, &r, &sw, &v).unwrap();
    let ctrl = lqg.controller();
    let cl = sightline_lti::closed_loop_responses(&sys, &ctrl, 2000).unwrap();
    let tail = sightline_lti::matrix::max_abs(&cl.phi_xw[2000]);
    assert!(tail < 1e-9, "{tail}");
    let resp = FirResponse {
        horizon: 2000,
        feedthrough: false,
        phi_xw: cl.phi_xw,
        phi_xe: cl.phi_xe,
        phi_uw: cl.phi_uw,
        phi_ue: cl.phi_ue,
    };
    check_g(&resp, 1e-9);
    let trk: Vec<Mat> = resp.phi_xw.iter().map(|f| sel() * f * sys.h()).collect();
    assert!(l1_rows(&trk) >= 6.0 - 1e-6);
    let xe: Vec<Mat> = resp.phi_xe.iter().map(|f| sel() * f).collect();
    assert!(l1_rows(&xe) >= 1.0);
}

#[test]
fn position_error_gain_is_at_least_one_plus_six_over_t_minus_three() {
    let (n, m, p) = (4, 2, 2);
    let mut left = Mat::zeros(2, n + m);
    left.view_mut((0, 0), (2, n)).copy_from(&sel());
    let mut right = Mat::zeros(n + p, p);
    right.view_mut((n, 0), (p, p)).fill_with_identity();
    for horizon in [6, 13, 33] {
        let (v, _) = lp_min(Block::new("xe", left.clone(), right.clone()), horizon);
        let bound = position_error_gain_lower_bound(horizon).unwrap();
        assert!(v >= bound - 1e-6, "T = {horizon}: {v} < {bound}");
    }
    assert_eq!(position_error_gain_lower_bound(3), None);
    assert!((position_error_gain_lower_bound(203).unwrap() - 1.03).abs() < 1e-12);
}

fn mat_vec(m: &Mat, v: &[f64]) -> Vec<f64> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)] * v[j]).sum())
        .collect()
}

/// A stabilising FIR response of horizon `t`: the nominal L1 design of a plain problem.
fn some_design(horizon: usize) -> FirResponse {
    let sys = plant();
    let sp = SynthesisProblem::new(
        sys.clone(),
        horizon,
        false,
        Objective::L1(Block::weighted(
            &Mat::identity(4, 4),
            &Mat::identity(2, 2),
            &(sys.h() * 0.1),
            &(Mat::identity(2, 2) * 0.01),
        )),
        vec![],
    )
    .unwrap();
    synthesize(&sp, &SolverSettings::default())
        .unwrap()
        .response
        .unwrap()
}

fn circle(len: usize, radius: f64) -> Vec<Vec<f64>> {
    (0..len)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / len as f64;
            vec![radius * a.cos(), radius * a.sin()]
        })
        .collect()
}

#[test]
fn known_reference_nominal_matches_a_time_domain_simulation() {
    let sys = plant();
    let resp = some_design(25);
    let reference = KnownReference {
        points: circle(40, 1.0),
        periodic: true,
        noise: 0.0,
        offset: 0.0,
    };
    let x0 = [0.05, -0.2, 0.03, 0.1];
    let pred =
        known_reference_nominal(&sys, &resp, positions().as_deref(), &reference, &x0).unwrap();
    assert_eq!(pred.len(), 25 + 40);
    // The true double integrator driven by the FIR controller on y - r.
    let plant_xi = double_integrator(2, 0.1, InputScaling::Dt).unwrap();
    let mut ctrl = FirController::new(&resp);
    let c = |k: usize| reference.points[k % 40].clone();
    let mut xi = vec![x0[0] + c(0)[0], x0[1], x0[2] + c(0)[1], x0[3]];
    let mut u = vec![0.0; 2];
    for (k, pk) in pred.iter().enumerate() {
        let pos = [xi[0], xi[2]];
        assert!(
            (pos[0] - pk[0]).abs() < 1e-9 && (pos[1] - pk[1]).abs() < 1e-9,
            "step {k}: simulated {pos:?}, predicted {pk:?}"
        );
        let y = [xi[0] - c(k)[0], xi[2] - c(k)[1]];
        ctrl.step(&y, &mut u);
        let next = mat_vec(plant_xi.a(), &xi);
        let bu = mat_vec(plant_xi.b(), &u);
        xi = next.iter().zip(bu).map(|(a, b)| a + b).collect();
    }
    // Periodic after T steps: steps T..T+L of the periodic evaluation equal steps T+L..T+2L of
    // the same circle given as three laps without the periodic flag.
    let laps = KnownReference {
        points: (0..120).map(|k| reference.points[k % 40].clone()).collect(),
        periodic: false,
        ..reference.clone()
    };
    let long = known_reference_nominal(&sys, &resp, positions().as_deref(), &laps, &x0).unwrap();
    for k in 25..65 {
        for i in 0..2 {
            assert!((long[k + 40][i] - pred[k][i]).abs() < 1e-12, "step {k}");
        }
    }
}

/// Adversarial errors: push each axis away from its assigned training point by `R0 + S d`.
fn worst_case_errors(dev: &[f64], r0: f64, s: f64) -> Vec<f64> {
    let d = dev.iter().map(|v| v.abs()).fold(0.0, f64::max);
    dev.iter()
        .map(|v| if *v >= 0.0 { r0 + s * d } else { -(r0 + s * d) })
        .collect()
}

#[test]
fn two_dof_certificate_holds_against_adversarial_errors_from_box_corners() {
    let sys = plant();
    let len = 60;
    // A plan along a circle: positions c_k, velocities by differences, u_ff from the dynamics.
    let c = circle(len, 2.0);
    let dt = 0.1;
    let states: Vec<Vec<f64>> = (0..len)
        .map(|k| {
            let (a, b) = (&c[k], &c[(k + 1) % len]);
            vec![a[0], (b[0] - a[0]) / dt, a[1], (b[1] - a[1]) / dt]
        })
        .collect();
    // The plant follows it exactly: x(k+1) = A x(k) + B u_ff(k) with u_ff = dv / dt^2.
    for k in 0..len {
        let (x, xn) = (&states[k], &states[(k + 1) % len]);
        let ax = mat_vec(sys.a(), x);
        let u = [(xn[1] - x[1]) / dt, (xn[3] - x[3]) / dt];
        let bu = mat_vec(sys.b(), &u);
        for i in 0..4 {
            assert!((ax[i] + bu[i] - xn[i]).abs() < 1e-9);
        }
    }
    let plan = PlanTrajectory {
        states,
        periodic: true,
    };
    let base = RobustProblem {
        system: sys.clone(),
        q_sqrt: Mat::identity(4, 4),
        r_sqrt: Mat::identity(2, 2),
        horizon: 30,
        feedthrough: false,
        objective: RobustObjective::L1,
        model: ErrorModel {
            slope: 0.3,
            r0: 0.01,
            radius: 0.5,
        },
        task: WaypointTask {
            delta_ref: 0.0,
            r_ref: 0.0,
            tracking_states: positions(),
        },
        search: SearchSettings::default(),
        solver: Default::default(),
    };
    // Training points: the plan's positions shifted by 1 cm (so the plan distance is 1 cm).
    let training: Vec<Vec<f64>> = c.iter().map(|p| vec![p[0] + 0.01, p[1]]).collect();
    let pos = plan_positions(&sys, 30, positions().as_deref(), &plan).unwrap();
    let assignment = assign_nearest(&training, &pos).unwrap();
    let start = StartSet::new(vec![0.0; 4], vec![0.02, 0.05, 0.02, 0.05]).unwrap();
    let out = two_dof_synthesis(&base, &plan, &start, &assignment).unwrap();
    let cert = out.certificate.expect("a response");
    assert!(cert.certificate.verdict.is_certified(), "{cert:?}");
    let big_b = cert.certificate.radius_bound.unwrap();
    let gamma = cert.certificate.gamma.unwrap();
    assert!(big_b <= 0.5 + 1e-9);
    // The exact nu is below the surrogate's conservative value.
    let sur = out.synthesis.certificate.as_ref().unwrap();
    assert!(cert.closeness.nu <= sur.nominal_closeness + 1e-9);
    assert!((cert.closeness.nominal - 0.01).abs() < 1e-9);
    // B and gamma by hand.
    let x = sightline_sls::norms::l1(
        &out.synthesis
            .response
            .as_ref()
            .unwrap()
            .phi_xe
            .iter()
            .map(|f| sel() * f)
            .collect::<Vec<_>>(),
    );
    let (s, r0, nu) = (0.3, 0.01, cert.closeness.nu);
    assert!((big_b - (nu + r0 * x) / (1.0 - s * x)).abs() < 1e-12);
    assert!((gamma - (s * nu + r0) / (1.0 - s * x)).abs() < 1e-12);

    // Roll out the deviation loop from every corner of the box with adversarial errors.
    let resp = out.synthesis.response.unwrap();
    let mut worst: f64 = 0.0;
    for corner in 0..16u32 {
        let dx0: Vec<f64> = (0..4)
            .map(|j| {
                let b = start.half_width[j];
                if (corner >> j) & 1 == 1 {
                    b
                } else {
                    -b
                }
            })
            .collect();
        let mut ctrl = FirController::new(&resp);
        let mut dx = dx0.clone();
        let mut u = vec![0.0; 2];
        for k in 0..200 {
            let p_plan = mat_vec(&sel(), &plan.states[k % len]);
            let xd = &assignment[if k < 30 + len { k } else { 30 + (k - 30) % len }];
            let p_true: Vec<f64> = (0..2)
                .map(|i| p_plan[i] + mat_vec(&sel(), &dx)[i])
                .collect();
            let dev: Vec<f64> = (0..2).map(|i| p_true[i] - xd[i]).collect();
            let d = dev.iter().map(|v| v.abs()).fold(0.0, f64::max);
            assert!(
                d <= big_b + 1e-9,
                "corner {corner} step {k}: {d} > B = {big_b}"
            );
            worst = worst.max(d);
            let e = worst_case_errors(&dev, r0, s);
            assert!(e.iter().all(|v| v.abs() <= gamma + 1e-9));
            let y: Vec<f64> = (0..2).map(|i| mat_vec(sys.c(), &dx)[i] + e[i]).collect();
            ctrl.step(&y, &mut u);
            let ax = mat_vec(sys.a(), &dx);
            let bu = mat_vec(sys.b(), &u);
            dx = ax.iter().zip(bu).map(|(a, b)| a + b).collect();
        }
    }
    // The attack reaches a good part of the bound (it is not vacuous).
    assert!(worst >= 0.3 * big_b, "worst {worst}, B {big_b}");
}

#[test]
fn the_nominal_deviation_is_the_start_response() {
    // Index convention: dx_k = Phi_xw(k+1) dx_0 for the loop started at dx_0, controller at rest.
    let sys = plant();
    let resp = some_design(12);
    let dx0 = [0.1, -0.3, 0.2, 0.05];
    let mut ctrl = FirController::new(&resp);
    let mut dx = dx0.to_vec();
    let mut u = vec![0.0; 2];
    for k in 0..20 {
        let pred = if k < 12 {
            mat_vec(&resp.phi_xw[k + 1], &dx0)
        } else {
            vec![0.0; 4]
        };
        for i in 0..4 {
            assert!((pred[i] - dx[i]).abs() < 1e-9, "step {k}");
        }
        let y = mat_vec(sys.c(), &dx);
        ctrl.step(&y, &mut u);
        let ax = mat_vec(sys.a(), &dx);
        let bu = mat_vec(sys.b(), &u);
        dx = ax.iter().zip(bu).map(|(a, b)| a + b).collect();
    }
}

#[test]
fn known_reference_worst_case_terms() {
    let sys = plant();
    let resp = some_design(15);
    let reference = KnownReference {
        points: circle(30, 1.0),
        periodic: true,
        noise: 0.01,
        offset: 0.02,
    };
    let start = StartSet::new(vec![0.0; 4], vec![0.01, 0.0, 0.01, 0.0]).unwrap();
    let nominal = known_reference_nominal(
        &sys,
        &resp,
        positions().as_deref(),
        &reference,
        &start.centre,
    )
    .unwrap();
    let assignment = assign_nearest(&reference.points, &nominal).unwrap();
    let b = known_reference_closeness(
        &sys,
        &resp,
        positions().as_deref(),
        &reference,
        &start,
        &assignment,
    )
    .unwrap();
    // The start-box term at step 0 is exactly b (Phi_xw(1) = I on the positions).
    assert!(b.start >= 0.01 - 1e-12);
    assert_eq!(b.offset, 0.02);
    // The noise response G(s) = P (Phi_xw(s+1) - Phi_xw(s)) H, G(0) = I + P Phi_xw(1) H = 0 (the
    // position does not move instantly): on each axis G(s) = g(s) - g(s+1), so its L1 norm is the
    // total variation of g, at least |g(3) - g(T+1)| + 2 |min g| >= 1 (module docs).
    let g: Vec<f64> = resp.phi_xw.iter().map(|f| f[(0, 0)]).collect();
    let tv: f64 = (0..=15)
        .map(|s| (g.get(s + 1).copied().unwrap_or(0.0) - g[s]).abs())
        .sum::<f64>()
        - (g[1] - g[0]).abs();
    assert!(
        (b.noise - 0.01 * tv).abs() < 1e-12,
        "{} vs {}",
        b.noise,
        0.01 * tv
    );
    assert!(tv >= 1.0);
    assert!(b.nu <= b.nominal + b.start + b.noise + b.offset + 1e-12);
    assert!(b.nu >= b.nominal);
    // Simulated with a constant offset and no noise: the nominal distance plus the offset.
    let worst_nom = nominal
        .iter()
        .zip(&assignment)
        .map(|(p, x)| (p[0] - x[0]).abs().max((p[1] - x[1]).abs()))
        .fold(0.0, f64::max);
    assert!((worst_nom - b.nominal).abs() < 1e-12);
}

#[test]
fn bad_inputs_are_named() {
    let sys = plant();
    let resp = some_design(8);
    let mut reference = KnownReference {
        points: vec![vec![0.0, 0.0], vec![1.0, f64::NAN]],
        periodic: false,
        noise: 0.0,
        offset: 0.0,
    };
    let e = known_reference_nominal(&sys, &resp, positions().as_deref(), &reference, &[0.0; 4])
        .unwrap_err()
        .to_string();
    assert!(e.contains("reference point") && e.contains("NaN"), "{e}");
    reference.points = vec![vec![0.0, 0.0, 0.0]];
    let e = known_reference_nominal(&sys, &resp, positions().as_deref(), &reference, &[0.0; 4])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("reference point") && e.contains("expected 2"),
        "{e}"
    );
    let e = StartSet::new(vec![0.0; 4], vec![0.1, -1.0, 0.0, 0.0])
        .unwrap_err()
        .to_string();
    assert!(e.contains("start_set.half_width"), "{e}");
}

/// The two-degree-of-freedom setup of the box-corner test: a plan along a circle of 60 steps,
/// training points 1 cm off it, start box of 2 cm in position and 5 cm/s in velocity.
fn two_dof_setup(
    slope: f64,
) -> (
    RobustProblem,
    PlanTrajectory,
    StartSet,
    Vec<Vec<f64>>,
    TwoDofSynthesis,
) {
    let sys = plant();
    let len = 60;
    let c = circle(len, 2.0);
    let dt = 0.1;
    let states: Vec<Vec<f64>> = (0..len)
        .map(|k| {
            let (a, b) = (&c[k], &c[(k + 1) % len]);
            vec![a[0], (b[0] - a[0]) / dt, a[1], (b[1] - a[1]) / dt]
        })
        .collect();
    let plan = PlanTrajectory {
        states,
        periodic: true,
    };
    let base = RobustProblem {
        system: sys.clone(),
        q_sqrt: Mat::identity(4, 4),
        r_sqrt: Mat::identity(2, 2),
        horizon: 30,
        feedthrough: false,
        objective: RobustObjective::L1,
        model: ErrorModel {
            slope,
            r0: 0.01,
            radius: 0.5,
        },
        task: WaypointTask {
            delta_ref: 0.0,
            r_ref: 0.0,
            tracking_states: positions(),
        },
        search: SearchSettings::default(),
        solver: Default::default(),
    };
    let training: Vec<Vec<f64>> = c.iter().map(|p| vec![p[0] + 0.01, p[1]]).collect();
    let pos = plan_positions(&sys, 30, positions().as_deref(), &plan).unwrap();
    let assignment = assign_nearest(&training, &pos).unwrap();
    let start = StartSet::new(vec![0.0; 4], vec![0.02, 0.05, 0.02, 0.05]).unwrap();
    let out = two_dof_synthesis(&base, &plan, &start, &assignment).unwrap();
    (base, plan, start, assignment, out)
}

#[test]
fn the_plan_audit_finds_no_violation_and_reaches_a_good_part_of_the_bound() {
    let (base, plan, start, assignment, out) = two_dof_setup(0.3);
    let cert = out.certificate.expect("a response");
    assert!(cert.certificate.verdict.is_certified());
    let resp = out.synthesis.response.unwrap();
    let rep = audit_plan_certificate(&base, &resp, &plan, &start, &assignment, &cert, 40, 1e-9)
        .unwrap()
        .expect("certified");
    assert!(!rep.violation, "{rep:?}");
    assert!(!rep.escaped);
    assert_eq!(rep.steps, 30 + 60);
    // 41 targets x 2 rows x 2 signs, plus 16 corners x 2 signs for the worst target.
    assert!(rep.runs >= 2 * 2 * 40 + 32, "{}", rep.runs);
    assert!(rep.worst_over_bound <= 1.0 + 1e-9);
    assert!(rep.worst_over_bound >= 0.3, "{rep:?}");
    assert!(rep.worst_error_over_gamma <= 1.0 + 1e-9);
    // The worst error is R0 + S * (the worst distance): the adversary plays the model's edge.
    assert!((rep.worst_error - (0.01 + 0.3 * rep.worst_distance)).abs() < 1e-12);
}

#[test]
fn the_plan_audit_breaks_a_certificate_computed_with_too_small_a_slope() {
    // Negative control: the response and its adversary under S = 0.3, the certificate computed
    // for S = 0 (B = nu + R0 ||P Phi_xe||): the audit must report a violation.
    let (base, plan, start, assignment, out) = two_dof_setup(0.3);
    let resp = out.synthesis.response.unwrap();
    let mut wrong = base.clone();
    wrong.model.slope = 0.0;
    let bad = certify_response_two_dof(&wrong, &resp, &plan, &start, &assignment).unwrap();
    assert!(bad.certificate.verdict.is_certified());
    let rep = audit_plan_certificate(&base, &resp, &plan, &start, &assignment, &bad, 40, 1e-9)
        .unwrap()
        .expect("certified");
    assert!(rep.violation, "{rep:?}");
    assert!(rep.worst_over_bound > 1.0, "{rep:?}");
}
