//! The robust program with `tracking_states` and with `S > 1` against the independent CVXPY
//! reference `tools/reference/robust_extensions.py` (fixture `tests/fixtures/robust_extensions.json`).

use serde_json::Value;
use sightline_lti::{Mat, StateSpace};
use sightline_robust::synthesis::{
    ErrorModel, RobustObjective, RobustProblem, SearchSettings, WaypointTask,
};
use sightline_sls::{synthesize, SynthesisStatus};

fn mat(v: &Value) -> Mat {
    let rows: Vec<Vec<f64>> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect();
    sightline_lti::matrix::from_rows(&rows).unwrap()
}

/// Both sides solve the same convex program with Clarabel (gap tolerance 1e-8 relative): 1e-6
/// relative leaves a wide margin and still catches a missing or wrong row (which changes the
/// objective in the 2nd-3rd digit).
const REL: f64 = 1e-6;
/// With `S = 2` the L1 objective is far more sensitive to the active `gamma` row (its
/// coefficient on `||Phi_xe||` is `gamma S`): a row violation within the solvers' feasibility
/// tolerance (1e-8) moves it by ~2e-6 relative (measured: 1.9e-6 on one case), so 1e-5 there.
const REL_STEEP: f64 = 1e-5;

#[test]
fn tracked_rows_and_steep_slope_match_reference() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/robust_extensions.json"
    );
    let fx: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let mut optimal = 0;
    let mut steep = 0;
    for f in fx["fixed_gamma"].as_array().unwrap() {
        let s = &fx["systems"][f["system"].as_str().unwrap()];
        let sys =
            StateSpace::new(mat(&s["A"]), mat(&s["B"]), mat(&s["C"]), Some(mat(&s["H"]))).unwrap();
        let p = &f["parameters"];
        let num = |k: &str| p[k].as_f64().unwrap();
        let tracking: Option<Vec<usize>> = f["tracking_states"]
            .as_array()
            .map(|a| a.iter().map(|x| x.as_u64().unwrap() as usize).collect());
        let objective = match f["objective"].as_str().unwrap() {
            "l1" => RobustObjective::L1,
            _ => RobustObjective::H2,
        };
        let problem = RobustProblem {
            system: sys.clone(),
            q_sqrt: Mat::identity(4, 4),
            r_sqrt: Mat::identity(2, 2),
            horizon: f["horizon"].as_u64().unwrap() as usize,
            feedthrough: f["feedthrough"].as_bool().unwrap(),
            objective,
            model: ErrorModel {
                slope: num("S"),
                r0: num("R0"),
                radius: num("r"),
            },
            task: WaypointTask {
                delta_ref: num("delta_ref"),
                r_ref: num("r_ref"),
                tracking_states: tracking.clone(),
            },
            search: SearchSettings {
                condition_margin: num("condition_margin"),
                ..Default::default()
            },
            solver: Default::default(),
        };
        problem.validate().unwrap();
        let gamma = num("gamma");
        let label = format!(
            "S={} tracking={tracking:?} ft={} {} gamma={gamma}",
            num("S"),
            f["feedthrough"],
            f["objective"]
        );
        let syn = synthesize(&problem.at_gamma(gamma).unwrap(), &problem.solver).unwrap();
        match f["status"].as_str().unwrap() {
            "optimal" => {
                assert_eq!(syn.status, SynthesisStatus::Optimal, "{label}");
                let reference = f["optimal_value"].as_f64().unwrap();
                let rel = (syn.objective - reference).abs() / reference;
                let tol = if num("S") > 1.0 { REL_STEEP } else { REL };
                assert!(
                    rel < tol,
                    "{label}: {} vs reference {reference}",
                    syn.objective
                );
                optimal += 1;
                if num("S") > 1.0 {
                    steep += 1;
                }
            }
            "infeasible" => assert_eq!(syn.status, SynthesisStatus::Infeasible, "{label}"),
            other => panic!("{label}: unexpected reference status {other}"),
        }
    }
    assert!(optimal >= 8, "only {optimal} optimal reference cases");
    assert!(steep >= 4, "only {steep} optimal cases with S > 1");
}
