//! Renders one frame: `cargo run --release -p sightline-scene --example frame -- X Y YAW_DEG OUT.png [W H SS]`.
use sightline_scene::{render, CameraSpec, Pose, Scene, SceneSettings};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    let num = |i: usize, d: f64| a.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let pose = Pose::new(num(1, 0.0), num(2, 0.0), num(3, 0.0).to_radians());
    let out = a.get(4).cloned().unwrap_or_else(|| "frame.png".into());
    let cam = CameraSpec::carla_dashboard(num(5, 800.0) as u32, num(6, 600.0) as u32)
        .with_supersample(num(7, 1.0) as u32);
    let scene = Scene::generate(0, &SceneSettings::default())?;
    let t = std::time::Instant::now();
    let frame = render(&scene, &cam, &pose)?;
    eprintln!(
        "{} objects, rendered in {:?}",
        scene.object_count(),
        t.elapsed()
    );
    std::fs::write(out, frame.encode_png()?)?;
    let lp = scene.reference_loop();
    let mut f = frame.clone();
    let n = num(8, 0.0) as usize;
    let t = std::time::Instant::now();
    for k in 0..n {
        sightline_scene::render_into(&scene, &cam, &lp.pose_at_arclength(k as f64), &mut f)?;
    }
    if n > 0 {
        eprintln!("{:.1} frames/s", n as f64 / t.elapsed().as_secs_f64());
    }
    Ok(())
}

#[allow(dead_code)]
fn unused() {}
