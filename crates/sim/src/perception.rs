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

/// Reusable buffers for `y = p(q(pos))` (one per thread or rollout).
#[derive(Debug, Clone)]
pub struct Perceiver<'a> {
    camera: &'a BlurryCircleCamera,
    map: &'a LinearMap,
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
        let noisy = camera.config().pixel_noise_std > 0.0;
        Ok(Self {
            camera,
            map,
            gx: vec![0.0; w],
            gy: vec![0.0; h],
            image: if noisy { vec![0.0; w * h] } else { Vec::new() },
            noisy,
        })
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
            self.map.predict_separable(&self.gx, &self.gy, y)?;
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
