//! Certified motion checking by conservative advancement (Schwarzer, Saha & Latombe, "Exact
//! collision checking of robot paths", 2005): along a straight joint-space segment no point
//! of a link moves faster than a bound computed from the kinematic chain, so at a state
//! whose pairs are `d` apart the next `d / speed` of the segment is free. Stepping by that
//! certifies the whole segment — nothing between two checked states is left to chance, as
//! it is with [`crate::DiscreteMotion`]'s fixed resolution.
//!
//! Speed bound (configuration independent): for a revolute joint `i` above link `l`, a
//! point of `l` is no farther from `i`'s axis than the sum of the joint-origin offsets from
//! `i` down to `l`, plus `l`'s extent (its capsules' farthest point from its frame), plus
//! the travel of any prismatic joint between; a prismatic joint moves it by its own
//! displacement. For a pair of links only the joints above one and not the other move them
//! relative to each other.
//!
//! Where a pair's configuration-independent step is under half the rest of the segment, a
//! second, local bound from the checked state steps further where it can
//! ([`MotionBound::at_state`](crate::bound::MotionBound::at_state)): the speed about a
//! joint is the link's farthest envelope point's distance from that joint's axis *now*,
//! and that distance grows no faster than the link moves, so a separation `d` lasts the
//! `s` with `v₀·s + g·s²/2 = d`. The step taken is the longer of the two. Computed at every
//! state, it took 121 and 37 steps per certified segment on the MotionBenchMaker UR5 and
//! Panda problems against 208 and 59 with the configuration-independent bound alone.
//!
//! Distances: capsule distances where the capsules are apart (a lower bound: they contain
//! the geometry); where they touch, the narrow phase's exact distance, or — without one —
//! the state counts as colliding, as it does for [`StateValidator`].

use nalgebra::Isometry3;

use crate::validity::{MotionValidator, StateValidator};
use crate::world::CollisionWorld;

/// What stopped a certified check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Certified {
    /// Every state of the segment is free.
    Free,
    /// A checked state is in collision (or out of limits).
    Collides,
    /// Steps became smaller than the minimum fraction, or too many: treated as colliding.
    Inconclusive,
}

/// A motion validator that certifies whole segments by conservative advancement (see the
/// module docs). `min_fraction` (default 1e-5) is the smallest step, as a fraction of the
/// segment, and `max_steps` (default 20,000) the most steps before giving up (either
/// counts as invalid). Before the walk, states `prefilter` radians apart (default 0.05;
/// 0 = none) are checked in bisection order, so that a segment through an obstacle fails
/// at the cost of a few state checks, as with [`crate::DiscreteMotion`].
#[derive(Debug, Clone, Copy)]
pub struct CertifiedMotion<'a> {
    /// The world (with a narrow phase, the check is exact; without, capsule-conservative).
    pub world: &'a CollisionWorld,
    /// Smallest step, as a fraction of the segment.
    pub min_fraction: f64,
    /// Most steps per segment.
    pub max_steps: usize,
    /// Spacing of the quick state checks before the walk, radians (0: none).
    pub prefilter: f64,
}

impl<'a> CertifiedMotion<'a> {
    /// Defaults for `world`.
    pub fn new(world: &'a CollisionWorld) -> Self {
        CertifiedMotion {
            world,
            min_fraction: 1e-5,
            max_steps: 20_000,
            prefilter: 0.05,
        }
    }

    /// Checks the segment `a`–`b`, with the reason when it is not free. The walk starts
    /// from the lexicographically smaller end, so `check(a, b) == check(b, a)` (planners
    /// test a segment in one direction and re-check it in the other).
    pub fn check(&self, a: &[f64], b: &[f64]) -> Certified {
        let (a, b) = match a
            .iter()
            .zip(b)
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
        {
            Some(std::cmp::Ordering::Greater) => (b, a),
            _ => (a, b),
        };
        let w = self.world;
        if !(w.robot.within_limits(a) && w.robot.within_limits(b)) {
            return Certified::Collides;
        }
        if self.prefilter > 0.0
            && !(crate::validity::DiscreteMotion {
                state: w,
                resolution: self.prefilter,
            })
            .is_valid_motion(a, b)
        {
            return Certified::Collides;
        }
        let dq: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
        let link_speed: Vec<f64> = (0..w.robot.links().len())
            .map(|l| w.bound.link_speed(l, &dq))
            .collect();
        let mut t = 0.0;
        let mut q = a.to_vec();
        let mut cache = Vec::new();
        let mut local = crate::bound::LocalBound::default();
        for _ in 0..self.max_steps {
            for ((qi, x), d) in q.iter_mut().zip(a).zip(&dq) {
                *qi = x + d * t;
            }
            let Ok(poses) = w.robot.link_poses(&q) else {
                return Certified::Collides;
            };
            let Some(step) = self.free_step(&poses, &dq, &link_speed, t, &mut cache, &mut local)
            else {
                return Certified::Collides;
            };
            if t + step >= 1.0 {
                return Certified::Free;
            }
            if step < self.min_fraction {
                return Certified::Inconclusive;
            }
            t += step;
        }
        Certified::Inconclusive
    }

    /// How far along the segment (as a fraction) the state at `poses` (at fraction `t`)
    /// certifies free, or `None` if it collides. Pairs whose capsules touch need the narrow
    /// phase's (costly) distance; `cache` keeps each one's last value `(pair, d, t)`, whose
    /// bound `d − speed·(t_now − t)` is reused while it does not limit the step.
    fn free_step(
        &self,
        poses: &[Isometry3<f64>],
        dq: &[f64],
        link_speed: &[f64],
        t: f64,
        cache: &mut Vec<(Pair, f64, f64)>,
        local: &mut crate::bound::LocalBound,
    ) -> Option<f64> {
        let w = self.world;
        let nl = w.robot.links().len();
        let no = w.obstacles.len();
        let remaining = 1.0 - t;
        // Least capsule distance per (link, obstacle) and per checked link pair.
        let mut lo = vec![f64::INFINITY; nl * no];
        let mut map = vec![f64::INFINITY; nl];
        let world_caps: Vec<_> = w
            .capsules
            .iter()
            .map(|(l, c)| (*l, c.transformed(&poses[*l])))
            .collect();
        // Bounding-ball bounds first; exact distances only where a bound could limit the step
        // (a bound is itself a valid distance to step by).
        let mut bounds: Vec<(usize, usize, usize, f64)> = Vec::new();
        for (ci, (l, c)) in world_caps.iter().enumerate() {
            for k in 0..no {
                if !w.allowed(*l, k) {
                    let lb = w.obstacles[k].distance_lower_bound(c, &w.balls[k]);
                    bounds.push((ci, *l, k, lb));
                }
            }
        }
        let exact = |b: &(usize, usize, usize, f64)| w.obstacle_distance(b.2, &world_caps[b.0].1);
        let step_of = |b: &(usize, usize, usize, f64), d: f64| {
            let v = link_speed[b.1];
            if v > 0.0 {
                d / v
            } else {
                f64::INFINITY
            }
        };
        // Overlapping balls need the distance; then any bound within twice the step so far
        // is refined, the rest stand.
        let mut ds: Vec<f64> = bounds
            .iter()
            .map(|b| if b.3 <= 0.0 { exact(b) } else { b.3 })
            .collect();
        let step0 = bounds
            .iter()
            .zip(&ds)
            .map(|(b, &d)| step_of(b, d))
            .fold(f64::INFINITY, f64::min);
        for (b, d) in bounds.iter().zip(ds.iter_mut()) {
            if b.3 > 0.0 && step_of(b, *d) < 2.0 * step0 {
                *d = exact(b);
            }
        }
        for (b, d) in bounds.iter().zip(&ds) {
            let e = &mut lo[b.1 * no + b.2];
            *e = e.min(*d);
        }
        for (l, c) in &world_caps {
            if let Some(m) = &w.occupancy {
                // Cells farther than the link can travel in the rest of the segment cannot
                // be reached.
                let reach = link_speed[*l] * remaining;
                let d = m.capsule_distance(c, reach);
                map[*l] = map[*l].min(d);
            }
        }
        let mut pairs: Vec<(usize, usize, f64)> = Vec::new();
        for &(i, j) in &w.self_pairs {
            let (la, a) = &world_caps[i];
            let (lb, b) = &world_caps[j];
            let d = a.distance(b);
            match pairs.iter_mut().find(|p| p.0 == *la && p.1 == *lb) {
                Some(p) => p.2 = p.2.min(d),
                None => pairs.push((*la, *lb, d)),
            }
        }
        // The step a pair `d` apart grants: the configuration-independent one where that
        // reaches the segment's end, else the longer of it and the local one (the state's
        // levers, computed once, on first need; a shorter step than allowed is still free).
        let mut ready = false;
        let mut grant = |who: Who, d: f64| -> Option<f64> {
            let v = match who {
                Who::Link(l) => link_speed[l],
                Who::Pair(_, _, v) => v,
            };
            let global = if v > 0.0 { d / v } else { f64::INFINITY };
            // Within two such steps of the end the state's levers would save at most one
            // step; they cost more than that (measured on the JAKA's random queries).
            if global >= LOCAL_BELOW * remaining {
                return Some(global);
            }
            if !ready {
                w.bound.at_state_into(poses, &world_caps, dq, local).ok()?;
                ready = true;
            }
            Some(match who {
                Who::Link(l) => w.bound.link_step(local, l, d),
                Who::Pair(a, b, _) => w.bound.pair_step(local, a, b, d),
            })
        };
        // First the pairs the capsules keep apart (cheap), collecting those that touch.
        let mut step = f64::INFINITY;
        let mut touching: Vec<(Pair, f64)> = Vec::new();
        for l in 0..nl {
            for k in 0..no {
                let d = lo[l * no + k];
                if d <= 0.0 {
                    w.narrow.as_ref()?;
                    touching.push((Pair::Obstacle(l, k), link_speed[l]));
                } else {
                    step = step.min(grant(Who::Link(l), d)?);
                }
            }
            // Map cells have no narrow phase: touching collides.
            if map[l] <= 0.0 {
                return None;
            }
            step = step.min(grant(Who::Link(l), map[l])?);
        }
        for (a, b, d) in pairs {
            let v = w.bound.pair_speed(a, b, dq);
            if d <= 0.0 {
                w.narrow.as_ref()?;
                touching.push((Pair::Links(a, b), v));
            } else {
                step = step.min(grant(Who::Pair(a, b, v), d)?);
            }
        }
        let narrow = w.narrow.as_ref();
        for (p, v) in touching {
            let n = narrow?;
            let slot = cache.iter().position(|c| c.0 == p);
            if let Some(i) = slot {
                let (_, d, t0) = cache[i];
                let bound = d - v * (t - t0);
                if bound > 0.0 && (v == 0.0 || bound / v >= step) {
                    if v > 0.0 {
                        step = step.min(bound / v);
                    }
                    continue;
                }
            }
            let d = match p {
                Pair::Obstacle(l, k) => n.link_obstacle_distance(l, &poses[l], &w.obstacles[k]),
                Pair::Links(a, b) => n.links_distance(a, &poses[a], b, &poses[b]),
            } - w.padding;
            if d <= 0.0 {
                return None;
            }
            match slot {
                Some(i) => cache[i] = (p, d, t),
                None => cache.push((p, d, t)),
            }
            step = step.min(match p {
                Pair::Obstacle(l, _) => grant(Who::Link(l), d)?,
                Pair::Links(a, b) => grant(Who::Pair(a, b, v), d)?,
            });
        }
        Some(step)
    }
}

/// The local bound is computed only where a pair's configuration-independent step is
/// shorter than this share of the rest of the segment.
const LOCAL_BELOW: f64 = 0.5;

/// Whose step [`CertifiedMotion::free_step`] grants: a link against a static obstacle, or
/// a pair of links (with their configuration-independent pair speed).
#[derive(Debug, Clone, Copy)]
enum Who {
    Link(usize),
    Pair(usize, usize, f64),
}

/// A pair the narrow phase measures: `(link, obstacle)` or `(link, link)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pair {
    Obstacle(usize, usize),
    Links(usize, usize),
}

impl MotionValidator for CertifiedMotion<'_> {
    fn is_valid_motion(&self, a: &[f64], b: &[f64]) -> bool {
        self.check(a, b) == Certified::Free
    }
}

impl StateValidator for CertifiedMotion<'_> {
    fn is_valid(&self, q: &[f64]) -> bool {
        self.world.is_valid(q)
    }
}
