//! `sightline sweep` through the real binary: bad sweep files and shards exit 2, naming the
//! field, before any output is written.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_sightline")
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Runs `sightline sweep --config FILE --out OUT [extra]`; returns (exit code, stderr).
fn sweep(file: &Path, out: &Path, extra: &[&str]) -> (Option<i32>, String) {
    let o = Command::new(bin())
        .arg("sweep")
        .arg("--config")
        .arg(file)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn bad_sweep_files_exit_2_naming_the_field_with_no_output() {
    let tmp = tempfile::tempdir().unwrap();
    // The committed sweep's base config, so a good file would run the authors' setting.
    let base = root().join("examples/reproduce/authors-v1.toml");
    let base = base.display().to_string().replace('\\', "/");
    let cases: [(&str, String, &str); 5] = [
        (
            "unknown_axis",
            format!("base = \"{base}\"\n[[axes]]\nname = \"camera.blob\"\nvalues = [0.1]\n"),
            "axes.name",
        ),
        (
            "empty_list",
            format!("base = \"{base}\"\n[[axes]]\nname = \"camera.sigma_fraction\"\nvalues = []\n"),
            "axes.values",
        ),
        (
            "rejected_value",
            format!(
                "base = \"{base}\"\n[[axes]]\nname = \"camera.sigma_fraction\"\nvalues = [0.06, -0.1]\n"
            ),
            "camera.sigma_fraction",
        ),
        (
            "rejected_set",
            format!(
                "base = \"{base}\"\n[set]\nrollouts.count = 0\n[[axes]]\nname = \"camera.sigma_fraction\"\nvalues = [0.06]\n"
            ),
            "rollouts.count",
        ),
        (
            "three_axes",
            format!(
                "base = \"{base}\"\n[[axes]]\nname = \"camera.sigma\"\nvalues = [0.1]\n\
                 [[axes]]\nname = \"reference.speed\"\nvalues = [0.1]\n\
                 [[axes]]\nname = \"camera.width\"\nvalues = [16]\n"
            ),
            "axes",
        ),
    ];
    for (name, text, field) in &cases {
        let file = tmp.path().join(format!("{name}.toml"));
        std::fs::write(&file, text).unwrap();
        let out = tmp.path().join(format!("out-{name}"));
        let (code, err) = sweep(&file, &out, &[]);
        assert_eq!(code, Some(2), "{name}: {err}");
        assert!(
            err.contains(field),
            "{name}: stderr does not name {field}: {err}"
        );
        assert!(
            !out.exists(),
            "{name}: output written before the validation"
        );
    }
    // A valid file with a bad shard.
    let good = tmp.path().join("good.toml");
    std::fs::write(
        &good,
        format!("base = \"{base}\"\n[[axes]]\nname = \"camera.sigma_fraction\"\nvalues = [0.06]\n"),
    )
    .unwrap();
    for shard in ["3/2", "0/1", "1/0", "a/b"] {
        let out = tmp.path().join("out-shard");
        let (code, err) = sweep(&good, &out, &["--shard", shard]);
        assert_eq!(code, Some(2), "--shard {shard}: {err}");
        assert!(err.contains("--shard"), "--shard {shard}: {err}");
        assert!(!out.exists(), "--shard {shard}: output written");
    }
    // A missing sweep file is bad input too.
    let (code, err) = sweep(&tmp.path().join("nosuch.toml"), &tmp.path().join("o"), &[]);
    assert_eq!(code, Some(2), "{err}");
}

#[test]
fn committed_sweep_files_validate() {
    // Every committed sweep file builds and validates all its cells (no cell is run).
    for entry in std::fs::read_dir(root().join("examples/sweeps")).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            sightline_sim::sweep::SweepPlan::load(&p)
                .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        }
    }
}
