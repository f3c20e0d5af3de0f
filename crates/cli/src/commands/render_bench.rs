//! `sightline bench render`: the dashboard camera renderer's frame rate.

use std::time::Instant;

use serde::Serialize;
use sightline_front::render::{camera, scene_error};
use sightline_scene::{render_into, Frame, Scene, SceneSettings};

use crate::CliError;

/// Result of `sightline bench --render`.
#[derive(Debug, Clone, Serialize)]
pub struct RenderBench {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Frames timed (along the reference loop, evenly spaced).
    pub frames: usize,
    /// Objects in the scene.
    pub objects: usize,
    /// Rayon threads.
    pub threads: usize,
    /// `1 / median(render time)`: rendering only, no encoding.
    pub frames_per_second: f64,
    /// `1 / median(render + PNG encoding time)`.
    pub frames_per_second_png: f64,
    /// Median render time (milliseconds).
    pub median_render_ms: f64,
    /// Median PNG encoding time (milliseconds).
    pub median_png_ms: f64,
    /// Process CPU time (user + system, all threads) per timed frame, rendering and encoding
    /// (milliseconds; from `/proc/self/stat`, 10 ms ticks summed over all frames), if available.
    /// `threads / cpu` is what the rate would be on an otherwise idle machine.
    pub cpu_ms_per_frame: Option<f64>,
    /// One-minute load average when the run ended (`/proc/loadavg`), if available.
    pub load_average_1min: Option<f64>,
    /// Peak resident memory of the process (MB), if available.
    pub peak_rss_mb: Option<f64>,
}

/// User + system CPU seconds of this process so far (`/proc/self/stat`, fields 14 and 15).
pub(crate) fn cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = s.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Times `frames` frames along the default scene's reference loop (after 5 warm-up frames).
pub fn bench(
    width: u32,
    height: u32,
    frames: usize,
    objects: Option<usize>,
) -> Result<RenderBench, CliError> {
    if frames < 100 {
        return Err(CliError::invalid(
            "--frames",
            format!("{frames}: at least 100 frames are timed"),
        ));
    }
    let cam = camera(width, height, 1)?;
    let mut scene = Scene::generate(0, &SceneSettings::default()).map_err(scene_error)?;
    if let Some(n) = objects {
        scene = scene.with_object_limit(n);
    }
    let lp = scene.reference_loop();
    let mut frame = Frame::new(&cam);
    for k in 0..5 {
        render_into(&scene, &cam, &lp.pose_at_arclength(k as f64), &mut frame)
            .map_err(scene_error)?;
    }
    let mut t_render = Vec::with_capacity(frames);
    let mut t_total = Vec::with_capacity(frames);
    let mut t_png = Vec::with_capacity(frames);
    let mut bytes = 0usize;
    let cpu0 = cpu_seconds();
    for k in 0..frames {
        let pose = lp.pose_at_arclength(lp.length() * k as f64 / frames as f64);
        let t0 = Instant::now();
        render_into(&scene, &cam, &pose, &mut frame).map_err(scene_error)?;
        let t1 = Instant::now();
        let png = frame.encode_png().map_err(scene_error)?;
        let t2 = Instant::now();
        bytes += png.len();
        t_render.push((t1 - t0).as_secs_f64());
        t_png.push((t2 - t1).as_secs_f64());
        t_total.push((t2 - t0).as_secs_f64());
    }
    std::hint::black_box(bytes);
    let cpu = match (cpu0, cpu_seconds()) {
        (Some(a), Some(b)) => Some(1e3 * (b - a) / frames as f64),
        _ => None,
    };
    let r = median(&mut t_render);
    let p = median(&mut t_png);
    let t = median(&mut t_total);
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()));
    Ok(RenderBench {
        width,
        height,
        frames,
        objects: scene.object_count(),
        threads: rayon::current_num_threads(),
        frames_per_second: 1.0 / r,
        frames_per_second_png: 1.0 / t,
        median_render_ms: 1e3 * r,
        median_png_ms: 1e3 * p,
        cpu_ms_per_frame: cpu,
        load_average_1min: load,
        peak_rss_mb: crate::commands::bench::peak_rss_kb().map(|kb| kb as f64 / 1024.0),
    })
}

/// `sightline bench --render`: prints the result (JSON with `--json`), optionally with the
/// scaling sweeps.
pub fn bench_command(
    width: u32,
    height: u32,
    frames: usize,
    scaling: bool,
    json: bool,
) -> Result<i32, CliError> {
    let main = bench(width, height, frames, None)?;
    if !scaling {
        if json {
            println!("{}", serde_json::to_string_pretty(&main).expect("json"));
        } else {
            println!(
                "render {}x{}: {:.1} frames/s (render only), {:.1} frames/s with PNG encoding; median {:.2} ms render + {:.2} ms PNG; {} ms CPU per frame; {} frames, {} objects, {} threads, load average {}, peak memory {} MB",
                main.width,
                main.height,
                main.frames_per_second,
                main.frames_per_second_png,
                main.median_render_ms,
                main.median_png_ms,
                main.cpu_ms_per_frame.map_or("n/a".into(), |c| format!("{c:.1}")),
                main.frames,
                main.objects,
                main.threads,
                main.load_average_1min.map_or("n/a".into(), |l| format!("{l:.2}")),
                main.peak_rss_mb.map_or("n/a".into(), |m| format!("{m:.0}")),
            );
        }
        return Ok(crate::exit::OK);
    }
    let mut rows = vec![main];
    for (w, h) in [(200, 150), (400, 300), (1600, 1200)] {
        rows.push(bench(w, h, frames, None)?);
    }
    let all = rows[0].objects;
    for n in [0, all / 4, all / 2] {
        rows.push(bench(width, height, frames, Some(n))?);
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&rows).expect("json"));
    } else {
        println!(
            "| size | objects | frames/s (render) | ms/frame | ns/pixel | frames/s (with PNG) |"
        );
        println!("|---|---|---|---|---|---|");
        for r in &rows {
            println!(
                "| {}x{} | {} | {:.1} | {:.2} | {:.1} | {:.1} |",
                r.width,
                r.height,
                r.objects,
                r.frames_per_second,
                r.median_render_ms,
                1e6 * r.median_render_ms / (r.width as f64 * r.height as f64),
                r.frames_per_second_png
            );
        }
        println!(
            "{} threads, load average {}",
            rows[0].threads,
            rows.last()
                .and_then(|r| r.load_average_1min)
                .map_or("n/a".into(), |l| format!("{l:.2}"))
        );
    }
    Ok(crate::exit::OK)
}
