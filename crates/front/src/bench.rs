//! The synthesis benchmark suite of `sightline bench` (medians of repeated runs): nominal and
//! robust syntheses of the paper-waypoint presets and, unless quick, scaling sweeps over the
//! horizon and the state dimension, with a Markdown table of the results; and the frame rate
//! of the dashboard camera renderer ([`render`]).
//!
//! ```no_run
//! let rows = sightline_front::bench::run(3, true, &mut |case| eprintln!("{case}"))?;
//! print!("{}", sightline_front::bench::markdown(&rows));
//! # Ok::<(), sightline_front::Error>(())
//! ```

use crate::config::Config;
use crate::render::{camera, scene_error};
use crate::{presets, robust, synth, CliError};
use serde::Serialize;
use sightline_scene::{render_into, Frame, Scene, SceneSettings};
use std::time::Instant;

/// One benchmark row.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchRow {
    /// What was timed.
    pub case: String,
    /// Median wall time (seconds).
    pub median_seconds: f64,
    /// Fastest run (seconds).
    pub min_seconds: f64,
    /// Runs.
    pub runs: usize,
    /// Objective value of the last run.
    pub objective: f64,
    /// Extra information (iterations, solves, gamma).
    pub note: String,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn time<F: FnMut() -> Result<(f64, String), CliError>>(
    case: String,
    runs: usize,
    mut f: F,
) -> Result<BenchRow, CliError> {
    let mut times = Vec::with_capacity(runs);
    let mut last = (f64::NAN, String::new());
    for _ in 0..runs {
        let t0 = Instant::now();
        last = f()?;
        times.push(t0.elapsed().as_secs_f64());
    }
    let min = times.iter().copied().fold(f64::INFINITY, f64::min);
    Ok(BenchRow {
        case,
        median_seconds: median(times),
        min_seconds: min,
        runs,
        objective: last.0,
        note: last.1,
    })
}

fn with(text: &str, edits: &[(&str, &str)]) -> String {
    let mut t = text.to_string();
    for (from, to) in edits {
        t = t.replace(from, to);
    }
    t
}

/// A double integrator with `axes` axes and distinct steps (so no two axes are identical) in
/// tracking-error form, as TOML.
fn distinct_axes_toml(axes: usize, horizon: usize) -> String {
    let n = 2 * axes;
    let mut a = vec![vec![0.0; n]; n];
    let mut b = vec![vec![0.0; axes]; n];
    let mut c = vec![vec![0.0; n]; axes];
    for i in 0..axes {
        let dt = 0.1 * (1.0 + 0.1 * i as f64);
        a[2 * i][2 * i] = 1.0;
        a[2 * i][2 * i + 1] = dt;
        a[2 * i + 1][2 * i + 1] = 1.0;
        b[2 * i + 1][i] = 1.0;
        c[i][2 * i] = 1.0;
    }
    let h: Vec<Vec<f64>> = (0..n)
        .map(|r| (0..axes).map(|k| -c[k][r]).collect())
        .collect();
    let eye = |k: usize| -> Vec<Vec<f64>> {
        (0..k)
            .map(|i| (0..k).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
            .collect()
    };
    let fmt = |m: &Vec<Vec<f64>>| format!("{m:?}");
    format!(
        "[system]\na = {}\nb = {}\nc = {}\nh = {}\n[cost]\nq = {}\nr = {}\n[synthesis]\nobjective = \"l1\"\nhorizon = {horizon}\n",
        fmt(&a),
        fmt(&b),
        fmt(&c),
        fmt(&h),
        fmt(&eye(n)),
        fmt(&eye(axes))
    )
}

/// Peak resident memory of this process (kB), from `/proc/self/status` (Linux).
pub fn peak_rss_kb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// A nominal synthesis of `text` as a timed case (objective and iterations as its note).
fn nominal_case(text: String) -> impl FnMut() -> Result<(f64, String), CliError> {
    move || {
        let cfg = Config::from_toml(&text, "bench")?;
        let (s, rep) = synth::run_nominal(&cfg)?;
        if !s.status.is_optimal() {
            return Err(CliError::invalid(
                "bench",
                format!("case did not solve: {}", s.status),
            ));
        }
        Ok((
            rep.objective.unwrap_or(f64::NAN),
            format!(
                "{} iterations, {} identical subsystems",
                rep.iterations, rep.identical_subsystems
            ),
        ))
    }
}

/// A robust synthesis (with its gamma search) of `text` as a timed case.
fn robust_case(text: String) -> impl FnMut() -> Result<(f64, String), CliError> {
    move || {
        let cfg = Config::from_toml(&text, "bench")?;
        let (r, rep) = robust::run(&cfg)?;
        if !r.status.is_optimal() {
            return Err(CliError::invalid(
                "bench",
                format!("case did not solve: {}", r.status),
            ));
        }
        Ok((
            rep.objective.unwrap_or(f64::NAN),
            format!(
                "gamma_min {:.8}, gamma {:.6}, {} solves",
                rep.gamma_min.unwrap_or(f64::NAN),
                rep.gamma.unwrap_or(f64::NAN),
                rep.solves
            ),
        ))
    }
}

/// The scaling sweeps: over `T`, without structure exploitation, over the state dimension.
fn scaling(
    runs: usize,
    progress: &mut dyn FnMut(&str),
    rows: &mut Vec<BenchRow>,
) -> Result<(), CliError> {
    for t in [50, 100, 200, 400, 800] {
        let text = with(
            presets::PAPER_WAYPOINT,
            &[("horizon = 200", &format!("horizon = {t}"))],
        );
        let case = format!("nominal L1, paper-waypoint, T = {t}");
        progress(&case);
        rows.push(time(case, runs, nominal_case(text))?);
    }
    let text = with(
        presets::PAPER_WAYPOINT,
        &[(
            "[synthesis]",
            "[solver]\nexploit_structure = false\n[synthesis]",
        )],
    );
    let case = "nominal L1, paper-waypoint, T = 200, without structure exploitation".to_string();
    progress(&case);
    rows.push(time(case, runs, nominal_case(text))?);
    for axes in [1, 2, 3, 4] {
        let case = format!(
            "nominal L1, {axes}-axis double integrator with distinct axes (n = {}), T = 200",
            2 * axes
        );
        progress(&case);
        rows.push(time(
            case,
            runs,
            nominal_case(distinct_axes_toml(axes, 200)),
        )?);
    }
    Ok(())
}

/// Run the benchmark suite. `runs` repetitions per case; `quick` skips the scaling sweeps;
/// `progress` is told each case's name before it runs.
///
/// # Errors
///
/// A case that does not solve to optimality, or a synthesis error.
pub fn run(
    runs: usize,
    quick: bool,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<BenchRow>, CliError> {
    let mut rows = Vec::new();
    for (obj, name) in [("l1", "L1"), ("h2", "H2")] {
        for ft in [false, true] {
            let text = with(
                presets::PAPER_WAYPOINT,
                &[
                    ("objective = \"l1\"", &format!("objective = \"{obj}\"")),
                    ("feedthrough = false", &format!("feedthrough = {ft}")),
                ],
            );
            let case = format!(
                "nominal {name}, paper-waypoint, T = 200, {}",
                if ft { "feedthrough" } else { "strictly proper" }
            );
            progress(&case);
            rows.push(time(case, runs, nominal_case(text))?);
        }
    }
    for (obj, name) in [("l1", "robust L1"), ("h2", "robust LQG")] {
        for ft in [false, true] {
            let text = with(
                presets::PAPER_WAYPOINT_ROBUST,
                &[
                    ("objective = \"l1\"", &format!("objective = \"{obj}\"")),
                    ("feedthrough = false", &format!("feedthrough = {ft}")),
                ],
            );
            let case = format!(
                "{name} with gamma search, paper-waypoint-robust, T = 200, {}",
                if ft { "feedthrough" } else { "strictly proper" }
            );
            progress(&case);
            rows.push(time(case, runs, robust_case(text))?);
        }
    }
    if !quick {
        scaling(runs, progress, &mut rows)?;
    }
    Ok(rows)
}

/// Markdown table of the rows.
pub fn markdown(rows: &[BenchRow]) -> String {
    let mut s = String::from(
        "| case | median (s) | min (s) | runs | objective | notes |\n|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {:.4} | {:.4} | {} | {:.9} | {} |\n",
            r.case, r.median_seconds, r.min_seconds, r.runs, r.objective, r.note
        ));
    }
    s
}

/// Result of [`render`] (`sightline bench render`).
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
pub fn cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = s.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn upper_median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The dashboard camera renderer's frame rate: times `frames` frames along the default scene's
/// reference loop (after 5 warm-up frames), rendering and PNG encoding separately; `objects`
/// cuts the scene to that many objects.
///
/// # Errors
///
/// Fewer than 100 frames (`--frames`), an invalid camera size, a scene error.
pub fn render(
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
    let r = upper_median(&mut t_render);
    let p = upper_median(&mut t_png);
    let t = upper_median(&mut t_total);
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
        peak_rss_mb: peak_rss_kb().map(|kb| kb as f64 / 1024.0),
    })
}
