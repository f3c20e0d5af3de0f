//! A minimal 8-bit grayscale image (row-major) with the two filters ORB needs: bilinear
//! resampling (the scale pyramid) and a 7x7 Gaussian blur (sigma 2, smoothing before BRIEF).

use crate::error::VoError;

/// An 8-bit grayscale image, row-major, `data[y * width + x]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GrayImage {
    width: usize,
    height: usize,
    data: Vec<u8>,
}

impl GrayImage {
    /// Wraps a buffer of `width * height` values.
    pub fn new(width: usize, height: usize, data: Vec<u8>) -> Result<Self, VoError> {
        if data.len() != width * height {
            return Err(VoError::ImageSize {
                what: "grayscale image",
                width,
                height,
                channels: 1,
                expected: width * height,
                got: data.len(),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Luma (ITU-R BT.601 weights `0.299, 0.587, 0.114`, in fixed point) of an interleaved RGB
    /// buffer of `3 * width * height` bytes.
    pub fn from_rgb(width: usize, height: usize, rgb: &[u8]) -> Result<Self, VoError> {
        if rgb.len() != 3 * width * height {
            return Err(VoError::ImageSize {
                what: "RGB image",
                width,
                height,
                channels: 3,
                expected: 3 * width * height,
                got: rgb.len(),
            });
        }
        let data = rgb
            .chunks_exact(3)
            .map(|p| ((p[0] as u32 * 77 + p[1] as u32 * 150 + p[2] as u32 * 29 + 128) >> 8) as u8)
            .collect();
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The pixels, row-major.
    pub fn as_slice(&self) -> &[u8] {
        &self.data
    }

    /// The pixel at column `x`, row `y` (panics outside the image, like slice indexing).
    #[inline]
    pub fn get(&self, x: usize, y: usize) -> u8 {
        self.data[y * self.width + x]
    }

    /// Bilinear resampling to `width x height` (pixel centres aligned, as OpenCV's
    /// `INTER_LINEAR`: source coordinate `(x + 0.5) * sx - 0.5`). Both sizes must be >= 1.
    #[inline(always)]
    pub fn resize_bilinear(&self, width: usize, height: usize) -> GrayImage {
        let width = width.max(1);
        let height = height.max(1);
        let sx = self.width as f32 / width as f32;
        let sy = self.height as f32 / height as f32;
        // Horizontal taps once per column: (left index, weight of the right neighbour in 1/256).
        let cols: Vec<(usize, u32)> = (0..width)
            .map(|x| {
                let fx = ((x as f32 + 0.5) * sx - 0.5).max(0.0);
                let x0 = (fx.floor() as usize).min(self.width - 1);
                let w = ((fx - x0 as f32) * 256.0).round() as u32;
                (x0, w.min(256))
            })
            .collect();
        let mut out = vec![0u8; width * height];
        // Horizontally interpolated source rows, each computed once: a downscale by less than
        // 2 reads every source row for about two output rows. `rows[k]` holds source row
        // `tags[k]`.
        let mut rows = [vec![0u32; width], vec![0u32; width]];
        let mut tags = [usize::MAX; 2];
        let sw = self.width;
        let hrow = |src: &[u8], dst: &mut [u32]| {
            for (d, &(x0, wx)) in dst.iter_mut().zip(&cols) {
                let x1 = (x0 + 1).min(sw - 1);
                *d = src[x0] as u32 * (256 - wx) + src[x1] as u32 * wx;
            }
        };
        for y in 0..height {
            let fy = ((y as f32 + 0.5) * sy - 0.5).max(0.0);
            let y0 = (fy.floor() as usize).min(self.height - 1);
            let y1 = (y0 + 1).min(self.height - 1);
            let wy = (((fy - y0 as f32) * 256.0).round() as u32).min(256);
            for want in [y0, y1] {
                if !tags.contains(&want) {
                    // Replace the row that is not the other one needed now.
                    let k = if tags[0] == y0 || tags[0] == y1 { 1 } else { 0 };
                    hrow(&self.data[want * sw..(want + 1) * sw], &mut rows[k]);
                    tags[k] = want;
                }
            }
            let k0 = if tags[0] == y0 { 0 } else { 1 };
            let k1 = if tags[k0 ^ 1] == y1 { k0 ^ 1 } else { k0 };
            let (row0, row1) = (&rows[k0], &rows[k1]);
            let dst = &mut out[y * width..(y + 1) * width];
            for ((d, &a), &b) in dst.iter_mut().zip(row0).zip(row1) {
                *d = ((a * (256 - wy) + b * wy + (1 << 15)) >> 16) as u8;
            }
        }
        GrayImage {
            width,
            height,
            data: out,
        }
    }

    /// 7x7 Gaussian blur with `sigma = 2` (separable, fixed-point weights summing to 2^8 per
    /// pass, borders replicated): the smoothing ORB applies before comparing BRIEF pairs.
    #[inline(always)]
    pub fn gaussian_blur_7(&self) -> GrayImage {
        // Weights exp(-k^2 / 8), k = -3..3, scaled so they sum to 256.
        const K: [u32; 7] = GAUSS7;
        let (w, h) = (self.width, self.height);
        let clamp = |i: isize, n: usize| i.clamp(0, n as isize - 1) as usize;
        // Horizontal pass into u32 rows (<= 255 * 256).
        let mut tmp = vec![0u32; w * h];
        for y in 0..h {
            let src = &self.data[y * w..(y + 1) * w];
            let dst = &mut tmp[y * w..(y + 1) * w];
            if w > 6 {
                // Tap by tap over slices (vectorises).
                for (k, &kw) in K.iter().enumerate() {
                    for (d, &v) in dst[3..w - 3].iter_mut().zip(&src[k..w - 6 + k]) {
                        *d += v as u32 * kw;
                    }
                }
            }
            for x in (0..w.min(3)).chain(w.saturating_sub(3).max(3.min(w))..w) {
                dst[x] = (0..7)
                    .map(|k| src[clamp(x as isize + k as isize - 3, w)] as u32 * K[k])
                    .sum();
            }
        }
        // Vertical pass, row by row (slices: the inner loop vectorises), <= 255 * 2^16.
        let mut out = vec![0u8; w * h];
        let mut acc = vec![0u32; w];
        for y in 0..h {
            acc.iter_mut().for_each(|a| *a = 1 << 15);
            for (k, &kw) in K.iter().enumerate() {
                let r = clamp(y as isize + k as isize - 3, h);
                for (a, &v) in acc.iter_mut().zip(&tmp[r * w..(r + 1) * w]) {
                    *a += v * kw;
                }
            }
            for (d, &a) in out[y * w..(y + 1) * w].iter_mut().zip(&acc) {
                *d = (a >> 16) as u8;
            }
        }
        GrayImage {
            width: w,
            height: h,
            data: out,
        }
    }
}

/// The 7-tap Gaussian (sigma 2) in 1/256: `exp(-k^2 / 8)` normalised, rounded, summing to 256.
const GAUSS7: [u32; 7] = [18, 33, 49, 56, 49, 33, 18];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blur_preserves_a_constant_image() {
        let img = GrayImage::new(20, 10, vec![137; 200]).unwrap();
        assert!(img.gaussian_blur_7().as_slice().iter().all(|&v| v == 137));
        let r = img.resize_bilinear(13, 7);
        assert_eq!((r.width(), r.height()), (13, 7));
        assert!(r.as_slice().iter().all(|&v| v == 137));
    }

    #[test]
    fn gaussian_weights_sum_to_one_in_fixed_point() {
        // The integer weights must be the normalised Gaussian exp(-k^2/8) to within rounding.
        let w: Vec<f64> = (-3..=3)
            .map(|k: i32| (-(k * k) as f64 / 8.0).exp())
            .collect();
        let s: f64 = w.iter().sum();
        assert_eq!(GAUSS7.iter().sum::<u32>(), 256);
        for (a, b) in w.iter().zip(GAUSS7) {
            assert!((a / s * 256.0 - b as f64).abs() < 1.0);
        }
    }

    #[test]
    fn resize_of_a_ramp_is_a_ramp() {
        // A horizontal ramp v = 2x resampled by 1/2 samples the ramp at source x = 2x' + 0.5.
        let w = 64;
        let data: Vec<u8> = (0..w * 4).map(|i| (2 * (i % w)) as u8).collect();
        let img = GrayImage::new(w, 4, data).unwrap();
        let r = img.resize_bilinear(32, 2);
        for x in 1..31 {
            let expect = 2.0 * (2.0 * x as f64 + 0.5);
            assert!(
                (r.get(x, 1) as f64 - expect).abs() <= 1.0,
                "x {x}: {}",
                r.get(x, 1)
            );
        }
    }

    #[test]
    fn wrong_sizes_are_typed_errors() {
        assert!(matches!(
            GrayImage::new(3, 3, vec![0; 8]),
            Err(VoError::ImageSize {
                expected: 9,
                got: 8,
                ..
            })
        ));
        assert!(GrayImage::from_rgb(2, 2, &[0; 11]).is_err());
    }
}
