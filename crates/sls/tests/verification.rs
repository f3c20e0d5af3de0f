//! Post-solve verification: non-finite values never pass (regressions for issue 7, item 5).

mod common;

use common::*;
use sightline_sls::{
    synthesize, verify_response, SolverSettings, SynthesisStatus, VerificationFailure,
};

/// A solved response passes; the same response with one NaN (or inf) entry fails with a typed
/// reason naming the entry. On the old code the NaN vanished inside `max_abs` / `f64::max` and
/// the verification passed.
#[test]
fn nan_injected_into_a_response_fails_verification() {
    let sys = paper_waypoint();
    let problem = nominal(&sys, 20, false, true);
    let settings = SolverSettings::default();
    let s = synthesize(&problem, &settings).unwrap();
    assert_eq!(s.status, SynthesisStatus::Optimal);
    assert!(s.verification.is_none());
    let r = s.response.unwrap();
    assert!(verify_response(&problem, &r, &settings).failure.is_none());
    for (which, tap) in [("phi_xw", 3), ("phi_xe", 7), ("phi_uw", 20), ("phi_ue", 1)] {
        for bad in [f64::NAN, f64::INFINITY] {
            let mut x = r.clone();
            let taps = match which {
                "phi_xw" => &mut x.phi_xw,
                "phi_xe" => &mut x.phi_xe,
                "phi_uw" => &mut x.phi_uw,
                _ => &mut x.phi_ue,
            };
            taps[tap][(1, 0)] = bad;
            let v = verify_response(&problem, &x, &settings);
            match v.failure {
                Some(VerificationFailure::NonFiniteResponse {
                    response,
                    tap: t,
                    row,
                    col,
                    ..
                }) => {
                    assert_eq!((response.as_str(), t, row, col), (which, tap, 1, 0));
                }
                other => panic!("{which}[{tap}] = {bad}: {other:?}"),
            }
            // The residuals and the objective carry the NaN instead of dropping it.
            if bad.is_nan() {
                assert!(
                    v.residuals.max().is_nan(),
                    "{which}: residual dropped the NaN"
                );
            }
        }
    }
}

/// The residuals themselves propagate NaN (the old `AchievabilityResiduals::max` and
/// `max_abs` returned the largest finite entry).
#[test]
fn residuals_propagate_nan() {
    let sys = paper_waypoint();
    let problem = nominal(&sys, 10, false, true);
    let r = synthesize(&problem, &SolverSettings::default())
        .unwrap()
        .response
        .unwrap();
    let mut x = r.clone();
    x.phi_xe[4][(0, 1)] = f64::NAN;
    let res = x.achievability_residuals(&sys);
    assert!(res.row_xe.is_nan() && res.col_xw.is_nan());
    assert!(res.max().is_nan());
    // A misshapen response (a tap of the wrong shape, too few taps) is a typed failure, not a
    // panic.
    let mut y = r.clone();
    y.phi_xe[2] = sightline_lti::Mat::zeros(3, 3);
    assert!(matches!(
        verify_response(&problem, &y, &SolverSettings::default()).failure,
        Some(VerificationFailure::Shape { .. })
    ));
    let mut z = r;
    z.phi_uw.truncate(5);
    assert!(matches!(
        verify_response(&problem, &z, &SolverSettings::default()).failure,
        Some(VerificationFailure::Shape { .. })
    ));
}
