//! End-to-end tests of `sightline design` (issue 12, part 1).

mod common;

use common::{entries, sightline, tempdir};
use ndarray::{Array1, Array2};
use ndarray_npy::NpzWriter;
use serde_json::Value;
use sightline_robust::synthesis::{
    ErrorModel, RobustObjective, RobustProblem, SearchSettings, WaypointTask,
};
use sightline_sim::config::SyntheticConfig;
use sightline_sim::controllers::{design, ControllerKind};
use sightline_sim::design_data::synthetic_design_data;
use sightline_sim::error_model::{build_error_model, ErrorModelInputs};
use sightline_sim::pipeline::StateErrorOracle;
use std::io::Write;
use std::path::Path;

fn json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// A small synthetic experiment: two training trajectories, the radius fixed at 0.5, a lattice
/// of 4 points per radius, T = 50 (seconds, not minutes).
fn small_config() -> SyntheticConfig {
    let mut cfg = SyntheticConfig::default();
    cfg.training.trajectories = 2;
    cfg.training.validation_trajectories = 1;
    cfg.training.holdout_trajectories = 1;
    cfg.error_model.radius = Some(0.5);
    cfg.error_model.grid_points_per_axis = 4;
    cfg.error_model.test_points = 0;
    cfg.synthesis.horizon = 50;
    cfg
}

fn taps(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .flat_map(|m| {
            m.as_array()
                .unwrap()
                .iter()
                .flat_map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
                .collect::<Vec<_>>()
        })
        .collect()
}

fn spec_flags(summary: &Value) -> Vec<String> {
    let m = &summary["model"];
    vec![
        "--slope".into(),
        format!("{:?}", m["slope"].as_f64().unwrap()),
        "--r0".into(),
        format!("{:?}", m["r0"].as_f64().unwrap()),
        "--radius".into(),
        format!("{:?}", m["radius"].as_f64().unwrap()),
        "--delta-ref".into(),
        format!("{:?}", summary["delta_ref"].as_f64().unwrap()),
        "--r-ref".into(),
        format!("{:?}", summary["r_ref"].as_f64().unwrap()),
        "--tracking-states".into(),
        "0,2".into(),
    ]
}

/// Issue 12 §1: on data made from the synthetic camera (the stage 1 of `reproduce synthetic`),
/// `design` reproduces the robust L1 controller that the synthetic pipeline designs: the error
/// model (`R0` to 1e-9, `S` to 1e-6, `Delta_ref`, `r_ref` to 1e-12), the same `gamma` (1e-6), the objective to 1e-6
/// relative, and the FIR taps to 1e-6 of the largest tap. The pipeline side is the sim crate's
/// own stage 2 (`build_error_model`, the lattice slope through the camera and map) and stage 3
/// (`controllers::design`), not `design`'s code. Why the taps can be compared so tightly: both
/// sides pose the same program from the same numbers and the solver is deterministic; the
/// tolerance allows for last-bit differences in the data (the slope is computed from the same
/// lattice samples, once through the oracle and once from SAMPLES.npz) propagated through an
/// interior-point solve to 1e-11. The saved controller is then accepted by `certify` and
/// `audit` (no violation), `reduce` (from the specification stored in the file) and `serve`.
#[test]
fn design_reproduces_the_synthetic_pipelines_robust_controller() {
    let dir = tempdir();
    let d = dir.path();
    let cfg = small_config();
    let (data, trained) = synthetic_design_data(&cfg, 0.5, 4).unwrap();
    data.write_files(d, &cfg).unwrap();

    // The pipeline's own stages 2 and 3 on the same trained map.
    let oracle = StateErrorOracle {
        camera: &trained.camera,
        map: &trained.map,
        velocities: None,
        noise_seed: cfg.seeds().pixel_noise,
    };
    let pos = trained.training_positions();
    let hold = trained.holdout_positions();
    let design_settings = cfg.design_settings();
    let em = build_error_model(
        &ErrorModelInputs {
            settings: &cfg.error_model,
            design: &design_settings,
            reference: &cfg.reference,
            rollouts: &cfg.rollouts,
            training_positions: &pos,
            training_errors: &trained.training_errors,
            holdout_positions: &hold,
            holdout_errors: &trained.holdout_errors,
            test_points: &[],
            slope_samples: None,
            failed_positions: &trained.failed_positions,
        },
        &oracle,
        &|| {},
    )
    .unwrap();
    let pipeline = design(&design_settings, &em, ControllerKind::RobustL1, em.model.r0).unwrap();
    let p_resp = pipeline
        .response
        .as_ref()
        .expect("the pipeline's design is feasible");
    let p_gamma = pipeline.record.gamma_searched.unwrap();
    let p_obj = pipeline.record.objective.unwrap();

    let run = sightline(
        d,
        &[
            "design",
            "--system",
            "SYSTEM.toml",
            "--data",
            "TRAIN.npz",
            "--samples",
            "SAMPLES.npz",
            "--reference",
            "REF.csv",
            "--radius",
            "0.5",
            "--horizon",
            "50",
            "--out",
            "out",
        ],
    );
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let s = json(&d.join("out/summary.json"));
    let e = json(&d.join("out/error_model.json"));
    let close = |a: f64, b: f64, rel: f64, what: &str| {
        assert!(
            (a - b).abs() <= rel * a.abs().max(b.abs()),
            "{what}: design {a} vs pipeline {b}"
        );
    };
    // R0 to 1e-9: the files store p(z) = C x + e, from which `design` recovers e as p(z) - C x,
    // exact to the rounding of C x (|C x| ~ 1, |e| ~ 1e-5: about 1e-11 relative). S to 1e-6:
    // besides, the pipeline's lattice estimate re-evaluates e(x_d) through the camera at rest,
    // while the files carry the logged training error (what a user has); the two differ by
    // float rounding in the training renderer and the map (measured here: 4e-8 on errors of
    // 1e-5 .. 1e-1), which moved S by 2e-9 relative when this test was written.
    let mut de = 0.0f64;
    for (x, e_d) in trained.training_states.iter().zip(&trained.training_errors) {
        let mut e = [0.0; 2];
        sightline_robust::ErrorOracle::error(&oracle, &[x[0], x[2]], &mut e);
        de = de.max((e[0] - e_d[0]).abs()).max((e[1] - e_d[1]).abs());
    }
    assert!(de <= 1e-6, "training errors vs the oracle at rest: {de}");
    close(e["r0"].as_f64().unwrap(), em.model.r0, 1e-9, "R0");
    close(e["slope"].as_f64().unwrap(), em.model.slope, 1e-6, "S");
    close(
        s["delta_ref"].as_f64().unwrap(),
        em.task.delta_ref,
        1e-12,
        "Delta_ref",
    );
    close(s["r_ref"].as_f64().unwrap(), em.task.r_ref, 1e-12, "r_ref");
    close(s["gamma"].as_f64().unwrap(), p_gamma, 1e-6, "gamma");
    close(s["objective"].as_f64().unwrap(), p_obj, 1e-6, "objective");
    assert_eq!(s["outcome"], "certified");
    assert_eq!(
        s["certified_gamma"].as_f64().is_some(),
        pipeline.record.certified_gamma().is_some()
    );
    let ctl = json(&d.join("out/controller.json"));
    for (name, ours) in [
        ("phi_xw", &p_resp.phi_xw),
        ("phi_xe", &p_resp.phi_xe),
        ("phi_uw", &p_resp.phi_uw),
        ("phi_ue", &p_resp.phi_ue),
    ] {
        let theirs = taps(&ctl["response"][name]);
        let mine: Vec<f64> = ours
            .iter()
            .flat_map(|m| m.transpose().iter().copied().collect::<Vec<_>>())
            .collect();
        assert_eq!(theirs.len(), mine.len(), "{name}: tap count");
        let scale = mine.iter().fold(1.0f64, |a, v| a.max(v.abs()));
        let diff = theirs
            .iter()
            .zip(&mine)
            .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
        assert!(
            diff <= 1e-6 * scale,
            "{name}: max tap difference {diff} (scale {scale})"
        );
    }

    // Every command that takes a controller file accepts it.
    let flags = spec_flags(&s);
    let mut args = vec!["certify", "out/controller.json"];
    args.extend(flags.iter().map(String::as_str));
    let run = sightline(d, &args);
    assert_eq!(run.code, Some(0), "certify: {}", run.describe());
    // ... and without flags, from the specification stored in the file.
    let run = sightline(d, &["certify", "out/controller.json", "--json"]);
    assert_eq!(
        run.code,
        Some(0),
        "certify (stored spec): {}",
        run.describe()
    );
    let rep: Value = serde_json::from_str(&run.stdout).unwrap();
    assert_eq!(rep["spec"]["slope"], s["model"]["slope"]);
    assert_eq!(rep["spec"]["radius"], s["model"]["radius"]);
    let mut args = vec!["audit", "out/controller.json", "--steps", "101"];
    args.extend(flags.iter().map(String::as_str));
    let run = sightline(d, &args);
    assert_eq!(run.code, Some(0), "audit: {}", run.describe());
    let run = sightline(
        d,
        &[
            "reduce",
            "out/controller.json",
            "--order",
            "8",
            "--out",
            "small.json",
        ],
    );
    assert!(
        matches!(run.code, Some(0) | Some(5)),
        "reduce: {}",
        run.describe()
    );
    assert!(
        run.stdout.contains("spec") || d.join("small.json").exists(),
        "{}",
        run.describe()
    );
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_sightline"))
        .args(["serve", "out/controller.json", "--stdio"])
        .current_dir(d)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(b"{\"y\": [0.01, -0.02]}\n{\"y\": [0.0, 0.0]}\n")
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let replies: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(replies.len(), 2, "serve: {text}");
    assert_eq!(replies[1]["k"], 1, "serve: {text}");
    assert_eq!(
        replies[0]["u"].as_array().unwrap().len(),
        2,
        "serve: {text}"
    );
    // The certificate in DIR is the one `certify` gives.
    let cert = json(&d.join("out/certificate.json"));
    assert_eq!(cert["certified"], true);
    let m = json(&d.join("out/manifest.json"));
    assert!(m["files"].as_array().unwrap().len() >= 8);
}

fn write_npz(path: &Path, arrays: &[(&str, Array2<f64>)], ints: &[(&str, Array1<i64>)]) {
    let mut w = NpzWriter::new(std::fs::File::create(path).unwrap());
    for (n, a) in arrays {
        w.add_array(*n, a).unwrap();
    }
    for (n, a) in ints {
        w.add_array(*n, a).unwrap();
    }
    w.finish().unwrap();
}

/// States on the unit circle at rest and a measurement `p(z) = C x + e(x)` with a chosen error.
fn circle_data(n: usize, err: impl Fn(f64, f64) -> [f64; 2]) -> (Array2<f64>, Array2<f64>) {
    let mut x = Array2::zeros((n, 4));
    let mut y = Array2::zeros((n, 2));
    for i in 0..n {
        let th = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
        let (p1, p2) = (th.cos(), th.sin());
        x[[i, 0]] = p1;
        x[[i, 2]] = p2;
        let e = err(p1, p2);
        y[[i, 0]] = p1 + e[0];
        y[[i, 1]] = p2 + e[1];
    }
    (x, y)
}

fn system_toml(horizon: usize) -> String {
    format!(
        "[system]\na = [[1.0, 0.1, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.1], [0.0, 0.0, 0.0, 1.0]]\n\
         b = [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 1.0]]\n\
         c = [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]\n\
         h = [[-1.0, 0.0], [0.0, 0.0], [0.0, -1.0], [0.0, 0.0]]\n\
         [cost]\nq = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]\n\
         r = [[1.0, 0.0], [0.0, 1.0]]\n[synthesis]\nhorizon = {horizon}\n[design]\ntracking_states = [0, 2]\n"
    )
}

/// `n + 1` waypoints once around the circle of radius `radius` (header `p1,p2`).
fn reference_csv(n: usize, radius: f64) -> String {
    let mut s = String::from("p1,p2\n");
    for i in 0..=n {
        let th = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
        s.push_str(&format!(
            "{:?},{:?}\n",
            radius * th.cos(),
            radius * th.sin()
        ));
    }
    s
}

/// Issue 12 §1: bad input exits 2 naming the array or field, and nothing is written (not even
/// the output directory).
#[test]
fn bad_input_exits_2_naming_the_array_and_writes_nothing() {
    let dir = tempdir();
    let d = dir.path();
    std::fs::write(d.join("SYSTEM.toml"), system_toml(30)).unwrap();
    std::fs::write(d.join("REF.csv"), reference_csv(400, 1.0)).unwrap();
    let smooth = |p1: f64, p2: f64| [1e-3 * p2, -1e-3 * p1];
    let (x, y) = circle_data(200, smooth);
    write_npz(
        &d.join("good.npz"),
        &[("states", x.clone()), ("measurements", y.clone())],
        &[],
    );
    write_npz(
        &d.join("misnamed.npz"),
        &[("state", x.clone()), ("measurements", y.clone())],
        &[],
    );
    let x3 = x.slice(ndarray::s![.., 0..3]).to_owned();
    write_npz(
        &d.join("shape.npz"),
        &[("states", x3), ("measurements", y.clone())],
        &[],
    );
    let mut ynan = y.clone();
    ynan[[17, 1]] = f64::NAN;
    write_npz(
        &d.join("nan.npz"),
        &[("states", x.clone()), ("measurements", ynan)],
        &[],
    );
    let (xs, ys) = (
        x.slice(ndarray::s![0..3, ..]).to_owned(),
        y.slice(ndarray::s![0..3, ..]).to_owned(),
    );
    write_npz(
        &d.join("few.npz"),
        &[("states", xs), ("measurements", ys)],
        &[],
    );
    let centers: Array1<i64> = Array1::from_vec(vec![0, 5, 200]);
    let sx = x.slice(ndarray::s![0..3, ..]).to_owned();
    let sy = y.slice(ndarray::s![0..3, ..]).to_owned();
    write_npz(
        &d.join("samples.npz"),
        &[("states", sx), ("measurements", sy)],
        &[("centers", centers)],
    );
    // A reference far from the data (the circle shifted by 2).
    let far: String = reference_csv(400, 1.0)
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 {
                format!("{l}\n")
            } else {
                let v: Vec<f64> = l.split(',').map(|c| c.parse().unwrap()).collect();
                format!("{:?},{:?}\n", v[0] + 2.0, v[1])
            }
        })
        .collect();
    std::fs::write(d.join("FAR.csv"), far).unwrap();
    let base = |data: &str| -> Vec<String> {
        [
            "design",
            "--system",
            "SYSTEM.toml",
            "--data",
            data,
            "--reference",
            "REF.csv",
            "--radius",
            "0.3",
            "--out",
            "out",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let with = |mut v: Vec<String>, extra: &[&str]| {
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let replace = |v: Vec<String>, flag: &str, value: &str| {
        let mut v = v;
        let i = v.iter().position(|a| a == flag).unwrap();
        v[i + 1] = value.to_string();
        v
    };
    let cases: Vec<(&str, Vec<String>, &str)> = vec![
        ("wrong array name", base("misnamed.npz"), "array `states`"),
        ("wrong shape", base("shape.npz"), "array `states`"),
        ("NaN", base("nan.npz"), "array `measurements`"),
        (
            "fewer points than states",
            base("few.npz"),
            "array `states`",
        ),
        (
            "centers out of range",
            with(base("good.npz"), &["--samples", "samples.npz"]),
            "array `centers`",
        ),
        (
            "reference outside the data's reach",
            replace(base("good.npz"), "--reference", "FAR.csv"),
            "--reference",
        ),
        (
            "radius <= 0",
            replace(base("good.npz"), "--radius", "0"),
            "--radius",
        ),
        (
            "negative radius",
            replace(base("good.npz"), "--radius", "-0.2"),
            "--radius",
        ),
        ("missing file", base("absent.npz"), "absent.npz"),
    ];
    for (name, args, needle) in &cases {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let run = sightline(d, &a);
        assert_eq!(run.code, Some(2), "{name}: {}", run.describe());
        assert!(
            run.stderr.contains(needle),
            "{name}: expected {needle:?} in {}",
            run.stderr
        );
        assert!(
            !d.join("out").exists(),
            "{name}: the output directory was created"
        );
        assert!(
            entries(d).iter().all(|e| !e.contains(".tmp-")),
            "{name}: a temporary was left: {:?}",
            entries(d)
        );
    }
    // A good run writes; a second one without --force refuses and leaves the first intact.
    let a = base("good.npz");
    let run = sightline(d, &a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let before = std::fs::read(d.join("out/summary.json")).unwrap();
    let run = sightline(d, &a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert!(run.stderr.contains("--force"), "{}", run.stderr);
    assert_eq!(std::fs::read(d.join("out/summary.json")).unwrap(), before);
    let a = with(a, &["--force"]);
    let run = sightline(d, &a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(run.code, Some(0), "{}", run.describe());
}

/// Issue 12 §1: an infeasible design exits 3 with the largest slope and the largest reference
/// distance the program admits; both numbers are checked here by an independent run of the
/// robust program (its exact `gamma_min` LP, not the LP the diagnosis solves) just below and just
/// above them: feasible below, infeasible above.
#[test]
fn infeasible_design_exits_3_with_limits_that_check_against_the_program() {
    let dir = tempdir();
    let d = dir.path();
    let horizon = 30;
    std::fs::write(d.join("SYSTEM.toml"), system_toml(horizon)).unwrap();
    // The reference 0.1 outside the training circle, and an error of slope about 0.3 (R0 =
    // 0.005): infeasible at r = 0.3, but a slope of about 0.25 or a reference within about 0.08
    // of the data would do.
    std::fs::write(d.join("REF.csv"), reference_csv(400, 1.1)).unwrap();
    let steep = |p1: f64, p2: f64| [0.005 * (60.0 * p1).sin(), 0.005 * (60.0 * p2).cos()];
    let (x, y) = circle_data(400, steep);
    write_npz(
        &d.join("TRAIN.npz"),
        &[("states", x), ("measurements", y)],
        &[],
    );
    let run = sightline(
        d,
        &[
            "design",
            "--system",
            "SYSTEM.toml",
            "--data",
            "TRAIN.npz",
            "--reference",
            "REF.csv",
            "--radius",
            "0.3",
            "--out",
            "out",
        ],
    );
    assert_eq!(run.code, Some(3), "{}", run.describe());
    assert!(
        run.stdout.contains("per unit of distance"),
        "{}",
        run.stdout
    );
    assert!(
        run.stdout.contains("collect training data within"),
        "{}",
        run.stdout
    );
    let s = json(&d.join("out/summary.json"));
    assert_eq!(s["outcome"], "infeasible");
    assert!(!d.join("out/controller.json").exists());
    let diag = &s["diagnosis"]["per_radius"][0];
    let slope = diag["slope"].as_f64().unwrap();
    let x_max = diag["limits"]["slope_max"].as_f64().expect("a slope limit");
    let y_max = diag["limits"]["r_ref_max"].as_f64().unwrap();
    let (r0, delta_ref, r_ref) = (
        s["model"]["r0"].as_f64().unwrap(),
        s["delta_ref"].as_f64().unwrap(),
        s["r_ref"].as_f64().unwrap(),
    );
    assert!(x_max < slope, "slope limit {x_max} vs measured {slope}");
    assert!(x_max > 0.0 && y_max > 0.0, "limits {x_max}, {y_max}");
    let feasible = |slope: f64, r_ref: f64| {
        let plant = sightline_sim::error_model::waypoint_plant(0.1, 1.0).unwrap();
        let p = RobustProblem {
            system: plant,
            q_sqrt: sightline_lti::Mat::identity(4, 4),
            r_sqrt: sightline_lti::Mat::identity(2, 2),
            horizon,
            feedthrough: false,
            objective: RobustObjective::L1,
            model: ErrorModel {
                slope,
                r0,
                radius: 0.3,
            },
            task: WaypointTask {
                delta_ref,
                r_ref,
                tracking_states: Some(vec![0, 2]),
            },
            search: SearchSettings::default(),
            solver: sightline_sls::SolverSettings::default(),
        };
        let g = p.gamma_min().unwrap();
        g.status.has_solution() && g.value.is_finite()
    };
    assert!(
        !feasible(slope, r_ref),
        "the measured model must be infeasible"
    );
    assert!(
        feasible(x_max * (1.0 - 1e-3), r_ref),
        "below the slope limit {x_max}"
    );
    assert!(
        !feasible(x_max * (1.0 + 1e-3), r_ref),
        "above the slope limit {x_max}"
    );
    // r_ref enters the row as a constant: the limit is exact, also at the measured slope.
    if y_max < 0.3 {
        let ok_below = feasible(slope, y_max * (1.0 - 1e-3));
        let ok_above = feasible(slope, y_max * (1.0 + 1e-3));
        assert!(
            ok_below && !ok_above,
            "r_ref limit {y_max}: {ok_below} {ok_above}"
        );
    }
}

/// `--radius auto` on the shipped example (`examples/design/`, at `T = 30`): every candidate's
/// slope is recomputed here by a direct loop over SAMPLES.npz (Prop. 3.2 per ball: the largest
/// `||e_j - e_d||_inf / ||x_j - x_d||_inf` over the samples of centre `d` within `r`), its
/// `gamma_min` by the robust program's own LP, and the chosen radius must be the candidate with
/// the smallest `gamma_min`.
#[test]
fn radius_auto_picks_the_smallest_gamma_min_with_slopes_from_the_samples() {
    use ndarray::{Array1, Array2};
    use ndarray_npy::NpzReader;
    let dir = tempdir();
    let d = dir.path();
    let ex = common::workspace_root().join("examples/design");
    let arg = |f: &str| ex.join(f).display().to_string();
    let (sys, train, smp, refc) = (
        arg("SYSTEM.toml"),
        arg("TRAIN.npz"),
        arg("SAMPLES.npz"),
        arg("REF.csv"),
    );
    let run = sightline(
        d,
        &[
            "design",
            "--system",
            &sys,
            "--data",
            &train,
            "--samples",
            &smp,
            "--reference",
            &refc,
            "--horizon",
            "30",
            "--out",
            "out",
        ],
    );
    assert!(matches!(run.code, Some(0) | Some(3)), "{}", run.describe());
    let e = json(&d.join("out/error_model.json"));
    let s = json(&d.join("out/summary.json"));
    let mut t = NpzReader::new(std::fs::File::open(ex.join("TRAIN.npz")).unwrap()).unwrap();
    let tx: Array2<f64> = t.by_name("states").unwrap();
    let ty: Array2<f64> = t.by_name("measurements").unwrap();
    let mut z = NpzReader::new(std::fs::File::open(ex.join("SAMPLES.npz")).unwrap()).unwrap();
    let c: Array1<i64> = z.by_name("centers").unwrap();
    let sx: Array2<f64> = z.by_name("states").unwrap();
    let sy: Array2<f64> = z.by_name("measurements").unwrap();
    // Positions (tracked states 0 and 2) and errors y - C x.
    let pe = |x: &Array2<f64>, y: &Array2<f64>, i: usize| {
        (
            [x[[i, 0]], x[[i, 2]]],
            [y[[i, 0]] - x[[i, 0]], y[[i, 1]] - x[[i, 2]]],
        )
    };
    let inf = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs().max((a[1] - b[1]).abs());
    let slope = |r: f64| {
        let mut m = 0.0f64;
        for j in 0..c.len() {
            let k = c[j] as usize;
            let (xd, ed) = pe(&tx, &ty, k);
            let (xj, ej) = pe(&sx, &sy, j);
            let dist = inf(xj, xd);
            // (Within r up to 1e-12 relative, and not coincident with the centre: the
            // documented rule of the slope estimate for measured samples.)
            if dist <= r * (1.0 + 1e-12) && dist > 1e-12 * r {
                m = m.max(inf(ej, ed) / dist);
            }
        }
        m
    };
    let r0 = (0..tx.nrows())
        .map(|i| {
            let (_, e) = pe(&tx, &ty, i);
            e[0].abs().max(e[1].abs())
        })
        .fold(0.0f64, f64::max);
    let (delta_ref, r_ref) = (
        s["delta_ref"].as_f64().unwrap(),
        s["r_ref"].as_f64().unwrap(),
    );
    let mut feasible: Vec<(f64, f64)> = Vec::new();
    for cand in e["candidates"].as_array().unwrap() {
        let r = cand["radius"].as_f64().unwrap();
        let sl = slope(r);
        let got = cand["slope"].as_f64().unwrap();
        assert!(
            (sl - got).abs() <= 1e-12 * sl.max(1e-300),
            "r = {r}: slope {got} vs {sl}"
        );
        let p = RobustProblem {
            system: sightline_sim::error_model::waypoint_plant(0.1, 1.0).unwrap(),
            q_sqrt: sightline_lti::Mat::identity(4, 4),
            r_sqrt: sightline_lti::Mat::identity(2, 2),
            horizon: 30,
            feedthrough: false,
            objective: RobustObjective::L1,
            model: ErrorModel {
                slope: sl,
                r0,
                radius: r,
            },
            task: WaypointTask {
                delta_ref,
                r_ref,
                tracking_states: Some(vec![0, 2]),
            },
            search: SearchSettings::default(),
            solver: sightline_sls::SolverSettings::default(),
        };
        let g = p.gamma_min().unwrap();
        if g.status.has_solution() && g.value.is_finite() {
            let gm = cand["gamma_min"]
                .as_f64()
                .expect("feasible here, so in the file too");
            assert!(
                (gm - g.value).abs() <= 1e-6 * g.value,
                "r = {r}: gamma_min {gm} vs {}",
                g.value
            );
            feasible.push((r, g.value));
        } else {
            assert!(cand["gamma_min"].is_null(), "r = {r}: infeasible here");
        }
    }
    // The chosen radius has the smallest gamma_min (to the LP's accuracy: candidates whose
    // gamma_min agree to 1e-6 are ties).
    let chosen = e["radius"].as_f64().unwrap();
    match feasible.iter().map(|f| f.1).reduce(f64::min) {
        Some(min) => {
            let at = feasible
                .iter()
                .find(|f| f.0 == chosen)
                .expect("the chosen radius is feasible");
            assert!(
                at.1 <= min * (1.0 + 1e-6),
                "chosen r = {chosen}: {} vs min {min}",
                at.1
            );
        }
        None => assert_eq!(e["radius_reason"]["rule"], "none_feasible"),
    }
    assert_eq!(e["radius_auto"], true);
}
