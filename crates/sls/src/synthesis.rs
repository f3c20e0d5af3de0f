//! Solving synthesis problems: formulation, Clarabel, post-solve verification.
//!
//! # The program
//!
//! For a [`SynthesisProblem`] with objective `f` and norm constraints,
//!
//! ```text
//! minimise    f(Phi)            (||Z||_L1, ||Z||_H2^2 or sum_k c_k ||B_k||_L1 + c_0)
//! subject to  Phi achievable, FIR with horizon T   (see crate::response)
//!             sum_k c_jk ||B_jk Phi||_L1 + c_j0 <= b_j     for every constraint j
//! ```
//!
//! is solved as one sparse conic program (an LP for L1 objectives, a QP for H2) by Clarabel.
//! After the solve the response is read back and everything is **recomputed from the response
//! alone**: achievability residuals, the objective, every norm and constraint. The result's
//! `status` is [`SynthesisStatus::Optimal`] only if the solver reports success *and* these checks
//! pass.
//!
//! [`minimize_ratio`] solves the linear-fractional program
//! `min (sum a_k ||B_k|| + a_0) / (b_0 - sum b_k ||B_k||)` by the Charnes–Cooper transformation
//! (one LP), which is how the robust program finds its smallest feasible `gamma`.

use crate::error::{SlsError, SynthesisStatus, VerificationFailure};
use crate::farkas::{self, FarkasCheck};
use crate::norms;
use crate::problem::{Block, NormConstraint, Objective, SynthesisProblem};
use crate::program::{self, EpigraphRow, Program, ProgramObjective};
use crate::response::{AchievabilityResiduals, FirResponse};
use crate::structure;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use serde::{Deserialize, Serialize};
use sightline_lti::matrix::exceeds;
use sightline_lti::StateSpace;
use std::time::Instant;

/// Solver settings (the default of each field is given in its description).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolverSettings {
    /// Interior-point iteration limit. Default: 200.
    pub max_iter: u32,
    /// Wall-clock limit per solve in seconds. Default: none.
    pub time_limit: Option<f64>,
    /// Clarabel's feasibility and relative/absolute gap tolerances. Default: 1e-9 (at 1e-8 the
    /// robust programs' objectives are only good to about 1e-6, relative).
    pub tolerance: f64,
    /// Largest achievability residual accepted by the post-solve verification, relative to
    /// `max(1, max |Phi|)`. Default: 1e-6.
    pub verify_tolerance: f64,
    /// Use iterative refinement of the KKT solves from the first attempt. Default: false (it is
    /// used only when the first attempt does not reach `Solved`).
    pub iterative_refinement: bool,
    /// Exploit identical independent subsystems (see the `structure` module). Default: true.
    pub exploit_structure: bool,
    /// Print Clarabel's iteration log to stdout. Default: false.
    pub verbose: bool,
    /// An infeasibility verdict is believed only if the solver's Farkas certificate, projected
    /// onto the dual cone and scaled to `b'y = -1`, has `||A'y||_inf` at most this (then every
    /// feasible point would need `||x||_1 >= 1 / farkas_tolerance`; see the `farkas` module).
    /// Default: 1e-7.
    pub farkas_tolerance: f64,
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            max_iter: 200,
            time_limit: None,
            tolerance: 1e-9,
            verify_tolerance: 1e-6,
            iterative_refinement: false,
            exploit_structure: true,
            verbose: false,
            farkas_tolerance: 1e-7,
        }
    }
}

/// What the solve cost and what the solver said.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolveDiagnostics {
    /// Clarabel's own status, as its variant name.
    pub solver_status: String,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Time inside Clarabel (seconds).
    pub solver_seconds: f64,
    /// Time to build the sparse problem (seconds).
    pub setup_seconds: f64,
    /// Wall time of the whole call, including verification (seconds).
    pub total_seconds: f64,
    /// Number of variables of the program solved.
    pub variables: usize,
    /// Number of equality rows.
    pub equality_rows: usize,
    /// Number of inequality rows.
    pub inequality_rows: usize,
    /// Nonzeros of the constraint matrix.
    pub nonzeros: usize,
    /// Identical independent subsystems found (the program was solved for one of them).
    pub identical_subsystems: usize,
    /// Solver runs needed (see the retry policy of the synthesis module: refinement, redundant
    /// achievability rows).
    pub attempts: u32,
    /// The final run imposed the redundant achievability family.
    pub redundant_rows: bool,
    /// The final run used iterative refinement.
    pub iterative_refinement: bool,
    /// Objective value reported by the solver (compare with the recomputed one).
    pub solver_objective: f64,
    /// Clarabel's primal residual.
    pub primal_residual: f64,
    /// Clarabel's dual residual.
    pub dual_residual: f64,
}

/// A norm constraint evaluated on the returned response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConstraintReport {
    /// The constraint's name.
    pub name: String,
    /// Recomputed left-hand side.
    pub lhs: f64,
    /// Its bound.
    pub bound: f64,
    /// Recomputed norms of the terms, in order.
    pub norms: Vec<f64>,
}

/// The result of a synthesis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Synthesis {
    /// How the solve ended (verified).
    pub status: SynthesisStatus,
    /// The optimal response, when the solver returned one.
    pub response: Option<FirResponse>,
    /// Objective recomputed from the response (`NaN` without a response).
    pub objective: f64,
    /// Achievability residuals recomputed from the response.
    pub residuals: Option<AchievabilityResiduals>,
    /// Every constraint, recomputed.
    pub constraints: Vec<ConstraintReport>,
    /// Why the problem is infeasible or not solved, and what to change.
    pub diagnosis: Option<String>,
    /// Why the post-solve verification rejected the solver's response, as a type (`None` when it
    /// passed or there was no response).
    #[serde(default)]
    pub verification: Option<VerificationFailure>,
    /// The independent check of the solver's infeasibility certificate, when the solver
    /// reported (near) infeasibility (see [`crate::farkas`]).
    #[serde(default)]
    pub infeasibility: Option<FarkasCheck>,
    /// Solver diagnostics.
    pub diagnostics: SolveDiagnostics,
}

fn map_status(s: SolverStatus) -> SynthesisStatus {
    match s {
        SolverStatus::Solved => SynthesisStatus::Optimal,
        SolverStatus::AlmostSolved => SynthesisStatus::Inaccurate,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            SynthesisStatus::Infeasible
        }
        SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
            SynthesisStatus::Unbounded
        }
        SolverStatus::MaxIterations => SynthesisStatus::IterationLimit,
        SolverStatus::MaxTime => SynthesisStatus::TimeLimit,
        _ => SynthesisStatus::NumericalError,
    }
}

/// A raw solve of one program.
struct RawSolve {
    status: SynthesisStatus,
    response: Option<FirResponse>,
    diagnostics: SolveDiagnostics,
    /// Clarabel said `AlmostPrimalInfeasible` (reduced accuracy).
    almost_infeasible: bool,
    /// The recomputed Farkas certificate of an infeasibility verdict.
    farkas: Option<FarkasCheck>,
}

/// The status of an infeasibility verdict after its independent check: `Infeasible` only with
/// a verified Farkas certificate, `NotSolved` otherwise. Other statuses pass through.
pub(crate) fn checked_status(
    status: SynthesisStatus,
    farkas: Option<&FarkasCheck>,
) -> SynthesisStatus {
    match (status, farkas) {
        (SynthesisStatus::Infeasible, Some(f)) if f.verified => SynthesisStatus::Infeasible,
        (SynthesisStatus::Infeasible, _) => SynthesisStatus::NotSolved,
        (s, _) => s,
    }
}

/// Deduplicating list of L1 norms used by a program.
#[derive(Default)]
struct NormSet(Vec<Block>);

impl NormSet {
    fn index(&mut self, b: &Block) -> usize {
        if let Some(i) = self
            .0
            .iter()
            .position(|x| x.left == b.left && x.right == b.right)
        {
            return i;
        }
        self.0.push(b.clone());
        self.0.len() - 1
    }
}

/// One Clarabel solve of `prog`.
fn solve_once(
    sys: &StateSpace,
    horizon: usize,
    feedthrough: bool,
    prog: &Program,
    settings: &SolverSettings,
    refine: bool,
    tol: f64,
) -> Result<RawSolve, SlsError> {
    let t0 = Instant::now();
    let data = program::build(sys, horizon, feedthrough, prog);
    let setup_seconds = t0.elapsed().as_secs_f64();
    let cones = [
        SupportedConeT::ZeroConeT(data.n_eq),
        SupportedConeT::NonnegativeConeT(data.n_ineq),
    ];
    let csettings = DefaultSettingsBuilder::default()
        .verbose(settings.verbose)
        .max_iter(settings.max_iter)
        .time_limit(settings.time_limit.unwrap_or(f64::INFINITY))
        .tol_feas(tol)
        .tol_gap_abs(tol)
        .tol_gap_rel(tol)
        // Clarabel's default infeasibility tolerance (1e-8) at the default tolerance, tighter
        // on a retry at higher accuracy.
        .tol_infeas_abs((10.0 * tol).min(1e-8))
        .tol_infeas_rel((10.0 * tol).min(1e-8))
        .max_threads(1)
        .iterative_refinement_enable(refine)
        .build()
        .map_err(|e| SlsError::Solver(e.to_string()))?;
    let mut solver = DefaultSolver::new(&data.p, &data.q, &data.a, &data.b, &cones, csettings)
        .map_err(|e| SlsError::Solver(format!("{e:?}")))?;
    solver.solve();
    let sol = &solver.solution;
    let almost_infeasible = sol.status == SolverStatus::AlmostPrimalInfeasible;
    let farkas = matches!(
        sol.status,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible
    )
    .then(|| {
        farkas::check(
            &data.a,
            &data.b,
            data.n_eq,
            &sol.z,
            settings.farkas_tolerance,
        )
    });
    let status = checked_status(map_status(sol.status), farkas.as_ref());
    let scale = match data.sigma {
        Some(s) => sol.x[s],
        None => 1.0,
    };
    let response = if status.has_solution() && scale > 0.0 {
        Some(program::extract(&data.layout, &sol.x, scale))
    } else {
        None
    };
    let diagnostics = SolveDiagnostics {
        solver_status: format!("{:?}", sol.status),
        iterations: sol.iterations,
        solver_seconds: sol.solve_time,
        setup_seconds,
        total_seconds: 0.0,
        variables: data.q.len(),
        equality_rows: data.n_eq,
        inequality_rows: data.n_ineq,
        nonzeros: data.a.nzval.len(),
        identical_subsystems: 1,
        attempts: 1,
        redundant_rows: prog.redundant,
        iterative_refinement: refine,
        solver_objective: sol.obj_val,
        primal_residual: sol.r_prim,
        dual_residual: sol.r_dual,
    };
    Ok(RawSolve {
        status,
        response,
        diagnostics,
        almost_infeasible,
        farkas,
    })
}

/// Solve `prog`, retrying when the first attempt is not clean.
///
/// Iterative refinement of the KKT solves costs more than half of the time on these banded
/// programs and is rarely needed, so the first attempt runs without it (unless the settings ask
/// for it). An attempt that does not end `Solved` is repeated with refinement; one whose
/// response fails the achievability check is repeated with the redundant family imposed
/// ([`Program::redundant`]). Times and iterations add up over attempts.
fn solve_program(
    sys: &StateSpace,
    horizon: usize,
    feedthrough: bool,
    prog: &Program,
    settings: &SolverSettings,
) -> Result<RawSolve, SlsError> {
    let mut raw = solve_once(
        sys,
        horizon,
        feedthrough,
        prog,
        settings,
        settings.iterative_refinement,
        settings.tolerance,
    )?;
    let accumulate = |raw: &mut RawSolve, next: RawSolve| {
        let d = &raw.diagnostics;
        let (secs, setup, iters, attempts) =
            (d.solver_seconds, d.setup_seconds, d.iterations, d.attempts);
        *raw = next;
        raw.diagnostics.solver_seconds += secs;
        raw.diagnostics.setup_seconds += setup;
        raw.diagnostics.iterations += iters;
        raw.diagnostics.attempts += attempts;
    };
    // A verified infeasibility is final. An unverified or reduced-accuracy one is retried at
    // 100x tighter tolerances with refinement (it may be a numerical artefact); anything else
    // that is not `Solved` is retried with refinement.
    let unverified_infeasible = raw.almost_infeasible || raw.status == SynthesisStatus::NotSolved;
    if unverified_infeasible {
        let tight = (settings.tolerance * 1e-2).max(1e-14);
        let mut next = solve_once(sys, horizon, feedthrough, prog, settings, true, tight)?;
        // A verified (reduced-accuracy) infeasibility is kept when the retry ends worse.
        if raw.status == SynthesisStatus::Infeasible
            && !(next.status.has_solution() || next.status == SynthesisStatus::Infeasible)
        {
            std::mem::swap(&mut raw, &mut next);
        }
        accumulate(&mut raw, next);
    } else if raw.status != SynthesisStatus::Optimal
        && raw.status != SynthesisStatus::Infeasible
        && !settings.iterative_refinement
    {
        let next = solve_once(
            sys,
            horizon,
            feedthrough,
            prog,
            settings,
            true,
            settings.tolerance,
        )?;
        accumulate(&mut raw, next);
    }
    let bad_residual = |raw: &RawSolve| {
        raw.response.as_ref().is_some_and(|r| {
            // Negated `<=`: a NaN residual counts as bad.
            exceeds(
                r.achievability_residuals(sys).max(),
                settings.verify_tolerance * response_scale(r),
            )
        })
    };
    if !prog.redundant && bad_residual(&raw) {
        let mut full = prog.clone();
        full.redundant = true;
        let next = solve_once(
            sys,
            horizon,
            feedthrough,
            &full,
            settings,
            true,
            settings.tolerance,
        )?;
        accumulate(&mut raw, next);
    }
    Ok(raw)
}

/// Solve with structure exploitation (see the `structure` module): identical independent
/// subsystems are solved once; independent different ones without their cross entries. The
/// blocks the program uses are its `norms` plus the H2 block, if any.
fn solve_structured(
    sys: &StateSpace,
    horizon: usize,
    feedthrough: bool,
    prog: &Program,
    settings: &SolverSettings,
) -> Result<RawSolve, SlsError> {
    if settings.exploit_structure {
        let mut all: Vec<&Block> = prog.norms.iter().collect();
        if let ProgramObjective::H2Squared(b) = &prog.objective {
            all.push(b);
        }
        if let Some(red) = structure::identical_reduction(sys, &all) {
            let k = prog.norms.len();
            let mut small = prog.clone();
            small.norms = red.blocks[..k].to_vec();
            if let ProgramObjective::H2Squared(_) = &prog.objective {
                small.objective = ProgramObjective::H2Squared(red.blocks[k].clone());
            }
            let mut raw = solve_program(&red.system, horizon, feedthrough, &small, settings)?;
            raw.response = raw
                .response
                .map(|r| red.expand(&r, sys.n(), sys.m(), sys.p()));
            raw.diagnostics.identical_subsystems = red.copies();
            if let ProgramObjective::H2Squared(_) = &prog.objective {
                raw.diagnostics.solver_objective *= red.copies() as f64;
            }
            return Ok(raw);
        }
        if let Some(mask) = structure::component_mask(sys, &all) {
            let mut sparse = prog.clone();
            sparse.mask = Some(mask);
            return solve_program(sys, horizon, feedthrough, &sparse, settings);
        }
    }
    solve_program(sys, horizon, feedthrough, prog, settings)
}

/// Relative size used by the verification (`max(1, max |Phi|)`; NaN if any entry is NaN).
fn response_scale(r: &FirResponse) -> f64 {
    let mx = sightline_lti::matrix::max_abs;
    sightline_lti::matrix::nan_max(
        std::iter::once(1.0).chain(
            [&r.phi_xw, &r.phi_xe, &r.phi_uw, &r.phi_ue]
                .into_iter()
                .flat_map(|taps| taps.iter().map(mx)),
        ),
    )
}

/// Everything the post-solve verification recomputes from a response, and its verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verification {
    /// Achievability residuals (NaN when the response does not fit the problem's shape).
    pub residuals: AchievabilityResiduals,
    /// The objective.
    pub objective: f64,
    /// Every constraint.
    pub constraints: Vec<ConstraintReport>,
    /// The first failed check (`None`: the response passes).
    pub failure: Option<VerificationFailure>,
}

/// Check that `r` has the taps and shapes of a response of `problem` (no check reads out of
/// bounds afterwards).
fn check_shape(problem: &SynthesisProblem, r: &FirResponse) -> Result<(), VerificationFailure> {
    let sys = &problem.system;
    let (n, m, p) = (sys.n(), sys.m(), sys.p());
    if r.horizon != problem.horizon || r.feedthrough != problem.feedthrough {
        return Err(VerificationFailure::Shape {
            detail: format!(
                "horizon {} / feedthrough {}, the problem has horizon {} / feedthrough {}",
                r.horizon, r.feedthrough, problem.horizon, problem.feedthrough
            ),
        });
    }
    for (name, taps, rows, cols) in [
        ("phi_xw", &r.phi_xw, n, n),
        ("phi_xe", &r.phi_xe, n, p),
        ("phi_uw", &r.phi_uw, m, n),
        ("phi_ue", &r.phi_ue, m, p),
    ] {
        if taps.len() != problem.horizon + 1 {
            return Err(VerificationFailure::Shape {
                detail: format!(
                    "{name} has {} taps, expected T + 1 = {}",
                    taps.len(),
                    problem.horizon + 1
                ),
            });
        }
        if let Some((t, f)) = taps
            .iter()
            .enumerate()
            .find(|(_, f)| f.nrows() != rows || f.ncols() != cols)
        {
            return Err(VerificationFailure::Shape {
                detail: format!(
                    "{name}[{t}] is {}x{}, expected {rows}x{cols}",
                    f.nrows(),
                    f.ncols()
                ),
            });
        }
    }
    Ok(())
}

/// The post-solve verification of a response against a problem, **from the response alone**:
/// its shape, finiteness of every entry, the achievability residuals (relative to
/// `max(1, max |Phi|)`), the objective and every constraint. Any non-finite entry or recomputed
/// value fails it ([`VerificationFailure::NonFiniteResponse`] / [`VerificationFailure::NonFiniteValue`]).
/// [`synthesize`] runs it after every solve; it can equally check a response read from a file.
pub fn verify_response(
    problem: &SynthesisProblem,
    r: &FirResponse,
    settings: &SolverSettings,
) -> Verification {
    let nan_res = AchievabilityResiduals {
        row_xw: f64::NAN,
        row_xe: f64::NAN,
        col_xw: f64::NAN,
        col_uw: f64::NAN,
        structural: f64::NAN,
    };
    if let Err(f) = check_shape(problem, r) {
        return Verification {
            residuals: nan_res,
            objective: f64::NAN,
            constraints: Vec::new(),
            failure: Some(f),
        };
    }
    let residuals = r.achievability_residuals(&problem.system);
    let objective = evaluate_objective(&problem.objective, r);
    let constraints: Vec<ConstraintReport> = problem
        .constraints
        .iter()
        .map(|c| evaluate_constraint(c, r))
        .collect();
    let failure = (|| {
        if let Some((response, tap, row, col, value)) = r.first_non_finite() {
            return Some(VerificationFailure::NonFiniteResponse {
                response: response.into(),
                tap,
                row,
                col,
                value,
            });
        }
        let mut values = vec![
            ("achievability residual", residuals.max()),
            ("objective", objective),
        ];
        for c in &constraints {
            values.push(("constraint left-hand side", c.lhs));
        }
        if let Some((what, value)) = values.into_iter().find(|(_, v)| !v.is_finite()) {
            return Some(VerificationFailure::NonFiniteValue {
                what: what.into(),
                value,
            });
        }
        let tol = settings.verify_tolerance * response_scale(r);
        if exceeds(residuals.max(), tol) {
            return Some(VerificationFailure::Achievability {
                residual: residuals.max(),
                tolerance: tol,
            });
        }
        constraints.iter().find_map(|c| {
            let slack_tol = settings.verify_tolerance * c.bound.abs().max(1.0);
            exceeds(c.lhs, c.bound + slack_tol).then(|| VerificationFailure::Constraint {
                name: c.name.clone(),
                lhs: c.lhs,
                bound: c.bound,
            })
        })
    })();
    Verification {
        residuals,
        objective,
        constraints,
        failure,
    }
}

/// Recompute the objective of `obj` on a response.
pub fn evaluate_objective(obj: &Objective, r: &FirResponse) -> f64 {
    match obj {
        Objective::L1(b) => norms::l1(&r.block_taps(&b.left, &b.right)),
        Objective::H2Squared(b) => norms::h2_squared(&r.block_taps(&b.left, &b.right)),
        Objective::L1Sum { terms, constant } => {
            terms
                .iter()
                .map(|(c, b)| c * norms::l1(&r.block_taps(&b.left, &b.right)))
                .sum::<f64>()
                + constant
        }
    }
}

/// Recompute a constraint on a response.
pub fn evaluate_constraint(c: &NormConstraint, r: &FirResponse) -> ConstraintReport {
    let ns: Vec<f64> = c
        .terms
        .iter()
        .map(|(_, b)| norms::l1(&r.block_taps(&b.left, &b.right)))
        .collect();
    ConstraintReport {
        name: c.name.clone(),
        lhs: c.lhs(&ns),
        bound: c.bound,
        norms: ns,
    }
}

/// Verify a raw solve against the problem and fill the result: a failed check demotes the
/// status (`inaccurate` for residuals or constraints above tolerance, `numerical_error` and no
/// response for a non-finite or misshapen response).
fn finish(
    problem: &SynthesisProblem,
    mut raw: RawSolve,
    settings: &SolverSettings,
    t0: Instant,
) -> Synthesis {
    let mut status = raw.status;
    let mut diagnosis = None;
    let mut objective = f64::NAN;
    let mut residuals = None;
    let mut constraints = Vec::new();
    let mut verification = None;
    if let Some(r) = &raw.response {
        let v = verify_response(problem, r, settings);
        objective = v.objective;
        constraints = v.constraints;
        residuals = Some(v.residuals);
        if let Some(f) = v.failure {
            diagnosis = Some(format!("post-solve verification failed: {f}"));
            match f {
                VerificationFailure::Achievability { .. }
                | VerificationFailure::Constraint { .. } => {
                    status = SynthesisStatus::Inaccurate;
                }
                _ => {
                    status = SynthesisStatus::NumericalError;
                    raw.response = None;
                    objective = f64::NAN;
                }
            }
            verification = Some(f);
        }
    }
    let mut diagnostics = raw.diagnostics;
    diagnostics.total_seconds = t0.elapsed().as_secs_f64();
    Synthesis {
        status,
        response: raw.response,
        objective,
        residuals,
        constraints,
        diagnosis,
        verification,
        infeasibility: raw.farkas,
        diagnostics,
    }
}

/// Turn a problem into the internal program.
fn to_program(problem: &SynthesisProblem) -> Program {
    let mut set = NormSet::default();
    let objective = match &problem.objective {
        Objective::L1(b) => ProgramObjective::Linear {
            terms: vec![(set.index(b), 1.0)],
            sigma_coef: 0.0,
        },
        Objective::H2Squared(b) => ProgramObjective::H2Squared(b.clone()),
        Objective::L1Sum { terms, .. } => ProgramObjective::Linear {
            terms: terms.iter().map(|(c, b)| (set.index(b), *c)).collect(),
            sigma_coef: 0.0,
        },
    };
    let rows = problem
        .constraints
        .iter()
        .map(|c| EpigraphRow {
            terms: c.terms.iter().map(|(w, b)| (set.index(b), *w)).collect(),
            sigma_coef: c.constant,
            rhs: c.bound,
        })
        .collect();
    Program {
        norms: set.0,
        rows,
        objective,
        homogeneous: false,
        redundant: false,
        mask: None,
    }
}

/// Solve a synthesis problem. Bad input is an `Err`; every numerical outcome (including
/// infeasibility) is an `Ok` with the corresponding [`SynthesisStatus`].
pub fn synthesize(
    problem: &SynthesisProblem,
    settings: &SolverSettings,
) -> Result<Synthesis, SlsError> {
    let t0 = Instant::now();
    problem.validate()?;
    validate_settings(settings)?;
    let prog = to_program(problem);
    let raw = solve_structured(
        &problem.system,
        problem.horizon,
        problem.feedthrough,
        &prog,
        settings,
    )?;
    let mut out = finish(problem, raw, settings, t0);
    if out.status == SynthesisStatus::Infeasible {
        out.diagnosis = Some(diagnose_infeasible(problem, settings)?);
    } else if out.status == SynthesisStatus::NotSolved {
        let f = out.infeasibility.as_ref();
        out.diagnosis = Some(format!(
            "the solver reported infeasibility, but its certificate does not check against the problem data (||A'y||_inf = {:.3e} with b'y = -1, tolerance {:.1e}; dual-cone violation {:.1e}), also after a retry at higher accuracy: not solved, and not known to be infeasible; try another horizon, rescale the problem, or loosen farkas_tolerance",
            f.map_or(f64::NAN, |f| f.residual),
            settings.farkas_tolerance,
            f.map_or(f64::NAN, |f| f.cone_violation),
        ));
    } else if !out.status.has_solution() && out.diagnosis.is_none() {
        out.diagnosis = Some(format!(
            "the solver stopped with status {} after {} iterations; raise max_iter or the time limit, or rescale the problem",
            out.status, out.diagnostics.iterations
        ));
    }
    out.diagnostics.total_seconds = t0.elapsed().as_secs_f64();
    Ok(out)
}

fn validate_settings(s: &SolverSettings) -> Result<(), SlsError> {
    let bad = |what: &str, value: f64, expected: &str| SlsError::InvalidParameter {
        what: what.into(),
        value,
        expected: expected.into(),
    };
    if s.tolerance.is_nan() || s.tolerance <= 0.0 || s.tolerance >= 1.0 {
        return Err(bad(
            "tolerance",
            s.tolerance,
            "a number in (0, 1), for example 1e-8",
        ));
    }
    if s.verify_tolerance.is_nan() || s.verify_tolerance <= 0.0 {
        return Err(bad(
            "verify_tolerance",
            s.verify_tolerance,
            "a number > 0, for example 1e-6",
        ));
    }
    if let Some(t) = s.time_limit {
        if t.is_nan() || t <= 0.0 {
            return Err(bad("time_limit", t, "seconds > 0 (omit it for no limit)"));
        }
    }
    if !(s.farkas_tolerance.is_finite() && s.farkas_tolerance > 0.0) {
        return Err(bad(
            "farkas_tolerance",
            s.farkas_tolerance,
            "a finite number > 0, for example 1e-7",
        ));
    }
    if s.max_iter == 0 {
        return Err(bad("max_iter", 0.0, "an integer >= 1"));
    }
    Ok(())
}

/// Explain an infeasible problem: is it the horizon, or a constraint (and by how much)?
fn diagnose_infeasible(
    problem: &SynthesisProblem,
    settings: &SolverSettings,
) -> Result<String, SlsError> {
    // 1. Without constraints, is any FIR response of this horizon achievable?
    let n = problem.system.n();
    let free = SynthesisProblem {
        constraints: vec![],
        objective: Objective::L1(Block::phi_xe(n, problem.system.m(), problem.system.p())),
        ..problem.clone()
    };
    let raw = solve_structured(
        &free.system,
        free.horizon,
        free.feedthrough,
        &to_program(&free),
        settings,
    )?;
    if raw.status == SynthesisStatus::Infeasible {
        return Ok(format!(
            "no FIR system response of horizon T = {} exists for this (A, B, C): the closed loop cannot be driven to zero in {} steps; increase the horizon (an FIR response needs T at least the controllability plus observability indices, at most 2n = {}), and check that (A, B) is controllable and (A, C) observable",
            problem.horizon,
            problem.horizon,
            2 * n
        ));
    }
    // 2. Which constraint cannot be met? Minimise each left-hand side on its own.
    let mut msgs = Vec::new();
    for c in &problem.constraints {
        let sub = SynthesisProblem {
            constraints: vec![],
            objective: Objective::L1Sum {
                terms: c.terms.clone(),
                constant: c.constant,
            },
            ..problem.clone()
        };
        let raw = solve_structured(
            &sub.system,
            sub.horizon,
            sub.feedthrough,
            &to_program(&sub),
            settings,
        )?;
        if let Some(r) = &raw.response {
            let best = evaluate_objective(&sub.objective, r);
            if best > c.bound {
                msgs.push(format!(
                    "constraint '{}' needs its left-hand side <= {:.6} but the smallest value any controller achieves at T = {} is {:.6}",
                    c.name, c.bound, problem.horizon, best
                ));
            }
        }
    }
    if msgs.is_empty() {
        Ok("each constraint can be met on its own, but not all of them together; relax one of the bounds".into())
    } else {
        Ok(msgs.join("; "))
    }
}

/// Result of [`minimize_ratio`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RatioSolution {
    /// How the solve ended (verified).
    pub status: SynthesisStatus,
    /// The minimal ratio, recomputed from the response.
    pub value: f64,
    /// The minimiser.
    pub response: Option<FirResponse>,
    /// Why the post-solve verification rejected the minimiser (`None`: it passed).
    #[serde(default)]
    pub verification: Option<VerificationFailure>,
    /// Solver diagnostics.
    pub diagnostics: SolveDiagnostics,
}

/// Linear-fractional synthesis: minimise
/// `(sum_k a_k ||A_k||_L1 + a_0) / (b_0 - sum_k b_k ||B_k||_L1)` over achievable FIR responses
/// subject to `constraints`, assuming the denominator is positive on the feasible set (points
/// where it is not are excluded).
///
/// Charnes–Cooper: with `sigma = 1 / denominator` and `Phi' = sigma Phi`, this is the LP
/// `min sum a_k ||A_k Phi'|| + a_0 sigma` s.t. `Phi'` achievable with affine constants scaled by
/// `sigma`, `b_0 sigma - sum b_k ||B_k Phi'|| >= 1` and each constraint homogenised.
#[allow(clippy::too_many_arguments)]
pub fn minimize_ratio(
    system: &StateSpace,
    horizon: usize,
    feedthrough: bool,
    numerator: (&[(f64, Block)], f64),
    denominator: (f64, &[(f64, Block)]),
    constraints: &[NormConstraint],
    settings: &SolverSettings,
) -> Result<RatioSolution, SlsError> {
    let t0 = Instant::now();
    let probe = SynthesisProblem {
        system: system.clone(),
        horizon,
        feedthrough,
        objective: Objective::L1Sum {
            terms: numerator.0.to_vec(),
            constant: numerator.1,
        },
        constraints: constraints.to_vec(),
    };
    probe.validate()?;
    validate_settings(settings)?;
    let mut set = NormSet::default();
    let objective = ProgramObjective::Linear {
        terms: numerator
            .0
            .iter()
            .map(|(c, b)| (set.index(b), *c))
            .collect(),
        sigma_coef: numerator.1,
    };
    let mut rows: Vec<EpigraphRow> = constraints
        .iter()
        .map(|c| EpigraphRow {
            terms: c.terms.iter().map(|(w, b)| (set.index(b), *w)).collect(),
            sigma_coef: c.constant - c.bound,
            rhs: 0.0,
        })
        .collect();
    // sum b_k tau_k - b_0 sigma <= -1
    rows.push(EpigraphRow {
        terms: denominator
            .1
            .iter()
            .map(|(c, b)| (set.index(b), *c))
            .collect(),
        sigma_coef: -denominator.0,
        rhs: -1.0,
    });
    let prog = Program {
        norms: set.0,
        rows,
        objective,
        homogeneous: true,
        redundant: false,
        mask: None,
    };
    let mut raw = solve_structured(system, horizon, feedthrough, &prog, settings)?;
    let mut status = raw.status;
    let mut value = f64::NAN;
    let mut verification = None;
    if let Some(r) = &raw.response {
        let num = evaluate_objective(&probe.objective, r);
        let den = denominator.0
            - denominator
                .1
                .iter()
                .map(|(c, b)| c * norms::l1(&r.block_taps(&b.left, &b.right)))
                .sum::<f64>();
        value = if den > 0.0 { num / den } else { f64::INFINITY };
        let v = verify_response(&probe, r, settings);
        let failure = v.failure.or_else(|| {
            (!num.is_finite() || den.is_nan()).then(|| VerificationFailure::NonFiniteValue {
                what: "ratio numerator or denominator".into(),
                value: if num.is_finite() { den } else { num },
            })
        });
        match &failure {
            Some(
                VerificationFailure::Achievability { .. } | VerificationFailure::Constraint { .. },
            ) => {
                status = SynthesisStatus::Inaccurate;
            }
            Some(_) => {
                status = SynthesisStatus::NumericalError;
                value = f64::NAN;
            }
            None if den.is_nan() || den <= 0.0 => status = SynthesisStatus::Inaccurate,
            None => {}
        }
        verification = failure;
    }
    if status == SynthesisStatus::NumericalError {
        raw.response = None;
    }
    let mut diagnostics = raw.diagnostics;
    diagnostics.total_seconds = t0.elapsed().as_secs_f64();
    Ok(RatioSolution {
        status,
        value,
        response: raw.response,
        verification,
        diagnostics,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::Block;

    /// The 2-D waypoint plant: no FIR response of horizon 1 exists (truly infeasible).
    fn waypoint() -> StateSpace {
        use sightline_lti::models::{double_integrator, tracking_error_form, InputScaling};
        tracking_error_form(&double_integrator(2, 0.1, InputScaling::Unit).unwrap()).unwrap()
    }

    fn run_clarabel(data: &program::ConicData) -> (SolverStatus, Vec<f64>) {
        let cones = [
            SupportedConeT::ZeroConeT(data.n_eq),
            SupportedConeT::NonnegativeConeT(data.n_ineq),
        ];
        let st = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_threads(1)
            .build()
            .unwrap();
        let mut solver =
            DefaultSolver::new(&data.p, &data.q, &data.a, &data.b, &cones, st).unwrap();
        solver.solve();
        (solver.solution.status, solver.solution.z.clone())
    }

    fn program_of(sys: &StateSpace, horizon: usize) -> (SynthesisProblem, program::ConicData) {
        let (n, m, p) = (sys.n(), sys.m(), sys.p());
        let problem = SynthesisProblem::new(
            sys.clone(),
            horizon,
            false,
            Objective::L1(Block::phi_xe(n, m, p)),
            vec![],
        )
        .unwrap();
        let data = program::build(sys, horizon, false, &to_program(&problem));
        (problem, data)
    }

    /// A truly infeasible specification (horizon 1 for a plant that needs 4): Clarabel's
    /// certificate passes the independent check, the status is `Infeasible`, and the check is
    /// reported.
    #[test]
    fn true_infeasibility_passes_the_farkas_check() {
        let sys = waypoint();
        let (problem, data) = program_of(&sys, 1);
        let (status, z) = run_clarabel(&data);
        assert_eq!(status, SolverStatus::PrimalInfeasible);
        let f = farkas::check(&data.a, &data.b, data.n_eq, &z, 1e-7);
        assert!(f.verified, "{f:?}");
        assert!(f.residual <= 1e-7 && f.b_dot_y < 0.0, "{f:?}");
        let s = synthesize(&problem, &SolverSettings::default()).unwrap();
        assert_eq!(s.status, SynthesisStatus::Infeasible);
        assert!(s.infeasibility.is_some_and(|f| f.verified));
    }

    /// A forged verdict: the true certificate perturbed by 1e-3 (relative) no longer has
    /// `A'y ~ 0`; the check fails and the verdict becomes `NotSolved` (exit 4), not
    /// `Infeasible` (exit 3). On the old code any infeasibility claim was `Infeasible`.
    #[test]
    fn forged_infeasibility_verdict_becomes_not_solved() {
        let sys = waypoint();
        let (_, data) = program_of(&sys, 1);
        let (_, z) = run_clarabel(&data);
        let zmax = z.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let forged: Vec<f64> = z
            .iter()
            .enumerate()
            .map(|(i, v)| v + 1e-3 * zmax * ((i * 7919 % 13) as f64 / 13.0 - 0.5))
            .collect();
        let f = farkas::check(&data.a, &data.b, data.n_eq, &forged, 1e-7);
        assert!(!f.verified, "{f:?}");
        assert_eq!(
            checked_status(SynthesisStatus::Infeasible, Some(&f)),
            SynthesisStatus::NotSolved
        );
        assert_eq!(
            checked_status(SynthesisStatus::Infeasible, None),
            SynthesisStatus::NotSolved
        );
        // The certificate of a *feasible* program (horizon 6) is no certificate at all: the
        // solver's z there is a dual solution with b'z > 0 or A'z != 0.
        let (_, feasible) = program_of(&sys, 6);
        let (status, zf) = run_clarabel(&feasible);
        assert_eq!(status, SolverStatus::Solved);
        let f = farkas::check(&feasible.a, &feasible.b, feasible.n_eq, &zf, 1e-7);
        assert!(!f.verified, "{f:?}");
        // And the identity on other statuses.
        let ok = farkas::check(&data.a, &data.b, data.n_eq, &z, 1e-7);
        assert_eq!(
            checked_status(SynthesisStatus::Infeasible, Some(&ok)),
            SynthesisStatus::Infeasible
        );
        assert_eq!(
            checked_status(SynthesisStatus::Optimal, None),
            SynthesisStatus::Optimal
        );
    }
}
