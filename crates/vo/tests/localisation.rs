//! Localisation on rendered frames of the built-in town: a database of 200 posed frames along
//! the reference loop (the paper's "one trajectory of 200 points"), queries rendered off the
//! loop. Candidates come from the query image alone (`Database::localise` takes nothing else).
//! 400 x 300 keeps the test at a few seconds; the experiment's numbers are in `results.json`.

mod common;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sightline_scene::{render, CameraSpec, Pose as VehiclePose, Scene, SceneSettings};
use sightline_vo::{Database, GrayImage, Intrinsics, PosedFrame, VoSettings};

#[test]
fn error_is_small_near_the_database_and_grows_away_from_it() {
    let (w, h) = (400u32, 300u32);
    let scene = Scene::generate(common::SCENE_SEED, &SceneSettings::default()).unwrap();
    let spec = CameraSpec::carla_dashboard(w, h);
    let lp = scene.reference_loop();
    let poses = lp.poses(200);
    let frames: Vec<_> = poses
        .iter()
        .map(|p| render(&scene, &spec, p).unwrap())
        .collect();
    let grays: Vec<GrayImage> = frames
        .iter()
        .map(|f| GrayImage::from_rgb(w as usize, h as usize, &f.rgb).unwrap())
        .collect();
    let posed: Vec<PosedFrame<'_>> = frames
        .iter()
        .zip(&grays)
        .zip(&poses)
        .map(|((f, g), p)| PosedFrame {
            image: g,
            depth: &f.depth,
            pose: common::camera_pose(&spec, p),
        })
        .collect();
    let k = Intrinsics {
        fx: spec.fx,
        fy: spec.fy,
        cx: spec.cx,
        cy: spec.cy,
    };
    let db = Database::build(&posed, k, VoSettings::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    // (lateral offset band in metres) -> errors of the vehicle position (inf-norm, metres).
    let mut run = |lo: f64, hi: f64, n: usize| -> (Vec<f64>, usize) {
        let mut errs = Vec::new();
        let mut fails = 0;
        for i in 0..n {
            let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let lat: f64 = rng.random_range(lo..hi) * if rng.random::<bool>() { 1.0 } else { -1.0 };
            let dyaw: f64 = rng.random_range(-2.0f64..2.0).to_radians();
            let b = lp.pose_at_phase(phi);
            let (s, c) = b.yaw.sin_cos();
            let q = VehiclePose::new(b.x + lat * s, b.y - lat * c, b.yaw + dyaw);
            let f = render(&scene, &spec, &q).unwrap();
            let g = GrayImage::from_rgb(w as usize, h as usize, &f.rgb).unwrap();
            match db.localise(&g, i as u64) {
                Ok(l) => {
                    let cc = l.pose.camera_center();
                    let m = l.pose.rotation.matrix();
                    let yaw = m[(2, 1)].atan2(m[(2, 0)]);
                    let x = cc.x - spec.mount.forward * yaw.cos();
                    let y = cc.y - spec.mount.forward * yaw.sin();
                    errs.push((x - q.x).abs().max((y - q.y).abs()));
                }
                Err(e) => {
                    assert!(e.is_localisation_failure(), "{e}");
                    fails += 1;
                }
            }
        }
        errs.sort_by(f64::total_cmp);
        (errs, fails)
    };
    let (near, near_fail) = run(0.0, 0.5, 30);
    let (far, far_fail) = run(2.0, 3.0, 30);
    let med = |v: &[f64]| v[v.len() / 2];
    eprintln!(
        "within 0.5 m lateral: median {:.4} m, {near_fail} failures; 2-3 m: median {:.4} m, {far_fail} failures",
        med(&near),
        med(&far)
    );
    assert!(near_fail <= 1, "{near_fail} failures near the database");
    assert!(
        med(&near) < 0.05,
        "median error {} m near the database",
        med(&near)
    );
    // Farther from the database: fewer localisations, larger errors.
    assert!(far_fail >= near_fail);
    assert!(med(&far) > med(&near), "{} vs {}", med(&far), med(&near));
}
