//! Property tests of Theorem 4.1's certificate: it is monotone in the quantities that make the
//! guarantee harder. A certificate that holds with a larger `S`, `R0` or `r_ref` also holds with
//! the smaller one (equivalently: where it fails with smaller values, it fails with larger).

use proptest::prelude::*;
use sightline_robust::certificate::{certify, CertificateInputs, NominalCloseness};

fn inputs(s: f64, r0: f64, r_ref: f64, rest: (f64, f64, f64, f64)) -> CertificateInputs {
    let (radius, phi_xe, delta_ref, phi_xw) = rest;
    CertificateInputs {
        slope: s,
        r0,
        radius,
        phi_xe_l1: phi_xe,
        closeness: NominalCloseness::Tracking {
            delta_ref,
            r_ref,
            phi_xw_h_tracking_l1: phi_xw,
        },
    }
}

fn holds(i: &CertificateInputs) -> bool {
    certify(i).expect("valid inputs").verdict.is_certified()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn a_certificate_never_holds_with_larger_s_r0_or_r_ref_where_it_failed(
        s in 0.0..3.0f64,
        r0 in 0.0..0.5f64,
        r_ref in 0.0..0.5f64,
        radius in 0.05..2.0f64,
        phi_xe in 0.0..2.0f64,
        delta_ref in 0.0..0.2f64,
        phi_xw in 0.0..5.0f64,
        grow in 1.0..4.0f64,
        which in 0usize..3,
    ) {
        let rest = (radius, phi_xe, delta_ref, phi_xw);
        let small = inputs(s, r0, r_ref, rest);
        // Growing from 0 by a factor stays 0: grow additively too.
        let up = |v: f64| v * grow + (grow - 1.0) * 0.1;
        let large = match which {
            0 => inputs(up(s), r0, r_ref, rest),
            1 => inputs(s, up(r0), r_ref, rest),
            _ => inputs(s, r0, up(r_ref), rest),
        };
        if !holds(&small) {
            prop_assert!(!holds(&large), "failed with {small:?} but holds with {large:?}");
        }
        // And the bound it gives never shrinks as they grow.
        if let (Some(a), Some(b)) = (certify(&small).unwrap().gamma, certify(&large).unwrap().gamma) {
            prop_assert!(b >= a * (1.0 - 1e-12), "gamma shrank from {a} to {b}");
        }
    }
}
