//! The certificate specification of `certify`, `audit` and `reduce`: a config's `[robust]`
//! table, or the error model and task given value by value.

use crate::config::Config;
use crate::CliError;
use std::path::Path;

/// The error model and waypoint task given value by value (instead of a config file).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ModelArgs {
    /// Slope bound S.
    pub slope: Option<f64>,
    /// Training error R0.
    pub r0: Option<f64>,
    /// Radius r of the balls around training points.
    pub radius: Option<f64>,
    /// Largest waypoint step Delta_ref (with `r_ref`).
    pub delta_ref: Option<f64>,
    /// Distance r_ref of the reference from the training data (with `delta_ref`).
    pub r_ref: Option<f64>,
    /// Tracked states (zero-based; default: all), as `tracking_states`.
    pub tracking_states: Option<Vec<usize>>,
}

/// The certificate specification of `certify`/`audit`: a config's `[robust]` table, or the flags.
///
/// # Errors
///
/// An unreadable config or one without `[robust]`; a missing value (`slope`, `r0`, `radius`);
/// neither or both of the waypoint task (`delta_ref` with `r_ref`) and `nominal_closeness`.
///
/// # Examples
///
/// ```
/// use sightline_front::spec::{certificate_spec, ModelArgs};
/// use sightline_robust::ClosenessSpec;
///
/// let model = ModelArgs {
///     slope: Some(0.25),
///     r0: Some(0.05),
///     radius: Some(1.0),
///     delta_ref: Some(0.01),
///     r_ref: Some(0.05),
///     tracking_states: None,
/// };
/// let spec = certificate_spec(None, &model, None)?;
/// assert!(matches!(spec.closeness, ClosenessSpec::Waypoint { .. }));
/// // Without the task, and without a closeness: bad input, saying what to give.
/// let none = ModelArgs { delta_ref: None, r_ref: None, ..model };
/// let err = certificate_spec(None, &none, None).unwrap_err();
/// assert_eq!(err.kind(), sightline_front::ErrorKind::BadInput);
/// # Ok::<(), sightline_front::Error>(())
/// ```
pub fn certificate_spec(
    config: Option<&Path>,
    model: &ModelArgs,
    nominal_closeness: Option<f64>,
) -> Result<sightline_robust::CertificateSpec, CliError> {
    use sightline_robust::{CertificateSpec, ClosenessSpec};
    if let Some(p) = config {
        let cfg = Config::from_path(p)?;
        let rb = cfg.robust.ok_or_else(|| {
            CliError::invalid(
                "robust",
                format!("{} has no [robust] table with the error model", p.display()),
            )
        })?;
        return Ok(CertificateSpec {
            slope: rb.slope,
            r0: rb.r0,
            radius: rb.radius,
            closeness: ClosenessSpec::Waypoint {
                delta_ref: rb.delta_ref,
                r_ref: rb.r_ref,
            },
            tracking_states: rb.tracking_states,
        });
    }
    let need = |v: Option<f64>, name: &str| {
        v.ok_or_else(|| {
            CliError::Usage(format!(
                "--{name} is required (or give --config with a [robust] table)"
            ))
        })
    };
    let closeness = match (model.delta_ref, model.r_ref, nominal_closeness) {
        (Some(delta_ref), Some(r_ref), None) => ClosenessSpec::Waypoint { delta_ref, r_ref },
        (None, None, Some(c)) => ClosenessSpec::Given {
            nominal_closeness: c,
        },
        _ => {
            return Err(CliError::Usage(
                "give either --delta-ref and --r-ref (waypoint tracking, Prop. 4.3) or --nominal-closeness"
                    .into(),
            ))
        }
    };
    Ok(CertificateSpec {
        slope: need(model.slope, "slope")?,
        r0: need(model.r0, "r0")?,
        radius: need(model.radius, "radius")?,
        closeness,
        tracking_states: model.tracking_states.clone(),
    })
}

/// [`certificate_spec`] when `--config` or any model flag is given; `None` otherwise (the
/// command then uses the specification stored in the controller file).
pub fn given_spec(
    config: Option<&Path>,
    model: &ModelArgs,
    nominal_closeness: Option<f64>,
) -> Result<Option<sightline_robust::CertificateSpec>, CliError> {
    let given = model.slope.is_some()
        || model.r0.is_some()
        || model.radius.is_some()
        || model.delta_ref.is_some()
        || model.r_ref.is_some()
        || model.tracking_states.is_some()
        || nominal_closeness.is_some();
    if config.is_some() || given {
        certificate_spec(config, model, nominal_closeness).map(Some)
    } else {
        Ok(None)
    }
}
