//! Synthesis problems as values: response blocks, objectives and norm constraints.
//!
//! Every quantity the programs of the paper use is a norm of a *block* `L Phi R` of the full
//! response `Phi(t) = [Phi_xw Phi_xe; Phi_uw Phi_ue](t)` (`(n+m) x (n+p)`):
//!
//! * the weighted response `diag(Q^1/2, R^1/2) Phi diag(eps_w H, eps_e I)` ([`Block::weighted`]);
//! * `Phi_xe = [I 0] Phi [0; I]` ([`Block::phi_xe`]);
//! * the tracking part `[I 0] Phi_xw H = [S 0] Phi [H; 0]` ([`Block::phi_xw_h`]).
//!
//! An [`Objective`] is the L1 norm or the squared H2 norm of a block, or a nonnegative combination
//! of L1 norms; a [`NormConstraint`] bounds `sum_k c_k ||B_k||_L1 + constant <= bound`.

use crate::error::SlsError;
use serde::{Deserialize, Serialize};
use sightline_lti::system::check_finite;
use sightline_lti::{Mat, StateSpace};

/// The block `L Phi(t) R` of the full system response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Block {
    /// A short name used in reports (`"phi_xe"`, `"weighted"`, ...).
    pub name: String,
    /// Left factor `L`, `rows x (n+m)`.
    #[serde(with = "sightline_lti::matrix::rows")]
    pub left: Mat,
    /// Right factor `R`, `(n+p) x cols`.
    #[serde(with = "sightline_lti::matrix::rows")]
    pub right: Mat,
}

impl Block {
    /// `L Phi R` with explicit factors.
    pub fn new(name: impl Into<String>, left: Mat, right: Mat) -> Self {
        Self {
            name: name.into(),
            left,
            right,
        }
    }

    /// The weighted response `diag(Q^1/2, R^1/2) Phi diag(W_w, W_e)`; typically
    /// `W_w = eps_w H` and `W_e = eps_e I`.
    pub fn weighted(q_sqrt: &Mat, r_sqrt: &Mat, w_right: &Mat, e_right: &Mat) -> Self {
        let left = sightline_lti::matrix::block_diag(&[q_sqrt, r_sqrt]);
        let right = sightline_lti::matrix::block_diag(&[w_right, e_right]);
        Self::new("weighted", left, right)
    }

    /// `Phi_xe` for a plant with `n` states, `m` inputs, `p` outputs.
    pub fn phi_xe(n: usize, m: usize, p: usize) -> Self {
        let mut left = Mat::zeros(n, n + m);
        left.view_mut((0, 0), (n, n)).fill_with_identity();
        let mut right = Mat::zeros(n + p, p);
        right.view_mut((n, 0), (p, p)).fill_with_identity();
        Self::new("phi_xe", left, right)
    }

    /// `S Phi_xw H` where `S` (`s x n`) selects the tracked states (`[I 0]` in the paper).
    pub fn phi_xw_h(selection: &Mat, h: &Mat, m: usize, p: usize) -> Self {
        let n = h.nrows();
        let mut left = Mat::zeros(selection.nrows(), n + m);
        left.view_mut((0, 0), (selection.nrows(), n))
            .copy_from(selection);
        let mut right = Mat::zeros(n + p, h.ncols());
        right.view_mut((0, 0), (n, h.ncols())).copy_from(h);
        Self::new("phi_xw_h", left, right)
    }

    /// Number of rows of the block.
    pub fn rows(&self) -> usize {
        self.left.nrows()
    }
    /// Number of columns of the block.
    pub fn cols(&self) -> usize {
        self.right.ncols()
    }
}

/// What the synthesis minimises.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// `||B||_L1` (induced `l_inf -> l_inf` norm).
    L1(Block),
    /// `||B||_H2^2 = sum_t ||B(t)||_F^2` (the squared H2 norm).
    H2Squared(Block),
    /// `sum_k c_k ||B_k||_L1 + constant` with `c_k >= 0`.
    L1Sum {
        /// The weighted terms.
        terms: Vec<(f64, Block)>,
        /// An additive constant (reported in the objective value).
        constant: f64,
    },
}

impl Objective {
    /// Kind of objective, for reports.
    pub fn kind(&self) -> ObjectiveKind {
        match self {
            Objective::L1(_) => ObjectiveKind::L1,
            Objective::H2Squared(_) => ObjectiveKind::H2,
            Objective::L1Sum { .. } => ObjectiveKind::L1Sum,
        }
    }

    /// All blocks the objective uses.
    pub fn blocks(&self) -> Vec<&Block> {
        match self {
            Objective::L1(b) | Objective::H2Squared(b) => vec![b],
            Objective::L1Sum { terms, .. } => terms.iter().map(|(_, b)| b).collect(),
        }
    }
}

/// The kind of an [`Objective`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectiveKind {
    /// L1 norm.
    L1,
    /// Squared H2 norm.
    H2,
    /// Combination of L1 norms.
    L1Sum,
}

/// `sum_k c_k ||B_k||_L1 + constant <= bound`, with `c_k >= 0`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NormConstraint {
    /// A short name used in reports and diagnoses.
    pub name: String,
    /// The weighted L1 terms.
    pub terms: Vec<(f64, Block)>,
    /// The constant added to the left-hand side.
    pub constant: f64,
    /// The right-hand side.
    pub bound: f64,
}

impl NormConstraint {
    /// `||B||_L1 <= bound`.
    pub fn l1_bound(name: impl Into<String>, block: Block, bound: f64) -> Self {
        Self {
            name: name.into(),
            terms: vec![(1.0, block)],
            constant: 0.0,
            bound,
        }
    }

    /// The left-hand side evaluated on given norms (in the order of `terms`).
    pub fn lhs(&self, norms: &[f64]) -> f64 {
        self.terms
            .iter()
            .zip(norms)
            .map(|((c, _), v)| c * v)
            .sum::<f64>()
            + self.constant
    }
}

/// Largest accepted FIR horizon.
pub const MAX_HORIZON: usize = 100_000;

/// Largest accepted number of response variables `T (n+m)(n+p)` of a program.
pub const MAX_RESPONSE_VARIABLES: f64 = 2e6;

/// A complete FIR synthesis problem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SynthesisProblem {
    /// The plant; only `(A, B, C)` enter achievability, `H` enters through the blocks.
    pub system: StateSpace,
    /// FIR horizon `T >= 1` (taps at delays `1..=T`).
    pub horizon: usize,
    /// `true`: the controller may use `y_k` in `u_k` (free `Phi_ue(0)`).
    pub feedthrough: bool,
    /// What to minimise.
    pub objective: Objective,
    /// Norm constraints.
    pub constraints: Vec<NormConstraint>,
}

impl SynthesisProblem {
    /// Build and validate a problem: block shapes, finite data, nonnegative weights, `T >= 1`.
    pub fn new(
        system: StateSpace,
        horizon: usize,
        feedthrough: bool,
        objective: Objective,
        constraints: Vec<NormConstraint>,
    ) -> Result<Self, SlsError> {
        let p = Self {
            system,
            horizon,
            feedthrough,
            objective,
            constraints,
        };
        p.validate()?;
        Ok(p)
    }

    /// Check the invariants [`SynthesisProblem::new`] establishes.
    pub fn validate(&self) -> Result<(), SlsError> {
        if self.horizon == 0 {
            return Err(SlsError::InvalidParameter {
                what: "horizon".into(),
                value: 0.0,
                expected: "an integer >= 1 (the paper uses T = 200)".into(),
            });
        }
        let (n, m, p) = (self.system.n(), self.system.m(), self.system.p());
        // Refuse programs too large to build rather than running out of memory: the response
        // alone has (n + m)(n + p) variables per tap.
        let per_tap = (n + m) * (n + p);
        let variables = (self.horizon as f64) * per_tap as f64;
        if self.horizon > MAX_HORIZON || variables > MAX_RESPONSE_VARIABLES {
            let limit = (MAX_RESPONSE_VARIABLES / per_tap as f64)
                .min(MAX_HORIZON as f64)
                .floor();
            return Err(SlsError::InvalidParameter {
                what: "horizon".into(),
                value: self.horizon as f64,
                expected: format!("at most {limit} for this plant ((n+m)(n+p) = {per_tap} response variables per tap; the limit keeps the program below {MAX_RESPONSE_VARIABLES:e} response variables)"),
            });
        }
        let check_block = |b: &Block| -> Result<(), SlsError> {
            if b.left.ncols() != n + m || b.left.nrows() == 0 {
                return Err(SlsError::DimensionMismatch {
                    what: format!("left factor of block '{}'", b.name),
                    expected: format!("rows x {} (n + m), rows >= 1", n + m),
                    got_rows: b.left.nrows(),
                    got_cols: b.left.ncols(),
                });
            }
            if b.right.nrows() != n + p || b.right.ncols() == 0 {
                return Err(SlsError::DimensionMismatch {
                    what: format!("right factor of block '{}'", b.name),
                    expected: format!("{} (n + p) x cols, cols >= 1", n + p),
                    got_rows: b.right.nrows(),
                    got_cols: b.right.ncols(),
                });
            }
            check_finite(&format!("left factor of block '{}'", b.name), &b.left)?;
            check_finite(&format!("right factor of block '{}'", b.name), &b.right)?;
            Ok(())
        };
        let check_weight = |what: String, c: f64| -> Result<(), SlsError> {
            if !(c.is_finite() && c >= 0.0) {
                return Err(SlsError::InvalidParameter {
                    what,
                    value: c,
                    expected: "a finite number >= 0".into(),
                });
            }
            Ok(())
        };
        for b in self.objective.blocks() {
            check_block(b)?;
        }
        if let Objective::L1Sum { terms, constant } = &self.objective {
            for (c, b) in terms {
                check_weight(format!("objective weight of '{}'", b.name), *c)?;
            }
            if !constant.is_finite() {
                return Err(SlsError::InvalidParameter {
                    what: "objective constant".into(),
                    value: *constant,
                    expected: "a finite number".into(),
                });
            }
        }
        for con in &self.constraints {
            for (c, b) in &con.terms {
                check_block(b)?;
                check_weight(
                    format!("weight of '{}' in constraint '{}'", b.name, con.name),
                    *c,
                )?;
            }
            for (what, v) in [("constant", con.constant), ("bound", con.bound)] {
                if !v.is_finite() {
                    return Err(SlsError::InvalidParameter {
                        what: format!("{what} of constraint '{}'", con.name),
                        value: v,
                        expected: "a finite number".into(),
                    });
                }
            }
        }
        Ok(())
    }
}

/// Symmetric square root of a symmetric positive semidefinite matrix, checking the property.
///
/// `what` names the matrix in errors; `definite` demands a strictly positive spectrum.
pub fn psd_sqrt(what: &str, m: &Mat, definite: bool) -> Result<Mat, SlsError> {
    let n = m.nrows();
    if m.ncols() != n || n == 0 {
        return Err(SlsError::DimensionMismatch {
            what: what.into(),
            expected: "square and non-empty".into(),
            got_rows: m.nrows(),
            got_cols: m.ncols(),
        });
    }
    check_finite(what, m)?;
    let scale = sightline_lti::matrix::max_abs(m).max(1.0);
    let asym = sightline_lti::matrix::max_abs(&(m - m.transpose()));
    let kind = if definite { "definite" } else { "semidefinite" };
    if asym > 1e-10 * scale {
        return Err(sightline_lti::LtiError::NotPositive {
            what: what.into(),
            kind: kind.into(),
            detail: format!("not symmetric (largest |M - M^T| entry is {asym:.3e})"),
        }
        .into());
    }
    let sym = (m + m.transpose()) * 0.5;
    let eig = sym.symmetric_eigen();
    let min_eig = eig
        .eigenvalues
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    let tol = 1e-12 * scale * n as f64;
    if (definite && min_eig <= tol) || (!definite && min_eig < -tol) {
        return Err(sightline_lti::LtiError::NotPositive {
            what: what.into(),
            kind: kind.into(),
            detail: format!("smallest eigenvalue is {min_eig:.3e}"),
        }
        .into());
    }
    let d = Mat::from_diagonal(&eig.eigenvalues.map(|v| v.max(0.0).sqrt()));
    Ok(&eig.eigenvectors * d * eig.eigenvectors.transpose())
}
