//! Lemma 3.1 as a property: for random error functions that are S-slope bounded around the
//! training points, every x in X_gamma has ||e(x)|| <= gamma and b(x) >= ||e(x)||.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sightline_robust::{bin_profile, ErrorDataset, Norm, ProfilePoint, RobustError, SafeSet};

/// `||(1,..,1)||` in `norm` for `p` entries: turns a per-component bound into a vector bound.
fn ones_norm(norm: Norm, p: usize) -> f64 {
    match norm {
        Norm::Inf => 1.0,
        Norm::Two => (p as f64).sqrt(),
        Norm::One => p as f64,
    }
}

/// Dual norm of `w` (so that `|w . v| <= dual(w) ||v||`).
fn dual(norm: Norm, w: &[f64]) -> f64 {
    match norm {
        Norm::Inf => Norm::One.of(w),
        Norm::Two => Norm::Two.of(w),
        Norm::One => Norm::Inf.of(w),
    }
}

/// A random error function `e(x) = c + S_true * g(x)`, where each component of `g` is one of
///  * `sin(w.x + phase) / dual(w)` (1-Lipschitz),
///  * `clamp(w.x, -1, 1) / dual(w)` (piecewise linear, slope <= 1),
///  * `dist(x, D) * sign(sin(7 w.x))` (not continuous, but `|g_j(x) - g_j(x_d)| <= ||x - x_d||`
///    for every training point `x_d` because `g_j(x_d) = 0`: slope bounded, not Lipschitz),
///
/// all divided by `ones_norm` so that `||g(x) - g(x_d)|| <= ||x - x_d||`. For the first two kinds
/// this holds for any pair of points; for the third only around training points, which is all
/// Lemma 3.1 asks. So `e` is `S_true`-slope bounded around the data for any radius.
struct ErrorFn {
    c: Vec<f64>,
    s_true: f64,
    comps: Vec<(u8, Vec<f64>, f64)>,
    train: Vec<Vec<f64>>,
    norm: Norm,
}

impl ErrorFn {
    fn eval(&self, x: &[f64]) -> Vec<f64> {
        let p = self.c.len();
        let k = ones_norm(self.norm, p);
        let dist = self
            .train
            .iter()
            .map(|d| self.norm.dist(x, d))
            .fold(f64::INFINITY, f64::min);
        self.comps
            .iter()
            .zip(&self.c)
            .map(|((kind, w, ph), c)| {
                let wx: f64 = w.iter().zip(x).map(|(a, b)| a * b).sum();
                let g = match kind {
                    0 => (wx + ph).sin() / dual(self.norm, w),
                    1 => wx.clamp(-1.0, 1.0) / dual(self.norm, w),
                    _ => dist * if (7.0 * wx).sin() >= 0.0 { 1.0 } else { -1.0 },
                };
                c + self.s_true * g / k
            })
            .collect()
    }
}

fn random_case(rng: &mut ChaCha8Rng, norm: Norm) -> (ErrorFn, ErrorDataset, f64) {
    let n = rng.random_range(1..=4usize);
    let p = rng.random_range(1..=3usize);
    let n_train = rng.random_range(5..60usize);
    let train: Vec<Vec<f64>> = (0..n_train)
        .map(|_| (0..n).map(|_| rng.random_range(-2.0..2.0)).collect())
        .collect();
    let f = ErrorFn {
        c: (0..p).map(|_| rng.random_range(-0.3..0.3)).collect(),
        s_true: rng.random_range(0.0..2.0),
        comps: (0..p)
            .map(|_| {
                (
                    rng.random_range(0..3u8),
                    (0..n).map(|_| rng.random_range(-3.0..3.0)).collect(),
                    rng.random_range(0.0..6.3),
                )
            })
            .collect(),
        train: train.clone(),
        norm,
    };
    let errs: Vec<Vec<f64>> = train.iter().map(|x| f.eval(x)).collect();
    let data = ErrorDataset::new(&train, &errs, norm).unwrap();
    let radius = rng.random_range(0.2..1.5);
    (f, data, radius)
}

/// Rounding slack: b(x) and ||e(x)|| are sums of a handful of O(1) terms.
const TOL: f64 = 1e-12;

#[test]
fn lemma_3_1_bound_holds_for_slope_bounded_errors() {
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let (mut n_inside, mut n_total) = (0usize, 0usize);
    for case in 0..300 {
        let norm = [Norm::Inf, Norm::Two, Norm::One][case % 3];
        let (f, data, radius) = random_case(&mut rng, norm);
        // Any S >= S_true is a valid slope bound.
        let slope = f.s_true * rng.random_range(1.0..1.5);
        let set = SafeSet::new(data.clone(), slope, radius).unwrap();
        for _ in 0..100 {
            // Points near a random training point, inside and outside B_r.
            let d = data.state(rng.random_range(0..data.len())).to_vec();
            let x: Vec<f64> = d
                .iter()
                .map(|v| v + rng.random_range(-1.5..1.5) * radius)
                .collect();
            let ex = norm.of(&f.eval(&x));
            let b = set.error_bound(&x).unwrap();
            // Independent brute-force evaluation of b(x) from its definition.
            let bf = (0..data.len())
                .filter(|&i| norm.dist(&x, data.state(i)) <= radius)
                .map(|i| data.error_norm(i) + slope * norm.dist(&x, data.state(i)))
                .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.min(v))));
            match (b, bf) {
                (Some(b), Some(bf)) => assert!((b - bf).abs() <= TOL * (1.0 + bf)),
                (None, None) => {}
                _ => panic!("case {case}: index bound {b:?} vs brute force {bf:?}"),
            }
            n_total += 1;
            if let Some(b) = b {
                n_inside += 1;
                assert!(ex <= b + TOL, "case {case}: ||e(x)|| = {ex} > b(x) = {b}");
                let gamma = b * rng.random_range(0.9..1.2);
                if set.contains(&x, gamma).unwrap() {
                    assert!(ex <= gamma + TOL);
                }
                assert!(set.contains(&x, b).unwrap());
            } else {
                assert!(!set.contains(&x, 1e9).unwrap());
            }
        }
    }
    // Non-vacuity: a good share of the sampled points lie in the safe set.
    assert!(n_inside * 4 > n_total, "{n_inside} of {n_total} inside");
}

/// The same construction with a slope bound that is too small (S_true / 4) violates the bound
/// somewhere: the property test above would catch an error_bound that ignored S.
#[test]
fn too_small_slope_is_caught() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut violations = 0;
    for _ in 0..100 {
        let (f, data, radius) = random_case(&mut rng, Norm::Inf);
        if f.s_true < 0.5 {
            continue;
        }
        let set = SafeSet::new(data.clone(), f.s_true / 4.0, radius).unwrap();
        for _ in 0..50 {
            let d = data.state(rng.random_range(0..data.len())).to_vec();
            let x: Vec<f64> = d
                .iter()
                .map(|v| v + rng.random_range(-1.0..1.0) * radius)
                .collect();
            if let Some(b) = set.error_bound(&x).unwrap() {
                if Norm::Inf.of(&f.eval(&x)) > b + 1e-9 {
                    violations += 1;
                }
            }
        }
    }
    assert!(violations > 0);
}

#[test]
fn error_bound_closed_form() {
    // Training points 0 and 2 on a line, errors 0.1 and 0.5, S = 0.5, r = 1.5.
    let data =
        ErrorDataset::new(&[vec![0.0], vec![2.0]], &[vec![0.1], vec![-0.5]], Norm::Inf).unwrap();
    let set = SafeSet::new(data, 0.5, 1.5).unwrap();
    // x = 1: min(0.1 + 0.5, 0.5 + 0.5) = 0.6.
    assert!((set.error_bound(&[1.0]).unwrap().unwrap() - 0.6).abs() <= 1e-15);
    // x = 1.8: both within 1.5: min(0.1 + 0.9, 0.5 + 0.1) = 0.6.
    assert!((set.error_bound(&[1.8]).unwrap().unwrap() - 0.6).abs() <= 1e-15);
    // x = -1.2: only 0 within r: 0.1 + 0.6 = 0.7.
    assert!((set.error_bound(&[-1.2]).unwrap().unwrap() - 0.7).abs() <= 1e-15);
    // x = -1.6: nothing within r.
    assert_eq!(set.error_bound(&[-1.6]).unwrap(), None);
    assert!(set.contains(&[1.0], 0.6).unwrap() && !set.contains(&[1.0], 0.59).unwrap());
    assert!(matches!(
        set.contains(&[1.0], f64::NAN),
        Err(RobustError::InvalidParameter { name: "gamma", .. })
    ));
    assert!(matches!(
        set.error_bound(&[1.0, 2.0]),
        Err(RobustError::DimensionMismatch { .. })
    ));
}

#[test]
fn bad_parameters() {
    let data = ErrorDataset::new(&[vec![0.0]], &[vec![0.1]], Norm::Inf).unwrap();
    assert!(matches!(
        SafeSet::new(data.clone(), -1.0, 1.0),
        Err(RobustError::InvalidParameter { name: "slope", .. })
    ));
    assert!(matches!(
        SafeSet::new(data.clone(), 1.0, 0.0),
        Err(RobustError::InvalidParameter { name: "radius", .. })
    ));
    assert!(matches!(
        SafeSet::new(data, 1.0, f64::NAN),
        Err(RobustError::InvalidParameter { name: "radius", .. })
    ));
}

#[test]
fn profile_and_bins() {
    let data = ErrorDataset::new(
        &[vec![0.0, 0.0], vec![4.0, 0.0]],
        &[vec![0.0], vec![0.2]],
        Norm::Inf,
    )
    .unwrap();
    let set = SafeSet::new(data, 1.0, 1.0).unwrap();
    let test = ErrorDataset::new(
        &[
            vec![0.1, 0.0],
            vec![0.5, 0.3],
            vec![3.0, 0.2],
            vec![2.0, 0.0],
            vec![4.0, 0.05],
        ],
        &[vec![0.05], vec![-0.4], vec![0.9], vec![2.0], vec![0.1]],
        Norm::Inf,
    )
    .unwrap();
    let prof = set.error_profile(&test).unwrap();
    let expect_d = [0.1, 0.5, 1.0, 2.0, 0.05];
    let expect_nn = [0, 0, 1, 0, 1];
    for (k, p) in prof.iter().enumerate() {
        assert!(
            (p.distance_to_nearest - expect_d[k]).abs() <= 1e-15,
            "{k}: {p:?}"
        );
        assert_eq!(p.nearest_index, expect_nn[k]);
    }
    assert!((prof[1].error_norm - 0.4).abs() <= 1e-15);
    // bounds: 0 + 0.1; 0 + 0.5; 0.2 + 1.0 (at distance exactly r, inclusive); none; 0.2 + 0.05.
    assert!((prof[0].bound.unwrap() - 0.1).abs() <= 1e-15);
    assert!((prof[2].bound.unwrap() - 1.2).abs() <= 1e-15);
    assert_eq!(prof[3].bound, None);
    assert!((prof[4].bound.unwrap() - 0.25).abs() <= 1e-15);
    let bins = bin_profile(&prof, 0.5).unwrap();
    // Distances 0.1, 0.05 -> bin 0; 0.5 -> bin 1; 1.0 -> bin 2; 2.0 -> bin 4; bin 3 empty.
    assert_eq!(
        bins.iter().map(|b| b.count).collect::<Vec<_>>(),
        vec![2, 1, 1, 0, 1]
    );
    assert!((bins[0].max_error.unwrap() - 0.1).abs() <= 1e-15);
    assert!((bins[0].median_error.unwrap() - 0.075).abs() <= 1e-15);
    assert_eq!(bins[3].max_error, None);
    assert!(bin_profile(&[] as &[ProfilePoint], 1.0).unwrap().is_empty());
    assert!(bin_profile(&prof, 0.0).is_err());
    let other_norm = ErrorDataset::new(&[vec![0.0, 0.0]], &[vec![0.0]], Norm::Two).unwrap();
    assert!(matches!(
        set.error_profile(&other_norm),
        Err(RobustError::NormMismatch { .. })
    ));
    let json = serde_json::to_string(&set).unwrap();
    let back: SafeSet = serde_json::from_str(&json).unwrap();
    assert_eq!(back.slope(), 1.0);
    assert_eq!(back.data().len(), 2);
}
