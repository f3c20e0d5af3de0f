//! Camera pose from 2D-3D correspondences: P3P (Grunert's quartic) inside a seeded RANSAC, then
//! Levenberg-Marquardt on the inliers' reprojection error.
//!
//! Camera model: pinhole with intrinsics `(fx, fy, cx, cy)`, camera frame x right, y down,
//! z forward (OpenCV's). A pose maps world to camera: `X_c = R X_w + t`; the pixel of `X_c` is
//! `(fx X/Z + cx, fy Y/Z + cy)`.
//!
//! **P3P.** With unit bearings `j_i`, distances `s_i` along them, the side lengths
//! `a = |p2 - p3|, b = |p1 - p3|, c = |p1 - p2|` and the cosines `cos(alpha) = j2.j3`,
//! `cos(beta) = j1.j3`, `cos(gamma) = j1.j2`, the law of cosines gives three equations;
//! Grunert substitutes `s2 = u s1`, `s3 = v s1`, eliminates `s1`, solves one equation for
//! `u = N(v) / D(v)` (`N` quadratic, `D` linear) and obtains a quartic in `v`:
//! `D^2 + N^2 - 2 cos(gamma) N D - (c^2/b^2)(1 + v^2 - 2 v cos(beta)) D^2 = 0`.
//! Its coefficients are formed here by polynomial arithmetic (not typed in from the
//! literature), its real roots found as eigenvalues of the companion matrix and polished by
//! Newton steps. Each root gives the three camera-frame points; the rotation and translation
//! follow from the absolute-orientation problem (Kabsch: SVD of the cross-covariance).
//!
//! **RANSAC.** Triples drawn by a ChaCha8 generator with an explicit seed (collinear triples
//! rejected), every P3P solution scored by its inliers (positive depth and reprojection error
//! below the per-correspondence threshold), the iteration count adapted to the best inlier
//! ratio `w`: `log(1 - confidence) / log(1 - w^3)`.
//!
//! **Refinement.** Levenberg-Marquardt on `sum_i |pi(R X_i + t) - u_i|^2 / sigma_i^2` over the
//! inliers (`sigma_i` the pyramid scale of the keypoint, so every residual is in pixels of its
//! level, as ORB-SLAM weighs them), with the update `R <- Exp(omega) R`, `t <- Exp(omega) t + tau`
//! and the Jacobian `d pi / d X_c [-[X_c]_x, I]`; the inliers are re-selected with the refined
//! pose and the refinement repeated once.

use nalgebra::{Matrix3, Matrix4, Matrix6, Rotation3, Vector2, Vector3, Vector6};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{check_positive, VoError};

/// Pinhole intrinsics (pixels).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x.
    pub fx: f64,
    /// Focal length along y.
    pub fy: f64,
    /// Principal point, column.
    pub cx: f64,
    /// Principal point, row.
    pub cy: f64,
}

impl Intrinsics {
    /// Checks that the focal lengths are positive and everything is finite.
    pub fn validate(&self) -> Result<(), VoError> {
        check_positive("fx", self.fx)?;
        check_positive("fy", self.fy)?;
        for (name, v) in [("cx", self.cx), ("cy", self.cy)] {
            if !v.is_finite() {
                return Err(VoError::InvalidParameter {
                    name,
                    value: v,
                    expected: "a finite number",
                });
            }
        }
        Ok(())
    }

    /// Pixel of a camera-frame point (`None` if `Z <= 0`).
    #[inline]
    pub fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        if p.z <= 1e-9 {
            return None;
        }
        Some(Vector2::new(
            self.fx * p.x / p.z + self.cx,
            self.fy * p.y / p.z + self.cy,
        ))
    }

    /// Camera-frame point at pixel `(u, v)` with depth `Z` (distance along the optical axis).
    #[inline]
    pub fn back_project(&self, u: f64, v: f64, z: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z)
    }

    /// Unit bearing of pixel `(u, v)`.
    #[inline]
    pub fn bearing(&self, u: f64, v: f64) -> Vector3<f64> {
        self.back_project(u, v, 1.0).normalize()
    }
}

/// A rigid world-to-camera transform `X_c = R X_w + t`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Rotation `R` (world to camera).
    pub rotation: Rotation3<f64>,
    /// Translation `t`.
    pub translation: Vector3<f64>,
}

impl Pose {
    /// The identity.
    pub fn identity() -> Self {
        Self {
            rotation: Rotation3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// `R X + t`.
    #[inline]
    pub fn transform(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// The camera centre in the world, `-R^T t`.
    pub fn camera_center(&self) -> Vector3<f64> {
        -(self.rotation.inverse() * self.translation)
    }

    /// The inverse transform (camera to world).
    pub fn inverse(&self) -> Pose {
        let r = self.rotation.inverse();
        Pose {
            rotation: r,
            translation: -(r * self.translation),
        }
    }
}

/// RANSAC + refinement settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PnpSettings {
    /// Inlier threshold on the reprojection error, in pixels of the keypoint's pyramid level
    /// (default 2.5).
    pub threshold_px: f64,
    /// Largest number of RANSAC iterations (default 500).
    pub max_iterations: usize,
    /// Stop when a sample of inliers has been drawn with this probability (default 0.999).
    pub confidence: f64,
    /// Levenberg-Marquardt iterations per refinement (default 15).
    pub refine_iterations: usize,
    /// Least number of inliers of an accepted pose (default 50, the authors' value).
    pub min_inliers: usize,
}

impl Default for PnpSettings {
    fn default() -> Self {
        Self {
            threshold_px: 2.5,
            max_iterations: 500,
            confidence: 0.999,
            refine_iterations: 15,
            min_inliers: 50,
        }
    }
}

impl PnpSettings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), VoError> {
        check_positive("threshold_px", self.threshold_px)?;
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            return Err(VoError::InvalidParameter {
                name: "confidence",
                value: self.confidence,
                expected: "a number in (0, 1)",
            });
        }
        if self.max_iterations == 0 {
            return Err(VoError::InvalidParameter {
                name: "max_iterations",
                value: 0.0,
                expected: "an integer >= 1",
            });
        }
        if self.min_inliers < 4 {
            return Err(VoError::InvalidParameter {
                name: "min_inliers",
                value: self.min_inliers as f64,
                expected: "an integer >= 4 (three points fix a pose up to four solutions)",
            });
        }
        Ok(())
    }
}

/// One 2D-3D correspondence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correspondence {
    /// World point.
    pub world: Vector3<f64>,
    /// Observed pixel (level-0 coordinates).
    pub pixel: Vector2<f64>,
    /// Noise scale of the observation (the keypoint's pyramid scale; 1 at level 0).
    pub sigma: f64,
}

/// A pose found by [`solve_pnp_ransac`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PnpResult {
    /// The refined pose (world to camera).
    pub pose: Pose,
    /// Indices of the inlier correspondences.
    pub inliers: Vec<usize>,
    /// RANSAC iterations run.
    pub iterations: usize,
    /// Inliers of the best RANSAC hypothesis, before refinement.
    pub ransac_inliers: usize,
    /// Root-mean-square reprojection error of the inliers (pixels of their levels).
    pub rms_px: f64,
}

/// Real roots of `c[4] v^4 + c[3] v^3 + c[2] v^2 + c[1] v + c[0]` (a vanishing leading
/// coefficient lowers the degree). Each root is bracketed between consecutive real roots of the
/// derivative (found the same way, recursively) and the Cauchy bound, then located by bisection
/// and polished by Newton steps: no iteration can fail to terminate (companion-matrix
/// eigenvalue routines can, on some inputs).
pub fn real_roots_quartic(c: [f64; 5]) -> Vec<f64> {
    let scale = c.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if scale == 0.0 || !c.iter().all(|v| v.is_finite()) {
        return Vec::new();
    }
    let mut p: Vec<f64> = c.iter().map(|v| v / scale).collect();
    while p.len() > 1 && p[p.len() - 1].abs() < 1e-12 {
        p.pop();
    }
    real_roots(&p)
}

fn eval_poly(p: &[f64], v: f64) -> f64 {
    p.iter().rev().fold(0.0, |acc, &a| acc * v + a)
}

fn real_roots(p: &[f64]) -> Vec<f64> {
    let n = p.len() - 1; // degree
    match n {
        0 => return Vec::new(),
        1 => return vec![-p[0] / p[1]],
        _ => {}
    }
    let lead = p[n];
    let bound = 1.0 + p[..n].iter().fold(0.0f64, |m, a| m.max((a / lead).abs()));
    let deriv: Vec<f64> = (1..=n).map(|k| k as f64 * p[k]).collect();
    let mut knots = vec![-bound];
    let mut crit = real_roots(&deriv);
    crit.sort_by(f64::total_cmp);
    knots.extend(crit.into_iter().filter(|v| v.abs() < bound));
    knots.push(bound);
    let tol = 1e-13 * p.iter().fold(0.0f64, |m, a| m.max(a.abs()));
    let mut roots: Vec<f64> = Vec::new();
    for w in knots.windows(2) {
        let (mut a, mut b) = (w[0], w[1]);
        let (fa, fb) = (eval_poly(p, a), eval_poly(p, b));
        if fa.abs() <= tol {
            if roots
                .last()
                .is_none_or(|r| (r - a).abs() > 1e-9 * (1.0 + a.abs()))
            {
                roots.push(a);
            }
            continue;
        }
        if fa.signum() == fb.signum() {
            continue;
        }
        let sa = fa.signum();
        for _ in 0..200 {
            let m = 0.5 * (a + b);
            if m <= a || m >= b {
                break;
            }
            if eval_poly(p, m).signum() == sa {
                a = m;
            } else {
                b = m;
            }
        }
        roots.push(0.5 * (a + b));
    }
    // The upper bound itself cannot be a root (Cauchy), but a root at the last critical point
    // with the polynomial touching zero is covered by the |f(a)| test above.
    let dp: Vec<f64> = (1..=n).map(|k| k as f64 * p[k]).collect();
    roots
        .into_iter()
        .map(|mut v| {
            for _ in 0..3 {
                let d = eval_poly(&dp, v);
                if d.abs() < 1e-300 {
                    break;
                }
                let step = eval_poly(p, v) / d;
                if !step.is_finite() || step.abs() > 1e-6 * (1.0 + v.abs()) {
                    break;
                }
                v -= step;
            }
            v
        })
        .collect()
}

fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

fn poly_add(a: &[f64], b: &[f64], sb: f64) -> Vec<f64> {
    let n = a.len().max(b.len());
    (0..n)
        .map(|i| a.get(i).copied().unwrap_or(0.0) + sb * b.get(i).copied().unwrap_or(0.0))
        .collect()
}

/// The rigid transform `(R, t)` minimising `sum |R p_i + t - q_i|^2` (Kabsch; `p`, `q` of the
/// same length >= 3, not all collinear). `None` when degenerate.
pub fn absolute_orientation(p: &[Vector3<f64>], q: &[Vector3<f64>]) -> Option<Pose> {
    if p.len() != q.len() || p.len() < 3 {
        return None;
    }
    let n = p.len() as f64;
    let pc = p.iter().sum::<Vector3<f64>>() / n;
    let qc = q.iter().sum::<Vector3<f64>>() / n;
    let mut h = Matrix3::zeros();
    for (a, b) in p.iter().zip(q) {
        h += (a - pc) * (b - qc).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let v = vt.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    if !r.iter().all(|x| x.is_finite()) {
        return None;
    }
    let rot = Rotation3::from_matrix_unchecked(r);
    Some(Pose {
        rotation: rot,
        translation: qc - rot * pc,
    })
}

/// All P3P poses for three world points and their unit bearings (up to four).
pub fn p3p(world: [Vector3<f64>; 3], bearings: [Vector3<f64>; 3]) -> Vec<Pose> {
    let [p1, p2, p3] = world;
    let [j1, j2, j3] = bearings;
    let a2 = (p2 - p3).norm_squared();
    let b2 = (p1 - p3).norm_squared();
    let c2 = (p1 - p2).norm_squared();
    if a2 < 1e-12 || b2 < 1e-12 || c2 < 1e-12 {
        return Vec::new();
    }
    let ca = j2.dot(&j3);
    let cb = j1.dot(&j3);
    let cg = j1.dot(&j2);
    let k = (a2 - c2) / b2;
    // u = N(v) / D(v); polynomials as coefficient lists, lowest degree first.
    let nn = [1.0 + k, -2.0 * k * cb, k - 1.0];
    let dd = [2.0 * cg, -2.0 * ca];
    let q = [1.0, -2.0 * cb, 1.0]; // 1 + v^2 - 2 v cos(beta)
    let d2 = poly_mul(&dd, &dd);
    let quartic = poly_add(
        &poly_add(
            &poly_add(&d2, &poly_mul(&nn, &nn), 1.0),
            &poly_mul(&nn, &dd),
            -2.0 * cg,
        ),
        &poly_mul(&q, &d2),
        -c2 / b2,
    );
    let coeffs = [quartic[0], quartic[1], quartic[2], quartic[3], quartic[4]];
    let mut poses = Vec::new();
    for v in real_roots_quartic(coeffs) {
        let den = dd[0] + dd[1] * v;
        if den.abs() < 1e-10 {
            continue;
        }
        let u = (nn[0] + nn[1] * v + nn[2] * v * v) / den;
        let s1sq = c2 / (1.0 + u * u - 2.0 * u * cg);
        if s1sq.is_nan() || s1sq <= 0.0 || u <= 0.0 || v <= 0.0 {
            continue;
        }
        let s1 = s1sq.sqrt();
        let cam = [j1 * s1, j2 * (u * s1), j3 * (v * s1)];
        if let Some(pose) = absolute_orientation(&world, &cam) {
            // Keep only consistent solutions (the Kabsch fit of the three points is exact).
            let err = world
                .iter()
                .zip(&cam)
                .map(|(w, c)| (pose.transform(w) - c).norm())
                .fold(0.0, f64::max);
            if err < 1e-4 * (1.0 + c2.sqrt()) {
                poses.push(pose);
            }
        }
    }
    poses
}

#[inline]
fn residual(k: &Intrinsics, pose: &Pose, c: &Correspondence) -> Option<Vector2<f64>> {
    let xc = pose.transform(&c.world);
    k.project(&xc).map(|px| (px - c.pixel) / c.sigma)
}

fn is_inlier(k: &Intrinsics, pose: &Pose, c: &Correspondence, thr2: f64) -> bool {
    residual(k, pose, c).is_some_and(|r| r.norm_squared() < thr2)
}

/// Levenberg-Marquardt refinement of `pose` on `set` (indices into `corr`). Returns the pose
/// and its cost, or `DegenerateGeometry` if the normal equations are singular.
pub fn refine_pose(
    k: &Intrinsics,
    corr: &[Correspondence],
    set: &[usize],
    pose: Pose,
    iterations: usize,
) -> Result<(Pose, f64), VoError> {
    let cost_of = |p: &Pose| -> f64 {
        set.iter()
            .map(|&i| residual(k, p, &corr[i]).map_or(1e6, |r| r.norm_squared()))
            .sum()
    };
    let mut pose = pose;
    let mut cost = cost_of(&pose);
    let mut lambda = 1e-3;
    for _ in 0..iterations {
        let mut jtj = Matrix6::<f64>::zeros();
        let mut jtr = Vector6::<f64>::zeros();
        for &i in set {
            let c = &corr[i];
            let xc = pose.transform(&c.world);
            if xc.z <= 1e-9 {
                continue;
            }
            let iz = 1.0 / xc.z;
            let px = Vector2::new(k.fx * xc.x * iz + k.cx, k.fy * xc.y * iz + k.cy);
            let r = (px - c.pixel) / c.sigma;
            // d pixel / d X_c
            let dp = nalgebra::Matrix2x3::new(
                k.fx * iz,
                0.0,
                -k.fx * xc.x * iz * iz,
                0.0,
                k.fy * iz,
                -k.fy * xc.y * iz * iz,
            ) / c.sigma;
            // d X_c / d (omega, tau) = [-[X_c]_x, I]
            let skew = Matrix3::new(0.0, -xc.z, xc.y, xc.z, 0.0, -xc.x, -xc.y, xc.x, 0.0);
            let jw = dp * (-skew);
            let mut j = nalgebra::Matrix2x6::<f64>::zeros();
            j.fixed_view_mut::<2, 3>(0, 0).copy_from(&jw);
            j.fixed_view_mut::<2, 3>(0, 3).copy_from(&dp);
            jtj += j.transpose() * j;
            jtr += j.transpose() * r;
        }
        let diag_max = (0..6).map(|d| jtj[(d, d)]).fold(0.0, f64::max);
        if diag_max.is_nan() || diag_max <= 0.0 || !diag_max.is_finite() {
            return Err(VoError::DegenerateGeometry {
                reason: "no correspondence in front of the camera to refine the pose",
            });
        }
        let mut improved = false;
        for _ in 0..10 {
            let mut a = jtj;
            for d in 0..6 {
                a[(d, d)] += lambda * jtj[(d, d)].max(1e-9 * diag_max);
            }
            let Some(ch) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let delta = ch.solve(&(-jtr));
            let rot = Rotation3::new(Vector3::new(delta[0], delta[1], delta[2]));
            let cand = Pose {
                rotation: rot * pose.rotation,
                translation: rot * pose.translation + Vector3::new(delta[3], delta[4], delta[5]),
            };
            let c_new = cost_of(&cand);
            if c_new < cost {
                let small = delta.norm() < 1e-10;
                pose = cand;
                cost = c_new;
                lambda = (lambda * 0.1).max(1e-9);
                improved = !small;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    // Conditioning check on the final normal matrix (6 DOF must be observable).
    let mut jtj = Matrix6::<f64>::zeros();
    for &i in set {
        let xc = pose.transform(&corr[i].world);
        if xc.z <= 1e-9 {
            continue;
        }
        let iz = 1.0 / xc.z;
        let dp = nalgebra::Matrix2x3::new(
            k.fx * iz,
            0.0,
            -k.fx * xc.x * iz * iz,
            0.0,
            k.fy * iz,
            -k.fy * xc.y * iz * iz,
        );
        let skew = Matrix3::new(0.0, -xc.z, xc.y, xc.z, 0.0, -xc.x, -xc.y, xc.x, 0.0);
        let mut j = nalgebra::Matrix2x6::<f64>::zeros();
        j.fixed_view_mut::<2, 3>(0, 0).copy_from(&(dp * (-skew)));
        j.fixed_view_mut::<2, 3>(0, 3).copy_from(&dp);
        jtj += j.transpose() * j;
    }
    let eig = jtj.symmetric_eigenvalues();
    let (lo, hi) = eig
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(l, h), &v| (l.min(v), h.max(v)));
    if lo.is_nan() || lo <= 1e-12 * hi {
        return Err(VoError::DegenerateGeometry {
            reason: "the inliers do not constrain all six pose parameters (ill-conditioned normal equations)",
        });
    }
    Ok((pose, cost))
}

/// Robust PnP: P3P in a seeded RANSAC, then Levenberg-Marquardt on the inliers.
///
/// Errors: `TooFewMatches` with fewer than 4 correspondences, `DegenerateGeometry` when no
/// sample yields a pose, `TooFewInliers` when the refined pose has fewer than `min_inliers`.
pub fn solve_pnp_ransac(
    k: &Intrinsics,
    corr: &[Correspondence],
    settings: &PnpSettings,
    seed: u64,
) -> Result<PnpResult, VoError> {
    k.validate()?;
    settings.validate()?;
    let n = corr.len();
    if n < 4 {
        return Err(VoError::TooFewMatches {
            matches: n,
            required: 4,
        });
    }
    let bearings: Vec<Vector3<f64>> = corr
        .iter()
        .map(|c| k.bearing(c.pixel.x, c.pixel.y))
        .collect();
    let thr2 = settings.threshold_px * settings.threshold_px;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut best: Option<(usize, Pose)> = None;
    let mut needed = settings.max_iterations;
    let mut it = 0;
    let mut degenerate_samples = 0usize;
    while it < needed.min(settings.max_iterations) {
        it += 1;
        let i0 = rng.random_range(0..n);
        let mut i1 = rng.random_range(0..n - 1);
        if i1 >= i0 {
            i1 += 1;
        }
        let mut i2 = rng.random_range(0..n - 2);
        for lo in [i0.min(i1), i0.max(i1)] {
            if i2 >= lo {
                i2 += 1;
            }
        }
        let w = [corr[i0].world, corr[i1].world, corr[i2].world];
        let area = (w[1] - w[0]).cross(&(w[2] - w[0])).norm();
        let span = (w[1] - w[0]).norm().max((w[2] - w[0]).norm());
        if area < 1e-6 * span * span.max(1e-9) {
            degenerate_samples += 1;
            continue;
        }
        for pose in p3p(w, [bearings[i0], bearings[i1], bearings[i2]]) {
            let count = corr.iter().filter(|c| is_inlier(k, &pose, c, thr2)).count();
            if best.as_ref().is_none_or(|(b, _)| count > *b) {
                best = Some((count, pose));
                let ratio = count as f64 / n as f64;
                let denom = (1.0 - ratio.powi(3)).ln();
                needed = if denom < 0.0 {
                    ((1.0 - settings.confidence).ln() / denom).ceil().max(1.0) as usize
                } else {
                    settings.max_iterations
                };
            }
        }
    }
    let Some((ransac_inliers, pose0)) = best else {
        return Err(VoError::DegenerateGeometry {
            reason: if degenerate_samples == it {
                "every sampled triple of 3D points is collinear"
            } else {
                "no sampled triple gave a P3P solution"
            },
        });
    };
    if ransac_inliers < 4 {
        return Err(VoError::TooFewInliers {
            inliers: ransac_inliers,
            matches: n,
            required: settings.min_inliers,
        });
    }
    let mut pose = pose0;
    let mut inliers: Vec<usize> = (0..n)
        .filter(|&i| is_inlier(k, &pose, &corr[i], thr2))
        .collect();
    for _ in 0..2 {
        pose = refine_pose(k, corr, &inliers, pose, settings.refine_iterations)?.0;
        let next: Vec<usize> = (0..n)
            .filter(|&i| is_inlier(k, &pose, &corr[i], thr2))
            .collect();
        if next == inliers {
            break;
        }
        inliers = next;
        if inliers.len() < 4 {
            break;
        }
    }
    // Recompute the reported error from the final pose and inliers.
    let sq: f64 = inliers
        .iter()
        .filter_map(|&i| residual(k, &pose, &corr[i]))
        .map(|r| r.norm_squared())
        .sum();
    let rms = if inliers.is_empty() {
        f64::INFINITY
    } else {
        (sq / inliers.len() as f64).sqrt()
    };
    if inliers.len() < settings.min_inliers {
        return Err(VoError::TooFewInliers {
            inliers: inliers.len(),
            matches: n,
            required: settings.min_inliers,
        });
    }
    Ok(PnpResult {
        pose,
        inliers,
        iterations: it,
        ransac_inliers,
        rms_px: rms,
    })
}

/// `Matrix4` of a pose (homogeneous world-to-camera transform), for interoperability.
pub fn pose_matrix(p: &Pose) -> Matrix4<f64> {
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(p.rotation.matrix());
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&p.translation);
    m
}
