//! End-to-end tests of `sightline reduce` and of state-space controller files in `certify`,
//! `audit` and `serve`.

mod common;

use common::{sightline, tempdir};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;
use std::path::Path;

fn example(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples")
        .join(name)
        .display()
        .to_string()
}

type M = Vec<Vec<f64>>;

fn mat(v: &Value) -> M {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

fn mv(a: &M, x: &[f64]) -> Vec<f64> {
    a.iter()
        .map(|r| r.iter().zip(x).map(|(p, q)| p * q).sum())
        .collect()
}

fn json_of(run: &common::Run) -> Value {
    serde_json::from_str(&run.stdout).unwrap_or_else(|e| panic!("{e}: {}", run.describe()))
}

/// Issue 12 §2: the paper-waypoint-robust robust L1 controller (order 1,200) is reduced; the
/// table finds the smallest certified order; the controller reduced to it is certified by
/// `reduce`, `certify` and `audit` (no violation), and its closed loop, simulated here from the
/// plant and the reduced matrices, stays within the deviation bound `reduce` reports of the full
/// loop, simulated here by convolution with the stored FIR taps (independent of both
/// realisations).
#[test]
fn reduced_paper_controller_is_certified_and_tracks_the_full_loop() {
    let dir = tempdir();
    let d = dir.path();
    let cfg = example("paper-waypoint-robust.toml");
    let run = sightline(d, &["synth", &cfg, "--save", "full.json"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());

    let run = sightline(
        d,
        &[
            "reduce",
            "full.json",
            "--order",
            "40",
            "--out",
            "r40.json",
            "--table",
            "--json",
        ],
    );
    assert!(matches!(run.code, Some(0) | Some(5)), "{}", run.describe());
    let table = json_of(&run);
    assert_eq!(table["full_order"].as_u64(), Some(1200));
    let hsv: Vec<f64> = table["hankel_singular_values"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(hsv.windows(2).all(|w| w[0] >= w[1]) && hsv[0] > 0.0);
    let k = table["smallest_certified_order"]
        .as_u64()
        .unwrap_or_else(|| panic!("no certified order in the table: {}", run.stdout))
        as usize;
    assert!(k < 100, "smallest certified order {k}");
    // Every row of the table is consistent with its own margin.
    for row in table["table"].as_array().unwrap() {
        if row["certified"].as_bool().unwrap() {
            assert!(row["margin"].as_f64().unwrap() >= 0.0);
            assert!(row["gamma"].as_f64().unwrap() > 0.0);
        }
    }

    let ks = k.to_string();
    let run = sightline(
        d,
        &[
            "reduce",
            "full.json",
            "--order",
            &ks,
            "--out",
            "small.json",
            "--json",
        ],
    );
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let rep = json_of(&run);
    assert_eq!(rep["certified"], Value::Bool(true));
    let gamma = rep["certificate"]["gamma"].as_f64().unwrap();
    assert!(d.join("small.npz").exists());

    let run = sightline(d, &["certify", "small.json", "--config", &cfg, "--json"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let cert = json_of(&run);
    assert_eq!(cert["certified"], Value::Bool(true));
    assert!((cert["certificate"]["gamma"].as_f64().unwrap() - gamma).abs() <= 1e-12 * gamma);
    assert!(
        cert["infinite_horizon"]["phi_xe_tracked"]["tail_bound"]
            .as_f64()
            .unwrap()
            <= 1e-9
    );

    let run = sightline(d, &["audit", "small.json", "--config", &cfg, "--json"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let audit = json_of(&run);
    let (worst, bound) = (
        audit["worst_found"].as_f64().unwrap(),
        audit["bound"].as_f64().unwrap(),
    );
    assert!(worst > 0.0 && worst <= bound, "{worst} vs {bound}");
    assert!(audit["worst_error_ratio"].as_f64().unwrap() <= 1.0);

    // Independent simulation of both loops on the same seeded disturbances.
    let full: Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("full.json")).unwrap()).unwrap();
    let small: Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("small.json")).unwrap()).unwrap();
    let sys = &small["system"];
    let (a, b, c, h) = (
        mat(&sys["a"]),
        mat(&sys["b"]),
        mat(&sys["c"]),
        mat(&sys["h"]),
    );
    let kc = &small["controller"];
    let (ak, bk, ck, dk) = (
        mat(&kc["ak"]),
        mat(&kc["bk"]),
        mat(&kc["ck"]),
        mat(&kc["dk"]),
    );
    let taps = |key: &str| -> Vec<M> {
        full["response"][key]
            .as_array()
            .unwrap()
            .iter()
            .map(mat)
            .collect()
    };
    let (pxw, pxe) = (taps("phi_xw"), taps("phi_xe"));
    let (n, p, nw, nk) = (a.len(), c.len(), h[0].len(), ak.len());
    let steps = 700;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (wmax, emax) = (0.01, 0.05);
    let w: Vec<Vec<f64>> = (0..steps)
        .map(|_| {
            (0..nw)
                .map(|_| wmax * (2.0 * rng.random::<f64>() - 1.0))
                .collect()
        })
        .collect();
    let e: Vec<Vec<f64>> = (0..steps)
        .map(|_| {
            (0..p)
                .map(|_| emax * (2.0 * rng.random::<f64>() - 1.0))
                .collect()
        })
        .collect();
    let (mut x, mut xi) = (vec![0.0; n], vec![0.0; nk]);
    let dev = &rep["closed_loop_deviation"];
    let allowed = dev["phi_xw_h_tracked"].as_f64().unwrap() * wmax
        + dev["phi_xe_tracked"].as_f64().unwrap() * emax;
    let mut worst_gap = 0.0f64;
    for kstep in 0..steps {
        // Full loop by convolution: x_k = sum_t Phi_xw(t) H w_{k-t} + Phi_xe(t) e_{k-t}.
        let mut xf = vec![0.0; n];
        for t in 1..pxw.len().min(kstep + 1) {
            let hw = mv(&h, &w[kstep - t]);
            for (o, v) in xf.iter_mut().zip(mv(&pxw[t], &hw)) {
                *o += v;
            }
            for (o, v) in xf.iter_mut().zip(mv(&pxe[t], &e[kstep - t])) {
                *o += v;
            }
        }
        let gap = x
            .iter()
            .zip(&xf)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        worst_gap = worst_gap.max(gap);
        // Reduced loop by state space: y = C x + e, u = C_K xi + D_K y.
        let y: Vec<f64> = mv(&c, &x)
            .iter()
            .zip(&e[kstep])
            .map(|(p, q)| p + q)
            .collect();
        let u: Vec<f64> = mv(&ck, &xi)
            .iter()
            .zip(mv(&dk, &y))
            .map(|(p, q)| p + q)
            .collect();
        let xin: Vec<f64> = mv(&ak, &xi)
            .iter()
            .zip(mv(&bk, &y))
            .map(|(p, q)| p + q)
            .collect();
        let hw = mv(&h, &w[kstep]);
        x = mv(&a, &x)
            .iter()
            .zip(mv(&b, &u))
            .zip(&hw)
            .map(|((p, q), r)| p + q + r)
            .collect();
        xi = xin;
    }
    assert!(
        worst_gap > 0.0,
        "the reduced loop is not identical to the full one"
    );
    assert!(
        worst_gap <= allowed,
        "closed-loop gap {worst_gap} above the reported bound {allowed}"
    );
}

/// A small robust controller to corrupt (T = 20, fast).
const SMALL: &str = r#"
[system]
a = [[1.0, 0.1], [0.0, 1.0]]
b = [[0.0], [1.0]]
c = [[1.0, 0.0]]
h = [[-1.0], [0.0]]
[cost]
q = [[1.0, 0.0], [0.0, 1.0]]
r = [[1.0]]
[synthesis]
objective = "l1"
horizon = 20
[robust]
slope = 0.1
r0 = 0.02
radius = 1.0
delta_ref = 0.01
r_ref = 0.05
"#;

/// Bad state-space files: exit 2 naming the field, in every command that reads them; usage
/// errors of `reduce` exit 2 and write nothing.
#[test]
fn bad_state_space_files_exit_2() {
    let dir = tempdir();
    let d = dir.path();
    std::fs::write(d.join("s.toml"), SMALL).unwrap();
    let run = sightline(d, &["synth", "s.toml", "--save", "full.json"]);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let run = sightline(
        d,
        &["reduce", "full.json", "--order", "20", "--out", "r.json"],
    );
    assert!(matches!(run.code, Some(0) | Some(5)), "{}", run.describe());
    assert!(d.join("r.json").exists() && d.join("r.npz").exists());
    let good: Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("r.json")).unwrap()).unwrap();
    let spec = [
        "--slope",
        "0.1",
        "--r0",
        "0.02",
        "--radius",
        "1",
        "--delta-ref",
        "0.01",
        "--r-ref",
        "0.05",
    ];

    // Existing output without --force; an order above the Hankel rank; both flags.
    let run = sightline(
        d,
        &["reduce", "full.json", "--order", "20", "--out", "r.json"],
    );
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert!(run.stderr.contains("--force"), "{}", run.stderr);
    let run = sightline(
        d,
        &[
            "reduce",
            "full.json",
            "--order",
            "100000",
            "--out",
            "big.json",
        ],
    );
    assert_eq!(run.code, Some(2), "{}", run.describe());
    assert!(!d.join("big.json").exists());
    let run = sightline(
        d,
        &[
            "reduce",
            "full.json",
            "--order",
            "3",
            "--tolerance",
            "0.1",
            "--out",
            "x.json",
        ],
    );
    assert_eq!(run.code, Some(2), "{}", run.describe());

    type Edit = Box<dyn Fn(&mut Value)>;
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "bk_shape",
            Box::new(|v: &mut Value| {
                v["controller"]["bk"].as_array_mut().unwrap().pop();
            }),
            "controller.bk",
        ),
        (
            "dk_shape",
            Box::new(|v: &mut Value| v["controller"]["dk"] = serde_json::json!([[0.0, 0.0]])),
            "controller.dk",
        ),
        (
            "version",
            Box::new(|v: &mut Value| v["format_version"] = serde_json::json!(3)),
            "format_version",
        ),
        (
            "kind",
            Box::new(|v: &mut Value| v["kind"] = serde_json::json!("fir")),
            "kind",
        ),
        (
            "plant",
            Box::new(|v: &mut Value| v["system"]["b"] = serde_json::json!([[0.0]])),
            "system",
        ),
    ];
    for (name, edit, field) in &cases {
        let mut v = good.clone();
        edit(&mut v);
        let file = format!("{name}.json");
        std::fs::write(d.join(&file), serde_json::to_string(&v).unwrap()).unwrap();
        let mut certify = vec!["certify", file.as_str()];
        certify.extend_from_slice(&spec);
        let mut audit = vec!["audit", file.as_str()];
        audit.extend_from_slice(&spec);
        for args in [
            certify,
            audit,
            vec!["reduce", file.as_str(), "--order", "2", "--out", "o.json"],
            vec!["serve", file.as_str(), "--stdio"],
        ] {
            let run = sightline(d, &args);
            assert_eq!(run.code, Some(2), "{name} {args:?}: {}", run.describe());
            assert!(
                run.stderr.contains(field),
                "{name} {args:?}: {}",
                run.stderr
            );
        }
        assert!(!d.join("o.json").exists());
    }
}
