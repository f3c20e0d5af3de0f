//! The dashboard camera (CARLA's conventions), vehicle poses and rendered frames.
//!
//! # Frames of reference
//!
//! **World** (Sightline's, right-handed): `x` east, `y` north, `z` up, metres; a heading `yaw`
//! is measured in radians counter-clockwise from `+x` (seen from above). A vehicle [`Pose`]
//! `(x, y, yaw)` places the vehicle origin on the ground at `(x, y, 0)`, facing
//! `(cos yaw, sin yaw, 0)`; its right is `(sin yaw, -cos yaw, 0)`.
//!
//! **Camera**: pinhole, level (no pitch, no roll), looking along the vehicle's heading, mounted
//! [`Mount::forward`] ahead of the vehicle origin and [`Mount::up`] above the ground (CARLA's
//! dashboard view: 1.6 m, 1.7 m). Image `u` (column) grows to the right, `v` (row) downwards.
//! Pixel `(u, v)` is the ray through the normalised image point
//! `((u - cx) / fx, (v - cy) / fy)` (the OpenCV convention: integer coordinates are pixel
//! centres), i.e. the world direction `forward + (u - cx)/fx * right - (v - cy)/fy * up`.
//!
//! **Depth** is the distance **along the optical axis** (the camera-frame `Z`, as OpenCV and
//! CARLA's depth camera use it), in metres, `f32::INFINITY` where the ray sees the sky. A pixel
//! with depth `Z` back-projects to `camera + Z * ((u - cx)/fx * right - (v - cy)/fy * up +
//! forward)`.

use serde::{Deserialize, Serialize};

use crate::SceneError;

/// Where the camera sits on the vehicle (level, looking forward).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mount {
    /// Metres ahead of the vehicle origin along the heading \[1.6\].
    pub forward: f64,
    /// Metres above the ground \[1.7\].
    pub up: f64,
}

impl Default for Mount {
    fn default() -> Self {
        Self {
            forward: 1.6,
            up: 1.7,
        }
    }
}

/// A pinhole camera: image size, intrinsics, mount, and samples per pixel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Image width in pixels \[800\].
    pub width: u32,
    /// Image height in pixels \[600\].
    pub height: u32,
    /// Focal length in pixels along `u` \[400: 90 degrees horizontal field of view at 800\].
    pub fx: f64,
    /// Focal length in pixels along `v` \[400\].
    pub fy: f64,
    /// Principal point `u` \[width / 2\].
    pub cx: f64,
    /// Principal point `v` \[height / 2\].
    pub cy: f64,
    /// Placement on the vehicle.
    #[serde(default)]
    pub mount: Mount,
    /// `n`: each pixel is the mean of `n x n` samples on a regular grid inside it \[1\]. Use 2-4
    /// for small images (e.g. 64 x 48 for learned features), so that they are band-limited.
    #[serde(default = "one")]
    pub supersample: u32,
}

fn one() -> u32 {
    1
}

/// Largest accepted image side (pixels), so that a typo cannot ask for gigabytes.
pub const MAX_SIDE: u32 = 8192;

impl Default for CameraSpec {
    fn default() -> Self {
        Self::carla_dashboard(800, 600)
    }
}

impl CameraSpec {
    /// CARLA's dashboard camera at `width x height`: 90 degrees horizontal field of view
    /// (`fx = fy = width / 2`), principal point at the centre `(width / 2, height / 2)`, mounted
    /// 1.6 m forward and 1.7 m up, one sample per pixel. At 800 x 600: `fx = fy = 400`.
    pub fn carla_dashboard(width: u32, height: u32) -> Self {
        let f = f64::from(width) / 2.0;
        Self {
            width,
            height,
            fx: f,
            fy: f,
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
            mount: Mount::default(),
            supersample: 1,
        }
    }

    /// The same camera with `n x n` samples per pixel.
    pub fn with_supersample(mut self, n: u32) -> Self {
        self.supersample = n;
        self
    }

    /// Horizontal field of view in degrees, `2 atan(width / (2 fx))`.
    pub fn horizontal_fov_degrees(&self) -> f64 {
        2.0 * (f64::from(self.width) / (2.0 * self.fx))
            .atan()
            .to_degrees()
    }

    /// Checks sizes (`1..=8192` per side, at most 2^26 samples per frame including
    /// supersampling), positive finite focal lengths, finite principal point and mount
    /// (`up > 0`), and `supersample` in `1..=8`.
    pub fn validate(&self) -> Result<(), SceneError> {
        for (field, v) in [("camera.width", self.width), ("camera.height", self.height)] {
            if v == 0 || v > MAX_SIDE {
                return Err(SceneError::invalid(
                    field,
                    v,
                    format!("must be between 1 and {MAX_SIDE} pixels"),
                ));
            }
        }
        if !(1..=8).contains(&self.supersample) {
            return Err(SceneError::invalid(
                "camera.supersample",
                self.supersample,
                "must be between 1 and 8 samples per pixel side",
            ));
        }
        let samples =
            u64::from(self.width) * u64::from(self.height) * u64::from(self.supersample).pow(2);
        if samples > 1 << 26 {
            return Err(SceneError::invalid(
                "camera.width * camera.height * supersample^2",
                samples,
                "at most 2^26 samples per frame; use a smaller image or less supersampling",
            ));
        }
        for (field, v) in [("camera.fx", self.fx), ("camera.fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(SceneError::invalid(field, v, "must be positive and finite"));
            }
        }
        for (field, v) in [
            ("camera.cx", self.cx),
            ("camera.cy", self.cy),
            ("camera.mount.forward", self.mount.forward),
        ] {
            if !v.is_finite() {
                return Err(SceneError::invalid(field, v, "must be finite"));
            }
        }
        if !(self.mount.up.is_finite() && self.mount.up > 0.0) {
            return Err(SceneError::invalid(
                "camera.mount.up",
                self.mount.up,
                "the camera must be above the ground (positive, finite)",
            ));
        }
        Ok(())
    }

    /// Pixels per frame.
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// The camera centre in the world for the vehicle pose `pose` (metres; `z` = mount height).
    pub fn centre(&self, pose: &Pose) -> [f64; 3] {
        let (s, c) = pose.yaw.sin_cos();
        [
            pose.x + self.mount.forward * c,
            pose.y + self.mount.forward * s,
            self.mount.up,
        ]
    }

    /// Projects the world point `p` into pixel coordinates `(u, v)` and its depth, for the
    /// vehicle pose `pose`; `None` if the point is not in front of the camera.
    pub fn project(&self, pose: &Pose, p: [f64; 3]) -> Option<(f64, f64, f64)> {
        let c = self.centre(pose);
        let (s, co) = pose.yaw.sin_cos();
        let d = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
        let z = d[0] * co + d[1] * s;
        if z <= 1e-9 {
            return None;
        }
        let x = d[0] * s - d[1] * co;
        let y = -d[2];
        Some((self.cx + self.fx * x / z, self.cy + self.fy * y / z, z))
    }

    /// Back-projects pixel `(u, v)` at optical-axis depth `depth` into the world.
    pub fn back_project(&self, pose: &Pose, u: f64, v: f64, depth: f64) -> [f64; 3] {
        let c = self.centre(pose);
        let (s, co) = pose.yaw.sin_cos();
        let xn = (u - self.cx) / self.fx;
        let yn = (v - self.cy) / self.fy;
        [
            c[0] + depth * (co + xn * s),
            c[1] + depth * (s - xn * co),
            c[2] - depth * yn,
        ]
    }
}

/// A vehicle pose on the ground plane: position in metres, heading in radians (see the module
/// docs for the axes).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// East (metres).
    pub x: f64,
    /// North (metres).
    pub y: f64,
    /// Heading, radians counter-clockwise from `+x`.
    pub yaw: f64,
}

impl Pose {
    /// A pose from metres and radians.
    pub fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    /// Checks that all three values are finite (`pose.x`, `pose.y`, `pose.yaw`).
    pub fn validate(&self) -> Result<(), SceneError> {
        for (field, v) in [
            ("pose.x", self.x),
            ("pose.y", self.y),
            ("pose.yaw", self.yaw),
        ] {
            if !v.is_finite() {
                return Err(SceneError::invalid(field, v, "must be finite"));
            }
        }
        Ok(())
    }
}

/// Scratch space reused by [`crate::render_into`] (per-column visibility spans and supersampling
/// accumulators), so that rendering a sequence allocates nothing per frame.
#[derive(Debug, Clone, Default)]
pub(crate) struct Scratch {
    pub(crate) spans: Vec<crate::render::Span>,
    pub(crate) span_count: Vec<u16>,
    pub(crate) accum: Vec<f32>,
    pub(crate) preps: Vec<crate::render::Prep>,
}

/// One rendered (or recorded) camera frame.
#[derive(Debug, Clone, Default)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major RGB, 8 bits per channel, `3 * width * height` bytes (row 0 is the top).
    pub rgb: Vec<u8>,
    /// Row-major depth along the optical axis in metres, `width * height` values;
    /// `f32::INFINITY` for sky. With supersampling, the depth of the sample nearest the pixel
    /// centre (depths are not averaged across edges). Empty for recorded frames without depth.
    pub depth: Vec<f32>,
    /// The vehicle pose the frame was taken from.
    pub pose: Pose,
    pub(crate) scratch: Scratch,
}

impl PartialEq for Frame {
    fn eq(&self, other: &Self) -> bool {
        self.width == other.width
            && self.height == other.height
            && self.rgb == other.rgb
            && self.depth.len() == other.depth.len()
            && self
                .depth
                .iter()
                .zip(&other.depth)
                .all(|(a, b)| a.to_bits() == b.to_bits())
            && self.pose == other.pose
    }
}

impl Frame {
    /// An empty frame sized for `camera` (allocates the buffers once).
    pub fn new(camera: &CameraSpec) -> Self {
        let n = camera.pixels();
        Self {
            width: camera.width,
            height: camera.height,
            rgb: vec![0; 3 * n],
            depth: vec![0.0; n],
            pose: Pose::default(),
            scratch: Scratch::default(),
        }
    }

    /// A frame from given pixels (e.g. a decoded recording); `depth` may be empty.
    pub fn from_parts(width: u32, height: u32, rgb: Vec<u8>, depth: Vec<f32>, pose: Pose) -> Self {
        Self {
            width,
            height,
            rgb,
            depth,
            pose,
            scratch: Scratch::default(),
        }
    }

    /// Greyscale, one byte per pixel: `(299 R + 587 G + 114 B + 500) / 1000` (ITU-R BT.601
    /// luma, integer arithmetic, so it is exact and identical everywhere).
    pub fn grey(&self) -> Vec<u8> {
        let mut out = Vec::new();
        self.grey_into(&mut out);
        out
    }

    /// [`Frame::grey`] into a reused buffer.
    pub fn grey_into(&self, out: &mut Vec<u8>) {
        out.clear();
        out.extend(self.rgb.chunks_exact(3).map(|p| {
            let l = 299 * u32::from(p[0]) + 587 * u32::from(p[1]) + 114 * u32::from(p[2]);
            ((l + 500) / 1000) as u8
        }));
    }

    /// The RGB image encoded as PNG.
    pub fn encode_png(&self) -> Result<Vec<u8>, SceneError> {
        encode_png(&self.rgb, self.width, self.height, image::ColorType::Rgb8)
    }

    /// The greyscale image encoded as PNG.
    pub fn encode_grey_png(&self) -> Result<Vec<u8>, SceneError> {
        encode_png(&self.grey(), self.width, self.height, image::ColorType::L8)
    }

    /// The depth map as a NumPy `.npy` file: little-endian `float32`, shape `(height, width)`,
    /// C order, metres along the optical axis, `inf` for sky.
    pub fn encode_depth_npy(&self) -> Vec<u8> {
        // Written by hand: the format is a fixed 10-byte preamble plus a Python-dict header
        // (NumPy's format spec, version 1.0); no crate is needed for one dtype and shape.
        let header = format!(
            "{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}), }}",
            self.height, self.width
        );
        // Preamble (10 bytes) + header + padding + '\n' must be a multiple of 64.
        let unpadded = 10 + header.len() + 1;
        let pad = (64 - unpadded % 64) % 64;
        let hlen = header.len() + pad + 1;
        let mut out = Vec::with_capacity(10 + hlen + 4 * self.depth.len());
        out.extend_from_slice(b"\x93NUMPY\x01\x00");
        out.extend_from_slice(&(hlen as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        out.extend(std::iter::repeat_n(b' ', pad));
        out.push(b'\n');
        for d in &self.depth {
            out.extend_from_slice(&d.to_le_bytes());
        }
        out
    }
}

fn encode_png(
    bytes: &[u8],
    width: u32,
    height: u32,
    color: image::ColorType,
) -> Result<Vec<u8>, SceneError> {
    use image::ImageEncoder;
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    )
    .write_image(bytes, width, height, color)
    .map_err(|e| SceneError::Image {
        path: "<in memory>".into(),
        message: e.to_string(),
    })?;
    Ok(out)
}
