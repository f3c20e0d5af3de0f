//! Exploiting structure: a plant made of identical, independent subsystems.
//!
//! Nodes are states, inputs and outputs; `A`, `B`, `C` couple them, and so do the rows of every
//! block's left factor and the columns of every right factor. When the coupling graph splits into
//! components, achievability decouples, and setting the cross-component part of `Phi` to zero keeps
//! it achievable and lowers every norm in the problem (each entry of a block involves one
//! component only). When furthermore every component carries the same data (the same sub-matrices
//! of `A, B, C` and of every block), the problem is invariant under permuting components, so by
//! convexity a solution with the same response in every component is optimal: solving one
//! component suffices. The L1 norm of the whole is the L1 norm of a component (a max over rows);
//! the squared H2 norm is `K` times a component's.
//!
//! For the paper's 2D double integrator this halves the problem (two identical axes). When the
//! components differ, the program is still solved as one, but without the cross-component
//! entries of `Phi` (structural zeros), which keeps the KKT band narrow.

use crate::problem::Block;
use crate::response::FirResponse;
use sightline_lti::{Mat, StateSpace};

/// One component: its states, inputs and outputs (ascending indices into the full plant).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Group {
    pub states: Vec<usize>,
    pub inputs: Vec<usize>,
    pub outputs: Vec<usize>,
}

/// A plant and blocks reduced to one of `copies` identical components.
pub(crate) struct Reduction {
    pub groups: Vec<Group>,
    pub system: StateSpace,
    pub blocks: Vec<Block>,
}

impl Reduction {
    /// Number of identical copies.
    pub fn copies(&self) -> usize {
        self.groups.len()
    }

    /// Place a component response into every component of the full plant.
    pub fn expand(&self, r: &FirResponse, n: usize, m: usize, p: usize) -> FirResponse {
        let mut full = FirResponse::zeros(n, m, p, r.horizon, r.feedthrough);
        for g in &self.groups {
            for t in 0..=r.horizon {
                for (i, &si) in g.states.iter().enumerate() {
                    for (j, &sj) in g.states.iter().enumerate() {
                        full.phi_xw[t][(si, sj)] = r.phi_xw[t][(i, j)];
                    }
                    for (j, &oj) in g.outputs.iter().enumerate() {
                        full.phi_xe[t][(si, oj)] = r.phi_xe[t][(i, j)];
                    }
                }
                for (i, &ui) in g.inputs.iter().enumerate() {
                    for (j, &sj) in g.states.iter().enumerate() {
                        full.phi_uw[t][(ui, sj)] = r.phi_uw[t][(i, j)];
                    }
                    for (j, &oj) in g.outputs.iter().enumerate() {
                        full.phi_ue[t][(ui, oj)] = r.phi_ue[t][(i, j)];
                    }
                }
            }
        }
        full
    }
}

struct UnionFind(Vec<usize>);

impl UnionFind {
    fn find(&mut self, mut i: usize) -> usize {
        while self.0[i] != i {
            self.0[i] = self.0[self.0[i]];
            i = self.0[i];
        }
        i
    }
    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.0[ra.max(rb)] = ra.min(rb);
        }
    }
}

/// Components of the coupling graph, ordered by their smallest node.
pub(crate) fn components(sys: &StateSpace, blocks: &[&Block]) -> Vec<Group> {
    let (n, m, p) = (sys.n(), sys.m(), sys.p());
    // node ids: states 0..n, inputs n..n+m, outputs n+m..n+m+p
    let mut uf = UnionFind((0..n + m + p).collect());
    for i in 0..n {
        for j in 0..n {
            if sys.a()[(i, j)] != 0.0 {
                uf.union(i, j);
            }
        }
        for j in 0..m {
            if sys.b()[(i, j)] != 0.0 {
                uf.union(i, n + j);
            }
        }
    }
    for k in 0..p {
        for i in 0..n {
            if sys.c()[(k, i)] != 0.0 {
                uf.union(n + m + k, i);
            }
        }
    }
    // Full-response row index a: state a (a < n) or input a - n; column index b: state b or
    // output b - n.
    let row_node = |a: usize| a; // states and inputs are numbered alike
    let col_node = |b: usize| if b < n { b } else { n + m + (b - n) };
    for blk in blocks {
        for i in 0..blk.left.nrows() {
            let support: Vec<usize> = (0..n + m).filter(|&a| blk.left[(i, a)] != 0.0).collect();
            for w in support.windows(2) {
                uf.union(row_node(w[0]), row_node(w[1]));
            }
        }
        for j in 0..blk.right.ncols() {
            let support: Vec<usize> = (0..n + p).filter(|&b| blk.right[(b, j)] != 0.0).collect();
            for w in support.windows(2) {
                uf.union(col_node(w[0]), col_node(w[1]));
            }
        }
    }
    let mut roots: Vec<usize> = Vec::new();
    let mut groups: Vec<Group> = Vec::new();
    for node in 0..n + m + p {
        let r = uf.find(node);
        let gi = match roots.iter().position(|&x| x == r) {
            Some(gi) => gi,
            None => {
                roots.push(r);
                groups.push(Group {
                    states: vec![],
                    inputs: vec![],
                    outputs: vec![],
                });
                groups.len() - 1
            }
        };
        if node < n {
            groups[gi].states.push(node);
        } else if node < n + m {
            groups[gi].inputs.push(node - n);
        } else {
            groups[gi].outputs.push(node - n - m);
        }
    }
    groups
}

fn sub(m: &Mat, rows: &[usize], cols: &[usize]) -> Mat {
    Mat::from_fn(rows.len(), cols.len(), |i, j| m[(rows[i], cols[j])])
}

/// Restrict a block to a group: rows of `L` supported in the group, columns of `R` likewise.
fn restrict(blk: &Block, g: &Group, n: usize) -> Block {
    let row_idx: Vec<usize> = g
        .states
        .iter()
        .copied()
        .chain(g.inputs.iter().map(|&u| n + u))
        .collect();
    let col_idx: Vec<usize> = g
        .states
        .iter()
        .copied()
        .chain(g.outputs.iter().map(|&y| n + y))
        .collect();
    let rows: Vec<usize> = (0..blk.left.nrows())
        .filter(|&i| row_idx.iter().any(|&a| blk.left[(i, a)] != 0.0))
        .collect();
    let cols: Vec<usize> = (0..blk.right.ncols())
        .filter(|&j| col_idx.iter().any(|&b| blk.right[(b, j)] != 0.0))
        .collect();
    Block::new(
        blk.name.clone(),
        sub(&blk.left, &rows, &row_idx),
        sub(&blk.right, &col_idx, &cols),
    )
}

/// Reduce to one component when the plant and every block consist of `K >= 2` identical,
/// independent components; `None` otherwise.
pub(crate) fn identical_reduction(sys: &StateSpace, blocks: &[&Block]) -> Option<Reduction> {
    let groups = components(sys, blocks);
    if groups.len() < 2 {
        return None;
    }
    let g0 = &groups[0];
    // Every component must have states, inputs and outputs, in the same numbers.
    if g0.states.is_empty() || g0.inputs.is_empty() || g0.outputs.is_empty() {
        return None;
    }
    let n = sys.n();
    let data = |g: &Group| {
        (
            sub(sys.a(), &g.states, &g.states),
            sub(sys.b(), &g.states, &g.inputs),
            sub(sys.c(), &g.outputs, &g.states),
            blocks.iter().map(|b| restrict(b, g, n)).collect::<Vec<_>>(),
        )
    };
    let d0 = data(g0);
    for g in &groups[1..] {
        if g.states.len() != g0.states.len()
            || g.inputs.len() != g0.inputs.len()
            || g.outputs.len() != g0.outputs.len()
        {
            return None;
        }
        let d = data(g);
        if d.0 != d0.0 || d.1 != d0.1 || d.2 != d0.2 {
            return None;
        }
        for (b, b0) in d.3.iter().zip(&d0.3) {
            if b.left != b0.left || b.right != b0.right {
                return None;
            }
        }
    }
    // Every block must keep at least one row and column in a component.
    if d0
        .3
        .iter()
        .any(|b| b.left.nrows() == 0 || b.right.ncols() == 0)
    {
        return None;
    }
    let (a, b, c, blocks) = d0;
    let system = StateSpace::new(a, b, c, None).ok()?;
    Some(Reduction {
        groups,
        system,
        blocks,
    })
}

/// Entries `(a, b)` of the full response that can be nonzero at an optimum: those whose row
/// (state or input) and column (state or output) lie in the same independent component.
/// `None` when the coupling graph is connected (every entry may be needed).
pub(crate) fn component_mask(sys: &StateSpace, blocks: &[&Block]) -> Option<Vec<Vec<bool>>> {
    let groups = components(sys, blocks);
    if groups.len() < 2 {
        return None;
    }
    let (n, m, p) = (sys.n(), sys.m(), sys.p());
    let mut row_group = vec![0usize; n + m];
    let mut col_group = vec![0usize; n + p];
    for (gi, g) in groups.iter().enumerate() {
        for &s in &g.states {
            row_group[s] = gi;
            col_group[s] = gi;
        }
        for &u in &g.inputs {
            row_group[n + u] = gi;
        }
        for &y in &g.outputs {
            col_group[n + y] = gi;
        }
    }
    Some(
        (0..n + m)
            .map(|a| (0..n + p).map(|b| row_group[a] == col_group[b]).collect())
            .collect(),
    )
}
