//! `sightline reproduce dashboard --map oracle` through the real binary.

use std::path::Path;
use std::process::{Command, Output};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_sightline")
}

const TINY: &str = r#"
[camera]
width = 32
height = 24
[training]
trajectories = 2
holdout_trajectories = 1
steps = 210
[error_model]
radius = 0.3
grid_points_per_axis = 3
test_points = 30
[synthesis]
horizon = 40
[rollouts]
count = 3
steps = 40
[output]
contact_sheet_frames = 2
contact_sheet_frame_width = 64
"#;

fn dashboard(cfg: &Path, out: &Path, extra: &[&str]) -> Output {
    Command::new(bin())
        .args(["reproduce", "dashboard", "--map", "oracle", "--config"])
        .arg(cfg)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn tiny_oracle_run_writes_every_output_and_refuses_to_overwrite() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("tiny.toml");
    std::fs::write(&cfg, TINY).unwrap();
    let out = tmp.path().join("run");
    let first = dashboard(&cfg, &out, &[]);
    assert_eq!(first.status.code(), Some(0), "{}", stderr(&first));
    for f in [
        "manifest.json",
        "results.json",
        "summary.md",
        "summary.json",
        "error_profile.png",
        "error_profile.svg",
        "error_profile_points.csv",
        "tracking_error.png",
        "tracking_error.svg",
        "tracking_error.csv",
        "rollouts_robust_l1.csv",
        "contact_sheet.png",
    ] {
        let p = out.join(f);
        assert!(
            p.metadata().map(|m| m.len() > 0).unwrap_or(false),
            "missing {f}"
        );
    }
    for e in std::fs::read_dir(&out).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.contains(".tmp"), "left over: {name}");
    }
    // The contact sheet is a PNG of two 64 x 48 frames side by side (plus 4-pixel gaps).
    let png = std::fs::read(out.join("contact_sheet.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(png[20..24].try_into().unwrap());
    assert_eq!((w, h), (2 * 64 + 3 * 4, 48 + 2 * 4));
    // results.json records the map and the failures (none for the oracle).
    let res: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(res["data"]["map"], "oracle");
    assert_eq!(res["data"]["source"], "rendered");
    for c in res["controllers"].as_array().unwrap() {
        assert_eq!(c["perception_failures"], 0);
    }
    // The error model's check against its own profile: recount from the CSV (points with a
    // finite Lemma 3.1 bound, and those whose error exceeds it) and compare with results.json
    // and the printed line.
    let csv = std::fs::read_to_string(out.join("error_profile_points.csv")).unwrap();
    let (mut within, mut above) = (0usize, 0usize);
    for line in csv.lines().skip(1) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        if v[3].is_finite() {
            within += 1;
            if v[2] > v[3] {
                above += 1;
            }
        }
    }
    assert!(within > 0);
    assert_eq!(res["error_model"]["profile_points_within_radius"], within);
    assert_eq!(res["error_model"]["profile_points_above_bound"], above);
    let printed = String::from_utf8_lossy(&first.stdout).into_owned();
    assert!(
        printed.contains(&format!(
            "error model check: {above} of {within} profile points"
        )),
        "{printed}"
    );
    // The manifest lists the contact sheet with its hash.
    let man = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    assert!(man.contains("contact_sheet.png"));

    // The same summary.json columns as `reproduce synthetic` (a small synthetic run).
    let syn_cfg = tmp.path().join("syn.toml");
    std::fs::write(
        &syn_cfg,
        "[rollouts]\ncount = 2\nsteps = 20\n[synthesis]\nhorizon = 40\n[error_model]\nradius = 0.3\ntest_points = 10\n",
    )
    .unwrap();
    let syn_out = tmp.path().join("syn");
    let syn = Command::new(bin())
        .args(["reproduce", "synthetic", "--config"])
        .arg(&syn_cfg)
        .arg("--out")
        .arg(&syn_out)
        .output()
        .unwrap();
    assert_eq!(syn.status.code(), Some(0), "{}", stderr(&syn));
    let cols = |dir: &Path| -> serde_json::Value {
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
        v["columns"].clone()
    };
    assert_eq!(cols(&out), cols(&syn_out));

    // Refusal without --force (exit 2, results untouched), then --force.
    let before = std::fs::read(out.join("manifest.json")).unwrap();
    let again = dashboard(&cfg, &out, &[]);
    assert_eq!(again.status.code(), Some(2));
    assert!(stderr(&again).contains("--force"), "{}", stderr(&again));
    assert_eq!(std::fs::read(out.join("manifest.json")).unwrap(), before);
    let forced = dashboard(&cfg, &out, &["--force", "--rollouts", "2"]);
    assert_eq!(forced.status.code(), Some(0), "{}", stderr(&forced));
}

/// Bad values exit 2 naming the field, before any work: no output directory is created.
#[test]
fn bad_config_values_exit_2_before_any_work() {
    let tmp = tempfile::tempdir().unwrap();
    let cases = [
        ("[map.oracle]\nslope = -0.5\n", "map.oracle.slope"),
        ("[camera]\nview_band = 0.0\n", "camera.view_band"),
        ("[camera]\nwidth = 0\n", "width"),
        ("[rollouts]\ncount = 0\n", "rollouts.count"),
        (
            "[data]\nrecorded = \"/nonexistent/frames\"\n",
            "data.recorded",
        ),
        ("[training]\nnot_a_key = 1\n", "not_a_key"),
    ];
    for (i, (text, field)) in cases.iter().enumerate() {
        let cfg = tmp.path().join(format!("bad{i}.toml"));
        std::fs::write(&cfg, text).unwrap();
        let out = tmp.path().join(format!("never{i}"));
        let o = dashboard(&cfg, &out, &[]);
        assert_eq!(o.status.code(), Some(2), "{field}: {}", stderr(&o));
        assert!(stderr(&o).contains(field), "{field}: {}", stderr(&o));
        assert!(!out.exists(), "{field}: output written");
    }
    // An unknown map.
    let out = tmp.path().join("never-map");
    let o = Command::new(bin())
        .args(["reproduce", "dashboard", "--map", "sonar", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("oracle"), "{}", stderr(&o));
    assert!(!out.exists());
    // --print-config round-trips through --config.
    let printed = Command::new(bin())
        .args(["reproduce", "dashboard", "--print-config"])
        .output()
        .unwrap();
    assert_eq!(printed.status.code(), Some(0));
    let cfg = tmp.path().join("printed.toml");
    std::fs::write(&cfg, &printed.stdout).unwrap();
    let again = Command::new(bin())
        .args(["reproduce", "dashboard", "--print-config", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    assert_eq!(again.stdout, printed.stdout);
}

const TINY_CNN: &str = r#"
[map.cnn]
validation_frames = 60
holdout_frames = 40
[map.cnn.camera]
width = 24
height = 18
supersample = 1
[map.cnn.data]
frames = 300
[map.cnn.features]
filters = 8
dictionary_patches = 4000
[error_model]
radius = 0.05
grid_points_per_axis = 3
max_slope_points = 6
test_points = 20
[synthesis]
horizon = 40
[rollouts]
count = 2
steps = 30
[output]
contact_sheet_frames = 0
"#;

fn cnn_run(cfg: &Path, out: &Path) -> Output {
    Command::new(bin())
        .args(["reproduce", "dashboard", "--map", "cnn", "--config"])
        .arg(cfg)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// A tiny `--map cnn` run: the common outputs plus the fitted map (reloaded and matching the
/// reported size) and the training frames (.npz with the configured shapes), the map's summary in
/// results.json, and the loop rendered at the working resolution.
#[test]
fn tiny_cnn_run_writes_the_map_and_its_training_frames() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("tiny.toml");
    std::fs::write(&cfg, TINY_CNN).unwrap();
    let out = tmp.path().join("run");
    let o = cnn_run(&cfg, &out);
    // Exit 0, or 1 when a certificate is violated (a result, reported): never a crash.
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
    for f in [
        "manifest.json",
        "results.json",
        "summary.json",
        "error_profile.png",
        "tracking_error.csv",
        "cnn_map.json",
        "training_frames.npz",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    let res: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(res["data"]["map"], "cnn");
    let d = &res["data"]["details"];
    assert_eq!(d["filters"], 8);
    assert_eq!(d["feature_len"], 8 * 4 * 4);
    // The default piecewise readout (32 sectors) and the paper's single linear map beside it.
    assert_eq!(d["sectors"], 32);
    assert!(d["linear_validation"]["position_rms"].as_f64().unwrap() > 0.0);
    assert_eq!(d["holdout_split"]["frames"], 40);
    assert_eq!(res["data"]["camera"]["width"], 24);
    assert_eq!(res["data"]["training_samples"], 300);
    let map = std::fs::read_to_string(out.join("cnn_map.json")).unwrap();
    assert!(map.contains("sightline-convfeat-map") && map.contains("\"sectors\""));
    let man = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    assert!(man.contains("cnn_map.json") && man.contains("training_frames.npz"));
    // The npz: images (300, 18, 24) uint8, read with the vision crate's reader.
    let file = std::fs::File::open(out.join("training_frames.npz")).unwrap();
    let mut npz = ndarray_npy::NpzReader::new(file).unwrap();
    let images: ndarray::Array3<u8> = npz.by_name("images").unwrap();
    assert_eq!(images.dim(), (300, 18, 24));
}

#[test]
fn bad_cnn_values_exit_2_naming_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    for (text, field) in [
        ("[map.cnn.data]\nband = -1.0\n", "map.cnn.data.band"),
        ("[map.cnn.camera]\nwidth = 4\n", "map.cnn.camera.width"),
        ("[map.cnn.features]\nfilters = 0\n", "features.filters"),
        ("[map.cnn.sectors]\ncount = 1\n", "sectors.count"),
    ] {
        let cfg = tmp.path().join("bad.toml");
        std::fs::write(&cfg, text).unwrap();
        let out = tmp.path().join("never");
        let o = cnn_run(&cfg, &out);
        assert_eq!(o.status.code(), Some(2), "{field}: {}", stderr(&o));
        assert!(stderr(&o).contains(field), "{field}: {}", stderr(&o));
        assert!(!out.exists());
    }
}

/// Recorded frames end to end: `render --trajectory` writes a folder of posed frames (the format
/// of a CARLA recording), and `reproduce dashboard --map oracle` with `[data] recorded = DIR`
/// takes its training data and hold-out frames from that folder (every 5th frame held out) while
/// the rollouts render the built-in world. The counts come from the folder, not from the
/// rendering settings; a folder whose images are not the camera's size is refused (exit 2,
/// nothing written).
#[test]
fn recorded_folder_end_to_end() {
    let tmp = tempfile::tempdir().unwrap();
    // 60 poses along the reference loop (radius 40 m, centre (0, 40), through the origin heading
    // +x, counter-clockwise), alternating 0.8 m left/right of the lane centre.
    let mut csv = String::from("x,y,yaw\n");
    let count = 60;
    for k in 0..count {
        let phi = std::f64::consts::TAU * k as f64 / count as f64;
        let rad = 40.0 + if k % 2 == 0 { 0.8 } else { -0.8 };
        let (x, y) = (rad * phi.sin(), 40.0 - rad * phi.cos());
        csv.push_str(&format!("{x},{y},{}\n", phi.to_degrees()));
    }
    let poses = tmp.path().join("poses_in.csv");
    std::fs::write(&poses, csv).unwrap();
    let rec = tmp.path().join("recorded");
    let render = |w: &str, h: &str, out: &Path| {
        Command::new(bin())
            .args(["render", "--trajectory"])
            .arg(&poses)
            .args(["--width", w, "--height", h, "--out"])
            .arg(out)
            .output()
            .unwrap()
    };
    let o = render("32", "24", &rec);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));

    let cfg = tmp.path().join("recorded.toml");
    std::fs::write(
        &cfg,
        format!(
            "{TINY}[data]\nrecorded = {:?}\nholdout_every = 5\n",
            rec.display().to_string()
        ),
    )
    .unwrap();
    let out = tmp.path().join("run");
    let run = dashboard(&cfg, &out, &[]);
    assert_eq!(run.status.code(), Some(0), "{}", stderr(&run));
    let res: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(res["data"]["source"], rec.display().to_string());
    // Frames 0, 5, 10, ... are hold-out frames: 12 of 60; the other 48 train.
    assert_eq!(res["data"]["holdout_samples"], 12);
    assert_eq!(res["data"]["training_samples"], 48);
    // The error model's safe set is built on those 48 training positions, all sampled.
    assert_eq!(res["error_model"]["training_points"], 48);
    assert!(out.join("manifest.json").is_file());
    // Rollouts render the built-in world: the nominal designs always exist and ran 3 each (the
    // robust ones only when their program is feasible for this coarse recording).
    for c in res["controllers"].as_array().unwrap() {
        if c["kind"] == "nominal_l1" || c["kind"] == "nominal_lqg" {
            assert_eq!(c["rollouts"], 3, "{c}");
        }
    }

    // Images of another size than the camera's: exit 2 naming the problem, nothing written.
    let big = tmp.path().join("recorded_big");
    let o = render("40", "30", &big);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let cfg_big = tmp.path().join("big.toml");
    std::fs::write(
        &cfg_big,
        format!("{TINY}[data]\nrecorded = {:?}\n", big.display().to_string()),
    )
    .unwrap();
    let out_big = tmp.path().join("never");
    let o = dashboard(&cfg_big, &out_big, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("data.recorded"), "{}", stderr(&o));
    assert!(stderr(&o).contains("40x30"), "{}", stderr(&o));
    assert!(!out_big.exists(), "output written for a refused recording");
}
