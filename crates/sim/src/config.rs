//! Settings of the synthetic experiment, loadable from TOML, validated before any work starts.
//!
//! Every field has a default (in brackets in its doc line); a TOML file only names what it
//! changes, and unknown keys are rejected (`deny_unknown_fields`), so a typo is an error, not a
//! silently ignored option. Example:
//!
//! ```toml
//! seed = 7
//! [rollouts]
//! count = 50
//! [error_model]
//! radius = 0.3          # omit for the automatic rule
//! ```

use serde::{Deserialize, Serialize};
use sightline_vision::{
    CameraConfig, CircleReference, FieldOfView, NoiseScale, Normalization, PixelGrid,
};

use crate::error::{invalid, SimError};
use crate::types::FailurePolicy;

/// The whole experiment of Section 5 (synthetic images), stage by stage.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SyntheticConfig {
    /// Base seed \[0\]. Every random choice uses a seed derived from it and a fixed purpose tag
    /// (see [`SyntheticConfig::seeds`]), so one number reproduces the whole run.
    pub seed: u64,
    /// The synthetic camera.
    pub camera: CameraSettings,
    /// The nominal circular reference (training and rollouts).
    pub reference: ReferenceSettings,
    /// Training data and the ridge perception map.
    pub training: TrainingSettings,
    /// The data-dependent error model `(R0, S, r)` and the error profile.
    pub error_model: ErrorModelSettings,
    /// The four controllers.
    pub synthesis: SynthesisSettings,
    /// Closed-loop rollouts.
    pub rollouts: RolloutSettings,
    /// Optional artefacts.
    pub output: OutputSettings,
}

/// The blurry-circle camera (`sightline_vision::CameraConfig` with defaults for every field).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraSettings {
    /// Image width in pixels \[64\].
    pub width: usize,
    /// Image height in pixels \[64\].
    pub height: usize,
    /// World interval `[x_min, x_max]` shown by the image (default `[-2, 2]`).
    pub fov_x: [f64; 2],
    /// World interval `[y_min, y_max]` shown by the image (default `[-2, 2]`).
    pub fov_y: [f64; 2],
    /// Blob standard deviation in world units \[0.6\]: wide enough that the linear map's error
    /// grows slowly enough away from the training data for the robust program to be feasible
    /// (with 0.2 it is infeasible at every radius; see `crates/sim/RESULTS.md`).
    pub sigma: f64,
    /// Peak brightness \[1\].
    pub intensity: f64,
    /// Standard deviation of i.i.d. Gaussian pixel noise \[0\]. With 0 the loop uses the exact
    /// separable render-and-predict identity; with noise it renders full images.
    pub pixel_noise_std: f64,
    /// Blob standard deviation as a fraction of the field of view's x-width [omitted: use
    /// `sigma`]. When given it replaces `sigma` (`sigma = sigma_fraction * (fov_x[1] - fov_x[0])`);
    /// the authors' first public code uses 0.06 on the field `[-0.5, 0.5)`.
    pub sigma_fraction: Option<f64>,
    /// Pixel sample points \[`cell_centres`\]; `lower_edges` is the grid `mgrid / n - 0.5` of the
    /// authors' code on the field `[-0.5, 0.5)` (`sightline_vision::PixelGrid`).
    pub pixel_grid: PixelGrid,
    /// `absolute` \[default\] or `relative_to_max`: the noise std is `pixel_noise_std` times the
    /// noiseless image's maximum (`sightline_vision::NoiseScale`).
    pub noise_scale: NoiseScale,
    /// `none` \[default\] or `min_max`: each image scaled to `[0, 1]` after the noise
    /// (`sightline_vision::Normalization`; images are then always rendered in full).
    pub normalization: Normalization,
}

impl Default for CameraSettings {
    fn default() -> Self {
        let c = CameraConfig::default();
        Self {
            width: c.width,
            height: c.height,
            fov_x: c.fov.x,
            fov_y: c.fov.y,
            sigma: 0.6,
            intensity: c.intensity,
            pixel_noise_std: c.pixel_noise_std,
            sigma_fraction: None,
            pixel_grid: c.pixel_grid,
            noise_scale: c.noise_scale,
            normalization: c.normalization,
        }
    }
}

impl CameraSettings {
    /// The vision crate's camera configuration.
    pub fn to_camera_config(&self) -> CameraConfig {
        CameraConfig {
            width: self.width,
            height: self.height,
            fov: FieldOfView {
                x: self.fov_x,
                y: self.fov_y,
            },
            sigma: self.effective_sigma(),
            intensity: self.intensity,
            pixel_noise_std: self.pixel_noise_std,
            pixel_grid: self.pixel_grid,
            noise_scale: self.noise_scale,
            normalization: self.normalization,
        }
    }

    /// The blob standard deviation in world units (`sigma_fraction` times the x-width, or
    /// `sigma`).
    pub fn effective_sigma(&self) -> f64 {
        match self.sigma_fraction {
            Some(f) => f * (self.fov_x[1] - self.fov_x[0]),
            None => self.sigma,
        }
    }
}

/// The nominal reference `r_k = center + radius (cos(2 pi k/period), sin(2 pi k/period))`,
/// reference velocities zero (the trackers get no feedforward).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReferenceSettings {
    /// Centre (default `[0, 0]`).
    pub center: [f64; 2],
    /// Radius \[1\].
    pub radius: f64,
    /// Steps per revolution \[200\] (20 s at `dt = 0.1`). With 100 the LQR data-collecting
    /// controller lags the reference by about 0.15 (radius 0.85 instead of 1), so the reference
    /// is far from the training data (`r_ref ~ 0.17-0.28`) and the robust program is
    /// infeasible.
    pub period: usize,
    /// Steps per revolution as a real number [omitted: `period`]; replaces `period` when given.
    /// The authors' first public code runs the angle `linspace(0, 6 pi, 200)`: three loops in
    /// 199 steps, `period_steps = 199 / 3`.
    pub period_steps: Option<f64>,
}

impl Default for ReferenceSettings {
    fn default() -> Self {
        let c = CircleReference::default();
        Self {
            center: c.center,
            radius: c.radius,
            period: 200,
            period_steps: None,
        }
    }
}

impl ReferenceSettings {
    /// `r_k` (bit-identical to [`CircleReference::at`] when `period_steps` is omitted).
    pub fn at(&self, k: usize) -> [f64; 2] {
        match self.period_steps {
            None => self.to_circle().at(k),
            Some(p) => {
                let th = 2.0 * std::f64::consts::PI * k as f64 / p;
                [
                    self.center[0] + self.radius * th.cos(),
                    self.center[1] + self.radius * th.sin(),
                ]
            }
        }
    }

    /// Steps per revolution (`period_steps`, or `period`).
    pub fn steps_per_revolution(&self) -> f64 {
        self.period_steps.unwrap_or(self.period as f64)
    }

    /// The smallest number of steps `n` after which the waypoints repeat, `r_{k+n} = r_k`:
    /// `period`, or for a real `period_steps = p` the smallest `n <= 100000` with `n / p` an
    /// integer (to `1e-9`; `p = 199/3` gives `199`), else `usize::MAX` (not periodic: the
    /// task bounds then scan every rollout step).
    pub fn repeat_steps(&self) -> usize {
        match self.period_steps {
            None => self.period,
            Some(p) => (1..=100_000usize)
                .find(|&n| {
                    let m = n as f64 / p;
                    m >= 0.5 && (m - m.round()).abs() <= 1e-9 * m
                })
                .unwrap_or(usize::MAX),
        }
    }

    /// The vision crate's reference (integer `period`; `period_steps` is not representable).
    pub fn to_circle(&self) -> CircleReference {
        CircleReference {
            center: self.center,
            radius: self.radius,
            period: self.period,
        }
    }
}

/// Training data (Section 5): the double integrator under LQR state feedback tracking
/// `r + v`, `||v_k||_inf <= perturbation`, and the ridge map fitted on it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainingSettings {
    /// Time step `dt` of the double integrator \[0.1\].
    pub dt: f64,
    /// Training trajectories (fit the map) \[4\].
    pub trajectories: usize,
    /// Validation trajectories (choose the ridge weight) \[2\].
    pub validation_trajectories: usize,
    /// Hold-out trajectories (test errors for the error profile) \[4\].
    pub holdout_trajectories: usize,
    /// Steps per trajectory \[250\]: one revolution of the default reference plus a quarter, so
    /// the arc where each trajectory starts (and lags behind at first) is covered again.
    pub steps: usize,
    /// Bound `b` of the uniform perturbation `||v_k||_inf <= b` \[0.1\].
    pub perturbation: f64,
    /// LQR state weight `q` (`Q = q I`) of the data-collecting controller \[1\].
    pub lqr_q: f64,
    /// LQR input weight `rho` (`R = rho I`) \[1\].
    pub lqr_r: f64,
    /// Ridge weights tried; the one with the smallest validation MSE is used
    /// \[9 log-spaced values 1e-6 .. 1e2\].
    pub lambdas: Vec<f64>,
    /// LQR weight of the velocities [omitted: `lqr_q`]: `Q = diag(q, q_v, q, q_v)`. The
    /// authors' first public code uses `Q = diag(25, 0, 25, 0)`.
    pub lqr_q_velocity: Option<f64>,
    /// Standard deviation of i.i.d. Gaussian exploration noise added to all four states at
    /// every step, `x_{k+1} = A x_k + B u_k + w_k` \[0\] (the authors' code: 0.015).
    pub state_noise_std: f64,
    /// The plant's input matrix per axis, `unit` (`B = [0; 1]`, the paper's model) \[default\]
    /// or `dt` (`B = [0; dt]`, the authors' code). Used by the training data, the syntheses
    /// and the rollouts alike.
    pub input_scaling: InputScale,
    /// Initial state `[p1, v1, p2, v2]` of every trajectory [omitted: at rest on `r_0`].
    pub initial_state: Option<[f64; 4]>,
    /// The deployed map's intercept: `fit` \[default\] or `dropped` (fitted with an
    /// unpenalised intercept like scikit-learn's `Ridge`, then set to zero: the authors' code
    /// deploys `ridge.coef_` only).
    pub intercept: Intercept,
}

/// The plant's input matrix per axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputScale {
    /// `B = [0; 1]` \[default\].
    #[default]
    Unit,
    /// `B = [0; dt]`.
    Dt,
}

impl InputScale {
    /// The velocity gain of the input, `v_{k+1} = v_k + g u_k`.
    pub fn gain(self, dt: f64) -> f64 {
        match self {
            InputScale::Unit => 1.0,
            InputScale::Dt => dt,
        }
    }
    /// The `sightline_lti` equivalent.
    pub fn to_lti(self) -> sightline_lti::InputScaling {
        match self {
            InputScale::Unit => sightline_lti::InputScaling::Unit,
            InputScale::Dt => sightline_lti::InputScaling::Dt,
        }
    }
}

/// The deployed map's intercept.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Intercept {
    /// `p(z) = W z + b` as fitted \[default\].
    #[default]
    Fit,
    /// `p(z) = W z`: `W` fitted with an unpenalised intercept, which is then dropped.
    Dropped,
}

impl TrainingSettings {
    /// Whether the training data need this crate's own generator (`sim::explore`) instead of
    /// `sightline_vision::generate_splits` (which has unit `B`, uniform reference perturbations,
    /// `Q = q I`, integer periods and starts at rest on `r_0`).
    pub fn needs_own_generator(&self, reference: &ReferenceSettings) -> bool {
        self.state_noise_std > 0.0
            || self.input_scaling != InputScale::Unit
            || self.initial_state.is_some()
            || self.lqr_q_velocity.is_some()
            || reference.period_steps.is_some()
    }
}

impl Default for TrainingSettings {
    fn default() -> Self {
        Self {
            dt: 0.1,
            trajectories: 4,
            validation_trajectories: 2,
            holdout_trajectories: 4,
            steps: 250,
            perturbation: 0.1,
            lqr_q: 1.0,
            lqr_r: 1.0,
            // Exact decimals (a log-spaced computation gives 1.0000000000000004e-6, which
            // `--print-config` would print as such).
            lambdas: vec![1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 1e1, 1e2],
            lqr_q_velocity: None,
            state_noise_std: 0.0,
            input_scaling: InputScale::Unit,
            initial_state: None,
            intercept: Intercept::Fit,
        }
    }
}

/// The error model in position space (the image depends on the position only).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ErrorModelSettings {
    /// Radius `r` of the balls around training positions in which the slope is estimated and
    /// the slope bound is assumed. Omitted \[default\]: the automatic rule picks, among
    /// `radius_candidates`, the radius whose robust program has the smallest `gamma_min` (one
    /// exact linear-fractional solve per candidate); ties go to the earlier candidate, and when
    /// no candidate is feasible the largest one is used and reported as such
    /// (`sightline_robust::fit::fit_radius`).
    pub radius: Option<f64>,
    /// Candidates of the automatic radius rule (default `[0.1, 0.2, 0.3, 0.5, 0.75]`) (world units).
    pub radius_candidates: Vec<f64>,
    /// Resolution `m` of the slope samples \[16\]: the balls around the training positions are
    /// sampled on one shared lattice of spacing `h = r/m`, an `eps`-cover of every ball with
    /// `eps = r/m` (Prop. 3.2; `sightline_robust::SamplingScheme::Lattice`).
    pub grid_points_per_axis: usize,
    /// Largest number of training positions whose balls are sampled \[omitted: all of them\].
    /// With a cap below the number of training positions, an evenly strided subset is sampled
    /// and **the safe set and `r_ref` are restricted to that subset**, so Lemma 3.1's premise
    /// (the slope bound around every training point of the safe set) holds for every point the
    /// certificate uses. `R0` always uses all of them (a larger value, so still sound).
    pub max_slope_points: Option<usize>,
    /// A Lipschitz constant `L` of the error function on the balls (Prop. 3.2) \[omitted\]. When
    /// given, the slope used by the error model is the margin-corrected bound
    /// `S_hat (1 + eps/tau) + L eps/tau` (`eps = r/m`), so the certificate holds under the
    /// Lipschitz assumption rather than under the estimate `S_hat`; both are reported.
    pub lipschitz: Option<f64>,
    /// `tau` of Prop. 3.2 (the true maximal slope around each training point is attained at
    /// distance at least `tau`), `0 < tau <= r` \[omitted: `r/2`\]. Used only with `lipschitz`.
    pub lipschitz_tau: Option<f64>,
    /// The slope the model uses, given instead of estimated [omitted: the estimate `S_hat`, or
    /// Prop. 3.2's bound under `lipschitz`]. The estimate is still computed and reported. A
    /// **negative control** for the rollouts' certificate check: a value below the map's true
    /// slope (0, say) yields certificates that are false, and the rollouts that break them are
    /// counted as certificate violations (the run exits 1). Not together with `lipschitz`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub assumed_slope: Option<f64>,
    /// A floor for `R0` (world units) \[omitted\]. Theorem 4.1 (through Lemma 3.1) uses the slope bound only as
    /// `||e(x)|| <= ||e_d|| + S ||x - x_d|| <= R0 + S ||x - x_d||` on the balls, so with a floor
    /// the model takes `R0 = max(max_d ||e_d||_inf, r0_floor)` and the slope of the error
    /// *norm above it*, `S = max (||e(x)||_inf - R0)^+ / ||x - x_d||_inf` over the measured
    /// slope samples of every ball, instead of `||e(x) - e(x_d)|| / ||x - x_d||`: a map whose
    /// error has a noise floor (it does not vanish as `x -> x_d`, as a feature-based map's does
    /// not) then gets a finite slope, at the price of a larger `R0` (which is also the nominal
    /// designs' error level unless `synthesis.nominal_eps_e` is set). Only with measured slope
    /// samples (`reproduce dashboard --map vo`, recorded data); off by default.
    pub r0_floor: Option<f64>,
    /// Positions drawn uniformly over the field of view as far test points of the error
    /// profile (in addition to the hold-out trajectories) \[2000\].
    pub test_points: usize,
    /// Bin width (world units) of the binned maximum in the error profile \[0.02\].
    pub profile_bin_width: f64,
    /// The largest radius the task admits (world units) \[omitted: no limit\]: radius candidates
    /// above it are dropped and a given `radius` above it is refused. A certificate whose state
    /// bound `B <= r` exceeds what the task tolerates says nothing useful; for the dashboard
    /// the street's half-width (`camera.view_band / 2 / plant.metres_per_unit`) bounds it.
    pub max_radius: Option<f64>,
}

impl Default for ErrorModelSettings {
    fn default() -> Self {
        Self {
            radius: None,
            radius_candidates: vec![0.1, 0.2, 0.3, 0.5, 0.75],
            grid_points_per_axis: 16,
            max_slope_points: None,
            lipschitz: None,
            lipschitz_tau: None,
            assumed_slope: None,
            r0_floor: None,
            test_points: 2000,
            profile_bin_width: 0.02,
            max_radius: None,
        }
    }
}

/// The four controllers on the waypoint-tracking plant (tracking-error form, `H = -C^T`,
/// `Q = I`, `R = I`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthesisSettings {
    /// FIR horizon `T` \[200\].
    pub horizon: usize,
    /// Controller feedthrough (`u_k` may use `y_k`) \[false: strictly proper, the paper's eq. 7\].
    pub feedthrough: bool,
    /// Sensor-noise scale `eps_e` assumed by the nominal designs [omitted: `R0`, the naive
    /// assumption that the map is as accurate everywhere as on its training data].
    pub nominal_eps_e: Option<f64>,
    /// Interior-point iteration limit of every conic solve \[200\].
    pub max_iter: u32,
    /// Velocity scale `s` of the synthesis coordinates `x' = diag(1, s, 1, s) x` \[1: the
    /// paper's coordinates\].
    ///
    /// The robust program and the certificate measure `Phi_xe` and `Phi_xw H` on the position
    /// rows only (`tracking_states = [0, 2]`: the perception error depends on the position), and
    /// the position rows, the objective (`Q'^1/2 = T^-1` keeps the paper's `Q = I`) and the
    /// controller's map `y -> u` do not depend on `s`: the program is the same for every `s > 0`
    /// and `s` only changes the numerical scaling of the velocity variables. (Before the robust
    /// crate applied the selection to `Phi_xe`, `s = 0.1` was the default to shrink the velocity
    /// rows.)
    pub velocity_scale: f64,
    /// Relative pessimism `eta` of the model the robust designs are synthesised for \[0\]:
    /// `S (1 + eta)`, `R0 (1 + eta)`, `r (1 - eta)`; certificates always use the honest model.
    /// Not needed with the robust crate's `condition_margin` (the robustness row is imposed as
    /// `<= 1 - 1e-6`, so returned responses meet Theorem 4.1's strict condition); kept for
    /// experiments.
    pub design_margin: f64,
    /// The `gamma` search stops when its bracket in `log10(gamma/gamma_min - 1)` is narrower than
    /// this \[1e-2\] (`SearchSettings::log_width`; the robust crate's default, 1e-4, costs about
    /// 30 solves when the optimum is a kink).
    pub search_log_width: f64,
    /// ... or when the objective varies by less than this (relative) over the bracket \[1e-4\]
    /// (`SearchSettings::objective_flatness`). The chosen `gamma` only sets the design; the
    /// certificate is computed from the response, so a looser search costs objective value
    /// (at most about this, relative), never validity.
    pub search_flatness: f64,
    /// Use iterative refinement of the KKT solves from the first attempt of every conic solve
    /// (`SolverSettings::iterative_refinement`) \[true\]. Without it, at the search's tolerance
    /// (`1e-10`) most robust solves of the default run end `AlmostSolved` after ~100 iterations
    /// and are repeated with refinement anyway (default run: 33 attempts for 19 robust L1
    /// solves, 9.4 s; with it: one attempt each, ~50 iterations, 4.7 s).
    pub iterative_refinement: bool,
    /// The four designs of the authors' first public code instead of the data-derived ones
    /// [omitted: data-derived]: see [`FixedBoundSettings`] and `crate::fixed_bound`. The
    /// data-derived error model is still computed, and every design gets its Theorem 4.1
    /// certificate under it.
    pub fixed_bound: Option<FixedBoundSettings>,
    /// Which certificate the designs are made and checked for \[waypoint: Proposition 4.3, the
    /// paper's form\]; `known`: the known reference (waypoint designs, certificate with the
    /// loop's nominal trajectory); `two_dof`: a feedforward plan along the reference plus
    /// feedback, the robust designs from the two-degree-of-freedom program (needs
    /// `rollouts.reference_offset = 0` and `rollouts.reference_noise = 0`). See
    /// `crate::two_dof`.
    pub certificate: crate::two_dof::CertificateForm,
    /// The positions of the two-degree-of-freedom plan \[reference: the reference loop itself\];
    /// `training`: at every step the training point nearest to the reference point, so that the
    /// plan passes through the training data (its distance from the data, a term of the
    /// certificate, is then zero). Only with `certificate = "two_dof"`. See `crate::two_dof`.
    #[serde(
        default,
        skip_serializing_if = "crate::two_dof::PlanSource::is_reference"
    )]
    pub plan: crate::two_dof::PlanSource,
    /// Robust designs with the fixed bound `||[I 0] Phi_xe||_L1 <= alpha` of the paper's appendix
    /// [omitted: data-derived]: the nominal designs' objective plus that one constraint
    /// (`crate::figure3::alpha`); the nominal designs and every certificate are unchanged.
    /// Not together with `fixed_bound`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fixed_alpha: Option<f64>,
}

/// Designs with a fixed bound on `||Phi_xe||` (the first version of the paper's public code):
/// the plant `x+ = A x + B u + w`, `y = C x + e`; objective `||diag(Q^1/2, R^1/2) Phi
/// diag(w_w I, w_e I)||` (L1 for the L1 designs, squared H2 for the LQG ones); robust L1 adds
/// `||Phi_xe||_L1 <= l1_bound` (all state rows), robust LQG `||Phi_xe^T||_L1 <= lqg_bound` (the
/// largest column sum); nominal designs are unconstrained. Controllers are fed `y - r`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FixedBoundSettings {
    /// Bound of robust L1 \[1.43 = 1 / (0.1 + 0.5 + 0.1)\].
    pub l1_bound: f64,
    /// Bound of robust LQG on the transpose \[2.64 = 1 / (0.04 + sqrt(2) (0.2 + 0.04))\].
    pub lqg_bound: f64,
    /// State weight `Q = diag(q_diag)` \[`[25, 0, 25, 0]`\].
    pub q_diag: [f64; 4],
    /// Input weight `R = r I` \[1\].
    pub r: f64,
    /// Weight `w_w` of the process-noise columns \[0.5\].
    pub process_weight: f64,
    /// Weight `w_e` of the sensor-noise columns \[0.5\].
    pub sensor_weight: f64,
}

impl Default for FixedBoundSettings {
    fn default() -> Self {
        Self {
            l1_bound: 1.43,
            lqg_bound: 2.64,
            q_diag: [25.0, 0.0, 25.0, 0.0],
            r: 1.0,
            process_weight: 0.5,
            sensor_weight: 0.5,
        }
    }
}

impl Default for SynthesisSettings {
    fn default() -> Self {
        Self {
            horizon: 200,
            feedthrough: false,
            nominal_eps_e: None,
            max_iter: 200,
            velocity_scale: 1.0,
            design_margin: 0.0,
            search_log_width: 1e-2,
            search_flatness: 1e-4,
            iterative_refinement: true,
            fixed_bound: None,
            certificate: crate::two_dof::CertificateForm::Waypoint,
            plan: crate::two_dof::PlanSource::Reference,
            fixed_alpha: None,
        }
    }
}

impl SynthesisSettings {
    /// `fixed_alpha` is a finite number > 0 and not combined with `fixed_bound`.
    pub fn validate_fixed_alpha(&self) -> Result<(), SimError> {
        if let Some(a) = self.fixed_alpha {
            positive("synthesis.fixed_alpha", a)?;
            if self.fixed_bound.is_some() {
                return Err(invalid(
                    "synthesis.fixed_alpha",
                    a,
                    "omitted when [synthesis.fixed_bound] is given (one fixed-bound family)",
                ));
            }
        }
        Ok(())
    }
}

/// What the synthesis stage needs from an experiment's configuration: the plant's time step and
/// the synthesis settings (every experiment of Section 5 designs on the same waypoint plant).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignSettings {
    /// Time step `dt` of the double integrator.
    pub dt: f64,
    /// The plant's input matrix per axis (`B = [0; 1]` or `[0; dt]`).
    pub input_scaling: InputScale,
    /// The synthesis settings.
    pub synthesis: SynthesisSettings,
}

/// Closed-loop rollouts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RolloutSettings {
    /// Rollouts per controller \[200\].
    pub count: usize,
    /// Steps per rollout \[400\] (two revolutions of the default reference).
    pub steps: usize,
    /// Initial position drawn uniformly in `r_0 +- a` per axis, at rest \[0.02\]. Covered by the
    /// certificate as a waypoint step `w_{-1}` (so `Delta_ref >= a`).
    pub initial_position_perturbation: f64,
    /// Per-rollout constant offset of the reference, uniform in `+- a` per axis \[0.02\]; adds `a`
    /// to `r_ref`.
    pub reference_offset: f64,
    /// Per-step i.i.d. uniform perturbation of the reference, `+- b` per axis \[0\]; adds `2 b`
    /// to `Delta_ref` and `b` to `r_ref`.
    pub reference_noise: f64,
    /// Stop a rollout when its position leaves the field of view [false: keep going, the image
    /// is then the (mostly black) image of the true position and the step is flagged].
    pub stop_on_left_view: bool,
    /// What the loop does when the perception map fails on a frame \[hold_last: feed the last
    /// estimate again; `stop`: end the rollout\]. Every failure is counted in the results. The
    /// synthetic linear map never fails.
    pub failure_policy: FailurePolicy,
    /// Gaussian initial states \[0: off\]: `xi_0 = clip(x0 + std N(0, I_4), +-initial_state_clip)`
    /// with `x0 = training.initial_state` (or at rest on `r_0`), velocities included (the
    /// authors' code: 0.1, clipped at 0.48). Needs `initial_position_perturbation = 0`.
    pub initial_state_std: f64,
    /// Clip of the Gaussian initial states, per entry (required with `initial_state_std > 0`).
    pub initial_state_clip: Option<f64>,
    /// Norm of the recorded tracking and perception errors: `inf` \[default\] or `euclidean`
    /// (the authors' figures).
    pub tracking_norm: TrackingNorm,
    /// The designs that are rolled out [omitted: all four]; the others are designed and
    /// certified but get no rollouts (`rollouts = 0` in the results). Keys: `robust_l1`,
    /// `robust_lqg`, `nominal_l1`, `nominal_lqg`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub designs: Option<Vec<crate::controllers::ControllerKind>>,
}

/// Norm of the recorded tracking and perception errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackingNorm {
    /// `||.||_inf` \[default\] (the certificate's norm).
    #[default]
    Inf,
    /// `||.||_2`.
    Euclidean,
}

impl Default for RolloutSettings {
    fn default() -> Self {
        Self {
            count: 200,
            steps: 400,
            initial_position_perturbation: 0.02,
            reference_offset: 0.02,
            reference_noise: 0.0,
            stop_on_left_view: false,
            failure_policy: FailurePolicy::HoldLast,
            initial_state_std: 0.0,
            initial_state_clip: None,
            tracking_norm: TrackingNorm::Inf,
            designs: None,
        }
    }
}

/// Whether the training dataset is saved as `.npz`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SaveDataset {
    /// Save when the training images take at most 16 MiB \[default\].
    #[default]
    Auto,
    /// Always save.
    Always,
    /// Never save.
    Never,
}

/// Optional artefacts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputSettings {
    /// Training dataset (`training_dataset.npz`: states, images, labels) \[auto\].
    pub save_dataset: SaveDataset,
    /// The fitted map as JSON (`perception_map.json`) \[true\].
    pub save_map: bool,
}

impl Default for OutputSettings {
    fn default() -> Self {
        Self {
            save_dataset: SaveDataset::Auto,
            save_map: true,
        }
    }
}

/// The seeds of every random choice, derived from [`SyntheticConfig::seed`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Seeds {
    /// Training trajectories.
    pub training: u64,
    /// Validation trajectories.
    pub validation: u64,
    /// Hold-out trajectories.
    pub holdout: u64,
    /// Pixel noise of the datasets (if any).
    pub pixel_noise: u64,
    /// Far test points of the error profile.
    pub test_points: u64,
    /// Rollouts: rollout `i` uses `ChaCha8Rng::seed_from_u64(rollouts)` on stream `i`.
    pub rollouts: u64,
}

/// SplitMix64 finaliser: a bijective mix of 64 bits.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A seed derived from `base` for a purpose `tag` (`mix(base ^ mix(tag))`, as
/// [`Seeds::derive`]; tags 1-6 are taken by [`Seeds`]).
pub fn derived_seed(base: u64, tag: u64) -> u64 {
    mix(base ^ mix(tag))
}

/// Largest number of recorded rollout steps (count x steps x 4 controllers).
pub const MAX_RECORDED_STEPS: u128 = 50_000_000;

fn finite(field: &'static str, v: f64) -> Result<f64, SimError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(field, v, "a finite number"))
    }
}

fn positive(field: &'static str, v: f64) -> Result<f64, SimError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(field, v, "a finite number > 0"))
    }
}

fn nonneg(field: &'static str, v: f64) -> Result<f64, SimError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(invalid(field, v, "a finite number >= 0"))
    }
}

fn at_least(field: &'static str, v: usize, min: usize) -> Result<usize, SimError> {
    if v >= min {
        Ok(v)
    } else {
        Err(invalid(field, v, format!("an integer >= {min}")))
    }
}

impl SyntheticConfig {
    /// Parses a TOML document (unknown keys are errors; omitted keys take their defaults) and
    /// validates it.
    pub fn from_toml_str(text: &str) -> Result<Self, SimError> {
        let cfg: SyntheticConfig = toml::from_str(text).map_err(|e| SimError::ConfigParse {
            message: e.to_string(),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The derived seeds: `mix(seed ^ mix(tag))` with a fixed tag per purpose.
    pub fn seeds(&self) -> Seeds {
        Seeds::derive(self.seed)
    }

    /// What the synthesis stage needs.
    pub fn design_settings(&self) -> DesignSettings {
        DesignSettings {
            dt: self.training.dt,
            input_scaling: self.training.input_scaling,
            synthesis: self.synthesis.clone(),
        }
    }
}

impl Seeds {
    /// The seeds derived from a base seed: `mix(seed ^ mix(tag))` with a fixed tag per purpose.
    pub fn derive(seed: u64) -> Seeds {
        let d = |tag: u64| mix(seed ^ mix(tag));
        Seeds {
            training: d(1),
            validation: d(2),
            holdout: d(3),
            pixel_noise: d(4),
            test_points: d(5),
            rollouts: d(6),
        }
    }
}

impl SyntheticConfig {
    /// Checks every field before any work starts; the error names the field, its value and what
    /// would fix it.
    pub fn validate(&self) -> Result<(), SimError> {
        let c = &self.camera;
        at_least("camera.width", c.width, 1)?;
        at_least("camera.height", c.height, 1)?;
        if c.width.checked_mul(c.height).is_none_or(|p| p > 1 << 24) {
            return Err(invalid(
                "camera.width * camera.height",
                format!("{} * {}", c.width, c.height),
                "at most 2^24 pixels",
            ));
        }
        for (field, [lo, hi]) in [("camera.fov_x", c.fov_x), ("camera.fov_y", c.fov_y)] {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(invalid(
                    field,
                    format!("[{lo}, {hi}]"),
                    "a finite interval [min, max] with min < max",
                ));
            }
        }
        positive("camera.sigma", c.sigma)?;
        if let Some(f) = c.sigma_fraction {
            positive("camera.sigma_fraction", f)?;
        }
        positive("camera.intensity", c.intensity)?;
        nonneg("camera.pixel_noise_std", c.pixel_noise_std)?;

        let r = &self.reference;
        finite("reference.center[0]", r.center[0])?;
        finite("reference.center[1]", r.center[1])?;
        nonneg("reference.radius", r.radius)?;
        at_least("reference.period", r.period, 1)?;
        if let Some(p) = r.period_steps {
            positive("reference.period_steps", p)?;
        }

        let t = &self.training;
        positive("training.dt", t.dt)?;
        at_least("training.trajectories", t.trajectories, 1)?;
        at_least(
            "training.validation_trajectories",
            t.validation_trajectories,
            1,
        )?;
        at_least("training.holdout_trajectories", t.holdout_trajectories, 1)?;
        at_least("training.steps", t.steps, 1)?;
        nonneg("training.perturbation", t.perturbation)?;
        positive("training.lqr_q", t.lqr_q)?;
        positive("training.lqr_r", t.lqr_r)?;
        if let Some(q) = t.lqr_q_velocity {
            nonneg("training.lqr_q_velocity", q)?;
        }
        nonneg("training.state_noise_std", t.state_noise_std)?;
        if let Some(x0) = t.initial_state {
            for v in x0 {
                finite("training.initial_state entry", v)?;
            }
        }
        if t.lambdas.is_empty() {
            return Err(invalid(
                "training.lambdas",
                "[]",
                "at least one ridge weight > 0",
            ));
        }
        for &l in &t.lambdas {
            positive("training.lambdas entry", l)?;
        }
        let samples = (t.trajectories + t.validation_trajectories + t.holdout_trajectories)
            .checked_mul(t.steps + 1)
            .and_then(|n| n.checked_mul(c.width * c.height));
        if samples.is_none_or(|s| s > 1 << 30) {
            return Err(invalid(
                "training.trajectories * training.steps",
                format!("{} * {}", t.trajectories, t.steps),
                "at most 2^30 rendered pixels over all splits; use fewer or shorter trajectories",
            ));
        }

        let e = &self.error_model;
        if let Some(m) = e.max_radius {
            positive("error_model.max_radius", m)?;
            if let Some(rad) = e.radius.filter(|r| *r > m) {
                return Err(invalid(
                    "error_model.radius",
                    rad,
                    format!("at most error_model.max_radius = {m}"),
                ));
            }
            if e.radius.is_none() && e.radius_candidates.iter().all(|r| *r > m) {
                return Err(invalid(
                    "error_model.radius_candidates",
                    format!("{:?}", e.radius_candidates),
                    format!("at least one candidate <= error_model.max_radius = {m}"),
                ));
            }
        }
        if let Some(rad) = e.radius {
            positive("error_model.radius", rad)?;
        } else {
            if e.radius_candidates.is_empty() {
                return Err(invalid(
                    "error_model.radius_candidates",
                    "[]",
                    "at least one radius > 0 (or set error_model.radius)",
                ));
            }
            for &rad in &e.radius_candidates {
                positive("error_model.radius_candidates entry", rad)?;
            }
        }
        at_least(
            "error_model.grid_points_per_axis",
            e.grid_points_per_axis,
            1,
        )?;
        if e.grid_points_per_axis > 1000 {
            return Err(invalid(
                "error_model.grid_points_per_axis",
                e.grid_points_per_axis,
                "at most 1000 (10^6 points per ball)",
            ));
        }
        if let Some(k) = e.max_slope_points {
            at_least("error_model.max_slope_points", k, 1)?;
        }
        if let Some(l) = e.lipschitz {
            if !(l.is_finite() && l >= 0.0) {
                return Err(invalid(
                    "error_model.lipschitz",
                    l,
                    "a finite Lipschitz constant L >= 0 (or omit it)",
                ));
            }
        }
        if let Some(tau) = e.lipschitz_tau {
            positive("error_model.lipschitz_tau", tau)?;
            if e.lipschitz.is_none() {
                return Err(invalid(
                    "error_model.lipschitz_tau",
                    tau,
                    "only together with error_model.lipschitz (Prop. 3.2 needs both)",
                ));
            }
        }
        if let Some(a) = e.assumed_slope {
            nonneg("error_model.assumed_slope", a)?;
            if e.lipschitz.is_some() {
                return Err(invalid(
                    "error_model.assumed_slope",
                    a,
                    "omitted when error_model.lipschitz is given (one slope rule)",
                ));
            }
        }
        if let Some(f) = e.r0_floor {
            positive("error_model.r0_floor", f)?;
        }
        if e.test_points > 10_000_000 {
            return Err(invalid(
                "error_model.test_points",
                e.test_points,
                "at most 10^7",
            ));
        }
        positive("error_model.profile_bin_width", e.profile_bin_width)?;

        let s = &self.synthesis;
        at_least("synthesis.horizon", s.horizon, 2)?;
        if s.horizon > 2000 {
            return Err(invalid("synthesis.horizon", s.horizon, "at most 2000 taps"));
        }
        if let Some(eps) = s.nominal_eps_e {
            positive("synthesis.nominal_eps_e", eps)?;
        }
        if !(s.velocity_scale.is_finite() && s.velocity_scale >= 1e-3 && s.velocity_scale <= 1e3) {
            return Err(invalid(
                "synthesis.velocity_scale",
                s.velocity_scale,
                "a number in [1e-3, 1e3] (1 is the paper's coordinates)",
            ));
        }
        if !(s.design_margin.is_finite() && (0.0..0.1).contains(&s.design_margin)) {
            return Err(invalid(
                "synthesis.design_margin",
                s.design_margin,
                "a number in [0, 0.1)",
            ));
        }
        if !(s.search_log_width.is_finite() && s.search_log_width > 0.0) {
            return Err(invalid(
                "synthesis.search_log_width",
                s.search_log_width,
                "a finite width > 0 (decades), for example 1e-2",
            ));
        }
        if !(s.search_flatness.is_finite() && s.search_flatness >= 0.0) {
            return Err(invalid(
                "synthesis.search_flatness",
                s.search_flatness,
                "a finite relative variation >= 0, for example 1e-4",
            ));
        }
        if s.max_iter == 0 {
            return Err(invalid("synthesis.max_iter", 0, "an integer >= 1"));
        }
        s.validate_fixed_alpha()?;
        if let Some(fb) = &s.fixed_bound {
            positive("synthesis.fixed_bound.l1_bound", fb.l1_bound)?;
            positive("synthesis.fixed_bound.lqg_bound", fb.lqg_bound)?;
            for q in fb.q_diag {
                nonneg("synthesis.fixed_bound.q_diag entry", q)?;
            }
            if fb.q_diag[0] + fb.q_diag[2] <= 0.0 {
                return Err(invalid(
                    "synthesis.fixed_bound.q_diag",
                    format!("{:?}", fb.q_diag),
                    "a positive weight on at least one position",
                ));
            }
            positive("synthesis.fixed_bound.r", fb.r)?;
            positive("synthesis.fixed_bound.process_weight", fb.process_weight)?;
            positive("synthesis.fixed_bound.sensor_weight", fb.sensor_weight)?;
        }

        let ro = &self.rollouts;
        at_least("rollouts.count", ro.count, 1)?;
        at_least("rollouts.steps", ro.steps, 1)?;
        if (ro.count as u128) * (ro.steps as u128) * 4 > MAX_RECORDED_STEPS {
            return Err(invalid(
                "rollouts.count * rollouts.steps",
                format!("{} * {}", ro.count, ro.steps),
                format!(
                    "at most {} recorded steps over the four controllers",
                    MAX_RECORDED_STEPS
                ),
            ));
        }
        nonneg(
            "rollouts.initial_position_perturbation",
            ro.initial_position_perturbation,
        )?;
        nonneg("rollouts.reference_offset", ro.reference_offset)?;
        crate::two_dof::check_rollouts(self.synthesis.certificate, ro)?;
        crate::two_dof::check_plan(self.synthesis.certificate, self.synthesis.plan)?;
        nonneg("rollouts.reference_noise", ro.reference_noise)?;
        nonneg("rollouts.initial_state_std", ro.initial_state_std)?;
        if ro.initial_state_std > 0.0 && ro.initial_position_perturbation > 0.0 {
            return Err(invalid(
                "rollouts.initial_position_perturbation",
                ro.initial_position_perturbation,
                "0 when rollouts.initial_state_std > 0 (one kind of initial perturbation)",
            ));
        }
        match ro.initial_state_clip {
            Some(cl) => {
                positive("rollouts.initial_state_clip", cl)?;
            }
            None if ro.initial_state_std > 0.0 => {
                return Err(invalid(
                    "rollouts.initial_state_clip",
                    "none",
                    "a clip > 0 when rollouts.initial_state_std > 0 (the certificate's Delta_ref \
                     needs a bounded initial position; the authors' code clips at 0.48)",
                ));
            }
            None => {}
        }

        // The references (training: circle + perturbation; rollouts: circle + offset + noise,
        // initial positions) must lie inside the camera's field of view, or the map is trained
        // and asked about positions the camera cannot see.
        let margin = t
            .perturbation
            .max(ro.reference_offset + ro.reference_noise)
            .max(ro.reference_offset + ro.initial_position_perturbation);
        for (axis, field, [lo, hi]) in [
            (0, "reference (x extent)", c.fov_x),
            (1, "reference (y extent)", c.fov_y),
        ] {
            let a = r.center[axis] - r.radius - margin;
            let b = r.center[axis] + r.radius + margin;
            if a < lo || b > hi {
                return Err(invalid(
                    field,
                    format!("[{a}, {b}]"),
                    format!(
                        "inside the camera's field of view [{lo}, {hi}] (circle centre +- radius +- \
                         the largest perturbation {margin}); move or shrink the reference or widen the \
                         field of view"
                    ),
                ));
            }
        }
        Ok(())
    }
}
