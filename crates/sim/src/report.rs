//! Stage 5: figures, tables and CSV files (Figure 3 of the paper, for the synthetic example).

use std::path::PathBuf;

use sightline_report::{
    band_plot, scatter_plot, write_csv, BandSeries, Cell, LineSeries, OutputDir, ScatterSeries,
    Table,
};

use crate::controllers::ControllerKind;
use crate::error::SimError;
use crate::error_model::ErrorModelStage;
use crate::rollout::RolloutTrace;
use crate::summary::ControllerSummary;

/// Figure 3 (top): perception error against distance to the nearest training point, with the
/// binned maximum and the Lemma 3.1 bound `R0 + S d` on `[0, r]`. Writes
/// `error_profile.{png,svg}`, `error_profile_points.csv` and `error_profile_bins.csv`.
///
/// `units` names the unit of positions on the axes (`"world units"` for the synthetic camera,
/// `"state units, 1 = 40 m"` for the dashboard world).
pub fn write_error_profile(
    out: &OutputDir,
    em: &ErrorModelStage,
    units: &str,
) -> Result<Vec<PathBuf>, SimError> {
    let dist_label = format!("distance to nearest training point ||x - x_d||_inf ({units})");
    let err_label = format!("perception error ||p(z) - Cx||_inf ({units})");
    let mut files = Vec::new();
    let split = |pts: &[sightline_robust::ProfilePoint]| {
        (
            pts.iter()
                .map(|p| p.distance_to_nearest)
                .collect::<Vec<_>>(),
            pts.iter().map(|p| p.error_norm).collect::<Vec<_>>(),
        )
    };
    let (hd, he) = split(&em.holdout_profile);
    let (td, te) = split(&em.test_profile);
    let mut scatter = vec![ScatterSeries {
        label: "hold-out trajectories".into(),
        x: hd.clone(),
        y: he.clone(),
    }];
    if !td.is_empty() {
        scatter.push(ScatterSeries {
            label: "uniform test points".into(),
            x: td.clone(),
            y: te.clone(),
        });
    }
    let bins: Vec<_> = em.bins.iter().filter(|b| b.max_error.is_some()).collect();
    let bin_x: Vec<f64> = bins.iter().map(|b| 0.5 * (b.lo + b.hi)).collect();
    let bin_y: Vec<f64> = bins.iter().map(|b| b.max_error.unwrap_or(0.0)).collect();
    let m = em.model;
    let mut lines = Vec::new();
    if !bin_x.is_empty() {
        lines.push(LineSeries::new("binned max", bin_x.clone(), bin_y.clone()).with_markers());
    }
    lines.push(
        LineSeries::new(
            "Lemma 3.1 bound R0 + S d, d <= r".to_string(),
            vec![0.0, m.radius],
            vec![m.r0, m.r0 + m.slope * m.radius],
        )
        .dashed(),
    );
    let title = format!(
        "Perception error profile (R0 = {:.1e}, S = {:.3}, r = {:.2})",
        m.r0, m.slope, m.radius
    );
    let f = scatter_plot(
        out.join("error_profile"),
        &title,
        &dist_label,
        &err_label,
        &scatter,
        &lines,
    )?;
    files.extend(f.paths());
    // Points: source 0 = hold-out, 1 = uniform test point.
    let src: Vec<f64> = std::iter::repeat_n(0.0, hd.len())
        .chain(std::iter::repeat_n(1.0, td.len()))
        .collect();
    let all = em.holdout_profile.iter().chain(em.test_profile.iter());
    let dist: Vec<f64> = all.clone().map(|p| p.distance_to_nearest).collect();
    let err: Vec<f64> = all.clone().map(|p| p.error_norm).collect();
    let bound: Vec<f64> = all.map(|p| p.bound.unwrap_or(f64::NAN)).collect();
    let p = out.join("error_profile_points.csv");
    write_csv(
        &p,
        &[
            "source_holdout0_uniform1",
            "distance",
            "error_inf",
            "lemma31_bound_or_nan",
        ],
        &[&src, &dist, &err, &bound],
    )?;
    files.push(p);
    let lo: Vec<f64> = em.bins.iter().map(|b| b.lo).collect();
    let hi: Vec<f64> = em.bins.iter().map(|b| b.hi).collect();
    let cnt: Vec<f64> = em.bins.iter().map(|b| b.count as f64).collect();
    let mx: Vec<f64> = em
        .bins
        .iter()
        .map(|b| b.max_error.unwrap_or(f64::NAN))
        .collect();
    let md: Vec<f64> = em
        .bins
        .iter()
        .map(|b| b.median_error.unwrap_or(f64::NAN))
        .collect();
    let p = out.join("error_profile_bins.csv");
    write_csv(
        &p,
        &[
            "lo",
            "hi",
            "count",
            "max_error_or_nan",
            "median_error_or_nan",
        ],
        &[&lo, &hi, &cnt, &mx, &md],
    )?;
    files.push(p);
    Ok(files)
}

/// Figure 3 (bottom): median tracking error (in the rollouts' `norm`) with quartile bands over
/// time. Writes
/// `tracking_error.{png,svg}`, `tracking_error.csv` (per step and controller: median and
/// quartiles) and `rollouts_<controller>.csv` (per rollout worst values and flags).
pub fn write_tracking(
    out: &OutputDir,
    dt: f64,
    runs: &[(ControllerKind, Vec<RolloutTrace>)],
    units: &str,
    norm: crate::config::TrackingNorm,
) -> Result<Vec<PathBuf>, SimError> {
    let track_label = format!(
        "tracking error ||C xi_k - r_k||_{} ({units})",
        norm_subscript(norm)
    );
    let mut files = Vec::new();
    let mut bands = Vec::new();
    for (kind, traces) in runs {
        if traces.is_empty() {
            continue;
        }
        let steps = traces[0].tracking.len();
        let x: Vec<f64> = (0..steps).map(|k| k as f64 * dt).collect();
        let samples: Vec<Vec<f64>> = traces.iter().map(|t| t.tracking.clone()).collect();
        bands.push(BandSeries::from_samples(kind.label(), x, &samples)?);
    }
    if !bands.is_empty() {
        let positive = bands.iter().all(|b| {
            b.lower
                .iter()
                .chain(&b.median)
                .chain(&b.upper)
                .all(|&v| v > 0.0)
        });
        let f = band_plot(
            out.join("tracking_error"),
            "Tracking from pixels: median and quartiles over rollouts",
            "time (s)",
            &track_label,
            &bands,
            None,
            positive,
        )?;
        files.extend(f.paths());
        let mut header: Vec<String> = vec!["time_s".into()];
        let mut cols: Vec<Vec<f64>> = vec![bands[0].x.clone()];
        for b in &bands {
            let key = b.label.replace(' ', "_");
            for (suffix, v) in [("q25", &b.lower), ("median", &b.median), ("q75", &b.upper)] {
                header.push(format!("{key}_{suffix}"));
                cols.push(v.clone());
            }
        }
        let h: Vec<&str> = header.iter().map(String::as_str).collect();
        let c: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
        let p = out.join("tracking_error.csv");
        write_csv(&p, &h, &c)?;
        files.push(p);
    }
    for (kind, traces) in runs {
        if traces.is_empty() {
            continue;
        }
        let col = |f: &dyn Fn(&RolloutTrace) -> f64| traces.iter().map(f).collect::<Vec<f64>>();
        let idx = col(&|t| t.index as f64);
        let wt = col(&|t| t.worst_tracking());
        let wp = col(&|t| t.worst_perception());
        let wd = col(&|t| t.worst_distance());
        let ls = col(&|t| {
            if t.in_safe_set.is_empty() {
                f64::NAN
            } else if t.left_safe_set() {
                1.0
            } else {
                0.0
            }
        });
        let lv = col(&|t| t.left_view_at.map_or(f64::NAN, |k| k as f64));
        let st = col(&|t| t.stopped_at.map_or(f64::NAN, |k| k as f64));
        let p = out.join(format!("rollouts_{}.csv", kind.key()));
        write_csv(
            &p,
            &[
                "rollout",
                "worst_tracking",
                "worst_perception_error",
                "worst_distance",
                "left_safe_set_or_nan",
                "left_view_step_or_nan",
                "stopped_step_or_nan",
            ],
            &[&idx, &wt, &wp, &wd, &ls, &lv, &st],
        )?;
        files.push(p);
    }
    Ok(files)
}

/// The subscript of a tracking norm on axis labels: `inf` or `2`.
pub fn norm_subscript(norm: crate::config::TrackingNorm) -> &'static str {
    match norm {
        crate::config::TrackingNorm::Inf => "inf",
        crate::config::TrackingNorm::Euclidean => "2",
    }
}

fn opt(v: Option<f64>) -> Cell {
    match v {
        Some(x) => Cell::Float(x),
        None => Cell::Text("n/a".into()),
    }
}

/// The summary table (Markdown and JSON): `summary.md`, `summary.json`. The column names are
/// the same for every experiment (scripts key on them): "world units" are the state's position
/// units (for the dashboard world, 1 state unit = `plant.metres_per_unit` metres).
pub fn write_summary_table(
    out: &OutputDir,
    rows: &[ControllerSummary],
) -> Result<Vec<PathBuf>, SimError> {
    let mut t = Table::new([
        "controller",
        "certified gamma",
        "rollouts",
        "worst tracking median (world units)",
        "worst tracking q25",
        "worst tracking q75",
        "share leaving X_gamma",
        "gamma checked (source)",
        "max perception error (world units)",
        "share left view",
        "certificate violations",
        "synthesis time (s)",
    ])
    .with_markdown_digits(4);
    for r in rows {
        let source = match r.gamma_source {
            crate::summary::GammaSource::OwnCertificate => "own",
            crate::summary::GammaSource::RobustL1Certificate => "robust L1",
            crate::summary::GammaSource::None => "n/a",
        };
        t.push_row(vec![
            Cell::Text(r.label.clone()),
            opt(r.certified_gamma),
            Cell::from(r.rollouts),
            opt(r.worst_tracking_median),
            opt(r.worst_tracking_q25),
            opt(r.worst_tracking_q75),
            opt(r.safe_set_exit_share),
            Cell::Text(match r.checked_gamma {
                Some(g) => format!("{g:.4} ({source})"),
                None => "n/a".into(),
            }),
            opt(r.max_perception_error),
            opt(r.left_view_share),
            match (&r.certificate_check, &r.map_failures) {
                (Some(c), _) => Cell::from(c.violations()),
                (None, Some(m)) if !m.holds => Cell::Text(format!(
                    "n/a (not certified: map failure {:.4} from the data, within B = {:.4})",
                    m.first_failure_distance.unwrap_or(0.0),
                    m.radius_bound
                )),
                (None, _) => Cell::Text("n/a (not certified)".into()),
            },
            Cell::Float(r.synthesis_seconds),
        ])?;
    }
    let (md, js) = t.write_both(out.join("summary"))?;
    Ok(vec![md, js])
}
