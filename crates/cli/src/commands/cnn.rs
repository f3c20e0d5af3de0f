//! `sightline bench --cnn`: the convolutional perception map's feature rate and fit time, and
//! (`--cnn-filters K1,K2,..`) its error profile for several filter counts.

use sightline_sim::cnn::{bench_cnn, diagnose_cnn, filter_table, CnnSettings, ErrorSplit};

use crate::error::CliError;
use crate::exit;

fn settings(quick: bool, file: Option<&std::path::Path>) -> Result<CnnSettings, CliError> {
    let mut s = match file {
        None => CnnSettings::default(),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|source| CliError::Read {
                path: p.display().to_string(),
                source,
            })?;
            toml::from_str::<CnnSettings>(&text).map_err(|e| CliError::Parse {
                path: p.display().to_string(),
                message: e.to_string(),
            })?
        }
    };
    if quick {
        s.data.frames = 3_000;
        s.validation_frames = 500;
    }
    Ok(s)
}

/// Runs the bench (module docs); `quick` uses 3,000 training frames instead of 30,000.
/// `file`: a `[map.cnn]` table as its own TOML document (the defaults when omitted).
pub fn bench(
    runs: usize,
    quick: bool,
    file: Option<&std::path::Path>,
    json: bool,
) -> Result<i32, CliError> {
    let settings = settings(quick, file)?;
    eprintln!(
        "bench --cnn: rendering {} + {} dense frames at {}x{} (supersample {}), then timing",
        settings.data.frames,
        settings.validation_frames,
        settings.camera.width,
        settings.camera.height,
        settings.camera.supersample
    );
    let b = bench_cnn(&settings, runs.max(3))?;
    if json {
        println!("{}", serde_json::to_string_pretty(&b).expect("json"));
    } else {
        println!(
            "features: {:.0} images/s ({}x{}, K = {}, pooling {}x{}, {} features, {} threads)",
            b.features_images_per_second,
            b.image.0,
            b.image.1,
            b.filters,
            b.pooling[0],
            b.pooling[1],
            b.feature_len,
            b.threads
        );
        if let Some(c) = b.features_images_per_cpu_second {
            println!(
                "features per CPU-second: {c:.0} images (one core; {} cores: {:.0} images/s on an idle machine)",
                b.threads,
                c * b.threads as f64
            );
        }
        println!(
            "fit on {} frames: {:.2} s (dictionary {:.2} s, features {:.2} s, ridge {:.2} s); \
             validation position RMS {:.4} state units ({:.2} m), heading RMS {:.2} deg",
            b.training_frames,
            b.fit_seconds,
            b.fit_times.dictionary,
            b.fit_times.features,
            b.fit_times.readout,
            b.validation.position_rms,
            b.validation.position_rms * 40.0,
            b.validation.heading_rms_degrees
        );
        println!(
            "render: {:.0} frames/s; load average {}",
            b.render_frames_per_second,
            b.load_average.as_deref().unwrap_or("unknown")
        );
    }
    Ok(exit::OK)
}

/// Parses `8,16,32` (each 1..=512).
pub fn parse_filters(list: &str) -> Result<Vec<usize>, CliError> {
    let ks: Vec<usize> = list
        .split(',')
        .map(|t| t.trim().parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|e| {
            CliError::Usage(format!(
                "--cnn-filters {list:?}: {e}; give a comma-separated list such as 8,16,32,64"
            ))
        })?;
    if ks.is_empty() || ks.iter().any(|&k| !(1..=512).contains(&k)) {
        return Err(CliError::Usage(format!(
            "--cnn-filters {list:?}: every filter count must be in 1..=512"
        )));
    }
    Ok(ks)
}

/// `bench --cnn --cnn-filters K1,..`: the error profile against the distance to the training
/// data for each `K` (one set of dense frames; 2,000 test frames uniform within 6 m of the loop).
pub fn filters(
    list: &str,
    quick: bool,
    file: Option<&std::path::Path>,
    json: bool,
) -> Result<i32, CliError> {
    let ks = parse_filters(list)?;
    let settings = settings(quick, file)?;
    let band = 6.0 / 40.0;
    let bin = 0.02;
    let rows = filter_table(&settings, &ks, 2000, band, bin)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&rows).expect("json"));
        return Ok(exit::OK);
    }
    println!(
        "{} training frames, {}x{}; test error ||p_hat - p||_inf in metres (median / max) by \
         distance to the nearest training position",
        settings.data.frames, settings.camera.width, settings.camera.height
    );
    let mut head = "| K | features | validation RMS m | heading RMS deg | fit s |".to_string();
    let mut rule = "|---|---|---|---|---|".to_string();
    if let Some(r) = rows.first() {
        for (edge, n, _, _) in &r.profile {
            head.push_str(&format!(" d <= {:.1} m ({n}) |", edge * 40.0));
            rule.push_str("---|");
        }
    }
    println!("{head}\n{rule}");
    for r in &rows {
        let mut line = format!(
            "| {} | {} | {:.3} | {:.2} | {:.1} |",
            r.filters,
            r.feature_len,
            r.validation.position_rms * 40.0,
            r.validation.heading_rms_degrees,
            r.fit_seconds
        );
        for (_, n, med, max) in &r.profile {
            if *n == 0 {
                line.push_str(" - |");
            } else {
                line.push_str(&format!(" {:.2} / {:.2} |", med * 40.0, max * 40.0));
            }
        }
        println!("{line}");
    }
    Ok(exit::OK)
}

/// Parses the extra sector counts of `--cnn-diagnose` (`""` = none; each 2..=4096).
pub fn parse_sector_counts(list: &str) -> Result<Vec<usize>, CliError> {
    let counts: Vec<usize> = if list.trim().is_empty() {
        Vec::new()
    } else {
        list.split(',')
            .map(|t| t.trim().parse::<usize>())
            .collect::<Result<_, _>>()
            .map_err(|e| {
                CliError::Usage(format!(
                    "--cnn-diagnose {list:?}: {e}; give a comma-separated list of sector counts \
                     such as 8,32"
                ))
            })?
    };
    if counts.iter().any(|&c| !(2..=4096).contains(&c)) {
        return Err(CliError::Usage(format!(
            "--cnn-diagnose {list:?}: every sector count must be in 2..=4096"
        )));
    }
    Ok(counts)
}

/// `bench --cnn --cnn-diagnose [S1,S2,..]`: the diagnosis of the map's error
/// ([`sightline_sim::cnn::diagnose_cnn`]; extra sector counts from the list, may be empty).
pub fn diagnose(
    list: &str,
    quick: bool,
    file: Option<&std::path::Path>,
    json: bool,
) -> Result<i32, CliError> {
    let counts = parse_sector_counts(list)?;
    let settings = settings(quick, file)?;
    let d = diagnose_cnn(&settings, &counts, 1000)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&d).expect("json"));
        return Ok(exit::OK);
    }
    println!(
        "K = {}, pooling {}x{} ({} features); errors in metres (along / across the loop: RMS; \
         ||.||_inf: median / q90 / max), heading RMS in degrees",
        d.filters, d.pooling[0], d.pooling[1], d.feature_len
    );
    println!("| readout | frames | set | along RMS | cross RMS | along med | cross med | inf med / q90 / max | heading | by arc (inf median) |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let line = |r: &str, n: usize, set: &str, e: &ErrorSplit| {
        println!(
            "| {r} | {n} | {set} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} / {:.2} / {:.2} | {:.2} | {} |",
            e.along_rms_m,
            e.cross_rms_m,
            e.along_median_m,
            e.cross_median_m,
            e.inf_m[0],
            e.inf_m[1],
            e.inf_m[2],
            e.heading_rms_degrees,
            e.inf_median_by_arc_m
                .iter()
                .map(|v| format!("{v:.2}"))
                .collect::<Vec<_>>()
                .join(" ")
        )
    };
    for r in &d.rows {
        let name = format!("{} (fit {:.1} s)", r.readout, r.fit_seconds);
        line(&name, r.training_frames, "train", &r.training);
        line(&name, r.training_frames, "valid", &r.validation);
        line(&name, r.training_frames, "hold-out", &r.holdout);
    }
    for (name, h) in &d.heading_check {
        println!(
            "slope check ({name}): r = {}, lattice {} points around {} centres: S_hat {:.1} with \
             the nearest centre's heading, {:.1} with the tangent heading (largest heading \
             difference {:.3} deg; median ratio {:.2} / {:.2}); worst (distance, |de|): {:?}",
            h.radius,
            h.lattice_points,
            h.centres,
            h.slope_nearest_heading,
            h.slope_tangent_heading,
            h.max_heading_difference_degrees,
            h.median_ratio[0],
            h.median_ratio[1],
            h.worst
        );
    }
    println!(
        "load average {}",
        d.load_average.as_deref().unwrap_or("unknown")
    );
    Ok(exit::OK)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sector_count_lists_parse_or_are_usage_errors() {
        assert_eq!(parse_sector_counts("").unwrap(), Vec::<usize>::new());
        assert_eq!(parse_sector_counts("16, 64").unwrap(), vec![16, 64]);
        for bad in ["1", "8,x", "5000"] {
            let e = parse_sector_counts(bad).unwrap_err();
            assert!(matches!(e, CliError::Usage(_)), "{bad}");
            assert!(e.to_string().contains("--cnn-diagnose"), "{e}");
        }
    }
}
