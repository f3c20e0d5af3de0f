//! The dashboard camera world: a deterministic CPU renderer of a procedural street scene seen
//! from a car, in CARLA's camera conventions, and a loader for frames recorded in real CARLA.
//!
//! It plays CARLA's role in Section 5 of *Robust Guarantees for Perception-Based Control*: the
//! 2D double integrator drives a vehicle around a reference loop ([`PlantToPose`]), a dashboard
//! camera ([`CameraSpec`], 800 x 600, 90 degrees horizontal field of view, 1.6 m forward and
//! 1.7 m up) renders each state into an RGB image with a depth map ([`Frame`]), and perception
//! maps read positions back from the images.
//!
//! ```
//! use sightline_scene::{render, CameraSpec, Pose, Scene, SceneSettings};
//!
//! let scene = Scene::generate(0, &SceneSettings::default())?;
//! let camera = CameraSpec::carla_dashboard(160, 120);
//! let frame = render(&scene, &camera, &Pose::new(0.0, 0.0, 0.0))?;
//! assert_eq!(frame.rgb.len(), 3 * 160 * 120);
//! // The reference loop passes through the origin heading along +x.
//! let start = scene.reference_loop().pose_at_phase(0.0);
//! assert!(start.x.abs() < 1e-12 && start.y.abs() < 1e-12 && start.yaw == 0.0);
//! # Ok::<(), sightline_scene::SceneError>(())
//! ```
//!
//! Frames of reference, pixel and depth conventions: [`camera`]. The town's layout: [`world`].
//! The renderer's design and why it is fast and deterministic: [`render`](mod@render). Frame
//! folders (recorded in CARLA, or written by `sightline render --trajectory`): [`recording`].

pub mod camera;
mod error;
pub mod plant;
pub mod recording;
pub mod render;
pub mod world;

pub use camera::{CameraSpec, Frame, Mount, Pose};
pub use error::SceneError;
pub use plant::{pose_from_state, PlantToPose};
pub use recording::{FramePattern, Intrinsics, RecordedPose, Recording};
pub use render::{render, render_into};
pub use world::{ReferenceLoop, Scene, SceneSettings};
