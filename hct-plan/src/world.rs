//! A collision world for a robot of capsules (hct-core's envelopes): obstacles, self
//! collision minus the SRDF's disabled pairs, joint limits. The robot–obstacle pairs are
//! closed-form distances (segment–point, segment–segment, segment–box).

use std::ops::ControlFlow;
use std::sync::Arc;

use hct_geom::robot::Robot;
use hct_geom::shape::{Capsule, Cylinder};
use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{PlanError, Result};
use crate::occupancy::OccupancyMap;
use crate::validity::StateValidator;

/// A static obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Obstacle {
    /// A ball.
    Sphere {
        /// Centre.
        centre: Point3<f64>,
        /// Radius.
        radius: f64,
    },
    /// A capsule (a person's keypart cylinder grown to a capsule is one).
    Capsule(Capsule),
    /// An oriented box with these half extents, centred at `pose`.
    Box {
        /// Centre and orientation.
        pose: Isometry3<f64>,
        /// Half extents.
        half: Vector3<f64>,
    },
    /// A solid cylinder along the local z axis of `pose`, centred there (MoveIt's
    /// cylinder). The capsule broad phase checks the capsule that encloses it; a
    /// [`NarrowPhase`] checks the cylinder itself.
    Cylinder {
        /// Centre and orientation (axis = local z).
        pose: Isometry3<f64>,
        /// Radius.
        radius: f64,
        /// Half its length.
        half_length: f64,
    },
}

impl Obstacle {
    /// A ball containing the obstacle: `(centre, radius)`.
    pub fn bounding_ball(&self) -> (Point3<f64>, f64) {
        match self {
            Obstacle::Sphere { centre, radius } => (*centre, *radius),
            Obstacle::Capsule(c) => (
                Point3::from((c.a.coords + c.b.coords) * 0.5),
                0.5 * (c.b - c.a).norm() + c.radius,
            ),
            Obstacle::Box { pose, half } => (pose * Point3::origin(), half.norm()),
            Obstacle::Cylinder {
                pose,
                radius,
                half_length,
            } => (pose * Point3::origin(), radius.hypot(*half_length)),
        }
    }

    /// A lower bound on [`Obstacle::distance_to`] from bounding balls: a few flops, used to
    /// skip the exact distance where it cannot matter.
    pub fn distance_lower_bound(&self, c: &Capsule, ball: &(Point3<f64>, f64)) -> f64 {
        let mid = Point3::from((c.a.coords + c.b.coords) * 0.5);
        (mid - ball.0).norm() - ball.1 - 0.5 * (c.b - c.a).norm() - c.radius
    }

    /// The capsule the broad phase checks for a cylinder (the smallest one along its axis
    /// that encloses it); `None` for the other shapes, which it checks exactly.
    pub fn broad_phase_capsule(&self) -> Option<Capsule> {
        match self {
            Obstacle::Cylinder {
                pose,
                radius,
                half_length,
            } => Capsule::enclosing_cylinder(pose, *radius, 2.0 * half_length).ok(),
            _ => None,
        }
    }

    /// Distance between the obstacle's surface and the capsule's (≤ 0: they touch or overlap;
    /// for a box the overlap depth is not measured and reported as 0 − radius). For a
    /// cylinder, the distance to its enclosing capsule: a lower bound.
    pub fn distance_to(&self, c: &Capsule) -> f64 {
        match self {
            Obstacle::Cylinder { .. } => match self.broad_phase_capsule() {
                Some(o) => segment_segment_distance(&c.a, &c.b, &o.a, &o.b) - c.radius - o.radius,
                None => f64::NEG_INFINITY,
            },
            Obstacle::Sphere { centre, radius } => {
                (centre - c.closest_on_axis(centre)).norm() - radius - c.radius
            }
            Obstacle::Capsule(o) => {
                segment_segment_distance(&c.a, &c.b, &o.a, &o.b) - c.radius - o.radius
            }
            Obstacle::Box { pose, half } => {
                let (a, b) = (
                    pose.inverse_transform_point(&c.a),
                    pose.inverse_transform_point(&c.b),
                );
                segment_box_distance(&a, &b, half) - c.radius
            }
        }
    }

    fn validate(&self) -> Result<()> {
        // A size is finite and not negative, −0.0 included (parry3d asserts on its sign).
        let size = |v: f64| v.is_finite() && v.is_sign_positive();
        let ok = match self {
            Obstacle::Sphere { centre, radius } => {
                centre.coords.iter().all(|v| v.is_finite()) && size(*radius)
            }
            Obstacle::Capsule(c) => {
                c.a.coords
                    .iter()
                    .chain(c.b.coords.iter())
                    .all(|v| v.is_finite())
                    && size(c.radius)
            }
            Obstacle::Box { pose, half } => {
                pose.translation
                    .vector
                    .iter()
                    .chain(pose.rotation.coords.iter())
                    .all(|v| v.is_finite())
                    && half.iter().all(|h| size(*h))
            }
            Obstacle::Cylinder {
                pose,
                radius,
                half_length,
            } => {
                pose.translation
                    .vector
                    .iter()
                    .chain(pose.rotation.coords.iter())
                    .all(|v| v.is_finite())
                    && size(*radius)
                    && size(*half_length)
            }
        };
        if ok {
            Ok(())
        } else {
            Err(PlanError::InvalidProblem {
                field: "obstacle",
                reason: format!("non-finite or negative dimensions: {self:?}"),
            })
        }
    }
}

pub use hct_geom::query::{segment_box_distance, segment_segment_distance};

/// The person's keypart cylinders (the `cylinders` of hct-core's registered `BodyPose`) as
/// obstacles, each grown by `padding` metres in radius and at both ends: solid cylinders (the
/// broad phase checks their enclosing capsules, a narrow phase the cylinders). Errors on a
/// negative or non-finite padding or a degenerate cylinder.
pub fn person_obstacles(cylinders: &[Cylinder], padding: f64) -> Result<Vec<Obstacle>> {
    if !(padding.is_finite() && padding >= 0.0) {
        return Err(PlanError::InvalidParameter {
            name: "padding".to_owned(),
            value: padding,
            reason: "must be finite and >= 0".to_owned(),
        });
    }
    cylinders
        .iter()
        .map(|c| {
            let centre = c.base + c.axis.into_inner() * (0.5 * c.length);
            let rot = nalgebra::UnitQuaternion::rotation_between(&Vector3::z(), &c.axis)
                .unwrap_or_else(|| {
                    // Anti-parallel: a half turn about x.
                    nalgebra::UnitQuaternion::from_axis_angle(
                        &Vector3::x_axis(),
                        std::f64::consts::PI,
                    )
                });
            let o = Obstacle::Cylinder {
                pose: Isometry3::from_parts(centre.coords.into(), rot),
                radius: c.radius + padding,
                half_length: 0.5 * c.length + padding,
            };
            o.validate().map(|()| o)
        })
        .collect()
}

/// An exact second opinion on the pairs the capsule envelopes say touch (parry3d meshes in
/// `hct_plan::mesh`, feature `mesh`; any other exact model plugs in here). The capsules
/// contain the links' geometry, so a pair they keep apart is apart; a pair they say touches
/// is asked here.
pub trait NarrowPhase: std::fmt::Debug + Send + Sync {
    /// Whether robot links `a` and `b`, at these world poses, come within `margin` metres
    /// of each other (`margin = 0`: intersect).
    fn links_touch(
        &self,
        a: usize,
        pose_a: &Isometry3<f64>,
        b: usize,
        pose_b: &Isometry3<f64>,
        margin: f64,
    ) -> bool;

    /// Whether robot link `link` at world pose `pose` comes within `margin` of `obstacle`.
    fn link_touches_obstacle(
        &self,
        link: usize,
        pose: &Isometry3<f64>,
        obstacle: &Obstacle,
        margin: f64,
    ) -> bool;

    /// The separation of links `a` and `b` (0 when they intersect; never more than the
    /// truth: certified motion checking steps by it).
    fn links_distance(
        &self,
        a: usize,
        pose_a: &Isometry3<f64>,
        b: usize,
        pose_b: &Isometry3<f64>,
    ) -> f64;

    /// The separation of link `link` and `obstacle` (0 when they intersect; never more than
    /// the truth).
    fn link_obstacle_distance(
        &self,
        link: usize,
        pose: &Isometry3<f64>,
        obstacle: &Obstacle,
    ) -> f64;
}

/// A robot, its padded capsules, and static obstacles.
#[derive(Debug, Clone)]
pub struct CollisionWorld {
    pub(crate) robot: Robot,
    pub(crate) padding: f64,
    pub(crate) obstacles: Vec<Obstacle>,
    /// Each obstacle's bounding ball.
    pub(crate) balls: Vec<(Point3<f64>, f64)>,
    /// Each cylinder obstacle's enclosing capsule (computed once, not per query).
    pub(crate) cylinder_caps: Vec<Option<Capsule>>,
    /// `(link, capsule)` in the link frame, padded.
    pub(crate) capsules: Vec<(usize, Capsule)>,
    /// Capsule index pairs checked for self collision.
    pub(crate) self_pairs: Vec<(usize, usize)>,
    /// `(link, obstacle)` pairs allowed to touch (a base on its pedestal).
    pub(crate) allowed: Vec<(usize, usize)>,
    /// The occupancy map of the person's points, shared with whoever updates it.
    pub(crate) occupancy: Option<Arc<OccupancyMap>>,
    /// The exact check of pairs the capsules say touch.
    pub(crate) narrow: Option<Arc<dyn NarrowPhase>>,
    /// Speed bounds for certified motion checking.
    pub(crate) bound: crate::bound::MotionBound,
}

/// How far [`CollisionWorld::clearance`] looks for occupied map cells beyond a capsule's
/// surface, metres; farther cells read as `+∞`.
pub const MAP_CLEARANCE_CUTOFF: f64 = 0.5;

impl CollisionWorld {
    /// A world for `robot` with its envelopes grown by `padding` metres. Self collision is
    /// checked between capsules of different links whose pair the SRDF does not disable and
    /// that a movable joint separates (rigidly attached links never change their overlap).
    pub fn new(robot: Robot, padding: f64) -> Result<Self> {
        if !(padding.is_finite() && padding >= 0.0) {
            return Err(PlanError::InvalidParameter {
                name: "padding".to_owned(),
                value: padding,
                reason: "must be finite and >= 0".to_owned(),
            });
        }
        let capsules: Vec<(usize, Capsule)> = robot
            .envelopes()
            .iter()
            .enumerate()
            .flat_map(|(l, caps)| caps.iter().map(move |c| (l, c.padded(padding))))
            .collect();
        let bound = crate::bound::MotionBound::new(&robot, padding);
        let mut self_pairs = Vec::new();
        for i in 0..capsules.len() {
            for j in i + 1..capsules.len() {
                let (a, b) = (capsules[i].0, capsules[j].0);
                // Links with no movable joint between them keep their relative pose: they
                // touch in every configuration (a model error, which MoveIt's SRDF marks
                // "Always" and disables) or in none, so checking them tells nothing.
                if robot.pair_checked(a, b) && bound.moves_relative(a, b) {
                    self_pairs.push((i, j));
                }
            }
        }
        Ok(CollisionWorld {
            padding,
            obstacles: Vec::new(),
            balls: Vec::new(),
            cylinder_caps: Vec::new(),
            capsules,
            self_pairs,
            allowed: Vec::new(),
            occupancy: None,
            narrow: None,
            bound,
            robot,
        })
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The envelope padding, metres.
    pub fn padding(&self) -> f64 {
        self.padding
    }

    /// Adds an obstacle. Errors on non-finite or negative dimensions.
    pub fn add_obstacle(&mut self, o: Obstacle) -> Result<()> {
        o.validate()?;
        self.balls.push(o.bounding_ball());
        self.cylinder_caps.push(o.broad_phase_capsule());
        self.obstacles.push(o);
        Ok(())
    }

    /// The obstacles.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Lets a link touch one obstacle (by index in [`CollisionWorld::obstacles`]): a base
    /// standing on its pedestal. Errors on an unknown link or obstacle.
    pub fn allow_contact(&mut self, link: &str, obstacle: usize) -> Result<()> {
        let l = self.robot.link_index(link).ok_or_else(|| {
            PlanError::Core(hct_geom::HctError::Unknown {
                what: "link",
                name: link.to_owned(),
            })
        })?;
        if obstacle >= self.obstacles.len() {
            return Err(PlanError::InvalidProblem {
                field: "obstacle",
                reason: format!("no obstacle {obstacle} (have {})", self.obstacles.len()),
            });
        }
        self.allowed.push((l, obstacle));
        Ok(())
    }

    /// Checks the robot against this occupancy map too (its occupied cells as cubes), or no
    /// map with `None`. The map is shared: a perception loop builds the next map while
    /// planners hold this one.
    pub fn set_occupancy(&mut self, map: Option<Arc<OccupancyMap>>) {
        self.occupancy = map;
    }

    /// The occupancy map checked, if any.
    pub fn occupancy(&self) -> Option<&Arc<OccupancyMap>> {
        self.occupancy.as_ref()
    }

    /// Re-checks robot–obstacle and self pairs whose capsules touch with this exact model
    /// (`None`: the capsules decide, conservatively). The envelope padding becomes the
    /// narrow phase's margin. Occupancy-map cells stay checked against the capsules.
    pub fn set_narrow_phase(&mut self, narrow: Option<Arc<dyn NarrowPhase>>) {
        self.narrow = narrow;
    }

    /// The narrow phase, if any.
    pub fn narrow_phase(&self) -> Option<&Arc<dyn NarrowPhase>> {
        self.narrow.as_ref()
    }

    /// Whether the pair the capsules say touches really does (the narrow phase's answer, or
    /// `true` without one).
    fn confirm(&self, link: usize, other: Other, poses: &[Isometry3<f64>]) -> bool {
        let Some(n) = &self.narrow else {
            return true;
        };
        match other {
            Other::Obstacle(k) => {
                n.link_touches_obstacle(link, &poses[link], &self.obstacles[k], self.padding)
            }
            Other::Link(m) => n.links_touch(link, &poses[link], m, &poses[m], self.padding),
            Other::Map => true,
        }
    }

    /// [`Obstacle::distance_to`] for obstacle `k`, a cylinder through its cached capsule.
    pub(crate) fn obstacle_distance(&self, k: usize, c: &Capsule) -> f64 {
        match &self.cylinder_caps[k] {
            Some(o) => segment_segment_distance(&c.a, &c.b, &o.a, &o.b) - c.radius - o.radius,
            None => self.obstacles[k].distance_to(c),
        }
    }

    pub(crate) fn allowed(&self, link: usize, obstacle: usize) -> bool {
        self.allowed.contains(&(link, obstacle))
    }

    /// Visits every checked pair at `poses` — each capsule against each obstacle it may not
    /// touch, then against the occupancy map (cells within `map_cutoff` of it), then the
    /// self-collision pairs — with `(link, other, surface distance)`; an obstacle whose
    /// bounding-ball bound exceeds `exact_above` is reported with that lower bound instead of
    /// its distance. Stops early when `visit` breaks.
    fn for_each_pair(
        &self,
        poses: &[Isometry3<f64>],
        map_cutoff: f64,
        exact_above: f64,
        mut visit: impl FnMut(usize, Other, f64) -> ControlFlow<()>,
    ) -> Result<()> {
        let world: Vec<Capsule> = self
            .capsules
            .iter()
            .map(|(l, c)| c.transformed(&poses[*l]))
            .collect();
        for ((l, _), c) in self.capsules.iter().zip(&world) {
            for (k, o) in self.obstacles.iter().enumerate() {
                if self.allowed(*l, k) {
                    continue;
                }
                // Far apart by the bounding balls: the bound stands in for the distance.
                let lb = o.distance_lower_bound(c, &self.balls[k]);
                let d = if lb > exact_above {
                    lb
                } else {
                    self.obstacle_distance(k, c)
                };
                if visit(*l, Other::Obstacle(k), d).is_break() {
                    return Ok(());
                }
            }
            if let Some(map) = &self.occupancy {
                let d = map.capsule_distance(c, map_cutoff);
                if d.is_finite() && visit(*l, Other::Map, d).is_break() {
                    return Ok(());
                }
            }
        }
        for &(i, j) in &self.self_pairs {
            let (a, b) = (&world[i], &world[j]);
            let d = segment_segment_distance(&a.a, &a.b, &b.a, &b.b) - a.radius - b.radius;
            if visit(self.capsules[i].0, Other::Link(self.capsules[j].0), d).is_break() {
                return Ok(());
            }
        }
        Ok(())
    }

    /// Every touching pair at `q`, as `(link, other, capsule distance)` where `other` names
    /// an obstacle (`obstacle N`), the occupancy map or another link: what makes a state
    /// invalid (with a narrow phase, only the pairs it confirms). Errors on a bad
    /// configuration.
    pub fn contacts(&self, q: &[f64]) -> Result<Vec<(String, String, f64)>> {
        let name = |l: usize| self.robot.links()[l].name.clone();
        let mut out = Vec::new();
        let poses = self.robot.link_poses(q)?;
        let mut seen = Vec::new();
        self.for_each_pair(&poses, 0.0, 0.0, |l, other, d| {
            if d <= 0.0 && !seen.contains(&(l, other)) && self.confirm(l, other, &poses) {
                seen.push((l, other));
                let other = match other {
                    Other::Obstacle(k) => format!("obstacle {k}"),
                    Other::Map => "occupancy map".to_owned(),
                    Other::Link(m) => name(m),
                };
                out.push((name(l), other, d));
            }
            ControlFlow::Continue(())
        })?;
        Ok(out)
    }

    /// The smallest capsule surface distance at `q` over robot–obstacle, robot–map (up to
    /// [`MAP_CLEARANCE_CUTOFF`]) and checked self pairs (negative: the capsules touch), or
    /// `+∞` with nothing to hit: a lower bound on the true clearance (the narrow phase is not
    /// asked). Errors on a bad configuration.
    pub fn clearance(&self, q: &[f64]) -> Result<f64> {
        let mut best = f64::INFINITY;
        let poses = self.robot.link_poses(q)?;
        self.for_each_pair(&poses, MAP_CLEARANCE_CUTOFF, f64::INFINITY, |_, _, d| {
            best = best.min(d);
            ControlFlow::Continue(())
        })?;
        Ok(best)
    }
}

impl CollisionWorld {
    /// A seeded random configuration within `bounds` whose clearance exceeds
    /// `min_clearance` and which `accept` approves (given the configuration and the link
    /// poses), within `tries` draws; `None` when none was found. Errors on bounds of the
    /// wrong length.
    pub fn sample_valid(
        &self,
        bounds: &[(f64, f64)],
        rng: &mut hct_geom::rng::SplitMix64,
        min_clearance: f64,
        tries: usize,
        accept: impl Fn(&[f64], &[Isometry3<f64>]) -> bool,
    ) -> Result<Option<Vec<f64>>> {
        if bounds.len() != self.robot.dof() {
            return Err(PlanError::InvalidProblem {
                field: "bounds",
                reason: format!("{} ranges for {} joints", bounds.len(), self.robot.dof()),
            });
        }
        for _ in 0..tries {
            let q: Vec<f64> = bounds.iter().map(|&(lo, hi)| rng.range(lo, hi)).collect();
            let poses = self.robot.link_poses(&q)?;
            if accept(&q, &poses)
                && self.robot.within_limits(&q)
                && self.clearance(&q)? > min_clearance
            {
                return Ok(Some(q));
            }
        }
        Ok(None)
    }
}

/// What a robot capsule was checked against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Other {
    Obstacle(usize),
    Map,
    Link(usize),
}

impl StateValidator for CollisionWorld {
    /// Valid: right length, finite, within limits, and no capsule touching an obstacle, an
    /// occupied map cell or a checked capsule of another link — unless the narrow phase,
    /// when set, finds that pair apart.
    fn is_valid(&self, q: &[f64]) -> bool {
        if !self.robot.within_limits(q) {
            return false;
        }
        let Ok(poses) = self.robot.link_poses(q) else {
            return false;
        };
        let mut free = true;
        // Link pairs already confirmed free by the narrow phase (a link has several capsules).
        let mut cleared: Vec<(usize, Other)> = Vec::new();
        let checked = self.for_each_pair(&poses, 0.0, 0.0, |l, other, d| {
            if d > 0.0 || cleared.contains(&(l, other)) {
                return ControlFlow::Continue(());
            }
            if self.narrow.is_some() && !self.confirm(l, other, &poses) {
                cleared.push((l, other));
                return ControlFlow::Continue(());
            }
            free = false;
            ControlFlow::Break(())
        });
        checked.is_ok() && free
    }
}
