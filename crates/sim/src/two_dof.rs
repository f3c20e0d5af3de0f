//! The certificate forms of the loop: the paper's waypoint bound (default), the known reference
//! (one degree of freedom) and a two-degree-of-freedom plan along the reference
//! ([`sightline_robust::reference`] has the mathematics and the proofs).
//!
//! **Two degrees of freedom.** The plan follows the reference loop exactly: positions
//! `c_k = r_k`, velocities `v_k = (c_{k+1} - c_k)/dt`, inputs `u_ff(k) = (v_{k+1} - v_k)/b`
//! (`b` the velocity gain of the input), so `x_plan(k+1) = A x_plan(k) + B u_ff(k)` holds to
//! rounding (checked with [`sightline_lti::FeedforwardPlan::following_error`]). The rollout starts
//! at `x_plan(0)` with its position perturbed in `+- initial_position_perturbation` (velocity
//! exact) and applies `u = u_ff(k) + K(y - r_k)`; the reference has no offset and no noise (the
//! plan is known exactly). The robust designs come from the two-degree-of-freedom program, and
//! every design (nominal ones too) gets the two-degree-of-freedom certificate: `nu` is the
//! plan's distance from the training points assigned to its steps (nearest slope point) plus
//! the transient from the start box.
//!
//! **Known reference.** The designs are those of the waypoint program (the known-reference
//! program itself is not built); each response gets the known-reference certificate, with `nu`
//! from the nominal trajectory of the loop on the known circle, the start box, the reference
//! noise and the per-rollout offset.

use serde::{Deserialize, Serialize};
use sightline_lti::{FeedforwardPlan, Mat, StateSpace, StateSpaceController};
use sightline_robust::reference::{
    assign_nearest, certify_closeness, certify_response_two_dof, known_reference_closeness,
    known_reference_nominal, plan_positions, two_dof_surrogate, ClosenessBound, KnownReference,
    PlanTrajectory, ReferenceCertificate, StartSet,
};
use sightline_robust::synthesis::RobustProblem;
use sightline_sls::FirResponse;

use crate::error::SimError;
use crate::pipeline::Reference;

/// Which certificate the designs are made and checked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CertificateForm {
    /// Proposition 4.3's bound over all waypoint sequences (the paper's form).
    #[default]
    Waypoint,
    /// The known reference: the waypoint designs, certified with `nu` of the known loop.
    Known,
    /// A feedforward plan along the reference plus feedback on `y - r`.
    TwoDof,
}

/// Where the two-degree-of-freedom plan's positions come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlanSource {
    /// The reference loop itself: `c_k = r_k`.
    #[default]
    Reference,
    /// At every step the training point nearest (inf-norm) to the reference point: the plan
    /// passes through the training data, so its distance from the data is zero. Any periodic
    /// position sequence is followed exactly by the double integrator (velocities from the
    /// position differences, inputs from the velocity differences).
    Training,
}

impl PlanSource {
    /// `true` for the default, [`PlanSource::Reference`].
    pub fn is_reference(&self) -> bool {
        *self == PlanSource::Reference
    }
}

/// `synthesis.plan = "training"` needs `synthesis.certificate = "two_dof"` (error naming
/// `synthesis.plan`).
pub fn check_plan(form: CertificateForm, plan: PlanSource) -> Result<(), SimError> {
    if plan == PlanSource::Training && form != CertificateForm::TwoDof {
        return Err(SimError::InvalidConfig {
            field: "synthesis.plan",
            value: "training".into(),
            fix: "\"reference\" (the default) unless synthesis.certificate = \"two_dof\": only \
                  a two-degree-of-freedom controller follows a plan"
                .into(),
        });
    }
    Ok(())
}

/// The rollout settings the two-degree-of-freedom form needs: no reference offset, no reference
/// noise (the plan is known exactly; either would act as an unmodelled measurement bias) and no
/// Gaussian start (the start set is the box `initial_position_perturbation` around the plan's
/// start). Errors name the field.
pub fn check_rollouts(
    form: CertificateForm,
    ro: &crate::config::RolloutSettings,
) -> Result<(), SimError> {
    if form != CertificateForm::TwoDof {
        return Ok(());
    }
    for (field, v) in [
        ("rollouts.reference_offset", ro.reference_offset),
        ("rollouts.reference_noise", ro.reference_noise),
        ("rollouts.initial_state_std", ro.initial_state_std),
    ] {
        if v != 0.0 {
            return Err(SimError::InvalidConfig {
                field,
                value: v.to_string(),
                fix: "0 with synthesis.certificate = \"two_dof\" (the plan follows the \
                      reference exactly from its start; the start set is the box \
                      rollouts.initial_position_perturbation around it)"
                    .into(),
            });
        }
    }
    Ok(())
}

/// Everything the two-degree-of-freedom designs and certificates need.
#[derive(Debug, Clone)]
pub struct TwoDofTask {
    /// The plan's states in the synthesis coordinates (`[p1, s v1, p2, s v2]`), one period.
    pub plan: PlanTrajectory,
    /// The plan's states in plant coordinates, one period.
    pub states: Vec<[f64; 4]>,
    /// `u_ff(k)`, one period.
    pub u_ff: Vec<[f64; 2]>,
    /// The start box (deviation from `x_plan(0)`, synthesis coordinates).
    pub start: StartSet,
    /// The training point assigned to each evaluated step (`T + period` rows).
    pub assignment: Vec<Vec<f64>>,
    /// `q_k - r_k`, one period: the plan's position minus the reference's (zero for
    /// [`PlanSource::Reference`]); the feedback acts on `y - q_k = (y - r_k) - (q_k - r_k)`.
    pub plan_offset: Vec<[f64; 2]>,
}

/// The start box of the loop: positions `+- a`, velocities exact.
fn start_box(a: f64) -> Result<StartSet, SimError> {
    Ok(StartSet::new(vec![0.0; 4], vec![a, 0.0, a, 0.0])?)
}

/// The plan along `reference` (module docs; with [`PlanSource::Training`] through the training
/// points nearest to it) and its assignment to `training` (slope points).
#[allow(clippy::too_many_arguments)]
pub fn two_dof_task(
    reference: &dyn Reference,
    source: PlanSource,
    dt: f64,
    input_gain: f64,
    velocity_scale: f64,
    horizon: usize,
    start_perturbation: f64,
    training: &[Vec<f64>],
) -> Result<TwoDofTask, SimError> {
    let period = reference.period();
    let centre: Vec<[f64; 2]> = match source {
        PlanSource::Reference => (0..period).map(|k| reference.at(k)).collect(),
        PlanSource::Training => {
            let pts: Vec<Vec<f64>> = (0..period).map(|k| reference.at(k).to_vec()).collect();
            assign_nearest(training, &pts)?
                .into_iter()
                .map(|p| [p[0], p[1]])
                .collect()
        }
    };
    let offset: Vec<[f64; 2]> = (0..period)
        .map(|k| {
            let r = reference.at(k);
            [centre[k][0] - r[0], centre[k][1] - r[1]]
        })
        .collect();
    let c = |k: usize| centre[k % period];
    let states: Vec<[f64; 4]> = (0..period)
        .map(|k| {
            let (a, b) = (c(k), c(k + 1));
            [a[0], (b[0] - a[0]) / dt, a[1], (b[1] - a[1]) / dt]
        })
        .collect();
    let u_ff: Vec<[f64; 2]> = (0..period)
        .map(|k| {
            let (x, xn) = (states[k], states[(k + 1) % period]);
            [(xn[1] - x[1]) / input_gain, (xn[3] - x[3]) / input_gain]
        })
        .collect();
    // The plant must follow the plan from its start: checked on the physical plant.
    let mut a = Mat::identity(4, 4);
    let mut b = Mat::zeros(4, 2);
    let mut cm = Mat::zeros(2, 4);
    for i in 0..2 {
        a[(2 * i, 2 * i + 1)] = dt;
        b[(2 * i + 1, i)] = input_gain;
        cm[(i, 2 * i)] = 1.0;
    }
    let plant = StateSpace::new(a, b, cm, None)?;
    let ff = FeedforwardPlan::new(
        u_ff.iter().map(|u| u.to_vec()).collect(),
        states.iter().map(|x| vec![x[0], x[2]]).collect(),
        Some(period),
        2,
        2,
    )?;
    let dev = ff.following_error(plant.a(), plant.b(), plant.c(), &states[0])?;
    let scale = states
        .iter()
        .flat_map(|x| [x[0].abs(), x[2].abs()])
        .fold(1.0, f64::max);
    if dev.is_nan() || dev > 1e-9 * scale {
        return Err(SimError::InvalidConfig {
            field: "synthesis.certificate",
            value: format!("two_dof (plan deviation {dev:.3e})"),
            fix: "the plant cannot follow the plan built from the reference (input gain and dt \
                  do not match the double integrator); use certificate = \"waypoint\""
                .into(),
        });
    }
    let plan = PlanTrajectory {
        states: states
            .iter()
            .map(|x| vec![x[0], velocity_scale * x[1], x[2], velocity_scale * x[3]])
            .collect(),
        periodic: true,
    };
    let sys = plan_plant()?;
    let pos = plan_positions(&sys, horizon, Some(&[0, 2]), &plan)?;
    let assignment = assign_nearest(training, &pos)?;
    Ok(TwoDofTask {
        plan,
        states,
        u_ff,
        start: start_box(start_perturbation)?,
        assignment,
        plan_offset: offset,
    })
}

/// Any plant with 4 states and positions `[0, 2]` (only the shapes matter for the positions).
fn plan_plant() -> Result<StateSpace, SimError> {
    Ok(sightline_lti::double_integrator(
        2,
        1.0,
        sightline_lti::InputScaling::Unit,
    )?)
}

/// The two-degree-of-freedom certificate of an FIR response (exact `nu`).
pub fn two_dof_certificate_fir(
    problem: &RobustProblem,
    response: &FirResponse,
    task: &TwoDofTask,
) -> Result<ReferenceCertificate, SimError> {
    Ok(certify_response_two_dof(
        problem,
        response,
        &task.plan,
        &task.start,
        &task.assignment,
    )?)
}

/// The two-degree-of-freedom certificate of a state-space (IIR) controller: `||P Phi_xe||` and
/// the transient by proven infinite-horizon upper bounds ([`sightline_lti::closed_loop_norms`]),
/// the transient bounded by `||P Phi_xw diag(b)||_L1` (a maximum over steps is at most their sum).
pub fn two_dof_certificate_iir(
    problem: &RobustProblem,
    ctrl: &StateSpaceController,
    task: &TwoDofTask,
) -> Result<Option<ReferenceCertificate>, SimError> {
    let dist = plan_distance(task)?;
    let sur = two_dof_surrogate(problem, dist, &task.start)?;
    let settings = sightline_lti::NormSettings {
        tracking_states: Some(vec![0, 2]),
        ..sightline_lti::NormSettings::default()
    };
    let Ok(n) = sightline_lti::closed_loop_norms(&sur.system, ctrl, &settings) else {
        return Ok(None);
    };
    let cl = ClosenessBound {
        nu: dist + n.phi_xw_h_tracked.upper,
        worst_step: 0,
        nominal: dist,
        start: n.phi_xw_h_tracked.upper,
        noise: 0.0,
        offset: 0.0,
        steps: task.assignment.len(),
    };
    Ok(Some(certify_closeness(
        &problem.model,
        n.phi_xe_tracked.upper,
        cl,
    )?))
}

/// `max_k ||P x_plan(k) - x_{d,k}||`.
pub fn plan_distance(task: &TwoDofTask) -> Result<f64, SimError> {
    let sys = plan_plant()?;
    let pos = plan_positions(&sys, 0, Some(&[0, 2]), &task.plan)?;
    let n = task.plan.states.len();
    Ok((0..task.assignment.len())
        .map(|k| {
            let p = &pos[k % n];
            let x = &task.assignment[k];
            (p[0] - x[0]).abs().max((p[1] - x[1]).abs())
        })
        .fold(0.0, f64::max))
}

/// The known-reference certificate of an FIR response: `nu` of the loop on the known circle
/// (assignment: the training point nearest to each nominal position), start box
/// `+- start_perturbation` in position, reference noise and offset bounds.
#[allow(clippy::too_many_arguments)]
pub fn known_certificate_fir(
    problem: &RobustProblem,
    response: &FirResponse,
    reference: &dyn Reference,
    start_perturbation: f64,
    noise: f64,
    offset: f64,
    training: &[Vec<f64>],
) -> Result<ReferenceCertificate, SimError> {
    let period = reference.period();
    let known = KnownReference {
        points: (0..period).map(|k| reference.at(k).to_vec()).collect(),
        periodic: true,
        noise,
        offset,
    };
    let start = start_box(start_perturbation)?;
    let tracking = problem.task.tracking_states.as_deref();
    let nominal =
        known_reference_nominal(&problem.system, response, tracking, &known, &start.centre)?;
    let assignment = assign_nearest(training, &nominal)?;
    let cl = known_reference_closeness(
        &problem.system,
        response,
        tracking,
        &known,
        &start,
        &assignment,
    )?;
    let x = crate::error_model::tracked_phi_xe_l1(problem, response);
    Ok(certify_closeness(&problem.model, x, cl)?)
}

/// A loop controller plus a periodic feedforward, `u = u_ff(k) + K(y - q_k)`, and the plan's
/// start state (the rollout starts there). The loop feeds the controller `y - r_k`; the
/// controller subtracts `q_k - r_k` ([`Feedforward::plan_offset`]).
#[derive(Debug, Clone)]
pub struct Feedforward {
    /// `u_ff(k)`, one period.
    pub u_ff: std::sync::Arc<Vec<[f64; 2]>>,
    /// `q_k - r_k`, one period (all zero when the plan is the reference).
    pub plan_offset: std::sync::Arc<Vec<[f64; 2]>>,
    /// `x_plan(0)` in plant coordinates.
    pub start: [f64; 4],
    /// Steps since the last reset.
    pub k: usize,
}

impl Feedforward {
    /// The feedforward of `task`.
    pub fn of(task: &TwoDofTask) -> Self {
        Self {
            u_ff: std::sync::Arc::new(task.u_ff.clone()),
            plan_offset: std::sync::Arc::new(task.plan_offset.clone()),
            start: task.states[0],
            k: 0,
        }
    }
}
