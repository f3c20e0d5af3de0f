//! `sightline bench --regimes`: the figures of issue 11, each from a cold start in this process:
//! `reproduce synthetic` of the committed authors-v1 preset (target: under 30 s) and the committed
//! 8 x 8 sweep `examples/sweeps/blob-speed.toml`, 50 rollouts per controller and cell (target:
//! under 10 minutes). Outputs go to a temporary directory that is removed afterwards.

use std::path::Path;
use std::time::Instant;

use sightline_sim::sweep::{run_sweep, SweepFile, SweepPlan};
use sightline_sim::{reproduce_synthetic, RunOptions, SyntheticConfig};

use crate::CliError;

const AUTHORS: &str = include_str!("../../../../examples/reproduce/authors-v1.toml");
const SWEEP: &str = include_str!("../../../../examples/sweeps/blob-speed.toml");

/// One timed case.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RegimesRow {
    /// What was run.
    pub case: String,
    /// Wall time (seconds).
    pub wall_seconds: f64,
    /// User + system CPU time of the process during the case (seconds, all threads).
    pub cpu_seconds: Option<f64>,
    /// The target (seconds).
    pub target_seconds: f64,
    /// One-minute load average before and after (`/proc/loadavg`; the machine may be shared).
    pub load_average_1min: [Option<f64>; 2],
    /// What the run found (a check that it did the work).
    pub note: String,
}

fn load_1min() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

fn timed<F: FnOnce() -> Result<String, CliError>>(
    case: &str,
    target_seconds: f64,
    f: F,
) -> Result<RegimesRow, CliError> {
    sightline_sim::fixed_bound::clear_store();
    let l0 = load_1min();
    let c0 = crate::commands::render_bench::cpu_seconds();
    let t0 = Instant::now();
    let note = f()?;
    let wall_seconds = t0.elapsed().as_secs_f64();
    let cpu_seconds = match (c0, crate::commands::render_bench::cpu_seconds()) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    Ok(RegimesRow {
        case: case.into(),
        wall_seconds,
        cpu_seconds,
        target_seconds,
        load_average_1min: [l0, load_1min()],
        note,
    })
}

fn run_in(dir: &Path) -> Result<Vec<RegimesRow>, CliError> {
    let parse = |what: &str, e: String| CliError::Parse {
        path: what.into(),
        message: e,
    };
    let authors = SyntheticConfig::from_toml_str(AUTHORS)?;
    let file: SweepFile = toml::from_str(SWEEP)
        .map_err(|e| parse("examples/sweeps/blob-speed.toml", e.to_string()))?;
    // The sweep's base is authors-v1.toml (relative to the sweep file): the same preset.
    let plan = SweepPlan::from_parts(file, authors.clone())?;
    let a = timed(
        "reproduce synthetic --config examples/reproduce/authors-v1.toml",
        30.0,
        || {
            let s = reproduce_synthetic(&authors, &dir.join("authors-v1"), &RunOptions::default())?;
            let left: Vec<String> = s
                .controllers
                .iter()
                .map(|c| {
                    let share = c
                        .left_view_share
                        .map_or("-".to_string(), |v| format!("{:.0} %", 100.0 * v));
                    format!("{} left the view in {share}", c.kind.key())
                })
                .collect();
            Ok(left.join(", "))
        },
    )?;
    let b = timed(
        "sweep --config examples/sweeps/blob-speed.toml (8 x 8 cells)",
        600.0,
        || {
            let o = run_sweep(&plan, None, &dir.join("sweep"), false, Vec::new())?;
            let feasible = o.rows.iter().filter(|r| r.robust_feasible).count() / 4;
            Ok(format!(
                "{} cells, {} rows of cells.csv, robust program feasible in {feasible} cells",
                o.cells,
                o.rows.len()
            ))
        },
    )?;
    Ok(vec![a, b])
}

/// Runs both cases and prints them (Markdown, or JSON with `json`).
pub fn bench(json: bool) -> Result<i32, CliError> {
    let dir = std::env::temp_dir().join(format!("sightline-bench-regimes-{}", std::process::id()));
    let rows = run_in(&dir);
    let _ = std::fs::remove_dir_all(&dir);
    let rows = rows?;
    if json {
        println!("{}", serde_json::to_string_pretty(&rows).expect("json"));
    } else {
        println!("| case | wall s | CPU s | target s | load (1 min) before / after | found |");
        println!("|---|---|---|---|---|---|");
        let f = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.1}"));
        for r in &rows {
            println!(
                "| {} | {:.1} | {} | {:.0} | {} / {} | {} |",
                r.case,
                r.wall_seconds,
                f(r.cpu_seconds),
                r.target_seconds,
                f(r.load_average_1min[0]),
                f(r.load_average_1min[1]),
                r.note
            );
        }
    }
    Ok(crate::exit::OK)
}
