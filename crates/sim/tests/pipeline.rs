//! End-to-end tests of the synthetic loop on small configurations.

use sightline_sim::summary::certificate_check;
use sightline_sim::{
    reproduce_synthetic, run_experiment, ControllerKind, RunOptions, SimError, SyntheticConfig,
};

/// A small configuration in a regime where the robust program is feasible (wide blob, slow
/// reference, fixed radius): fast enough for CI (short horizon, few rollouts).
fn small() -> SyntheticConfig {
    let mut c = SyntheticConfig::default();
    c.camera.width = 32;
    c.camera.height = 32;
    c.camera.sigma = 0.4;
    c.reference.period = 400;
    c.training.trajectories = 2;
    c.training.validation_trajectories = 1;
    c.training.holdout_trajectories = 1;
    c.training.steps = 500;
    c.error_model.radius = Some(0.3);
    c.error_model.grid_points_per_axis = 8;
    c.error_model.test_points = 100;
    c.synthesis.horizon = 60;
    c.rollouts.count = 16;
    c.rollouts.steps = 120;
    c
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

/// Removes wall-clock fields so two runs can be compared.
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

#[test]
fn identical_results_for_one_and_two_threads() {
    let cfg = small();
    let a = pool(1).install(|| run_experiment(&cfg, false)).unwrap();
    let b = pool(2).install(|| run_experiment(&cfg, false)).unwrap();
    // Seeds per rollout and fixed-order reductions: bit-identical traces (exact comparison
    // is structural here, the same operations run in the same order on every thread count).
    assert_eq!(a.runs.len(), b.runs.len());
    for ((ka, ta), (kb, tb)) in a.runs.iter().zip(&b.runs) {
        assert_eq!(ka, kb);
        assert_eq!(ta, tb, "traces of {ka:?} differ");
    }
    let mut sa = serde_json::to_value(&a.summary).unwrap();
    let mut sb = serde_json::to_value(&b.summary).unwrap();
    strip_times(&mut sa);
    strip_times(&mut sb);
    assert_eq!(sa, sb);
    // Rollouts of one controller differ from each other (the seeds are really per rollout).
    let t = &a.runs[0].1;
    assert!(t.len() >= 2 && t[0].tracking != t[1].tracking);
}

#[test]
fn certificate_holds_on_the_rollouts_of_certified_controllers() {
    let cfg = small();
    let exp = run_experiment(&cfg, false).unwrap();
    let s = &exp.summary;
    // The test only means something if the robust design is certified in this regime.
    let robust = s
        .controllers
        .iter()
        .find(|c| c.kind == ControllerKind::RobustL1)
        .unwrap();
    assert!(
        robust.certified,
        "robust L1 not certified: {:?}",
        s.designs[0]
    );
    for (row, (kind, traces)) in s.controllers.iter().zip(&exp.runs) {
        assert_eq!(row.kind, *kind);
        let Some(gamma) = row.certified_gamma else {
            continue;
        };
        let design = s.designs.iter().find(|d| d.kind == *kind).unwrap();
        let radius_bound = design.certificate.as_ref().unwrap().radius_bound.unwrap();
        // Independent recomputation from the raw traces (not through the summary code):
        // Theorem 4.1 says ||e_k|| <= gamma and dist(C x_k) <= radius_bound at every step.
        // Slack 1e-9 relative: the loop's own rounding.
        for t in traces {
            for k in 0..t.perception.len() {
                assert!(
                    t.perception[k] <= gamma * (1.0 + 1e-9),
                    "{kind:?} rollout {} step {k}: error {} > gamma {gamma}",
                    t.index,
                    t.perception[k]
                );
                assert!(t.distance[k] <= radius_bound * (1.0 + 1e-9));
                assert!(
                    t.in_safe_set[k],
                    "{kind:?} rollout {} step {k} left X_gamma",
                    t.index
                );
            }
        }
        let check = row.certificate_check.unwrap();
        assert_eq!(check.violations(), 0);
        assert_eq!(
            check.rollouts_checked + check.assumption_violations,
            traces.len()
        );
        assert!(check.rollouts_checked > 0);
    }
    assert_eq!(s.certificate_violations, 0);

    // The check does count a violation: the same traces with one error inflated past gamma.
    let design = &s.designs[0];
    let gamma = design.certified_gamma().unwrap();
    let mut bad = exp.runs[0].1.clone();
    bad[3].perception[10] = 2.0 * gamma;
    let c = certificate_check(design, &exp.error_model.task, &bad).unwrap();
    assert_eq!(c.gamma_violations, 1);
}

fn expect_invalid(cfg: &SyntheticConfig, field: &str) {
    match cfg.validate() {
        Err(SimError::InvalidConfig { field: f, .. }) => assert_eq!(f, field),
        other => panic!("expected an invalid `{field}`, got {other:?}"),
    }
}

#[test]
fn config_validation_names_the_field() {
    assert!(SyntheticConfig::default().validate().is_ok());
    let mut c = SyntheticConfig::default();
    c.rollouts.count = 0;
    expect_invalid(&c, "rollouts.count");
    let mut c = SyntheticConfig::default();
    c.camera.sigma = -0.1;
    expect_invalid(&c, "camera.sigma");
    let mut c = SyntheticConfig::default();
    c.camera.width = 0;
    expect_invalid(&c, "camera.width");
    let mut c = SyntheticConfig::default();
    c.reference.radius = 1.95; // + perturbation 0.1 leaves [-2, 2]
    expect_invalid(&c, "reference (x extent)");
    let mut c = SyntheticConfig::default();
    c.reference.center = [0.0, 1.0];
    expect_invalid(&c, "reference (y extent)");
    let mut c = SyntheticConfig::default();
    c.error_model.radius = Some(0.0);
    expect_invalid(&c, "error_model.radius");
    let mut c = SyntheticConfig::default();
    c.training.lambdas = vec![];
    expect_invalid(&c, "training.lambdas");
    let mut c = SyntheticConfig::default();
    c.rollouts.reference_noise = f64::NAN;
    expect_invalid(&c, "rollouts.reference_noise");
    let mut c = SyntheticConfig::default();
    c.synthesis.horizon = 1;
    expect_invalid(&c, "synthesis.horizon");
}

#[test]
fn toml_defaults_unknown_keys_and_bad_values() {
    let c = SyntheticConfig::from_toml_str("seed = 3\n[rollouts]\ncount = 7\n").unwrap();
    assert_eq!(c.seed, 3);
    assert_eq!(c.rollouts.count, 7);
    assert_eq!(c.camera, SyntheticConfig::default().camera);
    assert!(matches!(
        SyntheticConfig::from_toml_str("[rollouts]\ncont = 7\n"),
        Err(SimError::ConfigParse { .. })
    ));
    assert!(matches!(
        SyntheticConfig::from_toml_str("[camera]\nwidth = -4\n"),
        Err(SimError::ConfigParse { .. })
    ));
    assert!(matches!(
        SyntheticConfig::from_toml_str("[rollouts]\ncount = 0\n"),
        Err(SimError::InvalidConfig {
            field: "rollouts.count",
            ..
        })
    ));
    // Round trip: the serialised default parses back to itself.
    let text = toml::to_string(&SyntheticConfig::default()).unwrap();
    assert_eq!(
        SyntheticConfig::from_toml_str(&text).unwrap(),
        SyntheticConfig::default()
    );
}

#[test]
fn reproduce_writes_the_report_and_refuses_to_overwrite() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut cfg = small();
    cfg.rollouts.count = 4;
    cfg.rollouts.steps = 40;
    let opts = RunOptions {
        force: false,
        progress: false,
        command_line: vec!["test".into()],
    };
    let s = reproduce_synthetic(&cfg, &out, &opts).unwrap();
    for f in [
        "error_profile.png",
        "error_profile.svg",
        "error_profile_points.csv",
        "error_profile_bins.csv",
        "tracking_error.png",
        "tracking_error.svg",
        "tracking_error.csv",
        "rollouts_robust_l1.csv",
        "summary.md",
        "summary.json",
        "results.json",
        "perception_map.json",
        "training_dataset.npz",
        "manifest.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    assert!(s.files.iter().any(|f| f == "tracking_error.png"));
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["config"]["rollouts"]["count"], 4);
    assert_eq!(manifest["files"].as_array().unwrap().len(), s.files.len());
    // A second run without force is refused before any work; with force it succeeds.
    match reproduce_synthetic(&cfg, &out, &opts) {
        Err(SimError::Report(_)) => {}
        other => panic!("expected a refusal, got {:?}", other.map(|_| ())),
    }
    let forced = RunOptions {
        force: true,
        ..opts
    };
    assert!(reproduce_synthetic(&cfg, &out, &forced).is_ok());
    // An invalid config is refused before the directory is touched.
    let mut bad = cfg.clone();
    bad.rollouts.count = 0;
    let out2 = dir.path().join("never");
    assert!(reproduce_synthetic(&bad, &out2, &forced).is_err());
    assert!(!out2.exists());
}

/// A controller that pushes the state out of the camera's view: the rollout must not fail; the
/// step is flagged, and with `stop_on_left_view` the rollout stops with full-length series.
#[test]
fn leaving_the_field_of_view_is_recorded_not_fatal() {
    use sightline_lti::{Mat, StateSpaceController};
    use sightline_robust::{ErrorDataset, Norm, SafeSet};
    use sightline_sim::controllers::LoopController;
    use sightline_sim::perception::SeparableMap;
    use sightline_sim::rollout::{run_rollout, RolloutSetup};
    use sightline_vision::{BlurryCircleCamera, CameraConfig, LinearMap};

    let camera = BlurryCircleCamera::new(CameraConfig {
        width: 16,
        height: 16,
        ..CameraConfig::default()
    })
    .unwrap();
    // A map that always answers the origin, and a static gain u = 0.5 (y - r) = -0.5 r:
    // the blob accelerates away from the circle and leaves [-2, 2]^2 within 40 steps.
    let map = LinearMap::new(2, 256, vec![0.0; 512], vec![0.0, 0.0]).unwrap();
    let sep = SeparableMap::new(&map, 16, 16).unwrap();
    let ctrl = LoopController::StateSpace(
        StateSpaceController::new(
            Mat::zeros(0, 0),
            Mat::zeros(0, 2),
            Mat::zeros(2, 0),
            Mat::identity(2, 2) * 0.5,
        )
        .unwrap(),
    );
    let data = ErrorDataset::new(&[vec![1.0, 0.0]], &[vec![0.0, 0.0]], Norm::Inf).unwrap();
    let safe = SafeSet::new(data, 0.5, 0.3).unwrap();
    for stop in [false, true] {
        let settings = sightline_sim::config::RolloutSettings {
            count: 1,
            steps: 120,
            stop_on_left_view: stop,
            ..Default::default()
        };
        let pixel_map = sightline_sim::perception::RidgePixelMap {
            linear: map.clone(),
            separable: sep.clone(),
        };
        let circle = sightline_vision::CircleReference::default();
        let setup = RolloutSetup {
            camera: &camera,
            map: &pixel_map,
            safe_set: &safe,
            reference: &circle,
            input_gain: 1.0,
            initial_state: None,
            settings: &settings,
            dt: 0.1,
            seed: 1,
            noise_seed: 2,
        };
        let t = run_rollout(&setup, &ctrl, Some(0.2), 0).unwrap();
        let k = t.left_view_at.expect("the rollout leaves the view");
        assert!(k > 0 && k < 120);
        assert_eq!(t.tracking.len(), 120);
        assert_eq!(t.in_safe_set.len(), 120);
        assert!(t
            .tracking
            .iter()
            .chain(&t.perception)
            .all(|v| v.is_finite()));
        assert_eq!(t.stopped_at, stop.then_some(k));
        assert!(t.left_safe_set());
    }
}

/// Issue 7, item 7: the slope is estimated around every training point the safe set uses.
/// Default: every training position is sampled and is in the safe set. With a cap, the safe set
/// (and so `r_ref`) holds exactly the sampled points, while `R0` still uses all of them. With a
/// Lipschitz constant, the model's slope is Prop. 3.2's bound, recomputed here from its formula
/// with `eps = r/m` and the default `tau = r/2`.
#[test]
fn the_safe_set_uses_exactly_the_points_whose_slope_was_estimated() {
    let mut cfg = small();
    cfg.rollouts.count = 2;
    cfg.rollouts.steps = 10;
    let full = run_experiment(&cfg, false).unwrap();
    let em = &full.error_model;
    let n = full.perception.training_positions().len();
    assert_eq!(em.slope_points.len(), n);
    assert_eq!(em.safe_set.data().len(), n);
    assert_eq!(em.slope.per_point.len(), n);
    assert_eq!(full.summary.error_model.training_points, n);

    cfg.error_model.max_slope_points = Some(25);
    let capped = run_experiment(&cfg, false).unwrap();
    let ec = &capped.error_model;
    assert!(ec.slope_points.len() <= 25 && ec.slope_points.len() >= 20);
    assert_eq!(ec.safe_set.data().len(), ec.slope_points.len());
    let positions = capped.perception.training_positions();
    for (k, &i) in ec.slope_points.iter().enumerate() {
        assert_eq!(ec.safe_set.data().state(k), &positions[i][..]);
    }
    // R0 from all points, r_ref from the subset (a subset is never closer to the reference).
    assert_eq!(ec.model.r0, em.model.r0);
    assert!(ec.task.r_ref >= em.task.r_ref);

    cfg.error_model.max_slope_points = None;
    cfg.error_model.lipschitz = Some(2.0);
    let lip = run_experiment(&cfg, false).unwrap();
    let el = &lip.error_model;
    let r = el.model.radius;
    let eps = r / cfg.error_model.grid_points_per_axis as f64;
    let tau = r / 2.0;
    let expected = el.slope.max * (1.0 + eps / tau) + 2.0 * eps / tau;
    assert!((el.model.slope - expected).abs() <= 1e-12 * expected);
    assert_eq!(
        el.slope.max, em.slope.max,
        "the estimate itself does not change"
    );
    let s = &lip.summary.error_model;
    assert_eq!(s.lipschitz, Some(2.0));
    assert_eq!(s.lipschitz_tau, Some(tau));
    assert_eq!(s.slope_estimated, el.slope.max);
    assert_eq!(s.cover_radius, Some(eps));
}
