//! Data-dependent perception-error model of *Robust Guarantees for Perception-Based Control*
//! (Dean, Matni, Recht, Ye), Sections 3 and 4.
//!
//! Plant `x_{k+1} = A x_k + B u_k + H w_k`, observation `z_k = q(x_k)`, perception output
//! `y_k = p(z_k) = C x_k + e_k` with the *perception error* `e(x) = p(q(x)) - C x`. All
//! vector norms are one [`Norm`] (the paper's `l_inf` by default), signal norms are `sup_k`, and
//! operator norms are the induced `L1` norm of `docs/CONVENTIONS.md`.
//!
//! The pipeline this crate covers:
//!
//! 1. **Data** ([`dataset`]): training pairs `S_0 = {(x_d, e_d)}`, the training error
//!    `R0 = max_d ||e_d||`, and nearest-point / radius queries in state space ([`index`],
//!    a k-d tree).
//! 2. **Slope** ([`slope`], Proposition 3.2): `S_hat_{x_d} = max_{x_i in B_r(x_d)}
//!    ||e(x_i) - e(x_d)|| / ||x_i - x_d||`, `S_hat = max_d S_hat_{x_d}`, with an `eps`-grid or seeded
//!    uniform samples, and the margin `S <= S_hat (1 + eps/tau) + L eps/tau`.
//! 3. **Safe set** ([`safe_set`], Lemma 3.1, the safe set): if `e` is `S`-slope bounded on `B_r(x_d)`
//!    around every training point,
//!    `X_gamma = ∪_d { x in B_r(x_d) : ||e_d|| + S ||x - x_d|| <= gamma }` has
//!    `||e(x)|| <= gamma` on it.
//! 4. **Certificate** ([`certificate`], Lemma 4.2, Theorem 4.1, Proposition 4.3): with
//!    `x = Phi_xw H w + Phi_xe e` and nominal closeness `||xhat - x_d||`
//!    (`<= Delta_ref ||[I 0] Phi_xw H|| + r_ref` for waypoint tracking), the robustness condition
//!    eq. (9) `||Phi_xe|| <= (1 - ||xhat - x_d||/r) / (S + R0/r)` keeps the closed loop within
//!    distance `(||xhat - x_d|| + R0 ||Phi_xe||)/(1 - S ||Phi_xe||) <= r` of the training
//!    trajectory and bounds the errors by `gamma = (S ||xhat - x_d|| + R0)/(1 - S ||Phi_xe||)`
//!    (eq. 10 as derived; the paper prints it without the factor `S`, see [`certificate`]).
//!
//! 5. **Robust synthesis** ([`synthesis`], Section 4.3): the waypoint program with its search
//!    over `gamma`, and the nominal comparison controllers.
//!    [`fit`] fits the model from plain data (the radius rule, slopes from measured samples, the
//!    waypoint task); [`limits`] says how far an infeasible program is from feasibility (the
//!    largest slope and reference distance it admits).
//!    [`mod@reference`]: the known-reference and two-degree-of-freedom certificates (`nu(Phi)` in
//!    place of the waypoint bound), the two-degree-of-freedom program, and the double
//!    integrator's structural bounds `||[I 0] Phi_xw H|| >= 6`, `||C Phi_xe|| >= 1 + 6/(T-3)`.
//! 6. **Audit** ([`mod@audit`]): an adversarial search for disturbance and error sequences inside
//!    the theorem's assumptions that tries to break a certificate.
//! 7. **Necessity** ([`necessity`], Section 4.4): the double-integrator example where the
//!    robustness condition is also necessary.
//!
//! Randomness is explicit (`seed` fields) and parallel work (rayon) gives bit-identical results
//! for any thread count.
#![warn(missing_docs)]

pub mod audit;
pub mod certificate;
pub mod dataset;
pub mod error;
pub mod fit;
pub mod index;
pub mod limits;
pub mod necessity;
pub mod norm;
pub mod reference;
pub mod safe_set;
pub mod slope;
pub mod synthesis;

pub use audit::{audit, audit_taps, AuditReport, AuditSettings, MethodResult};
pub use certificate::{
    certify, certify_norms, certify_response, tracked_norms, tracking_selection, Certificate,
    CertificateInputs, CertificateSpec, ClosenessSpec, NominalCloseness, RobustNorms, Verdict,
};
pub use dataset::ErrorDataset;
pub use error::RobustError;
pub use index::{Neighbour, PointIndex};
pub use norm::Norm;
pub use reference::{
    assign_nearest, audit_plan_certificate, certify_closeness, certify_response_two_dof,
    known_reference_closeness, known_reference_nominal, plan_closeness, plan_positions,
    position_error_gain_lower_bound, two_dof_surrogate, two_dof_synthesis, ClosenessBound,
    KnownReference, PlanAuditReport, PlanTrajectory, ReferenceCertificate, StartSet,
    TwoDofSynthesis, WAYPOINT_LAG_LOWER_BOUND,
};
pub use safe_set::{bin_profile, ProfileBin, ProfilePoint, SafeSet};
pub use slope::{
    estimate_slope, estimate_slope_from_samples, grid_points_per_ball, lattice_points_in_ball,
    margin_corrected_slope, ErrorOracle, GenerativeModel, LocalSamples, PerceptionError,
    PerceptionMap, SamplingScheme, SchemeRecord, SlopeEstimate,
};
