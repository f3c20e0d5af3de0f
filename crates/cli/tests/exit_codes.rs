//! Every exit code of the README's table, produced by the real binary, with negative controls:
//! a wrong certificate the audit must catch (6), a valid file that is not certified (5, from
//! `certify` and `design`), a program stopped by its iteration limit (4), an infeasible
//! specification (3), bad input (2), a falsely certified `gamma` that the rollouts exceed (1).
//!
//! The numbers the tests compare with are recomputed here from the files the binary wrote (the
//! FIR taps of the controller file), with the formulas of Theorem 4.1 written out in this file,
//! not taken from the binary's own report.

mod common;

use common::{sightline, tempdir};
use serde_json::Value;
use std::path::Path;

fn json(stdout: &str) -> Value {
    serde_json::from_str(stdout).unwrap_or_else(|e| panic!("not JSON ({e}):\n{stdout}"))
}

/// The paper-waypoint-robust preset at horizon `t`, with its `[robust]` slope replaced.
fn robust_config(t: usize, slope: f64) -> String {
    let out = sightline(Path::new("."), &["presets", "paper-waypoint-robust"]);
    assert_eq!(out.code, Some(0), "{}", out.describe());
    assert!(out.stdout.contains("horizon = 200") && out.stdout.contains("slope = 0.25\n"));
    out.stdout
        .replace("horizon = 200", &format!("horizon = {t}"))
        .replace("slope = 0.25\n", &format!("slope = {slope:?}\n"))
}

/// A list of matrices (FIR taps) from the controller file's JSON.
fn taps(v: &Value) -> Vec<Vec<Vec<f64>>> {
    serde_json::from_value(v.clone()).expect("taps: a list of matrices (arrays of rows)")
}

/// `max_i sum_t sum_j |F(t)_ij|`, rows `rows` only.
fn l1_rows(f: &[Vec<Vec<f64>>], rows: &[usize]) -> f64 {
    rows.iter()
        .map(|&i| {
            f.iter()
                .map(|m| m[i].iter().map(|x| x.abs()).sum::<f64>())
                .sum::<f64>()
        })
        .fold(0.0, f64::max)
}

/// `[I 0] Phi_xw H` with `H = -[e_0 e_2]` (the paper-waypoint plant): column `j` of `Phi_xw H`
/// is minus column `2 j` of `Phi_xw`.
fn phi_xw_h(phi_xw: &[Vec<Vec<f64>>]) -> Vec<Vec<Vec<f64>>> {
    phi_xw
        .iter()
        .map(|m| m.iter().map(|r| vec![-r[0], -r[2]]).collect())
        .collect()
}

/// The two norms the certificate uses, recomputed from the controller file (all four states
/// tracked, as the preset): `(||Phi_xe||_L1, ||Phi_xw H||_L1)`.
fn file_norms(file: &Value) -> (f64, f64) {
    let r = &file["response"];
    let xe = taps(&r["phi_xe"]);
    let xw = taps(&r["phi_xw"]);
    let all = [0, 1, 2, 3];
    (l1_rows(&xe, &all), l1_rows(&phi_xw_h(&xw), &all))
}

/// Theorem 4.1 with Prop. 4.3's closeness, written out: `(gamma, bound)` or `None` when
/// `S ||Phi_xe|| + (R0 ||Phi_xe|| + closeness)/r >= 1`.
fn theorem_4_1(
    s: f64,
    r0: f64,
    r: f64,
    dref: f64,
    rref: f64,
    xe: f64,
    xwh: f64,
) -> Option<(f64, f64)> {
    let closeness = dref * xwh + rref;
    let lhs = s * xe + (r0 * xe + closeness) / r;
    (lhs < 1.0).then(|| {
        let bound = (closeness + r0 * xe) / (1.0 - s * xe);
        (r0 + s * bound, bound)
    })
}

/// Exit 6: the audit catches a certificate computed with a slope below the true slope of the
/// error functions it plays (the slope-`S` linear error functions of `linear_feedback` and the
/// sign-aligned sequences), and does not with the true slope.
#[test]
fn audit_catches_a_certificate_with_a_slope_below_the_true_one_exit_6() {
    let dir = tempdir();
    let d = dir.path();
    std::fs::write(d.join("cfg.toml"), robust_config(200, 0.25)).unwrap();
    let run = sightline(d, &["synth", "cfg.toml", "--save", "k.json"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let file: Value = serde_json::from_str(&std::fs::read_to_string(d.join("k.json")).unwrap())
        .expect("controller file is JSON");
    let (xe, xwh) = file_norms(&file);
    let (_, true_bound) = theorem_4_1(0.25, 0.05, 1.0, 0.01, 0.05, xe, xwh)
        .expect("the synthesised controller is certified at the true slope");
    // The honest audit: no violation, and what it found is at most the bound computed here.
    let run = sightline(d, &["audit", "k.json", "--json"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let honest = json(&run.stdout);
    assert_eq!(honest["violation"], false);
    let worst = honest["worst_found"].as_f64().unwrap();
    assert!(worst <= true_bound * (1.0 + 1e-9), "{worst} > {true_bound}");
    // The adversary must get close to the true bound, or it could not catch anything.
    assert!(worst >= 0.5 * true_bound, "{worst} vs {true_bound}");

    // The broken certificate: slope 0 instead of 0.25. Its bound (computed here) lies below what
    // the slope-0.25 adversary reaches.
    let (_, broken_bound) = theorem_4_1(0.0, 0.05, 1.0, 0.01, 0.05, xe, xwh).unwrap();
    assert!(
        broken_bound < worst,
        "{broken_bound} >= {worst}: not a negative control"
    );
    let run = sightline(
        d,
        &["audit", "k.json", "--json", "--certificate-slope", "0"],
    );
    assert_eq!(run.code, Some(6), "{}", run.describe());
    let caught = json(&run.stdout);
    assert_eq!(caught["violation"], true);
    let b = caught["bound"].as_f64().unwrap();
    assert!(
        (b - broken_bound).abs() <= 1e-9 * broken_bound,
        "bound {b} vs {broken_bound} recomputed from the taps"
    );
    assert!(caught["worst_found"].as_f64().unwrap() > b);
    // The same through the human output.
    let run = sightline(d, &["audit", "k.json", "--certificate-slope", "0.1"]);
    assert_eq!(run.code, Some(6), "{}", run.describe());
    assert!(run.stdout.contains("VIOLATION"), "{}", run.describe());
    // The true slope given as the certificate's: the honest audit again.
    let run = sightline(
        d,
        &["audit", "k.json", "--json", "--certificate-slope", "0.25"],
    );
    assert_eq!(run.code, Some(0), "{}", run.describe());
    assert_eq!(json(&run.stdout)["violation"], false);
    // Bad values of the new flag are bad input.
    for bad in ["-1", "nan", "inf"] {
        let run = sightline(d, &["audit", "k.json", "--certificate-slope", bad]);
        assert_eq!(run.code, Some(2), "{bad}: {}", run.describe());
    }
}

/// Exit 5 from `certify`: a valid controller file under an error model for which the
/// robustness condition fails (computed here from the file's taps).
#[test]
fn certify_exits_5_when_the_condition_fails() {
    let dir = tempdir();
    let d = dir.path();
    std::fs::write(d.join("cfg.toml"), robust_config(200, 0.25)).unwrap();
    let run = sightline(d, &["synth", "cfg.toml", "--save", "k.json"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let file: Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("k.json")).unwrap()).unwrap();
    let (xe, xwh) = file_norms(&file);
    // The smallest slope at which the condition fails, plus a margin.
    let s_fail = (1.0 - (0.05 * xe + 0.01 * xwh + 0.05) / 1.0) / xe * 1.01;
    assert!(theorem_4_1(s_fail, 0.05, 1.0, 0.01, 0.05, xe, xwh).is_none());
    let s_ok = s_fail / 1.01 * 0.99;
    assert!(theorem_4_1(s_ok, 0.05, 1.0, 0.01, 0.05, xe, xwh).is_some());
    let flags = |s: f64| -> Vec<String> {
        [
            "certify",
            "k.json",
            "--json",
            "--slope",
            &format!("{s:?}"),
            "--r0",
            "0.05",
            "--radius",
            "1",
            "--delta-ref",
            "0.01",
            "--r-ref",
            "0.05",
        ]
        .iter()
        .map(|x| x.to_string())
        .collect()
    };
    let args = flags(s_fail);
    let run = sightline(d, &args.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(run.code, Some(5), "S = {s_fail}: {}", run.describe());
    let rep = json(&run.stdout);
    assert_eq!(rep["certified"], false, "{rep:#}");
    // Just below the threshold: certified, with the gamma of Theorem 4.1 computed here.
    let args = flags(s_ok);
    let run = sightline(d, &args.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(run.code, Some(0), "S = {s_ok}: {}", run.describe());
    let rep = json(&run.stdout);
    let (gamma, _) = theorem_4_1(s_ok, 0.05, 1.0, 0.01, 0.05, xe, xwh).unwrap();
    let g = rep["certificate"]["gamma"].as_f64().unwrap();
    assert!((g - gamma).abs() <= 1e-9 * gamma, "gamma {g} vs {gamma}");
}

/// Exit 4: a program stopped by its iteration limit (status `iteration_limit`, no controller
/// file written), and exit 3 for an infeasible robust specification.
#[test]
fn iteration_limit_exits_4_and_infeasible_exits_3() {
    let dir = tempdir();
    let d = dir.path();
    let cfg = format!("{}\n[solver]\nmax_iter = 2\n", robust_config(200, 0.25));
    std::fs::write(d.join("cfg.toml"), cfg).unwrap();
    let run = sightline(d, &["synth", "cfg.toml", "--json", "--save", "k.json"]);
    assert_eq!(run.code, Some(4), "{}", run.describe());
    assert!(
        !d.join("k.json").exists(),
        "a controller file without a solution"
    );
    // A slope no controller can be robust to (S ||Phi_xe|| >= 1 for every response: Phi_xe(1) =
    // B D = 0 strictly proper, but ||Phi_xe|| >= ||Phi_xe(2)||... the LP diagnosis decides).
    std::fs::write(d.join("inf.toml"), robust_config(50, 100.0)).unwrap();
    let run = sightline(d, &["synth", "inf.toml", "--json"]);
    assert_eq!(run.code, Some(3), "{}", run.describe());
}

/// Exit 2: bad input (an unknown preset, a missing file); exit 0 on success is everywhere else.
#[test]
fn bad_input_exits_2() {
    let dir = tempdir();
    let d = dir.path();
    let run = sightline(d, &["certify", "missing.json", "--slope", "0.1"]);
    assert_eq!(run.code, Some(2), "{}", run.describe());
    let run = sightline(d, &["synth", "--preset", "no-such-preset"]);
    assert_eq!(run.code, Some(2), "{}", run.describe());
}

/// Exit 1: an output file that cannot be written (its directory is a regular file), from a
/// command whose computation succeeded; nothing is left behind.
#[test]
fn unwritable_output_exits_1() {
    let dir = tempdir();
    let d = dir.path();
    std::fs::write(d.join("cfg.toml"), robust_config(200, 0.25)).unwrap();
    std::fs::write(d.join("file"), "a regular file").unwrap();
    let run = sightline(d, &["synth", "cfg.toml", "--save", "file/k.json"]);
    assert_eq!(run.code, Some(1), "{}", run.describe());
    assert_eq!(
        std::fs::read_to_string(d.join("file")).unwrap(),
        "a regular file"
    );
    assert_eq!(common::entries(d), vec!["cfg.toml", "file"]);
}

/// A synthetic experiment of a few seconds (two training trajectories, radius 0.5, four short
/// rollouts per controller), every design data-derived. With the estimated slope no robust
/// design exists here (measured: nothing is certified); with slope 0 three designs are.
const SMALL_SYNTHETIC: &str = "\
[training]
trajectories = 2
validation_trajectories = 1
holdout_trajectories = 1
lambdas = [1e-3]
[error_model]
radius_candidates = [0.5]
max_slope_points = 100
test_points = 0
[rollouts]
count = 4
steps = 100
";

/// Exit 1 from the rollouts' certificate check: with `[error_model] assumed_slope = 0` (a slope
/// below the map's true one) the robust designs are certified with `gamma = R0 + 0 B = R0`
/// (Theorem 4.1, checked here against the reported `R0`), which the rollouts' perception errors
/// exceed: the run reports the violations and exits 1. The same config with the estimated slope
/// exits 0 with none.
#[test]
fn rollouts_above_a_falsely_certified_gamma_exit_1() {
    let dir = tempdir();
    let d = dir.path();
    std::fs::write(d.join("honest.toml"), SMALL_SYNTHETIC).unwrap();
    let false_cfg =
        SMALL_SYNTHETIC.replace("[error_model]\n", "[error_model]\nassumed_slope = 0.0\n");
    std::fs::write(d.join("false.toml"), false_cfg).unwrap();
    let run = sightline(
        d,
        &[
            "reproduce",
            "synthetic",
            "--config",
            "honest.toml",
            "--out",
            "honest",
        ],
    );
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let honest: Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("honest/results.json")).unwrap())
            .unwrap();
    assert_eq!(honest["certificate_violations"], 0);
    let s_hat = honest["error_model"]["model"]["slope"].as_f64().unwrap();
    assert!(s_hat > 0.0);

    let run = sightline(
        d,
        &[
            "reproduce",
            "synthetic",
            "--config",
            "false.toml",
            "--out",
            "false",
        ],
    );
    assert_eq!(run.code, Some(1), "{}", run.describe());
    assert!(
        run.stdout
            .contains("certificate violations (a rollout above its certified gamma): "),
        "{}",
        run.describe()
    );
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("false/results.json")).unwrap())
            .unwrap();
    let model = &r["error_model"]["model"];
    assert_eq!(model["slope"].as_f64(), Some(0.0));
    let r0 = model["r0"].as_f64().unwrap();
    // The estimate is still computed, and is the honest run's.
    assert_eq!(
        r["error_model"]["slope_estimated"],
        honest["error_model"]["slope_estimated"]
    );
    let mut violations = 0;
    let mut certified = 0;
    for c in r["controllers"].as_array().unwrap() {
        if c["certified"] != true {
            continue;
        }
        certified += 1;
        let gamma = c["certified_gamma"].as_f64().unwrap();
        assert!(
            (gamma - r0).abs() <= 1e-12 * r0,
            "{}: gamma {gamma} vs R0 {r0}",
            c["label"]
        );
        let check = &c["certificate_check"];
        let worst = c["max_perception_error"].as_f64().unwrap();
        assert!(worst > gamma, "{}: {worst} <= {gamma}", c["label"]);
        assert!(check["gamma_violations"].as_u64().unwrap() > 0, "{check}");
        violations += check["gamma_violations"].as_u64().unwrap()
            + check["safe_set_violations"].as_u64().unwrap()
            + check["radius_violations"].as_u64().unwrap();
    }
    assert!(
        certified >= 2,
        "both robust designs are (falsely) certified"
    );
    assert_eq!(r["certificate_violations"].as_u64(), Some(violations));
    // Bad values of the field are bad input (exit 2), nothing written.
    for bad in ["-1.0", "nan", "inf"] {
        let cfg = SMALL_SYNTHETIC.replace(
            "[error_model]\n",
            &format!("[error_model]\nassumed_slope = {bad}\n"),
        );
        std::fs::write(d.join("bad.toml"), cfg).unwrap();
        let run = sightline(
            d,
            &[
                "reproduce",
                "synthetic",
                "--config",
                "bad.toml",
                "--out",
                "bad",
            ],
        );
        assert_eq!(run.code, Some(2), "{bad}: {}", run.describe());
        assert!(
            run.stderr.contains("error_model.assumed_slope"),
            "{}",
            run.describe()
        );
        assert!(!d.join("bad").exists());
    }
}
