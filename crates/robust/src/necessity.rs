//! Section 4.4: the robustness condition is necessary (the double-integrator example).
//!
//! # The claim
//!
//! Consider the regulation problem
//!
//! ```text
//! minimise_Phi  c(Phi)   subject to   Phi achievable (eq. 8),   ||Phi_xe||_L1 <= alpha,
//! ```
//!
//! and let `Phi_bar` be the minimiser *without* the norm constraint. Write
//! `S = 1 / ||Phi_bar_xe||_L1`. If the *hypothesis* of the paper's proposition holds,
//!
//! ```text
//! ||Phi_bar_xe||_L1 = ||Phi_bar_xe(1)||_{inf->inf},    Phi_bar_xe(1) = sum_t Phi_bar_xe(t)
//! ```
//!
//! (`Phi(1)` is the transfer function at `z = 1`, the DC gain, not tap 1), then there are real
//! `v, w` with `v' Phi_bar_xe(1) w = ||Phi_bar_xe||_L1` — for the `inf -> inf` norm `v = e_i` for
//! the maximising row `i` and `w = sign(row i of Phi_bar_xe(1))` — and every error function
//! `e(x)` with derivative `J = S w v'` at the origin (slope `S`: `||J||_{inf->inf} = S`) makes
//! `x = 0` asymptotically stable **if and only if** `alpha < 1/S`.
//!
//! * `alpha < 1/S`: `||Phi_xe||_L1 <= alpha < 1/S`, so `S ||Phi_xe||_L1 < 1` and the small-gain
//!   theorem (or Theorem 4.1) gives stability; for the linearisation directly,
//!   `|S v' Phi_xe(z) w| <= S sum_t |v' Phi_xe(t) w| <= S ||Phi_xe||_L1 < 1` on `|z| >= 1`, so
//!   the loop polynomial below has no root there.
//! * `alpha >= 1/S`: `Phi_bar` is feasible, so (the H2 objective being strictly convex) the
//!   constrained solution is `Phi_bar`, and `det(I - J Phi_bar_xe(z)) = 1 - S v' Phi_bar_xe(z) w`
//!   vanishes at `z = 1`: the linearised loop has an eigenvalue at `z = 1`, on the unit circle,
//!   so the origin is not asymptotically stable (for `e = J x` every multiple of
//!   `Phi_bar_xe(1) w` is an equilibrium).
//!
//! # The example
//!
//! The double integrator `x+ = [[1, dt], [0, 1]] x + [0; 1] u + w`, `y = x + e(x)` (so `C = I`,
//! `H = I`, `n = p = 2`, `m = 1`) with the H2 objective with identity weights,
//!
//! ```text
//! minimise  || [Phi_xw Phi_xe; Phi_uw Phi_ue] ||_H2^2   s.t.  Phi achievable, FIR horizon T,
//!           ||Phi_xe||_L1 <= alpha,
//! ```
//!
//! The unconstrained minimiser is, up to an FIR truncation error that is negligible here, the
//! response of the LQG controller with `Q = I`, `R = I`, `S_w = I`, `V = I` (predictor form
//! without feedthrough, current-estimate form with it). For `dt = 0.5` the paper reports
//! `S ~ 0.276` and `J = [[-S, 0], [-S, 0]]`; the strictly proper convention reproduces it
//! (`S = 0.27623`), feedthrough gives `S = 0.31751`.
//!
//! # Two ways to the spectral radius of the perturbed loop
//!
//! With the realised SLS controller (state `xi`, order `(n+p)T`) the closed loop without the
//! perturbation is `s+ = A_CL s + B_CL e`, `x = C_CL s`, `C_CL = [I 0]`, and
//! `Phi_xe(z) = C_CL (zI - A_CL)^{-1} B_CL` (strictly proper: `Phi_xe(0) = 0` in both controller
//! conventions). With `e = J x` the loop matrix is `A_CL(J) = A_CL + B_CL J C_CL`.
//!
//! **(a) dense.** Build the plant with output matrix `C + J` (so `y = C x + J x`), close the loop
//! with `realize(resp).to_dense()` and take the spectral radius of the resulting
//! `((n+p)T + n)`-square matrix. Only done while that order is at most
//! [`NecessityConfig::dense_max_order`].
//!
//! **(b) loop polynomial.** By the determinant identity
//! `det(zI - A_CL - B_CL J C_CL) = det(zI - A_CL) det(I - J Phi_xe(z))`. Every trajectory of the
//! unperturbed SLS loop from any initial state is a finite-duration injection into maps that are
//! all FIR (internal stability of the SLS interconnection), so `A_CL` is nilpotent and
//! `det(zI - A_CL) = z^N`. Hence the non-zero eigenvalues of `A_CL(J)` are exactly the roots of
//! `det(I - J Phi_xe(z))`. For `J = S w v'` this is the scalar
//!
//! ```text
//! 1 - S sum_{t=1..T} g_t z^{-t},    g_t = v' Phi_xe(t) w,
//! ```
//!
//! whose roots are the eigenvalues of the `T x T` companion matrix with first row
//! `[S g_1, ..., S g_T]` and ones on the subdiagonal. This is the method the table's `stable`
//! column uses (it is available at every horizon, costs a `T x T` eigenproblem, and does not
//! depend on the realisation, whose nilpotent part is perturbed by the response's achievability
//! residuals and by rounding). For a general `J` (not rank one) [`loop_spectral_radius`] uses
//! the block companion matrix of `det(z^T I - sum_t J Phi_xe(t) z^{T-t})`.
//!
//! At `alpha >= 1/S` the root at `z = 1` is on the unit circle only up to the accuracy of the
//! solver, so `stable` is decided with a margin: `rho < 1 - stability_tolerance`. The critical row
//! is `alpha = 1/S` itself: the H2 objective is flat (quadratic) at its minimiser, so a
//! duality-gap tolerance `eps` leaves the interior-point solution `O(sqrt(eps))` away from
//! `Phi_bar`, and the root near `z = 1` moves by about `0.1 sqrt(eps)` (measured here:
//! `1.1e-5, 2e-6, 1e-6, 1e-7` for `eps = 1e-8, 1e-9, 1e-10, 1e-12`). The default tolerance is
//! therefore `sqrt(eps)` (`3.2e-5` for the default `eps = 1e-9`), about ten times that shift,
//! while the stable rows have `1 - rho ~ 0.19 (1 - alpha S)` (`1.9e-3` at `alpha = 0.99/S`,
//! `1.9e-4` at `0.999/S`): only rows with `1 - 2e-4 < alpha S < 1` are below the solver's
//! resolution.
//!
//! # The nonlinear simulation
//!
//! [`ErrorFunction`] gives `e(x) = S w phi(v'x)` with `phi(s) = s` ([`ErrorFunction::Linear`],
//! i.e. `e = J x`) or a `C^1` saturation ([`ErrorFunction::Saturated`]). In both cases
//! `phi(0) = 0`, `phi'(0) = 1`, `|phi(s) - phi(s')| <= |s - s'|`, so `e'(0) = J` and
//! `||e(x) - e(x')||_inf = S |phi(v'x) - phi(v'x')| <= S |v'(x - x')| <= S ||x - x'||_inf`
//! (`v = e_i`): the slope bound `S` holds globally, not only about the origin. The plant and the
//! step-by-step [`FirController`] are run from a small initial state without disturbance.

use crate::error::RobustError;
use serde::{Deserialize, Serialize};
use sightline_lti::{Controller, Mat, StateSpace};
use sightline_sls::problem::{Block, NormConstraint, Objective, SynthesisProblem};
use sightline_sls::realize::{realize, FirController};
use sightline_sls::{synthesize, FirResponse, SolverSettings, SynthesisStatus};

/// The paper's three-digit slope for `dt = 0.5` (Section 4.4).
pub const PAPER_SLOPE: f64 = 0.276;

/// Which alphas the table uses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AlphaGrid {
    /// Multiples of `1/S = ||Phi_bar_xe||_L1`: `alpha = f / S` for each factor `f > 0`.
    Factors(Vec<f64>),
    /// Absolute values of `alpha > 0`.
    Values(Vec<f64>),
}

impl Default for AlphaGrid {
    /// `1/S` times `[0.5, 0.8, 0.9, 0.95, 0.99, 1.0, 1.01, 1.05, 1.2, 1.5]`.
    fn default() -> Self {
        AlphaGrid::Factors(vec![0.5, 0.8, 0.9, 0.95, 0.99, 1.0, 1.01, 1.05, 1.2, 1.5])
    }
}

impl AlphaGrid {
    fn raw(&self) -> &[f64] {
        match self {
            AlphaGrid::Factors(v) | AlphaGrid::Values(v) => v,
        }
    }

    /// The alphas for `1/S = inv_slope`.
    pub fn alphas(&self, inv_slope: f64) -> Vec<f64> {
        match self {
            AlphaGrid::Factors(f) => f.iter().map(|f| f * inv_slope).collect(),
            AlphaGrid::Values(v) => v.clone(),
        }
    }
}

/// The error function of the simulation, `e(x) = S w phi(v'x)` (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ErrorFunction {
    /// `phi(s) = s`: `e(x) = J x`.
    #[default]
    Linear,
    /// `phi(s) = s` for `|s| <= level`, `sign(s) level (1 + tanh((|s| - level)/level))` beyond:
    /// `C^1`, slope `<= 1`, bounded by `2 level` (a perception error that saturates).
    Saturated {
        /// Where the saturation starts (`> 0`).
        level: f64,
    },
}

/// A rank-one derivative `J = S w v'` (`p x n`): `w` has length `p`, `v` length `n`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RankOne {
    /// `S`.
    pub slope: f64,
    /// `w` (length `p`).
    pub w: Vec<f64>,
    /// `v` (length `n`).
    pub v: Vec<f64>,
}

impl RankOne {
    /// `J = S w v'`.
    pub fn matrix(&self) -> Mat {
        // `+ 0.0` turns the `-0.0` of `S * (-1) * 0` into `0.0` (cosmetic, for reports).
        Mat::from_fn(self.w.len(), self.v.len(), |i, j| {
            self.slope * self.w[i] * self.v[j] + 0.0
        })
    }

    /// `g_t = v' F(t) w` for each tap `F(t)` (`n x p`).
    pub fn project(&self, taps: &[Mat]) -> Vec<f64> {
        taps.iter()
            .map(|f| {
                let mut s = 0.0;
                for (i, vi) in self.v.iter().enumerate() {
                    for (j, wj) in self.w.iter().enumerate() {
                        s += vi * f[(i, j)] * wj;
                    }
                }
                s
            })
            .collect()
    }
}

impl ErrorFunction {
    /// `phi(s)`.
    pub fn shape(&self, s: f64) -> f64 {
        match *self {
            ErrorFunction::Linear => s,
            ErrorFunction::Saturated { level } => {
                if s.abs() <= level {
                    s
                } else {
                    s.signum() * level * (1.0 + ((s.abs() - level) / level).tanh())
                }
            }
        }
    }

    /// `e(x) = S w phi(v'x)` for the rank-one derivative `J = S w v'`.
    pub fn eval(&self, d: &RankOne, x: &[f64]) -> Vec<f64> {
        let s: f64 = d.v.iter().zip(x).map(|(a, b)| a * b).sum();
        let phi = self.shape(s);
        d.w.iter().map(|wi| d.slope * wi * phi).collect()
    }
}

/// Settings of the closed-loop simulation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimulationConfig {
    /// Multiples of `1/S` at which to simulate (default `0.9, 1.0, 1.2`).
    pub alpha_factors: Vec<f64>,
    /// Initial plant state `x_0` (length `n = 2`; default `(0.01, -0.01)`); the controller starts
    /// at 0.
    pub x0: Vec<f64>,
    /// Number of steps (default 1500).
    pub steps: usize,
    /// Record `||x_k||_inf` every this many steps (default 50).
    pub record_every: usize,
    /// The error function (default [`ErrorFunction::Linear`]).
    pub error_function: ErrorFunction,
    /// The run *converges* when `||x_steps||_inf <= convergence_ratio ||x_0||_inf` (default 1e-6).
    pub convergence_ratio: f64,
}

impl Default for SimulationConfig {
    fn default() -> Self {
        Self {
            alpha_factors: vec![0.9, 1.0, 1.2],
            x0: vec![0.01, -0.01],
            steps: 1500,
            record_every: 50,
            error_function: ErrorFunction::Linear,
            convergence_ratio: 1e-6,
        }
    }
}

/// Settings of the necessity example. Defaults are in brackets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NecessityConfig {
    /// Sampling time of the double integrator (default 0.5, the paper's).
    pub dt: f64,
    /// FIR horizon `T` (default 200, the paper's). For `dt = 0.5` the responses decay fast: `S` at
    /// `T = 60` equals `S` at `T = 200` to about `3e-8` (solver noise).
    pub horizon: usize,
    /// Controller feedthrough, `u_k` may use `y_k` (default `false`: strictly proper, the
    /// convention that reproduces the paper's `S ~ 0.276`; with feedthrough `S = 0.3175`).
    pub feedthrough: bool,
    /// The alphas of the table (default `1/S` times
    /// `0.5, 0.8, 0.9, 0.95, 0.99, 1, 1.01, 1.05, 1.2, 1.5`).
    pub alphas: AlphaGrid,
    /// `stable` means `rho < 1 - stability_tolerance` (default `None`, meaning
    /// `sqrt(solver.tolerance)`; see the module docs for why). A given value must lie in
    /// `[sqrt(solver.tolerance), 0.1]`: below `sqrt(solver.tolerance)` the row `alpha = 1/S`
    /// would be decided by solver noise.
    pub stability_tolerance: Option<f64>,
    /// The hypothesis `||Phi_bar_xe||_L1 = ||Phi_bar_xe(1)||_inf` is accepted when the relative
    /// gap is at most this (default 1e-6, solver precision).
    pub hypothesis_tolerance: f64,
    /// Largest closed-loop order `(n+p)T + n` for which the dense eigenvalue check (a) is done
    /// (default 410: up to `T = 102`). The dense eigenproblem costs about 2 s per row at `T = 200`
    /// (order 802) on one core, so the default `T = 200` run skips it; run with `T <= 102`
    /// (converged for `dt = 0.5`) for both methods.
    pub dense_max_order: usize,
    /// Closed-loop simulation settings.
    pub simulation: SimulationConfig,
    /// Conic solver settings (default: the `sightline_sls` defaults, `tolerance = 1e-9`). With
    /// a tolerance of `1e-8` the L1 norm of `Phi_bar_xe` at `T = 200` carries about `3e-6` of
    /// solver noise summed over the near-zero tail taps; at `1e-9` `S` agrees between `T = 60`
    /// and `T = 200` to `1e-7`.
    pub solver: SolverSettings,
}

impl Default for NecessityConfig {
    fn default() -> Self {
        Self {
            dt: 0.5,
            horizon: 200,
            feedthrough: false,
            alphas: AlphaGrid::default(),
            stability_tolerance: None,
            hypothesis_tolerance: 1e-6,
            dense_max_order: 410,
            simulation: SimulationConfig::default(),
            solver: SolverSettings {
                tolerance: 1e-9,
                ..SolverSettings::default()
            },
        }
    }
}

/// Largest horizon accepted (the dense check and the companion matrices are `O(T^3)`).
pub const MAX_HORIZON: usize = 2000;

impl NecessityConfig {
    /// Check every field; see the field docs for the admissible ranges.
    pub fn validate(&self) -> Result<(), RobustError> {
        crate::error::check_pos("dt", self.dt)?;
        if self.horizon < 4 || self.horizon > MAX_HORIZON {
            return Err(RobustError::InvalidParameter {
                name: "horizon",
                value: self.horizon as f64,
                expected: "an integer in [4, 2000] (the double integrator needs T >= 4; the paper uses 200)",
            });
        }
        let raw = self.alphas.raw();
        if raw.is_empty() {
            return Err(RobustError::Empty {
                what: "alphas",
                fix: "give at least one alpha (or factor of 1/S)",
            });
        }
        for &a in raw {
            crate::error::check_pos("alphas", a)?;
        }
        let eps = self.solver.tolerance;
        if !(eps.is_finite() && eps > 0.0 && eps < 1.0) {
            return Err(RobustError::InvalidParameter {
                name: "solver.tolerance",
                value: eps,
                expected: "a number in (0, 1), for example 1e-9",
            });
        }
        if let Some(tol) = self.stability_tolerance {
            if !(tol.is_finite() && tol >= eps.sqrt() && tol <= 0.1) {
                return Err(RobustError::InvalidParameter {
                    name: "stability_tolerance",
                    value: tol,
                    expected: "a number in [sqrt(solver.tolerance), 0.1] (or none for sqrt(solver.tolerance))",
                });
            }
        }
        crate::error::check_pos("hypothesis_tolerance", self.hypothesis_tolerance)?;
        let sim = &self.simulation;
        for &a in &sim.alpha_factors {
            crate::error::check_pos("simulation.alpha_factors", a)?;
        }
        if sim.x0.len() != 2 {
            return Err(RobustError::DimensionMismatch {
                what: "simulation.x0",
                expected: 2,
                got: sim.x0.len(),
            });
        }
        for (i, &x) in sim.x0.iter().enumerate() {
            if !x.is_finite() {
                return Err(RobustError::NonFiniteSample {
                    what: "simulation.x0",
                    index: 0,
                    component: i,
                    value: x,
                });
            }
        }
        if sim.steps == 0 || sim.steps > 1_000_000 {
            return Err(RobustError::InvalidParameter {
                name: "simulation.steps",
                value: sim.steps as f64,
                expected: "an integer in [1, 1e6]",
            });
        }
        if sim.record_every == 0 {
            return Err(RobustError::InvalidParameter {
                name: "simulation.record_every",
                value: 0.0,
                expected: "an integer >= 1",
            });
        }
        if let ErrorFunction::Saturated { level } = sim.error_function {
            crate::error::check_pos("simulation.error_function.level", level)?;
        }
        let r = sim.convergence_ratio;
        if !(r.is_finite() && r > 0.0 && r < 1.0) {
            return Err(RobustError::InvalidParameter {
                name: "simulation.convergence_ratio",
                value: r,
                expected: "a number in (0, 1), for example 1e-6",
            });
        }
        Ok(())
    }

    /// The margin actually used: `stability_tolerance`, or `sqrt(solver.tolerance)`.
    pub fn stability_margin(&self) -> f64 {
        self.stability_tolerance
            .unwrap_or_else(|| self.solver.tolerance.sqrt())
    }
}

/// The proposition's hypothesis evaluated on `Phi_bar_xe`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HypothesisCheck {
    /// `||Phi_bar_xe||_L1` (largest row sum of absolute values over all taps).
    pub l1_norm: f64,
    /// `||Phi_bar_xe(1)||_{inf->inf}` with `Phi_bar_xe(1) = sum_t Phi_bar_xe(t)` (DC gain).
    pub dc_gain_inf_norm: f64,
    /// `Phi_bar_xe(1)` (`n x p`).
    #[serde(with = "sightline_lti::matrix::rows")]
    pub dc_gain: Mat,
    /// `(l1_norm - dc_gain_inf_norm) / l1_norm` (`>= 0` by the triangle inequality).
    pub relative_gap: f64,
    /// `relative_gap <= hypothesis_tolerance`.
    pub holds: bool,
    /// The row `i` maximising `||row_i(Phi_bar_xe(1))||_1` (`v = e_i`).
    pub row: usize,
    /// `v = e_i` (length `n`).
    pub v: Vec<f64>,
    /// `w = sign(row i of Phi_bar_xe(1))` (length `p`; `+1` for zero entries).
    pub w: Vec<f64>,
    /// `v' Phi_bar_xe(1) w` (equals `dc_gain_inf_norm`).
    pub v_dc_w: f64,
}

/// One row of the table: the constrained synthesis at one `alpha`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NecessityRow {
    /// The bound `alpha` on `||Phi_xe||_L1`.
    pub alpha: f64,
    /// `alpha S`, computed as `alpha / ||Phi_bar_xe||_L1` (exactly 1 for the factor 1).
    pub alpha_times_s: f64,
    /// `||Phi_xe||_L1` achieved (`None` without a solution).
    pub phi_xe_l1: Option<f64>,
    /// The H2 objective achieved (squared H2 norm; `None` without a solution).
    pub h2_objective: Option<f64>,
    /// Synthesis status.
    pub status: SynthesisStatus,
    /// Spectral radius of the loop linearised at the origin with `e = J x`, method (b): roots of
    /// `1 - S sum_t v' Phi_xe(t) w z^{-t}` (`None` without a solution).
    pub spectral_radius: Option<f64>,
    /// The same by method (a): eigenvalues of the dense closed loop of the plant with output
    /// `(C + J) x` and the realised controller (`None` when skipped, see
    /// [`NecessityConfig::dense_max_order`], or without a solution).
    pub spectral_radius_dense: Option<f64>,
    /// `spectral_radius < 1 - stability_tolerance` (`false` without a solution).
    pub stable: bool,
    /// Largest achievability residual of the returned response (see
    /// `sightline_sls::AchievabilityResiduals`; `None` without a solution). The dense method (a)
    /// realises the controller from this response, so it departs from (b) in proportion.
    pub achievability_residual: Option<f64>,
    /// `max_t max |Phi(t) - Phi_bar(t)|` over all four responses: solver-precision small exactly
    /// when the constraint is inactive (`alpha >= 1/S`; `None` without a solution).
    pub distance_to_unconstrained: Option<f64>,
}

/// One closed-loop simulation with the nonlinear error function.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimulationRun {
    /// The bound `alpha` used in the synthesis.
    pub alpha: f64,
    /// `alpha S`.
    pub alpha_times_s: f64,
    /// Synthesis status of the controller simulated.
    pub status: SynthesisStatus,
    /// `(k, ||x_k||_inf)` for `k = 0, record_every, 2 record_every, ...` and `k = steps`.
    pub state_norms: Vec<(usize, f64)>,
    /// `x_steps`.
    pub final_state: Vec<f64>,
    /// `||x_steps||_inf / ||x_0||_inf` (`None` without a controller).
    pub final_ratio: Option<f64>,
    /// `final_ratio <= convergence_ratio`.
    pub converged: bool,
    /// Largest `||e(x_k) - e(0)||_inf / ||x_k||_inf` seen (must not exceed `S`; `None` without
    /// a controller).
    pub max_observed_slope: Option<f64>,
}

/// Everything the example computes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NecessityReport {
    /// The settings used.
    pub config: NecessityConfig,
    /// `||Phi_bar_xe||_L1` of the unconstrained H2 solution.
    pub phi_xe_l1: f64,
    /// `S = 1 / ||Phi_bar_xe||_L1`.
    pub slope: f64,
    /// Status of the unconstrained synthesis.
    pub unconstrained_status: SynthesisStatus,
    /// Its H2 objective (squared H2 norm).
    pub unconstrained_h2: f64,
    /// The proposition's hypothesis.
    pub hypothesis: HypothesisCheck,
    /// `J = S w v'` (`p x n`).
    #[serde(with = "sightline_lti::matrix::rows")]
    pub j: Mat,
    /// The paper's `J = [[-S, 0], [-S, 0]]` with this `S`.
    #[serde(with = "sightline_lti::matrix::rows")]
    pub paper_j: Mat,
    /// `max |J - paper_j|` (exact agreement gives 0: both are `S` times sign patterns).
    pub j_paper_difference: f64,
    /// `j_paper_difference <= 1e-12 S`.
    pub j_matches_paper: bool,
    /// What the comparison with the paper's `J` shows, in words.
    pub j_note: String,
    /// The margin used for `stable` (see [`NecessityConfig::stability_margin`]).
    pub stability_tolerance: f64,
    /// `(n+p)T + n`, the order of the dense closed loop of method (a).
    pub dense_order: usize,
    /// Whether method (a) was computed (`dense_order <= dense_max_order`).
    pub dense_computed: bool,
    /// The table, one row per alpha.
    pub table: Vec<NecessityRow>,
    /// The simulations, one per `simulation.alpha_factors`.
    pub simulation: Vec<SimulationRun>,
}

/// The stop-gap mapping of upstream (synthesis / LTI) failures onto the existing error enum.
///
/// With a validated configuration these only happen on internal bugs (the conic solver rejecting
/// well-formed data) or an eigenvalue iteration that does not converge.
fn upstream(stage: &'static str, e: impl std::fmt::Display) -> RobustError {
    RobustError::Numerical {
        stage,
        detail: format!("necessity example: {e}"),
    }
}

/// The paper's plant `x+ = [[1, dt], [0, 1]] x + [0; 1] u + w`, `y = x + e` (`C = I`, `H = I`).
pub fn double_integrator_full_state(dt: f64) -> Result<StateSpace, RobustError> {
    crate::error::check_pos("dt", dt)?;
    let a = Mat::from_row_slice(2, 2, &[1.0, dt, 0.0, 1.0]);
    let b = Mat::from_row_slice(2, 1, &[0.0, 1.0]);
    StateSpace::new(a, b, Mat::identity(2, 2), Some(Mat::identity(2, 2))).map_err(RobustError::from)
}

/// The H2 problem with identity weights, with `||Phi_xe||_L1 <= alpha` when `alpha` is given.
pub fn h2_problem(
    sys: &StateSpace,
    horizon: usize,
    feedthrough: bool,
    alpha: Option<f64>,
) -> Result<SynthesisProblem, RobustError> {
    let (n, m, p) = (sys.n(), sys.m(), sys.p());
    let objective = Objective::H2Squared(Block::weighted(
        &Mat::identity(n, n),
        &Mat::identity(m, m),
        sys.h(),
        &Mat::identity(p, p),
    ));
    let constraints = match alpha {
        Some(a) => vec![NormConstraint::l1_bound(
            "phi_xe_l1_max",
            Block::phi_xe(n, m, p),
            crate::error::check_pos("alpha", a)?,
        )],
        None => vec![],
    };
    SynthesisProblem::new(sys.clone(), horizon, feedthrough, objective, constraints)
        .map_err(RobustError::from)
}

/// `sum_t Phi_xe(t)`, the transfer function `Phi_xe(z)` at `z = 1`.
pub fn dc_gain(taps: &[Mat]) -> Mat {
    let (r, c) = taps.first().map_or((0, 0), |t| (t.nrows(), t.ncols()));
    taps.iter().fold(Mat::zeros(r, c), |acc, t| acc + t)
}

/// The hypothesis check and the vectors `v = e_i`, `w = sign(row i)` of `Phi_xe(1)`.
pub fn hypothesis_check(phi_xe: &[Mat], tolerance: f64) -> HypothesisCheck {
    let l1_norm = sightline_sls::norms::l1(phi_xe);
    let dc = dc_gain(phi_xe);
    let (n, p) = (dc.nrows(), dc.ncols());
    let row_sum = |i: usize| (0..p).map(|j| dc[(i, j)].abs()).sum::<f64>();
    // Maximising row; the first one on ties (deterministic).
    let mut row = 0;
    for i in 1..n {
        if row_sum(i) > row_sum(row) {
            row = i;
        }
    }
    let dc_gain_inf_norm = if n == 0 { 0.0 } else { row_sum(row) };
    let mut v = vec![0.0; n];
    if n > 0 {
        v[row] = 1.0;
    }
    let w: Vec<f64> = (0..p)
        .map(|j| if dc[(row, j)] < 0.0 { -1.0 } else { 1.0 })
        .collect();
    let v_dc_w = (0..p).map(|j| dc[(row, j)] * w[j]).sum::<f64>();
    let relative_gap = if l1_norm > 0.0 {
        (l1_norm - dc_gain_inf_norm) / l1_norm
    } else {
        0.0
    };
    HypothesisCheck {
        l1_norm,
        dc_gain_inf_norm,
        dc_gain: dc,
        relative_gap,
        holds: relative_gap <= tolerance,
        row,
        v,
        w,
        v_dc_w,
    }
}

/// Method (b) for rank-one `J = S w v'`: spectral radius of the `T x T` companion matrix of
/// `z^T - S sum_{t=1..T} g_t z^{T-t}`, `g_t = v' Phi_xe(t) w` (the non-zero eigenvalues of the
/// perturbed SLS loop; see the module docs).
pub fn rank_one_loop_spectral_radius(phi_xe: &[Mat], d: &RankOne) -> Result<f64, RobustError> {
    let t_max = phi_xe.len().saturating_sub(1);
    if t_max == 0 {
        return Ok(0.0);
    }
    if phi_xe[0].nrows() != d.v.len() || phi_xe[0].ncols() != d.w.len() {
        return Err(RobustError::DimensionMismatch {
            what: "v (length n) and w (length p) against Phi_xe (n x p); n checked",
            expected: phi_xe[0].nrows(),
            got: d.v.len(),
        });
    }
    let g = d.project(phi_xe);
    let mut comp = Mat::zeros(t_max, t_max);
    for t in 1..=t_max {
        comp[(0, t - 1)] = d.slope * g[t];
    }
    for i in 1..t_max {
        comp[(i, i - 1)] = 1.0;
    }
    sightline_lti::spectral_radius(&comp).map_err(RobustError::from)
}

/// Method (b) for a general `J` (`p x n`): spectral radius of the `pT x pT` block companion matrix
/// with first block row `[J Phi_xe(1), ..., J Phi_xe(T)]` (the recursion
/// `e_k = sum_t J Phi_xe(t) e_{k-t}`), whose eigenvalues are the roots of
/// `det(z^T I - sum_t J Phi_xe(t) z^{T-t})`.
pub fn loop_spectral_radius(phi_xe: &[Mat], j: &Mat) -> Result<f64, RobustError> {
    let t_max = phi_xe.len().saturating_sub(1);
    let p = j.nrows();
    if t_max == 0 || p == 0 {
        return Ok(0.0);
    }
    if j.ncols() != phi_xe[0].nrows() {
        return Err(RobustError::DimensionMismatch {
            what: "columns of J (state dimension n)",
            expected: phi_xe[0].nrows(),
            got: j.ncols(),
        });
    }
    if phi_xe[0].ncols() != p {
        return Err(RobustError::DimensionMismatch {
            what: "rows of J (error dimension p)",
            expected: phi_xe[0].ncols(),
            got: p,
        });
    }
    let mut comp = Mat::zeros(p * t_max, p * t_max);
    for (t, tap) in phi_xe.iter().enumerate().skip(1) {
        comp.view_mut((0, (t - 1) * p), (p, p))
            .copy_from(&(j * tap));
    }
    for i in 1..t_max {
        comp.view_mut((i * p, (i - 1) * p), (p, p))
            .fill_with_identity();
    }
    sightline_lti::spectral_radius(&comp).map_err(RobustError::from)
}

/// Method (a): spectral radius of the dense closed loop of the plant with output matrix `C + J`
/// and the state-space realisation of the SLS controller of `resp`.
pub fn dense_loop_spectral_radius(
    sys: &StateSpace,
    resp: &FirResponse,
    j: &Mat,
) -> Result<f64, RobustError> {
    if j.nrows() != sys.p() || j.ncols() != sys.n() {
        return Err(RobustError::DimensionMismatch {
            what: "J (p x n; rows checked against p)",
            expected: sys.p(),
            got: j.nrows(),
        });
    }
    let perturbed = StateSpace::new(
        sys.a().clone(),
        sys.b().clone(),
        sys.c() + j,
        Some(sys.h().clone()),
    )?;
    let ctrl = realize(resp).to_dense();
    let cl = sightline_lti::closed_loop(&perturbed, &ctrl)?;
    cl.spectral_radius().map_err(RobustError::from)
}

/// Run `sys` (no disturbance) with the SLS controller of `resp` and `y = C x + e(x)`,
/// `e(x) = S w phi(v'x)` with `J = S w v'` given by `d`, from `x0` (controller at rest);
/// returns `x_0, ..., x_steps`.
pub fn simulate_nonlinear(
    sys: &StateSpace,
    resp: &FirResponse,
    error: &ErrorFunction,
    d: &RankOne,
    x0: &[f64],
    steps: usize,
) -> Result<Vec<Vec<f64>>, RobustError> {
    let (n, m, p) = (sys.n(), sys.m(), sys.p());
    if x0.len() != n {
        return Err(RobustError::DimensionMismatch {
            what: "x0",
            expected: n,
            got: x0.len(),
        });
    }
    if d.w.len() != p || d.v.len() != n {
        return Err(RobustError::DimensionMismatch {
            what: "w (length p; v must have length n)",
            expected: p,
            got: d.w.len(),
        });
    }
    if resp.n() != n || resp.m() != m || resp.p() != p {
        return Err(RobustError::DimensionMismatch {
            what: "response state dimension",
            expected: n,
            got: resp.n(),
        });
    }
    let mut ctrl = FirController::new(resp);
    ctrl.reset();
    let zero_w = vec![0.0; sys.nw()];
    let mut xs = Vec::with_capacity(steps + 1);
    let mut x = x0.to_vec();
    let mut y = vec![0.0; p];
    let mut u = vec![0.0; m];
    let mut next = vec![0.0; n];
    xs.push(x.clone());
    for _ in 0..steps {
        sys.output(&x, &mut y);
        let e = error.eval(d, &x);
        for (yi, ei) in y.iter_mut().zip(&e) {
            *yi += ei;
        }
        ctrl.step(&y, &mut u);
        sys.step(&x, &u, &zero_w, &mut next);
        std::mem::swap(&mut x, &mut next);
        xs.push(x.clone());
    }
    Ok(xs)
}

/// `max_t max |a(t) - b(t)|` over the four responses (same sizes and horizon).
fn response_distance(a: &FirResponse, b: &FirResponse) -> f64 {
    let mx = sightline_lti::matrix::max_abs;
    let mut d = 0.0_f64;
    for (x, y) in [
        (&a.phi_xw, &b.phi_xw),
        (&a.phi_xe, &b.phi_xe),
        (&a.phi_uw, &b.phi_uw),
        (&a.phi_ue, &b.phi_ue),
    ] {
        for (s, t) in x.iter().zip(y) {
            d = d.max(mx(&(s - t)));
        }
    }
    d
}

fn inf_norm(x: &[f64]) -> f64 {
    x.iter().fold(0.0_f64, |a, b| a.max(b.abs()))
}

/// One constrained solve.
struct Solved {
    status: SynthesisStatus,
    objective: f64,
    residual: Option<f64>,
    resp: Option<FirResponse>,
}

/// What every row needs: the plant, the settings, `Phi_bar` and `J = S w v'`.
struct Ctx<'a> {
    sys: StateSpace,
    config: &'a NecessityConfig,
    bar: FirResponse,
    d: RankOne,
    /// `1/S = ||Phi_bar_xe||_L1` (`alpha S` is computed as `alpha / inv_slope`, exact for
    /// `alpha = inv_slope`).
    inv_slope: f64,
    j: Mat,
    dense: bool,
}

impl Ctx<'_> {
    /// The constrained synthesis at `alpha` (a response only when the status has a solution).
    fn solve(&self, alpha: f64) -> Result<Solved, RobustError> {
        let c = self.config;
        let problem = h2_problem(&self.sys, c.horizon, c.feedthrough, Some(alpha))?;
        let syn = synthesize(&problem, &c.solver)?;
        let resp = if syn.status.has_solution() {
            syn.response
        } else {
            None
        };
        Ok(Solved {
            status: syn.status,
            objective: syn.objective,
            residual: syn.residuals.map(|r| r.max()),
            resp,
        })
    }

    /// Solve at `alpha` and evaluate one row.
    fn row(&self, alpha: f64) -> Result<(NecessityRow, Option<FirResponse>), RobustError> {
        let Solved {
            status,
            objective,
            residual,
            resp,
        } = self.solve(alpha)?;
        let mut row = NecessityRow {
            alpha,
            alpha_times_s: alpha / self.inv_slope,
            phi_xe_l1: None,
            h2_objective: None,
            status,
            spectral_radius: None,
            spectral_radius_dense: None,
            stable: false,
            achievability_residual: None,
            distance_to_unconstrained: None,
        };
        let Some(resp) = resp else {
            return Ok((row, None));
        };
        row.h2_objective = Some(objective);
        row.achievability_residual = residual;
        row.phi_xe_l1 = Some(sightline_sls::norms::l1(&resp.phi_xe));
        row.distance_to_unconstrained = Some(response_distance(&resp, &self.bar));
        let rho = rank_one_loop_spectral_radius(&resp.phi_xe, &self.d)?;
        row.spectral_radius = Some(rho);
        row.stable = rho < 1.0 - self.config.stability_margin();
        if self.dense {
            row.spectral_radius_dense =
                Some(dense_loop_spectral_radius(&self.sys, &resp, &self.j)?);
        }
        Ok((row, Some(resp)))
    }

    /// Simulate the controller of `resp` (synthesised at `alpha`) with the configured error.
    fn simulate(
        &self,
        alpha: f64,
        status: SynthesisStatus,
        resp: Option<&FirResponse>,
    ) -> Result<SimulationRun, RobustError> {
        let sim = &self.config.simulation;
        let mut run = SimulationRun {
            alpha,
            alpha_times_s: alpha / self.inv_slope,
            status,
            state_norms: vec![],
            final_state: vec![],
            final_ratio: None,
            converged: false,
            max_observed_slope: None,
        };
        let Some(resp) = resp else {
            return Ok(run);
        };
        let xs = simulate_nonlinear(
            &self.sys,
            resp,
            &sim.error_function,
            &self.d,
            &sim.x0,
            sim.steps,
        )?;
        let e0 = sim.error_function.eval(&self.d, &vec![0.0; self.sys.n()]);
        let mut max_slope = 0.0_f64;
        for x in &xs {
            let nx = inf_norm(x);
            if nx > 0.0 {
                let e = sim.error_function.eval(&self.d, x);
                let de: Vec<f64> = e.iter().zip(&e0).map(|(a, b)| a - b).collect();
                max_slope = max_slope.max(inf_norm(&de) / nx);
            }
        }
        run.state_norms = xs
            .iter()
            .enumerate()
            .step_by(sim.record_every)
            .map(|(k, x)| (k, inf_norm(x)))
            .collect();
        if !sim.steps.is_multiple_of(sim.record_every) {
            run.state_norms.push((sim.steps, inf_norm(&xs[sim.steps])));
        }
        let n0 = inf_norm(&sim.x0);
        run.final_state = xs[sim.steps].clone();
        let nf = inf_norm(&run.final_state);
        let ratio = if n0 > 0.0 { nf / n0 } else { nf };
        run.final_ratio = Some(ratio);
        run.converged = ratio.is_finite() && ratio <= sim.convergence_ratio;
        run.max_observed_slope = Some(max_slope);
        Ok(run)
    }
}

/// Run the Section 4.4 example: unconstrained H2 solution, slope `S`, hypothesis, `J`, the table
/// over `alpha` and the simulations (see the module docs).
///
/// Errors: an invalid configuration ([`NecessityConfig::validate`]); upstream failures (the
/// solver rejecting the data, an eigenvalue iteration failing, no solution of the unconstrained
/// problem) are reported through [`RobustError::Index`] with a detail naming the stage, pending
/// a dedicated variant.
pub fn necessity_example(config: &NecessityConfig) -> Result<NecessityReport, RobustError> {
    config.validate()?;
    let sys = double_integrator_full_state(config.dt)?;
    let (n, p) = (sys.n(), sys.p());

    let bar_problem = h2_problem(&sys, config.horizon, config.feedthrough, None)?;
    let bar = synthesize(&bar_problem, &config.solver)?;
    let bar_resp = match (&bar.response, bar.status.has_solution()) {
        (Some(r), true) => r.clone(),
        _ => {
            return Err(upstream(
                "unconstrained H2 synthesis",
                format!(
                    "status {} ({})",
                    bar.status,
                    bar.diagnosis.clone().unwrap_or_default()
                ),
            ))
        }
    };
    let hyp = hypothesis_check(&bar_resp.phi_xe, config.hypothesis_tolerance);
    let phi_xe_l1 = hyp.l1_norm;
    let slope = 1.0 / phi_xe_l1;
    let d = RankOne {
        slope,
        w: hyp.w.clone(),
        v: hyp.v.clone(),
    };
    let j = d.matrix();
    let paper_j = Mat::from_row_slice(2, 2, &[-slope, 0.0, -slope, 0.0]);
    let j_paper_difference = sightline_lti::matrix::max_abs(&(&j - &paper_j));
    let j_matches_paper = j_paper_difference <= 1e-12 * slope;
    let j_note = j_note(&hyp, j_matches_paper);

    let dense_order = (n + p) * config.horizon + n;
    let ctx = Ctx {
        sys,
        config,
        bar: bar_resp,
        d,
        inv_slope: phi_xe_l1,
        j: j.clone(),
        dense: dense_order <= config.dense_max_order,
    };
    let alphas = config.alphas.alphas(phi_xe_l1);
    let mut table = Vec::with_capacity(alphas.len());
    let mut responses = Vec::with_capacity(alphas.len());
    for &alpha in &alphas {
        let (row, resp) = ctx.row(alpha)?;
        table.push(row);
        responses.push(resp);
    }

    let mut simulation = Vec::with_capacity(config.simulation.alpha_factors.len());
    for &f in &config.simulation.alpha_factors {
        let alpha = f * phi_xe_l1;
        // Reuse the table's solve at a bit-identical alpha, else solve.
        let run = match table
            .iter()
            .position(|row| row.alpha.to_bits() == alpha.to_bits())
        {
            Some(i) => ctx.simulate(alpha, table[i].status, responses[i].as_ref())?,
            None => {
                let solved = ctx.solve(alpha)?;
                ctx.simulate(alpha, solved.status, solved.resp.as_ref())?
            }
        };
        simulation.push(run);
    }

    Ok(NecessityReport {
        config: config.clone(),
        phi_xe_l1,
        slope,
        unconstrained_status: bar.status,
        unconstrained_h2: bar.objective,
        hypothesis: hyp,
        j,
        paper_j,
        j_paper_difference,
        j_matches_paper,
        j_note,
        stability_tolerance: config.stability_margin(),
        dense_order,
        dense_computed: ctx.dense,
        table,
        simulation,
    })
}

fn j_note(hyp: &HypothesisCheck, matches: bool) -> String {
    let dc = &hyp.dc_gain;
    let mut s = format!(
        "Phi_bar_xe(1) = [[{:.6}, {:.6}], [{:.3e}, {:.3e}]]; the maximising row is {} ({}), so v = e_{} and w = sign(row) = {:?}, J = S w v'",
        dc[(0, 0)],
        dc[(0, 1)],
        dc[(1, 0)],
        dc[(1, 1)],
        hyp.row,
        if hyp.row == 0 { "position" } else { "velocity" },
        hyp.row + 1,
        hyp.w,
    );
    if matches {
        s.push_str(
            ". This is the paper's J = [[-S, 0], [-S, 0]]. The structure is forced by achievability with C = I: at z = 1, (I - A) Phi_xe(1) = B Phi_ue(1) makes the velocity row vanish and Phi_xe(1) = Phi_xw(1) (I - A) - I makes the first column -e_1, so Phi_xe(1) = [[-1, -dt Phi_xw(1)_11], [0, 0]] and w = (-1, -1) once Phi_xw(1)_11 > 0. The sign belongs to the convention y = C x + e with e = J x (loop gain J Phi_xe(z), critical when S v' Phi_xe(1) w = 1); with y = C x - e the same construction would give -J",
        );
    } else {
        s.push_str(". This differs from the paper's J = [[-S, 0], [-S, 0]]");
    }
    s
}
