//! Two-degree-of-freedom controllers: a feedforward plan plus output feedback on its deviation.
//!
//! A plan is a sequence of plant inputs `u_ff(k)` and the outputs `q(k) = C x_plan(k)` of the
//! plant trajectory they produce from the plan's start state:
//!
//! ```text
//! x_plan(0) = x_start,   x_plan(k+1) = A x_plan(k) + B u_ff(k),   q(k) = C x_plan(k).
//! ```
//!
//! The controller applies `u(k) = u_ff(k) + K(y - q)(k)`: the feedback `K` sees only the deviation
//! of the measurement from the plan, so with `dx = x - x_plan` the loop is
//! `dx+ = A dx + B K(C dx + e) + H w`: the reference no longer drives the feedback loop, and only
//! the start offset, the process noise and the perception error do.
//!
//! Index convention: step `k = 0, 1, ...` counts calls to [`Controller::step`] since the last
//! [`Controller::reset`]. A periodic plan (`period = Some(P)`) is indexed at `k mod P`; it must
//! then hold exactly `P` entries. Past the end of a non-periodic plan the last entry is held
//! (`u_ff` and `q` constant), which is exact only for a plan that ends at rest; build finite
//! plans that way, or make them periodic.

use serde::{Deserialize, Serialize};

use crate::controller::Controller;
use crate::error::LtiError;
use crate::matrix::Mat;
use crate::system::check_matrix;

/// The feedforward half of a two-degree-of-freedom controller (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeedforwardPlan {
    /// `u_ff(k)`, one row of length `m` per step.
    pub u: Vec<Vec<f64>>,
    /// `q(k) = C x_plan(k)`, one row of length `p` per step (same length as `u`).
    pub y: Vec<Vec<f64>>,
    /// `Some(P)`: the plan repeats with period `P = u.len()`; `None`: the last entry is held.
    pub period: Option<usize>,
}

fn finite_rows(what: &str, rows: &[Vec<f64>], width: usize) -> Result<(), LtiError> {
    for (k, row) in rows.iter().enumerate() {
        if row.len() != width {
            return Err(LtiError::DimensionMismatch {
                what: format!("{what} step {k}"),
                expected: format!("1x{width}"),
                got_rows: 1,
                got_cols: row.len(),
            });
        }
        if let Some((j, v)) = row.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(LtiError::NonFinite {
                what: what.to_string(),
                row: k,
                col: j,
                value: *v,
            });
        }
    }
    Ok(())
}

impl FeedforwardPlan {
    /// Validate shapes (`m` inputs, `p` outputs), finiteness and the period.
    ///
    /// # Errors
    /// [`LtiError::DimensionMismatch`] for a row of the wrong length or `u`, `y` of different
    /// lengths; [`LtiError::NonFinite`] for a NaN or infinite entry; [`LtiError::InvalidParameter`]
    /// for an empty plan or a period that is not the plan's length.
    pub fn new(
        u: Vec<Vec<f64>>,
        y: Vec<Vec<f64>>,
        period: Option<usize>,
        m: usize,
        p: usize,
    ) -> Result<Self, LtiError> {
        if u.is_empty() {
            return Err(LtiError::InvalidParameter {
                what: "feedforward plan length".into(),
                value: 0.0,
                expected: "at least one step".into(),
            });
        }
        if u.len() != y.len() {
            return Err(LtiError::DimensionMismatch {
                what: "feedforward plan outputs q".into(),
                expected: format!("{} steps (as many as the inputs u_ff)", u.len()),
                got_rows: y.len(),
                got_cols: p,
            });
        }
        finite_rows("feedforward plan inputs u_ff", &u, m)?;
        finite_rows("feedforward plan outputs q", &y, p)?;
        if let Some(period) = period {
            if period != u.len() {
                return Err(LtiError::InvalidParameter {
                    what: "feedforward plan period".into(),
                    value: period as f64,
                    expected: format!("the plan's length {} (one period is stored)", u.len()),
                });
            }
        }
        Ok(Self { u, y, period })
    }

    /// Number of stored steps.
    pub fn len(&self) -> usize {
        self.u.len()
    }

    /// Always `false` for a validated plan.
    pub fn is_empty(&self) -> bool {
        self.u.is_empty()
    }

    /// The stored index used at step `k` (wrapped for a periodic plan, held at the end otherwise).
    pub fn index(&self, k: usize) -> usize {
        match self.period {
            Some(p) => k % p,
            None => k.min(self.u.len() - 1),
        }
    }

    /// Largest deviation `max_k ||q(k) - C x_plan(k)||_inf` of the stored outputs from the outputs
    /// the plant `(A, B, C)` really produces from `x_start` under `u_ff`, over the stored steps
    /// (and, for a periodic plan, one more period, so that the wrap-around is checked too).
    ///
    /// A plan the plant can follow has a deviation at floating-point level; a caller refuses a
    /// plan whose deviation exceeds its tolerance.
    ///
    /// # Errors
    /// [`LtiError::DimensionMismatch`] when `A`, `B`, `C` or `x_start` do not fit the plan.
    pub fn following_error(
        &self,
        a: &Mat,
        b: &Mat,
        c: &Mat,
        x_start: &[f64],
    ) -> Result<f64, LtiError> {
        let n = a.nrows();
        check_matrix("A", a, n, n, "n x n")?;
        let m = self.u[0].len();
        let p = self.y[0].len();
        check_matrix("B", b, n, m, "n x m (m = plan input width)")?;
        check_matrix("C", c, p, n, "p x n (p = plan output width)")?;
        if x_start.len() != n {
            return Err(LtiError::DimensionMismatch {
                what: "plan start state".into(),
                expected: format!("1x{n}"),
                got_rows: 1,
                got_cols: x_start.len(),
            });
        }
        let steps = match self.period {
            Some(p) => 2 * p,
            None => self.len(),
        };
        let mut x = nalgebra::DVector::from_column_slice(x_start);
        let mut worst = 0.0f64;
        for k in 0..steps {
            let i = self.index(k);
            let yk = c * &x;
            for (j, q) in self.y[i].iter().enumerate() {
                worst = worst.max((yk[j] - q).abs());
            }
            let u = nalgebra::DVector::from_column_slice(&self.u[i]);
            x = a * &x + b * &u;
        }
        Ok(worst)
    }
}

/// `u(k) = u_ff(k) + K(y - q)(k)`: a feedback controller `K` acting on the deviation from a plan.
#[derive(Debug, Clone)]
pub struct TwoDofController<K: Controller> {
    /// The feedforward plan.
    pub plan: FeedforwardPlan,
    /// The feedback acting on `y - q`.
    pub feedback: K,
    k: usize,
    dy: Vec<f64>,
}

impl<K: Controller> TwoDofController<K> {
    /// Pair a plan with a feedback controller.
    ///
    /// # Errors
    /// [`LtiError::DimensionMismatch`] when the plan's widths differ from the feedback's
    /// input and output dimensions.
    pub fn new(plan: FeedforwardPlan, feedback: K) -> Result<Self, LtiError> {
        let (m, p) = (feedback.input_dim(), feedback.output_dim());
        if plan.u[0].len() != m || plan.y[0].len() != p {
            return Err(LtiError::DimensionMismatch {
                what: "feedforward plan (u_ff width x q width)".into(),
                expected: format!("{m} x {p} (the feedback's input and output dimensions)"),
                got_rows: plan.u[0].len(),
                got_cols: plan.y[0].len(),
            });
        }
        Ok(Self {
            plan,
            feedback,
            k: 0,
            dy: vec![0.0; p],
        })
    }

    /// The step index the next call to [`Controller::step`] uses.
    pub fn step_index(&self) -> usize {
        self.k
    }
}

impl<K: Controller> Controller for TwoDofController<K> {
    fn input_dim(&self) -> usize {
        self.feedback.input_dim()
    }
    fn output_dim(&self) -> usize {
        self.feedback.output_dim()
    }
    fn reset(&mut self) {
        self.feedback.reset();
        self.k = 0;
    }
    fn step(&mut self, y: &[f64], u: &mut [f64]) {
        let i = self.plan.index(self.k);
        for ((d, yj), qj) in self.dy.iter_mut().zip(y).zip(&self.plan.y[i]) {
            *d = yj - qj;
        }
        self.feedback.step(&self.dy, u);
        for (ui, ff) in u.iter_mut().zip(&self.plan.u[i]) {
            *ui += ff;
        }
        self.k += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::StateSpaceController;

    fn static_gain(g: f64) -> StateSpaceController {
        StateSpaceController::new(
            Mat::zeros(0, 0),
            Mat::zeros(0, 1),
            Mat::zeros(1, 0),
            Mat::from_element(1, 1, g),
        )
        .unwrap()
    }

    #[test]
    fn applies_plan_plus_feedback_on_the_deviation() {
        let plan = FeedforwardPlan::new(
            vec![vec![1.0], vec![2.0]],
            vec![vec![10.0], vec![20.0]],
            Some(2),
            1,
            1,
        )
        .unwrap();
        let mut c = TwoDofController::new(plan, static_gain(-0.5)).unwrap();
        let mut u = [0.0];
        // k = 0: 1 - 0.5 (11 - 10) = 0.5
        c.step(&[11.0], &mut u);
        assert_eq!(u[0], 0.5);
        // k = 1: 2 - 0.5 (18 - 20) = 3
        c.step(&[18.0], &mut u);
        assert_eq!(u[0], 3.0);
        // k = 2 wraps to entry 0: 1 - 0.5 (10 - 10) = 1
        c.step(&[10.0], &mut u);
        assert_eq!(u[0], 1.0);
        c.reset();
        assert_eq!(c.step_index(), 0);
    }

    #[test]
    fn non_periodic_plan_holds_its_last_entry() {
        let plan = FeedforwardPlan::new(
            vec![vec![1.0], vec![2.0]],
            vec![vec![0.0], vec![5.0]],
            None,
            1,
            1,
        )
        .unwrap();
        assert_eq!(plan.index(0), 0);
        assert_eq!(plan.index(1), 1);
        assert_eq!(plan.index(7), 1);
    }

    #[test]
    fn following_error_of_a_double_integrator_plan() {
        // x+ = [[1, 1], [0, 1]] x + [0; 1] u, y = position; from rest, u = (1, -1, 0):
        // positions 0, 0, 1, 1 (closed form), velocities 0, 1, 0, 0.
        let a = Mat::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]);
        let b = Mat::from_row_slice(2, 1, &[0.0, 1.0]);
        let c = Mat::from_row_slice(1, 2, &[1.0, 0.0]);
        let u = vec![vec![1.0], vec![-1.0], vec![0.0], vec![0.0]];
        let good = FeedforwardPlan::new(
            u.clone(),
            vec![vec![0.0], vec![0.0], vec![1.0], vec![1.0]],
            None,
            1,
            1,
        )
        .unwrap();
        assert!(good.following_error(&a, &b, &c, &[0.0, 0.0]).unwrap() < 1e-15);
        let bad = FeedforwardPlan::new(
            u,
            vec![vec![0.0], vec![0.5], vec![1.0], vec![1.0]],
            None,
            1,
            1,
        )
        .unwrap();
        assert_eq!(bad.following_error(&a, &b, &c, &[0.0, 0.0]).unwrap(), 0.5);
        // The same plan from a different start state is not followed.
        assert_eq!(
            good.following_error(&a, &b, &c, &[0.25, 0.0]).unwrap(),
            0.25
        );
    }

    #[test]
    fn bad_plans_are_refused_with_the_offending_value() {
        let e = FeedforwardPlan::new(vec![vec![f64::NAN]], vec![vec![0.0]], None, 1, 1);
        assert!(matches!(e, Err(LtiError::NonFinite { row: 0, col: 0, .. })));
        let e = FeedforwardPlan::new(vec![vec![0.0]; 3], vec![vec![0.0]; 3], Some(2), 1, 1);
        assert!(matches!(e, Err(LtiError::InvalidParameter { .. })));
        let e = FeedforwardPlan::new(vec![vec![0.0, 1.0]], vec![vec![0.0]], None, 1, 1);
        assert!(matches!(e, Err(LtiError::DimensionMismatch { .. })));
        let e = FeedforwardPlan::new(vec![], vec![], None, 1, 1);
        assert!(matches!(e, Err(LtiError::InvalidParameter { .. })));
    }
}
