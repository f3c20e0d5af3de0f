//! Helpers shared by the end-to-end tests of the `sightline` binary: run it in a temporary
//! directory (with a time limit), read the sls reference fixtures, write configs as TOML.

#![allow(dead_code)] // each test file uses a different subset

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// What one run of the binary produced.
#[derive(Debug)]
pub struct Run {
    /// Exit code; `None` when the process was killed by a signal (abort, OOM, time limit).
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

impl Run {
    /// A one-line description for assertion messages.
    pub fn describe(&self) -> String {
        format!(
            "exit code {:?}\n--- stdout ---\n{}\n--- stderr ---\n{}",
            self.code, self.stdout, self.stderr
        )
    }
}

/// Generous wall-clock limit for one run: every config used by these tests solves in well under
/// a second; the limit only turns a hang into a failure instead of a stuck CI job.
const TIME_LIMIT: Duration = Duration::from_secs(60);

/// Run `sightline ARGS...` with `dir` as its working directory.
pub fn sightline(dir: &Path, args: &[&str]) -> Run {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sightline"))
        .args(args)
        .current_dir(dir)
        .env_remove("RUST_BACKTRACE")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn the sightline binary");
    // Drain the pipes on their own threads so a chatty child cannot block on a full pipe.
    let mut out = child.stdout.take().expect("stdout pipe");
    let mut err = child.stderr.take().expect("stderr pipe");
    let t_out = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut out, &mut s).ok();
        s
    });
    let t_err = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut err, &mut s).ok();
        s
    });
    let start = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().expect("wait for sightline") {
            break Some(st);
        }
        if start.elapsed() > TIME_LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let stdout = t_out.join().expect("stdout reader");
    let mut stderr = t_err.join().expect("stderr reader");
    if status.is_none() {
        stderr.push_str(&format!("\n[test harness: killed after {TIME_LIMIT:?}]"));
    }
    Run {
        code: status.and_then(|s| s.code()),
        stdout,
        stderr,
    }
}

/// A fresh temporary directory.
pub fn tempdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("create a temporary directory")
}

/// Names of the entries of `dir`, sorted (hidden files included: atomic-write temp files are
/// named `.NAME.PID.tmp`).
pub fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("list directory")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// The workspace root (`crates/cli/../..`).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The independent CVXPY reference fixture for the paper's waypoint problem
/// (`tools/reference/sls_reference.py`, not produced by the Rust code).
pub fn paper_fixture() -> Value {
    let path = workspace_root().join("crates/sls/tests/fixtures/nominal_paper_waypoint.json");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("read fixture {}: {e}", path.display()));
    serde_json::from_str(&text).expect("fixture parses as JSON")
}

/// The fixture entry of `list` (`"problems"`, `"phi_xe_constrained_problems"`) with this horizon,
/// convention and objective name (`"l1"`, `"h2_squared"`, `"phi_xe_l1"`), unconstrained
/// (`parameters.phi_xe_l1_max` absent) and with the full constraint set.
pub fn fixture_problem<'a>(
    fx: &'a Value,
    list: &str,
    horizon: u64,
    feedthrough: bool,
    objective: &str,
) -> &'a Value {
    let all = fx[list].as_array().expect("fixture list");
    let hits: Vec<&Value> = all
        .iter()
        .filter(|p| {
            p["horizon"].as_u64() == Some(horizon)
                && p["feedthrough"].as_bool() == Some(feedthrough)
                && p["objective"].as_str() == Some(objective)
                && p["constraint_set"].as_str() == Some("full")
                && p["parameters"].get("phi_xe_l1_max").is_none()
        })
        .collect();
    assert_eq!(
        hits.len(),
        1,
        "expected exactly one fixture entry {list} T={horizon} feedthrough={feedthrough} {objective}"
    );
    hits[0]
}

/// A matrix (array of rows) as JSON.
pub fn rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .expect("matrix: array of rows")
        .iter()
        .map(|r| {
            r.as_array()
                .expect("matrix row")
                .iter()
                .map(|x| x.as_f64().expect("matrix entry is a number"))
                .collect()
        })
        .collect()
}

/// A matrix as a TOML array of rows; `{:?}` prints every f64 so it reads back to the same value.
pub fn toml_matrix(m: &[Vec<f64>]) -> String {
    let rows: Vec<String> = m
        .iter()
        .map(|r| {
            let e: Vec<String> = r.iter().map(|x| format!("{x:?}")).collect();
            format!("[{}]", e.join(", "))
        })
        .collect();
    format!("[{}]", rows.join(", "))
}

/// A complete config for the fixture's `paper-waypoint` system (matrices taken from the fixture
/// file, not from the preset), with the given synthesis settings; `extra_synthesis` lines are
/// appended to the `[synthesis]` table.
pub fn paper_config(
    fx: &Value,
    horizon: usize,
    objective: &str,
    feedthrough: bool,
    extra_synthesis: &str,
) -> String {
    let s = &fx["systems"]["paper-waypoint"];
    format!(
        "[system]\na = {}\nb = {}\nc = {}\nh = {}\n\n[cost]\nq = {}\nr = {}\n\n[noise]\neps_w = {:?}\neps_e = {:?}\n\n[synthesis]\nobjective = \"{objective}\"\nhorizon = {horizon}\nfeedthrough = {feedthrough}\n{extra_synthesis}\n",
        toml_matrix(&rows(&s["A"])),
        toml_matrix(&rows(&s["B"])),
        toml_matrix(&rows(&s["C"])),
        toml_matrix(&rows(&s["H"])),
        toml_matrix(&rows(&s["Q"])),
        toml_matrix(&rows(&s["R"])),
        s["eps_w"].as_f64().expect("eps_w"),
        s["eps_e"].as_f64().expect("eps_e"),
    )
}

/// `|a - b| <= rel * max(|a|, |b|)`.
pub fn close_rel(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs())
}
