//! Synthetic cameras, perception maps and perception datasets for Sightline.
//!
//! This crate is the "data -> perception map" stage of the pipeline for the synthetic example of
//! Section 5 of Dean et al., *Robust Guarantees for Perception-Based Control*:
//!
//! 1. **Generative model** `z = q(x)` ([`camera`]): a `64 x 64` image of a blurry white circle on
//!    a black background at the position `C x`,
//!    `I(i, j) = a exp(-((u_j - p_x)^2 + (v_i - p_y)^2) / (2 sigma^2))` (+ optional seeded pixel
//!    noise), rendered as the outer product of two 1D Gaussians.
//! 2. **Training data** ([`trajectories`]): the 2D double integrator (`dt = 0.1`,
//!    `x = [p1, v1, p2, v2]`, per axis `A = [[1, dt], [0, 1]]`, `B = [0; 1]`, `C x = [p1, p2]`)
//!    under state feedback `u_k = K (x_k - x_ref,k)` tracking `w = r + v`: a circular nominal
//!    reference `r` plus a uniform perturbation with `||v_k||_inf <= 0.1`; and dense samples in
//!    inf-norm balls `B_r(x_d)` around training states for the slope estimate of Section 3.
//! 3. **Datasets** ([`dataset`]): `{(x_i, z_i, C x_i)}` with `.npz` files numpy opens.
//! 4. **Perception map** ([`ridge`]): `p(z) = W z + b` by ridge regression with an unpenalised
//!    intercept,
//!    `min_{W,b} sum_i ||W z_i + b - C x_i||_2^2 + lambda ||W||_F^2`,
//!    solved in dual (`N x N`) or primal (`P x P`) form by Cholesky, `lambda` chosen on a
//!    validation set. The perception error is `e(x) = p(q(x)) - C x` (Section 3 of the paper).
//!
//! # Conventions
//! - Images are row-major `f32`, row 0 at the top (`v` decreasing), column 0 at the left (`u`
//!   increasing); see [`camera`].
//! - Gains follow `u = +K (x - x_ref)`: pass `-K_lqr` for an LQR gain computed for `u = -K_lqr x`.
//! - Every random choice takes an explicit seed; item `i` of a batch uses
//!   `ChaCha8Rng::seed_from_u64(seed)` on stream `i`, so parallel results do not depend on the
//!   number of threads.
//! - Files are written atomically (temporary file in the same directory, then rename).
#![warn(missing_docs)]

pub mod camera;
mod cholesky;
pub mod dataset;
pub mod error;
mod io;
pub mod ridge;
pub mod trajectories;

pub use camera::{
    BlurryCircleCamera, Camera, CameraConfig, FieldOfView, NoiseScale, Normalization, PixelGrid,
};
pub use dataset::PerceptionDataset;
pub use error::VisionError;
pub use ridge::{
    fit_ridge, log_spaced, ridge_solve, LambdaScore, LinearMap, RegressionData, RidgeFit,
    RidgeForm, RidgeSettings, RidgeWeights,
};
pub use trajectories::{
    dense_samples_around, dense_samples_in_ball, double_integrator_2d, generate_splits,
    generate_trajectories, generate_trajectory, position, position_matrix, CircleReference,
    SplitSpec, SplitsConfig, Trajectory, TrajectoryConfig, TrajectorySplits,
};
