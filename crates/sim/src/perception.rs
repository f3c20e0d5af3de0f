//! The perception step `y = p(q(x))` of the loop, without allocation.
//!
//! The image depends on the position `C x` only, so the perception error
//! `e(x) = p(q(x)) - C x` is a function of the 2-D position. With no pixel noise the image is
//! the outer product `I = g_y g_x^T` of the camera's separable factors and, for the linear map
//! `p(z) = W z + b`, `(W z)_k = g_y^T W_k g_x` exactly (in exact arithmetic); the loop then uses
//! `BlurryCircleCamera::separable_factors` + `LinearMap::predict_separable`
//! (`width + height` exponentials and `2 P` multiply-adds instead of rendering `P` pixels). With
//! pixel noise the full image is rendered and `LinearMap::predict` is used.

use rand::Rng;
use sightline_vision::{BlurryCircleCamera, Camera, LinearMap};

use crate::error::SimError;

/// The separable form of a 2-output linear map: `y_k = b_k + sum_i gy[i] (W_k[i, :] . gx)`,
/// with the weights widened to `f64` once (exact: every `f32` is an `f64`) and both outputs
/// computed in one pass over the rows (8 independent accumulators per output, so the loop
/// vectorises). Equal to `LinearMap::predict_separable` up to the rounding of a differently
/// ordered sum (tested to `1e-12` relative).
#[derive(Debug, Clone)]
pub struct SeparableMap {
    width: usize,
    height: usize,
    w0: Vec<f64>,
    w1: Vec<f64>,
    b: [f64; 2],
}

#[inline]
fn dot8(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 8];
    let mut ca = a.chunks_exact(8);
    let mut cb = b.chunks_exact(8);
    for (x, y) in (&mut ca).zip(&mut cb) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut s = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        s += x * y;
    }
    s
}

impl SeparableMap {
    /// The separable form of `map` for images of `height x width` (map input = `height * width`,
    /// output = 2).
    pub fn new(map: &LinearMap, height: usize, width: usize) -> Result<Self, SimError> {
        if map.output_dim() != 2 {
            return Err(SimError::DimensionMismatch {
                what: "perception map output (positions)",
                expected: 2,
                got: map.output_dim(),
            });
        }
        if map.input_dim() != height * width {
            return Err(SimError::DimensionMismatch {
                what: "perception map input (camera pixels)",
                expected: height * width,
                got: map.input_dim(),
            });
        }
        let w = map.weights();
        let p = height * width;
        Ok(Self {
            width,
            height,
            w0: w[..p].iter().map(|&v| v as f64).collect(),
            w1: w[p..2 * p].iter().map(|&v| v as f64).collect(),
            b: [map.intercept()[0], map.intercept()[1]],
        })
    }

    /// `y = p(gy gx^T)`; `gx` has `width` entries and `gy` `height`.
    #[inline]
    pub fn predict(&self, gx: &[f64], gy: &[f64], y: &mut [f64; 2]) {
        let (mut s0, mut s1) = (0.0, 0.0);
        let rows0 = self.w0.chunks_exact(self.width);
        let rows1 = self.w1.chunks_exact(self.width);
        for ((r0, r1), &g) in rows0.zip(rows1).zip(gy).take(self.height) {
            s0 += g * dot8(r0, gx);
            s1 += g * dot8(r1, gx);
        }
        y[0] = self.b[0] + s0;
        y[1] = self.b[1] + s1;
    }
}

/// Reusable buffers for `y = p(q(pos))` (one per thread or rollout).
#[derive(Debug, Clone)]
pub struct Perceiver<'a> {
    camera: &'a BlurryCircleCamera,
    map: &'a LinearMap,
    separable: Option<&'a SeparableMap>,
    gx: Vec<f64>,
    gy: Vec<f64>,
    image: Vec<f32>,
    noisy: bool,
}

impl<'a> Perceiver<'a> {
    /// Buffers for `camera` and `map` (the map's output dimension must be 2).
    pub fn new(camera: &'a BlurryCircleCamera, map: &'a LinearMap) -> Result<Self, SimError> {
        if map.input_dim() != camera.image_len() {
            return Err(SimError::DimensionMismatch {
                what: "perception map input (camera pixels)",
                expected: camera.image_len(),
                got: map.input_dim(),
            });
        }
        if map.output_dim() != 2 {
            return Err(SimError::DimensionMismatch {
                what: "perception map output (positions)",
                expected: 2,
                got: map.output_dim(),
            });
        }
        let (h, w) = camera.image_shape();
        // Full renders whenever the image is not the separable outer product (noise, min-max).
        let noisy = !camera.is_separable();
        Ok(Self {
            camera,
            map,
            separable: None,
            gx: vec![0.0; w],
            gy: vec![0.0; h],
            image: if noisy { vec![0.0; w * h] } else { Vec::new() },
            noisy,
        })
    }

    /// Uses the fused separable predictor [`SeparableMap`] (built once, shared) instead of
    /// `LinearMap::predict_separable` for noiseless images.
    pub fn with_separable(mut self, map: &'a SeparableMap) -> Self {
        self.separable = Some(map);
        self
    }

    /// Whether the camera adds pixel noise (then `rng` is required by [`Perceiver::perceive`]).
    pub fn is_noisy(&self) -> bool {
        self.noisy
    }

    /// `y = p(q(pos))`. `rng` supplies the pixel noise of a noisy camera (ignored otherwise).
    #[inline]
    pub fn perceive(
        &mut self,
        pos: [f64; 2],
        rng: Option<&mut dyn Rng>,
        y: &mut [f64; 2],
    ) -> Result<(), SimError> {
        if self.noisy {
            self.camera.render(&pos, rng, &mut self.image)?;
            self.map.predict(&self.image, y)?;
        } else {
            self.camera
                .separable_factors(&pos, &mut self.gx, &mut self.gy)?;
            match &self.separable {
                Some(s) => s.predict(&self.gx, &self.gy, y),
                None => self.map.predict_separable(&self.gx, &self.gy, y)?,
            }
        }
        Ok(())
    }

    /// `e(pos) = p(q(pos)) - pos`.
    pub fn error(
        &mut self,
        pos: [f64; 2],
        rng: Option<&mut dyn Rng>,
    ) -> Result<[f64; 2], SimError> {
        let mut y = [0.0; 2];
        self.perceive(pos, rng, &mut y)?;
        Ok([y[0] - pos[0], y[1] - pos[1]])
    }
}

/// An image of the blurry-circle camera as the loop holds it: the separable factors
/// `I = g_y g_x^T` of a noiseless image (exact, `width + height` numbers), or the dense pixels of
/// a noisy one.
#[derive(Debug, Clone, PartialEq)]
pub enum PixelImage {
    /// `gx` (`width` entries) and `gy` (`height` entries) of `I = gy gx^T`.
    Factors {
        /// Column factor.
        gx: Vec<f64>,
        /// Row factor.
        gy: Vec<f64>,
    },
    /// Row-major pixels.
    Dense(Vec<f32>),
}

impl crate::types::Camera for BlurryCircleCamera {
    type Image = PixelImage;

    fn blank_image(&self) -> PixelImage {
        let (h, w) = self.image_shape();
        // Dense whenever the image is not the outer product of its factors (noise, min-max).
        if !self.is_separable() {
            PixelImage::Dense(vec![0.0; w * h])
        } else {
            PixelImage::Factors {
                gx: vec![0.0; w],
                gy: vec![0.0; h],
            }
        }
    }

    fn is_noisy(&self) -> bool {
        self.config().pixel_noise_std > 0.0
    }

    fn depends_on_velocity(&self) -> bool {
        false
    }

    fn in_view(&self, x: &crate::types::State) -> bool {
        let fov = self.config().fov;
        let (p0, p1) = (x[0], x[2]);
        !(p0 < fov.x[0] || p0 > fov.x[1] || p1 < fov.y[0] || p1 > fov.y[1])
    }

    fn capture(
        &self,
        x: &crate::types::State,
        rng: Option<&mut dyn Rng>,
        out: &mut PixelImage,
    ) -> Result<(), SimError> {
        let pos = [x[0], x[2]];
        match out {
            PixelImage::Factors { gx, gy } => self.separable_factors(&pos, gx, gy)?,
            PixelImage::Dense(img) => self.render(&pos, rng, img)?,
        }
        Ok(())
    }
}

/// The ridge map `p(z) = W z + b` of the synthetic experiment with its fused separable form.
#[derive(Debug, Clone)]
pub struct RidgePixelMap {
    /// The fitted map.
    pub linear: LinearMap,
    /// Its separable form (noiseless images).
    pub separable: SeparableMap,
}

impl crate::types::PerceptionMap<PixelImage> for RidgePixelMap {
    type Scratch = ();

    fn scratch(&self) {}

    #[inline]
    fn perceive(
        &self,
        image: &PixelImage,
        _: &mut (),
    ) -> Result<crate::types::Measurement, SimError> {
        let mut y = [0.0; 2];
        match image {
            PixelImage::Factors { gx, gy } => self.separable.predict(gx, gy, &mut y),
            PixelImage::Dense(img) => self.linear.predict(img, &mut y)?,
        }
        Ok(crate::types::Measurement::Estimate(y))
    }
}
