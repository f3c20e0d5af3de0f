//! Successful runs of the commands that had only bad-input tests through the binary: `sweep`
//! and `sweep merge`, `necessity`, a tiny `reproduce dashboard --map vo`, and the `bench`
//! modes. Each run is kept tiny (CI budget); each test checks a result it can recompute or a
//! published number, not only the exit code.

mod common;

use common::{sightline, tempdir, workspace_root};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

fn json(stdout: &str) -> Value {
    serde_json::from_str(stdout).unwrap_or_else(|e| panic!("not JSON ({e}):\n{stdout}"))
}

/// A 2 x 1 sweep of the authors' setting, cut down to seconds: two rollouts per controller,
/// small images, few training trajectories.
fn tiny_sweep(dir: &Path) -> String {
    let base = workspace_root().join("examples/reproduce/authors-v1.toml");
    let text = format!(
        "base = \"{}\"\nfail_distance = 0.1\n\n[set]\nrollouts.count = 2\nrollouts.steps = 20\n\
         camera.width = 16\ncamera.height = 16\ntraining.trajectories = 2\ntraining.steps = 40\n\
         error_model.grid_points_per_axis = 2\nerror_model.test_points = 0\n\
         error_model.radius_candidates = [0.1]\nsynthesis.horizon = 20\n\n\
         [[axes]]\nname = \"camera.sigma_fraction\"\nvalues = [0.08, 0.13]\n",
        base.display().to_string().replace('\\', "/")
    );
    std::fs::write(dir.join("sweep.toml"), &text).unwrap();
    "sweep.toml".into()
}

fn run_env(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sightline"));
    c.args(args).current_dir(dir);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run sightline")
}

/// `sweep` on one run, on two shards merged, and on one thread: `cells.csv` (which holds no
/// timing) is byte-identical in all three.
#[test]
fn sweep_shards_merged_and_one_thread_are_byte_identical() {
    let dir = tempdir();
    let d = dir.path();
    let cfg = tiny_sweep(d);
    let full = sightline(d, &["sweep", "--config", &cfg, "--out", "full"]);
    assert_eq!(full.code, Some(0), "{}", full.describe());
    for i in 1..=2 {
        let shard = format!("{i}/2");
        let out = format!("shard{i}");
        let run = sightline(
            d,
            &["sweep", "--config", &cfg, "--out", &out, "--shard", &shard],
        );
        assert_eq!(run.code, Some(0), "{}", run.describe());
    }
    let run = sightline(
        d,
        &["sweep", "merge", "shard1", "shard2", "--out", "merged"],
    );
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let one = run_env(
        d,
        &["sweep", "--config", &cfg, "--out", "one"],
        &[("RAYON_NUM_THREADS", "1")],
    );
    assert_eq!(
        one.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&one.stderr)
    );
    let read = |p: &str| std::fs::read(d.join(p).join("cells.csv")).unwrap();
    let a = read("full");
    assert_eq!(a, read("merged"), "merged shards differ from one run");
    assert_eq!(a, read("one"), "one thread differs from all threads");
    // Two cells of four controllers, plus the header; each shard holds one cell.
    let text = String::from_utf8(a).unwrap();
    assert_eq!(text.lines().count(), 1 + 2 * 4, "{text}");
    let s1 = String::from_utf8(read("shard1")).unwrap();
    assert_eq!(s1.lines().count(), 1 + 4, "{s1}");
    assert!(text
        .lines()
        .next()
        .unwrap()
        .starts_with("cell,camera.sigma_fraction,"));
    for f in ["sweep.json", "manifest.json"] {
        assert!(d.join("merged").join(f).exists(), "merged lacks {f}");
    }
}

/// The `bench` modes that run in seconds: each exits 0 and prints JSON with its keys.
#[test]
fn bench_modes_run_and_print_their_keys() {
    let dir = tempdir();
    let d = dir.path();
    let run = sightline(d, &["bench", "--quick", "--runs", "1", "--json"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let _ = json(&run.stdout);
    let run = sightline(d, &["bench", "--audit", "--runs", "1", "--json"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let a = json(&run.stdout);
    for k in [
        "case",
        "runs",
        "median_seconds",
        "min_seconds",
        "worst_found",
        "bound",
        "violation",
    ] {
        assert!(a.get(k).is_some(), "bench --audit lacks {k}: {a:#}");
    }
    assert_eq!(a["violation"], false);
    assert!(a["worst_found"].as_f64().unwrap() <= a["bound"].as_f64().unwrap());
}

/// The infinite-horizon LQG controller of the Section 4.4 example, computed here from two
/// Riccati recursions iterated to convergence (not with the workspace's solvers): the double
/// integrator `x+ = [[1, dt], [0, 1]] x + [0; 1] u + w`, `y = x + e`, `Q = R = W = V = I`,
/// strictly proper (Kalman predictor `xh+ = A xh + B u + L (y - xh)`, `u = -K xh`). Returns the
/// taps `Phi_xe(t)`, `t = 1..=taps`, of the closed loop from `e` to `x`: in the coordinates
/// `(x, x - xh)` the loop is `A_cl = [[A - B K, B K], [0, A - L]]`, `e` enters as `[0; -L]`,
/// so `Phi_xe(t) = [I 0] A_cl^(t-1) [0; -L]`.
fn lqg_phi_xe(dt: f64, taps: usize) -> Vec<nalgebra::Matrix2<f64>> {
    use nalgebra::{Matrix2, Matrix2x1, Matrix4, Matrix4x2};
    let a = Matrix2::new(1.0, dt, 0.0, 1.0);
    let b = Matrix2x1::new(0.0, 1.0);
    let i2 = Matrix2::<f64>::identity();
    // Control Riccati recursion P = Q + A'PA - A'PB (R + B'PB)^-1 B'PA.
    let mut p = i2;
    for _ in 0..100_000 {
        let s = 1.0 + (b.transpose() * p * b)[(0, 0)];
        let next = i2 + a.transpose() * p * a - a.transpose() * p * b * (b.transpose() * p * a) / s;
        let done = (next - p).amax() <= 1e-15 * next.amax();
        p = next;
        if done {
            break;
        }
    }
    let k = (b.transpose() * p * a) / (1.0 + (b.transpose() * p * b)[(0, 0)]);
    // Filter Riccati recursion (C = I): P = W + A P A' - A P (V + P)^-1 P A'.
    let mut pf = i2;
    for _ in 0..100_000 {
        let inv = (i2 + pf).try_inverse().unwrap();
        let next = i2 + a * pf * a.transpose() - a * pf * inv * pf * a.transpose();
        let done = (next - pf).amax() <= 1e-15 * next.amax();
        pf = next;
        if done {
            break;
        }
    }
    let l = a * pf * (i2 + pf).try_inverse().unwrap();
    let bk = b * k;
    let mut acl = Matrix4::<f64>::zeros();
    acl.fixed_view_mut::<2, 2>(0, 0).copy_from(&(a - bk));
    acl.fixed_view_mut::<2, 2>(0, 2).copy_from(&bk);
    acl.fixed_view_mut::<2, 2>(2, 2).copy_from(&(a - l));
    let mut s = Matrix4x2::<f64>::zeros();
    s.fixed_view_mut::<2, 2>(2, 0).copy_from(&(-l));
    let mut out = Vec::with_capacity(taps);
    for _ in 0..taps {
        out.push(s.fixed_view::<2, 2>(0, 0).into_owned());
        s = acl * s;
    }
    out
}

/// `necessity` at `dt = 0.5` against the LQG controller computed in [`lqg_phi_xe`]:
/// `||Phi_xe||_L1` and `S = 1/||Phi_xe||_L1` (the paper's 0.276), the paper's
/// `J = [[-S, 0], [-S, 0]]` (from the DC gain `Phi_xe(1)` computed here), and the table: every
/// row with `alpha < 1/S` is stable (small gain: `S ||Phi_xe||_L1 <= alpha S < 1`), and every row
/// with `alpha >= 1/S` has the unconstrained response, whose loop `1 - S sum_t g_t z^-t` has its
/// spectral radius computed here from the LQG taps (1: a root at `z = 1`), so it is not stable.
#[test]
fn necessity_matches_an_independent_lqg_computation() {
    let dir = tempdir();
    let run = sightline(dir.path(), &["necessity", "--json", "--horizon", "60"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let r = json(&run.stdout);

    let taps = lqg_phi_xe(0.5, 2000);
    let tail = taps[1999].amax();
    assert!(tail < 1e-30, "the LQG loop decays: tap 2000 is {tail:e}");
    let row_sum =
        |i: usize| -> f64 { taps.iter().map(|f| f[(i, 0)].abs() + f[(i, 1)].abs()).sum() };
    let (xe, row) = if row_sum(0) >= row_sum(1) {
        (row_sum(0), 0)
    } else {
        (row_sum(1), 1)
    };
    let s_ref = 1.0 / xe;
    let dc: nalgebra::Matrix2<f64> = taps.iter().sum();
    // The proposition's hypothesis, here: the L1 norm is attained at the DC gain.
    assert!(((dc[(row, 0)].abs() + dc[(row, 1)].abs()) - xe).abs() <= 1e-12 * xe);
    let w = [dc[(row, 0)].signum(), dc[(row, 1)].signum()];

    let s = r["slope"].as_f64().unwrap();
    let got_xe = r["phi_xe_l1"].as_f64().unwrap();
    assert!(
        (s * got_xe - 1.0).abs() <= 1e-12,
        "S = 1/||Phi_xe||: {s} * {got_xe}"
    );
    // The FIR optimum at T = 60 equals the LQG response up to the solver's tolerance (the H2
    // objective is flat at its minimiser: a duality gap eps leaves the response O(sqrt(eps)),
    // 3e-5 at the default 1e-9, from the minimiser; the FIR truncation is below 1e-12 here).
    assert!(
        (got_xe - xe).abs() <= 1e-4 * xe,
        "||Phi_xe||_L1 = {got_xe}, LQG (computed here) {xe}"
    );
    assert!(
        (s_ref - 0.276).abs() < 5e-4,
        "LQG S = {s_ref}, the paper: 0.276"
    );
    assert!((s - 0.276).abs() < 5e-4, "S = {s}, the paper: 0.276");
    // J = S w v' with v = e_row: the paper's [[-S, 0], [-S, 0]].
    assert_eq!((row, w), (0, [-1.0, -1.0]), "DC gain {dc}");
    let j: Vec<Vec<f64>> = serde_json::from_value(r["j"].clone()).unwrap();
    for (ji, want) in j.iter().zip([[-s_ref, 0.0], [-s_ref, 0.0]]) {
        for (a, b) in ji.iter().zip(want) {
            assert!(
                (a - b).abs() <= 1e-4 * s_ref,
                "J = {j:?}, computed here {want:?}"
            );
        }
    }
    assert_eq!(r["j_matches_paper"], true);

    // The loop polynomial of the unconstrained response, from the LQG taps (first 60, as the
    // FIR horizon): the companion matrix of z^T - S sum_t g_t z^(T-t), g_t = v' Phi_xe(t) w.
    let t = 60;
    let g: Vec<f64> = taps[..t]
        .iter()
        .map(|f| f[(row, 0)] * w[0] + f[(row, 1)] * w[1])
        .collect();
    let mut comp = nalgebra::DMatrix::<f64>::zeros(t, t);
    for (k, gk) in g.iter().enumerate() {
        comp[(0, k)] = s_ref * gk;
    }
    for k in 1..t {
        comp[(k, k - 1)] = 1.0;
    }
    let rho_bar = comp
        .complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max);
    assert!(
        (rho_bar - 1.0).abs() < 1e-6,
        "rho of the LQG loop {rho_bar}"
    );

    let table = r["table"].as_array().unwrap();
    let (mut below, mut above) = (0, 0);
    for row in table {
        let f = row["alpha_times_s"].as_f64().unwrap();
        let alpha = row["alpha"].as_f64().unwrap();
        let rho = row["spectral_radius"].as_f64().unwrap();
        let achieved = row["phi_xe_l1"].as_f64().unwrap();
        assert!(achieved <= alpha * (1.0 + 1e-6), "{row}");
        if f < 1.0 - 1e-3 {
            below += 1;
            assert!(s * achieved < 1.0, "small gain: {row}");
            assert!(rho < 1.0, "alpha S = {f}: rho = {rho}");
            assert_eq!(row["stable"], true, "{row}");
        } else if f >= 1.0 {
            above += 1;
            assert!(
                (rho - rho_bar).abs() <= 1e-4,
                "alpha S = {f}: rho = {rho}, the LQG loop's {rho_bar}"
            );
            assert_eq!(row["stable"], false, "{row}");
        }
    }
    assert!(
        below >= 4 && above >= 4,
        "the table brackets 1/S: {table:?}"
    );
}

/// Set `path` (dotted) in a TOML table, creating tables on the way.
fn set(cfg: &mut toml::Table, path: &str, v: toml::Value) {
    let keys: Vec<&str> = path.split('.').collect();
    let mut t = cfg;
    for k in &keys[..keys.len() - 1] {
        t = t
            .entry(k.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .unwrap_or_else(|| panic!("{k} is not a table"));
    }
    t.insert(keys[keys.len() - 1].to_string(), v);
}

/// `reproduce dashboard --map KIND --print-config`, cut down by `edits` and written to
/// `NAME.toml` in `dir`; returns the config's `plant.metres_per_unit`.
fn dashboard_config(dir: &Path, kind: &str, edits: &[(&str, toml::Value)]) -> (String, f64) {
    let printed = sightline(
        dir,
        &["reproduce", "dashboard", "--map", kind, "--print-config"],
    );
    assert_eq!(printed.code, Some(0), "{}", printed.describe());
    let mut cfg: toml::Table = toml::from_str(&printed.stdout).unwrap();
    let m = cfg["plant"]["metres_per_unit"]
        .as_float()
        .expect("plant.metres_per_unit");
    for (k, v) in edits {
        set(&mut cfg, k, v.clone());
    }
    let name = format!("{kind}.toml");
    std::fs::write(dir.join(&name), toml::to_string(&cfg).unwrap()).unwrap();
    (name, m)
}

/// The VO dashboard at the sizes of `crates/sim/tests/dashboard_vo.rs` (240 x 180 frames, a
/// 60-frame database, one profile frame per pose within 4 m, short rollouts), with an `R0`
/// floor of 1 cm so that the slope is the norm excess, recomputable from `vo_profile.csv`.
fn tiny_vo(dir: &Path) -> (String, f64) {
    use toml::Value::{Float, Integer};
    // The radius (0.75 m) and the floor (1 cm) are given in state units: metres / 40.
    let m = 40.0;
    let out = dashboard_config(
        dir,
        "vo",
        &[
            ("camera.width", Integer(240)),
            ("camera.height", Integer(180)),
            ("map.vo.database_frames", Integer(60)),
            ("map.vo.profile_frames_per_pose", Integer(1)),
            ("map.vo.profile_radius", Float(4.0)),
            ("map.vo.localisation.orb.n_features", Integer(1000)),
            ("error_model.radius", Float(0.75 / m)),
            ("error_model.r0_floor", Float(0.01 / m)),
            ("error_model.test_points", Integer(12)),
            ("synthesis.horizon", Integer(40)),
            ("rollouts.count", Integer(2)),
            ("rollouts.steps", Integer(30)),
            ("output.contact_sheet_frames", Integer(0)),
        ],
    );
    assert_eq!(out.1, m, "plant.metres_per_unit");
    out
}

/// The CNN dashboard at the sizes of the sim crate's tests (24 x 18 working frames, 200
/// training frames, 8 filters), short rollouts.
fn tiny_cnn(dir: &Path) -> String {
    use toml::Value::{Float, Integer};
    dashboard_config(
        dir,
        "cnn",
        &[
            ("map.cnn.camera.width", Integer(24)),
            ("map.cnn.camera.height", Integer(18)),
            ("map.cnn.data.frames", Integer(200)),
            ("map.cnn.validation_frames", Integer(50)),
            ("map.cnn.holdout_frames", Integer(50)),
            ("map.cnn.features.filters", Integer(8)),
            ("map.cnn.features.dictionary_patches", Integer(5000)),
            ("error_model.radius", Float(0.75)),
            ("error_model.max_slope_points", Integer(50)),
            ("error_model.test_points", Integer(20)),
            ("synthesis.horizon", Integer(40)),
            ("rollouts.count", Integer(2)),
            ("rollouts.steps", Integer(30)),
            ("output.contact_sheet_frames", Integer(0)),
        ],
    )
    .0
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A tiny `reproduce dashboard --map vo` through the binary: the model's `R0` and slope are
/// recomputed here from `vo_profile.csv` (the slope of the error norm above the floor, Prop. 3.2
/// over the profile frames within `r` of the database: `max (||e|| - R0)^+ / d`), the profile
/// has one row per database pose, and the summary's per-controller rollout counts are the
/// config's.
#[test]
fn reproduce_dashboard_vo_tiny_run() {
    let dir = tempdir();
    let d = dir.path();
    let (cfg, m) = tiny_vo(d);
    // Without the helper's time limit (the run renders and localises a few hundred frames).
    let run = run_env(
        d,
        &["reproduce", "dashboard", "--config", &cfg, "--out", "vo"],
        &[],
    );
    let out = d.join("vo");
    let results = read_json(&out.join("results.json"));
    // Exit 0 without certificate violations, 1 with one (counted here from the controllers).
    let counted: u64 = results["controllers"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|c| c.get("certificate_check").filter(|v| !v.is_null()))
        .map(|ch| {
            [
                "gamma_violations",
                "safe_set_violations",
                "radius_violations",
            ]
            .iter()
            .map(|k| ch[*k].as_u64().unwrap())
            .sum::<u64>()
        })
        .sum();
    assert_eq!(results["certificate_violations"].as_u64(), Some(counted));
    assert_eq!(
        run.status.code(),
        Some(if counted == 0 { 0 } else { 1 }),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let model = &results["error_model"]["model"];
    let (r0, slope, radius) = (
        model["r0"].as_f64().unwrap(),
        model["slope"].as_f64().unwrap(),
        model["radius"].as_f64().unwrap(),
    );
    assert_eq!(radius, 0.75 / m);
    assert!(r0 >= 0.01 / m, "R0 {r0} below the floor");
    let csv = std::fs::read_to_string(out.join("vo_profile.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("distance_m,error_inf_m_or_nan,failed"));
    let (mut rows, mut s_ref) = (0, 0.0f64);
    for line in lines {
        rows += 1;
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let (dist, e, failed) = (v[0], v[1], v[2]);
        assert_eq!(failed == 1.0, e.is_nan(), "{line}");
        if e.is_finite() && dist > 0.0 && dist <= 0.75 {
            s_ref = s_ref.max((e - r0 * m).max(0.0) / dist);
        }
    }
    assert_eq!(rows, 60, "one profile frame per database pose");
    assert!(
        (slope - s_ref).abs() <= 1e-9 * s_ref.max(1.0),
        "slope {slope}, recomputed from vo_profile.csv {s_ref}"
    );
    let controllers = results["controllers"].as_array().unwrap();
    assert_eq!(controllers.len(), 4);
    for c in controllers {
        let n = c["rollouts"].as_u64().unwrap();
        assert!(n == 0 || n == 2, "{c:#}");
    }
    assert_eq!(results["certificate_violations"], 0);
    for f in [
        "summary.json",
        "summary.md",
        "manifest.json",
        "vo_error_profile.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
}

/// Every file under `dir`: relative path -> bytes.
fn tree(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    let mut out = std::collections::BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(p) = stack.pop() {
        for e in std::fs::read_dir(&p).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().display().to_string();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// The time fields of the JSON outputs: wall times (`times`, the stage times of
/// `results.json`; `seconds`, `*_seconds`; the VO map's `database_build_s`,
/// `database_render_s`, `*_s`; the CNN fit's `fit_times`, `*_times`) and the start time.
fn is_time_key(k: &str) -> bool {
    k == "times"
        || k.ends_with("_times")
        || k == "seconds"
        || k.ends_with("_seconds")
        || k.ends_with("_s")
        || k == "started_utc"
}

fn strip_times(v: &mut Value) {
    match v {
        Value::Object(m) => {
            m.retain(|k, _| !is_time_key(k));
            m.values_mut().for_each(strip_times);
        }
        Value::Array(a) => a.iter_mut().for_each(strip_times),
        _ => {}
    }
}

/// A run's files with the time fields removed: JSON without [`is_time_key`] keys, Markdown
/// without its time lines, and in `manifest.json` no hash of a file that carries times (those
/// files are compared themselves, without their times). Everything else byte for byte.
fn normalised(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    let mut files = tree(dir);
    let timed: Vec<String> = ["summary.json", "summary.md", "results.json"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    for (name, bytes) in files.iter_mut() {
        if name.ends_with(".json") {
            let mut v: Value = serde_json::from_slice(bytes).unwrap();
            strip_times(&mut v);
            strip_time_columns(&mut v);
            if name == "manifest.json" {
                let list = v["files"].as_array_mut().expect("manifest files");
                for f in list.iter_mut() {
                    let path = f["path"].as_str().unwrap().to_string();
                    if timed.contains(&path) {
                        f.as_object_mut().unwrap().remove("sha256");
                        f.as_object_mut().unwrap().remove("bytes");
                    }
                }
            }
            *bytes = serde_json::to_vec_pretty(&v).unwrap();
        } else if name.ends_with(".md") {
            let text = String::from_utf8(bytes.clone()).unwrap();
            *bytes = strip_time_cells(&text)
                .lines()
                .filter(|l| !is_time_line(l))
                .collect::<Vec<_>>()
                .join("\n")
                .into_bytes();
        }
    }
    files
}

/// A column of a results table that holds a wall time (`synthesis time (s)`).
fn is_time_column(name: &str) -> bool {
    name.contains("time (s)")
}

/// Removes the wall-time columns of a `{columns, rows}` table (`summary.json`).
fn strip_time_columns(v: &mut Value) {
    let Some(cols) = v.get("columns").and_then(Value::as_array) else {
        return;
    };
    let drop: Vec<usize> = cols
        .iter()
        .enumerate()
        .filter(|(_, c)| c.as_str().is_some_and(is_time_column))
        .map(|(i, _)| i)
        .collect();
    if let Some(rows) = v.get_mut("rows").and_then(Value::as_array_mut) {
        for row in rows.iter_mut().filter_map(Value::as_array_mut) {
            for &i in drop.iter().rev() {
                if i < row.len() {
                    row[i] = Value::Null;
                }
            }
        }
    }
}

/// Blanks the cells of wall-time columns in the Markdown tables of `summary.md`.
fn strip_time_cells(text: &str) -> String {
    let mut drop: Vec<usize> = Vec::new();
    let mut out = Vec::new();
    for line in text.lines() {
        if !line.starts_with('|') {
            drop.clear();
            out.push(line.to_string());
            continue;
        }
        let cells: Vec<&str> = line.split('|').collect();
        if drop.is_empty() && cells.iter().any(|c| is_time_column(c.trim())) {
            drop = (0..cells.len())
                .filter(|&i| is_time_column(cells[i].trim()))
                .collect();
            out.push(line.to_string());
            continue;
        }
        let kept: Vec<&str> = cells
            .iter()
            .enumerate()
            .map(|(i, c)| if drop.contains(&i) { "" } else { *c })
            .collect();
        out.push(kept.join("|"));
    }
    out.join("\n")
}

/// A line of `summary.md` that reports a wall time.
fn is_time_line(l: &str) -> bool {
    l.contains("seconds") || l.contains(" s ") || l.contains(" s)") || l.ends_with(" s")
}

/// Runs `cfg` (in `d`) with `RAYON_NUM_THREADS=1` and `=2`, each in its own directory with the
/// same command line (`--out out`, which the manifest records), and compares the outputs.
fn assert_thread_count_independent(d: &Path, cfg: &str) {
    for threads in ["1", "2"] {
        let sub = d.join(format!("t{threads}"));
        std::fs::create_dir(&sub).unwrap();
        std::fs::copy(d.join(cfg), sub.join(cfg)).unwrap();
        let run = run_env(
            &sub,
            &["reproduce", "dashboard", "--config", cfg, "--out", "out"],
            &[("RAYON_NUM_THREADS", threads)],
        );
        assert_eq!(
            run.status.code(),
            Some(0),
            "{threads} threads: {}",
            String::from_utf8_lossy(&run.stderr)
        );
    }
    let (a, b) = (normalised(&d.join("t1/out")), normalised(&d.join("t2/out")));
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "different files"
    );
    for (name, x) in &a {
        assert!(
            x == &b[name],
            "{name} differs between 1 and 2 threads:\n{}\n---\n{}",
            String::from_utf8_lossy(x),
            String::from_utf8_lossy(&b[name])
        );
    }
    assert!(a.len() >= 8, "{:?}", a.keys());
}

/// The VO dashboard writes the same files on one thread and on two (`RAYON_NUM_THREADS`),
/// byte for byte once the time fields are removed.
#[test]
fn vo_dashboard_output_is_thread_count_independent() {
    let dir = tempdir();
    let (cfg, _) = tiny_vo(dir.path());
    assert_thread_count_independent(dir.path(), &cfg);
}

/// The CNN dashboard, the same.
#[test]
fn cnn_dashboard_output_is_thread_count_independent() {
    let dir = tempdir();
    let cfg = tiny_cnn(dir.path());
    assert_thread_count_independent(dir.path(), &cfg);
}
