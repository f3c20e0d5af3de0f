//! `sightline bench`: the synthesis suite ([`sightline_front::bench`]) and the timings of the
//! visual odometry, the closed loop and `audit`, printed as Markdown or JSON.

use crate::commands::{robust, synth};
use crate::config::Config;
use crate::{presets, CliError};
pub use sightline_front::bench::{markdown, peak_rss_kb, run, BenchRow};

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
