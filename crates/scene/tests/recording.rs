//! Frame folders: a folder written here (as CARLA would record it) loads with poses converted
//! into Sightline's frame; every malformed folder is a typed error and nothing is returned.

use std::fs;
use std::path::Path;

use sightline_scene::recording::{
    frame_file_name, poses_csv, Intrinsics, INTRINSICS_FILE, POSES_FILE, POSES_HEADER,
};
use sightline_scene::{render, CameraSpec, Pose, Recording, Scene, SceneError, SceneSettings};

fn write_folder(dir: &Path, cam: &CameraSpec, poses: &[(u64, Pose)]) -> Vec<Vec<u8>> {
    let scene = Scene::generate(3, &SceneSettings::default()).unwrap();
    fs::write(dir.join(POSES_FILE), poses_csv(cam, poses)).unwrap();
    let intr = serde_json::to_string_pretty(&Intrinsics::of(cam)).unwrap();
    fs::write(dir.join(INTRINSICS_FILE), intr).unwrap();
    poses
        .iter()
        .map(|(n, p)| {
            let f = render(&scene, cam, p).unwrap();
            fs::write(dir.join(frame_file_name(*n)), f.encode_png().unwrap()).unwrap();
            f.rgb
        })
        .collect()
}

#[test]
fn a_written_folder_loads_back_with_the_same_poses_and_pixels() {
    let dir = tempfile::tempdir().unwrap();
    let cam = CameraSpec::carla_dashboard(80, 60);
    let poses = [
        (0, Pose::new(0.0, 0.0, 0.0)),
        (1, Pose::new(1.5, -0.25, 0.1)),
        (7, Pose::new(-3.0, 2.0, -std::f64::consts::FRAC_PI_2)),
    ];
    let pixels = write_folder(dir.path(), &cam, &poses);
    let rec = Recording::open(dir.path()).unwrap();
    assert_eq!(rec.len(), 3);
    assert_eq!(*rec.camera(), cam);
    for (i, (n, p)) in poses.iter().enumerate() {
        let r = rec.poses()[i];
        assert_eq!(r.frame, *n);
        assert!((r.pose.x - p.x).abs() < 1e-9 && (r.pose.y - p.y).abs() < 1e-9);
        assert!((r.pose.yaw - p.yaw).abs() < 1e-12);
        assert!((r.z - 1.7).abs() < 1e-12);
        let f = rec.load(i).unwrap();
        assert_eq!(f.rgb, pixels[i]);
        assert!(f.depth.is_empty());
    }
}

#[test]
fn carla_left_handed_transforms_convert_by_mirroring_y() {
    // Hand-written CARLA rows: a camera at CARLA (10, 4, 1.7) with yaw 90 degrees faces CARLA's
    // +y, which is Sightline's -y (south); the vehicle origin is 1.6 m behind the camera.
    let dir = tempfile::tempdir().unwrap();
    let cam = CameraSpec::carla_dashboard(16, 12);
    fs::write(
        dir.path().join(POSES_FILE),
        format!("{POSES_HEADER}\n5,10,4,1.7,0,0,90\n6,0,0,1.7,0.5,-1,-30\n"),
    )
    .unwrap();
    // Intrinsics as CARLA's attributes: only the field of view.
    fs::write(
        dir.path().join(INTRINSICS_FILE),
        r#"{"width": 16, "height": 12, "fov": 90}"#,
    )
    .unwrap();
    let blank = sightline_scene::Frame::new(&cam);
    for n in [5, 6] {
        fs::write(
            dir.path().join(frame_file_name(n)),
            blank.encode_png().unwrap(),
        )
        .unwrap();
    }
    let rec = Recording::open(dir.path()).unwrap();
    assert!((rec.camera().fx - 8.0).abs() < 1e-12);
    let p = rec.poses()[0].pose;
    assert!(
        (p.x - 10.0).abs() < 1e-12 && (p.y - (-4.0 + 1.6)).abs() < 1e-12,
        "{p:?}"
    );
    assert!((p.yaw + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    let q = rec.poses()[1];
    // CARLA yaw -30 (counter-clockwise from above) is Sightline +30 degrees.
    assert!((q.pose.yaw - 30f64.to_radians()).abs() < 1e-12);
    assert!((q.pose.x + 1.6 * 30f64.to_radians().cos()).abs() < 1e-12);
    assert_eq!((q.roll, q.pitch), (0.5, -1.0));
}

fn expect_error(dir: &Path, check: impl Fn(&SceneError) -> bool) {
    match Recording::open(dir) {
        Ok(_) => panic!("a malformed folder was accepted"),
        Err(e) => assert!(check(&e), "unexpected error: {e}"),
    }
}

#[test]
fn malformed_folders_are_typed_errors() {
    let cam = CameraSpec::carla_dashboard(40, 30);
    let poses = [(0, Pose::new(0.0, 0.0, 0.0)), (1, Pose::new(1.0, 0.0, 0.0))];
    let fresh = || {
        let d = tempfile::tempdir().unwrap();
        write_folder(d.path(), &cam, &poses);
        d
    };
    let csv = |d: &Path, body: &str| fs::write(d.join(POSES_FILE), body).unwrap();

    // Malformed poses: NaN, text, too few values, a missing column, duplicate frames, no rows.
    for (body, line, word) in [
        (
            format!("{POSES_HEADER}\n0,0,0,1.7,0,0,0\n1,NaN,0,1.7,0,0,0\n"),
            3,
            "x",
        ),
        (format!("{POSES_HEADER}\n0,0,0,1.7,0,0,north\n"), 2, "yaw"),
        (format!("{POSES_HEADER}\n0,0,0,1.7,0,0\n"), 2, "values"),
        (
            "frame,x,y,z,roll,yaw\n0,0,0,1.7,0,0\n".to_string(),
            1,
            "pitch",
        ),
        (
            format!("{POSES_HEADER}\n0,0,0,1.7,0,0,0\n0,1,0,1.7,0,0,0\n"),
            3,
            "twice",
        ),
        (format!("{POSES_HEADER}\n-1,0,0,1.7,0,0,0\n"), 2, "frame"),
    ] {
        let d = fresh();
        csv(d.path(), &body);
        expect_error(d.path(), |e| match e {
            SceneError::MalformedPose {
                line: l, message, ..
            } => *l == line && message.contains(word),
            _ => false,
        });
    }
    let d = fresh();
    csv(d.path(), &format!("{POSES_HEADER}\n"));
    expect_error(d.path(), |e| matches!(e, SceneError::EmptyRecording { .. }));

    // A missing frame.
    let d = fresh();
    fs::remove_file(d.path().join(frame_file_name(1))).unwrap();
    expect_error(d.path(), |e| {
        matches!(e, SceneError::MissingFrame { frame: 1, .. })
    });

    // An image of the wrong size.
    let d = fresh();
    let small = sightline_scene::Frame::new(&CameraSpec::carla_dashboard(20, 30));
    fs::write(
        d.path().join(frame_file_name(0)),
        small.encode_png().unwrap(),
    )
    .unwrap();
    expect_error(d.path(), |e| {
        matches!(
            e,
            SceneError::WrongImageSize {
                width: 40,
                height: 30,
                found_width: 20,
                found_height: 30,
                ..
            }
        )
    });

    // Not a PNG.
    let d = fresh();
    fs::write(d.path().join(frame_file_name(1)), b"not an image").unwrap();
    expect_error(d.path(), |e| matches!(e, SceneError::Image { .. }));

    // Intrinsics: missing, unparsable, incomplete, invalid.
    let d = fresh();
    fs::remove_file(d.path().join(INTRINSICS_FILE)).unwrap();
    expect_error(d.path(), |e| matches!(e, SceneError::Io { .. }));
    for body in [
        "{",
        r#"{"width": 40, "height": 30}"#,
        r#"{"width": 40, "height": 30, "fx": 20}"#,
        r#"{"width": 0, "height": 30, "fov": 90}"#,
        r#"{"width": 40, "height": 30, "fov": 200}"#,
        r#"{"width": 40, "height": 30, "fov": 90, "lens": 1}"#,
    ] {
        let d = fresh();
        fs::write(d.path().join(INTRINSICS_FILE), body).unwrap();
        expect_error(d.path(), |e| matches!(e, SceneError::Intrinsics { .. }));
    }
}
