//! End to end: trajectories -> rendered datasets -> ridge perception map -> hold-out errors.

use nalgebra::DMatrix;
use sightline_vision::{
    fit_ridge, generate_splits, log_spaced, position_matrix, BlurryCircleCamera, Camera,
    CameraConfig, LinearMap, PerceptionDataset, RidgeSettings, SplitSpec, SplitsConfig,
    TrajectoryConfig,
};

/// Per axis K = [k1, k2] places both closed-loop poles at 0.5: the characteristic polynomial
/// z^2 - (2 + k2) z + (1 + k2 - k1 dt) equals (z - 0.5)^2 for k2 = -1, k1 = -2.5 (dt = 0.1).
fn gain() -> DMatrix<f64> {
    let mut k = DMatrix::zeros(2, 4);
    k[(0, 0)] = -2.5;
    k[(0, 1)] = -1.0;
    k[(1, 2)] = -2.5;
    k[(1, 3)] = -1.0;
    k
}

fn max_error(map: &LinearMap, ds: &PerceptionDataset) -> f64 {
    let mut y = [0.0; 2];
    let mut worst: f64 = 0.0;
    for i in 0..ds.len() {
        map.predict(ds.image(i).unwrap(), &mut y).unwrap();
        let label = ds.label(i).unwrap();
        worst = worst
            .max((y[0] - label[0]).abs())
            .max((y[1] - label[1]).abs());
    }
    worst
}

#[test]
fn linear_map_localises_the_circle_near_the_training_data() {
    let config = TrajectoryConfig::default();
    let splits = SplitsConfig {
        training: SplitSpec { count: 3, seed: 10 },
        validation: SplitSpec { count: 1, seed: 11 },
        holdout: SplitSpec { count: 1, seed: 12 },
    };
    let trajs = generate_splits(&config, &gain(), &splits).unwrap();
    let camera = BlurryCircleCamera::new(CameraConfig::default()).unwrap();
    let c = position_matrix();
    let render = |ts: &[sightline_vision::Trajectory], seed| {
        let states: Vec<[f64; 4]> = ts.iter().flat_map(|t| t.states.iter().copied()).collect();
        PerceptionDataset::render(&camera, &states, &c, seed).unwrap()
    };
    let train = render(&trajs.training, 0);
    let val = render(&trajs.validation, 1);
    let hold = render(&trajs.holdout, 2);
    assert_eq!(train.len(), 303);

    let settings = RidgeSettings {
        lambdas: log_spaced(1e-6, 1e2, 9).unwrap(),
        ..Default::default()
    };
    let fit = fit_ridge(&train.regression_data(), &val.regression_data(), &settings).unwrap();
    let hold_err = max_error(&fit.map, &hold);
    let val_err = fit
        .scores
        .iter()
        .find(|s| s.lambda == fit.lambda)
        .unwrap()
        .validation_max_abs
        .unwrap();
    // Sanity bounds, not reference values: the hold-out trajectory stays within ~0.2 of the
    // training trajectories (same reference, perturbations <= 0.1), where a linear read-out of
    // noiseless blobs of width 0.2 is accurate (observed ~6e-4); a map that failed to localise
    // would be off by up to the circle's radius (~1). The bound is 10x below the perturbation
    // size. The reported validation error must match an independent recount.
    assert!(hold_err < 0.01, "hold-out max error {hold_err}");
    assert!(
        (max_error(&fit.map, &val) - val_err).abs() < 1e-6,
        "validation error recount"
    );
    // Far from the training data (the opposite corner of the field of view) the map is not
    // accurate: the data-dependence the paper's safe set is about.
    let mut z = vec![0.0f32; camera.image_len()];
    camera.render(&[1.8, -1.8], None, &mut z).unwrap();
    let mut y = [0.0; 2];
    fit.map.predict(&z, &mut y).unwrap();
    let far_err = (y[0] - 1.8).abs().max((y[1] + 1.8).abs());
    assert!(
        far_err > 5.0 * hold_err,
        "far error {far_err} vs hold-out {hold_err}"
    );

    // Separable evaluation agrees with rendering + predict on the hold-out set: rendered pixels
    // carry f32 rounding (3 u_32 relative) and predict adds 12 u_32 of sum |w z|.
    let (mut gx, mut gy) = (vec![0.0; 64], vec![0.0; 64]);
    let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
    let wmax = fit.map.weights().iter().fold(0.0f32, |m, w| m.max(w.abs())) as f64;
    for i in 0..hold.len() {
        let pos = hold.label(i).unwrap();
        camera.separable_factors(pos, &mut gx, &mut gy).unwrap();
        fit.map.predict_separable(&gx, &gy, &mut a).unwrap();
        fit.map.predict(hold.image(i).unwrap(), &mut b).unwrap();
        let sum_z: f64 = hold.image(i).unwrap().iter().map(|&v| v as f64).sum();
        for k in 0..2 {
            assert!((a[k] - b[k]).abs() <= 15.0 * f32::EPSILON as f64 * wmax * sum_z + 1e-12);
        }
    }

    // Files: the map and the data sets survive a round trip exactly.
    let dir = tempfile::tempdir().unwrap();
    fit.map.save_json(&dir.path().join("map.json")).unwrap();
    train.save_npz(&dir.path().join("train.npz")).unwrap();
    let map = LinearMap::load_json(&dir.path().join("map.json")).unwrap();
    let back = PerceptionDataset::load_npz(&dir.path().join("train.npz")).unwrap();
    let differing: Vec<(usize, f32, f32)> = map
        .weights()
        .iter()
        .zip(fit.map.weights())
        .enumerate()
        .filter(|(_, (a, b))| a != b)
        .map(|(i, (a, b))| (i, *a, *b))
        .take(5)
        .collect();
    assert!(
        differing.is_empty(),
        "weights changed in the JSON round trip: {differing:?}"
    );
    assert_eq!(map.intercept(), fit.map.intercept());
    assert!(back == train, "dataset changed in the npz round trip");
    eprintln!(
        "lambda {:.1e}, train max err {:.2e}, val max err {:.2e}, hold-out max err {:.2e}, far {:.2e}",
        fit.lambda, fit.train_max_abs, val_err, hold_err, far_err
    );
}
