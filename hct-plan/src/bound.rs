//! A configuration-independent bound on how fast each link moves along a joint-space
//! segment (the speed bound of conservative advancement, see [`certified`](crate::certified)):
//! for a revolute joint `i` above link `l`, a point of `l` is no farther from `i`'s axis than
//! the sum of the joint-origin offsets from `i` down to `l`, plus `l`'s extent (its capsules'
//! farthest point from its frame), plus the travel of any prismatic joint between; a
//! prismatic joint moves it by its own displacement.

use hct_geom::robot::{JointKind, Robot};
use hct_geom::shape::Capsule;
use nalgebra::{Isometry3, Point3, Unit, Vector3};

use crate::error::{PlanError, Result};

/// Per link, the movable joints above it as `(configuration index, speed bound per unit of
/// that joint)`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MotionBound {
    per_link: Vec<Vec<(usize, f64)>>,
    /// Per configuration index: the joint's child link, its axis in that link's frame, and
    /// whether it slides.
    joints: Vec<(usize, Unit<Vector3<f64>>, bool)>,
    /// Where each link's entries start in a [`LocalBound`]'s flat buffers (one more entry
    /// than links: the total at the end).
    offsets: Vec<usize>,
}

/// Speed bounds at one state of a segment, for steps from it (see
/// [`MotionBound::at_state`]): per link, the speed of its farthest point about each joint
/// above it at this state. Its buffers are reused by [`MotionBound::at_state_into`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LocalBound {
    /// Per link (at `offsets[l]..offsets[l + 1]`), aligned with the joints above it:
    /// `|dq_i|` times the largest distance of the link's padded capsules from joint `i`'s
    /// axis now (a slide: `|dq_i|`).
    terms: Vec<f64>,
    /// Aligned likewise: `|dq_i|` for a revolute joint, 0 for a slide (how fast its lever
    /// can grow, per unit of the link's speed).
    turns: Vec<f64>,
    /// Aligned likewise: the configuration-independent speed bound's term `rᵢ |dq_i|`.
    speeds: Vec<f64>,
    /// Per link: its configuration-independent speed, the sum of its terms, and the sum of
    /// its turns times that speed (what [`MotionBound::link_step`] needs, once per state).
    link: Vec<(f64, f64, f64)>,
    /// Per joint: a point of its axis and its direction in the world, now.
    axes: Vec<(Point3<f64>, Vector3<f64>)>,
}

impl MotionBound {
    /// The bounds for `robot` with its envelopes grown by `padding`.
    pub fn new(robot: &Robot, padding: f64) -> Self {
        let n = robot.links().len();
        // Per link: (joint's configuration index, kind is prismatic, path length from the
        // joint's axis point to this link's frame origin).
        let mut chain: Vec<Vec<(usize, bool, f64)>> = vec![Vec::new(); n];
        let mut qi = 0;
        let mut joints = Vec::new();
        for j in robot.joints() {
            if j.kind != JointKind::Fixed {
                joints.push((j.child, j.axis, j.kind == JointKind::Prismatic));
            }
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
        let per_link: Vec<Vec<(usize, f64)>> = (0..n)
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
        let mut offsets = Vec::with_capacity(n + 1);
        let mut total = 0;
        for l in &per_link {
            offsets.push(total);
            total += l.len();
        }
        offsets.push(total);
        MotionBound {
            per_link,
            joints,
            offsets,
        }
    }

    /// The speed bounds at the state whose link poses are `poses` and whose capsules (in
    /// the world, padded) are `capsules`, for the segment displacement `dq`. A point of link
    /// `l` moves about joint `i` at `|dq_i|` times its distance from `i`'s axis; that
    /// distance is at most the farthest capsule point's now, and changes only through the
    /// joints between `i` and `l`, so by at most `u ·` [`MotionBound::link_speed`] after a
    /// further fraction `u` of the segment. [`MotionBound::link_step`] and
    /// [`MotionBound::pair_step`] turn this into steps. Errors when `poses`, `dq` or a
    /// capsule's link do not fit the robot the bound was built for.
    pub fn at_state(
        &self,
        poses: &[Isometry3<f64>],
        capsules: &[(usize, Capsule)],
        dq: &[f64],
    ) -> Result<LocalBound> {
        let mut out = LocalBound::default();
        self.at_state_into(poses, capsules, dq, &mut out)?;
        Ok(out)
    }

    /// [`MotionBound::at_state`] into `out`, reusing its buffers (a certified walk asks
    /// once per step).
    pub fn at_state_into(
        &self,
        poses: &[Isometry3<f64>],
        capsules: &[(usize, Capsule)],
        dq: &[f64],
        out: &mut LocalBound,
    ) -> Result<()> {
        let links = self.per_link.len();
        if poses.len() != links || dq.len() != self.joints.len() {
            return Err(PlanError::InvalidProblem {
                field: "local speed bound",
                reason: format!(
                    "{} poses and {} joint displacements for {links} links and {} joints",
                    poses.len(),
                    dq.len(),
                    self.joints.len()
                ),
            });
        }
        if let Some((l, _)) = capsules.iter().find(|(l, _)| *l >= links) {
            return Err(PlanError::InvalidProblem {
                field: "local speed bound",
                reason: format!("a capsule of link {l} of {links}"),
            });
        }
        let total = self.offsets.get(links).copied().unwrap_or(0);
        out.axes.clear();
        out.axes.extend(self.joints.iter().map(|&(child, axis, _)| {
            (
                poses[child] * Point3::origin(),
                poses[child].rotation * axis.into_inner(),
            )
        }));
        // The farthest capsule point from each joint's axis, per link (in `terms` first).
        out.terms.clear();
        out.terms.resize(total, 0.0);
        for (l, c) in capsules {
            let range = self.offsets[*l]..self.offsets[*l + 1];
            for (slot, &(q, _)) in out.terms[range].iter_mut().zip(&self.per_link[*l]) {
                if self.joints[q].2 {
                    *slot = 1.0;
                    continue;
                }
                let (o, u) = out.axes[q];
                let off = |p: &Point3<f64>| {
                    let v = p - o;
                    (v - u * v.dot(&u)).norm()
                };
                *slot = slot.max(off(&c.a).max(off(&c.b)) + c.radius);
            }
        }
        out.turns.clear();
        out.speeds.clear();
        out.link.clear();
        for (l, list) in self.per_link.iter().enumerate() {
            let base = self.offsets[l];
            let (mut v, mut v0, mut turn) = (0.0, 0.0, 0.0);
            for (k, &(q, r)) in list.iter().enumerate() {
                let a = dq[q].abs();
                let t = &mut out.terms[base + k];
                *t *= a;
                v0 += *t;
                let speed = r * a;
                v += speed;
                out.speeds.push(speed);
                let grows = if self.joints[q].2 { 0.0 } else { a };
                turn += grows;
                out.turns.push(grows);
            }
            out.link.push((v, v0, v * turn));
        }
        Ok(())
    }

    /// How far along the segment (as a fraction) link `link` certainly stays out of reach
    /// of a static obstacle `d` away, from the state of `local`: the larger of the
    /// configuration-independent step `d /` [`MotionBound::link_speed`] and the step of the
    /// state's own levers, which grow as the links move. 0 for a link `local` does not
    /// know (no progress: the conservative answer).
    pub fn link_step(&self, local: &LocalBound, link: usize, d: f64) -> f64 {
        local
            .link
            .get(link)
            .map_or(0.0, |&(v, v0, growth)| step_for(d, v, v0, growth))
    }

    /// [`MotionBound::link_step`] for links `a` and `b`, `d` apart: the joints above one
    /// and not the other move them apart or together. 0 for a link the bound does not know.
    pub fn pair_step(&self, local: &LocalBound, a: usize, b: usize, d: f64) -> f64 {
        let links = self.per_link.len();
        if a >= links || b >= links || local.terms.len() != self.offsets[links] {
            return 0.0;
        }
        let c = self.shared(a, b);
        let side = |x: usize| -> (f64, f64, f64) {
            let range = self.offsets[x] + c..self.offsets[x + 1];
            let sum = |v: &[f64]| v[range.clone()].iter().sum::<f64>();
            (sum(&local.speeds), sum(&local.terms), sum(&local.turns))
        };
        let (sa, va, ta) = side(a);
        let (sb, vb, tb) = side(b);
        step_for(d, sa + sb, va + vb, sa * ta + sb * tb)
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

    /// The movable joints between links `a` and `b` (above one and not the other) as
    /// `(configuration index, speed bound per unit of that joint)`: the only joints that
    /// change their relative pose, each moving one link against the other by at most its
    /// bound. [`MotionBound::pair_speed`] is their weighted sum.
    pub fn relative_joints(&self, a: usize, b: usize) -> Vec<(usize, f64)> {
        let c = self.shared(a, b);
        let mut out = self.per_link[a][c..].to_vec();
        out.extend_from_slice(&self.per_link[b][c..]);
        out
    }

    /// How many joints links `a` and `b` share above them: each link's list is the path of
    /// movable joints from the root, so the shared ones are a common prefix (the path to
    /// their lowest common ancestor) and the rest of each list lies above it alone.
    fn shared(&self, a: usize, b: usize) -> usize {
        self.per_link[a]
            .iter()
            .zip(&self.per_link[b])
            .take_while(|(x, y)| x.0 == y.0)
            .count()
    }

    /// A bound on how fast the separation of links `a` and `b` can shrink per unit of
    /// segment parameter: the joints above one but not the other.
    pub fn pair_speed(&self, a: usize, b: usize, dq: &[f64]) -> f64 {
        let c = self.shared(a, b);
        let only = |x: usize| -> f64 {
            self.per_link[x][c..]
                .iter()
                .map(|&(q, r)| r * dq[q].abs())
                .sum()
        };
        only(a) + only(b)
    }
}

/// The largest `s` with `v0·s + growth·s²/2 ≤ d`: the fraction a separation `d` lasts when
/// the speed starts at `v0` and grows by at most `growth` per unit fraction (`+∞` when
/// nothing moves).
fn local_step(d: f64, v0: f64, growth: f64) -> f64 {
    if d == f64::INFINITY {
        f64::INFINITY
    } else if growth > 0.0 {
        2.0 * d / (v0 + (v0 * v0 + 2.0 * growth * d).sqrt())
    } else if v0 > 0.0 {
        d / v0
    } else {
        f64::INFINITY
    }
}

/// The larger of the configuration-independent step `d / speed` and the local one.
fn step_for(d: f64, speed: f64, v0: f64, growth: f64) -> f64 {
    let global = if speed > 0.0 {
        d / speed
    } else {
        f64::INFINITY
    };
    global.max(local_step(d, v0, growth))
}
