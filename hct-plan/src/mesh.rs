//! The robots' collision geometry itself — triangle meshes and URDF primitives — as an exact
//! [`NarrowPhase`] behind the capsule broad phase, and the audit of planned paths against it
//! (parry3d, feature `mesh`).
//!
//! parry 0.26 speaks glam; hct's API stays nalgebra, converted here at the boundary.
//!
//! What "exact" means here: link meshes are parry `TriMesh`es (surfaces), primitives and
//! obstacles are solids. A mesh touching a solid is found wherever a triangle meets it,
//! which includes a mesh inside a box; a mesh inside another mesh, or a ball inside a mesh
//! without touching a triangle, is not (neither happens between the links and obstacles of
//! a real arm: it would need an obstacle smaller than the link inside it). A query parry
//! does not support is answered "touching" (conservative).

use std::sync::Arc;

use hct_core::robot::{Geometry, Robot};
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use parry3d_f64::math::{Pose, Rotation, Vector};
use parry3d_f64::query;
use parry3d_f64::shape::{Ball, Capsule, Cuboid, Cylinder, Shape, SharedShape, TriMeshFlags};

use crate::error::{PlanError, Result};
use crate::world::{CollisionWorld, NarrowPhase, Obstacle};

fn vector(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

fn point(p: &Point3<f64>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

/// nalgebra → parry pose.
pub fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        vector(&iso.translation.vector),
        Rotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// One collision element: its pose in the link frame, its exact shape and, for a mesh, the
/// mesh's convex hull (a fast first test: apart hulls mean apart meshes).
#[derive(Clone)]
struct Element {
    origin: Isometry3<f64>,
    exact: SharedShape,
    hull: Option<SharedShape>,
}

impl Element {
    /// The hull if there is one, else the (convex) shape itself.
    fn outer(&self) -> &dyn Shape {
        self.hull.as_ref().unwrap_or(&self.exact).as_ref()
    }
}

/// One link's collision elements.
#[derive(Clone)]
struct LinkShapes(Vec<Element>);

/// A robot's collision geometry in parry3d: per link its meshes (as `TriMesh`es, duplicate
/// vertices merged) and primitives (URDF cylinders along local z become parry's y-axis
/// cylinders turned a quarter about x).
#[derive(Clone)]
pub struct MeshModel {
    links: Vec<LinkShapes>,
    triangles: usize,
}

impl std::fmt::Debug for MeshModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MeshModel")
            .field("links", &self.links.len())
            .field("elements", &self.elements())
            .field("triangles", &self.triangles)
            .finish()
    }
}

impl MeshModel {
    /// Builds the model of every link's collision elements. Errors on a mesh parry rejects
    /// (no triangles, bad indices) or a non-finite or negative primitive.
    pub fn new(robot: &Robot) -> Result<Self> {
        let mut links = Vec::with_capacity(robot.links().len());
        let mut triangles = 0;
        for link in robot.links() {
            let mut shapes = Vec::new();
            for c in &link.collisions {
                let bad = |what: String| PlanError::InvalidProblem {
                    field: "robot collision geometry",
                    reason: format!("link `{}`: {what}", link.name),
                };
                let ok = |v: f64| v.is_finite() && v >= 0.0;
                let (origin, shape) = match &c.geometry {
                    Geometry::Box(h) => {
                        if !h.iter().all(|v| ok(*v)) {
                            return Err(bad(format!("box half extents {h:?}")));
                        }
                        (c.origin, SharedShape::cuboid(h.x, h.y, h.z))
                    }
                    Geometry::Sphere(r) => {
                        if !ok(*r) {
                            return Err(bad(format!("sphere radius {r}")));
                        }
                        (c.origin, SharedShape::ball(*r))
                    }
                    Geometry::Cylinder { radius, length } => {
                        if !(ok(*radius) && ok(*length)) {
                            return Err(bad(format!("cylinder {radius} × {length}")));
                        }
                        let turn = Isometry3::from_parts(
                            Default::default(),
                            UnitQuaternion::from_axis_angle(
                                &Vector3::x_axis(),
                                std::f64::consts::FRAC_PI_2,
                            ),
                        );
                        (
                            c.origin * turn,
                            SharedShape::cylinder(0.5 * length, *radius),
                        )
                    }
                    Geometry::Mesh(m, path) => {
                        let verts: Vec<Vector> = m.vertices.iter().map(point).collect();
                        let hull = SharedShape::convex_hull(&verts);
                        let shape = SharedShape::trimesh_with_flags(
                            verts,
                            m.triangles.clone(),
                            TriMeshFlags::MERGE_DUPLICATE_VERTICES,
                        )
                        .map_err(|e| bad(format!("mesh {}: {e:?}", path.display())))?;
                        triangles += m.triangles.len();
                        shapes.push(Element {
                            origin: c.origin,
                            exact: shape,
                            hull,
                        });
                        continue;
                    }
                };
                shapes.push(Element {
                    origin,
                    exact: shape,
                    hull: None,
                });
            }
            links.push(LinkShapes(shapes));
        }
        Ok(MeshModel { links, triangles })
    }

    /// Collision elements over all links.
    pub fn elements(&self) -> usize {
        self.links.iter().map(|l| l.0.len()).sum()
    }

    /// Triangles over all meshes.
    pub fn triangles(&self) -> usize {
        self.triangles
    }

    /// A collision world for `world`'s robot, obstacles, allowed contacts and occupancy map
    /// whose capsule pairs are re-checked against this model.
    pub fn exact(self: &Arc<Self>, world: &CollisionWorld) -> CollisionWorld {
        let mut w = world.clone();
        w.set_narrow_phase(Some(self.clone() as Arc<dyn NarrowPhase>));
        w
    }
}

/// Whether two posed shapes come within `margin` (unsupported pairs: yes).
fn touch(p1: &Pose, s1: &dyn Shape, p2: &Pose, s2: &dyn Shape, margin: f64) -> bool {
    if margin <= 0.0 {
        query::intersection_test(p1, s1, p2, s2).unwrap_or(true)
    } else {
        query::distance(p1, s1, p2, s2).map_or(true, |d| d <= margin)
    }
}

/// Whether two elements come within `margin`: their hulls first, the meshes only if the
/// hulls do.
fn elements_touch(pa: &Pose, a: &Element, pb: &Pose, b: &Element, margin: f64) -> bool {
    if !touch(pa, a.outer(), pb, b.outer(), margin) {
        return false;
    }
    if a.hull.is_none() && b.hull.is_none() {
        return true;
    }
    touch(pa, a.exact.as_ref(), pb, b.exact.as_ref(), margin)
}

/// A lower bound on the separation of two elements: the hulls' distance when they are
/// apart, else the exact distance (0 when unsupported: the conservative answer).
fn element_distance(pa: &Pose, a: &Element, pb: &Pose, b: &Element) -> f64 {
    let d = query::distance(pa, a.outer(), pb, b.outer()).unwrap_or(0.0);
    if d > 0.0 || (a.hull.is_none() && b.hull.is_none()) {
        return d;
    }
    query::distance(pa, a.exact.as_ref(), pb, b.exact.as_ref()).unwrap_or(0.0)
}

/// An obstacle as an element (convex: no hull).
fn obstacle_element(obstacle: &Obstacle) -> (Pose, Element) {
    let (pose, exact) = obstacle_shape(obstacle);
    (
        pose,
        Element {
            origin: Isometry3::identity(),
            exact,
            hull: None,
        },
    )
}

impl NarrowPhase for MeshModel {
    fn links_touch(
        &self,
        a: usize,
        pose_a: &Isometry3<f64>,
        b: usize,
        pose_b: &Isometry3<f64>,
        margin: f64,
    ) -> bool {
        let (Some(la), Some(lb)) = (self.links.get(a), self.links.get(b)) else {
            return true;
        };
        la.0.iter().any(|ea| {
            let pa = to_pose(&(pose_a * ea.origin));
            lb.0.iter()
                .any(|eb| elements_touch(&pa, ea, &to_pose(&(pose_b * eb.origin)), eb, margin))
        })
    }

    fn link_touches_obstacle(
        &self,
        link: usize,
        pose: &Isometry3<f64>,
        obstacle: &Obstacle,
        margin: f64,
    ) -> bool {
        let Some(l) = self.links.get(link) else {
            return true;
        };
        let (op, o) = obstacle_element(obstacle);
        l.0.iter()
            .any(|e| elements_touch(&to_pose(&(pose * e.origin)), e, &op, &o, margin))
    }

    fn links_distance(
        &self,
        a: usize,
        pose_a: &Isometry3<f64>,
        b: usize,
        pose_b: &Isometry3<f64>,
    ) -> f64 {
        let (Some(la), Some(lb)) = (self.links.get(a), self.links.get(b)) else {
            return 0.0;
        };
        let mut best = f64::INFINITY;
        for ea in &la.0 {
            let pa = to_pose(&(pose_a * ea.origin));
            for eb in &lb.0 {
                let pb = to_pose(&(pose_b * eb.origin));
                best = best.min(element_distance(&pa, ea, &pb, eb));
            }
        }
        best
    }

    fn link_obstacle_distance(
        &self,
        link: usize,
        pose: &Isometry3<f64>,
        obstacle: &Obstacle,
    ) -> f64 {
        let Some(l) = self.links.get(link) else {
            return 0.0;
        };
        let (op, o) = obstacle_element(obstacle);
        l.0.iter()
            .map(|e| element_distance(&to_pose(&(pose * e.origin)), e, &op, &o))
            .fold(f64::INFINITY, f64::min)
    }
}

/// An obstacle as a parry shape and its pose.
fn obstacle_shape(obstacle: &Obstacle) -> (Pose, SharedShape) {
    {
        let ident = Pose::IDENTITY;
        match obstacle {
            Obstacle::Sphere { centre, radius } => (
                Pose::from_translation(point(centre)),
                SharedShape::new(Ball::new(*radius)),
            ),
            Obstacle::Capsule(c) => (
                ident,
                SharedShape::new(Capsule::new(point(&c.a), point(&c.b), c.radius)),
            ),
            Obstacle::Box { pose, half } => {
                (to_pose(pose), SharedShape::new(Cuboid::new(vector(half))))
            }
            Obstacle::Cylinder {
                pose,
                radius,
                half_length,
            } => {
                let turn = Isometry3::from_parts(
                    Default::default(),
                    UnitQuaternion::from_axis_angle(
                        &Vector3::x_axis(),
                        std::f64::consts::FRAC_PI_2,
                    ),
                );
                (
                    to_pose(&(pose * turn)),
                    SharedShape::new(Cylinder::new(*half_length, *radius)),
                )
            }
        }
    }
}

/// What [`audit_path`] found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AuditReport {
    /// States checked.
    pub states: usize,
    /// States in collision under the exact model.
    pub colliding: usize,
    /// The first colliding state.
    pub first: Option<AuditHit>,
}

/// A colliding state found by [`audit_path`].
#[derive(Debug, Clone, PartialEq)]
pub struct AuditHit {
    /// Segment index (0: from waypoint 0 to 1).
    pub segment: usize,
    /// Fraction along the segment.
    pub fraction: f64,
    /// The touching pairs, `(link, other)`.
    pub contacts: Vec<(String, String)>,
}

/// Re-checks a path, untimed, against `exact` (a world with a narrow phase, zero padding:
/// the collision geometry itself) at states at most `step` apart (joint-space Euclidean)
/// along every segment, endpoints included. Errors when `exact` has no narrow phase, on a
/// non-positive step or on states of the wrong length.
pub fn audit_path(exact: &CollisionWorld, path: &[Vec<f64>], step: f64) -> Result<AuditReport> {
    if exact.narrow_phase().is_none() {
        return Err(PlanError::InvalidProblem {
            field: "audit world",
            reason: "has no narrow phase (use MeshModel::exact)".to_owned(),
        });
    }
    if !(step.is_finite() && step > 0.0) {
        return Err(PlanError::InvalidParameter {
            name: "step".to_owned(),
            value: step,
            reason: "must be finite and > 0".to_owned(),
        });
    }
    let mut report = AuditReport::default();
    let mut check = |q: &[f64], seg: usize, t: f64| -> Result<()> {
        report.states += 1;
        let c = exact.contacts(q)?;
        if !c.is_empty() {
            report.colliding += 1;
            if report.first.is_none() {
                report.first = Some(AuditHit {
                    segment: seg,
                    fraction: t,
                    contacts: c.into_iter().map(|(a, b, _)| (a, b)).collect(),
                });
            }
        }
        Ok(())
    };
    if let Some(q) = path.first() {
        check(q, 0, 0.0)?;
    }
    for (i, w) in path.windows(2).enumerate() {
        let d = w[0]
            .iter()
            .zip(&w[1])
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        let n = ((d / step).ceil() as usize).max(1);
        for k in 1..=n {
            let t = k as f64 / n as f64;
            let q: Vec<f64> = w[0]
                .iter()
                .zip(&w[1])
                .map(|(a, b)| a + (b - a) * t)
                .collect();
            check(&q, i, t)?;
        }
    }
    Ok(report)
}
