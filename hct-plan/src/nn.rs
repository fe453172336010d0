//! Nearest-neighbour search: an incremental k-d tree (split axis cycles with depth).
//! Random insertion order, as in sampling planners, keeps it balanced in expectation.
//!
//! Measured against kiddo 5 (issue 18, 2026-12-25; an RRT's pattern, one insert then the
//! nearest of a new uniform sample, 7 dimensions, the same answers): 6.4–6.9 µs against
//! 1.1 µs per step at 10³ points, 24–25 against 2.4 µs at 10⁴, 56–64 against 3.7–3.8 µs at
//! 5·10⁴. kiddo pays and is to replace this tree (issue 17's planning time), but kiddo 5
//! brings nine crates with it, among them `generator` (stackful coroutines); its features, an
//! older kiddo and rstar are to be weighed first. Not yet done.

/// A k-d tree over points stored elsewhere, indexed by insertion order.
#[derive(Debug, Clone, Default)]
pub struct KdTree {
    dim: usize,
    /// Per node: point index, left child, right child (`u32::MAX` = none).
    nodes: Vec<(u32, u32, u32)>,
    points: Vec<f64>,
}

const NONE: u32 = u32::MAX;

impl KdTree {
    /// An empty tree for `dim`-dimensional points.
    pub fn new(dim: usize) -> Self {
        KdTree {
            dim,
            nodes: Vec::new(),
            points: Vec::new(),
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    fn point(&self, i: u32) -> &[f64] {
        &self.points[i as usize * self.dim..(i as usize + 1) * self.dim]
    }

    /// Adds a point (its index is the insertion count so far). `p.len()` must be `dim`.
    pub fn insert(&mut self, p: &[f64]) -> usize {
        let id = self.nodes.len() as u32;
        self.points.extend_from_slice(&p[..self.dim]);
        self.nodes.push((id, NONE, NONE));
        if id == 0 {
            return 0;
        }
        let mut cur = 0u32;
        let mut depth = 0;
        loop {
            let axis = depth % self.dim;
            let go_left = p[axis] < self.point(self.nodes[cur as usize].0)[axis];
            let next = if go_left {
                self.nodes[cur as usize].1
            } else {
                self.nodes[cur as usize].2
            };
            if next == NONE {
                if go_left {
                    self.nodes[cur as usize].1 = id;
                } else {
                    self.nodes[cur as usize].2 = id;
                }
                return id as usize;
            }
            cur = next;
            depth += 1;
        }
    }

    /// Index and squared distance of the nearest point to `q`; `None` when empty.
    pub fn nearest(&self, q: &[f64]) -> Option<(usize, f64)> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best = (0u32, f64::INFINITY);
        let mut stack = vec![(0u32, 0usize)];
        while let Some((n, depth)) = stack.pop() {
            let (pi, l, r) = self.nodes[n as usize];
            let p = self.point(pi);
            let d2: f64 = p.iter().zip(q).map(|(a, b)| (a - b) * (a - b)).sum();
            if d2 < best.1 || (d2 == best.1 && pi < best.0) {
                best = (pi, d2);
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
        Some((best.0 as usize, best.1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hct_geom::rng::SplitMix64;

    #[test]
    fn matches_brute_force() {
        let mut rng = SplitMix64::new(1);
        let mut t = KdTree::new(4);
        let mut pts = Vec::new();
        for _ in 0..500 {
            let p: Vec<f64> = (0..4).map(|_| rng.range(-1.0, 1.0)).collect();
            t.insert(&p);
            pts.push(p);
        }
        for _ in 0..200 {
            let q: Vec<f64> = (0..4).map(|_| rng.range(-1.2, 1.2)).collect();
            let brute = pts
                .iter()
                .map(|p| {
                    p.iter()
                        .zip(&q)
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum::<f64>()
                })
                .fold(f64::INFINITY, f64::min);
            let (_, d2) = t.nearest(&q).unwrap();
            assert!((d2 - brute).abs() < 1e-15);
        }
        assert!(KdTree::new(2).nearest(&[0.0, 0.0]).is_none());
    }
}
