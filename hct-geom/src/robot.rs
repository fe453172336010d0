//! Robot arms from URDF (+ SRDF): the kinematic tree, joint limits, forward kinematics for any
//! number of joints, and a collision envelope of capsules per link that *contains* the link's
//! collision geometry (boxes, cylinders, spheres, STL meshes), with padding.
//!
//! * Movable joints (revolute, continuous, prismatic) are numbered in tree order (parents
//!   before children, siblings in file order); a configuration `q` has one value each.
//! * Mesh paths: `package://` is stripped and the rest resolved against the URDF's folder. A
//!   mesh named `.obj` (no OBJ reader here) is read from the `.stl` file beside it, and that
//!   substitution is recorded in [`Robot::notes`].
//! * Envelopes: capsules per collision element ([`Capsule::enclosing_box`],
//!   [`Capsule::enclosing_cylinder`], a sphere; for a mesh up to four capsules from
//!   [`fit_capsules`], whose union contains every triangle).

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{ensure_finite, HctError, Result};
use crate::fit::{fit_capsule, fit_capsules};
use crate::mesh::TriMesh;
use crate::shape::Capsule;

/// How a joint moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    /// Rotation about the axis within limits.
    Revolute,
    /// Rotation about the axis without limits.
    Continuous,
    /// Translation along the axis.
    Prismatic,
    /// No motion.
    Fixed,
}

/// Position (and optional velocity) limits of a movable joint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JointLimits {
    /// Lower position limit (rad or m).
    pub lower: f64,
    /// Upper position limit.
    pub upper: f64,
    /// Velocity limit, if the file gives one.
    pub velocity: Option<f64>,
}

/// A joint of the tree.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotJoint {
    /// Name from the file.
    pub name: String,
    /// Kind.
    pub kind: JointKind,
    /// Parent link index.
    pub parent: usize,
    /// Child link index.
    pub child: usize,
    /// Child frame in the parent frame at `q = 0`.
    pub origin: Isometry3<f64>,
    /// Unit axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Limits; continuous joints get `[-∞, ∞]`.
    pub limits: JointLimits,
}

/// One collision element of a link.
#[derive(Debug, Clone, PartialEq)]
pub enum Geometry {
    /// A box with these half extents.
    Box(Vector3<f64>),
    /// A cylinder along local z.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Length.
        length: f64,
    },
    /// A sphere.
    Sphere(f64),
    /// A triangle mesh (already scaled), with the file it came from.
    Mesh(TriMesh, PathBuf),
}

/// A collision element: its geometry and its pose in the link frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    /// Pose in the link frame.
    pub origin: Isometry3<f64>,
    /// Geometry.
    pub geometry: Geometry,
}

impl Collision {
    /// Points whose convex hull is the element (box corners, mesh vertices, ...), in the link
    /// frame; for a cylinder or sphere the points of a fine enclosing polygon are not exact, so
    /// `None` (their envelopes are exact by construction).
    pub fn hull_points(&self) -> Option<Vec<Point3<f64>>> {
        match &self.geometry {
            Geometry::Box(h) => {
                let mut v = Vec::with_capacity(8);
                for sx in [-1.0, 1.0] {
                    for sy in [-1.0, 1.0] {
                        for sz in [-1.0, 1.0] {
                            v.push(self.origin * Point3::new(sx * h.x, sy * h.y, sz * h.z));
                        }
                    }
                }
                Some(v)
            }
            Geometry::Mesh(m, _) => Some(m.vertices.iter().map(|p| self.origin * p).collect()),
            _ => None,
        }
    }

    /// Capsules whose union contains this element: one for a primitive, up to four for a
    /// mesh ([`fit_capsules`]).
    pub fn envelopes(&self) -> Result<Vec<Capsule>> {
        match &self.geometry {
            Geometry::Mesh(m, _) => {
                let pts: Vec<_> = m.vertices.iter().map(|p| self.origin * p).collect();
                fit_capsules(&pts, &m.triangles, 4)
            }
            _ => Ok(vec![self.envelope()?]),
        }
    }

    /// The one capsule that contains this element.
    pub fn envelope(&self) -> Result<Capsule> {
        match &self.geometry {
            Geometry::Box(h) => Capsule::enclosing_box(&self.origin, h),
            Geometry::Cylinder { radius, length } => {
                Capsule::enclosing_cylinder(&self.origin, *radius, *length)
            }
            Geometry::Sphere(r) => {
                let c = self.origin * Point3::origin();
                Capsule::new(c, c, *r)
            }
            Geometry::Mesh(m, _) => {
                let pts: Vec<_> = m.vertices.iter().map(|p| self.origin * p).collect();
                fit_capsule(&pts)
            }
        }
    }
}

/// A link: its name and collision elements.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotLink {
    /// Name from the file.
    pub name: String,
    /// Collision elements (possibly none).
    pub collisions: Vec<Collision>,
}

/// A robot: links, joints in tree order, disabled collision pairs and per-link envelopes.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    name: String,
    links: Vec<RobotLink>,
    /// Joints in tree order (parent link's joint before the child's).
    joints: Vec<RobotJoint>,
    root: usize,
    /// Indices into `joints` of the movable joints, in tree order.
    active: Vec<usize>,
    disabled: HashSet<(usize, usize)>,
    envelopes: Vec<Vec<Capsule>>,
    notes: Vec<String>,
}

fn parse_err(what: &str, reason: impl Into<String>) -> HctError {
    HctError::Parse {
        what: what.to_owned(),
        reason: reason.into(),
    }
}

fn floats(what: &str, s: &str, n: usize) -> Result<Vec<f64>> {
    let v: Vec<f64> = s
        .split_whitespace()
        .map(str::parse)
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| parse_err(what, format!("`{s}` is not {n} numbers")))?;
    if v.len() != n {
        return Err(parse_err(what, format!("`{s}` is not {n} numbers")));
    }
    ensure_finite("URDF number", &v)?;
    Ok(v)
}

/// The largest length a URDF may give (a joint offset, a shape's size, a scaled mesh vertex),
/// metres: a robot description of 10 km is a typo, and one of 1e308 m made infinite
/// envelopes.
pub const MAX_URDF_LENGTH: f64 = 1e4;

/// The smallest extent of a scaled mesh, metres (a scale of 1e-300 made a mesh no BVH can
/// be built on).
pub const MIN_MESH_EXTENT: f64 = 1e-9;

/// `n` finite numbers, each at most [`MAX_URDF_LENGTH`] in magnitude.
fn lengths(what: &str, s: &str, n: usize) -> Result<Vec<f64>> {
    let v = floats(what, s, n)?;
    if let Some(x) = v.iter().find(|x| x.abs() > MAX_URDF_LENGTH) {
        return Err(parse_err(
            what,
            format!("length {x} exceeds {MAX_URDF_LENGTH} m"),
        ));
    }
    Ok(v)
}

fn origin_of(node: roxmltree::Node<'_, '_>, what: &str) -> Result<Isometry3<f64>> {
    let Some(o) = node.children().find(|c| c.has_tag_name("origin")) else {
        return Ok(Isometry3::identity());
    };
    let xyz = o
        .attribute("xyz")
        .map_or(Ok(vec![0.0; 3]), |s| lengths(what, s, 3))?;
    let rpy = o
        .attribute("rpy")
        .map_or(Ok(vec![0.0; 3]), |s| floats(what, s, 3))?;
    Ok(Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    ))
}

fn resolve_mesh(base: Option<&Path>, filename: &str, notes: &mut Vec<String>) -> PathBuf {
    let rel = filename.strip_prefix("package://").unwrap_or(filename);
    let rel = rel.strip_prefix("file://").unwrap_or(rel);
    let path = match base {
        Some(b) if Path::new(rel).is_relative() => b.join(rel),
        _ => PathBuf::from(rel),
    };
    let is_obj = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"));
    if is_obj {
        let stl = path.with_extension("stl");
        if stl.exists() {
            notes.push(format!(
                "mesh `{}` read from `{}` (no OBJ reader)",
                path.display(),
                stl.display()
            ));
            return stl;
        }
    }
    path
}

impl Robot {
    /// hct's own description of the JAKA Zu7 (the paper's arm), with its SRDF applied.
    pub fn jaka_zu7() -> Result<Robot> {
        let mut r = Robot::from_urdf_str(include_str!("../robots/jaka_zu7.urdf"), None)?;
        r.apply_srdf(include_str!("../robots/jaka_zu7.srdf"))?;
        Ok(r)
    }

    /// Loads a URDF file; meshes resolve against its folder.
    pub fn from_urdf_file(path: &Path) -> Result<Robot> {
        let text = std::fs::read_to_string(path).map_err(|e| HctError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Robot::from_urdf_str(&text, path.parent())
    }

    /// Parses URDF text. `base` is the folder relative mesh paths resolve against (`None`:
    /// the working directory). Errors name the element at fault.
    ///
    /// Kept, measured against urdf-rs 0.9 (issue 18, 2026-12-25): the JAKA Zu7 parses in
    /// 0.035 ms here, its link envelopes included, against 0.354 ms for urdf-rs's document
    /// alone; and urdf-rs accepts a joint whose child link does not exist and a revolute
    /// joint without `<limit>` (here: `unknown link`, and `needs <limit lower upper>`), and
    /// says "custom: invalid float literal" where this names the joint.
    pub fn from_urdf_str(xml: &str, base: Option<&Path>) -> Result<Robot> {
        let doc = roxmltree::Document::parse(xml).map_err(|e| parse_err("URDF", e.to_string()))?;
        let robot = doc.root_element();
        if !robot.has_tag_name("robot") {
            return Err(parse_err("URDF", "root element is not <robot>"));
        }
        let name = robot.attribute("name").unwrap_or("robot").to_owned();
        let mut notes = Vec::new();
        let (links, index) = urdf_links(robot, base, &mut notes)?;
        let raw = robot
            .children()
            .filter(|c| c.has_tag_name("joint"))
            .map(|j| urdf_joint(j, &index))
            .collect::<Result<Vec<_>>>()?;
        let (root, joints) = tree_order(&links, raw)?;
        let active = (0..joints.len())
            .filter(|&k| joints[k].kind != JointKind::Fixed)
            .collect();
        let mut robot = Robot {
            name,
            links,
            joints,
            root,
            active,
            disabled: HashSet::new(),
            envelopes: Vec::new(),
            notes,
        };
        robot.envelopes = robot
            .links
            .iter()
            .map(|l| -> Result<Vec<Capsule>> {
                let mut caps = Vec::new();
                for c in &l.collisions {
                    caps.extend(c.envelopes()?);
                }
                Ok(caps)
            })
            .collect::<Result<_>>()?;
        Ok(robot)
    }

    /// Applies an SRDF's `<disable_collisions>` pairs. Errors on unknown links or bad XML.
    pub fn apply_srdf(&mut self, xml: &str) -> Result<()> {
        let doc = roxmltree::Document::parse(xml).map_err(|e| parse_err("SRDF", e.to_string()))?;
        for d in doc
            .descendants()
            .filter(|n| n.has_tag_name("disable_collisions"))
        {
            let get = |a: &str| -> Result<usize> {
                let n = d.attribute(a).ok_or_else(|| {
                    parse_err("SRDF", format!("<disable_collisions> needs `{a}`"))
                })?;
                self.link_index(n).ok_or_else(|| HctError::Unknown {
                    what: "link",
                    name: n.to_owned(),
                })
            };
            let (a, b) = (get("link1")?, get("link2")?);
            self.disabled.insert((a.min(b), a.max(b)));
        }
        Ok(())
    }

    /// Loads an SRDF file (see [`Robot::apply_srdf`]).
    pub fn apply_srdf_file(&mut self, path: &Path) -> Result<()> {
        let text = std::fs::read_to_string(path).map_err(|e| HctError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        self.apply_srdf(&text)
    }

    /// The robot's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The links, in file order.
    pub fn links(&self) -> &[RobotLink] {
        &self.links
    }

    /// The joints, in tree order.
    pub fn joints(&self) -> &[RobotJoint] {
        &self.joints
    }

    /// The root link's index.
    pub fn root(&self) -> usize {
        self.root
    }

    /// Number of movable joints (the length of a configuration).
    pub fn dof(&self) -> usize {
        self.active.len()
    }

    /// The movable joints, in configuration order.
    pub fn active_joints(&self) -> impl Iterator<Item = &RobotJoint> {
        self.active.iter().map(|&k| &self.joints[k])
    }

    /// Position of the named movable joint in a configuration.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.active_joints().position(|j| j.name == name)
    }

    /// Index of the named link.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// What the loader substituted or assumed (e.g. `.obj` read as `.stl`).
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    /// Whether collisions between links `a` and `b` are checked (not disabled by the SRDF,
    /// and not the same link).
    pub fn pair_checked(&self, a: usize, b: usize) -> bool {
        a != b && !self.disabled.contains(&(a.min(b), a.max(b)))
    }

    /// The disabled pairs `(lower index, higher index)`.
    pub fn disabled_pairs(&self) -> &HashSet<(usize, usize)> {
        &self.disabled
    }

    /// Whether `q` lies within every joint's limits.
    pub fn within_limits(&self, q: &[f64]) -> bool {
        q.len() == self.dof()
            && self
                .active_joints()
                .zip(q)
                .all(|(j, &v)| v >= j.limits.lower && v <= j.limits.upper)
    }

    /// Every link's pose in the robot's root frame at configuration `q` (forward
    /// kinematics). Limits are not enforced here (see [`Robot::within_limits`]).
    ///
    /// Errors on a wrong length or a non-finite value.
    pub fn link_poses(&self, q: &[f64]) -> Result<Vec<Isometry3<f64>>> {
        if q.len() != self.dof() {
            return Err(HctError::DimensionMismatch {
                what: "joint configuration",
                expected: self.dof(),
                got: q.len(),
            });
        }
        ensure_finite("joint configuration", q)?;
        let mut poses = vec![Isometry3::identity(); self.links.len()];
        let mut qi = 0;
        for j in &self.joints {
            let motion = match j.kind {
                JointKind::Fixed => Isometry3::identity(),
                JointKind::Revolute | JointKind::Continuous => {
                    let v = q[qi];
                    qi += 1;
                    Isometry3::from_parts(
                        Translation3::identity(),
                        UnitQuaternion::from_axis_angle(&j.axis, v),
                    )
                }
                JointKind::Prismatic => {
                    let v = q[qi];
                    qi += 1;
                    Isometry3::from_parts(
                        Translation3::from(j.axis.into_inner() * v),
                        UnitQuaternion::identity(),
                    )
                }
            };
            poses[j.child] = poses[j.parent] * j.origin * motion;
        }
        Ok(poses)
    }

    /// The envelope capsules of every link in its own frame (unpadded), all collision
    /// elements' capsules together.
    pub fn envelopes(&self) -> &[Vec<Capsule>] {
        &self.envelopes
    }

    /// Every envelope capsule placed at `q` in the root frame, grown by `padding` metres, as
    /// `(link index, capsule)`.
    pub fn world_envelopes(&self, q: &[f64], padding: f64) -> Result<Vec<(usize, Capsule)>> {
        ensure_finite("envelope padding", &[padding])?;
        if padding < 0.0 {
            return Err(HctError::InvalidSetting {
                name: "padding",
                reason: format!("must be >= 0, got {padding}"),
            });
        }
        let poses = self.link_poses(q)?;
        Ok(self
            .envelopes
            .iter()
            .enumerate()
            .flat_map(|(l, caps)| {
                let pose = poses[l];
                caps.iter()
                    .map(move |c| (l, c.transformed(&pose).padded(padding)))
            })
            .collect())
    }
}

/// A URDF's `<link>`s with their collision geometry, and each one's index by name. Errors
/// on a nameless or twice-defined link, or on none.
fn urdf_links(
    robot: roxmltree::Node<'_, '_>,
    base: Option<&Path>,
    notes: &mut Vec<String>,
) -> Result<(Vec<RobotLink>, HashMap<String, usize>)> {
    let mut links = Vec::new();
    let mut index = HashMap::new();
    for l in robot.children().filter(|c| c.has_tag_name("link")) {
        let lname = l
            .attribute("name")
            .ok_or_else(|| parse_err("URDF", "a <link> has no name"))?;
        let what = format!("URDF link `{lname}`");
        let mut collisions = Vec::new();
        for c in l.children().filter(|c| c.has_tag_name("collision")) {
            let origin = origin_of(c, &what)?;
            let g = c
                .children()
                .find(|g| g.has_tag_name("geometry"))
                .and_then(|g| g.children().find(|e| e.is_element()))
                .ok_or_else(|| parse_err(&what, "<collision> without geometry"))?;
            let geometry = urdf_geometry(g, &what, base, notes)?;
            collisions.push(Collision { origin, geometry });
        }
        if index.insert(lname.to_owned(), links.len()).is_some() {
            return Err(parse_err("URDF", format!("link `{lname}` defined twice")));
        }
        links.push(RobotLink {
            name: lname.to_owned(),
            collisions,
        });
    }
    if links.is_empty() {
        return Err(HctError::Empty { what: "URDF links" });
    }
    Ok((links, index))
}

/// One `<collision>`'s geometry element `g` (`<box>`, `<cylinder>`, `<sphere>` or a
/// `<mesh>` loaded from its STL file); `what` names the link in errors.
fn urdf_geometry(
    g: roxmltree::Node<'_, '_>,
    what: &str,
    base: Option<&Path>,
    notes: &mut Vec<String>,
) -> Result<Geometry> {
    let attr = |a: &str| {
        g.attribute(a)
            .ok_or_else(|| parse_err(what, format!("<{}> needs `{a}`", g.tag_name().name())))
    };
    Ok(match g.tag_name().name() {
        "box" => {
            let s = lengths(what, attr("size")?, 3)?;
            Geometry::Box(Vector3::new(s[0], s[1], s[2]) * 0.5)
        }
        "cylinder" => Geometry::Cylinder {
            radius: lengths(what, attr("radius")?, 1)?[0],
            length: lengths(what, attr("length")?, 1)?[0],
        },
        "sphere" => Geometry::Sphere(lengths(what, attr("radius")?, 1)?[0]),
        "mesh" => {
            let path = resolve_mesh(base, attr("filename")?, notes);
            let mut mesh = TriMesh::from_stl_file(&path)?;
            if let Some(s) = g.attribute("scale") {
                let s = floats(what, s, 3)?;
                mesh.scale(&Vector3::new(s[0], s[1], s[2]));
            }
            check_mesh_extent(&mesh, &path, what)?;
            Geometry::Mesh(mesh, path)
        }
        other => return Err(parse_err(what, format!("unknown geometry <{other}>"))),
    })
}

/// Errors unless every scaled vertex of `mesh` (loaded from `path`) is finite within
/// [`MAX_URDF_LENGTH`] and the mesh spans at least [`MIN_MESH_EXTENT`].
fn check_mesh_extent(mesh: &TriMesh, path: &Path, what: &str) -> Result<()> {
    let (mut lo, mut hi) = (
        Vector3::repeat(f64::INFINITY),
        Vector3::repeat(f64::NEG_INFINITY),
    );
    for v in &mesh.vertices {
        if !v
            .coords
            .iter()
            .all(|c| c.is_finite() && c.abs() <= MAX_URDF_LENGTH)
        {
            return Err(parse_err(
                what,
                format!(
                    "a scaled mesh vertex of {} lies beyond {MAX_URDF_LENGTH} m",
                    path.display()
                ),
            ));
        }
        lo = lo.inf(&v.coords);
        hi = hi.sup(&v.coords);
    }
    if (hi - lo).max() < MIN_MESH_EXTENT {
        return Err(parse_err(
            what,
            format!(
                "the scaled mesh {} is smaller than {MIN_MESH_EXTENT} m",
                path.display()
            ),
        ));
    }
    Ok(())
}

/// One URDF `<joint>`: its type, the parent and child links (by `index`), origin, axis and
/// limits.
fn urdf_joint(j: roxmltree::Node<'_, '_>, index: &HashMap<String, usize>) -> Result<RobotJoint> {
    let jname = j
        .attribute("name")
        .ok_or_else(|| parse_err("URDF", "a <joint> has no name"))?;
    let what = format!("URDF joint `{jname}`");
    let kind = match j.attribute("type") {
        Some("revolute") => JointKind::Revolute,
        Some("continuous") => JointKind::Continuous,
        Some("prismatic") => JointKind::Prismatic,
        Some("fixed") => JointKind::Fixed,
        other => {
            return Err(parse_err(
                &what,
                format!("unsupported joint type {other:?}"),
            ))
        }
    };
    let link_of = |tag: &str| -> Result<usize> {
        let n = j
            .children()
            .find(|c| c.has_tag_name(tag))
            .and_then(|c| c.attribute("link"))
            .ok_or_else(|| parse_err(&what, format!("missing <{tag} link=…>")))?;
        index.get(n).copied().ok_or_else(|| HctError::Unknown {
            what: "link",
            name: n.to_owned(),
        })
    };
    let (parent, child) = (link_of("parent")?, link_of("child")?);
    Ok(RobotJoint {
        name: jname.to_owned(),
        kind,
        parent,
        child,
        origin: origin_of(j, &what)?,
        axis: joint_axis(j, kind, &what)?,
        limits: joint_limits(j, kind, &what)?,
    })
}

/// A joint's `<axis xyz>`, normalised (x without one; a fixed joint's zero axis is x too).
fn joint_axis(
    j: roxmltree::Node<'_, '_>,
    kind: JointKind,
    what: &str,
) -> Result<Unit<Vector3<f64>>> {
    Ok(
        match j
            .children()
            .find(|c| c.has_tag_name("axis"))
            .and_then(|a| a.attribute("xyz"))
        {
            Some(s) => {
                let a = floats(what, s, 3)?;
                // Scaled by its largest component first: `1e200 0 0` is the x axis (its
                // norm overflowed and it became a zero axis).
                let big = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
                let a = if big > 0.0 {
                    a.iter().map(|x| x / big).collect()
                } else {
                    a
                };
                match Unit::try_new(Vector3::new(a[0], a[1], a[2]), 1e-12) {
                    Some(u) => u,
                    // A fixed joint never uses its axis; some files write 0 0 0.
                    None if kind == JointKind::Fixed => Vector3::x_axis(),
                    None => return Err(parse_err(what, "zero axis on a movable joint")),
                }
            }
            None => Vector3::x_axis(),
        },
    )
}

/// A joint's `<limit>`: a revolute or prismatic joint's `lower ≤ upper` (within
/// [`MAX_URDF_LENGTH`]), a continuous or fixed joint's ±∞; the velocity where given.
fn joint_limits(j: roxmltree::Node<'_, '_>, kind: JointKind, what: &str) -> Result<JointLimits> {
    let limit = j.children().find(|c| c.has_tag_name("limit"));
    let num = |a: &str| -> Result<Option<f64>> {
        limit
            .and_then(|l| l.attribute(a))
            .map(|s| floats(what, s, 1).map(|v| v[0]))
            .transpose()
    };
    Ok(match kind {
        JointKind::Continuous | JointKind::Fixed => JointLimits {
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
            velocity: num("velocity")?,
        },
        _ => {
            let (lo, hi) = (num("lower")?, num("upper")?);
            let (Some(lower), Some(upper)) = (lo, hi) else {
                return Err(parse_err(
                    what,
                    "a revolute or prismatic joint needs <limit lower upper>",
                ));
            };
            if lower > upper {
                return Err(parse_err(
                    what,
                    format!("lower limit {lower} > upper {upper}"),
                ));
            }
            // A prismatic travel of 1e300 m (or a revolute range of 1e300 rad) let
            // planners sample states no pose can be computed at.
            if let Some(x) = [lower, upper]
                .into_iter()
                .find(|x| x.abs() > MAX_URDF_LENGTH)
            {
                let unit = if kind == JointKind::Prismatic {
                    "m"
                } else {
                    "rad"
                };
                return Err(parse_err(
                    what,
                    format!("limit {x} {unit} exceeds {MAX_URDF_LENGTH} in magnitude"),
                ));
            }
            JointLimits {
                lower,
                upper,
                velocity: num("velocity")?,
            }
        }
    })
}

/// The root link (the one that is nobody's child) and the joints in tree order, breadth
/// first from it. Errors on a link with two parents, not exactly one root, or a cycle.
fn tree_order(links: &[RobotLink], raw: Vec<RobotJoint>) -> Result<(usize, Vec<RobotJoint>)> {
    let mut parent_of = vec![None; links.len()];
    for (k, j) in raw.iter().enumerate() {
        if parent_of[j.child].replace(k).is_some() {
            return Err(parse_err(
                "URDF",
                format!("link `{}` has two parent joints", links[j.child].name),
            ));
        }
    }
    let roots: Vec<usize> = (0..links.len())
        .filter(|&l| parent_of[l].is_none())
        .collect();
    let [root] = roots[..] else {
        return Err(parse_err(
            "URDF",
            format!("expected one root link, found {}", roots.len()),
        ));
    };
    let mut joints = Vec::with_capacity(raw.len());
    let mut frontier = vec![root];
    while !frontier.is_empty() {
        let mut next = Vec::new();
        for &l in &frontier {
            for j in raw.iter().filter(|j| j.parent == l) {
                joints.push(j.clone());
                next.push(j.child);
            }
        }
        frontier = next;
    }
    if joints.len() != raw.len() {
        return Err(parse_err("URDF", "joints form a cycle"));
    }
    Ok((root, joints))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jaka_loads_with_six_joints_and_adjacent_pairs_disabled() {
        let r = Robot::jaka_zu7().unwrap();
        assert_eq!(r.dof(), 6);
        assert_eq!(r.links().len(), 7);
        assert_eq!(r.disabled_pairs().len(), 9);
        assert!(!r.pair_checked(1, 2));
        assert!(r.pair_checked(1, 3));
        assert_eq!(r.joint_index("joint_4"), Some(3));
        assert!(r.link_poses(&[0.0; 5]).is_err());
        assert!(r.link_poses(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]).is_err());
        assert!(r.within_limits(&[0.0; 6]));
        assert!(!r.within_limits(&[0.0, 5.0, 0.0, 0.0, 0.0, 0.0]));
    }

    #[test]
    fn bad_urdf_names_the_fault() {
        let cases = [
            ("<robot/>", "links"),
            ("<robot><link name='a'/><link name='a'/></robot>", "twice"),
            ("<robot><link name='a'/><link name='b'/></robot>", "one root"),
            (
                "<robot><link name='a'/><link name='b'/><joint name='j' type='revolute'><parent link='a'/><child link='b'/></joint></robot>",
                "limit",
            ),
            (
                "<robot><link name='a'/><joint name='j' type='fixed'><parent link='a'/><child link='zz'/></joint></robot>",
                "zz",
            ),
            (
                "<robot><link name='a'><collision><geometry><box size='1 2'/></geometry></collision></link></robot>",
                "3 numbers",
            ),
            ("<robot><link name='a'>", "URDF"),
        ];
        for (xml, needle) in cases {
            let e = Robot::from_urdf_str(xml, None).unwrap_err().to_string();
            assert!(e.contains(needle), "{xml}: {e}");
        }
        let mut r = Robot::jaka_zu7().unwrap();
        assert!(r
            .apply_srdf("<robot><disable_collisions link1='Link_0' link2='nope'/></robot>")
            .is_err());
    }

    #[test]
    fn envelopes_contain_the_boxes() {
        let r = Robot::jaka_zu7().unwrap();
        for (link, caps) in r.links().iter().zip(r.envelopes()) {
            for (col, cap) in link.collisions.iter().zip(caps) {
                for p in col.hull_points().unwrap() {
                    assert!(cap.signed_distance(&p) <= 1e-12, "{}", link.name);
                }
            }
        }
    }

    /// Issue 19: joint limits of 1e300 (m for a prismatic joint, rad for a revolute one) are
    /// errors; 10 m of travel and ±2π are not.
    #[test]
    fn huge_joint_limits_are_errors() {
        let joint = |kind: &str, lo: &str, hi: &str| {
            format!(
                "<robot><link name='a'/><link name='b'/>\
                 <joint name='j' type='{kind}'><parent link='a'/><child link='b'/>\
                 <axis xyz='0 0 1'/><limit lower='{lo}' upper='{hi}' effort='1' velocity='1'/>\
                 </joint></robot>"
            )
        };
        for kind in ["prismatic", "revolute"] {
            assert!(Robot::from_urdf_str(&joint(kind, "-6.3", "10"), None).is_ok());
            for (lo, hi) in [("-1e300", "0"), ("0", "1e300"), ("-2e4", "2e4")] {
                let e = Robot::from_urdf_str(&joint(kind, lo, hi), None)
                    .unwrap_err()
                    .to_string();
                assert!(e.contains("exceeds"), "{kind} {lo} {hi}: {e}");
            }
        }
    }

    /// Issue 19: W3 (`<axis xyz='1e200 0 0'/>` became a zero axis), W4 (offsets, sizes and
    /// scaled mesh vertices of 1e308 m loaded with infinite envelopes), P4 (a mesh scaled by
    /// 1e-300 loaded, then panicked in parry3d's BVH build).
    #[test]
    fn huge_or_vanishing_urdf_numbers_are_errors_and_a_huge_axis_is_its_direction() {
        let two = |joint: &str, link_b: &str| {
            format!(
                "<robot><link name='a'/><link name='b'>{link_b}</link>\
                 <joint name='j' type='revolute'><parent link='a'/><child link='b'/>{joint}\
                 <limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>"
            )
        };
        let r = Robot::from_urdf_str(&two("<axis xyz='1e200 0 0'/>", ""), None).unwrap();
        let axis = r.active_joints().next().unwrap().axis;
        assert!(
            (axis.into_inner() - Vector3::x()).norm() < 1e-12,
            "{axis:?}"
        );
        for (joint, link) in [
            ("<origin xyz='1e308 0 0'/>", ""),
            ("<origin xyz='0 2e4 0'/>", ""),
            (
                "",
                "<collision><geometry><box size='1e300 1 1'/></geometry></collision>",
            ),
            (
                "",
                "<collision><geometry><sphere radius='1e5'/></geometry></collision>",
            ),
            (
                "",
                "<collision><geometry><cylinder radius='0.1' length='1e9'/></geometry></collision>",
            ),
        ] {
            let e = Robot::from_urdf_str(&two(joint, link), None)
                .unwrap_err()
                .to_string();
            assert!(e.contains("exceeds"), "{joint}{link}: {e}");
        }
        // A mesh scaled to nothing, or out to 1e300 m.
        let dir = std::env::temp_dir().join(format!("hct-urdf-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("t.stl"),
            "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n",
        )
        .unwrap();
        let mesh = |scale: &str| {
            two(
                "",
                &format!("<collision><geometry><mesh filename='t.stl' scale='{scale}'/></geometry></collision>"),
            )
        };
        assert!(Robot::from_urdf_str(&mesh("0.001 0.001 0.001"), Some(&dir)).is_ok());
        for (scale, needle) in [("1e-300 1e-300 1e-300", "smaller"), ("1e300 1 1", "beyond")] {
            let e = Robot::from_urdf_str(&mesh(scale), Some(&dir))
                .unwrap_err()
                .to_string();
            assert!(e.contains(needle), "{scale}: {e}");
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
