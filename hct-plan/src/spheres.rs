//! Sphere envelopes fitted to a link's collision geometry: a few dozen balls per link whose
//! union contains every triangle of its meshes and every primitive (solid), so that balls
//! apart means geometry apart. They sit between the one-capsule-per-link broad phase and the
//! convex pieces of [`crate::mesh::MeshModel`]: a ball against a box is a few dozen flops
//! where a GJK query on a hull is microseconds.
//!
//! The fit is a top-down sphere tree (as bounding-volume trees are built): the geometry is
//! cut into atoms — mesh triangles bisected until no edge exceeds
//! [`SphereSettings::edge`], boxes cut into sub-boxes, cylinders into slabs each inside a
//! ball, spheres as they are — and a leaf ball is split at the median of its atoms' centres
//! along the axis that shrinks the larger child most, largest ball first, while a split
//! shrinks it by at least [`SphereSettings::gain`]. A ball's radius is the largest distance
//! from its centre to its atoms' points (plus an atom's own radius), so each atom, convex,
//! lies in the ball that holds it: containment holds by construction and is checked again by
//! [`check_containment`] on points spread over every triangle.
//!
//! What containment means: as for [`crate::mesh`], meshes are surfaces and primitives solids.

use hct_geom::robot::{Geometry, RobotLink as Link};
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{PlanError, Result};
use crate::world::Obstacle;

/// A ball in a link's frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Ball {
    /// Centre.
    pub centre: Point3<f64>,
    /// Radius.
    pub radius: f64,
}

/// How the balls are fitted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SphereSettings {
    /// Most balls per link (default 32).
    pub max_per_link: usize,
    /// Balls this small are not split further, metres (default 0.015).
    pub min_radius: f64,
    /// A split is kept when the larger child's radius is below this share of the parent's
    /// (default 0.9).
    pub gain: f64,
    /// Longest triangle edge (and sub-box edge) after cutting, metres (default 0.01).
    pub edge: f64,
}

impl Default for SphereSettings {
    fn default() -> Self {
        SphereSettings {
            max_per_link: 32,
            min_radius: 0.015,
            gain: 0.9,
            edge: 0.01,
        }
    }
}

impl SphereSettings {
    /// Errors on a zero ball count, or a non-positive or non-finite size or gain.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, value: f64, reason: &str| PlanError::InvalidParameter {
            name: name.to_owned(),
            value,
            reason: reason.to_owned(),
        };
        if self.max_per_link == 0 {
            return Err(bad("max_per_link", 0.0, "must be at least 1"));
        }
        if !(self.min_radius.is_finite() && self.min_radius >= 0.0) {
            return Err(bad(
                "min_radius",
                self.min_radius,
                "must be finite and >= 0",
            ));
        }
        if !(self.gain.is_finite() && self.gain > 0.0 && self.gain <= 1.0) {
            return Err(bad("gain", self.gain, "must be in (0, 1]"));
        }
        if !(self.edge.is_finite() && self.edge > 0.0) {
            return Err(bad("edge", self.edge, "must be finite and > 0"));
        }
        Ok(())
    }
}

/// Most atoms a link is cut into: edges are lengthened past [`SphereSettings::edge`] where a
/// link would need more (a very large mesh), so the fit stays bounded.
const MAX_ATOMS: usize = 200_000;

/// Convex pieces of a link's geometry: each the hull of its points grown by `inflate`.
#[derive(Default)]
struct Atoms {
    points: Vec<Point3<f64>>,
    /// `(first point, end, inflate, centre)`.
    atoms: Vec<(usize, usize, f64, Point3<f64>)>,
}

impl Atoms {
    fn push(&mut self, pts: &[Point3<f64>], inflate: f64) {
        let start = self.points.len();
        self.points.extend_from_slice(pts);
        let c = pts
            .iter()
            .fold(Vector3::zeros(), |s, p| s + p.coords)
            .scale(1.0 / pts.len().max(1) as f64);
        self.atoms
            .push((start, self.points.len(), inflate, Point3::from(c)));
    }

    /// A triangle bisected at its longest edge until no edge exceeds `edge`.
    fn triangle(&mut self, t: [Point3<f64>; 3], edge: f64) {
        let mut stack = vec![t];
        while let Some([a, b, c]) = stack.pop() {
            let (ab, bc, ca) = ((b - a).norm(), (c - b).norm(), (a - c).norm());
            let longest = ab.max(bc).max(ca);
            if longest <= edge || self.atoms.len() + stack.len() >= MAX_ATOMS {
                self.push(&[a, b, c], 0.0);
            } else if longest == ab {
                let m = nalgebra::center(&a, &b);
                stack.extend([[a, m, c], [m, b, c]]);
            } else if longest == bc {
                let m = nalgebra::center(&b, &c);
                stack.extend([[a, b, m], [a, m, c]]);
            } else {
                let m = nalgebra::center(&c, &a);
                stack.extend([[a, b, m], [m, b, c]]);
            }
        }
    }

    fn add(&mut self, origin: &Isometry3<f64>, geometry: &Geometry, edge: f64) -> Result<()> {
        let finite = |v: f64| v.is_finite() && v >= 0.0;
        let bad = |what: String| PlanError::InvalidProblem {
            field: "robot collision geometry",
            reason: what,
        };
        match geometry {
            Geometry::Sphere(r) => {
                if !finite(*r) {
                    return Err(bad(format!("sphere radius {r}")));
                }
                self.push(&[origin * Point3::origin()], *r);
            }
            Geometry::Box(h) => {
                if !h.iter().all(|v| finite(*v)) {
                    return Err(bad(format!("box half extents {h:?}")));
                }
                let n = h.map(|v| ((2.0 * v / edge).ceil() as usize).clamp(1, 24));
                for i in 0..n.x {
                    for j in 0..n.y {
                        for k in 0..n.z {
                            let lo = |idx: usize, cnt: usize, half: f64| {
                                -half + 2.0 * half * idx as f64 / cnt as f64
                            };
                            let (x0, y0, z0) = (lo(i, n.x, h.x), lo(j, n.y, h.y), lo(k, n.z, h.z));
                            let (x1, y1, z1) = (
                                lo(i + 1, n.x, h.x),
                                lo(j + 1, n.y, h.y),
                                lo(k + 1, n.z, h.z),
                            );
                            let corners: Vec<Point3<f64>> = [x0, x1]
                                .iter()
                                .flat_map(|&x| {
                                    [y0, y1].into_iter().flat_map(move |y| {
                                        [z0, z1].into_iter().map(move |z| Point3::new(x, y, z))
                                    })
                                })
                                .map(|p| origin * p)
                                .collect();
                            self.push(&corners, 0.0);
                        }
                    }
                }
            }
            Geometry::Cylinder { radius, length } => {
                if !(finite(*radius) && finite(*length)) {
                    return Err(bad(format!("cylinder {radius} × {length}")));
                }
                // Slabs no longer than the radius (nor the edge), each inside the ball about
                // its centre through its rims.
                let s = radius.min(edge).max(1e-4);
                let n = ((length / s).ceil() as usize).clamp(1, 256);
                let half = 0.5 * length / n as f64;
                let r = radius.hypot(half);
                for i in 0..n {
                    let z = -0.5 * length + (2 * i + 1) as f64 * half;
                    self.push(&[origin * Point3::new(0.0, 0.0, z)], r);
                }
            }
            Geometry::Mesh(m, path) => {
                // Edges lengthened so the link's atoms stay bounded.
                let area: f64 = m
                    .triangles
                    .iter()
                    .filter_map(|t| {
                        let p = t.map(|i| m.vertices.get(i as usize).copied());
                        Some(0.5 * (p[1]? - p[0]?).cross(&(p[2]? - p[0]?)).norm())
                    })
                    .sum();
                let edge = edge.max((4.0 * area / MAX_ATOMS as f64).sqrt());
                for t in &m.triangles {
                    let p = t.map(|i| m.vertices.get(i as usize).copied());
                    let (Some(a), Some(b), Some(c)) = (p[0], p[1], p[2]) else {
                        return Err(bad(format!("mesh {}: bad vertex index", path.display())));
                    };
                    if ![a, b, c]
                        .iter()
                        .all(|v| v.coords.iter().all(|x| x.is_finite()))
                    {
                        return Err(bad(format!("mesh {}: non-finite vertex", path.display())));
                    }
                    self.triangle([origin * a, origin * b, origin * c], edge);
                }
            }
        }
        Ok(())
    }

    /// The ball about `centre` holding atoms `ids`.
    fn radius_about(&self, ids: &[usize], centre: &Point3<f64>) -> f64 {
        ids.iter()
            .map(|&i| {
                let (s, e, inflate, _) = self.atoms[i];
                self.points[s..e]
                    .iter()
                    .map(|p| (p - centre).norm())
                    .fold(0.0, f64::max)
                    + inflate
            })
            .fold(0.0, f64::max)
    }

    /// The farthest point of atoms `ids` from `centre` (on an atom's ball where inflated).
    fn farthest(&self, ids: &[usize], centre: &Point3<f64>) -> Point3<f64> {
        let mut best = (f64::NEG_INFINITY, *centre);
        for &i in ids {
            let (s, e, inflate, _) = self.atoms[i];
            for p in &self.points[s..e] {
                let v = p - centre;
                let n = v.norm();
                if n + inflate > best.0 {
                    let q = if n > 0.0 { p + v * (inflate / n) } else { *p };
                    best = (n + inflate, q);
                }
            }
        }
        best.1
    }

    /// The centre of the box around atoms `ids`' points (grown by their radii).
    fn box_centre(&self, ids: &[usize]) -> Point3<f64> {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for &i in ids {
            let (s, e, inflate, _) = self.atoms[i];
            for p in &self.points[s..e] {
                lo = lo.inf(&p.coords.add_scalar(-inflate));
                hi = hi.sup(&p.coords.add_scalar(inflate));
            }
        }
        Point3::from((lo + hi) * 0.5)
    }

    /// A small ball around atoms `ids`: the box centre moved towards the farthest point
    /// (Bădoiu–Clarkson), the best centre seen kept.
    fn ball(&self, ids: &[usize], iterations: usize) -> Ball {
        let mut c = self.box_centre(ids);
        let mut best = Ball {
            centre: c,
            radius: self.radius_about(ids, &c),
        };
        for k in 0..iterations {
            let far = self.farthest(ids, &c);
            c += (far - c) / (k + 2) as f64;
            let r = self.radius_about(ids, &c);
            if r < best.radius {
                best = Ball {
                    centre: c,
                    radius: r,
                };
            }
        }
        best
    }

    /// `ids` cut at the median of their centres along `axis`.
    fn halves(&self, ids: &[usize], axis: usize) -> (Vec<usize>, Vec<usize>) {
        let mut sorted = ids.to_vec();
        sorted.sort_by(|&a, &b| self.atoms[a].3[axis].total_cmp(&self.atoms[b].3[axis]));
        let right = sorted.split_off(sorted.len() / 2);
        (sorted, right)
    }

    /// The quick radius of the ball around `ids` (about its box centre).
    fn quick(&self, ids: &[usize]) -> f64 {
        self.radius_about(ids, &self.box_centre(ids))
    }

    /// The least, over the ways to cut `ids` by `depth` levels of median splits, of the
    /// largest piece's quick radius.
    fn score(&self, ids: &[usize], depth: usize) -> f64 {
        if depth == 0 || ids.len() < 2 {
            return self.quick(ids);
        }
        (0..3)
            .map(|axis| {
                let (a, b) = self.halves(ids, axis);
                self.score(&a, depth - 1).max(self.score(&b, depth - 1))
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// The median split of `ids` whose pieces, cut `LOOKAHEAD` levels further, have the
    /// smallest largest radius: the two halves and that radius.
    fn split(&self, ids: &[usize]) -> Option<(Vec<usize>, Vec<usize>, f64)> {
        if ids.len() < 2 {
            return None;
        }
        let mut best: Option<(Vec<usize>, Vec<usize>, f64)> = None;
        for axis in 0..3 {
            let (a, b) = self.halves(ids, axis);
            let score = self.score(&a, LOOKAHEAD).max(self.score(&b, LOOKAHEAD));
            if best.as_ref().is_none_or(|x| score < x.2) {
                best = Some((a, b, score));
            }
        }
        best
    }
}

/// How many further levels of splits a split that does not shrink its larger child may be
/// judged by (a compact part — a ball, a cube — only shrinks once cut in all three axes).
const LOOKAHEAD: usize = 1;

/// Iterations of the centre refinement per ball.
const REFINE: usize = 24;

/// The balls of one link, in its frame (none for a link without collision geometry).
/// Errors on bad settings or geometry (non-finite or negative sizes, bad mesh indices).
pub fn link_balls(link: &Link, settings: &SphereSettings) -> Result<Vec<Ball>> {
    settings.validate()?;
    let mut atoms = Atoms::default();
    for c in &link.collisions {
        atoms
            .add(&c.origin, &c.geometry, settings.edge)
            .map_err(|e| match e {
                PlanError::InvalidProblem { field, reason } => PlanError::InvalidProblem {
                    field,
                    reason: format!("link `{}`: {reason}", link.name),
                },
                other => other,
            })?;
    }
    if atoms.atoms.is_empty() {
        return Ok(Vec::new());
    }
    let all: Vec<usize> = (0..atoms.atoms.len()).collect();
    let root = atoms.ball(&all, REFINE);
    // (atoms, ball, final)
    let mut leaves: Vec<(Vec<usize>, Ball, bool)> = vec![(all, root, false)];
    while leaves.len() < settings.max_per_link {
        let Some(i) = leaves
            .iter()
            .enumerate()
            .filter(|(_, l)| !l.2)
            .max_by(|a, b| a.1 .1.radius.total_cmp(&b.1 .1.radius))
            .map(|(i, _)| i)
        else {
            break;
        };
        let parent = leaves[i].1.radius;
        if parent <= settings.min_radius {
            leaves[i].2 = true;
            continue;
        }
        match atoms.split(&leaves[i].0) {
            Some((a, b, score)) if score < settings.gain * parent => {
                let (ba, bb) = (atoms.ball(&a, REFINE), atoms.ball(&b, REFINE));
                leaves[i] = (a, ba, false);
                leaves.push((b, bb, false));
            }
            _ => leaves[i].2 = true,
        }
    }
    Ok(leaves
        .into_iter()
        .map(|(ids, ball, _)| Ball {
            centre: ball.centre,
            // The exact radius about the chosen centre, and a hair for rounding.
            radius: atoms.radius_about(&ids, &ball.centre) * (1.0 + 1e-12) + 1e-12,
        })
        .collect())
}

/// Balls that hold each capsule of `capsules` (a link's envelopes, in its frame): centres
/// evenly along the axis at most `spacing × radius` apart, each of radius
/// `√(r² + (gap/2)²)` so that consecutive balls cover the cylinder between them and the
/// end balls its caps. Their union holds the capsule, and so whatever the capsule holds,
/// at most `√(1 + spacing²/4) − 1` of the radius beyond it (3 % at spacing 0.5; more for a
/// capsule longer than 4096 such gaps, whose gaps are widened to 4096). Errors
/// on a non-finite capsule or a spacing not in (0, 2].
pub fn capsule_balls(capsules: &[hct_geom::shape::Capsule], spacing: f64) -> Result<Vec<Ball>> {
    if !(spacing.is_finite() && spacing > 0.0 && spacing <= 2.0) {
        return Err(PlanError::InvalidParameter {
            name: "spacing".to_owned(),
            value: spacing,
            reason: "must be in (0, 2]".to_owned(),
        });
    }
    let mut out = Vec::new();
    for c in capsules {
        let len = (c.b - c.a).norm();
        if !(len.is_finite() && c.radius.is_finite() && c.radius >= 0.0) {
            return Err(PlanError::InvalidProblem {
                field: "capsule",
                reason: format!("{c:?} is not finite"),
            });
        }
        let step = (spacing * c.radius).max(1e-6);
        // Segments between consecutive centres; at most 4096 (a needle-thin capsule).
        let k = (len / step).ceil().clamp(1.0, 4096.0) as usize;
        let gap = len / k as f64;
        let radius = c.radius.hypot(0.5 * gap) * (1.0 + 1e-12) + 1e-12;
        for i in 0..=k {
            let t = i as f64 / k as f64;
            out.push(Ball {
                centre: c.a + (c.b - c.a) * t,
                radius,
            });
        }
        if len == 0.0 {
            out.truncate(out.len() - k);
        }
    }
    Ok(out)
}

/// The balls of every link of `links`, in link order.
pub fn robot_balls(links: &[Link], settings: &SphereSettings) -> Result<Vec<Vec<Ball>>> {
    links.iter().map(|l| link_balls(l, settings)).collect()
}

/// The first point of `link`'s geometry that no ball holds (points spread over each triangle
/// `n` to an edge, a box's corners, edge midpoints and centre, a cylinder's rims and a
/// sphere's poles), or `None` when every one is held: the containment test's oracle,
/// independent of the fit.
pub fn check_containment(link: &Link, balls: &[Ball], n: usize) -> Option<Point3<f64>> {
    let held = |p: &Point3<f64>| {
        balls
            .iter()
            .any(|b| (p - b.centre).norm() <= b.radius + 1e-9)
    };
    let n = n.max(1);
    let mut probe = Vec::new();
    for c in &link.collisions {
        let o = &c.origin;
        probe.clear();
        match &c.geometry {
            Geometry::Sphere(r) => {
                for d in [
                    Vector3::x(),
                    -Vector3::x(),
                    Vector3::y(),
                    -Vector3::y(),
                    Vector3::z(),
                    -Vector3::z(),
                ] {
                    probe.push(o * Point3::from(d * *r));
                }
            }
            Geometry::Box(h) => {
                for i in 0..=2 * n {
                    for j in 0..=2 * n {
                        for k in 0..=2 * n {
                            let f = |idx: usize| -1.0 + idx as f64 / n as f64;
                            probe.push(o * Point3::new(f(i) * h.x, f(j) * h.y, f(k) * h.z));
                        }
                    }
                }
            }
            Geometry::Cylinder { radius, length } => {
                for i in 0..=4 * n {
                    let z = -0.5 * length + length * i as f64 / (4 * n) as f64;
                    for k in 0..16 {
                        let a = std::f64::consts::TAU * k as f64 / 16.0;
                        probe.push(o * Point3::new(radius * a.cos(), radius * a.sin(), z));
                    }
                }
            }
            Geometry::Mesh(m, _) => {
                for t in &m.triangles {
                    let [a, b, c] = t.map(|i| m.vertices.get(i as usize).copied());
                    let (Some(a), Some(b), Some(c)) = (a, b, c) else {
                        continue;
                    };
                    for i in 0..=n {
                        for j in 0..=n - i {
                            let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                            probe.push(o * (a + (b - a) * u + (c - a) * v));
                        }
                    }
                }
            }
        }
        if let Some(p) = probe.iter().find(|p| !held(p)) {
            return Some(*p);
        }
    }
    None
}

/// The least `|c_i − c_j| − r_i − r_j` between `a`'s balls at `pose_a` and `b`'s at
/// `pose_b` (a lower bound on the separation of what they hold; ∞ when either is empty),
/// stopping early once below `stop`. `b` is moved into `a`'s frame, one ball at a time: no
/// allocation.
pub fn balls_distance(
    a: &[Ball],
    pose_a: &Isometry3<f64>,
    b: &[Ball],
    pose_b: &Isometry3<f64>,
    stop: f64,
) -> f64 {
    let rel = pose_a.inv_mul(pose_b);
    let m: Matrix3<f64> = rel.rotation.to_rotation_matrix().into_inner();
    let t = rel.translation.vector;
    let mut best = f64::INFINITY;
    for bb in b {
        let c = m * bb.centre.coords + t;
        for ba in a {
            let d = c - ba.centre.coords;
            let rr = ba.radius + bb.radius;
            let d2 = d.norm_squared();
            // Only a candidate closer than the best needs its square root.
            let lim = best + rr;
            if lim > 0.0 && d2 >= lim * lim {
                continue;
            }
            let d = d2.sqrt() - rr;
            // A NaN (a bad pose) touches.
            if d.is_nan() {
                return f64::NEG_INFINITY;
            }
            best = best.min(d);
            if best < stop {
                return best;
            }
        }
    }
    best
}

/// The least distance from one of `balls` at `pose` to `obstacle` (a lower bound on the
/// separation of what they hold and the obstacle, ≤ 0 where one touches it; ∞ without
/// balls), stopping early once below `stop`.
pub fn balls_obstacle_distance(
    balls: &[Ball],
    pose: &Isometry3<f64>,
    obstacle: &Obstacle,
    stop: f64,
) -> f64 {
    // Into the obstacle's own frame once, where its distance is closed form.
    let (frame, local) = match obstacle {
        Obstacle::Box { pose: op, half } => (
            op.inv_mul(pose),
            Obstacle::Box {
                pose: Isometry3::identity(),
                half: *half,
            },
        ),
        Obstacle::Cylinder {
            pose: op,
            radius,
            half_length,
        } => (
            op.inv_mul(pose),
            Obstacle::Cylinder {
                pose: Isometry3::identity(),
                radius: *radius,
                half_length: *half_length,
            },
        ),
        other => (*pose, *other),
    };
    let m: Matrix3<f64> = frame.rotation.to_rotation_matrix().into_inner();
    let t = frame.translation.vector;
    let mut best = f64::INFINITY;
    for b in balls {
        let p = Point3::from(m * b.centre.coords + t);
        let d = point_obstacle_distance(&p, &local) - b.radius;
        // A NaN (a bad pose or obstacle) touches.
        if d.is_nan() {
            return f64::NEG_INFINITY;
        }
        best = best.min(d);
        if best < stop {
            return best;
        }
    }
    best
}

/// Distance from `p` to the solid `obstacle` (negative inside, to its surface; 0 within
/// rounding).
pub fn point_obstacle_distance(p: &Point3<f64>, obstacle: &Obstacle) -> f64 {
    match obstacle {
        Obstacle::Sphere { centre, radius } => (p - centre).norm() - radius,
        Obstacle::Capsule(c) => (p - c.closest_on_axis(p)).norm() - c.radius,
        Obstacle::Box { pose, half } => {
            let l = pose.inverse_transform_point(p);
            let q = l.coords.abs() - half;
            let out = q.sup(&Vector3::zeros()).norm();
            out + q.max().min(0.0)
        }
        Obstacle::Cylinder {
            pose,
            radius,
            half_length,
        } => {
            let l = pose.inverse_transform_point(p);
            let rho = l.x.hypot(l.y) - radius;
            let z = l.z.abs() - half_length;
            rho.max(0.0).hypot(z.max(0.0)) + rho.max(z).min(0.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hct_geom::robot::Collision;

    fn link(geometry: Geometry, origin: Isometry3<f64>) -> Link {
        Link {
            name: "l".to_owned(),
            collisions: vec![Collision { origin, geometry }],
        }
    }

    #[test]
    fn primitives_are_held_by_their_balls() {
        let pose = Isometry3::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.3, 0.5, -0.2));
        for g in [
            Geometry::Box(Vector3::new(0.05, 0.12, 0.3)),
            Geometry::Cylinder {
                radius: 0.06,
                length: 0.4,
            },
            Geometry::Sphere(0.07),
        ] {
            let l = link(g.clone(), pose);
            let balls = link_balls(&l, &SphereSettings::default()).unwrap();
            assert!(
                !balls.is_empty() && balls.len() <= 32,
                "{g:?}: {}",
                balls.len()
            );
            assert_eq!(check_containment(&l, &balls, 6), None, "{g:?}");
        }
    }

    #[test]
    fn a_long_box_gets_balls_tighter_than_one() {
        let l = link(
            Geometry::Box(Vector3::new(0.03, 0.03, 0.4)),
            Isometry3::identity(),
        );
        let balls = link_balls(&l, &SphereSettings::default()).unwrap();
        let worst = balls.iter().map(|b| b.radius).fold(0.0, f64::max);
        assert!(worst < 0.1, "largest ball {worst}");
        assert!(balls.len() > 4);
    }

    #[test]
    fn point_distances_match_their_shapes() {
        let pose = Isometry3::new(Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.0, 0.0, 0.7));
        let b = Obstacle::Box {
            pose,
            half: Vector3::new(0.1, 0.2, 0.3),
        };
        let p = pose * Point3::new(0.4, 0.0, 0.0);
        assert!((point_obstacle_distance(&p, &b) - 0.3).abs() < 1e-12);
        let inside = pose * Point3::new(0.05, 0.0, 0.0);
        assert!((point_obstacle_distance(&inside, &b) + 0.05).abs() < 1e-12);
        let c = Obstacle::Cylinder {
            pose,
            radius: 0.1,
            half_length: 0.2,
        };
        let rim = pose * Point3::new(0.4, 0.0, 0.6);
        assert!((point_obstacle_distance(&rim, &c) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn bad_settings_and_geometry_are_errors() {
        let l = link(Geometry::Sphere(f64::NAN), Isometry3::identity());
        assert!(link_balls(&l, &SphereSettings::default()).is_err());
        let ok = link(Geometry::Sphere(0.1), Isometry3::identity());
        for s in [
            SphereSettings {
                max_per_link: 0,
                ..Default::default()
            },
            SphereSettings {
                edge: 0.0,
                ..Default::default()
            },
            SphereSettings {
                gain: f64::NAN,
                ..Default::default()
            },
        ] {
            assert!(link_balls(&ok, &s).is_err(), "{s:?}");
        }
    }

    #[test]
    fn capsule_balls_hold_the_capsule_and_little_more() {
        use hct_geom::shape::Capsule;
        let caps = [
            Capsule::new(
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(0.3, 0.1, -0.2),
                0.05,
            )
            .unwrap(),
            Capsule::new(Point3::new(0.1, 0.0, 0.0), Point3::new(0.1, 0.0, 0.0), 0.02).unwrap(),
        ];
        let balls = capsule_balls(&caps, 0.5).unwrap();
        // 0.37 m at 2.5 cm: 15 gaps, 16 balls; the point capsule one.
        assert_eq!(balls.len(), 17);
        let mut rng = hct_geom::rng::SplitMix64::new(2);
        for _ in 0..20_000 {
            let c = &caps[usize::from(rng.range(0.0, 1.0) > 0.8)];
            // A point inside the capsule: one on the axis plus an offset within the radius.
            let t = rng.range(0.0, 1.0);
            let v = Vector3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            );
            if v.norm() > 1.0 {
                continue;
            }
            let p = c.a + (c.b - c.a) * t + v * c.radius;
            assert!(
                balls
                    .iter()
                    .any(|b| (p - b.centre).norm() <= b.radius + 1e-12),
                "{p:?} outside"
            );
        }
        // Little more: every ball within 3.1 % of the radius of the capsule's axis.
        for b in &balls[..16] {
            assert!(b.radius <= 0.05 * 1.031, "{}", b.radius);
        }
        assert!(capsule_balls(&caps, 0.0).is_err());
        assert!(capsule_balls(&caps, f64::NAN).is_err());
        let nan = Capsule {
            a: Point3::new(f64::NAN, 0.0, 0.0),
            b: Point3::origin(),
            radius: 0.1,
        };
        assert!(capsule_balls(&[nan], 0.5).is_err());
    }
}
