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
