//! The dashboard-camera experiments (Section 5, Figure 3 (b) and (c)): the 2-D double
//! integrator drives a vehicle around the reference loop of the built-in street scene
//! (`sightline_scene`), a dashboard camera renders every state, and a perception map reads the
//! position back from the frame.
//!
//! One [`Scenario`] of the generic pipeline ([`crate::pipeline`]), generic over the map: a map is
//! one module implementing [`DashboardMap`] (its construction: stage 1) plus one [`MapKind`]
//! variant and its arm in [`reproduce_dashboard`]. The error model, designs, rollouts and report
//! are the generic ones.
//!
//! * **Plant to pose**: `sightline_scene::PlantToPose` (position = state position times
//!   `metres_per_unit`, 40 m by default; heading `atan2(v2, v1)`, held below `min_speed`). The
//!   image depends on the position and the heading, so the camera says
//!   [`Camera::depends_on_velocity`]; the error model measures distances on the positions, with
//!   the heading of the nearest training state (see [`crate::pipeline`]).
//! * **Reference**: the scene's loop in state units, [`LoopReference`] (the circle of radius
//!   `loop_radius / metres_per_unit` = 1 through the origin, driven counter-clockwise from the
//!   origin heading along `+x`), `period` steps per lap.
//! * **Training data** (rendered source): LQR trajectories tracking the loop plus a uniform
//!   perturbation ([`crate::pipeline::tracking_trajectories`]), each state rendered. **Recorded
//!   source** (`data.recorded = "DIR"`): the frames and poses of a folder
//!   (`sightline_scene::Recording`, e.g. recorded in CARLA), every `holdout_every`-th frame held
//!   out; the slope is then estimated from the recorded frames near each training frame (they
//!   cannot be re-rendered at new positions) and the far test points are omitted. Closed-loop
//!   rollouts always need a renderer in the loop: they use the built-in world.
//! * **In view**: a state is "in view" while the vehicle is within `camera.view_band` metres of
//!   the loop (default 6 m: the road and sidewalks; beyond, the camera is in or behind the
//!   buildings and the frames mean nothing).

pub mod cnn;
pub mod oracle;
pub mod vo;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Instant, SystemTime};

use serde::{Deserialize, Serialize};
use sightline_report::OutputDir;
use sightline_scene::{
    render_into, CameraSpec, Frame, PlantToPose, Pose, Recording, Scene, SceneSettings,
};

use crate::config::{
    derived_seed, DesignSettings, ErrorModelSettings, RolloutSettings, Seeds, SynthesisSettings,
};
use crate::error::{invalid, SimError};
use crate::pipeline::{
    measure_errors_recording, position_of, tracking_trajectories, Camera, CoreSettings,
    FailureCounts, PerceptionMap, Position, Reference, Scenario, State, Trained,
};
use crate::progress::Progress;
use crate::{finish_run, run_stages, write_report, ExperimentSummary, RunOptions};

pub use cnn::{CnnMap, CnnSummary};
pub use oracle::{OracleMap, OracleSettings};
pub use vo::{VoMap, VoMapSettings, VoSummary};

/// Which perception map reads the frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum MapKind {
    /// The true position plus a seeded slope-bounded error ([`oracle`]).
    #[default]
    Oracle,
    /// Visual odometry against a database of posed frames along the loop ([`vo`]).
    Vo,
    /// Coates and Ng convolutional features and a ridge readout, fitted on dense frames
    /// ([`cnn`], Figure 3(c)).
    Cnn,
}

impl MapKind {
    /// Every kind, for messages.
    pub const ALL: &'static [MapKind] = &[MapKind::Oracle, MapKind::Vo, MapKind::Cnn];

    /// The name used in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            MapKind::Oracle => "oracle",
            MapKind::Vo => "vo",
            MapKind::Cnn => "cnn",
        }
    }
}

impl std::str::FromStr for MapKind {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, SimError> {
        MapKind::ALL
            .iter()
            .copied()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = MapKind::ALL.iter().map(|k| k.name()).collect();
                invalid("map.kind", s, format!("one of: {}", names.join(", ")))
            })
    }
}

/// The map's table (`[map]`): its kind and each map's own settings.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapSettings {
    /// Which map \[oracle\] (`--map` overrides it).
    pub kind: MapKind,
    /// The oracle map's settings.
    pub oracle: OracleSettings,
    /// The visual-odometry map's settings.
    pub vo: VoMapSettings,
    /// The convolutional map's settings (its data, working camera, features, readout).
    pub cnn: crate::cnn::CnnSettings,
}

/// The dashboard camera (`sightline_scene::CameraSpec::carla_dashboard` at this size: 90
/// degrees horizontal field of view, mounted 1.6 m forward and 1.7 m up).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DashboardCameraSettings {
    /// Width of the rollout frames in pixels \[160\]. The paper's camera is 800 x 600; the
    /// default run renders about 200,000 frames, so it uses 160 x 120 (the oracle does not read
    /// the pixels; a real map sets the size it needs).
    pub width: u32,
    /// Height \[120\].
    pub height: u32,
    /// Samples per pixel per axis \[1\].
    pub supersample: u32,
    /// The vehicle is "in view" within this distance of the loop (metres) \[6\].
    pub view_band: f64,
}

impl Default for DashboardCameraSettings {
    fn default() -> Self {
        Self {
            width: 160,
            height: 120,
            supersample: 1,
            view_band: 6.0,
        }
    }
}

impl DashboardCameraSettings {
    /// The camera.
    pub fn spec(&self) -> CameraSpec {
        CameraSpec::carla_dashboard(self.width, self.height).with_supersample(self.supersample)
    }
}

/// The reference loop (`[reference]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoopSettings {
    /// Steps per lap \[200\] (20 s at `dt = 0.1`: 12.6 m/s on the default 40 m loop).
    pub period: usize,
}

impl Default for LoopSettings {
    fn default() -> Self {
        Self { period: 200 }
    }
}

/// Training data (`[training]`): LQR trajectories around the loop (rendered source).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DashboardTraining {
    /// Time step `dt` \[0.1\].
    pub dt: f64,
    /// Training trajectories \[4\].
    pub trajectories: usize,
    /// Hold-out trajectories (error profile) \[2\].
    pub holdout_trajectories: usize,
    /// Steps per trajectory \[250\].
    pub steps: usize,
    /// Bound `b` of the tracked perturbation (state units) \[0.025: 1 m, within the lane\].
    pub perturbation: f64,
    /// LQR state weight `q` \[1\].
    pub lqr_q: f64,
    /// LQR input weight `rho` \[1\].
    pub lqr_r: f64,
}

impl Default for DashboardTraining {
    fn default() -> Self {
        Self {
            dt: 0.1,
            trajectories: 4,
            holdout_trajectories: 2,
            steps: 250,
            perturbation: 0.025,
            lqr_q: 1.0,
            lqr_r: 1.0,
        }
    }
}

/// Where the offline frames come from (`[data]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DataSource {
    /// A folder of recorded frames (`poses.csv`, `intrinsics.json`, `frame_00000.png`, ...; see
    /// `sightline_scene::recording`) to use for training data and error profiles instead of
    /// rendering them \[none: the built-in world\]. Rollouts still render the built-in world.
    pub recorded: Option<PathBuf>,
    /// With a recording: every `holdout_every`-th frame is a hold-out frame \[5\].
    pub holdout_every: usize,
}

impl Default for DataSource {
    fn default() -> Self {
        Self {
            recorded: None,
            holdout_every: 5,
        }
    }
}

/// Optional artefacts (`[output]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DashboardOutput {
    /// Frames along the reference in `contact_sheet.png` \[12\] (0: no sheet).
    pub contact_sheet_frames: usize,
    /// Width of each frame in the sheet (pixels; height 3/4 of it) \[320\].
    pub contact_sheet_frame_width: u32,
}

impl Default for DashboardOutput {
    fn default() -> Self {
        Self {
            contact_sheet_frames: 12,
            contact_sheet_frame_width: 320,
        }
    }
}

/// The whole dashboard experiment, loadable from TOML (unknown keys are errors), validated
/// before any work starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DashboardConfig {
    /// Base seed \[0\] (every random choice derives from it).
    pub seed: u64,
    /// Seed of the procedural town \[0\].
    pub scene_seed: u64,
    /// The town.
    pub scene: SceneSettings,
    /// From the plant's state to the vehicle pose.
    pub plant: PlantToPose,
    /// The camera of the rollouts.
    pub camera: DashboardCameraSettings,
    /// The reference loop.
    pub reference: LoopSettings,
    /// Training data.
    pub training: DashboardTraining,
    /// Recorded frames instead of rendered ones (offline stages).
    pub data: DataSource,
    /// The perception map.
    pub map: MapSettings,
    /// The error model (as `reproduce synthetic`).
    pub error_model: ErrorModelSettings,
    /// The four designs (as `reproduce synthetic`).
    pub synthesis: SynthesisSettings,
    /// Closed-loop rollouts (as `reproduce synthetic`, plus the failure policy).
    pub rollouts: RolloutSettings,
    /// Optional artefacts.
    pub output: DashboardOutput,
}

impl Default for DashboardConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            scene_seed: 0,
            scene: SceneSettings::default(),
            plant: PlantToPose::default(),
            camera: DashboardCameraSettings::default(),
            reference: LoopSettings::default(),
            training: DashboardTraining::default(),
            data: DataSource::default(),
            map: MapSettings::default(),
            error_model: ErrorModelSettings {
                // A rendered frame per slope sample: one lattice of spacing r/4 shared by the balls
                // around every training position (8 x 8 lattice points per ball, eps = r/4; about
                // 2,500 frames at r = 0.1 and 300 at r = 0.75 for the default training data).
                grid_points_per_axis: 4,
                max_slope_points: None,
                test_points: 500,
                ..ErrorModelSettings::default()
            },
            synthesis: SynthesisSettings::default(),
            rollouts: RolloutSettings {
                count: 200,
                steps: 250,
                ..RolloutSettings::default()
            },
            output: DashboardOutput::default(),
        }
    }
}

fn check_positive(field: &'static str, v: f64) -> Result<(), SimError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, v, "a finite number > 0"))
    }
}

fn check_nonneg(field: &'static str, v: f64) -> Result<(), SimError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(field, v, "a finite number >= 0"))
    }
}

fn check_at_least(field: &'static str, v: usize, min: usize) -> Result<(), SimError> {
    if v >= min {
        Ok(())
    } else {
        Err(invalid(field, v, format!("an integer >= {min}")))
    }
}

impl DashboardConfig {
    /// The defaults of a run with map `kind` (`reproduce dashboard --map KIND` without
    /// `--config`): [`DashboardConfig::default`] with the map's own camera size and radius
    /// candidates where it needs them ([`vo::apply_defaults`]).
    pub fn for_map(kind: MapKind) -> Self {
        let mut c = Self::default();
        c.map.kind = kind;
        if kind == MapKind::Vo {
            vo::apply_defaults(&mut c);
        }
        c
    }

    /// Parses a TOML document (unknown keys are errors) and validates it.
    pub fn from_toml_str(text: &str) -> Result<Self, SimError> {
        let cfg: DashboardConfig = toml::from_str(text).map_err(|e| SimError::ConfigParse {
            message: e.to_string(),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The derived seeds (the same tags as the synthetic experiment).
    pub fn seeds(&self) -> Seeds {
        Seeds::derive(self.seed)
    }

    /// What the synthesis stage needs.
    pub fn design_settings(&self) -> DesignSettings {
        DesignSettings {
            dt: self.training.dt,
            input_scaling: crate::config::InputScale::Unit,
            synthesis: self.synthesis.clone(),
        }
    }

    /// Checks every field before any work starts (the field is named in the error).
    pub fn validate(&self) -> Result<(), SimError> {
        self.scene.validate()?;
        self.plant.validate()?;
        let c = &self.camera;
        c.spec().validate()?;
        check_positive("camera.view_band", c.view_band)?;
        check_at_least("reference.period", self.reference.period, 2)?;
        let t = &self.training;
        check_positive("training.dt", t.dt)?;
        check_at_least("training.trajectories", t.trajectories, 1)?;
        check_at_least("training.holdout_trajectories", t.holdout_trajectories, 1)?;
        check_at_least("training.steps", t.steps, 1)?;
        check_nonneg("training.perturbation", t.perturbation)?;
        check_positive("training.lqr_q", t.lqr_q)?;
        check_positive("training.lqr_r", t.lqr_r)?;
        let frames = (t.trajectories + t.holdout_trajectories).saturating_mul(t.steps + 1);
        if frames > 1_000_000 {
            return Err(invalid(
                "training.trajectories * training.steps",
                format!("{} * {}", t.trajectories, t.steps),
                "at most 10^6 rendered training frames",
            ));
        }
        check_at_least("data.holdout_every", self.data.holdout_every, 2)?;
        if let Some(p) = &self.data.recorded {
            if !p.join(sightline_scene::recording::POSES_FILE).is_file() {
                return Err(invalid(
                    "data.recorded",
                    p.display(),
                    format!(
                        "a folder with {} and {} (see `sightline render --trajectory`)",
                        sightline_scene::recording::POSES_FILE,
                        sightline_scene::recording::INTRINSICS_FILE
                    ),
                ));
            }
        }
        match self.map.kind {
            MapKind::Oracle => self.map.oracle.validate()?,
            MapKind::Vo => {
                self.map.vo.validate()?;
                vo::check_camera(&self.camera)?;
            }
            MapKind::Cnn => self.map.cnn.validate()?,
        }
        // The shared stages' settings, validated by the synthetic experiment's rules.
        let mut shared = crate::SyntheticConfig::default();
        shared.training.dt = t.dt;
        shared.error_model = self.error_model.clone();
        shared.synthesis = self.synthesis.clone();
        shared.rollouts = RolloutSettings {
            // The synthetic rules check the rollout reference against its camera's field of
            // view; here "in view" is the band around the loop, checked below.
            initial_position_perturbation: 0.0,
            reference_offset: 0.0,
            reference_noise: 0.0,
            ..self.rollouts.clone()
        };
        shared.training.perturbation = 0.0;
        shared.validate()?;
        let ro = &self.rollouts;
        check_nonneg(
            "rollouts.initial_position_perturbation",
            ro.initial_position_perturbation,
        )?;
        check_nonneg("rollouts.reference_offset", ro.reference_offset)?;
        check_nonneg("rollouts.reference_noise", ro.reference_noise)?;
        crate::two_dof::check_rollouts(self.synthesis.certificate, ro)?;
        crate::two_dof::check_plan(self.synthesis.certificate, self.synthesis.plan)?;
        let band_units = c.view_band / self.plant.metres_per_unit;
        let margin = t
            .perturbation
            .max(ro.reference_offset + ro.reference_noise)
            .max(ro.reference_offset + ro.initial_position_perturbation);
        if margin >= band_units {
            return Err(invalid(
                "rollouts.reference_offset / training.perturbation",
                margin,
                format!(
                    "below camera.view_band / plant.metres_per_unit = {band_units} (the reference \
                     and its perturbations must stay on the street)"
                ),
            ));
        }
        let o = &self.output;
        if o.contact_sheet_frames > 64 {
            return Err(invalid(
                "output.contact_sheet_frames",
                o.contact_sheet_frames,
                "at most 64",
            ));
        }
        if o.contact_sheet_frames > 0 && !(16..=1600).contains(&o.contact_sheet_frame_width) {
            return Err(invalid(
                "output.contact_sheet_frame_width",
                o.contact_sheet_frame_width,
                "an integer in 16..=1600",
            ));
        }
        Ok(())
    }
}

/// The scene's loop in state units: `r_k = c + R (sin phi_k, -cos phi_k)`,
/// `phi_k = 2 pi k / period` (through the origin at `k = 0` for the default scene, heading `+x`,
/// counter-clockwise).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LoopReference {
    /// Centre (state units).
    pub centre: [f64; 2],
    /// Radius (state units).
    pub radius: f64,
    /// Steps per lap.
    pub period: usize,
}

impl LoopReference {
    /// The loop of `scene` for the plant scale and `period` steps per lap.
    pub fn of(scene: &Scene, plant: &PlantToPose, period: usize) -> Self {
        let (centre, radius) = scene.reference_loop().in_state_units(plant.metres_per_unit);
        Self {
            centre,
            radius,
            period,
        }
    }
    /// The tangent heading at step `k` (radians).
    pub fn heading(&self, k: usize) -> f64 {
        std::f64::consts::TAU * (k % self.period) as f64 / self.period as f64
    }
}

impl Reference for LoopReference {
    fn at(&self, k: usize) -> Position {
        let (s, c) = self.heading(k).sin_cos();
        [
            self.centre[0] + self.radius * s,
            self.centre[1] - self.radius * c,
        ]
    }
    fn period(&self) -> usize {
        self.period
    }
}

/// The built-in world as a [`Camera`]: the pose of a state (`PlantToPose`; the held heading is
/// the previous frame's) rendered by `sightline_scene::render_into`.
#[derive(Debug, Clone)]
pub struct SceneCamera {
    /// The town (shared).
    pub scene: Arc<Scene>,
    /// The camera.
    pub spec: CameraSpec,
    /// State to pose.
    pub plant: PlantToPose,
    /// The loop (for [`Camera::in_view`]).
    pub reference: LoopReference,
    /// The band around the loop that counts as in view (state units).
    pub band: f64,
}

impl SceneCamera {
    /// The pose of `x` given the previous heading.
    pub fn pose(&self, x: &State, previous_yaw: f64) -> Pose {
        self.plant.pose(x, previous_yaw)
    }
}

impl Camera for SceneCamera {
    type Image = Frame;

    fn blank_image(&self) -> Frame {
        Frame::new(&self.spec)
    }

    fn is_noisy(&self) -> bool {
        false
    }

    fn depends_on_velocity(&self) -> bool {
        true
    }

    fn in_view(&self, x: &State) -> bool {
        let p = position_of(x);
        let c = self.reference.centre;
        let rho = (p[0] - c[0]).hypot(p[1] - c[1]);
        (rho - self.reference.radius).abs() <= self.band
    }

    fn capture(
        &self,
        x: &State,
        _rng: Option<&mut dyn rand::Rng>,
        out: &mut Frame,
    ) -> Result<(), SimError> {
        let pose = self.pose(x, out.pose.yaw);
        render_into(&self.scene, &self.spec, &pose, out)?;
        Ok(())
    }
}

/// What a map's construction returns: the map and its summary. The training states and errors
/// are measured by [`DashboardContext`] (rendered or recorded frames).
#[derive(Debug, Clone)]
pub struct MapBuild<M: DashboardMap> {
    /// The map.
    pub map: M,
    /// Its summary.
    pub summary: M::Summary,
}

/// A perception map of the dashboard experiments: the extension point of stage 1.
///
/// The default [`DashboardMap::train`] measures the map's errors on the context's training and
/// hold-out frames ([`DashboardContext::training_states`], rendered or recorded); a map whose
/// training data differ (a database of posed frames, dense frames) overrides it and returns its
/// own training states `x_d` (the safe set's data) with their errors.
pub trait DashboardMap: PerceptionMap<Frame> + Sized + Send + Sync + Clone {
    /// What the construction reports (written under `data.map` in `results.json`).
    type Summary: Serialize + Clone + Send + Sync;

    /// Builds (fits) the map.
    fn build(ctx: &DashboardContext<'_>) -> Result<MapBuild<Self>, SimError>;

    /// Whether the slope is estimated from the measured training and hold-out samples
    /// ([`Scenario::slope_samples`]) instead of from a grid of new frames in every ball (a map
    /// whose hold-out frames are dense around its training data, and whose every frame costs a
    /// localisation) \[false\].
    const MEASURED_SLOPE_SAMPLES: bool = false;

    /// The camera of the loop (training frames of the context, slope samples, rollouts)
    /// \[default: `[camera]`\]; a map that reads frames of its own working resolution returns
    /// that camera, so the loop renders exactly what the map was trained on.
    fn loop_camera(config: &DashboardConfig) -> CameraSpec {
        config.camera.spec()
    }

    /// Writes the map's own files into the result directory (for example the fitted map and
    /// its training data) and records them in `details` \[default: none\].
    fn write_outputs(
        details: &mut Self::Summary,
        dir: &OutputDir,
    ) -> Result<Vec<PathBuf>, SimError> {
        let _ = (details, dir);
        Ok(Vec::new())
    }

    /// Stage 1: the map, the training states and errors, the hold-out states and errors.
    fn train(
        ctx: &DashboardContext<'_>,
        pg: &Progress,
    ) -> Result<Trained<SceneCamera, Self, Self::Summary>, SimError> {
        let bar = pg.spinner("perception map");
        let built = Self::build(ctx)?;
        bar.finish();
        ctx.measure(built.map, built.summary, pg)
    }
}

/// Everything a map's construction may use.
pub struct DashboardContext<'a> {
    /// The configuration.
    pub config: &'a DashboardConfig,
    /// The camera of the loop (built-in world).
    pub camera: SceneCamera,
    /// The recording, when `data.recorded` is set.
    pub recording: Option<Recording>,
    /// The derived seeds.
    pub seeds: Seeds,
}

impl DashboardContext<'_> {
    /// The seed of the map's own random choices.
    pub fn map_seed(&self) -> u64 {
        derived_seed(self.config.seed, 7)
    }

    /// The nominal speed along the loop (state units per second).
    pub fn nominal_speed(&self) -> f64 {
        let r = self.camera.reference;
        std::f64::consts::TAU * r.radius / (r.period as f64 * self.config.training.dt)
    }

    /// Training and hold-out states of the rendered source: LQR trajectories around the loop
    /// (seeds `training` and `holdout`).
    pub fn training_states(&self) -> Result<(Vec<State>, Vec<State>), SimError> {
        let t = &self.config.training;
        let gain = crate::data::lqr_tracking_gain(t.dt, t.lqr_q, t.lqr_r)?;
        let r = &self.camera.reference;
        let flat = |v: Vec<Vec<State>>| v.into_iter().flatten().collect::<Vec<_>>();
        let train = tracking_trajectories(
            r,
            t.dt,
            &gain,
            t.steps,
            t.perturbation,
            t.trajectories,
            self.seeds.training,
        )?;
        let hold = tracking_trajectories(
            r,
            t.dt,
            &gain,
            t.steps,
            t.perturbation,
            t.holdout_trajectories,
            self.seeds.holdout,
        )?;
        Ok((flat(train), flat(hold)))
    }

    /// The state of a recorded pose: position from the pose, velocity along its heading at the
    /// nominal speed (the image depends on the heading, not the speed).
    pub fn recorded_state(&self, pose: &Pose) -> State {
        let m = self.config.plant.metres_per_unit;
        let v = self.nominal_speed();
        let (s, c) = pose.yaw.sin_cos();
        [pose.x / m, v * c, pose.y / m, v * s]
    }

    /// Stage 1 for a map whose training data are the context's frames: the errors of `map` on
    /// the training and hold-out frames (rendered from [`DashboardContext::training_states`], or
    /// loaded from the recording). Frames on which the map fails are counted, not used.
    pub fn measure<M: DashboardMap>(
        &self,
        map: M,
        summary: M::Summary,
        pg: &Progress,
    ) -> Result<Trained<SceneCamera, M, M::Summary>, SimError> {
        let mut failures = FailureCounts::new();
        let mut failed_positions = Vec::new();
        let (ts, te, hs, he) = match &self.recording {
            None => {
                let (train, hold) = self.training_states()?;
                let bar = pg.spinner("rendering training and hold-out frames");
                let (ts, te) = measure_errors_recording(
                    &self.camera,
                    &map,
                    &train,
                    self.seeds.pixel_noise,
                    &mut failures,
                    &mut failed_positions,
                )?;
                let (hs, he) = measure_errors_recording(
                    &self.camera,
                    &map,
                    &hold,
                    self.seeds.pixel_noise,
                    &mut failures,
                    &mut failed_positions,
                )?;
                bar.finish();
                (ts, te, hs, he)
            }
            Some(rec) => {
                let bar = pg.bar(rec.len() as u64, "recorded frames");
                let every = self.config.data.holdout_every;
                let results: Vec<Result<(State, crate::pipeline::Measurement), SimError>> = {
                    use rayon::prelude::*;
                    (0..rec.len())
                        .into_par_iter()
                        .map_init(
                            || map.scratch(),
                            |scratch, i| {
                                let frame = rec.load(i)?;
                                let x = self.recorded_state(&frame.pose);
                                let m = map.perceive(&frame, scratch)?;
                                bar.inc(1);
                                Ok((x, m))
                            },
                        )
                        .collect()
                };
                bar.finish();
                let (mut ts, mut te, mut hs, mut he) = (vec![], vec![], vec![], vec![]);
                for (i, r) in results.into_iter().enumerate() {
                    let (x, m) = r?;
                    match m {
                        crate::pipeline::Measurement::Estimate(y) => {
                            let e = [y[0] - x[0], y[1] - x[2]];
                            if (i + 1) % every == 0 {
                                hs.push(x);
                                he.push(e);
                            } else {
                                ts.push(x);
                                te.push(e);
                            }
                        }
                        crate::pipeline::Measurement::Failed(f) => {
                            *failures.entry(f.key().to_string()).or_insert(0) += 1;
                            failed_positions.push(position_of(&x));
                        }
                    }
                }
                (ts, te, hs, he)
            }
        };
        if ts.is_empty() || hs.is_empty() {
            return Err(SimError::Stage {
                stage: "data",
                message: format!(
                    "the map answered on {} training and {} hold-out frames (failures: {:?}); \
                     the error model needs at least one of each",
                    ts.len(),
                    hs.len(),
                    failures
                ),
            });
        }
        Ok(Trained {
            camera: self.camera.clone(),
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
}

/// The dashboard experiment for map `M` as a [`Scenario`].
pub struct DashboardScenario<'a, M> {
    ctx: DashboardContext<'a>,
    _map: std::marker::PhantomData<fn() -> M>,
}

impl<'a, M: DashboardMap> DashboardScenario<'a, M> {
    /// Validates `cfg`, generates the town, opens the recording (if any).
    pub fn new(cfg: &'a DashboardConfig) -> Result<Self, SimError> {
        cfg.validate()?;
        let scene = Arc::new(Scene::generate(cfg.scene_seed, &cfg.scene)?);
        let reference = LoopReference::of(&scene, &cfg.plant, cfg.reference.period);
        let camera = SceneCamera {
            scene,
            spec: M::loop_camera(cfg),
            plant: cfg.plant,
            reference,
            band: cfg.camera.view_band / cfg.plant.metres_per_unit,
        };
        let recording = match &cfg.data.recorded {
            Some(p) => {
                let rec = Recording::open(p)?;
                // The map learns from the recorded frames and runs on the rollouts' rendered
                // frames: both must be the same image size.
                let (rw, rh) = (rec.camera().width, rec.camera().height);
                if (rw, rh) != (cfg.camera.width, cfg.camera.height) {
                    return Err(invalid(
                        "data.recorded",
                        p.display(),
                        format!(
                            "frames of the camera's size {}x{} (the recording's are {rw}x{rh}: \
                             set [camera] width = {rw}, height = {rh})",
                            cfg.camera.width, cfg.camera.height
                        ),
                    ));
                }
                Some(rec)
            }
            None => None,
        };
        Ok(Self {
            ctx: DashboardContext {
                config: cfg,
                camera,
                recording,
                seeds: cfg.seeds(),
            },
            _map: std::marker::PhantomData,
        })
    }

    /// The context handed to the map.
    pub fn context(&self) -> &DashboardContext<'a> {
        &self.ctx
    }
}

impl<M: DashboardMap> Scenario for DashboardScenario<'_, M> {
    type Camera = SceneCamera;
    type Map = M;
    type Details = M::Summary;

    fn core(&self) -> CoreSettings<'_> {
        let cfg = self.ctx.config;
        CoreSettings {
            seeds: self.ctx.seeds,
            design: cfg.design_settings(),
            error_model: &cfg.error_model,
            rollouts: &cfg.rollouts,
        }
    }

    fn reference(&self) -> &dyn Reference {
        &self.ctx.camera.reference
    }

    fn train(&self, pg: &Progress) -> Result<Trained<SceneCamera, M, M::Summary>, SimError> {
        M::train(&self.ctx, pg)
    }

    /// Positions uniform in the band around the loop (inside the view band), when frames are
    /// rendered; none with a recording.
    fn test_points(&self) -> Vec<Vec<f64>> {
        use rand::{RngExt, SeedableRng};
        let n = self.ctx.config.error_model.test_points;
        if n == 0 || self.ctx.recording.is_some() {
            return Vec::new();
        }
        let r = self.ctx.camera.reference;
        let band = self.ctx.camera.band;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.ctx.seeds.test_points);
        (0..n)
            .map(|_| {
                let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let rho = r.radius + rng.random_range(-band..=band);
                vec![r.centre[0] + rho * phi.sin(), r.centre[1] - rho * phi.cos()]
            })
            .collect()
    }

    fn slope_samples(
        &self,
        trained: &Trained<SceneCamera, M, M::Summary>,
    ) -> Option<Vec<(Position, [f64; 2])>> {
        if self.ctx.recording.is_none() && !M::MEASURED_SLOPE_SAMPLES {
            return None;
        }
        Some(
            trained
                .training_states
                .iter()
                .zip(&trained.training_errors)
                .chain(trained.holdout_states.iter().zip(&trained.holdout_errors))
                .map(|(x, e)| (position_of(x), *e))
                .collect(),
        )
    }
}

/// Stage 1 of a dashboard run, for the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DashboardData {
    /// The map.
    pub map: MapKind,
    /// `rendered` (built-in world) or the recorded folder.
    pub source: String,
    /// Training frames with an error (the safe set's data).
    pub training_samples: usize,
    /// Hold-out frames with an error.
    pub holdout_samples: usize,
    /// `max ||e_d||_inf` over the training frames.
    pub train_max_abs: f64,
    /// `max ||e||_inf` over the hold-out frames.
    pub holdout_max_abs: f64,
    /// Frames on which the map failed, by reason.
    pub failures: FailureCounts,
    /// The camera of the rollouts.
    pub camera: CameraSpec,
    /// The reference loop (state units).
    pub reference: LoopReference,
    /// The map's own summary.
    pub details: serde_json::Value,
}

/// The dashboard experiment's summary (`results.json`).
pub type DashboardSummary = ExperimentSummary<DashboardConfig, DashboardData>;

/// Runs `reproduce dashboard` with the map named by `cfg.map.kind` into `out` (the outputs of
/// `reproduce synthetic`, plus `contact_sheet.png`; `manifest.json` last).
pub fn reproduce_dashboard(
    cfg: &DashboardConfig,
    out: &std::path::Path,
    opts: &RunOptions,
) -> Result<DashboardSummary, SimError> {
    match cfg.map.kind {
        MapKind::Oracle => reproduce_with::<OracleMap>(cfg, out, opts),
        MapKind::Vo => reproduce_with::<VoMap>(cfg, out, opts),
        MapKind::Cnn => reproduce_with::<CnnMap>(cfg, out, opts),
    }
}

fn max_abs(e: &[[f64; 2]]) -> f64 {
    e.iter()
        .map(|v| v[0].abs().max(v[1].abs()))
        .fold(0.0, f64::max)
}

/// [`reproduce_dashboard`] for a given map type.
pub fn reproduce_with<M: DashboardMap>(
    cfg: &DashboardConfig,
    out: &std::path::Path,
    opts: &RunOptions,
) -> Result<DashboardSummary, SimError> {
    cfg.validate()?;
    let started = SystemTime::now();
    let t0 = Instant::now();
    // The scenario (town, recording) is checked before anything is written.
    let scenario = DashboardScenario::<M>::new(cfg)?;
    let dir = OutputDir::create(out, opts.force)?;
    let mut st = run_stages(&scenario, opts.progress)?;
    let t_report = Instant::now();
    let units = format!("state units, 1 = {} m", cfg.plant.metres_per_unit);
    let mut files = write_report(&dir, cfg.training.dt, &st, &units)?;
    files.extend(M::write_outputs(&mut st.trained.details, &dir)?);
    if cfg.output.contact_sheet_frames > 0 {
        files.push(write_contact_sheet(&dir, scenario.context(), &cfg.output)?);
    }
    let tr = &st.trained;
    let data = DashboardData {
        map: cfg.map.kind,
        source: match &cfg.data.recorded {
            Some(p) => p.display().to_string(),
            None => "rendered".into(),
        },
        training_samples: tr.training_states.len(),
        holdout_samples: tr.holdout_states.len(),
        train_max_abs: max_abs(&tr.training_errors),
        holdout_max_abs: max_abs(&tr.holdout_errors),
        failures: tr.failures.clone(),
        camera: tr.camera.spec,
        reference: tr.camera.reference,
        details: serde_json::to_value(&tr.details).map_err(|source| SimError::Json {
            what: "map summary",
            source,
        })?,
    };
    let mut summary = DashboardSummary {
        config: cfg.clone(),
        seeds: cfg.seeds(),
        data,
        error_model: st.error_model.summary(&cfg.error_model),
        designs: st.designs,
        controllers: st.controllers,
        certificate_violations: st.certificate_violations,
        times: st.times,
        files: Vec::new(),
    };
    finish_run(
        &dir,
        &mut summary,
        files,
        cfg.seed,
        opts,
        (started, t0, t_report),
    )?;
    Ok(summary)
}

/// `contact_sheet.png`: frames at evenly spaced points of the reference loop (at the loop's
/// tangent heading), tiled four per row, each `frame_width x 3/4 frame_width`.
pub fn write_contact_sheet(
    dir: &OutputDir,
    ctx: &DashboardContext<'_>,
    out: &DashboardOutput,
) -> Result<PathBuf, SimError> {
    let n = out.contact_sheet_frames;
    let w = out.contact_sheet_frame_width;
    let h = (w * 3 / 4).max(1);
    let spec = CameraSpec::carla_dashboard(w, h).with_supersample(2);
    let cols = n.min(4);
    let rows = n.div_ceil(cols);
    let gap = 4u32;
    let (sw, sh) = (
        cols as u32 * w + (cols as u32 + 1) * gap,
        rows as u32 * h + (rows as u32 + 1) * gap,
    );
    let mut sheet = vec![255u8; 3 * (sw * sh) as usize];
    let r = &ctx.camera.reference;
    let m = ctx.config.plant.metres_per_unit;
    let mut frame = Frame::new(&spec);
    for i in 0..n {
        let k = i * r.period / n;
        let p = r.at(k);
        let pose = Pose::new(p[0] * m, p[1] * m, r.heading(k));
        render_into(&ctx.camera.scene, &spec, &pose, &mut frame)?;
        let (ox, oy) = (
            gap + (i % cols) as u32 * (w + gap),
            gap + (i / cols) as u32 * (h + gap),
        );
        for y in 0..h {
            let src = (3 * y * w) as usize;
            let dst = (3 * ((oy + y) * sw + ox)) as usize;
            sheet[dst..dst + 3 * w as usize].copy_from_slice(&frame.rgb[src..src + 3 * w as usize]);
        }
    }
    let png = Frame::from_parts(sw, sh, sheet, Vec::new(), Pose::default()).encode_png()?;
    Ok(dir.write_file("contact_sheet.png", &png)?)
}
