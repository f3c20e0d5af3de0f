//! A fast step of the SLS controller of an FIR response.
//!
//! Same recursion as [`crate::realize::FirController`] (tap `t` is the coefficient of
//! `z^-t`; `beta_j = 0` for `j <= 0`, `y_j = 0` for `j < 0`):
//!
//! ```text
//! u_k        =  D y_k + sum_{t=1..T} Phi_uw(t) beta_{k+1-t} + sum_{t=1..T} Phi_ue(t) y_{k-t}
//! beta_{k+1} = - sum_{t=2..T} Phi_xw(t) beta_{k+2-t} - sum_{t=1..T} Phi_xe(t) y_{k+1-t}
//! ```
//!
//! computed differently:
//!
//! * **Scalar channels.** Each entry `(i, j)` of each of the four responses is a scalar FIR
//!   filter over the taps; an entry that is exactly zero at every tap is dropped (an exact
//!   simplification, no threshold). For the 2-D double integrator the axes are independent and
//!   the synthesised responses are block diagonal, so half of the channels vanish
//!   ([`FastFirController::structure`] reports it); any other response runs through the same
//!   code with all its non-zero channels (the general path).
//! * **Contiguous histories.** The histories of every `beta` and `y` component are kept newest
//!   first in a sliding buffer of twice the window length (the window is shifted back once every
//!   window length, amortised one copy per step), so every channel is one contiguous dot product
//!   with the taps in natural order; the dot products use 4 independent accumulators so they
//!   vectorise.
//!
//! No allocation per step. The results equal `FirController`'s up to the rounding of a
//! differently ordered sum (tested).

use sightline_lti::Controller;

use crate::error::SlsError;
use crate::response::FirResponse;

/// One scalar FIR channel: `out[i] += sum_s taps[s] * hist_j[offset + s]`.
#[derive(Debug, Clone)]
struct Channel {
    out: usize,
    src: usize,
    offset: usize,
    taps: Vec<f64>,
}

/// A newest-first sliding history of one scalar signal: `window()[s]` is the value `s` steps ago.
#[derive(Debug, Clone)]
struct History {
    buf: Vec<f64>,
    pos: usize,
    len: usize,
}

impl History {
    fn new(len: usize) -> Self {
        Self {
            buf: vec![0.0; 2 * len + 1],
            pos: len + 1,
            len,
        }
    }
    #[inline]
    fn push(&mut self, v: f64) {
        if self.pos == 0 {
            let slack = self.buf.len() - self.len;
            self.buf.copy_within(0..self.len - 1, slack + 1);
            self.pos = slack + 1;
        }
        self.pos -= 1;
        self.buf[self.pos] = v;
    }
    #[inline]
    fn window(&self) -> &[f64] {
        &self.buf[self.pos..self.pos + self.len]
    }
    fn clear(&mut self) {
        self.buf.iter_mut().for_each(|v| *v = 0.0);
        self.pos = self.len + 1;
    }
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let mut ca = a.chunks_exact(4);
    let mut cb = b.chunks_exact(4);
    for (x, y) in (&mut ca).zip(&mut cb) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        s += x * y;
    }
    s
}

/// Which channels the response has (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ChannelStructure {
    /// Non-zero scalar channels kept.
    pub channels: usize,
    /// Channels of a dense response (`(m + n)(n + p)` minus the lag-0 ones).
    pub dense_channels: usize,
    /// `true` when every response is block diagonal over axes `[2a, 2a+1]` (states) and `a`
    /// (inputs, outputs): the two double-integrator axes are decoupled.
    pub axes_decoupled: bool,
}

/// The SLS controller of an FIR response with the fast step (module docs).
#[derive(Debug, Clone)]
pub struct FastFirController {
    n: usize,
    m: usize,
    p: usize,
    d: Vec<f64>,
    u_beta: Vec<Channel>,
    u_y: Vec<Channel>,
    b_beta: Vec<Channel>,
    b_y: Vec<Channel>,
    beta_hist: Vec<History>,
    y_hist: Vec<History>,
    next: Vec<f64>,
    structure: ChannelStructure,
}

fn channels(
    taps: &[sightline_lti::Mat],
    first: usize,
    last: usize,
    offset: usize,
    sign: f64,
    nonzero_pairs: &mut Vec<(usize, usize)>,
) -> Vec<Channel> {
    let (rows, cols) = taps[first].shape();
    let mut out = Vec::new();
    for i in 0..rows {
        for j in 0..cols {
            let seq: Vec<f64> = (first..=last).map(|t| sign * taps[t][(i, j)]).collect();
            if seq.iter().any(|&v| v != 0.0) {
                nonzero_pairs.push((i, j));
                out.push(Channel {
                    out: i,
                    src: j,
                    offset,
                    taps: seq,
                });
            }
        }
    }
    out
}

impl FastFirController {
    /// The controller of `resp` with zero initial state. Errors when the response has fewer
    /// than `T + 1` taps in some block, or `T < 2`.
    pub fn new(resp: &FirResponse) -> Result<Self, SlsError> {
        let (n, m, p, t) = (resp.n(), resp.m(), resp.p(), resp.horizon);
        if t < 2 {
            return Err(SlsError::InvalidParameter {
                what: "FIR horizon".into(),
                value: t as f64,
                expected: "at least 2 for the fast FIR step".into(),
            });
        }
        for (what, len) in [
            ("phi_xw taps", resp.phi_xw.len()),
            ("phi_xe taps", resp.phi_xe.len()),
            ("phi_uw taps", resp.phi_uw.len()),
            ("phi_ue taps", resp.phi_ue.len()),
        ] {
            if len != t + 1 {
                return Err(SlsError::DimensionMismatch {
                    what: what.into(),
                    expected: format!("T + 1 = {} taps", t + 1),
                    got_rows: len,
                    got_cols: 0,
                });
            }
        }
        let mut pairs_u = Vec::new();
        let mut pairs_x = Vec::new();
        let mut pairs_ue = Vec::new();
        let mut pairs_xe = Vec::new();
        // u: Phi_uw(s+1) against beta window [0..T); Phi_ue(s+1) against y window [1..T+1).
        let u_beta = channels(&resp.phi_uw, 1, t, 0, 1.0, &mut pairs_u);
        let u_y = channels(&resp.phi_ue, 1, t, 1, 1.0, &mut pairs_ue);
        // beta: -Phi_xw(s+2) against beta window [0..T-1); -Phi_xe(s+1) against y window [0..T).
        let b_beta = channels(&resp.phi_xw, 2, t, 0, -1.0, &mut pairs_x);
        let b_y = channels(&resp.phi_xe, 1, t, 0, -1.0, &mut pairs_xe);
        let d_vec: Vec<f64> = (0..m)
            .flat_map(|i| (0..p).map(move |j| (i, j)))
            .map(|(i, j)| resp.phi_ue[0][(i, j)])
            .collect();
        // Axis of a state (2a, 2a+1 -> a), of an input or output (a -> a).
        let state_axis = |i: usize| i / 2;
        let decoupled = n == 2 * m
            && p == m
            && pairs_u.iter().all(|&(i, j)| i == state_axis(j))
            && pairs_ue.iter().all(|&(i, j)| i == j)
            && pairs_x.iter().all(|&(i, j)| state_axis(i) == state_axis(j))
            && pairs_xe.iter().all(|&(i, j)| state_axis(i) == j)
            && (0..m).all(|i| (0..p).all(|j| i == j || resp.phi_ue[0][(i, j)] == 0.0));
        let structure = ChannelStructure {
            channels: u_beta.len() + u_y.len() + b_beta.len() + b_y.len(),
            dense_channels: m * n + m * p + n * n + n * p,
            axes_decoupled: decoupled,
        };
        Ok(Self {
            n,
            m,
            p,
            d: d_vec,
            u_beta,
            u_y,
            b_beta,
            b_y,
            beta_hist: (0..n).map(|_| History::new(t)).collect(),
            y_hist: (0..p).map(|_| History::new(t + 1)).collect(),
            next: vec![0.0; n],
            structure,
        })
    }

    /// The channel structure found.
    pub fn structure(&self) -> ChannelStructure {
        self.structure
    }
}

impl Controller for FastFirController {
    fn input_dim(&self) -> usize {
        self.m
    }
    fn output_dim(&self) -> usize {
        self.p
    }
    fn reset(&mut self) {
        self.beta_hist.iter_mut().for_each(History::clear);
        self.y_hist.iter_mut().for_each(History::clear);
    }
    #[inline]
    fn step(&mut self, y: &[f64], u: &mut [f64]) {
        for (h, &v) in self.y_hist.iter_mut().zip(y) {
            h.push(v);
        }
        for (i, ui) in u.iter_mut().enumerate().take(self.m) {
            let mut s = 0.0;
            for (j, yj) in y.iter().enumerate().take(self.p) {
                s += self.d[i * self.p + j] * yj;
            }
            *ui = s;
        }
        for c in &self.u_beta {
            u[c.out] += dot(&c.taps, &self.beta_hist[c.src].window()[c.offset..]);
        }
        for c in &self.u_y {
            u[c.out] += dot(&c.taps, &self.y_hist[c.src].window()[c.offset..]);
        }
        self.next.iter_mut().for_each(|v| *v = 0.0);
        for c in &self.b_beta {
            self.next[c.out] += dot(&c.taps, &self.beta_hist[c.src].window()[c.offset..]);
        }
        for c in &self.b_y {
            self.next[c.out] += dot(&c.taps, &self.y_hist[c.src].window()[c.offset..]);
        }
        for (h, &v) in self.beta_hist.iter_mut().zip(&self.next) {
            h.push(v);
        }
        let _ = self.n;
    }
}
