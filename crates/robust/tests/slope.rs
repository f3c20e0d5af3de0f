//! Proposition 3.2: slope estimation against closed forms, determinism across thread counts.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sightline_lti::Mat;
use sightline_robust::{
    estimate_slope, estimate_slope_from_samples, grid_points_per_ball, margin_corrected_slope,
    ErrorOracle, GenerativeModel, LocalSamples, Norm, PerceptionError, PerceptionMap, RobustError,
    SamplingScheme,
};

/// `e(x) = M x`: slope `||M||` (induced norm) around every point, at every distance.
struct Linear {
    m: Vec<Vec<f64>>,
}

impl ErrorOracle for Linear {
    fn state_dim(&self) -> usize {
        self.m[0].len()
    }
    fn error_dim(&self) -> usize {
        self.m.len()
    }
    fn error(&self, x: &[f64], e: &mut [f64]) {
        for (ei, row) in e.iter_mut().zip(&self.m) {
            *ei = row.iter().zip(x).map(|(a, b)| a * b).sum();
        }
    }
}

/// Scalar `e(x) = x^2`: around `x_d = 0` the slope `|x|` is maximal at distance `r`.
struct Square;

impl ErrorOracle for Square {
    fn state_dim(&self) -> usize {
        1
    }
    fn error_dim(&self) -> usize {
        1
    }
    fn error(&self, x: &[f64], e: &mut [f64]) {
        e[0] = x[0] * x[0];
    }
}

fn inf_induced(m: &[Vec<f64>]) -> f64 {
    m.iter()
        .map(|r| r.iter().map(|a| a.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// For a linear error the inf-norm slope is the max absolute row sum, attained along a sign
/// vector. The grid (cell centres, odd or even `m >= 2`) contains `x_d + (r - r/m) sign`, so the
/// grid estimate is exact, for every centre; tolerance 1e-12 relative covers the rounding of
/// `||M h|| / ||h||`.
#[test]
fn grid_is_exact_for_linear_errors() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for &n in &[1usize, 2, 3] {
        let m: Vec<Vec<f64>> = (0..2)
            .map(|_| (0..n).map(|_| rng.random_range(-2.0..2.0)).collect())
            .collect();
        let truth = inf_induced(&m);
        let centers: Vec<Vec<f64>> = (0..5)
            .map(|_| (0..n).map(|_| rng.random_range(-1.0..1.0)).collect())
            .collect();
        for &eps in &[0.5, 0.2, 0.1] {
            let est = estimate_slope(
                &Linear { m: m.clone() },
                &centers,
                1.0,
                Norm::Inf,
                SamplingScheme::Grid { eps },
            )
            .unwrap();
            assert!(
                (est.max - truth).abs() <= 1e-12 * truth,
                "n {n} eps {eps}: {} vs {truth}",
                est.max
            );
            let mm = (1.0 / eps).ceil() as usize;
            assert_eq!(
                est.samples_per_point[0] + est.skipped_coincident / 5,
                mm.pow(n as u32)
            );
            assert_eq!(
                grid_points_per_ball(Norm::Inf, n, 1.0, eps).unwrap(),
                mm.pow(n as u32) as u128
            );
            // The Prop 3.2 correction with L = ||M|| (Lipschitz constant) and tau = r is an upper bound.
            assert!(est.corrected(truth, 1.0).unwrap() >= truth);
        }
    }
}

/// `e(x) = x^2` around 0 with radius r: the true slope is `r` (at `|x| = r`), the grid's largest
/// point is `r - r/m`, so `S_hat = r (1 - 1/m)` exactly; Prop. 3.2 with `L = 2r` (Lipschitz on
/// `[-r, r]`) and `tau = r` bounds the truth.
#[test]
fn grid_closed_form_for_square() {
    let r = 0.8;
    for &eps in &[0.4, 0.1, 0.01] {
        let est = estimate_slope(
            &Square,
            &[vec![0.0]],
            r,
            Norm::Inf,
            SamplingScheme::Grid { eps },
        )
        .unwrap();
        let m = (r / eps).ceil();
        let expect = r * (1.0 - 1.0 / m);
        assert!((est.max - expect).abs() <= 1e-12, "{} vs {expect}", est.max);
        let bound = est.corrected(2.0 * r, r).unwrap();
        assert!(bound >= r, "corrected {bound} < true slope {r}");
        assert!(
            (bound - margin_corrected_slope(est.max, eps, r, r, 2.0 * r).unwrap()).abs() <= 1e-15
        );
    }
}

/// In the 2-norm and 1-norm the grid points are mapped into the ball, so the estimate never
/// exceeds the true slope; for `e = x^2` in 1D every norm is |x| and the estimate approaches r.
#[test]
fn other_norms_stay_below_truth_and_converge() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let m: Vec<Vec<f64>> = (0..2)
        .map(|_| (0..2).map(|_| rng.random_range(-2.0..2.0)).collect())
        .collect();
    // Induced 2-norm of a 2x2 matrix: sqrt of the largest eigenvalue of M^T M (closed form).
    let (a, b, c, d) = (m[0][0], m[0][1], m[1][0], m[1][1]);
    let (p, q, s) = (a * a + c * c, a * b + c * d, b * b + d * d);
    let two = (0.5 * (p + s) + (0.25 * (p - s).powi(2) + q * q).sqrt()).sqrt();
    // Induced 1-norm: max absolute column sum.
    let one = (a.abs() + c.abs()).max(b.abs() + d.abs());
    for (norm, truth) in [(Norm::Two, two), (Norm::One, one)] {
        let est = estimate_slope(
            &Linear { m: m.clone() },
            &[vec![0.3, -0.2]],
            1.0,
            norm,
            SamplingScheme::Grid { eps: 0.02 },
        )
        .unwrap();
        assert!(est.max <= truth * (1.0 + 1e-12));
        // A 0.02-cover direction error gives a relative slope error O(eps / r): allow 5%.
        assert!(est.max >= 0.95 * truth, "{norm:?}: {} vs {truth}", est.max);
    }
}

/// Uniform sampling never overestimates, is reproducible, and the per-point results are the
/// same whatever the thread count.
#[test]
fn uniform_is_deterministic_across_thread_counts() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let m: Vec<Vec<f64>> = (0..2)
        .map(|_| (0..3).map(|_| rng.random_range(-2.0..2.0)).collect())
        .collect();
    let truth = inf_induced(&m);
    let centers: Vec<Vec<f64>> = (0..64)
        .map(|_| (0..3).map(|_| rng.random_range(-1.0..1.0)).collect())
        .collect();
    let oracle = Linear { m };
    let scheme = SamplingScheme::Uniform {
        samples_per_point: 500,
        seed: 77,
    };
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| estimate_slope(&oracle, &centers, 0.5, Norm::Inf, scheme).unwrap())
    };
    let a = run(1);
    let b = run(2);
    assert_eq!(a, b); // bit-identical: structural (same streams, same order)
    assert!(a.max <= truth * (1.0 + 1e-12) && a.max >= 0.8 * truth);
    assert_eq!(a.seed, Some(77));
    assert!(a.median <= a.q90 && a.q90 <= a.q99 && a.q99 <= a.max);
    let c = estimate_slope(
        &oracle,
        &centers,
        0.5,
        Norm::Inf,
        SamplingScheme::Uniform {
            samples_per_point: 500,
            seed: 78,
        },
    )
    .unwrap();
    assert_ne!(a.per_point, c.per_point);
    assert!(a.corrected(1.0, 0.5).is_err()); // no cover radius for random samples
}

/// The samples API on the grid's own points reproduces the grid estimate, skips far points and
/// the centre.
#[test]
fn from_samples_matches_oracle() {
    let r: f64 = 0.5;
    let eps: f64 = 0.1;
    let m = (r / eps).ceil() as usize; // 5: odd, so the centre is a grid point
    let centre = 0.2;
    let states: Vec<Vec<f64>> = (0..m)
        .map(|k| vec![centre - r + (2 * k + 1) as f64 * r / m as f64])
        .chain([vec![centre + 2.0]])
        .collect();
    let errors: Vec<Vec<f64>> = states.iter().map(|x| vec![x[0] * x[0]]).collect();
    let grp = LocalSamples {
        x_d: vec![centre],
        e_d: vec![centre * centre],
        states,
        errors,
    };
    let est = estimate_slope_from_samples(&[grp], r, Norm::Inf).unwrap();
    let direct = estimate_slope(
        &Square,
        &[vec![centre]],
        r,
        Norm::Inf,
        SamplingScheme::Grid { eps },
    )
    .unwrap();
    // Same points, same arithmetic up to the grid formula's rounding.
    assert!((est.max - direct.max).abs() <= 1e-12);
    assert_eq!(est.skipped_outside, 1);
    assert_eq!(est.skipped_coincident, 1);
    assert_eq!(direct.skipped_coincident, 1);
    assert_eq!(est.samples_per_point, vec![m - 1]);
    // For x^2 around c the slope to x is |x + c|; the largest is at x = c + r - r/m.
    assert!((est.max - (2.0 * centre + r - r / m as f64)).abs() <= 1e-12);
}

/// The composed `e(x) = p(q(x)) - C x` through the traits.
#[test]
fn perception_error_composition() {
    struct Cam;
    impl GenerativeModel for Cam {
        type Observation = Vec<f32>;
        fn observe(&self, x: &[f64]) -> Vec<f32> {
            vec![x[0] as f32, x[1] as f32, (x[0] * x[1]) as f32]
        }
    }
    struct Reader;
    impl PerceptionMap<Vec<f32>> for Reader {
        fn output_dim(&self) -> usize {
            1
        }
        fn predict(&self, z: &Vec<f32>, y: &mut [f64]) {
            y[0] = z[0] as f64 + 0.1 * (z[2] as f64).sin();
        }
    }
    let c = Mat::from_row_slice(1, 2, &[1.0, 0.0]);
    let pe = PerceptionError::new(&Cam, &Reader, c).unwrap();
    let mut e = [0.0];
    pe.error(&[0.5, 0.25], &mut e);
    // p(q(x)) - x0 = 0.1 sin(x0 x1) up to f32 rounding of the observation (~1e-7 relative).
    assert!((e[0] - 0.1 * (0.125f64).sin()).abs() <= 1e-6);
    assert!(matches!(
        PerceptionError::new(&Cam, &Reader, Mat::zeros(2, 2)),
        Err(RobustError::DimensionMismatch { .. })
    ));
    // Around the origin, |0.1 sin(x0 x1)| <= 0.1 |x0 x1| <= 0.1 r ||x||_inf on the ball of radius
    // r = 0.5, so the slope is at most 0.05 (1e-6 slack for the f32 observation).
    let est = estimate_slope(
        &pe,
        &[vec![0.0, 0.0]],
        0.5,
        Norm::Inf,
        SamplingScheme::Grid { eps: 0.05 },
    )
    .unwrap();
    assert!(est.max <= 0.1 * 0.5 + 1e-6 && est.max > 0.0);
}

#[test]
fn validation() {
    let c = [vec![0.0]];
    let g = |eps| SamplingScheme::Grid { eps };
    assert!(matches!(
        estimate_slope(&Square, &c, 0.0, Norm::Inf, g(0.1)),
        Err(RobustError::InvalidParameter { name: "radius", .. })
    ));
    assert!(matches!(
        estimate_slope(&Square, &c, 1.0, Norm::Inf, g(0.0)),
        Err(RobustError::InvalidParameter { name: "eps", .. })
    ));
    assert!(matches!(
        estimate_slope(&Square, &[], 1.0, Norm::Inf, g(0.1)),
        Err(RobustError::Empty { .. })
    ));
    assert!(matches!(
        estimate_slope(
            &Square,
            &[vec![0.0], vec![0.0, 1.0]],
            1.0,
            Norm::Inf,
            g(0.1)
        ),
        Err(RobustError::SampleDimension { index: 1, .. })
    ));
    assert!(matches!(
        estimate_slope(
            &Linear {
                m: vec![vec![1.0; 8]]
            },
            &[vec![0.0; 8]],
            1.0,
            Norm::Inf,
            g(0.01)
        ),
        Err(RobustError::TooManySamples { .. })
    ));
    assert!(matches!(
        estimate_slope(
            &Square,
            &c,
            1.0,
            Norm::Inf,
            SamplingScheme::Uniform {
                samples_per_point: 0,
                seed: 0
            }
        ),
        Err(RobustError::InvalidParameter {
            name: "samples_per_point",
            ..
        })
    ));
    assert!(matches!(
        margin_corrected_slope(1.0, 0.1, 2.0, 1.0, 1.0),
        Err(RobustError::InvalidParameter { name: "tau", .. })
    ));
    assert!(matches!(
        margin_corrected_slope(1.0, 0.1, 0.0, 1.0, 1.0),
        Err(RobustError::InvalidParameter { name: "tau", .. })
    ));
    assert!(matches!(
        margin_corrected_slope(1.0, 0.0, 0.5, 1.0, 1.0),
        Err(RobustError::InvalidParameter { name: "eps", .. })
    ));
    assert!(matches!(
        margin_corrected_slope(1.0, 0.1, 0.5, 1.0, -1.0),
        Err(RobustError::InvalidParameter {
            name: "lipschitz",
            ..
        })
    ));
    // Prop 3.2 closed form: 2 (1 + 0.1/0.5) + 3 * 0.1/0.5 = 3.0.
    assert!((margin_corrected_slope(2.0, 0.1, 0.5, 1.0, 3.0).unwrap() - 3.0).abs() <= 1e-12);
    struct Nan;
    impl ErrorOracle for Nan {
        fn state_dim(&self) -> usize {
            1
        }
        fn error_dim(&self) -> usize {
            1
        }
        fn error(&self, x: &[f64], e: &mut [f64]) {
            e[0] = if x[0] > 0.5 { f64::NAN } else { 0.0 };
        }
    }
    assert!(matches!(
        estimate_slope(&Nan, &[vec![0.0], vec![0.6]], 0.1, Norm::Inf, g(0.05)),
        Err(RobustError::NonFiniteSample { index: 1, .. })
    ));
}

/// The shared lattice: for a linear error the slope is attained along a sign vector; with the
/// centres on the lattice and `r` a multiple of `h`, the ball's corners `x_d + r sign` are lattice
/// points, so the lattice estimate equals the max absolute row sum (the independent closed form)
/// to rounding. Off-lattice centres can only underestimate (every sample is a valid slope).
#[test]
fn lattice_is_exact_for_linear_errors_on_lattice_centres() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for &n in &[1usize, 2, 3] {
        let m: Vec<Vec<f64>> = (0..2)
            .map(|_| (0..n).map(|_| rng.random_range(-2.0..2.0)).collect())
            .collect();
        let truth = inf_induced(&m);
        let oracle = Linear { m };
        let h = 0.05;
        let centres: Vec<Vec<f64>> = (0..6)
            .map(|_| {
                (0..n)
                    .map(|_| rng.random_range(-20i64..20) as f64 * h)
                    .collect()
            })
            .collect();
        let est = estimate_slope(
            &oracle,
            &centres,
            0.2,
            Norm::Inf,
            SamplingScheme::Lattice { spacing: h },
        )
        .unwrap();
        assert!(
            (est.max - truth).abs() <= 1e-9 * truth,
            "n = {n}: lattice {} vs closed form {truth}",
            est.max
        );
        let off: Vec<Vec<f64>> = centres
            .iter()
            .map(|c| c.iter().map(|v| v + 0.0123).collect())
            .collect();
        let est = estimate_slope(
            &oracle,
            &off,
            0.2,
            Norm::Inf,
            SamplingScheme::Lattice { spacing: h },
        )
        .unwrap();
        assert!(est.max <= truth * (1.0 + 1e-12) && est.max >= 0.5 * truth);
    }
}

/// `e(x) = x^2` around `x_d`: the true slope over `B_r(x_d)` is `max_{|t| <= r} |2 x_d + t| =
/// 2|x_d| + r` (at `t = r sign(x_d)`), `L = 2(|x_d| + r)` on the ball, attained at distance `r`
/// (`tau = r`). Prop. 3.2 with the lattice's cover radius `eps = h` must bound the truth from
/// above, while the raw estimate stays below it; the shared lattice evaluates far fewer points
/// than the per-ball sum when the balls overlap.
#[test]
fn lattice_margin_bound_holds_and_samples_are_shared() {
    let r = 0.3;
    let h = 0.0371; // deliberately not a divisor of r: corners are not lattice points
    let centres: Vec<Vec<f64>> = (0..50).map(|i| vec![0.41 + 0.013 * i as f64]).collect();
    let est = estimate_slope(
        &Square,
        &centres,
        r,
        Norm::Inf,
        SamplingScheme::Lattice { spacing: h },
    )
    .unwrap();
    for (c, &s_hat) in centres.iter().zip(&est.per_point) {
        let truth = 2.0 * c[0].abs() + r;
        let l = 2.0 * (c[0].abs() + r);
        let bound = margin_corrected_slope(s_hat, h, r, r, l).unwrap();
        assert!(
            s_hat <= truth * (1.0 + 1e-12),
            "estimate {s_hat} above truth {truth}"
        );
        assert!(
            bound >= truth,
            "Prop. 3.2 bound {bound} below truth {truth}"
        );
    }
    let corrected = est.corrected(2.0 * (centres[49][0] + r), r).unwrap();
    assert!(corrected >= 2.0 * centres[49][0] + r);
    match est.scheme {
        sightline_robust::SchemeRecord::Lattice {
            evaluations, eps, ..
        } => {
            assert_eq!(eps, h);
            let per_ball: usize = est.samples_per_point.iter().sum();
            assert!(
                evaluations * 5 < per_ball,
                "shared lattice evaluated {evaluations} points for {per_ball} ball samples"
            );
        }
        other => panic!("scheme recorded as {other:?}"),
    }
}

/// The lattice scheme gives bit-identical estimates on 1 and 2 threads, refuses other norms and
/// spacings above `2 r`, and reports a non-finite error with the training point's index.
#[test]
fn lattice_determinism_and_validation() {
    let oracle = Linear {
        m: vec![vec![0.3, -1.1], vec![0.7, 0.2]],
    };
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let centres: Vec<Vec<f64>> = (0..300)
        .map(|_| vec![rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)])
        .collect();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                estimate_slope(
                    &oracle,
                    &centres,
                    0.25,
                    Norm::Inf,
                    SamplingScheme::Lattice { spacing: 0.02 },
                )
                .unwrap()
            })
    };
    assert_eq!(run(1), run(2));
    for (norm, spacing) in [(Norm::Two, 0.02), (Norm::Inf, 0.6), (Norm::Inf, -1.0)] {
        assert!(estimate_slope(
            &oracle,
            &centres,
            0.25,
            norm,
            SamplingScheme::Lattice { spacing }
        )
        .is_err());
    }
    struct NanAt;
    impl ErrorOracle for NanAt {
        fn state_dim(&self) -> usize {
            1
        }
        fn error_dim(&self) -> usize {
            1
        }
        fn error(&self, x: &[f64], e: &mut [f64]) {
            e[0] = if x[0] > 0.95 { f64::NAN } else { x[0] };
        }
    }
    let err = estimate_slope(
        &NanAt,
        &[vec![0.0], vec![0.8]],
        0.2,
        Norm::Inf,
        SamplingScheme::Lattice { spacing: 0.05 },
    )
    .unwrap_err();
    assert!(
        matches!(err, RobustError::NonFiniteSample { index: 1, .. }),
        "{err:?}"
    );
}
