//! The settings added for the authors' setting: the presets parse, round-trip and validate, and
//! every new field's bad value is refused with the field named.

use sightline_sim::config::{InputScale, Intercept, TrackingNorm};
use sightline_sim::{SimError, SyntheticConfig};

fn preset(name: &str) -> SyntheticConfig {
    let path = format!(
        "{}/../../examples/reproduce/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap();
    SyntheticConfig::from_toml_str(&text).unwrap()
}

fn expect_invalid(cfg: &SyntheticConfig, field: &str) {
    match cfg.validate() {
        Err(SimError::InvalidConfig { field: f, .. }) => assert_eq!(f, field),
        other => panic!("expected an invalid `{field}`, got {other:?}"),
    }
}

#[test]
fn presets_parse_and_round_trip() {
    for name in [
        "authors-v1.toml",
        "authors-v1-paper-sizes.toml",
        "synthetic-default.toml",
        "synthetic-fast-circle.toml",
    ] {
        let c = preset(name);
        let text = toml::to_string(&c).unwrap();
        assert_eq!(SyntheticConfig::from_toml_str(&text).unwrap(), c, "{name}");
    }
    let a = preset("authors-v1.toml");
    assert_eq!(a.training.input_scaling, InputScale::Dt);
    assert_eq!(a.training.intercept, Intercept::Dropped);
    assert_eq!(a.rollouts.tracking_norm, TrackingNorm::Euclidean);
    // sigma_fraction 0.06 of the field [-0.5, 0.5].
    assert!((a.camera.effective_sigma() - 0.06).abs() < 1e-15);
    // Three loops in 199 steps: angle 6 pi at step 199.
    let r = a.reference.at(199);
    assert!((r[0] - 0.3).abs() < 1e-12 && r[1].abs() < 1e-12);
    let fb = a.synthesis.fixed_bound.as_ref().unwrap();
    // 1 / (wc + Ld + wc) and 1 / (wc + sqrt(2) (Ld + wc)) of the authors' notebook, rounded to
    // two decimals as the issue states them (1.4286 -> 1.43, 2.6357 -> 2.64).
    assert!((fb.l1_bound - 1.0 / 0.7).abs() < 5e-3);
    assert!((fb.lqg_bound - 1.0 / (0.04 + 2f64.sqrt() * 0.24)).abs() < 1e-2);
    // The default preset is the default.
    assert_eq!(preset("synthetic-default.toml"), SyntheticConfig::default());
}

#[test]
fn new_fields_are_validated_with_their_names() {
    let base = preset("authors-v1.toml");
    let mut c = base.clone();
    c.camera.sigma_fraction = Some(0.0);
    expect_invalid(&c, "camera.sigma_fraction");
    let mut c = base.clone();
    c.reference.period_steps = Some(-3.0);
    expect_invalid(&c, "reference.period_steps");
    let mut c = base.clone();
    c.training.state_noise_std = f64::NAN;
    expect_invalid(&c, "training.state_noise_std");
    let mut c = base.clone();
    c.training.lqr_q_velocity = Some(-1.0);
    expect_invalid(&c, "training.lqr_q_velocity");
    let mut c = base.clone();
    c.training.initial_state = Some([0.0, f64::INFINITY, 0.0, 0.0]);
    expect_invalid(&c, "training.initial_state entry");
    let mut c = base.clone();
    c.rollouts.initial_state_clip = None;
    expect_invalid(&c, "rollouts.initial_state_clip");
    let mut c = base.clone();
    c.rollouts.initial_position_perturbation = 0.02;
    expect_invalid(&c, "rollouts.initial_position_perturbation");
    let mut c = base.clone();
    c.synthesis.fixed_bound.as_mut().unwrap().l1_bound = 0.0;
    expect_invalid(&c, "synthesis.fixed_bound.l1_bound");
    let mut c = base.clone();
    c.synthesis.fixed_bound.as_mut().unwrap().q_diag = [0.0, 1.0, 0.0, 1.0];
    expect_invalid(&c, "synthesis.fixed_bound.q_diag");
    assert!(matches!(
        SyntheticConfig::from_toml_str("[camera]\nnormalization = \"zscore\"\n"),
        Err(SimError::ConfigParse { .. })
    ));
    assert!(matches!(
        SyntheticConfig::from_toml_str("[synthesis.fixed_bound]\nl1 = 2.0\n"),
        Err(SimError::ConfigParse { .. })
    ));
}
