//! The adversarial audit (`sightline_robust::audit`).
//!
//! Tightness on the Section 4.4 example: for the H2-optimal responses with `||Phi_xe||_L1 <=
//! alpha`, the small-gain argument (independent of the audit) says no admissible error sequence
//! leaves the radius when `alpha < 1/S`, and the paper's construction `J = S w v'` puts an
//! eigenvalue of the loop on the unit circle when `alpha >= 1/S` (the constrained optimum is
//! then the unconstrained one, `S ||Phi_xe|| = 1`), so a constant error `R0 w` is integrated
//! and the state drifts out of every ball. The audit must find exactly that.

use sightline_robust::necessity::{double_integrator_full_state, h2_problem};
use sightline_robust::{audit, AuditSettings, CertificateSpec, ClosenessSpec};
use sightline_sls::{norms, synthesize, SolverSettings, SynthesisStatus};

const T: usize = 60;

fn spec(slope: f64, r0: f64, radius: f64) -> CertificateSpec {
    CertificateSpec {
        slope,
        r0,
        radius,
        closeness: ClosenessSpec::Waypoint {
            delta_ref: 0.0,
            r_ref: 0.0,
        },
        tracking_states: None,
    }
}

#[test]
fn audit_escapes_exactly_above_the_inverse_slope() {
    let sys = double_integrator_full_state(0.5).unwrap();
    let settings = SolverSettings::default();
    let bar = synthesize(&h2_problem(&sys, T, false, None).unwrap(), &settings).unwrap();
    assert_eq!(bar.status, SynthesisStatus::Optimal);
    let slope = 1.0 / norms::l1(&bar.response.unwrap().phi_xe);
    assert!((slope - 0.276).abs() < 1e-3, "S = {slope} (paper: 0.276)");
    let (r0, radius) = (1e-3, 1.0);
    for factor in [0.8, 0.99, 1.01, 1.5] {
        let alpha = factor / slope;
        let syn = synthesize(&h2_problem(&sys, T, false, Some(alpha)).unwrap(), &settings).unwrap();
        assert_eq!(syn.status, SynthesisStatus::Optimal, "alpha = {factor}/S");
        let resp = syn.response.unwrap();
        let a = audit(
            &sys,
            &resp,
            &spec(slope, r0, radius),
            &AuditSettings {
                steps: Some(3000),
                chains: 2,
                iterations: 10,
                ..Default::default()
            },
        )
        .unwrap();
        let phi = norms::l1(&resp.phi_xe);
        if factor < 1.0 {
            // The small-gain bound, computed here from the norm alone.
            let small_gain = r0 * phi / (1.0 - slope * phi);
            assert!(small_gain < radius);
            assert!(a.certified, "alpha = {factor}/S");
            assert!(!a.escaped, "alpha = {factor}/S: escaped ({a:?})");
            assert!(
                a.worst_found <= small_gain * (1.0 + 1e-9),
                "alpha = {factor}/S"
            );
            assert!(!a.violation);
        } else {
            assert!(!a.certified, "alpha = {factor}/S");
            assert!(
                a.escaped,
                "alpha = {factor}/S: did not escape, worst {}",
                a.worst_found
            );
            let lf = a
                .methods
                .iter()
                .find(|m| m.name == "linear_feedback")
                .unwrap();
            assert!(lf.escaped, "the J = S w v' construction escapes");
        }
    }
}

#[test]
fn audit_is_deterministic_and_independent_of_threads() {
    let sys = double_integrator_full_state(0.5).unwrap();
    let syn = synthesize(
        &h2_problem(&sys, 30, false, Some(2.0)).unwrap(),
        &SolverSettings::default(),
    )
    .unwrap();
    let resp = syn.response.unwrap();
    let sp = CertificateSpec {
        closeness: ClosenessSpec::Waypoint {
            delta_ref: 0.01,
            r_ref: 0.02,
        },
        ..spec(0.2, 0.01, 1.0)
    };
    let set = AuditSettings {
        seed: 7,
        ..Default::default()
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| audit(&sys, &resp, &sp, &set).unwrap());
    let many = rayon::ThreadPoolBuilder::new()
        .num_threads(4)
        .build()
        .unwrap()
        .install(|| audit(&sys, &resp, &sp, &set).unwrap());
    assert_eq!(one, many);
    assert!(one.certified);
    assert!(one.worst_found <= one.bound.unwrap());
    // Another seed is another search, with the same guarantee.
    let other = audit(&sys, &resp, &sp, &AuditSettings { seed: 8, ..set }).unwrap();
    assert!(other.worst_found <= other.bound.unwrap());
}
