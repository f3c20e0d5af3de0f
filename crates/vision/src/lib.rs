//! Synthetic cameras, perception maps and perception datasets for Sightline (under construction).
#![warn(missing_docs)]

pub mod camera;
pub mod dataset;
pub mod error;
mod io;
pub mod ridge;
pub mod trajectories;

pub use camera::{BlurryCircleCamera, Camera, CameraConfig, FieldOfView};
pub use error::VisionError;
pub use ridge::{fit_ridge, ridge_solve, LinearMap, RidgeFit, RidgeForm, RidgeSettings};
