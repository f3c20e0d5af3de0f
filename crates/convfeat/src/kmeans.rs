//! Spherical k-means: the dictionary of Coates and Ng (2012, Section 4.1).
//!
//! Given whitened patches `x_i ∈ R^d` and `K` unit-norm atoms `D_j` (rows of `D`), each
//! iteration
//!
//! 1. assigns each patch to the atom with the largest `|D_j^T x_i|` and records the code
//!    `s_i = D_j^T x_i` (ties: the smallest `j`);
//! 2. updates `D_j <- normalise(sum_{i assigned to j} s_i x_i + D_j)`. The `+ D_j` term is
//!    Coates and Ng's damping (it keeps an atom with few patches from jumping);
//! 3. re-seeds any atom that received no patch with the worst-represented patch (smallest
//!    `max_j |D_j^T x_i|`, ties by index), a standard fix for dead clusters.
//!
//! The atoms start from a k-means++ seeding adapted to lines through the origin (Arthur and
//! Vassilvitskii's rule with the distance `||x||^2 - (a^T x)^2` of a patch to the line of atom
//! `a`): the first atom is a uniformly drawn patch, each next one a patch drawn with probability
//! proportional to its distance to the nearest atom chosen so far, all from
//! `ChaCha8Rng::seed_from_u64(seed)`. (Coates and Ng start from random Gaussian atoms; that start
//! often puts two atoms on one cluster and leaves another uncovered, which k-means never undoes.)
//! Products `X D^T` run on faer in blocks of fixed size, reduced in block order, so the
//! dictionary does not depend on the number of threads.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{check_finite_f64, check_len, check_positive_size, ConvFeatError};
use crate::linalg::ROW_BLOCK;

/// Settings of [`spherical_kmeans`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KMeansSettings {
    /// Number of atoms `K`.
    pub clusters: usize,
    /// Iterations (default 10, as Coates and Ng).
    pub iterations: usize,
    /// Seed of the initial atoms.
    pub seed: u64,
}

/// What the k-means run did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KMeansReport {
    /// Iterations run.
    pub iterations: usize,
    /// Patches per atom at the last assignment.
    pub counts: Vec<usize>,
    /// Mean over patches of `max_j |D_j^T x_i|` before each update (rises as atoms fit).
    pub mean_abs_code: Vec<f64>,
    /// Atoms re-seeded over all iterations.
    pub reseeded: usize,
}

struct BlockStats {
    sums: Vec<f64>,
    counts: Vec<usize>,
    best: Vec<f64>,
    abs_total: f64,
}

/// Learns `K` unit-norm atoms (row-major `K x d`) from `n` patches (row-major `n x d`).
pub fn spherical_kmeans(
    patches: &[f64],
    dim: usize,
    settings: &KMeansSettings,
) -> Result<(Vec<f64>, KMeansReport), ConvFeatError> {
    check_positive_size("patch dimension", dim)?;
    check_positive_size("clusters (K)", settings.clusters)?;
    check_positive_size("k-means iterations", settings.iterations)?;
    let n = patches.len() / dim;
    check_len("patches length (n * dim)", n * dim, patches.len())?;
    let k = settings.clusters;
    if n < k {
        return Err(ConvFeatError::TooFewSamples {
            what: "spherical k-means (at least K patches)",
            needed: k,
            got: n,
        });
    }
    check_finite_f64("patch value", patches)?;
    let x = MatRef::from_row_major_slice(patches, n, dim);

    let mut atoms = seed_atoms(patches, dim, k, settings.seed);

    let mut report = KMeansReport {
        iterations: settings.iterations,
        counts: vec![0; k],
        mean_abs_code: Vec::with_capacity(settings.iterations),
        reseeded: 0,
    };
    let blocks = n.div_ceil(ROW_BLOCK);
    for _ in 0..settings.iterations {
        let d_t = MatRef::from_row_major_slice(&atoms, k, dim).transpose();
        let stats: Vec<BlockStats> = (0..blocks)
            .into_par_iter()
            .map(|b| {
                let r0 = b * ROW_BLOCK;
                let rows = ROW_BLOCK.min(n - r0);
                let xb = x.subrows(r0, rows);
                let mut s = Mat::<f64>::zeros(rows, k);
                matmul(s.as_mut(), Accum::Replace, xb, d_t, 1.0, Par::Seq);
                let mut st = BlockStats {
                    sums: vec![0.0; k * dim],
                    counts: vec![0; k],
                    best: vec![0.0; rows],
                    abs_total: 0.0,
                };
                for i in 0..rows {
                    let (mut jb, mut vb) = (0, s[(i, 0)]);
                    for j in 1..k {
                        if s[(i, j)].abs() > vb.abs() {
                            jb = j;
                            vb = s[(i, j)];
                        }
                    }
                    st.best[i] = vb.abs();
                    st.abs_total += vb.abs();
                    st.counts[jb] += 1;
                    let acc = &mut st.sums[jb * dim..(jb + 1) * dim];
                    for (a, c) in acc.iter_mut().enumerate() {
                        *c += vb * xb[(i, a)];
                    }
                }
                st
            })
            .collect();
        let mut sums = vec![0.0; k * dim];
        let mut counts = vec![0usize; k];
        let mut best = Vec::with_capacity(n);
        let mut abs_total = 0.0;
        for st in &stats {
            for (a, b) in sums.iter_mut().zip(&st.sums) {
                *a += b;
            }
            for (a, b) in counts.iter_mut().zip(&st.counts) {
                *a += b;
            }
            best.extend_from_slice(&st.best);
            abs_total += st.abs_total;
        }
        report.mean_abs_code.push(abs_total / n as f64);
        for (a, s) in atoms.iter_mut().zip(&sums) {
            *a += s;
        }
        let dead: Vec<usize> = (0..k).filter(|&j| counts[j] == 0).collect();
        if !dead.is_empty() {
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by(|&a, &b| best[a].total_cmp(&best[b]).then(a.cmp(&b)));
            for (&j, &i) in dead.iter().zip(&order) {
                atoms[j * dim..(j + 1) * dim].copy_from_slice(&patches[i * dim..(i + 1) * dim]);
            }
            report.reseeded += dead.len();
        }
        normalize_rows(&mut atoms, dim);
        report.counts = counts;
    }
    Ok((atoms, report))
}

/// k-means++ seeding on lines (module docs); returns `k` unit rows.
fn seed_atoms(patches: &[f64], dim: usize, k: usize, seed: u64) -> Vec<f64> {
    let n = patches.len() / dim;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let norms2: Vec<f64> = patches
        .chunks_exact(dim)
        .map(|x| x.iter().map(|v| v * v).sum())
        .collect();
    let mut dist = norms2.clone();
    let mut atoms = Vec::with_capacity(k * dim);
    for j in 0..k {
        let total: f64 = dist.iter().sum();
        let pick = if j == 0 || !(total > 0.0 && total.is_finite()) {
            rng.random_range(0..n)
        } else {
            let target = rng.random_range(0.0..total);
            let mut acc = 0.0;
            let mut chosen = n - 1;
            for (i, &d) in dist.iter().enumerate() {
                acc += d;
                if acc > target {
                    chosen = i;
                    break;
                }
            }
            chosen
        };
        let start = atoms.len();
        atoms.extend_from_slice(&patches[pick * dim..(pick + 1) * dim]);
        let a = &mut atoms[start..];
        let norm = norms2[pick].sqrt();
        if norm > 0.0 {
            a.iter_mut().for_each(|v| *v /= norm);
        } else {
            // A zero patch carries no direction: a Gaussian one instead.
            a.iter_mut()
                .for_each(|v| *v = StandardNormal.sample(&mut rng));
        }
        normalize_rows(a, dim);
        let a = &atoms[start..];
        for ((d, x), &nx) in dist.iter_mut().zip(patches.chunks_exact(dim)).zip(&norms2) {
            let c: f64 = a.iter().zip(x).map(|(p, q)| p * q).sum();
            *d = d.min((nx - c * c).max(0.0));
        }
    }
    atoms
}

/// Normalises each row to unit Euclidean norm; a zero row becomes the first basis vector.
fn normalize_rows(rows: &mut [f64], dim: usize) {
    for row in rows.chunks_mut(dim) {
        let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm > 0.0 && norm.is_finite() {
            for v in row.iter_mut() {
                *v /= norm;
            }
        } else {
            row.fill(0.0);
            row[0] = 1.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Patches along `k` orthonormal directions of R^dim (random sign and length) plus noise.
    fn clustered(n: usize, dim: usize, k: usize, noise: f64, seed: u64) -> (Vec<f64>, Vec<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // Orthonormal directions: normalised sums of disjoint coordinate pairs.
        let mut dirs = vec![0.0; k * dim];
        for c in 0..k {
            dirs[c * dim + 2 * c] = std::f64::consts::FRAC_1_SQRT_2;
            dirs[c * dim + 2 * c + 1] = -std::f64::consts::FRAC_1_SQRT_2;
        }
        let mut x = Vec::with_capacity(n * dim);
        for i in 0..n {
            let c = i % k;
            let g: f64 = StandardNormal.sample(&mut rng);
            let amp = 1.0 + 0.5 * g.abs();
            let sign = if i % 3 == 0 { -1.0 } else { 1.0 };
            for a in 0..dim {
                let e: f64 = StandardNormal.sample(&mut rng);
                x.push(sign * amp * dirs[c * dim + a] + noise * e);
            }
        }
        (x, dirs)
    }

    #[test]
    fn recovers_separable_cluster_directions() {
        let (dim, k) = (10, 5);
        let (x, dirs) = clustered(5000, dim, k, 0.05, 4);
        for seed in 0..4 {
            let s = KMeansSettings {
                clusters: k,
                iterations: 20,
                seed,
            };
            let (atoms, report) = spherical_kmeans(&x, dim, &s).unwrap();
            // Each true direction is matched by exactly one atom (|cos| > 0.99).
            let mut used = vec![false; k];
            for c in 0..k {
                let hits: Vec<usize> = (0..k)
                    .filter(|&j| {
                        let cos: f64 = (0..dim)
                            .map(|a| atoms[j * dim + a] * dirs[c * dim + a])
                            .sum();
                        cos.abs() > 0.99
                    })
                    .collect();
                assert_eq!(hits.len(), 1, "seed {seed}, direction {c}: {hits:?}");
                assert!(!used[hits[0]]);
                used[hits[0]] = true;
            }
            assert_eq!(report.counts, vec![1000; k]);
            for row in atoms.chunks(dim) {
                let norm: f64 = row.iter().map(|v| v * v).sum::<f64>().sqrt();
                assert!((norm - 1.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn result_does_not_depend_on_threads() {
        let (x, _) = clustered(3 * ROW_BLOCK + 5, 6, 3, 0.3, 9);
        let s = KMeansSettings {
            clusters: 4,
            iterations: 5,
            seed: 1,
        };
        let a = spherical_kmeans(&x, 6, &s).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let b = pool.install(|| spherical_kmeans(&x, 6, &s)).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn too_few_patches_is_an_error() {
        let x = vec![1.0; 12];
        let s = KMeansSettings {
            clusters: 5,
            iterations: 3,
            seed: 0,
        };
        assert!(matches!(
            spherical_kmeans(&x, 4, &s),
            Err(ConvFeatError::TooFewSamples { .. })
        ));
    }
}
