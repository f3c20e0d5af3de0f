//! FIR system level synthesis (SLS) for output feedback, on the Clarabel conic solver.
//!
//! Given a plant `x+ = A x + B u + H w`, `y = C x + e`, a causal linear controller `u = K y`
//! produces the closed loop `[x; u] = [Phi_xw Phi_xe; Phi_uw Phi_ue] [H w; e]`. SLS optimises over
//! the responses `Phi` directly: they are exactly the achievable ones (affine constraints, see
//! [`response`]), and norms of the responses are convex, so robust synthesis problems such as the
//! paper's (Section 4) are convex programs.
//!
//! * [`response`] — [`FirResponse`], the index convention (tap `t` is the coefficient of `z^-t`,
//!   taps `1..=T`, plus `Phi_ue(0) = D` with feedthrough) and achievability residuals;
//! * [`norms`] — `l1` (induced `l_inf -> l_inf`), `peak_tap_inf`, `h2`;
//! * [`problem`] — blocks, objectives and constraints as values;
//! * [`synthesis`] — [`synthesize`] and [`minimize_ratio`], with post-solve verification;
//! * [`realize`] — controllers from responses: the FIR interconnection run step by step, and an
//!   explicit state-space realisation; [`fast_fir`] — the same FIR step, fast (scalar channels,
//!   contiguous histories), used by the simulations;
//! * [`farkas`] — the independent check of an infeasibility verdict.
//!
//! ```
//! use sightline_lti::Mat;
//! use sightline_sls::{problem::{Block, Objective, SynthesisProblem}, synthesize, SolverSettings};
//! // Scalar plant x+ = 1.2 x + u + w, y = x + e; minimise the L1 norm of the whole response.
//! let sys = sightline_lti::StateSpace::new(
//!     Mat::from_element(1, 1, 1.2), Mat::from_element(1, 1, 1.0), Mat::from_element(1, 1, 1.0), None,
//! ).unwrap();
//! let w = Block::weighted(&Mat::identity(1, 1), &Mat::identity(1, 1), &Mat::identity(1, 1), &Mat::identity(1, 1));
//! let problem = SynthesisProblem::new(sys, 10, false, Objective::L1(w), vec![]).unwrap();
//! let result = synthesize(&problem, &SolverSettings::default()).unwrap();
//! assert!(result.status.is_optimal());
//! assert!(result.residuals.unwrap().max() < 1e-6);
//! ```
#![warn(missing_docs)]

pub mod error;
pub mod farkas;
pub mod fast_fir;
pub mod norms;
pub mod problem;
mod program;
pub mod realize;
pub mod response;
mod structure;
pub mod synthesis;

pub use error::{SlsError, SynthesisStatus, VerificationFailure};
pub use fast_fir::{ChannelStructure, FastFirController};
pub use response::{AchievabilityResiduals, FirResponse};
pub use synthesis::{
    minimize_ratio, synthesize, verify_response, SolverSettings, Synthesis, Verification,
};
