//! 256-bit binary descriptors, Hamming distance, and nearest-neighbour matching with a ratio
//! test.
//!
//! The inner loop (best and second-best distance of one descriptor against many) is compiled
//! twice: generically, and with the `popcnt` instruction enabled, chosen at run time. Without it
//! `u64::count_ones` on the baseline x86-64 target is a dozen bit operations; with it one
//! instruction, which makes brute-force matching about 3x faster. [`two_nearest_columns`]
//! takes a set stored by columns and compares 8 descriptors at once (compiled with AVX2 where
//! the CPU has it: vectorised popcounts), half the instructions of the sequential scan; the
//! database stores its descriptors that way.

use serde::{Deserialize, Serialize};

/// A 256-bit binary descriptor (bit `i` in word `i / 64`, bit `i % 64`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct Descriptor(pub [u64; 4]);

impl Descriptor {
    /// Hamming distance (number of differing bits, 0..=256).
    #[inline(always)]
    pub fn distance(&self, other: &Descriptor) -> u32 {
        (self.0[0] ^ other.0[0]).count_ones()
            + (self.0[1] ^ other.0[1]).count_ones()
            + (self.0[2] ^ other.0[2]).count_ones()
            + (self.0[3] ^ other.0[3]).count_ones()
    }

    /// Bit `i` (0..256).
    pub fn bit(&self, i: usize) -> bool {
        (self.0[i / 64] >> (i % 64)) & 1 == 1
    }
}

/// Best and second-best match of one descriptor in a set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TwoNearest {
    /// Index of the nearest descriptor (`usize::MAX` if the set is empty).
    pub index: usize,
    /// Its distance (`u32::MAX` if the set is empty).
    pub best: u32,
    /// Distance of the second nearest (`u32::MAX` if there is none).
    pub second: u32,
}

#[inline(always)]
fn two_nearest_generic<I: Iterator<Item = (usize, Descriptor)>>(
    q: &Descriptor,
    it: I,
) -> TwoNearest {
    let mut r = TwoNearest {
        index: usize::MAX,
        best: u32::MAX,
        second: u32::MAX,
    };
    // Branch-free update (the outcome of `dist < best` is unpredictable): a new best pushes
    // the old best to second, otherwise `dist` may improve the second,
    // i.e. `second = min(second, max(best, dist))`; strict `<` keeps the first index on ties.
    for (i, d) in it {
        let dist = q.distance(&d);
        r.second = r.second.min(r.best.max(dist));
        if dist < r.best {
            r.index = i;
        }
        r.best = r.best.min(dist);
    }
    r
}

/// [`two_nearest_generic`] over a contiguous slice, with the query's words and the running
/// minima in registers (the hot loop of matching).
#[inline(always)]
fn two_nearest_slice(q: &Descriptor, set: &[Descriptor]) -> TwoNearest {
    let [q0, q1, q2, q3] = q.0;
    let (mut best, mut second, mut index) = (u32::MAX, u32::MAX, usize::MAX);
    for (i, d) in set.iter().enumerate() {
        let [d0, d1, d2, d3] = d.0;
        let dist = (q0 ^ d0).count_ones()
            + (q1 ^ d1).count_ones()
            + (q2 ^ d2).count_ones()
            + (q3 ^ d3).count_ones();
        second = second.min(best.max(dist));
        index = if dist < best { i } else { index };
        best = best.min(dist);
    }
    TwoNearest {
        index,
        best,
        second,
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "popcnt")]
fn two_nearest_popcnt(q: &Descriptor, set: &[Descriptor]) -> TwoNearest {
    two_nearest_slice(q, set)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "popcnt")]
fn two_nearest_indexed_popcnt(q: &Descriptor, set: &[Descriptor], idx: &[u32]) -> TwoNearest {
    two_nearest_generic(q, idx.iter().map(|&i| (i as usize, set[i as usize])))
}

/// Lanes of [`two_nearest_columns`]: descriptors processed 8 at a time.
const LANES: usize = 8;

/// [`two_nearest`] over a set stored by columns (`cols[k][i]` is word `k` of descriptor `i`):
/// the distances of 8 descriptors at once (vectorised popcounts), each of 8 lanes keeping its
/// own best, second and first index, merged at the end. The result equals the sequential
/// scan's: the overall best is the smallest lane best (ties: the lowest index), the second is
/// the smallest of the chosen lane's second and the other lanes' bests.
#[inline(always)]
fn two_nearest_columns_impl(q: &Descriptor, cols: [&[u64]; 4]) -> TwoNearest {
    let n = cols[0].len();
    let [q0, q1, q2, q3] = q.0;
    let mut best = [u32::MAX; LANES];
    let mut second = [u32::MAX; LANES];
    let mut index = [u32::MAX; LANES];
    let full = n / LANES * LANES;
    let mut s = 0;
    while s < full {
        let c: [&[u64; LANES]; 4] =
            std::array::from_fn(|k| cols[k][s..s + LANES].try_into().expect("a full block"));
        let mut d = [0u32; LANES];
        for (l, dl) in d.iter_mut().enumerate() {
            *dl = (q0 ^ c[0][l]).count_ones()
                + (q1 ^ c[1][l]).count_ones()
                + (q2 ^ c[2][l]).count_ones()
                + (q3 ^ c[3][l]).count_ones();
        }
        for l in 0..LANES {
            second[l] = second[l].min(best[l].max(d[l]));
            index[l] = if d[l] < best[l] {
                (s + l) as u32
            } else {
                index[l]
            };
            best[l] = best[l].min(d[l]);
        }
        s += LANES;
    }
    // The tail (fewer than 8), one descriptor per lane.
    let tail = cols[0][full..]
        .iter()
        .zip(&cols[1][full..])
        .zip(&cols[2][full..])
        .zip(&cols[3][full..]);
    for (l, (((&a, &b), &c), &e)) in tail.enumerate() {
        let d = (q0 ^ a).count_ones()
            + (q1 ^ b).count_ones()
            + (q2 ^ c).count_ones()
            + (q3 ^ e).count_ones();
        second[l] = second[l].min(best[l].max(d));
        if d < best[l] {
            index[l] = (full + l) as u32;
        }
        best[l] = best[l].min(d);
    }
    // Merge: lane `k` holds the overall best with the lowest index.
    let mut k = 0;
    for l in 1..LANES {
        if (best[l], index[l]) < (best[k], index[k]) {
            k = l;
        }
    }
    if best[k] == u32::MAX {
        return TwoNearest {
            index: usize::MAX,
            best: u32::MAX,
            second: u32::MAX,
        };
    }
    let mut sec = second[k];
    for l in (0..LANES).filter(|&l| l != k) {
        sec = sec.min(best[l]);
    }
    TwoNearest {
        index: index[k] as usize,
        best: best[k],
        second: sec,
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt")]
fn two_nearest_columns_avx2(q: &Descriptor, cols: [&[u64]; 4]) -> TwoNearest {
    two_nearest_columns_impl(q, cols)
}

/// The two nearest descriptors of `q` in a set stored by columns: `cols[k][i]` is word `k` of
/// descriptor `i` (all four of the same length). Same result as [`two_nearest`] on the
/// descriptors `i = 0, 1, ...` (ties: the lowest index wins).
pub fn two_nearest_columns(q: &Descriptor, cols: [&[u64]; 4]) -> TwoNearest {
    let n = cols[0].len();
    let cols = cols.map(|c| &c[..n]);
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("popcnt")
        {
            // SAFETY: the CPU supports AVX2 and popcnt (checked just above), the only
            // requirements of the target-feature function; it is otherwise ordinary safe code.
            return unsafe { two_nearest_columns_avx2(q, cols) };
        }
    }
    two_nearest_columns_impl(q, cols)
}

/// The two nearest descriptors of `q` in `set` (ties: the lowest index wins).
pub fn two_nearest(q: &Descriptor, set: &[Descriptor]) -> TwoNearest {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("popcnt") {
            // SAFETY: the CPU supports popcnt (checked just above), the only requirement of
            // the target-feature function; it is otherwise ordinary safe code.
            return unsafe { two_nearest_popcnt(q, set) };
        }
    }
    two_nearest_slice(q, set)
}

/// The two nearest descriptors of `q` among `set[i]` for `i` in `idx` (indices into `set`,
/// which must be in range).
pub fn two_nearest_among(q: &Descriptor, set: &[Descriptor], idx: &[u32]) -> TwoNearest {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("popcnt") {
            // SAFETY: as in `two_nearest`.
            return unsafe { two_nearest_indexed_popcnt(q, set, idx) };
        }
    }
    two_nearest_generic(q, idx.iter().map(|&i| (i as usize, set[i as usize])))
}

/// Matching settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MatchSettings {
    /// Lowe's ratio test: keep a match when `best < ratio * second` (default 0.8).
    pub ratio: f64,
    /// Largest accepted Hamming distance of a match (default 64 of 256 bits).
    pub max_distance: u32,
}

impl Default for MatchSettings {
    fn default() -> Self {
        Self {
            ratio: 0.8,
            max_distance: 64,
        }
    }
}

/// A match between query feature `query` and train feature `train`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Match {
    /// Index in the query set.
    pub query: usize,
    /// Index in the train set.
    pub train: usize,
    /// Hamming distance.
    pub distance: u32,
}

/// `true` when `t` passes the ratio test and the distance threshold.
#[inline]
pub fn accept(t: &TwoNearest, s: &MatchSettings) -> bool {
    t.index != usize::MAX
        && t.best <= s.max_distance
        && (t.second == u32::MAX || (t.best as f64) < s.ratio * t.second as f64)
}

/// Keeps at most one match per train feature (the one with the smallest distance; ties: the
/// smallest query index), in query order.
pub fn unique_by_train(mut matches: Vec<Match>, n_train: usize) -> Vec<Match> {
    let mut best: Vec<(u32, usize)> = vec![(u32::MAX, usize::MAX); n_train];
    for m in &matches {
        let b = &mut best[m.train];
        if (m.distance, m.query) < *b {
            *b = (m.distance, m.query);
        }
    }
    matches.retain(|m| best[m.train].1 == m.query);
    matches
}

/// Brute-force matching of every query descriptor against every train descriptor, ratio test,
/// distance threshold, one match per train feature.
pub fn match_brute_force(
    query: &[Descriptor],
    train: &[Descriptor],
    s: &MatchSettings,
) -> Vec<Match> {
    let mut out = Vec::new();
    for (qi, q) in query.iter().enumerate() {
        let t = two_nearest(q, train);
        if accept(&t, s) {
            out.push(Match {
                query: qi,
                train: t.index,
                distance: t.best,
            });
        }
    }
    unique_by_train(out, train.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_set(n: usize, seed: u64) -> Vec<Descriptor> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| Descriptor([rng.random(), rng.random(), rng.random(), rng.random()]))
            .collect()
    }

    #[test]
    fn distance_counts_differing_bits() {
        let a = Descriptor([0, 0, 0, 0]);
        let b = Descriptor([u64::MAX, 1, 0b1010, 1 << 63]);
        assert_eq!(a.distance(&b), 64 + 1 + 2 + 1);
        let bits = (0..256).filter(|&i| b.bit(i)).count();
        assert_eq!(bits as u32, a.distance(&b));
    }

    #[test]
    fn two_nearest_agrees_with_a_naive_scan() {
        let set = random_set(300, 1);
        let qs = random_set(20, 2);
        for q in &qs {
            let t = two_nearest(q, &set);
            // Naive: sort all distances.
            let mut d: Vec<(u32, usize)> = set
                .iter()
                .enumerate()
                .map(|(i, s)| ((0..256).filter(|&k| q.bit(k) != s.bit(k)).count() as u32, i))
                .collect();
            d.sort();
            assert_eq!((t.best, t.index, t.second), (d[0].0, d[0].1, d[1].0));
            let idx: Vec<u32> = (0..300).step_by(3).collect();
            let ta = two_nearest_among(q, &set, &idx);
            let mut e: Vec<(u32, usize)> = d.iter().copied().filter(|&(_, i)| i % 3 == 0).collect();
            e.sort();
            assert_eq!((ta.best, ta.index, ta.second), (e[0].0, e[0].1, e[1].0));
        }
    }

    #[test]
    fn column_layout_gives_the_sequential_result() {
        // Sets of every length 0..40 (full blocks, tails, empty), with many equal distances
        // (descriptors drawn from 6 values) so that the tie rules are exercised.
        let pool = random_set(6, 7);
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for n in 0..40 {
            let set: Vec<Descriptor> = (0..n).map(|_| pool[rng.random_range(0..6)]).collect();
            let cols: [Vec<u64>; 4] = std::array::from_fn(|k| set.iter().map(|d| d.0[k]).collect());
            for q in pool.iter().chain(&random_set(3, n as u64)) {
                let a = two_nearest(q, &set);
                let b = two_nearest_columns(q, std::array::from_fn(|k| &cols[k][..]));
                assert_eq!(a, b, "n = {n}");
                let c = two_nearest_columns_impl(q, std::array::from_fn(|k| &cols[k][..]));
                assert_eq!(a, c, "n = {n}");
            }
        }
    }

    #[test]
    fn corrupted_copies_are_matched_back() {
        // Train: random descriptors; query: copies with 10 bits flipped, shuffled. Random
        // descriptors are ~128 bits apart, so the ratio test accepts every copy.
        let train = random_set(500, 3);
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut query = Vec::new();
        let mut truth = Vec::new();
        for (i, d) in train.iter().enumerate().step_by(2) {
            let mut q = *d;
            for _ in 0..10 {
                let b: usize = rng.random_range(0..256);
                q.0[b / 64] ^= 1 << (b % 64);
            }
            query.push(q);
            truth.push(i);
        }
        let m = match_brute_force(&query, &train, &MatchSettings::default());
        assert_eq!(m.len(), query.len());
        for mm in &m {
            assert_eq!(mm.train, truth[mm.query]);
            assert!(mm.distance <= 10);
        }
        // An unrelated query set is rejected by the distance threshold.
        let other = random_set(200, 5);
        assert!(match_brute_force(&other, &train, &MatchSettings::default()).is_empty());
    }
}
