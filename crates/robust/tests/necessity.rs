//! Section 4.4 (necessity of the robustness condition): the double-integrator example.
//!
//! References are independent of the code under test: the paper's published `S ~ 0.276`, the
//! Riccati-based LQG controllers of `sightline_lti` (the unconstrained H2 optimum over all
//! strictly proper / all causal controllers, computed without any conic solver), dense
//! eigenvalues of the realised closed loop, and step-by-step simulation.
//!
//! Most tests use `T = 60`: for `dt = 0.5` the LQG closed-loop responses decay below `1e-9` well
//! before 60 taps, and `S` at `T = 60` equals `S` at `T = 200` to `1e-6` (checked below).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sightline_lti::{closed_loop, closed_loop_responses, lqg_current, lqg_predictor, Mat};
use sightline_robust::necessity::*;
use sightline_robust::RobustError;
use sightline_sls::{synthesize, SynthesisStatus};
use std::sync::OnceLock;

/// Horizon used by the fast tests.
const T_FAST: usize = 60;

/// The table grid of the tests: the default factors plus two very close to the switch.
fn test_factors() -> Vec<f64> {
    vec![
        0.5, 0.8, 0.9, 0.95, 0.99, 0.999, 1.0, 1.001, 1.01, 1.05, 1.2, 1.5,
    ]
}

fn fast_config() -> NecessityConfig {
    NecessityConfig {
        horizon: T_FAST,
        alphas: AlphaGrid::Factors(test_factors()),
        ..NecessityConfig::default()
    }
}

/// The `T = 60` strictly proper report with both spectral-radius methods, computed once.
fn report() -> &'static NecessityReport {
    static R: OnceLock<NecessityReport> = OnceLock::new();
    R.get_or_init(|| necessity_example(&fast_config()).expect("valid configuration"))
}

/// `S = 1 / ||Phi_xe||_L1` of the unconstrained H2 synthesis.
fn sls_slope(horizon: usize, feedthrough: bool) -> f64 {
    let sys = double_integrator_full_state(0.5).unwrap();
    let problem = h2_problem(&sys, horizon, feedthrough, None).unwrap();
    let syn = synthesize(&problem, &NecessityConfig::default().solver).unwrap();
    assert_eq!(syn.status, SynthesisStatus::Optimal);
    1.0 / sightline_sls::norms::l1(&syn.response.unwrap().phi_xe)
}

/// `Phi_xe` of the LQG loop (identity weights and covariances), 400 taps: the loop's spectral
/// radius is below 0.8, so the neglected tail is below `0.8^400 ~ 1e-39` relative.
fn lqg_phi_xe(
    feedthrough: bool,
) -> (
    sightline_lti::StateSpace,
    sightline_lti::StateSpaceController,
    Vec<Mat>,
) {
    let sys = double_integrator_full_state(0.5).unwrap();
    let (i2, i1) = (Mat::identity(2, 2), Mat::identity(1, 1));
    let lqg = if feedthrough {
        lqg_current(&sys, &i2, &i1, &i2, &i2).unwrap()
    } else {
        lqg_predictor(&sys, &i2, &i1, &i2, &i2).unwrap()
    };
    let ctrl = lqg.controller();
    let rho = closed_loop(&sys, &ctrl).unwrap().spectral_radius().unwrap();
    assert!(rho < 0.8, "LQG loop spectral radius {rho}");
    let phi = closed_loop_responses(&sys, &ctrl, 400).unwrap().phi_xe;
    (sys, ctrl, phi)
}

#[test]
fn slope_matches_the_paper_for_the_strictly_proper_controller() {
    // The paper prints S ~ 0.276 (three digits, so +-0.0005). The strictly proper convention
    // (u_k from y_0..y_{k-1}, the paper's eq. 7) gives 0.27623; the feedthrough convention gives
    // 0.31751, far outside the paper's rounding.
    let s = report().slope;
    assert!((s - PAPER_SLOPE).abs() <= 5e-4, "strictly proper S = {s}");
    let s_ft = sls_slope(T_FAST, true);
    assert!((s_ft - 0.3175).abs() <= 5e-4, "feedthrough S = {s_ft}");
    assert!((s_ft - PAPER_SLOPE).abs() > 0.04);
}

#[test]
fn slope_has_converged_in_the_horizon() {
    // S at T = 60 equals S at T = 200 to 1e-6 (measured difference about 3e-8, the solver's
    // noise on the near-zero tail taps at tolerance 1e-9), so the fast tests at T = 60 test the
    // paper's T = 200 example.
    let s60 = sls_slope(60, false);
    let s200 = sls_slope(200, false);
    assert!((s60 - s200).abs() <= 1e-6, "S(60) = {s60}, S(200) = {s200}");
}

#[test]
fn slope_matches_the_riccati_lqg_optimum() {
    // The unconstrained H2 problem with identity weights is LQG with Q = I, R = I, S_w = I,
    // V = I: the predictor form is the optimum over strictly proper controllers, the current
    // estimate form over controllers with feedthrough. Their Phi_xe come from Riccati equations
    // (no conic solver). The FIR truncation error at T = 60 is below 0.8^60 ~ 1e-6 relative and
    // the solver's accuracy about 1e-8, so 2e-6 absolute on S (~0.3).
    for feedthrough in [false, true] {
        let (_, _, phi) = lqg_phi_xe(feedthrough);
        let s_lqg = 1.0 / sightline_sls::norms::l1(&phi);
        let s_sls = sls_slope(T_FAST, feedthrough);
        assert!(
            (s_lqg - s_sls).abs() <= 2e-6,
            "feedthrough {feedthrough}: LQG S = {s_lqg}, SLS S = {s_sls}"
        );
    }
}

#[test]
fn lqg_loop_with_the_constructed_j_has_an_eigenvalue_at_one() {
    // The proposition on the IIR optimum itself, without any conic solver: the hypothesis holds
    // for the LQG Phi_xe, the constructed J is the paper's [[-S, 0], [-S, 0]], and the loop
    // closed with y = (C + J) x has spectral radius exactly 1 (an eigenvalue at z = 1; 1e-9
    // allows for the 4x4 eigenvalue computation and the 400-tap truncation), while 0.99 J
    // leaves it strictly stable.
    let (sys, ctrl, phi) = lqg_phi_xe(false);
    let hyp = hypothesis_check(&phi, 1e-9);
    assert!(hyp.holds, "relative gap {}", hyp.relative_gap);
    assert_eq!(hyp.row, 0, "the position row maximises");
    assert_eq!(hyp.w, vec![-1.0, -1.0]);
    let s = 1.0 / hyp.l1_norm;
    let d = RankOne {
        slope: s,
        w: hyp.w.clone(),
        v: hyp.v.clone(),
    };
    let j = d.matrix();
    let paper = Mat::from_row_slice(2, 2, &[-s, 0.0, -s, 0.0]);
    assert!(sightline_lti::matrix::max_abs(&(&j - &paper)) <= 1e-15);
    let rho_of = |jj: &Mat| {
        let perturbed =
            sightline_lti::StateSpace::new(sys.a().clone(), sys.b().clone(), sys.c() + jj, None)
                .unwrap();
        closed_loop(&perturbed, &ctrl)
            .unwrap()
            .spectral_radius()
            .unwrap()
    };
    let rho = rho_of(&j);
    assert!((rho - 1.0).abs() <= 1e-9, "rho = {rho}");
    let rho_in = rho_of(&(&j * 0.99));
    assert!(rho_in < 1.0 - 1e-4, "rho(0.99 J) = {rho_in}");
}

#[test]
fn report_hypothesis_and_j_agree_with_the_paper() {
    let r = report();
    assert_eq!(r.unconstrained_status, SynthesisStatus::Optimal);
    assert!((r.slope * r.phi_xe_l1 - 1.0).abs() <= 1e-15);
    // The hypothesis to solver precision (tolerance 1e-6 relative, measured 3e-10).
    assert!(
        r.hypothesis.holds,
        "relative gap {}",
        r.hypothesis.relative_gap
    );
    assert!((r.hypothesis.l1_norm - r.hypothesis.dc_gain_inf_norm).abs() <= 1e-6 * r.phi_xe_l1);
    // DC gain. For every achievable response of this plant (C = I), z = 1 in the achievability
    // equations gives (I - A) Phi_xe(1) = B Phi_ue(1), so row 2 (velocity) vanishes, and
    // Phi_xe(1) = Phi_xw(1) (I - A) - I, so column 1 is -e_1 (the first column of I - A is 0).
    // Hence Phi_xe(1) = [[-1, -dt Phi_xw(1)_11], [0, 0]]: both position entries are negative
    // when Phi_xw(1)_11 > 0, which gives w = (-1, -1). Solver precision: 1e-6.
    let dc = &r.hypothesis.dc_gain;
    assert!(dc[(1, 0)].abs() <= 1e-6 && dc[(1, 1)].abs() <= 1e-6, "{dc}");
    assert!((dc[(0, 0)] + 1.0).abs() <= 1e-6, "{dc}");
    assert!(dc[(0, 1)] < 0.0);
    assert!((r.hypothesis.v_dc_w - r.hypothesis.dc_gain_inf_norm).abs() <= 1e-12);
    assert!(r.j_matches_paper, "{}", r.j_note);
    assert_eq!(r.j[(0, 1)], 0.0);
    assert!((r.j[(0, 0)] + r.slope).abs() <= 1e-15 && (r.j[(1, 0)] + r.slope).abs() <= 1e-15);
}

#[test]
fn table_switches_exactly_at_the_inverse_slope() {
    let r = report();
    assert_eq!(r.table.len(), test_factors().len());
    assert!((r.stability_tolerance - 1e-9_f64.sqrt()).abs() <= 1e-15);
    for row in &r.table {
        assert_eq!(row.status, SynthesisStatus::Optimal, "{row:?}");
        let rho = row.spectral_radius.expect("solution");
        let l1 = row.phi_xe_l1.unwrap();
        let dist = row.distance_to_unconstrained.unwrap();
        // Feasibility of the achieved norm (verify tolerance of the synthesis: 1e-6 relative).
        assert!(l1 <= row.alpha * (1.0 + 1e-6), "{row:?}");
        let below = row.alpha < r.phi_xe_l1;
        assert_eq!(row.stable, below, "{row:?}");
        if below {
            // Small gain: S ||Phi_xe|| <= alpha S < 1; the root moves off z = 1 by about
            // 0.19 (1 - alpha S) (1.9e-4 at 0.999), far from the 3.2e-5 margin.
            assert!(rho < 1.0 - 1e-4, "{row:?}");
        } else {
            // Constraint inactive: the solution is Phi_bar (to solver precision; measured
            // 1e-5 at the boundary where the objective is flat, 1e-8 beyond) and the loop has
            // an eigenvalue at z = 1 (measured |rho - 1| <= 2.2e-6 at the boundary, 3e-9
            // beyond; the margin sqrt(1e-9) = 3.2e-5 separates it from the stable rows).
            assert!((rho - 1.0).abs() <= 1e-5, "{row:?}");
            assert!(dist <= 1e-3, "{row:?}");
            assert!((l1 - r.phi_xe_l1).abs() <= 1e-4 * r.phi_xe_l1, "{row:?}");
        }
        if row.alpha_times_s > 1.0 {
            // Strictly inactive: the interior-point solution sits at Phi_bar.
            assert!(dist <= 1e-6, "{row:?}");
            assert!((rho - 1.0).abs() <= 1e-7, "{row:?}");
        }
    }
    // The boundary row is alpha = 1/S exactly.
    let boundary = r.table.iter().find(|row| row.alpha_times_s == 1.0).unwrap();
    assert!(!boundary.stable);
}

#[test]
fn both_spectral_radius_methods_agree() {
    // (a) eigenvalues of the (n+p)T + n = 242 dense closed loop vs (b) the 60 x 60 companion
    // matrix of 1 - S sum_t v' Phi_xe(t) w z^-t. (b) assumes the unperturbed loop is nilpotent,
    // which holds for an exactly achievable response; the realised controller of the solver's
    // response (achievability residual delta ~ 1e-9 .. 5e-8) moves the dominant eigenvalue by
    // up to ~350 delta (measured at alpha = 0.5/S for solver tolerances 1e-9, 1e-10, 1e-11:
    // delta = 5.1e-8, 1.5e-8, 1.3e-9 gave differences 1.8e-5, 5.2e-6, 4.4e-7). Tolerance
    // 1e3 delta + 1e-9.
    let r = report();
    assert!(r.dense_computed);
    assert_eq!(r.dense_order, 4 * T_FAST + 2);
    for row in &r.table {
        let a = row.spectral_radius_dense.expect("dense computed");
        let b = row.spectral_radius.unwrap();
        let delta = row.achievability_residual.unwrap();
        assert!(delta <= 1e-7, "{row:?}");
        assert!((a - b).abs() <= 1e3 * delta + 1e-9, "{row:?}");
        assert_eq!(a < 1.0 - r.stability_tolerance, row.stable, "{row:?}");
    }
}

#[test]
fn general_block_companion_agrees_with_the_rank_one_polynomial() {
    // det(I - J Phi_xe(z)) for J = S w v' is 1 - S v' Phi_xe(z) w: the 2T block companion and
    // the T scalar companion have the same non-zero eigenvalues (1e-9: eigenvalue rounding of
    // matrices with a well-separated dominant root).
    let r = report();
    let sys = double_integrator_full_state(0.5).unwrap();
    let d = RankOne {
        slope: r.slope,
        w: r.hypothesis.w.clone(),
        v: r.hypothesis.v.clone(),
    };
    for f in [0.9, 1.2] {
        let problem = h2_problem(&sys, T_FAST, false, Some(f * r.phi_xe_l1)).unwrap();
        let syn = synthesize(&problem, &r.config.solver).unwrap();
        let phi = syn.response.unwrap().phi_xe;
        let scalar = rank_one_loop_spectral_radius(&phi, &d).unwrap();
        let block = loop_spectral_radius(&phi, &d.matrix()).unwrap();
        assert!(
            (scalar - block).abs() <= 1e-9,
            "f = {f}: {scalar} vs {block}"
        );
    }
}

#[test]
fn linear_error_simulation_converges_only_below_the_inverse_slope() {
    let r = report();
    assert_eq!(r.simulation.len(), 3);
    for run in &r.simulation {
        assert_eq!(run.status, SynthesisStatus::Optimal);
        // The error's slope never exceeds S (rounding only: 1e-12 relative).
        assert!(run.max_observed_slope.unwrap() <= r.slope * (1.0 + 1e-12));
        assert_eq!(run.state_norms[0], (0, 0.01));
        let ratio = run.final_ratio.unwrap();
        let last = run.state_norms.last().unwrap();
        assert_eq!(last.0, 1500);
        if run.alpha_times_s < 1.0 {
            // rho ~ 0.976 at 0.9/S: 0.976^1500 ~ 1e-16.
            assert!(run.converged, "{run:?}");
            assert!(ratio <= 1e-10);
        } else {
            // e = J x with an eigenvalue at z = 1: the state settles on the equilibrium line
            // x = c Phi_bar_xe(1) w = c (-1/S, 0) (about 6% of ||x_0|| for this x_0) and stays
            // there: no convergence.
            assert!(!run.converged, "{run:?}");
            assert!(ratio >= 0.01, "{run:?}");
            // Equilibrium: velocity ~ 0 and the norm is nearly constant over the last 500 steps.
            // With |rho - 1| <= 1e-5 (table test) the drift per step is <= 1e-5 |p|, so
            // |v| = |p_{k+1} - p_k| / dt <= 2e-5 |p| and 500 steps change ||x|| by <= 5e-3.
            assert!(
                run.final_state[1].abs() <= 2e-5 * run.final_state[0].abs(),
                "{run:?}"
            );
            let k1000 = run.state_norms.iter().find(|(k, _)| *k == 1000).unwrap().1;
            assert!((k1000 - last.1).abs() <= 5e-3 * last.1, "{run:?}");
        }
    }
}

#[test]
fn saturated_error_also_destabilises() {
    // A bounded, C^1 error function (linear for |x_1| <= 0.002, saturating at 0.004 S) with the
    // same derivative J at 0: from x_0 = (0.01, -0.01) (outside the linear zone) the loop still
    // converges only for alpha < 1/S.
    let cfg = NecessityConfig {
        horizon: T_FAST,
        alphas: AlphaGrid::Factors(vec![0.9, 1.0, 1.2]),
        dense_max_order: 0,
        simulation: SimulationConfig {
            error_function: ErrorFunction::Saturated { level: 0.002 },
            ..SimulationConfig::default()
        },
        ..NecessityConfig::default()
    };
    let r = necessity_example(&cfg).unwrap();
    assert!(!r.dense_computed);
    assert!(r
        .table
        .iter()
        .all(|row| row.spectral_radius_dense.is_none()));
    for run in &r.simulation {
        assert!(run.max_observed_slope.unwrap() <= r.slope * (1.0 + 1e-12));
        assert_eq!(run.converged, run.alpha_times_s < 1.0, "{run:?}");
    }
}

#[test]
fn error_functions_are_slope_bounded_with_derivative_j() {
    // ||e(x) - e(x')||_inf <= S ||x - x'||_inf for random pairs (seeded), and the central
    // difference at 0 reproduces J (step 1e-6: exact for the linear part around 0).
    let d = RankOne {
        slope: 0.276,
        w: vec![-1.0, -1.0],
        v: vec![1.0, 0.0],
    };
    let mut rng = ChaCha8Rng::seed_from_u64(44);
    for ef in [
        ErrorFunction::Linear,
        ErrorFunction::Saturated { level: 0.3 },
    ] {
        for _ in 0..2000 {
            let x: Vec<f64> = (0..2).map(|_| rng.random_range(-2.0..2.0)).collect();
            let y: Vec<f64> = (0..2).map(|_| rng.random_range(-2.0..2.0)).collect();
            let (ex, ey) = (ef.eval(&d, &x), ef.eval(&d, &y));
            let de = ex
                .iter()
                .zip(&ey)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            let dx = x
                .iter()
                .zip(&y)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(
                de <= d.slope * dx * (1.0 + 1e-12) + 1e-15,
                "{ef:?} {x:?} {y:?}"
            );
        }
        let h = 1e-6;
        let j = d.matrix();
        for col in 0..2 {
            let mut xp = vec![0.0; 2];
            let mut xm = vec![0.0; 2];
            xp[col] = h;
            xm[col] = -h;
            let (ep, em) = (ef.eval(&d, &xp), ef.eval(&d, &xm));
            for row in 0..2 {
                let fd = (ep[row] - em[row]) / (2.0 * h);
                assert!((fd - j[(row, col)]).abs() <= 1e-9, "{ef:?}");
            }
        }
    }
    // The saturated shape is bounded by 2 level and C^1 at the kink.
    let sat = ErrorFunction::Saturated { level: 0.3 };
    assert!(sat.shape(1e6) <= 0.6 && sat.shape(1e6) > 0.59);
    let slope_right = (sat.shape(0.3 + 1e-7) - sat.shape(0.3)) / 1e-7;
    assert!((slope_right - 1.0).abs() <= 1e-6);
}

#[test]
fn invalid_configurations_are_rejected() {
    let bad = |f: &dyn Fn(&mut NecessityConfig)| {
        let mut c = NecessityConfig::default();
        f(&mut c);
        necessity_example(&c).unwrap_err()
    };
    assert!(matches!(
        bad(&|c| c.dt = -0.5),
        RobustError::InvalidParameter { name: "dt", .. }
    ));
    assert!(matches!(
        bad(&|c| c.horizon = 2),
        RobustError::InvalidParameter {
            name: "horizon",
            ..
        }
    ));
    assert!(matches!(
        bad(&|c| c.alphas = AlphaGrid::Factors(vec![])),
        RobustError::Empty { what: "alphas", .. }
    ));
    assert!(matches!(
        bad(&|c| c.alphas = AlphaGrid::Values(vec![1.0, f64::NAN])),
        RobustError::InvalidParameter { name: "alphas", .. }
    ));
    assert!(matches!(
        bad(&|c| c.stability_tolerance = Some(1e-7)),
        RobustError::InvalidParameter {
            name: "stability_tolerance",
            ..
        }
    ));
    assert!(matches!(
        bad(&|c| c.simulation.x0 = vec![0.0; 3]),
        RobustError::DimensionMismatch {
            what: "simulation.x0",
            expected: 2,
            got: 3
        }
    ));
    assert!(matches!(
        bad(&|c| c.simulation.record_every = 0),
        RobustError::InvalidParameter {
            name: "simulation.record_every",
            ..
        }
    ));
    assert!(matches!(
        bad(&|c| c.simulation.error_function = ErrorFunction::Saturated { level: 0.0 }),
        RobustError::InvalidParameter {
            name: "simulation.error_function.level",
            ..
        }
    ));
}

#[test]
fn config_and_report_serde() {
    // Unknown fields are rejected; defaults fill missing ones.
    let c: NecessityConfig = serde_json::from_str(r#"{"horizon": 80}"#).unwrap();
    assert_eq!(c.horizon, 80);
    assert_eq!(c.dt, 0.5);
    assert!(serde_json::from_str::<NecessityConfig>(r#"{"horizn": 80}"#).is_err());
    let c2: NecessityConfig =
        serde_json::from_str(&serde_json::to_string(&fast_config()).unwrap()).unwrap();
    assert_eq!(c2, fast_config());
    // The CLI reads phi_xe_l1, slope and table at the top level.
    let r = report();
    let v: serde_json::Value = serde_json::to_value(r).unwrap();
    assert_eq!(v["phi_xe_l1"].as_f64(), Some(r.phi_xe_l1));
    assert_eq!(v["slope"].as_f64(), Some(r.slope));
    assert_eq!(v["table"].as_array().unwrap().len(), r.table.len());
    assert_eq!(v["table"][0]["status"], "optimal");
    let back: NecessityReport = serde_json::from_value(v).unwrap();
    assert_eq!(back.table, r.table);
}
