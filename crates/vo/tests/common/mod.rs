//! Rendered frames shared by the scene-based tests and the OpenCV export (the same frames, so
//! the committed OpenCV fixture describes exactly what the tests localise).
#![allow(dead_code)]

use nalgebra::{Matrix3, Rotation3, Vector3};
use sightline_scene::{render, CameraSpec, Pose as VehiclePose, Scene, SceneSettings};
use sightline_vo::{GrayImage, Intrinsics, Pose};

/// Seed of the procedural town.
pub const SCENE_SEED: u64 = 0;

/// One rendered frame.
pub struct Rendered {
    /// Vehicle pose.
    pub vehicle: VehiclePose,
    /// Camera pose (world to camera, OpenCV axes).
    pub pose: Pose,
    /// Grayscale image.
    pub gray: GrayImage,
    /// Depth along the optical axis.
    pub depth: Vec<f32>,
}

/// World-to-camera pose of the dashboard camera at vehicle pose `p` (camera x = vehicle right,
/// y = down, z = heading).
pub fn camera_pose(spec: &CameraSpec, p: &VehiclePose) -> Pose {
    let c = spec.centre(p);
    let (s, co) = p.yaw.sin_cos();
    let rot =
        Rotation3::from_matrix_unchecked(Matrix3::new(s, -co, 0.0, 0.0, 0.0, -1.0, co, s, 0.0));
    let t = -(rot * Vector3::new(c[0], c[1], c[2]));
    Pose {
        rotation: rot,
        translation: t,
    }
}

pub fn pose_json(name: &str, p: &Pose) -> serde_json::Value {
    let m = p.rotation.matrix();
    let rows: Vec<Vec<f64>> = (0..3)
        .map(|i| (0..3).map(|j| m[(i, j)]).collect())
        .collect();
    let c = p.camera_center();
    serde_json::json!({
        "name": name,
        "rotation": rows,
        "translation": [p.translation.x, p.translation.y, p.translation.z],
        "camera_centre": [c.x, c.y, c.z],
    })
}

/// The cross-check set: 6 database frames 1.26 m apart on the reference loop (200 per lap), and
/// 12 queries near them: lateral offsets of 0.25, 0.5, 1 and 2 m and heading offsets of
/// +-2 degrees, each tied to the database frame it is closest to.
pub struct ReferenceSet {
    pub width: usize,
    pub height: usize,
    pub intrinsics: Intrinsics,
    pub database: Vec<Rendered>,
    pub queries: Vec<(Rendered, usize)>,
}

impl ReferenceSet {
    pub fn render() -> Self {
        let scene = Scene::generate(SCENE_SEED, &SceneSettings::default()).expect("scene");
        let spec = CameraSpec::carla_dashboard(800, 600);
        let lp = scene.reference_loop();
        let all = lp.poses(200);
        let pick = [0usize, 30, 60, 100, 140, 170];
        let shot = |v: VehiclePose| {
            let f = render(&scene, &spec, &v).expect("render");
            Rendered {
                vehicle: v,
                pose: camera_pose(&spec, &v),
                gray: GrayImage::from_rgb(800, 600, &f.rgb).expect("rgb"),
                depth: f.depth,
            }
        };
        let database: Vec<Rendered> = pick.iter().map(|&i| shot(all[i])).collect();
        let offsets = [(0.25, 0.0), (0.5, 0.035), (1.0, -0.035), (2.0, 0.0)];
        let mut queries = Vec::new();
        for (j, &i) in pick.iter().enumerate().take(3) {
            for &(lat, dyaw) in &offsets {
                let b = all[i];
                let (s, c) = b.yaw.sin_cos();
                let v = VehiclePose::new(b.x + lat * s, b.y - lat * c, b.yaw + dyaw);
                queries.push((shot(v), j));
            }
        }
        Self {
            width: 800,
            height: 600,
            intrinsics: Intrinsics {
                fx: spec.fx,
                fy: spec.fy,
                cx: spec.cx,
                cy: spec.cy,
            },
            database,
            queries,
        }
    }
}
