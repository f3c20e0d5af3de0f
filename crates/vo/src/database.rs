//! The posed image database (the "training" phase) and the localisation of a query image.
//!
//! **Database.** For every posed reference frame (grayscale image, depth along the optical axis,
//! world-to-camera pose): ORB features; for each keypoint the depth at its pixel, back-projected
//! to a world point (`X_w = R^T (Z K^-1 [u v 1]^T - t)`). Keypoints on depth edges (the depth
//! varies by more than `depth_edge_ratio` in the keypoint's neighbourhood) or farther than
//! `max_depth` are dropped: their 3D point is ambiguous. The paper's ORB-SLAM map triangulates
//! landmarks from several views and refines them by bundle adjustment; ours come from the
//! renderer's exact depth, so the database has no triangulation error, no scale drift and no
//! map-point culling, and the localisation error measures the matching and PnP alone.
//!
//! **Candidates from the image alone.** A global descriptor per frame: the image averaged over a
//! `thumbnail` grid of blocks, centred and normalised; candidates are the `candidates` frames of
//! largest correlation with the query's thumbnail. The true pose is never used.
//!
//! **Matching.** A one-level binary vocabulary (`vocabulary_size` centres trained by k-majority
//! on the database's descriptors, seeded) assigns every descriptor a word; a query descriptor is
//! compared only with the candidate frame's descriptors of the same word (as ORB-SLAM restricts
//! matching to a vocabulary node), with the ratio test and the Hamming threshold, one match per
//! database feature. **Pose:** with at least `min_matches` matches, robust PnP
//! ([`crate::pnp::solve_pnp_ransac`]); accepted at `pnp.min_inliers` inliers. Candidates are
//! tried in order of similarity until one gives `accept_inliers` inliers; of those tried, the
//! one with the most inliers wins.

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::descriptor::{
    accept, two_nearest, two_nearest_columns, unique_by_train, Descriptor, Match, MatchSettings,
};
use crate::error::{check_positive, VoError};
use crate::image::GrayImage;
use crate::orb::{Features, OrbExtractor, OrbSettings};
use crate::pnp::{solve_pnp_ransac, Correspondence, Intrinsics, PnpSettings, Pose};

/// Database and localisation settings (defaults: the authors' follow-up values where they
/// exist: 3,500 features, a pose tried at 15 matches and accepted at 50 inliers).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VoSettings {
    /// Feature extraction.
    pub orb: OrbSettings,
    /// Descriptor matching.
    pub matching: MatchSettings,
    /// Robust PnP (its `min_inliers` accepts a pose).
    pub pnp: PnpSettings,
    /// Least number of matches to try a pose (default 15).
    pub min_matches: usize,
    /// Database frames tried per query, by global-descriptor similarity (default 3).
    pub candidates: usize,
    /// Stop trying candidates at the first pose with at least this many inliers (default 100,
    /// twice `pnp.min_inliers`; 0 = always try every candidate and keep the most inliers).
    pub accept_inliers: usize,
    /// Global descriptor grid `[columns, rows]` (default `[32, 24]`).
    pub thumbnail: [usize; 2],
    /// Words of the matching vocabulary; 1 = brute-force matching (default 16).
    pub vocabulary_size: usize,
    /// Landmarks farther than this (metres, along the optical axis) are dropped (default 150).
    pub max_depth: f64,
    /// A keypoint whose neighbourhood's depth range exceeds this fraction of its depth sits on
    /// a depth edge and is dropped (default 0.05).
    pub depth_edge_ratio: f64,
    /// Seed of the vocabulary training (default 0).
    pub seed: u64,
}

impl Default for VoSettings {
    fn default() -> Self {
        Self {
            orb: OrbSettings::default(),
            matching: MatchSettings::default(),
            pnp: PnpSettings::default(),
            min_matches: 15,
            candidates: 3,
            accept_inliers: 100,
            thumbnail: [32, 24],
            vocabulary_size: 16,
            max_depth: 150.0,
            depth_edge_ratio: 0.05,
            seed: 0,
        }
    }
}

impl VoSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), VoError> {
        self.orb.validate()?;
        self.pnp.validate()?;
        check_positive("max_depth", self.max_depth)?;
        check_positive("depth_edge_ratio", self.depth_edge_ratio)?;
        if !(self.matching.ratio > 0.0 && self.matching.ratio <= 1.0) {
            return Err(VoError::InvalidParameter {
                name: "matching.ratio",
                value: self.matching.ratio,
                expected: "a number in (0, 1]",
            });
        }
        for (name, v, lo) in [
            ("min_matches", self.min_matches, 4),
            ("candidates", self.candidates, 1),
            ("vocabulary_size", self.vocabulary_size, 1),
            ("thumbnail", self.thumbnail[0].min(self.thumbnail[1]), 2),
        ] {
            if v < lo {
                return Err(VoError::InvalidParameter {
                    name,
                    value: v as f64,
                    expected: "a larger integer (see the field's documentation)",
                });
            }
        }
        Ok(())
    }
}

/// One posed reference frame, as given to [`Database::build`].
#[derive(Debug, Clone, Copy)]
pub struct PosedFrame<'a> {
    /// The grayscale image.
    pub image: &'a GrayImage,
    /// Depth along the optical axis per pixel (metres; non-finite = no surface).
    pub depth: &'a [f32],
    /// World-to-camera pose.
    pub pose: Pose,
}

/// A database frame: pose, the features that have a 3D point, their world points, the global
/// descriptor and the features grouped by vocabulary word.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DatabaseFrame {
    /// World-to-camera pose.
    pub pose: Pose,
    /// Features with a valid 3D point.
    pub features: Features,
    /// World point of each feature.
    pub points: Vec<Vector3<f64>>,
    /// Global descriptor (zero mean, unit norm).
    pub thumbnail: Vec<f32>,
    /// Feature indices per vocabulary word.
    pub words: Vec<Vec<u32>>,
    /// The descriptors grouped by word, contiguously and by columns: word `k` (of the four
    /// 64-bit words) of the `j`-th descriptor of vocabulary word `w` is
    /// `word_columns[k][word_offsets[w] + j]`, in the order of `words[w]` (matching scans them
    /// sequentially, 8 at a time).
    pub word_columns: [Vec<u64>; 4],
    /// Start of each word's descriptors in `word_columns` (one more than the words).
    pub word_offsets: Vec<u32>,
    /// Keypoints detected before the depth checks.
    pub detected: usize,
}

/// The outcome of a successful localisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Localisation {
    /// Estimated world-to-camera pose.
    pub pose: Pose,
    /// Database frame the pose was computed against.
    pub frame: usize,
    /// Putative matches with that frame.
    pub matches: usize,
    /// PnP inliers.
    pub inliers: usize,
    /// RMS reprojection error of the inliers (pixels of their levels).
    pub rms_px: f64,
    /// Candidate frames tried.
    pub candidates_tried: usize,
}

/// The posed image database.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Database {
    intrinsics: Intrinsics,
    width: usize,
    height: usize,
    settings: VoSettings,
    vocabulary: Vec<Descriptor>,
    frames: Vec<DatabaseFrame>,
    /// The query extractor, built once (its test pattern takes a quarter of a million
    /// instructions to draw).
    #[serde(skip)]
    extractor: std::sync::OnceLock<OrbExtractor>,
}

/// The block-mean thumbnail of `image` on a `cols x rows` grid, centred and normalised.
pub fn thumbnail(image: &GrayImage, cols: usize, rows: usize) -> Vec<f32> {
    let (w, h) = (image.width(), image.height());
    let mut sums = vec![0u64; cols * rows];
    let mut counts = vec![0u32; cols * rows];
    // Column x belongs to block min(x cols / w, cols - 1): contiguous runs, summed as slices.
    let mut bounds = vec![0usize; cols + 1];
    for x in 0..w {
        bounds[(x * cols / w).min(cols - 1) + 1] = x + 1;
    }
    for c in 1..=cols {
        bounds[c] = bounds[c].max(bounds[c - 1]);
    }
    for y in 0..h {
        let r = (y * rows / h).min(rows - 1);
        let row = &image.as_slice()[y * w..(y + 1) * w];
        for c in 0..cols {
            let run = &row[bounds[c]..bounds[c + 1]];
            sums[r * cols + c] += run.iter().map(|&v| v as u32).sum::<u32>() as u64;
            counts[r * cols + c] += run.len() as u32;
        }
    }
    let mut t: Vec<f32> = sums
        .iter()
        .zip(&counts)
        .map(|(&s, &c)| s as f32 / c.max(1) as f32)
        .collect();
    let mean = t.iter().sum::<f32>() / t.len() as f32;
    t.iter_mut().for_each(|v| *v -= mean);
    let norm = t.iter().map(|v| v * v).sum::<f32>().sqrt();
    if norm > 0.0 {
        t.iter_mut().for_each(|v| *v /= norm);
    }
    t
}

/// k-majority clustering of binary descriptors: `k` centres (seeded k-means++ on Hamming
/// distance), 8 rounds of assign-and-majority-vote.
pub fn train_vocabulary(descriptors: &[Descriptor], k: usize, seed: u64) -> Vec<Descriptor> {
    if k <= 1 || descriptors.len() <= k {
        return descriptors.iter().take(k.max(1)).copied().collect();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut centres = vec![descriptors[rng.random_range(0..descriptors.len())]];
    let mut dist: Vec<u32> = descriptors
        .iter()
        .map(|d| d.distance(&centres[0]))
        .collect();
    while centres.len() < k {
        let total: f64 = dist.iter().map(|&d| (d as f64).powi(2)).sum();
        let mut pick = rng.random::<f64>() * total;
        let mut idx = descriptors.len() - 1;
        for (i, &d) in dist.iter().enumerate() {
            pick -= (d as f64).powi(2);
            if pick <= 0.0 {
                idx = i;
                break;
            }
        }
        let c = descriptors[idx];
        for (dd, d) in dist.iter_mut().zip(descriptors) {
            *dd = (*dd).min(d.distance(&c));
        }
        centres.push(c);
    }
    for _ in 0..8 {
        let mut counts = vec![[0u32; 256]; k];
        let mut sizes = vec![0u32; k];
        for d in descriptors {
            let c = two_nearest(d, &centres).index;
            sizes[c] += 1;
            for (b, cnt) in counts[c].iter_mut().enumerate() {
                *cnt += d.bit(b) as u32;
            }
        }
        for (c, centre) in centres.iter_mut().enumerate() {
            if sizes[c] == 0 {
                continue;
            }
            let mut words = [0u64; 4];
            for (b, &cnt) in counts[c].iter().enumerate() {
                if 2 * cnt > sizes[c] {
                    words[b / 64] |= 1 << (b % 64);
                }
            }
            *centre = Descriptor(words);
        }
    }
    centres
}

fn word_of(vocabulary: &[Descriptor], d: &Descriptor) -> usize {
    if vocabulary.len() <= 1 {
        0
    } else {
        two_nearest(d, vocabulary).index
    }
}

impl Database {
    /// Builds the database from posed frames (features extracted in parallel; the result does
    /// not depend on the thread count).
    pub fn build(
        frames: &[PosedFrame<'_>],
        intrinsics: Intrinsics,
        settings: VoSettings,
    ) -> Result<Database, VoError> {
        settings.validate()?;
        intrinsics.validate()?;
        let Some(first) = frames.first() else {
            return Err(VoError::EmptyDatabase);
        };
        let (width, height) = (first.image.width(), first.image.height());
        for f in frames {
            if f.image.width() != width || f.image.height() != height {
                return Err(VoError::DimensionMismatch {
                    what: "database image width * height",
                    expected: width * height,
                    got: f.image.width() * f.image.height(),
                });
            }
            if f.depth.len() != width * height {
                return Err(VoError::DimensionMismatch {
                    what: "database depth map",
                    expected: width * height,
                    got: f.depth.len(),
                });
            }
        }
        let extractor = OrbExtractor::new(settings.orb.clone())?;
        let scales = settings.orb.scales();
        let per_frame: Vec<Result<DatabaseFrame, VoError>> = frames
            .par_iter()
            .map(|f| {
                let feats = extractor.extract(f.image)?;
                let detected = feats.len();
                let inv = f.pose.inverse();
                let mut kept = Features::default();
                let mut points = Vec::new();
                for (k, d) in feats.keypoints.iter().zip(&feats.descriptors) {
                    let r = scales[k.octave as usize].round().max(1.0) as isize;
                    let Some(z) = depth_at(f.depth, width, height, k.x, k.y, r, &settings) else {
                        continue;
                    };
                    let pc = intrinsics.back_project(k.x as f64, k.y as f64, z);
                    points.push(inv.transform(&pc));
                    kept.keypoints.push(*k);
                    kept.descriptors.push(*d);
                }
                Ok(DatabaseFrame {
                    pose: f.pose,
                    features: kept,
                    points,
                    thumbnail: thumbnail(f.image, settings.thumbnail[0], settings.thumbnail[1]),
                    words: Vec::new(),
                    word_columns: Default::default(),
                    word_offsets: Vec::new(),
                    detected,
                })
            })
            .collect();
        let mut db_frames = Vec::with_capacity(frames.len());
        for f in per_frame {
            db_frames.push(f?);
        }
        // Vocabulary from an evenly strided sample of at most 20,000 descriptors.
        let all: Vec<Descriptor> = db_frames
            .iter()
            .flat_map(|f| f.features.descriptors.iter().copied())
            .collect();
        if all.is_empty() {
            return Err(VoError::EmptyDatabase);
        }
        let stride = all.len().div_ceil(20_000).max(1);
        let sample: Vec<Descriptor> = all.iter().step_by(stride).copied().collect();
        let vocabulary = train_vocabulary(&sample, settings.vocabulary_size, settings.seed);
        db_frames.par_iter_mut().for_each(|f| {
            let mut words = vec![Vec::new(); vocabulary.len()];
            for (i, d) in f.features.descriptors.iter().enumerate() {
                words[word_of(&vocabulary, d)].push(i as u32);
            }
            f.word_offsets = std::iter::once(0)
                .chain(words.iter().scan(0u32, |n, w| {
                    *n += w.len() as u32;
                    Some(*n)
                }))
                .collect();
            f.word_columns = std::array::from_fn(|k| {
                words
                    .iter()
                    .flatten()
                    .map(|&i| f.features.descriptors[i as usize].0[k])
                    .collect()
            });
            f.words = words;
        });
        Ok(Database {
            intrinsics,
            width,
            height,
            settings,
            vocabulary,
            frames: db_frames,
            extractor: std::sync::OnceLock::new(),
        })
    }

    /// Checks a database read from a file (one written from [`Database::build`]'s result):
    /// the settings and intrinsics, and that every frame's features, points, thumbnail and
    /// vocabulary index agree in length, so that localisation cannot index out of bounds.
    pub fn validate(&self) -> Result<(), VoError> {
        self.settings.validate()?;
        self.intrinsics.validate()?;
        if self.frames.is_empty() || self.vocabulary.is_empty() {
            return Err(VoError::EmptyDatabase);
        }
        let words = self.vocabulary.len();
        let thumb = self.settings.thumbnail[0] * self.settings.thumbnail[1];
        for f in &self.frames {
            let n = f.features.len();
            let offsets_ok = f.word_offsets.len() == words + 1
                && f.word_offsets.first() == Some(&0)
                && f.word_offsets.windows(2).all(|w| w[0] <= w[1]);
            let total = f.word_offsets.last().copied().unwrap_or(0) as usize;
            let checks = [
                (
                    "database frame descriptors",
                    n,
                    f.features.descriptors.len(),
                ),
                ("database frame points", n, f.points.len()),
                ("database frame thumbnail", thumb, f.thumbnail.len()),
                ("database frame word lists", words, f.words.len()),
                (
                    "database frame word offsets",
                    words + 1,
                    f.word_offsets.len(),
                ),
                ("database frame indexed features", n, total),
            ];
            for (what, expected, got) in checks {
                if expected != got {
                    return Err(VoError::DimensionMismatch {
                        what,
                        expected,
                        got,
                    });
                }
            }
            let lists_ok = f.words.iter().enumerate().all(|(w, list)| {
                offsets_ok
                    && list.len() == (f.word_offsets[w + 1] - f.word_offsets[w]) as usize
                    && list.iter().all(|&i| (i as usize) < n)
            });
            if !offsets_ok || !lists_ok || f.word_columns.iter().any(|c| c.len() != total) {
                return Err(VoError::DimensionMismatch {
                    what: "database frame vocabulary index (word offsets, lists, columns)",
                    expected: total,
                    got: f.word_columns[0].len(),
                });
            }
        }
        Ok(())
    }

    /// Width and height of the images the database was built from (queries must match).
    pub fn image_size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// The frames.
    pub fn frames(&self) -> &[DatabaseFrame] {
        &self.frames
    }

    /// The settings.
    pub fn settings(&self) -> &VoSettings {
        &self.settings
    }

    /// The intrinsics.
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.intrinsics
    }

    /// The vocabulary centres.
    pub fn vocabulary(&self) -> &[Descriptor] {
        &self.vocabulary
    }

    /// An extractor with the database's ORB settings (for the queries).
    pub fn extractor(&self) -> Result<OrbExtractor, VoError> {
        OrbExtractor::new(self.settings.orb.clone())
    }

    /// Candidate frames for a query thumbnail, most similar first (ties: lower index).
    pub fn candidates(&self, thumb: &[f32]) -> Vec<usize> {
        let mut sims: Vec<(f32, usize)> = self
            .frames
            .iter()
            .enumerate()
            .map(|(i, f)| (f.thumbnail.iter().zip(thumb).map(|(a, b)| a * b).sum(), i))
            .collect();
        sims.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        sims.iter()
            .take(self.settings.candidates)
            .map(|s| s.1)
            .collect()
    }

    /// Matches of the query features against database frame `frame` (word-restricted).
    pub fn match_frame(&self, query: &Features, query_words: &[usize], frame: usize) -> Vec<Match> {
        let f = &self.frames[frame];
        let mut out = Vec::new();
        for (qi, (d, &w)) in query.descriptors.iter().zip(query_words).enumerate() {
            let (a, b) = (f.word_offsets[w] as usize, f.word_offsets[w + 1] as usize);
            let t = two_nearest_columns(d, std::array::from_fn(|k| &f.word_columns[k][a..b]));
            if accept(&t, &self.settings.matching) {
                out.push(Match {
                    query: qi,
                    train: f.words[w][t.index] as usize,
                    distance: t.best,
                });
            }
        }
        unique_by_train(out, f.features.len())
    }

    /// Localises a query image. `seed` drives the RANSAC (one seed per query for determinism).
    pub fn localise(&self, image: &GrayImage, seed: u64) -> Result<Localisation, VoError> {
        if image.width() != self.width || image.height() != self.height {
            return Err(VoError::DimensionMismatch {
                what: "query image width * height (must equal the database's)",
                expected: self.width * self.height,
                got: image.width() * image.height(),
            });
        }
        let (features, thumb) = self.describe_query(image)?;
        self.localise_features(&features, &thumb, seed)
    }

    /// The features and the global descriptor of a query image (what [`Database::localise`]
    /// computes before matching; the extractor is built once per database).
    pub fn describe_query(&self, image: &GrayImage) -> Result<(Features, Vec<f32>), VoError> {
        let features = match self.extractor.get() {
            Some(ex) => ex,
            None => {
                let ex = self.extractor()?;
                self.extractor.get_or_init(|| ex)
            }
        }
        .extract(image)?;
        let thumb = thumbnail(
            image,
            self.settings.thumbnail[0],
            self.settings.thumbnail[1],
        );
        Ok((features, thumb))
    }

    /// Localises precomputed query features and thumbnail.
    pub fn localise_features(
        &self,
        features: &Features,
        thumb: &[f32],
        seed: u64,
    ) -> Result<Localisation, VoError> {
        if self.frames.is_empty() {
            return Err(VoError::EmptyDatabase);
        }
        let words = self.words_of(features);
        let mut best: Option<Localisation> = None;
        let mut last_err = None;
        let cands = self.candidates(thumb);
        let mut tried = 0;
        for (rank, &frame) in cands.iter().enumerate() {
            tried = rank + 1;
            match self.try_frame(features, &words, frame, seed.wrapping_add(rank as u64)) {
                Ok(l) => {
                    let strong = self.settings.accept_inliers > 0
                        && l.inliers >= self.settings.accept_inliers;
                    if best.as_ref().is_none_or(|b| l.inliers > b.inliers) {
                        best = Some(l);
                    }
                    if strong {
                        break;
                    }
                }
                Err(e) if e.is_localisation_failure() => {
                    // Keep the most informative failure: inlier shortfalls over match shortfalls.
                    match (&last_err, &e) {
                        (Some(VoError::TooFewInliers { .. }), VoError::TooFewMatches { .. }) => {}
                        _ => last_err = Some(e),
                    }
                }
                Err(e) => return Err(e),
            }
        }
        if let Some(b) = best.as_mut() {
            b.candidates_tried = tried;
        }
        best.ok_or_else(|| {
            last_err.unwrap_or(VoError::TooFewMatches {
                matches: 0,
                required: self.settings.min_matches,
            })
        })
    }

    /// The vocabulary word of every query descriptor.
    pub fn words_of(&self, features: &Features) -> Vec<usize> {
        features
            .descriptors
            .iter()
            .map(|d| word_of(&self.vocabulary, d))
            .collect()
    }

    /// Localises query features against one given database frame (no candidate selection):
    /// matching, then robust PnP.
    pub fn localise_in_frame(
        &self,
        features: &Features,
        frame: usize,
        seed: u64,
    ) -> Result<Localisation, VoError> {
        if frame >= self.frames.len() {
            return Err(VoError::DimensionMismatch {
                what: "database frame index (must be below the number of frames)",
                expected: self.frames.len(),
                got: frame,
            });
        }
        let words = self.words_of(features);
        self.try_frame(features, &words, frame, seed)
    }

    fn try_frame(
        &self,
        features: &Features,
        words: &[usize],
        frame: usize,
        seed: u64,
    ) -> Result<Localisation, VoError> {
        let m = self.match_frame(features, words, frame);
        if m.len() < self.settings.min_matches {
            return Err(VoError::TooFewMatches {
                matches: m.len(),
                required: self.settings.min_matches,
            });
        }
        let scales = self.settings.orb.scales();
        let f = &self.frames[frame];
        let corr: Vec<Correspondence> = m
            .iter()
            .map(|mm| {
                let k = features.keypoints[mm.query];
                Correspondence {
                    world: f.points[mm.train],
                    pixel: nalgebra::Vector2::new(k.x as f64, k.y as f64),
                    sigma: scales[k.octave as usize],
                }
            })
            .collect();
        let r = solve_pnp_ransac(&self.intrinsics, &corr, &self.settings.pnp, seed)?;
        Ok(Localisation {
            pose: r.pose,
            frame,
            matches: m.len(),
            inliers: r.inliers.len(),
            rms_px: r.rms_px,
            candidates_tried: 1,
        })
    }
}

/// Depth at `(x, y)` (nearest pixel) if finite, within `max_depth`, and not on a depth edge
/// (range over the `(2r+1)^2` neighbourhood below `depth_edge_ratio` of the depth).
fn depth_at(
    depth: &[f32],
    w: usize,
    h: usize,
    x: f32,
    y: f32,
    r: isize,
    s: &VoSettings,
) -> Option<f64> {
    let (cx, cy) = (x.round() as isize, y.round() as isize);
    if cx < r || cy < r || cx + r >= w as isize || cy + r >= h as isize {
        return None;
    }
    let z = depth[cy as usize * w + cx as usize] as f64;
    if !z.is_finite() || z <= 0.0 || z > s.max_depth {
        return None;
    }
    let (mut lo, mut hi) = (z, z);
    for dy in -r..=r {
        for dx in -r..=r {
            let v = depth[(cy + dy) as usize * w + (cx + dx) as usize] as f64;
            if !v.is_finite() {
                return None;
            }
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    (hi - lo <= s.depth_edge_ratio * z).then_some(z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn k_majority_separates_two_clusters() {
        // Two clusters around complementary centres, 8 bits of noise each.
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let a = Descriptor([0x0123_4567_89ab_cdef, 0, u64::MAX, 0x5555]);
        let b = Descriptor([!a.0[0], !a.0[1], !a.0[2], !a.0[3]]);
        let mut set = Vec::new();
        for i in 0..400 {
            let mut d = if i % 2 == 0 { a } else { b };
            for _ in 0..8 {
                let bit: usize = rng.random_range(0..256);
                d.0[bit / 64] ^= 1 << (bit % 64);
            }
            set.push(d);
        }
        let v = train_vocabulary(&set, 2, 3);
        assert_eq!(v.len(), 2);
        let da = v.iter().map(|c| c.distance(&a)).min().unwrap();
        let db = v.iter().map(|c| c.distance(&b)).min().unwrap();
        assert!(da <= 2 && db <= 2, "{da} {db}");
    }

    #[test]
    fn thumbnail_is_normalised_and_shift_sensitive() {
        let w = 64;
        let img =
            GrayImage::new(w, 48, (0..w * 48).map(|i| ((i % w) * 4) as u8).collect()).unwrap();
        let t = thumbnail(&img, 8, 6);
        let n: f32 = t.iter().map(|v| v * v).sum();
        assert!((n - 1.0).abs() < 1e-5);
        assert!(t.iter().sum::<f32>().abs() < 1e-4);
        let flipped = GrayImage::new(
            w,
            48,
            (0..w * 48).map(|i| ((w - 1 - i % w) * 4) as u8).collect(),
        )
        .unwrap();
        let tf = thumbnail(&flipped, 8, 6);
        let dot: f32 = t.iter().zip(&tf).map(|(a, b)| a * b).sum();
        assert!(dot < -0.99);
    }

    #[test]
    fn empty_database_is_a_typed_error() {
        let r = Database::build(
            &[],
            Intrinsics {
                fx: 400.0,
                fy: 400.0,
                cx: 400.0,
                cy: 300.0,
            },
            VoSettings::default(),
        );
        assert!(matches!(r, Err(VoError::EmptyDatabase)));
    }
}
