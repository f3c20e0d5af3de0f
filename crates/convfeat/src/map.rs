//! The convolutional perception map: features ([`FeatureExtractor`]) then a ridge readout
//! ([`LinearReadout`]), saved and loaded bit-exactly as JSON.

use std::path::Path;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::error::{check_len, check_positive_size, ConvFeatError};
use crate::features::{FeatureExtractor, FeatureFitReport, FeatureSettings, Scratch};
use crate::patches::{ImageStack, Pixel};
use crate::readout::{fit_readout, FeatureRows, LinearReadout, ReadoutFit, ReadoutSettings};
use crate::sectors::{
    fit_sector_readout, SectorFitReport, SectorGeometry, SectorReadout, SectorSettings,
};

/// `format` field of a saved map.
pub const MAP_FORMAT: &str = "sightline-convfeat-map";
/// `format_version` of a saved map.
pub const MAP_FORMAT_VERSION: u32 = 1;

/// Settings of [`fit_conv_map`].
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConvMapSettings {
    /// The feature extractor.
    pub features: FeatureSettings,
    /// The readout.
    pub readout: ReadoutSettings,
    /// The piecewise-linear readout over sectors of a loop (off by default: `count = 0`; needs
    /// [`fit_conv_map`]'s `geometry`).
    pub sectors: SectorSettings,
}

impl ConvMapSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConvFeatError> {
        self.features.validate()?;
        self.readout.validate()?;
        self.sectors.validate()
    }
}

/// A fitted map `image -> R^q`: `y = b + A features(image)`, optionally refined by a
/// piecewise-linear readout over sectors ([`crate::sectors`]; gated by `y`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "MapFile", into = "MapFile")]
pub struct ConvMap {
    extractor: FeatureExtractor,
    readout: LinearReadout,
    outputs: Vec<String>,
    sectors: Option<SectorReadout>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct MapFile {
    format: String,
    format_version: u32,
    outputs: Vec<String>,
    extractor: FeatureExtractor,
    readout: LinearReadout,
    /// Absent in maps without a piecewise readout (and in files written before it existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    sectors: Option<SectorReadout>,
}

impl TryFrom<MapFile> for ConvMap {
    type Error = ConvFeatError;
    fn try_from(f: MapFile) -> Result<Self, ConvFeatError> {
        if f.format != MAP_FORMAT || f.format_version != MAP_FORMAT_VERSION {
            return Err(ConvFeatError::Format {
                path: Default::default(),
                format: f.format,
                version: f.format_version,
                expected: "sightline-convfeat-map version 1",
            });
        }
        let map = ConvMap::new(f.extractor, f.readout, f.outputs)?;
        match f.sectors {
            Some(s) => map.with_sectors(s),
            None => Ok(map),
        }
    }
}

impl From<ConvMap> for MapFile {
    fn from(m: ConvMap) -> Self {
        MapFile {
            format: MAP_FORMAT.into(),
            format_version: MAP_FORMAT_VERSION,
            outputs: m.outputs,
            extractor: m.extractor,
            readout: m.readout,
            sectors: m.sectors,
        }
    }
}

/// Wall time of each stage of [`fit_conv_map`] (seconds).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct FitTimes {
    /// Patch sampling, whitening and k-means.
    pub dictionary: f64,
    /// Features of the training and validation images.
    pub features: f64,
    /// Ridge readout and the choice of `lambda`.
    pub readout: f64,
    /// All of it.
    pub total: f64,
}

/// Everything [`fit_conv_map`] found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConvMapFit {
    /// The map.
    pub map: ConvMap,
    /// Whitening and dictionary.
    pub features: FeatureFitReport,
    /// Readout fit and validation scores (the global readout: the gate of the sectors).
    pub readout: ReadoutFit,
    /// The sectors' fits, when the piecewise readout is on.
    pub sectors: Option<SectorFitReport>,
    /// Timings.
    pub times: FitTimes,
}

impl ConvMap {
    /// A map from its parts; `outputs` names the readout's outputs (one per output).
    pub fn new(
        extractor: FeatureExtractor,
        readout: LinearReadout,
        outputs: Vec<String>,
    ) -> Result<Self, ConvFeatError> {
        check_len(
            "readout input (feature length)",
            extractor.feature_len(),
            readout.input_dim(),
        )?;
        check_len("output names", readout.output_dim(), outputs.len())?;
        Ok(Self {
            extractor,
            readout,
            outputs,
            sectors: None,
        })
    }

    /// The map with a piecewise-linear readout refining the global one.
    pub fn with_sectors(mut self, sectors: SectorReadout) -> Result<Self, ConvFeatError> {
        check_len(
            "sector readout input (feature length)",
            self.extractor.feature_len(),
            sectors.input_dim(),
        )?;
        check_len(
            "sector readout outputs",
            self.output_dim(),
            sectors.output_dim(),
        )?;
        self.sectors = Some(sectors);
        Ok(self)
    }

    /// The map without its piecewise readout (the global linear map alone).
    pub fn without_sectors(&self) -> Self {
        Self {
            sectors: None,
            ..self.clone()
        }
    }

    /// The piecewise readout, if any.
    pub fn sectors(&self) -> Option<&SectorReadout> {
        self.sectors.as_ref()
    }

    /// The feature extractor.
    pub fn extractor(&self) -> &FeatureExtractor {
        &self.extractor
    }

    /// The readout.
    pub fn readout(&self) -> &LinearReadout {
        &self.readout
    }

    /// Names of the outputs.
    pub fn outputs(&self) -> &[String] {
        &self.outputs
    }

    /// Number of outputs `q`.
    pub fn output_dim(&self) -> usize {
        self.readout.output_dim()
    }

    /// Reusable buffers for [`ConvMap::predict`].
    pub fn workspace(&self) -> MapWorkspace {
        MapWorkspace {
            scratch: self.extractor.scratch(),
            features: vec![0.0; self.extractor.feature_len()],
            tmp: vec![0.0; 3 * self.output_dim()],
        }
    }

    /// `y = p(image)` into `out` (`q` entries); the image is `H W` pixels, 0-255.
    pub fn predict<P: Pixel>(
        &self,
        image: &[P],
        ws: &mut MapWorkspace,
        out: &mut [f64],
    ) -> Result<(), ConvFeatError> {
        check_len("prediction buffer length", self.output_dim(), out.len())?;
        if ws.features.len() != self.extractor.feature_len() {
            *ws = self.workspace();
        }
        self.extractor
            .extract(image, &mut ws.scratch, &mut ws.features)?;
        ws.tmp.resize(3 * self.output_dim(), 0.0);
        self.apply_readout(&ws.features, out, &mut ws.tmp);
        Ok(())
    }

    /// Predictions for a batch of images (row-major `n x q`), in parallel, thread-count
    /// independent.
    pub fn predict_batch<P: Pixel>(&self, images: &[P]) -> Result<Vec<f64>, ConvFeatError> {
        let feats = self.extractor.extract_batch(images)?;
        Ok(self.readout_batch(&feats))
    }

    /// The readout applied to precomputed features (row-major `n x feature_len`).
    pub fn readout_batch(&self, features: &[f32]) -> Vec<f64> {
        use rayon::prelude::*;
        let (m, q) = (self.extractor.feature_len(), self.output_dim());
        let mut out = vec![0.0; features.len() / m * q];
        out.par_chunks_mut(q)
            .zip(features.par_chunks(m))
            .for_each_init(
                || vec![0.0; 3 * q],
                |tmp, (o, f)| self.apply_readout(f, o, tmp),
            );
        out
    }

    /// The global readout, then the sectors' refinement if any.
    fn apply_readout(&self, features: &[f32], out: &mut [f64], tmp: &mut [f64]) {
        self.readout.apply(features, out);
        if let Some(s) = &self.sectors {
            s.refine(features, out, tmp);
        }
    }

    /// Writes the map as JSON (shortest round-trip floats: reloads bit for bit), atomically.
    pub fn save_json(&self, path: &Path) -> Result<(), ConvFeatError> {
        let mut bytes = serde_json::to_vec(self).map_err(|source| ConvFeatError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        bytes.push(b'\n');
        sightline_atomic::write_atomic(path, &bytes).map_err(|source| ConvFeatError::Io {
            op: "write",
            path: path.to_path_buf(),
            source,
        })
    }

    /// Reads a map written by [`ConvMap::save_json`] (validating it).
    pub fn load_json(path: &Path) -> Result<Self, ConvFeatError> {
        let bytes = std::fs::read(path).map_err(|source| ConvFeatError::Io {
            op: "read",
            path: path.to_path_buf(),
            source,
        })?;
        serde_json::from_slice(&bytes).map_err(|source| ConvFeatError::Json {
            path: path.to_path_buf(),
            source,
        })
    }
}

/// Per-thread buffers of [`ConvMap::predict`].
#[derive(Debug, Clone)]
pub struct MapWorkspace {
    scratch: Scratch,
    features: Vec<f32>,
    tmp: Vec<f64>,
}

/// Learns the dictionary and whitening from `train`, computes features, and fits the readout
/// to `train_targets` (row-major `n x outputs.len()`), choosing `lambda` on `(val, val_targets)`;
/// with `settings.sectors.count > 0`, also the piecewise readout over the sectors of
/// `geometry` (required then).
pub fn fit_conv_map<P: Pixel>(
    train: &ImageStack<'_, P>,
    train_targets: &[f64],
    val: &ImageStack<'_, P>,
    val_targets: &[f64],
    outputs: Vec<String>,
    settings: &ConvMapSettings,
    geometry: Option<SectorGeometry>,
) -> Result<ConvMapFit, ConvFeatError> {
    settings.validate()?;
    check_positive_size("outputs", outputs.len())?;
    if (val.height, val.width) != (train.height, train.width) {
        return Err(ConvFeatError::DimensionMismatch {
            what: "validation image size (H * W)",
            expected: train.height * train.width,
            got: val.height * val.width,
        });
    }
    let t0 = Instant::now();
    let (extractor, report) = FeatureExtractor::fit(train, &settings.features)?;
    let t_dict = t0.elapsed().as_secs_f64();
    let ft = extractor.extract_batch(train.pixels)?;
    let fv = extractor.extract_batch(val.pixels)?;
    let t_feat = t0.elapsed().as_secs_f64();
    let m = extractor.feature_len();
    let readout = fit_readout(
        &FeatureRows {
            values: &ft,
            dim: m,
        },
        train_targets,
        &FeatureRows {
            values: &fv,
            dim: m,
        },
        val_targets,
        outputs.len(),
        &settings.readout,
    )?;
    let mut map = ConvMap::new(extractor, readout.readout.clone(), outputs)?;
    let mut sectors = None;
    if settings.sectors.count > 0 {
        let geometry = geometry.ok_or(ConvFeatError::OutOfRange {
            what: "sectors.count",
            value: settings.sectors.count.to_string(),
            expected: "0: a piecewise readout needs the loop's geometry (none given)".into(),
        })?;
        let (sec, rep) = fit_sector_readout(
            &FeatureRows {
                values: &ft,
                dim: m,
            },
            train_targets,
            &FeatureRows {
                values: &fv,
                dim: m,
            },
            val_targets,
            map.output_dim(),
            geometry,
            &settings.sectors,
        )?;
        map = map.with_sectors(sec)?;
        sectors = Some(rep);
    }
    let t_total = t0.elapsed().as_secs_f64();
    Ok(ConvMapFit {
        map,
        features: report,
        readout,
        sectors,
        times: FitTimes {
            dictionary: t_dict,
            features: t_feat - t_dict,
            readout: t_total - t_feat,
            total: t_total,
        },
    })
}
