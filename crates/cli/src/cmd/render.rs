//! `sightline render`: dashboard camera frames of the built-in street scene.

use crate::args::ForceArg;
use crate::commands::render::{self, RenderArgs};
use crate::{exit, CliError};
use std::path::PathBuf;

/// Render dashboard camera frames of the built-in street scene (PNG, depth, frame folders).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Vehicle pose X,Y,YAW: metres, metres, degrees in Sightline's right-handed world frame
    /// (x east, y north, yaw counter-clockwise from +x). `0,0,0` is on the reference loop.
    #[arg(long, allow_hyphen_values = true, conflicts_with = "trajectory")]
    pose: Option<String>,
    /// Render every pose of this CSV (header naming x,y,yaw, optionally frame; metres and
    /// degrees) into the directory --out: frame_00000.png ..., poses.csv, intrinsics.json.
    #[arg(long)]
    trajectory: Option<PathBuf>,
    /// Image width in pixels (intrinsics scale for a 90 degree horizontal field of view).
    #[arg(long, default_value_t = 800)]
    width: u32,
    /// Image height in pixels.
    #[arg(long, default_value_t = 600)]
    height: u32,
    /// Seed of the procedural town.
    #[arg(long, default_value_t = 0)]
    scene_seed: u64,
    /// n x n samples per pixel (anti-aliasing; 1 to 8).
    #[arg(long, default_value_t = 1)]
    supersample: u32,
    /// Output PNG (with --pose) or directory (with --trajectory).
    #[arg(long)]
    out: PathBuf,
    /// With --pose: also write the depth map (metres along the optical axis, float32 .npy).
    #[arg(long)]
    depth: Option<PathBuf>,
    #[command(flatten)]
    force: ForceArg,
}

/// Renders and prints what was written.
pub fn run(a: Args) -> Result<i32, CliError> {
    let msg = render::run(&RenderArgs {
        pose: a.pose,
        trajectory: a.trajectory,
        width: a.width,
        height: a.height,
        supersample: a.supersample,
        scene_seed: a.scene_seed,
        out: a.out,
        depth: a.depth,
        force: a.force.force,
    })?;
    println!("{msg}");
    Ok(exit::OK)
}
