//! End-to-end tests of `sightline synth`: the real binary, run in temporary directories.
//!
//! Reference values come from `crates/sls/tests/fixtures/nominal_paper_waypoint.json`, written by
//! the independent CVXPY implementation in `tools/reference` (never from this code).

mod common;

use common::{
    close_rel, entries, fixture_problem, paper_config, paper_fixture, rows, sightline, tempdir,
    workspace_root,
};
use serde_json::Value;

/// Relative agreement required with the CVXPY reference objective. Both sides solve the same
/// convex program with Clarabel at gap tolerance 1e-8 (relative), so optimal values agree to a
/// few 1e-8; 1e-6 leaves a margin of ~50x while still catching any modelling difference (a
/// wrong tap index or weight changes the objective in the 2nd-3rd digit).
const REF_REL: f64 = 1e-6;

/// The binary reports `objective` and `norms` both recomputed from the returned response
/// (README, "How a synthesis is solved and checked"): they differ only by floating-point
/// rounding of sums over a few thousand entries, far below 1e-9 relative.
const SELF_REL: f64 = 1e-9;

fn parse_json(stdout: &str) -> Value {
    serde_json::from_str(stdout)
        .unwrap_or_else(|e| panic!("--json output is not one JSON object ({e}):\n{stdout}"))
}

fn num(v: &Value, path: &str) -> f64 {
    let mut cur = v;
    for k in path.split('.') {
        cur = cur
            .get(k)
            .unwrap_or_else(|| panic!("JSON output lacks key `{path}`:\n{v:#}"));
    }
    cur.as_f64()
        .unwrap_or_else(|| panic!("`{path}` is not a number: {cur}"))
}

/// Write `text` as `cfg.toml` in `dir` and return the file name.
fn write_config(dir: &std::path::Path, text: &str) -> &'static str {
    std::fs::write(dir.join("cfg.toml"), text).expect("write config");
    "cfg.toml"
}

#[test]
fn preset_paper_waypoint_matches_independent_reference() {
    let fx = paper_fixture();
    let reference = fixture_problem(&fx, "problems", 200, false, "l1");
    let ref_obj = reference["optimal_value"].as_f64().expect("optimal_value");

    let dir = tempdir();
    let run = sightline(
        dir.path(),
        &["synth", "--preset", "paper-waypoint", "--json"],
    );
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let j = parse_json(&run.stdout);

    assert_eq!(j["status"], "optimal", "{j:#}");
    assert_eq!(j["objective_kind"], "l1", "{j:#}");
    assert_eq!(j["horizon"], 200, "{j:#}");
    assert_eq!(j["feedthrough"], false, "{j:#}");
    for key in [
        "objective",
        "norms.phi_xe_l1",
        "norms.weighted_l1",
        "norms.weighted_h2",
        "norms.phi_xw_h_tracking_l1",
        "residual_max",
        "solve_seconds",
    ] {
        let v = num(&j, key);
        assert!(v.is_finite() && v >= 0.0, "`{key}` = {v}");
    }
    let obj = num(&j, "objective");
    assert!(
        close_rel(obj, ref_obj, REF_REL),
        "objective {obj} vs CVXPY reference {ref_obj} (rel tol {REF_REL})"
    );
    // The L1 objective is the L1 norm of the weighted response.
    let wl1 = num(&j, "norms.weighted_l1");
    assert!(
        close_rel(obj, wl1, SELF_REL),
        "objective {obj} vs weighted_l1 {wl1}"
    );
    // Verified: achievability residual within the documented default verify_tolerance (1e-6,
    // relative to max(1, max|Phi|); the taps of this problem are O(1)).
    assert!(num(&j, "residual_max") <= 1e-6, "{j:#}");
    // Nothing was written besides what we asked for (nothing at all here).
    assert!(entries(dir.path()).is_empty(), "{:?}", entries(dir.path()));
}

/// Each T = 20 fixture problem of the paper system, run from a config written from the fixture's
/// own matrices: L1 and squared-H2 objectives, strictly proper and with feedthrough.
#[test]
fn config_runs_match_reference_for_each_objective_and_convention() {
    let fx = paper_fixture();
    for (objective, fx_objective) in [("l1", "l1"), ("h2", "h2_squared")] {
        for feedthrough in [false, true] {
            let reference = fixture_problem(&fx, "problems", 20, feedthrough, fx_objective);
            let ref_obj = reference["optimal_value"].as_f64().expect("optimal_value");
            let dir = tempdir();
            let cfg = write_config(
                dir.path(),
                &paper_config(&fx, 20, objective, feedthrough, ""),
            );
            let run = sightline(dir.path(), &["synth", cfg, "--json"]);
            let what = format!("{objective}, feedthrough = {feedthrough}");
            assert_eq!(run.code, Some(0), "{what}: {}", run.describe());
            let j = parse_json(&run.stdout);
            assert_eq!(j["status"], "optimal", "{what}: {j:#}");
            assert_eq!(j["objective_kind"], objective, "{what}");
            assert_eq!(j["horizon"], 20, "{what}");
            assert_eq!(j["feedthrough"], feedthrough, "{what}");
            let obj = num(&j, "objective");
            assert!(
                close_rel(obj, ref_obj, REF_REL),
                "{what}: objective {obj} vs CVXPY reference {ref_obj}"
            );
            if objective == "h2" {
                // The H2 objective is the SQUARED norm (README); weighted_h2 is the norm itself.
                let h2 = num(&j, "norms.weighted_h2");
                assert!(
                    close_rel(obj, h2 * h2, SELF_REL),
                    "{what}: objective {obj} is not weighted_h2^2 = {}",
                    h2 * h2
                );
            } else {
                let l1 = num(&j, "norms.weighted_l1");
                assert!(close_rel(obj, l1, SELF_REL), "{what}: {obj} vs {l1}");
            }
        }
    }
}

/// Examples that are meant to end with a non-zero documented exit code (none today).
const EXAMPLE_EXIT_CODES: &[(&str, i32)] = &[];

#[test]
fn every_example_config_runs() {
    let dir = workspace_root().join("examples");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("list examples/")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert!(
        !files.is_empty(),
        "no examples/*.toml found in {}",
        dir.display()
    );
    for file in files {
        let name = file.file_name().unwrap().to_string_lossy().into_owned();
        let expected = EXAMPLE_EXIT_CODES
            .iter()
            .find(|(n, _)| *n == name)
            .map_or(0, |(_, c)| *c);
        let work = tempdir();
        let path = file.canonicalize().expect("canonical path");
        let run = sightline(work.path(), &["synth", path.to_str().unwrap(), "--json"]);
        assert_eq!(run.code, Some(expected), "{name}: {}", run.describe());
        assert!(!run.stderr.contains("panicked"), "{name}: {}", run.stderr);
        let j = parse_json(&run.stdout);
        if expected == 0 {
            assert_eq!(j["status"], "optimal", "{name}: {j:#}");
            let obj = num(&j, "objective");
            assert!(obj.is_finite() && obj >= 0.0, "{name}: objective {obj}");
            // Nominal reports carry the weighted norms; the objective is one of them (the
            // robust report of a [robust] config has no weighted norms: nothing to compare).
            let norms = &j["norms"];
            match j["objective_kind"].as_str() {
                Some("h2") if norms.get("weighted_h2").is_some() => {
                    let h2 = num(&j, "norms.weighted_h2");
                    assert!(close_rel(obj, h2 * h2, SELF_REL), "{name}: {obj} vs {h2}^2");
                }
                Some("l1") if norms.get("weighted_l1").is_some() => {
                    let l1 = num(&j, "norms.weighted_l1");
                    assert!(close_rel(obj, l1, SELF_REL), "{name}: {obj} vs {l1}");
                }
                Some("h2" | "l1") => {}
                other => panic!("{name}: objective_kind {other:?}"),
            }
        }
    }
}

/// The paper example file is the same problem as the preset: same reference value.
#[test]
fn paper_waypoint_example_matches_reference() {
    let fx = paper_fixture();
    let ref_obj = fixture_problem(&fx, "problems", 200, false, "l1")["optimal_value"]
        .as_f64()
        .unwrap();
    let path = workspace_root().join("examples/paper-waypoint.toml");
    let work = tempdir();
    let run = sightline(work.path(), &["synth", path.to_str().unwrap(), "--json"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let obj = num(&parse_json(&run.stdout), "objective");
    assert!(close_rel(obj, ref_obj, REF_REL), "{obj} vs {ref_obj}");
}

// ---------------------------------------------------------------------------------------------
// --save: the controller file and its state-space realisation

/// SplitMix64 (Steele, Lea, Flood 2014): a tiny seeded generator, enough for test signals
/// (the package has no `rand` dev-dependency).
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[-1, 1)`.
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
    fn vector(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.uniform()).collect()
    }
}

type Dense = Vec<Vec<f64>>;

/// Densify `{rows, cols, entries: [[i, j, v], ...]}` (duplicates add, as the README's Python does).
fn densify(m: &Value) -> Dense {
    let r = m["rows"].as_u64().expect("rows") as usize;
    let c = m["cols"].as_u64().expect("cols") as usize;
    let mut out = vec![vec![0.0; c]; r];
    for e in m["entries"].as_array().expect("entries") {
        let e = e.as_array().expect("triplet");
        assert_eq!(e.len(), 3, "triplet {e:?}");
        let (i, j) = (
            e[0].as_u64().unwrap() as usize,
            e[1].as_u64().unwrap() as usize,
        );
        assert!(i < r && j < c, "entry ({i}, {j}) outside {r}x{c}");
        out[i][j] += e[2].as_f64().unwrap();
    }
    out
}

fn shape(m: &Dense) -> (usize, usize) {
    (m.len(), m.first().map_or(0, |r| r.len()))
}

fn mul(m: &Dense, v: &[f64]) -> Vec<f64> {
    m.iter()
        .map(|row| {
            assert_eq!(
                row.len(),
                v.len(),
                "dimension mismatch in the test simulation"
            );
            row.iter().zip(v).map(|(a, b)| a * b).sum()
        })
        .collect()
}

fn add(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x + y).collect()
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// Checks one saved controller file against the plant it was made for: format, shapes, and that
/// the closed loop of the densified realisation reproduces the FIR response.
fn check_controller_file(file: &Value, fx_system: &Value, horizon: usize, feedthrough: bool) {
    assert_eq!(file["format"], "sightline-controller");
    assert_eq!(file["format_version"], 1);
    assert_eq!(file["synthesis"]["status"], "optimal");

    // The saved plant is the configured one (parsed from the same decimal text: exact).
    let sys = &file["system"];
    let (a, b, c, h) = (
        rows(&sys["a"]),
        rows(&sys["b"]),
        rows(&sys["c"]),
        rows(&sys["h"]),
    );
    assert_eq!(a, rows(&fx_system["A"]));
    assert_eq!(b, rows(&fx_system["B"]));
    assert_eq!(c, rows(&fx_system["C"]));
    assert_eq!(h, rows(&fx_system["H"]));
    let (n, m, p, nw) = (a.len(), b[0].len(), c.len(), h[0].len());

    // The FIR response: T + 1 taps per block, indexed by delay, with the documented shapes.
    let resp = &file["response"];
    assert_eq!(resp["horizon"], horizon);
    assert_eq!(resp["feedthrough"], feedthrough);
    let tap_list = |key: &str, r: usize, cc: usize| -> Vec<Dense> {
        let taps: Vec<Dense> = resp[key]
            .as_array()
            .unwrap_or_else(|| panic!("response.{key} is not a list"))
            .iter()
            .map(rows)
            .collect();
        assert_eq!(
            taps.len(),
            horizon + 1,
            "response.{key} has {} taps",
            taps.len()
        );
        for (t, tap) in taps.iter().enumerate() {
            assert_eq!(shape(tap), (r, cc), "response.{key}[{t}]");
        }
        taps
    };
    let xw = tap_list("phi_xw", n, n);
    let xe = tap_list("phi_xe", n, p);
    let uw = tap_list("phi_uw", m, n);
    let ue = tap_list("phi_ue", m, p);
    // Structural zeros (exact): no lag-0 taps except phi_ue[0] = D, which is 0 when strictly
    // proper; phi_xw(1) = I exactly is not required (it comes out of the solver).
    let all_zero = |mat: &Dense| mat.iter().flatten().all(|&x| x == 0.0);
    assert!(all_zero(&xw[0]) && all_zero(&xe[0]) && all_zero(&uw[0]));
    if !feedthrough {
        assert!(
            all_zero(&ue[0]),
            "strictly proper but phi_ue[0] = {:?}",
            ue[0]
        );
    }

    // The state-space realisation, densified as the README's Python snippet does.
    let ss = &file["state_space"];
    let (ak, bk, ck, dk) = (
        densify(&ss["ak"]),
        densify(&ss["bk"]),
        densify(&ss["ck"]),
        densify(&ss["dk"]),
    );
    let order = shape(&ak).0;
    assert_eq!(shape(&ak), (order, order));
    assert_eq!(shape(&bk), (order, p));
    assert_eq!(shape(&ck), (m, order));
    assert_eq!(shape(&dk), (m, p));
    assert_eq!(dk, ue[0], "D_K must be phi_ue[0]");

    // Closed loop from rest: x+ = A x + B u + H w, y = C x + e, xi+ = A_K xi + B_K y,
    // u = C_K xi + D_K y, under seeded random w, e in [-1, 1). Expected (docs/CONVENTIONS.md):
    //   x_k = sum_{t=1..T} phi_xw[t] H w_{k-t} + phi_xe[t] e_{k-t}
    //   u_k = sum_{t=0..T} phi_uw[t] H w_{k-t} + phi_ue[t] e_{k-t}
    // exactly for every k when the response is achievable; we check k = 0..=2T (beyond T the
    // closed loop must stay finite-impulse-response).
    let steps = 2 * horizon + 1;
    let mut rng = SplitMix64(0x5EED_0001 + feedthrough as u64);
    let ws: Vec<Vec<f64>> = (0..steps).map(|_| rng.vector(nw)).collect();
    let es: Vec<Vec<f64>> = (0..steps).map(|_| rng.vector(p)).collect();
    let hw: Vec<Vec<f64>> = ws.iter().map(|w| mul(&h, w)).collect();

    let mut x = vec![0.0; n];
    let mut xi = vec![0.0; order];
    let (mut err_x, mut err_u, mut scale) = (0.0f64, 0.0f64, 1.0f64);
    for k in 0..steps {
        let y = add(&mul(&c, &x), &es[k]);
        let u = add(&mul(&ck, &xi), &mul(&dk, &y));

        let mut x_conv = vec![0.0; n];
        let mut u_conv = vec![0.0; m];
        for t in 0..=horizon.min(k) {
            x_conv = add(
                &x_conv,
                &add(&mul(&xw[t], &hw[k - t]), &mul(&xe[t], &es[k - t])),
            );
            u_conv = add(
                &u_conv,
                &add(&mul(&uw[t], &hw[k - t]), &mul(&ue[t], &es[k - t])),
            );
        }
        let dx: Vec<f64> = x.iter().zip(&x_conv).map(|(a, b)| a - b).collect();
        let du: Vec<f64> = u.iter().zip(&u_conv).map(|(a, b)| a - b).collect();
        err_x = err_x.max(max_abs(&dx));
        err_u = err_u.max(max_abs(&du));
        scale = scale.max(max_abs(&x_conv)).max(max_abs(&u_conv));

        x = add(&add(&mul(&a, &x), &mul(&b, &u)), &hw[k]);
        xi = add(&mul(&ak, &xi), &mul(&bk, &y));
    }
    // Tolerance: the response satisfies the achievability equations to residual_max (checked
    // <= 1e-8 below; ~1e-11 in practice), and over 2T + 1 = 41 steps with O(1) signals and
    // O(10) taps that residual can grow to at most ~1e-8 * 41 * 10. 1e-6 * scale keeps a margin
    // while a realisation error (a shifted tap, a missing block) gives O(1) mismatches.
    let residual = file["synthesis"]["residual_max"]
        .as_f64()
        .expect("residual_max");
    assert!(residual <= 1e-8, "achievability residual {residual}");
    let tol = 1e-6 * scale;
    assert!(
        err_x <= tol && err_u <= tol,
        "feedthrough = {feedthrough}: simulated closed loop differs from the FIR convolution: \
         max |dx| = {err_x:e}, max |du| = {err_u:e}, tolerance {tol:e}"
    );
}

#[test]
fn save_writes_controller_whose_realisation_reproduces_the_response() {
    let fx = paper_fixture();
    let horizon = 20;
    for feedthrough in [false, true] {
        let dir = tempdir();
        let cfg = write_config(
            dir.path(),
            &paper_config(&fx, horizon, "l1", feedthrough, ""),
        );
        let run = sightline(dir.path(), &["synth", cfg, "--save", "ctrl.json"]);
        assert_eq!(run.code, Some(0), "{}", run.describe());
        assert!(run.stdout.contains("status: optimal"), "{}", run.stdout);
        assert!(run.stdout.contains("ctrl.json"), "{}", run.stdout);
        // Exactly the config and the controller (JSON + npz): no temp files left by the atomic write.
        assert_eq!(entries(dir.path()), ["cfg.toml", "ctrl.json", "ctrl.npz"]);
        let text = std::fs::read_to_string(dir.path().join("ctrl.json")).expect("read ctrl.json");
        let file: Value = serde_json::from_str(&text).expect("controller file parses as JSON");
        check_controller_file(
            &file,
            &fx["systems"]["paper-waypoint"],
            horizon,
            feedthrough,
        );
    }
}

/// `--json` and `--save` together: stdout is still one JSON object, the file is still written.
#[test]
fn save_with_json_output() {
    let fx = paper_fixture();
    let dir = tempdir();
    let cfg = write_config(dir.path(), &paper_config(&fx, 10, "h2", false, ""));
    let run = sightline(
        dir.path(),
        &["synth", cfg, "--json", "--save", "missing/c.json"],
    );
    // `missing/` does not exist: the path cannot be written -> exit 1 (README), nothing left behind.
    assert_eq!(run.code, Some(1), "{}", run.describe());
    assert!(run.stderr.contains("c.json"), "{}", run.stderr);
    assert_eq!(entries(dir.path()), ["cfg.toml"]);

    let run = sightline(dir.path(), &["synth", cfg, "--json", "--save", "c.json"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let j = parse_json(&run.stdout);
    assert_eq!(j["status"], "optimal");
    assert_eq!(entries(dir.path()), ["c.json", "c.npz", "cfg.toml"]);
    let file: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("c.json")).unwrap()).unwrap();
    assert_eq!(file["format"], "sightline-controller");
    assert_eq!(file["response"]["phi_xw"].as_array().unwrap().len(), 11);
}

// ---------------------------------------------------------------------------------------------
// Infeasible specifications: exit 3, a diagnosis, and no controller file

/// Numbers appearing in a text (for reading the value a diagnosis quotes, whatever its wording).
fn numbers_in(text: &str) -> Vec<f64> {
    text.split(|ch: char| !(ch.is_ascii_digit() || ch == '.' || ch == '-' || ch == 'e'))
        .filter_map(|s| s.trim_matches(|c| c == '.' || c == 'e').parse().ok())
        .collect()
}

#[test]
fn infeasible_phi_xe_bound_exits_3_with_diagnosis_and_writes_nothing() {
    let fx = paper_fixture();
    // The smallest ||Phi_xe||_L1 any strictly proper T = 20 response achieves (CVXPY reference).
    let floor = fixture_problem(&fx, "phi_xe_constrained_problems", 20, false, "phi_xe_l1")
        ["optimal_value"]
        .as_f64()
        .unwrap();
    let dir = tempdir();
    let cfg = write_config(
        dir.path(),
        &paper_config(&fx, 20, "l1", false, "phi_xe_l1_max = 0.01"),
    );
    // A file already at the target must survive an infeasible run untouched.
    std::fs::write(dir.path().join("old.json"), "previous").unwrap();

    let human = sightline(dir.path(), &["synth", cfg, "--save", "ctrl.json"]);
    assert_eq!(human.code, Some(3), "{}", human.describe());
    assert!(human.stdout.contains("infeasible"), "{}", human.stdout);
    assert!(human.stdout.contains("diagnosis"), "{}", human.stdout);
    assert!(human.stdout.contains("phi_xe_l1_max"), "{}", human.stdout);

    let json = sightline(dir.path(), &["synth", cfg, "--json", "--save", "old.json"]);
    assert_eq!(json.code, Some(3), "{}", json.describe());
    let j = parse_json(&json.stdout);
    assert_eq!(j["status"], "infeasible", "{j:#}");
    assert!(j["objective"].is_null(), "{j:#}");
    let diagnosis = j["diagnosis"].as_str().expect("a diagnosis string");
    assert!(diagnosis.contains("phi_xe_l1_max"), "{diagnosis}");
    // README: the diagnosis gives the smallest value the constraint's left-hand side can take.
    // Printed to 6 decimals and solved to ~1e-8: agree with the reference to 1e-5 relative.
    assert!(
        numbers_in(diagnosis)
            .iter()
            .any(|&v| close_rel(v, floor, 1e-5)),
        "diagnosis does not quote the smallest ||Phi_xe||_L1 = {floor}: {diagnosis}"
    );

    assert_eq!(entries(dir.path()), ["cfg.toml", "old.json"]);
    assert_eq!(
        std::fs::read_to_string(dir.path().join("old.json")).unwrap(),
        "previous"
    );
}

#[test]
fn infeasible_short_horizon_exits_3_with_diagnosis_and_writes_nothing() {
    let fx = paper_fixture();
    for feedthrough in [false, true] {
        let dir = tempdir();
        let cfg = write_config(dir.path(), &paper_config(&fx, 1, "l1", feedthrough, ""));
        let run = sightline(dir.path(), &["synth", cfg, "--json", "--save", "ctrl.json"]);
        assert_eq!(run.code, Some(3), "{}", run.describe());
        let j = parse_json(&run.stdout);
        assert_eq!(j["status"], "infeasible", "{j:#}");
        let diagnosis = j["diagnosis"].as_str().expect("a diagnosis string");
        assert!(diagnosis.contains("horizon"), "{diagnosis}");
        assert_eq!(entries(dir.path()), ["cfg.toml"]);
    }
}

// ---------------------------------------------------------------------------------------------
// Known problems (see the report; un-ignore when fixed)

/// A `[robust]` table selects the robust program of Section 4.3 (it was once silently ignored:
/// the nominal answer 13.44 came back). Its smallest feasible `gamma` must match the CVXPY
/// reference: the reference bisects to `hi - lo <= 1e-6 hi` (and agrees with its Dinkelbach
/// cross-check to ~1e-7), so 1e-5 relative is a safe bound that still catches a wrong constraint.
#[test]
fn robust_table_runs_the_robust_program() {
    let fx = paper_fixture();
    let nominal = fixture_problem(&fx, "problems", 200, false, "l1")["optimal_value"]
        .as_f64()
        .unwrap();
    let robust_path = workspace_root().join("crates/sls/tests/fixtures/robust_paper_waypoint.json");
    let robust: Value =
        serde_json::from_str(&std::fs::read_to_string(robust_path).expect("robust fixture"))
            .expect("robust fixture parses");
    let reference = robust["gamma_min"]
        .as_array()
        .expect("gamma_min list")
        .iter()
        .find(|p| p["horizon"] == 200 && p["feedthrough"] == false)
        .expect("T = 200 strictly proper gamma_min");
    let gamma_min_ref = reference["gamma_min"].as_f64().unwrap();

    let path = workspace_root().join("examples/paper-waypoint-robust.toml");
    let work = tempdir();
    let run = sightline(work.path(), &["synth", path.to_str().unwrap(), "--json"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let j = parse_json(&run.stdout);
    assert_eq!(j["status"], "optimal", "{j:#}");
    let obj = num(&j, "objective");
    assert!(
        !close_rel(obj, nominal, 1e-3),
        "the [robust] config gave the nominal objective {obj}"
    );
    let gamma_min = num(&j, "gamma_min");
    assert!(
        close_rel(gamma_min, gamma_min_ref, 1e-5),
        "gamma_min {gamma_min} vs CVXPY reference {gamma_min_ref}"
    );
    // The robust objective itself against the reference's gamma search (same program, both
    // searches polish the best gamma; they agree to 6e-7 relative). 1e-5 relative from either
    // side: a missing constraint would lower the objective, a wrong one raise it, by far more.
    let search_ref = robust["gamma_search"]
        .as_array()
        .expect("gamma_search list")
        .iter()
        .find(|p| p["horizon"] == 200 && p["feedthrough"] == false && p["objective"] == "l1")
        .expect("T = 200 strictly proper L1 search");
    let obj_ref = search_ref["best_objective"].as_f64().unwrap();
    assert!(
        close_rel(obj, obj_ref, 1e-5),
        "robust objective {obj} vs CVXPY reference {obj_ref}"
    );
}

/// The robust program at T = 20 is infeasible for every gamma (CVXPY reference, `infeasible`
/// entries): exit 3, a diagnosis, no file. The diagnosis quotes the smallest ||Phi_xe||_L1,
/// which the nominal reference gives independently.
#[test]
fn robust_infeasible_horizon_exits_3_and_writes_nothing() {
    let fx = paper_fixture();
    let floor = fixture_problem(&fx, "phi_xe_constrained_problems", 20, false, "phi_xe_l1")
        ["optimal_value"]
        .as_f64()
        .unwrap();
    let example =
        std::fs::read_to_string(workspace_root().join("examples/paper-waypoint-robust.toml"))
            .expect("read the robust example");
    assert!(example.contains("horizon = 200"));
    let dir = tempdir();
    let cfg = write_config(
        dir.path(),
        &example.replace("horizon = 200", "horizon = 20"),
    );
    let run = sightline(dir.path(), &["synth", cfg, "--json", "--save", "ctrl.json"]);
    assert_eq!(run.code, Some(3), "{}", run.describe());
    let j = parse_json(&run.stdout);
    assert_eq!(j["status"], "infeasible", "{j:#}");
    let diagnosis = j["diagnosis"].as_str().expect("a diagnosis string");
    assert!(
        numbers_in(diagnosis)
            .iter()
            .any(|&v| close_rel(v, floor, 1e-5)),
        "diagnosis does not quote the smallest ||Phi_xe||_L1 = {floor}: {diagnosis}"
    );
    assert_eq!(entries(dir.path()), ["cfg.toml"]);
}

/// `[solver] verbose = true` makes Clarabel print its log to stdout, which would break the
/// one-object contract of `--json`: the combination is refused as bad input.
#[test]
fn verbose_solver_with_json_is_refused() {
    let fx = paper_fixture();
    let dir = tempdir();
    let text = paper_config(&fx, 10, "l1", false, "") + "\n[solver]\nverbose = true\n";
    let cfg = write_config(dir.path(), &text);
    let run = sightline(dir.path(), &["synth", cfg, "--json"]);
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert!(run.stderr.contains("solver.verbose"), "{}", run.describe());
    assert!(run.stdout.trim().is_empty(), "{}", run.describe());
    // Without --json the log is welcome.
    let run = sightline(dir.path(), &["synth", cfg]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
}
