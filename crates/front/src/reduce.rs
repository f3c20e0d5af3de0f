//! `sightline reduce`: balanced truncation of a controller (library:
//! `sightline_deploy::reduce`), then the reduced controller treated as a new one: its closed loop
//! with the stored plant, stability, infinite-horizon norms with a proven tail bound, and the
//! certificate recomputed with the same [`CertificateSpec`].
//!
//! Besides the a-priori controller bound `||K - K_r||_Hinf <= 2 sum_{i > r} sigma_i`, the
//! closed-loop deviation is bounded directly: for each response block,
//!
//! ```text
//! ||Phi_r - Phi||_L1 <= max_i sum_{t <= N} |row_i (Phi_r(t) - Phi(t))|_1 + tail_r(N) + tail(N),
//! ```
//!
//! with `N` at least both loops' tail horizons and `tail` the proven tail bounds of
//! `closed_loop_norms` (zero for an FIR loop beyond `T`). So for any disturbance and error
//! sequences, `max_k ||x_k^r - x_k||_inf <= deviation.phi_xw ||H w||_inf + deviation.phi_xe
//! ||e||_inf` (the `closed_loop_deviation` of the report).
//!
//! A two-degree-of-freedom controller (`u = u_ff + K(y - q)`) is reduced in its feedback `K`
//! only: the plan is copied unchanged into the output file (and its `.npz`). The certificate
//! and the deviation bound are those of the feedback loop, as for a controller without a plan:
//! with `dx = x - x_plan` the plan drops out of the loop (`sightline_lti::feedforward`).

use crate::export::save_paths;
use crate::fsutil::write_atomic;
use crate::ss_file::{certify_state_space, load_any, new_file, save, AnyController};
use crate::CliError;
use serde::{Deserialize, Serialize};
use sightline_deploy::export::{controller_npz_with_plan, DenseRealisation};
use sightline_deploy::reduce::{BalancedTruncation, ReduceSettings, ReduceTarget};
use sightline_lti::infinite_horizon::InfiniteHorizonNorms;
use sightline_lti::response::closed_loop_responses;
use sightline_lti::{Mat, StateSpace, StateSpaceController};
use sightline_robust::{certify_response, Certificate, CertificateSpec};
use std::path::{Path, PathBuf};

/// What `reduce` was asked for.
#[derive(Debug, Clone)]
pub struct ReduceArgs {
    /// The controller file to reduce.
    pub input: PathBuf,
    /// Order or tolerance.
    pub target: ReduceTarget,
    /// The reduced controller file.
    pub out: PathBuf,
    /// Overwrite `out`.
    pub force: bool,
    /// Orders to tabulate (`--table`), empty for none.
    pub table: Vec<usize>,
    /// The certificate specification given on the command line (else: from the file).
    pub spec: Option<CertificateSpec>,
}

/// `||Phi_r - Phi||_L1` bounds per block (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Deviation {
    /// `Phi_xw`.
    pub phi_xw: f64,
    /// `Phi_xe`.
    pub phi_xe: f64,
    /// `Phi_uw`.
    pub phi_uw: f64,
    /// `Phi_ue`.
    pub phi_ue: f64,
    /// `[I 0] Phi_xe` on the tracked states (the block the certificate uses).
    pub phi_xe_tracked: f64,
    /// `[I 0] Phi_xw H` on the tracked states.
    pub phi_xw_h_tracked: f64,
    /// Taps compared exactly (`N`).
    pub horizon: usize,
}

/// One row of the order table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrderRow {
    /// Reduced order `r`.
    pub order: usize,
    /// `2 sum_{i > r} sigma_i`.
    pub error_bound: f64,
    /// The closed loop is stable and its norms are bounded.
    pub stable: bool,
    /// Theorem 4.1 holds on the infinite-horizon norms.
    pub certified: bool,
    /// Condition margin (`null` when unstable).
    pub margin: Option<f64>,
    /// Certified `gamma` (`null` when not certified).
    pub gamma: Option<f64>,
    /// `||[I 0] Phi_xe||_L1` upper bound (`null` when unstable).
    pub phi_xe_l1: Option<f64>,
    /// Why no norms (unstable loop, no tail bound).
    pub refusal: Option<String>,
}

/// The `--json` object of `reduce`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ReduceReport {
    /// Input file.
    pub input: String,
    /// Output file (`null` when nothing was written).
    pub output: Option<String>,
    /// The `.npz` beside it.
    pub output_npz: Option<String>,
    /// Order of the input controller.
    pub full_order: usize,
    /// Order kept.
    pub order: usize,
    /// All Hankel singular values of the input controller, nonincreasing.
    pub hankel_singular_values: Vec<f64>,
    /// `2 sum_{i > r} sigma_i`: a-priori bound on `||K - K_r||_Hinf`.
    pub error_bound: f64,
    /// Relative Stein residuals of the two Gramians, recomputed.
    pub gramian_residuals: [f64; 2],
    /// `||T_l' T_r - I||_max`.
    pub projection_residual: f64,
    /// The specification both certificates use.
    pub spec: CertificateSpec,
    /// The input controller's certificate.
    pub full_certificate: Certificate,
    /// The reduced controller's certificate (`null` when its loop is unstable).
    pub certificate: Option<Certificate>,
    /// `true` when the reduced controller is certified.
    pub certified: bool,
    /// Infinite-horizon norms of the reduced loop.
    pub infinite_horizon: Option<InfiniteHorizonNorms>,
    /// Bounds on `||Phi_r - Phi||_L1` (`null` when the reduced loop is unstable).
    pub closed_loop_deviation: Option<Deviation>,
    /// Why the reduced controller has no certificate (unstable loop, ...).
    pub refusal: Option<String>,
    /// `--table`: one row per order.
    pub table: Vec<OrderRow>,
    /// The smallest certified order in the table (`null` without a table or when none is).
    pub smallest_certified_order: Option<usize>,
    /// Wall time of the Gramians and decompositions (seconds).
    pub factor_seconds: f64,
}

/// Taps `0..=horizon` of the four responses and the tracked blocks, and a per-block tail
/// bound beyond them: `[phi_xw, phi_xe, phi_uw, phi_ue, [I 0] phi_xe, [I 0] phi_xw H]`.
struct Taps {
    blocks: Vec<Vec<Mat>>,
    tails: [f64; 6],
}

fn tails_of(n: &InfiniteHorizonNorms) -> [f64; 6] {
    [
        n.phi_xw.tail_bound,
        n.phi_xe.tail_bound,
        n.phi_uw.tail_bound,
        n.phi_ue.tail_bound,
        n.phi_xe_tracked.tail_bound,
        n.phi_xw_h_tracked.tail_bound,
    ]
}

fn with_tracked(system: &StateSpace, sel: &Mat, four: [Vec<Mat>; 4]) -> Vec<Vec<Mat>> {
    let xe: Vec<Mat> = four[1].iter().map(|f| sel * f).collect();
    let xwh: Vec<Mat> = four[0].iter().map(|f| sel * f * system.h()).collect();
    let [a, b, c, d] = four;
    vec![a, b, c, d, xe, xwh]
}

fn taps_of(
    file: &AnyController,
    sel: &Mat,
    horizon: usize,
    ih: Option<&InfiniteHorizonNorms>,
) -> Result<Taps, CliError> {
    match file {
        AnyController::Fir(f) => {
            let r = &f.response;
            let pad = |v: &[Mat]| -> Vec<Mat> {
                let (rows, cols) = v[0].shape();
                (0..=horizon)
                    .map(|t| v.get(t).cloned().unwrap_or_else(|| Mat::zeros(rows, cols)))
                    .collect()
            };
            Ok(Taps {
                blocks: with_tracked(
                    &f.system,
                    sel,
                    [
                        pad(&r.phi_xw),
                        pad(&r.phi_xe),
                        pad(&r.phi_uw),
                        pad(&r.phi_ue),
                    ],
                ),
                tails: [0.0; 6],
            })
        }
        AnyController::StateSpace(f) => {
            let ih = ih.expect("state-space input has infinite-horizon norms");
            let r = closed_loop_responses(&f.system, &f.controller, horizon)?;
            Ok(Taps {
                blocks: with_tracked(&f.system, sel, [r.phi_xw, r.phi_xe, r.phi_uw, r.phi_ue]),
                tails: tails_of(ih),
            })
        }
    }
}

/// The deviation bound of the module docs.
fn deviation(
    system: &StateSpace,
    spec: &CertificateSpec,
    reduced: &StateSpaceController,
    reduced_norms: &InfiniteHorizonNorms,
    full: &AnyController,
    full_norms: Option<&InfiniteHorizonNorms>,
) -> Result<Deviation, CliError> {
    let sel = sightline_robust::tracking_selection(system.n(), spec.tracking_states.as_deref())?;
    let full_horizon = match full {
        AnyController::Fir(f) => f.response.horizon,
        AnyController::StateSpace(_) => full_norms.map_or(0, |n| n.horizon),
    };
    let horizon = reduced_norms.horizon.max(full_horizon);
    let r = closed_loop_responses(system, reduced, horizon)?;
    let mine = with_tracked(system, &sel, [r.phi_xw, r.phi_xe, r.phi_uw, r.phi_ue]);
    let theirs = taps_of(full, &sel, horizon, full_norms)?;
    let tails_r = tails_of(reduced_norms);
    let mut out = [0.0; 6];
    for b in 0..6 {
        let rows = mine[b][0].nrows();
        let mut sums = vec![0.0f64; rows];
        for (a, c) in mine[b].iter().zip(&theirs.blocks[b]) {
            for (i, s) in sums.iter_mut().enumerate() {
                *s += (a.row(i) - c.row(i)).iter().map(|v| v.abs()).sum::<f64>();
            }
        }
        let worst = sums.iter().fold(0.0f64, |acc, &v| {
            if v.is_nan() || acc.is_nan() {
                f64::NAN
            } else {
                acc.max(v)
            }
        });
        // Rounding allowance as in `closed_loop_norms` (sums of nonnegative terms).
        out[b] = (worst + tails_r[b] + theirs.tails[b])
            * (1.0 + 4.0 * f64::EPSILON * (horizon + rows + 16) as f64);
    }
    Ok(Deviation {
        phi_xw: out[0],
        phi_xe: out[1],
        phi_uw: out[2],
        phi_ue: out[3],
        phi_xe_tracked: out[4],
        phi_xw_h_tracked: out[5],
        horizon,
    })
}

/// A certified-or-not reduced controller with its certificate and norms.
type Kept = (StateSpaceController, Certificate, InfiniteHorizonNorms);

fn row_for(
    bt: &BalancedTruncation,
    system: &StateSpace,
    spec: &CertificateSpec,
    r: usize,
) -> Result<(OrderRow, Option<Kept>), CliError> {
    let red = bt.truncate(r)?;
    match certify_state_space(system, &red.controller, spec) {
        Ok((c, n)) => Ok((
            OrderRow {
                order: r,
                error_bound: red.error_bound,
                stable: true,
                certified: c.verdict.is_certified(),
                margin: Some(c.margin),
                gamma: c.gamma,
                phi_xe_l1: Some(n.phi_xe_tracked.upper),
                refusal: None,
            },
            Some((red.controller, c, n)),
        )),
        Err(CliError::NotCertified { reason }) => Ok((
            OrderRow {
                order: r,
                error_bound: red.error_bound,
                stable: false,
                certified: false,
                margin: None,
                gamma: None,
                phi_xe_l1: None,
                refusal: Some(reason),
            },
            None,
        )),
        Err(e) => Err(e),
    }
}

/// Run `reduce` (module docs).
///
/// # Examples
///
/// ```no_run
/// use sightline_deploy::reduce::ReduceTarget;
/// use sightline_front::{reduce, Verdict};
///
/// let (rep, verdict) = reduce::run(&reduce::ReduceArgs {
///     input: "robust_l1.json".into(),
///     target: ReduceTarget::Order(8),
///     out: "k8.json".into(),
///     force: false,
///     table: Vec::new(),
///     spec: None,
/// })?;
/// println!("order {}: {:?}", rep.order, verdict);
/// # Ok::<(), sightline_front::Error>(())
/// ```
/// Returns the report and the verdict: [`Verdict::Ok`] when the
/// reduced controller is certified, [`Verdict::NotCertified`] when it is not (the file is still
/// written when its loop is stable).
///
/// # Errors
///
/// A bad input (unreadable or invalid controller file, an order out of range, an existing
/// output without `force`), or an output that cannot be written.
///
/// [`Verdict::Ok`]: crate::Verdict::Ok
/// [`Verdict::NotCertified`]: crate::Verdict::NotCertified
pub fn run(args: &ReduceArgs) -> Result<(ReduceReport, crate::Verdict), CliError> {
    let (json_out, npz_out) = save_paths(&args.out);
    if !args.force {
        for p in [&json_out, &npz_out] {
            if p.exists() {
                return Err(CliError::Usage(format!(
                    "{} exists; give --force to replace it",
                    p.display()
                )));
            }
        }
    }
    let file = load_any(&args.input)?;
    let (spec, _) = file.spec_or_stored(args.spec.clone())?;
    let system = file.system().clone();
    let (full_certificate, full_norms) = match &file {
        AnyController::Fir(f) => (certify_response(&f.system, &f.response, &spec)?, None),
        AnyController::StateSpace(f) => {
            let (c, n) = certify_state_space(&f.system, &f.controller, &spec)?;
            (c, Some(n))
        }
    };
    let t0 = std::time::Instant::now();
    let bt = BalancedTruncation::new(&file.realisation(), &ReduceSettings::default())?;
    let factor_seconds = t0.elapsed().as_secs_f64();
    let order = bt.order_for(args.target)?;
    let red = bt.truncate(order)?;
    let (row, done) = row_for(&bt, &system, &spec, order)?;
    let mut table = Vec::new();
    for &r in &args.table {
        if r == order {
            table.push(row.clone());
        } else if r <= bt.max_order() {
            table.push(row_for(&bt, &system, &spec, r)?.0);
        }
    }
    let smallest_certified_order = table.iter().filter(|r| r.certified).map(|r| r.order).min();
    let mut report = ReduceReport {
        input: args.input.display().to_string(),
        output: None,
        output_npz: None,
        full_order: red.full_order,
        order,
        hankel_singular_values: red.hankel_singular_values.clone(),
        error_bound: red.error_bound,
        gramian_residuals: red.gramian_residuals,
        projection_residual: red.projection_residual,
        spec: spec.clone(),
        full_certificate,
        certificate: None,
        certified: false,
        infinite_horizon: None,
        closed_loop_deviation: None,
        refusal: row.refusal.clone(),
        table,
        smallest_certified_order,
        factor_seconds,
    };
    let Some((controller, certificate, norms)) = done else {
        return Ok((report, crate::Verdict::NotCertified));
    };
    report.closed_loop_deviation = Some(deviation(
        &system,
        &report.spec,
        &controller,
        &norms,
        &file,
        full_norms.as_ref(),
    )?);
    report.certified = certificate.verdict.is_certified();
    report.certificate = Some(certificate);
    report.infinite_horizon = Some(norms);
    let provenance = serde_json::json!({
        "reduced_from": report.input,
        "method": "balanced truncation (square root)",
        "full_order": report.full_order,
        "order": order,
        "hankel_singular_values": report.hankel_singular_values,
        "error_bound": report.error_bound,
        "closed_loop_deviation": report.closed_loop_deviation,
        "certificate": report.certificate,
    });
    let mut out = new_file(&system, controller.clone(), Some(spec), provenance);
    if let Some(ff) = file.feedforward() {
        out.format_version = sightline_deploy::feedforward::TWO_DOF_VERSION;
        out.feedforward = Some(ff.clone());
    }
    save(&json_out, &out)?;
    let bytes = controller_npz_with_plan(
        DenseRealisation {
            a: &controller.ak,
            b: &controller.bk,
            c: &controller.ck,
            d: &controller.dk,
        },
        &system,
        None,
        out.feedforward.as_ref(),
    )?;
    write_atomic(&npz_out, &bytes)?;
    report.output = Some(json_out.display().to_string());
    report.output_npz = Some(npz_out.display().to_string());
    let code = if report.certified {
        crate::Verdict::Ok
    } else {
        crate::Verdict::NotCertified
    };
    Ok((report, code))
}

/// The default `--table` orders: 1..=40, then every 10th to 100, and the kept order.
pub fn default_table(max: usize) -> Vec<usize> {
    let mut v: Vec<usize> = (1..=40).chain((50..=100).step_by(10)).collect();
    v.retain(|&r| r <= max);
    v
}

/// Human-readable summary.
pub fn print_human(r: &ReduceReport, path: &Path) -> String {
    use std::fmt::Write;
    let f = |v: Option<f64>| v.map_or_else(|| "n/a".to_string(), |x| format!("{x:.6}"));
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Sightline balanced truncation of {} (order {} -> {})",
        path.display(),
        r.full_order,
        r.order
    );
    let _ = writeln!(
        s,
        "  Hankel singular values: {}",
        r.hankel_singular_values
            .iter()
            .take(8)
            .map(|v| format!("{v:.4e}"))
            .collect::<Vec<_>>()
            .join(", ")
            + if r.hankel_singular_values.len() > 8 {
                ", ..."
            } else {
                ""
            }
    );
    let _ = writeln!(
        s,
        "  a-priori bound ||K - K_r||_Hinf <= 2 sum(tail sigma) = {:.4e}",
        r.error_bound
    );
    let _ = writeln!(
        s,
        "  full controller: margin {:.6}, gamma {}",
        r.full_certificate.margin,
        f(r.full_certificate.gamma)
    );
    match (&r.certificate, &r.infinite_horizon) {
        (Some(c), Some(n)) => {
            let _ = writeln!(
                s,
                "  reduced closed loop: stable (spectral radius {:.6}), norms summed to N = {} with a proven tail bound",
                n.spectral_radius, n.horizon
            );
            let _ =
                writeln!(
                s,
                "  reduced controller: {} (margin {:.6}, gamma {}, ||[I 0] Phi_xe||_L1 <= {:.6})",
                if r.certified { "CERTIFIED" } else { "NOT CERTIFIED" },
                c.margin,
                f(c.gamma),
                n.phi_xe_tracked.upper
            );
        }
        _ => {
            let _ = writeln!(
                s,
                "  reduced controller: NOT CERTIFIED: {}",
                r.refusal.as_deref().unwrap_or("no certificate")
            );
        }
    }
    if let Some(d) = &r.closed_loop_deviation {
        let _ = writeln!(
            s,
            "  closed-loop deviation ||Phi_r - Phi||_L1 <= [I 0] Phi_xe {:.3e}, [I 0] Phi_xw H {:.3e} (all blocks: phi_xw {:.3e}, phi_xe {:.3e}, phi_uw {:.3e}, phi_ue {:.3e})",
            d.phi_xe_tracked, d.phi_xw_h_tracked, d.phi_xw, d.phi_xe, d.phi_uw, d.phi_ue
        );
    }
    if !r.table.is_empty() {
        let _ = writeln!(
            s,
            "\n  {:>5} {:>12} {:>9} {:>10} {:>10} {:>12}",
            "order", "2 sum sigma", "certified", "margin", "gamma", "Phi_xe L1"
        );
        for row in &r.table {
            let _ = writeln!(
                s,
                "  {:>5} {:>12.4e} {:>9} {:>10} {:>10} {:>12}",
                row.order,
                row.error_bound,
                if row.certified {
                    "yes"
                } else if row.stable {
                    "no"
                } else {
                    "unstable"
                },
                f(row.margin),
                f(row.gamma),
                f(row.phi_xe_l1)
            );
        }
        let _ = writeln!(
            s,
            "  smallest certified order in the table: {}",
            r.smallest_certified_order
                .map_or_else(|| "none".to_string(), |v| v.to_string())
        );
    }
    if let Some(o) = &r.output {
        let _ = writeln!(
            s,
            "saved the reduced controller to {o} (and {})",
            r.output_npz.as_deref().unwrap_or("")
        );
    }
    s
}
