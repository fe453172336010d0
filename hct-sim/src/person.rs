//! The simulated person: keyframed skeletal motion with seeded variation, and a human shape
//! that is *not* the perception model's cylinders.
//!
//! The skeleton is hct-core's 24-DOF tree ([`BodyState`]) scaled to the person's height, so
//! the ground-truth keypoints and keypart cylinders come from the same forward kinematics
//! the pipeline estimates. The solid the cameras see is built around that skeleton from
//! tapered capsules and ellipsoids: a torso wider than deep, a pelvis, shoulder caps, a
//! neck, an egg-shaped head, tapering limbs, hands and feet. Dimensions are fractions of
//! body height from standard anthropometric tables (chest depth ≈ 0.13 H, chest breadth
//! ≈ 0.19 H, hand length 0.108 H, foot length 0.152 H).

use nalgebra::{Point3, UnitQuaternion, Vector3};

use hct_core::body::{BodyModel, BodyPose, BodyState, Keypart, Keypoint};
use hct_geom::rng::SplitMix64;

use crate::error::{Result, SimError};
use crate::scene::{part_by_name, PersonSpec};
use hct_geom::shape::Solid;

/// One keyframe after variation, in radians.
#[derive(Debug, Clone, PartialEq)]
struct Key {
    t: f64,
    x: f64,
    y: f64,
    heading: f64,
    lean: f64,
    joints: [[f64; 2]; Keypart::COUNT - 1],
    /// Floor distance walked from the first key to this one.
    walked: f64,
    /// The arm this key reaches with (its upper arm), if it reaches.
    reach: Option<Keypart>,
    /// Where the key puts the left and the right wrist, standing on the motion's floor.
    wrists: [Point3<f64>; 2],
}

/// The two upper arms, in [`Key::wrists`] order.
const ARMS: [Keypart; 2] = [Keypart::LeftUpperArm, Keypart::RightUpperArm];

impl Key {
    /// The key's state, its thighs counter-rotated against its lean (keyframe leg angles
    /// are relative to upright), torso at `z = 0`.
    fn state(&self) -> BodyState {
        let mut state = BodyState {
            torso_position: Vector3::new(self.x, self.y, 0.0),
            torso_rotation: Vector3::new(0.0, self.lean, self.heading),
            ..BodyState::default()
        };
        state.joint_angles = self.joints;
        for part in [Keypart::LeftUpperLeg, Keypart::RightUpperLeg] {
            state.joint_angles[part.index() - 1][1] -= self.lean;
        }
        state
    }

    /// Sets this key's arm `upper` by [`reach_arm`] so that its wrist is at `wrist`.
    fn reach_with(
        &mut self,
        model: &BodyModel,
        upper: Keypart,
        wrist: &Point3<f64>,
        floor: f64,
        height: f64,
    ) -> Result<()> {
        let mut state = self.state();
        reach_arm(model, &mut state, upper, wrist, floor, height)?;
        for part in [upper, arm_lower(upper)?] {
            self.joints[part.index() - 1] = state.joint_angles[part.index() - 1];
        }
        Ok(())
    }

    /// Each keypart's cylinder axis in the torso's frame ([`Keypart::index`] order; the
    /// torso's own is its `+z`).
    fn directions(&self) -> [Vector3<f64>; Keypart::COUNT] {
        let mut rot = [UnitQuaternion::identity(); Keypart::COUNT];
        let mut dirs = [Vector3::z(); Keypart::COUNT];
        for part in Keypart::ALL.into_iter().skip(1) {
            // Table 1 order lists parents first.
            let parent = part.parent().map_or(0, Keypart::index);
            let [ax, ay] = self.joints[part.index() - 1];
            rot[part.index()] = rot[parent] * hct_core::body::joint_rotation(ax, ay);
            dirs[part.index()] = rot[part.index()] * rest_axis(part);
        }
        dirs
    }
}

/// Of the two angle pairs pointing a limb the same way, `c` and `(c₀ + π, π − c₁)`, each
/// wrapped by whole turns towards `reference`, the one nearer `reference`.
fn nearest_pair(c: [f64; 2], reference: [f64; 2]) -> [f64; 2] {
    let pi = std::f64::consts::PI;
    let unwrap = |p: [f64; 2]| {
        [
            reference[0] + wrap_angle(p[0] - reference[0]),
            reference[1] + wrap_angle(p[1] - reference[1]),
        ]
    };
    let dist = |p: [f64; 2]| (p[0] - reference[0]).abs() + (p[1] - reference[1]).abs();
    let (first, second) = (unwrap(c), unwrap([c[0] + pi, pi - c[1]]));
    if dist(second) < dist(first) {
        second
    } else {
        first
    }
}

/// A keypart's cylinder axis in its own frame: `+z` for the torso and the head, `-z` for a
/// limb.
fn rest_axis(part: Keypart) -> Vector3<f64> {
    match part {
        Keypart::Torso | Keypart::Head => Vector3::z(),
        _ => -Vector3::z(),
    }
}

/// The joint angles between keys `a` and `b` at blend `s` in `[0, 1]`: each keypart's axis
/// turns along the great circle between its directions at the two keys (in the torso's
/// frame), and the angles follow from the directions, parents first. Interpolating the
/// angles themselves swings a limb the long way round wherever the two-angle joint is near
/// its singular direction (an arm reaching forward, level with the shoulder: two keys a few
/// degrees apart there differ by up to π in `θx`, and the hand swept a circle at 2 m/s
/// during a "hold"); the axes move as little as the keys ask. Every direction has two angle
/// pairs, `(θx, θy)` and `(θx + π, π − θy)` (the second turns the limb's frame half a turn
/// about its axis); of the two, each wrapped by whole turns, the one nearest the angles
/// interpolated between the keys is taken, so the angles, the frames' twist and the gait
/// and lean offsets added to them stay continuous. Antipodal axes (no shortest circle) fall
/// back to interpolating the angles.
fn blend_joints(a: &Key, b: &Key, s: f64) -> [[f64; 2]; Keypart::COUNT - 1] {
    let lerp = |x: f64, y: f64| x + (y - x) * s;
    let mut joints = [[0.0; 2]; Keypart::COUNT - 1];
    let (da, db) = (a.directions(), b.directions());
    let mut rot = [UnitQuaternion::identity(); Keypart::COUNT];
    for part in Keypart::ALL.into_iter().skip(1) {
        let j = part.index() - 1;
        let parent = part.parent().map_or(0, Keypart::index);
        let (ua, ub) = (
            nalgebra::Unit::new_normalize(da[part.index()]),
            nalgebra::Unit::new_normalize(db[part.index()]),
        );
        let reference = [
            lerp(a.joints[j][0], b.joints[j][0]),
            lerp(a.joints[j][1], b.joints[j][1]),
        ];
        let angles = ua
            .try_slerp(&ub, s, 1e-9)
            .and_then(|d| hct_core::body::joint_angles_for_direction(part, &rot[parent], &d).ok())
            .map_or(reference, |c| nearest_pair(c, reference));
        joints[j] = angles;
        rot[part.index()] = rot[parent] * hct_core::body::joint_rotation(angles[0], angles[1]);
    }
    joints
}

/// A person's motion over time: keyframes blended with a smooth step (each limb's axis
/// turning along the great circle between its keys, a reaching arm's wrist moving along the
/// straight line between them), plus a walking gait wherever the torso moves over the floor.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    keys: Vec<Key>,
    /// The floor the keys' wrist targets are reached from.
    floor: f64,
    looped: bool,
    model: BodyModel,
    height: f64,
}

fn smoothstep(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * (3.0 - 2.0 * s)
}

fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    a - t * ((a + std::f64::consts::PI) / t).floor()
}

impl Motion {
    /// The motion of `spec` for one trial: body height drawn from `spec.height`, keyframe
    /// times, positions, headings and joint angles perturbed by `spec.variation` (Gaussian),
    /// all from `rng`.
    pub fn from_spec(spec: &PersonSpec, rng: &mut SplitMix64) -> Result<Motion> {
        Self::from_spec_on_floor(spec, 0.0, rng)
    }

    /// [`Motion::from_spec`] for a person standing on a floor at height `floor` (where the
    /// keyframes' wrist targets are reached from).
    pub fn from_spec_on_floor(
        spec: &PersonSpec,
        floor: f64,
        rng: &mut SplitMix64,
    ) -> Result<Motion> {
        let height = rng.range(spec.height[0], spec.height[1].max(spec.height[0] + 1e-9));
        let model = BodyModel::for_height(height)?;
        let v = &spec.variation;
        let mut keys: Vec<Key> = Vec::with_capacity(spec.keyframes.len());
        let mut t_prev_spec = 0.0;
        let mut t_prev = 0.0;
        for (i, k) in spec.keyframes.iter().enumerate() {
            let mut joints = [[0.0; 2]; Keypart::COUNT - 1];
            for (name, a) in &k.joints {
                let part = part_by_name(name)
                    .filter(|p| *p != Keypart::Torso)
                    .ok_or_else(|| SimError::Field {
                        field: format!("person.keyframes[{i}].joints.{name}"),
                        reason: "unknown keypart".into(),
                    })?;
                joints[part.index() - 1] = [a[0].to_radians(), a[1].to_radians()];
            }
            for j in joints.iter_mut() {
                j[0] += v.angle.to_radians() * rng.normal();
                j[1] += v.angle.to_radians() * rng.normal();
            }
            let dt = k.t - t_prev_spec;
            let t = if i == 0 {
                k.t
            } else {
                t_prev + dt * (1.0 + v.time * rng.normal()).clamp(0.5, 1.5)
            };
            t_prev_spec = k.t;
            t_prev = t;
            let mut key = Key {
                t,
                x: k.position[0] + v.position * rng.normal(),
                y: k.position[1] + v.position * rng.normal(),
                heading: (k.heading + v.heading * rng.normal()).to_radians(),
                lean: k.lean.to_radians(),
                joints,
                walked: 0.0,
                reach: None,
                wrists: [Point3::origin(); 2],
            };
            if let Some(reach) = &k.reach {
                let wrist = Point3::new(
                    reach.wrist[0] + v.position * rng.normal(),
                    reach.wrist[1] + v.position * rng.normal(),
                    reach.wrist[2] + 0.5 * v.position * rng.normal(),
                );
                let upper = if reach.arm == "left" {
                    Keypart::LeftUpperArm
                } else {
                    Keypart::RightUpperArm
                };
                key.reach_with(&model, upper, &wrist, floor, height)?;
                key.reach = Some(upper);
            }
            let mut state = key.state();
            stand(&model, &mut state, floor, height)?;
            let pose = model.forward_kinematics(&state)?;
            key.wrists = [
                pose.keypoint(Keypoint::LeftWrist),
                pose.keypoint(Keypoint::RightWrist),
            ];
            keys.push(key);
        }
        // A key next to a reach (the stance before and after it) gets that arm from the
        // same inverse kinematics, to its own wrist: the reach segments between are solved
        // by it at every instant, and the key's own rolled elbow would jump at their ends.
        for i in 0..keys.len() {
            for (side, upper) in ARMS.into_iter().enumerate() {
                let near = |j: Option<usize>| {
                    j.and_then(|j| keys.get(j))
                        .is_some_and(|k: &Key| k.reach == Some(upper))
                };
                if keys[i].reach != Some(upper) && (near(i.checked_sub(1)) || near(Some(i + 1))) {
                    let wrist = keys[i].wrists[side];
                    keys[i].reach_with(&model, upper, &wrist, floor, height)?;
                }
            }
        }
        // A looped motion ends where it started, so the period closes without a jump.
        if spec.looped && keys.len() > 1 {
            let (first, n) = (keys[0].clone(), keys.len());
            let last = &mut keys[n - 1];
            let t = last.t;
            *last = Key { t, ..first };
        }
        for i in 1..keys.len() {
            let d = (keys[i].x - keys[i - 1].x).hypot(keys[i].y - keys[i - 1].y);
            keys[i].walked = keys[i - 1].walked + d;
        }
        Ok(Motion {
            keys,
            floor,
            looped: spec.looped,
            model,
            height,
        })
    }

    /// The person's body height, metres.
    pub fn height(&self) -> f64 {
        self.height
    }

    /// The person's own body model (ground truth for the cylinders).
    pub fn model(&self) -> &BodyModel {
        &self.model
    }

    /// The 24-DOF state at time `t`, standing on the floor at height `floor` (reach targets
    /// were placed for the floor the motion was made for, [`Motion::from_spec_on_floor`]).
    pub fn state_at(&self, t: f64, floor: f64) -> Result<BodyState> {
        let mut state = self.unplaced_state(t)?;
        // Stand on the floor: the lower ankle at ankle height (0.039 H).
        stand(&self.model, &mut state, floor, self.height)?;
        Ok(state)
    }

    /// The state at `t` before it is stood on the floor (torso at z = 0).
    fn unplaced_state(&self, t: f64) -> Result<BodyState> {
        let keys = &self.keys;
        let n = keys.len();
        let period = keys[n - 1].t;
        let t = if self.looped && period > 0.0 {
            t.rem_euclid(period)
        } else {
            t
        };
        let i = keys.partition_point(|k| k.t <= t).saturating_sub(1);
        let (a, b) = (&keys[i], &keys[(i + 1).min(n - 1)]);
        let span = b.t - a.t;
        let s = if span > 1e-9 {
            smoothstep((t - a.t) / span)
        } else {
            0.0
        };
        let lerp = |x: f64, y: f64| x + (y - x) * s;
        let mut state = BodyState {
            torso_position: Vector3::new(lerp(a.x, b.x), lerp(a.y, b.y), 0.0),
            torso_rotation: Vector3::new(
                0.0,
                lerp(a.lean, b.lean),
                a.heading + wrap_angle(b.heading - a.heading) * s,
            ),
            ..BodyState::default()
        };
        state.joint_angles = if s <= 0.0 {
            a.joints
        } else if s >= 1.0 {
            b.joints
        } else {
            blend_joints(a, b, s)
        };
        // The lean bends at the hips: the thighs counter-rotate so they keep their angle to
        // the vertical (keyframe leg angles are relative to upright).
        let lean = state.torso_rotation.y;
        for part in [Keypart::LeftUpperLeg, Keypart::RightUpperLeg] {
            state.joint_angles[part.index() - 1][1] -= lean;
        }
        // Gait: legs and arms swing with the distance walked.
        let seg = (b.walked - a.walked).max(0.0);
        if seg > 0.05 && span > 1e-9 {
            let speed = seg / span;
            let walked = a.walked + seg * s;
            let stride = 0.8 * self.height / 1.75;
            let phase = std::f64::consts::TAU * walked / stride;
            let amp = 0.4 * (speed / 0.8).min(1.0) * (4.0 * s * (1.0 - s)).min(1.0).sqrt();
            let swing = amp * phase.sin();
            let add = |st: &mut BodyState, part: Keypart, dy: f64| {
                st.joint_angles[part.index() - 1][1] += dy;
            };
            add(&mut state, Keypart::LeftUpperLeg, -swing);
            add(&mut state, Keypart::RightUpperLeg, swing);
            add(
                &mut state,
                Keypart::LeftLowerLeg,
                amp * (phase.sin()).max(0.0),
            );
            add(
                &mut state,
                Keypart::RightLowerLeg,
                amp * (-phase.sin()).max(0.0),
            );
            // A reaching arm does not swing.
            for (upper, sign) in [(Keypart::LeftUpperArm, 1.0), (Keypart::RightUpperArm, -1.0)] {
                if a.reach != Some(upper) && b.reach != Some(upper) {
                    add(&mut state, upper, sign * 0.6 * swing);
                }
            }
        }
        // A reaching arm moves its wrist along the straight line between the keys' wrists
        // (human reaching: a straight hand path with a bell-shaped speed profile, Flash and
        // Hogan 1985), its elbow bent downwards as at the keys; blending its joints instead
        // swept the hand through an arc in front of the body. After the gait: the legs
        // decide how the torso stands.
        if s > 0.0 && s < 1.0 {
            for (side, upper) in ARMS.into_iter().enumerate() {
                if a.reach == Some(upper) || b.reach == Some(upper) {
                    let wrist = a.wrists[side] + (b.wrists[side] - a.wrists[side]) * s;
                    reach_arm(
                        &self.model,
                        &mut state,
                        upper,
                        &wrist,
                        self.floor,
                        self.height,
                    )?;
                }
            }
        }
        Ok(state)
    }
}

/// Moves `state` up or down so that its lower ankle is at ankle height (0.039 H) above
/// `floor`.
fn stand(model: &BodyModel, state: &mut BodyState, floor: f64, height: f64) -> Result<()> {
    state.torso_position.z = 0.0;
    let pose = model.forward_kinematics(state)?;
    let ankle = pose
        .keypoint(Keypoint::LeftAnkle)
        .z
        .min(pose.keypoint(Keypoint::RightAnkle).z);
    state.torso_position.z = floor + 0.039 * height - ankle;
    Ok(())
}

/// The forearm of the arm whose upper arm is `upper`.
fn arm_lower(upper: Keypart) -> Result<Keypart> {
    upper
        .children()
        .first()
        .copied()
        .ok_or_else(|| SimError::Field {
            field: "person.keyframes.reach".into(),
            reason: "the arm has no forearm".into(),
        })
}

/// Sets the joints of the arm whose upper arm is `upper` in `state` so that its wrist is at
/// `wrist` (two-link inverse kinematics with the elbow bent downwards; a target out of reach
/// gets the arm stretched towards it), with `state`'s torso standing on `floor`.
fn reach_arm(
    model: &BodyModel,
    state: &mut BodyState,
    upper: Keypart,
    wrist: &Point3<f64>,
    floor: f64,
    height: f64,
) -> Result<()> {
    let lower = arm_lower(upper)?;
    let mut stood = state.clone();
    stand(model, &mut stood, floor, height)?;
    let pose = model.forward_kinematics(&stood)?;
    let torso = pose.frames[Keypart::Torso.index()].rotation;
    let shoulder = pose.cylinder(upper).base;
    let (l1, l2) = (model.part(upper).length, model.part(lower).length);
    let to = wrist - shoulder;
    let d = to.norm().clamp((l1 - l2).abs() + 1e-3, l1 + l2 - 1e-3);
    let u = if to.norm() > 1e-9 {
        to / to.norm()
    } else {
        -Vector3::z()
    };
    let down = -Vector3::z();
    let mut bend = down - u * down.dot(&u);
    if bend.norm() < 1e-6 {
        bend = torso * Vector3::x();
        bend -= u * bend.dot(&u);
    }
    let bend = bend.normalize();
    let cos_a = ((l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d)).clamp(-1.0, 1.0);
    let elbow = shoulder + (u * cos_a + bend * (1.0 - cos_a * cos_a).sqrt()) * l1;
    let target = shoulder + u * d;
    let a_upper = hct_core::body::joint_angles_for_direction(upper, &torso, &(elbow - shoulder))?;
    let upper_rot = torso * hct_core::body::joint_rotation(a_upper[0], a_upper[1]);
    let a_lower = hct_core::body::joint_angles_for_direction(lower, &upper_rot, &(target - elbow))?;
    state.joint_angles[upper.index() - 1] = a_upper;
    state.joint_angles[lower.index() - 1] = a_lower;
    Ok(())
}

/// The solids of a human body around the skeleton `pose` of a person of `height` metres.
pub fn human_shapes(pose: &BodyPose, height: f64) -> Vec<Solid> {
    let h = height;
    let kp = |k: Keypoint| pose.keypoint(k);
    let torso = &pose.frames[Keypart::Torso.index()];
    let up = torso.rotation * Vector3::z();
    let fwd = torso.rotation * Vector3::x();
    let cone = |a: Point3<f64>, b: Point3<f64>, ra: f64, rb: f64| Solid::RoundCone {
        a,
        b,
        ra: ra * h,
        rb: rb * h,
    };
    let ell = |c: Point3<f64>, rot: UnitQuaternion<f64>, r: [f64; 3]| Solid::Ellipsoid {
        center: c,
        rotation: rot,
        radii: Vector3::new(r[0] * h, r[1] * h, r[2] * h),
    };
    let sh_mid = nalgebra::center(&kp(Keypoint::LeftShoulder), &kp(Keypoint::RightShoulder));
    let hip_mid = nalgebra::center(&kp(Keypoint::LeftHip), &kp(Keypoint::RightHip));
    let chest = sh_mid + (hip_mid - sh_mid) * 0.4 - up * (0.01 * h);
    let mut s = vec![
        // Chest: wider than deep.
        ell(chest, torso.rotation, [0.066, 0.098, 0.135]),
        // Abdomen and pelvis.
        ell(
            hip_mid + up * (0.045 * h),
            torso.rotation,
            [0.062, 0.097, 0.085],
        ),
    ];
    // Shoulder caps and neck.
    let neck_base = sh_mid - up * (0.01 * h);
    for k in [Keypoint::LeftShoulder, Keypoint::RightShoulder] {
        s.push(cone(neck_base, kp(k), 0.034, 0.032));
    }
    let hc = pose.cylinder(Keypart::Head);
    s.push(cone(neck_base, hc.base, 0.032, 0.03));
    // Head: an egg centred on the head cylinder, a little deeper than wide, wide enough
    // to hold the ears (the face keypoints lie on the model cylinder's surface, r = 0.054 H).
    let head = &pose.frames[Keypart::Head.index()];
    s.push(ell(hc.center(), head.rotation, [0.058, 0.056, 0.068]));
    // Limbs: tapering from the proximal joint.
    let limbs = [
        (Keypoint::LeftShoulder, Keypoint::LeftElbow, 0.029, 0.021),
        (Keypoint::RightShoulder, Keypoint::RightElbow, 0.029, 0.021),
        (Keypoint::LeftElbow, Keypoint::LeftWrist, 0.022, 0.016),
        (Keypoint::RightElbow, Keypoint::RightWrist, 0.022, 0.016),
        (Keypoint::LeftHip, Keypoint::LeftKnee, 0.050, 0.031),
        (Keypoint::RightHip, Keypoint::RightKnee, 0.050, 0.031),
        (Keypoint::LeftKnee, Keypoint::LeftAnkle, 0.031, 0.019),
        (Keypoint::RightKnee, Keypoint::RightAnkle, 0.031, 0.019),
    ];
    for (a, b, ra, rb) in limbs {
        s.push(cone(kp(a), kp(b), ra, rb));
    }
    // Hands continue the forearm; feet point forward from the ankles.
    for (part, wrist) in [
        (Keypart::LeftLowerArm, Keypoint::LeftWrist),
        (Keypart::RightLowerArm, Keypoint::RightWrist),
    ] {
        let f = &pose.frames[part.index()];
        let axis = pose.cylinder(part).axis.into_inner();
        s.push(ell(
            kp(wrist) + axis * (0.052 * h),
            f.rotation,
            [0.013, 0.028, 0.054],
        ));
    }
    let heading = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), fwd.y.atan2(fwd.x));
    let flat_fwd = heading * Vector3::x();
    for ankle in [Keypoint::LeftAnkle, Keypoint::RightAnkle] {
        let c = kp(ankle) + flat_fwd * (0.045 * h) - Vector3::z() * (0.018 * h);
        s.push(ell(c, heading, [0.076, 0.026, 0.02]));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    #[test]
    fn person_stands_on_the_floor_and_joints_are_inside_the_body() {
        let scene = &Scene::paper_scenes().unwrap()[0];
        let motion = Motion::from_spec(&scene.person, &mut SplitMix64::new(3)).unwrap();
        for i in 0..50 {
            let st = motion.state_at(i as f64 * 0.37, 0.0).unwrap();
            let pose = motion.model().forward_kinematics(&st).unwrap();
            let shapes = human_shapes(&pose, motion.height());
            let lowest = shapes
                .iter()
                .map(|s| match *s {
                    Solid::RoundCone { a, b, ra, rb } => (a.z - ra).min(b.z - rb),
                    Solid::Ellipsoid {
                        center,
                        rotation,
                        radii,
                    } => {
                        let m = rotation.to_rotation_matrix();
                        let e = (0..3)
                            .map(|j| (m[(2, j)] * radii[j]).powi(2))
                            .sum::<f64>()
                            .sqrt();
                        center.z - e
                    }
                    Solid::Cuboid { .. } => f64::INFINITY,
                })
                .fold(f64::INFINITY, f64::min);
            assert!(lowest > -0.03 && lowest < 0.03, "{lowest}");
            for k in Keypoint::ALL.iter() {
                let p = pose.keypoint(*k);
                let inside = shapes
                    .iter()
                    .map(|s| s.signed_distance(&p))
                    .fold(f64::INFINITY, f64::min);
                assert!(inside < 0.0, "{k:?} outside the body by {inside}");
            }
        }
    }

    #[test]
    fn same_seed_same_motion_and_variation_changes_it() {
        let scene = &Scene::paper_scenes().unwrap()[1];
        let a = Motion::from_spec(&scene.person, &mut SplitMix64::new(5)).unwrap();
        let b = Motion::from_spec(&scene.person, &mut SplitMix64::new(5)).unwrap();
        let c = Motion::from_spec(&scene.person, &mut SplitMix64::new(6)).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert!((1.55..=1.95).contains(&a.height()));
    }

    /// The angle between two directions, radians.
    fn angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
        a.normalize().dot(&b.normalize()).clamp(-1.0, 1.0).acos()
    }

    #[test]
    fn a_blend_turns_each_limb_the_short_way_between_its_keys() {
        // Keys whose arms point near the two-angle joint's singular direction (forward,
        // level with the shoulder) on either side of it, and random others.
        let mut rng = SplitMix64::new(11);
        for case in 0..200 {
            let key = |rng: &mut SplitMix64| {
                let mut joints = [[0.0; 2]; Keypart::COUNT - 1];
                for j in joints.iter_mut() {
                    *j = if case % 2 == 0 {
                        [
                            rng.range(-3.1, 3.1),
                            -std::f64::consts::FRAC_PI_2 + rng.range(-0.1, 0.1),
                        ]
                    } else {
                        [rng.range(-3.1, 3.1), rng.range(-1.5, 1.5)]
                    };
                }
                Key {
                    t: 0.0,
                    x: 0.0,
                    y: 0.0,
                    heading: 0.0,
                    lean: 0.0,
                    joints,
                    walked: 0.0,
                    reach: None,
                    wrists: [Point3::origin(); 2],
                }
            };
            let (a, b) = (key(&mut rng), key(&mut rng));
            let (da, db) = (a.directions(), b.directions());
            let mut swept = [0.0; Keypart::COUNT];
            let mut last = da;
            for k in 1..=100 {
                let s = k as f64 / 100.0;
                let joints = if k == 100 {
                    b.joints
                } else {
                    blend_joints(&a, &b, s)
                };
                let now = Key {
                    joints,
                    ..a.clone()
                }
                .directions();
                for p in 1..Keypart::COUNT {
                    swept[p] += angle(&last[p], &now[p]);
                }
                last = now;
            }
            for p in 1..Keypart::COUNT {
                let direct = angle(&da[p], &db[p]);
                assert!(
                    swept[p] <= direct + 1e-6,
                    "case {case} part {p}: swept {swept:?} for {direct}",
                    swept = swept[p]
                );
            }
        }
    }

    #[test]
    fn a_held_reach_holds_the_hand_still() {
        // Each avoidance phase holds the wrist at one target (two keys a few millimetres and
        // degrees of seeded variation apart): the hand must not sweep between them.
        let base = Scene::avoidance_scene().unwrap();
        let a = base.avoidance.clone().unwrap();
        let (t1, t2) = (a.approach[1], a.approach[1] + a.hold);
        for phase in 0..a.phases.len() {
            let scene = base.phase_scene(phase).unwrap();
            for seed in 0..12 {
                let m = Motion::from_spec(&scene.person, &mut SplitMix64::new(seed)).unwrap();
                let hand = |t: f64| {
                    let pose = m
                        .model()
                        .forward_kinematics(&m.state_at(t, 0.0).unwrap())
                        .unwrap();
                    pose.extremities
                        .iter()
                        .map(|c| c.base + c.axis.into_inner() * c.length)
                        .collect::<Vec<_>>()
                };
                // Inside the hold, clear of the keys' timing variation (8 %).
                let (from, to) = (t1 + 0.15, t2 - 0.25);
                let mut last = hand(from);
                let mut t = from;
                while t < to {
                    t += 0.02;
                    let now = hand(t);
                    for (p, q) in last.iter().zip(&now) {
                        let v = (q - p).norm() / 0.02;
                        assert!(
                            v < 0.5,
                            "phase {phase} seed {seed} t {t:.2}: hand at {v:.2} m/s"
                        );
                    }
                    last = now;
                }
            }
        }
    }

    #[test]
    fn a_reaching_wrist_moves_along_the_straight_line_between_its_keys() {
        let base = Scene::avoidance_scene().unwrap();
        for phase in 0..base.avoidance.as_ref().unwrap().phases.len() {
            let scene = base.phase_scene(phase).unwrap();
            for seed in 0..6 {
                let m = Motion::from_spec(&scene.person, &mut SplitMix64::new(seed)).unwrap();
                let mut segments = 0;
                for w in m.keys.windows(2) {
                    let (a, b) = (&w[0], &w[1]);
                    let Some(upper) = a.reach.or(b.reach) else {
                        continue;
                    };
                    let side = ARMS.iter().position(|p| *p == upper).unwrap();
                    let wrist = [Keypoint::LeftWrist, Keypoint::RightWrist][side];
                    segments += 1;
                    for k in 0..=10 {
                        let f = k as f64 / 10.0;
                        let t = a.t + f * (b.t - a.t);
                        let pose = m
                            .model()
                            .forward_kinematics(&m.state_at(t, 0.0).unwrap())
                            .unwrap();
                        let want =
                            a.wrists[side] + (b.wrists[side] - a.wrists[side]) * smoothstep(f);
                        let off = (pose.keypoint(wrist) - want).norm();
                        assert!(
                            off < 1e-3,
                            "phase {phase} seed {seed} t {t:.2}: wrist {off:.4} m off its line"
                        );
                    }
                }
                // In, over, the hold, over, out.
                assert!(segments >= 5, "phase {phase}: {segments} reaching segments");
            }
        }
    }

    /// No jump anywhere: across every key and at random times, in every shipped scene and
    /// avoidance phase, the keypoints move less than 3 mm and no keypart frame turns more
    /// than 0.05 rad in 0.1 ms (an elbow rolled at a stance key but solved by the reach's
    /// inverse kinematics just after it jumped about 1 cm; a limb frame near the joint's
    /// singular direction could flip half a turn about its axis).
    #[test]
    fn the_motion_is_continuous() {
        let mut scenes = Scene::paper_scenes().unwrap();
        let base = Scene::avoidance_scene().unwrap();
        for p in 0..base.avoidance.as_ref().unwrap().phases.len() {
            scenes.push(base.phase_scene(p).unwrap());
        }
        for scene in &scenes {
            for seed in 0..3 {
                let m = Motion::from_spec(&scene.person, &mut SplitMix64::new(seed)).unwrap();
                let pose = |t: f64| {
                    m.model()
                        .forward_kinematics(&m.state_at(t, 0.0).unwrap())
                        .unwrap()
                };
                let mut times: Vec<f64> = m.keys.iter().map(|k| k.t - 5e-5).collect();
                let mut rng = SplitMix64::new(seed + 100);
                times.extend((0..200).map(|_| rng.range(0.0, scene.duration)));
                for t in times.into_iter().filter(|t| *t >= 0.0) {
                    let (a, b) = (pose(t), pose(t + 1e-4));
                    for k in Keypoint::ALL {
                        let d = (a.keypoint(k) - b.keypoint(k)).norm();
                        assert!(
                            d < 3e-3,
                            "{} seed {seed} t {t:.4}: {k:?} moved {d:.4} m",
                            scene.name
                        );
                    }
                    for (j, (fa, fb)) in a.frames.iter().zip(&b.frames).enumerate() {
                        let turn = fa.rotation.angle_to(&fb.rotation);
                        assert!(
                            turn < 0.05,
                            "{} seed {seed} t {t:.4}: frame {j} turned {turn:.3} rad",
                            scene.name
                        );
                    }
                }
            }
        }
    }
}
