//! `sightline bench render`: the dashboard camera renderer's frame rate
//! ([`sightline_front::bench::render`]), printed as text, a Markdown table or JSON.

pub use sightline_front::bench::{cpu_seconds, render as bench, RenderBench};

use crate::CliError;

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
