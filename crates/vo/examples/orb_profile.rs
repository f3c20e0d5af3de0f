//! Times (or, under `valgrind --tool=callgrind`, profiles) ORB extraction and localisation on
//! rendered 800 x 600 frames of the reference loop, on one thread.
//!
//! ```sh
//! cargo run --release -p sightline-vo --example orb_profile -- 20
//! ```

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

/// Thread CPU time (s) from `/proc/thread-self/schedstat` (Linux), else 0.
fn cpu() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(0.0, |ns| ns * 1e-9)
}

use sightline_vo::{Database, OrbExtractor, OrbSettings, PosedFrame, VoSettings};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let reps: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(10);
    let set = common::ReferenceSet::render();
    let ex = OrbExtractor::new(OrbSettings::default())?;
    let (t, c0) = (Instant::now(), cpu());
    let mut n = 0;
    for i in 0..reps {
        let q = &set.queries[i % set.queries.len()].0;
        n += ex.extract(&q.gray)?.len();
    }
    let orb_ms = t.elapsed().as_secs_f64() * 1e3 / reps as f64;
    let orb_cpu = (cpu() - c0) * 1e3 / reps as f64;
    let frames: Vec<PosedFrame<'_>> = set
        .database
        .iter()
        .map(|f| PosedFrame {
            image: &f.gray,
            depth: &f.depth,
            pose: f.pose,
        })
        .collect();
    let t = Instant::now();
    let db = Database::build(&frames, set.intrinsics, VoSettings::default())?;
    let build_ms = t.elapsed().as_secs_f64() * 1e3;
    let (t, c0) = (Instant::now(), cpu());
    let mut ok = 0;
    for i in 0..reps {
        let q = &set.queries[i % set.queries.len()].0;
        ok += db.localise(&q.gray, i as u64).is_ok() as usize;
    }
    let q_ms = t.elapsed().as_secs_f64() * 1e3 / reps as f64;
    let q_cpu = (cpu() - c0) * 1e3 / reps as f64;
    println!(
        "orb {orb_ms:.1} ms/frame wall, {orb_cpu:.1} ms CPU ({} features), database of {} frames {build_ms:.0} ms, query {q_ms:.1} ms wall, {q_cpu:.1} ms CPU ({ok}/{reps} localised)",
        n / reps,
        frames.len()
    );
    Ok(())
}
