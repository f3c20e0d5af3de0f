//! The convolutional map of Figure 3(c) on the dashboard camera: Coates and Ng features of the
//! greyscale frame at the working resolution (`sightline-convfeat`), a ridge readout to
//! `[p1, p2, cos(heading), sin(heading)]`, of which the loop uses the position.
//!
//! Stage 1 ([`DashboardMap::train`], overridden: the map's training data are dense frames, not
//! the context's LQR trajectories):
//!
//! 1. `map.cnn.data.frames` training and `map.cnn.validation_frames` validation frames densely
//!    around the loop ([`crate::cnn`]: positions in a band, headings spread around the tangent),
//!    rendered at the working resolution with supersampling;
//! 2. the fit: patches, ZCA, spherical k-means, features, ridge with `lambda` chosen per output
//!    on the validation frames;
//! 3. the error model's data. The image depends on the heading as well as the position, and the
//!    pipeline evaluates a position at the heading of its nearest training state. So that this
//!    is the heading a vehicle following the loop has there (and the error a function of the
//!    position, as Lemma 3.1 needs), the training states `x_d` are training **positions** (an
//!    evenly strided subset of `map.cnn.error_model_points`) at the loop's tangent heading, and
//!    `e_d` is measured on frames rendered at those states;
//!    the hold-out states (`map.cnn.holdout_frames`, positions drawn like the training ones,
//!    another seed) likewise. The spread headings of the training frames make the map robust to
//!    the headings of the closed loop, which are not the tangent's.
//!
//! The loop's camera is the working camera ([`DashboardMap::loop_camera`]): the rollouts render
//! exactly what the map was trained on, and `[camera] width/height/supersample` are not used.

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use sightline_convfeat::{ConvMap, MapWorkspace};
use sightline_report::OutputDir;
use sightline_scene::{CameraSpec, Frame};

use super::{DashboardConfig, DashboardContext, DashboardMap, MapBuild, SceneCamera};
use crate::cnn::{
    accuracy, dense_data, dense_poses, error_split, fit_cnn, render_frames, tangent_state,
    CnnSeeds, CnnSettings, ErrorSplit, FrameAccuracy, PosedFrames,
};
use crate::error::SimError;
use crate::progress::Progress;
use crate::types::{measure_errors_recording, FailureCounts, Measurement, PerceptionMap, Trained};

/// The fitted convolutional map as a perception map of dashboard frames.
#[derive(Debug, Clone)]
pub struct CnnMap {
    map: Arc<ConvMap>,
    width: u32,
    height: u32,
}

impl CnnMap {
    /// Wraps a fitted map for frames of `width x height` pixels.
    pub fn new(map: ConvMap, width: u32, height: u32) -> Result<Self, SimError> {
        let (h, w) = map.extractor().image_shape();
        if (w, h) != (width as usize, height as usize) || map.output_dim() != 4 {
            return Err(SimError::Stage {
                stage: "perception map",
                message: format!(
                    "the map reads {w} x {h} images with {} outputs; the loop needs \
                     {width} x {height} frames and 4 outputs (p1, p2, cos, sin)",
                    map.output_dim()
                ),
            });
        }
        Ok(Self {
            map: Arc::new(map),
            width,
            height,
        })
    }

    /// The fitted map.
    pub fn conv_map(&self) -> &ConvMap {
        &self.map
    }
}

/// Per-thread buffers of [`CnnMap`].
#[derive(Debug)]
pub struct CnnScratch {
    ws: MapWorkspace,
    grey: Vec<u8>,
    out: [f64; 4],
}

impl PerceptionMap<Frame> for CnnMap {
    type Scratch = CnnScratch;

    fn scratch(&self) -> CnnScratch {
        CnnScratch {
            ws: self.map.workspace(),
            grey: Vec::with_capacity((self.width * self.height) as usize),
            out: [0.0; 4],
        }
    }

    fn perceive(&self, frame: &Frame, s: &mut CnnScratch) -> Result<Measurement, SimError> {
        if (frame.width, frame.height) != (self.width, self.height) {
            return Err(SimError::Stage {
                stage: "perception map",
                message: format!(
                    "frame of {} x {} pixels, but the map reads {} x {} (map.cnn.camera)",
                    frame.width, frame.height, self.width, self.height
                ),
            });
        }
        frame.grey_into(&mut s.grey);
        self.map.predict(&s.grey, &mut s.ws, &mut s.out)?;
        let y = [s.out[0], s.out[1]];
        Ok(if y.iter().all(|v| v.is_finite()) {
            Measurement::Estimate(y)
        } else {
            Measurement::Failed(crate::types::PerceptionFailure::NoMeasurement {
                reason: "non-finite map output".into(),
            })
        })
    }
}

/// What stage 1 of the CNN map did (`data.map` in `results.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CnnSummary {
    /// The settings.
    pub settings: CnnSettings,
    /// The seeds of the data and the features.
    pub seeds: CnnSeeds,
    /// Filters `K`.
    pub filters: usize,
    /// Pooling grid `[rows, cols]`.
    pub pooling: [usize; 2],
    /// Feature length `K R C`.
    pub feature_len: usize,
    /// The ridge `lambda` chosen per output (`p1, p2, cos, sin`).
    pub lambdas: Vec<f64>,
    /// Training frames (spread headings): the map's fit.
    pub training: FrameAccuracy,
    /// Validation frames (spread headings; `lambda` was chosen on them).
    pub validation: FrameAccuracy,
    /// Sectors of the piecewise-linear readout (`map.cnn.sectors.count`; 0: the paper's single
    /// linear map).
    pub sectors: usize,
    /// The global linear readout alone (the paper's map, and the sectors' gate) on the
    /// validation frames.
    pub linear_validation: FrameAccuracy,
    /// The deployed map's error on the hold-out positions split along / across the loop and by
    /// arc (metres).
    pub holdout_split: ErrorSplit,
    /// The same for the global linear readout alone.
    pub linear_holdout_split: ErrorSplit,
    /// Hold-out positions at the tangent heading, in metres: median, 90 % quantile and largest
    /// `||p_hat - p||_inf`.
    pub holdout_error_metres: [f64; 3],
    /// Seconds: rendering the dense frames, the fit (dictionary, features, ridge).
    pub render_seconds: f64,
    /// The fit's stages.
    pub fit_times: sightline_convfeat::FitTimes,
    /// Files this map wrote (`cnn_map.json`, `training_frames.npz`).
    pub files: Vec<String>,
    /// The fitted map and the training frames, for [`DashboardMap::write_outputs`].
    #[serde(skip)]
    pub artefacts: Option<Arc<(ConvMap, PosedFrames)>>,
}

fn quantiles_metres(errors: &[[f64; 2]], m: f64) -> [f64; 3] {
    let mut v: Vec<f64> = errors.iter().map(|e| e[0].abs().max(e[1].abs())).collect();
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return [f64::NAN; 3];
    }
    let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize] * m;
    [q(0.5), q(0.9), q(1.0)]
}

impl DashboardMap for CnnMap {
    type Summary = CnnSummary;

    fn loop_camera(config: &DashboardConfig) -> CameraSpec {
        config.map.cnn.camera.spec()
    }

    /// Not used: the CNN map's stage 1 is [`DashboardMap::train`] (its data are dense frames).
    fn build(_ctx: &DashboardContext<'_>) -> Result<MapBuild<Self>, SimError> {
        Err(SimError::Stage {
            stage: "perception map",
            message: "the CNN map is fitted by its own stage 1 (DashboardMap::train)".into(),
        })
    }

    fn train(
        ctx: &DashboardContext<'_>,
        pg: &Progress,
    ) -> Result<Trained<SceneCamera, Self, Self::Summary>, SimError> {
        let s = &ctx.config.map.cnn;
        s.validate()?;
        let plant = &ctx.config.plant;
        let seeds = CnnSeeds::derive(ctx.map_seed());
        let speed = ctx.nominal_speed();
        let scene = &ctx.camera.scene;
        let bar = pg.bar(
            (s.data.frames + s.validation_frames) as u64,
            "rendering dense training frames",
        );
        let data = dense_data(scene, plant, s, &seeds, speed, &|| bar.inc(1))?;
        bar.finish();
        let bar = pg.spinner("CNN features: dictionary, whitening, ridge");
        let fit = fit_cnn(&data, s, &seeds)?;
        bar.finish();
        let map = CnnMap::new(fit.map.clone(), s.camera.width, s.camera.height)?;
        let training = accuracy(&fit.map, &data.train)?;
        let validation = accuracy(&fit.map, &data.validation)?;
        let linear = fit.map.without_sectors();
        let linear_validation = accuracy(&linear, &data.validation)?;

        // The error model's data: training and hold-out positions at the tangent heading.
        let centre = ctx.camera.reference.centre;
        let to_state = |x: &crate::types::State| tangent_state([x[0], x[2]], centre, speed);
        let stride = data.train.len().div_ceil(s.error_model_points.max(1));
        let train_states: Vec<_> = data
            .train
            .states
            .iter()
            .step_by(stride)
            .map(to_state)
            .collect();
        let hold_poses = dense_poses(scene, plant, &s.data, s.holdout_frames, seeds.holdout);
        let hold_states: Vec<_> = hold_poses
            .iter()
            .map(|p| {
                let q = plant.state_position(p);
                tangent_state(q, centre, speed)
            })
            .collect();
        let mut failures = FailureCounts::new();
        let mut failed_positions = Vec::new();
        let bar = pg.spinner("rendering the error model's training and hold-out frames");
        let (ts, te) = measure_errors_recording(
            &ctx.camera,
            &map,
            &train_states,
            ctx.seeds.pixel_noise,
            &mut failures,
            &mut failed_positions,
        )?;
        let (hs, he) = measure_errors_recording(
            &ctx.camera,
            &map,
            &hold_states,
            ctx.seeds.pixel_noise,
            &mut failures,
            &mut failed_positions,
        )?;
        // The hold-out frames again, for the split along / across the loop of both readouts
        // (the same poses as `measure_errors` renders: the tangent heading).
        let hold_tangent: Vec<sightline_scene::Pose> = hold_states
            .iter()
            .map(|x| {
                let m = plant.metres_per_unit;
                sightline_scene::Pose::new(x[0] * m, x[2] * m, x[3].atan2(x[1]))
            })
            .collect();
        let hold_frames =
            render_frames(scene, &s.camera.spec(), plant, &hold_tangent, speed, &|| {})?;
        let m = plant.metres_per_unit;
        let holdout_split = error_split(
            &fit.map.predict_batch(&hold_frames.images)?,
            &hold_frames,
            data.centre,
            m,
        );
        let linear_holdout_split = error_split(
            &linear.predict_batch(&hold_frames.images)?,
            &hold_frames,
            data.centre,
            m,
        );
        bar.finish();
        if ts.is_empty() || hs.is_empty() {
            return Err(SimError::Stage {
                stage: "data",
                message: format!(
                    "the CNN map answered on {} training and {} hold-out frames (failures: \
                     {failures:?}); the error model needs at least one of each",
                    ts.len(),
                    hs.len()
                ),
            });
        }
        let summary = CnnSummary {
            settings: s.clone(),
            seeds,
            filters: fit.map.extractor().filters(),
            pooling: s.features.pooling,
            feature_len: fit.map.extractor().feature_len(),
            lambdas: fit.map.readout().lambdas().to_vec(),
            training,
            validation,
            sectors: fit.map.sectors().map_or(0, |r| r.count()),
            linear_validation,
            holdout_split,
            linear_holdout_split,
            holdout_error_metres: quantiles_metres(&he, plant.metres_per_unit),
            render_seconds: data.render_seconds,
            fit_times: fit.times,
            files: Vec::new(),
            artefacts: Some(Arc::new((fit.map, data.train))),
        };
        Ok(Trained {
            camera: ctx.camera.clone(),
            map,
            training_states: ts,
            training_errors: te,
            holdout_states: hs,
            holdout_errors: he,
            failures,
            failed_positions,
            details: summary,
        })
    }

    fn write_outputs(
        details: &mut Self::Summary,
        dir: &OutputDir,
    ) -> Result<Vec<std::path::PathBuf>, SimError> {
        let Some(art) = details.artefacts.clone() else {
            return Ok(Vec::new());
        };
        let (map, frames) = &*art;
        let mut files = Vec::new();
        let path = dir.path().join("cnn_map.json");
        map.save_json(&path)?;
        files.push(path);
        if details.settings.save_training_data {
            let path = dir.path().join("training_frames.npz");
            frames.save_npz(&path)?;
            files.push(path);
        }
        details.files = files
            .iter()
            .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .collect();
        Ok(files)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cnn::{render_frames, WorkingCamera};

    /// The loop's map answers for a frame exactly what the batch prediction of the fitted map
    /// answers for its greyscale image, and refuses a frame of another size.
    #[test]
    fn perceive_matches_the_batch_prediction() {
        let scene = sightline_scene::Scene::generate(0, &Default::default()).unwrap();
        let plant = sightline_scene::PlantToPose::default();
        let mut s = CnnSettings {
            camera: WorkingCamera {
                width: 24,
                height: 18,
                supersample: 1,
            },
            ..CnnSettings::default()
        };
        s.data.frames = 200;
        s.validation_frames = 50;
        s.features.filters = 8;
        s.features.dictionary_patches = 5000;
        let seeds = CnnSeeds::derive(1);
        let data = dense_data(&scene, &plant, &s, &seeds, 1.0, &|| {}).unwrap();
        let fit = fit_cnn(&data, &s, &seeds).unwrap();
        let cnn = CnnMap::new(fit.map.clone(), 24, 18).unwrap();
        let spec = s.camera.spec();
        let poses = dense_poses(&scene, &plant, &s.data, 5, 9);
        let frames = render_frames(&scene, &spec, &plant, &poses, 1.0, &|| {}).unwrap();
        let batch = fit.map.predict_batch(&frames.images).unwrap();
        let mut scratch = cnn.scratch();
        for (i, pose) in poses.iter().enumerate() {
            let f = sightline_scene::render(&scene, &spec, pose).unwrap();
            match cnn.perceive(&f, &mut scratch).unwrap() {
                Measurement::Estimate(y) => {
                    assert_eq!(y, [batch[4 * i], batch[4 * i + 1]]);
                }
                m => panic!("{m:?}"),
            }
        }
        let big = sightline_scene::render(&scene, &CameraSpec::carla_dashboard(32, 24), &poses[0])
            .unwrap();
        let e = cnn.perceive(&big, &mut scratch).unwrap_err().to_string();
        assert!(e.contains("32 x 24") && e.contains("24 x 18"), "{e}");
        assert!(CnnMap::new(fit.map, 64, 48).is_err());
    }
}
