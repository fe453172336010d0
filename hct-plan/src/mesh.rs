//! The robots' collision geometry itself — triangle meshes and URDF primitives — as an exact
//! [`NarrowPhase`] behind the capsule broad phase (or a conservative one that stops at the
//! meshes' convex pieces, [`MeshModel::conservative`]), and the audit of planned paths
//! against it (parry3d, feature `mesh`).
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

use hct_geom::robot::{Geometry, Robot};
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use parry3d_f64::math::{Pose, Rotation, Vector};
use parry3d_f64::query;
use parry3d_f64::shape::{Ball, Capsule, Cuboid, Cylinder, Shape, SharedShape, TriMeshFlags};

use crate::error::{PlanError, Result};
use crate::spheres::{self, SphereSettings};
use crate::world::{CollisionWorld, NarrowPhase, Obstacle};

fn vector(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

fn point(p: &Point3<f64>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

/// A quarter turn about x: parry's cylinders lie along y, URDF's and MoveIt's along z.
fn y_to_z() -> Isometry3<f64> {
    Isometry3::from_parts(
        Default::default(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
    )
}

/// nalgebra → parry pose.
pub fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        vector(&iso.translation.vector),
        Rotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// One collision element: its pose in the link frame and its shape at levels of detail,
/// coarse to exact, each containing the next: a primitive is one level; a mesh is its
/// convex hull, a compound of convex pieces of its triangles ([`convex_pieces`], when it
/// has enough of them) and the TriMesh, with a polytope of few faces around the hull first
/// when the hull has many vertices (a GJK query costs in proportion to them). Apart at one
/// level by more than its excess means apart at all finer ones ([`outer_hull`]).
#[derive(Clone)]
struct Element {
    origin: Isometry3<f64>,
    levels: Vec<Level>,
    /// Whether the levels end with convex pieces and then the TriMesh (what
    /// [`MeshModel::conservative`] cuts to the pieces).
    pieces: bool,
}

/// One level of an element: a shape, and how far the element's points may lie outside it
/// (0 for a primitive or the mesh itself; a hull parry built slightly short of its points,
/// [`outer_hull`], reports by how much).
#[derive(Clone)]
struct Level {
    shape: SharedShape,
    excess: f64,
}

impl Level {
    fn exact(shape: SharedShape) -> Level {
        Level { shape, excess: 0.0 }
    }
}

impl Element {
    fn level(&self, i: usize) -> &Level {
        &self.levels[i.min(self.levels.len() - 1)]
    }
}

/// Hulls with more vertices than this get a coarser polytope in front.
const COARSE_ABOVE: usize = 256;

/// The polytope bounded by the supporting planes of `points` in 62 fixed directions (a
/// Fibonacci sphere plus the six axes): it contains the points' hull, with a few dozen
/// vertices. `None` if it cannot be built.
fn coarse_polytope(points: &[Vector]) -> Option<Level> {
    let mut dirs: Vec<Vector3<f64>> = vec![
        Vector3::x(),
        -Vector3::x(),
        Vector3::y(),
        -Vector3::y(),
        Vector3::z(),
        -Vector3::z(),
    ];
    let n = 56;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    for i in 0..n {
        let z = 1.0 - 2.0 * (f64::from(i) + 0.5) / f64::from(n);
        let r = (1.0 - z * z).sqrt();
        let phi = golden * f64::from(i);
        dirs.push(Vector3::new(r * phi.cos(), r * phi.sin(), z));
    }
    let h: Vec<f64> = dirs
        .iter()
        .map(|d| {
            points
                .iter()
                .map(|p| d.x * p.x + d.y * p.y + d.z * p.z)
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .collect();
    let scale = h.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1e-9);
    let mut verts = Vec::new();
    for i in 0..dirs.len() {
        for j in i + 1..dirs.len() {
            for k in j + 1..dirs.len() {
                let m = nalgebra::Matrix3::from_rows(&[
                    dirs[i].transpose(),
                    dirs[j].transpose(),
                    dirs[k].transpose(),
                ]);
                if m.determinant().abs() < 1e-6 {
                    continue;
                }
                let Some(x) = m.lu().solve(&Vector3::new(h[i], h[j], h[k])) else {
                    continue;
                };
                if dirs
                    .iter()
                    .zip(&h)
                    .all(|(d, hm)| d.dot(&x) <= hm + 1e-9 * scale)
                {
                    verts.push(Vector::new(x.x, x.y, x.z));
                }
            }
        }
    }
    let shape = catch_hull(&verts)?;
    let excess = excess(&shape, points);
    excess.is_finite().then_some(Level { excess, shape })
}

/// parry's convex hull of `points`; `None` when it cannot build one, or asserts on a
/// degenerate set (caught: the level is then left out, the answer stays exact).
fn catch_hull(points: &[Vector]) -> Option<SharedShape> {
    std::panic::catch_unwind(|| SharedShape::convex_hull(points))
        .ok()
        .flatten()
}

/// How far the farthest of `points` lies outside `shape`, with a rounding allowance of
/// 1e-9 of their extent.
fn excess(shape: &SharedShape, points: &[Vector]) -> f64 {
    let (lo, hi) = points.iter().fold(
        (
            Vector::splat(f64::INFINITY),
            Vector::splat(f64::NEG_INFINITY),
        ),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let slack = 1e-9 * (hi - lo).length().max(1e-9);
    points
        .iter()
        .map(|p| {
            let d = shape.distance_to_point(&Pose::IDENTITY, *p, true);
            // A NaN (a degenerate hull) must not shrink the excess.
            if d.is_nan() {
                f64::INFINITY
            } else {
                d
            }
        })
        .fold(0.0, f64::max)
        + slack
}

/// The convex hull of `points` as a level, with how far any of them lies outside it: parry
/// treats a nearly flat set as flat and hulls its projection, and rounds, so a point can
/// lie outside its hull (by up to 40 µm on the MotionBenchMaker UR5's and Panda's meshes,
/// 15 of 278 hulls). The points (and so the triangles between them, the hull being convex)
/// lie within `excess` of the hull. `None` when parry builds none.
fn outer_hull(points: &[Vector]) -> Option<Level> {
    let shape = catch_hull(points)?;
    let excess = excess(&shape, points);
    excess.is_finite().then_some(Level { excess, shape })
}

/// Triangles per convex piece aimed at by [`convex_pieces`], and the most pieces.
const TRIANGLES_PER_PIECE: usize = 32;
const MAX_PIECES: usize = 32;

/// The mesh as a compound of convex pieces whose union contains it: its triangles clustered
/// by centroid (k-means, farthest-point seeded, so deterministic), each piece the convex hull
/// of its triangles' vertices. A triangle lies in the hull of its own vertices, so every
/// triangle lies in its piece, up to the piece's [`outer_hull`] excess (the level's is the
/// largest). `None` for a mesh too small to split or a piece parry cannot build (the level
/// is then left out).
fn convex_pieces(verts: &[Vector], triangles: &[[u32; 3]]) -> Option<Level> {
    let k = (triangles.len() / TRIANGLES_PER_PIECE).min(MAX_PIECES);
    if k < 2 {
        return None;
    }
    let centroid =
        |t: &[u32; 3]| (verts[t[0] as usize] + verts[t[1] as usize] + verts[t[2] as usize]) / 3.0;
    let c: Vec<Vector> = triangles.iter().map(centroid).collect();
    // Farthest-point seeds from the first centroid.
    let mut centres = vec![c[0]];
    let mut near: Vec<f64> = c.iter().map(|p| (*p - c[0]).length_squared()).collect();
    while centres.len() < k {
        let (i, _) = near.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
        let s = c[i];
        centres.push(s);
        for (n, p) in near.iter_mut().zip(&c) {
            *n = n.min((*p - s).length_squared());
        }
    }
    let mut label = vec![0usize; c.len()];
    for _ in 0..20 {
        let mut moved = false;
        for (l, p) in label.iter_mut().zip(&c) {
            let best = (0..centres.len())
                .min_by(|&a, &b| {
                    (*p - centres[a])
                        .length_squared()
                        .total_cmp(&(*p - centres[b]).length_squared())
                })
                .unwrap_or(0);
            moved |= best != *l;
            *l = best;
        }
        let mut sum = vec![(Vector::ZERO, 0usize); centres.len()];
        for (l, p) in label.iter().zip(&c) {
            sum[*l].0 += *p;
            sum[*l].1 += 1;
        }
        for (ctr, (s, n)) in centres.iter_mut().zip(&sum) {
            if *n > 0 {
                *ctr = *s / *n as f64;
            }
        }
        if !moved {
            break;
        }
    }
    let mut pieces = Vec::with_capacity(centres.len());
    let mut worst = 0.0f64;
    for g in 0..centres.len() {
        let mut idx: Vec<u32> = triangles
            .iter()
            .zip(&label)
            .filter(|(_, l)| **l == g)
            .flat_map(|(t, _)| t.iter().copied())
            .collect();
        if idx.is_empty() {
            continue;
        }
        idx.sort_unstable();
        idx.dedup();
        let pts: Vec<Vector> = idx.iter().map(|&i| verts[i as usize]).collect();
        let piece = outer_hull(&pts)?;
        worst = worst.max(piece.excess);
        pieces.push((Pose::IDENTITY, piece.shape));
    }
    (pieces.len() >= 2).then(|| Level {
        shape: SharedShape::compound(pieces),
        excess: worst,
    })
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
    /// Per link, balls that hold its geometry ([`MeshModel::with_spheres`]), in front of
    /// the elements.
    balls: Option<Arc<Vec<Vec<spheres::Ball>>>>,
    /// How the queries use the balls.
    ball_use: BallUse,
}

/// How a [`MeshModel`] with sphere envelopes ([`MeshModel::with_spheres`]) uses them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BallUse {
    /// As a screen: links whose balls are apart by more than the margin are apart without a
    /// GJK query; distances are the elements' own.
    #[default]
    Screen,
    /// That, and a distance query stops at the balls where they are apart (a looser lower
    /// bound: certified motion takes shorter steps, each for less).
    Distances,
    /// The balls are the model: touch and distance answers are the balls' alone, never the
    /// elements'. Conservative (the balls hold the geometry), and free of GJK.
    Only,
}

impl std::fmt::Debug for MeshModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MeshModel")
            .field("links", &self.links.len())
            .field("elements", &self.elements())
            .field("triangles", &self.triangles)
            .field(
                "balls",
                &self
                    .balls
                    .as_ref()
                    .map(|b| b.iter().map(Vec::len).sum::<usize>()),
            )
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
                        (
                            c.origin * y_to_z(),
                            SharedShape::cylinder(0.5 * length, *radius),
                        )
                    }
                    Geometry::Mesh(m, path) => {
                        let verts: Vec<Vector> = m.vertices.iter().map(point).collect();
                        let mut levels = Vec::new();
                        if let Some(hull) = outer_hull(&verts) {
                            let many = hull
                                .shape
                                .as_convex_polyhedron()
                                .is_some_and(|h| h.points().len() > COARSE_ABOVE);
                            if many {
                                levels.extend(coarse_polytope(&verts));
                            }
                            levels.push(hull);
                        }
                        let pieces = convex_pieces(&verts, &m.triangles);
                        let has_pieces = pieces.is_some();
                        levels.extend(pieces);
                        let shape = SharedShape::trimesh_with_flags(
                            verts,
                            m.triangles.clone(),
                            TriMeshFlags::MERGE_DUPLICATE_VERTICES,
                        )
                        .map_err(|e| bad(format!("mesh {}: {e:?}", path.display())))?;
                        triangles += m.triangles.len();
                        levels.push(Level::exact(shape));
                        shapes.push(Element {
                            origin: c.origin,
                            levels,
                            pieces: has_pieces,
                        });
                        continue;
                    }
                };
                shapes.push(Element {
                    origin,
                    levels: vec![Level::exact(shape)],
                    pieces: false,
                });
            }
            links.push(LinkShapes(shapes));
        }
        Ok(MeshModel {
            links,
            triangles,
            balls: None,
            ball_use: BallUse::Screen,
        })
    }

    /// This model with a layer of balls in front of each link's elements
    /// ([`crate::spheres`], fitted to `robot`'s links with `settings`): links whose balls
    /// are apart by more than the margin are apart without a GJK query, and more as `usage`
    /// says ([`BallUse`]). Errors as
    /// [`spheres::link_balls`] does, or if `robot` has another number of links than the
    /// model. `robot` must be the one the model was built from: only its link count is
    /// checked (balls fitted to another robot's links would not hold these).
    pub fn with_spheres(
        mut self,
        robot: &Robot,
        settings: &SphereSettings,
        usage: BallUse,
    ) -> Result<MeshModel> {
        if robot.links().len() != self.links.len() {
            return Err(PlanError::InvalidProblem {
                field: "robot",
                reason: format!(
                    "{} links, the model has {}",
                    robot.links().len(),
                    self.links.len()
                ),
            });
        }
        self.balls = Some(Arc::new(spheres::robot_balls(robot.links(), settings)?));
        self.ball_use = usage;
        Ok(self)
    }

    /// The balls of each link, shared (for a [`crate::batch::BallScreen`]), if the model
    /// has them.
    pub fn shared_balls(&self) -> Option<Arc<Vec<Vec<spheres::Ball>>>> {
        self.balls.clone()
    }

    /// The balls of each link, if the model has them.
    pub fn balls(&self) -> Option<&[Vec<spheres::Ball>]> {
        self.balls.as_deref().map(Vec::as_slice)
    }

    /// The two links' balls' lower bound on their separation (stopping once below `stop`),
    /// or `None` where either has none.
    fn link_balls_distance(
        &self,
        a: usize,
        pose_a: &Isometry3<f64>,
        b: usize,
        pose_b: &Isometry3<f64>,
        stop: f64,
    ) -> Option<f64> {
        let balls = self.balls.as_ref()?;
        let (ba, bb) = (balls.get(a)?, balls.get(b)?);
        // A link without balls is asked of its elements.
        if ba.is_empty() || bb.is_empty() {
            return None;
        }
        Some(spheres::balls_distance(ba, pose_a, bb, pose_b, stop))
    }

    /// The link's balls' lower bound on its separation from `obstacle`, or `None`.
    fn obstacle_balls_distance(
        &self,
        link: usize,
        pose: &Isometry3<f64>,
        obstacle: &Obstacle,
        stop: f64,
    ) -> Option<f64> {
        let balls = self.balls.as_ref()?.get(link)?;
        if balls.is_empty() {
            return None;
        }
        Some(spheres::balls_obstacle_distance(
            balls, pose, obstacle, stop,
        ))
    }

    /// This model with every mesh that has convex pieces ending at them: the TriMesh is
    /// never asked, two pieces that touch count as touching. The pieces contain the mesh
    /// (up to their excess, which the queries add), so apart here is apart on the meshes:
    /// a conservative narrow phase, which skips the costliest queries — a TriMesh against
    /// a TriMesh where two hulls overlap. On the MotionBenchMaker UR5 (10 problems per
    /// family, 1 s, `--range 0.5`) RRT-Connect solved 58 of 70 with it against 52 with the
    /// meshes, median 281 against 400 ms; no start or goal was rejected on either robot;
    /// the Panda's figures did not change.
    pub fn conservative(&self) -> MeshModel {
        let mut m = self.clone();
        for e in m.links.iter_mut().flat_map(|l| &mut l.0) {
            if e.pieces && e.levels.len() > 1 {
                e.levels.pop();
                e.pieces = false;
            }
        }
        m
    }

    /// Vertices of each mesh element's coarsest convex level (for diagnosis).
    pub fn outer_vertices(&self) -> Vec<usize> {
        self.links
            .iter()
            .flat_map(|l| &l.0)
            .filter(|e| e.levels.len() > 1)
            .map(|e| {
                e.levels[0]
                    .shape
                    .as_convex_polyhedron()
                    .map_or(0, |h| h.points().len())
            })
            .collect()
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

impl CollisionWorld {
    /// A world for `robot` checked against its own collision geometry: the capsule
    /// envelopes grown by `padding` are the broad phase, the URDF's boxes, cylinders,
    /// spheres and meshes (a [`MeshModel`]) the narrow phase, with `padding` as its margin.
    ///
    /// Capsules that contain a box reach past it by up to half its cross-section's diagonal:
    /// on the JAKA Zu7 (boxes around its meshes; its SRDF's pairs disabled; 1 cm padding; a
    /// 0.1 m ball in front, `bench/examples/jaka_queries.rs`) the capsules alone leave 27 % of
    /// random configurations free and RRT-Connect solved 11 of 26 random queries in 20 000
    /// iterations; the boxes behind them leave 62 % free and it solved all 26 (issue 15).
    /// The price: certified motion steps by the exact distances, millimetres where boxes
    /// come close, so a query near obstacles costs more checks; the closed loop's world
    /// disables the pairs whose capsules overlap at rest instead and keeps the capsules
    /// alone (`hct_control::world_at_rest` says why). Self pairs whose geometry is
    /// certified never to come within `padding` ([`CollisionWorld::never_touching_pairs`])
    /// are not checked. Errors as [`CollisionWorld::new`] and [`MeshModel::new`] do.
    pub fn with_geometry(robot: Robot, padding: f64) -> Result<CollisionWorld> {
        let model = Arc::new(MeshModel::new(&robot)?);
        let mut world = model.exact(&CollisionWorld::new(robot, padding)?);
        let never = world.never_touching_pairs(&crate::pairs::PairSweep::default())?;
        world.ignore_link_pairs(&never);
        Ok(world)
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

/// Whether two elements come within `margin`: level by level, coarse to exact, stopping
/// at the first level that keeps them apart by more than `margin` and the levels' excess.
fn elements_touch(pa: &Pose, a: &Element, pb: &Pose, b: &Element, margin: f64) -> bool {
    let n = a.levels.len().max(b.levels.len());
    (0..n).all(|i| {
        let (la, lb) = (a.level(i), b.level(i));
        touch(
            pa,
            la.shape.as_ref(),
            pb,
            lb.shape.as_ref(),
            margin + la.excess + lb.excess,
        )
    })
}

/// A lower bound on the separation of two elements: the distance, less both excesses, at
/// the coarsest level that keeps them apart by more than that, else 0 (the last level
/// touches: in the full model the TriMesh, exact; in a conservative one the pieces; or the
/// query is unsupported).
fn element_distance(pa: &Pose, a: &Element, pb: &Pose, b: &Element) -> f64 {
    let n = a.levels.len().max(b.levels.len());
    let mut d = 0.0;
    for i in 0..n {
        let (la, lb) = (a.level(i), b.level(i));
        d = query::distance(pa, la.shape.as_ref(), pb, lb.shape.as_ref()).unwrap_or(0.0)
            - la.excess
            - lb.excess;
        if d > 0.0 {
            return d;
        }
    }
    d.max(0.0)
}

/// Whether an element comes within `margin` of a posed convex shape (an obstacle): level
/// by level as [`elements_touch`].
fn element_touches_shape(pa: &Pose, a: &Element, pb: &Pose, b: &dyn Shape, margin: f64) -> bool {
    a.levels
        .iter()
        .all(|la| touch(pa, la.shape.as_ref(), pb, b, margin + la.excess))
}

/// A lower bound on the separation of an element and a posed convex shape, as
/// [`element_distance`].
fn element_shape_distance(pa: &Pose, a: &Element, pb: &Pose, b: &dyn Shape) -> f64 {
    let mut d = 0.0;
    for la in &a.levels {
        d = query::distance(pa, la.shape.as_ref(), pb, b).unwrap_or(0.0) - la.excess;
        if d > 0.0 {
            return d;
        }
    }
    d.max(0.0)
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
        if let Some(d) = self.link_balls_distance(a, pose_a, b, pose_b, margin) {
            if d > margin || self.ball_use == BallUse::Only {
                return d <= margin;
            }
        }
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
        if let Some(d) = self.obstacle_balls_distance(link, pose, obstacle, margin) {
            if d > margin || self.ball_use == BallUse::Only {
                return d <= margin;
            }
        }
        let (op, o) = obstacle_shape(obstacle);
        l.0.iter().any(|e| {
            element_touches_shape(&to_pose(&(pose * e.origin)), e, &op, o.as_shape(), margin)
        })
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
        if self.ball_use != BallUse::Screen {
            if let Some(d) = self.link_balls_distance(a, pose_a, b, pose_b, 0.0) {
                if d > 0.0 || self.ball_use == BallUse::Only {
                    return d.max(0.0);
                }
            }
        }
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
        if self.ball_use != BallUse::Screen {
            if let Some(d) = self.obstacle_balls_distance(link, pose, obstacle, 0.0) {
                if d > 0.0 || self.ball_use == BallUse::Only {
                    return d.max(0.0);
                }
            }
        }
        let (op, o) = obstacle_shape(obstacle);
        l.0.iter()
            .map(|e| element_shape_distance(&to_pose(&(pose * e.origin)), e, &op, o.as_shape()))
            .fold(f64::INFINITY, f64::min)
    }
}

/// An obstacle's parry shape, held by value (no allocation per query).
enum ObstacleShape {
    Ball(Ball),
    Capsule(Capsule),
    Cuboid(Cuboid),
    Cylinder(Cylinder),
}

impl ObstacleShape {
    fn as_shape(&self) -> &dyn Shape {
        match self {
            ObstacleShape::Ball(s) => s,
            ObstacleShape::Capsule(s) => s,
            ObstacleShape::Cuboid(s) => s,
            ObstacleShape::Cylinder(s) => s,
        }
    }
}

/// An obstacle as a parry shape and its pose.
fn obstacle_shape(obstacle: &Obstacle) -> (Pose, ObstacleShape) {
    match obstacle {
        Obstacle::Sphere { centre, radius } => (
            Pose::from_translation(point(centre)),
            ObstacleShape::Ball(Ball::new(*radius)),
        ),
        Obstacle::Capsule(c) => (
            Pose::IDENTITY,
            ObstacleShape::Capsule(Capsule::new(point(&c.a), point(&c.b), c.radius)),
        ),
        Obstacle::Box { pose, half } => (
            to_pose(pose),
            ObstacleShape::Cuboid(Cuboid::new(vector(half))),
        ),
        Obstacle::Cylinder {
            pose,
            radius,
            half_length,
        } => (
            to_pose(&(pose * y_to_z())),
            ObstacleShape::Cylinder(Cylinder::new(*half_length, *radius)),
        ),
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A bent tube: a ring of `n` vertices swept along a quarter circle in `m` steps, its
    /// triangles joining consecutive rings (an L-shaped link, not convex).
    fn bent_tube(n: u32, m: u32) -> (Vec<Vector>, Vec<[u32; 3]>) {
        let mut v = Vec::new();
        for i in 0..=m {
            let a = std::f64::consts::FRAC_PI_2 * f64::from(i) / f64::from(m);
            let (centre, tangent) = (
                Vector::new(0.3 * a.cos(), 0.3 * a.sin(), 0.0),
                Vector::new(-a.sin(), a.cos(), 0.0),
            );
            let normal = Vector::new(0.0, 0.0, 1.0);
            let side = tangent.cross(normal);
            for k in 0..n {
                let b = std::f64::consts::TAU * f64::from(k) / f64::from(n);
                v.push(centre + (normal * b.cos() + side * b.sin()) * 0.04);
            }
        }
        let mut t = Vec::new();
        for i in 0..m {
            for k in 0..n {
                let (a, b) = (i * n + k, i * n + (k + 1) % n);
                t.push([a, b, a + n]);
                t.push([b, b + n, a + n]);
            }
        }
        (v, t)
    }

    #[test]
    fn convex_pieces_contain_every_triangle_and_bound_its_distance() {
        let (v, t) = bent_tube(16, 24);
        let pieces = convex_pieces(&v, &t).unwrap();
        assert!(pieces.excess < 1e-6, "{}", pieces.excess);
        let pieces = pieces.shape;
        let mesh = SharedShape::trimesh(v.clone(), t.clone()).unwrap();
        let hull = SharedShape::convex_hull(&v).unwrap();
        let id = Pose::IDENTITY;
        for tri in &t {
            let [a, b, c] = tri.map(|i| v[i as usize]);
            for p in [a, b, c, (a + b + c) / 3.0, (a + b) * 0.5, (b + c) * 0.5] {
                assert!(pieces.contains_point(&id, p), "{p:?} outside the pieces");
            }
        }
        // The pieces are never farther than the mesh's surface (apart from the pieces means
        // apart from the mesh), and tighter than the hull: the bend's inside is outside them.
        let mut rng = hct_geom::rng::SplitMix64::new(2);
        let mut inside_hull_only = 0;
        for _ in 0..2000 {
            let p = Vector::new(
                rng.range(0.0, 0.3),
                rng.range(0.0, 0.3),
                rng.range(-0.04, 0.04),
            );
            let (dp, dm) = (
                pieces.distance_to_point(&id, p, true),
                mesh.distance_to_point(&id, p, false),
            );
            assert!(dp <= dm + 1e-9, "{p:?}: pieces {dp} > mesh {dm}");
            inside_hull_only +=
                usize::from(hull.contains_point(&id, p) && !pieces.contains_point(&id, p));
        }
        assert!(inside_hull_only > 100, "{inside_hull_only}");
        // Too few triangles to split: no level.
        let (v, t) = bent_tube(4, 4);
        assert!(convex_pieces(&v, &t).is_none());
    }

    /// A 10 × 10 grid of vertices 1 cm apart in z = 0, vertex 55 lifted 0.3 mm.
    fn lifted_patch() -> Vec<Vector> {
        let mut v: Vec<Vector> = (0..100)
            .map(|i| Vector::new(0.01 * f64::from(i % 10), 0.01 * f64::from(i / 10), 0.0))
            .collect();
        v[55].z = 0.0003;
        v
    }

    /// A 10 cm flat patch with one vertex 0.3 mm off its plane: parry hulls it as flat and
    /// leaves that vertex outside; the level says by how much, and every point lies within
    /// that of it. A cube's hull holds its corners (excess at rounding level).
    #[test]
    fn a_hull_reports_how_far_its_points_lie_outside() {
        let v = lifted_patch();
        let h = outer_hull(&v).unwrap();
        for p in &v {
            assert!(
                h.shape.distance_to_point(&Pose::IDENTITY, *p, true) <= h.excess,
                "{p:?}"
            );
        }
        // parry 0.26 leaves the lifted vertex outside: the excess shows it.
        let out = h.shape.distance_to_point(&Pose::IDENTITY, v[55], true);
        assert!(
            h.excess >= out && (out == 0.0 || h.excess >= 0.0003 * 0.99),
            "{out} {}",
            h.excess
        );
        let cube: Vec<Vector> = (0..8)
            .map(|i| Vector::new(f64::from(i & 1), f64::from((i >> 1) & 1), f64::from(i >> 2)))
            .collect();
        assert!(outer_hull(&cube).unwrap().excess < 1e-8);
        assert!(outer_hull(&[]).is_none());
    }

    /// The patch above as a mesh element (a 10 × 10 grid of triangles, hull, pieces and
    /// TriMesh): a small box around the lifted vertex, 0.25 mm above parry's flat hull, is
    /// found touching — by the full model at its TriMesh and by the conservative one at its
    /// pieces — because neither hull level keeps them apart by more than its excess; a box
    /// 5 mm above is apart at both.
    #[test]
    fn a_point_outside_parrys_hull_is_not_missed() {
        let v = lifted_patch();
        let mut t = Vec::new();
        for y in 0..9u32 {
            for x in 0..9u32 {
                let a = y * 10 + x;
                t.push([a, a + 1, a + 10]);
                t.push([a + 1, a + 11, a + 10]);
            }
        }
        let hull = outer_hull(&v).unwrap();
        let pieces = convex_pieces(&v, &t).unwrap();
        let mesh = SharedShape::trimesh(v.clone(), t).unwrap();
        let full = Element {
            origin: Isometry3::identity(),
            levels: vec![hull.clone(), pieces.clone(), Level::exact(mesh)],
            pieces: true,
        };
        let conservative = Element {
            levels: vec![hull, pieces],
            pieces: false,
            ..full.clone()
        };
        let id = Pose::IDENTITY;
        let boxed = |z: f64| {
            obstacle_shape(&Obstacle::Box {
                pose: Isometry3::translation(v[55].x, v[55].y, z),
                half: Vector3::new(0.0005, 0.0005, 0.00005),
            })
        };
        // What the excess guards against: parry's hull alone keeps the near box apart.
        let (p, b) = boxed(0.0003);
        assert!(!touch(
            &id,
            full.levels[0].shape.as_ref(),
            &p,
            b.as_shape(),
            0.0
        ));
        for e in [&full, &conservative] {
            let (p, b) = boxed(0.0003);
            assert!(element_touches_shape(&id, e, &p, b.as_shape(), 0.0));
            assert_eq!(element_shape_distance(&id, e, &p, b.as_shape()), 0.0);
            let (p, b) = boxed(0.005);
            assert!(!element_touches_shape(&id, e, &p, b.as_shape(), 0.0));
            let d = element_shape_distance(&id, e, &p, b.as_shape());
            assert!(d > 0.0 && d <= 0.005 - 0.0003 - 0.00005 + 1e-9, "{d}");
        }
    }
}
