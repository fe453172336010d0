//! A configuration-independent bound on how fast each link moves along a joint-space
//! segment (the speed bound of conservative advancement, see [`certified`](crate::certified)):
//! for a revolute joint `i` above link `l`, a point of `l` is no farther from `i`'s axis than
//! the sum of the joint-origin offsets from `i` down to `l`, plus `l`'s extent (its capsules'
//! farthest point from its frame), plus the travel of any prismatic joint between; a
//! prismatic joint moves it by its own displacement.

use hct_geom::robot::{JointKind, Robot};

/// Per link, the movable joints above it as `(configuration index, speed bound per unit of
/// that joint)`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MotionBound {
    per_link: Vec<Vec<(usize, f64)>>,
}

impl MotionBound {
    /// The bounds for `robot` with its envelopes grown by `padding`.
    pub fn new(robot: &Robot, padding: f64) -> Self {
        let n = robot.links().len();
        // Per link: (joint's configuration index, kind is prismatic, path length from the
        // joint's axis point to this link's frame origin).
        let mut chain: Vec<Vec<(usize, bool, f64)>> = vec![Vec::new(); n];
        let mut qi = 0;
        for j in robot.joints() {
            let mut step = j.origin.translation.vector.norm();
            let mut list = chain[j.parent].clone();
            match j.kind {
                JointKind::Fixed => {}
                JointKind::Revolute | JointKind::Continuous => {}
                JointKind::Prismatic => {
                    step += j.limits.lower.abs().max(j.limits.upper.abs());
                }
            }
            for e in &mut list {
                e.2 += step;
            }
            match j.kind {
                JointKind::Fixed => {}
                JointKind::Revolute | JointKind::Continuous => {
                    list.push((qi, false, 0.0));
                    qi += 1;
                }
                JointKind::Prismatic => {
                    // Its own travel is already in `step` for the joints above; for itself
                    // the speed is 1 (added below).
                    list.push((qi, true, 0.0));
                    qi += 1;
                }
            }
            chain[j.child] = list;
        }
        let per_link = (0..n)
            .map(|l| {
                let extent = robot.envelopes()[l]
                    .iter()
                    .map(|c| c.a.coords.norm().max(c.b.coords.norm()) + c.radius + padding)
                    .fold(0.0, f64::max);
                chain[l]
                    .iter()
                    .map(|&(q, prismatic, len)| (q, if prismatic { 1.0 } else { len + extent }))
                    .collect()
            })
            .collect();
        MotionBound { per_link }
    }

    /// A bound on how fast any point of `link` moves per unit of segment parameter along
    /// `dq` (the segment's joint displacement).
    pub fn link_speed(&self, link: usize, dq: &[f64]) -> f64 {
        self.per_link[link]
            .iter()
            .map(|&(q, r)| r * dq[q].abs())
            .sum()
    }

    /// Whether a movable joint lies between links `a` and `b` (else their relative pose is
    /// fixed).
    ///
    /// Each link's list is the path of movable joints from the root down to it, in order,
    /// and a tree has one path to each joint: two links share every joint above them
    /// exactly when they share the last one. O(1) (comparing the lists element by element
    /// made `CollisionWorld::new` O(n⁴): 27 s for a 1000-link chain, issue 19, D4).
    pub fn moves_relative(&self, a: usize, b: usize) -> bool {
        let last = |l: usize| self.per_link[l].last().map(|(q, _)| *q);
        last(a) != last(b)
    }

    /// A bound on how fast the separation of links `a` and `b` can shrink per unit of
    /// segment parameter: the joints above one but not the other.
    pub fn pair_speed(&self, a: usize, b: usize, dq: &[f64]) -> f64 {
        let (la, lb) = (&self.per_link[a], &self.per_link[b]);
        let only = |x: &[(usize, f64)], y: &[(usize, f64)]| -> f64 {
            x.iter()
                .filter(|(q, _)| !y.iter().any(|(p, _)| p == q))
                .map(|&(q, r)| r * dq[q].abs())
                .sum()
        };
        only(la, lb) + only(lb, la)
    }
}
