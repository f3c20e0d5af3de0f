//! Optimal values against an independent implementation (CVXPY + Clarabel, with the full
//! redundant set of achievability constraints; `tools/reference/sls_reference.py`), and the
//! H2 FIR optimum against infinite-horizon LQG costs computed with scipy's DARE solver.

use serde_json::Value;
use sightline_lti::{matrix::from_rows, Mat, StateSpace};
use sightline_sls::problem::{psd_sqrt, Block, NormConstraint, Objective, SynthesisProblem};
use sightline_sls::{synthesize, SolverSettings, SynthesisStatus};

fn load(name: &str) -> Value {
    let path = format!("{}/tests/fixtures/{name}", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn mat(v: &Value) -> Mat {
    let rows: Vec<Vec<f64>> = serde_json::from_value(v.clone()).unwrap();
    from_rows(&rows).unwrap()
}

struct Sys {
    sys: StateSpace,
    q: Mat,
    r: Mat,
}

fn system(v: &Value) -> Sys {
    let sys =
        StateSpace::new(mat(&v["A"]), mat(&v["B"]), mat(&v["C"]), Some(mat(&v["H"]))).unwrap();
    Sys {
        sys,
        q: mat(&v["Q"]),
        r: mat(&v["R"]),
    }
}

fn weighted(s: &Sys, eps_w: f64, eps_e: f64) -> Block {
    Block::weighted(
        &psd_sqrt("Q", &s.q, false).unwrap(),
        &psd_sqrt("R", &s.r, true).unwrap(),
        &(s.sys.h() * eps_w),
        &(Mat::identity(s.sys.p(), s.sys.p()) * eps_e),
    )
}

/// Relative agreement expected between two interior-point solutions at tolerance 1e-8 on
/// different (but equivalent) formulations: L1 optima are degenerate LPs whose objective is
/// accurate to ~1e-8 relative; we allow 1e-6.
const REL_TOL: f64 = 1e-6;

fn check(name: &str, ours: f64, reference: f64) {
    let rel = (ours - reference).abs() / reference.abs().max(1.0);
    assert!(
        rel < REL_TOL,
        "{name}: ours {ours} vs reference {reference} (rel {rel:.2e})"
    );
}

fn run_nominal(file: &str) {
    let fx = load(file);
    let systems = fx["systems"].as_object().unwrap();
    for p in fx["problems"].as_array().unwrap() {
        let s = system(&systems[p["system"].as_str().unwrap()]);
        let t = p["horizon"].as_u64().unwrap() as usize;
        let ft = p["feedthrough"].as_bool().unwrap();
        let eps_w = p["parameters"]["eps_w"].as_f64().unwrap();
        let eps_e = p["parameters"]["eps_e"].as_f64().unwrap();
        let w = weighted(&s, eps_w, eps_e);
        let kind = p["objective"].as_str().unwrap();
        let obj = match kind {
            "l1" => Objective::L1(w),
            "h2_squared" => Objective::H2Squared(w),
            other => panic!("unexpected objective {other}"),
        };
        let prob = SynthesisProblem::new(s.sys.clone(), t, ft, obj, vec![]).unwrap();
        let r = synthesize(&prob, &SolverSettings::default()).unwrap();
        let label = format!("{file} T={t} ft={ft} {kind}");
        assert_eq!(r.status, SynthesisStatus::Optimal, "{label}");
        check(&label, r.objective, p["optimal_value"].as_f64().unwrap());
        // L1 optima need not be unique, so sub-block norms are compared for H2 only (strictly
        // convex in the free parameters: a unique optimum).
        if kind == "h2_squared" {
            check(
                &format!("{label} phi_xe_l1"),
                r.response.as_ref().unwrap().phi_xe_l1(),
                p["phi_xe_l1"].as_f64().unwrap(),
            );
        }
    }
}

#[test]
fn nominal_paper_waypoint_matches_reference() {
    run_nominal("nominal_paper_waypoint.json");
}

#[test]
fn nominal_di_full_matches_reference() {
    run_nominal("nominal_di_full.json");
}

#[test]
fn nominal_random_3_matches_reference() {
    run_nominal("nominal_random_3.json");
}

#[test]
fn phi_xe_constrained_problems_match_reference() {
    let fx = load("nominal_paper_waypoint.json");
    let systems = fx["systems"].as_object().unwrap();
    for p in fx["phi_xe_constrained_problems"].as_array().unwrap() {
        let s = system(&systems[p["system"].as_str().unwrap()]);
        let (n, m, pp) = (s.sys.n(), s.sys.m(), s.sys.p());
        let t = p["horizon"].as_u64().unwrap() as usize;
        let ft = p["feedthrough"].as_bool().unwrap();
        let label = format!("T={t} ft={ft} {}", p["objective"]);
        let (obj, cons) = match p["objective"].as_str().unwrap() {
            "phi_xe_l1" => (Objective::L1(Block::phi_xe(n, m, pp)), vec![]),
            "h2_squared" => {
                let alpha = p["parameters"]["phi_xe_l1_max"].as_f64().unwrap();
                (
                    Objective::H2Squared(weighted(&s, 1.0, 1.0)),
                    vec![NormConstraint::l1_bound(
                        "phi_xe_l1_max",
                        Block::phi_xe(n, m, pp),
                        alpha,
                    )],
                )
            }
            other => panic!("unexpected objective {other}"),
        };
        let prob = SynthesisProblem::new(s.sys.clone(), t, ft, obj, cons).unwrap();
        let r = synthesize(&prob, &SolverSettings::default()).unwrap();
        match p["status"].as_str().unwrap() {
            "optimal" => {
                assert_eq!(r.status, SynthesisStatus::Optimal, "{label}");
                check(&label, r.objective, p["optimal_value"].as_f64().unwrap());
            }
            "infeasible" => {
                assert_eq!(r.status, SynthesisStatus::Infeasible, "{label}");
                let d = r.diagnosis.unwrap();
                assert!(d.contains("phi_xe_l1_max"), "{d}");
            }
            other => panic!("unexpected status {other}"),
        }
    }
}

/// The H2 FIR optimum decreases to the infinite-horizon LQG cost as T grows: predictor LQG for
/// strictly proper controllers, current-estimate LQG with feedthrough. Both systems have
/// `H = I`, so the noise excites every mode and the optimal closed loop is strictly stable
/// (spectral radius 0.90 and 0.47 in the fixtures): FIR truncation errors decay like
/// `rho^{2T}`. At T = 100 for di-full `0.9044^200 ~ 2e-9`; the reference's own T = 100 values
/// agree with LQG to 1e-6 relative, and so must ours.
#[test]
fn h2_fir_optimum_approaches_lqg() {
    for file in ["nominal_di_full.json", "nominal_random_3.json"] {
        let fx = load(file);
        let (name, sysv) = fx["systems"].as_object().unwrap().iter().next().unwrap();
        let s = system(sysv);
        let lqg = &fx["lqg"];
        for (ft, key) in [(false, "predictor_cost"), (true, "current_estimate_cost")] {
            let j_lqg = lqg[key].as_f64().unwrap();
            let mut last = f64::INFINITY;
            for t in [20, 50, 100] {
                let prob = SynthesisProblem::new(
                    s.sys.clone(),
                    t,
                    ft,
                    Objective::H2Squared(weighted(&s, 1.0, 1.0)),
                    vec![],
                )
                .unwrap();
                let r = synthesize(&prob, &SolverSettings::default()).unwrap();
                assert!(r.status.is_optimal());
                // FIR responses are a subset of all stable responses: never below LQG (up to the
                // interior-point tolerance 1e-8, relative).
                assert!(
                    r.objective >= j_lqg * (1.0 - 1e-8),
                    "{name} T={t}: {} < {j_lqg}",
                    r.objective
                );
                assert!(r.objective <= last * (1.0 + 1e-8), "not monotone in T");
                last = r.objective;
            }
            let gap = (last - j_lqg) / j_lqg;
            assert!(gap < 1e-6, "{name} ft={ft}: T=100 gap {gap:.2e}");
        }
    }
}

/// The full optimal responses of the four T = 10 paper-waypoint problems
/// (`paper_waypoint_T10_taps.json`, `taps.{xw,xe,uw,ue}[t]`, the coefficient of `z^-t`,
/// `t = 0..=T`): the H2 optimum is unique, so every tap must agree; the L1 optimum is one vertex
/// of a degenerate LP, so there the reference taps must be a feasible response (the plant's
/// achievability recursion, checked here) with the same L1 objective, and ours the same value.
#[test]
fn paper_waypoint_t10_taps_match_reference() {
    let fx = load("paper_waypoint_T10_taps.json");
    let s = system(&fx["systems"]["paper-waypoint"]);
    let taps = |p: &Value, k: &str| -> Vec<Mat> {
        p["taps"][k].as_array().unwrap().iter().map(mat).collect()
    };
    let mut h2_seen = 0;
    for p in fx["problems"].as_array().unwrap() {
        let t = p["horizon"].as_u64().unwrap() as usize;
        assert_eq!(t, 10);
        let ft = p["feedthrough"].as_bool().unwrap();
        let kind = p["objective"].as_str().unwrap();
        let eps_w = p["parameters"]["eps_w"].as_f64().unwrap();
        let eps_e = p["parameters"]["eps_e"].as_f64().unwrap();
        let w = weighted(&s, eps_w, eps_e);
        let obj = match kind {
            "l1" => Objective::L1(w),
            "h2_squared" => Objective::H2Squared(w),
            other => panic!("unexpected objective {other}"),
        };
        let prob = SynthesisProblem::new(s.sys.clone(), t, ft, obj, vec![]).unwrap();
        let r = synthesize(&prob, &SolverSettings::default()).unwrap();
        let label = format!("T10 ft={ft} {kind}");
        assert_eq!(r.status, SynthesisStatus::Optimal, "{label}");
        check(&label, r.objective, p["optimal_value"].as_f64().unwrap());
        let (xw, xe, uw, ue) = (taps(p, "xw"), taps(p, "xe"), taps(p, "uw"), taps(p, "ue"));
        for v in [&xw, &xe, &uw, &ue] {
            assert_eq!(v.len(), t + 1, "{label}: taps 0..=T");
        }
        // The reference is achievable (row recursion, tap convention of docs/CONVENTIONS.md):
        // Phi_xw(1) = I, Phi_xw(t+1) = A Phi_xw(t) + B Phi_uw(t), Phi_xe(1) = B Phi_ue(0),
        // Phi_xe(t+1) = A Phi_xe(t) + B Phi_ue(t), and Phi(T+1) = 0.
        let (a, b) = (s.sys.a(), s.sys.b());
        let n = a.nrows();
        let mut res: f64 = (&xw[1] - Mat::identity(n, n)).amax();
        res = res.max((&xe[1] - b * &ue[0]).amax());
        for k in 1..t {
            res = res.max((&xw[k + 1] - a * &xw[k] - b * &uw[k]).amax());
            res = res.max((&xe[k + 1] - a * &xe[k] - b * &ue[k]).amax());
        }
        res = res.max((a * &xw[t] + b * &uw[t]).amax());
        res = res.max((a * &xe[t] + b * &ue[t]).amax());
        assert!(
            res < 1e-7,
            "{label}: reference taps not achievable ({res:e})"
        );
        if !ft {
            assert_eq!(ue[0].amax(), 0.0, "{label}: strictly proper reference");
        }
        if kind == "h2_squared" {
            h2_seen += 1;
            let ours = r.response.as_ref().unwrap();
            let scale = [&xw, &xe, &uw, &ue]
                .iter()
                .flat_map(|v| v.iter().map(|m| m.amax()))
                .fold(0.0, f64::max);
            let mut diff: f64 = 0.0;
            for (mine, theirs) in [
                (&ours.phi_xw, &xw),
                (&ours.phi_xe, &xe),
                (&ours.phi_uw, &uw),
                (&ours.phi_ue, &ue),
            ] {
                for (m, r) in mine.iter().zip(theirs.iter()) {
                    diff = diff.max((m - r).amax());
                }
            }
            assert!(
                diff <= 1e-5 * scale,
                "{label}: taps differ by {diff:e} (scale {scale})"
            );
        }
    }
    assert_eq!(h2_seen, 2, "both conventions of the unique H2 optimum");
}
