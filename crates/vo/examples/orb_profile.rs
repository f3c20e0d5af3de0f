//! Times (or, under `valgrind --tool=callgrind`, profiles) ORB extraction and localisation on
//! rendered 800 x 600 frames of the reference loop, on one thread.
//!
//! ```sh
//! cargo run --release -p sightline-vo --example orb_profile -- 20
//! ```
//!
//! With `--digest` (`orb_profile 4 --digest`) it also prints a digest (FNV-1a) of every feature of the 18 frames at 800 x 600 and of
//! their 400 x 300 and 320 x 240 resamplings, and of the localised poses: an optimisation of
//! the extractor or the matcher that leaves the digest unchanged changes no result.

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

use sightline_vo::{Database, Features, OrbExtractor, OrbSettings, PosedFrame, VoSettings};

/// FNV-1a over bytes.
fn fnv(h: u64, bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(h, |h, &b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}

fn digest_features(h: u64, f: &Features) -> u64 {
    let mut h = h;
    for (k, d) in f.keypoints.iter().zip(&f.descriptors) {
        for v in [k.x, k.y, k.angle, k.response] {
            h = fnv(h, &v.to_bits().to_le_bytes());
        }
        h = fnv(h, &[k.octave]);
        for w in d.0 {
            h = fnv(h, &w.to_le_bytes());
        }
    }
    fnv(h, &(f.len() as u64).to_le_bytes())
}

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
    if std::env::args().nth(2).as_deref() != Some("--digest") {
        return Ok(());
    }
    // Digest of the features at three resolutions and of the localised poses.
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let grays = set
        .database
        .iter()
        .map(|f| &f.gray)
        .chain(set.queries.iter().map(|q| &q.0.gray));
    for g in grays {
        h = digest_features(h, &ex.extract(g)?);
        for (w, hh) in [(400, 300), (320, 240)] {
            h = digest_features(h, &ex.extract(&g.resize_bilinear(w, hh))?);
        }
    }
    let mut hp = 0xcbf2_9ce4_8422_2325u64;
    for (i, q) in set.queries.iter().enumerate() {
        if let Ok(l) = db.localise(&q.0.gray, i as u64) {
            hp = fnv(hp, &(l.frame as u64).to_le_bytes());
            hp = fnv(hp, &(l.inliers as u64).to_le_bytes());
            for v in l.pose.translation.iter() {
                hp = fnv(hp, &v.to_bits().to_le_bytes());
            }
        }
    }
    println!("digest: features {h:016x}, poses {hp:016x}");
    Ok(())
}
