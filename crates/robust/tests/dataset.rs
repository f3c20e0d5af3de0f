//! ErrorDataset validation and the spatial index against brute-force linear scans.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sightline_robust::{ErrorDataset, Norm, PointIndex, RobustError};

fn brute_nearest(pts: &[f64], dim: usize, x: &[f64], norm: Norm) -> f64 {
    pts.chunks_exact(dim)
        .map(|p| norm.dist(x, p))
        .fold(f64::INFINITY, f64::min)
}

fn brute_within(pts: &[f64], dim: usize, x: &[f64], r: f64, norm: Norm) -> Vec<usize> {
    pts.chunks_exact(dim)
        .enumerate()
        .filter(|(_, p)| norm.dist(x, p) <= r)
        .map(|(i, _)| i)
        .collect()
}

#[test]
fn norms_closed_form() {
    let v = [3.0, -4.0, 1.0];
    assert_eq!(Norm::Inf.of(&v), 4.0); // exact: max of exactly representable values
    assert_eq!(Norm::One.of(&v), 8.0); // exact: small integer sums
    assert!((Norm::Two.of(&v) - 26f64.sqrt()).abs() <= 1e-15);
    assert_eq!(Norm::default(), Norm::Inf);
}

/// Nearest and radius queries agree with a linear scan on random data, for every norm and the
/// dimensions 1..=8 plus 12 (the linear fallback above the tree's limit). Distances are compared
/// to 1e-12 (both sides evaluate `Norm::dist` on the same pair, but a tie broken differently can
/// pick another point at the same distance); radius results must be the identical index sets.
#[test]
fn index_agrees_with_linear_scan() {
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    for &dim in &[1usize, 2, 3, 4, 5, 6, 8, 12] {
        for &norm in &[Norm::Inf, Norm::Two, Norm::One] {
            let n_pts = 3000;
            let pts: Vec<f64> = (0..n_pts * dim)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let idx = PointIndex::new(pts.clone(), dim, norm).unwrap();
            let r = 0.25 * (dim as f64).sqrt();
            for _ in 0..200 {
                let x: Vec<f64> = (0..dim).map(|_| rng.random_range(-1.2..1.2)).collect();
                let nn = idx.nearest(&x).unwrap();
                let bf = brute_nearest(&pts, dim, &x, norm);
                assert!(
                    (nn.distance - bf).abs() <= 1e-12,
                    "dim {dim} {norm:?}: {} vs {bf}",
                    nn.distance
                );
                assert!((norm.dist(&x, idx.point(nn.index)) - nn.distance).abs() <= 1e-15);
                let w: Vec<usize> = idx.within(&x, r).unwrap().iter().map(|n| n.index).collect();
                let mut ws = w.clone();
                ws.sort();
                assert_eq!(
                    ws,
                    brute_within(&pts, dim, &x, r, norm),
                    "dim {dim} {norm:?}"
                );
            }
        }
    }
}

/// 30,000 points in 8 dimensions: many queries, checked against a linear scan on a subset.
#[test]
fn large_index_many_queries() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let dim = 8;
    let pts: Vec<f64> = (0..30_000 * dim)
        .map(|_| rng.random_range(0.0..1.0))
        .collect();
    let idx = PointIndex::new(pts.clone(), dim, Norm::Inf).unwrap();
    let mut checked = 0;
    for q in 0..20_000 {
        let x: Vec<f64> = (0..dim).map(|_| rng.random_range(0.0..1.0)).collect();
        let nn = idx.nearest(&x).unwrap();
        if q % 100 == 0 {
            assert!((nn.distance - brute_nearest(&pts, dim, &x, Norm::Inf)).abs() <= 1e-12);
            checked += 1;
        }
    }
    assert_eq!(checked, 200);
}

/// Points on an exact lattice (many equal coordinates, exact ties on the radius boundary):
/// inclusive boundaries must match the scan exactly.
#[test]
fn lattice_ties_and_duplicates() {
    let mut pts = Vec::new();
    for i in 0..20 {
        for j in 0..20 {
            pts.extend_from_slice(&[i as f64 * 0.5, j as f64 * 0.5]);
        }
    }
    // Duplicates of one point.
    for _ in 0..50 {
        pts.extend_from_slice(&[1.0, 1.0]);
    }
    for &norm in &[Norm::Inf, Norm::Two, Norm::One] {
        let idx = PointIndex::new(pts.clone(), 2, norm).unwrap();
        for &(x, r) in &[
            ([1.0, 1.0], 0.5),
            ([2.0, 3.0], 1.0),
            ([0.25, 0.25], 0.25),
            ([9.5, 9.5], 0.0),
        ] {
            let mut w: Vec<usize> = idx.within(&x, r).unwrap().iter().map(|n| n.index).collect();
            w.sort();
            assert_eq!(
                w,
                brute_within(&pts, 2, &x, r, norm),
                "{norm:?} x {x:?} r {r}"
            );
        }
        assert_eq!(idx.nearest(&[1.0, 1.0]).unwrap().distance, 0.0); // exact: point is present
    }
}

#[test]
fn dataset_accessors_and_r0() {
    let xs = vec![vec![0.0, 0.0], vec![1.0, 0.0], vec![0.0, 2.0]];
    let es = vec![vec![0.1, -0.3], vec![0.2, 0.0], vec![-0.05, 0.05]];
    let d = ErrorDataset::new(&xs, &es, Norm::Inf).unwrap();
    assert_eq!((d.len(), d.state_dim(), d.error_dim()), (3, 2, 2));
    assert!((d.r0() - 0.3).abs() <= 1e-15);
    let d1 = ErrorDataset::new(&xs, &es, Norm::One).unwrap();
    assert!((d1.r0() - 0.4).abs() <= 1e-15);
    let nn = d.nearest(&[0.9, 0.4]).unwrap();
    assert_eq!(nn.index, 1);
    assert!((nn.distance - 0.4).abs() <= 1e-15);
    let w = d.within(&[0.0, 0.9], 1.1).unwrap();
    assert_eq!(w.iter().map(|n| n.index).collect::<Vec<_>>(), vec![0, 1, 2]); // distances 0.9, 1.0, 1.1
    let json = serde_json::to_string(&d).unwrap();
    let back: ErrorDataset = serde_json::from_str(&json).unwrap();
    assert_eq!(back.len(), 3);
    assert_eq!(back.error(0), d.error(0));
    assert!(serde_json::from_str::<ErrorDataset>(
        r#"{"states":[[0.0],[1.0,2.0]],"errors":[[0.0],[0.0]]}"#
    )
    .is_err());
}

#[test]
fn dataset_validation_names_the_sample() {
    let ok_x = vec![vec![0.0, 0.0], vec![1.0, 0.0], vec![0.0, 2.0]];
    let ok_e = vec![vec![0.1], vec![0.2], vec![0.3]];
    assert!(matches!(
        ErrorDataset::new(&[], &[], Norm::Inf),
        Err(RobustError::Empty { .. })
    ));
    let mut x = ok_x.clone();
    x[2] = vec![0.0];
    assert!(matches!(
        ErrorDataset::new(&x, &ok_e, Norm::Inf),
        Err(RobustError::SampleDimension {
            what: "state x",
            index: 2,
            expected: 2,
            got: 1
        })
    ));
    let mut e = ok_e.clone();
    e[1] = vec![0.0, 1.0];
    assert!(matches!(
        ErrorDataset::new(&ok_x, &e, Norm::Inf),
        Err(RobustError::SampleDimension {
            what: "error e",
            index: 1,
            ..
        })
    ));
    let mut x = ok_x.clone();
    x[1][1] = f64::NAN;
    assert!(matches!(
        ErrorDataset::new(&x, &ok_e, Norm::Inf),
        Err(RobustError::NonFiniteSample {
            what: "state x",
            index: 1,
            component: 1,
            ..
        })
    ));
    let mut e = ok_e.clone();
    e[2][0] = f64::INFINITY;
    assert!(matches!(
        ErrorDataset::new(&ok_x, &e, Norm::Inf),
        Err(RobustError::NonFiniteSample {
            what: "error e",
            index: 2,
            component: 0,
            ..
        })
    ));
    assert!(matches!(
        ErrorDataset::new(&ok_x, &ok_e[..2], Norm::Inf),
        Err(RobustError::DimensionMismatch { .. })
    ));
    let d = ErrorDataset::new(&ok_x, &ok_e, Norm::Inf).unwrap();
    assert!(matches!(
        d.nearest(&[0.0]),
        Err(RobustError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        d.within(&[0.0, 0.0], -1.0),
        Err(RobustError::InvalidParameter { .. })
    ));
    assert!(matches!(
        d.nearest(&[f64::NAN, 0.0]),
        Err(RobustError::NonFiniteSample { .. })
    ));
}
