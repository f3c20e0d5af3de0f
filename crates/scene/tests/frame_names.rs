//! Recorded frame folders with CARLA's naming (`%06d.png` by frame number, set by
//! `frame_pattern` in `intrinsics.json`) and JPEG frames; bad patterns are typed errors.

use std::fs;
use std::path::Path;

use sightline_scene::recording::{poses_csv, FramePattern, INTRINSICS_FILE, POSES_FILE};
use sightline_scene::{render, CameraSpec, Pose, Recording, Scene, SceneError, SceneSettings};

fn intrinsics(cam: &CameraSpec, pattern: &str) -> String {
    format!(
        r#"{{"width": {}, "height": {}, "fov": 90, "frame_pattern": "{pattern}"}}"#,
        cam.width, cam.height
    )
}

fn jpeg(rgb: &[u8], w: u32, h: u32) -> Vec<u8> {
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 95)
        .encode(rgb, w, h, image::ColorType::Rgb8)
        .unwrap();
    out
}

#[test]
fn patterns_name_frames_as_printf_does() {
    let p = FramePattern::parse("%06d.png").unwrap();
    assert_eq!(p.name(42), "000042.png");
    assert_eq!(p.name(1234567), "1234567.png");
    assert_eq!(FramePattern::default().name(3), "frame_00003.png");
    assert_eq!(
        FramePattern::parse("img_%d.jpg").unwrap().name(7),
        "img_7.jpg"
    );
    assert_eq!(
        FramePattern::parse("100%%_%03d.png").unwrap().name(5),
        "100%_005.png"
    );
    assert_eq!(
        FramePattern::parse("%06d.png").unwrap().as_str(),
        "%06d.png"
    );
    for bad in [
        "frame.png",
        "%d_%d.png",
        "%5d.png",
        "%s.png",
        "dir/%06d.png",
        "%",
    ] {
        assert!(FramePattern::parse(bad).is_err(), "{bad} was accepted");
    }
}

#[test]
fn carla_names_and_jpeg_frames_load() {
    let dir = tempfile::tempdir().unwrap();
    let cam = CameraSpec::carla_dashboard(64, 48);
    let scene = Scene::generate(1, &SceneSettings::default()).unwrap();
    let poses = [
        (1041, Pose::new(0.0, 0.0, 0.0)),
        (1042, Pose::new(0.8, 0.02, 0.05)),
    ];
    fs::write(dir.path().join(POSES_FILE), poses_csv(&cam, &poses)).unwrap();
    fs::write(
        dir.path().join(INTRINSICS_FILE),
        intrinsics(&cam, "%06d.png"),
    )
    .unwrap();
    let mut want = Vec::new();
    for (i, (n, p)) in poses.iter().enumerate() {
        let f = render(&scene, &cam, p).unwrap();
        let path = dir.path().join(format!("{n:06}.png"));
        if i == 0 {
            fs::write(&path, f.encode_png().unwrap()).unwrap();
        } else {
            // A JPEG under a .png name: the contents decide, as CARLA users rename freely.
            fs::write(&path, jpeg(&f.rgb, cam.width, cam.height)).unwrap();
        }
        want.push(f.rgb);
    }
    let rec = Recording::open(dir.path()).unwrap();
    assert_eq!(rec.frame_pattern().as_str(), "%06d.png");
    assert_eq!(rec.poses()[1].frame, 1042);
    let png = rec.load(0).unwrap();
    assert_eq!(png.rgb, want[0]);
    let jpg = rec.load(1).unwrap();
    assert_eq!((jpg.width, jpg.height), (64, 48));
    // Lossy, but close: mean absolute difference of a few levels at quality 95.
    let mad: f64 = jpg
        .rgb
        .iter()
        .zip(&want[1])
        .map(|(a, b)| (f64::from(*a) - f64::from(*b)).abs())
        .sum::<f64>()
        / want[1].len() as f64;
    assert!(mad < 8.0, "mean absolute difference {mad}");
}

fn open_err(dir: &Path) -> SceneError {
    match Recording::open(dir) {
        Ok(_) => panic!("accepted"),
        Err(e) => e,
    }
}

#[test]
fn bad_patterns_missing_and_foreign_frames_are_typed_errors() {
    let dir = tempfile::tempdir().unwrap();
    let cam = CameraSpec::carla_dashboard(16, 12);
    fs::write(
        dir.path().join(POSES_FILE),
        poses_csv(&cam, &[(7, Pose::new(0.0, 0.0, 0.0))]),
    )
    .unwrap();
    fs::write(dir.path().join(INTRINSICS_FILE), intrinsics(&cam, "%s.png")).unwrap();
    let e = open_err(dir.path());
    assert!(matches!(e, SceneError::Intrinsics { .. }), "{e}");
    assert!(e.to_string().contains("frame_pattern"), "{e}");
    // A valid pattern whose file is absent: MissingFrame names the CARLA-style name.
    fs::write(
        dir.path().join(INTRINSICS_FILE),
        intrinsics(&cam, "%06d.jpg"),
    )
    .unwrap();
    let e = open_err(dir.path());
    assert!(
        matches!(&e, SceneError::MissingFrame { frame: 7, path } if path.ends_with("000007.jpg")),
        "{e}"
    );
    // Neither PNG nor JPEG.
    fs::write(dir.path().join("000007.jpg"), b"GIF89a not really").unwrap();
    let e = open_err(dir.path());
    assert!(matches!(e, SceneError::Image { .. }), "{e}");
}
