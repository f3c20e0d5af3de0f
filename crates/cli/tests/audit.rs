//! `sightline audit` on every certified controller of the test suite: the robust L1 and robust
//! LQG designs of the `paper-waypoint-robust` preset (strictly proper and with feedthrough),
//! through the real binary, and the robust designs of the default synthetic experiment, through
//! the library. For each: `worst_found <= bound` and `worst_error_ratio <= 1`.

mod common;

use common::{sightline, tempdir};
use serde_json::Value;
use std::path::Path;

fn json(stdout: &str) -> Value {
    serde_json::from_str(stdout).unwrap_or_else(|e| panic!("not JSON ({e}):\n{stdout}"))
}

fn check(label: &str, a: &Value) {
    assert_eq!(a["certified"], true, "{label}: {a:#}");
    let bound = a["bound"].as_f64().unwrap();
    let worst = a["worst_found"].as_f64().unwrap();
    let ratio = a["worst_error_ratio"].as_f64().unwrap();
    assert!(
        worst > 0.0 && worst <= bound,
        "{label}: worst {worst} > bound {bound}"
    );
    assert!(ratio <= 1.0, "{label}: ||e||/gamma = {ratio}");
    assert_eq!(a["escaped"], false, "{label}");
    let names: Vec<&str> = a["methods"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    assert!(names.contains(&"sign_aligned") && names.contains(&"random_search"));
    eprintln!("{label}: worst_found / bound = {:.4}", worst / bound);
}

#[test]
fn audit_finds_no_violation_for_the_paper_robust_designs() {
    let dir = tempdir();
    let preset = sightline(Path::new("."), &["presets", "paper-waypoint-robust"]).stdout;
    for (objective, feedthrough) in [("l1", false), ("l1", true), ("h2", false), ("h2", true)] {
        let cfg = preset
            .replace(
                "objective = \"l1\"",
                &format!("objective = \"{objective}\""),
            )
            .replace(
                "feedthrough = false",
                &format!("feedthrough = {feedthrough}"),
            );
        std::fs::write(dir.path().join("cfg.toml"), &cfg).unwrap();
        let s = sightline(dir.path(), &["synth", "cfg.toml", "--save", "k.json"]);
        assert_eq!(s.code, Some(0), "{}", s.describe());
        let run = sightline(
            dir.path(),
            &[
                "audit", "k.json", "--config", "cfg.toml", "--json", "--seed", "3",
            ],
        );
        assert_eq!(run.code, Some(0), "{}", run.describe());
        let a = json(&run.stdout);
        check(&format!("{objective} feedthrough={feedthrough}"), &a);
        assert_eq!(a["steps"], 401);
        // The audit certifies exactly what `certify` certifies.
        let c = json(
            &sightline(
                dir.path(),
                &["certify", "k.json", "--config", "cfg.toml", "--json"],
            )
            .stdout,
        );
        assert_eq!(a["gamma"], c["certificate"]["gamma"]);
        assert_eq!(a["bound"], c["certificate"]["radius_bound"]);
    }
}

#[test]
fn audit_reports_uncertified_controllers_and_rejects_bad_input() {
    let dir = tempdir();
    let preset = sightline(Path::new("."), &["presets", "paper-waypoint-robust"]).stdout;
    std::fs::write(
        dir.path().join("cfg.toml"),
        preset.replace("horizon = 200", "horizon = 50"),
    )
    .unwrap();
    let s = sightline(dir.path(), &["synth", "cfg.toml", "--save", "k.json"]);
    assert_eq!(s.code, Some(0), "{}", s.describe());
    // A much steeper error model: not certified, nothing to violate (exit 0), nulls in JSON.
    let run = sightline(
        dir.path(),
        &[
            "audit",
            "k.json",
            "--slope",
            "5",
            "--r0",
            "0.05",
            "--radius",
            "1",
            "--delta-ref",
            "0.01",
            "--r-ref",
            "0.05",
            "--json",
        ],
    );
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let a = json(&run.stdout);
    assert_eq!(a["certified"], false);
    assert!(a["bound"].is_null() && a["gamma"].is_null() && a["worst_error_ratio"].is_null());
    assert_eq!(a["escaped"], true, "S = 5 makes the loop gain > 1: {a:#}");
    // Flags next to --config, missing flags, a negative slope: exit 2.
    for args in [
        vec!["audit", "k.json", "--config", "cfg.toml", "--slope", "0.1"],
        vec!["audit", "k.json", "--slope", "0.1"],
        vec![
            "audit",
            "k.json",
            "--slope",
            "-1",
            "--r0",
            "0.05",
            "--radius",
            "1",
            "--delta-ref",
            "0.01",
            "--r-ref",
            "0.05",
        ],
    ] {
        let run = sightline(dir.path(), &args);
        assert_eq!(run.code, Some(2), "{args:?}: {}", run.describe());
    }
    // A truncated controller file is refused before any search.
    let mut v: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("k.json")).unwrap()).unwrap();
    v["response"]["phi_xe"].as_array_mut().unwrap().truncate(5);
    std::fs::write(dir.path().join("bad.json"), v.to_string()).unwrap();
    let run = sightline(dir.path(), &["audit", "bad.json", "--config", "cfg.toml"]);
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert!(run.stderr.contains("response.phi_xe"), "{}", run.describe());
}

#[test]
fn audit_finds_no_violation_for_the_synthetic_robust_designs() {
    use sightline_robust::synthesis::RobustObjective;
    use sightline_sim::controllers::design;
    use sightline_sim::error_model::robust_problem;
    use sightline_sim::{ControllerKind, SyntheticConfig};
    let cfg = SyntheticConfig::default();
    let exp = sightline_sim::run_experiment(&cfg, false).unwrap();
    let em = &exp.error_model;
    let ds = cfg.design_settings();
    for (kind, objective) in [
        (ControllerKind::RobustL1, RobustObjective::L1),
        (ControllerKind::RobustLqg, RobustObjective::H2),
    ] {
        let d = design(&ds, em, kind, em.model.r0).unwrap();
        let resp = d.response.expect("the default run's robust designs exist");
        let problem = robust_problem(&ds, em.model, &em.task, objective).unwrap();
        let a = sightline_robust::audit(
            &problem.system,
            &resp,
            &problem.certificate_spec(),
            &sightline_robust::AuditSettings::default(),
        )
        .unwrap();
        check(
            &format!("synthetic {kind:?}"),
            &serde_json::to_value(&a).unwrap(),
        );
        assert!(!a.violation);
    }
}
