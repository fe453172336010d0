//! Nearest-neighbour search for the sampling planners: kiddo's bucketed k-d tree for 1–12
//! dimensions (a const generic there, picked at run time here), a plain incremental k-d tree
//! (split axis cycling with depth) above that.
//!
//! Measured (issue 18, 2026-12-25, `cargo run --release` of a scratch harness; an RRT's
//! pattern, one insert then the nearest of a new uniform sample, the same answers from all),
//! µs per step:
//!
//! | points, dims | hand-written tree | kiddo 5.3 | kiddo 6.3 | rstar 0.12 |
//! |---|---|---|---|---|
//! | 10³, 6 | 3.2–3.6 | 0.55–0.58 | 0.58–0.68 | 10–12 |
//! | 10⁴, 6 | 9.6–10.2 | 0.97–0.99 | 1.1 | 25 |
//! | 5·10⁴, 6 | 20–23 | 1.5 | 1.6 | 47–55 |
//! | 10³, 7 | 4.1–4.4 | 0.67–0.68 | 0.80–0.82 | 12–14 |
//! | 10⁴, 7 | 15–16 | 1.4–1.5 | 1.6 | 28–40 |
//! | 5·10⁴, 7 | 36–39 | 2.4–2.5 | 2.7–2.8 | 60–88 |
//!
//! kiddo 5 (without its default features) is the fastest and the leanest: kiddo 6 adds
//! `tracing` and a second `syn`; rstar (already in the tree through parry) pays for its R*
//! insertion. kiddo 5 panics on the 33rd insert of one exact point (a full leaf of identical
//! points cannot be split) and on a NaN coordinate, so [`KdTree`] keeps each exact point once
//! (a repeat is answered by its first index, the tie rule of the search) and rejects
//! non-finite points.

use std::collections::HashMap;

use foldhash::fast::FixedState;
use kiddo::float::kdtree::KdTree as Kiddo;
use kiddo::SquaredEuclidean;

use crate::error::{PlanError, Result};

/// Dimensions served by kiddo (each one a monomorphised tree); above, the plain tree.
pub const KIDDO_MAX_DIM: usize = 12;

/// kiddo's tree with `u32` items and indices and 32-point leaves.
type Leafed<const K: usize> = Kiddo<f64, u32, K, 32, u32>;

macro_rules! indexes {
    ($($v:ident = $k:literal),* $(,)?) => {
        /// The index behind [`KdTree`], one variant per kiddo dimension.
        #[derive(Debug, Clone)]
        enum Index {
            /// Zero dimensions: every point is at distance 0 from every other.
            Empty,
            $($v(Box<Leafed<$k>>),)*
            /// Above [`KIDDO_MAX_DIM`].
            Plain(SplitTree),
        }

        impl Index {
            fn new(dim: usize) -> Index {
                match dim {
                    0 => Index::Empty,
                    $($k => Index::$v(Box::default()),)*
                    _ => Index::Plain(SplitTree::new(dim)),
                }
            }

            fn add(&mut self, p: &[f64], id: u32) {
                match self {
                    Index::Empty => {}
                    $(Index::$v(t) => {
                        let mut a = [0.0; $k];
                        a.copy_from_slice(p);
                        t.add(&a, id);
                    })*
                    Index::Plain(t) => t.insert(p, id),
                }
            }

            /// The nearest point's id and squared distance; the index holds ≥ 1 point.
            fn nearest(&self, q: &[f64]) -> (u32, f64) {
                match self {
                    Index::Empty => (0, 0.0),
                    $(Index::$v(t) => {
                        let mut a = [0.0; $k];
                        a.copy_from_slice(q);
                        let n = t.nearest_one::<SquaredEuclidean>(&a);
                        (n.item, n.distance)
                    })*
                    Index::Plain(t) => t.nearest(q),
                }
            }
        }
    };
}

indexes!(
    D1 = 1,
    D2 = 2,
    D3 = 3,
    D4 = 4,
    D5 = 5,
    D6 = 6,
    D7 = 7,
    D8 = 8,
    D9 = 9,
    D10 = 10,
    D11 = 11,
    D12 = 12,
);

/// A nearest-neighbour index over `dim`-dimensional points, indexed by insertion order.
#[derive(Debug, Clone)]
pub struct KdTree {
    dim: usize,
    len: usize,
    index: Index,
    /// The first index of each exact point (keyed by its bits, `-0.0` as `0.0`).
    seen: HashMap<Vec<u64>, u32, FixedState>,
}

impl Default for KdTree {
    fn default() -> Self {
        KdTree::new(0)
    }
}

impl KdTree {
    /// An empty tree for `dim`-dimensional points.
    pub fn new(dim: usize) -> Self {
        KdTree {
            dim,
            len: 0,
            index: Index::new(dim),
            seen: HashMap::default(),
        }
    }

    /// The points' dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of points inserted (repeats included).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Adds a point; its index is the insertion count so far. A point equal to an earlier
    /// one gets its own index but is found as the earlier one.
    ///
    /// # Errors
    /// [`PlanError::InvalidProblem`] when `p` has other than `dim` coordinates or a
    /// non-finite one (nothing is added).
    pub fn insert(&mut self, p: &[f64]) -> Result<usize> {
        if p.len() != self.dim {
            return Err(PlanError::InvalidProblem {
                field: "nearest-neighbour point",
                reason: format!(
                    "{} coordinates for a {}-dimensional index",
                    p.len(),
                    self.dim
                ),
            });
        }
        if let Some(bad) = p.iter().find(|x| !x.is_finite()) {
            return Err(PlanError::InvalidProblem {
                field: "nearest-neighbour point",
                reason: format!("non-finite coordinate {bad}"),
            });
        }
        let Ok(id) = u32::try_from(self.len) else {
            return Err(PlanError::InvalidProblem {
                field: "nearest-neighbour point",
                reason: format!("more than {} points", u32::MAX),
            });
        };
        let key: Vec<u64> = p.iter().map(|x| (x + 0.0).to_bits()).collect();
        if let std::collections::hash_map::Entry::Vacant(e) = self.seen.entry(key) {
            e.insert(id);
            self.index.add(p, id);
        }
        self.len += 1;
        Ok(id as usize)
    }

    /// Index and squared distance of the nearest point to `q` (of equally near points, the
    /// first inserted for a repeat; distinct points at exactly equal distance are broken
    /// by the tree's order); `None` when empty or when `q` has other than `dim`
    /// coordinates.
    pub fn nearest(&self, q: &[f64]) -> Option<(usize, f64)> {
        if self.len == 0 || q.len() != self.dim {
            return None;
        }
        let (id, d2) = self.index.nearest(q);
        Some((id as usize, d2))
    }
}

/// A plain k-d tree over points it copies, one point per node.
#[derive(Debug, Clone, Default)]
struct SplitTree {
    dim: usize,
    /// Per node: point id, left child, right child (`u32::MAX` = none).
    nodes: Vec<(u32, u32, u32)>,
    points: Vec<f64>,
}

const NONE: u32 = u32::MAX;

impl SplitTree {
    fn new(dim: usize) -> Self {
        SplitTree {
            dim,
            nodes: Vec::new(),
            points: Vec::new(),
        }
    }

    fn point(&self, node: u32) -> &[f64] {
        &self.points[node as usize * self.dim..(node as usize + 1) * self.dim]
    }

    /// Adds point `p` (`dim` coordinates, ≥ 1 of them) under id `id`.
    fn insert(&mut self, p: &[f64], id: u32) {
        let node = self.nodes.len() as u32;
        self.points.extend_from_slice(p);
        self.nodes.push((id, NONE, NONE));
        if node == 0 {
            return;
        }
        let mut cur = 0u32;
        let mut depth = 0;
        loop {
            let axis = depth % self.dim;
            let go_left = p[axis] < self.point(cur)[axis];
            let slot = if go_left {
                &mut self.nodes[cur as usize].1
            } else {
                &mut self.nodes[cur as usize].2
            };
            if *slot == NONE {
                *slot = node;
                return;
            }
            cur = *slot;
            depth += 1;
        }
    }

    /// The nearest point's id and squared distance (ties: the lower id); ≥ 1 point.
    fn nearest(&self, q: &[f64]) -> (u32, f64) {
        let mut best = (0u32, f64::INFINITY);
        let mut stack = vec![(0u32, 0usize)];
        while let Some((n, depth)) = stack.pop() {
            let (id, l, r) = self.nodes[n as usize];
            let p = self.point(n);
            let d2: f64 = p.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum();
            if d2 < best.1 || (d2 == best.1 && id < best.0) {
                best = (id, d2);
            }
            let axis = depth % self.dim;
            let diff = q[axis] - p[axis];
            let (near, far) = if diff < 0.0 { (l, r) } else { (r, l) };
            if far != NONE && diff * diff <= best.1 {
                stack.push((far, depth + 1));
            }
            if near != NONE {
                stack.push((near, depth + 1));
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hct_geom::rng::SplitMix64;

    fn brute(pts: &[Vec<f64>], q: &[f64]) -> f64 {
        pts.iter()
            .map(|p| p.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum::<f64>())
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn matches_brute_force_in_every_dimension() {
        // 1..=12 go through kiddo, 13 and 14 through the plain tree.
        for dim in 1..=14 {
            let mut rng = SplitMix64::new(dim as u64);
            let mut t = KdTree::new(dim);
            let mut pts = Vec::new();
            for i in 0..400 {
                let p: Vec<f64> = (0..dim).map(|_| rng.range(-1.0, 1.0)).collect();
                assert_eq!(t.insert(&p), Ok(i));
                pts.push(p);
                let q: Vec<f64> = (0..dim).map(|_| rng.range(-1.2, 1.2)).collect();
                let (id, d2) = t.nearest(&q).unwrap();
                assert!((d2 - brute(&pts, &q)).abs() < 1e-12, "dim {dim}");
                let at: f64 = pts[id].iter().zip(&q).map(|(a, b)| (a - b) * (a - b)).sum();
                assert!(
                    (at - d2).abs() < 1e-12,
                    "dim {dim}: the index names that point"
                );
            }
            assert_eq!(t.len(), 400);
        }
        assert!(KdTree::new(2).nearest(&[0.0, 0.0]).is_none());
    }

    #[test]
    fn repeats_are_found_as_their_first_insert() {
        // kiddo's 32-point leaves cannot split 33 identical points: kept once here.
        for dim in [3, 7, 13] {
            let mut t = KdTree::new(dim);
            let far = vec![5.0; dim];
            assert_eq!(t.insert(&far), Ok(0));
            let p = vec![0.25; dim];
            for i in 1..=100 {
                assert_eq!(t.insert(&p), Ok(i));
            }
            assert_eq!(t.nearest(&p), Some((1, 0.0)));
            assert_eq!(t.len(), 101);
        }
        // -0.0 and 0.0 are one point.
        let mut t = KdTree::new(2);
        t.insert(&[0.0, 1.0]).unwrap();
        t.insert(&[-0.0, 1.0]).unwrap();
        assert_eq!(t.nearest(&[0.0, 1.0]), Some((0, 0.0)));
    }

    #[test]
    fn rejects_bad_points_without_adding_them() {
        let mut t = KdTree::new(3);
        for bad in [
            &[0.0, f64::NAN, 0.0][..],
            &[f64::INFINITY, 0.0, 0.0],
            &[0.0, 0.0],
        ] {
            assert!(matches!(
                t.insert(bad),
                Err(PlanError::InvalidProblem { .. })
            ));
        }
        assert!(t.is_empty());
        t.insert(&[1.0, 2.0, 3.0]).unwrap();
        assert_eq!(
            t.nearest(&[1.0, 2.0]),
            None,
            "a query of the wrong dimension"
        );
        // No dimensions: every point is the same point.
        let mut z = KdTree::default();
        assert_eq!(z.insert(&[]), Ok(0));
        assert_eq!(z.insert(&[]), Ok(1));
        assert_eq!(z.nearest(&[]), Some((0, 0.0)));
    }
}
