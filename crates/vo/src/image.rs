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
    ///
    /// Weights are in 1/256 (`w = round(256 * fraction)`); the output is
    /// `(sum_ij src_ij wy_i wx_j + 2^15) >> 16`, exact in integers. Each output row is first
    /// interpolated vertically over the whole source row (`u16`: at most 255 * 256; contiguous,
    /// so it vectorises), then horizontally at the output columns.
    #[inline(always)]
    pub fn resize_bilinear(&self, width: usize, height: usize) -> GrayImage {
        let width = width.max(1);
        let height = height.max(1);
        let sx = self.width as f32 / width as f32;
        let sy = self.height as f32 / height as f32;
        let sw = self.width;
        // Horizontal taps once per column: (left index, weight of the right neighbour in 1/256).
        let cols: Vec<(usize, u32)> = (0..width)
            .map(|x| {
                let fx = ((x as f32 + 0.5) * sx - 0.5).max(0.0);
                let x0 = (fx.floor() as usize).min(sw - 1);
                let w = ((fx - x0 as f32) * 256.0).round() as u32;
                (x0, w.min(256))
            })
            .collect();
        let x0s: Vec<u32> = cols.iter().map(|c| c.0 as u32).collect();
        let wxs: Vec<u32> = cols.iter().map(|c| c.1).collect();
        let mut out = vec![0u8; width * height];
        // The vertically interpolated row, `vrow[x] | vrow[x + 1] << 16` (both taps of a column
        // in one load; the right neighbour of the last column is the column itself: border
        // replicated), and the gathered taps per output column.
        let mut vrow = vec![0u16; sw + 1];
        let mut pairs = vec![0u32; sw];
        let mut taps = vec![0u32; width];
        for y in 0..height {
            let fy = ((y as f32 + 0.5) * sy - 0.5).max(0.0);
            let y0 = (fy.floor() as usize).min(self.height - 1);
            let y1 = (y0 + 1).min(self.height - 1);
            let wy = (((fy - y0 as f32) * 256.0).round() as u16).min(256);
            let r0 = &self.data[y0 * sw..(y0 + 1) * sw];
            let r1 = &self.data[y1 * sw..(y1 + 1) * sw];
            for ((v, &a), &b) in vrow[..sw].iter_mut().zip(r0).zip(r1) {
                *v = a as u16 * (256 - wy) + b as u16 * wy;
            }
            vrow[sw] = vrow[sw - 1];
            for ((p, &a), &b) in pairs.iter_mut().zip(&vrow[..sw]).zip(&vrow[1..]) {
                *p = a as u32 | (b as u32) << 16;
            }
            // Gather (scalar), then weigh (vectorised).
            for (t, &x0) in taps.iter_mut().zip(&x0s) {
                *t = pairs[x0 as usize];
            }
            let dst = &mut out[y * width..(y + 1) * width];
            for ((d, &t), &wx) in dst.iter_mut().zip(&taps).zip(&wxs) {
                let (a, b) = (t & 0xffff, t >> 16);
                *d = ((a * (256 - wx) + b * wx + (1 << 15)) >> 16) as u8;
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
    ///
    /// Exact integers: the horizontal pass (at most 255 * 256, `u16`) and the vertical one
    /// (`u32`, rounded by `+ 2^15 >> 16`). The kernel is symmetric, so each pass adds the two
    /// mirrored taps first (4 multiplications instead of 7), and the vertical pass streams over
    /// a ring of 7 horizontally filtered rows (no full-size intermediate image).
    #[inline(always)]
    pub fn gaussian_blur_7(&self) -> GrayImage {
        const K: [u32; 7] = GAUSS7;
        let (w, h) = (self.width, self.height);
        let clamp = |i: isize, n: usize| i.clamp(0, n as isize - 1) as usize;
        let mut out = vec![0u8; w * h];
        // ring[r % 8] holds the horizontal pass of row r.
        let mut ring = vec![vec![0u16; w]; 8];
        let mut done = 0usize; // rows 0..done are in the ring (the last 8 of them)
        for y in 0..h {
            let last = (y + 3).min(h - 1);
            while done <= last {
                let src = &self.data[done * w..(done + 1) * w];
                let dst = &mut ring[done % 8][..];
                if w > 6 {
                    // Tap pairs over shifted slices (vectorises on 16-bit lanes).
                    let n = w - 6;
                    let inner = &mut dst[3..3 + n];
                    for (d, &v) in inner.iter_mut().zip(&src[3..3 + n]) {
                        *d = v as u16 * K[3] as u16;
                    }
                    for k in 0..3 {
                        let (l, r) = (&src[k..k + n], &src[6 - k..6 - k + n]);
                        for ((d, &a), &b) in inner.iter_mut().zip(l).zip(r) {
                            *d += (a as u16 + b as u16) * K[k] as u16;
                        }
                    }
                }
                for x in (0..w.min(3)).chain(w.saturating_sub(3).max(3.min(w))..w) {
                    dst[x] = (0..7)
                        .map(|k| src[clamp(x as isize + k as isize - 3, w)] as u32 * K[k])
                        .sum::<u32>() as u16;
                }
                done += 1;
            }
            let r = |k: usize| &ring[clamp(y as isize + k as isize - 3, h) % 8][..w];
            let (t0, t1, t2, t3, t4, t5, t6) = (r(0), r(1), r(2), r(3), r(4), r(5), r(6));
            let dst = &mut out[y * w..(y + 1) * w];
            // Mirrored pairs first (zipped slices: no bounds checks, vectorises).
            let pairs = t0
                .iter()
                .zip(t6)
                .zip(t1.iter().zip(t5))
                .zip(t2.iter().zip(t4));
            for ((d, &c), (((&a0, &a6), (&a1, &a5)), (&a2, &a4))) in
                dst.iter_mut().zip(t3).zip(pairs)
            {
                let acc = (1 << 15)
                    + (a0 as u32 + a6 as u32) * K[0]
                    + (a1 as u32 + a5 as u32) * K[1]
                    + (a2 as u32 + a4 as u32) * K[2]
                    + c as u32 * K[3];
                *d = (acc >> 16) as u8;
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
