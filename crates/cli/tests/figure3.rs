//! `sightline reproduce figure3` through the binary: a tiny run has all four controllers with
//! their rollouts, bounds and certificate status; bad input exits 2 naming the field with
//! nothing written.

mod common;

use common::{sightline, tempdir};
use serde_json::Value;

const KINDS: [&str; 4] = ["robust_l1", "robust_lqg", "nominal_l1", "nominal_lqg"];

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// The checks every panel of `figure3.json` must pass with `rollouts` rollouts per controller.
fn check_panel(p: &Value, rollouts: u64) {
    let cs = p["controllers"].as_array().unwrap();
    let kinds: Vec<&str> = cs.iter().map(|c| c["kind"].as_str().unwrap()).collect();
    assert_eq!(kinds, KINDS, "{}", p["panel"]);
    let alpha = f(&p["alpha"]);
    let amin = f(&p["alpha_min"]);
    assert!(
        amin > 0.0 && alpha >= amin,
        "alpha {alpha}, alpha_min {amin}"
    );
    for c in cs {
        let status = c["certificate"]["status"].as_str().unwrap();
        assert!(
            [
                "certified",
                "not_certified",
                "no_certificate",
                "no_controller"
            ]
            .contains(&status),
            "{status}"
        );
        if c["rollouts"].as_u64() == Some(0) {
            // A design without a controller says why.
            assert_eq!(status, "no_controller");
            assert!(c["diagnosis"].is_string(), "{c}");
            continue;
        }
        assert_eq!(c["rollouts"].as_u64(), Some(rollouts), "{c}");
        let (lo, med, hi) = (
            f(&c["worst_tracking_q25"]),
            f(&c["worst_tracking_median"]),
            f(&c["worst_tracking_q75"]),
        );
        assert!(lo <= med && med <= hi, "{lo} {med} {hi}");
        let share = f(&c["left_share"]);
        assert!((0.0..=1.0).contains(&share), "{share}");
        // A certificate's margin has the sign of its verdict.
        let margin = f(&c["certificate"]["margin"]);
        match status {
            "certified" => assert!(margin >= 0.0),
            "not_certified" => assert!(margin <= 0.0),
            _ => {}
        }
        let robust = c["kind"].as_str().unwrap().starts_with("robust");
        if robust {
            assert_eq!(f(&c["alpha"]), alpha);
            let phi = f(&c["phi_xe_l1"]);
            assert!(phi <= alpha * (1.0 + 1e-6), "{phi} > alpha {alpha}");
            assert!(phi >= amin * (1.0 - 1e-6), "{phi} < alpha_min {amin}");
        } else {
            assert!(c["alpha"].is_null());
        }
    }
}

#[test]
fn a_tiny_run_has_all_four_controllers_and_the_composite() {
    let dir = tempdir();
    let run = sightline(
        dir.path(),
        &[
            "reproduce",
            "figure3",
            "--panels",
            "a",
            "--rollouts",
            "2",
            "--out",
            "f3",
        ],
    );
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let out = dir.path().join("f3");
    let j: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("figure3.json")).unwrap()).unwrap();
    let panels = j["panels"].as_array().unwrap();
    assert_eq!(panels.len(), 1);
    assert_eq!(panels[0]["panel"], "a");
    check_panel(&panels[0], 2);
    // The rule: alpha = 2 alpha_min.
    let (a, amin) = (f(&panels[0]["alpha"]), f(&panels[0]["alpha_min"]));
    assert!((a - 2.0 * amin).abs() <= 1e-12 * a);
    for name in [
        "figure3.png",
        "figure3.svg",
        "manifest.json",
        "a-synthetic/manifest.json",
    ] {
        assert!(out.join(name).exists(), "{name} missing");
    }
    let png = std::fs::read(out.join("figure3.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // A second run without --force is refused (exit 2) and leaves the results alone.
    let again = sightline(
        dir.path(),
        &[
            "reproduce",
            "figure3",
            "--panels",
            "a",
            "--rollouts",
            "2",
            "--out",
            "f3",
        ],
    );
    assert_eq!(again.code, Some(2), "{}", again.describe());
    assert!(out.join("manifest.json").exists());
}

#[test]
fn bad_input_exits_2_naming_the_field_and_writes_nothing() {
    let cases: [(&[&str], &str); 9] = [
        (&["--alpha", "0"], "--alpha"),
        (&["--alpha", "-0.5"], "--alpha"),
        (&["--alpha", "NaN"], "--alpha"),
        (&["--alpha", "inf"], "--alpha"),
        (&["--alpha", "d:1"], "--alpha (panel)"),
        (&["--panels", "a,x"], "--panels"),
        (&["--panels", "a", "--alpha", "b:1"], "--alpha (panel)"),
        (&["--panels", "a", "--camera", "800x600"], "--camera"),
        (&["--camera", "800by600"], "--camera"),
    ];
    for (extra, field) in cases {
        let dir = tempdir();
        let mut args = vec!["reproduce", "figure3", "--out", "f3"];
        args.extend_from_slice(extra);
        let run = sightline(dir.path(), &args);
        assert_eq!(run.code, Some(2), "{extra:?}: {}", run.describe());
        assert!(run.stderr.contains(field), "{extra:?}: {}", run.stderr);
        assert!(!dir.path().join("f3").exists(), "{extra:?} wrote output");
    }
}

#[test]
fn an_alpha_below_the_smallest_achievable_norm_is_refused_with_that_value() {
    let dir = tempdir();
    let run = sightline(
        dir.path(),
        &[
            "reproduce",
            "figure3",
            "--panels",
            "a",
            "--alpha",
            "a:1e-4",
            "--out",
            "f3",
        ],
    );
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert!(!dir.path().join("f3").exists());
    let msg = &run.stderr;
    assert!(
        msg.contains("--alpha") && msg.contains("smallest achievable"),
        "{msg}"
    );
    // The value is stated, and it is above the rejected alpha.
    let after = msg.split("panel a's plant, ").nth(1).expect(msg);
    let v: f64 = after
        .split_whitespace()
        .next()
        .unwrap()
        .trim_end_matches(',')
        .parse()
        .expect(msg);
    assert!(v > 1e-4, "{v}");
}
