//! The summary statistics: the type-7 quantile (R's default, numpy's `linear`) against values
//! worked out by hand from its definition `h = (n - 1) q`, `Q = s[floor h] + (h - floor h)
//! (s[floor h + 1] - s[floor h])`.

use sightline_sim::summary::quantile_sorted;

#[test]
fn type_7_quantiles_match_hand_values() {
    let s: Vec<f64> = (1..=10).map(f64::from).collect();
    // numpy.percentile(range(1, 11), [0, 25, 50, 75, 100]) = [1, 3.25, 5.5, 7.75, 10].
    for (q, want) in [
        (0.0, 1.0),
        (0.25, 3.25),
        (0.5, 5.5),
        (0.75, 7.75),
        (1.0, 10.0),
    ] {
        assert!((quantile_sorted(&s, q) - want).abs() < 1e-12, "q = {q}");
    }
    assert_eq!(quantile_sorted(&[4.0], 0.5), 4.0);
    assert!((quantile_sorted(&[0.0, 10.0], 0.3) - 3.0).abs() < 1e-12);
    // Odd count: the median is the middle element.
    assert_eq!(quantile_sorted(&[1.0, 2.0, 7.0], 0.5), 2.0);
    // Ties and a step.
    assert!((quantile_sorted(&[1.0, 1.0, 1.0, 5.0], 0.9) - (1.0 + 0.7 * 4.0)).abs() < 1e-12);
}

#[test]
fn quantiles_are_monotone_in_q() {
    let s = [0.1, 0.4, 0.4, 0.9, 1.7, 2.0, 3.5];
    let mut last = f64::NEG_INFINITY;
    for k in 0..=100 {
        let v = quantile_sorted(&s, k as f64 / 100.0);
        assert!(v >= last, "q = {k}%: {v} < {last}");
        assert!((s[0]..=s[6]).contains(&v));
        last = v;
    }
}
