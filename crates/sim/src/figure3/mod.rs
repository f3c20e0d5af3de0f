//! Figure 3 of the paper as it was run: three panels, four controllers each, robust designs
//! with a fixed bound `||[I 0] Phi_xe||_L1 <= alpha` (the appendix, FIR length `T = 200`).
//!
//! * **(a)** the synthetic 64 x 64 blurry circle with its linear (ridge) map: the default
//!   `reproduce synthetic` experiment (`dt = 0.1`, `B = [0; 1]`);
//! * **(b)** visual odometry on the dashboard world: the `reproduce dashboard --map vo` defaults
//!   (rollout frames 320 x 240; `--camera 800x600` gives the paper's size);
//! * **(c)** the convolutional map on the dashboard world: the `reproduce dashboard --map cnn`
//!   defaults (its own working camera of 64 x 48 pixels, rollout frames 160 x 120); `--quick`
//!   uses the setting of `examples/dashboard/cnn-quick.toml` (3,000 dense frames, `r = 0.75`).
//!
//! Each panel is one run of the existing pipeline ([`crate::reproduce_synthetic`],
//! [`crate::dashboard::reproduce_dashboard`]) with `synthesis.fixed_alpha` set, so it writes the
//! usual results into its own directory and computes the data-derived error model and every
//! design's Theorem 4.1 certificate under it. The nominal designs are the pipeline's own
//! (nominal L1 and the Riccati LQG, sensor noise `eps_e = R0`); the robust ones are
//! [`alpha::design`].
//!
//! **The rule for `alpha`.** `alpha = ALPHA_FACTOR * alpha_min` with [`ALPHA_FACTOR`] = 2 and
//! `alpha_min` = [`alpha::alpha_min`], the smallest `||[I 0] Phi_xe||_L1` any achievable FIR
//! response of the panel's plant has (an LP; it depends on `dt`, `B` and `T` only). The factor
//! leaves the robust designs room to track (at `alpha_min` the design has no freedom left)
//! while keeping their perception-error gain within a factor 2 of the least any controller of
//! that plant can have; `1 / S_hat`, the largest `alpha` the small-gain argument allows, is
//! reported beside it. `--alpha LIST` sweeps other values.
//!
//! Outputs in `DIR`: the panel directories `a-synthetic/`, `b-vo/`, `c-cnn/` (and
//! `sweep/<panel>/alpha-<value>/` for a sweep), the composite `figure3.{png,svg}` drawn from the
//! panels' CSV files, `sweep_<panel>.{png,svg}` for a sweep, `figure3.json`
//! ([`Figure3Results`]) and `manifest.json` last.

pub mod alpha;

use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime};

use serde::{Deserialize, Serialize};
use sightline_report::{
    figure3_plot, line_plot, read_csv, LineSeries, Manifest, OutputDir, ProfilePanel, RunInfo,
    TrackingPanel, TrackingSeries, MANIFEST_FILE,
};

use crate::config::{DesignSettings, SyntheticConfig, TrackingNorm};
use crate::controllers::{ControllerKind, DesignRecord};
use crate::dashboard::{DashboardConfig, MapKind};
use crate::error::{invalid, SimError};
use crate::error_model::ErrorModelSummary;
use crate::summary::ControllerSummary;
use crate::RunOptions;

/// The factor of the `alpha` rule: `alpha = ALPHA_FACTOR * alpha_min` (module docs).
pub const ALPHA_FACTOR: f64 = 2.0;

/// Rollouts per controller of `--quick`.
pub const QUICK_ROLLOUTS: usize = 20;

/// One panel of Figure 3.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Panel {
    /// (a) the linear map on synthetic images.
    A,
    /// (b) visual odometry on the dashboard world.
    B,
    /// (c) the convolutional map on the dashboard world.
    C,
}

impl Panel {
    /// All three, in the paper's order.
    pub const ALL: [Panel; 3] = [Panel::A, Panel::B, Panel::C];

    /// `a`, `b`, `c`.
    pub fn name(self) -> &'static str {
        match self {
            Panel::A => "a",
            Panel::B => "b",
            Panel::C => "c",
        }
    }

    /// The panel's directory.
    pub fn dir(self) -> &'static str {
        match self {
            Panel::A => "a-synthetic",
            Panel::B => "b-vo",
            Panel::C => "c-cnn",
        }
    }

    /// The panel's title.
    pub fn title(self) -> &'static str {
        match self {
            Panel::A => "(a) linear map, synthetic images",
            Panel::B => "(b) visual odometry, dashboard",
            Panel::C => "(c) convolutional map, dashboard",
        }
    }

    /// The panel named `s` (`a`, `b`, `c`); the error names `field`.
    pub fn parse(s: &str, field: &'static str) -> Result<Panel, SimError> {
        Panel::ALL
            .into_iter()
            .find(|p| p.name() == s.trim())
            .ok_or_else(|| invalid(field, s, "a panel of Figure 3: a, b or c"))
    }
}

/// One `alpha` of a sweep: for one panel, or (`panel = None`) for every panel run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AlphaSpec {
    /// The panel, or every panel.
    pub panel: Option<Panel>,
    /// The bound on `||[I 0] Phi_xe||_L1`.
    pub value: f64,
}

/// Parses `--alpha LIST`: comma-separated entries `VALUE` (every panel) or `PANEL:VALUE`, e.g.
/// `0.5,1,2` or `a:1.5,b:0.8`. Each value must be a finite number > 0.
pub fn parse_alpha_list(s: &str) -> Result<Vec<AlphaSpec>, SimError> {
    let mut out = Vec::new();
    for entry in s.split(',') {
        let entry = entry.trim();
        if entry.is_empty() {
            return Err(invalid(
                "--alpha",
                format!("{s:?}"),
                "comma-separated values > 0, each optionally PANEL:VALUE (a, b, c)",
            ));
        }
        let (panel, value) = match entry.split_once(':') {
            Some((p, v)) => (Some(Panel::parse(p, "--alpha (panel)")?), v),
            None => (None, entry),
        };
        let v: f64 = value
            .trim()
            .parse()
            .map_err(|_| invalid("--alpha", entry, "a number > 0 (for example 0.5 or b:0.8)"))?;
        if !(v.is_finite() && v > 0.0) {
            return Err(invalid(
                "--alpha",
                entry,
                "a finite number > 0 (alpha bounds ||[I 0] Phi_xe||_L1)",
            ));
        }
        out.push(AlphaSpec { panel, value: v });
    }
    Ok(out)
}

/// Parses `--panels LIST` (`a,b,c` or a subset), in the paper's order without repeats.
pub fn parse_panels(s: &str) -> Result<Vec<Panel>, SimError> {
    let mut v = s
        .split(',')
        .map(|p| Panel::parse(p, "--panels"))
        .collect::<Result<Vec<_>, _>>()?;
    v.sort();
    v.dedup();
    Ok(v)
}

/// Parses `--camera WxH` (for example `800x600`).
pub fn parse_camera(s: &str) -> Result<(u32, u32), SimError> {
    let bad = || invalid("--camera", s, "WIDTHxHEIGHT in pixels, for example 800x600");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if w == 0 || h == 0 {
        return Err(bad());
    }
    Ok((w, h))
}

/// How `reproduce figure3` is run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Figure3Options {
    /// Rollouts per controller [omitted: 200, or [`QUICK_ROLLOUTS`] with `quick`].
    pub rollouts: Option<usize>,
    /// The quick setting (module docs).
    pub quick: bool,
    /// Base seed of every panel [omitted: each panel's default, 0].
    pub seed: Option<u64>,
    /// The panels to run (default all three).
    pub panels: Vec<Panel>,
    /// `alpha` values to sweep (none: no sweep).
    pub alphas: Vec<AlphaSpec>,
    /// Rollout camera of panel (b), `(width, height)` [omitted: 320 x 240].
    pub camera: Option<(u32, u32)>,
}

impl Default for Figure3Options {
    fn default() -> Self {
        Self {
            rollouts: None,
            quick: false,
            seed: None,
            panels: Panel::ALL.to_vec(),
            alphas: Vec::new(),
            camera: None,
        }
    }
}

/// The experiment of one panel.
#[derive(Debug, Clone, PartialEq)]
pub enum PanelConfig {
    /// Panel (a).
    Synthetic(Box<SyntheticConfig>),
    /// Panels (b) and (c).
    Dashboard(Box<DashboardConfig>),
}

impl PanelConfig {
    /// The design settings (plant, synthesis).
    pub fn design_settings(&self) -> DesignSettings {
        match self {
            PanelConfig::Synthetic(c) => c.design_settings(),
            PanelConfig::Dashboard(c) => c.design_settings(),
        }
    }

    /// Sets `synthesis.fixed_alpha`.
    pub fn set_alpha(&mut self, alpha: f64) {
        match self {
            PanelConfig::Synthetic(c) => c.synthesis.fixed_alpha = Some(alpha),
            PanelConfig::Dashboard(c) => c.synthesis.fixed_alpha = Some(alpha),
        }
    }

    /// Validates the experiment.
    pub fn validate(&self) -> Result<(), SimError> {
        match self {
            PanelConfig::Synthetic(c) => c.validate(),
            PanelConfig::Dashboard(c) => c.validate(),
        }
    }

    /// Metres per state unit (dashboard panels).
    pub fn metres_per_unit(&self) -> Option<f64> {
        match self {
            PanelConfig::Synthetic(_) => None,
            PanelConfig::Dashboard(c) => Some(c.plant.metres_per_unit),
        }
    }

    /// The rollouts' tracking norm.
    pub fn tracking_norm(&self) -> TrackingNorm {
        match self {
            PanelConfig::Synthetic(c) => c.rollouts.tracking_norm,
            PanelConfig::Dashboard(c) => c.rollouts.tracking_norm,
        }
    }

    /// The rollout camera, as text.
    pub fn camera(&self) -> String {
        match self {
            PanelConfig::Synthetic(c) => format!("{} x {}", c.camera.width, c.camera.height),
            PanelConfig::Dashboard(c) => format!(
                "{} x {} (supersample {})",
                c.camera.width, c.camera.height, c.camera.supersample
            ),
        }
    }
}

/// The experiment of `panel` under `opts` (before `alpha` is set).
pub fn panel_config(panel: Panel, opts: &Figure3Options) -> PanelConfig {
    let count = opts
        .rollouts
        .unwrap_or(if opts.quick { QUICK_ROLLOUTS } else { 200 });
    match panel {
        Panel::A => {
            let mut c = SyntheticConfig::default();
            c.rollouts.count = count;
            if let Some(s) = opts.seed {
                c.seed = s;
            }
            PanelConfig::Synthetic(Box::new(c))
        }
        Panel::B | Panel::C => {
            let kind = if panel == Panel::B {
                MapKind::Vo
            } else {
                MapKind::Cnn
            };
            let mut c = DashboardConfig::for_map(kind);
            c.rollouts.count = count;
            if let Some(s) = opts.seed {
                c.seed = s;
            }
            if panel == Panel::B {
                if let Some((w, h)) = opts.camera {
                    c.camera.width = w;
                    c.camera.height = h;
                }
            }
            if panel == Panel::C && opts.quick {
                // examples/dashboard/cnn-quick.toml
                c.map.cnn.validation_frames = 500;
                c.map.cnn.holdout_frames = 300;
                c.map.cnn.data.frames = 3000;
                c.error_model.radius = Some(0.75);
                c.error_model.max_slope_points = Some(1000);
                c.error_model.test_points = 300;
            }
            PanelConfig::Dashboard(Box::new(c))
        }
    }
}

/// A panel ready to run: its experiment, `alpha_min`, the rule's `alpha` and its sweep values.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedPanel {
    /// Which panel.
    pub panel: Panel,
    /// Its experiment (`fixed_alpha` not yet set).
    pub config: PanelConfig,
    /// The smallest achievable `||[I 0] Phi_xe||_L1` of its plant.
    pub alpha_min: f64,
    /// `ALPHA_FACTOR * alpha_min`.
    pub alpha: f64,
    /// The sweep's values for this panel (ascending, without repeats).
    pub sweep: Vec<f64>,
}

/// Validates everything and computes each panel's `alpha_min` (one small LP per distinct plant);
/// nothing is written. An `alpha` of the sweep below its panel's `alpha_min` is an error that
/// states that value; so are a sweep entry for a panel that is not run and `--camera` without
/// panel (b).
pub fn plan(opts: &Figure3Options) -> Result<Vec<PlannedPanel>, SimError> {
    if opts.panels.is_empty() {
        return Err(invalid("--panels", "(none)", "at least one of a, b, c"));
    }
    if let Some(n) = opts.rollouts {
        if n == 0 {
            return Err(invalid("--rollouts", 0, "an integer >= 1"));
        }
    }
    if let Some((w, h)) = opts.camera {
        if !opts.panels.contains(&Panel::B) {
            return Err(invalid(
                "--camera",
                format!("{w}x{h}"),
                "only with panel b (the visual-odometry panel); add b to --panels or omit it",
            ));
        }
    }
    for a in &opts.alphas {
        if !(a.value.is_finite() && a.value > 0.0) {
            return Err(invalid("--alpha", a.value, "a finite number > 0"));
        }
        if let Some(p) = a.panel {
            if !opts.panels.contains(&p) {
                return Err(invalid(
                    "--alpha (panel)",
                    p.name(),
                    "a panel that is run (see --panels)",
                ));
            }
        }
    }
    let mut out = Vec::new();
    for &panel in &opts.panels {
        let config = panel_config(panel, opts);
        config.validate()?;
        let alpha_min = alpha::alpha_min(&config.design_settings())?;
        let mut sweep: Vec<f64> = opts
            .alphas
            .iter()
            .filter(|a| a.panel.is_none_or(|p| p == panel))
            .map(|a| a.value)
            .collect();
        sweep.sort_by(f64::total_cmp);
        sweep.dedup();
        if let Some(&low) = sweep.first() {
            if low < alpha_min {
                return Err(SimError::InvalidConfig {
                    field: "--alpha",
                    value: format!("{low} (panel {})", panel.name()),
                    fix: format!(
                        "at least the smallest achievable ||[I 0] Phi_xe||_L1 of panel {}'s plant, \
                         {alpha_min:.6} (below it no controller exists)",
                        panel.name()
                    ),
                });
            }
        }
        out.push(PlannedPanel {
            panel,
            config,
            alpha_min,
            alpha: ALPHA_FACTOR * alpha_min,
            sweep,
        });
    }
    Ok(out)
}

/// Theorem 4.1 under the data-derived error model, for one design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CertificateStatus {
    /// `certified`, `not_certified` (the robustness row is missed), `no_certificate` (no norm
    /// to certify with) or `no_controller` (the synthesis produced none).
    pub status: String,
    /// `1 - condition_lhs`: `>= 0` when certified, else minus the amount by which the row is
    /// missed.
    pub margin: Option<f64>,
    /// The robustness row's left-hand side `(S + R0/r) ||Phi_xe|| + ||xhat - x_d|| / r`.
    pub condition_lhs: Option<f64>,
    /// The loop gain `S ||[I 0] Phi_xe||_L1`.
    pub loop_gain: Option<f64>,
    /// The certified bound on `||e||` (certified designs).
    pub gamma: Option<f64>,
}

/// One controller of one panel (state units; `metres_per_unit` of the panel converts).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerResult {
    /// Which design.
    pub kind: ControllerKind,
    /// Label.
    pub label: String,
    /// The fixed bound (robust designs).
    pub alpha: Option<f64>,
    /// The synthesis' verified status.
    pub design_status: String,
    /// `||[I 0] Phi_xe||_L1` of the design (recomputed from its response).
    pub phi_xe_l1: Option<f64>,
    /// Rollouts run (0 when no controller was produced).
    pub rollouts: usize,
    /// Median over rollouts of the worst tracking error.
    pub worst_tracking_median: Option<f64>,
    /// Its lower quartile.
    pub worst_tracking_q25: Option<f64>,
    /// Its upper quartile.
    pub worst_tracking_q75: Option<f64>,
    /// Share of rollouts that left the view (synthetic) or the street (dashboard).
    pub left_share: Option<f64>,
    /// Steps, over all rollouts, at which the map gave no measurement.
    pub perception_failures: usize,
    /// Share of rollouts with at least one perception failure.
    pub perception_failure_share: Option<f64>,
    /// The largest perception error over the rollouts.
    pub max_perception_error: Option<f64>,
    /// Theorem 4.1 under the data-derived model.
    pub certificate: CertificateStatus,
    /// The design's notes or the reason it produced no controller.
    pub diagnosis: Option<String>,
}

/// The data-derived error model of a panel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PanelModel {
    /// `R0`.
    pub r0: f64,
    /// `S_hat`.
    pub slope: f64,
    /// `r`.
    pub radius: f64,
    /// `1 / S_hat`: the small-gain limit on `||[I 0] Phi_xe||_L1`.
    pub one_over_slope: f64,
}

/// One panel's results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PanelResult {
    /// `a`, `b`, `c`.
    pub panel: Panel,
    /// Title.
    pub title: String,
    /// Its directory (relative to the output directory).
    pub dir: String,
    /// The rollout camera.
    pub camera: String,
    /// Metres per state unit (dashboard panels).
    pub metres_per_unit: Option<f64>,
    /// The norm of the tracking errors.
    pub tracking_norm: TrackingNorm,
    /// The fixed bound of its robust designs.
    pub alpha: f64,
    /// The smallest achievable `||[I 0] Phi_xe||_L1` of its plant.
    pub alpha_min: f64,
    /// The data-derived error model.
    pub error_model: PanelModel,
    /// The four controllers, in [`ControllerKind::ALL`] order.
    pub controllers: Vec<ControllerResult>,
}

/// One `alpha` of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepPoint {
    /// Which panel.
    pub panel: Panel,
    /// The bound.
    pub alpha: f64,
    /// Its directory.
    pub dir: String,
    /// The four controllers.
    pub controllers: Vec<ControllerResult>,
}

/// `figure3.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Figure3Results {
    /// How `alpha` was chosen.
    pub alpha_rule: String,
    /// The rule's factor.
    pub alpha_factor: f64,
    /// Whether the quick setting ran.
    pub quick: bool,
    /// The panels.
    pub panels: Vec<PanelResult>,
    /// The sweep (empty without `--alpha`).
    pub sweep: Vec<SweepPoint>,
}

fn certificate_status(d: Option<&DesignRecord>, has_controller: bool) -> CertificateStatus {
    let cert = d.and_then(|d| d.certificate.as_ref());
    let status = match (has_controller, cert) {
        (false, _) => "no_controller",
        (true, None) => "no_certificate",
        (true, Some(c)) if c.verdict.is_certified() => "certified",
        (true, Some(_)) => "not_certified",
    };
    CertificateStatus {
        status: status.into(),
        margin: cert.map(|c| c.margin),
        condition_lhs: cert.map(|c| c.condition_lhs),
        loop_gain: cert.map(|c| c.loop_gain),
        gamma: cert.and_then(|c| c.gamma),
    }
}

fn controller_results(
    designs: &[DesignRecord],
    controllers: &[ControllerSummary],
    alpha: f64,
) -> Vec<ControllerResult> {
    ControllerKind::ALL
        .iter()
        .map(|&kind| {
            let d = designs.iter().find(|d| d.kind == kind);
            let c = controllers.iter().find(|c| c.kind == kind);
            let rollouts = c.map_or(0, |c| c.rollouts);
            ControllerResult {
                kind,
                label: kind.label().into(),
                alpha: matches!(kind, ControllerKind::RobustL1 | ControllerKind::RobustLqg)
                    .then_some(alpha),
                design_status: d.map_or("missing".into(), |d| d.status.to_string()),
                phi_xe_l1: d.and_then(|d| d.phi_xe_l1),
                rollouts,
                worst_tracking_median: c.and_then(|c| c.worst_tracking_median),
                worst_tracking_q25: c.and_then(|c| c.worst_tracking_q25),
                worst_tracking_q75: c.and_then(|c| c.worst_tracking_q75),
                left_share: c.and_then(|c| c.left_view_share),
                perception_failures: c.map_or(0, |c| c.perception_failures),
                perception_failure_share: c.and_then(|c| c.perception_failure_share),
                max_perception_error: c.and_then(|c| c.max_perception_error),
                certificate: certificate_status(d, rollouts > 0),
                diagnosis: d.and_then(|d| d.diagnosis.clone()),
            }
        })
        .collect()
}

/// Runs one panel's experiment into `dir` and returns its controllers and error model.
type PanelOutcome = (Vec<DesignRecord>, ErrorModelSummary, Vec<ControllerSummary>);

fn run_panel(
    config: &PanelConfig,
    dir: &Path,
    opts: &RunOptions,
) -> Result<PanelOutcome, SimError> {
    match config {
        PanelConfig::Synthetic(c) => {
            let s = crate::reproduce_synthetic(c, dir, opts)?;
            Ok((s.designs, s.error_model, s.controllers))
        }
        PanelConfig::Dashboard(c) => {
            let s = crate::dashboard::reproduce_dashboard(c, dir, opts)?;
            Ok((s.designs, s.error_model, s.controllers))
        }
    }
}

fn panel_results(
    designs: &[DesignRecord],
    em: &ErrorModelSummary,
    controllers: &[ControllerSummary],
    alpha: f64,
) -> (PanelModel, Vec<ControllerResult>) {
    let m = em.model;
    (
        PanelModel {
            r0: m.r0,
            slope: m.slope,
            radius: m.radius,
            one_over_slope: 1.0 / m.slope,
        },
        controller_results(designs, controllers, alpha),
    )
}

/// `alpha` as a directory name: `alpha-0.5`.
fn alpha_dir(v: f64) -> String {
    format!("alpha-{v}")
}

/// Every directory a run would write results into (for the check before anything is written).
fn result_dirs(out: &Path, plan: &[PlannedPanel]) -> Vec<PathBuf> {
    let mut v = vec![out.to_path_buf()];
    for p in plan {
        v.push(out.join(p.panel.dir()));
        for &a in &p.sweep {
            v.push(out.join("sweep").join(p.panel.name()).join(alpha_dir(a)));
        }
    }
    v
}

/// Runs Figure 3 into `out` (module docs). Every input is checked before anything is written;
/// an `out` (or panel directory) that already holds results is refused unless `run.force`.
pub fn reproduce_figure3(
    opts: &Figure3Options,
    out: &Path,
    run: &RunOptions,
) -> Result<Figure3Results, SimError> {
    let started = SystemTime::now();
    let t0 = Instant::now();
    let plan = plan(opts)?;
    if !run.force {
        for d in result_dirs(out, &plan) {
            if d.join(MANIFEST_FILE).exists() {
                return Err(sightline_report::ReportError::ResultsExist { dir: d }.into());
            }
        }
    }
    let dir = OutputDir::create(out, run.force)?;
    let mut panels = Vec::new();
    let mut sweep = Vec::new();
    let mut files: Vec<PathBuf> = Vec::new();
    for p in &plan {
        let mut cfg = p.config.clone();
        cfg.set_alpha(p.alpha);
        let pdir = dir.join(p.panel.dir());
        let (designs, em, controllers) = run_panel(&cfg, &pdir, run)?;
        files.push(pdir.join(MANIFEST_FILE));
        let (model, rows) = panel_results(&designs, &em, &controllers, p.alpha);
        panels.push(PanelResult {
            panel: p.panel,
            title: p.panel.title().into(),
            dir: p.panel.dir().into(),
            camera: cfg.camera(),
            metres_per_unit: cfg.metres_per_unit(),
            tracking_norm: cfg.tracking_norm(),
            alpha: p.alpha,
            alpha_min: p.alpha_min,
            error_model: model,
            controllers: rows,
        });
        for &a in &p.sweep {
            let mut cfg = p.config.clone();
            cfg.set_alpha(a);
            let rel = PathBuf::from("sweep")
                .join(p.panel.name())
                .join(alpha_dir(a));
            let sdir = dir.join(&rel);
            let (designs, em, controllers) = run_panel(&cfg, &sdir, run)?;
            files.push(sdir.join(MANIFEST_FILE));
            let (_, rows) = panel_results(&designs, &em, &controllers, a);
            sweep.push(SweepPoint {
                panel: p.panel,
                alpha: a,
                dir: rel.to_string_lossy().into_owned(),
                controllers: rows,
            });
        }
    }
    let f = write_composite(&dir, &panels)?;
    files.extend(f);
    files.extend(write_sweep_plots(&dir, &panels, &sweep)?);
    let results = Figure3Results {
        alpha_rule: format!(
            "alpha = {ALPHA_FACTOR} x alpha_min, alpha_min = the smallest ||[I 0] Phi_xe||_L1 of \
             an achievable FIR response of the panel's plant (LP)"
        ),
        alpha_factor: ALPHA_FACTOR,
        quick: opts.quick,
        panels,
        sweep,
    };
    let mut text = serde_json::to_string_pretty(&results).map_err(|source| SimError::Json {
        what: "figure3.json",
        source,
    })?;
    text.push('\n');
    files.push(dir.write_file("figure3.json", text.as_bytes())?);
    let config = serde_json::to_value(opts).map_err(|source| SimError::Json {
        what: "figure3 options",
        source,
    })?;
    let info = RunInfo {
        tool: "sightline".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        command_line: run.command_line.clone(),
        config,
        seeds: serde_json::json!({ "base": opts.seed.unwrap_or(0) }),
    };
    Manifest::build(&dir, info, started, t0.elapsed(), &files)?.write(&dir)?;
    Ok(results)
}

/// A column of a CSV file by name.
fn column(data: &sightline_report::CsvData, name: &str, file: &Path) -> Result<Vec<f64>, SimError> {
    data.header
        .iter()
        .position(|h| h == name)
        .map(|i| data.columns[i].clone())
        .ok_or_else(|| SimError::Stage {
            stage: "figure3",
            message: format!("{} has no column {name:?}", file.display()),
        })
}

/// The composite `figure3.{png,svg}`, drawn from each panel's `error_profile_points.csv`,
/// `error_profile_bins.csv` and `tracking_error.csv` (dashboard panels in metres).
pub fn write_composite(dir: &OutputDir, panels: &[PanelResult]) -> Result<Vec<PathBuf>, SimError> {
    let mut columns = Vec::new();
    for p in panels {
        let pdir = dir.join(&p.dir);
        let (scale, unit) = match p.metres_per_unit {
            Some(m) => (m, "m".to_string()),
            None => (1.0, "world units".to_string()),
        };
        let pts_file = pdir.join("error_profile_points.csv");
        let pts = read_csv(&pts_file)?;
        let dist: Vec<f64> = column(&pts, "distance", &pts_file)?
            .iter()
            .map(|v| v * scale)
            .collect();
        let err: Vec<f64> = column(&pts, "error_inf", &pts_file)?
            .iter()
            .map(|v| v * scale)
            .collect();
        let bins_file = pdir.join("error_profile_bins.csv");
        let bins = read_csv(&bins_file)?;
        let (lo, hi, mx) = (
            column(&bins, "lo", &bins_file)?,
            column(&bins, "hi", &bins_file)?,
            column(&bins, "max_error_or_nan", &bins_file)?,
        );
        let (mut bx, mut by) = (Vec::new(), Vec::new());
        for ((l, h), m) in lo.iter().zip(&hi).zip(&mx) {
            if m.is_finite() {
                bx.push(0.5 * (l + h) * scale);
                by.push(m * scale);
            }
        }
        let em = p.error_model;
        let profile = ProfilePanel {
            title: p.title.clone(),
            x_label: format!("distance to training data ||x - x_d||_inf ({unit})"),
            y_label: format!("||p(z) - Cx||_inf ({unit})"),
            distance: dist,
            error: err,
            bin_x: bx,
            bin_max: by,
            bound: Some((em.r0 * scale, em.slope, em.radius * scale)),
        };
        let tr_file = pdir.join("tracking_error.csv");
        let mut series = Vec::new();
        let mut missing = Vec::new();
        let tr = if tr_file.exists() {
            Some(read_csv(&tr_file)?)
        } else {
            None
        };
        for c in &p.controllers {
            let key = c.label.replace(' ', "_");
            let s = match &tr {
                Some(tr) if c.rollouts > 0 => {
                    let x = column(tr, "time_s", &tr_file)?;
                    let get = |suffix: &str| -> Result<Vec<f64>, SimError> {
                        Ok(column(tr, &format!("{key}_{suffix}"), &tr_file)?
                            .iter()
                            .map(|v| v * scale)
                            .collect())
                    };
                    Some(TrackingSeries {
                        label: c.label.clone(),
                        x,
                        median: get("median")?,
                        lower: get("q25")?,
                        upper: get("q75")?,
                    })
                }
                _ => {
                    missing.push(format!("{}: no controller", c.label));
                    None
                }
            };
            series.push(s);
        }
        let norm = crate::report::norm_subscript(p.tracking_norm);
        let tracking = TrackingPanel {
            title: format!(
                "{} rollouts per controller, alpha = {:.3}",
                p.controllers.iter().map(|c| c.rollouts).max().unwrap_or(0),
                p.alpha
            ),
            x_label: "time (s)".into(),
            y_label: format!("tracking error ||C x_k - r_k||_{norm} ({unit})"),
            series,
            note: (!missing.is_empty()).then(|| missing.join("\n")),
        };
        columns.push((profile, tracking));
    }
    let labels: Vec<String> = ControllerKind::ALL
        .iter()
        .map(|k| match k {
            ControllerKind::RobustL1 | ControllerKind::RobustLqg => {
                format!("{} (fixed alpha)", k.label())
            }
            _ => k.label().to_string(),
        })
        .collect();
    let f = figure3_plot(
        dir.join("figure3"),
        "Figure 3: error profiles (top), tracking from pixels (bottom)",
        &labels,
        &columns,
    )?;
    Ok(f.paths().to_vec())
}

/// `sweep_<panel>_tracking.{png,svg}` (median worst tracking error against `alpha`) and
/// `sweep_<panel>_left.{png,svg}` (share of rollouts that leave) for each swept panel; the
/// nominal designs (which do not depend on `alpha`) as dashed horizontal lines.
pub fn write_sweep_plots(
    dir: &OutputDir,
    panels: &[PanelResult],
    sweep: &[SweepPoint],
) -> Result<Vec<PathBuf>, SimError> {
    let mut files = Vec::new();
    for p in panels {
        let pts: Vec<&SweepPoint> = sweep.iter().filter(|s| s.panel == p.panel).collect();
        if pts.is_empty() {
            continue;
        }
        let scale = p.metres_per_unit.unwrap_or(1.0);
        let unit = if p.metres_per_unit.is_some() {
            "m"
        } else {
            "world units"
        };
        let alphas: Vec<f64> = pts.iter().map(|s| s.alpha).collect();
        let (a0, a1) = (alphas[0], alphas[alphas.len() - 1]);
        type Metric = fn(&ControllerResult) -> Option<f64>;
        let metrics: [(&str, &str, Metric, f64); 2] = [
            (
                "tracking",
                "median worst tracking error",
                |c| c.worst_tracking_median,
                scale,
            ),
            (
                "left",
                "share of rollouts that leave",
                |c| c.left_share,
                1.0,
            ),
        ];
        for (stem, what, get, sc) in metrics {
            let mut lines = Vec::new();
            for (i, kind) in ControllerKind::ALL.iter().enumerate() {
                let robust = matches!(kind, ControllerKind::RobustL1 | ControllerKind::RobustLqg);
                if robust {
                    let (x, y): (Vec<f64>, Vec<f64>) = pts
                        .iter()
                        .filter_map(|s| get(&s.controllers[i]).map(|v| (s.alpha, v * sc)))
                        .unzip();
                    if !x.is_empty() {
                        lines.push(LineSeries::new(kind.label(), x, y).with_markers());
                    }
                } else if let Some(v) = get(&p.controllers[i]) {
                    lines.push(
                        LineSeries::new(
                            format!("{} (no alpha)", kind.label()),
                            vec![a0, a1],
                            vec![v * sc, v * sc],
                        )
                        .dashed(),
                    );
                }
            }
            if lines.is_empty() {
                continue;
            }
            let y_label = if stem == "tracking" {
                format!("{what} ({unit})")
            } else {
                what.to_string()
            };
            let f = line_plot(
                dir.join(format!("sweep_{}_{stem}", p.panel.name())),
                &format!("{}: {what} against alpha", p.title),
                "alpha (bound on ||[I 0] Phi_xe||_L1)",
                &y_label,
                &lines,
                false,
            )?;
            files.extend(f.paths());
        }
    }
    Ok(files)
}
