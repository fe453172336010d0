//! The batched sphere screen: [`LANES`] configurations checked in one pass against a
//! world's obstacles and self pairs with the robot's sphere envelopes ([`crate::spheres`]),
//! forward kinematics in the same batch. Structure of arrays, `f32` lanes (plain arrays the
//! compiler vectorises on stable Rust), as VAMP checks motions.
//!
//! It is a screen, not a verdict: a lane comes back *cleared* when every ball is farther
//! than its margin from every obstacle it may not touch and from every ball of every
//! checked link pair — and since the balls hold the links' geometry, so is the geometry.
//! A lane not cleared is undecided, and the caller asks the exact model. Link pairs whose
//! balls touch at most states (the UR5's base and upper arm, 15 mm apart on the meshes) are
//! left to the caller ([`BallScreen::deferred`]): a cleared lane is clear of everything
//! else. The `f32`
//! rounding is covered by [`SLACK`] added to every margin, so a cleared lane is also
//! cleared by the `f64` reference [`BallScreen::clears_scalar`] (a test checks both ways on
//! seeded states).
//!
//! [`crate::CertifiedMotion`] uses it in its swept check ([`crate::CertifiedMotion::sweep`])
//! where it has one ([`crate::CertifiedMotion::with_screen`]).

// Lane loops index several arrays at once (what the compiler vectorises), and `!(d > m)`
// keeps a NaN distance touching: both lints argue against the point of this module.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

use std::sync::Arc;

use hct_geom::robot::{JointKind, Robot};
use nalgebra::Isometry3;

use crate::error::{PlanError, Result};
use crate::spheres::{self, Ball};
use crate::world::{CollisionWorld, Obstacle};

/// Configurations per pass.
pub const LANES: usize = 8;

/// Added to every margin, metres: more than the `f32` rounding of a pose through a chain of
/// a few metres (about 1e-6 m) and of a distance, so the batch never clears what the `f64`
/// reference does not — for joint values and link positions within [`MAX_ABS`].
pub const SLACK: f32 = 1e-4;

/// The largest joint value (rad or m) and link coordinate (m) a lane may have to be cleared:
/// there `f32`'s half ulp is 3.8e-6, well inside [`SLACK`] over a few metres of chain; a
/// lane beyond is left undecided (NaN included).
pub const MAX_ABS: f32 = 64.0;

type Lane = [f32; LANES];

const ZERO: Lane = [0.0; LANES];

/// One joint of the forward-kinematics program, in `f32`.
#[derive(Debug, Clone, Copy)]
struct FkJoint {
    parent: usize,
    child: usize,
    /// The joint origin's rotation (row major) and translation.
    rot: [f32; 9],
    trans: [f32; 3],
    /// 0 fixed, 1 revolute, 2 prismatic.
    kind: u8,
    /// Index into the configuration.
    q: usize,
    /// The axis, its cross-product matrix `K` and `K²` (Rodrigues: `R = I + sin θ K + (1 −
    /// cos θ) K²`).
    axis: [f32; 3],
    k: [f32; 9],
    k2: [f32; 9],
}

/// A link's pose in every lane: rotation (row major) and translation.
#[derive(Debug, Clone, Copy)]
struct Pose8 {
    r: [Lane; 9],
    t: [Lane; 3],
}

const IDENTITY: Pose8 = Pose8 {
    r: [
        [1.0; LANES],
        ZERO,
        ZERO,
        ZERO,
        [1.0; LANES],
        ZERO,
        ZERO,
        ZERO,
        [1.0; LANES],
    ],
    t: [ZERO; 3],
};

/// A robot's sphere envelopes and forward kinematics, prepared for batched checks. Built
/// once per robot ([`BallScreen::new`]); a world's obstacles and pairs are read at each
/// check ([`BallScreen::scene`]).
#[derive(Debug, Clone)]
pub struct BallScreen {
    robot: Robot,
    balls: Arc<Vec<Vec<Ball>>>,
    joints: Vec<FkJoint>,
    /// Link `l`'s balls are `start[l]..start[l + 1]` of the arrays below.
    start: Vec<usize>,
    cx: Vec<f32>,
    cy: Vec<f32>,
    cz: Vec<f32>,
    r: Vec<f32>,
    /// Per link the ball holding its balls, in its frame (`[x, y, z, radius]`; radius < 0
    /// for a link without balls).
    bound: Vec<[f32; 4]>,
    /// Link pairs whose balls touch at most states ([`DEFER_SHARE`] of
    /// [`DEFER_SAMPLES`] seeded ones): the screen leaves them to the caller's exact model
    /// rather than leave every state undecided.
    deferred: Vec<(usize, usize)>,
}

/// Seeded configurations over the joint limits (continuous joints over one turn) at which
/// [`BallScreen::new`] measures how often each link pair's balls touch.
pub const DEFER_SAMPLES: usize = 256;

/// The share of [`DEFER_SAMPLES`] at which a link pair's balls touching defers the pair to
/// the exact model ([`BallScreen::deferred`]).
pub const DEFER_SHARE: f64 = 0.5;

/// An obstacle in `f32`, boxes and cylinders with their inverse pose.
#[derive(Debug, Clone, Copy)]
enum Shape {
    Sphere {
        c: [f32; 3],
        r: f32,
    },
    Capsule {
        a: [f32; 3],
        ab: [f32; 3],
        inv_len2: f32,
        r: f32,
    },
    /// `rt` = the pose's rotation transposed (row major), `t` its translation.
    Box {
        rt: [f32; 9],
        t: [f32; 3],
        h: [f32; 3],
    },
    Cylinder {
        rt: [f32; 9],
        t: [f32; 3],
        r: f32,
        h: f32,
    },
}

/// A world's obstacles and checked pairs as the screen reads them ([`BallScreen::scene`]).
#[derive(Debug, Clone)]
pub struct Scene {
    shapes: Vec<(Shape, [f32; 4])>,
    /// `(link, obstacle)` pairs allowed to touch.
    allowed: Vec<(usize, usize)>,
    /// Link pairs checked for self collision.
    pairs: Vec<(usize, usize)>,
    /// The world's link pairs the screen leaves to the exact model.
    deferred: Vec<(usize, usize)>,
    padding: f32,
    /// The screen's link and ball counts (a scene is read by the screen that built it).
    sizes: (usize, usize),
}

impl Scene {
    /// The link pairs the screen checks for self collision, in the order
    /// [`BallScreen::clear_lanes`] takes their growths.
    pub fn pairs(&self) -> &[(usize, usize)] {
        &self.pairs
    }

    /// The world's self pairs the screen does not check ([`BallScreen::deferred`]): a lane
    /// it clears is free of everything else, and these the caller checks.
    pub fn deferred(&self) -> &[(usize, usize)] {
        &self.deferred
    }
}

fn f32s<const N: usize>(v: impl Iterator<Item = f64>) -> [f32; N] {
    let mut out = [0.0f32; N];
    for (o, x) in out.iter_mut().zip(v) {
        *o = x as f32;
    }
    out
}

fn rot_rows(iso: &Isometry3<f64>, transpose: bool) -> [f32; 9] {
    let m = iso.rotation.to_rotation_matrix().into_inner();
    let m = if transpose { m.transpose() } else { m };
    f32s((0..9).map(|i| m[(i / 3, i % 3)]))
}

impl BallScreen {
    /// The screen for `robot` with `balls` per link (in link order, each in its link's
    /// frame, as [`spheres::robot_balls`] gives). Errors on another number of links, or a
    /// non-finite or negative ball.
    pub fn new(robot: &Robot, balls: Arc<Vec<Vec<Ball>>>) -> Result<BallScreen> {
        if balls.len() != robot.links().len() {
            return Err(PlanError::InvalidProblem {
                field: "balls",
                reason: format!(
                    "{} links of balls for a robot of {}",
                    balls.len(),
                    robot.links().len()
                ),
            });
        }
        let mut joints = Vec::new();
        let mut qi = 0;
        for j in robot.joints() {
            let kind = match j.kind {
                JointKind::Fixed => 0,
                JointKind::Revolute | JointKind::Continuous => 1,
                JointKind::Prismatic => 2,
            };
            let a = j.axis.into_inner();
            let k = nalgebra::Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0);
            let k2 = k * k;
            joints.push(FkJoint {
                parent: j.parent,
                child: j.child,
                rot: rot_rows(&j.origin, false),
                trans: f32s(j.origin.translation.vector.iter().copied()),
                kind,
                q: qi,
                axis: f32s(a.iter().copied()),
                k: f32s((0..9).map(|i| k[(i / 3, i % 3)])),
                k2: f32s((0..9).map(|i| k2[(i / 3, i % 3)])),
            });
            if kind != 0 {
                qi += 1;
            }
        }
        let (mut start, mut cx, mut cy, mut cz, mut r, mut bound) =
            (vec![0], vec![], vec![], vec![], vec![], vec![]);
        for (l, link) in balls.iter().enumerate() {
            for b in link {
                if !(b.centre.coords.iter().all(|v| v.is_finite())
                    && b.radius.is_finite()
                    && b.radius >= 0.0)
                {
                    return Err(PlanError::InvalidProblem {
                        field: "balls",
                        reason: format!("link {l}: ball {b:?} is not finite and non-negative"),
                    });
                }
                cx.push(b.centre.x as f32);
                cy.push(b.centre.y as f32);
                cz.push(b.centre.z as f32);
                r.push(b.radius as f32);
            }
            start.push(cx.len());
            bound.push(if link.is_empty() {
                [0.0, 0.0, 0.0, -1.0]
            } else {
                let c = link
                    .iter()
                    .fold(nalgebra::Vector3::zeros(), |s, b| s + b.centre.coords)
                    / link.len() as f64;
                let rad = link
                    .iter()
                    .map(|b| (b.centre.coords - c).norm() + b.radius)
                    .fold(0.0f64, f64::max);
                // Rounded outwards.
                [
                    c.x as f32,
                    c.y as f32,
                    c.z as f32,
                    (rad * (1.0 + 1e-6) + 1e-6) as f32,
                ]
            });
        }
        let mut screen = BallScreen {
            robot: robot.clone(),
            balls,
            joints,
            start,
            cx,
            cy,
            cz,
            r,
            bound,
            deferred: Vec::new(),
        };
        screen.deferred = screen.always_touching();
        Ok(screen)
    }

    /// The link pairs (both with balls) whose balls touch at more than [`DEFER_SHARE`] of
    /// [`DEFER_SAMPLES`] seeded configurations; [`BallScreen::scene`] defers those of them
    /// a world checks.
    fn always_touching(&self) -> Vec<(usize, usize)> {
        let nl = self.balls.len();
        let mut rng = hct_geom::rng::SplitMix64::new(0x5eed_ba11);
        let limits: Vec<(f64, f64)> = self
            .robot
            .active_joints()
            .map(|j| {
                let (lo, hi) = (j.limits.lower, j.limits.upper);
                if lo.is_finite() && hi.is_finite() && lo <= hi {
                    (lo, hi)
                } else {
                    (-std::f64::consts::PI, std::f64::consts::PI)
                }
            })
            .collect();
        let mut count = vec![0usize; nl * nl];
        for _ in 0..DEFER_SAMPLES {
            let q: Vec<f64> = limits.iter().map(|&(lo, hi)| rng.range(lo, hi)).collect();
            let Ok(poses) = self.robot.link_poses(&q) else {
                continue;
            };
            for a in 0..nl {
                for b in a + 1..nl {
                    if self.balls[a].is_empty() || self.balls[b].is_empty() {
                        continue;
                    }
                    let d = spheres::balls_distance(
                        &self.balls[a],
                        &poses[a],
                        &self.balls[b],
                        &poses[b],
                        0.0,
                    );
                    if d <= 0.0 {
                        count[a * nl + b] += 1;
                    }
                }
            }
        }
        let mut out = Vec::new();
        for a in 0..nl {
            for b in a + 1..nl {
                if count[a * nl + b] as f64 > DEFER_SHARE * DEFER_SAMPLES as f64 {
                    out.push((a, b));
                }
            }
        }
        out
    }

    /// The link pairs `(lower, higher)` the screen leaves to the exact model: their balls
    /// touch at most states, so screening them would leave nearly every state undecided.
    /// [`Scene::deferred`] lists those a world checks.
    pub fn deferred(&self) -> &[(usize, usize)] {
        &self.deferred
    }

    /// The screen for `robot` over balls that hold its envelope capsules
    /// ([`spheres::capsule_balls`] at `spacing`): as tight as the capsule broad phase, a
    /// few per cent looser. Errors as [`spheres::capsule_balls`] does.
    pub fn from_capsules(robot: &Robot, spacing: f64) -> Result<BallScreen> {
        let balls = robot
            .envelopes()
            .iter()
            .map(|caps| spheres::capsule_balls(caps, spacing))
            .collect::<Result<Vec<_>>>()?;
        BallScreen::new(robot, Arc::new(balls))
    }

    /// The balls, per link.
    pub fn balls(&self) -> &[Vec<Ball>] {
        &self.balls
    }

    /// `world`'s obstacles, allowed contacts and self pairs (capsule pairs merged per link
    /// pair) as the screen reads them. Errors when `world`'s robot has another number of
    /// links or joints than the screen's, or a link with envelopes has no balls.
    pub fn scene(&self, world: &CollisionWorld) -> Result<Scene> {
        if world.robot.links().len() != self.robot.links().len()
            || world.robot.dof() != self.robot.dof()
        {
            return Err(PlanError::InvalidProblem {
                field: "world",
                reason: "its robot is not the screen's".to_owned(),
            });
        }
        // A link the world checks must have balls, or the screen would clear it unseen.
        if let Some((l, _)) = world
            .capsules
            .iter()
            .find(|(l, _)| self.balls.get(*l).is_none_or(Vec::is_empty))
        {
            return Err(PlanError::InvalidProblem {
                field: "balls",
                reason: format!("link {l} has envelopes but no balls"),
            });
        }
        let shapes = world
            .obstacles
            .iter()
            .zip(&world.balls)
            .map(|(o, (c, rad))| {
                let s = match o {
                    Obstacle::Sphere { centre, radius } => Shape::Sphere {
                        c: f32s(centre.coords.iter().copied()),
                        r: *radius as f32,
                    },
                    Obstacle::Capsule(c) => {
                        let ab = c.b - c.a;
                        let l2 = ab.norm_squared();
                        Shape::Capsule {
                            a: f32s(c.a.coords.iter().copied()),
                            ab: f32s(ab.iter().copied()),
                            inv_len2: if l2 > 0.0 { (1.0 / l2) as f32 } else { 0.0 },
                            r: c.radius as f32,
                        }
                    }
                    Obstacle::Box { pose, half } => Shape::Box {
                        rt: rot_rows(pose, true),
                        t: f32s(pose.translation.vector.iter().copied()),
                        h: f32s(half.iter().copied()),
                    },
                    Obstacle::Cylinder {
                        pose,
                        radius,
                        half_length,
                    } => Shape::Cylinder {
                        rt: rot_rows(pose, true),
                        t: f32s(pose.translation.vector.iter().copied()),
                        r: *radius as f32,
                        h: *half_length as f32,
                    },
                };
                (
                    s,
                    [
                        c.x as f32,
                        c.y as f32,
                        c.z as f32,
                        (rad * (1.0 + 1e-6)) as f32,
                    ],
                )
            })
            .collect();
        let mut pairs: Vec<(usize, usize)> = Vec::new();
        let mut deferred: Vec<(usize, usize)> = Vec::new();
        for &(i, j) in &world.self_pairs {
            let p = (world.capsules[i].0, world.capsules[j].0);
            let key = (p.0.min(p.1), p.0.max(p.1));
            let list = if self.deferred.contains(&key) {
                &mut deferred
            } else {
                &mut pairs
            };
            if !list.contains(&p) {
                list.push(p);
            }
        }
        Ok(Scene {
            shapes,
            allowed: world.allowed.clone(),
            pairs,
            deferred,
            padding: world.padding as f32,
            sizes: (self.balls.len(), self.r.len()),
        })
    }

    /// Every link's pose in every lane: `q[j]` holds joint `j`'s value in each lane.
    fn poses(&self, q: &[Lane], out: &mut Vec<Pose8>) {
        out.clear();
        out.resize(self.robot.links().len(), IDENTITY);
        for j in &self.joints {
            let p = out[j.parent];
            // A = Rp · Ro, tA = tp + Rp · to.
            let mut a = [ZERO; 9];
            let mut ta = p.t;
            for i in 0..3 {
                for k in 0..3 {
                    for l in 0..LANES {
                        a[i * 3 + k][l] = p.r[i * 3][l] * j.rot[k]
                            + p.r[i * 3 + 1][l] * j.rot[3 + k]
                            + p.r[i * 3 + 2][l] * j.rot[6 + k];
                    }
                }
                for l in 0..LANES {
                    ta[i][l] += p.r[i * 3][l] * j.trans[0]
                        + p.r[i * 3 + 1][l] * j.trans[1]
                        + p.r[i * 3 + 2][l] * j.trans[2];
                }
            }
            let child = match j.kind {
                1 => {
                    let (mut s, mut c1) = (ZERO, ZERO);
                    for l in 0..LANES {
                        let (sn, cs) = f64::from(q[j.q][l]).sin_cos();
                        s[l] = sn as f32;
                        c1[l] = (1.0 - cs) as f32;
                    }
                    // M = I + s K + c1 K²; R = A · M.
                    let mut m = [ZERO; 9];
                    for e in 0..9 {
                        let id = if e % 4 == 0 { 1.0 } else { 0.0 };
                        for l in 0..LANES {
                            m[e][l] = id + s[l] * j.k[e] + c1[l] * j.k2[e];
                        }
                    }
                    let mut r = [ZERO; 9];
                    for i in 0..3 {
                        for k in 0..3 {
                            for l in 0..LANES {
                                r[i * 3 + k][l] = a[i * 3][l] * m[k][l]
                                    + a[i * 3 + 1][l] * m[3 + k][l]
                                    + a[i * 3 + 2][l] * m[6 + k][l];
                            }
                        }
                    }
                    Pose8 { r, t: ta }
                }
                2 => {
                    let mut t = ta;
                    for (i, ti) in t.iter_mut().enumerate() {
                        for l in 0..LANES {
                            let v = q[j.q][l];
                            ti[l] += (a[i * 3][l] * j.axis[0]
                                + a[i * 3 + 1][l] * j.axis[1]
                                + a[i * 3 + 2][l] * j.axis[2])
                                * v;
                        }
                    }
                    Pose8 { r: a, t }
                }
                _ => Pose8 { r: a, t: ta },
            };
            out[j.child] = child;
        }
    }

    /// The lanes of `active` (a bit per lane) whose configuration the balls clear: every
    /// ball of link `l` farther than `padding + grow_link[l]` (+ [`SLACK`]) from each
    /// obstacle `l` may not touch, and every ball of each pair `scene.pairs()[p]` farther
    /// than `padding + grow_pair[p]` (+ [`SLACK`]) from every ball of the other link.
    /// `q[j]` holds joint `j`'s value per lane; `scratch` is reused between calls.
    /// Lanes outside `active` come back clear of the mask. Errors on a configuration of
    /// another length or growths of another count (never on the values: a non-finite one
    /// clears nothing).
    pub fn clear_lanes(
        &self,
        scene: &Scene,
        q: &[[f32; LANES]],
        active: u8,
        grow_link: &[f32],
        grow_pair: &[f32],
        scratch: &mut Scratch,
    ) -> Result<u8> {
        let nl = self.robot.links().len();
        if q.len() != self.robot.dof()
            || grow_link.len() != nl
            || grow_pair.len() != scene.pairs.len()
            || scene.sizes != (self.balls.len(), self.r.len())
        {
            return Err(PlanError::InvalidProblem {
                field: "batch",
                reason: format!(
                    "{} joints, {} link and {} pair growths for a robot of {} joints and {nl} \
                     links with {} pairs (or a scene of another screen)",
                    q.len(),
                    grow_link.len(),
                    grow_pair.len(),
                    self.robot.dof(),
                    scene.pairs.len()
                ),
            });
        }
        let full: u8 = if LANES >= 8 {
            u8::MAX
        } else {
            (1u8 << LANES) - 1
        };
        // Lanes already undecided (or not asked).
        let mut bad: u8 = !active & full;
        for (l, lane) in (0..LANES).zip(0u32..) {
            // Beyond MAX_ABS the f32 rounding could exceed SLACK: undecided.
            let small = q.iter().all(|j| j[l].abs() <= MAX_ABS);
            if !small {
                bad |= 1 << lane;
            }
        }
        if bad == full {
            return Ok(0);
        }
        self.poses(q, &mut scratch.poses);
        // Ball centres in the world, per lane.
        let nb = self.r.len();
        scratch.wx.resize(nb, ZERO);
        scratch.wy.resize(nb, ZERO);
        scratch.wz.resize(nb, ZERO);
        scratch.bx.resize(nl, ZERO);
        scratch.by.resize(nl, ZERO);
        scratch.bz.resize(nl, ZERO);
        for link in 0..nl {
            let p = &scratch.poses[link];
            let place = |x: f32, y: f32, z: f32, ox: &mut Lane, oy: &mut Lane, oz: &mut Lane| {
                for l in 0..LANES {
                    ox[l] = p.r[0][l] * x + p.r[1][l] * y + p.r[2][l] * z + p.t[0][l];
                    oy[l] = p.r[3][l] * x + p.r[4][l] * y + p.r[5][l] * z + p.t[1][l];
                    oz[l] = p.r[6][l] * x + p.r[7][l] * y + p.r[8][l] * z + p.t[2][l];
                }
            };
            let b = self.bound[link];
            place(
                b[0],
                b[1],
                b[2],
                &mut scratch.bx[link],
                &mut scratch.by[link],
                &mut scratch.bz[link],
            );
            for i in self.start[link]..self.start[link + 1] {
                let (ox, oy, oz) = (&mut scratch.wx[i], &mut scratch.wy[i], &mut scratch.wz[i]);
                place(self.cx[i], self.cy[i], self.cz[i], ox, oy, oz);
            }
        }
        for link in 0..nl {
            for l in 0..LANES {
                let far = !(scratch.bx[link][l].abs() <= MAX_ABS
                    && scratch.by[link][l].abs() <= MAX_ABS
                    && scratch.bz[link][l].abs() <= MAX_ABS);
                if far {
                    bad |= 1 << l;
                }
            }
        }
        if bad == full {
            return Ok(0);
        }
        let lane_mask = |v: &[bool; LANES]| -> u8 {
            v.iter()
                .enumerate()
                .fold(0u8, |m, (i, &b)| if b { m | (1 << i) } else { m })
        };
        // Obstacles.
        for link in 0..nl {
            let b = self.bound[link];
            if b[3] < 0.0 {
                continue;
            }
            let margin = scene.padding + grow_link[link] + SLACK;
            for (k, (shape, ball)) in scene.shapes.iter().enumerate() {
                if scene.allowed.contains(&(link, k)) {
                    continue;
                }
                // The link's bounding ball against the obstacle's: all lanes apart, skip.
                let lim = b[3] + ball[3] + margin;
                let mut near = [false; LANES];
                for l in 0..LANES {
                    let dx = scratch.bx[link][l] - ball[0];
                    let dy = scratch.by[link][l] - ball[1];
                    let dz = scratch.bz[link][l] - ball[2];
                    near[l] = !(dx * dx + dy * dy + dz * dz > lim * lim);
                }
                if lane_mask(&near) & !bad == 0 {
                    continue;
                }
                for i in self.start[link]..self.start[link + 1] {
                    let m = self.r[i] + margin;
                    let mut touch = [false; LANES];
                    shape_touch(
                        shape,
                        &scratch.wx[i],
                        &scratch.wy[i],
                        &scratch.wz[i],
                        m,
                        &mut touch,
                    );
                    bad |= lane_mask(&touch);
                    if bad == full {
                        return Ok(0);
                    }
                }
            }
        }
        // Self pairs.
        for (p, &(la, lb)) in scene.pairs.iter().enumerate() {
            let (ba, bb) = (self.bound[la], self.bound[lb]);
            if ba[3] < 0.0 || bb[3] < 0.0 {
                continue;
            }
            let margin = scene.padding + grow_pair[p] + SLACK;
            let lim = ba[3] + bb[3] + margin;
            let mut near = [false; LANES];
            for l in 0..LANES {
                let dx = scratch.bx[la][l] - scratch.bx[lb][l];
                let dy = scratch.by[la][l] - scratch.by[lb][l];
                let dz = scratch.bz[la][l] - scratch.bz[lb][l];
                near[l] = !(dx * dx + dy * dy + dz * dz > lim * lim);
            }
            if lane_mask(&near) & !bad == 0 {
                continue;
            }
            for i in self.start[la]..self.start[la + 1] {
                for j in self.start[lb]..self.start[lb + 1] {
                    let m = self.r[i] + self.r[j] + margin;
                    let mut touch = [false; LANES];
                    for l in 0..LANES {
                        let dx = scratch.wx[i][l] - scratch.wx[j][l];
                        let dy = scratch.wy[i][l] - scratch.wy[j][l];
                        let dz = scratch.wz[i][l] - scratch.wz[j][l];
                        touch[l] = !(dx * dx + dy * dy + dz * dz > m * m);
                    }
                    bad |= lane_mask(&touch);
                    if bad == full {
                        return Ok(0);
                    }
                }
            }
        }
        Ok(!bad & active & full)
    }

    /// The `f64` reference of [`BallScreen::clear_lanes`] for one configuration (no
    /// [`SLACK`]): the robot's own forward kinematics and [`spheres`]' distances. `false`
    /// also on a configuration the robot rejects.
    pub fn clears_scalar(
        &self,
        scene: &Scene,
        world: &CollisionWorld,
        q: &[f64],
        grow_link: &[f64],
        grow_pair: &[f64],
    ) -> bool {
        if scene.sizes != (self.balls.len(), self.r.len()) {
            return false;
        }
        let Ok(poses) = self.robot.link_poses(q) else {
            return false;
        };
        let pad = f64::from(scene.padding);
        for (link, balls) in self.balls.iter().enumerate() {
            if balls.is_empty() {
                continue;
            }
            let m = pad + grow_link.get(link).copied().unwrap_or(f64::INFINITY);
            for (k, o) in world.obstacles.iter().enumerate() {
                if scene.allowed.contains(&(link, k)) {
                    continue;
                }
                if !(spheres::balls_obstacle_distance(balls, &poses[link], o, m) > m) {
                    return false;
                }
            }
        }
        for (p, &(la, lb)) in scene.pairs.iter().enumerate() {
            let m = pad + grow_pair.get(p).copied().unwrap_or(f64::INFINITY);
            let d = spheres::balls_distance(
                &self.balls[la],
                &poses[la],
                &self.balls[lb],
                &poses[lb],
                m,
            );
            if !(d > m) {
                return false;
            }
        }
        true
    }
}

/// Per lane, whether a ball centred at `(x, y, z)` with radius plus margin `m` touches
/// `shape` (no square root: squared distances against `m²` and the shape's own radius).
fn shape_touch(shape: &Shape, x: &Lane, y: &Lane, z: &Lane, m: f32, out: &mut [bool; LANES]) {
    match *shape {
        Shape::Sphere { c, r } => {
            let lim = r + m;
            for l in 0..LANES {
                let (dx, dy, dz) = (x[l] - c[0], y[l] - c[1], z[l] - c[2]);
                out[l] = !(dx * dx + dy * dy + dz * dz > lim * lim);
            }
        }
        Shape::Capsule { a, ab, inv_len2, r } => {
            let lim = r + m;
            for l in 0..LANES {
                let (px, py, pz) = (x[l] - a[0], y[l] - a[1], z[l] - a[2]);
                let t = ((px * ab[0] + py * ab[1] + pz * ab[2]) * inv_len2).clamp(0.0, 1.0);
                let (dx, dy, dz) = (px - t * ab[0], py - t * ab[1], pz - t * ab[2]);
                out[l] = !(dx * dx + dy * dy + dz * dz > lim * lim);
            }
        }
        Shape::Box { rt, t, h } => {
            for l in 0..LANES {
                let (px, py, pz) = (x[l] - t[0], y[l] - t[1], z[l] - t[2]);
                let lx = rt[0] * px + rt[1] * py + rt[2] * pz;
                let ly = rt[3] * px + rt[4] * py + rt[5] * pz;
                let lz = rt[6] * px + rt[7] * py + rt[8] * pz;
                let ox = (lx.abs() - h[0]).max(0.0);
                let oy = (ly.abs() - h[1]).max(0.0);
                let oz = (lz.abs() - h[2]).max(0.0);
                out[l] = !(ox * ox + oy * oy + oz * oz > m * m);
            }
        }
        Shape::Cylinder { rt, t, r, h } => {
            for l in 0..LANES {
                let (px, py, pz) = (x[l] - t[0], y[l] - t[1], z[l] - t[2]);
                let lx = rt[0] * px + rt[1] * py + rt[2] * pz;
                let ly = rt[3] * px + rt[4] * py + rt[5] * pz;
                let lz = rt[6] * px + rt[7] * py + rt[8] * pz;
                let radial = ((lx * lx + ly * ly).sqrt() - r).max(0.0);
                let axial = (lz.abs() - h).max(0.0);
                out[l] = !(radial * radial + axial * axial > m * m);
            }
        }
    }
}

/// Buffers [`BallScreen::clear_lanes`] reuses between calls.
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    poses: Vec<Pose8>,
    wx: Vec<Lane>,
    wy: Vec<Lane>,
    wz: Vec<Lane>,
    bx: Vec<Lane>,
    by: Vec<Lane>,
    bz: Vec<Lane>,
}

/// `q` (one configuration per lane, fewer than [`LANES`] allowed: the rest repeat the
/// last) as the screen's joint-major lanes.
pub fn to_lanes(configs: &[&[f64]], dof: usize) -> Vec<[f32; LANES]> {
    let mut out = vec![ZERO; dof];
    for (j, o) in out.iter_mut().enumerate() {
        for l in 0..LANES {
            let c = configs.get(l).or(configs.last());
            o[l] = c.and_then(|c| c.get(j)).map_or(f32::NAN, |v| *v as f32);
        }
    }
    out
}
