//! ORB features as ORB-SLAM extracts them (Mur-Artal et al.; Rublee et al. 2011): a scale
//! pyramid, FAST-9 corners with a per-cell fallback threshold, keypoints spread over each level,
//! orientation by intensity centroid, steered BRIEF (256 bits) on the smoothed level.
//!
//! Steps, for an image of `W x H` and `n_features` keypoints:
//!
//! 1. **Pyramid**: level `l` has scale `s_l = scale_factor^l` and size `round(W / s_l) x
//!    round(H / s_l)`, resampled bilinearly from level `l - 1`; level `l` is asked for
//!    `n_l = n_features (1 - f) f^l / (1 - f^L)` keypoints, `f = 1 / scale_factor`.
//! 2. **FAST-9**: a pixel `c` is a corner at threshold `t` when 9 contiguous pixels of the
//!    radius-3 Bresenham circle are all brighter than `c + t` or all darker than `c - t`. The
//!    level is cut into cells of `cell_size` pixels; each cell is searched at `fast_threshold`
//!    and, if it yields no corner, again at `fast_min_threshold` (texture-poor cells still give
//!    keypoints). Corners are scored by the FAST score (the largest `t` at which they remain
//!    corners) and non-maxima in 3x3 are suppressed.
//! 3. **Distribution**: the level is cut into about `n_l` square buckets; the strongest corner
//!    of every bucket is kept first, then the second strongest of every bucket, and so on until
//!    `n_l` are kept (a grid variant of ORB-SLAM's quadtree: the same effect, keypoints spread
//!    over the whole image instead of piling up on the most textured region).
//! 4. **Orientation**: `theta = atan2(m01, m10)` with the moments `m_pq = sum x^p y^q I(x, y)`
//!    over the disc of radius 15 around the keypoint (intensity centroid).
//! 5. **Descriptor**: the level is smoothed by a 7x7 Gaussian (sigma 2); bit `i` is
//!    `I(R(theta) a_i) < I(R(theta) b_i)` for the 256 point pairs `(a_i, b_i)` of a fixed
//!    pattern (drawn once from an isotropic Gaussian with sigma `31/5`, clipped to `[-13, 13]`,
//!    by a ChaCha8 generator with seed [`PATTERN_SEED`]), rotated by the keypoint's angle.
//!
//! Keypoint coordinates are reported at level 0 (`x_0 = (x_l + 0.5) W_0 / W_l - 0.5`, pixel
//! centres at integers, as the resampling aligns them).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::descriptor::Descriptor;
use crate::error::{check_positive, VoError};
use crate::image::GrayImage;

/// Seed of the ChaCha8 generator that draws the BRIEF test pattern (fixed: descriptors of two
/// runs, or of the database and a query, are comparable only with the same pattern).
pub const PATTERN_SEED: u64 = 0x0_5eed_b41e_f000;

/// Pixels kept clear of each level's border (the steered pattern reaches radius
/// `13 sqrt 2 < 19`, the orientation disc radius 15).
pub const EDGE_THRESHOLD: usize = 19;

/// Radius of the orientation disc.
const HALF_PATCH: i32 = 15;

/// Radius of the neighbourhood the steered BRIEF pattern reaches (`13 sqrt 2`, rounded down).
const PATCH_RADIUS: usize = 18;
/// Row stride of the copied BRIEF neighbourhood.
const PATCH_STRIDE: usize = 40;
/// Size of the BRIEF scratch patch (a power of two >= 37 rows * 40).
const PATCH_LEN: usize = 2048;

/// ORB settings (defaults: the values of the authors' follow-up code, ORB-SLAM's pyramid).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OrbSettings {
    /// Keypoints per image (default 3500).
    pub n_features: usize,
    /// Pyramid scale step (default 1.2).
    pub scale_factor: f64,
    /// Pyramid levels (default 8).
    pub n_levels: usize,
    /// FAST threshold tried first in every cell (default 15).
    pub fast_threshold: u8,
    /// FAST threshold for cells without a corner at `fast_threshold` (default 5).
    pub fast_min_threshold: u8,
    /// Side of the FAST cells in pixels of the level (default 30).
    pub cell_size: usize,
}

impl Default for OrbSettings {
    fn default() -> Self {
        Self {
            n_features: 3500,
            scale_factor: 1.2,
            n_levels: 8,
            fast_threshold: 15,
            fast_min_threshold: 5,
            cell_size: 30,
        }
    }
}

impl OrbSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), VoError> {
        if self.n_features == 0 {
            return Err(VoError::InvalidParameter {
                name: "n_features",
                value: 0.0,
                expected: "an integer >= 1",
            });
        }
        check_positive("scale_factor", self.scale_factor - 1.0).map_err(|_| {
            VoError::InvalidParameter {
                name: "scale_factor",
                value: self.scale_factor,
                expected: "a finite number > 1",
            }
        })?;
        if self.n_levels == 0 || self.n_levels > 32 {
            return Err(VoError::InvalidParameter {
                name: "n_levels",
                value: self.n_levels as f64,
                expected: "an integer in 1..=32",
            });
        }
        if self.fast_threshold == 0 || self.fast_min_threshold == 0 {
            return Err(VoError::InvalidParameter {
                name: "fast_threshold",
                value: self.fast_threshold.min(self.fast_min_threshold) as f64,
                expected: "thresholds >= 1",
            });
        }
        if self.fast_min_threshold > self.fast_threshold {
            return Err(VoError::InvalidParameter {
                name: "fast_min_threshold",
                value: self.fast_min_threshold as f64,
                expected: "a value <= fast_threshold",
            });
        }
        if self.cell_size < 8 {
            return Err(VoError::InvalidParameter {
                name: "cell_size",
                value: self.cell_size as f64,
                expected: "an integer >= 8",
            });
        }
        Ok(())
    }

    /// Scale of each level, `scale_factor^l`.
    pub fn scales(&self) -> Vec<f64> {
        (0..self.n_levels)
            .map(|l| self.scale_factor.powi(l as i32))
            .collect()
    }

    /// Keypoints asked of each level: a geometric series in `1 / scale_factor` summing to
    /// `n_features` (the last level takes the remainder).
    pub fn features_per_level(&self) -> Vec<usize> {
        let f = 1.0 / self.scale_factor;
        let l = self.n_levels;
        let mut per = vec![0usize; l];
        let mut want = self.n_features as f64 * (1.0 - f) / (1.0 - f.powi(l as i32));
        let mut sum = 0;
        for slot in per.iter_mut().take(l - 1) {
            *slot = want.round() as usize;
            sum += *slot;
            want *= f;
        }
        per[l - 1] = self.n_features.saturating_sub(sum);
        per
    }
}

/// One keypoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Keypoint {
    /// Column at level 0 (pixel centres at integers).
    pub x: f32,
    /// Row at level 0.
    pub y: f32,
    /// Orientation in radians (image axes: x right, y down).
    pub angle: f32,
    /// FAST score.
    pub response: f32,
    /// Pyramid level it was detected at.
    pub octave: u8,
}

/// The keypoints and descriptors of one image (same order).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Features {
    /// Keypoints.
    pub keypoints: Vec<Keypoint>,
    /// Their descriptors.
    pub descriptors: Vec<Descriptor>,
}

impl Features {
    /// Number of features.
    pub fn len(&self) -> usize {
        self.keypoints.len()
    }

    /// `true` without features.
    pub fn is_empty(&self) -> bool {
        self.keypoints.is_empty()
    }
}

/// An ORB extractor: the settings plus the precomputed test pattern and disc bounds.
#[derive(Debug, Clone)]
pub struct OrbExtractor {
    settings: OrbSettings,
    pattern: Vec<[i8; 4]>,
    /// The pattern's points `a_0, b_0, a_1, b_1, ...`: x coordinates.
    pattern_x: Vec<i32>,
    /// Their y coordinates.
    pattern_y: Vec<i32>,
    /// `disc_mask[v][k]`: -1 (all bits) where column offset `u = k - 15` lies in the
    /// orientation disc at row offset `v` (`|u| <= umax(v)`), else 0; `k` = 31 is outside.
    disc_mask: [[i16; 32]; 16],
    /// `disc_v[v][k]`: `v` inside the disc, else 0 (the `y` weight of `m01`).
    disc_v: [[i16; 32]; 16],
}

/// The 16 offsets of the radius-3 Bresenham circle, clockwise from the top.
const CIRCLE: [(i32, i32); 16] = [
    (0, -3),
    (1, -3),
    (2, -2),
    (3, -1),
    (3, 0),
    (3, 1),
    (2, 2),
    (1, 3),
    (0, 3),
    (-1, 3),
    (-2, 2),
    (-3, 1),
    (-3, 0),
    (-3, -1),
    (-2, -2),
    (-1, -3),
];

/// `true` if the 16-bit circular mask holds 9 contiguous set bits.
#[inline]
fn has_arc9(mask: u32) -> bool {
    let m = mask | (mask << 16);
    let a = m & (m >> 1); // runs of 2
    let b = a & (a >> 2); // runs of 4
    let c = b & (b >> 4); // runs of 8
    (c & (m >> 8)) != 0 // runs of 9
}

impl OrbExtractor {
    /// An extractor for `settings` (validated).
    pub fn new(settings: OrbSettings) -> Result<Self, VoError> {
        settings.validate()?;
        let pattern = brief_pattern(PATTERN_SEED);
        let pts = || pattern.iter().flat_map(|p| [(p[0], p[1]), (p[2], p[3])]);
        Ok(Self {
            settings,
            pattern_x: pts().map(|q| q.0 as i32).collect(),
            pattern_y: pts().map(|q| q.1 as i32).collect(),
            pattern,
            disc_mask: disc_weights(HALF_PATCH, |_| -1),
            disc_v: disc_weights(HALF_PATCH, |v| v as i16),
        })
    }

    /// The settings.
    pub fn settings(&self) -> &OrbSettings {
        &self.settings
    }

    /// The 256 test pairs `[ax, ay, bx, by]` (unrotated).
    pub fn pattern(&self) -> &[[i8; 4]] {
        &self.pattern
    }

    /// The image pyramid (level 0 is the image itself).
    #[inline(always)]
    pub fn pyramid(&self, image: &GrayImage) -> Vec<GrayImage> {
        let scales = self.settings.scales();
        let mut levels = Vec::with_capacity(scales.len());
        levels.push(image.clone());
        for &s in &scales[1..] {
            let w = (image.width() as f64 / s).round() as usize;
            let h = (image.height() as f64 / s).round() as usize;
            if w < 2 * EDGE_THRESHOLD + 8 || h < 2 * EDGE_THRESHOLD + 8 {
                break;
            }
            let prev = levels.last().expect("level 0 is present");
            levels.push(prev.resize_bilinear(w, h));
        }
        levels
    }

    /// Detects keypoints and computes their descriptors.
    ///
    /// On x86-64 CPUs with AVX2 the same code is compiled a second time with AVX2 enabled and
    /// chosen at run time (the pyramid, FAST pass, blur and pattern rotation vectorise twice as
    /// wide). The result is bit-identical on both paths: the integer code is exact, and the
    /// floating-point operations are the same (Rust never contracts `a * b + c` into an FMA).
    pub fn extract(&self, image: &GrayImage) -> Result<Features, VoError> {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2 (checked just above), the only requirement of
                // the target-feature function; it is otherwise ordinary safe code.
                return unsafe { self.extract_avx2(image) };
            }
        }
        self.extract_impl(image)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn extract_avx2(&self, image: &GrayImage) -> Result<Features, VoError> {
        self.extract_impl(image)
    }

    /// [`OrbExtractor::extract`] without the dispatch (also the reference of the tests).
    #[inline(always)]
    pub fn extract_impl(&self, image: &GrayImage) -> Result<Features, VoError> {
        let min = 2 * EDGE_THRESHOLD + 8;
        if image.width() < min || image.height() < min {
            return Err(VoError::ImageTooSmall {
                width: image.width(),
                height: image.height(),
                min,
            });
        }
        let pyramid = self.pyramid(image);
        let per_level = self.settings.features_per_level();
        let mut out = Features::default();
        let mut patch = [0u8; PATCH_LEN];
        for (level, img) in pyramid.iter().enumerate() {
            let corners = self.detect_level(img);
            let kept = distribute(corners, img.width(), img.height(), per_level[level]);
            if kept.is_empty() {
                continue;
            }
            let blurred = img.gaussian_blur_7();
            // Level pixel centre x_l sits at (x_l + 0.5) W_0 / W_l - 0.5 in level 0 (the
            // resampling aligns pixel centres; sizes are rounded, so the actual ratio is used).
            let sx = image.width() as f32 / img.width() as f32;
            let sy = image.height() as f32 / img.height() as f32;
            for c in kept {
                let angle = self.intensity_centroid_angle(img, c.x, c.y);
                let d = self.describe(&blurred, c.x, c.y, angle, &mut patch);
                out.keypoints.push(Keypoint {
                    x: (c.x as f32 + 0.5) * sx - 0.5,
                    y: (c.y as f32 + 0.5) * sy - 0.5,
                    angle,
                    response: c.score as f32,
                    octave: level as u8,
                });
                out.descriptors.push(d);
            }
        }
        Ok(out)
    }

    /// FAST-9 corners of one level with the per-cell fallback threshold, scored and 3x3
    /// non-maximum suppressed, inside `[EDGE_THRESHOLD, size - EDGE_THRESHOLD)`.
    #[inline(always)]
    fn detect_level(&self, img: &GrayImage) -> Vec<Corner> {
        let (w, h) = (img.width(), img.height());
        let (x0, x1) = (EDGE_THRESHOLD, w - EDGE_THRESHOLD);
        let (y0, y1) = (EDGE_THRESHOLD, h - EDGE_THRESHOLD);
        let cell = self.settings.cell_size;
        let ncx = (x1 - x0).div_ceil(cell);
        let ncy = (y1 - y0).div_ceil(cell);
        // Score map (0 = not a corner) for the suppression.
        let mut score = vec![0u8; w * h];
        let mut cands: Vec<(usize, usize)> = Vec::new();
        let offsets: [isize; 16] =
            std::array::from_fn(|i| CIRCLE[i].1 as isize * w as isize + CIRCLE[i].0 as isize);
        let data = img.as_slice();
        let mut cell_has = vec![false; ncx * ncy];
        let t = self.settings.fast_threshold;
        let mut row_cands = Vec::with_capacity(w);
        for y in y0..y1 {
            fast_row(data, w, y, (x0, x1), (x0, x1), t, &offsets, &mut row_cands);
            for &(x, s) in &row_cands {
                score[y * w + x] = s;
                cands.push((x, y));
                cell_has[((y - y0) / cell) * ncx + (x - x0) / cell] = true;
            }
        }
        let tmin = self.settings.fast_min_threshold;
        if tmin < t {
            // Runs of consecutive cells without a corner are scanned row by row in one pass
            // each (fewer, longer rows); the candidates are then appended cell by cell, each
            // cell's in raster order, as a scan cell by cell would give them.
            let mut per_cell: Vec<Vec<(usize, usize)>> = Vec::new();
            for cy in 0..ncy {
                let (ya, yb) = (y0 + cy * cell, (y0 + (cy + 1) * cell).min(y1));
                let mut cx = 0;
                while cx < ncx {
                    if cell_has[cy * ncx + cx] {
                        cx += 1;
                        continue;
                    }
                    let first = cx;
                    while cx < ncx && !cell_has[cy * ncx + cx] {
                        cx += 1;
                    }
                    let (xa, xb) = (x0 + first * cell, (x0 + cx * cell).min(x1));
                    per_cell.resize_with(cx - first, Vec::new);
                    per_cell.iter_mut().for_each(Vec::clear);
                    for y in ya..yb {
                        fast_row(
                            data,
                            w,
                            y,
                            (xa, xb),
                            (x0, x1),
                            tmin,
                            &offsets,
                            &mut row_cands,
                        );
                        for &(x, s) in &row_cands {
                            score[y * w + x] = s;
                            per_cell[(x - xa) / cell].push((x, y));
                        }
                    }
                    for c in &per_cell[..cx - first] {
                        cands.extend_from_slice(c);
                    }
                }
            }
        }
        // 3x3 non-maximum suppression (ties: keep the first in raster order).
        let mut corners = Vec::with_capacity(cands.len() / 2);
        for &(x, y) in &cands {
            let s = score[y * w + x];
            let mut is_max = true;
            'n: for dy in -1isize..=1 {
                for dx in -1isize..=1 {
                    if dx == 0 && dy == 0 {
                        continue;
                    }
                    let j = ((y as isize + dy) as usize) * w + (x as isize + dx) as usize;
                    let sj = score[j];
                    let earlier = dy < 0 || (dy == 0 && dx < 0);
                    if sj > s || (sj == s && earlier) {
                        is_max = false;
                        break 'n;
                    }
                }
            }
            if is_max {
                corners.push(Corner {
                    x: x as u16,
                    y: y as u16,
                    score: s,
                });
            }
        }
        corners
    }

    /// Intensity-centroid orientation at `(x, y)` of `img` (radians).
    ///
    /// Every disc row is read as 32 pixels (`u = -15..=16`) and masked, so the row loop has a
    /// fixed length and vectorises on 16-bit lanes; the sums are exact integers:
    /// `S_u = sum_v I(u, v)` over the disc's rows at column `u` (at most 31 * 255, fits
    /// `i16`) and `T_u = sum_v v (I(u, v) - I(u, -v))` (at most 120 * 255), then
    /// `m10 = sum_u u S_u`, `m01 = sum_u T_u` in `i32`.
    #[inline(always)]
    fn intensity_centroid_angle(&self, img: &GrayImage, x: u16, y: u16) -> f32 {
        let w = img.width();
        let data = img.as_slice();
        let h = HALF_PATCH as usize;
        // Columns x - 15 ..= x + 16: x + 16 < width - EDGE_THRESHOLD + 16 < width.
        let base = y as usize * w + x as usize - h;
        let mut s = [0i16; 32];
        let mut t = [0i16; 32];
        let mid: &[u8; 32] = data[base..base + 32].try_into().expect("32 pixels");
        for ((sk, &p), &m) in s.iter_mut().zip(mid).zip(&self.disc_mask[0]) {
            *sk = p as i16 & m;
        }
        for v in 1..=h {
            let plus: &[u8; 32] = data[base + v * w..base + v * w + 32]
                .try_into()
                .expect("32 pixels");
            let minus: &[u8; 32] = data[base - v * w..base - v * w + 32]
                .try_into()
                .expect("32 pixels");
            let (mask, wv) = (&self.disc_mask[v], &self.disc_v[v]);
            for k in 0..32 {
                let (a, b) = (plus[k] as i16, minus[k] as i16);
                s[k] += (a + b) & mask[k];
                t[k] += (a - b) * wv[k];
            }
        }
        let mut m10 = 0i32;
        let mut m01 = 0i32;
        for (k, (&sk, &tk)) in s.iter().zip(&t).enumerate() {
            m10 += (k as i32 - HALF_PATCH) * sk as i32;
            m01 += tk as i32;
        }
        (m01 as f32).atan2(m10 as f32)
    }

    /// Steered BRIEF at `(x, y)` of the smoothed level. `patch` is scratch space for the
    /// keypoint's 37 x 37 neighbourhood (rows at a stride of [`PATCH_STRIDE`]).
    #[inline(always)]
    fn describe(
        &self,
        blurred: &GrayImage,
        x: u16,
        y: u16,
        angle: f32,
        patch: &mut [u8; PATCH_LEN],
    ) -> Descriptor {
        let w = blurred.width();
        let data = blurred.as_slice();
        // The rotated pattern stays within 18 pixels of the keypoint (|p| <= 13 sqrt 2 < 18.4,
        // rounded), and the keypoint is EDGE_THRESHOLD = 19 pixels inside the level: copy the
        // 37 x 37 neighbourhood, so that the 512 look-ups below index a fixed-size array (a
        // mask instead of a bounds check).
        const R: usize = PATCH_RADIUS;
        for (r, row) in patch
            .chunks_exact_mut(PATCH_STRIDE)
            .take(2 * R + 1)
            .enumerate()
        {
            let s = (y as usize + r - R) * w + x as usize - R;
            row[..2 * R + 1].copy_from_slice(&data[s..s + 2 * R + 1]);
        }
        let (sn, cs) = angle.sin_cos();
        // The 512 rotated offsets in one pass over the pattern's coordinates (structure of
        // arrays, integer arithmetic: the rotation vectorises). Fixed point with 16 fraction
        // bits: `round(px cos - py sin)` as `(px C - py S + 2^15) >> 16` with
        // `C = round(2^16 cos)`; the rotated offset is within 1/2^12 of the exact one, so
        // it rounds differently only within that distance of a half-pixel.
        let (cq, sq) = ((cs * 65536.0).round() as i32, (sn * 65536.0).round() as i32);
        let centre = (R * PATCH_STRIDE + R) as i32;
        let mut idx = [0i32; 512];
        for ((o, &px), &py) in idx.iter_mut().zip(&self.pattern_x).zip(&self.pattern_y) {
            let rx = (px * cq - py * sq + 32768) >> 16;
            let ry = (px * sq + py * cq + 32768) >> 16;
            *o = centre + ry * PATCH_STRIDE as i32 + rx;
        }
        // Eight tests per byte (constant shifts), bytes little-endian into the words: bit i
        // lands in word i / 64 at position i % 64. Offsets are in [0, 37 * 40), so the mask
        // changes none of them.
        let at = |o: i32| patch[o as usize & (PATCH_LEN - 1)];
        let mut bytes = [0u8; 32];
        for (byte, ab) in bytes.iter_mut().zip(idx.chunks_exact(16)) {
            let mut v = 0u8;
            for j in 0..8 {
                v |= ((at(ab[2 * j]) < at(ab[2 * j + 1])) as u8) << j;
            }
            *byte = v;
        }
        Descriptor(std::array::from_fn(|k| {
            u64::from_le_bytes(bytes[8 * k..8 * k + 8].try_into().expect("8 bytes"))
        }))
    }
}

#[derive(Debug, Clone, Copy)]
struct Corner {
    x: u16,
    y: u16,
    score: u8,
}

/// Candidates of row `y` in `[xa, xb)`: pixels passing the even-point test, then the full arc
/// test. A 9-arc of the 16-pixel circle contains 4 or 5 consecutive even positions
/// (`0, 2, ..., 14`), so a corner has 4 cyclically consecutive even pixels all beyond the
/// threshold on the same side; testing that first is necessary, not sufficient, and discards
/// most pixels with 8 row-slice comparisons per side. Written as plain slice arithmetic so the
/// test vectorises; the survivors are found 8 flags at a time.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn fast_row(
    data: &[u8],
    w: usize,
    y: usize,
    (xa, xb): (usize, usize),
    (lo, hi): (usize, usize),
    t: u8,
    offsets: &[isize; 16],
    out: &mut Vec<(usize, u8)>,
) {
    out.clear();
    // The 64-pixel window starting at column `s`: the centre row and the 8 even circle
    // positions 0, 2, ..., 14 (see `CIRCLE`), clockwise from the top.
    const RING: [(isize, isize); 9] = [
        (0, 0),
        (0, -3),
        (2, -2),
        (3, 0),
        (2, 2),
        (0, 3),
        (-2, 2),
        (-3, 0),
        (-2, -2),
    ];
    let window = |s: usize| -> [&[u8; CHUNK]; 9] {
        RING.map(|(dx, dy)| {
            let i = ((y as isize + dy) * w as isize + s as isize + dx) as usize;
            data[i..i + CHUNK].try_into().expect("a full window")
        })
    };
    const CHUNK: usize = 64;
    let mut start = xa;
    while start < xb {
        let end = (start + CHUNK).min(xb);
        // A full window inside the level's detection band `[lo, hi)` that covers
        // `[start, end)` (pixels outside the segment are tested and dropped); a band narrower
        // than 64 pixels (tiny levels only) is copied into a padded window.
        let s = if start + CHUNK <= hi {
            start
        } else {
            hi.saturating_sub(CHUNK)
        };
        let full = s >= lo && s + CHUNK <= hi;
        let s = if full { s } else { start };
        let flags = if full {
            let win = window(s);
            even_test(win[0], std::array::from_fn(|j| win[j + 1]), t)
        } else {
            let len = end - start;
            let mut pad = [[0u8; CHUNK]; 9];
            for (p, (dx, dy)) in pad.iter_mut().zip(RING) {
                let i = ((y as isize + dy) * w as isize + s as isize + dx) as usize;
                p[..len].copy_from_slice(&data[i..i + len]);
            }
            even_test(&pad[0], std::array::from_fn(|j| &pad[j + 1]), t)
        };
        // Window columns [k0, k1) are the segment's pixels [start, end).
        let (k0, k1) = (start - s, end - s);
        let keep = |b: usize| {
            if b >= 8 {
                u64::MAX
            } else {
                (1u64 << (8 * b)) - 1
            }
        };
        for g in k0 / 8..k1.div_ceil(8) {
            let bytes: [u8; 8] = flags[8 * g..8 * g + 8].try_into().expect("8 flags");
            let mut bits = u64::from_le_bytes(bytes);
            if bits == 0 {
                continue;
            }
            bits &= keep(k1 - 8 * g) & !keep(k0.saturating_sub(8 * g));
            while bits != 0 {
                let byte = bits.trailing_zeros() / 8;
                bits &= !(0xff << (8 * byte));
                let x = s + 8 * g + byte as usize;
                if let Some(score) = corner_score(data, y * w + x, offsets, t) {
                    out.push((x, score));
                }
            }
        }
        start = end;
    }
}

/// The even-point test of [`fast_row`] on 64 pixels: flag `k` is non-zero when 4 cyclically
/// consecutive of the even circle pixels `ev[0..8][k]` are all brighter than `c[k] + t` or all
/// darker than `c[k] - t`. With saturating differences `ev - (c + t)` (positive iff brighter)
/// and `(c - t) - ev` (positive iff darker), "all 4 positive" is "their minimum positive":
/// minima of consecutive pairs, then of pairs of pairs, then the maximum over the 8 starts.
#[inline(always)]
fn even_test(c: &[u8; 64], ev: [&[u8; 64]; 8], t: u8) -> [u8; 64] {
    let mut flags = [0u8; 64];
    for k in 0..64 {
        let hi = c[k].saturating_add(t);
        let lo = c[k].saturating_sub(t);
        let b: [u8; 8] = std::array::from_fn(|j| ev[j][k].saturating_sub(hi));
        let d: [u8; 8] = std::array::from_fn(|j| lo.saturating_sub(ev[j][k]));
        let arc = |e: [u8; 8]| -> u8 {
            let p: [u8; 8] = std::array::from_fn(|j| e[j].min(e[(j + 1) & 7]));
            let q: [u8; 8] = std::array::from_fn(|j| p[j].min(p[(j + 2) & 7]));
            q.into_iter().fold(0, u8::max)
        };
        flags[k] = arc(b).max(arc(d));
    }
    flags
}

/// `Some(score)` if `data[p]` is a FAST-9 corner at threshold `t`. The score is Rosten and
/// Drummond's `V`: the larger of the summed excesses `sum (v - c - t)` over the brighter circle
/// pixels and `sum (c - v - t)` over the darker ones (one pass, no bisection), clamped to 255.
#[inline(always)]
fn corner_score(data: &[u8], p: usize, offsets: &[isize; 16], t: u8) -> Option<u8> {
    let c = data[p] as i32;
    let t = t as i32;
    // Branch-free over the 16 circle pixels (gather, then 16-lane arithmetic).
    let v: [i32; 16] = std::array::from_fn(|i| data[(p as isize + offsets[i]) as usize] as i32);
    let (mut bm, mut dm) = (0u32, 0u32);
    let (mut sb, mut sd) = (0i32, 0i32);
    for (i, &v) in v.iter().enumerate() {
        let b = v - c - t;
        let d = c - v - t;
        bm |= ((b > 0) as u32) << i;
        dm |= ((d > 0) as u32) << i;
        sb += b.max(0);
        sd += d.max(0);
    }
    let (cb, cd) = (has_arc9(bm), has_arc9(dm));
    if !(cb || cd) {
        return None;
    }
    let v = match (cb, cd) {
        (true, false) => sb,
        (false, true) => sd,
        _ => sb.max(sd),
    };
    Some(v.clamp(1, 255) as u8)
}

/// Keeps `n` corners spread over a `w x h` level: about `n` square buckets, the strongest of
/// every bucket first, then the second strongest, ... (ties by position, deterministic).
fn distribute(corners: Vec<Corner>, w: usize, h: usize, n: usize) -> Vec<Corner> {
    if corners.len() <= n {
        return corners;
    }
    if n == 0 {
        return Vec::new();
    }
    let area = ((w - 2 * EDGE_THRESHOLD) * (h - 2 * EDGE_THRESHOLD)) as f64;
    let side = (area / n as f64).sqrt().max(1.0);
    let nbx = ((w - 2 * EDGE_THRESHOLD) as f64 / side).ceil().max(1.0) as usize;
    let bucket = |c: &Corner| -> usize {
        let bx = (((c.x as usize - EDGE_THRESHOLD) as f64) / side) as usize;
        let by = (((c.y as usize - EDGE_THRESHOLD) as f64) / side) as usize;
        by * nbx + bx.min(nbx - 1)
    };
    // Sort by (bucket, score desc, y, x), packed into one u64 key per corner (unique, since
    // positions are): the rank inside the bucket follows; then by (rank, score desc, y, x).
    let low = |c: &Corner| ((255 - c.score) as u64) << 32 | (c.y as u64) << 16 | c.x as u64;
    let mut keys: Vec<u64> = corners
        .iter()
        .map(|c| (bucket(c) as u64) << 40 | low(c))
        .collect();
    keys.sort_unstable();
    let mut prev = u64::MAX;
    let mut rank = 0u64;
    for k in keys.iter_mut() {
        let b = *k >> 40;
        rank = if b == prev { rank + 1 } else { 0 };
        prev = b;
        *k = rank << 40 | (*k & ((1 << 40) - 1));
    }
    keys.sort_unstable();
    keys.truncate(n);
    keys.into_iter()
        .map(|k| Corner {
            x: (k & 0xffff) as u16,
            y: ((k >> 16) & 0xffff) as u16,
            score: 255 - ((k >> 32) & 0xff) as u8,
        })
        .collect()
}

/// Half-widths of the disc of radius `r` per row offset (symmetric in both axes).
fn disc_bounds(r: i32) -> Vec<i32> {
    (0..=r)
        .map(|v| (((r * r - v * v) as f64).sqrt()).floor() as i32)
        .collect()
}

/// Per row offset `v = 0..=15`, 32 column weights for `u = k - 15`: `inside(v)` where
/// `|u| <= umax(v)` (the disc of radius `r = 15`), else 0.
fn disc_weights(r: i32, inside: impl Fn(i32) -> i16) -> [[i16; 32]; 16] {
    let umax = disc_bounds(r);
    std::array::from_fn(|v| {
        std::array::from_fn(|k| {
            let u = k as i32 - r;
            if u.abs() <= umax[v] {
                inside(v as i32)
            } else {
                0
            }
        })
    })
}

/// The 256 BRIEF test pairs: i.i.d. isotropic Gaussian offsets with sigma `31/5` (Rublee et
/// al.'s "G II" sampling), clipped to `[-13, 13]`, from a ChaCha8 generator with `seed`.
pub fn brief_pattern(seed: u64) -> Vec<[i8; 4]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let sigma = 31.0 / 5.0;
    let mut gauss = || -> i8 {
        // Box-Muller; one value per call (the generator is cheap).
        let u1: f64 = rng.random::<f64>().max(1e-12);
        let u2: f64 = rng.random::<f64>();
        let g = (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos();
        (g * sigma).round().clamp(-13.0, 13.0) as i8
    };
    let mut out = Vec::with_capacity(256);
    while out.len() < 256 {
        let p = [gauss(), gauss(), gauss(), gauss()];
        if p[0] == p[2] && p[1] == p[3] {
            continue; // a pixel compared with itself carries no information
        }
        out.push(p);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arc_test_counts_contiguous_bits_circularly() {
        assert!(has_arc9(0b1_1111_1111));
        assert!(!has_arc9(0b1111_1111));
        // Wrapping arc: bits 12..15 and 0..4 (9 bits).
        assert!(has_arc9(0b1111_0000_0001_1111));
        assert!(!has_arc9(0b1111_0000_0000_1111));
        assert!(!has_arc9(0b0101_0101_0101_0101));
    }

    #[test]
    fn features_per_level_sum_to_the_total() {
        let s = OrbSettings::default();
        let per = s.features_per_level();
        assert_eq!(per.len(), 8);
        assert_eq!(per.iter().sum::<usize>(), 3500);
        for w in per.windows(2).take(6) {
            let ratio = w[1] as f64 / w[0] as f64;
            assert!((ratio - 1.0 / 1.2).abs() < 0.01, "{ratio}");
        }
    }

    #[test]
    fn pattern_is_fixed_and_inside_the_patch() {
        let a = brief_pattern(PATTERN_SEED);
        let b = brief_pattern(PATTERN_SEED);
        assert_eq!(a, b);
        assert_ne!(a, brief_pattern(PATTERN_SEED + 1));
        assert_eq!(a.len(), 256);
        assert!(a.iter().flatten().all(|&v| (-13..=13).contains(&v)));
        // Roughly isotropic spread (std close to 31/5 before clipping).
        let var: f64 = a.iter().flatten().map(|&v| (v as f64).powi(2)).sum::<f64>() / 1024.0;
        assert!((4.5..7.5).contains(&var.sqrt()), "{}", var.sqrt());
    }

    #[test]
    fn a_bright_square_corner_is_found_with_the_centroid_angle() {
        // Black image with a white quadrant x >= 60, y >= 60: the corner at (60, 60); the
        // intensity centroid of the disc points into the quadrant, angle pi/4.
        let (w, h) = (120, 120);
        let data: Vec<u8> = (0..w * h)
            .map(|i| if i % w >= 60 && i / w >= 60 { 200 } else { 20 })
            .collect();
        let img = GrayImage::new(w, h, data).unwrap();
        let ex = OrbExtractor::new(OrbSettings {
            n_features: 10,
            n_levels: 1,
            ..OrbSettings::default()
        })
        .unwrap();
        let f = ex.extract(&img).unwrap();
        assert!(!f.is_empty());
        let k = f
            .keypoints
            .iter()
            .min_by(|a, b| {
                let da = (a.x - 60.0).abs() + (a.y - 60.0).abs();
                let db = (b.x - 60.0).abs() + (b.y - 60.0).abs();
                da.total_cmp(&db)
            })
            .unwrap();
        assert!(
            (k.x - 60.0).abs() <= 1.5 && (k.y - 60.0).abs() <= 1.5,
            "{k:?}"
        );
        assert!(
            (k.angle - std::f32::consts::FRAC_PI_4).abs() < 0.1,
            "{}",
            k.angle
        );
    }

    #[test]
    fn too_small_images_and_bad_settings_are_typed_errors() {
        let ex = OrbExtractor::new(OrbSettings::default()).unwrap();
        let img = GrayImage::new(30, 30, vec![0; 900]).unwrap();
        assert!(matches!(
            ex.extract(&img),
            Err(VoError::ImageTooSmall { .. })
        ));
        let bad = OrbSettings {
            scale_factor: 1.0,
            ..OrbSettings::default()
        };
        assert!(OrbExtractor::new(bad).is_err());
        let bad = OrbSettings {
            fast_min_threshold: 20,
            ..OrbSettings::default()
        };
        assert!(OrbExtractor::new(bad).is_err());
    }
}
