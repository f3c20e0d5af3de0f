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

/// `necessity` at `dt = 0.5`: `S = 1/||Phi_xe||_L1 = 0.276` (the paper's published value, to its
/// three digits), the paper's `J = [[-S, 0], [-S, 0]]`, and the table's loops stable exactly when
/// `alpha < 1/S` (each row's spectral radius against its `alpha`, checked here row by row).
#[test]
fn necessity_reproduces_the_papers_slope() {
    let dir = tempdir();
    let run = sightline(dir.path(), &["necessity", "--json", "--horizon", "60"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let r = json(&run.stdout);
    let s = r["slope"].as_f64().unwrap();
    let xe = r["phi_xe_l1"].as_f64().unwrap();
    assert!((s - 0.276).abs() <= 5e-4, "S = {s}, the paper: 0.276");
    assert!(
        (s * xe - 1.0).abs() <= 1e-12,
        "S = 1/||Phi_xe||: {s} * {xe}"
    );
    assert_eq!(r["j_matches_paper"], true);
    let j: Vec<Vec<f64>> = serde_json::from_value(r["j"].clone()).unwrap();
    for (row, want) in j.iter().zip([[-s, 0.0], [-s, 0.0]]) {
        for (a, b) in row.iter().zip(want) {
            assert!((a - b).abs() <= 1e-12 * s, "J = {j:?}");
        }
    }
    let table = r["table"].as_array().unwrap();
    assert!(table.len() >= 3, "{table:?}");
    let (mut below, mut above) = (0, 0);
    for row in table {
        let alpha = row["alpha"].as_f64().unwrap();
        let Some(rho) = row["spectral_radius"].as_f64() else {
            continue;
        };
        // Rows within the stability tolerance of the boundary are not decisive.
        if (alpha * s - 1.0).abs() < 1e-3 {
            continue;
        }
        if alpha * s < 1.0 {
            below += 1;
            assert!(rho < 1.0, "alpha S = {}: rho = {rho}", alpha * s);
        } else {
            above += 1;
            assert!(rho >= 1.0 - 1e-9, "alpha S = {}: rho = {rho}", alpha * s);
        }
    }
    assert!(below > 0 && above > 0, "the table brackets 1/S: {table:?}");
}

/// A tiny `reproduce dashboard --map vo` (visual odometry on the rendered street): the run
/// completes, writes its summary and manifest, and its counts are consistent with the config.
#[test]
fn reproduce_dashboard_vo_tiny_run() {
    let dir = tempdir();
    let d = dir.path();
    let printed = sightline(
        d,
        &["reproduce", "dashboard", "--map", "vo", "--print-config"],
    );
    assert_eq!(printed.code, Some(0), "{}", printed.describe());
    let mut cfg: toml::Table = toml::from_str(&printed.stdout).unwrap();
    tiny_dashboard(&mut cfg);
    std::fs::write(d.join("vo.toml"), toml::to_string(&cfg).unwrap()).unwrap();
    let run = sightline(
        d,
        &[
            "reproduce",
            "dashboard",
            "--config",
            "vo.toml",
            "--out",
            "vo",
        ],
    );
    assert!(matches!(run.code, Some(0)), "{}", run.describe());
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("vo/summary.json")).unwrap()).unwrap();
    let controllers = summary["controllers"].as_array().unwrap();
    assert_eq!(controllers.len(), 4);
    for c in controllers {
        let n = c["rollouts"].as_u64().unwrap();
        assert!(n <= 2, "{c:#}");
    }
    assert!(d.join("vo/manifest.json").exists());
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

/// Shrink a printed `--map vo` config to a run of seconds (the sizes of
/// `crates/sim/tests/dashboard_vo.rs`: 240 x 180 frames, a 60-frame database, short rollouts).
fn tiny_dashboard(cfg: &mut toml::Table) {
    use toml::Value::{Float, Integer};
    let m = cfg["plant"]["metres_per_unit"]
        .as_float()
        .expect("plant.metres_per_unit");
    set(cfg, "camera.width", Integer(240));
    set(cfg, "camera.height", Integer(180));
    set(cfg, "map.vo.database_frames", Integer(60));
    set(cfg, "map.vo.profile_frames_per_pose", Integer(1));
    set(cfg, "map.vo.profile_radius", Float(4.0));
    set(cfg, "map.vo.localisation.orb.n_features", Integer(1000));
    set(cfg, "error_model.radius", Float(0.75 / m));
    set(cfg, "error_model.test_points", Integer(12));
    set(cfg, "synthesis.horizon", Integer(40));
    set(cfg, "rollouts.count", Integer(2));
    set(cfg, "rollouts.steps", Integer(30));
    set(cfg, "output.contact_sheet_frames", Integer(0));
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
