//! Two-degree-of-freedom controller files (`format_version` 3, a feedforward plan beside the
//! feedback) end to end: load and step against `TwoDofController`, refusals naming the field,
//! `serve --stdio`, `reduce` keeping the plan, the old formats, and numpy applying the plan from
//! the `.npz`.
//!
//! The test file: the paper's double integrator (examples/paper-waypoint.toml, horizon cut to
//! 30 for speed) synthesised by `synth --save`, plus a periodic plan through a circle of `P`
//! waypoints computed here in closed form.

mod common;

use common::{sightline, tempdir};
use serde_json::{json, Value};
use sightline_lti::{Controller, FeedforwardPlan, Mat, StateSpaceController, TwoDofController};
use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

const RADIUS: f64 = 1.0;
const PERIOD: usize = 40;
const DT: f64 = 0.1;
/// The certificate model `reduce` needs for a nominal file (any valid one).
const SPEC: [&str; 10] = [
    "--slope",
    "0.01",
    "--r0",
    "0.01",
    "--radius",
    "1",
    "--delta-ref",
    "0.01",
    "--r-ref",
    "0.01",
];

fn repo(rel: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

/// The circle plan in closed form for `p+ = p + dt v`, `v+ = v + u` per axis: positions
/// `p_k = R (cos(th k), sin(th k))`, `th = 2 pi / P`, so `v_k = (p_{k+1} - p_k) / dt` and
/// `u_k = v_{k+1} - v_k = 2 R (cos th - 1) / dt (cos(th (k+1)), sin(th (k+1)))` (second
/// difference of a sinusoid). State `[p1, v1, p2, v2]`, outputs the positions.
fn circle_plan() -> (Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<f64>) {
    let th = 2.0 * std::f64::consts::PI / PERIOD as f64;
    let g = 2.0 * RADIUS * (th.cos() - 1.0) / DT;
    let u = (0..PERIOD)
        .map(|k| {
            let a = th * (k + 1) as f64;
            vec![g * a.cos(), g * a.sin()]
        })
        .collect();
    let q = (0..PERIOD)
        .map(|k| {
            let a = th * k as f64;
            vec![RADIUS * a.cos(), RADIUS * a.sin()]
        })
        .collect();
    let x0 = vec![
        RADIUS,
        RADIUS * (th.cos() - 1.0) / DT,
        0.0,
        RADIUS * th.sin() / DT,
    ];
    (u, q, x0)
}

fn plan() -> FeedforwardPlan {
    let (u, q, _) = circle_plan();
    FeedforwardPlan::new(u, q, Some(PERIOD), 2, 2).unwrap()
}

fn mat(v: &Value) -> Mat {
    let rows: Vec<Vec<f64>> = serde_json::from_value(v.clone()).unwrap();
    let (r, c) = (rows.len(), rows.first().map_or(0, Vec::len));
    Mat::from_fn(r, c, |i, j| rows[i][j])
}

/// A sparse `{rows, cols, entries: [[i, j, v], ..]}` matrix, duplicates summed.
fn sparse(v: &Value) -> Mat {
    let mut m = Mat::zeros(
        v["rows"].as_u64().unwrap() as usize,
        v["cols"].as_u64().unwrap() as usize,
    );
    for e in v["entries"].as_array().unwrap() {
        let (i, j) = (
            e[0].as_u64().unwrap() as usize,
            e[1].as_u64().unwrap() as usize,
        );
        m[(i, j)] += e[2].as_f64().unwrap();
    }
    m
}

/// The feedback stored in a file of either kind, as a dense controller.
fn feedback(file: &Value) -> StateSpaceController {
    let k = if file["state_space"].is_object() {
        let s = &file["state_space"];
        StateSpaceController::new(
            sparse(&s["ak"]),
            sparse(&s["bk"]),
            sparse(&s["ck"]),
            sparse(&s["dk"]),
        )
    } else {
        let s = &file["controller"];
        StateSpaceController::new(mat(&s["ak"]), mat(&s["bk"]), mat(&s["ck"]), mat(&s["dk"]))
    };
    k.unwrap()
}

/// The plan stored in a file.
fn stored_plan(file: &Value) -> FeedforwardPlan {
    let f = &file["feedforward"];
    FeedforwardPlan::new(
        serde_json::from_value(f["u_ff"].clone()).unwrap(),
        serde_json::from_value(f["q"].clone()).unwrap(),
        f["period"].as_u64().map(|p| p as usize),
        2,
        2,
    )
    .unwrap()
}

fn read(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn write(path: &Path, v: &Value) {
    std::fs::write(path, serde_json::to_string(v).unwrap()).unwrap();
}

/// `synth --save ctl.json` on the paper's plant (T = 30), then `ctl2.json`: the same file with
/// the circle plan (format_version 3, kind "fir").
fn two_dof_files(dir: &Path) -> (Value, Value) {
    let text = std::fs::read_to_string(repo("examples/paper-waypoint.toml")).unwrap();
    assert!(text.contains("horizon = 200"));
    std::fs::write(
        dir.join("c.toml"),
        text.replace("horizon = 200", "horizon = 30"),
    )
    .unwrap();
    let run = sightline(dir, &["synth", "c.toml", "--save", "ctl.json"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let plain = read(&dir.join("ctl.json"));
    let (u, q, x0) = circle_plan();
    let mut v = plain.clone();
    v["format_version"] = json!(3);
    v["kind"] = json!("fir");
    v["feedforward"] = json!({"u_ff": u, "q": q, "period": PERIOD, "x_start": x0});
    write(&dir.join("ctl2.json"), &v);
    (plain, v)
}

/// `serve FILE --stdio` with `lines` on stdin; the parsed replies.
fn serve_stdio(dir: &Path, file: &str, lines: &[String]) -> Vec<Value> {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sightline"))
        .args(["serve", file, "--stdio"])
        .current_dir(dir)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let input = lines.join("\n") + "\n";
    let writer = std::thread::spawn(move || stdin.write_all(input.as_bytes()));
    let out = child.wait_with_output().unwrap();
    writer.join().unwrap().unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn y_line(y: &[f64]) -> String {
    json!({ "y": y }).to_string()
}

/// Measurements near the plan: `q(k mod P) + 0.01 (sin k, cos 1.3 k)`, exactly `q` for `k < 3`.
fn measurement(k: usize) -> Vec<f64> {
    let (_, q, _) = circle_plan();
    let s = if k < 3 { 0.0 } else { 0.01 };
    let kf = k as f64;
    vec![
        q[k % PERIOD][0] + s * kf.sin(),
        q[k % PERIOD][1] + s * (1.3 * kf).cos(),
    ]
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

/// JSON -> load -> step: `serve --stdio` on the two-degree-of-freedom file replies what a
/// `TwoDofController` built here directly (the closed-form plan and the stored feedback) gives,
/// across the period's wrap-around and a reset; with `y = q(k)` and a zero state the reply is
/// the closed-form `u_ff(k)`.
#[test]
fn serve_stdio_replies_equal_a_local_two_dof_controller() {
    let dir = tempdir();
    let d = dir.path();
    let (_, file) = two_dof_files(d);
    let mut local = TwoDofController::new(plan(), feedback(&file)).unwrap();
    let steps = PERIOD + 15;
    let mut lines: Vec<String> = (0..steps).map(|k| y_line(&measurement(k))).collect();
    lines.push(json!({"reset": true}).to_string());
    lines.extend((0..5).map(|k| y_line(&measurement(k))));
    let replies = serve_stdio(d, "ctl2.json", &lines);
    assert_eq!(replies.len(), lines.len());
    let (u_ff, _, _) = circle_plan();
    let mut u = [0.0; 2];
    let mut want_k = 0;
    for (line, reply) in lines.iter().zip(&replies) {
        if line.contains("reset") {
            assert_eq!(reply["k"], 0, "{reply}");
            local.reset();
            want_k = 0;
            continue;
        }
        let y: Vec<f64> =
            serde_json::from_value(serde_json::from_str::<Value>(line).unwrap()["y"].clone())
                .unwrap();
        local.step(&y, &mut u);
        assert_eq!(reply["k"], want_k, "{reply}");
        let got: Vec<f64> = serde_json::from_value(reply["u"].clone()).unwrap();
        for j in 0..2 {
            assert!(
                close(got[j], u[j], 1e-10),
                "k = {want_k}: served {got:?}, local {u:?}"
            );
            if want_k < 3 {
                assert!(
                    close(got[j], u_ff[want_k][j], 1e-15),
                    "k = {want_k}: {got:?} vs u_ff"
                );
            }
        }
        want_k += 1;
    }
    // The plan matters: the plain file answers differently at step 0.
    let plain = serve_stdio(d, "ctl.json", &lines[..1]);
    assert_eq!(plain[0]["u"], json!([0.0, 0.0]));
}

/// A plan the plant cannot follow, a wrong period or width, and a version that does not match
/// the section are refused with exit code 2 naming the field, by every command that loads the
/// file; the unedited file loads.
#[test]
fn bad_plans_are_refused_naming_the_field() {
    let dir = tempdir();
    let d = dir.path();
    let (_, good) = two_dof_files(d);
    type Edit = Box<dyn Fn(&mut Value)>;
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "q_off",
            Box::new(|v: &mut Value| {
                v["feedforward"]["q"][5][0] =
                    json!(v["feedforward"]["q"][5][0].as_f64().unwrap() + 0.01)
            }),
            "feedforward.q",
        ),
        (
            "start_off",
            Box::new(|v: &mut Value| {
                v["feedforward"]["x_start"][1] =
                    json!(v["feedforward"]["x_start"][1].as_f64().unwrap() + 0.01)
            }),
            "feedforward.q",
        ),
        (
            "period",
            Box::new(|v: &mut Value| v["feedforward"]["period"] = json!(PERIOD - 1)),
            "feedforward.period",
        ),
        // Not periodic: past the end the last entry is held, where the plant (moving) cannot stay.
        (
            "not_periodic",
            Box::new(|v: &mut Value| v["feedforward"]["period"] = Value::Null),
            "feedforward.q",
        ),
        (
            "u_width",
            Box::new(|v: &mut Value| v["feedforward"]["u_ff"][2] = json!([0.0])),
            "feedforward.u_ff",
        ),
        (
            "start_len",
            Box::new(|v: &mut Value| v["feedforward"]["x_start"] = json!([1.0, 0.0, 0.0])),
            "feedforward.x_start",
        ),
        (
            "no_section",
            Box::new(|v: &mut Value| {
                v.as_object_mut().unwrap().remove("feedforward");
            }),
            "format_version",
        ),
        (
            "old_version",
            Box::new(|v: &mut Value| v["format_version"] = json!(1)),
            "format_version",
        ),
        (
            "kind",
            Box::new(|v: &mut Value| v["kind"] = json!("lqg")),
            "kind",
        ),
    ];
    let mut files = vec![("good.json".to_string(), None)];
    for (name, edit, field) in &cases {
        let mut v = good.clone();
        edit(&mut v);
        let f = format!("{name}.json");
        write(&d.join(&f), &v);
        files.push((f, Some(*field)));
    }
    write(&d.join("good.json"), &good);
    for (f, field) in &files {
        let mut certify = vec!["certify", f.as_str()];
        certify.extend_from_slice(&SPEC);
        let mut reduce = vec![
            "reduce",
            f.as_str(),
            "--order",
            "4",
            "--out",
            "o.json",
            "--force",
        ];
        reduce.extend_from_slice(&SPEC);
        for args in [vec!["serve", f.as_str(), "--stdio"], certify, reduce] {
            let run = sightline(d, &args);
            match field {
                Some(field) => {
                    assert_eq!(run.code, Some(2), "{f} {args:?}: {}", run.describe());
                    assert!(run.stderr.contains(field), "{f} {args:?}: {}", run.stderr);
                }
                None => assert!(
                    matches!(run.code, Some(0) | Some(5)),
                    "{f} {args:?}: {}",
                    run.describe()
                ),
            }
        }
        if field.is_some() {
            assert!(!d.join("o.json").exists(), "{f}: reduce left output behind");
        } else {
            let _ = std::fs::remove_file(d.join("o.json"));
            let _ = std::fs::remove_file(d.join("o.npz"));
        }
    }
}

/// The closed loop `x+ = A x + B u`, `y = C x + e_k` under `ctrl` from `x0` for `steps` steps
/// with `e_k = noise (sin 0.7 k, cos 0.3 k)`: the states and the largest `|C x_k - q(k)|`.
fn run_loop(
    file: &Value,
    ctrl: &mut dyn Controller,
    x0: &[f64],
    steps: usize,
    noise: f64,
) -> (Vec<Vec<f64>>, f64) {
    let (a, b, c) = (
        mat(&file["system"]["a"]),
        mat(&file["system"]["b"]),
        mat(&file["system"]["c"]),
    );
    let (_, q, _) = circle_plan();
    let mut x = nalgebra::DVector::from_column_slice(x0);
    let mut u = [0.0; 2];
    let mut states = Vec::new();
    let mut worst: f64 = 0.0;
    ctrl.reset();
    for k in 0..steps {
        let kf = k as f64;
        let pos = &c * &x;
        for j in 0..2 {
            worst = worst.max((pos[j] - q[k % PERIOD][j]).abs());
        }
        let y = [
            pos[0] + noise * (0.7 * kf).sin(),
            pos[1] + noise * (0.3 * kf).cos(),
        ];
        ctrl.step(&y, &mut u);
        x = &a * &x + &b * nalgebra::DVector::from_column_slice(&u);
        states.push(x.iter().copied().collect());
    }
    (states, worst)
}

fn max_diff(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    a.iter()
        .flatten()
        .zip(b.iter().flatten())
        .fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

/// `reduce` at full order (`--tolerance 1e-9`: `||K - K_r||_Hinf <= 1e-9`) keeps the plan and
/// the file's version, and the reduced two-degree-of-freedom loop reproduces the full one (both
/// simulated here from the stored matrices and plans); the certificate is the one of the same
/// feedback without a plan.
#[test]
fn reduce_at_full_order_keeps_the_plan_and_the_closed_loop() {
    let dir = tempdir();
    let d = dir.path();
    let (_, file) = two_dof_files(d);
    let mut with = vec![
        "reduce",
        "ctl2.json",
        "--tolerance",
        "1e-9",
        "--out",
        "red.json",
        "--json",
    ];
    with.extend_from_slice(&SPEC);
    let run = sightline(d, &with);
    assert!(matches!(run.code, Some(0) | Some(5)), "{}", run.describe());
    let rep2: Value = serde_json::from_str(&run.stdout).unwrap();
    let mut without = vec![
        "reduce",
        "ctl.json",
        "--tolerance",
        "1e-9",
        "--out",
        "plain.json",
        "--json",
    ];
    without.extend_from_slice(&SPEC);
    let run = sightline(d, &without);
    assert!(matches!(run.code, Some(0) | Some(5)), "{}", run.describe());
    let rep1: Value = serde_json::from_str(&run.stdout).unwrap();
    for key in [
        "order",
        "full_certificate",
        "certificate",
        "certified",
        "closed_loop_deviation",
    ] {
        assert_eq!(rep1[key], rep2[key], "{key}");
    }
    let red = read(&d.join("red.json"));
    assert_eq!(red["format_version"], 3);
    assert_eq!(red["kind"], "state_space");
    assert_eq!(red["feedforward"], file["feedforward"]);
    let plain = read(&d.join("plain.json"));
    assert_eq!(plain["format_version"], 2);
    assert!(plain.get("feedforward").is_none());

    let (_, _, x0) = circle_plan();
    let mut full = TwoDofController::new(plan(), feedback(&file)).unwrap();
    let mut reduced = TwoDofController::new(stored_plan(&red), feedback(&red)).unwrap();
    assert!(feedback(&red).ak.nrows() < feedback(&file).ak.nrows());
    // From the plan's start state without noise both loops stay on the plan (the feedback sees
    // y - q = 0): the plan indexing wraps at P as the plant does.
    for ctrl in [&mut full as &mut dyn Controller, &mut reduced] {
        let (_, dev) = run_loop(&file, ctrl, &x0, 3 * PERIOD, 0.0);
        assert!(dev < 1e-9, "deviation from the plan {dev:e}");
    }
    let x_off: Vec<f64> = x0
        .iter()
        .zip([0.05, 0.0, -0.05, 0.0])
        .map(|(a, b)| a + b)
        .collect();
    let (sf, dev_full) = run_loop(&file, &mut full, &x_off, 3 * PERIOD, 0.01);
    let (sr, _) = run_loop(&file, &mut reduced, &x_off, 3 * PERIOD, 0.01);
    assert!(
        dev_full > 0.01,
        "the perturbed run leaves the plan ({dev_full})"
    );
    let diff = max_diff(&sf, &sr);
    assert!(
        diff < 1e-6,
        "reduced and full two-degree-of-freedom loops differ by {diff:e}"
    );
}

/// The `.npz` that `reduce` writes beside the reduced two-degree-of-freedom file, read by
/// numpy, applies the plan as the Rust loop does ([`numpy_applies_the_plan`]). Optional: it
/// needs python3 with numpy, which `.ci/run` installs (it sets `SIGHTLINE_REQUIRE_NUMPY=1`, so
/// there a missing numpy is a failure); elsewhere it warns on stderr that it did not run.
#[test]
fn optional_numpy_applies_the_reduced_two_dof_plan() {
    let probe = Command::new("python3")
        .args(["-c", "import numpy"])
        .output();
    if !matches!(probe, Ok(ref o) if o.status.success()) {
        assert!(
            std::env::var_os("SIGHTLINE_REQUIRE_NUMPY").is_none(),
            "SIGHTLINE_REQUIRE_NUMPY is set but python3 cannot import numpy"
        );
        eprintln!("WARNING: python3 with numpy not available; optional_numpy_applies_the_reduced_two_dof_plan did NOT run (set SIGHTLINE_REQUIRE_NUMPY=1 to make this a failure)");
        return;
    }
    let dir = tempdir();
    let d = dir.path();
    let (_, file) = two_dof_files(d);
    let mut with = vec![
        "reduce",
        "ctl2.json",
        "--tolerance",
        "1e-9",
        "--out",
        "red.json",
    ];
    with.extend_from_slice(&SPEC);
    let run = sightline(d, &with);
    assert!(d.join("red.npz").is_file(), "{}", run.describe());
    let red = read(&d.join("red.json"));
    let mut reduced = TwoDofController::new(stored_plan(&red), feedback(&red)).unwrap();
    let (_, _, x0) = circle_plan();
    let x_off: Vec<f64> = x0
        .iter()
        .zip([0.05, 0.0, -0.05, 0.0])
        .map(|(a, b)| a + b)
        .collect();
    let (sr, _) = run_loop(&file, &mut reduced, &x_off, 3 * PERIOD, 0.01);
    numpy_applies_the_plan(&d.join("red.npz"), &sr, &x_off);
}

/// numpy reads the `.npz` and runs the loop of [`run_loop`] with the realisation and the plan
/// arrays (its own implementation of `u = u_ff(i) + C xi + D (y - q(i))`, `i = k mod P`); its
/// states equal the Rust run's. Needs python3 with numpy (the caller checks).
fn numpy_applies_the_plan(npz: &Path, rust_states: &[Vec<f64>], x_off: &[f64]) {
    let script = r#"
import json, sys
import numpy as np
f = np.load(sys.argv[1])
assert bool(f["feedforward"]), "no feedforward arrays"
u_ff, q, x0, period = f["ff_u"], f["ff_q"], f["ff_x0"], int(f["ff_period"])
A, B, C, D = f["A"], f["B"], f["C"], f["D"]
pa, pb, pc = f["plant_A"], f["plant_B"], f["plant_C"]
def run(x, steps, noise):
    xi = np.zeros(A.shape[0])
    states, worst = [], 0.0
    for k in range(steps):
        i = k % period if period > 0 else min(k, len(u_ff) - 1)
        pos = pc @ x
        worst = max(worst, float(np.abs(pos - q[i]).max()))
        y = pos + noise * np.array([np.sin(0.7 * k), np.cos(0.3 * k)])
        dy = y - q[i]
        u = u_ff[i] + C @ xi + D @ dy
        xi = A @ xi + B @ dy
        x = pa @ x + pb @ u
        states.append([float(v) for v in x])
    return states, worst
_, dev = run(x0.copy(), 3 * period, 0.0)
off = np.array(json.loads(sys.argv[2]))
states, _ = run(off, 3 * period, 0.01)
print(json.dumps({"dev": dev, "states": states, "period": period, "x0": [float(v) for v in x0]}))
"#;
    let out = Command::new("python3")
        .args([
            "-c",
            script,
            npz.to_str().unwrap(),
            &serde_json::to_string(x_off).unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["period"], PERIOD);
    let (_, _, x0) = circle_plan();
    let x0_np: Vec<f64> = serde_json::from_value(v["x0"].clone()).unwrap();
    assert!(max_diff(&[x0_np], &[x0]) < 1e-15, "{}", v["x0"]);
    assert!(v["dev"].as_f64().unwrap() < 1e-9, "{}", v["dev"]);
    let states: Vec<Vec<f64>> = serde_json::from_value(v["states"].clone()).unwrap();
    assert_eq!(states.len(), rust_states.len());
    let diff = max_diff(&states, rust_states);
    assert!(
        diff < 1e-9,
        "numpy's loop differs from the Rust loop by {diff:e}"
    );
}

/// The committed files of the earlier formats (tests/fixtures/README.md) still load: `serve`
/// replies what their stored realisation gives (simulated here), `certify` certifies them, and
/// they have no plan.
#[test]
fn old_format_fixture_files_still_load() {
    let dir = tempdir();
    let d = dir.path();
    for (name, version) in [
        ("controller-v1-fir.json", 1),
        ("controller-v2-state-space.json", 2),
    ] {
        let src = repo("crates/cli/tests/fixtures").join(name);
        std::fs::copy(&src, d.join(name)).unwrap();
        let file = read(&src);
        assert_eq!(file["format_version"], version);
        assert!(file.get("feedforward").is_none());
        let mut local = feedback(&file);
        let lines: Vec<String> = (0..12)
            .map(|k| y_line(&[(k as f64 * 0.4).sin(), 0.1 * k as f64]))
            .collect();
        let replies = serve_stdio(d, name, &lines);
        let mut u = [0.0];
        for (k, (line, reply)) in lines.iter().zip(&replies).enumerate() {
            let y: Vec<f64> =
                serde_json::from_value(serde_json::from_str::<Value>(line).unwrap()["y"].clone())
                    .unwrap();
            local.step(&y, &mut u);
            assert_eq!(reply["k"], k);
            let got = reply["u"][0].as_f64().unwrap();
            assert!(close(got, u[0], 1e-10), "{name} k = {k}: {got} vs {}", u[0]);
        }
        let mut certify = vec!["certify", name];
        certify.extend_from_slice(&SPEC);
        let run = sightline(d, &certify);
        assert_eq!(run.code, Some(0), "{name}: {}", run.describe());
    }
}
