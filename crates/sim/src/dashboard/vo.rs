//! The visual-odometry map (Figure 3 (b)): a database of posed frames rendered along the
//! reference loop (the paper's "training phase", one trajectory of `database_frames` points),
//! and localisation of each rollout frame against it ([`sightline_vo`]: ORB, global-descriptor
//! candidates, Hamming matching with the ratio test, P3P RANSAC + Levenberg-Marquardt).
//!
//! * **Training data `x_d`**: the database poses themselves (position on the loop, velocity
//!   along its tangent at the nominal speed), with the error `e_d` of localising their own
//!   frames (through the same candidate search as any query).
//! * **Error profile** (Figure 3 (b), top): `profile_frames_per_pose` frames around every
//!   database pose, at an inf-norm offset of distance `d` uniform in `[0, profile_radius]`
//!   (metres) in a uniformly drawn direction on the inf-sphere, heading along the loop. Each
//!   frame is localised; its error (or its failure) is recorded against the distance to the
//!   nearest database pose. These frames are the hold-out data and, with the training data, the
//!   measured slope samples (`Scenario::slope_samples`: the slope of Lemma 3.1 is estimated from
//!   them instead of from a grid of new frames around every training point).
//! * **Failures** are typed ([`sightline_vo::VoError`] -> [`PerceptionFailure`]) and counted;
//!   the closed loop applies `rollouts.failure_policy` (default: hold the last estimate).
//!
//! The database's 3D points come from the renderer's exact depth, not from a SLAM map
//! triangulated from several views (the paper used ORB-SLAM): there is no triangulation noise,
//! no scale drift and no map-point culling, so the errors measure matching and PnP alone.

use std::path::PathBuf;
use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sightline_report::{scatter_plot, write_csv, LineSeries, OutputDir, ScatterSeries};
use sightline_scene::{render_into, Frame, Pose};
use sightline_vo::{Database, GrayImage, Intrinsics, PosedFrame, VoError, VoSettings};

use super::{DashboardContext, DashboardMap, MapBuild, SceneCamera};
use crate::error::{invalid, SimError};
use crate::progress::Progress;
use crate::types::{
    measure_errors_recording, Camera, FailureCounts, Measurement, PerceptionFailure, PerceptionMap,
    State, Trained,
};
use crate::vo::{camera_pose, image_seed, vehicle_pose};

/// Settings of the visual-odometry map (`[map.vo]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VoMapSettings {
    /// Posed database frames along the reference loop \[200, the paper's\].
    pub database_frames: usize,
    /// Error-profile frames per database pose \[8\].
    pub profile_frames_per_pose: usize,
    /// Largest inf-norm offset of a profile frame from its database pose (metres) \[3\].
    pub profile_radius: f64,
    /// Width of the failure-rate bins of the profile (metres) \[0.25\].
    pub profile_bin: f64,
    /// A pose farther than this from the database frame it was matched to (metres, camera
    /// centres) is a perceptual alias (the town repeats its facades), not a localisation: it
    /// counts as a failure (`no_measurement`) \[5\]. Uses the database pose only, never the
    /// true pose.
    pub max_offset_from_frame: f64,
    /// Second-opinion alias check \[omitted: off\]: the query is also localised against the
    /// most similar candidate frame (global descriptor) other than the one its pose came from;
    /// if that succeeds and the two camera centres are more than this many metres apart, the
    /// place is ambiguous and the frame counts as a failure (`no_measurement`). Image and
    /// database only, never the true pose.
    pub second_opinion_m: Option<f64>,
    /// Feature extraction, matching, PnP (`sightline_vo::VoSettings`).
    pub localisation: VoSettings,
}

impl Default for VoMapSettings {
    fn default() -> Self {
        Self {
            database_frames: 200,
            profile_frames_per_pose: 8,
            profile_radius: 3.0,
            profile_bin: 0.25,
            max_offset_from_frame: 5.0,
            second_opinion_m: None,
            localisation: VoSettings::default(),
        }
    }
}

impl VoMapSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SimError> {
        if !(2..=100_000).contains(&self.database_frames) {
            return Err(invalid(
                "map.vo.database_frames",
                self.database_frames,
                "an integer in 2..=100000",
            ));
        }
        if self.profile_frames_per_pose > 1000 {
            return Err(invalid(
                "map.vo.profile_frames_per_pose",
                self.profile_frames_per_pose,
                "an integer in 0..=1000",
            ));
        }
        for (name, v) in [
            ("map.vo.profile_radius", self.profile_radius),
            ("map.vo.profile_bin", self.profile_bin),
            ("map.vo.max_offset_from_frame", self.max_offset_from_frame),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(name, v, "a finite number > 0 (metres)"));
            }
        }
        if let Some(v) = self.second_opinion_m {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(
                    "map.vo.second_opinion_m",
                    v,
                    "a finite number > 0 (metres), or omit it",
                ));
            }
        }
        self.localisation.validate()?;
        Ok(())
    }
}

/// The visual-odometry map: the database and the camera it was built for.
#[derive(Debug, Clone)]
pub struct VoMap {
    database: std::sync::Arc<Database>,
    spec: sightline_scene::CameraSpec,
    metres_per_unit: f64,
    max_offset_from_frame: f64,
    second_opinion_m: Option<f64>,
}

/// `VoError` -> the pipeline's failure (localisation failures) or a hard error (bad input).
fn failure_of(e: VoError) -> Result<PerceptionFailure, SimError> {
    Ok(match e {
        VoError::TooFewMatches { matches, required } => PerceptionFailure::TooFewMatches {
            found: matches,
            needed: required,
        },
        VoError::TooFewInliers {
            inliers, required, ..
        } => PerceptionFailure::TooFewInliers {
            found: inliers,
            needed: required,
        },
        VoError::DegenerateGeometry { reason } => PerceptionFailure::Degenerate {
            what: reason.to_string(),
        },
        VoError::EmptyDatabase => PerceptionFailure::NoMeasurement {
            reason: "the image database is empty".into(),
        },
        other => return Err(other.into()),
    })
}

impl VoMap {
    /// The database.
    pub fn database(&self) -> &Database {
        &self.database
    }

    /// The camera the database was built for (queries must have its width and height).
    pub fn camera(&self) -> &sightline_scene::CameraSpec {
        &self.spec
    }

    /// Metres per state unit (the plant's `metres_per_unit`): positions are in state units.
    pub fn metres_per_unit(&self) -> f64 {
        self.metres_per_unit
    }

    /// Localises one frame: the vehicle position (state units), or a typed failure.
    pub fn localise(&self, frame: &Frame) -> Result<Measurement, SimError> {
        self.localise_rgb(frame.width, frame.height, &frame.rgb)
    }

    /// Localises an RGB image (`width * height * 3` bytes, rows top to bottom; the camera's
    /// size): the vehicle position in state units, or a typed failure. An image of another size
    /// is an error (bad input), not a failure.
    pub fn localise_rgb(
        &self,
        width: u32,
        height: u32,
        rgb: &[u8],
    ) -> Result<Measurement, SimError> {
        if (width, height) != (self.spec.width, self.spec.height) {
            return Err(invalid(
                "image",
                format!("{width} x {height}"),
                format!(
                    "the {} x {} frames the database was built for",
                    self.spec.width, self.spec.height
                ),
            ));
        }
        let g = GrayImage::from_rgb(width as usize, height as usize, rgb)?;
        let seed = image_seed(&g);
        let (features, thumb) = self.database.describe_query(&g)?;
        match self.database.localise_features(&features, &thumb, seed) {
            Ok(l) => {
                if let Some(agree) = self.second_opinion_m {
                    let other = self
                        .database
                        .candidates(&thumb)
                        .into_iter()
                        .find(|&c| c != l.frame);
                    if let Some(c) = other {
                        match self.database.localise_in_frame(&features, c, seed ^ 0x2) {
                            Ok(l2) => {
                                let d = (l2.pose.camera_center() - l.pose.camera_center()).norm();
                                if d.is_nan() || d > agree {
                                    return Ok(Measurement::Failed(
                                        PerceptionFailure::NoMeasurement {
                                            reason: format!(
                                                "candidate frames {} and {c} disagree by {d:.1} m \
                                                 (perceptual alias)",
                                                l.frame
                                            ),
                                        },
                                    ));
                                }
                            }
                            Err(e) if e.is_localisation_failure() => {}
                            Err(e) => return Err(e.into()),
                        }
                    }
                }
                let c = l.pose.camera_center();
                let cf = self.database.frames()[l.frame].pose.camera_center();
                let off = (c - cf).norm();
                if off.is_nan() || off > self.max_offset_from_frame {
                    return Ok(Measurement::Failed(PerceptionFailure::NoMeasurement {
                        reason: format!(
                            "pose {off:.1} m from its database frame {} (perceptual alias)",
                            l.frame
                        ),
                    }));
                }
                let v = vehicle_pose(&self.spec, &l.pose);
                Ok(Measurement::Estimate([
                    v.x / self.metres_per_unit,
                    v.y / self.metres_per_unit,
                ]))
            }
            Err(e) => Ok(Measurement::Failed(failure_of(e)?)),
        }
    }
}

/// `vo_map.json` of a `--map vo` run: the database with what localisation needs besides it.
#[derive(Serialize)]
struct VoMapFileRef<'a> {
    format: &'static str,
    format_version: u32,
    camera: &'a sightline_scene::CameraSpec,
    metres_per_unit: f64,
    max_offset_from_frame: f64,
    second_opinion_m: Option<f64>,
    database: &'a Database,
}

/// [`VoMapFileRef`] as read back.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct VoMapFile {
    format: String,
    format_version: u32,
    camera: sightline_scene::CameraSpec,
    metres_per_unit: f64,
    max_offset_from_frame: f64,
    second_opinion_m: Option<f64>,
    database: Database,
}

/// The `format` of `vo_map.json`.
pub const VO_MAP_FORMAT: &str = "sightline-vo-map";

impl VoMap {
    /// Writes the map as JSON (atomically): the file `vo_map.json` of a `--map vo` run, read
    /// back by [`VoMap::load_json`].
    pub fn save_json(&self, path: &std::path::Path) -> Result<(), SimError> {
        let file = VoMapFileRef {
            format: VO_MAP_FORMAT,
            format_version: 1,
            camera: &self.spec,
            metres_per_unit: self.metres_per_unit,
            max_offset_from_frame: self.max_offset_from_frame,
            second_opinion_m: self.second_opinion_m,
            database: &self.database,
        };
        let mut bytes = serde_json::to_vec(&file).map_err(|source| SimError::Json {
            what: "the visual-odometry map",
            source,
        })?;
        bytes.push(b'\n');
        Ok(sightline_report::write_atomic(path, &bytes)?)
    }

    /// Reads a map written by [`VoMap::save_json`], checking its format, camera, scale and
    /// database ([`Database::validate`]).
    pub fn load_json(path: &std::path::Path) -> Result<VoMap, SimError> {
        let bytes = std::fs::read(path).map_err(|source| {
            SimError::Report(sightline_report::ReportError::Io {
                op: "read",
                path: path.to_path_buf(),
                source,
            })
        })?;
        let f: VoMapFile = serde_json::from_slice(&bytes).map_err(|e| SimError::ConfigParse {
            message: format!("{}: {e}", path.display()),
        })?;
        if f.format != VO_MAP_FORMAT || f.format_version != 1 {
            return Err(invalid(
                "format",
                format!("{} version {}", f.format, f.format_version),
                format!("{VO_MAP_FORMAT} version 1"),
            ));
        }
        f.camera.validate()?;
        for (name, v) in [
            ("metres_per_unit", f.metres_per_unit),
            ("max_offset_from_frame", f.max_offset_from_frame),
            ("second_opinion_m", f.second_opinion_m.unwrap_or(1.0)),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(name, v, "a finite number > 0"));
            }
        }
        f.database.validate()?;
        let size = (f.camera.width as usize, f.camera.height as usize);
        if f.database.image_size() != size {
            return Err(invalid(
                "camera",
                format!("{} x {}", size.0, size.1),
                format!(
                    "the size of the database's images, {} x {}",
                    f.database.image_size().0,
                    f.database.image_size().1
                ),
            ));
        }
        Ok(VoMap {
            database: std::sync::Arc::new(f.database),
            spec: f.camera,
            metres_per_unit: f.metres_per_unit,
            max_offset_from_frame: f.max_offset_from_frame,
            second_opinion_m: f.second_opinion_m,
        })
    }
}

impl PerceptionMap<Frame> for VoMap {
    type Scratch = ();

    fn scratch(&self) {}

    fn perceive(&self, frame: &Frame, _: &mut ()) -> Result<Measurement, SimError> {
        self.localise(frame)
    }
}

/// One error-profile frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProfileSample {
    /// Inf-norm distance to the nearest database position (metres).
    pub distance_m: f64,
    /// Inf-norm position error (metres), `None` if localisation failed.
    pub error_m: Option<f64>,
    /// The failure's key, if it failed.
    pub failure: Option<String>,
}

/// One distance bin of the profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProfileBin {
    /// Lower edge (metres).
    pub lo_m: f64,
    /// Upper edge (metres).
    pub hi_m: f64,
    /// Frames in the bin.
    pub frames: usize,
    /// Frames that failed.
    pub failures: usize,
    /// Median inf-norm error of the localised frames (metres).
    pub median_error_m: Option<f64>,
    /// Largest inf-norm error of the localised frames (metres).
    pub max_error_m: Option<f64>,
}

/// What building the visual-odometry map did (`data.details` of `results.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct VoSummary {
    /// The settings.
    pub settings: VoMapSettings,
    /// Resolution of the database and rollout frames.
    pub resolution: (u32, u32),
    /// Database frames.
    pub database_frames: usize,
    /// Mean keypoints detected per database frame.
    pub mean_keypoints: f64,
    /// Mean keypoints per database frame with a 3D point (depth checks passed).
    pub mean_landmarks: f64,
    /// Wall time to render the database frames (s).
    pub database_render_s: f64,
    /// Wall time to build the database (s).
    pub database_build_s: f64,
    /// Database frames localised against the database (training errors).
    pub training_localised: usize,
    /// Profile frames.
    pub profile_frames: usize,
    /// Profile frames that failed, by reason.
    pub profile_failures: FailureCounts,
    /// Median error of the profile frames within 1 m of a database pose (metres).
    pub median_error_within_1m: Option<f64>,
    /// Smallest distance (metres) at which a profile frame failed.
    pub first_failure_distance_m: Option<f64>,
    /// Lower edge of the first bin in which at least half of the frames failed (metres): the
    /// documented distance where localisation starts to fail.
    pub failure_distance_m: Option<f64>,
    /// The profile in distance bins.
    pub bins: Vec<ProfileBin>,
    /// Every profile frame (written to `vo_profile.csv`, not to `results.json`).
    #[serde(skip)]
    pub samples: Vec<ProfileSample>,
    /// The map, for [`DashboardMap::write_outputs`] (`vo_map.json`; not in `results.json`).
    #[serde(skip)]
    pub map: Option<VoMap>,
}

fn intrinsics_of(spec: &sightline_scene::CameraSpec) -> Intrinsics {
    Intrinsics {
        fx: spec.fx,
        fy: spec.fy,
        cx: spec.cx,
        cy: spec.cy,
    }
}

/// The state on the loop at database index `i` of `n` (position on the reference, velocity
/// along its tangent at the nominal speed).
fn loop_state(ctx: &DashboardContext<'_>, i: usize, n: usize) -> State {
    let r = ctx.camera.reference;
    let phi = std::f64::consts::TAU * i as f64 / n as f64;
    let (s, c) = phi.sin_cos();
    let v = ctx.nominal_speed();
    [
        r.centre[0] + r.radius * s,
        v * c,
        r.centre[1] - r.radius * c,
        v * s,
    ]
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// The inf-norm distance of `p` to the nearest of `points` (brute force: a few hundred points).
fn nearest_distance(points: &[[f64; 2]], p: [f64; 2]) -> f64 {
    points
        .iter()
        .map(|q| (q[0] - p[0]).abs().max((q[1] - p[1]).abs()))
        .fold(f64::INFINITY, f64::min)
}

impl VoMap {
    /// Renders the database frames along the loop and builds the database.
    pub fn build_database(ctx: &DashboardContext<'_>) -> Result<(VoMap, VoSummary), SimError> {
        let s = &ctx.config.map.vo;
        s.validate()?;
        let spec = ctx.camera.spec;
        let m = ctx.config.plant.metres_per_unit;
        let n = s.database_frames;
        let t = Instant::now();
        let states: Vec<State> = (0..n).map(|i| loop_state(ctx, i, n)).collect();
        let frames: Vec<Result<Frame, SimError>> = states
            .par_iter()
            .map(|x| {
                let mut f = Frame::new(&spec);
                let pose = Pose::new(x[0] * m, x[2] * m, x[3].atan2(x[1]));
                render_into(&ctx.camera.scene, &spec, &pose, &mut f)?;
                Ok(f)
            })
            .collect();
        let frames: Vec<Frame> = frames.into_iter().collect::<Result<_, _>>()?;
        let database_render_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let (w, h) = (spec.width as usize, spec.height as usize);
        let grays: Vec<GrayImage> = frames
            .iter()
            .map(|f| GrayImage::from_rgb(w, h, &f.rgb))
            .collect::<Result<_, _>>()?;
        let posed: Vec<PosedFrame<'_>> = frames
            .iter()
            .zip(&grays)
            .map(|(f, g)| PosedFrame {
                image: g,
                depth: &f.depth,
                pose: camera_pose(&spec, &f.pose),
            })
            .collect();
        let db = Database::build(&posed, intrinsics_of(&spec), s.localisation.clone())?;
        let database_build_s = t.elapsed().as_secs_f64();
        let nf = db.frames().len().max(1) as f64;
        let mean_keypoints = db.frames().iter().map(|f| f.detected as f64).sum::<f64>() / nf;
        let mean_landmarks = db
            .frames()
            .iter()
            .map(|f| f.features.len() as f64)
            .sum::<f64>()
            / nf;
        let map = VoMap {
            database: std::sync::Arc::new(db),
            spec,
            metres_per_unit: m,
            max_offset_from_frame: s.max_offset_from_frame,
            second_opinion_m: s.second_opinion_m,
        };
        let summary = VoSummary {
            settings: s.clone(),
            resolution: (spec.width, spec.height),
            database_frames: n,
            mean_keypoints,
            mean_landmarks,
            database_render_s,
            database_build_s,
            training_localised: 0,
            profile_frames: 0,
            profile_failures: FailureCounts::new(),
            median_error_within_1m: None,
            first_failure_distance_m: None,
            failure_distance_m: None,
            bins: Vec::new(),
            samples: Vec::new(),
            map: Some(map.clone()),
        };
        Ok((map, summary))
    }

    /// The profile states: `per_pose` frames around each database pose (module docs).
    fn profile_states(ctx: &DashboardContext<'_>, s: &VoMapSettings) -> Vec<State> {
        let n = s.database_frames;
        let radius = s.profile_radius / ctx.config.plant.metres_per_unit;
        let mut rng = ChaCha8Rng::seed_from_u64(ctx.map_seed());
        let mut out = Vec::with_capacity(n * s.profile_frames_per_pose);
        for i in 0..n {
            let base = loop_state(ctx, i, n);
            for _ in 0..s.profile_frames_per_pose {
                let d: f64 = rng.random_range(0.0..=radius);
                // A uniform point on the unit inf-sphere: one coordinate at +-1, the other
                // uniform in [-1, 1].
                let side: bool = rng.random();
                let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
                let other: f64 = rng.random_range(-1.0..=1.0);
                let (dx, dy) = if side { (sign, other) } else { (other, sign) };
                out.push([base[0] + d * dx, base[1], base[2] + d * dy, base[3]]);
            }
        }
        out
    }
}

impl DashboardMap for VoMap {
    type Summary = VoSummary;

    fn build(ctx: &DashboardContext<'_>) -> Result<MapBuild<Self>, SimError> {
        let (map, summary) = VoMap::build_database(ctx)?;
        Ok(MapBuild { map, summary })
    }

    const MEASURED_SLOPE_SAMPLES: bool = true;

    fn train(
        ctx: &DashboardContext<'_>,
        pg: &Progress,
    ) -> Result<Trained<SceneCamera, Self, VoSummary>, SimError> {
        if ctx.recording.is_some() {
            return Err(invalid(
                "data.recorded",
                "a recording",
                "no recording with map vo: its database is rendered along the loop (with depth)",
            ));
        }
        let s = ctx.config.map.vo.clone();
        let bar = pg.spinner("visual odometry database (render, ORB, landmarks)");
        let (map, mut summary) = VoMap::build_database(ctx)?;
        bar.finish();
        let m = ctx.config.plant.metres_per_unit;
        let mut failures = FailureCounts::new();
        let mut failed_positions = Vec::new();
        let n = s.database_frames;
        let db_states: Vec<State> = (0..n).map(|i| loop_state(ctx, i, n)).collect();
        let (ts, te) = measure_errors_recording(
            &ctx.camera,
            &map,
            &db_states,
            ctx.seeds.pixel_noise,
            &mut failures,
            &mut failed_positions,
        )?;
        summary.training_localised = ts.len();
        let db_pos: Vec<[f64; 2]> = db_states.iter().map(|x| [x[0], x[2]]).collect();
        let prof = VoMap::profile_states(ctx, &s);
        let bar = pg.bar(
            prof.len() as u64,
            "error profile frames (render + localise)",
        );
        let results: Vec<Result<Measurement, SimError>> = prof
            .par_iter()
            .map_init(
                || ctx.camera.blank_image(),
                |img, x| {
                    ctx.camera.capture(x, None, img)?;
                    let r = map.localise(img);
                    bar.inc(1);
                    r
                },
            )
            .collect();
        bar.finish();
        let (mut hs, mut he, mut samples) = (vec![], vec![], vec![]);
        let mut profile_failures = FailureCounts::new();
        for (x, r) in prof.iter().zip(results) {
            let d = nearest_distance(&db_pos, [x[0], x[2]]) * m;
            match r? {
                Measurement::Estimate(y) => {
                    let e = [y[0] - x[0], y[1] - x[2]];
                    hs.push(*x);
                    he.push(e);
                    samples.push(ProfileSample {
                        distance_m: d,
                        error_m: Some(e[0].abs().max(e[1].abs()) * m),
                        failure: None,
                    });
                }
                Measurement::Failed(f) => {
                    *failures.entry(f.key().to_string()).or_insert(0) += 1;
                    failed_positions.push([x[0], x[2]]);
                    *profile_failures.entry(f.key().to_string()).or_insert(0) += 1;
                    samples.push(ProfileSample {
                        distance_m: d,
                        error_m: None,
                        failure: Some(f.key().to_string()),
                    });
                }
            }
        }
        summarise_profile(&mut summary, samples, profile_failures);
        if ts.is_empty() || hs.is_empty() {
            return Err(SimError::Stage {
                stage: "data",
                message: format!(
                    "visual odometry localised {} of {} database frames and {} of {} profile \
                     frames (failures: {:?}); the error model needs at least one of each",
                    ts.len(),
                    n,
                    hs.len(),
                    prof.len(),
                    failures
                ),
            });
        }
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

    fn write_outputs(details: &mut VoSummary, dir: &OutputDir) -> Result<Vec<PathBuf>, SimError> {
        let mut files = write_profile(dir, details)?;
        if let Some(map) = &details.map {
            let p = dir.join("vo_map.json");
            map.save_json(&p)?;
            files.push(p);
        }
        Ok(files)
    }
}

/// Bins, medians and failure distances of the profile.
fn summarise_profile(s: &mut VoSummary, samples: Vec<ProfileSample>, failures: FailureCounts) {
    let bin = s.settings.profile_bin;
    let top = samples.iter().map(|p| p.distance_m).fold(0.0, f64::max);
    let nb = ((top / bin).floor() as usize + 1).min(100_000);
    let mut bins: Vec<(usize, usize, Vec<f64>)> = vec![(0, 0, Vec::new()); nb];
    for p in &samples {
        let b = ((p.distance_m / bin) as usize).min(nb - 1);
        bins[b].0 += 1;
        match p.error_m {
            Some(e) => bins[b].2.push(e),
            None => bins[b].1 += 1,
        }
    }
    s.bins = bins
        .into_iter()
        .enumerate()
        .map(|(i, (frames, fails, mut errs))| ProfileBin {
            lo_m: i as f64 * bin,
            hi_m: (i + 1) as f64 * bin,
            frames,
            failures: fails,
            max_error_m: errs.iter().copied().reduce(f64::max),
            median_error_m: median(&mut errs),
        })
        .collect();
    s.failure_distance_m = s
        .bins
        .iter()
        .find(|b| b.frames > 0 && 2 * b.failures >= b.frames)
        .map(|b| b.lo_m);
    s.first_failure_distance_m = samples
        .iter()
        .filter(|p| p.error_m.is_none())
        .map(|p| p.distance_m)
        .reduce(f64::min);
    let mut near: Vec<f64> = samples
        .iter()
        .filter(|p| p.distance_m <= 1.0)
        .filter_map(|p| p.error_m)
        .collect();
    s.median_error_within_1m = median(&mut near);
    s.profile_frames = samples.len();
    s.profile_failures = failures;
    s.samples = samples;
}

/// `vo_profile.csv` (every profile frame) and `vo_error_profile.{png,svg}`: error against the
/// distance to the nearest database pose, failures drawn at zero error in their own colour, and
/// the failure rate per bin.
fn write_profile(dir: &OutputDir, s: &VoSummary) -> Result<Vec<PathBuf>, SimError> {
    let mut files = Vec::new();
    let dist: Vec<f64> = s.samples.iter().map(|p| p.distance_m).collect();
    let err: Vec<f64> = s
        .samples
        .iter()
        .map(|p| p.error_m.unwrap_or(f64::NAN))
        .collect();
    let failed: Vec<f64> = s
        .samples
        .iter()
        .map(|p| p.error_m.is_none() as u8 as f64)
        .collect();
    let p = dir.join("vo_profile.csv");
    write_csv(
        &p,
        &["distance_m", "error_inf_m_or_nan", "failed"],
        &[&dist, &err, &failed],
    )?;
    files.push(p);
    let (mut ok_x, mut ok_y, mut fail_x) = (vec![], vec![], vec![]);
    for q in &s.samples {
        match q.error_m {
            Some(e) => {
                ok_x.push(q.distance_m);
                ok_y.push(e);
            }
            None => fail_x.push(q.distance_m),
        }
    }
    let peak = ok_y.iter().copied().fold(0.0, f64::max).max(1e-3);
    let mut scatter = vec![ScatterSeries {
        label: "localised frame".into(),
        x: ok_x,
        y: ok_y,
    }];
    if !fail_x.is_empty() {
        let n = fail_x.len();
        scatter.push(ScatterSeries {
            label: "failed (drawn at 0)".into(),
            x: fail_x,
            y: vec![0.0; n],
        });
    }
    let mut lines = Vec::new();
    let (bx, bf): (Vec<f64>, Vec<f64>) = s
        .bins
        .iter()
        .filter(|b| b.frames > 0)
        .map(|b| {
            (
                0.5 * (b.lo_m + b.hi_m),
                peak * b.failures as f64 / b.frames as f64,
            )
        })
        .unzip();
    if !bx.is_empty() {
        lines.push(
            LineSeries::new(
                format!("failure rate (1 = {peak:.3} m on this axis)"),
                bx,
                bf,
            )
            .with_markers(),
        );
    }
    if let Some(d) = s.failure_distance_m {
        lines.push(
            LineSeries::new(
                format!("failure distance {d:.2} m (half the frames fail)"),
                vec![d, d],
                vec![0.0, peak],
            )
            .dashed(),
        );
    }
    let f = scatter_plot(
        dir.join("vo_error_profile"),
        &format!(
            "Visual odometry error profile ({} x {}, {} database frames)",
            s.resolution.0, s.resolution.1, s.database_frames
        ),
        "distance to the nearest database pose (m, inf-norm)",
        "position error (m, inf-norm)",
        &scatter,
        &lines,
    )?;
    files.extend(f.paths());
    Ok(files)
}

/// Width of the rollout frames of `--map vo` (see [`apply_defaults`]).
pub const VO_WIDTH: u32 = 320;
/// Height of the rollout frames of `--map vo`.
pub const VO_HEIGHT: u32 = 240;

/// Smallest rollout frame the map accepts (its ORB pyramid and feature count need the pixels).
pub const VO_MIN_SIZE: (u32, u32) = (240, 180);

/// `camera` must be at least [`VO_MIN_SIZE`].
pub fn check_camera(camera: &super::DashboardCameraSettings) -> Result<(), SimError> {
    if camera.width < VO_MIN_SIZE.0 || camera.height < VO_MIN_SIZE.1 {
        return Err(invalid(
            "camera.width x camera.height",
            format!("{} x {}", camera.width, camera.height),
            format!(
                "at least {} x {} with map vo (its ORB pyramid needs the pixels; the default of \
                 `--map vo` is {VO_WIDTH} x {VO_HEIGHT})",
                VO_MIN_SIZE.0, VO_MIN_SIZE.1
            ),
        ));
    }
    Ok(())
}

/// The defaults of `reproduce dashboard --map vo`: rollout frames of [`VO_WIDTH`] x
/// [`VO_HEIGHT`] (see the README for why); radius candidates of 0.5 to 4 m (the localisation
/// starts failing about a metre off the database, so balls of tens of metres, the oracle's,
/// are meaningless); rollouts starting and offset within 0.25 m of the reference (the oracle's
/// 0.8 m would start a rollout where the map already fails).
pub fn apply_defaults(cfg: &mut super::DashboardConfig) {
    cfg.map.kind = super::MapKind::Vo;
    cfg.camera.width = VO_WIDTH;
    cfg.camera.height = VO_HEIGHT;
    let m = cfg.plant.metres_per_unit;
    cfg.error_model.radius_candidates = [0.5, 1.0, 1.5, 2.0, 3.0, 4.0]
        .iter()
        .map(|r| r / m)
        .collect();
    cfg.error_model.test_points = 300;
    cfg.rollouts.initial_position_perturbation = 0.25 / m;
    cfg.rollouts.reference_offset = 0.25 / m;
    cfg.rollouts.reference_noise = 0.0;
}
