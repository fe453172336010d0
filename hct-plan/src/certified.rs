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

use std::sync::Arc;

use hct_geom::query::segment_segment_distance;
use nalgebra::Isometry3;

use crate::batch::LANES;
use crate::world::NarrowPhase;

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
    /// The swept check's inflation, metres (0: none): before the walk, states are checked
    /// close enough that no point moves more than this between one and the nearest, each
    /// with every pair's margin grown by how far its points can move ([`Self::swept`]).
    /// Where every pair clears that, the segment is free without the walk; where one does
    /// not, the walk decides.
    pub sweep: f64,
    /// The batched sphere screen the swept check asks first, 8 states a pass
    /// ([`crate::batch::BallScreen`]; `None`: the capsules and the narrow phase at each
    /// state). Set it through [`Self::with_screen`], which checks that it fits the world.
    pub screen: Option<&'a crate::batch::BallScreen>,
}

/// Buffers of one swept check's states.
#[derive(Default)]
struct SweepScratch {
    caps: Vec<hct_geom::shape::Capsule>,
    cleared: Vec<(usize, usize)>,
}

/// The most states the swept check takes on one segment (beyond, the walk decides).
pub const MAX_SWEEP_STATES: usize = 256;

impl<'a> CertifiedMotion<'a> {
    /// Defaults for `world`.
    pub fn new(world: &'a CollisionWorld) -> Self {
        CertifiedMotion {
            world,
            min_fraction: 1e-5,
            max_steps: 20_000,
            prefilter: 0.05,
            sweep: 0.0,
            screen: None,
        }
    }

    /// This validator with `screen` asked first in the swept check. Errors when the screen
    /// does not fit the world ([`crate::batch::BallScreen::scene`]: another robot, or a
    /// link with envelopes but no balls).
    pub fn with_screen(self, screen: &'a crate::batch::BallScreen) -> crate::Result<Self> {
        screen.scene(self.world)?;
        Ok(CertifiedMotion {
            screen: Some(screen),
            ..self
        })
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
        if self.swept_free(a, &dq, &link_speed) {
            return Certified::Free;
        }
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

    /// Whether the swept check alone ([`Self::sweep`], before any walk) certifies the
    /// segment `a`–`b` free: `false` where it is off, undecided, or an end is out of
    /// limits. [`Self::check`] runs it after the prefilter; this is its answer on its own,
    /// for tests and for measuring how often it decides.
    pub fn swept(&self, a: &[f64], b: &[f64]) -> bool {
        let w = self.world;
        if a.len() != b.len() || !(w.robot.within_limits(a) && w.robot.within_limits(b)) {
            return false;
        }
        let dq: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
        let link_speed: Vec<f64> = (0..w.robot.links().len())
            .map(|l| w.bound.link_speed(l, &dq))
            .collect();
        self.swept_free(a, &dq, &link_speed)
    }

    /// The swept check: whether states `1/n` apart along `a + t·dq` — `n` the least that
    /// keeps every link's points within [`Self::sweep`] of the nearest state (`n ≥ speed /
    /// 2·sweep`) — all keep each pair apart by the padding plus what its points can move in
    /// half a spacing (`speed / 2n`, per link against obstacles, per pair's relative speed
    /// for self pairs). Any state between lies within half a spacing of a checked one, so
    /// `true` certifies the segment. The capsules decide first; the narrow phase is asked
    /// only where they come within the grown margin (its balls, where it has them, answer
    /// most of those). `false` (undecided) where a pair does not clear its margin, there is
    /// an occupancy map or no narrow phase, or more than [`MAX_SWEEP_STATES`] states would
    /// be needed.
    fn swept_free(&self, a: &[f64], dq: &[f64], link_speed: &[f64]) -> bool {
        let w = self.world;
        if !(self.sweep > 0.0 && self.sweep.is_finite()) || w.occupancy.is_some() {
            return false;
        }
        let Some(narrow) = w.narrow.as_ref() else {
            return false;
        };
        let pair_speed: Vec<f64> = w
            .self_pairs
            .iter()
            .map(|&(i, j)| w.bound.pair_speed(w.capsules[i].0, w.capsules[j].0, dq))
            .collect();
        let fastest = link_speed
            .iter()
            .chain(&pair_speed)
            .fold(0.0f64, |m, v| m.max(*v));
        let n = (fastest / (2.0 * self.sweep)).ceil().max(1.0);
        if n.is_nan() || n > MAX_SWEEP_STATES as f64 {
            return false;
        }
        let n = n as usize;
        let half = 0.5 / n as f64;
        let mut q = a.to_vec();
        // Ends first, then bisection order: an undecided state is found early.
        let mut order = vec![0, n];
        let mut queue = std::collections::VecDeque::from([(0usize, n)]);
        while let Some((lo, hi)) = queue.pop_front() {
            if hi - lo >= 2 {
                let mid = (lo + hi) / 2;
                order.push(mid);
                queue.push_back((lo, mid));
                queue.push_back((mid, hi));
            }
        }
        let at = |i: usize, q: &mut Vec<f64>| {
            let t = i as f64 / n as f64;
            for ((qi, x), d) in q.iter_mut().zip(a).zip(dq) {
                *qi = x + d * t;
            }
        };
        let mut scratch = SweepScratch::default();
        let Some(screen) = self.screen else {
            return order.into_iter().all(|i| {
                at(i, &mut q);
                self.state_clears(
                    narrow,
                    &q,
                    link_speed,
                    &pair_speed,
                    half,
                    None,
                    &mut scratch,
                )
            });
        };
        // The batched screen first, LANES states at a time; the states it leaves undecided
        // go through the capsules and the narrow phase.
        let Ok(scene) = screen.scene(w) else {
            return false;
        };
        let grow_link: Vec<f32> = link_speed.iter().map(|v| (v * half) as f32).collect();
        let grow_pair: Vec<f32> = scene
            .pairs()
            .iter()
            .map(|&(la, lb)| (w.bound.pair_speed(la, lb, dq) * half) as f32)
            .collect();
        let mut lanes = vec![[0.0f32; LANES]; a.len()];
        let mut batch = crate::batch::Scratch::default();
        for chunk in order.chunks(LANES) {
            for (l, &i) in chunk.iter().enumerate() {
                at(i, &mut q);
                for (lane, v) in lanes.iter_mut().zip(&q) {
                    lane[l] = *v as f32;
                }
            }
            for l in chunk.len()..LANES {
                for lane in lanes.iter_mut() {
                    lane[l] = lane[0];
                }
            }
            let active = u8::MAX >> (LANES - chunk.len());
            let cleared = screen
                .clear_lanes(&scene, &lanes, active, &grow_link, &grow_pair, &mut batch)
                .unwrap_or(0);

            for (l, &i) in chunk.iter().enumerate() {
                // A cleared state still needs the pairs the screen leaves to the exact model.
                let only = if cleared & (1 << l) != 0 {
                    if scene.deferred().is_empty() {
                        continue;
                    }
                    Some(scene.deferred())
                } else {
                    None
                };
                at(i, &mut q);
                if !self.state_clears(
                    narrow,
                    &q,
                    link_speed,
                    &pair_speed,
                    half,
                    only,
                    &mut scratch,
                ) {
                    return false;
                }
            }
        }
        true
    }

    /// One state of the swept check ([`Self::swept_free`]) through the capsules and the
    /// narrow phase: whether every pair clears the padding plus what its points can move in
    /// `half` of the segment — with `only`, just those link pairs.
    #[allow(clippy::too_many_arguments)]
    fn state_clears(
        &self,
        narrow: &Arc<dyn NarrowPhase>,
        q: &[f64],
        link_speed: &[f64],
        pair_speed: &[f64],
        half: f64,
        only: Option<&[(usize, usize)]>,
        scratch: &mut SweepScratch,
    ) -> bool {
        let w = self.world;
        let Ok(poses) = w.robot.link_poses(q) else {
            return false;
        };
        let world_caps = &mut scratch.caps;
        world_caps.clear();
        world_caps.extend(w.capsules.iter().map(|(l, c)| c.transformed(&poses[*l])));
        // The (link, obstacle) and link pairs the narrow phase cleared at this state.
        let cleared = &mut scratch.cleared;
        cleared.clear();
        let obstacles = if only.is_some() { 0 } else { w.capsules.len() };
        for ((l, _), c) in w.capsules.iter().zip(world_caps.iter()).take(obstacles) {
            let grow = link_speed[*l] * half;
            for (k, o) in w.obstacles.iter().enumerate() {
                if w.allowed(*l, k) || cleared.contains(&(*l, k)) {
                    continue;
                }
                if o.distance_lower_bound(c, &w.balls[k]) > grow || w.obstacle_distance(k, c) > grow
                {
                    continue;
                }
                if narrow.link_touches_obstacle(*l, &poses[*l], o, w.padding + grow) {
                    return false;
                }
                cleared.push((*l, k));
            }
        }
        let no = w.obstacles.len();
        for (&(i, j), v) in w.self_pairs.iter().zip(pair_speed) {
            let (la, lb) = (w.capsules[i].0, w.capsules[j].0);
            if only.is_some_and(|o| !o.contains(&(la, lb))) {
                continue;
            }
            let (ca, cb) = (&world_caps[i], &world_caps[j]);
            let grow = v * half;
            if segment_segment_distance(&ca.a, &ca.b, &cb.a, &cb.b) - ca.radius - cb.radius > grow {
                continue;
            }
            // Link pairs share `cleared` with obstacles, offset past them.
            let key = (la, no + lb);
            if cleared.contains(&key) {
                continue;
            }
            if narrow.links_touch(la, &poses[la], lb, &poses[lb], w.padding + grow) {
                return false;
            }
            cleared.push(key);
        }
        true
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
        let world_caps: Vec<_> = w
            .capsules
            .iter()
            .map(|(l, c)| (*l, c.transformed(&poses[*l])))
            .collect();
        let lo = self.obstacle_distances(&world_caps, link_speed);
        let map = self.map_distances(&world_caps, link_speed, remaining);
        let pairs = self_pair_distances(w, &world_caps);
        let mut grant = Grant {
            world: w,
            poses,
            world_caps: &world_caps,
            dq,
            link_speed,
            remaining,
            local,
            ready: false,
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
                    step = step.min(grant.step(Who::Link(l), d)?);
                }
            }
            // Map cells have no narrow phase: touching collides.
            if map[l] <= 0.0 {
                return None;
            }
            step = step.min(grant.step(Who::Link(l), map[l])?);
        }
        for (a, b, d) in pairs {
            let v = w.bound.pair_speed(a, b, dq);
            if d <= 0.0 {
                w.narrow.as_ref()?;
                touching.push((Pair::Links(a, b), v));
            } else {
                step = step.min(grant.step(Who::Pair(a, b, v), d)?);
            }
        }
        self.narrow_steps(touching, poses, t, cache, &mut grant, step)
    }

    /// The least capsule distance per `(link, obstacle)` (row-major, `links × obstacles`;
    /// allowed contacts infinite): bounding-ball bounds first, exact distances only where a
    /// bound could limit the step (a bound is itself a valid distance to step by) —
    /// overlapping balls need the distance, then any bound within twice the step so far is
    /// refined, the rest stand.
    fn obstacle_distances(
        &self,
        world_caps: &[(usize, hct_geom::shape::Capsule)],
        link_speed: &[f64],
    ) -> Vec<f64> {
        let w = self.world;
        let no = w.obstacles.len();
        let mut lo = vec![f64::INFINITY; w.robot.links().len() * no];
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
        lo
    }

    /// The least distance per link to the occupancy map's occupied cells (infinite without
    /// a map); cells farther than the link can travel in the `remaining` share of the
    /// segment cannot be reached and are not looked at.
    fn map_distances(
        &self,
        world_caps: &[(usize, hct_geom::shape::Capsule)],
        link_speed: &[f64],
        remaining: f64,
    ) -> Vec<f64> {
        let w = self.world;
        let mut map = vec![f64::INFINITY; w.robot.links().len()];
        if let Some(m) = &w.occupancy {
            for (l, c) in world_caps {
                let reach = link_speed[*l] * remaining;
                let d = m.capsule_distance(c, reach);
                map[*l] = map[*l].min(d);
            }
        }
        map
    }

    /// The narrow phase's steps for the pairs whose capsules touch (`(pair, speed)`), from
    /// `step` so far: a cached distance's bound where it does not limit the step, else the
    /// distance measured (and cached); `None` when a pair collides.
    fn narrow_steps(
        &self,
        touching: Vec<(Pair, f64)>,
        poses: &[Isometry3<f64>],
        t: f64,
        cache: &mut Vec<(Pair, f64, f64)>,
        grant: &mut Grant<'_, '_>,
        mut step: f64,
    ) -> Option<f64> {
        let w = self.world;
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
                Pair::Obstacle(l, _) => grant.step(Who::Link(l), d)?,
                Pair::Links(a, b) => grant.step(Who::Pair(a, b, v), d)?,
            });
        }
        Some(step)
    }
}

/// The least capsule distance per checked link pair `(a, b, d)`, in the world's pair
/// order.
fn self_pair_distances(
    w: &CollisionWorld,
    world_caps: &[(usize, hct_geom::shape::Capsule)],
) -> Vec<(usize, usize, f64)> {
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
    pairs
}

/// The step a pair `d` apart grants at one state of a segment: the configuration-
/// independent one where that reaches the segment's end, else the longer of it and the
/// local one (the state's levers, computed once, on first need; a shorter step than allowed
/// is still free).
struct Grant<'a, 'l> {
    world: &'a CollisionWorld,
    poses: &'a [Isometry3<f64>],
    world_caps: &'a [(usize, hct_geom::shape::Capsule)],
    dq: &'a [f64],
    link_speed: &'a [f64],
    remaining: f64,
    local: &'l mut crate::bound::LocalBound,
    /// Whether `local` holds this state's levers yet.
    ready: bool,
}

impl Grant<'_, '_> {
    /// The step `who`, `d` apart, grants; `None` where the state's levers cannot be had.
    fn step(&mut self, who: Who, d: f64) -> Option<f64> {
        let v = match who {
            Who::Link(l) => self.link_speed[l],
            Who::Pair(_, _, v) => v,
        };
        let global = if v > 0.0 { d / v } else { f64::INFINITY };
        // Within two such steps of the end the state's levers would save at most one
        // step; they cost more than that (measured on the JAKA's random queries).
        if global >= LOCAL_BELOW * self.remaining {
            return Some(global);
        }
        let bound = &self.world.bound;
        if !self.ready {
            bound
                .at_state_into(self.poses, self.world_caps, self.dq, self.local)
                .ok()?;
            self.ready = true;
        }
        Some(match who {
            Who::Link(l) => bound.link_step(self.local, l, d),
            Who::Pair(a, b, _) => bound.pair_step(self.local, a, b, d),
        })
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
