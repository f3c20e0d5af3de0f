//! `sightline bench`: timings of the syntheses (medians of repeated runs), written as Markdown.

use crate::commands::{robust, synth};
use crate::config::Config;
use crate::{presets, CliError};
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

/// Run the benchmark suite. `runs` repetitions per case; `quick` skips the scaling sweeps.
pub fn run(
    runs: usize,
    quick: bool,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<BenchRow>, CliError> {
    let mut rows = Vec::new();
    let nominal = |text: String| {
        move || -> Result<(f64, String), CliError> {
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
    };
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
            rows.push(time(case, runs, nominal(text))?);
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
            let f = move || -> Result<(f64, String), CliError> {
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
            };
            rows.push(time(case, runs, f)?);
        }
    }
    if !quick {
        for t in [50, 100, 200, 400, 800] {
            let text = with(
                presets::PAPER_WAYPOINT,
                &[("horizon = 200", &format!("horizon = {t}"))],
            );
            let case = format!("nominal L1, paper-waypoint, T = {t}");
            progress(&case);
            rows.push(time(case, runs, nominal(text))?);
        }
        let text = with(
            presets::PAPER_WAYPOINT,
            &[(
                "[synthesis]",
                "[solver]\nexploit_structure = false\n[synthesis]",
            )],
        );
        let case =
            "nominal L1, paper-waypoint, T = 200, without structure exploitation".to_string();
        progress(&case);
        rows.push(time(case, runs, nominal(text))?);
        for axes in [1, 2, 3, 4] {
            let case = format!(
                "nominal L1, {axes}-axis double integrator with distinct axes (n = {}), T = 200",
                2 * axes
            );
            progress(&case);
            rows.push(time(case, runs, nominal(distinct_axes_toml(axes, 200)))?);
        }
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

/// The resolution of the visual-odometry rollouts of `reproduce dashboard --map vo` (the
/// authors' follow-up used 400 x 300; the paper's camera is 800 x 600).
pub const VO_EXPERIMENT_RESOLUTION: (u32, u32) = (
    sightline_sim::dashboard::vo::VO_WIDTH,
    sightline_sim::dashboard::vo::VO_HEIGHT,
);

/// `sightline bench --vo`: database build and one-thread localisation timings.
pub fn run_vo(queries: usize, json: bool) -> Result<i32, CliError> {
    if queries == 0 {
        return Err(CliError::Usage("--vo-queries must be at least 1".into()));
    }
    let settings = sightline_sim::vo::VoBenchSettings {
        queries,
        ..Default::default()
    };
    let r = sightline_sim::vo::bench_vo(&settings, VO_EXPERIMENT_RESOLUTION)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&r).expect("json"));
        return Ok(crate::exit::OK);
    }
    println!("| resolution | query ms (wall / CPU) | ORB ms (wall / CPU) | database render s | database build s | threads | failures | median error m |");
    println!("|---|---|---|---|---|---|---|---|");
    for row in &r.rows {
        println!(
            "| {} x {} | {:.1} / {:.1} | {:.1} / {:.1} | {:.1} | {:.1} | {} | {} of {} | {} |",
            row.width,
            row.height,
            row.query_ms_median,
            row.query_cpu_ms_median,
            row.features_ms_median,
            row.features_cpu_ms_median,
            row.database_render_s,
            row.database_build_s,
            row.database_threads,
            row.failures,
            row.queries,
            row.median_error_m.map_or("-".into(), |e| format!("{e:.4}"))
        );
    }
    println!(
        "\nexperiment resolution {} x {}: query_ms_median {:.1}, features_ms_median {:.1}; load average {}",
        r.experiment_resolution.0,
        r.experiment_resolution.1,
        r.query_ms_median,
        r.features_ms_median,
        r.loadavg.as_deref().unwrap_or("unknown")
    );
    Ok(crate::exit::OK)
}

/// `sightline bench closed-loop`: the closed-loop step of the synthetic camera loop, `runs`
/// times (the median run printed).
pub fn closed_loop(runs: usize, json: bool) -> Result<i32, CliError> {
    let mut results = Vec::with_capacity(runs);
    for _ in 0..runs {
        results.push(sightline_sim::bench_closed_loop(
            &sightline_sim::BenchSettings::default(),
        )?);
    }
    results.sort_by(|a, b| a.steps_per_second.total_cmp(&b.steps_per_second));
    let median = &results[results.len() / 2];
    if json {
        println!("{}", serde_json::to_string_pretty(&results).expect("json"));
    } else {
        println!(
            "closed-loop step (64x64 render + linear map + FIR controller, T = 200): median {:.0} steps/s over {} runs on {} threads ({} steps per run)",
            median.steps_per_second,
            runs,
            median.threads,
            median.steps
        );
        println!(
            "  one thread, per stage: perception {:.0}/s, separable predict {:.0}/s, FIR controller {:.0}/s",
            median.perception_per_second, median.predict_separable_per_second, median.fast_fir_per_second
        );
    }
    Ok(crate::exit::OK)
}

/// `sightline bench audit`: synthesise the paper-waypoint-robust robust L1 controller, save it,
/// and time the whole `audit` command path (read, validate, search) `runs` times.
pub fn audit(runs: usize, json: bool) -> Result<i32, CliError> {
    let cfg = Config::from_toml(
        presets::preset("paper-waypoint-robust")?,
        "preset paper-waypoint-robust",
    )?;
    let (r, rep) = robust::run(&cfg)?;
    let resp = r
        .response
        .as_ref()
        .ok_or_else(|| CliError::Usage("the robust synthesis did not end optimal".into()))?;
    let dir = std::env::temp_dir().join(format!("sightline-bench-audit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|source| CliError::Write {
        path: dir.display().to_string(),
        source,
    })?;
    let path = dir.join("robust_l1.json");
    let value = serde_json::to_value(&rep).expect("report serialises");
    synth::save_controller(&path, &cfg.system, resp, value)?;
    let spec = sightline_front::spec::certificate_spec(
        None,
        &sightline_front::spec::ModelArgs {
            slope: Some(0.25),
            r0: Some(0.05),
            radius: Some(1.0),
            delta_ref: Some(0.01),
            r_ref: Some(0.05),
            tracking_states: None,
        },
        None,
    )?;
    let settings = sightline_robust::AuditSettings::default();
    let mut times = Vec::with_capacity(runs);
    let mut last = None;
    for _ in 0..runs {
        let t0 = std::time::Instant::now();
        let a = crate::commands::audit::run(&path, Some(spec.clone()), &settings)?;
        times.push(t0.elapsed().as_secs_f64());
        last = Some(a);
    }
    let _ = std::fs::remove_dir_all(&dir);
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    let a = last.expect("runs >= 1");
    if json {
        println!(
            "{}",
            serde_json::json!({"case": "audit paper-waypoint-robust robust L1 (T = 200)", "runs": runs,
                "median_seconds": median, "min_seconds": times[0], "worst_found": a.worst_found,
                "bound": a.bound, "violation": a.violation})
        );
    } else {
        println!(
            "audit of the paper-waypoint-robust robust L1 controller (T = 200, {} steps, read + validate + 3 methods): median {median:.3} s over {runs} runs (min {:.3} s); worst_found / bound = {:.4}",
            a.steps,
            times[0],
            a.worst_found / a.bound.unwrap_or(f64::NAN)
        );
    }
    Ok(crate::exit::of_verdict(crate::commands::audit::verdict(&a)))
}
