//! `lqg` against the scipy reference committed with the sls fixtures (issue 7, item 9): the LQR
//! gain and the Kalman measurement-update gain from `scipy.linalg.solve_discrete_are`, and the
//! steady-state costs of both LQG forms from a closed-loop Lyapunov equation
//! (`tools/reference/sls_reference.py`, `lqg_costs`): independent of the code under test.

use serde_json::Value;
use sightline_lti::{closed_loop, lqg_current, lqg_predictor, lqr, Mat, StateSpace};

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

fn max_diff(a: &Mat, b: &Mat) -> f64 {
    assert_eq!(a.shape(), b.shape());
    (a - b).iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

#[test]
fn lqg_matches_the_scipy_fixtures() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../sls/tests/fixtures");
    let mut checked = 0;
    for name in ["nominal_di_full.json", "nominal_random_3.json"] {
        let fx: Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join(name)).unwrap()).unwrap();
        let s = fx["systems"].as_object().unwrap().values().next().unwrap();
        let lq = &fx["lqg"];
        let sys =
            StateSpace::new(mat(&s["A"]), mat(&s["B"]), mat(&s["C"]), Some(mat(&s["H"]))).unwrap();
        let (q, r) = (mat(&s["Q"]), mat(&s["R"]));
        let (ew, ee) = (s["eps_w"].as_f64().unwrap(), s["eps_e"].as_f64().unwrap());
        let nw = sys.h().ncols();
        let p = sys.p();
        let sw = Mat::identity(nw, nw) * (ew * ew);
        let v = Mat::identity(p, p) * (ee * ee);
        // Gains: DARE solutions agree to ~1e-12 (both backward-stable solvers on O(1) data).
        let k = lqr(&sys, &q, &r).unwrap().k;
        let dk = max_diff(&k, &mat(&lq["K_lqr"]));
        assert!(dk < 1e-9, "{name}: K_lqr differs by {dk}");
        for (label, key) in [
            ("predictor", "predictor_cost"),
            ("current", "current_estimate_cost"),
        ] {
            let g = if label == "predictor" {
                lqg_predictor(&sys, &q, &r, &sw, &v).unwrap()
            } else {
                lqg_current(&sys, &q, &r, &sw, &v).unwrap()
            };
            let dm = max_diff(&g.kalman.m, &mat(&lq["kalman_measurement_gain"]));
            assert!(dm < 1e-9, "{name} {label}: Kalman gain differs by {dm}");
            let cost = closed_loop(&sys, &g.controller())
                .unwrap()
                .h2_cost(&q, &r, &sw, &v)
                .unwrap();
            let reference = lq[key].as_f64().unwrap();
            assert!(
                (cost - reference).abs() <= 1e-9 * reference,
                "{name} {label}: cost {cost} vs scipy {reference}"
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 4);
}
