//! The robust waypoint program against the independent CVXPY reference
//! (`crates/sls/tests/fixtures/robust_paper_waypoint.json`, from `tools/reference`).

use serde_json::Value;
use sightline_lti::{matrix::from_rows, Mat, StateSpace};
use sightline_robust::synthesis::*;
use sightline_robust::RobustError;
use sightline_robust::Verdict;
use sightline_sls::{synthesize, SynthesisStatus};

fn fixture() -> Value {
    let path = format!(
        "{}/../sls/tests/fixtures/robust_paper_waypoint.json",
        env!("CARGO_MANIFEST_DIR")
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn mat(v: &Value) -> Mat {
    let rows: Vec<Vec<f64>> = serde_json::from_value(v.clone()).unwrap();
    from_rows(&rows).unwrap()
}

fn problem(horizon: usize, feedthrough: bool, objective: RobustObjective) -> RobustProblem {
    let fx = fixture();
    let s = &fx["systems"]["paper-waypoint"];
    let sys =
        StateSpace::new(mat(&s["A"]), mat(&s["B"]), mat(&s["C"]), Some(mat(&s["H"]))).unwrap();
    RobustProblem {
        system: sys,
        q_sqrt: Mat::identity(4, 4),
        r_sqrt: Mat::identity(2, 2),
        horizon,
        feedthrough,
        objective,
        model: ErrorModel {
            slope: 0.25,
            r0: 0.05,
            radius: 1.0,
        },
        task: WaypointTask {
            delta_ref: 0.01,
            r_ref: 0.05,
            tracking_states: None,
        },
        search: SearchSettings::default(),
        solver: Default::default(),
    }
}

fn objective_of(kind: &str) -> RobustObjective {
    match kind {
        "l1" => RobustObjective::L1,
        "h2_squared" => RobustObjective::H2,
        other => panic!("unexpected objective {other}"),
    }
}

/// Relative agreement between two interior-point solutions (tolerance 1e-8) of equivalent
/// formulations; degenerate LP optima are accurate to ~1e-8 relative, we allow 1e-6.
const REL: f64 = 1e-6;
/// At `T = 200` the programs are four times larger and the objective is sensitive to the active
/// `gamma` row (a violation within the solvers' 1e-8 feasibility tolerance moves it): measured
/// 1.6e-6 relative on the strictly proper H2 case at `gamma = 1`, so 1e-5 there. A missing or
/// wrong row changes the objective in the 2nd-3rd digit.
const REL_T200: f64 = 1e-5;

#[test]
fn fixed_gamma_programs_match_reference() {
    let fx = fixture();
    for f in fx["fixed_gamma"].as_array().unwrap() {
        let t = f["horizon"].as_u64().unwrap() as usize;
        // T = 50 and T = 200 (issue 7, item 9: T = 200 was skipped).
        let ft = f["feedthrough"].as_bool().unwrap();
        let kind = f["objective"].as_str().unwrap();
        let gamma = f["parameters"]["gamma"].as_f64().unwrap();
        let p = problem(t, ft, objective_of(kind));
        let s = synthesize(&p.at_gamma(gamma).unwrap(), &p.solver).unwrap();
        let label = format!("T={t} ft={ft} {kind} gamma={gamma}");
        match f["status"].as_str().unwrap() {
            "infeasible" => assert_eq!(s.status, SynthesisStatus::Infeasible, "{label}"),
            "optimal" => {
                assert_eq!(s.status, SynthesisStatus::Optimal, "{label}");
                let reference = f["optimal_value"].as_f64().unwrap();
                let rel = (s.objective - reference).abs() / reference;
                let tol = if t >= 200 { REL_T200 } else { REL };
                assert!(rel < tol, "{label}: {} vs {reference}", s.objective);
            }
            other => panic!("unexpected status {other}"),
        }
    }
}

#[test]
fn gamma_min_and_search_match_or_beat_reference() {
    let fx = fixture();
    for g in fx["gamma_search"].as_array().unwrap() {
        let t = g["horizon"].as_u64().unwrap() as usize;
        if t != 50 {
            continue;
        }
        let ft = g["feedthrough"].as_bool().unwrap();
        let kind = g["objective"].as_str().unwrap();
        let p = problem(t, ft, objective_of(kind));
        let r = robust_synthesis(&p).unwrap();
        let label = format!("T={t} ft={ft} {kind}");
        assert_eq!(r.status, SynthesisStatus::Optimal, "{label}");
        // gamma_min: the reference's Dinkelbach value (sharper than its bisection bracket).
        let gm_ref = fx["gamma_min"]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x["horizon"] == g["horizon"] && x["feedthrough"] == g["feedthrough"])
            .unwrap()["gamma_min_dinkelbach"]
            .as_f64()
            .unwrap();
        let gm = r.gamma_min.unwrap();
        assert!(
            (gm - gm_ref).abs() / gm_ref < 2e-6,
            "{label}: gamma_min {gm} vs {gm_ref}"
        );
        // Close to the reference from both sides: no worse than its best (accurate to ~1e-6
        // relative), and not better by more than the search's own resolution (a program that
        // missed a constraint would be clearly better).
        let best_ref = g["best_objective"].as_f64().unwrap();
        let obj = r.objective.unwrap();
        assert!(
            obj <= best_ref * (1.0 + 1e-6),
            "{label}: {obj} vs reference {best_ref}"
        );
        assert!(
            obj >= best_ref * (1.0 - 1e-4),
            "{label}: {obj} is far below the reference {best_ref}: a constraint is missing?"
        );
        // Every constraint, recomputed from the response alone.
        let resp = r.response.as_ref().unwrap();
        let res = resp.achievability_residuals(&p.system).max();
        assert!(res <= 1e-7, "{label}: achievability residual {res}");
        let xe = sightline_sls::norms::l1(&resp.phi_xe);
        let trk = sightline_sls::norms::l1(&resp.phi_xw_h(p.system.h()));
        let (s_, r0, rad) = (p.model.slope, p.model.r0, p.model.radius);
        let (dref, rref) = (p.task.delta_ref, p.task.r_ref);
        let robustness = (s_ + r0 / rad) * xe + dref / rad * trk + rref / rad;
        assert!(robustness <= 1.0, "{label}: robustness row {robustness}");
        let g_sel = r.gamma.unwrap();
        let c = s_.max(1.0);
        let gamma_row = c * (dref * trk + rref) + r0 - g_sel * (1.0 - s_ * xe);
        assert!(
            gamma_row <= 1e-8,
            "{label}: gamma row violated by {gamma_row}"
        );
        // The search never reports a gamma below gamma_min, and records every evaluation.
        assert!(r.gamma.unwrap() > gm);
        assert!(r.search.len() < r.solves);
        assert!(r.search.iter().any(|s| s.gamma == r.gamma.unwrap()));
        // The certificate holds, and its (exact) bound is no larger than the searched gamma.
        let cert = r.certificate.as_ref().unwrap();
        assert!(
            matches!(cert.verdict, Verdict::Certified { .. }),
            "{label}: {:?}",
            cert.verdict
        );
        assert!(
            cert.gamma.unwrap() <= r.gamma.unwrap() * (1.0 + 1e-7),
            "{label}"
        );
    }
}

#[test]
fn robust_program_infeasible_at_short_horizon_with_diagnosis() {
    // The reference finds the robustness row infeasible at T = 20 for every gamma.
    let p = problem(20, false, RobustObjective::L1);
    let r = robust_synthesis(&p).unwrap();
    assert_eq!(r.status, SynthesisStatus::Infeasible);
    assert!(r.gamma.is_none() && r.response.is_none());
    let d = r.diagnosis.unwrap();
    assert!(d.contains("smallest achievable"), "{d}");
}

#[test]
fn gamma_max_below_gamma_min_is_reported() {
    let mut p = problem(50, false, RobustObjective::H2);
    p.search.gamma_max = Some(0.3);
    let r = robust_synthesis(&p).unwrap();
    assert_eq!(r.status, SynthesisStatus::Infeasible);
    assert!(r.diagnosis.unwrap().contains("gamma_max"));
}

#[test]
fn search_is_identical_for_any_thread_count() {
    let p = problem(50, true, RobustObjective::H2);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| robust_synthesis(&p).unwrap())
    };
    let (a, b) = (run(1), run(2));
    // Everything but wall times must agree bit for bit.
    let key = |r: &RobustSynthesis| {
        r.search
            .iter()
            .map(|p| {
                (
                    p.gamma.to_bits(),
                    p.objective.map(f64::to_bits),
                    p.status,
                    p.iterations,
                )
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(key(&a), key(&b));
    assert_eq!(a.gamma, b.gamma);
    assert_eq!(a.objective, b.objective);
}

#[test]
fn invalid_parameters_are_errors() {
    let mut p = problem(50, false, RobustObjective::L1);
    p.model.radius = 0.0;
    assert!(robust_synthesis(&p).is_err());
    let mut p = problem(50, false, RobustObjective::L1);
    p.model.slope = -0.1;
    assert!(robust_synthesis(&p).is_err());
    let mut p = problem(50, false, RobustObjective::L1);
    p.model.r0 = f64::NAN;
    assert!(robust_synthesis(&p).is_err());
    // Issue 7, item 8: objective_flatness was not validated (and documented as 1e-7 while the
    // default is 1e-8).
    assert_eq!(SearchSettings::default().objective_flatness, 1e-8);
    for bad in [f64::NAN, -1e-8, 1.0, f64::INFINITY] {
        let mut p = problem(50, false, RobustObjective::L1);
        p.search.objective_flatness = bad;
        assert!(
            matches!(
                p.validate(),
                Err(RobustError::InvalidParameter {
                    name: "objective_flatness",
                    ..
                })
            ),
            "objective_flatness = {bad}"
        );
    }
}

#[test]
fn nominal_designs_solve_and_are_stable() {
    let p = problem(50, false, RobustObjective::L1);
    // Nominal L1 with eps_e = R0: the same LP as the robust one without its two rows, so its
    // objective at gamma = R0 can only be lower than the robust optimum at any gamma >= R0.
    let l1 = nominal_l1(&p, 0.05).unwrap();
    let robust = robust_synthesis(&p).unwrap();
    assert_eq!(l1.status, SynthesisStatus::Optimal);
    assert!(l1.objective <= robust.objective.unwrap());
    let l1r = l1.response.as_ref().unwrap();
    assert!(l1r.achievability_residuals(&p.system).max() < 1e-7);
    // Nominal LQG: the Kalman DARE needs regularisation on this plant (H = -C^T), and the
    // closed loop is stable (the cost is finite only then) with a decayed truncated response.
    let lqg = nominal_lqg(&p, 0.05).unwrap();
    assert!(lqg.regularization > 0.0);
    assert!(lqg.objective.is_finite() && lqg.objective > 0.0);
    let ctrl = lqg.state_space.as_ref().unwrap();
    let rho = sightline_lti::closed_loop::closed_loop_spectral_radius(&p.system, ctrl).unwrap();
    assert!(rho < 1.0);
    // The LQG responses are exact impulse responses of a realisable loop: achievable.
    let lr = lqg.response.as_ref().unwrap();
    assert!(lr.achievability_residuals(&p.system).max() < 1e-9 + lqg.truncation_tail * 10.0);
    assert!(nominal_lqg(&p, 0.0).is_err());
}

#[test]
fn tracking_selection_applies_to_phi_xe_in_rows_and_certificate() {
    // Tracking only the positions: the program, the norms and the certificate use the position
    // rows of Phi_xe, which can only be smaller than all rows.
    let mut p = problem(50, false, RobustObjective::L1);
    p.task.tracking_states = Some(vec![0, 2]);
    let r = robust_synthesis(&p).unwrap();
    assert_eq!(r.status, SynthesisStatus::Optimal);
    let resp = r.response.as_ref().unwrap();
    let sel = p.selection();
    let rows: Vec<Mat> = resp.phi_xe.iter().map(|f| &sel * f).collect();
    let pos = sightline_sls::norms::l1(&rows);
    let norms = r.norms.unwrap();
    assert!((norms.phi_xe_l1 - pos).abs() <= 1e-12 * pos.max(1.0));
    assert!(pos <= resp.phi_xe_l1());
    let cert = r.certificate.unwrap();
    assert_eq!(cert.inputs.phi_xe_l1, norms.phi_xe_l1);
    assert!(
        matches!(cert.verdict, Verdict::Certified { .. }),
        "{:?}",
        cert.verdict
    );
    // The selected program is less constrained: gamma_min cannot grow.
    let all = robust_synthesis(&problem(50, false, RobustObjective::L1)).unwrap();
    assert!(r.gamma_min.unwrap() <= all.gamma_min.unwrap() * (1.0 + 1e-7));
}

#[test]
fn gamma_row_is_implied_at_and_above_gamma_cap() {
    // At gamma >= gamma_cap = c r + R0 the program without the gamma row has the same optimum,
    // and its minimiser satisfies the gamma row: the search can stop at the cap.
    let p = problem(50, false, RobustObjective::H2);
    let cap = p.gamma_cap();
    assert!((cap - (1.0 * 1.0 + 0.05)).abs() < 1e-15);
    for gamma in [cap, 1.5 * cap] {
        let with = synthesize(&p.at_gamma(gamma).unwrap(), &p.solver).unwrap();
        let mut without = p.at_gamma(gamma).unwrap();
        without.constraints.retain(|c| c.name != "gamma");
        let without = synthesize(&without, &p.solver).unwrap();
        assert!(with.status.is_optimal() && without.status.is_optimal());
        let rel = (with.objective - without.objective).abs() / without.objective;
        assert!(
            rel < 1e-6,
            "gamma {gamma}: {} vs {}",
            with.objective,
            without.objective
        );
        let row = p.gamma_constraint(gamma);
        let rep =
            sightline_sls::synthesis::evaluate_constraint(&row, without.response.as_ref().unwrap());
        assert!(
            rep.lhs <= rep.bound + 1e-9,
            "gamma row violated at {gamma}: {} > {}",
            rep.lhs,
            rep.bound
        );
    }
    // And the search result never lies above the cap.
    let r = robust_synthesis(&p).unwrap();
    assert!(r.gamma.unwrap() <= cap);
    assert!(r.search.iter().all(|s| s.gamma <= cap * (1.0 + 1e-12)));
}

/// Regression (issue 7, item 3): `nominal_l1` discarded the solver status, so a solve stopped by
/// the iteration limit surfaced as an invalid-parameter error about the horizon (and an
/// inaccurate response as a good one). The typed status is returned as is.
#[test]
fn nominal_l1_returns_the_solver_status() {
    let mut p = problem(50, false, RobustObjective::L1);
    p.solver.max_iter = 2;
    let d = nominal_l1(&p, 0.05).expect("a solver outcome is not a bad-input error");
    assert_eq!(d.status, SynthesisStatus::IterationLimit);
    assert!(d.response.is_none() && d.certificate.is_none());
    assert!(d.objective.is_nan());
    assert!(d.diagnosis.is_some());
    let ok = nominal_l1(&problem(50, false, RobustObjective::L1), 0.05).unwrap();
    assert_eq!(ok.status, SynthesisStatus::Optimal);
}

/// The closed-loop state matrix of plant and state-space controller, written out here:
/// `[[A + B D_K C, B C_K], [B_K C, A_K]]`.
fn closed_loop_a(sys: &StateSpace, k: &sightline_lti::StateSpaceController) -> Mat {
    let (n, nk) = (sys.n(), k.ak.nrows());
    let mut a = Mat::zeros(n + nk, n + nk);
    a.view_mut((0, 0), (n, n))
        .copy_from(&(sys.a() + sys.b() * &k.dk * sys.c()));
    a.view_mut((0, n), (n, nk)).copy_from(&(sys.b() * &k.ck));
    a.view_mut((n, 0), (nk, n)).copy_from(&(&k.bk * sys.c()));
    a.view_mut((n, n), (nk, nk)).copy_from(&k.ak);
    a
}

/// The nominal LQG certificate must never come from the closed-loop response cut at `T` (whose
/// tail is not small): only from infinite-horizon norms with a proven tail bound. For the
/// paper's waypoint plant no such bound exists within the limits: the process noise enters
/// the positions only (`H = -[e_1 e_3]`), so the Kalman filter's velocity gain is tiny and the
/// closed loop keeps a pole at spectral radius 0.99998 (computed here from the eigenvalues of
/// the closed-loop matrix). The design is therefore *not certified*, with that reason, and no
/// certificate of any kind is returned. The README says so ("nominal LQG is not certified").
#[test]
fn nominal_lqg_is_not_certified_without_a_proven_infinite_horizon_norm() {
    let mut p = problem(50, false, RobustObjective::L1);
    p.task.tracking_states = Some(vec![0, 2]);
    let d = nominal_lqg(&p, 0.05).unwrap();
    assert_eq!(d.status, SynthesisStatus::Optimal);
    let ctrl = d.state_space.as_ref().expect("the LQG controller");
    let rho = closed_loop_a(&p.system, ctrl)
        .complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max);
    assert!(
        (0.9999..1.0).contains(&rho),
        "spectral radius {rho}: not the near-marginal loop this test is about"
    );
    assert!(d.infinite_norms.is_none(), "a proven norm at rho = {rho}");
    assert!(
        d.certificate.is_none(),
        "a certificate without a proven norm"
    );
    let why = d.diagnosis.clone().unwrap_or_default();
    assert!(why.contains("no proven infinite-horizon norm"), "{why}");
    assert!(why.contains("spectral radius 0.9999"), "{why}");
    // The truncated response at T = 50 would have looked certifiable: its norm is far below the
    // norm of a truncation 1000 times longer (computed here from the state-space loop), so a
    // certificate from it would be wrong.
    let sel = Mat::from_fn(2, 4, |i, j| if j == 2 * i { 1.0 } else { 0.0 });
    let l1_xe = |t: usize| {
        let cl = sightline_lti::closed_loop_responses(&p.system, ctrl, t).unwrap();
        let xe: Vec<Mat> = cl.phi_xe.iter().map(|f| &sel * f).collect();
        sightline_sls::norms::l1(&xe)
    };
    let (short, long) = (l1_xe(50), l1_xe(50_000));
    assert!(short < long - 1e-6, "T = 50: {short}, T = 50000: {long}");
}

/// A nominal LQG loop that is well damped is certified over the infinite horizon: the
/// certificate's norm is at least the norm of a truncation 40 times longer than the proven
/// horizon (computed here from the state-space loop) and within the stated tail tolerance of it.
/// Process noise on every state (`H = I`) keeps the Kalman gain away from zero.
#[test]
fn nominal_lqg_certificate_uses_infinite_horizon_norms() {
    let mut p = problem(50, false, RobustObjective::L1);
    let s = &p.system;
    p.system = StateSpace::new(
        s.a().clone(),
        s.b().clone(),
        s.c().clone(),
        Some(Mat::identity(4, 4)),
    )
    .unwrap();
    p.task.tracking_states = Some(vec![0, 2]);
    let d = nominal_lqg(&p, 0.05).unwrap();
    let ctrl = d.state_space.as_ref().unwrap();
    let rho = closed_loop_a(&p.system, ctrl)
        .complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max);
    let inf = d.infinite_norms.as_ref().unwrap_or_else(|| {
        panic!(
            "no infinite-horizon norms at spectral radius {rho}: {:?}",
            d.diagnosis
        )
    });
    let cert = d
        .certificate
        .as_ref()
        .expect("a certificate from the proven norms");
    assert_eq!(cert.inputs.phi_xe_l1, inf.phi_xe_tracked.upper);
    let long = sightline_lti::closed_loop_responses(&p.system, ctrl, 40 * inf.horizon).unwrap();
    let sel = Mat::from_fn(2, 4, |i, j| if j == 2 * i { 1.0 } else { 0.0 });
    let xe: Vec<Mat> = long.phi_xe.iter().map(|f| &sel * f).collect();
    let trk: Vec<Mat> = long
        .phi_xw
        .iter()
        .map(|f| &sel * f * p.system.h())
        .collect();
    let (xe_long, trk_long) = (
        sightline_sls::norms::l1(&xe),
        sightline_sls::norms::l1(&trk),
    );
    assert!(
        cert.inputs.phi_xe_l1 >= xe_long,
        "{} < {xe_long}",
        cert.inputs.phi_xe_l1
    );
    assert!(cert.inputs.phi_xe_l1 - xe_long <= 1e-8 * xe_long.max(1.0));
    assert!(inf.phi_xw_h_tracked.upper >= trk_long);
    assert!(inf.phi_xw_h_tracked.upper - trk_long <= 1e-8 * trk_long.max(1.0));
    // The truncated response (T = 50) under-estimates the norm.
    let short = d.response.as_ref().unwrap();
    let xe_t: Vec<Mat> = short.phi_xe.iter().map(|f| &sel * f).collect();
    assert!(
        sightline_sls::norms::l1(&xe_t) <= xe_long,
        "the T = 50 truncation is longer than the infinite norm"
    );
    // The certificate is Theorem 4.1 on these norms, written out (S = 0.25, R0 = 0.05, r = 1,
    // Delta_ref = 0.01, r_ref = 0.05).
    let (a, b) = (inf.phi_xe_tracked.upper, inf.phi_xw_h_tracked.upper);
    let lhs = 0.25 * a + (0.05 * a + 0.01 * b + 0.05) / 1.0;
    assert_eq!(cert.verdict.is_certified(), lhs < 1.0, "row {lhs}");
}
