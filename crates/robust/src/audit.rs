//! An adversarial audit of a certificate: search for disturbance and perception-error sequences
//! that stay inside the assumptions of Theorem 4.1, exactly as the certificate states them, and
//! push the closed loop as far from the training data as they can.
//!
//! # The model simulated
//!
//! The closed loop is the FIR response in tracking-error form (`docs/CONVENTIONS.md`), from rest:
//!
//! ```text
//! delta_k = sum_{t=1..T} Phi_xw(t) H w_{k-t} + Phi_xe(t) e_{k-t},
//! ```
//!
//! and distances are measured on the tracked states `[I 0]` (`tracking_states`), the rows the
//! certificate uses. At every step `k` the adversary chooses, causally (after seeing `delta_k`):
//!
//! * the waypoint step `w_k = r_{k+1} - r_k` with `||w_k|| <= Delta_ref` (Prop. 4.3);
//! * the training point `x_{d,k}` of step `k`: the reference lies within `r_ref` of the training
//!   data, so `x_{d,k} = [I 0] C' r_k - o_k` with any `||o_k|| <= r_ref` (with a given nominal
//!   closeness instead of a waypoint task, `w = 0` and `||o_k|| <= ||xhat - x_d||`). The distance
//!   to the training data is then `D_k = ||[I 0] delta_k + o_k||`, and the adversary takes
//!   `D_k = ||[I 0] delta_k||_inf + r_ref` (the largest `o_k` allows);
//! * the perception error with `||e_k|| <= R0 + S D_k` (training error `||e_{d,k}|| <= R0` plus
//!   the slope bound) — the premise of Lemma 3.1 — while `D_k <= r`. A step with `D_k > r` has
//!   left the region where the error model holds: the search has *escaped*.
//!
//! Every sequence this adversary can play is allowed by the theorem's assumptions (it is, if
//! anything, stronger than an error *function*: the same state may receive different errors at
//! different times). So when the certificate holds, every run must satisfy
//! `D_k <= bound = (||xhat - x_d|| + R0 ||Phi_xe||)/(1 - S ||Phi_xe||)` and
//! `||e_k|| <= gamma`; a run that does not is a bug in the certificate (exit code 6 of
//! `sightline audit`).
//!
//! # Methods
//!
//! * `sign_aligned`: for each tracked row `i`, the maximiser of the L1 norm aimed at the last
//!   step `K`: `w_j = Delta_ref sign(row i of [I 0] Phi_xw(K-j) H)`,
//!   `e_j = (R0 + S D_j) sign(row i of [I 0] Phi_xe(K-j))` (lags beyond `T` repeat the pattern
//!   periodically).
//! * `linear_feedback`: error functions `e(x) = e_d + J (x - x_d)` with the rank-one slope-`S`
//!   derivative `J = S s c'` (`s` a sign vector, `c = +-` a tracked unit vector) and
//!   `e_d = R0 s`: genuine slope-bounded functions, which destabilise the loop when the small-gain
//!   condition fails (the Section 4.4 construction).
//! * `random_search`: a seeded randomised local search over the sign sequences of `w` and `e`
//!   (both at their largest allowed magnitude), started from random signs and from the
//!   sign-aligned sequence: blocks of signs are flipped and a flip is kept when the largest
//!   distance reached grows. Independent chains run in parallel (rayon); each chain has its own
//!   seed derived from `seed` and its index, and the best chain is chosen by (value, index), so
//!   the result does not depend on the number of threads.

use crate::certificate::{
    certify_response, tracking_selection, Certificate, CertificateSpec, ClosenessSpec,
};
use crate::error::RobustError;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sightline_lti::StateSpace;
use sightline_sls::FirResponse;

/// Settings of an audit. Defaults in brackets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AuditSettings {
    /// Steps simulated per sequence (default: none: `2 T + 1`).
    pub steps: Option<usize>,
    /// Seed of the random search (default: 0).
    pub seed: u64,
    /// Independent chains of the random search (default: 8).
    pub chains: usize,
    /// Proposals per chain (default: 60).
    pub iterations: usize,
    /// Relative tolerance of the violation test `worst_found > bound (1 + tol)`, for rounding
    /// in the sums (default: 1e-9).
    pub tolerance: f64,
}

impl Default for AuditSettings {
    fn default() -> Self {
        Self {
            steps: None,
            seed: 0,
            chains: 8,
            iterations: 60,
            tolerance: 1e-9,
        }
    }
}

/// What one method found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodResult {
    /// `sign_aligned`, `linear_feedback` or `random_search`.
    pub name: String,
    /// Largest distance `D_k` to the training data reached.
    pub worst_found: f64,
    /// Largest `||e_k|| / gamma` reached (`None` when not certified).
    pub worst_error_ratio: Option<f64>,
    /// Some step had `D_k > r`.
    pub escaped: bool,
    /// Sequences simulated.
    pub evaluations: usize,
}

/// The result of an audit (`sightline audit --json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AuditReport {
    /// The certificate holds.
    pub certified: bool,
    /// The certified bound on `||e||` (`None` when not certified).
    pub gamma: Option<f64>,
    /// The certified largest distance to the training data (`None` when not certified).
    pub bound: Option<f64>,
    /// Largest distance to the training data reached by any method.
    pub worst_found: f64,
    /// Largest `||e_k|| / gamma` reached (`None` when not certified).
    pub worst_error_ratio: Option<f64>,
    /// Some method left the radius `r`.
    pub escaped: bool,
    /// Steps per simulated sequence.
    pub steps: usize,
    /// Per-method results.
    pub methods: Vec<MethodResult>,
    /// `worst_found > bound (1 + tolerance)` or `worst_error_ratio > 1 + tolerance` for a
    /// certified controller: a counterexample to the certificate.
    pub violation: bool,
    /// The certificate audited.
    pub certificate: Certificate,
}

/// The simulator: tracked taps laid out for fast convolution.
struct Loop {
    q: usize,
    nw: usize,
    p: usize,
    horizon: usize,
    /// `[I 0] Phi_xw(t) H`, row-major `q x nw`, `t = 1..=T` (index `t - 1`).
    gw: Vec<f64>,
    /// `[I 0] Phi_xe(t)`, row-major `q x p`.
    ge: Vec<f64>,
    slope: f64,
    r0: f64,
    radius: f64,
    delta_ref: f64,
    offset: f64,
}

/// How the adversary picks the signs of `w_k` and `e_k` at step `k`.
enum Policy<'a> {
    /// Fixed signs per step (`steps * nw` and `steps * p`, entries `+-1`).
    Signs { w: &'a [f64], e: &'a [f64] },
    /// `e = s (R0 + S sigma (delta_i + o_i))`, `w` signs as given.
    Feedback {
        s: &'a [f64],
        i: usize,
        sigma: f64,
        w: &'a [f64],
    },
}

struct Outcome {
    worst: f64,
    worst_e: f64,
    escaped: bool,
}

impl Loop {
    fn new(
        system: &StateSpace,
        response: &FirResponse,
        spec: &CertificateSpec,
    ) -> Result<Self, RobustError> {
        Self::from_taps(system, &response.phi_xw, &response.phi_xe, spec)
    }

    /// From the taps `Phi_xw(t)`, `Phi_xe(t)`, `t = 0..=L` (tap 0 unused: it is zero).
    fn from_taps(
        system: &StateSpace,
        phi_xw: &[sightline_lti::Mat],
        phi_xe: &[sightline_lti::Mat],
        spec: &CertificateSpec,
    ) -> Result<Self, RobustError> {
        let sel = tracking_selection(system.n(), spec.tracking_states.as_deref())?;
        let horizon = phi_xw.len().min(phi_xe.len()).saturating_sub(1);
        if horizon == 0 {
            return Err(RobustError::InvalidParameter {
                name: "response taps",
                value: 0.0,
                expected: "at least taps 0 and 1",
            });
        }
        let (q, nw, p) = (sel.nrows(), system.h().ncols(), system.p());
        let mut gw = Vec::with_capacity(horizon * q * nw);
        let mut ge = Vec::with_capacity(horizon * q * p);
        for t in 1..=horizon {
            let a = &sel * &phi_xw[t] * system.h();
            let b = &sel * &phi_xe[t];
            for i in 0..q {
                gw.extend((0..nw).map(|j| a[(i, j)]));
                ge.extend((0..p).map(|j| b[(i, j)]));
            }
        }
        let (delta_ref, offset) = match spec.closeness {
            ClosenessSpec::Waypoint { delta_ref, r_ref } => (delta_ref, r_ref),
            ClosenessSpec::Given { nominal_closeness } => (0.0, nominal_closeness),
        };
        Ok(Self {
            q,
            nw,
            p,
            horizon,
            gw,
            ge,
            slope: spec.slope,
            r0: spec.r0,
            radius: spec.radius,
            delta_ref,
            offset,
        })
    }

    /// Simulate `steps` steps under `policy`.
    fn run(&self, steps: usize, policy: &Policy) -> Outcome {
        let (q, nw, p) = (self.q, self.nw, self.p);
        let mut ws = vec![0.0; steps * nw];
        let mut es = vec![0.0; steps * p];
        let mut v = vec![0.0; q];
        let mut out = Outcome {
            worst: 0.0,
            worst_e: 0.0,
            escaped: false,
        };
        for k in 0..steps {
            v.iter_mut().for_each(|x| *x = 0.0);
            for t in 1..=self.horizon.min(k) {
                let j = k - t;
                let gw = &self.gw[(t - 1) * q * nw..t * q * nw];
                let ge = &self.ge[(t - 1) * q * p..t * q * p];
                let w = &ws[j * nw..(j + 1) * nw];
                let e = &es[j * p..(j + 1) * p];
                for (i, vi) in v.iter_mut().enumerate() {
                    let mut acc = 0.0;
                    for (g, x) in gw[i * nw..(i + 1) * nw].iter().zip(w) {
                        acc += g * x;
                    }
                    for (g, x) in ge[i * p..(i + 1) * p].iter().zip(e) {
                        acc += g * x;
                    }
                    *vi += acc;
                }
            }
            let vmax = v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
            let d = vmax + self.offset;
            if d.is_nan() || d > out.worst {
                out.worst = if d.is_nan() { f64::INFINITY } else { d };
            }
            if d.is_nan() || d > self.radius {
                out.escaped = true;
            }
            let cap = self.r0 + self.slope * d;
            let (wsig, emag, esig): (&[f64], f64, &[f64]) = match policy {
                Policy::Signs { w, e } => (&w[k * nw..(k + 1) * nw], cap, &e[k * p..(k + 1) * p]),
                Policy::Feedback { s, i, sigma, w } => {
                    // x - x_d on coordinate i: delta_i + o_i with o_i = r_ref sign(delta_i)
                    // (the offset that maximises the distance), so |x - x_d|_i <= D_k.
                    let di = v[*i] + self.offset * if v[*i] >= 0.0 { 1.0 } else { -1.0 };
                    (
                        &w[k * nw..(k + 1) * nw],
                        self.r0 + self.slope * sigma * di,
                        s,
                    )
                }
            };
            for (o, s) in ws[k * nw..(k + 1) * nw].iter_mut().zip(wsig) {
                *o = self.delta_ref * s;
            }
            for (o, s) in es[k * p..(k + 1) * p].iter_mut().zip(esig) {
                *o = emag * s;
            }
            let enorm = emag.abs();
            if enorm > out.worst_e || enorm.is_nan() {
                out.worst_e = if enorm.is_nan() { f64::INFINITY } else { enorm };
            }
        }
        out
    }

    fn sign(x: f64) -> f64 {
        if x >= 0.0 {
            1.0
        } else {
            -1.0
        }
    }

    /// The sign-aligned sequences aimed at step `steps - 1`, one per tracked row.
    fn aligned_signs(&self, steps: usize, row: usize) -> (Vec<f64>, Vec<f64>) {
        let (q, nw, p) = (self.q, self.nw, self.p);
        let kk = steps - 1;
        let mut w = vec![1.0; steps * nw];
        let mut e = vec![1.0; steps * p];
        for j in 0..kk {
            let lag = (kk - j - 1) % self.horizon + 1;
            let gw = &self.gw[(lag - 1) * q * nw + row * nw..(lag - 1) * q * nw + (row + 1) * nw];
            let ge = &self.ge[(lag - 1) * q * p + row * p..(lag - 1) * q * p + (row + 1) * p];
            for (o, g) in w[j * nw..(j + 1) * nw].iter_mut().zip(gw) {
                *o = Self::sign(*g);
            }
            for (o, g) in e[j * p..(j + 1) * p].iter_mut().zip(ge) {
                *o = Self::sign(*g);
            }
        }
        (w, e)
    }
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Audit the certificate of `response` (a validated FIR response of `system`) under `spec`.
pub fn audit(
    system: &StateSpace,
    response: &FirResponse,
    spec: &CertificateSpec,
    settings: &AuditSettings,
) -> Result<AuditReport, RobustError> {
    let certificate = certify_response(system, response, spec)?;
    let lp = Loop::new(system, response, spec)?;
    let steps = settings.steps.unwrap_or(2 * response.horizon + 1);
    audit_loop(&lp, certificate, steps, settings)
}

/// Audit a controller whose closed loop is not FIR (a state-space controller: reduced, LQG,
/// imported), given its closed-loop taps and its certificate (computed by the caller from
/// infinite-horizon norms with a proven tail bound, through [`crate::certify_norms`]).
///
/// The simulation starts from rest, so convolving with the taps `t = 1..steps - 1` is exactly
/// the state-space closed loop over the `steps` simulated steps: `phi_xw` and `phi_xe` must
/// hold at least `steps` taps (`closed_loop_responses(sys, ctrl, steps - 1)`).
pub fn audit_taps(
    system: &StateSpace,
    phi_xw: &[sightline_lti::Mat],
    phi_xe: &[sightline_lti::Mat],
    certificate: Certificate,
    spec: &CertificateSpec,
    settings: &AuditSettings,
) -> Result<AuditReport, RobustError> {
    let lp = Loop::from_taps(system, phi_xw, phi_xe, spec)?;
    let steps = settings.steps.unwrap_or(lp.horizon + 1);
    if steps > lp.horizon + 1 {
        return Err(RobustError::InvalidParameter {
            name: "steps",
            value: steps as f64,
            expected: "at most the number of closed-loop taps given",
        });
    }
    audit_loop(&lp, certificate, steps, settings)
}

fn audit_loop(
    lp: &Loop,
    certificate: Certificate,
    steps: usize,
    settings: &AuditSettings,
) -> Result<AuditReport, RobustError> {
    if steps < 2 {
        return Err(RobustError::InvalidParameter {
            name: "steps",
            value: steps as f64,
            expected: "at least 2",
        });
    }
    if settings.chains == 0 {
        return Err(RobustError::InvalidParameter {
            name: "chains",
            value: 0.0,
            expected: "at least 1",
        });
    }
    let gamma = certificate.gamma;
    let ratio = |worst_e: f64| {
        gamma.map(|g| {
            if g > 0.0 {
                worst_e / g
            } else if worst_e > 0.0 {
                f64::INFINITY
            } else {
                0.0
            }
        })
    };
    let (q, nw, p) = (lp.q, lp.nw, lp.p);
    let mut methods = Vec::new();

    // 1. Sign-aligned worst case, one target row at a time (in parallel).
    let aligned: Vec<(Outcome, Vec<f64>, Vec<f64>)> = (0..q)
        .into_par_iter()
        .map(|row| {
            let (w, e) = lp.aligned_signs(steps, row);
            let o = lp.run(steps, &Policy::Signs { w: &w, e: &e });
            (o, w, e)
        })
        .collect();
    let best_aligned = aligned
        .iter()
        .enumerate()
        .max_by(|a, b| a.1 .0.worst.total_cmp(&b.1 .0.worst).then(b.0.cmp(&a.0)))
        .map(|(i, _)| i)
        .unwrap_or(0);
    methods.push(MethodResult {
        name: "sign_aligned".into(),
        worst_found: aligned.iter().map(|a| a.0.worst).fold(0.0, f64::max),
        worst_error_ratio: ratio(aligned.iter().map(|a| a.0.worst_e).fold(0.0, f64::max)),
        escaped: aligned.iter().any(|a| a.0.escaped),
        evaluations: q,
    });

    // 2. Rank-one linear error functions e = R0 s + S s c'(x - x_d).
    let mut cases = Vec::new();
    for code in 0..(1usize << p) {
        let s: Vec<f64> = (0..p)
            .map(|j| if code >> j & 1 == 1 { -1.0 } else { 1.0 })
            .collect();
        for i in 0..q {
            for sigma in [1.0, -1.0] {
                cases.push((s.clone(), i, sigma));
            }
        }
    }
    let wfix: Vec<f64> = aligned[best_aligned].1.clone();
    let fb: Vec<Outcome> = cases
        .par_iter()
        .map(|(s, i, sigma)| {
            lp.run(
                steps,
                &Policy::Feedback {
                    s,
                    i: *i,
                    sigma: *sigma,
                    w: &wfix,
                },
            )
        })
        .collect();
    methods.push(MethodResult {
        name: "linear_feedback".into(),
        worst_found: fb.iter().map(|o| o.worst).fold(0.0, f64::max),
        worst_error_ratio: ratio(fb.iter().map(|o| o.worst_e).fold(0.0, f64::max)),
        escaped: fb.iter().any(|o| o.escaped),
        evaluations: fb.len(),
    });

    // 3. Seeded randomised local search over sign sequences.
    let (w0, e0) = (&aligned[best_aligned].1, &aligned[best_aligned].2);
    let chains: Vec<(Outcome, usize)> = (0..settings.chains)
        .into_par_iter()
        .map(|c| {
            let mut rng = ChaCha8Rng::seed_from_u64(splitmix(settings.seed ^ splitmix(c as u64)));
            let (mut w, mut e) = if c == 0 {
                (w0.clone(), e0.clone())
            } else {
                let w: Vec<f64> = (0..steps * nw)
                    .map(|_| if rng.random::<bool>() { 1.0 } else { -1.0 })
                    .collect();
                let e: Vec<f64> = (0..steps * p)
                    .map(|_| if rng.random::<bool>() { 1.0 } else { -1.0 })
                    .collect();
                (w, e)
            };
            let mut best = lp.run(steps, &Policy::Signs { w: &w, e: &e });
            let mut evals = 1;
            for _ in 0..settings.iterations {
                let len = 1 + rng.random_range(0..steps.min(32));
                let start = rng.random_range(0..steps);
                let (mut w2, mut e2) = (w.clone(), e.clone());
                let flip_w = rng.random::<bool>();
                let end = (start + len).min(steps);
                if flip_w && nw > 0 {
                    w2[start * nw..end * nw].iter_mut().for_each(|x| *x = -*x);
                } else {
                    e2[start * p..end * p].iter_mut().for_each(|x| *x = -*x);
                }
                let o = lp.run(steps, &Policy::Signs { w: &w2, e: &e2 });
                evals += 1;
                if o.worst > best.worst {
                    best = o;
                    w = w2;
                    e = e2;
                }
            }
            (best, evals)
        })
        .collect();
    methods.push(MethodResult {
        name: "random_search".into(),
        worst_found: chains.iter().map(|c| c.0.worst).fold(0.0, f64::max),
        worst_error_ratio: ratio(chains.iter().map(|c| c.0.worst_e).fold(0.0, f64::max)),
        escaped: chains.iter().any(|c| c.0.escaped),
        evaluations: chains.iter().map(|c| c.1).sum(),
    });

    let worst_found = methods.iter().map(|m| m.worst_found).fold(0.0, f64::max);
    let worst_error_ratio = gamma.map(|_| {
        methods
            .iter()
            .filter_map(|m| m.worst_error_ratio)
            .fold(0.0, f64::max)
    });
    let escaped = methods.iter().any(|m| m.escaped);
    let bound = certificate.radius_bound;
    let tol = settings.tolerance;
    let violation = match (bound, worst_error_ratio) {
        (Some(b), Some(er)) => worst_found > b * (1.0 + tol) + tol || er > 1.0 + tol || escaped,
        _ => false,
    };
    Ok(AuditReport {
        certified: certificate.verdict.is_certified(),
        gamma,
        bound,
        worst_found,
        worst_error_ratio,
        escaped,
        steps,
        methods,
        violation,
        certificate,
    })
}
