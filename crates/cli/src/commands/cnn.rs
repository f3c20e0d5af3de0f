//! `sightline bench --cnn`: the convolutional perception map's feature rate and fit time.

use sightline_sim::cnn::{bench_cnn, CnnMapSettings};

use crate::error::CliError;
use crate::exit;

/// Runs the bench (module docs); `quick` uses 3,000 training frames instead of 30,000.
pub fn bench(runs: usize, quick: bool, json: bool) -> Result<i32, CliError> {
    let mut settings = CnnMapSettings::default();
    if quick {
        settings.data.frames = 3_000;
        settings.validation_frames = 500;
    }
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
        println!(
            "fit on {} frames: {:.2} s (dictionary {:.2} s, features {:.2} s, ridge {:.2} s); validation position RMS {:.4}",
            b.training_frames,
            b.fit_seconds,
            b.fit_times.dictionary,
            b.fit_times.features,
            b.fit_times.readout,
            b.validation_position_rms
        );
        println!(
            "render: {:.0} frames/s; load average {}",
            b.render_frames_per_second,
            b.load_average.as_deref().unwrap_or("unknown")
        );
    }
    Ok(exit::OK)
}
