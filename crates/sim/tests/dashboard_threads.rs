//! The VO and CNN dashboard pipelines give the same output files on one thread and on two:
//! every CSV, image and figure byte for byte, every JSON file equal once its time fields
//! (`seconds`, `*_seconds`, `times`, timestamps) are removed. The manifest is compared the same
//! way except for the hashes of the JSON files that carry times (`summary.json` ...), which
//! differ by construction.

use sightline_sim::dashboard::{
    reproduce_with, CnnMap, DashboardConfig, DashboardMap, MapKind, VoMap,
};
use sightline_sim::RunOptions;
use std::collections::BTreeMap;
use std::path::Path;

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

fn is_time_key(k: &str) -> bool {
    k == "times"
        || k == "seconds"
        || k.ends_with("_seconds")
        || k.ends_with("_per_second")
        || k == "started"
        || k == "finished"
        || k == "created"
        || k == "timestamp"
        || k == "command_line"
}

fn strip_times(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.retain(|k, _| !is_time_key(k));
            m.values_mut().for_each(strip_times);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(strip_times),
        _ => {}
    }
}

/// Every file under `dir` (relative path -> bytes).
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().display().to_string();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

fn compare_runs<M: DashboardMap>(cfg: &DashboardConfig) {
    let tmp = tempfile::tempdir().unwrap();
    let run = |threads: usize| {
        let out = tmp.path().join(format!("t{threads}"));
        pool(threads).install(|| {
            reproduce_with::<M>(cfg, &out, &RunOptions::default()).expect("tiny run completes")
        });
        files(&out)
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "different files"
    );
    let mut compared = 0;
    for (name, x) in &a {
        let y = &b[name];
        if name.ends_with(".json") {
            let mut jx: serde_json::Value = serde_json::from_slice(x).unwrap();
            let mut jy: serde_json::Value = serde_json::from_slice(y).unwrap();
            strip_times(&mut jx);
            strip_times(&mut jy);
            if name == "manifest.json" {
                // File hashes: equal for every file without time fields.
                for j in [&mut jx, &mut jy] {
                    if let Some(files) = j.get_mut("files").and_then(|f| f.as_object_mut()) {
                        files.retain(|f, _| !f.ends_with(".json") && !f.ends_with(".md"));
                    }
                }
            }
            assert_eq!(jx, jy, "{name} differs between 1 and 2 threads");
        } else if name.ends_with(".md") {
            // Markdown summaries print the run's wall times: compare without those lines.
            let strip = |t: &[u8]| -> Vec<String> {
                String::from_utf8_lossy(t)
                    .lines()
                    .filter(|l| {
                        !(l.contains(" s ")
                            || l.contains(" s)")
                            || l.contains("seconds")
                            || l.ends_with(" s"))
                    })
                    .map(str::to_string)
                    .collect()
            };
            assert_eq!(strip(x), strip(y), "{name} differs between 1 and 2 threads");
        } else {
            assert!(
                x == y,
                "{name} differs between 1 and 2 threads (byte for byte)"
            );
        }
        compared += 1;
    }
    assert!(compared >= 5, "only {compared} files: {:?}", a.keys());
}

#[test]
fn vo_dashboard_output_is_thread_count_independent() {
    let mut c = DashboardConfig::for_map(MapKind::Vo);
    c.camera.width = 240;
    c.camera.height = 180;
    c.map.vo.database_frames = 60;
    c.map.vo.profile_frames_per_pose = 1;
    c.map.vo.profile_radius = 4.0;
    c.map.vo.localisation.orb.n_features = 1000;
    c.error_model.radius = Some(0.75 / c.plant.metres_per_unit);
    c.error_model.test_points = 12;
    c.synthesis.horizon = 40;
    c.rollouts.count = 2;
    c.rollouts.steps = 30;
    c.output.contact_sheet_frames = 0;
    c.validate().unwrap();
    compare_runs::<VoMap>(&c);
}

#[test]
fn cnn_dashboard_output_is_thread_count_independent() {
    let mut c = DashboardConfig::for_map(MapKind::Cnn);
    c.map.cnn.camera.width = 24;
    c.map.cnn.camera.height = 18;
    c.map.cnn.data.frames = 200;
    c.map.cnn.validation_frames = 50;
    c.map.cnn.holdout_frames = 50;
    c.map.cnn.features.filters = 8;
    c.map.cnn.features.dictionary_patches = 5000;
    c.error_model.radius = Some(0.75);
    c.error_model.max_slope_points = Some(50);
    c.error_model.test_points = 20;
    c.synthesis.horizon = 40;
    c.rollouts.count = 2;
    c.rollouts.steps = 30;
    c.output.contact_sheet_frames = 0;
    c.validate().unwrap();
    compare_runs::<CnnMap>(&c);
}
