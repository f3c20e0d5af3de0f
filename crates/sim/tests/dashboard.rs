//! The dashboard pipeline with the oracle map, end to end on a tiny configuration.

use sightline_sim::dashboard::{DashboardConfig, DashboardScenario, OracleMap};
use sightline_sim::{run_stages, ControllerKind, SimError};

/// A tiny run: 32 x 24 frames, short trajectories, few rollouts, a short FIR horizon.
fn tiny() -> DashboardConfig {
    let mut c = DashboardConfig::default();
    c.camera.width = 32;
    c.camera.height = 24;
    c.training.trajectories = 2;
    c.training.holdout_trajectories = 1;
    c.training.steps = 210;
    c.error_model.radius = Some(0.3);
    c.error_model.grid_points_per_axis = 3;
    c.error_model.test_points = 30;
    c.synthesis.horizon = 40;
    c.rollouts.count = 4;
    c.rollouts.steps = 50;
    c.output.contact_sheet_frames = 2;
    c.output.contact_sheet_frame_width = 64;
    c
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

fn strip_times(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.retain(|k, _| !(k == "seconds" || k == "synthesis_seconds" || k == "times"));
            m.values_mut().for_each(strip_times);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(strip_times),
        _ => {}
    }
}

/// One and two threads give identical traces and statistics; the oracle's error model is what
/// its construction implies (`R0 <= A`, `S_hat <= S`), and the robust design is certified with
/// no rollout above its `gamma`.
#[test]
fn oracle_pipeline_is_thread_count_independent_and_consistent() {
    let cfg = tiny();
    let run = |threads: usize| {
        pool(threads).install(|| {
            let sc = DashboardScenario::<OracleMap>::new(&cfg).unwrap();
            run_stages(&sc, false).unwrap()
        })
    };
    let a = run(1);
    let b = run(2);
    for ((ka, ta), (kb, tb)) in a.runs.iter().zip(&b.runs) {
        assert_eq!(ka, kb);
        assert_eq!(ta, tb, "traces of {ka:?} differ");
    }
    let mut sa = serde_json::to_value(&a.controllers).unwrap();
    let mut sb = serde_json::to_value(&b.controllers).unwrap();
    strip_times(&mut sa);
    strip_times(&mut sb);
    assert_eq!(sa, sb);
    assert_eq!(a.trained.training_errors, b.trained.training_errors);

    let m = a.error_model.model;
    let o = &cfg.map.oracle;
    assert!(
        m.r0 > 0.0 && m.r0 <= o.amplitude,
        "R0 {} vs A {}",
        m.r0,
        o.amplitude
    );
    assert!(
        m.slope > 0.0 && m.slope <= o.slope * (1.0 + 1e-9),
        "S_hat {} vs S {}",
        m.slope,
        o.slope
    );
    // Rendered frames: every training state has an error, the map never fails.
    assert_eq!(a.trained.training_states.len(), 2 * 211);
    assert!(a.trained.failures.is_empty());
    let robust = a
        .controllers
        .iter()
        .find(|c| c.kind == ControllerKind::RobustL1)
        .unwrap();
    let check = robust
        .certificate_check
        .expect("the robust L1 design is certified in this regime");
    assert!(check.rollouts_checked > 0);
    assert_eq!(a.certificate_violations, 0);
    // The perception error the loop saw is the oracle's error: at most A.
    for (_, traces) in &a.runs {
        for t in traces {
            assert!(t.worst_perception() <= o.amplitude * (1.0 + 1e-12));
            assert_eq!(t.perception_failures, 0);
        }
    }
}

#[test]
fn bad_values_name_the_field() {
    type Edit = Box<dyn Fn(&mut DashboardConfig)>;
    let cases: Vec<(&str, Edit)> = vec![
        (
            "camera.view_band",
            Box::new(|c| c.camera.view_band = f64::NAN),
        ),
        ("map.oracle.slope", Box::new(|c| c.map.oracle.slope = -1.0)),
        (
            "map.oracle.components",
            Box::new(|c| c.map.oracle.components = 0),
        ),
        ("rollouts.count", Box::new(|c| c.rollouts.count = 0)),
        ("reference.period", Box::new(|c| c.reference.period = 1)),
        (
            "data.recorded",
            Box::new(|c| c.data.recorded = Some("/nonexistent/frames".into())),
        ),
    ];
    for (field, f) in cases {
        let mut c = DashboardConfig::default();
        f(&mut c);
        match c.validate() {
            Err(SimError::InvalidConfig { field: got, .. }) => assert_eq!(got, field),
            other => panic!("{field}: expected InvalidConfig, got {other:?}"),
        }
    }
    // The scene crate names its own fields.
    let mut c = DashboardConfig::default();
    c.camera.width = 0;
    let msg = c.validate().unwrap_err().to_string();
    assert!(msg.contains("width"), "{msg}");
}
