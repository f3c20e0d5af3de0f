//! The synthetic generative model `z = q(x)`: a blurry white circle on a black background.
//!
//! Section 5 of the paper uses "64 x 64 pixel images of a moving blurry white circle on a black
//! background". Here the circle is a Gaussian blob centred at the system's 2D position
//! `(p_x, p_y) = C x`:
//!
//! ```text
//! I(i, j) = intensity * exp(-((u_j - p_x)^2 + (v_i - p_y)^2) / (2 sigma^2)) + n(i, j),
//! n(i, j) ~ N(0, pixel_noise_std^2) i.i.d.
//! ```
//!
//! # Pixel grid and orientation
//! The image covers the world square `[x_min, x_max] x [y_min, y_max]` (the field of view) and is
//! stored row-major, `z[i * width + j] = I(i, j)`, with the usual image orientation:
//!
//! - column `j = 0 .. width` runs left to right, centre `u_j = x_min + (j + 1/2) (x_max - x_min) / width`;
//! - row `i = 0 .. height` runs **top to bottom**, centre `v_i = y_max - (i + 1/2) (y_max - y_min) / height`,
//!   so world `y` points up on screen (`matplotlib.pyplot.imshow(z.reshape(height, width))` shows
//!   the scene the right way up).
//!
//! # Separability
//! The noiseless image is the outer product `I = g_y g_x^T` with
//! `g_x[j] = exp(-(u_j - p_x)^2 / (2 sigma^2))` and `g_y[i] = intensity * exp(-(v_i - p_y)^2 / (2 sigma^2))`,
//! so a render costs `width + height` exponentials plus one multiply per pixel. For a linear map
//! `y = W z + b` with row `k` of `W` reshaped to a `height x width` matrix `W_k`, the identity
//! `(W z)_k = g_y^T W_k g_x` is exact in exact arithmetic (it is the expansion of the outer
//! product); see [`BlurryCircleCamera::separable_factors`].

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::error::{
    check_finite, check_len, check_nonnegative, check_positive, checked_product, VisionError,
};

/// A generative model `q` that renders an observation from a position.
///
/// Implementations are deterministic functions of `position` and of the random numbers drawn from
/// the RNG passed in, so rollouts are reproducible from their seeds.
pub trait Camera: Send + Sync {
    /// Number of scalars in one observation (`height * width` for an image).
    fn image_len(&self) -> usize;

    /// Image shape `(height, width)`; the observation is stored row-major.
    fn image_shape(&self) -> (usize, usize);

    /// Dimension of the position the camera renders (2 for the blurry circle).
    fn position_dim(&self) -> usize;

    /// Renders the observation at `position` into `out` (length [`Camera::image_len`]).
    ///
    /// `noise_rng` supplies the randomness of a noisy camera; a noiseless camera ignores it and
    /// draws nothing from it. Errors on wrong lengths, a non-finite position, or a noisy camera
    /// called without an RNG.
    fn render(
        &self,
        position: &[f64],
        noise_rng: Option<&mut dyn Rng>,
        out: &mut [f32],
    ) -> Result<(), VisionError>;
}

/// The square of the world an image covers: `[x[0], x[1]] x [y[0], y[1]]` (world units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldOfView {
    /// `[x_min, x_max]`, mapped to columns left to right.
    pub x: [f64; 2],
    /// `[y_min, y_max]`, mapped to rows bottom (last row) to top (row 0).
    pub y: [f64; 2],
}

impl Default for FieldOfView {
    /// `[-2, 2] x [-2, 2]`: holds the default unit-radius reference circle with a margin.
    fn default() -> Self {
        Self {
            x: [-2.0, 2.0],
            y: [-2.0, 2.0],
        }
    }
}

/// Settings of [`BlurryCircleCamera`]; validated by [`CameraConfig::validate`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Image width in pixels (columns). Default 64.
    pub width: usize,
    /// Image height in pixels (rows). Default 64.
    pub height: usize,
    /// World region covered by the image. Default `[-2, 2] x [-2, 2]`.
    pub fov: FieldOfView,
    /// Blob standard deviation `sigma` in world units. Default 0.2 (about 3 pixels at the
    /// default resolution and field of view).
    pub sigma: f64,
    /// Peak brightness of the blob. Default 1.
    pub intensity: f64,
    /// Standard deviation of the i.i.d. additive Gaussian pixel noise. Default 0 (noiseless).
    /// Absolute, or relative to the noiseless image's maximum (see [`CameraConfig::noise_scale`]).
    pub pixel_noise_std: f64,
    /// Where the pixels sample the field of view. Default [`PixelGrid::CellCentres`].
    #[serde(default)]
    pub pixel_grid: PixelGrid,
    /// What `pixel_noise_std` is relative to. Default [`NoiseScale::Absolute`].
    #[serde(default)]
    pub noise_scale: NoiseScale,
    /// Per-image intensity normalisation after the noise. Default [`Normalization::None`].
    #[serde(default)]
    pub normalization: Normalization,
}

/// Where pixel `(i, j)` samples the field of view `[x_min, x_max] x [y_min, y_max]`
/// (`dx = (x_max - x_min) / width`, `dy = (y_max - y_min) / height`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PixelGrid {
    /// Cell centres: `u_j = x_min + (j + 1/2) dx`, `v_i = y_max - (i + 1/2) dy` \[default\].
    #[default]
    CellCentres,
    /// Lower cell edges: the sample points are `x_min + j dx` and `y_min + k dy`
    /// (`j, k = 0 .. n-1`), the half-open field `[min, max)`. With the field `[-0.5, 0.5)` this
    /// is the grid `mgrid[:n, :n] / n - 0.5` of the first version of the paper's public code.
    /// Rows still run top to bottom (`v_i = y_max - (i + 1) dy`); a code that puts `y` down the
    /// rows stores the same pixels in the opposite row order, a permutation of the pixels that a
    /// linear map fitted by ridge regression (an isotropic penalty) does not see.
    LowerEdges,
}

/// What `pixel_noise_std` is relative to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseScale {
    /// `n(i, j) ~ N(0, pixel_noise_std^2)` \[default\].
    #[default]
    Absolute,
    /// `n(i, j) ~ N(0, (pixel_noise_std * max_ij I(i, j))^2)`, the maximum of the noiseless image
    /// (so `0.01` is "1 % noise" whatever the intensity; the paper's first public code).
    RelativeToMax,
}

/// Per-image normalisation, applied after the noise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Normalization {
    /// None \[default\].
    #[default]
    None,
    /// Min-max scaling of each image to `[0, 1]`: `(z - min z) / (max z - min z)` when
    /// `max z > min z` (else unchanged). Not separable: images are always rendered in full.
    MinMax,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            width: 64,
            height: 64,
            fov: FieldOfView::default(),
            sigma: 0.2,
            intensity: 1.0,
            pixel_noise_std: 0.0,
            pixel_grid: PixelGrid::CellCentres,
            noise_scale: NoiseScale::Absolute,
            normalization: Normalization::None,
        }
    }
}

impl CameraConfig {
    /// Checks every field: sizes at least 1, a non-empty finite field of view, `sigma > 0`,
    /// finite `intensity`, finite `pixel_noise_std >= 0`.
    pub fn validate(&self) -> Result<(), VisionError> {
        if self.width == 0 {
            return Err(VisionError::ZeroSize {
                what: "camera width",
                value: self.width,
            });
        }
        if self.height == 0 {
            return Err(VisionError::ZeroSize {
                what: "camera height",
                value: self.height,
            });
        }
        checked_product("camera width * height", self.width, self.height)?;
        for (what, [lo, hi]) in [
            ("field of view x", self.fov.x),
            ("field of view y", self.fov.y),
        ] {
            check_finite(what, lo)?;
            check_finite(what, hi)?;
            // `!(lo < hi)` also catches lo == hi.
            if lo >= hi || !(hi - lo).is_finite() {
                return Err(VisionError::EmptyInterval {
                    what,
                    min: lo,
                    max: hi,
                });
            }
        }
        check_positive("camera sigma", self.sigma)?;
        check_finite("camera intensity", self.intensity)?;
        check_nonnegative("camera pixel_noise_std", self.pixel_noise_std)?;
        Ok(())
    }
}

/// The paper's synthetic camera: a Gaussian blob at the position on a black background, with
/// optional additive Gaussian pixel noise (see the module docs for the formula and orientation).
///
/// Serialises as its [`CameraConfig`]; deserialising validates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "CameraConfig", into = "CameraConfig")]
pub struct BlurryCircleCamera {
    config: CameraConfig,
    /// Column centres `u_j`.
    u: Vec<f64>,
    /// Row centres `v_i` (decreasing: row 0 is the top).
    v: Vec<f64>,
    /// Column grid `u_j = u0 + j du` as `(u0, du)`.
    col_grid: (f64, f64),
    /// Row grid `v_i = v0 + i dv` as `(v0, dv)`, `dv < 0`.
    row_grid: (f64, f64),
    /// `1 / (2 sigma^2)`.
    inv_two_sigma_sq: f64,
}

impl TryFrom<CameraConfig> for BlurryCircleCamera {
    type Error = VisionError;
    fn try_from(config: CameraConfig) -> Result<Self, VisionError> {
        Self::new(config)
    }
}

impl From<BlurryCircleCamera> for CameraConfig {
    fn from(camera: BlurryCircleCamera) -> Self {
        camera.config
    }
}

impl BlurryCircleCamera {
    /// Validates `config` and precomputes the pixel centres.
    pub fn new(config: CameraConfig) -> Result<Self, VisionError> {
        config.validate()?;
        let [x0, x1] = config.fov.x;
        let [y0, y1] = config.fov.y;
        let dx = (x1 - x0) / config.width as f64;
        let dy = (y1 - y0) / config.height as f64;
        // Offsets of the first column / row sample from the field's edge, in cells.
        let (cx, cy) = match config.pixel_grid {
            PixelGrid::CellCentres => (0.5, 0.5),
            PixelGrid::LowerEdges => (0.0, 1.0),
        };
        let u = (0..config.width)
            .map(|j| x0 + (j as f64 + cx) * dx)
            .collect();
        let v = (0..config.height)
            .map(|i| y1 - (i as f64 + cy) * dy)
            .collect();
        let inv_two_sigma_sq = 1.0 / (2.0 * config.sigma * config.sigma);
        Ok(Self {
            config,
            u,
            v,
            col_grid: (x0 + cx * dx, dx),
            row_grid: (y1 - cy * dy, -dy),
            inv_two_sigma_sq,
        })
    }

    /// The validated settings.
    pub fn config(&self) -> &CameraConfig {
        &self.config
    }

    /// Whether a rendered image is exactly `g_y g_x^T` ([`BlurryCircleCamera::separable_factors`]):
    /// no pixel noise and no normalisation.
    pub fn is_separable(&self) -> bool {
        self.config.pixel_noise_std == 0.0 && self.config.normalization == Normalization::None
    }

    /// Column centres `u_j`, `j = 0 .. width` (increasing, world x).
    pub fn column_centres(&self) -> &[f64] {
        &self.u
    }

    /// Row centres `v_i`, `i = 0 .. height` (decreasing, world y: row 0 is the top).
    pub fn row_centres(&self) -> &[f64] {
        &self.v
    }

    fn check_position(&self, position: &[f64]) -> Result<(f64, f64), VisionError> {
        check_len("camera position", 2, position.len())?;
        check_finite("camera position x", position[0])?;
        check_finite("camera position y", position[1])?;
        Ok((position[0], position[1]))
    }

    /// Writes the separable factors of the noiseless image at `position`:
    /// `gx[j] = exp(-(u_j - p_x)^2 / (2 sigma^2))` (length `width`) and
    /// `gy[i] = intensity * exp(-(v_i - p_y)^2 / (2 sigma^2))` (length `height`), so that the
    /// noiseless image is `I(i, j) = gy[i] * gx[j]`.
    ///
    /// For a linear map `y = W z + b`, `(W z)_k = sum_i gy[i] sum_j W_k[i, j] gx[j]` is an exact
    /// identity for the noiseless image (in exact arithmetic; in floating point the two sides
    /// differ only by rounding, and the factors are in `f64` while rendered pixels are `f32`).
    /// It does not hold with pixel noise. See `LinearMap::predict_separable` in [`crate::ridge`].
    pub fn separable_factors(
        &self,
        position: &[f64],
        gx: &mut [f64],
        gy: &mut [f64],
    ) -> Result<(), VisionError> {
        let (px, py) = self.check_position(position)?;
        check_len("gx (camera width)", self.config.width, gx.len())?;
        check_len("gy (camera height)", self.config.height, gy.len())?;
        let c = self.inv_two_sigma_sq;
        let (u0, du) = self.col_grid;
        gaussian_on_grid(u0, du, gx.len(), px, c, 1.0, |j, g| gx[j] = g);
        let (v0, dv) = self.row_grid;
        let a = self.config.intensity;
        gaussian_on_grid(v0, dv, gy.len(), py, c, a, |i, g| gy[i] = g);
        Ok(())
    }
}

impl Camera for BlurryCircleCamera {
    fn image_len(&self) -> usize {
        self.config.width * self.config.height
    }

    fn image_shape(&self) -> (usize, usize) {
        (self.config.height, self.config.width)
    }

    fn position_dim(&self) -> usize {
        2
    }

    /// Renders `I = g_y g_x^T (+ noise)` without allocating: `g_x` is written into row 0 of
    /// `out` and every other row is a scaled copy of it; row 0 is scaled last. The factors come
    /// from an exponential recurrence (8 `exp` calls per image, see the private
    /// `gaussian_on_grid`), identical to [`BlurryCircleCamera::separable_factors`], so every
    /// pixel is `fl32(fl32(gy[i]) * fl32(gx[j]))`. Noise (if any) is drawn pixel by pixel in
    /// storage order.
    fn render(
        &self,
        position: &[f64],
        noise_rng: Option<&mut dyn Rng>,
        out: &mut [f32],
    ) -> Result<(), VisionError> {
        let (px, py) = self.check_position(position)?;
        let w = self.config.width;
        check_len("image buffer", self.image_len(), out.len())?;
        let std = self.config.pixel_noise_std;
        if std > 0.0 && noise_rng.is_none() {
            return Err(VisionError::MissingNoiseRng {
                pixel_noise_std: std,
            });
        }
        let c = self.inv_two_sigma_sq;
        let (u0, du) = self.col_grid;
        if self.config.normalization == Normalization::MinMax {
            return self.render_min_max(px, py, noise_rng, out);
        }
        gaussian_on_grid(u0, du, w, px, c, 1.0, |j, g| out[j] = g as f32);
        // Rows in the order the recurrence visits them; row 0 holds g_x, so it is scaled last.
        let (v0, dv) = self.row_grid;
        let mut gy0 = 0.0f32;
        gaussian_on_grid(
            v0,
            dv,
            self.config.height,
            py,
            c,
            self.config.intensity,
            |i, g| {
                let g = g as f32;
                if i == 0 {
                    gy0 = g;
                } else {
                    let (row0, rest) = out.split_at_mut(w);
                    for (o, &x) in rest[(i - 1) * w..i * w].iter_mut().zip(row0.iter()) {
                        *o = g * x;
                    }
                }
            },
        );
        for o in out[..w].iter_mut() {
            *o *= gy0;
        }
        if let Some(rng) = noise_rng {
            if std > 0.0 {
                let scale = match self.config.noise_scale {
                    NoiseScale::Absolute => 1.0,
                    NoiseScale::RelativeToMax => out.iter().copied().fold(0.0f32, f32::max) as f64,
                };
                add_gaussian_noise(rng, std * scale, out);
            }
        }
        Ok(())
    }
}

impl BlurryCircleCamera {
    /// The min-max normalised render, computed in `f64` and rounded to `f32` at the end: far
    /// outside the view the blob's tail is below the `f32` range (about `1e-38`) but not below
    /// `f64`'s, and its normalised image is still a blob at the edge (as with the `f64` images of
    /// the authors' code). Noise is drawn in the same order as in the other path.
    fn render_min_max(
        &self,
        px: f64,
        py: f64,
        noise_rng: Option<&mut dyn Rng>,
        out: &mut [f32],
    ) -> Result<(), VisionError> {
        let (w, h) = (self.config.width, self.config.height);
        let c = self.inv_two_sigma_sq;
        let mut gx = vec![0.0f64; w];
        let mut gy = vec![0.0f64; h];
        let (u0, du) = self.col_grid;
        gaussian_on_grid(u0, du, w, px, c, 1.0, |j, g| gx[j] = g);
        let (v0, dv) = self.row_grid;
        gaussian_on_grid(v0, dv, h, py, c, self.config.intensity, |i, g| gy[i] = g);
        let mut img: Vec<f64> = gy
            .iter()
            .flat_map(|&a| gx.iter().map(move |&b| a * b))
            .collect();
        let std = self.config.pixel_noise_std;
        if let Some(rng) = noise_rng {
            if std > 0.0 {
                let scale = match self.config.noise_scale {
                    NoiseScale::Absolute => 1.0,
                    NoiseScale::RelativeToMax => img.iter().copied().fold(0.0, f64::max),
                };
                for v in img.iter_mut() {
                    let n: f64 = StandardNormal.sample(rng);
                    *v += std * scale * n;
                }
            }
        }
        let (lo, hi) = img
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        // A range so small that its inverse overflows (the blob's tail at the edge of the f64
        // range) counts as a flat image, like a zero range: left unscaled.
        let inv = 1.0 / (hi - lo);
        let scaled = hi > lo && inv.is_finite();
        for (o, &v) in out.iter_mut().zip(&img) {
            *o = if scaled {
                ((v - lo) * inv) as f32
            } else {
                v as f32
            };
        }
        Ok(())
    }
}

/// Samples `g_j = scale * exp(-c (t_j - p)^2)` on the uniform grid `t_j = t0 + j h`,
/// `j = 0 .. n`, calling `emit(j, g_j)` once per `j` (in the order visited, not increasing `j`).
///
/// Uses 4 exponentials instead of `n`: starting from the grid point `j*` nearest to `p`
/// (clamped to the grid), the ratio of neighbours `g_{j+1} / g_j = exp(-c (2 d_j h + h^2))`
/// (`d_j = t_j - p`) itself changes by the constant factor `exp(-2 c h^2)` per step, and
/// likewise downwards. Walking away from `j*` the values only decrease (every ratio is `<= 1`),
/// so nothing overflows and a value underflows only where the exact value is below the `f64`
/// range. After `k` steps the relative error is at most about `(k + k^2 / 2)` ulps of `f64`
/// (`< 5e-13` for `k < 64`), far below `f32` pixel resolution.
#[inline]
fn gaussian_on_grid(
    t0: f64,
    h: f64,
    n: usize,
    p: f64,
    c: f64,
    scale: f64,
    mut emit: impl FnMut(usize, f64),
) {
    if n == 0 {
        return;
    }
    let js = ((p - t0) / h).round().clamp(0.0, (n - 1) as f64) as usize;
    let d = t0 + js as f64 * h - p;
    let g_star = scale * (-c * d * d).exp();
    let q = (-2.0 * c * h * h).exp();
    emit(js, g_star);
    let (mut g, mut r) = (g_star, (-c * (2.0 * d * h + h * h)).exp());
    for j in js + 1..n {
        g *= r;
        r *= q;
        emit(j, g);
    }
    let (mut g, mut s) = (g_star, (-c * (h * h - 2.0 * d * h)).exp());
    for j in (0..js).rev() {
        g *= s;
        s *= q;
        emit(j, g);
    }
}

/// Adds i.i.d. `N(0, std^2)` noise to every entry of `out`, in storage order, drawing standard
/// normals with `rand_distr`'s ziggurat sampler. Cost is dominated by the generator's
/// throughput (about 20 us per 64 x 64 image with `ChaCha8Rng`).
fn add_gaussian_noise(rng: &mut dyn Rng, std: f64, out: &mut [f32]) {
    for o in out.iter_mut() {
        let n: f64 = StandardNormal.sample(rng);
        *o += (std * n) as f32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn camera(config: CameraConfig) -> BlurryCircleCamera {
        BlurryCircleCamera::new(config).expect("valid config")
    }

    /// Direct evaluation of the formula in f64, pixel by pixel, from the documented grid.
    fn direct(config: &CameraConfig, px: f64, py: f64) -> Vec<f64> {
        let [x0, x1] = config.fov.x;
        let [y0, y1] = config.fov.y;
        let mut img = Vec::new();
        for i in 0..config.height {
            let v = y1 - (i as f64 + 0.5) * (y1 - y0) / config.height as f64;
            for j in 0..config.width {
                let u = x0 + (j as f64 + 0.5) * (x1 - x0) / config.width as f64;
                let r2 = (u - px).powi(2) + (v - py).powi(2);
                img.push(config.intensity * (-r2 / (2.0 * config.sigma.powi(2))).exp());
            }
        }
        img
    }

    #[test]
    fn render_matches_direct_formula() {
        let configs = [
            CameraConfig::default(),
            CameraConfig {
                width: 17,
                height: 9,
                fov: FieldOfView {
                    x: [-1.0, 3.0],
                    y: [0.5, 2.0],
                },
                sigma: 0.35,
                intensity: 0.8,
                pixel_noise_std: 0.0,
                ..CameraConfig::default()
            },
        ];
        for config in configs {
            let cam = camera(config);
            let mut out = vec![0.0f32; cam.image_len()];
            for &(px, py) in &[
                (0.0, 0.0),
                (0.37, -1.21),
                (1.9, 1.2),
                (-3.0, 5.0),
                (2.3, -0.1),
                (40.0, -90.0),
            ] {
                cam.render(&[px, py], None, &mut out).unwrap();
                let reference = direct(&config, px, py);
                for (k, (&got, &want)) in out.iter().zip(&reference).enumerate() {
                    // Each pixel is fl32(fl32(gx) * fl32(gy)): three f32 roundings (relative
                    // 2^-24 each) on top of f64 factors accurate to ~1e-12 (recurrence, see
                    // separable_factors_reproduce_image), so |err| <= 3 * 2^-24 |I|
                    // < 2 * f32::EPSILON |I|; the absolute term covers f32 underflow to
                    // subnormals or zero for far-away pixels.
                    let tol = 2.0 * f32::EPSILON as f64 * want.abs() + 1e-37;
                    assert!(
                        (got as f64 - want).abs() <= tol,
                        "pixel {k} at ({px}, {py}): got {got}, want {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn separable_factors_reproduce_image() {
        let cam = camera(CameraConfig::default());
        let pos = [0.31, -0.77];
        let mut gx = vec![0.0; 64];
        let mut gy = vec![0.0; 64];
        cam.separable_factors(&pos, &mut gx, &mut gy).unwrap();
        let reference = direct(cam.config(), pos[0], pos[1]);
        for i in 0..64 {
            for j in 0..64 {
                let want = reference[i * 64 + j];
                // exp(-a) exp(-b) vs exp(-(a + b)): each exponent argument carries a few ulps of
                // relative rounding, which becomes a relative error of about eps * (a + b) in
                // the value; the product recurrence adds at most (k + k^2 / 2) ulps after k < 64
                // steps per axis, i.e. < 2 * 2100 ulps over both factors.
                let arg = -want.ln();
                let tol = (8.0 * (1.0 + arg) + 4200.0) * f64::EPSILON * want.abs() + 1e-300;
                assert!((gy[i] * gx[j] - want).abs() <= tol, "pixel ({i}, {j})");
            }
        }
    }

    #[test]
    fn mirror_symmetries() {
        // Symmetric field of view around the origin, so mirroring the position mirrors the
        // image. Pixel centres are symmetric up to rounding of (j + 0.5) * dx, a few ulps.
        let cam = camera(CameraConfig {
            width: 32,
            height: 24,
            ..CameraConfig::default()
        });
        let (h, w) = cam.image_shape();
        let mut a = vec![0.0f32; h * w];
        let mut b = vec![0.0f32; h * w];
        let (px, py) = (0.43, -0.29);
        cam.render(&[px, py], None, &mut a).unwrap();
        // Left-right: x -> -x maps column j to w - 1 - j.
        cam.render(&[-px, py], None, &mut b).unwrap();
        for i in 0..h {
            for j in 0..w {
                let (x, y) = (a[i * w + j], b[i * w + w - 1 - j]);
                // f32 rounding on both images (<= 2 eps relative each) plus the pixel-centre
                // asymmetry, which is far below f32 resolution.
                assert!((x - y).abs() <= 4.0 * f32::EPSILON * x.abs().max(y.abs()) + 1e-37);
            }
        }
        // Up-down: y -> -y maps row i to h - 1 - i.
        cam.render(&[px, -py], None, &mut b).unwrap();
        for i in 0..h {
            for j in 0..w {
                let (x, y) = (a[i * w + j], b[(h - 1 - i) * w + j]);
                assert!((x - y).abs() <= 4.0 * f32::EPSILON * x.abs().max(y.abs()) + 1e-37);
            }
        }
    }

    #[test]
    fn orientation_by_centroid() {
        // The brightness-weighted centroid of pixel centres recovers the position when the blob
        // is well inside the image: for a Gaussian sampled on a uniform grid of spacing h the
        // centroid error is O(exp(-2 pi^2 sigma^2 / h^2)) (Poisson summation); with
        // sigma / h = 3.2 that is ~1e-88. Truncation by the image border (at least 5 sigma away
        // here) shifts the centroid by about sigma * phi(5) ~ 3e-7, and f32 pixels add ~1e-8.
        // Tolerance 1e-5.
        let cam = camera(CameraConfig::default());
        let (h, w) = cam.image_shape();
        let mut img = vec![0.0f32; h * w];
        for &(px, py) in &[(0.5, 0.75), (-0.8, 0.1), (0.0, -1.0)] {
            cam.render(&[px, py], None, &mut img).unwrap();
            let (mut s, mut sx, mut sy) = (0.0, 0.0, 0.0);
            for i in 0..h {
                for j in 0..w {
                    let m = img[i * w + j] as f64;
                    s += m;
                    sx += m * cam.column_centres()[j];
                    sy += m * cam.row_centres()[i];
                }
            }
            assert!((sx / s - px).abs() < 1e-5, "x centroid {} vs {px}", sx / s);
            assert!((sy / s - py).abs() < 1e-5, "y centroid {} vs {py}", sy / s);
            // Row 0 is the top: a blob with y > 0 is brighter in the top half.
            let top: f64 = img[..h / 2 * w].iter().map(|&m| m as f64).sum();
            let bottom: f64 = img[h / 2 * w..].iter().map(|&m| m as f64).sum();
            assert_eq!(top > bottom, py > 0.0);
        }
    }

    #[test]
    fn noise_is_reproducible_and_has_the_right_moments() {
        let std = 0.05;
        let noisy = camera(CameraConfig {
            pixel_noise_std: std,
            ..CameraConfig::default()
        });
        let clean = camera(CameraConfig::default());
        let pos = [0.2, 0.1];
        let n = noisy.image_len();
        let (mut a, mut b, mut c, mut z) = (
            vec![0.0f32; n],
            vec![0.0f32; n],
            vec![0.0f32; n],
            vec![0.0f32; n],
        );
        noisy
            .render(&pos, Some(&mut ChaCha8Rng::seed_from_u64(7)), &mut a)
            .unwrap();
        noisy
            .render(&pos, Some(&mut ChaCha8Rng::seed_from_u64(7)), &mut b)
            .unwrap();
        noisy
            .render(&pos, Some(&mut ChaCha8Rng::seed_from_u64(8)), &mut c)
            .unwrap();
        clean.render(&pos, None, &mut z).unwrap();
        // Same seed, same arithmetic: bit-identical (structural).
        assert_eq!(a, b);
        assert!(a.iter().zip(&c).filter(|(x, y)| x != y).count() > n / 2);
        // Noise sample moments over n = 4096 pixels: the mean has standard error std / 64 and
        // the sample variance has relative standard error sqrt(2 / n) ~ 2.2%; allow 5 standard
        // errors. The f32 rounding of pixels (~1e-8) is negligible.
        let noise: Vec<f64> = a
            .iter()
            .zip(&z)
            .map(|(&x, &y)| x as f64 - y as f64)
            .collect();
        let mean = noise.iter().sum::<f64>() / n as f64;
        let var = noise.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0);
        assert!(mean.abs() < 5.0 * std / 64.0, "mean {mean}");
        assert!(
            (var / (std * std) - 1.0).abs() < 5.0 * (2.0 / n as f64).sqrt(),
            "var {var}"
        );
        // Shape: P(|N| < 1 sigma) = erf(1 / sqrt 2) = 0.682689; a uniform or Laplace law with
        // the same variance gives 0.577 or 0.757. Standard error sqrt(p (1 - p) / n) ~ 0.0073;
        // allow 5.
        let inside = noise.iter().filter(|e| e.abs() < std).count() as f64 / n as f64;
        assert!(
            (inside - 0.682689).abs() < 5.0 * 0.0073,
            "fraction within 1 sigma {inside}"
        );
    }

    #[test]
    fn noiseless_camera_draws_nothing_and_noisy_camera_needs_rng() {
        let clean = camera(CameraConfig::default());
        let mut out = vec![0.0f32; clean.image_len()];
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        clean.render(&[0.0, 0.0], Some(&mut rng), &mut out).unwrap();
        assert_eq!(rng.next_u64(), ChaCha8Rng::seed_from_u64(3).next_u64());
        let noisy = camera(CameraConfig {
            pixel_noise_std: 0.1,
            ..CameraConfig::default()
        });
        assert!(matches!(
            noisy.render(&[0.0, 0.0], None, &mut out),
            Err(VisionError::MissingNoiseRng { .. })
        ));
    }

    #[test]
    fn bad_inputs_are_rejected() {
        let bad = |f: fn(&mut CameraConfig)| {
            let mut c = CameraConfig::default();
            f(&mut c);
            BlurryCircleCamera::new(c).unwrap_err()
        };
        assert!(matches!(bad(|c| c.width = 0), VisionError::ZeroSize { .. }));
        assert!(matches!(
            bad(|c| c.height = 0),
            VisionError::ZeroSize { .. }
        ));
        assert!(matches!(
            bad(|c| c.width = usize::MAX),
            VisionError::TooLarge { .. }
        ));
        assert!(matches!(
            bad(|c| c.sigma = 0.0),
            VisionError::NotPositive { .. }
        ));
        assert!(matches!(
            bad(|c| c.sigma = -1.0),
            VisionError::NotPositive { .. }
        ));
        assert!(matches!(
            bad(|c| c.sigma = f64::NAN),
            VisionError::NotFinite { .. }
        ));
        assert!(matches!(
            bad(|c| c.intensity = f64::NAN),
            VisionError::NotFinite { .. }
        ));
        assert!(matches!(
            bad(|c| c.pixel_noise_std = -0.1),
            VisionError::Negative { .. }
        ));
        assert!(matches!(
            bad(|c| c.fov.x = [1.0, 1.0]),
            VisionError::EmptyInterval { .. }
        ));
        assert!(matches!(
            bad(|c| c.fov.y = [2.0, -2.0]),
            VisionError::EmptyInterval { .. }
        ));
        assert!(matches!(
            bad(|c| c.fov.y = [f64::NAN, 1.0]),
            VisionError::NotFinite { .. }
        ));
        let cam = camera(CameraConfig::default());
        let mut out = vec![0.0f32; 10];
        assert!(matches!(
            cam.render(&[0.0, 0.0], None, &mut out),
            Err(VisionError::DimensionMismatch { .. })
        ));
        let mut out = vec![0.0f32; cam.image_len()];
        assert!(cam.render(&[0.0], None, &mut out).is_err());
        assert!(cam.render(&[f64::NAN, 0.0], None, &mut out).is_err());
    }

    #[test]
    fn lower_edge_grid_min_max_and_relative_noise() {
        // The grid `mgrid[:n, :n] / n - 0.5`: samples -0.5 + k / n, k = 0 .. n-1, on both axes.
        let n = 8;
        let cam = camera(CameraConfig {
            width: n,
            height: n,
            fov: FieldOfView {
                x: [-0.5, 0.5],
                y: [-0.5, 0.5],
            },
            sigma: 0.06,
            pixel_grid: PixelGrid::LowerEdges,
            normalization: Normalization::MinMax,
            ..CameraConfig::default()
        });
        let want: Vec<f64> = (0..n).map(|k| k as f64 / n as f64 - 0.5).collect();
        for (a, b) in cam.column_centres().iter().zip(&want) {
            assert!((a - b).abs() < 1e-15, "{a} vs {b}");
        }
        let mut rows: Vec<f64> = cam.row_centres().to_vec();
        rows.reverse();
        for (a, b) in rows.iter().zip(&want) {
            assert!((a - b).abs() < 1e-15, "{a} vs {b}");
        }
        assert!(!cam.is_separable());
        // Min-max scaling: the direct formula, then (z - min) / (max - min).
        let pos = [0.13, -0.21];
        let mut out = vec![0.0f32; n * n];
        cam.render(&pos, None, &mut out).unwrap();
        let direct: Vec<f64> = (0..n * n)
            .map(|k| {
                let (i, j) = (k / n, k % n);
                let (u, v) = (cam.column_centres()[j], cam.row_centres()[i]);
                (-((u - pos[0]).powi(2) + (v - pos[1]).powi(2)) / (2.0 * 0.06 * 0.06)).exp()
            })
            .collect();
        let lo = direct.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = direct.iter().copied().fold(0.0, f64::max);
        for (o, d) in out.iter().zip(&direct) {
            assert!((*o as f64 - (d - lo) / (hi - lo)).abs() < 1e-5);
        }
        // Far outside the view (the blob's tail is below the f32 range) the normalised image
        // is still finite and brightest at the nearest edge (column n - 1).
        cam.render(&[1.5, 0.0], None, &mut out).unwrap();
        assert!(out.iter().all(|v| v.is_finite()));
        let brightest = (0..n * n)
            .max_by(|&a, &b| out[a].total_cmp(&out[b]))
            .unwrap();
        assert_eq!(brightest % n, n - 1);
        assert_eq!(out[brightest], 1.0);
        // Where the range's inverse would overflow, the image is flat and finite, not NaN.
        cam.render(&[2.6, 0.0], None, &mut out).unwrap();
        assert!(out.iter().all(|v| v.is_finite()));
        // Noise relative to the maximum: with intensity 100 the noise std is 100 * 0.05.
        let bright = |scale| {
            camera(CameraConfig {
                width: 64,
                height: 64,
                intensity: 100.0,
                pixel_noise_std: 0.05,
                noise_scale: scale,
                ..CameraConfig::default()
            })
        };
        // Far from the blob the pixels are pure noise: their std estimates the noise scale.
        let far_std = |cam: &BlurryCircleCamera| {
            let mut rng = ChaCha8Rng::seed_from_u64(9);
            let mut z = vec![0.0f32; 64 * 64];
            cam.render(&[-1.5, -1.5], Some(&mut rng), &mut z).unwrap();
            let bg: Vec<f64> = z[..64 * 20].iter().map(|&v| v as f64).collect();
            (bg.iter().map(|v| v * v).sum::<f64>() / bg.len() as f64).sqrt()
        };
        let rel = far_std(&bright(NoiseScale::RelativeToMax));
        let abs = far_std(&bright(NoiseScale::Absolute));
        assert!((rel / 5.0 - 1.0).abs() < 0.05, "relative noise std {rel}");
        assert!((abs / 0.05 - 1.0).abs() < 0.05, "absolute noise std {abs}");
    }

    #[test]
    fn serde_round_trip_validates() {
        let cam = camera(CameraConfig {
            sigma: 0.3,
            ..CameraConfig::default()
        });
        let json = serde_json::to_string(&cam).unwrap();
        let back: BlurryCircleCamera = serde_json::from_str(&json).unwrap();
        assert_eq!(back, cam);
        let bad = json.replace("0.3", "-0.3");
        assert!(serde_json::from_str::<BlurryCircleCamera>(&bad).is_err());
        let unknown = json.replacen('{', "{\"sigmaa\":1.0,", 1);
        assert!(serde_json::from_str::<CameraConfig>(&unknown).is_err());
    }

    #[test]
    fn camera_is_send_sync_and_object_safe() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<BlurryCircleCamera>();
        let cam: Box<dyn Camera> = Box::new(camera(CameraConfig::default()));
        assert_eq!(cam.image_len(), 4096);
    }
}
