//! A served two-degree-of-freedom controller: `u = u_ff(k) + K(y - q)(k)` with `k` the steps
//! since the reset, against `sightline_lti::TwoDofController` and a hand computation; the
//! benchmark's local re-check covers the plan.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sightline_lti::{
    Controller, FeedforwardPlan, Mat, StateSpace, StateSpaceController, TwoDofController,
};
use sightline_serve::bench::{run_client, ClientPlan};
use sightline_serve::{ServeError, ServedController, Server};

/// A random stable controller of order `nk`, `p = 2`, `m = 1`, with feedthrough.
fn matrices(nk: usize, seed: u64) -> (Mat, Mat, Mat, Mat) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut r = |rows, cols| Mat::from_fn(rows, cols, |_, _| rng.random_range(-1.0..1.0));
    let a = r(nk, nk);
    let a = &a * (0.9 / a.norm());
    (a, r(nk, 2), r(1, nk), r(1, 2))
}

/// A periodic plan of 5 steps (the values need not be followable here: the plant check is the
/// file loader's, tested with the controller files).
fn plan(period: Option<usize>) -> FeedforwardPlan {
    let u: Vec<Vec<f64>> = (0..5).map(|k| vec![0.5 + k as f64]).collect();
    let q: Vec<Vec<f64>> = (0..5)
        .map(|k| vec![(k as f64 * 0.7).sin(), -(k as f64) * 0.25])
        .collect();
    FeedforwardPlan::new(u, q, period, 1, 2).unwrap()
}

#[test]
fn served_two_dof_equals_the_two_dof_controller_and_the_hand_computation() {
    for period in [Some(5), None] {
        let (a, b, c, d) = matrices(9, 3);
        let mut served = ServedController::from_dense(&a, &b, &c, &d)
            .unwrap()
            .with_plan(plan(period))
            .unwrap();
        let mut direct = TwoDofController::new(
            plan(period),
            StateSpaceController::new(a.clone(), b.clone(), c.clone(), d.clone()).unwrap(),
        )
        .unwrap();
        // By hand: y = q(k) from a zero state keeps the feedback silent, so u = u_ff(k)
        // exactly (the feedback's sums are of exact zeros).
        let p = plan(period);
        let mut u = [0.0];
        for k in 0..12 {
            let i = match period {
                Some(_) => k % 5,
                None => k.min(4),
            };
            served.advance(&p.y[i], &mut u);
            assert_eq!(u[0], p.u[i][0], "step {k}");
        }
        served.reset();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut u1, mut u2) = ([0.0], [0.0]);
        for step in 0..60 {
            if step == 37 {
                served.reset();
                direct.reset();
            }
            let y = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            served.step(&y, &mut u1);
            direct.step(&y, &mut u2);
            assert!(
                (u1[0] - u2[0]).abs() <= 1e-12 * (1.0 + u2[0].abs()),
                "step {step}: served {u1:?}, TwoDofController {u2:?}"
            );
        }
        assert_eq!(served.k(), 23);
        assert_eq!(direct.step_index(), 23);
    }
}

#[test]
fn a_restored_checkpoint_resumes_the_plan_at_its_step() {
    let (a, b, c, d) = matrices(6, 4);
    let template = ServedController::from_dense(&a, &b, &c, &d)
        .unwrap()
        .with_plan(plan(Some(5)))
        .unwrap();
    let mut one = template.clone();
    let ys: Vec<[f64; 2]> = (0..9)
        .map(|i| [(i as f64 * 0.37).sin(), (i as f64 * 0.11).cos()])
        .collect();
    let mut u = [0.0];
    for y in &ys[..3] {
        one.advance(y, &mut u);
    }
    let checkpoint = one.state();
    let mut rest = Vec::new();
    for y in &ys[3..] {
        one.advance(y, &mut u);
        rest.push(u[0]);
    }
    let mut two = template.clone();
    two.restore(&checkpoint).unwrap();
    for (y, want) in ys[3..].iter().zip(&rest) {
        two.advance(y, &mut u);
        assert_eq!(u[0].to_bits(), want.to_bits());
    }
}

#[test]
fn a_plan_of_the_wrong_width_is_refused() {
    let (a, b, c, d) = matrices(3, 1);
    let wrong =
        FeedforwardPlan::new(vec![vec![0.0, 0.0]], vec![vec![0.0, 0.0]], None, 2, 2).unwrap();
    let e = ServedController::from_dense(&a, &b, &c, &d)
        .unwrap()
        .with_plan(wrong)
        .unwrap_err();
    assert!(matches!(e, ServeError::Shape { .. }), "{e}");
}

fn plant() -> StateSpace {
    StateSpace::new(
        Mat::from_row_slice(2, 2, &[0.9, 0.1, 0.0, 0.8]),
        Mat::from_row_slice(2, 1, &[0.0, 0.1]),
        Mat::identity(2, 2),
        None,
    )
    .unwrap()
}

/// The benchmark client's local re-check runs the same two-degree-of-freedom controller: it
/// passes against a server of that controller and catches a server that drops the plan.
#[test]
fn the_bench_re_check_covers_the_feedforward() {
    let (a, b, c, d) = matrices(7, 5);
    let feedback = ServedController::from_dense(&a, &b, &c, &d).unwrap();
    let two_dof = feedback.clone().with_plan(plan(Some(5))).unwrap();
    let go = |server_ctrl: &ServedController| {
        let server = Server::bind("127.0.0.1:0", server_ctrl.clone())
            .unwrap()
            .spawn();
        let r = run_client(
            server.addr(),
            &two_dof,
            &plant(),
            ClientPlan {
                client: 0,
                seed: 3,
                max_steps: 200,
                deadline: None,
                checkpoint_every: 50,
            },
        );
        server.shutdown();
        r
    };
    let ok = go(&two_dof).unwrap();
    assert_eq!((ok.steps, ok.checkpoints), (200, 4));
    let e = go(&feedback).unwrap_err();
    assert!(matches!(e, ServeError::Mismatch { step: 0, .. }), "{e}");
}
