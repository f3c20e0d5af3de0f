//! `reproduce dashboard --map vo` end to end on a tiny configuration (240 x 180 frames, a
//! 60-frame database, a few profile frames and short rollouts): the run finishes, its files are
//! written, and every count agrees with the others.

use sightline_sim::dashboard::{reproduce_with, DashboardConfig, MapKind, VoMap};
use sightline_sim::{ControllerKind, RunOptions};

fn tiny() -> DashboardConfig {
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
    c
}

#[test]
fn vo_pipeline_runs_end_to_end_with_consistent_counts() {
    let cfg = tiny();
    cfg.validate().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("vo");
    let opts = RunOptions::default();
    let s = reproduce_with::<VoMap>(&cfg, &out, &opts).unwrap();
    let d: sightline_sim::dashboard::VoSummary =
        serde_json::from_value(s.data.details.clone()).unwrap();

    // Stage 1: every database and profile frame is either localised or counted as a failure.
    let failed: usize = s.data.failures.values().sum();
    let profile_failed: usize = d.profile_failures.values().sum();
    assert_eq!(d.database_frames, 60);
    assert_eq!(d.profile_frames, 60);
    assert_eq!(s.data.training_samples, d.training_localised);
    assert_eq!(
        failed,
        (d.database_frames - d.training_localised) + (d.profile_frames - s.data.holdout_samples)
    );
    assert_eq!(profile_failed, d.profile_frames - s.data.holdout_samples);
    let bin_frames: usize = d.bins.iter().map(|b| b.frames).sum();
    let bin_fails: usize = d.bins.iter().map(|b| b.failures).sum();
    assert_eq!(bin_frames, d.profile_frames);
    assert_eq!(bin_fails, profile_failed);
    // The database's own frames localise (they are in it) to within a few centimetres.
    assert!(d.training_localised >= 55, "{}", d.training_localised);
    assert!(
        s.data.train_max_abs * cfg.plant.metres_per_unit < 0.1,
        "{}",
        s.data.train_max_abs
    );
    // 4 m from the database the map must fail on some frames: a failure distance is found.
    assert!(profile_failed > 0);
    assert!(d.failure_distance_m.is_some() || d.first_failure_distance_m.is_some());

    // The far test points that failed are counted, not fatal.
    let em = &s.error_model;
    assert!(em.test_point_failures <= cfg.error_model.test_points);

    // Stage 4: per controller, the failures of the traces add up to the summary's.
    let csv = std::fs::read_to_string(out.join("vo_profile.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + d.profile_frames);
    assert_eq!(s.controllers.len(), 4);
    let mut violations = 0;
    for c in &s.controllers {
        // Every design that produced a controller is rolled out (the robust programs may be
        // infeasible for this map: then there is nothing to roll out).
        let designed = s
            .designs
            .iter()
            .any(|d| d.kind == c.kind && d.status.has_solution());
        assert_eq!(c.rollouts, if designed { 2 } else { 0 }, "{:?}", c.kind);
        if matches!(
            c.kind,
            ControllerKind::NominalL1 | ControllerKind::NominalLqg
        ) {
            assert_eq!(c.rollouts, 2, "{:?}", c.kind);
        }
        let by_reason: usize = c.failure_reasons.values().sum();
        assert_eq!(by_reason, c.perception_failures, "{:?}", c.kind);
        if let Some(ch) = c.certificate_check {
            violations += ch.violations();
        }
    }
    assert_eq!(violations, s.certificate_violations);
    for f in [
        "summary.json",
        "vo_error_profile.png",
        "error_profile.png",
        "vo_map.json",
        "manifest.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }

    // The map read back from `vo_map.json` places a frame rendered at a database pose where the
    // renderer put it (metres -> state units), within the run's own largest training error.
    let m = VoMap::load_json(&out.join("vo_map.json")).unwrap();
    assert_eq!(m.database().frames().len(), 60);
    let (w, h) = (m.camera().width, m.camera().height);
    assert_eq!((w, h), (240, 180));
    let scene =
        sightline_scene::Scene::generate(cfg.scene_seed, &cfg.scene).expect("the default town");
    let lp = scene.reference_loop();
    let mpu = cfg.plant.metres_per_unit;
    let (x, y) = (lp.centre[0], lp.centre[1] - lp.radius); // phi = 0: the first database pose
    let frame = sightline_scene::render(&scene, m.camera(), &sightline_scene::Pose::new(x, y, 0.0))
        .expect("renders");
    match m.localise_rgb(w, h, &frame.rgb).unwrap() {
        sightline_sim::Measurement::Estimate(p) => {
            let err = (p[0] - x / mpu).abs().max((p[1] - y / mpu).abs());
            assert!(
                err <= s.data.train_max_abs + 1e-12,
                "{err} > {}",
                s.data.train_max_abs
            );
        }
        f => panic!("the first database pose did not localise: {f:?}"),
    }
    let e = m.localise_rgb(w + 2, h, &vec![0; 3 * (w as usize + 2) * h as usize]);
    assert!(e.unwrap_err().to_string().contains("image"));
}

#[test]
fn vo_rejects_frames_too_small_for_its_pyramid() {
    let mut c = DashboardConfig::for_map(MapKind::Vo);
    c.camera.width = 160;
    c.camera.height = 120;
    let msg = c.validate().unwrap_err().to_string();
    assert!(msg.contains("camera.width"), "{msg}");
    let mut c = DashboardConfig::for_map(MapKind::Vo);
    c.map.vo.database_frames = 1;
    let msg = c.validate().unwrap_err().to_string();
    assert!(msg.contains("map.vo.database_frames"), "{msg}");
    let mut c = DashboardConfig::for_map(MapKind::Vo);
    c.map.vo.second_opinion_m = Some(-1.0);
    let msg = c.validate().unwrap_err().to_string();
    assert!(msg.contains("map.vo.second_opinion_m"), "{msg}");
    let mut c = DashboardConfig::for_map(MapKind::Vo);
    c.error_model.r0_floor = Some(f64::NAN);
    let msg = c.validate().unwrap_err().to_string();
    assert!(msg.contains("error_model.r0_floor"), "{msg}");
}

/// With `r0_floor` the model's `R0` is at least the floor (the training errors are exact) and its
/// slope is the norm excess over it, recomputed here from `vo_profile.csv` (every profile
/// frame's error against its distance to the nearest database pose: with one `R0` for all
/// balls the nearest training point gives the largest ratio); the second-opinion check runs.
#[test]
fn vo_floor_and_second_opinion_give_the_norm_excess_slope() {
    let mut cfg = tiny();
    let m = cfg.plant.metres_per_unit;
    let floor = 0.01 / m;
    cfg.error_model.r0_floor = Some(floor);
    cfg.map.vo.second_opinion_m = Some(1.0);
    cfg.validate().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("vo");
    let s = reproduce_with::<VoMap>(&cfg, &out, &RunOptions::default()).unwrap();
    let model = &s.error_model.model;
    assert!(model.r0 >= floor, "{} < {floor}", model.r0);
    let csv = std::fs::read_to_string(out.join("vo_profile.csv")).unwrap();
    let r_m = model.radius * m;
    let mut slope = 0.0f64;
    for line in csv.lines().skip(1) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let (d, e) = (v[0], v[1]);
        if e.is_finite() && d > 0.0 && d <= r_m {
            slope = slope.max((e - model.r0 * m).max(0.0) / d);
        }
    }
    assert!(
        (model.slope - slope).abs() <= 1e-9 * slope.max(1.0),
        "model {} recomputed {slope}",
        model.slope
    );
}
