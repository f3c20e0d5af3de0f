//! Nearest-neighbour and radius queries over a fixed set of points in `R^n`, in any [`Norm`].
//!
//! Backed by `kiddo`'s immutable k-d tree (which has the Chebyshev, Euclidean and Manhattan
//! metrics) for dimensions `1..=MAX_TREE_DIM`; kiddo's dimension is a compile-time constant, so
//! the tree is instantiated per dimension. Above that dimension the index falls back to a linear
//! scan (k-d trees lose their advantage there anyway).
//!
//! Distances reported are always recomputed with [`Norm::dist`], and radius queries ask the tree
//! for a slightly inflated radius and then filter with [`Norm::dist`], so results agree exactly
//! with a brute-force scan using the same distance function (no point lost to the rounding of
//! squared distances).

use kiddo::{Chebyshev, ImmutableKdTree, Manhattan, SquaredEuclidean};
use serde::{Deserialize, Serialize};

use crate::error::RobustError;
use crate::norm::Norm;

/// Largest dimension served by a k-d tree; larger dimensions use a linear scan.
pub const MAX_TREE_DIM: usize = 10;

/// Coordinates must be below this in magnitude (kiddo reserves `f64::MAX` as a sentinel).
const MAX_COORD: f64 = 1e300;

/// A point of the index found by a query.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Neighbour {
    /// Index of the point in the order given at construction.
    pub index: usize,
    /// Its distance to the query point, `Norm::dist`.
    pub distance: f64,
}

macro_rules! trees {
    ($($k:literal => $v:ident),* $(,)?) => {
        #[derive(Clone)]
        enum Tree {
            $($v(std::sync::Arc<ImmutableKdTree<f64, $k>>),)*
            Linear,
        }

        impl Tree {
            fn build(points: &[f64], dim: usize) -> Result<Tree, RobustError> {
                match dim {
                    $($k => {
                        let pts: Vec<[f64; $k]> = points
                            .chunks_exact($k)
                            .map(|c| std::array::from_fn(|i| c[i]))
                            .collect();
                        let t = ImmutableKdTree::<f64, $k>::new_from_slice(&pts)
                            .map_err(|e| RobustError::Index { detail: e.to_string() })?;
                        Ok(Tree::$v(std::sync::Arc::new(t)))
                    })*
                    _ => Ok(Tree::Linear),
                }
            }

            /// Index of a nearest point (`None` for the linear fallback).
            fn nearest(&self, x: &[f64], norm: Norm) -> Option<usize> {
                match self {
                    $(Tree::$v(t) => {
                        let q: [f64; $k] = std::array::from_fn(|i| x[i]);
                        let item = match norm {
                            Norm::Inf => t.query(&q).nearest_one::<Chebyshev<f64>>().execute().item,
                            Norm::Two => t.query(&q).nearest_one::<SquaredEuclidean<f64>>().execute().item,
                            Norm::One => t.query(&q).nearest_one::<Manhattan<f64>>().execute().item,
                        };
                        Some(item as usize)
                    })*
                    Tree::Linear => None,
                }
            }

            /// Indices of candidate points within `radius` (a superset of the exact answer,
            /// `None` for the linear fallback).
            fn within(&self, x: &[f64], radius: f64, norm: Norm) -> Option<Vec<usize>> {
                // Inflate so that rounding in the tree's metric never drops a point that is
                // within `radius` by `Norm::dist`; the caller filters exactly.
                let rr = radius * (1.0 + 1e-9) + 1e-300;
                match self {
                    $(Tree::$v(t) => {
                        let q: [f64; $k] = std::array::from_fn(|i| x[i]);
                        let items: Vec<usize> = match norm {
                            Norm::Inf => t.query(&q).within::<Chebyshev<f64>>(rr).unsorted().execute()
                                .into_iter().map(|r| r.item as usize).collect(),
                            Norm::Two => t.query(&q).within::<SquaredEuclidean<f64>>(rr * rr).unsorted().execute()
                                .into_iter().map(|r| r.item as usize).collect(),
                            Norm::One => t.query(&q).within::<Manhattan<f64>>(rr).unsorted().execute()
                                .into_iter().map(|r| r.item as usize).collect(),
                        };
                        Some(items)
                    })*
                    Tree::Linear => None,
                }
            }
        }
    };
}

trees!(1 => D1, 2 => D2, 3 => D3, 4 => D4, 5 => D5, 6 => D6, 7 => D7, 8 => D8, 9 => D9, 10 => D10);

/// A static spatial index over `len` points of dimension `dim` (row-major storage), answering
/// nearest-point and radius queries in a fixed [`Norm`].
#[derive(Clone)]
pub struct PointIndex {
    dim: usize,
    norm: Norm,
    points: Vec<f64>,
    tree: Tree,
}

impl std::fmt::Debug for PointIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PointIndex")
            .field("dim", &self.dim)
            .field("len", &self.len())
            .field("norm", &self.norm)
            .field("tree", &!matches!(self.tree, Tree::Linear))
            .finish()
    }
}

impl PointIndex {
    /// Build the index over `points` (row-major, `points.len() = len * dim`).
    ///
    /// Errors when `dim = 0`, `points` is empty or not a multiple of `dim`, or a coordinate is not
    /// finite or has magnitude `>= 1e300`.
    pub fn new(points: Vec<f64>, dim: usize, norm: Norm) -> Result<PointIndex, RobustError> {
        if dim == 0 {
            return Err(RobustError::DimensionMismatch {
                what: "index point dimension",
                expected: 1,
                got: 0,
            });
        }
        if points.is_empty() {
            return Err(RobustError::Empty {
                what: "point set",
                fix: "give at least one point",
            });
        }
        if !points.len().is_multiple_of(dim) {
            return Err(RobustError::DimensionMismatch {
                what: "flat point buffer length (multiple of dim)",
                expected: points.len().div_ceil(dim) * dim,
                got: points.len(),
            });
        }
        if let Some(pos) = points
            .iter()
            .position(|v| !(v.is_finite() && v.abs() < MAX_COORD))
        {
            return Err(RobustError::NonFiniteSample {
                what: "indexed point (|coordinate| < 1e300 required)",
                index: pos / dim,
                component: pos % dim,
                value: points[pos],
            });
        }
        if points.len() / dim > u32::MAX as usize {
            return Err(RobustError::Index {
                detail: format!("{} points exceed u32 item ids", points.len() / dim),
            });
        }
        let tree = Tree::build(&points, dim)?;
        Ok(PointIndex {
            dim,
            norm,
            points,
            tree,
        })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len() / self.dim
    }

    /// Always `false` (construction rejects empty sets).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Point dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The norm used for distances.
    pub fn norm(&self) -> Norm {
        self.norm
    }

    /// Point `i` (panics if `i >= len`, like slice indexing).
    pub fn point(&self, i: usize) -> &[f64] {
        &self.points[i * self.dim..(i + 1) * self.dim]
    }

    fn check_query(&self, x: &[f64]) -> Result<(), RobustError> {
        if x.len() != self.dim {
            return Err(RobustError::DimensionMismatch {
                what: "query point",
                expected: self.dim,
                got: x.len(),
            });
        }
        if let Some(c) = x
            .iter()
            .position(|v| !(v.is_finite() && v.abs() < MAX_COORD))
        {
            return Err(RobustError::NonFiniteSample {
                what: "query point",
                index: 0,
                component: c,
                value: x[c],
            });
        }
        Ok(())
    }

    /// A nearest point to `x`: `argmin_i ||x - x_i||`. Among exactly tied points any one may be
    /// returned (the distance is the same).
    pub fn nearest(&self, x: &[f64]) -> Result<Neighbour, RobustError> {
        self.check_query(x)?;
        let index = match self.tree.nearest(x, self.norm) {
            Some(i) => i,
            None => {
                let mut best = (0, f64::INFINITY);
                for i in 0..self.len() {
                    let d = self.norm.dist(x, self.point(i));
                    if d < best.1 {
                        best = (i, d);
                    }
                }
                best.0
            }
        };
        Ok(Neighbour {
            index,
            distance: self.norm.dist(x, self.point(index)),
        })
    }

    /// All points with `||x - x_i|| <= radius`, sorted by distance, ties by index.
    ///
    /// Errors on a bad query point or a `radius` that is negative or not finite.
    pub fn within(&self, x: &[f64], radius: f64) -> Result<Vec<Neighbour>, RobustError> {
        self.check_query(x)?;
        crate::error::check_nonneg("radius", radius)?;
        let candidates = self
            .tree
            .within(x, radius, self.norm)
            .unwrap_or_else(|| (0..self.len()).collect());
        let mut out: Vec<Neighbour> = candidates
            .into_iter()
            .map(|index| Neighbour {
                index,
                distance: self.norm.dist(x, self.point(index)),
            })
            .filter(|n| n.distance <= radius)
            .collect();
        out.sort_by(|a, b| {
            a.distance
                .total_cmp(&b.distance)
                .then(a.index.cmp(&b.index))
        });
        Ok(out)
    }

    /// Visit every point within `radius` of `x` (unordered), without allocating a sorted list.
    pub(crate) fn for_each_within(&self, x: &[f64], radius: f64, mut f: impl FnMut(usize, f64)) {
        match self.tree.within(x, radius, self.norm) {
            Some(c) => {
                for i in c {
                    let d = self.norm.dist(x, self.point(i));
                    if d <= radius {
                        f(i, d);
                    }
                }
            }
            None => {
                for i in 0..self.len() {
                    let d = self.norm.dist(x, self.point(i));
                    if d <= radius {
                        f(i, d);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn index_is_send_sync() {
        fn check<T: Send + Sync>() {}
        check::<super::PointIndex>();
    }
}
