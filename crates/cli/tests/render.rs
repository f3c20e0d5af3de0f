//! `sightline render` and `sightline bench --render` end to end: outputs, the frame folder
//! round trip, and bad input (exit 2, the flag named, nothing written).

mod common;

use common::{sightline, tempdir};
use std::fs;

fn entries(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    v.sort();
    v
}

#[test]
fn one_pose_writes_a_png_and_a_depth_map() {
    let dir = tempdir();
    let run = sightline(
        dir.path(),
        &[
            "render", "--pose", "-3,2,-90", "--width", "80", "--height", "60", "--out", "f.png",
            "--depth", "d.npy",
        ],
    );
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let img = fs::read(dir.path().join("f.png")).unwrap();
    assert_eq!(&img[1..4], b"PNG");
    // IHDR: width and height, big-endian, at bytes 16..24.
    assert_eq!(u32::from_be_bytes(img[16..20].try_into().unwrap()), 80);
    assert_eq!(u32::from_be_bytes(img[20..24].try_into().unwrap()), 60);
    let npy = fs::read(dir.path().join("d.npy")).unwrap();
    assert_eq!(&npy[..6], b"\x93NUMPY");
    let hlen = u16::from_le_bytes([npy[8], npy[9]]) as usize;
    let header = std::str::from_utf8(&npy[10..10 + hlen]).unwrap();
    assert!(
        header.contains("'<f4'") && header.contains("(60, 80)"),
        "{header}"
    );
    assert_eq!(npy.len(), 10 + hlen + 4 * 80 * 60);
    assert_eq!(entries(dir.path()), ["d.npy", "f.png"]);
    // The same pose again is refused without --force, accepted with it.
    let again = sightline(
        dir.path(),
        &[
            "render", "--pose", "-3,2,-90", "--width", "80", "--height", "60", "--out", "f.png",
        ],
    );
    assert_eq!(again.code, Some(2), "{}", again.describe());
    assert!(again.stderr.contains("--force"), "{}", again.describe());
    let forced = sightline(
        dir.path(),
        &[
            "render",
            "--pose=-3,2,-90",
            "--width",
            "80",
            "--height",
            "60",
            "--out",
            "f.png",
            "--force",
        ],
    );
    assert_eq!(forced.code, Some(0), "{}", forced.describe());
}

#[test]
fn a_trajectory_writes_a_frame_folder_that_loads_back() {
    let dir = tempdir();
    fs::write(
        dir.path().join("t.csv"),
        "x,y,yaw\n0,0,0\n1,0,2.5\n2,0.1,5\n",
    )
    .unwrap();
    let args = [
        "render",
        "--trajectory",
        "t.csv",
        "--width",
        "48",
        "--height",
        "36",
        "--out",
        "seq",
    ];
    let run = sightline(dir.path(), &args);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    assert_eq!(
        entries(&dir.path().join("seq")),
        [
            "frame_00000.png",
            "frame_00001.png",
            "frame_00002.png",
            "intrinsics.json",
            "poses.csv"
        ]
    );
    // Nothing else is left beside it (no temporary directory).
    assert_eq!(entries(dir.path()), ["seq", "t.csv"]);
    let rec = sightline_scene::Recording::open(dir.path().join("seq")).unwrap();
    assert_eq!(rec.len(), 3);
    let p = rec.poses()[2].pose;
    assert!((p.x - 2.0).abs() < 1e-9 && (p.y - 0.1).abs() < 1e-9);
    assert!((p.yaw - 5f64.to_radians()).abs() < 1e-12);
    // An existing directory is refused without --force and replaced with it.
    let again = sightline(dir.path(), &args);
    assert_eq!(again.code, Some(2), "{}", again.describe());
    assert!(
        again.stderr.contains("--out") && again.stderr.contains("--force"),
        "{}",
        again.describe()
    );
    fs::write(dir.path().join("t.csv"), "x,y,yaw\n5,0,0\n").unwrap();
    let mut forced: Vec<&str> = args.to_vec();
    forced.push("--force");
    let run = sightline(dir.path(), &forced);
    assert_eq!(run.code, Some(0), "{}", run.describe());
    assert_eq!(entries(&dir.path().join("seq")).len(), 3);
    assert_eq!(entries(dir.path()), ["seq", "t.csv"]);
}

#[test]
fn bad_input_exits_2_naming_the_field_and_writes_nothing() {
    let dir = tempdir();
    fs::write(dir.path().join("bad.csv"), "x,y,yaw\n0,0,0\n1,oops,0\n").unwrap();
    fs::write(dir.path().join("nohead.csv"), "0,0,0\n").unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["render", "--pose", "nan,0,0", "--out", "f.png"],
            "--pose X",
        ),
        (
            vec!["render", "--pose", "0,0,inf", "--out", "f.png"],
            "--pose YAW",
        ),
        (vec!["render", "--pose", "0,0", "--out", "f.png"], "--pose"),
        (
            vec![
                "render", "--pose", "0,0,0", "--width", "0", "--out", "f.png",
            ],
            "--width",
        ),
        (
            vec![
                "render", "--pose", "0,0,0", "--height", "100000", "--out", "f.png",
            ],
            "--height",
        ),
        (
            vec![
                "render",
                "--pose",
                "0,0,0",
                "--width",
                "8000",
                "--height",
                "8000",
                "--supersample",
                "4",
                "--out",
                "f.png",
            ],
            "supersample",
        ),
        (
            vec!["render", "--trajectory", "missing.csv", "--out", "seq"],
            "missing.csv",
        ),
        (
            vec!["render", "--trajectory", "bad.csv", "--out", "seq"],
            "line 3",
        ),
        (
            vec!["render", "--trajectory", "nohead.csv", "--out", "seq"],
            "x,y,yaw",
        ),
        (vec!["render", "--out", "f.png"], "--pose"),
        (vec!["bench", "--render", "--frames", "10"], "--frames"),
        (vec!["bench", "--render", "--width", "0"], "--width"),
    ];
    for (args, needle) in cases {
        let run = sightline(dir.path(), &args);
        assert_eq!(run.code, Some(2), "{args:?}: {}", run.describe());
        assert!(
            run.stderr.contains(needle),
            "{args:?} should name {needle}: {}",
            run.describe()
        );
        assert!(!run.stderr.contains("panicked"), "{}", run.describe());
        assert_eq!(
            entries(dir.path()),
            ["bad.csv", "nohead.csv"],
            "{args:?} left output"
        );
    }
}

#[test]
fn bench_render_reports_both_rates() {
    let dir = tempdir();
    let run = sightline(
        dir.path(),
        &[
            "bench", "--render", "--width", "64", "--height", "48", "--frames", "100", "--json",
        ],
    );
    assert_eq!(run.code, Some(0), "{}", run.describe());
    let v: serde_json::Value = serde_json::from_str(&run.stdout).unwrap();
    let fps = v["frames_per_second"].as_f64().unwrap();
    let png = v["frames_per_second_png"].as_f64().unwrap();
    assert!(fps > 0.0 && png > 0.0 && png <= fps, "{fps} {png}");
    assert_eq!(v["frames"], 100);
    assert_eq!(
        (v["width"].as_u64(), v["height"].as_u64()),
        (Some(64), Some(48))
    );
}
