//! MoveIt planning scenes and motion-plan requests from YAML (as MotionBenchMaker writes
//! them), so a benchmark problem — or any failure — replays from its files.
//!
//! Conventions (checked against VAMP's converter, `../shared/data/mbm/README.md`):
//! quaternions are `[x, y, z, w]`; an object's `pose` (if present) composes with each
//! primitive's `primitive_pose`; box `dimensions` are full side lengths; cylinder
//! `dimensions` are `[height, radius]`; joint values match by name.
//!
//! A cylinder is an [`Obstacle::Cylinder`]: the capsule broad phase checks the capsule that
//! encloses it (conservative), a mesh narrow phase the cylinder itself.

use std::path::Path;

use hct_geom::robot::Robot;
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::error::{PlanError, Result};
use crate::world::Obstacle;

#[derive(Deserialize)]
struct YPose {
    position: [f64; 3],
    orientation: [f64; 4],
}

impl YPose {
    /// The pose; errors on a non-finite position or orientation, or an orientation of
    /// (nearly) zero norm (`[0, 0, 0, 0]` normalised to a NaN pose before).
    fn iso(&self, id: &str) -> std::result::Result<Isometry3<f64>, String> {
        let [x, y, z, w] = self.orientation;
        let q = Quaternion::new(w, x, y, z);
        if !(self
            .position
            .iter()
            .chain(&self.orientation)
            .all(|v| v.is_finite()))
        {
            return Err(format!("object `{id}`: a pose is not finite"));
        }
        // Scaled by its largest component first, so a huge but finite quaternion normalises.
        let big = self.orientation.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if big < 1e-12 {
            return Err(format!(
                "object `{id}`: orientation {:?} is not a rotation (zero norm)",
                self.orientation
            ));
        }
        Ok(Isometry3::from_parts(
            Translation3::new(self.position[0], self.position[1], self.position[2]),
            UnitQuaternion::from_quaternion(q / big),
        ))
    }
}

#[derive(Deserialize)]
struct YPrimitive {
    #[serde(rename = "type")]
    kind: String,
    dimensions: Vec<f64>,
}

#[derive(Deserialize)]
struct YObject {
    id: String,
    #[serde(default)]
    pose: Option<YPose>,
    #[serde(default)]
    primitives: Vec<YPrimitive>,
    #[serde(default)]
    primitive_poses: Vec<YPose>,
}

#[derive(Deserialize)]
struct YWorld {
    #[serde(default)]
    collision_objects: Vec<YObject>,
}

#[derive(Deserialize)]
struct YScene {
    world: YWorld,
}

#[derive(Deserialize)]
struct YJointState {
    name: Vec<String>,
    position: Vec<f64>,
}

#[derive(Deserialize)]
struct YStartState {
    joint_state: YJointState,
}

#[derive(Deserialize)]
struct YJointConstraint {
    joint_name: String,
    position: f64,
}

#[derive(Deserialize)]
struct YGoal {
    #[serde(default)]
    joint_constraints: Vec<YJointConstraint>,
}

#[derive(Deserialize)]
struct YRequest {
    start_state: YStartState,
    goal_constraints: Vec<YGoal>,
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| PlanError::Load {
        file: path.display().to_string(),
        reason: e.to_string(),
    })
}

fn load_err(path: &Path, reason: impl Into<String>) -> PlanError {
    PlanError::Load {
        file: path.display().to_string(),
        reason: reason.into(),
    }
}

/// The collision objects of a MoveIt planning scene, named `id/index`.
pub fn load_scene(path: &Path) -> Result<Vec<(String, Obstacle)>> {
    let text = read(path)?;
    parse_scene(&text).map_err(|e| load_err(path, e))
}

/// [`load_scene`] from text.
pub fn parse_scene(text: &str) -> std::result::Result<Vec<(String, Obstacle)>, String> {
    let scene: YScene = serde_norway::from_str(text).map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    for o in &scene.world.collision_objects {
        if o.primitives.len() != o.primitive_poses.len() {
            return Err(format!(
                "object `{}`: {} primitives but {} poses",
                o.id,
                o.primitives.len(),
                o.primitive_poses.len()
            ));
        }
        let base = match &o.pose {
            Some(p) => p.iso(&o.id)?,
            None => Isometry3::identity(),
        };
        for (k, (p, pose)) in o.primitives.iter().zip(&o.primitive_poses).enumerate() {
            let pose = base * pose.iso(&o.id)?;
            let dims = &p.dimensions;
            let need = |n: usize| {
                if dims.len() == n && dims.iter().all(|d| d.is_finite() && *d >= 0.0) {
                    Ok(())
                } else {
                    Err(format!(
                        "object `{}`: a {} needs {n} non-negative dimensions, got {dims:?}",
                        o.id, p.kind
                    ))
                }
            };
            let obstacle = match p.kind.as_str() {
                "box" => {
                    need(3)?;
                    Obstacle::Box {
                        pose,
                        half: Vector3::new(dims[0], dims[1], dims[2]) * 0.5,
                    }
                }
                "sphere" => {
                    need(1)?;
                    Obstacle::Sphere {
                        centre: pose * Point3::origin(),
                        radius: dims[0],
                    }
                }
                "cylinder" => {
                    need(2)?;
                    if !(dims[0] >= 0.0 && dims[1] >= 0.0) {
                        return Err(format!(
                            "object `{}`: negative cylinder dimensions {dims:?}",
                            o.id
                        ));
                    }
                    Obstacle::Cylinder {
                        pose,
                        radius: dims[1],
                        half_length: 0.5 * dims[0],
                    }
                }
                other => {
                    return Err(format!(
                        "object `{}`: unsupported primitive `{other}`",
                        o.id
                    ))
                }
            };
            out.push((format!("{}/{k}", o.id), obstacle));
        }
    }
    Ok(out)
}

/// The start and goal configurations of a MoveIt motion-plan request, in `robot`'s joint
/// order (values matched by joint name; joints the robot does not move are ignored).
///
/// Errors when a movable joint of the robot has no value, or there is no joint goal.
pub fn load_request(path: &Path, robot: &Robot) -> Result<(Vec<f64>, Vec<f64>)> {
    let text = read(path)?;
    let req: YRequest = serde_norway::from_str(&text).map_err(|e| load_err(path, e.to_string()))?;
    let js = &req.start_state.joint_state;
    if js.name.len() != js.position.len() {
        return Err(load_err(
            path,
            "start_state: names and positions differ in length",
        ));
    }
    let mut start = vec![f64::NAN; robot.dof()];
    for (n, &v) in js.name.iter().zip(&js.position) {
        if let Some(i) = robot.joint_index(n) {
            start[i] = v;
        }
    }
    let goal_c = req
        .goal_constraints
        .first()
        .ok_or_else(|| load_err(path, "no goal_constraints"))?;
    let mut goal = vec![f64::NAN; robot.dof()];
    for c in &goal_c.joint_constraints {
        if let Some(i) = robot.joint_index(&c.joint_name) {
            goal[i] = c.position;
        }
    }
    for (what, q) in [("start_state", &start), ("goal_constraints", &goal)] {
        if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            let name = robot
                .active_joints()
                .nth(i)
                .map_or("?", |j| j.name.as_str())
                .to_owned();
            return Err(load_err(
                path,
                format!("{what}: no value for joint `{name}`"),
            ));
        }
    }
    Ok((start, goal))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_conventions() {
        let yaml = "world:\n  collision_objects:\n    - id: a\n      pose: {position: [1, 0, 0], orientation: [0, 0, 0, 1]}\n      primitives:\n        - {type: box, dimensions: [0.2, 0.4, 0.6]}\n        - {type: cylinder, dimensions: [0.5, 0.1]}\n      primitive_poses:\n        - {position: [0, 1, 0], orientation: [0, 0, 0.7071067811865476, 0.7071067811865476]}\n        - {position: [0, 0, 0], orientation: [0, 0, 0, 1]}\n";
        let s = parse_scene(yaml).unwrap();
        assert_eq!(s.len(), 2);
        let Obstacle::Box { pose, half } = s[0].1 else {
            panic!()
        };
        assert!((pose.translation.vector - Vector3::new(1.0, 1.0, 0.0)).norm() < 1e-12);
        assert_eq!(half, Vector3::new(0.1, 0.2, 0.3));
        // A quarter turn about z (x, y, z, w order).
        assert!((pose.rotation * Vector3::x() - Vector3::y()).norm() < 1e-9);
        let Obstacle::Cylinder {
            radius,
            half_length,
            ..
        } = s[1].1
        else {
            panic!()
        };
        assert!((radius - 0.1).abs() < 1e-12 && (half_length - 0.25).abs() < 1e-12);
        let c = s[1].1.broad_phase_capsule().unwrap();
        assert!((c.radius - 0.1).abs() < 1e-12 && ((c.b - c.a).norm() - 0.5).abs() < 1e-12);
        assert!(parse_scene("world: {collision_objects: [{id: x, primitives: [{type: cone, dimensions: [1]}], primitive_poses: [{position: [0,0,0], orientation: [0,0,0,1]}]}]}").is_err());
        // Issue 19, W7: a zero quaternion was a NaN pose; a huge one is still a rotation.
        let quat = |q: &str| {
            parse_scene(&format!("world: {{collision_objects: [{{id: x, primitives: [{{type: box, dimensions: [1, 1, 1]}}], primitive_poses: [{{position: [0,0,0], orientation: {q}}}]}}]}}"))
        };
        let e = quat("[0, 0, 0, 0]").unwrap_err();
        assert!(e.contains("zero norm"), "{e}");
        assert!(quat("[0, 0, 0, .nan]").is_err());
        let Ok(objects) = quat("[0, 0, 0, 1e300]") else {
            panic!("a huge quaternion is a rotation");
        };
        let Obstacle::Box { pose, .. } = &objects[0].1 else {
            panic!("a box");
        };
        assert!(pose.rotation.angle().abs() < 1e-12);
        assert!(parse_scene("world: {collision_objects: [{id: x, primitives: [{type: box, dimensions: [1]}], primitive_poses: [{position: [0,0,0], orientation: [0,0,0,1]}]}]}").is_err());
        assert!(parse_scene(":: not yaml").is_err());
    }
}
