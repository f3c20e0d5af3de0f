//! The convolutional perception map's data on the dashboard camera (Figure 3(c)): dense posed
//! frames around the reference loop at the map's working resolution, the Coates and Ng features
//! of `sightline-convfeat`, a ridge readout to position and heading (`cos`, `sin`), and the
//! benchmark `sightline bench --cnn`. The map in the closed loop is
//! [`crate::dashboard::cnn`].
//!
//! # Training data
//! The paper: "For the CNN, we collect a dense set of training examples around the reference".
//! Frame `i` of `N` ([`DenseDataSettings`]) is taken at the reference loop's phase
//! `phi_i = 2 pi (i + u_i) / N` (stratified, so the loop is covered evenly), displaced sideways
//! by `d_i ~ U[-band, band]` (state units, along the loop's outward normal) with heading
//! `phi_i + h_i`, `h_i ~ U[-spread, spread]` (the tangent plus a spread); `u_i, d_i, h_i` come
//! from `ChaCha8Rng::seed_from_u64(seed)` on stream `i`. The state is
//! `[p1, s cos(heading), p2, s sin(heading)]` (the speed `s` only fixes the heading through
//! `atan2(v2, v1)`), the label `[p1, p2, cos(heading), sin(heading)]`.
//!
//! # Why render small with supersampling
//! The map works on small greyscale images ("each resized and scaled image"). Rendering the
//! 800 x 600 frame and resizing it with an area filter averages each output pixel over its
//! footprint; rendering directly at the working size with `n x n` samples per pixel does the same
//! average with `n^2` samples instead of `(800 / w)^2`, about `(800 / (w n))^2` times fewer rays
//! (39x at 64 x 48 with `n = 2`). A test checks that the two agree closely on a few frames.

use std::fs::File;
use std::path::Path;
use std::time::Instant;

use ndarray::{Array2, Array3};
use ndarray_npy::{NpzReader, NpzWriter};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sightline_convfeat::{
    ConvMap, ConvMapFit, ConvMapSettings, FeatureSettings, ImageStack, ReadoutSettings,
    SectorGeometry, SectorSettings,
};
use sightline_scene::{render_into, CameraSpec, Frame, PlantToPose, Pose, Scene, SceneSettings};

use crate::config::derived_seed;
use crate::error::{invalid, SimError};
use crate::types::{Position, State};

/// How the dense training frames are drawn (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DenseDataSettings {
    /// Number of training frames `N` \[30000\] (the paper: "approximately 30000").
    pub frames: usize,
    /// Half-width of the band around the loop, state units \[0.025: 1 m at 40 m per unit, the
    /// scale of the LQR perturbation of the other dashboard maps' training data\].
    pub band: f64,
    /// Half-width of the heading spread around the loop's tangent, degrees \[3\].
    pub heading_spread_degrees: f64,
}

impl Default for DenseDataSettings {
    fn default() -> Self {
        Self {
            frames: 30_000,
            band: 0.025,
            heading_spread_degrees: 3.0,
        }
    }
}

impl DenseDataSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SimError> {
        if !(2..=200_000).contains(&self.frames) {
            return Err(invalid(
                "map.cnn.data.frames",
                self.frames,
                "an integer in 2..=200000",
            ));
        }
        if !(self.band.is_finite() && self.band >= 0.0) {
            return Err(invalid(
                "map.cnn.data.band",
                self.band,
                "a finite number >= 0 (state units)",
            ));
        }
        if !(self.heading_spread_degrees.is_finite()
            && (0.0..=90.0).contains(&self.heading_spread_degrees))
        {
            return Err(invalid(
                "map.cnn.data.heading_spread_degrees",
                self.heading_spread_degrees,
                "a number in [0, 90]",
            ));
        }
        Ok(())
    }
}

/// The map's camera: CARLA's dashboard camera at the working resolution, supersampled. With
/// `--map cnn` the closed loop renders its frames with this camera too (the map reads nothing
/// else).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorkingCamera {
    /// Width in pixels \[64\].
    pub width: u32,
    /// Height in pixels \[48\].
    pub height: u32,
    /// Samples per pixel and axis \[2\].
    pub supersample: u32,
}

impl Default for WorkingCamera {
    fn default() -> Self {
        Self {
            width: 64,
            height: 48,
            supersample: 2,
        }
    }
}

impl WorkingCamera {
    /// The camera spec (not validated).
    pub fn spec(&self) -> CameraSpec {
        CameraSpec::carla_dashboard(self.width, self.height).with_supersample(self.supersample)
    }

    /// Checks the size (8..=800 pixels wide, 6..=600 high) and the supersampling (1..=8).
    pub fn validate(&self) -> Result<(), SimError> {
        if !(8..=800).contains(&self.width) {
            return Err(invalid(
                "map.cnn.camera.width",
                self.width,
                "an integer in 8..=800",
            ));
        }
        if !(6..=600).contains(&self.height) {
            return Err(invalid(
                "map.cnn.camera.height",
                self.height,
                "an integer in 6..=600",
            ));
        }
        if !(1..=8).contains(&self.supersample) {
            return Err(invalid(
                "map.cnn.camera.supersample",
                self.supersample,
                "an integer in 1..=8",
            ));
        }
        self.spec().validate()?;
        Ok(())
    }
}

/// Settings of the convolutional map (`[map.cnn]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CnnSettings {
    /// The working camera.
    pub camera: WorkingCamera,
    /// Dense training frames.
    pub data: DenseDataSettings,
    /// Validation frames (drawn like the training frames, another seed) on which the ridge
    /// regularisation is chosen \[3000\].
    pub validation_frames: usize,
    /// Hold-out positions (drawn like the training positions, another seed; rendered at the
    /// loop's tangent heading) for the error profile near the data \[2000\].
    pub holdout_frames: usize,
    /// Training positions used as the error model's training points `x_d` (an evenly strided
    /// subset of the training frames' positions, at the tangent heading; all of them when there
    /// are fewer) \[5000: one every 1.3 cm of the loop at 40 m per unit and 30,000 frames; the slope
    /// is estimated around every one of them\].
    pub error_model_points: usize,
    /// Features as Coates and Ng (`features.seed` is added to the run's derived seed)
    /// \[6 x 6 patches, `K = 32`, ReLU, max pooling over a 6 x 8 grid: 1,536 features\].
    pub features: FeatureSettings,
    /// Ridge readout (the `lambda` grid).
    pub readout: ReadoutSettings,
    /// The piecewise-linear readout over sectors of the loop (`sightline_convfeat::sectors`;
    /// beyond the paper, `count = 0` is the paper's single linear map) \[32 sectors of 7.9 m,
    /// each fitted on the frames within 1.5 sector widths of its centre; the gate is the global
    /// linear readout, refined twice; a refinement that moves more than 3 sector widths from
    /// the gate is distrusted\].
    pub sectors: SectorSettings,
    /// Write the training frames as `training_frames.npz` (uint8 images, about 3 KB per frame
    /// at 64 x 48) \[true\].
    pub save_training_data: bool,
}

impl Default for CnnSettings {
    fn default() -> Self {
        Self {
            camera: WorkingCamera::default(),
            data: DenseDataSettings::default(),
            validation_frames: 3000,
            holdout_frames: 2000,
            error_model_points: 5000,
            features: FeatureSettings {
                pooling: [6, 8],
                ..FeatureSettings::default()
            },
            readout: ReadoutSettings::default(),
            sectors: SectorSettings {
                count: 32,
                trust: 3.0,
                ..SectorSettings::default()
            },
            save_training_data: true,
        }
    }
}

impl CnnSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SimError> {
        self.camera.validate()?;
        self.data.validate()?;
        if !(2..=100_000).contains(&self.validation_frames) {
            return Err(invalid(
                "map.cnn.validation_frames",
                self.validation_frames,
                "an integer in 2..=100000",
            ));
        }
        if !(1..=200_000).contains(&self.error_model_points) {
            return Err(invalid(
                "map.cnn.error_model_points",
                self.error_model_points,
                "an integer in 1..=200000",
            ));
        }
        if !(1..=100_000).contains(&self.holdout_frames) {
            return Err(invalid(
                "map.cnn.holdout_frames",
                self.holdout_frames,
                "an integer in 1..=100000",
            ));
        }
        self.map_settings(0).validate()?;
        let (w, h, p) = (
            self.camera.width as usize,
            self.camera.height as usize,
            self.features.patch,
        );
        if p > w.min(h) {
            return Err(invalid(
                "map.cnn.features.patch",
                p,
                format!("at most the working image's side min({w}, {h})"),
            ));
        }
        Ok(())
    }

    /// The feature and readout settings with the seed `base + features.seed`.
    pub fn map_settings(&self, base_seed: u64) -> ConvMapSettings {
        let mut features = self.features.clone();
        features.seed = base_seed.wrapping_add(self.features.seed);
        ConvMapSettings {
            features,
            readout: self.readout.clone(),
            sectors: self.sectors.clone(),
        }
    }
}

/// Posed greyscale frames: `states` `N x 4`, `labels` `N x 4` (`p1, p2, cos, sin` of the heading),
/// `images` `N x H x W` (`u8`).
#[derive(Debug, Clone, PartialEq)]
pub struct PosedFrames {
    /// Image rows.
    pub height: usize,
    /// Image columns.
    pub width: usize,
    /// States `[p1, v1, p2, v2]`.
    pub states: Vec<[f64; 4]>,
    /// Labels, row-major `N x 4`.
    pub labels: Vec<f64>,
    /// Images, row-major `N x H x W`.
    pub images: Vec<u8>,
}

/// Names of the label columns.
pub const LABELS: [&str; 4] = ["p1", "p2", "cos_heading", "sin_heading"];

impl PosedFrames {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether there is no frame.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// The images as a stack.
    pub fn stack(&self) -> Result<ImageStack<'_, u8>, SimError> {
        Ok(ImageStack::new(&self.images, self.height, self.width)?)
    }

    /// Writes an uncompressed `.npz` (as `numpy.savez`): `states` float64 `(N, 4)`, `labels`
    /// float64 `(N, 4)`, `images` uint8 `(N, H, W)`; atomically.
    pub fn save_npz(&self, path: &Path) -> Result<(), SimError> {
        let err = |e: &dyn std::fmt::Display| SimError::Stage {
            stage: "save dataset",
            message: format!("{}: {e}", path.display()),
        };
        let n = self.len();
        let states =
            Array2::from_shape_vec((n, 4), self.states.iter().flatten().copied().collect())
                .map_err(|e| err(&e))?;
        let labels = Array2::from_shape_vec((n, 4), self.labels.clone()).map_err(|e| err(&e))?;
        let images = Array3::from_shape_vec((n, self.height, self.width), self.images.clone())
            .map_err(|e| err(&e))?;
        let mut buf = Vec::new();
        {
            let mut npz = NpzWriter::new(std::io::Cursor::new(&mut buf));
            npz.add_array("states", &states).map_err(|e| err(&e))?;
            npz.add_array("labels", &labels).map_err(|e| err(&e))?;
            npz.add_array("images", &images).map_err(|e| err(&e))?;
            npz.finish().map_err(|e| err(&e))?;
        }
        sightline_atomic::write_atomic(path, &buf).map_err(|e| err(&e))
    }

    /// Reads a file written by [`PosedFrames::save_npz`] (or numpy), checking the shapes.
    pub fn load_npz(path: &Path) -> Result<Self, SimError> {
        let err = |e: &dyn std::fmt::Display| SimError::Stage {
            stage: "load dataset",
            message: format!(
                "{}: {e} (expected an uncompressed .npz with states (N,4) float64, labels (N,4) \
                 float64, images (N,H,W) uint8)",
                path.display()
            ),
        };
        let file = File::open(path).map_err(|e| err(&e))?;
        let mut npz = NpzReader::new(std::io::BufReader::new(file)).map_err(|e| err(&e))?;
        let states: Array2<f64> = npz.by_name("states").map_err(|e| err(&e))?;
        let labels: Array2<f64> = npz.by_name("labels").map_err(|e| err(&e))?;
        let images: Array3<u8> = npz.by_name("images").map_err(|e| err(&e))?;
        let n = states.nrows();
        if states.ncols() != 4 || labels.dim() != (n, 4) || images.dim().0 != n {
            return Err(err(&format!(
                "shapes do not agree: states {:?}, labels {:?}, images {:?}",
                states.dim(),
                labels.dim(),
                images.dim()
            )));
        }
        let (_, h, w) = images.dim();
        Ok(Self {
            height: h,
            width: w,
            states: states
                .rows()
                .into_iter()
                .map(|r| [r[0], r[1], r[2], r[3]])
                .collect(),
            labels: labels.iter().copied().collect(),
            images: images.iter().copied().collect(),
        })
    }
}

/// The phase `phi` of a position (state units) on the loop `centre + R (sin phi, -cos phi)`:
/// the loop's tangent heading there (counter-clockwise).
pub fn loop_phase(p: Position, centre: [f64; 2]) -> f64 {
    (p[0] - centre[0]).atan2(centre[1] - p[1])
}

/// The state at position `p` moving along the loop's tangent at `speed` (the heading a vehicle
/// following the loop has there).
pub fn tangent_state(p: Position, centre: [f64; 2], speed: f64) -> State {
    let (s, c) = loop_phase(p, centre).sin_cos();
    [p[0], speed * c, p[1], speed * s]
}

/// The state and label of a pose (metres, radians) for a plant scale.
pub fn state_of_pose(pose: &Pose, plant: &PlantToPose, speed: f64) -> (State, [f64; 4]) {
    let p = plant.state_position(pose);
    let (s, c) = pose.yaw.sin_cos();
    ([p[0], speed * c, p[1], speed * s], [p[0], p[1], c, s])
}

/// `frames` dense poses (module docs) drawn from `seed`.
pub fn dense_poses(
    scene: &Scene,
    plant: &PlantToPose,
    settings: &DenseDataSettings,
    frames: usize,
    seed: u64,
) -> Vec<Pose> {
    let lp = scene.reference_loop();
    let spread = settings.heading_spread_degrees.to_radians();
    (0..frames)
        .map(|i| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(i as u64);
            let u: f64 = rng.random_range(0.0..1.0);
            let d: f64 = if settings.band > 0.0 {
                rng.random_range(-settings.band..=settings.band)
            } else {
                0.0
            };
            let h: f64 = if spread > 0.0 {
                rng.random_range(-spread..=spread)
            } else {
                0.0
            };
            let phi = std::f64::consts::TAU * (i as f64 + u) / frames as f64;
            let on = lp.pose_at_phase(phi);
            let (s, c) = phi.sin_cos();
            let off = d * plant.metres_per_unit;
            Pose::new(on.x + off * s, on.y - off * c, phi + h)
        })
        .collect()
}

/// Renders greyscale frames of `poses` with `camera` (parallel over frames; each frame is
/// byte-identical for any thread count, as the renderer's are); `progress` is called once per
/// frame.
pub fn render_frames(
    scene: &Scene,
    camera: &CameraSpec,
    plant: &PlantToPose,
    poses: &[Pose],
    speed: f64,
    progress: &(dyn Fn() + Sync),
) -> Result<PosedFrames, SimError> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let len = w * h;
    let mut images = vec![0u8; poses.len() * len];
    let results: Vec<Result<(), SimError>> = images
        .par_chunks_mut(len)
        .zip(poses.par_iter())
        .map_init(
            || (Frame::new(camera), Vec::with_capacity(len)),
            |(frame, grey), (out, pose)| {
                render_into(scene, camera, pose, frame)?;
                frame.grey_into(grey);
                out.copy_from_slice(grey);
                progress();
                Ok(())
            },
        )
        .collect();
    results.into_iter().collect::<Result<(), SimError>>()?;
    let mut states = Vec::with_capacity(poses.len());
    let mut labels = Vec::with_capacity(4 * poses.len());
    for p in poses {
        let (x, l) = state_of_pose(p, plant, speed);
        states.push(x);
        labels.extend_from_slice(&l);
    }
    Ok(PosedFrames {
        height: h,
        width: w,
        states,
        labels,
        images,
    })
}

/// Area-filter resize of a greyscale image (`sh x sw`, row-major) to `dh x dw`: each output pixel
/// is the mean of the input over its footprint, partial pixels weighted by the covered fraction.
/// (A few lines for the test of the supersampled renderer; no image crate is needed elsewhere.)
pub fn area_resize(src: &[u8], sh: usize, sw: usize, dh: usize, dw: usize) -> Vec<f32> {
    fn weights(s: usize, d: usize) -> Vec<Vec<(usize, f64)>> {
        let scale = s as f64 / d as f64;
        (0..d)
            .map(|o| {
                let (a, b) = (o as f64 * scale, (o + 1) as f64 * scale);
                let mut v = Vec::new();
                let mut i = a.floor() as usize;
                while (i as f64) < b && i < s {
                    let lo = a.max(i as f64);
                    let hi = b.min(i as f64 + 1.0);
                    if hi > lo {
                        v.push((i, (hi - lo) / scale));
                    }
                    i += 1;
                }
                v
            })
            .collect()
    }
    let (wy, wx) = (weights(sh, dh), weights(sw, dw));
    let mut out = vec![0.0f32; dh * dw];
    for (oy, ry) in wy.iter().enumerate() {
        for (ox, rx) in wx.iter().enumerate() {
            let mut acc = 0.0f64;
            for &(iy, fy) in ry {
                for &(ix, fx) in rx {
                    acc += fy * fx * src[iy * sw + ix] as f64;
                }
            }
            out[oy * dw + ox] = acc as f32;
        }
    }
    out
}

/// Seeds of a CNN fit, derived from one base seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct CnnSeeds {
    /// Training poses.
    pub training: u64,
    /// Validation poses.
    pub validation: u64,
    /// Hold-out positions.
    pub holdout: u64,
    /// Patch sample and initial atoms (before `features.seed` is added).
    pub features: u64,
}

impl CnnSeeds {
    /// The seeds derived from `base` (tags 1-4).
    pub fn derive(base: u64) -> Self {
        Self {
            training: derived_seed(base, 1),
            validation: derived_seed(base, 2),
            holdout: derived_seed(base, 3),
            features: derived_seed(base, 4),
        }
    }
}

/// Rendered training and validation frames.
#[derive(Debug, Clone)]
pub struct DenseData {
    /// Training frames.
    pub train: PosedFrames,
    /// Validation frames.
    pub validation: PosedFrames,
    /// Wall time of the rendering (seconds).
    pub render_seconds: f64,
    /// The reference loop's centre, state units (the sectors' geometry).
    pub centre: [f64; 2],
}

/// Renders the dense training and validation frames of `settings` (`progress` once per frame).
pub fn dense_data(
    scene: &Scene,
    plant: &PlantToPose,
    settings: &CnnSettings,
    seeds: &CnnSeeds,
    speed: f64,
    progress: &(dyn Fn() + Sync),
) -> Result<DenseData, SimError> {
    settings.validate()?;
    let t = Instant::now();
    let camera = settings.camera.spec();
    let tp = dense_poses(
        scene,
        plant,
        &settings.data,
        settings.data.frames,
        seeds.training,
    );
    let vp = dense_poses(
        scene,
        plant,
        &settings.data,
        settings.validation_frames,
        seeds.validation,
    );
    let train = render_frames(scene, &camera, plant, &tp, speed, progress)?;
    let validation = render_frames(scene, &camera, plant, &vp, speed, progress)?;
    Ok(DenseData {
        train,
        validation,
        render_seconds: t.elapsed().as_secs_f64(),
        centre: scene
            .reference_loop()
            .in_state_units(plant.metres_per_unit)
            .0,
    })
}

/// Fits the map on `data` (dictionary, whitening, features, ridge with `lambda` chosen on the
/// validation frames).
pub fn fit_cnn(
    data: &DenseData,
    settings: &CnnSettings,
    seeds: &CnnSeeds,
) -> Result<ConvMapFit, SimError> {
    Ok(sightline_convfeat::fit_conv_map(
        &data.train.stack()?,
        &data.train.labels,
        &data.validation.stack()?,
        &data.validation.labels,
        LABELS.iter().map(|s| s.to_string()).collect(),
        &settings.map_settings(seeds.features),
        Some(SectorGeometry {
            outputs: [0, 1],
            centre: data.centre,
        }),
    )?)
}

/// Accuracy of a fitted map on posed frames (labels `p1, p2, cos, sin`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameAccuracy {
    /// Frames.
    pub frames: usize,
    /// RMS of the position error per axis, averaged over both axes, state units.
    pub position_rms: f64,
    /// Median of `||p_hat - p||_inf`, state units.
    pub position_inf_median: f64,
    /// 90 % quantile of `||p_hat - p||_inf`, state units.
    pub position_inf_q90: f64,
    /// Largest `||p_hat - p||_inf`, state units.
    pub position_inf_max: f64,
    /// RMS heading error of `atan2(sin_hat, cos_hat)`, degrees.
    pub heading_rms_degrees: f64,
    /// The mean predictor's RMS position error (each axis predicted by its mean over these
    /// frames), state units: what "learning nothing" scores.
    pub mean_predictor_position_rms: f64,
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Evaluates `map` on `frames`.
pub fn accuracy(map: &ConvMap, frames: &PosedFrames) -> Result<FrameAccuracy, SimError> {
    let y = map.predict_batch(&frames.images)?;
    let n = frames.len();
    let (mut se, mut he) = (0.0, 0.0);
    let mut inf = Vec::with_capacity(n);
    let mut mean = [0.0; 2];
    for l in frames.labels.chunks(4) {
        mean[0] += l[0] / n as f64;
        mean[1] += l[1] / n as f64;
    }
    let mut se_mean = 0.0;
    for (p, l) in y.chunks(4).zip(frames.labels.chunks(4)) {
        let e = [p[0] - l[0], p[1] - l[1]];
        se += e[0] * e[0] + e[1] * e[1];
        se_mean += (l[0] - mean[0]).powi(2) + (l[1] - mean[1]).powi(2);
        inf.push(e[0].abs().max(e[1].abs()));
        let dh = (p[3].atan2(p[2]) - l[3].atan2(l[2]) + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        he += dh * dh;
    }
    inf.sort_by(f64::total_cmp);
    Ok(FrameAccuracy {
        frames: n,
        position_rms: (se / (2 * n) as f64).sqrt(),
        position_inf_median: quantile(&inf, 0.5),
        position_inf_q90: quantile(&inf, 0.9),
        position_inf_max: inf.last().copied().unwrap_or(f64::NAN),
        heading_rms_degrees: (he / n as f64).sqrt().to_degrees(),
        mean_predictor_position_rms: (se_mean / (2 * n) as f64).sqrt(),
    })
}

/// What `sightline bench --cnn` measures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CnnBench {
    /// Features of one image at the working resolution, images per second on all cores (median
    /// of repeated passes over the training frames, one image per rayon task; wall clock).
    pub features_images_per_second: f64,
    /// The same passes per second of process CPU time (user + system, all threads): the rate
    /// of one core, so `threads * features_images_per_cpu_second` is what an idle machine with
    /// `threads` cores does, whatever else was running during the measurement.
    pub features_images_per_cpu_second: Option<f64>,
    /// Dictionary (patch sample + whitening + spherical k-means) + the features of the training
    /// and validation frames + ridge (with its `lambda` search) on the training frames, seconds
    /// (rendering not included).
    pub fit_seconds: f64,
    /// The fit's stages.
    pub fit_times: sightline_convfeat::FitTimes,
    /// Training frames of the fit.
    pub training_frames: usize,
    /// Validation frames of the fit.
    pub validation_frames: usize,
    /// Frames rendered per second (working resolution with supersampling, greyscale).
    pub render_frames_per_second: f64,
    /// Working resolution `(width, height)`.
    pub image: (u32, u32),
    /// Supersampling.
    pub supersample: u32,
    /// Filters `K`.
    pub filters: usize,
    /// Pooling grid.
    pub pooling: [usize; 2],
    /// Feature length.
    pub feature_len: usize,
    /// Threads.
    pub threads: usize,
    /// The fitted map on the validation frames.
    pub validation: FrameAccuracy,
    /// The machine's load average when the bench ended (`/proc/loadavg`), if readable.
    pub load_average: Option<String>,
}

/// CPU time of this process (user + system, all threads) in seconds, from `/proc/self/stat`
/// (clock ticks of 1/100 s), if readable.
pub fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which is in parentheses and may contain spaces).
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let (u, s): (f64, f64) = (f.get(11)?.parse().ok()?, f.get(12)?.parse().ok()?);
    Some((u + s) / 100.0)
}

/// The machine's load average (`/proc/loadavg`), if readable.
pub fn load_average() -> Option<String> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .map(|s| s.trim().to_string())
}

/// `sightline bench --cnn`: renders the dense frames of `settings` on the default scene (timed
/// separately), times the features over the training frames (`repeats` passes) and one whole
/// fit.
pub fn bench_cnn(settings: &CnnSettings, repeats: usize) -> Result<CnnBench, SimError> {
    let scene = Scene::generate(0, &SceneSettings::default())?;
    let plant = PlantToPose::default();
    let seeds = CnnSeeds::derive(0);
    let data = dense_data(&scene, &plant, settings, &seeds, 1.0, &|| {})?;
    let render_fps =
        (data.train.len() + data.validation.len()) as f64 / data.render_seconds.max(1e-9);
    let fit = fit_cnn(&data, settings, &seeds)?;
    let ex = fit.map.extractor();
    let images = &data.train.images;
    // Warm-up pass, then `repeats` timed passes (wall and process CPU time).
    let mut checksum = ex.extract_batch(images)?[0] as f64;
    let (mut wall, mut cpu) = (Vec::new(), Vec::new());
    for _ in 0..repeats.max(1) {
        let (t, c0) = (Instant::now(), process_cpu_seconds());
        let f = ex.extract_batch(images)?;
        let dt = t.elapsed().as_secs_f64();
        checksum += f[f.len() / 2] as f64;
        wall.push(data.train.len() as f64 / dt);
        if let (Some(a), Some(b)) = (c0, process_cpu_seconds()) {
            cpu.push(data.train.len() as f64 / (b - a).max(1e-9));
        }
    }
    std::hint::black_box(checksum);
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied()
    };
    let validation = accuracy(&fit.map, &data.validation)?;
    Ok(CnnBench {
        features_images_per_second: median(wall).unwrap_or(f64::NAN),
        features_images_per_cpu_second: median(cpu),
        fit_seconds: fit.times.total,
        fit_times: fit.times,
        training_frames: data.train.len(),
        validation_frames: data.validation.len(),
        render_frames_per_second: render_fps,
        image: (settings.camera.width, settings.camera.height),
        supersample: settings.camera.supersample,
        filters: fit.map.extractor().filters(),
        pooling: settings.features.pooling,
        feature_len: fit.map.extractor().feature_len(),
        threads: rayon::current_num_threads(),
        validation,
        load_average: load_average(),
    })
}

/// One row of the filter-count table: the error profile of a map with `K` filters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FilterRow {
    /// `K`.
    pub filters: usize,
    /// Feature length `K R C`.
    pub feature_len: usize,
    /// Validation frames (headings spread as in training).
    pub validation: FrameAccuracy,
    /// Per distance bin: `(bin upper edge, test frames, median, max)` of `||p_hat - p||_inf`,
    /// state units; distance = inf-norm distance to the nearest training position.
    pub profile: Vec<(f64, usize, f64, f64)>,
    /// Fit time (seconds).
    pub fit_seconds: f64,
}

/// The error profile against the distance to the training data for each `K` of `filters`: one
/// set of dense frames, `test_frames` test positions uniform in `[-view_band, view_band]` around
/// the loop (rendered at the tangent heading), binned by distance to the nearest training
/// position with bins of width `bin` (state units).
pub fn filter_table(
    settings: &CnnSettings,
    filters: &[usize],
    test_frames: usize,
    view_band: f64,
    bin: f64,
) -> Result<Vec<FilterRow>, SimError> {
    let scene = Scene::generate(0, &SceneSettings::default())?;
    let plant = PlantToPose::default();
    let seeds = CnnSeeds::derive(0);
    let data = dense_data(&scene, &plant, settings, &seeds, 1.0, &|| {})?;
    let (centre, radius) = scene.reference_loop().in_state_units(plant.metres_per_unit);
    let mut rng = ChaCha8Rng::seed_from_u64(derived_seed(0, 5));
    let poses: Vec<Pose> = (0..test_frames)
        .map(|_| {
            let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let rho = radius + rng.random_range(-view_band..=view_band);
            let p = [centre[0] + rho * phi.sin(), centre[1] - rho * phi.cos()];
            Pose::new(
                p[0] * plant.metres_per_unit,
                p[1] * plant.metres_per_unit,
                phi,
            )
        })
        .collect();
    let test = render_frames(&scene, &settings.camera.spec(), &plant, &poses, 1.0, &|| {})?;
    let pts: Vec<Vec<f64>> = data.train.states.iter().map(|x| vec![x[0], x[2]]).collect();
    let zeros = vec![vec![0.0; 2]; pts.len()];
    let index = sightline_robust::ErrorDataset::new(&pts, &zeros, sightline_robust::Norm::Inf)?;
    let dist: Vec<f64> = test
        .states
        .iter()
        .map(|x| index.nearest(&[x[0], x[2]]).map(|n| n.distance))
        .collect::<Result<_, _>>()?;
    let nbins = (dist.iter().fold(0.0f64, |m, d| m.max(*d)) / bin).floor() as usize + 1;
    let mut rows = Vec::new();
    for &k in filters {
        let mut s = settings.clone();
        s.features.filters = k;
        let fit = fit_cnn(&data, &s, &seeds)?;
        let y = fit.map.predict_batch(&test.images)?;
        let mut bins: Vec<Vec<f64>> = vec![Vec::new(); nbins];
        for ((p, l), d) in y.chunks(4).zip(test.labels.chunks(4)).zip(&dist) {
            let e = (p[0] - l[0]).abs().max((p[1] - l[1]).abs());
            bins[((d / bin).floor() as usize).min(nbins - 1)].push(e);
        }
        let profile = bins
            .iter_mut()
            .enumerate()
            .map(|(i, v)| {
                v.sort_by(f64::total_cmp);
                (
                    (i + 1) as f64 * bin,
                    v.len(),
                    quantile(v, 0.5),
                    v.last().copied().unwrap_or(f64::NAN),
                )
            })
            .collect();
        rows.push(FilterRow {
            filters: k,
            feature_len: fit.map.extractor().feature_len(),
            validation: accuracy(&fit.map, &data.validation)?,
            profile,
            fit_seconds: fit.times.total,
        });
    }
    Ok(rows)
}

/// A map's position error split along the loop (`along`: the tangent at the true position's
/// phase) and across it (`cross`: the outward normal), in metres, plus the heading error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorSplit {
    /// Frames.
    pub frames: usize,
    /// RMS of the along-track error, metres.
    pub along_rms_m: f64,
    /// RMS of the cross-track error, metres.
    pub cross_rms_m: f64,
    /// Median `|along|`, metres.
    pub along_median_m: f64,
    /// Median `|cross|`, metres.
    pub cross_median_m: f64,
    /// RMS heading error, degrees.
    pub heading_rms_degrees: f64,
    /// `||p_hat - p||_inf`: median, 90 % quantile, largest, metres.
    pub inf_m: [f64; 3],
    /// Median `||p_hat - p||_inf` per eighth of the loop (arc `a` covers phases
    /// `[a, a + 1) * 45` degrees from the loop's start), metres.
    pub inf_median_by_arc_m: Vec<f64>,
}

/// The split of `predictions` (`n x 4`) against `frames` on a loop centred at `centre`.
pub fn error_split(
    predictions: &[f64],
    frames: &PosedFrames,
    centre: [f64; 2],
    metres_per_unit: f64,
) -> ErrorSplit {
    let mut along = Vec::new();
    let mut cross = Vec::new();
    let mut inf = Vec::new();
    let mut arcs: Vec<Vec<f64>> = vec![Vec::new(); 8];
    let mut he = 0.0;
    for (p, l) in predictions.chunks(4).zip(frames.labels.chunks(4)) {
        let e = [p[0] - l[0], p[1] - l[1]];
        let phi = loop_phase([l[0], l[1]], centre);
        let (sn, cs) = phi.sin_cos();
        // Tangent (cos, sin) of the counter-clockwise loop; outward normal (sin, -cos).
        along.push((e[0] * cs + e[1] * sn) * metres_per_unit);
        cross.push((e[0] * sn - e[1] * cs) * metres_per_unit);
        let i = e[0].abs().max(e[1].abs()) * metres_per_unit;
        inf.push(i);
        let a =
            ((phi.rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU * 8.0) as usize).min(7);
        arcs[a].push(i);
        let dh = (p[3].atan2(p[2]) - l[3].atan2(l[2]) + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        he += dh * dh;
    }
    let n = inf.len();
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
    let median_abs = |v: &[f64]| {
        let mut a: Vec<f64> = v.iter().map(|x| x.abs()).collect();
        a.sort_by(f64::total_cmp);
        quantile(&a, 0.5)
    };
    let (along_rms_m, cross_rms_m) = (rms(&along), rms(&cross));
    let (along_median_m, cross_median_m) = (median_abs(&along), median_abs(&cross));
    inf.sort_by(f64::total_cmp);
    ErrorSplit {
        frames: n,
        along_rms_m,
        cross_rms_m,
        along_median_m,
        cross_median_m,
        heading_rms_degrees: (he / n.max(1) as f64).sqrt().to_degrees(),
        inf_m: [
            quantile(&inf, 0.5),
            quantile(&inf, 0.9),
            inf.last().copied().unwrap_or(f64::NAN),
        ],
        inf_median_by_arc_m: arcs.iter().map(|v| median_abs(v)).collect(),
    }
}

/// One readout of [`diagnose_cnn`]: fitted on `training_frames` (an evenly strided subset of
/// the training frames), evaluated on them, on the validation frames and on the hold-out
/// positions (tangent heading).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagnosisRow {
    /// `linear` (the paper's single linear map) or `sectors S` (the piecewise readout).
    pub readout: String,
    /// Training frames of the fit.
    pub training_frames: usize,
    /// On its own training frames.
    pub training: ErrorSplit,
    /// On the validation frames (headings spread as in training).
    pub validation: ErrorSplit,
    /// On the hold-out positions at the tangent heading.
    pub holdout: ErrorSplit,
    /// Seconds of the readout fit.
    pub fit_seconds: f64,
}

/// The slope ratio `max ||e(x) - e(x_d)||_inf / ||x - x_d||_inf` over lattice points `x` within
/// `radius` of training positions `x_d`, with the lattice point's heading taken two ways.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeadingSlopeCheck {
    /// Ball radius `r` (state units).
    pub radius: f64,
    /// Lattice spacing (state units).
    pub spacing: f64,
    /// Training positions `x_d` (tangent heading).
    pub centres: usize,
    /// Lattice points evaluated.
    pub lattice_points: usize,
    /// `S_hat` with the heading of the nearest training position (the pipeline's rule).
    pub slope_nearest_heading: f64,
    /// `S_hat` with the loop's tangent at the lattice point's own phase (a smooth heading).
    pub slope_tangent_heading: f64,
    /// Largest heading difference between the two rules over the lattice, degrees.
    pub max_heading_difference_degrees: f64,
    /// Median over the lattice points of the ratio at the nearest `x_d`, both rules.
    pub median_ratio: [f64; 2],
    /// The pairs `(distance, ||e(x) - e(x_d)||_inf)` (state units) of the five largest ratios
    /// (nearest-heading rule).
    pub worst: Vec<(f64, f64)>,
}

/// What `sightline bench --cnn --cnn-diagnose` measures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CnnDiagnosis {
    /// Filters, pooling, features.
    pub filters: usize,
    /// Pooling grid.
    pub pooling: [usize; 2],
    /// Feature length.
    pub feature_len: usize,
    /// Rows: the linear map and the sectors at each training size, then other sector counts.
    pub rows: Vec<DiagnosisRow>,
    /// The heading rule of the error oracle against the slope (both maps).
    pub heading_check: Vec<(String, HeadingSlopeCheck)>,
    /// Load average at the end.
    pub load_average: Option<String>,
}

fn strided(frames: &PosedFrames, stride: usize) -> Vec<usize> {
    (0..frames.len()).step_by(stride.max(1)).collect()
}

fn rows_of(features: &[f32], m: usize, rows: &[usize]) -> Vec<f32> {
    let mut out = Vec::with_capacity(rows.len() * m);
    for &i in rows {
        out.extend_from_slice(&features[i * m..(i + 1) * m]);
    }
    out
}

fn frames_of(frames: &PosedFrames, rows: &[usize]) -> PosedFrames {
    let len = frames.height * frames.width;
    PosedFrames {
        height: frames.height,
        width: frames.width,
        states: rows.iter().map(|&i| frames.states[i]).collect(),
        labels: rows
            .iter()
            .flat_map(|&i| frames.labels[4 * i..4 * i + 4].iter().copied())
            .collect(),
        images: rows
            .iter()
            .flat_map(|&i| frames.images[i * len..(i + 1) * len].iter().copied())
            .collect(),
    }
}

/// `sightline bench --cnn --cnn-diagnose`: one set of dense frames and one dictionary; the
/// linear readout and the piecewise readout (`settings.sectors`, the default's when off) fitted on
/// 1/10, 1/3 and all of the training frames, the sector counts of `sector_counts` on all of
/// them; each evaluated on its training frames, the validation frames and `holdout` positions
/// at the tangent heading, with the error split along and across the loop. Then the slope
/// check of the error oracle's heading rule (see [`HeadingSlopeCheck`]) around `slope_centres`
/// training positions at radius `r = 0.1`.
pub fn diagnose_cnn(
    settings: &CnnSettings,
    sector_counts: &[usize],
    slope_centres: usize,
) -> Result<CnnDiagnosis, SimError> {
    use sightline_convfeat::{fit_readout, fit_sector_readout, FeatureRows};
    let scene = Scene::generate(0, &SceneSettings::default())?;
    let plant = PlantToPose::default();
    let mpu = plant.metres_per_unit;
    let seeds = CnnSeeds::derive(0);
    let data = dense_data(&scene, &plant, settings, &seeds, 1.0, &|| {})?;
    let mut s0 = settings.clone();
    s0.sectors.count = 0;
    let fit = fit_cnn(&data, &s0, &seeds)?;
    let ex = fit.map.extractor();
    let m = ex.feature_len();
    let centre = data.centre;
    let hold_poses = dense_poses(
        &scene,
        &plant,
        &settings.data,
        settings.holdout_frames,
        seeds.holdout,
    );
    let hold_poses: Vec<Pose> = hold_poses
        .iter()
        .map(|p| {
            let q = plant.state_position(p);
            Pose::new(p.x, p.y, loop_phase(q, centre))
        })
        .collect();
    let cam = settings.camera.spec();
    let hold = render_frames(&scene, &cam, &plant, &hold_poses, 1.0, &|| {})?;
    let ft = ex.extract_batch(&data.train.images)?;
    let fv = ex.extract_batch(&data.validation.images)?;
    let fh = ex.extract_batch(&hold.images)?;
    let geometry = SectorGeometry {
        outputs: [0, 1],
        centre,
    };
    let base_sectors = if settings.sectors.count > 0 {
        settings.sectors.clone()
    } else {
        CnnSettings::default().sectors
    };
    let mut plan: Vec<(usize, usize)> = vec![
        (10, 0),
        (10, base_sectors.count),
        (3, 0),
        (3, base_sectors.count),
        (1, 0),
        (1, base_sectors.count),
    ];
    for &c in sector_counts {
        if c != base_sectors.count && c > 0 {
            plan.push((1, c));
        }
    }
    let mut rows = Vec::new();
    let mut full_sector_map = None;
    for (stride, count) in plan {
        let idx = strided(&data.train, stride);
        let sub = frames_of(&data.train, &idx);
        let fx = rows_of(&ft, m, &idx);
        let t = Instant::now();
        let lin = fit_readout(
            &FeatureRows {
                values: &fx,
                dim: m,
            },
            &sub.labels,
            &FeatureRows {
                values: &fv,
                dim: m,
            },
            &data.validation.labels,
            4,
            &settings.readout,
        )?;
        let mut map = ConvMap::new(
            ex.clone(),
            lin.readout,
            LABELS.iter().map(|s| s.to_string()).collect(),
        )?;
        let label = if count == 0 {
            "linear".to_string()
        } else {
            let mut ss = base_sectors.clone();
            ss.count = count;
            let (sec, _) = fit_sector_readout(
                &FeatureRows {
                    values: &fx,
                    dim: m,
                },
                &sub.labels,
                &FeatureRows {
                    values: &fv,
                    dim: m,
                },
                &data.validation.labels,
                4,
                geometry,
                &ss,
            )?;
            map = map.with_sectors(sec)?;
            format!("sectors {count}")
        };
        let fit_seconds = t.elapsed().as_secs_f64();
        let split =
            |f: &[f32], fr: &PosedFrames| error_split(&map.readout_batch(f), fr, centre, mpu);
        rows.push(DiagnosisRow {
            readout: label,
            training_frames: idx.len(),
            training: split(&fx, &sub),
            validation: split(&fv, &data.validation),
            holdout: split(&fh, &hold),
            fit_seconds,
        });
        if stride == 1 && count == base_sectors.count {
            full_sector_map = Some(map);
        }
    }
    let mut heading_check = Vec::new();
    let linear_full = fit.map.clone();
    for (name, map) in [("linear", Some(linear_full)), ("sectors", full_sector_map)] {
        if let Some(map) = map {
            heading_check.push((
                name.to_string(),
                heading_slope_check(&scene, &plant, settings, &data, &map, slope_centres, 0.1)?,
            ));
        }
    }
    Ok(CnnDiagnosis {
        filters: ex.filters(),
        pooling: settings.features.pooling,
        feature_len: m,
        rows,
        heading_check,
        load_average: load_average(),
    })
}

/// The check of [`HeadingSlopeCheck`]: `centres` training positions (evenly strided, tangent
/// heading, as the run's `x_d`), a lattice of spacing `r / 4` (as the run's) over the union of
/// their balls, each lattice point rendered at the heading of its nearest centre and at its own
/// tangent heading.
pub fn heading_slope_check(
    scene: &Scene,
    plant: &PlantToPose,
    settings: &CnnSettings,
    data: &DenseData,
    map: &ConvMap,
    centres: usize,
    radius: f64,
) -> Result<HeadingSlopeCheck, SimError> {
    let centre = data.centre;
    let mpu = plant.metres_per_unit;
    let stride = data.train.len().div_ceil(centres.max(1));
    let xd: Vec<Position> = data
        .train
        .states
        .iter()
        .step_by(stride)
        .map(|x| [x[0], x[2]])
        .collect();
    let h = radius / 4.0;
    // The lattice points of the union of the balls (integer coordinates, deduplicated).
    let mut keys = std::collections::BTreeSet::new();
    for p in &xd {
        let (i0, i1) = (
            ((p[0] - radius) / h).ceil() as i64,
            ((p[0] + radius) / h).floor() as i64,
        );
        let (j0, j1) = (
            ((p[1] - radius) / h).ceil() as i64,
            ((p[1] + radius) / h).floor() as i64,
        );
        for i in i0..=i1 {
            for j in j0..=j1 {
                keys.insert((i, j));
            }
        }
    }
    let lattice: Vec<Position> = keys
        .iter()
        .map(|&(i, j)| [i as f64 * h, j as f64 * h])
        .collect();
    let nearest = |p: &Position| -> usize {
        let mut best = (0, f64::INFINITY);
        for (k, q) in xd.iter().enumerate() {
            let d = (p[0] - q[0]).abs().max((p[1] - q[1]).abs());
            if d < best.1 {
                best = (k, d);
            }
        }
        best.0
    };
    let near: Vec<usize> = lattice.par_iter().map(nearest).collect();
    let pose = |p: &Position, yaw: f64| Pose::new(p[0] * mpu, p[1] * mpu, yaw);
    let cam = settings.camera.spec();
    let centre_poses: Vec<Pose> = xd.iter().map(|p| pose(p, loop_phase(*p, centre))).collect();
    let a_poses: Vec<Pose> = lattice
        .iter()
        .zip(&near)
        .map(|(p, &k)| pose(p, loop_phase(xd[k], centre)))
        .collect();
    let b_poses: Vec<Pose> = lattice
        .iter()
        .map(|p| pose(p, loop_phase(*p, centre)))
        .collect();
    let max_dh = lattice
        .iter()
        .zip(&near)
        .map(|(p, &k)| {
            let d = (loop_phase(*p, centre) - loop_phase(xd[k], centre) + std::f64::consts::PI)
                .rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            d.abs().to_degrees()
        })
        .fold(0.0, f64::max);
    let err = |poses: &[Pose]| -> Result<Vec<[f64; 2]>, SimError> {
        let fr = render_frames(scene, &cam, plant, poses, 1.0, &|| {})?;
        let y = map.predict_batch(&fr.images)?;
        Ok(y.chunks(4)
            .zip(fr.labels.chunks(4))
            .map(|(p, l)| [p[0] - l[0], p[1] - l[1]])
            .collect())
    };
    let ed = err(&centre_poses)?;
    let ea = err(&a_poses)?;
    let eb = err(&b_poses)?;
    let mut out = [0.0f64; 2];
    let mut med = [Vec::new(), Vec::new()];
    let mut worst: Vec<(f64, f64, f64)> = Vec::new();
    for (li, p) in lattice.iter().enumerate() {
        for (k, q) in xd.iter().enumerate() {
            let d = (p[0] - q[0]).abs().max((p[1] - q[1]).abs());
            if d > radius || d < 1e-12 {
                continue;
            }
            for (r, e) in [(0usize, &ea), (1, &eb)] {
                let de = (e[li][0] - ed[k][0]).abs().max((e[li][1] - ed[k][1]).abs());
                out[r] = out[r].max(de / d);
                if k == near[li] {
                    med[r].push(de / d);
                }
                if r == 0 {
                    worst.push((de / d, d, de));
                }
            }
        }
    }
    worst.sort_by(|a, b| b.0.total_cmp(&a.0));
    worst.truncate(5);
    for v in &mut med {
        v.sort_by(f64::total_cmp);
    }
    Ok(HeadingSlopeCheck {
        radius,
        spacing: h,
        centres: xd.len(),
        lattice_points: lattice.len(),
        slope_nearest_heading: out[0],
        slope_tangent_heading: out[1],
        max_heading_difference_degrees: max_dh,
        median_ratio: [quantile(&med[0], 0.5), quantile(&med[1], 0.5)],
        worst: worst.iter().map(|w| (w.1, w.2)).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> Scene {
        Scene::generate(0, &SceneSettings::default()).unwrap()
    }

    #[test]
    fn supersampled_small_render_agrees_with_resized_full_frame() {
        let scene = scene();
        let plant = PlantToPose::default();
        let poses = dense_poses(&scene, &plant, &DenseDataSettings::default(), 3, 11);
        let (w, h) = (64usize, 48usize);
        let full = CameraSpec::carla_dashboard(800, 600);
        // The same field of view on a 12.5x coarser pixel grid. `carla_dashboard` puts the
        // principal point at pixel (W/2, H/2) (pixel centres at integers), i.e. half a pixel
        // right of and below the image's centre at every size; the grid of the resized frame is
        // aligned with the full frame's edges, so its principal point is at
        // (800/2 + 0.5) / 12.5 - 0.5 = 31.54 (a 0.46-pixel shift from 32).
        let mut small = CameraSpec::carla_dashboard(w as u32, h as u32).with_supersample(4);
        let k = w as f64 / 800.0;
        small.cx = (full.cx + 0.5) * k - 0.5;
        small.cy = (full.cy + 0.5) * k - 0.5;
        for pose in &poses {
            let a = sightline_scene::render(&scene, &small, pose)
                .unwrap()
                .grey();
            let big = sightline_scene::render(&scene, &full, pose).unwrap().grey();
            let b = area_resize(&big, 600, 800, h, w);
            let mad: f64 = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (*x as f64 - *y as f64).abs())
                .sum::<f64>()
                / (w * h) as f64;
            let range =
                b.iter().fold(0.0f32, |m, v| m.max(*v)) - b.iter().fold(255.0f32, |m, v| m.min(*v));
            // A few grey levels on average (out of a range of about 200): 16 samples per pixel
            // against the 156 of the area filter, plus the u8 rounding of both.
            assert!(mad < 4.0, "mean absolute difference {mad} (range {range})");
            assert!(range > 50.0);
        }
    }

    #[test]
    fn area_resize_averages_blocks() {
        let src: Vec<u8> = (0..16).map(|i| (i * 10) as u8).collect();
        let out = area_resize(&src, 4, 4, 2, 2);
        // Independent: the 2x2 block means.
        assert_eq!(out, vec![25.0, 45.0, 105.0, 125.0]);
        // Non-integer factor: 3 -> 2 weights pixel 1 half into each output.
        let row: Vec<u8> = vec![0, 100, 200];
        let out = area_resize(&row, 1, 3, 1, 2);
        assert!((out[0] - 100.0 / 3.0).abs() < 1e-4 && (out[1] - 500.0 / 3.0).abs() < 1e-4);
    }

    #[test]
    fn dense_poses_stay_in_the_band_and_npz_round_trips() {
        let scene = scene();
        let plant = PlantToPose::default();
        let s = DenseDataSettings::default();
        let lp = scene.reference_loop();
        let poses = dense_poses(&scene, &plant, &s, 40, 5);
        let spread = s.heading_spread_degrees.to_radians();
        for p in &poses {
            let r = ((p.x - lp.centre[0]).powi(2) + (p.y - lp.centre[1]).powi(2)).sqrt();
            assert!((r - lp.radius).abs() <= s.band * plant.metres_per_unit + 1e-9);
            // The heading is within the spread of the tangent at the pose's own phase.
            let pos = plant.state_position(p);
            let (c, _) = lp.in_state_units(plant.metres_per_unit);
            let d = (p.yaw - loop_phase(pos, c) + std::f64::consts::PI)
                .rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            assert!(d.abs() <= spread + 1e-9, "heading offset {d}");
        }
        let cam = CameraSpec::carla_dashboard(16, 12);
        let frames = render_frames(&scene, &cam, &plant, &poses[..5], 0.3, &|| {}).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.npz");
        frames.save_npz(&path).unwrap();
        assert_eq!(PosedFrames::load_npz(&path).unwrap(), frames);
        // The state's heading equals the label's heading.
        for (x, l) in frames.states.iter().zip(frames.labels.chunks(4)) {
            assert!((x[3].atan2(x[1]) - l[3].atan2(l[2])).abs() < 1e-12);
        }
        // A file with the wrong shapes is refused, naming what is expected.
        std::fs::write(&path, b"not a zip").unwrap();
        let e = PosedFrames::load_npz(&path).unwrap_err().to_string();
        assert!(e.contains("images (N,H,W) uint8"), "{e}");
    }

    /// A known offset along and across the loop is recovered by the split (the tangent and the
    /// normal written independently here from the loop's parametrisation).
    #[test]
    fn error_split_separates_along_and_across_the_loop() {
        let centre = [0.0, 1.0];
        let n = 16;
        let mut labels = Vec::new();
        let mut pred = Vec::new();
        for i in 0..n {
            let phi = std::f64::consts::TAU * (i as f64 + 0.5) / n as f64;
            // The loop centre + (sin phi, -cos phi); d/dphi = (cos phi, sin phi).
            let p = [centre[0] + phi.sin(), centre[1] - phi.cos()];
            labels.extend_from_slice(&[p[0], p[1], phi.cos(), phi.sin()]);
            let (a, c) = (0.01, -0.002);
            let q = [
                p[0] + a * phi.cos() + c * phi.sin(),
                p[1] + a * phi.sin() - c * phi.cos(),
            ];
            let h = phi + 0.01;
            pred.extend_from_slice(&[q[0], q[1], h.cos(), h.sin()]);
        }
        let frames = PosedFrames {
            height: 0,
            width: 0,
            states: vec![[0.0; 4]; n],
            labels,
            images: Vec::new(),
        };
        let e = error_split(&pred, &frames, centre, 40.0);
        assert!((e.along_rms_m - 0.4).abs() < 1e-9, "{e:?}");
        assert!((e.cross_rms_m - 0.08).abs() < 1e-9, "{e:?}");
        assert!((e.heading_rms_degrees - 0.01f64.to_degrees()).abs() < 1e-6);
        assert_eq!(e.inf_median_by_arc_m.len(), 8);
        // Two frames per eighth of the loop.
        assert!(e.inf_median_by_arc_m.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn tangent_state_heads_along_the_loop() {
        // Independent: on the circle through the origin centred at (0, 1), the tangent at the
        // origin is +x, at (1, 1) it is +y, at (0, 2) it is -x.
        let c = [0.0, 1.0];
        for (p, h) in [
            ([0.0, 0.0], 0.0f64),
            ([1.0, 1.0], 90.0),
            ([0.0, 2.0], 180.0),
        ] {
            let x = tangent_state(p, c, 2.0);
            let (s, co) = h.to_radians().sin_cos();
            assert!((x[1] - 2.0 * co).abs() < 1e-12 && (x[3] - 2.0 * s).abs() < 1e-12);
            assert_eq!([x[0], x[2]], p);
        }
    }

    /// A small dataset (32 x 24, 1,200 frames, K = 16): the fitted map beats the mean predictor
    /// by a wide margin on fresh frames, and the features (hence the predictions) are identical
    /// for 1 and 2 threads.
    #[test]
    fn small_fit_beats_the_mean_predictor_and_is_thread_count_independent() {
        let scene = scene();
        let plant = PlantToPose::default();
        let mut s = CnnSettings {
            camera: WorkingCamera {
                width: 32,
                height: 24,
                supersample: 1,
            },
            ..CnnSettings::default()
        };
        s.data.frames = 1200;
        s.validation_frames = 300;
        s.features.filters = 16;
        s.features.dictionary_patches = 20_000;
        let seeds = CnnSeeds::derive(3);
        let data = dense_data(&scene, &plant, &s, &seeds, 1.0, &|| {}).unwrap();
        let fit = fit_cnn(&data, &s, &seeds).unwrap();
        let test_poses = dense_poses(&scene, &plant, &s.data, 300, seeds.holdout);
        let test =
            render_frames(&scene, &s.camera.spec(), &plant, &test_poses, 1.0, &|| {}).unwrap();
        let acc = accuracy(&fit.map, &test).unwrap();
        // Printed for the record (`--nocapture`); the margin below is the claim.
        println!("{acc:?}");
        assert!(
            acc.position_rms < 0.25 * acc.mean_predictor_position_rms,
            "{acc:?}"
        );
        assert!(acc.mean_predictor_position_rms > 0.5, "{acc:?}");
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| {
                    let f = fit.map.extractor().extract_batch(&test.images).unwrap();
                    let y = fit.map.predict_batch(&test.images).unwrap();
                    (
                        f.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        y.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    )
                })
        };
        let (a, b) = (run(1), run(2));
        assert_eq!(a, b);
        // The features are not trivially constant.
        assert!(a.0.iter().any(|&v| v != a.0[0]));
    }
}
