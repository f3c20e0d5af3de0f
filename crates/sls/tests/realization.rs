//! A controller realised from a system response reproduces that response in closed loop.

mod common;

use common::*;
use sightline_lti::{Controller, StateSpace};
use sightline_sls::realize::{realize, FirController};
use sightline_sls::{synthesize, FirResponse, SolverSettings};

/// Simulate plant + controller from x_0 = 0 with y_k = C x_k + e_k.
fn closed_loop(
    sys: &StateSpace,
    ctrl: &mut dyn Controller,
    w: &[Vec<f64>],
    e: &[Vec<f64>],
    steps: usize,
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let (n, m, p) = (sys.n(), sys.m(), sys.p());
    let mut x = vec![0.0; n];
    let mut xs = Vec::new();
    let mut us = Vec::new();
    let mut y = vec![0.0; p];
    let mut u = vec![0.0; m];
    let mut xn = vec![0.0; n];
    for k in 0..steps {
        sys.output(&x, &mut y);
        for (yi, ei) in y.iter_mut().zip(&e[k]) {
            *yi += ei;
        }
        ctrl.step(&y, &mut u);
        xs.push(x.clone());
        us.push(u.clone());
        sys.step(&x, &u, &w[k], &mut xn);
        std::mem::swap(&mut x, &mut xn);
    }
    (xs, us)
}

fn max_diff(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).abs()))
        .fold(0.0, f64::max)
}

fn check_identity(sys: &StateSpace, resp: &FirResponse, seed: u64) {
    let t = resp.horizon;
    let steps = t + 1;
    let w = noise(seed, steps, sys.nw(), 1.0);
    let e = noise(seed + 1000, steps, sys.p(), 1.0);
    let (x_ref, u_ref) = resp.convolve(sys.h(), &w, &e, steps);
    let mut fir = FirController::new(resp);
    let (x_fir, u_fir) = closed_loop(sys, &mut fir, &w, &e, steps);
    let scale = x_ref
        .iter()
        .chain(&u_ref)
        .flatten()
        .fold(1.0_f64, |a, v| a.max(v.abs()));
    // The solver's response satisfies achievability to ~1e-9; the closed loop amplifies that
    // residual by at most a modest factor over T steps for these stable FIR loops.
    let tol = 1e-6 * scale;
    assert!(
        max_diff(&x_ref, &x_fir) < tol,
        "x mismatch {}",
        max_diff(&x_ref, &x_fir)
    );
    assert!(
        max_diff(&u_ref, &u_fir) < tol,
        "u mismatch {}",
        max_diff(&u_ref, &u_fir)
    );
    // The explicit state-space realisation runs the same recursion.
    let mut ss = realize(resp).to_dense();
    let (x_ss, u_ss) = closed_loop(sys, &mut ss, &w, &e, steps);
    assert!(max_diff(&x_ss, &x_fir) < tol);
    assert!(max_diff(&u_ss, &u_fir) < tol);
}

#[test]
fn realised_controllers_reproduce_their_responses() {
    let systems = [
        ("di_full", di_full(0.1)),
        ("paper_waypoint", paper_waypoint()),
        ("random_3", random_system(7, 3, 2, 2, 1.1)),
        ("random_4_siso", random_system(11, 4, 1, 1, 0.95)),
    ];
    for (name, sys) in &systems {
        for feedthrough in [false, true] {
            for l1 in [false, true] {
                let prob = nominal(sys, 25, feedthrough, l1);
                let r = synthesize(&prob, &SolverSettings::default()).unwrap();
                assert!(
                    r.status.is_optimal(),
                    "{name} ft={feedthrough} l1={l1}: {:?}",
                    r.status
                );
                let resp = r.response.unwrap();
                assert!(resp.achievability_residuals(sys).max() < 1e-7);
                check_identity(sys, &resp, 3);
                if !feedthrough {
                    assert_eq!(
                        resp.phi_ue[0].iter().fold(0.0_f64, |a, v| a.max(v.abs())),
                        0.0
                    );
                }
            }
        }
    }
}

#[test]
fn state_space_order_and_feedthrough() {
    let sys = di_full(0.1);
    let r = synthesize(&nominal(&sys, 12, true, false), &SolverSettings::default()).unwrap();
    let resp = r.response.unwrap();
    let ss = realize(&resp);
    assert_eq!(ss.order(), (sys.n() + sys.p()) * 12);
    assert_eq!(ss.dk.to_dense(), resp.phi_ue[0]);
}

#[test]
fn structure_reduction_gives_the_full_problem_optimum() {
    // The full (unreduced) formulation is an independent path to the same optimum.
    let sys = paper_waypoint();
    for l1 in [true, false] {
        let prob = nominal(&sys, 30, false, l1);
        let fast = synthesize(&prob, &SolverSettings::default()).unwrap();
        let slow = synthesize(
            &prob,
            &SolverSettings {
                exploit_structure: false,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(fast.diagnostics.identical_subsystems, 2);
        assert_eq!(slow.diagnostics.identical_subsystems, 1);
        let rel = (fast.objective - slow.objective).abs() / slow.objective;
        assert!(
            rel < 1e-7,
            "l1={l1}: {} vs {}",
            fast.objective,
            slow.objective
        );
    }
    // A plant whose axes differ is not reduced.
    let mut a = sys.a().clone();
    a[(2, 3)] = 0.2;
    let other =
        StateSpace::new(a, sys.b().clone(), sys.c().clone(), Some(sys.h().clone())).unwrap();
    // Its axes are still independent: the cross-axis entries of Phi are left out of the program,
    // which must not change the optimum of the full formulation.
    for l1 in [true, false] {
        let prob = nominal(&other, 30, false, l1);
        let sparse = synthesize(&prob, &SolverSettings::default()).unwrap();
        let full = synthesize(
            &prob,
            &SolverSettings {
                exploit_structure: false,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(sparse.diagnostics.identical_subsystems, 1);
        assert!(sparse.status.is_optimal() && full.status.is_optimal());
        assert!(sparse.diagnostics.variables < full.diagnostics.variables);
        let rel = (sparse.objective - full.objective).abs() / full.objective;
        assert!(
            rel < 1e-7,
            "l1={l1}: {} vs {}",
            sparse.objective,
            full.objective
        );
    }
}

#[test]
fn too_short_horizon_is_a_typed_infeasible_status_with_a_diagnosis() {
    let sys = paper_waypoint();
    let r = synthesize(&nominal(&sys, 1, false, true), &SolverSettings::default()).unwrap();
    assert_eq!(r.status, sightline_sls::SynthesisStatus::Infeasible);
    assert!(r.response.is_none());
    let d = r.diagnosis.unwrap();
    assert!(d.contains("increase the horizon"), "{d}");
}
