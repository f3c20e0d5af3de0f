//! PnP on synthetic 3D points with a known pose: exact P3P, RANSAC with noise and outliers,
//! typed failures.

use nalgebra::{Rotation3, Vector2, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sightline_vo::pnp::{p3p, real_roots_quartic};
use sightline_vo::{solve_pnp_ransac, Correspondence, Intrinsics, PnpSettings, Pose, VoError};

const K: Intrinsics = Intrinsics {
    fx: 400.0,
    fy: 400.0,
    cx: 400.0,
    cy: 300.0,
};

fn true_pose() -> Pose {
    Pose {
        rotation: Rotation3::from_euler_angles(0.05, -0.3, 0.02),
        translation: Vector3::new(0.4, -0.2, 1.5),
    }
}

/// Points in front of the camera (camera-frame depth 3..30 m, inside the image), in world
/// coordinates.
fn scene(n: usize, seed: u64) -> Vec<Vector3<f64>> {
    let pose = true_pose();
    let inv = pose.inverse();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let u = rng.random_range(20.0..780.0);
            let v = rng.random_range(20.0..580.0);
            let z = rng.random_range(3.0..30.0);
            inv.transform(&K.back_project(u, v, z))
        })
        .collect()
}

/// `||R_a^T R_b - I||_F / sqrt 2`, equal to `2 sin(theta / 2)` for the relative angle `theta`
/// (no `acos`, which is NaN when rounding pushes the trace past 3).
fn angle_between(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
    ((a.inverse() * b).matrix() - nalgebra::Matrix3::identity()).norm() / 2f64.sqrt()
}

#[test]
fn quartic_roots_match_a_product_of_known_factors() {
    // (v - 1)(v + 2)(v - 0.5)(v^2 + 1) has real roots 1, -2, 0.5 (degree 5 -> use the quartic
    // (v - 1)(v + 2)(v - 0.5)(v - 3)).
    let roots = [1.0, -2.0, 0.5, 3.0];
    // Expand prod (v - r_i).
    let mut c = vec![1.0];
    for r in roots {
        let mut next = vec![0.0; c.len() + 1];
        for (i, a) in c.iter().enumerate() {
            next[i] -= r * a;
            next[i + 1] += a;
        }
        c = next;
    }
    let mut got = real_roots_quartic([c[0], c[1], c[2], c[3], c[4]]);
    got.sort_by(f64::total_cmp);
    let mut want = roots.to_vec();
    want.sort_by(f64::total_cmp);
    assert_eq!(got.len(), 4);
    for (g, w) in got.iter().zip(&want) {
        assert!((g - w).abs() < 1e-12, "{got:?}");
    }
    // v^4 + 1 has no real root.
    assert!(real_roots_quartic([1.0, 0.0, 0.0, 0.0, 1.0]).is_empty());
}

#[test]
fn p3p_recovers_the_true_pose_among_its_solutions() {
    let pose = true_pose();
    for seed in 0..50 {
        let w = scene(3, seed);
        let b: Vec<Vector3<f64>> = w.iter().map(|p| pose.transform(p).normalize()).collect();
        let sols = p3p([w[0], w[1], w[2]], [b[0], b[1], b[2]]);
        assert!(
            !sols.is_empty() && sols.len() <= 4,
            "seed {seed}: {}",
            sols.len()
        );
        let best = sols
            .iter()
            .map(|s| {
                angle_between(&s.rotation, &pose.rotation)
                    + (s.translation - pose.translation).norm()
            })
            .fold(f64::INFINITY, f64::min);
        assert!(best < 1e-6, "seed {seed}: closest solution off by {best}");
        // Every returned solution reprojects the three points onto their bearings.
        for s in &sols {
            for (p, bb) in w.iter().zip(&b) {
                let c = s.transform(p);
                assert!(c.z > 0.0 && (c.normalize() - bb).norm() < 1e-6);
            }
        }
    }
}

fn observations(
    points: &[Vector3<f64>],
    noise_px: f64,
    outlier_fraction: f64,
    seed: u64,
) -> Vec<Correspondence> {
    let pose = true_pose();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    points
        .iter()
        .map(|p| {
            let px = K.project(&pose.transform(p)).unwrap();
            let pixel = if rng.random::<f64>() < outlier_fraction {
                Vector2::new(rng.random_range(0.0..800.0), rng.random_range(0.0..600.0))
            } else {
                // Uniform noise in a box of half-width noise_px (bounded, like quantisation).
                px + Vector2::new(
                    rng.random_range(-noise_px..=noise_px),
                    rng.random_range(-noise_px..=noise_px),
                )
            };
            Correspondence {
                world: *p,
                pixel,
                sigma: 1.0,
            }
        })
        .collect()
}

#[test]
fn ransac_with_noise_and_outliers_finds_the_pose() {
    let pose = true_pose();
    let pts = scene(300, 7);
    let corr = observations(&pts, 0.5, 0.4, 8);
    let r = solve_pnp_ransac(&K, &corr, &PnpSettings::default(), 42).unwrap();
    let rot_err = angle_between(&r.pose.rotation, &pose.rotation);
    let centre_err = (r.pose.camera_center() - pose.camera_center()).norm();
    assert!(rot_err < 2e-3, "rotation error {rot_err}");
    assert!(centre_err < 0.02, "camera centre error {centre_err}");
    // About 60% inliers, and every reported inlier is within the threshold.
    assert!(
        (150..=200).contains(&r.inliers.len()),
        "{}",
        r.inliers.len()
    );
    assert!(r.rms_px < 1.0);
    // The same seed gives the same result; the result does not depend on luck at this ratio.
    let again = solve_pnp_ransac(&K, &corr, &PnpSettings::default(), 42).unwrap();
    assert_eq!(r, again);
    let other = solve_pnp_ransac(&K, &corr, &PnpSettings::default(), 43).unwrap();
    assert!((other.pose.camera_center() - pose.camera_center()).norm() < 0.02);
}

#[test]
fn noiseless_correspondences_give_the_exact_pose() {
    let pose = true_pose();
    let pts = scene(80, 9);
    let corr = observations(&pts, 0.0, 0.0, 10);
    let r = solve_pnp_ransac(&K, &corr, &PnpSettings::default(), 1).unwrap();
    assert_eq!(r.inliers.len(), 80);
    assert!((r.pose.camera_center() - pose.camera_center()).norm() < 1e-8);
    assert!(angle_between(&r.pose.rotation, &pose.rotation) < 1e-9);
}

#[test]
fn failures_are_typed() {
    let s = PnpSettings::default();
    // Too few correspondences.
    let corr = observations(&scene(3, 1), 0.0, 0.0, 1);
    assert!(matches!(
        solve_pnp_ransac(&K, &corr, &s, 0),
        Err(VoError::TooFewMatches { matches: 3, .. })
    ));
    // Pure outliers: no pose has 50 inliers.
    let corr = observations(&scene(200, 2), 0.0, 1.0, 3);
    assert!(matches!(
        solve_pnp_ransac(&K, &corr, &s, 0),
        Err(VoError::TooFewInliers { .. })
    ));
    // Collinear world points: every triple is degenerate.
    let pose = true_pose();
    let line: Vec<Vector3<f64>> = (0..60)
        .map(|i| {
            pose.inverse()
                .transform(&Vector3::new(0.1 * i as f64 - 3.0, 0.05, 10.0))
        })
        .collect();
    let corr = observations(&line, 0.0, 0.0, 4);
    assert!(matches!(
        solve_pnp_ransac(&K, &corr, &s, 0),
        Err(VoError::DegenerateGeometry { .. })
    ));
    // Bad settings.
    let bad = PnpSettings {
        confidence: 1.0,
        ..PnpSettings::default()
    };
    assert!(matches!(
        solve_pnp_ransac(&K, &corr, &bad, 0),
        Err(VoError::InvalidParameter {
            name: "confidence",
            ..
        })
    ));
}
