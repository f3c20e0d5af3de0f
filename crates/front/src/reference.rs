//! `[robust] reference = "known" | "two_dof"`: the reference (or plan) file of `synth`, its
//! validation, and the certificates of `sightline_robust::reference`.
//!
//! * `reference = "known"` with `reference_file` (one row per step, one column per tracked
//!   state): the response of the robust waypoint program is certified with the known-reference
//!   bound `nu` ([`sightline_robust::known_reference_closeness`]): the nominal trajectory on the
//!   given reference from the start box (`start_half_width`), the reference noise and offset
//!   bounds, and `r_ref` (the reference's distance from the training data) for the training
//!   points. The known-reference program itself is not built: the design is the waypoint one.
//! * `reference = "two_dof"` with `reference_file` (one row per step, one column per *state*:
//!   the plan `x_plan(k)`): the inputs `u_ff(k) = B^+ (x_plan(k+1) - A x_plan(k))`, refused when
//!   the plant does not follow the plan from its first row (`start_state`, if given, must be
//!   that row); the two-degree-of-freedom program ([`sightline_robust::two_dof_synthesis`]) with
//!   `r_ref` as the plan's distance from the training data; the controller file carries the
//!   plan (`format_version` 3).
//! * `periodic = true`: the file repeats with `period` rows (default: the file's length), which
//!   must divide the file's length, and every row must equal the row one period earlier.
//!
//! Every failure names its field (`robust.reference_file`, `robust.period`,
//! `robust.start_state`, `robust.start_half_width`) and is bad input (exit code 2).

use crate::config::{Config, ReferenceForm, RobustTable};
use crate::CliError;
use serde::{Deserialize, Serialize};
use sightline_lti::{FeedforwardPlan, Mat};
use sightline_robust::reference::{
    certify_closeness, known_reference_closeness, plan_closeness, plan_positions, KnownReference,
    PlanTrajectory, ReferenceCertificate, StartSet,
};
use sightline_sls::FirResponse;
use std::path::{Path, PathBuf};

/// Relative tolerance of the plan-following check and of the periodicity check.
pub const PLAN_TOLERANCE: f64 = 1e-9;

/// The reference data of a config, read and validated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferenceData {
    /// `known` or `two_dof`.
    pub form: ReferenceForm,
    /// The file read (as resolved).
    pub path: String,
    /// One period (periodic) or every row.
    pub rows: Vec<Vec<f64>>,
    /// Whether the rows repeat.
    pub periodic: bool,
    /// The start box (centre: zeros, deviation from the start; `start_half_width`).
    pub start: StartSet,
    /// The plan's inputs (two degrees of freedom only).
    pub u_ff: Option<Vec<Vec<f64>>>,
}

fn invalid(field: &str, message: impl Into<String>) -> CliError {
    CliError::invalid(field, message)
}

/// Resolves `reference_file` relative to the config file's directory (a preset: the working
/// directory).
pub fn resolve(cfg: &Config, file: &Path) -> PathBuf {
    if file.is_absolute() {
        return file.to_path_buf();
    }
    let src = Path::new(&cfg.source);
    match src.parent() {
        Some(dir) if src.is_file() => dir.join(file),
        _ => file.to_path_buf(),
    }
}

/// Reads a CSV of numbers: one row per line, `width` comma-separated columns, an optional
/// header line (a first line that does not parse as numbers), blank lines skipped.
pub fn read_rows(path: &Path, width: usize, what: &str) -> Result<Vec<Vec<f64>>, CliError> {
    let field = "robust.reference_file";
    let text = std::fs::read_to_string(path).map_err(|source| CliError::Read {
        path: path.display().to_string(),
        source,
    })?;
    let mut rows = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let parsed: Result<Vec<f64>, _> = cells.iter().map(|c| c.parse::<f64>()).collect();
        let Ok(vals) = parsed else {
            if rows.is_empty() && line_no == 0 {
                continue; // a header
            }
            return Err(invalid(
                field,
                format!(
                    "{}: line {} is not {width} comma-separated numbers: '{line}'",
                    path.display(),
                    line_no + 1
                ),
            ));
        };
        if vals.len() != width {
            return Err(invalid(
                field,
                format!(
                    "{}: line {} has {} columns, expected {width} ({what})",
                    path.display(),
                    line_no + 1,
                    vals.len()
                ),
            ));
        }
        if let Some((j, v)) = vals.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(invalid(
                field,
                format!(
                    "{}: line {} column {} is {v}; every entry must be a finite number",
                    path.display(),
                    line_no + 1,
                    j + 1
                ),
            ));
        }
        rows.push(vals);
    }
    if rows.is_empty() {
        return Err(invalid(
            field,
            format!("{}: no rows; give one row per step", path.display()),
        ));
    }
    Ok(rows)
}

/// One period of `rows` (`periodic`), checked: `period` divides the length and the rows repeat.
fn one_period(
    rows: Vec<Vec<f64>>,
    periodic: bool,
    period: Option<usize>,
) -> Result<Vec<Vec<f64>>, CliError> {
    if !periodic {
        if let Some(p) = period {
            return Err(invalid(
                "robust.period",
                format!("= {p} needs periodic = true (or omit it)"),
            ));
        }
        return Ok(rows);
    }
    let len = rows.len();
    let p = period.unwrap_or(len);
    if p == 0 || !len.is_multiple_of(p) {
        return Err(invalid(
            "robust.period",
            format!(
                "= {p} does not divide the file's {len} rows; with periodic = true the file \
                 holds whole periods"
            ),
        ));
    }
    let scale = rows.iter().flatten().map(|v| v.abs()).fold(1.0, f64::max);
    for k in p..len {
        let d = rows[k]
            .iter()
            .zip(&rows[k - p])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        if d > PLAN_TOLERANCE * scale {
            return Err(invalid(
                "robust.period",
                format!(
                    "= {p}: row {} differs from row {} by {d:.3e}; the rows do not repeat with \
                     this period",
                    k + 1,
                    k - p + 1
                ),
            ));
        }
    }
    Ok(rows.into_iter().take(p).collect())
}

fn start_box(rb: &RobustTable, n: usize) -> Result<StartSet, CliError> {
    let hw = rb.start_half_width.clone().unwrap_or_else(|| vec![0.0; n]);
    if hw.len() != n {
        return Err(invalid(
            "robust.start_half_width",
            format!("has {} entries, expected {n} (one per state)", hw.len()),
        ));
    }
    if let Some(v) = hw.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
        return Err(invalid(
            "robust.start_half_width",
            format!("contains {v}; expected finite half-widths >= 0"),
        ));
    }
    Ok(StartSet::new(vec![0.0; n], hw)?)
}

/// Reads and validates the reference data of `cfg` (`None` for the waypoint form).
pub fn load(cfg: &Config) -> Result<Option<ReferenceData>, CliError> {
    let Some(rb) = &cfg.robust else {
        return Ok(None);
    };
    if rb.reference == ReferenceForm::Waypoint {
        for (field, set) in [
            ("robust.reference_file", rb.reference_file.is_some()),
            ("robust.period", rb.period.is_some()),
            ("robust.start_state", rb.start_state.is_some()),
        ] {
            if set {
                return Err(invalid(
                    field,
                    "is used only with reference = \"known\" or \"two_dof\"",
                ));
            }
        }
        return Ok(None);
    }
    let Some(file) = &rb.reference_file else {
        return Err(invalid(
            "robust.reference_file",
            "is required with reference = \"known\" or \"two_dof\": a CSV with one row per step",
        ));
    };
    let path = resolve(cfg, file);
    let sys = &cfg.system;
    let n = sys.n();
    for (field, v) in [
        ("robust.reference_noise", rb.reference_noise),
        ("robust.reference_offset", rb.reference_offset),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(invalid(
                field,
                format!("= {v}; expected a finite bound >= 0"),
            ));
        }
    }
    let start = start_box(rb, n)?;
    match rb.reference {
        ReferenceForm::Waypoint => unreachable!("handled above"),
        ReferenceForm::Known => {
            if rb.start_state.is_some() {
                return Err(invalid(
                    "robust.start_state",
                    "is used only with reference = \"two_dof\" (the known reference starts at \
                     the first row, with start_half_width around it)",
                ));
            }
            let s = cfg.tracking_selection().nrows();
            if sys.nw() != s {
                return Err(invalid(
                    "system.h",
                    format!(
                        "has {} columns; the known reference needs the tracking-error form, \
                         one column of H per tracked state ({s})",
                        sys.nw()
                    ),
                ));
            }
            let rows = read_rows(&path, s, "one per tracked state")?;
            let rows = one_period(rows, rb.periodic, rb.period)?;
            Ok(Some(ReferenceData {
                form: ReferenceForm::Known,
                path: path.display().to_string(),
                rows,
                periodic: rb.periodic,
                start,
                u_ff: None,
            }))
        }
        ReferenceForm::TwoDof => {
            if rb.reference_noise != 0.0 || rb.reference_offset != 0.0 {
                return Err(invalid(
                    if rb.reference_noise != 0.0 {
                        "robust.reference_noise"
                    } else {
                        "robust.reference_offset"
                    },
                    "must be 0 with reference = \"two_dof\": the plan is known exactly",
                ));
            }
            let rows = read_rows(&path, n, "one per state: the plan x_plan(k)")?;
            let rows = one_period(rows, rb.periodic, rb.period)?;
            if let Some(x0) = &rb.start_state {
                if x0.len() != n {
                    return Err(invalid(
                        "robust.start_state",
                        format!("has {} entries, expected {n}", x0.len()),
                    ));
                }
                let d = x0
                    .iter()
                    .zip(&rows[0])
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                let scale = rows[0].iter().map(|v| v.abs()).fold(1.0, f64::max);
                if d.is_nan() || d > PLAN_TOLERANCE * scale {
                    return Err(invalid(
                        "robust.start_state",
                        format!(
                            "{x0:?} is not the plan's first state {:?}: the plant must start on \
                             the plan (its deviation is the start box start_half_width)",
                            rows[0]
                        ),
                    ));
                }
            }
            let u_ff = plan_inputs(cfg, &rows, rb.periodic, &path)?;
            Ok(Some(ReferenceData {
                form: ReferenceForm::TwoDof,
                path: path.display().to_string(),
                rows,
                periodic: rb.periodic,
                start,
                u_ff: Some(u_ff),
            }))
        }
    }
}

/// `u_ff(k) = B^+ (x(k+1) - A x(k))`, refused (naming `robust.reference_file`) when the plant
/// started at the first row does not follow the plan.
fn plan_inputs(
    cfg: &Config,
    rows: &[Vec<f64>],
    periodic: bool,
    path: &Path,
) -> Result<Vec<Vec<f64>>, CliError> {
    let sys = &cfg.system;
    let (a, b, c) = (sys.a(), sys.b(), sys.c());
    let pinv = b
        .clone()
        .pseudo_inverse(1e-12)
        .map_err(|e| invalid("system.b", format!("no pseudo-inverse: {e}")))?;
    let len = rows.len();
    let next = |k: usize| -> &Vec<f64> {
        if periodic {
            &rows[(k + 1) % len]
        } else {
            &rows[(k + 1).min(len - 1)]
        }
    };
    let u: Vec<Vec<f64>> = (0..len)
        .map(|k| {
            let x = nalgebra::DVector::from_column_slice(&rows[k]);
            let xn = nalgebra::DVector::from_column_slice(next(k));
            let r = xn - a * x;
            (&pinv * r).iter().copied().collect()
        })
        .collect();
    let q: Vec<Vec<f64>> = rows
        .iter()
        .map(|x| {
            (c * nalgebra::DVector::from_column_slice(x))
                .iter()
                .copied()
                .collect()
        })
        .collect();
    let plan = FeedforwardPlan::new(u.clone(), q, periodic.then_some(len), sys.m(), sys.p())?;
    let dev = plan.following_error(a, b, c, &rows[0])?;
    // The states themselves must be followed too (the output check alone misses unobservable
    // directions): simulate and compare.
    let mut x = nalgebra::DVector::from_column_slice(&rows[0]);
    let mut worst: f64 = 0.0;
    let mut at = 0;
    let steps = if periodic { 2 * len } else { len };
    for k in 0..steps {
        let want = &rows[k % len];
        let d = x
            .iter()
            .zip(want)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        if d > worst {
            worst = d;
            at = k;
        }
        let uk = nalgebra::DVector::from_column_slice(&u[k % len]);
        x = a * &x + b * uk;
    }
    let scale = rows.iter().flatten().map(|v| v.abs()).fold(1.0, f64::max);
    let tol = PLAN_TOLERANCE * scale;
    if dev.is_nan() || worst.is_nan() || dev > tol || worst > tol {
        return Err(invalid(
            "robust.reference_file",
            format!(
                "{}: the plant cannot follow this plan from its first row (x(k+1) - A x(k) is \
                 not in the range of B): the state deviates by {:.3e} at step {at}; give states \
                 the plant reaches with some input",
                path.display(),
                worst.max(dev)
            ),
        ));
    }
    Ok(u)
}

/// The plan of two-degree-of-freedom data.
pub fn plan_of(data: &ReferenceData) -> PlanTrajectory {
    PlanTrajectory {
        states: data.rows.clone(),
        periodic: data.periodic,
    }
}

/// The assignment `x_{d,k}` = the plan's own positions; `r_ref` is added to `nu` by
/// [`certify_two_dof`] (the plan lies within `r_ref` of the training data).
fn plan_assignment(cfg: &Config, data: &ReferenceData) -> Result<Vec<Vec<f64>>, CliError> {
    let tracking = cfg.robust.as_ref().and_then(|r| r.tracking_states.clone());
    Ok(plan_positions(
        &cfg.system,
        cfg.synthesis.horizon,
        tracking.as_deref(),
        &plan_of(data),
    )?)
}

/// The exact two-degree-of-freedom certificate of `response` for `cfg` (`r_ref` added to `nu`).
pub fn certify_two_dof(
    cfg: &Config,
    problem: &sightline_robust::synthesis::RobustProblem,
    response: &FirResponse,
    data: &ReferenceData,
) -> Result<ReferenceCertificate, CliError> {
    let rb = cfg.robust.as_ref().expect("a [robust] table");
    let tracking = problem.task.tracking_states.as_deref();
    let assignment = plan_assignment(cfg, data)?;
    let mut cl = plan_closeness(
        &problem.system,
        response,
        tracking,
        &plan_of(data),
        &data.start,
        &assignment,
    )?;
    cl.nu += rb.r_ref;
    cl.nominal += rb.r_ref;
    cl.offset = rb.r_ref;
    let x = sightline_robust::tracked_norms(&problem.system, response, tracking)?.phi_xe_l1;
    Ok(certify_closeness(&problem.model, x, cl)?)
}

/// The two-degree-of-freedom program of `cfg` ([`sightline_robust::two_dof_synthesis`] with the
/// plan's distance `r_ref`) and the exact certificate of its response.
pub fn synthesize_two_dof(
    cfg: &Config,
    problem: &sightline_robust::synthesis::RobustProblem,
    data: &ReferenceData,
) -> Result<
    (
        sightline_robust::synthesis::RobustSynthesis,
        Option<ReferenceCertificate>,
    ),
    CliError,
> {
    let rb = cfg.robust.as_ref().expect("a [robust] table");
    let sur = sightline_robust::two_dof_surrogate(problem, rb.r_ref, &data.start)?;
    let s = sightline_robust::synthesis::robust_synthesis(&sur)?;
    let cert = match &s.response {
        Some(r) => Some(certify_two_dof(cfg, problem, r, data)?),
        None => None,
    };
    Ok((s, cert))
}

/// The known-reference certificate of `response` for `cfg`: the assignment is the reference
/// itself, and `r_ref` (its distance from the training data) is added to the offset bound.
pub fn certify_known(
    cfg: &Config,
    problem: &sightline_robust::synthesis::RobustProblem,
    response: &FirResponse,
    data: &ReferenceData,
) -> Result<ReferenceCertificate, CliError> {
    let rb = cfg.robust.as_ref().expect("a [robust] table");
    let tracking = problem.task.tracking_states.as_deref();
    let known = KnownReference {
        points: data.rows.clone(),
        periodic: data.periodic,
        noise: rb.reference_noise,
        offset: rb.reference_offset + rb.r_ref,
    };
    let nominal = sightline_robust::known_reference_nominal(
        &problem.system,
        response,
        tracking,
        &known,
        &data.start.centre,
    )?;
    let len = data.rows.len();
    let assignment: Vec<Vec<f64>> = (0..nominal.len())
        .map(|k| {
            if data.periodic {
                data.rows[k % len].clone()
            } else {
                data.rows[k.min(len - 1)].clone()
            }
        })
        .collect();
    let cl = known_reference_closeness(
        &problem.system,
        response,
        tracking,
        &known,
        &data.start,
        &assignment,
    )?;
    let x = sightline_robust::tracked_norms(&problem.system, response, tracking)?.phi_xe_l1;
    Ok(certify_closeness(&problem.model, x, cl)?)
}

/// The feedforward section of a two-degree-of-freedom design.
pub fn feedforward_section(
    cfg: &Config,
    data: &ReferenceData,
) -> Result<Option<sightline_deploy::feedforward::FeedforwardSection>, CliError> {
    let Some(u) = &data.u_ff else {
        return Ok(None);
    };
    let c: &Mat = cfg.system.c();
    let q: Vec<Vec<f64>> = data
        .rows
        .iter()
        .map(|x| {
            (c * nalgebra::DVector::from_column_slice(x))
                .iter()
                .copied()
                .collect()
        })
        .collect();
    let plan = FeedforwardPlan::new(
        u.clone(),
        q,
        data.periodic.then_some(data.rows.len()),
        cfg.system.m(),
        cfg.system.p(),
    )?;
    Ok(Some(
        sightline_deploy::feedforward::FeedforwardSection::from_plan(&plan, &data.rows[0]),
    ))
}
