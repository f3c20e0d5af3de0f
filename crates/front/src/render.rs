//! `sightline render`: frames of the built-in street scene (one pose to a PNG, or a trajectory
//! to a recorded folder that `[data] recorded` reads).

use sightline_report::write_atomic;
use sightline_scene::camera::MAX_SIDE;
use sightline_scene::recording::{
    frame_file_name, poses_csv, Intrinsics, INTRINSICS_FILE, POSES_FILE,
};
use sightline_scene::{render_into, CameraSpec, Frame, Pose, Scene, SceneSettings};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use crate::CliError;

/// What to render.
#[derive(Debug, Clone)]
pub struct RenderArgs {
    /// One pose, as given on the command line (`X,Y,YAW`, metres and degrees).
    pub pose: Option<String>,
    /// A CSV of poses.
    pub trajectory: Option<PathBuf>,
    /// Image size.
    pub width: u32,
    /// Image size.
    pub height: u32,
    /// Samples per pixel side.
    pub supersample: u32,
    /// Scene seed.
    pub scene_seed: u64,
    /// Output PNG (one pose) or directory (trajectory).
    pub out: PathBuf,
    /// Depth `.npy` (one pose only).
    pub depth: Option<PathBuf>,
    /// Replace an existing output.
    pub force: bool,
}

/// Parses `X,Y,YAW` (metres, metres, degrees) into a pose; `field` names the flag in errors.
pub fn parse_pose(text: &str, field: &str) -> Result<Pose, CliError> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(CliError::invalid(
            field,
            format!("`{text}` must be three comma-separated numbers X,Y,YAW (metres, metres, degrees), e.g. -3,2,-90"),
        ));
    }
    let mut v = [0.0f64; 3];
    for (k, name) in ["X", "Y", "YAW"].iter().enumerate() {
        v[k] = parts[k]
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| {
                CliError::invalid(
                    format!("{field} {name}"),
                    format!("`{}` is not a finite number", parts[k]),
                )
            })?;
    }
    Ok(Pose::new(v[0], v[1], v[2].to_radians()))
}

/// The camera for `--width`, `--height`, `--supersample`, checked with the flags' names.
pub fn camera(width: u32, height: u32, supersample: u32) -> Result<CameraSpec, CliError> {
    for (flag, v) in [("--width", width), ("--height", height)] {
        if v == 0 || v > MAX_SIDE {
            return Err(CliError::invalid(
                flag,
                format!("{v} pixels: must be between 1 and {MAX_SIDE}"),
            ));
        }
    }
    let cam = CameraSpec::carla_dashboard(width, height).with_supersample(supersample);
    cam.validate()
        .map_err(|e| CliError::invalid("--width/--height/--supersample", e.to_string()))?;
    Ok(cam)
}

/// Reads a trajectory CSV: a header naming `x`, `y`, `yaw` (and optionally `frame`), then one
/// pose per row (metres, metres, degrees, Sightline's frame).
pub fn read_trajectory(path: &Path) -> Result<Vec<(u64, Pose)>, CliError> {
    let text = std::fs::read_to_string(path).map_err(|source| CliError::Read {
        path: path.display().to_string(),
        source,
    })?;
    let bad = |line: usize, message: String| CliError::Parse {
        path: path.display().to_string(),
        message: format!("line {line}: {message}"),
    };
    let mut lines = text.lines().enumerate();
    let header = lines.next().map(|(_, h)| h).ok_or_else(|| {
        bad(
            1,
            "empty file: the header must name x,y,yaw (frame optional)".into(),
        )
    })?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let col = |w: &str| names.iter().position(|n| *n == w);
    let (Some(ix), Some(iy), Some(iyaw)) = (col("x"), col("y"), col("yaw")) else {
        return Err(bad(
            1,
            format!("the header `{header}` must name the columns x,y,yaw (frame optional; metres, metres, degrees)"),
        ));
    };
    let iframe = col("frame");
    let mut out = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    for (i, line) in lines {
        let ln = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != names.len() {
            return Err(bad(
                ln,
                format!(
                    "{} values, but the header has {} columns",
                    cells.len(),
                    names.len()
                ),
            ));
        }
        let num = |k: usize, name: &str| {
            cells[k]
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    bad(
                        ln,
                        format!("{name} = `{}` is not a finite number", cells[k]),
                    )
                })
        };
        let pose = Pose::new(num(ix, "x")?, num(iy, "y")?, num(iyaw, "yaw")?.to_radians());
        let frame = match iframe {
            Some(k) => cells[k].parse::<u64>().map_err(|_| {
                bad(
                    ln,
                    format!("frame = `{}` is not a non-negative integer", cells[k]),
                )
            })?,
            None => out.len() as u64,
        };
        if !seen.insert(frame) {
            return Err(bad(ln, format!("frame {frame} appears twice")));
        }
        out.push((frame, pose));
    }
    if out.is_empty() {
        return Err(bad(1, "no poses after the header".into()));
    }
    Ok(out)
}

/// A scene error as bad input.
pub fn scene_error(e: sightline_scene::SceneError) -> CliError {
    CliError::Usage(e.to_string())
}

/// Runs `sightline render`. Returns a line to print.
pub fn run(args: &RenderArgs) -> Result<String, CliError> {
    let cam = camera(args.width, args.height, args.supersample)?;
    let scene = Scene::generate(args.scene_seed, &SceneSettings::default()).map_err(scene_error)?;
    match (&args.pose, &args.trajectory) {
        (Some(p), None) => {
            let pose = parse_pose(p, "--pose")?;
            if args.out.is_dir() {
                return Err(CliError::invalid(
                    "--out",
                    format!(
                        "{} is a directory; give a PNG file name",
                        args.out.display()
                    ),
                ));
            }
            for f in std::iter::once(&args.out).chain(args.depth.iter()) {
                if f.exists() && !args.force {
                    return Err(CliError::invalid(
                        if Some(f) == args.depth.as_ref() {
                            "--depth"
                        } else {
                            "--out"
                        },
                        format!("{} exists; pass --force to overwrite it", f.display()),
                    ));
                }
            }
            let mut frame = Frame::new(&cam);
            render_into(&scene, &cam, &pose, &mut frame).map_err(scene_error)?;
            let png = frame.encode_png().map_err(scene_error)?;
            write_atomic(&args.out, &png).map_err(write_error(&args.out))?;
            if let Some(d) = &args.depth {
                if let Err(e) = write_atomic(d, &frame.encode_depth_npy()) {
                    // Both files or neither.
                    let _ = std::fs::remove_file(&args.out);
                    return Err(write_error(d)(e));
                }
            }
            Ok(format!(
                "rendered {}x{} from x = {} m, y = {} m, yaw = {} deg into {}{}",
                cam.width,
                cam.height,
                pose.x,
                pose.y,
                pose.yaw.to_degrees(),
                args.out.display(),
                args.depth
                    .as_ref()
                    .map(|d| format!(" (depth: {})", d.display()))
                    .unwrap_or_default()
            ))
        }
        (None, Some(t)) => {
            if args.depth.is_some() {
                return Err(CliError::Usage(
                    "--depth goes with --pose; a trajectory writes PNG frames, poses.csv and intrinsics.json".into(),
                ));
            }
            let poses = read_trajectory(t)?;
            for (n, p) in &poses {
                p.validate().map_err(|e| {
                    CliError::invalid(format!("{} frame {n}", t.display()), e.to_string())
                })?;
            }
            render_trajectory(&scene, &cam, &poses, &args.out, args.force)?;
            Ok(format!(
                "rendered {} frames of {}x{} into {} (frame_NNNNN.png, {POSES_FILE}, {INTRINSICS_FILE})",
                poses.len(),
                cam.width,
                cam.height,
                args.out.display()
            ))
        }
        _ => Err(CliError::Usage(
            "give exactly one of --pose X,Y,YAW or --trajectory POSES.csv".into(),
        )),
    }
}

fn write_error(path: &Path) -> impl Fn(sightline_report::ReportError) -> CliError + '_ {
    move |e| CliError::Write {
        path: path.display().to_string(),
        source: std::io::Error::other(e.to_string()),
    }
}

/// Writes the frame folder into a temporary sibling directory and renames it into place, so
/// `out` is either the complete folder or untouched.
fn render_trajectory(
    scene: &Scene,
    cam: &CameraSpec,
    poses: &[(u64, Pose)],
    out: &Path,
    force: bool,
) -> Result<(), CliError> {
    if out.exists() && !force {
        return Err(CliError::invalid(
            "--out",
            format!("{} exists; pass --force to replace it", out.display()),
        ));
    }
    if out.exists() && !out.is_dir() {
        return Err(CliError::invalid(
            "--out",
            format!("{} exists and is not a directory", out.display()),
        ));
    }
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .ok_or_else(|| CliError::invalid("--out", "the directory needs a name"))?;
    let io = |path: &Path| {
        let p = path.display().to_string();
        move |source| CliError::Write { path: p, source }
    };
    std::fs::create_dir_all(&parent).map_err(io(&parent))?;
    let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir(&tmp).map_err(io(&tmp))?;
    let written = (|| -> Result<(), CliError> {
        let bar = progress_bar(poses.len() as u64);
        let mut frame = Frame::new(cam);
        for (n, p) in poses {
            render_into(scene, cam, p, &mut frame).map_err(scene_error)?;
            let f = tmp.join(frame_file_name(*n));
            write_atomic(&f, &frame.encode_png().map_err(scene_error)?).map_err(write_error(&f))?;
            bar.inc(1);
        }
        bar.finish_and_clear();
        let f = tmp.join(POSES_FILE);
        write_atomic(&f, poses_csv(cam, poses).as_bytes()).map_err(write_error(&f))?;
        let f = tmp.join(INTRINSICS_FILE);
        let json =
            serde_json::to_string_pretty(&Intrinsics::of(cam)).expect("intrinsics serialise");
        write_atomic(&f, json.as_bytes()).map_err(write_error(&f))?;
        sightline_atomic::replace_dir(&tmp, out).map_err(io(out))?;
        Ok(())
    })();
    if written.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    written
}

fn progress_bar(len: u64) -> indicatif::ProgressBar {
    let target = if std::io::stderr().is_terminal() {
        indicatif::ProgressDrawTarget::stderr()
    } else {
        indicatif::ProgressDrawTarget::hidden()
    };
    let pb = indicatif::ProgressBar::with_draw_target(Some(len), target);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "rendering [{elapsed_precise}] {wide_bar} {pos}/{len} (eta {eta})",
    ) {
        pb.set_style(style);
    }
    pb
}
