//! `sightline render` (frames of the built-in street scene) and `sightline bench --render`.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;
use sightline_report::write_atomic;
use sightline_scene::camera::MAX_SIDE;
use sightline_scene::recording::{
    frame_file_name, poses_csv, Intrinsics, INTRINSICS_FILE, POSES_FILE,
};
use sightline_scene::{render_into, CameraSpec, Frame, Pose, Scene, SceneSettings};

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

fn scene_error(e: sightline_scene::SceneError) -> CliError {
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

/// Result of `sightline bench --render`.
#[derive(Debug, Clone, Serialize)]
pub struct RenderBench {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Frames timed (along the reference loop, evenly spaced).
    pub frames: usize,
    /// Objects in the scene.
    pub objects: usize,
    /// Rayon threads.
    pub threads: usize,
    /// `1 / median(render time)`: rendering only, no encoding.
    pub frames_per_second: f64,
    /// `1 / median(render + PNG encoding time)`.
    pub frames_per_second_png: f64,
    /// Median render time (milliseconds).
    pub median_render_ms: f64,
    /// Median PNG encoding time (milliseconds).
    pub median_png_ms: f64,
    /// Process CPU time (user + system, all threads) per timed frame, rendering and encoding
    /// (milliseconds; from `/proc/self/stat`, 10 ms ticks summed over all frames), if available.
    /// `threads / cpu` is what the rate would be on an otherwise idle machine.
    pub cpu_ms_per_frame: Option<f64>,
    /// One-minute load average when the run ended (`/proc/loadavg`), if available.
    pub load_average_1min: Option<f64>,
    /// Peak resident memory of the process (MB), if available.
    pub peak_rss_mb: Option<f64>,
}

/// User + system CPU seconds of this process so far (`/proc/self/stat`, fields 14 and 15).
pub(crate) fn cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = s.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Times `frames` frames along the default scene's reference loop (after 5 warm-up frames).
pub fn bench(
    width: u32,
    height: u32,
    frames: usize,
    objects: Option<usize>,
) -> Result<RenderBench, CliError> {
    if frames < 100 {
        return Err(CliError::invalid(
            "--frames",
            format!("{frames}: at least 100 frames are timed"),
        ));
    }
    let cam = camera(width, height, 1)?;
    let mut scene = Scene::generate(0, &SceneSettings::default()).map_err(scene_error)?;
    if let Some(n) = objects {
        scene = scene.with_object_limit(n);
    }
    let lp = scene.reference_loop();
    let mut frame = Frame::new(&cam);
    for k in 0..5 {
        render_into(&scene, &cam, &lp.pose_at_arclength(k as f64), &mut frame)
            .map_err(scene_error)?;
    }
    let mut t_render = Vec::with_capacity(frames);
    let mut t_total = Vec::with_capacity(frames);
    let mut t_png = Vec::with_capacity(frames);
    let mut bytes = 0usize;
    let cpu0 = cpu_seconds();
    for k in 0..frames {
        let pose = lp.pose_at_arclength(lp.length() * k as f64 / frames as f64);
        let t0 = Instant::now();
        render_into(&scene, &cam, &pose, &mut frame).map_err(scene_error)?;
        let t1 = Instant::now();
        let png = frame.encode_png().map_err(scene_error)?;
        let t2 = Instant::now();
        bytes += png.len();
        t_render.push((t1 - t0).as_secs_f64());
        t_png.push((t2 - t1).as_secs_f64());
        t_total.push((t2 - t0).as_secs_f64());
    }
    std::hint::black_box(bytes);
    let cpu = match (cpu0, cpu_seconds()) {
        (Some(a), Some(b)) => Some(1e3 * (b - a) / frames as f64),
        _ => None,
    };
    let r = median(&mut t_render);
    let p = median(&mut t_png);
    let t = median(&mut t_total);
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()));
    Ok(RenderBench {
        width,
        height,
        frames,
        objects: scene.object_count(),
        threads: rayon::current_num_threads(),
        frames_per_second: 1.0 / r,
        frames_per_second_png: 1.0 / t,
        median_render_ms: 1e3 * r,
        median_png_ms: 1e3 * p,
        cpu_ms_per_frame: cpu,
        load_average_1min: load,
        peak_rss_mb: crate::commands::bench::peak_rss_kb().map(|kb| kb as f64 / 1024.0),
    })
}

/// `sightline bench --render`: prints the result (JSON with `--json`), optionally with the
/// scaling sweeps.
pub fn bench_command(
    width: u32,
    height: u32,
    frames: usize,
    scaling: bool,
    json: bool,
) -> Result<i32, CliError> {
    let main = bench(width, height, frames, None)?;
    if !scaling {
        if json {
            println!("{}", serde_json::to_string_pretty(&main).expect("json"));
        } else {
            println!(
                "render {}x{}: {:.1} frames/s (render only), {:.1} frames/s with PNG encoding; median {:.2} ms render + {:.2} ms PNG; {} ms CPU per frame; {} frames, {} objects, {} threads, load average {}, peak memory {} MB",
                main.width,
                main.height,
                main.frames_per_second,
                main.frames_per_second_png,
                main.median_render_ms,
                main.median_png_ms,
                main.cpu_ms_per_frame.map_or("n/a".into(), |c| format!("{c:.1}")),
                main.frames,
                main.objects,
                main.threads,
                main.load_average_1min.map_or("n/a".into(), |l| format!("{l:.2}")),
                main.peak_rss_mb.map_or("n/a".into(), |m| format!("{m:.0}")),
            );
        }
        return Ok(crate::exit::OK);
    }
    let mut rows = vec![main];
    for (w, h) in [(200, 150), (400, 300), (1600, 1200)] {
        rows.push(bench(w, h, frames, None)?);
    }
    let all = rows[0].objects;
    for n in [0, all / 4, all / 2] {
        rows.push(bench(width, height, frames, Some(n))?);
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&rows).expect("json"));
    } else {
        println!(
            "| size | objects | frames/s (render) | ms/frame | ns/pixel | frames/s (with PNG) |"
        );
        println!("|---|---|---|---|---|---|");
        for r in &rows {
            println!(
                "| {}x{} | {} | {:.1} | {:.2} | {:.1} | {:.1} |",
                r.width,
                r.height,
                r.objects,
                r.frames_per_second,
                r.median_render_ms,
                1e6 * r.median_render_ms / (r.width as f64 * r.height as f64),
                r.frames_per_second_png
            );
        }
        println!(
            "{} threads, load average {}",
            rows[0].threads,
            rows.last()
                .and_then(|r| r.load_average_1min)
                .map_or("n/a".into(), |l| format!("{l:.2}"))
        );
    }
    Ok(crate::exit::OK)
}
