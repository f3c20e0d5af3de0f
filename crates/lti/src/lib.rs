//! Linear time-invariant building blocks for Sightline.
//!
//! The plant everywhere in Sightline is the discrete-time system
//!
//! ```text
//! x_{k+1} = A x_k + B u_k + H w_k,     y_k = C x_k + e_k
//! ```
//!
//! with state `x ∈ R^n`, input `u ∈ R^m`, output `y ∈ R^p`, process disturbance `w ∈ R^{n_w}` and
//! measurement (perception) error `e ∈ R^p` (Section 2 of Dean et al., *Robust Guarantees for
//! Perception-Based Control*). This crate holds the validated system type, the standard models
//! (double integrator, waypoint tracking-error form), Riccati-based baselines (LQR, Kalman, LQG),
//! the [`Controller`] interface every controller implements, and a closed-loop simulator.
#![warn(missing_docs)]

pub mod closed_loop;
pub mod controller;
pub mod error;
pub mod feedforward;
pub mod infinite_horizon;
pub mod lqg;
pub mod matrix;
pub mod models;
pub mod response;
pub mod riccati;
pub mod simulate;
pub mod system;

pub use closed_loop::{closed_loop, closed_loop_spectral_radius, h2_cost, ClosedLoop};
pub use controller::{Controller, StateSpaceController};
pub use error::LtiError;
pub use feedforward::{FeedforwardPlan, TwoDofController};
pub use infinite_horizon::{
    closed_loop_norms, BoundedNorm, ClosedLoopNormError, InfiniteHorizonNorms, NormSettings,
};
pub use lqg::{kalman, lqg_current, lqg_predictor, lqr, EstimatorForm, Kalman, Lqg, Lqr};
pub use matrix::Mat;
pub use models::{double_integrator, tracking_error_form, InputScaling};
pub use response::{closed_loop_responses, impulse_response, ClosedLoopResponses};
pub use riccati::{
    solve_dare, solve_dare_with, solve_dlyap, spectral_radius, DareOptions, DareSolution,
};
pub use simulate::{simulate, Trajectory};
pub use system::StateSpace;
