//! Stage 1: training data and the perception map (Section 5 of the paper).
//!
//! The 2-D double integrator (`dt`, state `[p1, v1, p2, v2]`, per axis `A = [[1, dt], [0, 1]]`,
//! `B = [0; 1]`) is driven by the LQR state feedback `u = K (x - x_ref)` (`K` from
//! `sightline_lti::lqr` with `Q = q I`, `R = rho I`, already in the `u = K x` sign convention)
//! tracking `r + v`, `r` the circle, `v_k` uniform with `||v_k||_inf <= b`. Training, validation
//! and hold-out trajectories use separate seeds. Their positions are rendered by the camera and a
//! ridge map `p(z) = W z + b` is fitted on the training images, `lambda` chosen by validation MSE.

use serde::{Deserialize, Serialize};
use sightline_lti::{double_integrator, lqr, InputScaling, Mat};
use sightline_vision::{
    fit_ridge, generate_splits, position_matrix, BlurryCircleCamera, LambdaScore, LinearMap,
    PerceptionDataset, RidgeForm, RidgeSettings, SplitSpec, SplitsConfig, TrajectoryConfig,
};

use crate::config::SyntheticConfig;
use crate::error::SimError;
use crate::perception::RidgePixelMap;
use crate::types::Trained;

/// Result of stage 1 of the synthetic experiment: the blurry-circle camera, the ridge map (with
/// its fused separable form, the loop's perception step for noiseless images), the training
/// states (all of them, in order) with the errors of their rendered images, the hold-out states
/// and errors, and [`SyntheticData`].
pub type TrainedPerception = Trained<BlurryCircleCamera, RidgePixelMap, SyntheticData>;

/// The synthetic experiment's own stage-1 results.
#[derive(Debug, Clone)]
pub struct SyntheticData {
    /// Summary (serialisable).
    pub summary: DataSummary,
    /// The training dataset (states, images, labels), for saving.
    pub training_dataset: PerceptionDataset,
}

/// What stage 1 did, for the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DataSummary {
    /// LQR gain of the data-collecting controller (`u = K (x - x_ref)`), rows.
    pub lqr_gain: Vec<Vec<f64>>,
    /// Samples per split.
    pub training_samples: usize,
    /// Validation samples.
    pub validation_samples: usize,
    /// Hold-out samples.
    pub holdout_samples: usize,
    /// Chosen ridge weight.
    pub lambda: f64,
    /// Validation curve.
    pub ridge_scores: Vec<LambdaScore>,
    /// Training MSE of the map.
    pub train_mse: f64,
    /// `max ||p(z_d) - C x_d||_inf` over training images.
    pub train_max_abs: f64,
    /// `max ||p(z) - C x||_inf` over hold-out images.
    pub holdout_max_abs: f64,
    /// Wall time (seconds).
    pub seconds: f64,
}

/// LQR gain of the data-collecting controller, `u = K x` (so `u = K (x - x_ref)` tracks).
pub fn training_gain(cfg: &SyntheticConfig) -> Result<Mat, SimError> {
    let t = &cfg.training;
    let sys = double_integrator(2, t.dt, t.input_scaling.to_lti())?;
    let qv = t.lqr_q_velocity.unwrap_or(t.lqr_q);
    let q = Mat::from_diagonal(&nalgebra::DVector::from_vec(vec![t.lqr_q, qv, t.lqr_q, qv]));
    let r = Mat::identity(2, 2) * t.lqr_r;
    Ok(lqr(&sys, &q, &r)?.k)
}

/// The LQR gain `K` (`u = K x`) of the 2-D double integrator with time step `dt`, `Q = q I`,
/// `R = rho I`: the data-collecting controller of every experiment.
pub fn lqr_tracking_gain(dt: f64, q: f64, rho: f64) -> Result<Mat, SimError> {
    let sys = double_integrator(2, dt, InputScaling::Unit)?;
    let q = Mat::identity(4, 4) * q;
    let r = Mat::identity(2, 2) * rho;
    Ok(lqr(&sys, &q, &r)?.k)
}

/// Positions `C x_i` and errors `p(z_i) - C x_i` of a dataset.
type PositionsAndErrors = (Vec<[f64; 2]>, Vec<[f64; 2]>);

fn errors_of(map: &LinearMap, ds: &PerceptionDataset) -> Result<PositionsAndErrors, SimError> {
    let mut pos = Vec::with_capacity(ds.len());
    let mut err = Vec::with_capacity(ds.len());
    let mut y = [0.0; 2];
    for i in 0..ds.len() {
        let (img, lab) = match (ds.image(i), ds.label(i)) {
            (Some(a), Some(b)) => (a, b),
            _ => break,
        };
        map.predict(img, &mut y)?;
        pos.push([lab[0], lab[1]]);
        err.push([y[0] - lab[0], y[1] - lab[1]]);
    }
    Ok((pos, err))
}

/// Runs stage 1.
pub fn train_perception(cfg: &SyntheticConfig) -> Result<TrainedPerception, SimError> {
    let t0 = std::time::Instant::now();
    let camera = BlurryCircleCamera::new(cfg.camera.to_camera_config())?;
    let gain = training_gain(cfg)?;
    let seeds = cfg.seeds();
    let t = &cfg.training;
    let [train_states, val_states, hold_states] = if t.needs_own_generator(&cfg.reference) {
        [
            (t.trajectories, seeds.training),
            (t.validation_trajectories, seeds.validation),
            (t.holdout_trajectories, seeds.holdout),
        ]
        .map(|(count, seed)| crate::explore::split_states(cfg, &gain, count, seed))
    } else {
        let tc = TrajectoryConfig {
            dt: t.dt,
            reference: cfg.reference.to_circle(),
            perturbation_bound: t.perturbation,
            steps: t.steps,
            initial_state: None,
        };
        let splits = generate_splits(
            &tc,
            &gain,
            &SplitsConfig {
                training: SplitSpec {
                    count: t.trajectories,
                    seed: seeds.training,
                },
                validation: SplitSpec {
                    count: t.validation_trajectories,
                    seed: seeds.validation,
                },
                holdout: SplitSpec {
                    count: t.holdout_trajectories,
                    seed: seeds.holdout,
                },
            },
        )?;
        let states = |ts: &[sightline_vision::Trajectory]| -> Vec<[f64; 4]> {
            ts.iter().flat_map(|t| t.states.iter().copied()).collect()
        };
        [
            states(&splits.training),
            states(&splits.validation),
            states(&splits.holdout),
        ]
    };
    let c = position_matrix();
    let render = |xs: &[[f64; 4]], stream: u64| {
        PerceptionDataset::render(&camera, xs, &c, seeds.pixel_noise ^ stream)
    };
    let train = render(&train_states, 0)?;
    let val = render(&val_states, 1)?;
    let hold = render(&hold_states, 2)?;
    let mut fit = fit_ridge(
        &train.regression_data(),
        &val.regression_data(),
        &RidgeSettings {
            lambdas: cfg.training.lambdas.clone(),
            form: RidgeForm::Auto,
        },
    )?;
    if cfg.training.intercept == crate::config::Intercept::Dropped {
        let m = &fit.map;
        fit.map = LinearMap::new(
            m.output_dim(),
            m.input_dim(),
            m.weights().to_vec(),
            vec![0.0; m.output_dim()],
        )?;
    }
    let (_, training_errors) = errors_of(&fit.map, &train)?;
    let (_, holdout_errors) = errors_of(&fit.map, &hold)?;
    let training_states = train_states;
    let holdout_states = hold_states;
    if training_states.len() != training_errors.len()
        || holdout_states.len() != holdout_errors.len()
    {
        return Err(SimError::Stage {
            stage: "data",
            message: "a rendered dataset has fewer images than states".into(),
        });
    }
    let holdout_max_abs = holdout_errors
        .iter()
        .map(|e| e[0].abs().max(e[1].abs()))
        .fold(0.0, f64::max);
    // With the intercept dropped the deployed map's training errors differ from the fit's:
    // recompute them from the deployed map.
    let (train_mse, train_max_abs) = if cfg.training.intercept == crate::config::Intercept::Dropped
    {
        let n = training_errors.len().max(1) as f64;
        (
            training_errors
                .iter()
                .map(|e| e[0] * e[0] + e[1] * e[1])
                .sum::<f64>()
                / (2.0 * n),
            training_errors
                .iter()
                .map(|e| e[0].abs().max(e[1].abs()))
                .fold(0.0, f64::max),
        )
    } else {
        (fit.train_mse, fit.train_max_abs)
    };
    let summary = DataSummary {
        lqr_gain: (0..gain.nrows())
            .map(|i| gain.row(i).iter().copied().collect())
            .collect(),
        training_samples: train.len(),
        validation_samples: val.len(),
        holdout_samples: hold.len(),
        lambda: fit.lambda,
        ridge_scores: fit.scores.clone(),
        train_mse,
        train_max_abs,
        holdout_max_abs,
        seconds: t0.elapsed().as_secs_f64(),
    };
    let (h, w) = (cfg.camera.height, cfg.camera.width);
    let separable = crate::perception::SeparableMap::new(&fit.map, h, w)?;
    Ok(Trained {
        camera,
        map: RidgePixelMap {
            linear: fit.map,
            separable,
        },
        training_states,
        training_errors,
        holdout_states,
        holdout_errors,
        failures: Default::default(),
        failed_positions: Vec::new(),
        details: SyntheticData {
            summary,
            training_dataset: train,
        },
    })
}
