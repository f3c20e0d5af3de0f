//! Visual-odometry error profile on rendered frames, without the control loop: a database of
//! 200 frames along the reference loop, queries at random phases with lateral offsets up to 4 m
//! and heading offsets up to +-4.6 degrees, error (inf-norm of the vehicle position, metres)
//! binned by the distance to the nearest database pose.
//!
//! ```sh
//! cargo run --release -p sightline-sim --example vo_profile -- 800 600 150
//! ```

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use sightline_scene::{render, CameraSpec, Pose, Scene, SceneSettings};
use sightline_sim::vo::{camera_pose, image_seed, vehicle_pose};
use sightline_vo::{Database, GrayImage, Intrinsics, PosedFrame, VoSettings};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    let w: u32 = a.get(1).map_or(Ok(800), |s| s.parse())?;
    let h: u32 = a.get(2).map_or(Ok(600), |s| s.parse())?;
    let nq: usize = a.get(3).map_or(Ok(150), |s| s.parse())?;
    let scene = Scene::generate(0, &SceneSettings::default())?;
    let spec = CameraSpec::carla_dashboard(w, h);
    let lp = scene.reference_loop();
    let poses = lp.poses(200);
    let t = Instant::now();
    let frames: Vec<_> = poses
        .par_iter()
        .map(|p| render(&scene, &spec, p))
        .collect::<Result<_, _>>()?;
    let t_render = t.elapsed().as_secs_f64();
    let grays: Vec<GrayImage> = frames
        .iter()
        .map(|f| GrayImage::from_rgb(w as usize, h as usize, &f.rgb))
        .collect::<Result<_, _>>()?;
    let posed: Vec<PosedFrame<'_>> = frames
        .iter()
        .zip(&grays)
        .zip(&poses)
        .map(|((f, g), p)| PosedFrame {
            image: g,
            depth: &f.depth,
            pose: camera_pose(&spec, p),
        })
        .collect();
    let k = Intrinsics {
        fx: spec.fx,
        fy: spec.fy,
        cx: spec.cx,
        cy: spec.cy,
    };
    let t = Instant::now();
    let db = Database::build(&posed, k, VoSettings::default())?;
    println!(
        "{w}x{h}: database of 200 frames: render {t_render:.1} s, build {:.1} s ({} threads)",
        t.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    );
    let mut rng = ChaCha8Rng::seed_from_u64(12345);
    let queries: Vec<Pose> = (0..nq)
        .map(|_| {
            let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let lat: f64 = rng.random_range(-4.0..4.0);
            let dyaw: f64 = rng.random_range(-0.08..0.08);
            let b = lp.pose_at_phase(phi);
            let (s, c) = b.yaw.sin_cos();
            Pose::new(b.x + lat * s, b.y - lat * c, b.yaw + dyaw)
        })
        .collect();
    let rows: Vec<(f64, Option<f64>)> = queries
        .par_iter()
        .map(|q| {
            let f = render(&scene, &spec, q).expect("render");
            let g = GrayImage::from_rgb(w as usize, h as usize, &f.rgb).expect("rgb");
            let dist = poses
                .iter()
                .map(|p| (p.x - q.x).abs().max((p.y - q.y).abs()))
                .fold(f64::INFINITY, f64::min);
            let e = db.localise(&g, image_seed(&g)).ok().map(|l| {
                let v = vehicle_pose(&spec, &l.pose);
                (v.x - q.x).abs().max((v.y - q.y).abs())
            });
            (dist, e)
        })
        .collect();
    println!("| distance to nearest database pose (m) | queries | failures | median error (m) | max error (m) |");
    println!("|---|---|---|---|---|");
    for (lo, hi) in [
        (0.0, 0.5),
        (0.5, 1.0),
        (1.0, 1.5),
        (1.5, 2.0),
        (2.0, 2.5),
        (2.5, 3.0),
        (3.0, 4.0),
    ] {
        let sel: Vec<_> = rows.iter().filter(|r| r.0 >= lo && r.0 < hi).collect();
        let mut e: Vec<f64> = sel.iter().filter_map(|r| r.1).collect();
        e.sort_by(f64::total_cmp);
        let fails = sel.len() - e.len();
        let med = e.get(e.len() / 2).map_or("-".into(), |v| format!("{v:.4}"));
        let mx = e.last().map_or("-".into(), |v| format!("{v:.3}"));
        println!("| {lo} - {hi} | {} | {fails} | {med} | {mx} |", sel.len());
    }
    Ok(())
}
