//! Theorem 4.1 (and Proposition 4.3) checked by simulating closed loops `x = Phi_xw H w + Phi_xe e`
//! directly as FIR convolutions with slope-bounded, adversarial error functions `e(x)`.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sightline_robust::{certify, CertificateInputs, NominalCloseness, RobustError, Verdict};

/// Relative slack for comparisons of simulated norms with the bounds: the simulation does O(T)
/// additions per step of numbers of size O(r), so rounding is far below 1e-9 relative.
const REL_TOL: f64 = 1e-9;

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, a| m.max(a.abs()))
}

/// `||F||_L1` of FIR taps (each `rows x cols`, row-major): largest row sum of absolute values over
/// all taps (docs/CONVENTIONS.md).
fn l1_norm(taps: &[Vec<f64>], rows: usize, cols: usize) -> f64 {
    (0..rows)
        .map(|i| {
            taps.iter()
                .map(|f| (0..cols).map(|j| f[i * cols + j].abs()).sum::<f64>())
                .sum::<f64>()
        })
        .fold(0.0, f64::max)
}

fn given(nominal: f64) -> NominalCloseness {
    NominalCloseness::Given {
        nominal_closeness: nominal,
    }
}

/// Scalar loop `x_{k+1} = phi e(x_k)`, one training point `x_d = 0`, `e(x) = R0 + S|x|`: the
/// iteration converges to the fixed point `x* = phi R0 / (1 - S phi)` with `e* = R0 / (1 - S phi)`,
/// which are exactly the radius bound and `gamma` of the theorem with zero nominal closeness. So
/// the bounds are tight and checked against this closed form.
#[test]
fn scalar_loop_attains_the_bounds() {
    let (s, r0, r) = (0.8, 0.1, 1.0);
    for &phi in &[0.1, 0.5, 1.0] {
        let cert = certify(&CertificateInputs {
            slope: s,
            r0,
            radius: r,
            phi_xe_l1: phi,
            closeness: given(0.0),
        })
        .unwrap();
        assert!(cert.verdict.is_certified(), "phi = {phi}: {cert:?}");
        let (mut x, mut e_max, mut x_max) = (0.0_f64, 0.0_f64, 0.0_f64);
        for _ in 0..2000 {
            let e = r0 + s * x.abs();
            e_max = e_max.max(e);
            x = phi * e;
            x_max = x_max.max(x.abs());
        }
        let gamma = r0 / (1.0 - s * phi);
        let rb = phi * r0 / (1.0 - s * phi);
        // Monotone convergence with ratio S phi <= 0.8: after 2000 steps the gap is < 1e-190.
        assert!((cert.gamma.unwrap() - gamma).abs() <= 1e-12 * gamma);
        assert!((cert.radius_bound.unwrap() - rb).abs() <= 1e-12 * rb);
        assert!(
            (e_max - gamma).abs() <= 1e-12 * gamma,
            "sup e = {e_max}, gamma = {gamma}"
        );
        assert!(
            (x_max - rb).abs() <= 1e-12 * rb,
            "sup x = {x_max}, bound = {rb}"
        );
    }
}

/// Scalar loop with nominal closeness `n > 0`: `x_{k+1} = n + phi e(x_k)`, training point 0,
/// `e(x) = R0 + S|x|`. Fixed point `x* = (n + phi R0)/(1 - S phi)` (the radius bound) and
/// `e* = R0 + S x* = (S n + R0)/(1 - S phi)` (the derived gamma). For `S > 1` this exceeds the
/// paper's printed eq. (10), `(n + R0)/(1 - S phi)`; for `S < 1` the printed value is looser.
#[test]
fn gamma_erratum_scalar_fixed_point() {
    for &(s, r0, n, phi, r) in &[(2.0, 0.1, 0.3, 0.2, 2.0), (0.5, 0.1, 0.3, 0.5, 2.0)] {
        let cert = certify(&CertificateInputs {
            slope: s,
            r0,
            radius: r,
            phi_xe_l1: phi,
            closeness: given(n),
        })
        .unwrap();
        assert!(cert.verdict.is_certified(), "{cert:?}");
        let mut x = n;
        let mut e_sup = 0.0_f64;
        for _ in 0..3000 {
            let e = r0 + s * x.abs();
            e_sup = e_sup.max(e);
            x = n + phi * e;
        }
        let e_star = (s * n + r0) / (1.0 - s * phi);
        let x_star = (n + phi * r0) / (1.0 - s * phi);
        // Monotone convergence with ratio S phi <= 0.4: the gap is below 1e-300 after 3000 steps.
        assert!((e_sup - e_star).abs() <= 1e-12 * e_star);
        assert!((x - x_star).abs() <= 1e-12 * x_star);
        assert!((cert.gamma.unwrap() - e_star).abs() <= 1e-12 * e_star);
        assert!((cert.radius_bound.unwrap() - x_star).abs() <= 1e-12 * x_star);
        let printed = cert.gamma_eq10.unwrap();
        if s > 1.0 {
            assert!(
                e_sup > printed * 1.1,
                "printed eq. (10) {printed} should be violated by {e_sup}"
            );
        } else {
            assert!(printed >= e_sup);
        }
    }
}

/// Property test of Theorem 4.1 with Proposition 4.3 closeness.
///
/// State `x in R^2`, error `e in R^2`. The loop is
/// `x_k = ref_k + sum_t Phi_w(t) w_{k-t} + sum_t Phi_xe(t) e_{k-t}`, `e_k = e(x_k)`, with
/// `||w_k|| <= Delta_ref` and training points `x_{d,k} = ref_k + o_k`, `||o_k|| <= r_ref`, so the
/// nominal closeness is at most `Delta_ref ||Phi_w||_L1 + r_ref` (the structure of Prop. 4.3).
/// The error function is `e(x) = R0 a + S dist(x, D) s(x)` with fixed `||a|| <= 1` and an
/// arbitrary sign pattern `s(x) in {-1, 1}^2` (here chosen to push along `Phi_xe(1)^T` of the
/// offset from the nearest training point): `||e(x) - e(x_d)|| = S dist(x, D) <= S ||x - x_d||` for
/// every training point, and `||e(x_d)|| <= R0`, so it meets the theorem's assumptions for any `r`.
#[test]
fn theorem_4_1_holds_on_random_closed_loops() {
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let steps = 150;
    let mut worst_ratio = 0.0_f64;
    for case in 0..200 {
        let s = rng.random_range(0.0..2.0);
        let r0 = rng.random_range(0.0..0.5);
        let r = rng.random_range(0.5..2.0);
        let t_len = rng.random_range(1..=8usize);
        // Nominal closeness budget: a fraction of r split between tracking and r_ref.
        let budget = rng.random_range(0.0..0.8) * r;
        let split = rng.random_range(0.0..1.0);
        let r_ref = budget * split;
        let delta_ref = 0.1;
        let mut phi_w: Vec<Vec<f64>> = (0..t_len)
            .map(|_| (0..4).map(|_| rng.random_range(-1.0..1.0)).collect())
            .collect();
        let target_w = budget * (1.0 - split) / delta_ref;
        let scale_w = target_w / l1_norm(&phi_w, 2, 2);
        phi_w.iter_mut().flatten().for_each(|v| *v *= scale_w);
        let closeness = NominalCloseness::Tracking {
            delta_ref,
            r_ref,
            phi_xw_h_tracking_l1: l1_norm(&phi_w, 2, 2),
        };
        let nominal = closeness.value().unwrap();
        let phi_max = (1.0 - nominal / r) / (s + r0 / r);
        let target_e = rng.random_range(0.0..1.0) * phi_max;
        let mut phi_e: Vec<Vec<f64>> = (0..t_len)
            .map(|_| (0..4).map(|_| rng.random_range(-1.0..1.0)).collect())
            .collect();
        let scale_e = target_e / l1_norm(&phi_e, 2, 2);
        phi_e.iter_mut().flatten().for_each(|v| *v *= scale_e);
        let cert = certify(&CertificateInputs {
            slope: s,
            r0,
            radius: r,
            phi_xe_l1: l1_norm(&phi_e, 2, 2),
            closeness,
        })
        .unwrap();
        assert!(cert.verdict.is_certified(), "case {case}: {cert:?}");
        let gamma = cert.gamma.unwrap();
        let rb = cert.radius_bound.unwrap();
        assert!(
            rb <= r * (1.0 + REL_TOL),
            "case {case}: radius bound {rb} > r = {r}"
        );

        // Reference, disturbances, training points.
        let reference: Vec<[f64; 2]> = (0..steps)
            .map(|k| [0.05 * k as f64, (0.1 * k as f64).sin()])
            .collect();
        let w: Vec<[f64; 2]> = (0..steps)
            .map(|_| {
                [
                    rng.random_range(-delta_ref..=delta_ref),
                    rng.random_range(-delta_ref..=delta_ref),
                ]
            })
            .collect();
        let train: Vec<[f64; 2]> = reference
            .iter()
            .map(|p| {
                [
                    p[0] + rng.random_range(-r_ref..=r_ref),
                    p[1] + rng.random_range(-r_ref..=r_ref),
                ]
            })
            .collect();
        let a = [
            if rng.random_bool(0.5) { 1.0 } else { -1.0 },
            rng.random_range(-1.0..=1.0),
        ];
        let g1 = phi_e[0].clone();
        let error_fn = |x: &[f64; 2]| -> [f64; 2] {
            let (mut best, mut near) = (f64::INFINITY, [0.0; 2]);
            for d in &train {
                let dist = (x[0] - d[0]).abs().max((x[1] - d[1]).abs());
                if dist < best {
                    best = dist;
                    near = *d;
                }
            }
            let off = [x[0] - near[0], x[1] - near[1]];
            // s_j = sign((Phi_xe(1)^T off)_j): an adversarial but arbitrary sign pattern.
            let sg = |v: f64| if v >= 0.0 { 1.0 } else { -1.0 };
            let s0 = sg(g1[0] * off[0] + g1[2] * off[1]);
            let s1 = sg(g1[1] * off[0] + g1[3] * off[1]);
            [r0 * a[0] + s * best * s0, r0 * a[1] + s * best * s1]
        };

        let mut e_hist: Vec<[f64; 2]> = Vec::with_capacity(steps);
        for k in 0..steps {
            let mut x = reference[k];
            for t in 1..=t_len.min(k) {
                let (fw, fe) = (&phi_w[t - 1], &phi_e[t - 1]);
                let (wk, ek) = (w[k - t], e_hist[k - t]);
                x[0] += fw[0] * wk[0] + fw[1] * wk[1] + fe[0] * ek[0] + fe[1] * ek[1];
                x[1] += fw[2] * wk[0] + fw[3] * wk[1] + fe[2] * ek[0] + fe[3] * ek[1];
            }
            let e = error_fn(&x);
            let dev = inf_norm(&[x[0] - train[k][0], x[1] - train[k][1]]);
            let en = inf_norm(&e);
            assert!(
                dev <= rb * (1.0 + REL_TOL) + 1e-15,
                "case {case} k {k}: ||x - x_d|| = {dev} > {rb}"
            );
            assert!(
                en <= gamma * (1.0 + REL_TOL) + 1e-15,
                "case {case} k {k}: ||e|| = {en} > gamma {gamma}"
            );
            worst_ratio = worst_ratio.max(en / gamma.max(f64::MIN_POSITIVE));
            e_hist.push(e);
        }
    }
    // Non-vacuity: the adversarial errors come close to gamma in some case (R0 a alone reaches
    // R0, and gamma >= R0).
    assert!(worst_ratio > 0.5, "bounds never approached: {worst_ratio}");
}

/// When (9) fails, a constructed trajectory leaves the ball `B_r(x_d)` (so the safe set) and its
/// error exceeds the value `(nominal + R0)/(1 - S phi)` that eq. (10) would have claimed. Scalar
/// loop `x_{k+1} = phi e(x_k)`, training point 0, `e(x) = R0 + S|x|` inside `B_r(0)` (slope bound
/// holds there) and growing faster outside, where Lemma 3.1 says nothing.
#[test]
fn failing_condition_admits_a_violating_trajectory() {
    let (s, r0, r) = (0.5, 0.4, 1.0);
    // Condition: (S + R0/r) phi <= 1 <=> phi <= 1/0.9; take phi = 1.3 (loop gain 0.65 < 1).
    let phi = 1.3;
    let cert = certify(&CertificateInputs {
        slope: s,
        r0,
        radius: r,
        phi_xe_l1: phi,
        closeness: given(0.0),
    })
    .unwrap();
    match cert.verdict {
        Verdict::ConditionFails { margin } => assert!(margin < 0.0),
        v => panic!("expected failure, got {v:?}"),
    }
    assert!(cert.gamma.is_none() && cert.radius_bound.is_none());
    let claimed_gamma = r0 / (1.0 - s * phi);
    let e = |x: f64| r0 + s * x.abs() + 10.0 * (x.abs() - r).max(0.0);
    let (mut x, mut left_ball, mut e_max) = (0.0_f64, false, 0.0_f64);
    for _ in 0..50 {
        let ek = e(x);
        e_max = e_max.max(ek);
        x = phi * ek;
        left_ball |= x.abs() > r;
    }
    assert!(left_ball, "trajectory stayed in B_r");
    assert!(
        e_max > 10.0 * claimed_gamma,
        "error {e_max} did not exceed the claimed {claimed_gamma}"
    );
}

/// Loop gain `S ||Phi_xe|| >= 1` is never certified.
#[test]
fn loop_gain_at_least_one_fails() {
    for &(s, r0, nominal) in &[(1.0, 0.0, 0.0), (2.0, 0.1, 0.2), (1.0, 0.5, 0.0)] {
        let cert = certify(&CertificateInputs {
            slope: s,
            r0,
            radius: 1.0,
            phi_xe_l1: 1.0 / s,
            closeness: given(nominal),
        })
        .unwrap();
        assert!(!cert.verdict.is_certified(), "{cert:?}");
    }
}

/// The verdict agrees with the proof's criterion "radius bound <= r" on random inputs with loop
/// gain < 1, computed here from the proof's formula.
#[test]
fn verdict_matches_radius_criterion() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut n_cert, mut n_fail) = (0, 0);
    for _ in 0..5000 {
        let s: f64 = rng.random_range(0.0..3.0);
        let r0 = rng.random_range(0.0..1.0);
        let r = rng.random_range(0.1..3.0);
        let phi = rng.random_range(0.0..1.0) / s.max(0.5);
        let nominal = rng.random_range(0.0..1.5) * r;
        let cert = certify(&CertificateInputs {
            slope: s,
            r0,
            radius: r,
            phi_xe_l1: phi,
            closeness: given(nominal),
        })
        .unwrap();
        let gain = s * phi;
        if gain >= 1.0 {
            assert!(!cert.verdict.is_certified());
            continue;
        }
        let rb = (nominal + r0 * phi) / (1.0 - gain);
        // Cases within 1e-9 relative of the boundary are ambiguous under rounding; skip them.
        if (rb - r).abs() <= 1e-9 * r {
            continue;
        }
        assert_eq!(
            cert.verdict.is_certified(),
            rb < r,
            "rb = {rb}, r = {r}: {cert:?}"
        );
        if let Some(g) = cert.gamma {
            n_cert += 1;
            assert!((g - (s * nominal + r0) / (1.0 - gain)).abs() <= 1e-12 * g.max(1.0));
            let g10 = cert.gamma_eq10.unwrap();
            assert!((g10 - (nominal + r0) / (1.0 - gain)).abs() <= 1e-12 * g10.max(1.0));
            assert!((cert.radius_bound.unwrap() - rb).abs() <= 1e-12 * rb.max(1.0));
            // phi_xe_max is the eq. (9) threshold, so the input must be below it.
            if let Some(pm) = cert.phi_xe_max {
                assert!(phi <= pm * (1.0 + 1e-12));
            }
        } else {
            n_fail += 1;
        }
    }
    assert!(
        n_cert > 100 && n_fail > 100,
        "{n_cert} certified, {n_fail} failed"
    );
}

#[test]
fn tracking_closeness_is_prop_4_3() {
    let c = NominalCloseness::Tracking {
        delta_ref: 0.5,
        r_ref: 0.25,
        phi_xw_h_tracking_l1: 3.0,
    };
    assert!((c.value().unwrap() - 1.75).abs() <= 1e-15);
    let base = CertificateInputs {
        slope: 0.2,
        r0: 0.1,
        radius: 5.0,
        phi_xe_l1: 1.0,
        closeness: c,
    };
    let a = certify(&base).unwrap();
    let b = certify(&CertificateInputs {
        closeness: given(1.75),
        ..base
    })
    .unwrap();
    // Same value 0.5 * 3 + 0.25 (exactly representable), so identical arithmetic downstream.
    assert_eq!(a.gamma, b.gamma);
    // gamma = (0.2 * 1.75 + 0.1) / (1 - 0.2); printed eq. (10): (1.75 + 0.1) / (1 - 0.2).
    assert!((a.gamma.unwrap() - 0.45 / 0.8).abs() <= 1e-12);
    assert!((a.gamma_eq10.unwrap() - 1.85 / 0.8).abs() <= 1e-12);
}

#[test]
fn bad_inputs_are_typed_errors() {
    let ok = CertificateInputs {
        slope: 0.5,
        r0: 0.1,
        radius: 1.0,
        phi_xe_l1: 0.5,
        closeness: given(0.1),
    };
    let cases: Vec<(CertificateInputs, &str)> = vec![
        (CertificateInputs { slope: -0.1, ..ok }, "slope"),
        (
            CertificateInputs {
                slope: f64::NAN,
                ..ok
            },
            "slope",
        ),
        (CertificateInputs { r0: -1.0, ..ok }, "r0"),
        (CertificateInputs { radius: 0.0, ..ok }, "radius"),
        (CertificateInputs { radius: -2.0, ..ok }, "radius"),
        (
            CertificateInputs {
                phi_xe_l1: f64::INFINITY,
                ..ok
            },
            "phi_xe_l1",
        ),
        (
            CertificateInputs {
                closeness: given(f64::NAN),
                ..ok
            },
            "nominal_closeness",
        ),
        (
            CertificateInputs {
                closeness: NominalCloseness::Tracking {
                    delta_ref: -1.0,
                    r_ref: 0.0,
                    phi_xw_h_tracking_l1: 1.0,
                },
                ..ok
            },
            "delta_ref",
        ),
    ];
    for (inp, name) in cases {
        match certify(&inp) {
            Err(RobustError::InvalidParameter { name: got, .. }) => assert_eq!(got, name),
            other => panic!("expected InvalidParameter({name}), got {other:?}"),
        }
    }
    assert!(certify(&ok).is_ok());
}

#[test]
fn certificate_round_trips_through_json() {
    let cert = certify(&CertificateInputs {
        slope: 0.3,
        r0: 0.05,
        radius: 0.7,
        phi_xe_l1: 1.1,
        closeness: NominalCloseness::Tracking {
            delta_ref: 0.1,
            r_ref: 0.05,
            phi_xw_h_tracking_l1: 2.0,
        },
    })
    .unwrap();
    let json = serde_json::to_string(&cert).unwrap();
    let back: sightline_robust::Certificate = serde_json::from_str(&json).unwrap();
    assert_eq!(back, cert);
    // S = R0 = 0: no limit on Phi_xe, serialised as null rather than infinity.
    let free = certify(&CertificateInputs {
        slope: 0.0,
        r0: 0.0,
        radius: 1.0,
        phi_xe_l1: 10.0,
        closeness: given(0.5),
    })
    .unwrap();
    assert!(free.phi_xe_max.is_none() && free.verdict.is_certified());
    // S = R0 = 0 means e is identically zero near the data: derived gamma 0, printed form 0.5.
    assert!(free.gamma.unwrap().abs() <= 1e-15);
    assert!((free.gamma_eq10.unwrap() - 0.5).abs() <= 1e-15);
}
