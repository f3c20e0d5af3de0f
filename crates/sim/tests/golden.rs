//! Golden results: the README's headline figures, pinned.
//!
//! The reference values are the README's and `crates/sim/RESULTS.md`'s published numbers (the
//! default run of `sightline reproduce synthetic` and the authors' setting), typed in here, not
//! recomputed by the code under test. The published numbers are rounded to the digits printed
//! (3-4 significant digits), so each tolerance is half a unit of the last printed digit: a
//! change that moves a figure in a printed digit fails, and must update this file and the
//! README together. Between runs the results are deterministic (explicit seeds, thread-count
//! independent), so nothing else moves them.

use sightline_sim::{ControllerKind, RunOptions, SyntheticConfig};

/// `|value - published| <= half a unit of the published value's last digit` (`unit`).
fn pinned(name: &str, value: f64, published: f64, unit: f64) {
    assert!(
        (value - published).abs() <= 0.5 * unit * (1.0 + 1e-9),
        "{name} = {value}, published {published} (to +-{})",
        0.5 * unit
    );
}

fn quiet() -> RunOptions {
    RunOptions {
        force: false,
        progress: false,
        command_line: vec!["golden".into()],
    }
}

/// The default run (README "Default run", RESULTS.md section 1): `R0 = 1.6e-5`, the radius rule
/// picks `r = 0.3` with `S_hat = 0.1441`, both robust designs certified at `gamma = 0.0432`
/// (`||Phi_xe|| = 1.0317` / `1.0310`), nominal L1 not certified (margin -0.098), nominal LQG not
/// certified (no proven infinite-horizon norm), no certified bound violated, every controller
/// within 0.093 of the training data, 0 of 1,565 profile points above `R0 + S d`.
#[test]
fn synthetic_default_headline_figures() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let s = sightline_sim::reproduce_synthetic(&SyntheticConfig::default(), &out, &quiet())
        .expect("the default run completes");
    let m = &s.error_model.model;
    pinned("R0", m.r0, 1.6e-5, 1e-6);
    pinned("S", m.slope, 0.1441, 1e-4);
    assert_eq!(m.radius, 0.3, "radius rule");
    assert_eq!(s.error_model.training_points, 1004);
    assert_eq!(s.error_model.profile_points_above_bound, 0);
    assert_eq!(s.error_model.profile_points_within_radius, 1565);
    assert_eq!(s.certificate_violations, 0);
    let by = |k: ControllerKind| s.controllers.iter().find(|c| c.kind == k).unwrap();
    let d = |k: ControllerKind| s.designs.iter().find(|c| c.kind == k).unwrap();
    for (k, xe) in [
        (ControllerKind::RobustL1, 1.0317),
        (ControllerKind::RobustLqg, 1.0310),
    ] {
        let c = by(k);
        assert!(c.certified, "{k:?} certified");
        pinned(
            &format!("{k:?} gamma"),
            c.certified_gamma.unwrap(),
            0.0432,
            1e-4,
        );
        pinned(&format!("{k:?} ||Phi_xe||"), c.phi_xe_l1.unwrap(), xe, 1e-4);
        assert!(c.max_distance.unwrap() <= 0.0935);
    }
    pinned(
        "robust L1 median worst tracking",
        by(ControllerKind::RobustL1).worst_tracking_median.unwrap(),
        0.1135,
        1e-4,
    );
    let nl1 = by(ControllerKind::NominalL1);
    assert!(!nl1.certified);
    pinned(
        "nominal L1 margin",
        d(ControllerKind::NominalL1)
            .certificate
            .as_ref()
            .unwrap()
            .margin,
        -0.098,
        1e-3,
    );
    pinned(
        "nominal L1 median worst tracking",
        nl1.worst_tracking_median.unwrap(),
        0.1302,
        1e-4,
    );
    assert!(nl1.max_distance.unwrap() <= 0.0935);
    let nlqg = by(ControllerKind::NominalLqg);
    assert!(!nlqg.certified);
    assert!(d(ControllerKind::NominalLqg).certificate.is_none());
    pinned(
        "nominal LQG median worst tracking",
        nlqg.worst_tracking_median.unwrap(),
        0.3924,
        1e-4,
    );
    // Largest ||e|| / gamma over the certified controllers' rollouts: 0.015 (README).
    for k in [ControllerKind::RobustL1, ControllerKind::RobustLqg] {
        let c = by(k);
        let ratio = c.max_perception_error.unwrap() / c.certified_gamma.unwrap();
        assert!(ratio <= 0.0155, "{k:?}: ||e||/gamma = {ratio}");
    }
}

/// The authors' setting (README "The authors' setting", `examples/reproduce/authors-v1.toml`):
/// both nominal controllers leave the frame in 100 % of the rollouts; the fixed-bound robust
/// designs stay in view, with median worst tracking 0.38-0.51; none of the four is certified
/// under the data-derived model (`S_hat = 4.6` at `r = 0.3`).
#[test]
fn authors_setting_leave_shares() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/reproduce/authors-v1.toml"
    );
    let cfg = SyntheticConfig::from_toml_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let s = sightline_sim::reproduce_synthetic(&cfg, &dir.path().join("out"), &quiet())
        .expect("the authors' setting completes");
    pinned("S_hat", s.error_model.model.slope, 4.6, 0.1);
    assert_eq!(s.error_model.model.radius, 0.3);
    for c in &s.controllers {
        assert!(!c.certified, "{:?} certified", c.kind);
    }
    let by = |k: ControllerKind| s.controllers.iter().find(|c| c.kind == k).unwrap();
    for k in [ControllerKind::NominalL1, ControllerKind::NominalLqg] {
        assert_eq!(by(k).left_view_share, Some(1.0), "{k:?} leaves the frame");
    }
    // crates/sim/RESULTS.md, the authors' setting: worst tracking median 0.556 (robust L1,
    // fixed bound 1.43) and 0.560 (robust LQG, fixed bound 2.64), printed to three digits.
    for (k, published) in [
        (ControllerKind::RobustL1, 0.556),
        (ControllerKind::RobustLqg, 0.560),
    ] {
        pinned(
            &format!("{k:?} worst tracking median"),
            by(k).worst_tracking_median.unwrap(),
            published,
            0.001,
        );
    }
}

/// The dashboard's oracle map at its defaults (README "The estimated error model checked
/// against its own profile points"): **3 of 1,002** hold-out and test points within `r` exceed
/// `R0 + S_hat d`, with `S_hat = 0.060` at `r = 0.75` below the construction's `S = 0.1` and
/// `R0 = 0.0040 <= A = 0.005`. The error model does not depend on the rollouts, so one short
/// rollout per controller keeps the run short; everything before the rollouts is the default.
#[test]
fn dashboard_oracle_default_profile_check() {
    use sightline_sim::dashboard::{reproduce_with, DashboardConfig, MapKind, OracleMap};
    let mut cfg = DashboardConfig::for_map(MapKind::Oracle);
    cfg.rollouts.count = 1;
    cfg.output.contact_sheet_frames = 0;
    let dir = tempfile::tempdir().unwrap();
    let s = reproduce_with::<OracleMap>(&cfg, &dir.path().join("out"), &quiet())
        .expect("the oracle run completes");
    let em = &s.error_model;
    assert_eq!(em.model.radius, 0.75, "radius rule");
    pinned("oracle R0", em.model.r0, 0.0040, 1e-4);
    pinned("oracle S_hat", em.model.slope, 0.060, 1e-3);
    assert!(em.model.r0 <= cfg.map.oracle.amplitude);
    assert!(em.model.slope <= cfg.map.oracle.slope);
    assert_eq!(em.profile_points_within_radius, 1002);
    assert_eq!(em.profile_points_above_bound, 3);
}
