//! The convolutional perception map on the dashboard camera (Figure 3(c)): dense posed training
//! frames around the reference loop, the Coates and Ng features of `sightline-convfeat`, a ridge
//! readout to position and heading, and its offline error profile.
//!
//! # Training data
//! The paper: "For the CNN, we collect a dense set of training examples around the reference".
//! Frame `i` of `N` ([`DenseDataSettings`]) is taken at the reference loop's phase
//! `phi_i = 2 pi (i + u_i) / N` (stratified, so the loop is covered evenly), displaced sideways
//! by `d_i ~ U[-band, band]` (state units, along the loop's outward normal) with heading
//! `phi_i + h_i`, `h_i ~ U[-spread, spread]` (the tangent plus a spread); `u_i, d_i, h_i` come from
//! `ChaCha8Rng::seed_from_u64(seed)` on stream `i`. The state is
//! `[p1, s cos(heading), p2, s sin(heading)]` (speed `s` only fixes the heading through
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

use ndarray::{Array2, Array3};
use ndarray_npy::{NpzReader, NpzWriter};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sightline_convfeat::{ConvMapSettings, ImageStack};
use sightline_scene::{render_into, CameraSpec, Frame, PlantToPose, Pose, Scene, SceneSettings};

use crate::error::{invalid, SimError};

fn scene_err(e: sightline_scene::SceneError) -> SimError {
    SimError::Stage {
        stage: "scene",
        message: e.to_string(),
    }
}

/// How the dense training frames are drawn (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DenseDataSettings {
    /// Number of frames `N` \[30000\].
    pub frames: usize,
    /// Half-width of the band around the loop, state units \[0.1\] (4 m at 40 m per unit).
    pub band: f64,
    /// Half-width of the heading spread around the tangent, degrees \[10\].
    pub heading_spread_degrees: f64,
    /// Speed of the training states, state units per second \[0.3\] (sets only the heading).
    pub speed: f64,
    /// Seed.
    pub seed: u64,
}

impl Default for DenseDataSettings {
    fn default() -> Self {
        Self {
            frames: 30_000,
            band: 0.1,
            heading_spread_degrees: 10.0,
            speed: 0.3,
            seed: 0,
        }
    }
}

impl DenseDataSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.frames < 2 {
            return Err(invalid("cnn.data.frames", self.frames, "an integer >= 2"));
        }
        if !(self.band.is_finite() && self.band >= 0.0) {
            return Err(invalid("cnn.data.band", self.band, "a finite number >= 0"));
        }
        if !(self.heading_spread_degrees.is_finite()
            && (0.0..=90.0).contains(&self.heading_spread_degrees))
        {
            return Err(invalid(
                "cnn.data.heading_spread_degrees",
                self.heading_spread_degrees,
                "a number in [0, 90]",
            ));
        }
        if !(self.speed.is_finite() && self.speed > 0.0) {
            return Err(invalid("cnn.data.speed", self.speed, "a finite number > 0"));
        }
        Ok(())
    }
}

/// The camera of the map: CARLA's dashboard camera at the working resolution, supersampled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorkingCamera {
    /// Width in pixels \[64\].
    pub width: u32,
    /// Height in pixels \[48\].
    pub height: u32,
    /// Samples per pixel and axis \[2\].
    pub supersample: u32,
    /// Seed of the procedural town \[0\].
    pub scene_seed: u64,
}

impl Default for WorkingCamera {
    fn default() -> Self {
        Self {
            width: 64,
            height: 48,
            supersample: 2,
            scene_seed: 0,
        }
    }
}

impl WorkingCamera {
    /// The camera spec (validated).
    pub fn spec(&self) -> Result<CameraSpec, SimError> {
        let c =
            CameraSpec::carla_dashboard(self.width, self.height).with_supersample(self.supersample);
        c.validate().map_err(scene_err)?;
        Ok(c)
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

/// The state and label of a pose (metres, radians) for a plant scale.
pub fn state_of_pose(pose: &Pose, plant: &PlantToPose, speed: f64) -> ([f64; 4], [f64; 4]) {
    let p = plant.state_position(pose);
    let (s, c) = pose.yaw.sin_cos();
    ([p[0], speed * c, p[1], speed * s], [p[0], p[1], c, s])
}

/// The dense training poses (module docs).
pub fn dense_poses(scene: &Scene, plant: &PlantToPose, settings: &DenseDataSettings) -> Vec<Pose> {
    let lp = scene.reference_loop();
    let n = settings.frames;
    let spread = settings.heading_spread_degrees.to_radians();
    (0..n)
        .map(|i| {
            let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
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
            let phi = std::f64::consts::TAU * (i as f64 + u) / n as f64;
            let on = lp.pose_at_phase(phi);
            let (s, c) = phi.sin_cos();
            let off = d * plant.metres_per_unit;
            Pose::new(on.x + off * s, on.y - off * c, phi + h)
        })
        .collect()
}

/// Renders greyscale frames of `poses` with `camera` (parallel over frames; each frame is
/// byte-identical for any thread count, as the renderer's are).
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
                render_into(scene, camera, pose, frame).map_err(scene_err)?;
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

/// Settings of the CNN map experiment's data and map.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CnnMapSettings {
    /// The map's camera.
    pub camera: WorkingCamera,
    /// The scene.
    pub scene: SceneSettings,
    /// Plant to pose.
    pub plant: PlantToPose,
    /// Dense training data.
    pub data: DenseDataSettings,
    /// Validation frames (drawn like the training frames, another seed) \[3000\].
    #[serde(default = "default_validation")]
    pub validation_frames: usize,
    /// Features and readout.
    pub map: ConvMapSettings,
}

fn default_validation() -> usize {
    3000
}

/// What `sightline bench --cnn` measures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CnnBench {
    /// Features of one image at the working resolution, images per second on all cores (median
    /// of repeated passes over the frames).
    pub features_images_per_second: f64,
    /// Dictionary + whitening + features + ridge (with its `lambda` search) on the training
    /// frames, seconds (rendering not included).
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
    /// Held-out (validation) RMS position error of the fitted map, state units.
    pub validation_position_rms: f64,
    /// The machine's load average when the bench ended (`/proc/loadavg`), if readable.
    pub load_average: Option<String>,
}

/// Renders the dense training and validation frames of `settings`.
pub fn dense_data(
    settings: &CnnMapSettings,
    progress: &(dyn Fn() + Sync),
) -> Result<(PosedFrames, PosedFrames), SimError> {
    settings.data.validate()?;
    if settings.validation_frames < 2 {
        return Err(invalid(
            "cnn.validation_frames",
            settings.validation_frames,
            "an integer >= 2",
        ));
    }
    let scene = Scene::generate(settings.camera.scene_seed, &settings.scene).map_err(scene_err)?;
    let camera = settings.camera.spec()?;
    settings.plant.validate().map_err(scene_err)?;
    let train_poses = dense_poses(&scene, &settings.plant, &settings.data);
    let val_settings = DenseDataSettings {
        frames: settings.validation_frames,
        seed: settings.data.seed ^ 0x7661_6C69_6461_7465,
        ..settings.data.clone()
    };
    let val_poses = dense_poses(&scene, &settings.plant, &val_settings);
    let train = render_frames(
        &scene,
        &camera,
        &settings.plant,
        &train_poses,
        settings.data.speed,
        progress,
    )?;
    let val = render_frames(
        &scene,
        &camera,
        &settings.plant,
        &val_poses,
        settings.data.speed,
        progress,
    )?;
    Ok((train, val))
}

/// `sightline bench --cnn`: renders the dense frames of `settings` (timed separately), times the
/// features over them (`repeats` passes) and one whole fit.
pub fn bench_cnn(settings: &CnnMapSettings, repeats: usize) -> Result<CnnBench, SimError> {
    let t = std::time::Instant::now();
    let (train, val) = dense_data(settings, &|| {})?;
    let render_fps = (train.len() + val.len()) as f64 / t.elapsed().as_secs_f64();
    let stack = train.stack()?;
    let rate = sightline_convfeat::bench::bench_features(&stack, &settings.map, repeats)?;
    let fit = sightline_convfeat::fit_conv_map(
        &stack,
        &train.labels,
        &val.stack()?,
        &val.labels,
        LABELS.iter().map(|s| s.to_string()).collect(),
        &settings.map,
    )?;
    let mse = &fit.readout.validation_mse;
    Ok(CnnBench {
        features_images_per_second: rate.images_per_second,
        fit_seconds: fit.times.total,
        fit_times: fit.times,
        training_frames: train.len(),
        validation_frames: val.len(),
        render_frames_per_second: render_fps,
        image: (settings.camera.width, settings.camera.height),
        supersample: settings.camera.supersample,
        filters: fit.map.extractor().filters(),
        pooling: settings.map.features.pooling,
        feature_len: fit.map.extractor().feature_len(),
        threads: rayon::current_num_threads(),
        validation_position_rms: ((mse[0] + mse[1]) / 2.0).sqrt(),
        load_average: std::fs::read_to_string("/proc/loadavg")
            .ok()
            .map(|s| s.trim().to_string()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn supersampled_small_render_agrees_with_resized_full_frame() {
        let scene = Scene::generate(0, &SceneSettings::default()).unwrap();
        let plant = PlantToPose::default();
        let settings = DenseDataSettings {
            frames: 3,
            ..DenseDataSettings::default()
        };
        let poses = dense_poses(&scene, &plant, &settings);
        let (w, h) = (64usize, 48usize);
        let small = CameraSpec::carla_dashboard(w as u32, h as u32).with_supersample(4);
        let full = CameraSpec::carla_dashboard(800, 600);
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
        let scene = Scene::generate(0, &SceneSettings::default()).unwrap();
        let plant = PlantToPose::default();
        let s = DenseDataSettings {
            frames: 40,
            ..DenseDataSettings::default()
        };
        let lp = scene.reference_loop();
        for p in dense_poses(&scene, &plant, &s) {
            let r = ((p.x - lp.centre[0]).powi(2) + (p.y - lp.centre[1]).powi(2)).sqrt();
            assert!((r - lp.radius).abs() <= s.band * plant.metres_per_unit + 1e-9);
        }
        let cam = CameraSpec::carla_dashboard(16, 12);
        let poses = dense_poses(&scene, &plant, &s);
        let frames = render_frames(&scene, &cam, &plant, &poses[..5], s.speed, &|| {}).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.npz");
        frames.save_npz(&path).unwrap();
        assert_eq!(PosedFrames::load_npz(&path).unwrap(), frames);
        // Label: heading of the state equals the label's heading.
        for (x, l) in frames.states.iter().zip(frames.labels.chunks(4)) {
            assert!((x[3].atan2(x[1]) - l[3].atan2(l[2])).abs() < 1e-12);
        }
    }
}
