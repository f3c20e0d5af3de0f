//! `SyntheticConfig` validation: every field's bad value is refused before any work starts, with
//! an error that names the field (README: "Bad input ... a typed error naming the offending
//! value and the fix"), and the default passes.

use sightline_sim::{SimError, SyntheticConfig};

/// One bad value: the TOML table, the line, and the field the error must name.
struct Bad {
    table: &'static str,
    line: &'static str,
    field: &'static str,
}

const fn bad(table: &'static str, line: &'static str, field: &'static str) -> Bad {
    Bad { table, line, field }
}

/// Every validated field of the synthetic config, with a value outside its range. Values that
/// would be parse errors (negative integers) are not validation cases; NaN and infinity are
/// written as TOML's `nan` and `inf`.
const CASES: &[Bad] = &[
    bad("camera", "width = 0", "camera.width"),
    bad("camera", "height = 0", "camera.height"),
    bad(
        "camera",
        "width = 5000\nheight = 5000",
        "camera.width * camera.height",
    ),
    bad("camera", "fov_x = [1.0, -1.0]", "camera.fov_x"),
    bad("camera", "fov_y = [0.0, nan]", "camera.fov_y"),
    bad("camera", "sigma = 0.0", "camera.sigma"),
    bad("camera", "sigma = nan", "camera.sigma"),
    bad("camera", "sigma_fraction = -0.5", "camera.sigma_fraction"),
    bad("camera", "intensity = 0.0", "camera.intensity"),
    bad("camera", "pixel_noise_std = -0.1", "camera.pixel_noise_std"),
    bad("camera", "pixel_noise_std = inf", "camera.pixel_noise_std"),
    bad("reference", "center = [nan, 0.0]", "reference.center[0]"),
    bad("reference", "center = [0.0, inf]", "reference.center[1]"),
    bad("reference", "radius = -1.0", "reference.radius"),
    bad("reference", "period = 0", "reference.period"),
    bad("reference", "period_steps = 0.0", "reference.period_steps"),
    bad("training", "dt = 0.0", "training.dt"),
    bad("training", "trajectories = 0", "training.trajectories"),
    bad(
        "training",
        "validation_trajectories = 0",
        "training.validation_trajectories",
    ),
    bad(
        "training",
        "holdout_trajectories = 0",
        "training.holdout_trajectories",
    ),
    bad("training", "steps = 0", "training.steps"),
    bad("training", "perturbation = -0.1", "training.perturbation"),
    bad("training", "lqr_q = 0.0", "training.lqr_q"),
    bad("training", "lqr_r = -1.0", "training.lqr_r"),
    bad(
        "training",
        "lqr_q_velocity = -1.0",
        "training.lqr_q_velocity",
    ),
    bad(
        "training",
        "state_noise_std = nan",
        "training.state_noise_std",
    ),
    bad(
        "training",
        "initial_state = [0.0, nan, 0.0, 0.0]",
        "training.initial_state entry",
    ),
    bad("training", "lambdas = []", "training.lambdas"),
    bad("training", "lambdas = [1.0, 0.0]", "training.lambdas entry"),
    bad(
        "training",
        "trajectories = 100000\nsteps = 100000",
        "training.trajectories * training.steps",
    ),
    bad("error_model", "radius = 0.0", "error_model.radius"),
    bad(
        "error_model",
        "radius_candidates = []",
        "error_model.radius_candidates",
    ),
    bad(
        "error_model",
        "radius_candidates = [0.1, -0.2]",
        "error_model.radius_candidates entry",
    ),
    bad(
        "error_model",
        "grid_points_per_axis = 0",
        "error_model.grid_points_per_axis",
    ),
    bad(
        "error_model",
        "grid_points_per_axis = 1001",
        "error_model.grid_points_per_axis",
    ),
    bad(
        "error_model",
        "max_slope_points = 0",
        "error_model.max_slope_points",
    ),
    bad("error_model", "lipschitz = -1.0", "error_model.lipschitz"),
    bad("error_model", "lipschitz = inf", "error_model.lipschitz"),
    bad(
        "error_model",
        "lipschitz_tau = 0.1",
        "error_model.lipschitz_tau",
    ),
    bad(
        "error_model",
        "lipschitz = 0.1\nlipschitz_tau = 0.0",
        "error_model.lipschitz_tau",
    ),
    bad("error_model", "r0_floor = 0.0", "error_model.r0_floor"),
    bad(
        "error_model",
        "test_points = 10000001",
        "error_model.test_points",
    ),
    bad(
        "error_model",
        "profile_bin_width = 0.0",
        "error_model.profile_bin_width",
    ),
    bad("synthesis", "horizon = 1", "synthesis.horizon"),
    bad("synthesis", "horizon = 2001", "synthesis.horizon"),
    bad(
        "synthesis",
        "nominal_eps_e = 0.0",
        "synthesis.nominal_eps_e",
    ),
    bad(
        "synthesis",
        "velocity_scale = 1e-4",
        "synthesis.velocity_scale",
    ),
    bad(
        "synthesis",
        "velocity_scale = 1e4",
        "synthesis.velocity_scale",
    ),
    bad(
        "synthesis",
        "design_margin = 0.1",
        "synthesis.design_margin",
    ),
    bad(
        "synthesis",
        "design_margin = -0.01",
        "synthesis.design_margin",
    ),
    bad(
        "synthesis",
        "search_log_width = 0.0",
        "synthesis.search_log_width",
    ),
    bad(
        "synthesis",
        "search_flatness = -1.0",
        "synthesis.search_flatness",
    ),
    bad("synthesis", "max_iter = 0", "synthesis.max_iter"),
    bad("rollouts", "count = 0", "rollouts.count"),
    bad("rollouts", "steps = 0", "rollouts.steps"),
    bad(
        "rollouts",
        "count = 100000\nsteps = 1000",
        "rollouts.count * rollouts.steps",
    ),
    bad(
        "rollouts",
        "initial_position_perturbation = -0.1",
        "rollouts.initial_position_perturbation",
    ),
    bad(
        "rollouts",
        "reference_offset = -0.1",
        "rollouts.reference_offset",
    ),
    bad(
        "rollouts",
        "reference_noise = nan",
        "rollouts.reference_noise",
    ),
    bad(
        "rollouts",
        "initial_state_std = -1.0",
        "rollouts.initial_state_std",
    ),
    bad(
        "rollouts",
        "initial_state_std = 0.1\ninitial_position_perturbation = 0.1\ninitial_state_clip = 0.4",
        "rollouts.initial_position_perturbation",
    ),
    bad(
        "rollouts",
        "initial_state_std = 0.1\ninitial_position_perturbation = 0.0",
        "rollouts.initial_state_clip",
    ),
    bad(
        "rollouts",
        "initial_state_clip = 0.0",
        "rollouts.initial_state_clip",
    ),
    bad("reference", "radius = 50.0", "reference (x extent)"),
    bad("reference", "center = [0.0, 50.0]", "reference (y extent)"),
];

#[test]
fn the_default_config_is_valid() {
    let cfg = SyntheticConfig::from_toml_str("").expect("the empty file is the default");
    assert_eq!(cfg, SyntheticConfig::default());
    cfg.validate().unwrap();
}

#[test]
fn every_bad_field_is_refused_naming_the_field() {
    let mut failures = Vec::new();
    for c in CASES {
        let text = format!("[{}]\n{}\n", c.table, c.line);
        match SyntheticConfig::from_toml_str(&text) {
            Err(SimError::InvalidConfig { field, value, fix }) => {
                if field != c.field {
                    failures.push(format!(
                        "{text:?}: error names `{field}` (= {value}: {fix}), expected `{}`",
                        c.field
                    ));
                }
                let msg = SimError::InvalidConfig { field, value, fix }.to_string();
                assert!(msg.contains(c.field), "{msg}");
            }
            Err(e) => failures.push(format!("{text:?}: not a validation error: {e}")),
            Ok(_) => failures.push(format!("{text:?}: accepted")),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The boundary values next to the bad ones are accepted: the checks are not stricter than
/// documented.
#[test]
fn boundary_values_are_accepted() {
    for text in [
        "[camera]\npixel_noise_std = 0.0",
        "[reference]\nradius = 0.0",
        "[training]\nperturbation = 0.0\nstate_noise_std = 0.0",
        "[error_model]\ngrid_points_per_axis = 1000\nmax_slope_points = 1\nlipschitz = 0.0",
        "[error_model]\ntest_points = 10000000",
        "[synthesis]\nhorizon = 2\nvelocity_scale = 1e-3\ndesign_margin = 0.0",
        "[synthesis]\nhorizon = 2000\nvelocity_scale = 1e3\nsearch_flatness = 0.0",
        "[rollouts]\ninitial_state_std = 0.1\ninitial_position_perturbation = 0.0\ninitial_state_clip = 0.4",
    ] {
        if let Err(e) = SyntheticConfig::from_toml_str(text) {
            panic!("{text:?} refused: {e}");
        }
    }
}

/// Unknown keys are errors (a misspelt field must not silently take its default).
#[test]
fn unknown_keys_are_parse_errors() {
    for text in ["[camera]\nwidht = 8", "[nosuchtable]\nx = 1", "seeed = 3"] {
        match SyntheticConfig::from_toml_str(text) {
            Err(SimError::ConfigParse { message }) => assert!(!message.is_empty()),
            other => panic!("{text:?}: {other:?}"),
        }
    }
}
