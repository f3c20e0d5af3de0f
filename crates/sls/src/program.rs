//! The conic program behind every synthesis, built directly in sparse form for Clarabel.
//!
//! # Variables (ordered by tap, so the KKT matrix is banded)
//!
//! For each tap `t = 1..=T`: the entries of `Phi_xw(t)` (`n x n`), `Phi_xe(t)` (`n x p`),
//! `Phi_uw(t)` (`m x n`), `Phi_ue(t)` (`m x p`); with feedthrough also `D = Phi_ue(0)` at `t = 0`.
//! Then, still per tap, for every L1 norm `||L Phi R||_L1` in the problem: one absolute-value
//! variable `a_{t,i,j} >= |(L Phi(t) R)_ij|` per structurally nonzero entry and one running row
//! sum `s_{t,i}`. Blocks with one or two columns need no `a`: `|E_1| + |E_2| <= s_t - s_{t-1}` is
//! written as its four sign inequalities. Last come one epigraph variable `tau_k`
//! per norm and, for linear-fractional programs, the Charnes–Cooper scale `sigma`.
//!
//! # Constraints
//!
//! Equalities (achievability, see [`crate::response`]): `Phi_xw(1) = I`, `Phi_xe(1) = B D`,
//! `Phi_uw(1) = D C` and, for `t = 1..=T` with `Phi(T+1) = 0`,
//!
//! ```text
//! Phi_xw(t+1) = A Phi_xw(t) + B Phi_uw(t),  Phi_xe(t+1) = A Phi_xe(t) + B Phi_ue(t),
//! Phi_uw(t+1) = Phi_uw(t) A + Phi_ue(t) C.
//! ```
//!
//! The fourth family `Phi_xw(t+1) = Phi_xw(t) A + Phi_xe(t) C` is implied (its residual `R_t`
//! obeys `R_t = A R_{t-1}`, `R_0 = 0`, in exact arithmetic), so it is left out: redundant
//! equality rows only slow the interior-point method down. It is still checked after every
//! solve; since solver errors in the other families reach it through powers of `A`, a solve
//! whose check fails is repeated with the family imposed (`Program::redundant`).
//!
//! Entries shared by several norm rows (up to a positive factor: `(Phi_xe)_i` appears in
//! `||Phi_xe||` and, scaled by `gamma`, in the weighted response of the robust program) get a
//! single running sum of their absolute values, which each row adds at the end: the robust
//! program's KKT band shrinks by about a quarter, its factorisation cost by half.
//!
//! L1 norms are chained tap by tap instead of one long row over all taps:
//! `s_{t,i} >= s_{t-1,i} + sum_j a_{t,i,j}`, `a_{t,i,j} >= ±(L Phi(t) R)_ij`, `s_{T,i} <= tau`;
//! every row of the constraint matrix has a handful of entries.
//!
//! The squared H2 norm is the quadratic form `x' P x / 2` with `P = 2 sum_t c_{t,ij} c_{t,ij}'`,
//! block diagonal by tap.

use crate::problem::Block;
use clarabel::algebra::CscMatrix;
use sightline_lti::{Mat, StateSpace};

/// Sizes and variable offsets of the response variables.
#[derive(Debug, Clone)]
pub(crate) struct Layout {
    pub n: usize,
    pub m: usize,
    pub p: usize,
    pub horizon: usize,
    pub feedthrough: bool,
    /// Start of the response variables of tap `t` (`None` when the tap has none).
    pub tap_start: Vec<Option<usize>>,
    /// Offset of full-response entry `(a, b)` within a tap `t >= 1` (`None`: structurally zero).
    offset: Vec<Vec<Option<usize>>>,
    /// The same for tap 0, where only `D = Phi_ue(0)` may exist.
    offset0: Vec<Vec<Option<usize>>>,
    per_tap: usize,
    per_tap0: usize,
}

impl Layout {
    /// Layout where entry `(a, b)` of the full response exists iff `allowed(a, b)` (every entry
    /// when `allowed` is `None`). Within a tap the order is `Phi_xw, Phi_xe, Phi_uw, Phi_ue`,
    /// each row-major.
    pub fn new(
        n: usize,
        m: usize,
        p: usize,
        horizon: usize,
        feedthrough: bool,
        allowed: Option<&[Vec<bool>]>,
    ) -> Self {
        let ok = |a: usize, b: usize| allowed.is_none_or(|mask| mask[a][b]);
        let mut offset = vec![vec![None; n + p]; n + m];
        let mut offset0 = vec![vec![None; n + p]; n + m];
        let mut k = 0;
        let blocks = [
            (0..n, 0..n),
            (0..n, n..n + p),
            (n..n + m, 0..n),
            (n..n + m, n..n + p),
        ];
        for (rows, cols) in blocks.iter().cloned() {
            for a in rows {
                for b in cols.clone() {
                    if ok(a, b) {
                        offset[a][b] = Some(k);
                        k += 1;
                    }
                }
            }
        }
        let mut k0 = 0;
        if feedthrough {
            for (a, row) in offset0.iter_mut().enumerate().skip(n) {
                for (b, slot) in row.iter_mut().enumerate().skip(n) {
                    if ok(a, b) {
                        *slot = Some(k0);
                        k0 += 1;
                    }
                }
            }
        }
        Self {
            n,
            m,
            p,
            horizon,
            feedthrough,
            tap_start: vec![None; horizon + 1],
            offset,
            offset0,
            per_tap: k,
            per_tap0: k0,
        }
    }

    /// Number of response variables of tap `t`.
    pub fn tap_size(&self, t: usize) -> usize {
        if t == 0 {
            self.per_tap0
        } else {
            self.per_tap
        }
    }

    /// Variable of full-response entry `(a, b)` at tap `t` (`a < n+m`, `b < n+p`), or `None` if
    /// the entry is structurally zero.
    pub fn var(&self, t: usize, a: usize, b: usize) -> Option<usize> {
        if a >= self.n + self.m || b >= self.n + self.p {
            return None;
        }
        let base = self.tap_start[t]?;
        let off = if t == 0 {
            self.offset0[a][b]
        } else {
            self.offset[a][b]
        }?;
        Some(base + off)
    }
}

/// Blocks with at most this many columns bound each row's absolute sum by `2^cols` sign
/// inequalities instead of one auxiliary variable per entry.
const DIRECT_MAX_COLS: usize = 2;

/// A shared entry of a norm row: `(atom index, positive scale)`, `None` when not shared.
type AtomRef = Option<(usize, f64)>;

/// Sparse linear expression `sum coef * x[var]`.
pub(crate) type Expr = Vec<(usize, f64)>;

/// Coefficients of entry `(i, j)` of `L Phi R` in terms of full-response entries `(a, b)`.
pub(crate) fn entry_pattern(block: &Block) -> Vec<Vec<Vec<(usize, usize, f64)>>> {
    let (l, r) = (&block.left, &block.right);
    let mut out = vec![vec![Vec::new(); r.ncols()]; l.nrows()];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            for a in 0..l.ncols() {
                let la = l[(i, a)];
                if la == 0.0 {
                    continue;
                }
                for b in 0..r.nrows() {
                    let rb = r[(b, j)];
                    if rb != 0.0 {
                        cell.push((a, b, la * rb));
                    }
                }
            }
        }
    }
    out
}

/// Map an entry pattern to variables of tap `t` (empty when structurally zero).
fn entry_expr(layout: &Layout, pattern: &[(usize, usize, f64)], t: usize) -> Expr {
    pattern
        .iter()
        .filter_map(|&(a, b, c)| layout.var(t, a, b).map(|v| (v, c)))
        .collect()
}

/// A linear inequality over norm epigraphs: `sum coef_k tau_k + sigma_coef * sigma <= rhs`.
#[derive(Debug, Clone)]
pub(crate) struct EpigraphRow {
    pub terms: Vec<(usize, f64)>,
    pub sigma_coef: f64,
    pub rhs: f64,
}

/// What the program minimises.
#[derive(Debug, Clone)]
pub(crate) enum ProgramObjective {
    /// `sum coef_k tau_k + sigma_coef * sigma`.
    Linear {
        terms: Vec<(usize, f64)>,
        sigma_coef: f64,
    },
    /// Squared H2 norm of a block (plus nothing else).
    H2Squared(Block),
}

/// A program over system responses: achievability + L1 epigraphs + linear rows on epigraphs.
#[derive(Debug, Clone)]
pub(crate) struct Program {
    pub norms: Vec<Block>,
    pub rows: Vec<EpigraphRow>,
    pub objective: ProgramObjective,
    /// Also impose the implied family `Phi_xw(t+1) = Phi_xw(t) A + Phi_xe(t) C`. It is redundant
    /// in exact arithmetic, but its residual is the sum of the other families' residuals
    /// propagated by powers of `A`; for marginally stable or unstable `A` and long horizons
    /// that amplification can exceed the verification tolerance, and imposing it directly fixes
    /// that (at some cost in speed).
    pub redundant: bool,
    /// Charnes–Cooper form: all affine constants (the `I` in `Phi_xw(1) = I`) are multiplied by
    /// a variable `sigma >= 0`.
    pub homogeneous: bool,
    /// Which full-response entries `(a, b)` exist (`None`: all). Entries coupling different
    /// independent subsystems are structurally zero at an optimum (see the `structure` module)
    /// and are left out.
    pub mask: Option<Vec<Vec<bool>>>,
}

/// Conic data ready for Clarabel plus the variable map.
pub(crate) struct ConicData {
    pub p: CscMatrix<f64>,
    pub q: Vec<f64>,
    pub a: CscMatrix<f64>,
    pub b: Vec<f64>,
    pub n_eq: usize,
    pub n_ineq: usize,
    pub layout: Layout,
    pub sigma: Option<usize>,
}

#[derive(Default)]
struct Rows {
    trip: Vec<(usize, usize, f64)>,
    rhs: Vec<f64>,
}

impl Rows {
    fn push(&mut self, expr: &[(usize, f64)], rhs: f64) {
        let r = self.rhs.len();
        for &(v, c) in expr {
            if c != 0.0 {
                self.trip.push((r, v, c));
            }
        }
        self.rhs.push(rhs);
    }
}

/// Sort `(row, col, value)` triplets by column then row, sum duplicates, drop zeros.
pub(crate) fn to_csc(
    nrows: usize,
    ncols: usize,
    mut trip: Vec<(usize, usize, f64)>,
) -> CscMatrix<f64> {
    trip.sort_unstable_by_key(|&(r, c, _)| (c, r));
    let mut colptr = vec![0usize; ncols + 1];
    let mut rowval = Vec::with_capacity(trip.len());
    let mut nzval: Vec<f64> = Vec::with_capacity(trip.len());
    let mut last: Option<(usize, usize)> = None;
    for (r, c, v) in trip {
        if last == Some((r, c)) {
            *nzval.last_mut().expect("a previous entry exists") += v;
            continue;
        }
        last = Some((r, c));
        rowval.push(r);
        nzval.push(v);
        colptr[c + 1] += 1;
    }
    for c in 0..ncols {
        colptr[c + 1] += colptr[c];
    }
    CscMatrix::new(nrows, ncols, colptr, rowval, nzval)
}

/// Build the conic data of `prog` for plant `sys`.
pub(crate) fn build(
    sys: &StateSpace,
    horizon: usize,
    feedthrough: bool,
    prog: &Program,
) -> ConicData {
    let (n, m, p) = (sys.n(), sys.m(), sys.p());
    let (a_mat, b_mat, c_mat) = (sys.a(), sys.b(), sys.c());
    let t_max = horizon;
    let patterns: Vec<_> = prog.norms.iter().map(entry_pattern).collect();

    // ---- shared entries ----
    // An entry expression that appears (up to a positive factor) in two or more norm rows, such
    // as `(Phi_xe)_i` in both `||Phi_xe||` and the weighted response, gets one running sum of
    // its absolute values ("atom"), and each row adds `scale * atom` at the end instead of
    // chaining the entry again. Fewer rows and variables per tap shrink the KKT band.
    let mut atoms: Vec<Vec<(usize, usize, f64)>> = Vec::new();
    // entry_atom[k][i][j] = Some((atom, scale)) for entries of shared atoms
    let mut entry_atom: Vec<Vec<Vec<AtomRef>>> = Vec::with_capacity(patterns.len());
    let mut refs: Vec<std::collections::BTreeSet<(usize, usize)>> = Vec::new();
    for (k, pat) in patterns.iter().enumerate() {
        let mut rows_k = Vec::with_capacity(pat.len());
        for (i, row) in pat.iter().enumerate() {
            let mut cells = Vec::with_capacity(row.len());
            for cell in row {
                let Some(&(_, _, c0)) = cell.first() else {
                    cells.push(None);
                    continue;
                };
                let normalized: Vec<(usize, usize, f64)> =
                    cell.iter().map(|&(a, b, c)| (a, b, c / c0)).collect();
                let same = |x: &Vec<(usize, usize, f64)>| {
                    x.len() == normalized.len()
                        && x.iter().zip(&normalized).all(|(p, q)| {
                            p.0 == q.0
                                && p.1 == q.1
                                && (p.2 - q.2).abs() <= 1e-12 * p.2.abs().max(1.0)
                        })
                };
                let id = match atoms.iter().position(same) {
                    Some(id) => id,
                    None => {
                        atoms.push(normalized);
                        refs.push(Default::default());
                        atoms.len() - 1
                    }
                };
                refs[id].insert((k, i));
                cells.push(Some((id, c0.abs())));
            }
            rows_k.push(cells);
        }
        entry_atom.push(rows_k);
    }
    let shared: Vec<bool> = refs.iter().map(|r| r.len() >= 2).collect();
    for rows_k in entry_atom.iter_mut() {
        for cells in rows_k.iter_mut() {
            for cell in cells.iter_mut() {
                if cell.is_some_and(|(id, _)| !shared[id]) {
                    *cell = None;
                }
            }
        }
    }
    // Columns of each row handled by the row's own chain, and whether that chain bounds the
    // absolute sum directly by sign inequalities.
    let own_cols: Vec<Vec<Vec<usize>>> = patterns
        .iter()
        .enumerate()
        .map(|(k, pat)| {
            pat.iter()
                .enumerate()
                .map(|(i, row)| {
                    (0..row.len())
                        .filter(|&j| !row[j].is_empty() && entry_atom[k][i][j].is_none())
                        .collect()
                })
                .collect()
        })
        .collect();

    // ---- variable allocation, tap by tap ----
    let mut nvar = 0usize;
    let mut tap_start = vec![None; t_max + 1];
    // abs_var[k][t][i][j], psum_var[k][t][i], atom_var[atom][t]
    let mut abs_var: Vec<Vec<Vec<Vec<Option<usize>>>>> = Vec::with_capacity(prog.norms.len());
    let mut psum_var: Vec<Vec<Vec<Option<usize>>>> = Vec::with_capacity(prog.norms.len());
    for blk in &prog.norms {
        abs_var.push(vec![vec![vec![None; blk.cols()]; blk.rows()]; t_max + 1]);
        psum_var.push(vec![vec![None; blk.rows()]; t_max + 1]);
    }
    let mut atom_var: Vec<Vec<Option<usize>>> = vec![vec![None; t_max + 1]; atoms.len()];
    let mut layout = Layout::new(n, m, p, horizon, feedthrough, prog.mask.as_deref());
    for t in 0..=t_max {
        let count = layout.tap_size(t);
        if count > 0 {
            tap_start[t] = Some(nvar);
            nvar += count;
        }
        layout.tap_start[t] = tap_start[t];
        for (id, pat) in atoms.iter().enumerate() {
            if shared[id] && !entry_expr(&layout, pat, t).is_empty() {
                atom_var[id][t] = Some(nvar);
                nvar += 1;
            }
        }
        for (k, pat) in patterns.iter().enumerate() {
            for (i, row) in pat.iter().enumerate() {
                let direct = own_cols[k][i].len() <= DIRECT_MAX_COLS;
                let mut any = false;
                for &j in &own_cols[k][i] {
                    if entry_expr(&layout, &row[j], t).is_empty() {
                        continue;
                    }
                    any = true;
                    if !direct {
                        abs_var[k][t][i][j] = Some(nvar);
                        nvar += 1;
                    }
                }
                if any {
                    psum_var[k][t][i] = Some(nvar);
                    nvar += 1;
                }
            }
        }
    }
    let tau: Vec<usize> = (0..prog.norms.len()).map(|k| nvar + k).collect();
    nvar += prog.norms.len();
    let sigma = if prog.homogeneous {
        nvar += 1;
        Some(nvar - 1)
    } else {
        None
    };

    // ---- equality rows ----
    let mut eq = Rows::default();
    // `rhs` constants become `-rhs * sigma` in homogeneous form.
    let push_eq = |eq: &mut Rows, mut expr: Expr, rhs: f64| {
        if let Some(s) = sigma {
            if rhs != 0.0 {
                expr.push((s, -rhs));
            }
            eq.push(&expr, 0.0);
        } else {
            eq.push(&expr, rhs);
        }
    };
    let v = |t: usize, a: usize, b: usize| layout.var(t, a, b);
    // Base taps.
    for i in 0..n {
        for j in 0..n {
            // Cross-component entries do not exist (they are zero, and so is the right side).
            if let Some(x) = v(1, i, j) {
                push_eq(&mut eq, vec![(x, 1.0)], if i == j { 1.0 } else { 0.0 });
            }
        }
    }
    for i in 0..n {
        for j in 0..p {
            let Some(x) = v(1, i, n + j) else { continue };
            let mut e = vec![(x, 1.0)];
            if feedthrough {
                for l in 0..m {
                    let bil = b_mat[(i, l)];
                    if bil != 0.0 {
                        e.extend(v(0, n + l, n + j).map(|x| (x, -bil)));
                    }
                }
            }
            push_eq(&mut eq, e, 0.0);
        }
    }
    for i in 0..m {
        for j in 0..n {
            let Some(x) = v(1, n + i, j) else { continue };
            let mut e = vec![(x, 1.0)];
            if feedthrough {
                for l in 0..p {
                    let clj = c_mat[(l, j)];
                    if clj != 0.0 {
                        e.extend(v(0, n + i, n + l).map(|x| (x, -clj)));
                    }
                }
            }
            push_eq(&mut eq, e, 0.0);
        }
    }
    // Recursions t -> t+1 (the tap T+1 is zero).
    for t in 1..=t_max {
        let nxt = |a: usize, b: usize| if t < t_max { v(t + 1, a, b) } else { None };
        // Phi_x?(t+1) = A Phi_x?(t) + B Phi_u?(t), for the w columns (0..n) and e columns (n..n+p).
        for i in 0..n {
            for col in 0..n + p {
                let mut e: Expr = Vec::new();
                if let Some(x) = nxt(i, col) {
                    e.push((x, 1.0));
                }
                for l in 0..n {
                    let c = a_mat[(i, l)];
                    if c != 0.0 {
                        e.extend(v(t, l, col).map(|x| (x, -c)));
                    }
                }
                for l in 0..m {
                    let c = b_mat[(i, l)];
                    if c != 0.0 {
                        e.extend(v(t, n + l, col).map(|x| (x, -c)));
                    }
                }
                if !e.is_empty() {
                    push_eq(&mut eq, e, 0.0);
                }
            }
        }
        // Phi_uw(t+1) = Phi_uw(t) A + Phi_ue(t) C (full-response rows n..n+m); with
        // `redundant`, also Phi_xw(t+1) = Phi_xw(t) A + Phi_xe(t) C (rows 0..n).
        let first_row = if prog.redundant { 0 } else { n };
        for a_row in first_row..n + m {
            for j in 0..n {
                let mut e: Expr = Vec::new();
                if let Some(x) = nxt(a_row, j) {
                    e.push((x, 1.0));
                }
                for l in 0..n {
                    let c = a_mat[(l, j)];
                    if c != 0.0 {
                        e.extend(v(t, a_row, l).map(|x| (x, -c)));
                    }
                }
                for l in 0..p {
                    let c = c_mat[(l, j)];
                    if c != 0.0 {
                        e.extend(v(t, a_row, n + l).map(|x| (x, -c)));
                    }
                }
                if !e.is_empty() {
                    push_eq(&mut eq, e, 0.0);
                }
            }
        }
    }

    // ---- inequality rows (L1 epigraph chains, epigraph rows) ----
    let mut ineq = Rows::default();
    // Atom chains: s_t >= s_{t-1} + |E(t)|.
    let mut atom_final: Vec<Option<usize>> = vec![None; atoms.len()];
    for (id, pat) in atoms.iter().enumerate() {
        let mut prev: Option<usize> = None;
        for (t, var) in atom_var[id].iter().enumerate() {
            let Some(s) = *var else { continue };
            let e = entry_expr(&layout, pat, t);
            for sg in [1.0, -1.0] {
                let mut row: Expr = vec![(s, -1.0)];
                if let Some(pv) = prev {
                    row.push((pv, 1.0));
                }
                row.extend(e.iter().map(|&(v, c)| (v, sg * c)));
                ineq.push(&row, 0.0);
            }
            prev = Some(s);
        }
        atom_final[id] = prev;
    }
    for (k, pat) in patterns.iter().enumerate() {
        for i in 0..prog.norms[k].rows() {
            let direct = own_cols[k][i].len() <= DIRECT_MAX_COLS;
            let mut prev: Option<usize> = None;
            for t in 0..=t_max {
                let Some(s) = psum_var[k][t][i] else { continue };
                let mut chain: Expr = vec![(s, -1.0)];
                if let Some(pv) = prev {
                    chain.push((pv, 1.0));
                }
                let exprs: Vec<(usize, Expr)> = own_cols[k][i]
                    .iter()
                    .map(|&j| (j, entry_expr(&layout, &pat[i][j], t)))
                    .filter(|(_, e)| !e.is_empty())
                    .collect();
                if direct {
                    // prev + sum_j sign_j E_j - s <= 0 for every sign pattern: exactly
                    // |E_1| + ... + |E_c| <= s - prev without auxiliary variables.
                    for signs in 0..(1usize << exprs.len()) {
                        let mut row = chain.clone();
                        for (jj, (_, e)) in exprs.iter().enumerate() {
                            let sg = if signs >> jj & 1 == 1 { -1.0 } else { 1.0 };
                            row.extend(e.iter().map(|&(v, c)| (v, sg * c)));
                        }
                        ineq.push(&row, 0.0);
                    }
                } else {
                    for (j, expr) in &exprs {
                        let a = abs_var[k][t][i][*j].expect("allocated with the entry");
                        let mut plus: Expr = expr.clone();
                        plus.push((a, -1.0));
                        ineq.push(&plus, 0.0);
                        let mut minus: Expr = expr.iter().map(|&(v, c)| (v, -c)).collect();
                        minus.push((a, -1.0));
                        ineq.push(&minus, 0.0);
                        chain.push((a, 1.0));
                    }
                    ineq.push(&chain, 0.0);
                }
                prev = Some(s);
            }
            // row total = own chain + sum of scaled shared atoms <= tau_k
            let mut total: Expr = Vec::new();
            if let Some(pv) = prev {
                total.push((pv, 1.0));
            }
            for cell in &entry_atom[k][i] {
                if let Some((id, scale)) = *cell {
                    if let Some(f) = atom_final[id] {
                        total.push((f, scale));
                    }
                }
            }
            if !total.is_empty() {
                total.push((tau[k], -1.0));
                ineq.push(&total, 0.0);
            }
        }
        // tau_k >= 0 (it is implied when the block has a nonzero row; this keeps an all-zero
        // block bounded).
        ineq.push(&[(tau[k], -1.0)], 0.0);
    }
    for row in &prog.rows {
        let mut e: Expr = row.terms.iter().map(|&(k, c)| (tau[k], c)).collect();
        let mut rhs = row.rhs;
        if let Some(s) = sigma {
            e.push((s, row.sigma_coef));
        } else {
            rhs -= row.sigma_coef;
        }
        ineq.push(&e, rhs);
    }
    if let Some(s) = sigma {
        ineq.push(&[(s, -1.0)], 0.0);
    }

    // ---- objective ----
    let mut q = vec![0.0; nvar];
    let mut ptrip: Vec<(usize, usize, f64)> = Vec::new();
    match &prog.objective {
        ProgramObjective::Linear { terms, sigma_coef } => {
            for &(k, c) in terms {
                q[tau[k]] += c;
            }
            if let Some(s) = sigma {
                q[s] += sigma_coef;
            }
        }
        ProgramObjective::H2Squared(block) => {
            let pat = entry_pattern(block);
            for t in 0..=t_max {
                for row in &pat {
                    for cell in row {
                        let e = entry_expr(&layout, cell, t);
                        for &(v1, c1) in &e {
                            for &(v2, c2) in &e {
                                if v1 <= v2 {
                                    ptrip.push((v1, v2, 2.0 * c1 * c2));
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    let n_eq = eq.rhs.len();
    let n_ineq = ineq.rhs.len();
    let mut trip = eq.trip;
    trip.extend(ineq.trip.into_iter().map(|(r, c, v)| (r + n_eq, c, v)));
    let mut b = eq.rhs;
    b.extend(ineq.rhs);
    ConicData {
        p: to_csc(nvar, nvar, ptrip),
        q,
        a: to_csc(n_eq + n_ineq, nvar, trip),
        b,
        n_eq,
        n_ineq,
        layout,
        sigma,
    }
}

/// Read the system response out of a solution vector (dividing by `scale`).
pub(crate) fn extract(layout: &Layout, x: &[f64], scale: f64) -> crate::FirResponse {
    let (n, m, p) = (layout.n, layout.m, layout.p);
    let mut r = crate::FirResponse::zeros(n, m, p, layout.horizon, layout.feedthrough);
    for t in 0..=layout.horizon {
        let mut full = Mat::zeros(n + m, n + p);
        for a in 0..n + m {
            for b in 0..n + p {
                if let Some(v) = layout.var(t, a, b) {
                    full[(a, b)] = x[v] / scale;
                }
            }
        }
        r.phi_xw[t] = full.view((0, 0), (n, n)).into_owned();
        r.phi_xe[t] = full.view((0, n), (n, p)).into_owned();
        r.phi_uw[t] = full.view((n, 0), (m, n)).into_owned();
        r.phi_ue[t] = full.view((n, n), (m, p)).into_owned();
    }
    r
}
