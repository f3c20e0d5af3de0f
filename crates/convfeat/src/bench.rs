//! Throughput of the features and cost of a fit, on any stack of images.
//!
//! [`bench_features`] fits an extractor on the given images, then times the features of every
//! image, repeatedly (one image per rayon task, all cores), and reports the median rate;
//! [`bench_fit`] times a whole [`fit_conv_map`] (patches, whitening, k-means, features of the
//! training and validation images, ridge with the `lambda` search).

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::error::{check_positive_size, ConvFeatError};
use crate::features::FeatureExtractor;
use crate::map::{fit_conv_map, ConvMapSettings, FitTimes};
use crate::patches::{ImageStack, Pixel};

/// Feature throughput.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureRate {
    /// Images per timed repetition.
    pub images: usize,
    /// Repetitions.
    pub repeats: usize,
    /// Median over repetitions of images per second (all threads of the current pool).
    pub images_per_second: f64,
    /// Every repetition's rate.
    pub rates: Vec<f64>,
    /// Threads of the pool.
    pub threads: usize,
    /// Feature length `K R C`.
    pub feature_len: usize,
}

/// Times the features of `images` with an extractor fitted on them (module docs).
pub fn bench_features<P: Pixel>(
    images: &ImageStack<'_, P>,
    settings: &ConvMapSettings,
    repeats: usize,
) -> Result<FeatureRate, ConvFeatError> {
    check_positive_size("bench repeats", repeats)?;
    let (ex, _) = FeatureExtractor::fit(images, &settings.features)?;
    // Warm-up (page faults, thread start-up).
    let mut checksum = ex
        .extract_batch(images.pixels)?
        .iter()
        .map(|&v| v as f64)
        .sum::<f64>();
    let mut rates = Vec::with_capacity(repeats);
    for _ in 0..repeats {
        let t = Instant::now();
        let f = ex.extract_batch(images.pixels)?;
        rates.push(images.len() as f64 / t.elapsed().as_secs_f64());
        checksum += f[0] as f64;
    }
    std::hint::black_box(checksum);
    let mut sorted = rates.clone();
    sorted.sort_by(f64::total_cmp);
    Ok(FeatureRate {
        images: images.len(),
        repeats,
        images_per_second: sorted[sorted.len() / 2],
        rates,
        threads: rayon::current_num_threads(),
        feature_len: ex.feature_len(),
    })
}

/// Times one [`fit_conv_map`] on `(train, val)` (targets row-major, `outputs` per image).
pub fn bench_fit<P: Pixel>(
    train: &ImageStack<'_, P>,
    train_targets: &[f64],
    val: &ImageStack<'_, P>,
    val_targets: &[f64],
    outputs: usize,
    settings: &ConvMapSettings,
) -> Result<FitTimes, ConvFeatError> {
    let names = (0..outputs).map(|i| format!("y{i}")).collect();
    let fit = fit_conv_map(
        train,
        train_targets,
        val,
        val_targets,
        names,
        settings,
        None,
    )?;
    Ok(fit.times)
}
