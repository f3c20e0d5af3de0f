//! Throughput of the closed-loop step (render + perceive + control + plant).
//!
//! [`bench_closed_loop`] builds a realistic loop once (the default camera and training data, the
//! ridge map, and the nominal L1 SLS controller at the requested horizon: one conic solve), then
//! times `rollouts x steps` bare closed-loop steps on a rayon pool of `threads` threads (the
//! rollouts' statistics — nearest training point, safe-set test — are not part of the step).
//! It also times, on one thread, the perception step alone, the fast FIR step alone, and
//! `sightline_sls::realize::FirController`'s step for comparison.

use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sightline_lti::Controller;
use sightline_robust::synthesis::{nominal_l1, ErrorModel, RobustObjective};
use sightline_robust::{ErrorDataset, Norm};
use sightline_sls::realize::FirController;
use sightline_vision::CircleReference;

use crate::config::SyntheticConfig;
use crate::controllers::LoopController;
use crate::data::train_perception;
use crate::error::{invalid, SimError};
use crate::error_model::{robust_problem, task_bounds};
use crate::perception::Perceiver;
use sightline_sls::fast_fir::FastFirController;

/// Settings of [`bench_closed_loop`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BenchSettings {
    /// Rollouts timed \[64\].
    pub rollouts: usize,
    /// Steps per rollout \[2000\].
    pub steps: usize,
    /// Threads of the timing pool [`None`: rayon's default, one per core].
    pub threads: Option<usize>,
    /// FIR horizon of the controller \[200\].
    pub horizon: usize,
}

impl Default for BenchSettings {
    fn default() -> Self {
        Self {
            rollouts: 64,
            steps: 2000,
            threads: None,
            horizon: 200,
        }
    }
}

/// Measured rates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepsPerSecond {
    /// Closed-loop steps timed.
    pub steps: u64,
    /// Wall time of the parallel run (seconds).
    pub seconds: f64,
    /// `steps / seconds`: the closed-loop rate on `threads` threads.
    pub steps_per_second: f64,
    /// Threads used.
    pub threads: usize,
    /// One thread: perception steps per second (separable factors + the fused
    /// [`crate::perception::SeparableMap`], the loop's step).
    pub perception_per_second: f64,
    /// One thread: perception steps per second with `LinearMap::predict_separable` instead.
    pub predict_separable_per_second: f64,
    /// One thread: fast FIR controller steps per second.
    pub fast_fir_per_second: f64,
    /// One thread: `FirController` steps per second.
    pub fir_controller_per_second: f64,
    /// FIR horizon.
    pub horizon: usize,
    /// Image size.
    pub image: (usize, usize),
}

/// One bare rollout; returns a checksum so the work cannot be optimised away.
fn bare_rollout(
    perceiver: &mut Perceiver<'_>,
    ctrl: &mut LoopController,
    circle: &CircleReference,
    dt: f64,
    steps: usize,
) -> Result<f64, SimError> {
    ctrl.reset();
    let r0 = circle.at(0);
    let mut x = [r0[0], 0.0, r0[1], 0.0];
    let (mut y, mut u) = ([0.0; 2], [0.0; 2]);
    let mut sum = 0.0;
    for k in 0..steps {
        let r = circle.at(k);
        perceiver.perceive([x[0], x[2]], None, &mut y)?;
        ctrl.step(&[y[0] - r[0], y[1] - r[1]], &mut u);
        x = [x[0] + dt * x[1], x[1] + u[0], x[2] + dt * x[3], x[3] + u[1]];
        sum += x[0];
    }
    Ok(sum)
}

/// Times the closed-loop step (module docs). Errors on zero rollouts/steps/threads or a horizon
/// below 2, and propagates failures of the setup (training, synthesis).
pub fn bench_closed_loop(settings: &BenchSettings) -> Result<StepsPerSecond, SimError> {
    if settings.rollouts == 0 {
        return Err(invalid("bench.rollouts", 0, "an integer >= 1"));
    }
    if settings.steps == 0 {
        return Err(invalid("bench.steps", 0, "an integer >= 1"));
    }
    if settings.threads == Some(0) {
        return Err(invalid("bench.threads", 0, "an integer >= 1, or omit it"));
    }
    if settings.horizon < 2 {
        return Err(invalid(
            "bench.horizon",
            settings.horizon,
            "an integer >= 2",
        ));
    }
    let mut cfg = SyntheticConfig::default();
    cfg.synthesis.horizon = settings.horizon;
    cfg.validate()?;
    let data = train_perception(&cfg)?;
    let states: Vec<Vec<f64>> = data.training_positions.iter().map(|p| p.to_vec()).collect();
    let errs: Vec<Vec<f64>> = data.training_errors.iter().map(|e| e.to_vec()).collect();
    let ds = ErrorDataset::new(&states, &errs, Norm::Inf)?;
    let r0 = ds.r0();
    let task = task_bounds(&cfg, &ds)?;
    let model = ErrorModel {
        slope: 0.0,
        r0,
        radius: 1.0,
    };
    let problem = robust_problem(&cfg, model, &task, RobustObjective::L1)?;
    let design = nominal_l1(&problem, r0.max(1e-6))?;
    let response = design.response.as_ref().ok_or_else(|| SimError::Stage {
        stage: "bench",
        message: format!(
            "the nominal L1 design was not solved (status {}): {}",
            design.status,
            design.diagnosis.clone().unwrap_or_default()
        ),
    })?;
    let fast = FastFirController::new(response)?;
    let ctrl = LoopController::Fir(Box::new(fast.clone()));
    let circle = cfg.reference.to_circle();
    let dt = cfg.training.dt;

    let pool = {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(t) = settings.threads {
            b = b.num_threads(t);
        }
        b.build().map_err(|e| SimError::Stage {
            stage: "bench",
            message: format!("could not build a thread pool: {e}"),
        })?
    };
    let threads = pool.current_num_threads();
    let t0 = Instant::now();
    let sums: Vec<Result<f64, SimError>> = pool.install(|| {
        (0..settings.rollouts)
            .into_par_iter()
            .map(|_| {
                let mut p =
                    Perceiver::new(&data.camera, &data.map)?.with_separable(&data.separable);
                let mut c = ctrl.clone();
                bare_rollout(&mut p, &mut c, &circle, dt, settings.steps)
            })
            .collect()
    });
    let seconds = t0.elapsed().as_secs_f64();
    for s in sums {
        s?;
    }
    let steps = (settings.rollouts * settings.steps) as u64;

    // Single-thread breakdown.
    let n1 = settings.steps.max(20_000);
    let mut y = [0.0; 2];
    let mut acc = 0.0;
    let mut time_perception = |p: &mut Perceiver<'_>| -> Result<f64, SimError> {
        let t = Instant::now();
        for k in 0..n1 {
            let r = circle.at(k);
            p.perceive(r, None, &mut y)?;
            acc += y[0];
        }
        Ok(n1 as f64 / t.elapsed().as_secs_f64())
    };
    let perception_per_second = time_perception(
        &mut Perceiver::new(&data.camera, &data.map)?.with_separable(&data.separable),
    )?;
    let predict_separable_per_second =
        time_perception(&mut Perceiver::new(&data.camera, &data.map)?)?;
    let time_ctrl = |c: &mut dyn Controller| {
        let mut u = [0.0; 2];
        let t = Instant::now();
        let mut acc = 0.0;
        for k in 0..n1 {
            let v = (k as f64 * 0.01).sin() * 0.01;
            c.step(&[v, -v], &mut u);
            acc += u[0];
        }
        (n1 as f64 / t.elapsed().as_secs_f64(), acc)
    };
    let mut f = fast;
    let (fast_fir_per_second, a1) = time_ctrl(&mut f);
    let mut g = FirController::new(response);
    let (fir_controller_per_second, a2) = time_ctrl(&mut g);
    std::hint::black_box((acc, a1, a2));
    Ok(StepsPerSecond {
        steps,
        seconds,
        steps_per_second: steps as f64 / seconds,
        threads,
        perception_per_second,
        predict_separable_per_second,
        fast_fir_per_second,
        fir_controller_per_second,
        horizon: settings.horizon,
        image: (cfg.camera.height, cfg.camera.width),
    })
}
