//! `sightline reproduce synthetic` through the real binary: configs, refusal, bad values.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_sightline")
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn example_experiment_configs_parse_and_print() {
    let dir = root().join("examples/reproduce");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        n += 1;
        let out = Command::new(bin())
            .args(["reproduce", "synthetic", "--print-config", "--config"])
            .arg(&path)
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}: {}",
            path.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8(out.stdout).unwrap();
        let value: toml::Value = toml::from_str(&text).unwrap();
        assert!(value.get("rollouts").is_some());
    }
    assert!(
        n >= 2,
        "expected the experiment configs in {}",
        dir.display()
    );
}

/// The shipped dashboard configs parse; `oracle-lipschitz.toml` is the default oracle run with
/// the one documented change (`[error_model] lipschitz = 0.1`) and nothing else.
#[test]
fn example_dashboard_configs_parse() {
    let print = |extra: &[&str]| -> toml::Value {
        let out = Command::new(bin())
            .args(["reproduce", "dashboard", "--print-config"])
            .args(extra)
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(0),
            "{extra:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        toml::from_str(&String::from_utf8(out.stdout).unwrap()).unwrap()
    };
    let dir = root().join("examples/dashboard");
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            print(&["--config", path.to_str().unwrap()]);
        }
    }
    let mut default = print(&["--map", "oracle"]);
    let lip = print(&[
        "--config",
        dir.join("oracle-lipschitz.toml").to_str().unwrap(),
    ]);
    assert_eq!(lip["error_model"]["lipschitz"].as_float(), Some(0.1));
    assert_eq!(lip["map"]["oracle"]["slope"].as_float(), Some(0.1));
    default["error_model"]
        .as_table_mut()
        .unwrap()
        .insert("lipschitz".into(), toml::Value::Float(0.1));
    assert_eq!(lip, default);
}

#[test]
fn small_run_writes_results_and_refuses_to_overwrite() {
    let tmp = tempfile::tempdir().unwrap();
    let out_dir = tmp.path().join("run");
    // A small run: few rollouts, short horizon of the rollouts.
    let cfg_text = String::from_utf8(
        Command::new(bin())
            .args(["reproduce", "synthetic", "--print-config"])
            .output()
            .unwrap()
            .stdout,
    )
    .unwrap();
    let mut value: toml::Value = toml::from_str(&cfg_text).unwrap();
    value["rollouts"]["count"] = toml::Value::Integer(4);
    value["rollouts"]["steps"] = toml::Value::Integer(60);
    let cfg = tmp.path().join("small.toml");
    std::fs::write(&cfg, toml::to_string(&value).unwrap()).unwrap();
    let run = |extra: &[&str]| {
        Command::new(bin())
            .args(["reproduce", "synthetic", "--out"])
            .arg(&out_dir)
            .arg("--config")
            .arg(&cfg)
            .args(extra)
            .output()
            .unwrap()
    };
    let first = run(&[]);
    assert_eq!(
        first.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    for f in [
        "manifest.json",
        "summary.md",
        "summary.json",
        "error_profile.png",
        "error_profile.svg",
        "tracking_error.png",
        "tracking_error.svg",
        "tracking_error.csv",
    ] {
        let p = out_dir.join(f);
        assert!(
            p.metadata().map(|m| m.len() > 0).unwrap_or(false),
            "missing {f}"
        );
    }
    // No temporary files are left behind.
    for e in std::fs::read_dir(&out_dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.contains(".tmp"), "left over: {name}");
    }
    let again = run(&[]);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    let forced = run(&["--force"]);
    assert_eq!(
        forced.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&forced.stderr)
    );
}

#[test]
fn invalid_experiment_values_are_refused_before_any_work() {
    let tmp = tempfile::tempdir().unwrap();
    let out_dir = tmp.path().join("never");
    let out = Command::new(bin())
        .args(["reproduce", "synthetic", "--rollouts", "0", "--out"])
        .arg(&out_dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("rollouts"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        !out_dir.exists(),
        "no output directory may be created for invalid input"
    );
    let cfg = tmp.path().join("bad.toml");
    std::fs::write(&cfg, "[camera]\nwidth = 0\n").unwrap();
    let out = Command::new(bin())
        .args(["reproduce", "synthetic", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("width"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!out_dir.exists());
}

/// Issue 7, item 8: `--print-config` printed `0.0000010000000000000004` for the ridge weight
/// 1e-6 (a log-spaced computation); every float must print as the short decimal it is.
#[test]
fn print_config_prints_short_decimals() {
    let out = Command::new(bin())
        .args(["reproduce", "synthetic", "--print-config"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        !text.contains("0000000000"),
        "a float printed with a long tail:\n{text}"
    );
    let value: toml::Value = toml::from_str(&text).unwrap();
    let lambdas = value["training"]["lambdas"].as_array().unwrap();
    assert_eq!(lambdas[0].as_float(), Some(1e-6));
}

/// Item 8: an unwritable output directory is exit code 1 (README), not 2 (bad input).
#[test]
fn unwritable_output_exits_1() {
    let out = Command::new(bin())
        .args([
            "reproduce",
            "synthetic",
            "--rollouts",
            "2",
            "--out",
            "/dev/null/x",
        ])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
