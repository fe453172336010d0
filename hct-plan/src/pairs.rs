//! Self-collision pairs certified never to touch, so that no state check asks them again.
//!
//! MoveIt's setup assistant disables the link pairs that never collided in random samples
//! ("Never"); a sample can miss a narrow contact. Here a pair is dropped only when a proof
//! says it cannot touch anywhere in its joints' ranges. The relative pose of two links
//! depends only on the movable joints on the tree path between them (the joints above one
//! but not the other); with at most two such joints the pair's separation is a function on
//! a rectangle of joint values, and it is Lipschitz: along any joint displacement `h`, no
//! point of either link moves relative to the other by more than
//! [`MotionBound::pair_speed`]`(h)` (the bound conservative advancement steps by). So a cell
//! of joint values with centre `c` and half widths `h` is free when the separation at `c`
//! exceeds that speed bound of `h`. A best-first branch and bound splits the cells that are
//! not yet certified, the least certain first, until every cell is certified (the pair
//! never touches: dropped), a centre touches (the pair is checked), or the evaluation
//! budget runs out (checked).
//!
//! The separation at a state is the world's own: the padded capsules' distance where they
//! are apart, the narrow phase's distance less the padding where they touch (or "touching"
//! without a narrow phase). Obstacles play no part; only self pairs are dropped.
//!
//! [`MotionBound::pair_speed`]: crate::bound::MotionBound::pair_speed

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use hct_geom::robot::JointKind;
use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use crate::error::{PlanError, Result};
use crate::world::CollisionWorld;

/// Settings of [`CollisionWorld::never_touching_pairs`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PairSweep {
    /// Most separation evaluations per pair before it is left checked (default 4096).
    pub max_evaluations: usize,
    /// Pairs with more movable joints between them than this are left checked (default 2:
    /// a rectangle of joint values; each further joint multiplies the cells).
    pub max_joints: usize,
}

impl Default for PairSweep {
    fn default() -> Self {
        PairSweep {
            max_evaluations: 4096,
            max_joints: 2,
        }
    }
}

impl PairSweep {
    /// Errors on a budget of 0 or above 10⁷ evaluations, or more than 3 joints.
    pub fn validate(&self) -> Result<()> {
        if self.max_evaluations == 0 || self.max_evaluations > 10_000_000 {
            return Err(PlanError::InvalidParameter {
                name: "max_evaluations".to_owned(),
                value: self.max_evaluations as f64,
                reason: "must be in 1..=10^7".to_owned(),
            });
        }
        if self.max_joints > 3 {
            return Err(PlanError::InvalidParameter {
                name: "max_joints".to_owned(),
                value: self.max_joints as f64,
                reason: "must be at most 3".to_owned(),
            });
        }
        Ok(())
    }
}

/// What the sweep found for one pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairVerdict {
    /// Every cell is certified apart: the pair never touches.
    Never,
    /// A state where the pair touches (or the narrow phase cannot say it does not).
    Touches,
    /// The budget ran out, or too many joints lie between them.
    Undecided,
}

/// A cell of joint values and its lower bound on the separation inside it.
struct Cell {
    bound: f64,
    centre: Vec<f64>,
    half: Vec<f64>,
}

impl PartialEq for Cell {
    fn eq(&self, other: &Self) -> bool {
        self.bound.total_cmp(&other.bound) == Ordering::Equal
    }
}
impl Eq for Cell {}
impl PartialOrd for Cell {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Cell {
    /// The least bound is the greatest, so that the heap pops it first.
    fn cmp(&self, other: &Self) -> Ordering {
        other.bound.total_cmp(&self.bound)
    }
}

impl CollisionWorld {
    /// The separation of links `a` and `b` at `poses` as the state check sees it: the
    /// padded capsules' least distance where positive, else the narrow phase's distance
    /// less the padding (without a narrow phase, the capsules' distance: ≤ 0, touching).
    fn pair_separation(&self, a: usize, b: usize, poses: &[Isometry3<f64>]) -> f64 {
        let caps = |l: usize| {
            self.capsules
                .iter()
                .filter(move |(k, _)| *k == l)
                .map(move |(_, c)| c.transformed(&poses[l]))
        };
        let d = caps(a)
            .flat_map(|ca| caps(b).map(move |cb| ca.distance(&cb)))
            .fold(f64::INFINITY, f64::min);
        if d > 0.0 {
            return d;
        }
        match &self.narrow {
            Some(n) => n.links_distance(a, &poses[a], b, &poses[b]) - self.padding,
            None => d,
        }
    }

    /// Whether links `a` and `b` can touch anywhere in their joints' ranges (see the module
    /// docs). Errors on bad settings or an unknown link.
    pub fn sweep_pair(&self, a: usize, b: usize, settings: &PairSweep) -> Result<PairVerdict> {
        settings.validate()?;
        let n = self.robot.links().len();
        if a >= n || b >= n {
            return Err(PlanError::InvalidProblem {
                field: "link pair",
                reason: format!("links {a}, {b} of {n}"),
            });
        }
        let joints = self.bound.relative_joints(a, b);
        if joints.is_empty() {
            // Rigidly attached: their separation is one number.
            let q = self.sweep_base();
            let poses = self.robot.link_poses(&q)?;
            return Ok(if self.pair_separation(a, b, &poses) > 0.0 {
                PairVerdict::Never
            } else {
                PairVerdict::Touches
            });
        }
        if joints.len() > settings.max_joints {
            return Ok(PairVerdict::Undecided);
        }
        let active: Vec<_> = self.robot.active_joints().collect();
        // Each swept joint's range: its limits, one turn of a revolute joint whose limits
        // span more (its poses repeat), one turn of a continuous joint.
        let mut centre = Vec::with_capacity(joints.len());
        let mut half = Vec::with_capacity(joints.len());
        for &(qi, _) in &joints {
            let j = active[qi];
            let (lo, hi) = match j.kind {
                JointKind::Continuous => (-std::f64::consts::PI, std::f64::consts::PI),
                JointKind::Revolute => (
                    j.limits.lower,
                    j.limits.upper.min(j.limits.lower + std::f64::consts::TAU),
                ),
                _ => (j.limits.lower, j.limits.upper),
            };
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Ok(PairVerdict::Undecided);
            }
            centre.push(0.5 * (lo + hi));
            half.push(0.5 * (hi - lo));
        }
        let levers: Vec<f64> = joints.iter().map(|&(_, r)| r).collect();
        let mut q = self.sweep_base();
        let evaluations = std::cell::Cell::new(0usize);
        // The cell's lower bound, or `None` when its centre touches.
        let mut evaluate = |centre: &[f64], half: &[f64]| -> Result<Option<f64>> {
            evaluations.set(evaluations.get() + 1);
            for (&(qi, _), &c) in joints.iter().zip(centre) {
                q[qi] = c;
            }
            let poses = self.robot.link_poses(&q)?;
            let d = self.pair_separation(a, b, &poses);
            if d <= 0.0 {
                return Ok(None);
            }
            let reach: f64 = levers.iter().zip(half).map(|(r, h)| r * h).sum();
            Ok(Some(d - reach))
        };
        let Some(bound) = evaluate(&centre, &half)? else {
            return Ok(PairVerdict::Touches);
        };
        let mut heap = BinaryHeap::new();
        if bound <= 0.0 {
            heap.push(Cell {
                bound,
                centre,
                half,
            });
        }
        while let Some(cell) = heap.pop() {
            if evaluations.get() + 2 > settings.max_evaluations {
                return Ok(PairVerdict::Undecided);
            }
            // Halve the widest reach.
            let k = (0..cell.half.len())
                .max_by(|&i, &j| (levers[i] * cell.half[i]).total_cmp(&(levers[j] * cell.half[j])))
                .unwrap_or(0);
            for side in [-1.0, 1.0] {
                let mut half = cell.half.clone();
                half[k] *= 0.5;
                let mut centre = cell.centre.clone();
                centre[k] += side * half[k];
                let Some(bound) = evaluate(&centre, &half)? else {
                    return Ok(PairVerdict::Touches);
                };
                if bound <= 0.0 {
                    heap.push(Cell {
                        bound,
                        centre,
                        half,
                    });
                }
            }
        }
        Ok(PairVerdict::Never)
    }

    /// The configuration the sweep holds the other joints at: each joint's mid-range
    /// (0 for an unbounded one). Only the swept joints change the pair's relative pose.
    fn sweep_base(&self) -> Vec<f64> {
        self.robot
            .active_joints()
            .map(|j| {
                let m = 0.5 * (j.limits.lower + j.limits.upper);
                if m.is_finite() {
                    m
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// The checked self-collision pairs, as link indices `(lower, higher)`, each once.
    pub fn checked_link_pairs(&self) -> Vec<(usize, usize)> {
        let mut out: Vec<(usize, usize)> = self
            .self_pairs
            .iter()
            .map(|&(i, j)| {
                let (a, b) = (self.capsules[i].0, self.capsules[j].0);
                (a.min(b), a.max(b))
            })
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }

    /// The checked self-collision pairs that [`CollisionWorld::sweep_pair`] proves never
    /// touch, as link indices `(lower, higher)`: what [`CollisionWorld::ignore_link_pairs`]
    /// may drop. Errors on bad settings.
    pub fn never_touching_pairs(&self, settings: &PairSweep) -> Result<Vec<(usize, usize)>> {
        let mut out = Vec::new();
        for (a, b) in self.checked_link_pairs() {
            if self.sweep_pair(a, b, settings)? == PairVerdict::Never {
                out.push((a, b));
            }
        }
        Ok(out)
    }

    /// Stops checking these link pairs for self collision (each `(a, b)` in either order).
    /// For pairs that cannot touch — [`CollisionWorld::never_touching_pairs`] of a world
    /// with this robot, narrow phase and padding or less — the checks keep their answers.
    pub fn ignore_link_pairs(&mut self, pairs: &[(usize, usize)]) {
        let caps = &self.capsules;
        self.self_pairs.retain(|&(i, j)| {
            let (a, b) = (caps[i].0, caps[j].0);
            !pairs.contains(&(a.min(b), a.max(b))) && !pairs.contains(&(a.max(b), a.min(b)))
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hct_geom::rng::SplitMix64;
    use hct_geom::robot::Robot;

    /// A box at the root, a ball swung about z on an arm of `reach` metres (one joint), and
    /// a second ball two and three joints further out.
    fn arm(reach: f64) -> CollisionWorld {
        arm_with(reach, JOINT_KINDS[0])
    }

    /// The first joint's kind and limits, and the last joint's, as URDF.
    const JOINT_KINDS: [(&str, &str); 3] = [
        (
            r#"type="revolute"><limit lower="-3" upper="3" velocity="1" effort="1"/"#,
            r#"type="revolute"><limit lower="-1" upper="1" velocity="1" effort="1"/"#,
        ),
        // More than a turn: the sweep covers one.
        (
            r#"type="revolute"><limit lower="-4" upper="4" velocity="1" effort="1"/"#,
            r#"type="prismatic"><limit lower="0" upper="0.1" velocity="1" effort="1"/"#,
        ),
        (
            r#"type="continuous""#,
            r#"type="revolute"><limit lower="-1" upper="1" velocity="1" effort="1"/"#,
        ),
    ];

    fn arm_with(reach: f64, (first, last): (&str, &str)) -> CollisionWorld {
        let urdf = format!(
            r#"<robot name="r">
            <link name="base"><collision><geometry><box size="0.2 0.2 0.2"/></geometry></collision></link>
            <link name="swing"><collision><origin xyz="{reach} 0 0"/><geometry><sphere radius="0.05"/></geometry></collision></link>
            <link name="mid"/>
            <link name="tip"><collision><origin xyz="0.2 0 0"/><geometry><sphere radius="0.03"/></geometry></collision></link>
            <link name="far"><collision><origin xyz="0.2 0 0"/><geometry><sphere radius="0.03"/></geometry></collision></link>
            <joint name="j1" {first}><parent link="base"/><child link="swing"/>
              <axis xyz="0 0 1"/></joint>
            <joint name="j2" type="revolute"><parent link="swing"/><child link="mid"/>
              <origin xyz="{reach} 0 0.3"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
            <joint name="j3" type="revolute"><parent link="mid"/><child link="tip"/>
              <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
            <joint name="j4" {last}><parent link="tip"/><child link="far"/>
              <origin xyz="0.2 0 0"/><axis xyz="1 0 0"/></joint>
            </robot>"#
        );
        CollisionWorld::new(Robot::from_urdf_str(&urdf, None).unwrap(), 0.0).unwrap()
    }

    fn link(w: &CollisionWorld, name: &str) -> usize {
        w.robot().link_index(name).unwrap()
    }

    #[test]
    fn a_ball_swung_clear_of_the_box_never_touches_and_one_through_it_does() {
        let s = PairSweep::default();
        // 0.3 m out, 5 cm ball: at least 0.3 − 0.05 − 0.1·√2 ≈ 0.11 m from the box.
        let far = arm(0.3);
        let (b, sw) = (link(&far, "base"), link(&far, "swing"));
        assert_eq!(far.sweep_pair(b, sw, &s).unwrap(), PairVerdict::Never);
        // 0.17 m out: the ball reaches into the box across its corners (and its capsule
        // into the box's capsule at every angle).
        let near = arm(0.17);
        assert_eq!(near.sweep_pair(b, sw, &s).unwrap(), PairVerdict::Touches);
        // Four joints from the base to `far`: more than the sweep takes.
        let f = link(&far, "far");
        assert_eq!(far.sweep_pair(b, f, &s).unwrap(), PairVerdict::Undecided);
        let tight = PairSweep {
            max_evaluations: 1,
            ..s
        };
        assert!(tight.validate().is_ok());
        // One evaluation cannot certify a pair that needs splitting.
        assert_ne!(far.sweep_pair(b, sw, &tight).unwrap(), PairVerdict::Never);
        let bad = PairSweep {
            max_evaluations: 0,
            ..s
        };
        assert!(far.sweep_pair(b, sw, &bad).is_err());
        assert!(far.sweep_pair(b, 99, &s).is_err());
    }

    #[test]
    fn dropped_pairs_never_touch_and_only_they_are_dropped() {
        for (reach, kinds) in [0.17, 0.3, 0.5]
            .into_iter()
            .flat_map(|r| JOINT_KINDS.map(|k| (r, k)))
        {
            let mut w = arm_with(reach, kinds);
            let before = w.checked_link_pairs();
            let never = w.never_touching_pairs(&PairSweep::default()).unwrap();
            // The sweep is sound: no random state brings a dropped pair together.
            let mut rng = SplitMix64::new(7);
            let bounds: Vec<(f64, f64)> = w
                .robot()
                .active_joints()
                .map(|j| {
                    let t = std::f64::consts::TAU;
                    (j.limits.lower.max(-t), j.limits.upper.min(t))
                })
                .collect();
            for _ in 0..5000 {
                let q: Vec<f64> = bounds.iter().map(|&(lo, hi)| rng.range(lo, hi)).collect();
                let poses = w.robot().link_poses(&q).unwrap();
                for &(a, b) in &never {
                    assert!(
                        w.pair_separation(a, b, &poses) > 0.0,
                        "{reach}: {a}-{b} at {q:?}"
                    );
                }
            }
            w.ignore_link_pairs(&never);
            let after = w.checked_link_pairs();
            assert_eq!(after.len() + never.len(), before.len(), "{reach}");
            assert!(never.iter().all(|p| !after.contains(p)));
            if reach >= 0.3 {
                assert!(never.contains(&(link(&w, "base"), link(&w, "swing"))));
            }
        }
    }
}
