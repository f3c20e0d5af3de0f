//! End-to-end checks of the convolutional map on posed synthetic images.

use sightline_convfeat::synthetic::blob_images;
use sightline_convfeat::{
    fit_conv_map, ConvMap, ConvMapSettings, FeatureSettings, ImageStack, SectorGeometry,
};

const H: usize = 24;
const W: usize = 32;

fn settings() -> ConvMapSettings {
    ConvMapSettings {
        features: FeatureSettings {
            filters: 16,
            pooling: [3, 3],
            dictionary_patches: 20_000,
            seed: 3,
            ..FeatureSettings::default()
        },
        ..ConvMapSettings::default()
    }
}

fn mean_predictor_mse(train: &[f64], test: &[f64], q: usize) -> Vec<f64> {
    let n = train.len() / q;
    let mean: Vec<f64> = (0..q)
        .map(|j| (0..n).map(|i| train[i * q + j]).sum::<f64>() / n as f64)
        .collect();
    let nt = test.len() / q;
    (0..q)
        .map(|j| {
            (0..nt)
                .map(|i| (test[i * q + j] - mean[j]).powi(2))
                .sum::<f64>()
                / nt as f64
        })
        .collect()
}

#[test]
fn fitted_map_beats_the_mean_predictor_by_a_wide_margin() {
    let (xt, yt) = blob_images(1500, H, W, 1);
    let (xv, yv) = blob_images(300, H, W, 2);
    let (xh, yh) = blob_images(300, H, W, 3);
    let fit = fit_conv_map(
        &ImageStack::new(&xt, H, W).unwrap(),
        &yt,
        &ImageStack::new(&xv, H, W).unwrap(),
        &yv,
        vec!["a".into(), "b".into()],
        &settings(),
        None,
    )
    .unwrap();
    let pred = fit.map.predict_batch(&xh).unwrap();
    let baseline = mean_predictor_mse(&yt, &yh, 2);
    for j in 0..2 {
        let mse = (0..300)
            .map(|i| (pred[i * 2 + j] - yh[i * 2 + j]).powi(2))
            .sum::<f64>()
            / 300.0;
        // Held-out error below 5% of the mean predictor's (R^2 > 0.95).
        assert!(
            mse < 0.05 * baseline[j],
            "output {j}: {mse} vs baseline {}",
            baseline[j]
        );
    }
}

#[test]
fn saved_map_reloads_bit_for_bit() {
    for sectors in [0, 4] {
        saved_map_reloads_bit_for_bit_with(sectors);
    }
}

/// `sectors = 0`: the global linear map; `4`: with a piecewise readout over four sectors about
/// the middle of the targets' range.
fn saved_map_reloads_bit_for_bit_with(sectors: usize) {
    let (xt, yt) = blob_images(400, H, W, 5);
    let (xv, yv) = blob_images(100, H, W, 6);
    let mut s = settings();
    s.sectors.count = sectors;
    s.sectors.window = 2.0;
    let mean = |j: usize| yt.iter().skip(j).step_by(2).sum::<f64>() / 400.0;
    let geometry = SectorGeometry {
        outputs: [0, 1],
        centre: [mean(0), mean(1)],
    };
    let fit = fit_conv_map(
        &ImageStack::new(&xt, H, W).unwrap(),
        &yt,
        &ImageStack::new(&xv, H, W).unwrap(),
        &yv,
        vec!["a".into(), "b".into()],
        &s,
        Some(geometry),
    )
    .unwrap();
    assert_eq!(fit.map.sectors().map(|r| r.count()).unwrap_or(0), sectors);
    // The sectors refine the global map: its predictions differ from the global readout's.
    if sectors > 0 {
        let a = fit.map.predict_batch(&xv).unwrap();
        let b = fit.map.without_sectors().predict_batch(&xv).unwrap();
        assert_ne!(a, b);
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("map.json");
    fit.map.save_json(&path).unwrap();
    let back = ConvMap::load_json(&path).unwrap();
    assert_eq!(back, fit.map);
    let p1 = fit.map.predict_batch(&xv).unwrap();
    let p2 = back.predict_batch(&xv).unwrap();
    assert_eq!(
        p1.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        p2.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    // Single-image prediction agrees with the batch.
    let mut ws = back.workspace();
    let mut y = [0.0; 2];
    back.predict(&xv[..H * W], &mut ws, &mut y).unwrap();
    assert_eq!(y[..], p1[..2]);
    // A corrupted file is a typed error, not a panic.
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(
        &path,
        text.replace("\"format_version\":1", "\"format_version\":9"),
    )
    .unwrap();
    assert!(ConvMap::load_json(&path).is_err());
    std::fs::write(&path, &text[..text.len() / 2]).unwrap();
    assert!(ConvMap::load_json(&path).is_err());
}
