//! Synthetic cameras, perception maps and perception datasets for Sightline (under construction).
#![warn(missing_docs)]

pub mod camera;
pub mod error;

pub use camera::{BlurryCircleCamera, Camera, CameraConfig, FieldOfView};
pub use error::VisionError;
