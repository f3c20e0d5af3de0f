//! Validation of a controller file (`synth --save`) before any command uses it.
//!
//! A controller file is data from outside: it may be truncated, edited or corrupted. Every
//! command that reads one calls [`validate`] (through `synth::load_controller`), which checks
//!
//! 1. the stored plant (shapes and finiteness, as `StateSpace::new` checks a config's);
//! 2. the response: `T >= 1`, `len == T + 1` for each of the four lists, the shape of every tap
//!    against the plant (`phi_xw` `n x n`, `phi_xe` `n x p`, `phi_uw` `m x n`, `phi_ue` `m x p`),
//!    finite entries;
//! 3. achievability against the stored plant, with the same test as after a solve: the largest
//!    residual at most `verify_tolerance * max(1, max |Phi|)` (default `verify_tolerance`);
//! 4. the stored state-space realisation: its shapes (order `(n + p) T`), finite in-range
//!    entries, `D_K = phi_ue[0]`, and its closed loop with the stored plant reproduces the
//!    response: the impulse responses from a state disturbance and from a perception error,
//!    simulated for `t = 0..=T`, equal the taps `Phi(t)` to `verify_tolerance * scale`.
//!
//! Failures are [`CliError::Invalid`] naming the field (exit code 2): a file that fails any check
//! is never certified or audited.

use crate::synth::ControllerFile;
use crate::CliError;
use sightline_lti::{Mat, StateSpace};
use sightline_sls::realize::SparseMatrix;
use sightline_sls::SolverSettings;

fn invalid(field: impl Into<String>, message: impl Into<String>) -> CliError {
    CliError::invalid(field, message)
}

/// `max` that keeps a NaN (`f64::max` drops it).
fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

fn max_abs_all(taps: &[Mat]) -> f64 {
    taps.iter()
        .flat_map(|f| f.iter())
        .fold(0.0f64, |a, &v| a.max(v.abs()))
}

/// Check a controller file completely (see the module docs).
pub fn validate(file: &ControllerFile) -> Result<(), CliError> {
    let sys0 = &file.system;
    let sys = StateSpace::new(
        sys0.a().clone(),
        sys0.b().clone(),
        sys0.c().clone(),
        Some(sys0.h().clone()),
    )
    .map_err(|e| invalid("system", format!("the stored plant is invalid: {e}")))?;
    let (n, m, p) = (sys.n(), sys.m(), sys.p());
    let r = &file.response;
    let t_max = r.horizon;
    if t_max == 0 {
        return Err(invalid(
            "response.horizon",
            "is 0; a controller file has T >= 1",
        ));
    }
    for (key, taps, rows, cols) in [
        ("phi_xw", &r.phi_xw, n, n),
        ("phi_xe", &r.phi_xe, n, p),
        ("phi_uw", &r.phi_uw, m, n),
        ("phi_ue", &r.phi_ue, m, p),
    ] {
        if taps.len() != t_max + 1 {
            return Err(invalid(
                format!("response.{key}"),
                format!(
                    "has {} taps, but horizon T = {t_max} needs T + 1 = {} (delays 0..=T); the file is truncated or edited",
                    taps.len(),
                    t_max + 1
                ),
            ));
        }
        for (t, f) in taps.iter().enumerate() {
            if f.nrows() != rows || f.ncols() != cols {
                return Err(invalid(
                    format!("response.{key}[{t}]"),
                    format!(
                        "is {} x {}, but the stored plant (n = {n}, m = {m}, p = {p}) needs {rows} x {cols}",
                        f.nrows(),
                        f.ncols()
                    ),
                ));
            }
            if let Some(v) = f.iter().find(|v| !v.is_finite()) {
                return Err(invalid(
                    format!("response.{key}[{t}]"),
                    format!("has the entry {v}; every entry must be finite"),
                ));
            }
        }
    }
    // Achievability, exactly as the post-solve verification tests it.
    let tol = SolverSettings::default().verify_tolerance;
    let scale = 1f64
        .max(max_abs_all(&r.phi_xw))
        .max(max_abs_all(&r.phi_xe))
        .max(max_abs_all(&r.phi_uw))
        .max(max_abs_all(&r.phi_ue));
    let res = r.achievability_residuals(&sys);
    for (name, v) in [
        ("Phi_xw(t+1) = A Phi_xw(t) + B Phi_uw(t)", res.row_xw),
        ("Phi_xe(t+1) = A Phi_xe(t) + B Phi_ue(t)", res.row_xe),
        ("Phi_xw(t+1) = Phi_xw(t) A + Phi_xe(t) C", res.col_xw),
        ("Phi_uw(t+1) = Phi_uw(t) A + Phi_ue(t) C", res.col_uw),
        ("zero lag-0 taps", res.structural),
    ] {
        if v.is_nan() || v > tol * scale {
            return Err(invalid(
                "response",
                format!(
                    "is not achievable for the stored plant: the equations {name} are violated by {v:.3e} \
                     (accepted: {:.1e}); the response was edited or belongs to another plant",
                    tol * scale
                ),
            ));
        }
    }
    check_realisation(file, &sys, tol, scale)
}

fn check_sparse(field: &str, s: &SparseMatrix, rows: usize, cols: usize) -> Result<(), CliError> {
    if s.rows != rows || s.cols != cols {
        return Err(invalid(
            format!("state_space.{field}"),
            format!(
                "is {} x {}, but the response (order (n + p) T) needs {rows} x {cols}",
                s.rows, s.cols
            ),
        ));
    }
    if let Some(&(i, j, v)) = s
        .entries
        .iter()
        .find(|&&(i, j, v)| i >= rows || j >= cols || !v.is_finite())
    {
        return Err(invalid(
            format!("state_space.{field}"),
            format!("has the entry [{i}, {j}, {v}]: out of range or not finite"),
        ));
    }
    Ok(())
}

/// `y += M x` for a sparse `M`.
fn spmv_add(s: &SparseMatrix, x: &[f64], y: &mut [f64]) {
    for &(i, j, v) in &s.entries {
        y[i] += v * x[j];
    }
}

fn check_realisation(
    file: &ControllerFile,
    sys: &StateSpace,
    tol: f64,
    scale: f64,
) -> Result<(), CliError> {
    let (n, m, p) = (sys.n(), sys.m(), sys.p());
    let r = &file.response;
    let t_max = r.horizon;
    let ss = &file.state_space;
    let order = ss.ak.rows;
    check_sparse("ak", &ss.ak, order, order)?;
    check_sparse("bk", &ss.bk, order, p)?;
    check_sparse("ck", &ss.ck, m, order)?;
    check_sparse("dk", &ss.dk, m, p)?;
    let dk = ss.dk.to_dense();
    if let Some(v) = (&dk - &r.phi_ue[0]).iter().find(|v| v.abs() > tol * scale) {
        return Err(invalid(
            "state_space.dk",
            format!("differs from phi_ue[0] (by {v:.3e}): D_K must be the feedthrough"),
        ));
    }
    let (a, b, c) = (sys.a(), sys.b(), sys.c());
    // Impulses: a state disturbance delta_x = unit vector i (columns of Phi_xw, Phi_uw), or a
    // perception error e = unit vector j (columns of Phi_xe, Phi_ue), at k = 0.
    for col in 0..n + p {
        let mut x = vec![0.0; n];
        let mut xi = vec![0.0; order];
        for k in 0..=t_max {
            let mut y: Vec<f64> = (0..p)
                .map(|i| (0..n).map(|j| c[(i, j)] * x[j]).sum())
                .collect();
            if col >= n && k == 0 {
                y[col - n] += 1.0;
            }
            let mut u = vec![0.0; m];
            spmv_add(&ss.ck, &xi, &mut u);
            spmv_add(&ss.dk, &y, &mut u);
            let (px, pu, key_x, key_u, j) = if col < n {
                (&r.phi_xw[k], &r.phi_uw[k], "phi_xw", "phi_uw", col)
            } else {
                (&r.phi_xe[k], &r.phi_ue[k], "phi_xe", "phi_ue", col - n)
            };
            let dx = (0..n).map(|i| (x[i] - px[(i, j)]).abs()).fold(0.0, nan_max);
            let du = (0..m).map(|i| (u[i] - pu[(i, j)]).abs()).fold(0.0, nan_max);
            if dx.is_nan() || du.is_nan() || dx.max(du) > tol * scale {
                return Err(invalid(
                    "state_space",
                    format!(
                        "the closed loop of the stored realisation and plant does not reproduce the response: \
                         at delay {k}, column {j} of {key_x} / {key_u} differs by {:.3e} (accepted: {:.1e}); \
                         the realisation was edited or belongs to another response",
                        dx.max(du),
                        tol * scale
                    ),
                ));
            }
            let mut xn: Vec<f64> = (0..n)
                .map(|i| {
                    (0..n).map(|j| a[(i, j)] * x[j]).sum::<f64>()
                        + (0..m).map(|j| b[(i, j)] * u[j]).sum::<f64>()
                })
                .collect();
            if col < n && k == 0 {
                xn[col] += 1.0;
            }
            let mut xin = vec![0.0; order];
            spmv_add(&ss.ak, &xi, &mut xin);
            spmv_add(&ss.bk, &y, &mut xin);
            x = xn;
            xi = xin;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use sightline_sls::realize::realize;
    use sightline_sls::FirResponse;

    fn file(resp: FirResponse) -> ControllerFile {
        let sys = StateSpace::new(
            Mat::from_row_slice(2, 2, &[1.0, 0.1, 0.0, 1.0]),
            Mat::from_row_slice(2, 1, &[0.0, 1.0]),
            Mat::identity(2, 2),
            None,
        )
        .unwrap();
        ControllerFile {
            format: "sightline-controller".into(),
            format_version: 1,
            conventions: String::new(),
            system: sys,
            state_space: realize(&resp),
            response: resp,
            synthesis: serde_json::Value::Null,
        }
    }

    /// Issue 7, items 1 and 5: a NaN in a response fails validation, naming the tap (the
    /// achievability residuals, computed with `f64::max`, would drop it).
    #[test]
    fn nan_in_a_response_is_rejected() {
        let mut resp = FirResponse::zeros(2, 1, 2, 3, false);
        resp.phi_xe[2][(0, 1)] = f64::NAN;
        match validate(&file(resp)) {
            Err(CliError::Invalid { field, message }) => {
                assert_eq!(field, "response.phi_xe[2]");
                assert!(message.contains("NaN"), "{message}");
            }
            other => panic!("expected an invalid-field error, got {other:?}"),
        }
    }

    /// A response that is not achievable (all zero: `Phi_xw(1) = I` fails) is rejected.
    #[test]
    fn unachievable_response_is_rejected() {
        let resp = FirResponse::zeros(2, 1, 2, 3, false);
        assert!(matches!(
            validate(&file(resp)),
            Err(CliError::Invalid { ref field, .. }) if field == "response"
        ));
    }
}
