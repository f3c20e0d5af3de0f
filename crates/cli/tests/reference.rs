//! `synth` with `[robust] reference = "known" | "two_dof"` and a reference file, through the
//! binary: bad files exit 2 naming the field; a two-degree-of-freedom design is saved with its
//! plan (`format_version` 3) and `certify` and `audit` check it against the `nu` it stores.
//!
//! The plan: the paper's double integrator (`p+ = p + dt v`, `v+ = v + u`, dt = 0.1) on a
//! circle of radius 1 with `P = 40` steps per lap, in closed form (positions on the circle,
//! velocities the forward differences), so the plant follows it exactly.

mod common;

use common::{sightline, tempdir};
use serde_json::Value;
use std::path::Path;

const PERIOD: usize = 40;
const DT: f64 = 0.1;

/// The robust preset with horizon `t`, a small error model and the given extra `[robust]` keys.
fn config(t: usize, extra: &str) -> String {
    let out = sightline(Path::new("."), &["presets", "paper-waypoint-robust"]);
    assert_eq!(out.code, Some(0), "{}", out.describe());
    assert!(out.stdout.contains("horizon = 200") && out.stdout.contains("[robust]"));
    let text = out
        .stdout
        .replace("horizon = 200", &format!("horizon = {t}"));
    // The robust table is the file's last table: the extra keys go at its end.
    format!("{text}\n{extra}\n")
}

fn circle_states(laps: usize) -> Vec<Vec<f64>> {
    let th = std::f64::consts::TAU / PERIOD as f64;
    let p = |k: usize| [(th * k as f64).cos(), (th * k as f64).sin()];
    (0..PERIOD * laps)
        .map(|k| {
            let (a, b) = (p(k), p(k + 1));
            vec![a[0], (b[0] - a[0]) / DT, a[1], (b[1] - a[1]) / DT]
        })
        .collect()
}

fn csv(rows: &[Vec<f64>]) -> String {
    rows.iter()
        .map(|r| {
            r.iter()
                .map(|v| format!("{v:?}"))
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn run_synth(dir: &Path, cfg: &str, extra_args: &[&str]) -> common::Run {
    std::fs::write(dir.join("c.toml"), cfg).unwrap();
    let mut args = vec!["synth", "c.toml"];
    args.extend_from_slice(extra_args);
    sightline(dir, &args)
}

fn assert_bad(run: &common::Run, field: &str) {
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert!(run.stderr.contains(field), "{}", run.describe());
}

#[test]
fn a_reference_file_with_the_wrong_number_of_columns_exits_2_naming_the_field() {
    let dir = tempdir();
    // two_dof needs one column per state (4): give the positions only.
    let rows: Vec<Vec<f64>> = circle_states(1).iter().map(|x| vec![x[0], x[2]]).collect();
    std::fs::write(dir.path().join("plan.csv"), csv(&rows)).unwrap();
    let cfg = config(
        30,
        "reference = \"two_dof\"\nreference_file = \"plan.csv\"\nperiodic = true",
    );
    let run = run_synth(dir.path(), &cfg, &[]);
    assert_bad(&run, "robust.reference_file");
    assert!(
        run.stderr.contains("2 columns, expected 4"),
        "{}",
        run.describe()
    );
    // known needs one column per tracked state (the preset tracks all 4 states but H has 2
    // columns: refused naming system.h).
    let cfg = config(30, "reference = \"known\"\nreference_file = \"plan.csv\"");
    let run = run_synth(dir.path(), &cfg, &[]);
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert!(
        run.stderr.contains("system.h") || run.stderr.contains("robust.reference_file"),
        "{}",
        run.describe()
    );
}

#[test]
fn a_nan_in_the_reference_file_exits_2_naming_the_field() {
    let dir = tempdir();
    let mut rows = circle_states(1);
    rows[7][2] = f64::NAN;
    std::fs::write(dir.path().join("plan.csv"), csv(&rows)).unwrap();
    let cfg = config(
        30,
        "reference = \"two_dof\"\nreference_file = \"plan.csv\"\nperiodic = true",
    );
    let run = run_synth(dir.path(), &cfg, &[]);
    assert_bad(&run, "robust.reference_file");
    assert!(run.stderr.contains("line 8"), "{}", run.describe());
}

#[test]
fn a_plan_the_plant_cannot_follow_exits_2_naming_the_field() {
    let dir = tempdir();
    // Velocities that are not the position differences: p+ = p + dt v fails.
    let mut rows = circle_states(1);
    rows[5][1] += 0.5;
    std::fs::write(dir.path().join("plan.csv"), csv(&rows)).unwrap();
    let cfg = config(
        30,
        "reference = \"two_dof\"\nreference_file = \"plan.csv\"\nperiodic = true",
    );
    let run = run_synth(dir.path(), &cfg, &[]);
    assert_bad(&run, "robust.reference_file");
    assert!(run.stderr.contains("cannot follow"), "{}", run.describe());
    // A start state off the plan.
    std::fs::write(dir.path().join("plan.csv"), csv(&circle_states(1))).unwrap();
    let cfg = config(
        30,
        "reference = \"two_dof\"\nreference_file = \"plan.csv\"\nperiodic = true\nstart_state = [1.1, 0.0, 0.0, 0.0]",
    );
    let run = run_synth(dir.path(), &cfg, &[]);
    assert_bad(&run, "robust.start_state");
}

#[test]
fn a_period_that_does_not_divide_the_file_exits_2_naming_the_field() {
    let dir = tempdir();
    std::fs::write(dir.path().join("plan.csv"), csv(&circle_states(2))).unwrap();
    let cfg = config(
        30,
        "reference = \"two_dof\"\nreference_file = \"plan.csv\"\nperiodic = true\nperiod = 30",
    );
    let run = run_synth(dir.path(), &cfg, &[]);
    assert_bad(&run, "robust.period");
    assert!(run.stderr.contains("does not divide"), "{}", run.describe());
    // Two whole laps with period 40 are accepted by the reader (the run may still be
    // infeasible: any exit but 2).
    let cfg = config(
        30,
        "reference = \"two_dof\"\nreference_file = \"plan.csv\"\nperiodic = true\nperiod = 40",
    );
    let run = run_synth(dir.path(), &cfg, &[]);
    assert_ne!(run.code, Some(2), "{}", run.describe());
}

#[test]
fn a_two_dof_design_is_saved_with_its_plan_and_certified_and_audited_against_its_nu() {
    let dir = tempdir();
    std::fs::write(dir.path().join("plan.csv"), csv(&circle_states(1))).unwrap();
    // A small start box and the preset's model (S = 0.25, R0 = 0.05, r = 1, r_ref = 0.05).
    let cfg = config(
        40,
        "reference = \"two_dof\"\nreference_file = \"plan.csv\"\nperiodic = true\nstart_half_width = [0.02, 0.0, 0.02, 0.0]\ntracking_states = [0, 2]",
    );
    let run = run_synth(dir.path(), &cfg, &["--json", "--save", "k.json"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let rep: Value = serde_json::from_str(&run.stdout).unwrap();
    assert_eq!(rep["reference_form"], "two_dof");
    let nu = rep["reference_certificate"]["closeness"]["nu"]
        .as_f64()
        .unwrap();
    // nu >= r_ref (the plan's distance from the data) plus a transient >= 0.
    assert!(nu >= 0.05 - 1e-12, "{nu}");
    let file: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("k.json")).unwrap()).unwrap();
    assert_eq!(file["format_version"], 3);
    assert_eq!(file["feedforward"]["period"], PERIOD);
    // The plan's inputs: u = v(k+1) - v(k) for B = [0; 1] per axis, recomputed here.
    let states = circle_states(1);
    let u0 = file["feedforward"]["u_ff"][0][0].as_f64().unwrap();
    assert!((u0 - (states[1][1] - states[0][1])).abs() < 1e-9, "{u0}");
    // The stored spec is the theorem with nu as a given closeness.
    let spec = &file["synthesis"]["certificate_spec"]["closeness"];
    assert_eq!(spec["kind"], "given");
    assert!((spec["nominal_closeness"].as_f64().unwrap() - nu).abs() < 1e-12);
    // certify recomputes it from the taps; audit finds no violation.
    let c = sightline(dir.path(), &["certify", "k.json", "--json"]);
    assert_eq!(c.code, Some(0), "{}", c.describe());
    let cert: Value = serde_json::from_str(&c.stdout).unwrap();
    assert_eq!(cert["certified"], true);
    let b_file = cert["certificate"]["radius_bound"].as_f64().unwrap();
    let b_rep = rep["reference_certificate"]["certificate"]["radius_bound"]
        .as_f64()
        .unwrap();
    assert!(
        (b_file - b_rep).abs() <= 1e-9 * b_rep.max(1.0),
        "{b_file} vs {b_rep}"
    );
    let a = sightline(dir.path(), &["audit", "k.json", "--json"]);
    assert_eq!(a.code, Some(0), "{}", a.describe());
}
