//! Writes one figure of each kind, a table, a CSV file and a manifest from synthetic data.
//!
//! `cargo run -p sightline-report --example figures -- [OUT_DIR] [--force]`
//! (default `target/report-example`). The data are made up (seeded); they only resemble the
//! shapes of Figure 3 of the paper.

use std::time::{Instant, SystemTime};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sightline_report::{
    band_plot, line_plot, scatter_plot, write_csv, BandSeries, Cell, LineSeries, Manifest,
    OutputDir, ReportError, RunInfo, ScatterSeries, Table,
};

fn main() -> Result<(), ReportError> {
    let args: Vec<String> = std::env::args().collect();
    let force = args.iter().any(|a| a == "--force");
    let dir = args
        .iter()
        .skip(1)
        .find(|a| !a.starts_with("--"))
        .cloned()
        .unwrap_or_else(|| "target/report-example".into());
    let started = SystemTime::now();
    let clock = Instant::now();
    let out = OutputDir::create(&dir, force)?;
    let seed = 7u64;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut files = Vec::new();

    // Top: perception error against distance to the nearest training point.
    let (r0, slope) = (0.04, 0.9);
    let n = 1500;
    let mut d = Vec::with_capacity(n);
    let mut e = Vec::with_capacity(n);
    for _ in 0..n {
        let di: f64 = 0.6 * rng.random::<f64>().powf(1.6);
        let ei = (r0 + slope * di) * rng.random::<f64>().powf(2.0);
        d.push(di);
        e.push(ei);
    }
    let bins = 12;
    let width = 0.6 / bins as f64;
    let mut bx = Vec::new();
    let mut by = Vec::new();
    for b in 0..bins {
        let lo = b as f64 * width;
        let m = d
            .iter()
            .zip(&e)
            .filter(|(&di, _)| di >= lo && di < lo + width)
            .map(|(_, &ei)| ei)
            .fold(f64::NEG_INFINITY, f64::max);
        if m.is_finite() {
            bx.push(lo + width); // the bin's maximum is bounded by the bound at its right edge
            by.push(m);
        }
    }
    let scatter = [ScatterSeries {
        label: "test points".into(),
        x: d.clone(),
        y: e.clone(),
    }];
    let lines = [
        LineSeries::new("max per bin (at bin edge)", bx, by).with_markers(),
        LineSeries::new(
            "bound R0 + S·d (Lemma 3.1)",
            vec![0.0, 0.6],
            vec![r0, r0 + slope * 0.6],
        )
        .dashed(),
    ];
    files.extend(
        scatter_plot(
            out.join("fig3_top_error_vs_distance"),
            "Perception error grows with distance to the training data",
            "distance to nearest training point ‖x − x_d‖∞ (m)",
            "perception error ‖p(z) − Cx‖∞ (m)",
            &scatter,
            &lines,
        )?
        .paths(),
    );

    // Bottom: median tracking error of 200 rollouts with quartile bands.
    let steps = 120;
    let t: Vec<f64> = (0..steps).map(|k| k as f64).collect();
    let controllers = [
        ("robust L1", 0.25, 0.0),
        ("robust LQG", 0.32, 0.0),
        ("nominal L1", 0.35, 0.010),
        ("nominal LQG", 0.45, 0.016),
    ];
    let mut bands = Vec::new();
    for (label, scale, growth) in controllers {
        let runs: Vec<Vec<f64>> = (0..200)
            .map(|_| {
                let mut z = 0.0f64;
                t.iter()
                    .map(|&k| {
                        z = 0.9 * z + 0.3 * (rng.random::<f64>() - 0.5);
                        scale * (0.2 + z.abs()) * (1.0 + growth * k)
                    })
                    .collect()
            })
            .collect();
        bands.push(BandSeries::from_samples(label, t.clone(), &runs)?);
    }
    files.extend(
        band_plot(
            out.join("fig3_bottom_tracking_error"),
            "Tracking error of 200 rollouts per controller",
            "time step k",
            "tracking error ‖x_k − x_ref,k‖∞ (m)",
            &bands,
            Some((0.5, "certified bound (robust L1)".into())),
            false,
        )?
        .paths(),
    );
    files.extend(
        band_plot(
            out.join("fig3_bottom_tracking_error_log"),
            "Tracking error of 200 rollouts per controller (log scale)",
            "time step k",
            "tracking error ‖x_k − x_ref,k‖∞ (m)",
            &bands,
            Some((0.5, "certified bound (robust L1)".into())),
            true,
        )?
        .paths(),
    );

    // A 1-D search: objective against gamma.
    let gammas: Vec<f64> = (1..=18).map(|i| 0.05 * i as f64).collect();
    let objective = |g: f64, c: f64| c / (g * (1.0 - g * 0.9));
    let search = [
        LineSeries::new(
            "robust L1",
            gammas.clone(),
            gammas.iter().map(|&g| objective(g, 1.0)).collect(),
        )
        .with_markers(),
        LineSeries::new(
            "robust H2",
            gammas.clone(),
            gammas.iter().map(|&g| objective(g, 0.7)).collect(),
        )
        .with_markers(),
    ];
    files.extend(
        line_plot(
            out.join("gamma_search"),
            "Robust objective along the search over gamma",
            "gamma (dimensionless)",
            "objective (m)",
            &search,
            true,
        )?
        .paths(),
    );

    // Table and CSV.
    let mut table = Table::new([
        "controller",
        "median error at T (m)",
        "max upper quartile (m)",
    ])
    .with_markdown_digits(3);
    for b in &bands {
        let last = *b.median.last().unwrap_or(&f64::NAN);
        let maxq = b.upper.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        table.push_row(vec![Cell::from(b.label.as_str()), last.into(), maxq.into()])?;
    }
    let (md, json) = table.write_both(out.join("summary"))?;
    files.push(md);
    files.push(json);
    let csv = out.join("fig3_top_points.csv");
    write_csv(&csv, &["distance_m", "error_m"], &[&d, &e])?;
    files.push(csv);

    let manifest = Manifest::build(
        &out,
        RunInfo {
            tool: "sightline-report example".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            command_line: args.clone(),
            config: serde_json::json!({ "r0": r0, "slope": slope, "points": n, "rollouts": 200 }),
            seeds: serde_json::json!({ "synthetic_data": seed }),
        },
        started,
        clock.elapsed(),
        &files,
    )?;
    manifest.write(&out)?;
    Ok(())
}
