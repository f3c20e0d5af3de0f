//! End-to-end tests of `sightline certify` (and the controller-file validation every command
//! that reads a controller runs): the real binary in temporary directories.

mod common;

use common::{sightline, tempdir};
use serde_json::Value;
use std::path::Path;

fn json(stdout: &str) -> Value {
    serde_json::from_str(stdout).unwrap_or_else(|e| panic!("not JSON ({e}):\n{stdout}"))
}

/// The paper-waypoint-robust preset at horizon `t` with extra `[robust]` lines.
fn robust_config(t: usize, extra: &str) -> String {
    let out = sightline(Path::new("."), &["presets", "paper-waypoint-robust"]);
    assert_eq!(out.code, Some(0), "{}", out.describe());
    out.stdout
        .replace("horizon = 200", &format!("horizon = {t}"))
        .replace("r_ref = 0.05\n", &format!("r_ref = 0.05\n{extra}"))
}

/// Synthesise `cfg` in `dir` and save the controller as `name`; returns the synth JSON.
fn synth_save(dir: &Path, cfg: &str, name: &str) -> Value {
    std::fs::write(dir.join("cfg.toml"), cfg).unwrap();
    let run = sightline(dir, &["synth", "cfg.toml", "--json", "--save", name]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    json(&run.stdout)
}

const FLAGS: [&str; 10] = [
    "--slope",
    "0.25",
    "--r0",
    "0.05",
    "--radius",
    "1",
    "--delta-ref",
    "0.01",
    "--r-ref",
    "0.05",
];

/// Issue 7, item 2: with `tracking_states = [0, 2]` at T = 50, `synth` reported gamma 0.163
/// while `certify --config` (all rows of Phi_xe) reported 0.238. One certificate function now:
/// both must report the same certificate.
#[test]
fn synth_and_certify_agree_on_tracked_rows() {
    let dir = tempdir();
    let s = synth_save(
        dir.path(),
        &robust_config(50, "tracking_states = [0, 2]\n"),
        "k.json",
    );
    let run = sightline(
        dir.path(),
        &["certify", "k.json", "--config", "cfg.toml", "--json"],
    );
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let c = json(&run.stdout);
    for key in ["gamma", "margin", "radius_bound"] {
        let a = s["certificate"][key].as_f64().unwrap();
        let b = c["certificate"][key].as_f64().unwrap();
        assert!(
            (a - b).abs() <= 1e-12 * a.abs().max(1.0),
            "{key}: synth {a} vs certify {b}"
        );
    }
    // The flags path with --tracking-states agrees too; without it (all rows) the norm of
    // Phi_xe is at least as large, so the certificate cannot be better.
    let mut args = vec!["certify", "k.json", "--json", "--tracking-states", "0,2"];
    args.extend(FLAGS);
    let f = json(&sightline(dir.path(), &args).stdout);
    assert_eq!(f["certificate"]["gamma"], c["certificate"]["gamma"]);
    let mut args = vec!["certify", "k.json", "--json"];
    args.extend(FLAGS);
    let all = json(&sightline(dir.path(), &args).stdout);
    assert!(
        all["certificate"]["inputs"]["phi_xe_l1"].as_f64().unwrap()
            >= c["certificate"]["inputs"]["phi_xe_l1"].as_f64().unwrap()
    );
}

/// Item 2: flags next to `--config` were silently ignored; now they are a usage error.
#[test]
fn model_flags_with_config_are_a_usage_error() {
    let dir = tempdir();
    synth_save(dir.path(), &robust_config(50, ""), "k.json");
    for flag in [
        ["--nominal-closeness", "0.3"],
        ["--r-ref", "0.5"],
        ["--delta-ref", "0.5"],
        ["--slope", "0.1"],
        ["--r0", "0.1"],
        ["--radius", "2"],
    ] {
        let mut args = vec!["certify", "k.json", "--config", "cfg.toml"];
        args.extend(flag);
        let run = sightline(dir.path(), &args);
        assert_eq!(run.code, Some(2), "{flag:?}: {}", run.describe());
        assert!(run.stdout.is_empty(), "{flag:?}: {}", run.stdout);
    }
}

/// Rewrite the saved controller through `edit` and return the certify run on it.
fn certify_edited(dir: &Path, edit: impl Fn(&mut Value)) -> common::Run {
    let mut v: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("k.json")).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(dir.join("bad.json"), serde_json::to_string(&v).unwrap()).unwrap();
    let mut args = vec!["certify", "bad.json"];
    args.extend(FLAGS);
    sightline(dir, &args)
}

fn assert_rejected(run: &common::Run, field: &str) {
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert!(!run.stdout.contains("CERTIFIED"), "{}", run.describe());
    assert!(
        run.stderr.contains(field),
        "the error must name `{field}`:\n{}",
        run.describe()
    );
}

/// Item 1: every defect of a controller file is caught before use, naming the field.
#[test]
fn certify_validates_the_controller_file() {
    let dir = tempdir();
    synth_save(dir.path(), &robust_config(50, ""), "k.json");
    let mut args = vec!["certify", "k.json"];
    args.extend(FLAGS);
    let ok = sightline(dir.path(), &args);
    assert_eq!(ok.code, Some(0), "the untouched file: {}", ok.describe());

    // The case: every response cut to 5 taps (it printed CERTIFIED).
    let run = certify_edited(dir.path(), |v| {
        for k in ["phi_xw", "phi_xe", "phi_uw", "phi_ue"] {
            v["response"][k].as_array_mut().unwrap().truncate(5);
        }
    });
    assert_rejected(&run, "response.phi_xw");
    // ... and with the horizon edited to match (then the realisation no longer fits).
    let run = certify_edited(dir.path(), |v| {
        for k in ["phi_xw", "phi_xe", "phi_uw", "phi_ue"] {
            v["response"][k].as_array_mut().unwrap().truncate(5);
        }
        v["response"]["horizon"] = 4.into();
    });
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert!(!run.stdout.contains("CERTIFIED"), "{}", run.describe());
    // A tap of the wrong shape (it panicked with exit 101).
    let run = certify_edited(dir.path(), |v| {
        v["response"]["phi_xe"][7] = serde_json::json!([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]);
    });
    assert_rejected(&run, "response.phi_xe[7]");
    // (JSON has no NaN literal; a NaN injected in memory is tested in `controller_file`.)
    // A small edit of one tap breaks achievability.
    let run = certify_edited(dir.path(), |v| {
        let x = v["response"]["phi_xe"][10][0][0].as_f64().unwrap();
        v["response"]["phi_xe"][10][0][0] = (x * 0.5).into();
    });
    assert_rejected(&run, "response");
    // A tampered realisation: one entry of C_K on the stored outputs y_{k-t} changed. (An entry
    // that multiplies a structurally zero part of the controller state, such as the position
    // components of beta for this plant, does not change the controller and is not a defect.)
    let run = certify_edited(dir.path(), |v| {
        let order_beta = 4 * 50;
        let entries = v["state_space"]["ck"]["entries"].as_array_mut().unwrap();
        let e = entries
            .iter_mut()
            .find(|e| e[1].as_u64().unwrap() >= order_beta)
            .unwrap();
        let x = e[2].as_f64().unwrap();
        e[2] = (x + 0.5).into();
    });
    assert_rejected(&run, "state_space");
    // A realisation entry out of range.
    let run = certify_edited(dir.path(), |v| {
        v["state_space"]["ck"]["entries"][0][1] = 1_000_000.into();
    });
    assert_rejected(&run, "state_space.ck");
    // Another plant.
    let run = certify_edited(dir.path(), |v| {
        v["system"]["a"][0][1] = 0.2.into();
    });
    assert_rejected(&run, "response");
    // Wrong format version.
    let run = certify_edited(dir.path(), |v| {
        v["format_version"] = 2.into();
    });
    assert_eq!(run.code, Some(2), "{}", run.describe());
}

/// Item 8: `--dt -1` is parsed as a value (it needed `--dt=-1`) and rejected as invalid.
#[test]
fn negative_values_need_no_equals_sign() {
    let dir = tempdir();
    let run = sightline(dir.path(), &["necessity", "--dt", "-1"]);
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert!(run.stderr.contains("dt"), "{}", run.describe());
    assert!(
        !run.stderr.contains("unexpected argument"),
        "{}",
        run.describe()
    );
}

/// Without `--config` and without model flags, `certify` and `audit` use the specification the
/// file stores (a robust design records it) and say so; the certificate equals the one computed
/// from the config the controller was designed with. A nominal controller stores none: usage
/// error (exit 2) naming the flags to give.
#[test]
fn without_flags_the_stored_specification_is_used() {
    let dir = tempdir();
    synth_save(dir.path(), &robust_config(50, ""), "k.json");
    let stored = sightline(dir.path(), &["certify", "k.json", "--json"]);
    assert_eq!(stored.code, Some(0), "{}", stored.describe());
    let stored = json(&stored.stdout);
    assert_eq!(stored["spec_source"], "stored_in_file");
    let given = json(
        &sightline(
            dir.path(),
            &["certify", "k.json", "--config", "cfg.toml", "--json"],
        )
        .stdout,
    );
    assert_eq!(given["spec_source"], "given");
    assert_eq!(stored["spec"], given["spec"]);
    assert_eq!(stored["certificate"], given["certificate"]);
    // The spec is the preset's [robust] table, read here from the TOML independently.
    let cfg: toml::Value = toml::from_str(&robust_config(50, "")).unwrap();
    for key in ["slope", "r0", "radius"] {
        assert_eq!(
            stored["spec"][key].as_f64().unwrap(),
            cfg["robust"][key].as_float().unwrap(),
            "{key}"
        );
    }
    let human = sightline(dir.path(), &["certify", "k.json"]);
    assert!(
        human.stdout.contains("stored in the controller file"),
        "{}",
        human.stdout
    );
    let audit = sightline(dir.path(), &["audit", "k.json", "--steps", "41", "--json"]);
    assert_eq!(audit.code, Some(0), "{}", audit.describe());

    let nominal = sightline(Path::new("."), &["presets", "paper-waypoint"]);
    let nominal = nominal.stdout.replace("horizon = 200", "horizon = 50");
    std::fs::write(dir.path().join("nom.toml"), nominal).unwrap();
    let run = sightline(dir.path(), &["synth", "nom.toml", "--save", "n.json"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    for cmd in ["certify", "audit"] {
        let run = sightline(dir.path(), &[cmd, "n.json"]);
        assert_eq!(run.code, Some(2), "{cmd}: {}", run.describe());
        assert!(run.stderr.contains("--slope"), "{cmd}: {}", run.stderr);
        assert!(run.stdout.is_empty(), "{cmd}: {}", run.stdout);
    }
}
