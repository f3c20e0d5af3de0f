//! End-to-end tests of the deployment commands: `--save` npz export, `serve --stdio`,
//! `serve --listen` on an ephemeral loopback port.

mod common;

use common::{sightline, tempdir};
use ndarray::{Array2, Array3};
use ndarray_npy::NpzReader;
use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};

/// A feedthrough controller for the one-axis double integrator with a short horizon.
const CONFIG: &str = r#"
[system]
a = [[1.0, 0.5], [0.0, 1.0]]
b = [[0.0], [1.0]]
c = [[1.0, 0.0], [0.0, 1.0]]
[cost]
q = [[1.0, 0.0], [0.0, 1.0]]
r = [[1.0]]
[synthesis]
objective = "h2"
horizon = 25
feedthrough = true
"#;

fn save(dir: &std::path::Path, name: &str) {
    std::fs::write(dir.join("c.toml"), CONFIG).unwrap();
    let run = sightline(dir, &["synth", "c.toml", "--save", name]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
}

fn mat_vec(a: &Array2<f64>, x: &[f64]) -> Vec<f64> {
    (0..a.nrows())
        .map(|i| (0..a.ncols()).map(|j| a[(i, j)] * x[j]).sum())
        .collect()
}

/// The npz realisation, closed with the plant stored beside it, has the stored `Phi_xe` and
/// `Phi_ue` as its impulse responses from `e` (simulated here, independently of `realize`),
/// and nothing after the horizon.
#[test]
fn npz_export_closes_the_loop_to_the_stored_response() {
    let dir = tempdir();
    save(dir.path(), "ctl.npz");
    assert!(
        dir.path().join("ctl.json").exists(),
        "the JSON file goes next to the npz"
    );
    let mut npz = NpzReader::new(std::fs::File::open(dir.path().join("ctl.npz")).unwrap()).unwrap();
    let get2 = |npz: &mut NpzReader<_>, k: &str| -> Array2<f64> { npz.by_name(k).unwrap() };
    let (a, b, c, d) = (
        get2(&mut npz, "A"),
        get2(&mut npz, "B"),
        get2(&mut npz, "C"),
        get2(&mut npz, "D"),
    );
    let (pa, pb, pc) = (
        get2(&mut npz, "plant_A"),
        get2(&mut npz, "plant_B"),
        get2(&mut npz, "plant_C"),
    );
    let dt: ndarray::Array0<f64> = npz.by_name("dt").unwrap();
    assert_eq!(dt[()], 1.0);
    let fir: ndarray::Array0<bool> = npz.by_name("fir_taps").unwrap();
    assert!(fir[()]);
    let phi_xe: Array3<f64> = npz.by_name("phi_xe").unwrap();
    let phi_ue: Array3<f64> = npz.by_name("phi_ue").unwrap();
    let horizon = phi_xe.shape()[0] - 1;
    assert_eq!(horizon, 25);
    assert_eq!(a.nrows(), (2 + 2) * horizon, "order (n + p) T");
    let mut worst: f64 = 0.0;
    for j in 0..2 {
        // Impulse e_0 = unit vector j.
        let (mut x, mut xi) = (vec![0.0; 2], vec![0.0; a.nrows()]);
        for t in 0..horizon + 10 {
            let e: Vec<f64> = (0..2)
                .map(|i| if t == 0 && i == j { 1.0 } else { 0.0 })
                .collect();
            let y: Vec<f64> = mat_vec(&pc, &x)
                .iter()
                .zip(&e)
                .map(|(a, b)| a + b)
                .collect();
            let u: Vec<f64> = mat_vec(&c, &xi)
                .iter()
                .zip(mat_vec(&d, &y))
                .map(|(a, b)| a + b)
                .collect();
            for i in 0..2 {
                let want_x = if t <= horizon { phi_xe[(t, i, j)] } else { 0.0 };
                worst = worst.max((x[i] - want_x).abs());
            }
            let want_u = if t <= horizon { phi_ue[(t, 0, j)] } else { 0.0 };
            worst = worst.max((u[0] - want_u).abs());
            let xn: Vec<f64> = mat_vec(&pa, &x)
                .iter()
                .zip(mat_vec(&pb, &u))
                .map(|(a, b)| a + b)
                .collect();
            let xin: Vec<f64> = mat_vec(&a, &xi)
                .iter()
                .zip(mat_vec(&b, &y))
                .map(|(a, b)| a + b)
                .collect();
            x = xn;
            xi = xin;
        }
    }
    assert!(
        worst < 1e-8,
        "closed-loop impulse response differs from the taps by {worst:e}"
    );
}

#[test]
fn serve_stdio_answers_line_by_line() {
    let dir = tempdir();
    save(dir.path(), "ctl.json");
    assert!(
        dir.path().join("ctl.npz").exists(),
        "the npz goes next to the JSON file"
    );
    let mut child = Command::new(env!("CARGO_BIN_EXE_sightline"))
        .args(["serve", "ctl.json", "--stdio"])
        .current_dir(dir.path())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(b"{\"y\": [0.5, 0.0]}\nnonsense\n{\"y\": [0.0, 0.0]}\n{\"state\": true}\n")
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(0));
    let replies: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(replies.len(), 4);
    assert_eq!(replies[0]["k"], 0);
    // The replies are the controller's own recursion, run here on the exported matrices:
    // u_0 = D y_0 (feedthrough), then (the bad line is not a step) u_1 = C B y_0 + D 0.
    let mut npz = NpzReader::new(std::fs::File::open(dir.path().join("ctl.npz")).unwrap()).unwrap();
    let get2 = |npz: &mut NpzReader<_>, k: &str| -> Array2<f64> { npz.by_name(k).unwrap() };
    let (b, c, d) = (
        get2(&mut npz, "B"),
        get2(&mut npz, "C"),
        get2(&mut npz, "D"),
    );
    let y0 = [0.5, 0.0];
    let u0 = mat_vec(&d, &y0);
    let u1 = mat_vec(&c, &mat_vec(&b, &y0));
    let got = |r: &serde_json::Value| -> Vec<f64> {
        r["u"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    for (reply, want) in [(&replies[0], &u0), (&replies[2], &u1)] {
        let u = got(reply);
        assert_eq!(u.len(), want.len(), "{reply}");
        for (a, w) in u.iter().zip(want.iter()) {
            assert!(
                (a - w).abs() <= 1e-12 * w.abs().max(1e-300) + 1e-15,
                "{reply}: {u:?} vs {want:?}"
            );
        }
    }
    assert!(
        u0[0].abs() > 1e-6,
        "feedthrough: D y_0 = {u0:?} is not zero"
    );
    assert_eq!(replies[1]["line"], 2);
    assert_eq!(replies[2]["k"], 1);
    assert_eq!(replies[3]["state"]["k"], 2);
    assert_eq!(replies[3]["state"]["xi"].as_array().unwrap().len(), 100);
}

#[test]
fn serve_listens_on_an_ephemeral_loopback_port() {
    let dir = tempdir();
    save(dir.path(), "ctl.json");
    let mut child = Command::new(env!("CARGO_BIN_EXE_sightline"))
        .args(["serve", "ctl.json", "--listen", "127.0.0.1:0"])
        .current_dir(dir.path())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut banner = String::new();
    err.read_line(&mut banner).unwrap();
    let addr = banner
        .split_whitespace()
        .find(|w| w.starts_with("127.0.0.1:"))
        .unwrap_or_else(|| panic!("no address in {banner:?}"))
        .to_string();
    let result = std::panic::catch_unwind(|| {
        let s = std::net::TcpStream::connect(&addr).unwrap();
        let mut r = BufReader::new(s.try_clone().unwrap());
        let mut w = s;
        let mut line = String::new();
        for k in 0..5 {
            w.write_all(b"{\"y\": [0.1, -0.2]}\n").unwrap();
            line.clear();
            r.read_line(&mut line).unwrap();
            let v: serde_json::Value = serde_json::from_str(&line).unwrap();
            assert_eq!(v["k"], k, "{line}");
        }
    });
    child.kill().unwrap();
    child.wait().unwrap();
    result.unwrap();
}

#[test]
fn serve_refuses_bad_arguments() {
    let dir = tempdir();
    save(dir.path(), "ctl.json");
    let run = sightline(dir.path(), &["serve", "ctl.json", "--listen", "0.0.0.0:0"]);
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert!(run.stderr.contains("loopback"), "{}", run.describe());
    let run = sightline(dir.path(), &["serve", "ctl.json"]);
    assert_eq!(run.code, Some(2), "{}", run.describe());
    let run = sightline(dir.path(), &["serve", "missing.json", "--stdio"]);
    assert_eq!(run.code, Some(2), "{}", run.describe());
}

/// A short run of the benchmark mode (the 60 s, 8-client run is in BENCHMARKS.md).
#[test]
fn bench_serve_short_run_checks_every_reply() {
    let dir = tempdir();
    save(dir.path(), "ctl.json");
    let run = sightline(
        dir.path(),
        &[
            "bench",
            "--serve",
            "ctl.json",
            "--steps",
            "2000",
            "--clients",
            "3",
            "--seconds",
            "0.5",
            "--json",
        ],
    );
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let v: serde_json::Value = serde_json::from_str(&run.stdout).unwrap();
    assert_eq!(v["single"]["steps"], 2000);
    assert_eq!(v["concurrent"].as_array().unwrap().len(), 3);
    assert_eq!(v["mismatches"], 0);
    for c in v["concurrent"].as_array().unwrap() {
        assert!(c["steps"].as_u64().unwrap() > 0, "{c}");
    }
}
