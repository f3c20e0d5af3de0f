//! Convolutional image features in the manner of Coates and Ng (2012), and ridge perception maps
//! on them: the third perception map of Dean, Matni, Recht, Ye, *Robust Guarantees for
//! Perception-Based Control* (Section 5: "each resized and scaled image is passed through a single
//! convolutional, ReLU activation, and max pooling layer. We then fit a linear map of these
//! learned image features to position and heading").
//!
//! The stages, one module each, plain data between them:
//!
//! 1. [`patches`]: random `p x p` patches of greyscale images (0-255), contrast-normalised
//!    `(x - mean) / sqrt(var + 10)`.
//! 2. [`whiten`]: ZCA whitening `P = (C + 0.1 I)^{-1/2}` from faer's symmetric eigendecomposition.
//! 3. [`kmeans`]: a dictionary of `K` unit atoms by spherical k-means on whitened patches.
//! 4. [`features`]: convolution with the whitened filters (im2col + faer GEMM), the ReLU or
//!    soft-threshold encoder `max(0, D^T x - alpha)`, max pooling over an `R x C` grid.
//! 5. [`readout`]: ridge regression from standardised features to targets, `lambda` chosen per
//!    output on a validation set (faer Cholesky), every solve verified.
//! 6. [`sectors`] (optional, beyond the paper): a piecewise-linear readout, one ridge readout per
//!    sector of a loop, the sector chosen from the features by the global readout's estimate.
//! 7. [`map`]: the fitted map ([`ConvMap`]), saved and loaded bit-exactly as JSON.
//!
//! # Conventions
//! - Images are row-major `f32` on the 0-255 scale, row 0 at the top.
//! - Every random choice takes an explicit seed; parallel work is split into fixed blocks (or one
//!   image per task) and reduced in a fixed order, so results do not depend on the number of
//!   threads (tested).
#![warn(missing_docs)]

pub mod bench;
pub mod error;
pub mod features;
pub mod kmeans;
mod linalg;
pub mod map;
pub mod patches;
pub mod readout;
pub mod sectors;
pub mod synthetic;
pub mod whiten;

pub use error::ConvFeatError;
pub use features::{ExtractorData, FeatureExtractor, FeatureFitReport, FeatureSettings, Scratch};
pub use kmeans::{spherical_kmeans, KMeansReport, KMeansSettings};
pub use map::{fit_conv_map, ConvMap, ConvMapFit, ConvMapSettings, FitTimes, MapWorkspace};
pub use patches::{
    check_pixels, normalize_patch, sample_normalized_patches, ImageStack, Pixel, CONTRAST_EPSILON,
};
pub use readout::{
    fit_readout, readout_mse, FeatureRows, LambdaScore, LinearReadout, ReadoutFit, ReadoutSettings,
};
pub use sectors::{
    fit_sector_readout, SectorData, SectorFitReport, SectorGeometry, SectorReadout, SectorSettings,
};
pub use whiten::{Whitening, ZCA_EPSILON};
