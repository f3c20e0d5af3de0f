//! Faults through the real binary: `sightline serve` stopped by SIGTERM while clients run
//! (replies in flight finished, exit code 0), and `sightline sweep` killed with SIGKILL and
//! continued with `--resume` (the same outputs, byte for byte, as an uninterrupted run).

mod common;

use common::{sightline, tempdir};
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const CONTROLLER: &str = r#"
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

#[test]
fn serve_stops_on_sigterm_after_finishing_the_replies_in_flight() {
    let dir = tempdir();
    std::fs::write(dir.path().join("c.toml"), CONTROLLER).unwrap();
    let run = sightline(dir.path(), &["synth", "c.toml", "--save", "ctl.json"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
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
    // Four pipelining clients (3 requests in flight each) run until the server closes.
    let clients: Vec<_> = (0..4)
        .map(|_| {
            let addr = addr.clone();
            std::thread::spawn(move || {
                let s = std::net::TcpStream::connect(&addr).unwrap();
                s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
                let mut r = BufReader::new(s.try_clone().unwrap());
                let mut w = s;
                let (mut sent, mut answered) = (0u64, 0u64);
                loop {
                    while sent < answered + 3 && w.write_all(b"{\"y\": [0.1, -0.2]}\n").is_ok() {
                        sent += 1;
                    }
                    let mut line = String::new();
                    match r.read_line(&mut line) {
                        Ok(0) | Err(_) => break,
                        Ok(_) => {}
                    }
                    assert!(line.ends_with('\n'), "a reply cut short: {line:?}");
                    let v: serde_json::Value = serde_json::from_str(&line).unwrap();
                    assert_eq!(v["k"], answered, "{line}");
                    answered += 1;
                }
                answered
            })
        })
        .collect();
    std::thread::sleep(Duration::from_millis(500));
    let pid = child.id().to_string();
    let st = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    assert!(st.success());
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > Duration::from_secs(20) {
            child.kill().unwrap();
            panic!("serve did not stop within 20 s of SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    for c in clients {
        assert!(c.join().unwrap() > 0, "a client got no reply");
    }
    assert_eq!(status.code(), Some(0), "exit status {status:?}");
}

const BASE: &str = include_str!("../../sim/tests/fixtures/small-synthetic.toml");

/// Every output file except the manifest (which records times).
fn outputs(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.file_name().unwrap() != "manifest.json" {
                out.push((
                    p.strip_prefix(dir).unwrap().display().to_string(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

fn finished_cells(out: &Path) -> usize {
    std::fs::read_dir(out.join("cells")).map_or(0, |d| {
        d.filter(|e| {
            let n = e.as_ref().unwrap().file_name();
            let n = n.to_string_lossy();
            n.starts_with("cell-") && n.ends_with(".json")
        })
        .count()
    })
}

#[test]
fn sweep_killed_with_sigkill_resumes_to_the_same_outputs() {
    let dir = tempdir();
    std::fs::write(dir.path().join("base.toml"), BASE).unwrap();
    std::fs::write(
        dir.path().join("sweep.toml"),
        "base = \"base.toml\"\n[[axes]]\nname = \"camera.sigma\"\nvalues = [0.4, 0.5, 0.6, 0.7, 0.8, 0.9]\n",
    )
    .unwrap();
    let run = sightline(
        dir.path(),
        &["sweep", "--config", "sweep.toml", "--out", "reference"],
    );
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let want = outputs(&dir.path().join("reference"));
    // Killed at once (before any cell) and after the first finished cell.
    for (name, after) in [("at-start", 0usize), ("after-one", 1)] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_sightline"))
            .args(["sweep", "--config", "sweep.toml", "--out", name])
            .current_dir(dir.path())
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        while finished_cells(&dir.path().join(name)) < after {
            assert!(t0.elapsed() < Duration::from_secs(120), "no cell finished");
            std::thread::sleep(Duration::from_millis(5));
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        let before = finished_cells(&dir.path().join(name));
        let out = dir.path().join(name);
        if out.exists() {
            // Without --resume the partial directory is refused (bad input, exit 2).
            let run = sightline(
                dir.path(),
                &["sweep", "--config", "sweep.toml", "--out", name],
            );
            if out.join("cells").exists() && !out.join("manifest.json").exists() {
                assert_eq!(run.code, Some(2), "{}", run.describe());
            }
        }
        let run = sightline(
            dir.path(),
            &["sweep", "--config", "sweep.toml", "--out", name, "--resume"],
        );
        assert_eq!(run.code, Some(0), "{}", run.describe());
        assert!(
            run.stdout
                .contains(&format!("{before} finished cells kept")),
            "{}",
            run.describe()
        );
        let got = outputs(&out);
        assert_eq!(
            got.iter().map(|(f, _)| f).collect::<Vec<_>>(),
            want.iter().map(|(f, _)| f).collect::<Vec<_>>()
        );
        for ((f, a), (_, b)) in got.iter().zip(&want) {
            assert!(a == b, "{name}: {f} differs from the uninterrupted run");
        }
    }
}
