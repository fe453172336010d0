//! The hierarchically connected tree (paper section 4.1, Algorithm 1 lines 22–28):
//! supplementation of missing nodes, then estimation in tree order with the joints as rigid
//! constraints.
//!
//! * [`supplement`]: a keypart present in some camera is *observed*; every ancestor of an
//!   observed keypart that is not observed itself is *supplemented* (the root from its
//!   adjacent keypoints, an internal node from its parent's and child's joint keypoints), so
//!   the observed set plus the supplemented set is a tree rooted at the torso.
//! * [`estimate_tree`]: the torso (6 DOF) is initialised from shoulders and hips and refined
//!   by ICP; each child is initialised from its keypoints with its base pinned to the
//!   parent's joint and refined over its two joint angles (no roll) by Gauss–Newton on the
//!   point-to-surface distance within its joint limits. Each step is a bound-constrained
//!   least-squares problem in two variables, solved exactly (the convex QP's minimum is the
//!   unconstrained one, one on an edge, or a corner). The final state's forward kinematics
//!   updates every keypart and keypoint (constraint maintenance).

use nalgebra::{
    Isometry3, Matrix2, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3,
};
use serde::{Deserialize, Serialize};

use crate::body::{
    joint_angles_for_direction, joint_rotation, BodyModel, BodyPose, BodyState, CylinderPose,
    Keypart, Keypoint,
};
use crate::keyparts::icp::{
    closest_with_normal, register_cylinder, surface_distance_sq, IcpSettings, IcpStatus,
};
use crate::keyparts::labels::KeypartClouds;
use hct_geom::error::{HctError, Result};

/// A node's role in this frame's tree.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeStatus {
    /// Present in at least one camera.
    Observed,
    /// Not observed, but an ancestor of an observed node: estimated from keypoints so the
    /// tree stays connected.
    Supplemented,
    /// Neither.
    Absent,
}

/// Supplementation: observed nodes, plus every ancestor of one, form a tree rooted at the
/// torso. Nothing observed leaves every node absent.
pub fn supplement(observed: &[bool; Keypart::COUNT]) -> [NodeStatus; Keypart::COUNT] {
    let mut out = [NodeStatus::Absent; Keypart::COUNT];
    for part in Keypart::ALL {
        if observed[part.index()] {
            out[part.index()] = NodeStatus::Observed;
            let mut p = part.parent();
            while let Some(a) = p {
                if out[a.index()] == NodeStatus::Absent && !observed[a.index()] {
                    out[a.index()] = NodeStatus::Supplemented;
                }
                p = a.parent();
            }
        }
    }
    out
}

/// Joint-angle limits `[θx range, θy range]` for every non-root keypart (index − 1).
///
/// Defaults (radians), for the frames of [`crate::body`] (x forward, y left; a limb hangs
/// along −z; `θy < 0` swings it forward, `θx > 0` towards +y): shoulders θx −1.4..3.1 away
/// from the body (mirrored for the right), θy −3.1..1.0; elbows θx ±0.35, θy −2.6..0.05
/// (flexion forward only); hips θx −0.5..0.8 away from the body, θy −2.2..0.5; knees θx ±0.2,
/// θy −0.05..2.5 (flexion backward only); head ±0.7 tilt, ±0.9 turn.
///
/// Extension (issue 14): the tree's shoulder has two DOF, no rotation of the upper arm about
/// its own axis, so an elbow bending in its relaxed plane (θx ±0.35) cannot follow a person
/// who turns the upper arm to reach across the body or to the side: the forearm of a reach
/// over the arm lies at θx ≈ 1–2.2 (measured in the avoidance scene; an elbow clamped to
/// 0.35 there put the wrist 0.2–0.38 m from the truth with the fused wrist within 11 mm).
/// An elbow whose fused wrist keypoint lies more than `twist_evidence` from the relaxed
/// plane's reach takes `twisted_elbow` as its θx range for the frame
/// ([`BodyJointLimits::fit_direction`]); without that evidence the relaxed range stays,
/// because a cloud alone (a forearm seen against the torso) bends a free elbow sideways.
/// A shoulder's reach across the body (θx up to 1.4 with the arm raised forward) is
/// allowed always.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BodyJointLimits {
    /// `[[(lo, hi) of θx, (lo, hi) of θy]; 9]`, head first.
    pub limits: [[(f64, f64); 2]; Keypart::COUNT - 1],
    /// The θx range of an elbow whose wrist shows the upper arm turned (default ±2.6: with
    /// θy's −2.6..0.05 the forearm may point anywhere in the half-space in front of the
    /// upper arm's frame, flexed up to about 150°).
    pub twisted_elbow: (f64, f64),
    /// How far, radians, the direction to the fused wrist must lie from the nearest one
    /// the relaxed elbow reaches before the twisted range is taken (default 0.26, 15°: a
    /// fused wrist's noise over a forearm's length is about 5°).
    pub twist_evidence: f64,
}

impl Default for BodyJointLimits {
    fn default() -> Self {
        let head = [(-0.7, 0.7), (-0.9, 0.9)];
        let l_shoulder = [(-1.4, 3.1), (-3.1, 1.0)];
        let r_shoulder = [(-3.1, 1.4), (-3.1, 1.0)];
        let elbow = [(-0.35, 0.35), (-2.6, 0.05)];
        let l_hip = [(-0.5, 0.8), (-2.2, 0.5)];
        let r_hip = [(-0.8, 0.5), (-2.2, 0.5)];
        let knee = [(-0.2, 0.2), (-0.05, 2.5)];
        BodyJointLimits {
            limits: [
                head, l_shoulder, elbow, r_shoulder, elbow, l_hip, knee, r_hip, knee,
            ],
            twisted_elbow: (-2.6, 2.6),
            twist_evidence: 0.26,
        }
    }
}

impl BodyJointLimits {
    /// The limits of a non-root keypart (`None` for the torso).
    pub fn of(&self, part: Keypart) -> Option<[(f64, f64); 2]> {
        part.index().checked_sub(1).map(|i| self.limits[i])
    }

    fn clamp(&self, part: Keypart, a: [f64; 2]) -> [f64; 2] {
        self.of(part).map_or(a, |l| {
            [a[0].clamp(l[0].0, l[0].1), a[1].clamp(l[1].0, l[1].1)]
        })
    }

    /// Extension (issue 14): the joint angles within the limits that point `part` closest
    /// to `direction` (world) from a parent at `parent_rotation`.
    ///
    /// [`joint_angles_for_direction`] returns one pair `(θx, θy)` with `|θy| ≤ π/2`, but
    /// every direction has a second pair, `(θx ± π, ±π − θy)`: a forearm flexed 120°
    /// forward is `(π, −1.05)` one way and `(0, −2.09)` the other, and only the second lies
    /// in an elbow's range. Clamping the first would turn the limb by 60°. Each equivalent
    /// pair is clamped into the limits and the one whose direction is nearest `direction`
    /// wins (for a direction the limits do not reach this is not the nearest direction
    /// they do: that one may bend a knee far to stand for a sideways step the keypoints
    /// only suggest; clamping keeps what they imply where the limits allow it); among
    /// equally near pairs (a direction inside the limits both ways, or the pole
    /// `θy = ±π/2` where `θx` does nothing), the one nearest `hint` (the limb's current
    /// angles), so a limb does not jump between representations from frame to frame. The
    /// second pair also turns the keypart's frame half a turn about its axis, which moves
    /// its children's joints: a keypart with children keeps the first pair (or its `2π`
    /// shifts).
    pub fn angles_for_direction(
        &self,
        part: Keypart,
        parent_rotation: &nalgebra::UnitQuaternion<f64>,
        direction: &Vector3<f64>,
        hint: [f64; 2],
    ) -> Result<[f64; 2]> {
        use std::f64::consts::{PI, TAU};
        let [a, b] = joint_angles_for_direction(part, parent_rotation, direction)?;
        let want = parent_rotation.inverse_transform_vector(&direction.normalize());
        let candidates = [
            [a, b],
            [a + TAU, b],
            [a - TAU, b],
            [a + PI, PI - b],
            [a + PI, -PI - b],
            [a - PI, PI - b],
            [a - PI, -PI - b],
        ];
        // The second pair turns the keypart's frame half a turn about its axis: the same
        // cylinder, but its children's joints would move; only a leaf keypart may take it.
        let n = if part.children().is_empty() { 7 } else { 3 };
        let mut best = (self.clamp(part, [a, b]), f64::INFINITY, f64::INFINITY);
        for c in candidates.into_iter().take(n) {
            let c = self.clamp(part, c);
            let miss = 1.0 - axis_in_parent(part, c).dot(&want);
            let far = (c[0] - hint[0]).powi(2) + (c[1] - hint[1]).powi(2);
            if miss < best.1 - 1e-15 || (miss <= best.1 + 1e-15 && far < best.2) {
                best = (c, miss, far);
            }
        }
        Ok(best.0)
    }

    /// These limits with `part`'s θx range widened to `twisted_elbow` (unchanged for a
    /// keypart that is not a forearm).
    pub fn twisted(&self, part: Keypart) -> Self {
        let mut out = *self;
        if matches!(part, Keypart::LeftLowerArm | Keypart::RightLowerArm) {
            let r = &mut out.limits[part.index() - 1][0];
            *r = (r.0.min(self.twisted_elbow.0), r.1.max(self.twisted_elbow.1));
        }
        out
    }

    /// Extension (issue 14): [`angles_for_direction`](Self::angles_for_direction), and for
    /// a forearm whose `direction` (to its fused wrist) lies more than `twist_evidence`
    /// from every direction the relaxed elbow reaches but within it of one the
    /// [`twisted`](Self::twisted) limits reach, the angles within those instead; the flag
    /// says which. Errors as [`joint_angles_for_direction`] does.
    pub fn fit_direction(
        &self,
        part: Keypart,
        parent_rotation: &nalgebra::UnitQuaternion<f64>,
        direction: &Vector3<f64>,
        hint: [f64; 2],
    ) -> Result<([f64; 2], bool)> {
        let a = self.angles_for_direction(part, parent_rotation, direction, hint)?;
        if !matches!(part, Keypart::LeftLowerArm | Keypart::RightLowerArm) {
            return Ok((a, false));
        }
        let want = parent_rotation.inverse_transform_vector(&direction.normalize());
        let miss = |a: [f64; 2]| axis_in_parent(part, a).dot(&want).clamp(-1.0, 1.0).acos();
        let relaxed = miss(a);
        if relaxed <= self.twist_evidence {
            return Ok((a, false));
        }
        let wide = self.twisted(part);
        let w = wide.angles_for_direction(part, parent_rotation, direction, hint)?;
        // Only a turn the twisted range explains: a wrist neither reaches (a hyperextended
        // arm, a wrist lifted onto the wall behind it) is no evidence of a turned arm.
        if miss(w) <= self.twist_evidence {
            Ok((w, true))
        } else {
            Ok((a, false))
        }
    }

    /// Errors unless every range is finite with `lo <= hi`.
    pub fn validate(&self) -> Result<()> {
        let t = self.twisted_elbow;
        if !(t.0.is_finite() && t.1.is_finite() && t.0 <= t.1) {
            return Err(HctError::InvalidSetting {
                name: "limits.twisted_elbow",
                reason: format!("range {t:?} is not finite with lo <= hi"),
            });
        }
        if !(self.twist_evidence.is_finite() && self.twist_evidence >= 0.0) {
            return Err(HctError::InvalidSetting {
                name: "limits.twist_evidence",
                reason: format!("must be finite and >= 0, got {}", self.twist_evidence),
            });
        }
        for r in self.limits.iter().flatten() {
            if !(r.0.is_finite() && r.1.is_finite() && r.0 <= r.1) {
                return Err(HctError::InvalidSetting {
                    name: "limits",
                    reason: format!("joint range {r:?} is not finite with lo <= hi"),
                });
            }
        }
        Ok(())
    }
}

/// Settings of hierarchical estimation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TreeSettings {
    /// ICP of the torso, and iteration limit, tolerance and minimum points for the children.
    pub icp: IcpSettings,
    /// Joint limits.
    pub limits: BodyJointLimits,
    /// Refine the torso's roll from the upper limbs' clouds (extension; see
    /// `refine_torso_roll` in the source). Default on.
    pub refine_torso_roll: bool,
    /// Scale `c` of the Cauchy weights `1 / (1 + (r/c)²)` in the children's registration,
    /// metres (0.01). Large values give plain least squares.
    pub robust_scale: f64,
    /// Rounds of limb-chain re-segmentation (extension; see `resegment_chains` in the
    /// source); 0 turns it off. Default 2.
    pub chain_rounds: usize,
    /// Registration uses at most this many points per keypart, an even stride through its
    /// (voxel-ordered) cloud; 0 means all. Default 400: a keypart has 2 (torso 6) parameters,
    /// and the fit's accuracy stops improving long before the 1–3 thousand points a keypart
    /// has at 1 cm.
    pub max_points: usize,
    /// Extension (issue 14): an arm's cloud loses its points inside the registered torso's
    /// cylinder or its shoulder girdle, or within this many metres outside either, before
    /// it is registered ([`without_torso_points`]); `None` keeps them (the paper). Default
    /// 0.06: a cylinder cannot follow a torso wider than it is deep, whose surface lies up
    /// to a few centimetres either side of it (and the registered cylinder sits where the
    /// seen side puts it). Errors unless finite and `>= 0`.
    #[serde(default = "default_torso_band")]
    pub torso_band: Option<f64>,
    /// Extension (issue 14): a forearm's or shank's cloud loses its points inside its upper
    /// segment's cylinder, as registered this frame, or within this many metres outside it
    /// ([`without_parent_points`]); `None` keeps them. Default 0.02 (a limb's cylinder
    /// fits its limb). Errors unless finite and `>= 0`.
    #[serde(default = "default_limb_band")]
    pub limb_band: Option<f64>,
}

fn default_torso_band() -> Option<f64> {
    Some(0.06)
}

fn default_limb_band() -> Option<f64> {
    Some(0.02)
}

/// Extension (issue 14): `clouds` without the arms' points inside `pose`'s torso or its
/// shoulder girdle ([`BodyPose::connectors`](crate::body::BodyPose::connectors)), or within
/// `band` metres of either's surface. An arm's image mask covers whatever the camera sees
/// where the arm projects: a forearm reaching forward seen from behind, or lying across the
/// chest seen from the side, projects onto the torso, and its cloud is then torso surface,
/// to which the registration folds the arm; an upper arm hidden behind the torso projects
/// onto the top of the shoulder it hangs from, a ridge across the body to which the
/// registration turns the arm sideways. Points that close to the torso are taken as the
/// torso's: an arm against the torso loses its nearer side (its far side and its keypoints
/// still place it), an upper arm its first few centimetres inside the girdle's reach past
/// the joint. The other keyparts' clouds are kept as they are; only the torso and the
/// girdle of `pose` are read.
pub fn without_torso_points(
    clouds: &KeypartClouds,
    pose: &crate::body::BodyPose,
    band: f64,
) -> KeypartClouds {
    let mut out = clouds.clone();
    drop_torso_points(&mut out, pose, band);
    out
}

/// [`without_torso_points`] in place.
pub fn drop_torso_points(clouds: &mut KeypartClouds, pose: &crate::body::BodyPose, band: f64) {
    let torso = pose.cylinder(Keypart::Torso);
    let girdle = &pose.connectors[1];
    for part in [
        Keypart::LeftUpperArm,
        Keypart::LeftLowerArm,
        Keypart::RightUpperArm,
        Keypart::RightLowerArm,
    ] {
        clouds.clouds[part.index()]
            .retain(|p| torso.signed_distance(p) > band && girdle.signed_distance(p) > band);
    }
}

/// Extension (issue 14): [`without_torso_points`] against `pose` with `torso_band`, and
/// each forearm and shank without its points inside its upper segment's cylinder or within
/// `limb_band` of it — a lower limb's mask ends at the elbow's or knee's pixel, and a forearm
/// pointing away from the camera is foreshortened behind its own upper arm, a shank seen
/// from above behind its thigh, whose points it would otherwise take. `None` skips either.
pub fn without_parent_points(
    clouds: &KeypartClouds,
    pose: &crate::body::BodyPose,
    torso_band: Option<f64>,
    limb_band: Option<f64>,
) -> KeypartClouds {
    let mut out = clouds.clone();
    drop_parent_points(&mut out, pose, torso_band, limb_band);
    out
}

/// [`without_parent_points`] in place (no copy of the clouds a frame loop would drop).
pub fn drop_parent_points(
    clouds: &mut KeypartClouds,
    pose: &crate::body::BodyPose,
    torso_band: Option<f64>,
    limb_band: Option<f64>,
) {
    if let Some(band) = torso_band {
        drop_torso_points(clouds, pose, band);
    }
    if let Some(band) = limb_band {
        for (lower, upper) in LOWER_LIMBS {
            let c = pose.cylinder(upper);
            clouds.clouds[lower.index()].retain(|p| c.signed_distance(p) > band);
        }
    }
}

/// Each lower limb with its upper segment.
const LOWER_LIMBS: [(Keypart, Keypart); 4] = [
    (Keypart::LeftLowerArm, Keypart::LeftUpperArm),
    (Keypart::RightLowerArm, Keypart::RightUpperArm),
    (Keypart::LeftLowerLeg, Keypart::LeftUpperLeg),
    (Keypart::RightLowerLeg, Keypart::RightUpperLeg),
];

impl Default for TreeSettings {
    fn default() -> Self {
        TreeSettings {
            icp: IcpSettings::default(),
            limits: BodyJointLimits::default(),
            refine_torso_roll: true,
            robust_scale: 0.01,
            chain_rounds: 2,
            max_points: 400,
            torso_band: default_torso_band(),
            limb_band: default_limb_band(),
        }
    }
}

/// How one keypart's estimate ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PartStatus {
    /// Registration converged.
    Converged,
    /// Registration hit its iteration limit.
    IterationLimit,
    /// Observed, but its cloud had too few points: placed from keypoints only.
    TooFewPoints,
    /// Registration could not fix the pose: placed from keypoints only.
    Degenerate,
    /// Supplemented: placed from keypoints only.
    Supplemented,
    /// Not estimated this frame (previous or rest angles kept).
    Absent,
}

impl PartStatus {
    /// Whether the keypart was registered to its cloud ([`PartStatus::Converged`] or
    /// [`PartStatus::IterationLimit`]), not placed from keypoints or kept.
    pub fn registered(self) -> bool {
        matches!(self, PartStatus::Converged | PartStatus::IterationLimit)
    }
}

/// One keypart's outcome.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PartOutcome {
    /// Status.
    pub status: PartStatus,
    /// RMS point-to-surface residual after registration (NaN if none ran), metres.
    pub rms: f64,
    /// Points registered.
    pub points: usize,
    /// Iterations run.
    pub iterations: usize,
}

impl PartOutcome {
    pub(crate) fn without_registration(status: PartStatus, points: usize) -> Self {
        PartOutcome {
            status,
            rms: f64::NAN,
            points,
            iterations: 0,
        }
    }
}

/// The tree's estimate for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TreeEstimate {
    /// The 24-DOF state.
    pub state: BodyState,
    /// Its forward kinematics: keypart cylinders and keypoints (the updated keypoints).
    pub pose: BodyPose,
    /// Each node's role.
    pub nodes: [NodeStatus; Keypart::COUNT],
    /// Each keypart's outcome.
    pub parts: [PartOutcome; Keypart::COUNT],
    /// Extension (issue 14): per keypart, how far its true surface may lie outside its
    /// cylinder, metres: the cylinder grown by this (in radius and at both ends) is where the
    /// person is. The hierarchical pass leaves it 0;
    /// [`sense_body_with`](crate::tree::sense::sense_body_with) fills it
    /// ([`uncertainty`](crate::tree::uncertainty)). A hand or foot takes its lower limb's.
    pub padding: [f64; Keypart::COUNT],
    /// Extension (issue 14): the joint limits this frame was fitted within (the settings'
    /// limits, with a forearm's twisted range where its wrist showed it:
    /// [`BodyJointLimits::fit_direction`]); the joint refinement keeps to them.
    pub limits: BodyJointLimits,
}

/// The unit axis of `part` in its parent's frame at joint angles `angles`: the rest
/// direction (+z for the head, −z for a limb) turned by [`joint_rotation`], the inverse of
/// [`joint_angles_for_direction`].
fn axis_in_parent(part: Keypart, angles: [f64; 2]) -> Vector3<f64> {
    let rest = if part == Keypart::Head {
        Vector3::z()
    } else {
        -Vector3::z()
    };
    joint_rotation(angles[0], angles[1]) * rest
}

fn mid(a: Option<Point3<f64>>, b: Option<Point3<f64>>) -> Option<Point3<f64>> {
    match (a, b) {
        (Some(a), Some(b)) => Some(nalgebra::center(&a, &b)),
        (a, b) => a.or(b),
    }
}

/// Extension (issue 14): the head's joint angles that put the model's face keypoints
/// ([`BodyModel::face_keypoints`]) nearest the fused ones, in the least-squares sense,
/// within the head's limits; `None` when no face keypoint is fused.
///
/// Pointing the head's axis at the ears' midpoint, or at the nose when the ears are
/// missing (the paper's direction), tilts a head seen only by its nose forward (about 11°
/// for the default model): the nose lies in front of the axis, not on it; and a
/// registration started there on the partial cloud of a head at the image's top edge slid
/// on to 45–50°, onto the shoulders (measured in the avoidance scene). Two angles, a few
/// keypoints: a coordinate search from the better of `hint` and the axis direction's
/// angles, steps halving from 0.25 rad to 1e-4.
fn head_angles(
    model: &BodyModel,
    limits: &BodyJointLimits,
    parent: &Isometry3<f64>,
    joint: &Point3<f64>,
    keypoints: &[Option<Point3<f64>>; Keypoint::COUNT],
    hint: [f64; 2],
) -> Result<Option<[f64; 2]>> {
    let face: Vec<(Vector3<f64>, Point3<f64>)> = model
        .face_keypoints()
        .into_iter()
        .filter_map(|(k, local)| keypoints[k.index()].map(|p| (local, p)))
        .collect();
    if face.is_empty() {
        return Ok(None);
    }
    let cost = |a: [f64; 2]| {
        let frame = child_frame(model, Keypart::Head, parent, a);
        face.iter()
            .map(|(local, p)| (frame * Point3::from(*local) - p).norm_squared())
            .sum::<f64>()
    };
    let mut starts = vec![limits.clamp(Keypart::Head, hint)];
    if let Some(d) = child_direction(Keypart::Head, keypoints, joint) {
        let a = limits.angles_for_direction(Keypart::Head, &parent.rotation, &d, hint)?;
        starts.push(limits.clamp(Keypart::Head, a));
    }
    let mut best = starts[0];
    let mut best_cost = cost(best);
    for s in starts.into_iter().skip(1) {
        let c = cost(s);
        if c < best_cost {
            (best, best_cost) = (s, c);
        }
    }
    let mut step = 0.25;
    while step > 1e-4 {
        let mut moved = false;
        for axis in 0..2 {
            for sign in [1.0, -1.0] {
                let mut a = best;
                a[axis] += sign * step;
                let a = limits.clamp(Keypart::Head, a);
                let c = cost(a);
                if c < best_cost - 1e-15 {
                    (best, best_cost, moved) = (a, c, true);
                }
            }
        }
        if !moved {
            step *= 0.5;
        }
    }
    Ok(Some(best))
}

/// The torso frame (origin at the cylinder's centre, z up the spine, y to the left) from
/// shoulders and hips; `None` without at least one shoulder and one hip.
fn torso_from_keypoints(
    kp: &[Option<Point3<f64>>; Keypoint::COUNT],
    previous: &BodyState,
) -> Option<Isometry3<f64>> {
    use Keypoint::*;
    let g = |k: Keypoint| kp[k.index()];
    let top = mid(g(LeftShoulder), g(RightShoulder))?;
    let bottom = mid(g(LeftHip), g(RightHip))?;
    let up = top - bottom;
    if up.norm() < 1e-6 {
        return None;
    }
    let z = up.normalize();
    let prev_rot = crate::body::torso_rotation(previous.torso_rotation);
    let mut left = Vector3::zeros();
    for (l, r) in [(LeftShoulder, RightShoulder), (LeftHip, RightHip)] {
        if let (Some(l), Some(r)) = (g(l), g(r)) {
            left += l - r;
        }
    }
    let mut y = left - z * left.dot(&z);
    if y.norm() < 1e-6 {
        // No left-right pair: keep the previous heading.
        let py = prev_rot * Vector3::y();
        y = py - z * py.dot(&z);
        if y.norm() < 1e-6 {
            y = z.cross(&Vector3::x());
        }
    }
    let y = y.normalize();
    let x = y.cross(&z);
    let rot = Rotation3::from_basis_unchecked(&[x, y, z]);
    let centre = bottom + up * 0.5;
    Some(Isometry3::from_parts(
        Translation3::from(centre.coords),
        UnitQuaternion::from_rotation_matrix(&rot),
    ))
}

/// Extension (issue 15): the torso frame when only one end of it was fused — the shoulders
/// without a hip (hips behind a table or an arm) or the hips without a shoulder: the
/// previous frame's orientation, placed so that the seen end is where the model puts it
/// (the torso hangs from the shoulders it was last seen hanging from). `None` when neither
/// end or both were fused ([`torso_from_keypoints`] decides those).
fn torso_from_one_end(
    model: &BodyModel,
    kp: &[Option<Point3<f64>>; Keypoint::COUNT],
    previous: &BodyState,
) -> Result<Option<Isometry3<f64>>> {
    use Keypoint::*;
    let g = |k: Keypoint| kp[k.index()];
    let top = mid(g(LeftShoulder), g(RightShoulder));
    let bottom = mid(g(LeftHip), g(RightHip));
    let (seen, pair) = match (top, bottom) {
        (Some(t), None) => (t, [LeftShoulder, RightShoulder]),
        (None, Some(b)) => (b, [LeftHip, RightHip]),
        _ => return Ok(None),
    };
    let pose = model.forward_kinematics(previous)?;
    let kp_prev = |k: Keypoint| pose.keypoint(k);
    // Where the previous pose had the seen end: both keypoints of the pair if both were
    // fused now, else the one that was.
    let end_prev = match (g(pair[0]), g(pair[1])) {
        (Some(_), Some(_)) => nalgebra::center(&kp_prev(pair[0]), &kp_prev(pair[1])),
        (Some(_), None) => kp_prev(pair[0]),
        _ => kp_prev(pair[1]),
    };
    let rotation = crate::body::torso_rotation(previous.torso_rotation);
    let centre_prev = Point3::from(previous.torso_position);
    let centre = seen - (end_prev - centre_prev);
    Ok(Some(Isometry3::from_parts(
        Translation3::from(centre.coords),
        rotation,
    )))
}

/// Where the keypoints say a child's axis points (world), if they say.
fn child_direction(
    part: Keypart,
    kp: &[Option<Point3<f64>>; Keypoint::COUNT],
    joint: &Point3<f64>,
) -> Option<Vector3<f64>> {
    let target = if part == Keypart::Head {
        mid(
            kp[Keypoint::LeftEar.index()],
            kp[Keypoint::RightEar.index()],
        )
        .or(kp[Keypoint::Nose.index()])?
    } else {
        kp[part.end_keypoint()?.index()]?
    };
    let d = target - joint;
    (d.norm() > 1e-6).then_some(d)
}

/// The state this frame's fused keypoints imply before any cloud is registered: the torso
/// from shoulders and hips (the previous torso without them), each child's angles from its
/// keypoints, and for a child its keypoints do not place, the previous frame's angles for
/// the head and the upper limbs and a straight joint for a lower limb (a forearm or shank
/// whose wrist or ankle is out of view continues its upper segment).
///
/// Extension (issue 14): the masks of keypoints that are neither fused nor detected come
/// from this state ([`sense_body_with`](crate::tree::sense::sense_body_with) with
/// `prior_below_confidence`), anchored to this frame's torso. Holding a lower limb's last
/// angles instead lets a wrong fit feed itself: its mask covers the upper segment, whose
/// points it then fits folded alongside it (measured: shanks at the 2.5 rad knee limit in
/// every paper scene, 120° median axis error).
pub fn predict_state(
    model: &BodyModel,
    keypoints: &[Option<Point3<f64>>; Keypoint::COUNT],
    previous: &BodyState,
    limits: &BodyJointLimits,
) -> Result<BodyState> {
    let mut state = previous.clone();
    let torso = match torso_from_keypoints(keypoints, previous) {
        Some(t) => Some(t),
        None => torso_from_one_end(model, keypoints, previous)?,
    };
    if let Some(torso) = torso {
        state.torso_position = torso.translation.vector;
        let (rx, ry, rz) = torso.rotation.euler_angles();
        state.torso_rotation = Vector3::new(rx, ry, rz);
    }
    let mut frames = model.forward_kinematics(&state)?.frames;
    for part in Keypart::ALL.into_iter().skip(1) {
        let parent = frames[part.parent().map_or(0, Keypart::index)];
        let offset = model.joint_offset(part).unwrap_or_else(Vector3::zeros);
        let joint = parent * Point3::from(offset);
        let hint = state.angles(part).unwrap_or([0.0; 2]);
        let head = if part == Keypart::Head {
            head_angles(model, limits, &parent, &joint, keypoints, hint)?
        } else {
            None
        };
        let (angles, twisted) = match (head, child_direction(part, keypoints, &joint)) {
            (Some(a), _) => (a, false),
            (None, Some(d)) => limits.fit_direction(part, &parent.rotation, &d, hint)?,
            (None, None) if part.depth() == 2 => ([0.0; 2], false),
            (None, None) if is_upper_leg(part) => (standing_thigh(part, &parent.rotation)?, false),
            (None, None) => (hint, false),
        };
        let angles = if twisted {
            limits.twisted(part).clamp(part, angles)
        } else {
            limits.clamp(part, angles)
        };
        state.set_angles(part, angles)?;
        frames[part.index()] = child_frame(model, part, &parent, angles);
    }
    Ok(state)
}

fn is_upper_leg(part: Keypart) -> bool {
    matches!(part, Keypart::LeftUpperLeg | Keypart::RightUpperLeg)
}

/// The angles of a thigh nobody saw: straight down in the world, as a person stands (a
/// thigh fixed to a leaning torso would swing forward with it, into the table and the arm;
/// the simulated person, like a real one, counter-rotates it at the hip).
fn standing_thigh(part: Keypart, torso: &nalgebra::UnitQuaternion<f64>) -> Result<[f64; 2]> {
    joint_angles_for_direction(part, torso, &-Vector3::z())
}

/// The lower leg of an upper leg (`None` for any other keypart).
pub(crate) fn shank_of(thigh: Keypart) -> Option<Keypart> {
    match thigh {
        Keypart::LeftUpperLeg => Some(Keypart::LeftLowerLeg),
        Keypart::RightUpperLeg => Some(Keypart::RightLowerLeg),
        _ => None,
    }
}

/// Extension (issue 15): places the leg of `thigh` as a leg nobody saw is placed — the
/// thigh straight down in the world (within the estimate's limits), the shank straight on —
/// and marks both parts [`PartStatus::Absent`] (their registration discarded). Errors
/// unless `thigh` is an upper leg.
pub fn stand_leg(model: &BodyModel, estimate: &mut TreeEstimate, thigh: Keypart) -> Result<()> {
    let shank = shank_of(thigh).ok_or_else(|| HctError::InvalidSetting {
        name: "thigh",
        reason: format!("{thigh:?} is not an upper leg"),
    })?;
    let torso = model.forward_kinematics(&estimate.state)?.frames[0].rotation;
    let a = estimate.limits.clamp(thigh, standing_thigh(thigh, &torso)?);
    estimate.state.set_angles(thigh, a)?;
    estimate.state.set_angles(shank, [0.0; 2])?;
    for part in [thigh, shank] {
        estimate.parts[part.index()] = PartOutcome::without_registration(PartStatus::Absent, 0);
    }
    estimate.pose = model.forward_kinematics(&estimate.state)?;
    Ok(())
}

/// A child's frame for joint angles `a` given its parent's frame, computed as
/// [`BodyModel::forward_kinematics`] does (same operations, same values).
fn child_frame(
    model: &BodyModel,
    part: Keypart,
    parent: &Isometry3<f64>,
    a: [f64; 2],
) -> Isometry3<f64> {
    let offset = model.joint_offset(part).unwrap_or_else(Vector3::zeros);
    parent * Isometry3::from_parts(Translation3::from(offset), joint_rotation(a[0], a[1]))
}

/// A limb's cylinder in its frame (base at the joint, along the frame's −z), as forward
/// kinematics places it.
fn limb_cylinder(model: &BodyModel, part: Keypart, frame: &Isometry3<f64>) -> CylinderPose {
    let dims = model.part(part);
    CylinderPose {
        base: frame * Point3::origin(),
        axis: nalgebra::UnitVector3::new_unchecked(frame.rotation * -Vector3::z()),
        radius: dims.radius,
        length: dims.length,
    }
}

/// Model-to-world pose of a child's cylinder for joint angles `a`, given the parent frame.
fn child_cylinder_pose(
    model: &BodyModel,
    part: Keypart,
    parent: &Isometry3<f64>,
    a: [f64; 2],
) -> Isometry3<f64> {
    let frame = child_frame(model, part, parent, a);
    if part == Keypart::Head {
        frame * Isometry3::translation(0.0, 0.0, model.neck_length)
    } else {
        // A limb runs along the frame's −z: flip the model's +z with a half turn about x.
        frame
            * Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
            )
    }
}

/// The minimiser of `½ΔᵀAΔ + gᵀΔ` over the box `lo ≤ Δ ≤ hi` (A positive definite).
fn box_qp_2(
    a: &Matrix2<f64>,
    g: &Vector2<f64>,
    lo: &Vector2<f64>,
    hi: &Vector2<f64>,
) -> Vector2<f64> {
    let f = |d: &Vector2<f64>| 0.5 * d.dot(&(a * d)) + g.dot(d);
    let mut cands = Vec::with_capacity(9);
    if let Some(inv) = a.try_inverse() {
        cands.push(-(inv * g));
    }
    for i in 0..2 {
        let j = 1 - i;
        for b in [lo[i], hi[i]] {
            // Fix Δ_i = b, minimise over Δ_j: a_jj Δ_j + a_ij b + g_j = 0.
            let dj = if a[(j, j)] > 0.0 {
                (-(a[(i, j)] * b + g[j]) / a[(j, j)]).clamp(lo[j], hi[j])
            } else {
                0.0f64.clamp(lo[j], hi[j])
            };
            let mut d = Vector2::zeros();
            d[i] = b;
            d[j] = dj;
            cands.push(d);
        }
    }
    cands
        .into_iter()
        .filter(|d| (0..2).all(|k| d[k] >= lo[k] - 1e-15 && d[k] <= hi[k] + 1e-15))
        .min_by(|x, y| f(x).total_cmp(&f(y)))
        .unwrap_or_else(Vector2::zeros)
}

/// Gauss–Newton over a child's two joint angles, base pinned at the joint, within limits.
fn register_child(
    model: &BodyModel,
    part: Keypart,
    parent: &Isometry3<f64>,
    start: [f64; 2],
    cloud: &[Point3<f64>],
    settings: &TreeSettings,
) -> ([f64; 2], PartOutcome) {
    let dims = model.part(part);
    let limits = settings.limits.of(part).unwrap_or([(-1e9, 1e9); 2]);
    let mut a = settings.limits.clamp(part, start);
    let mut prev_rms = f64::INFINITY;
    let mut outcome = PartOutcome {
        status: PartStatus::IterationLimit,
        rms: f64::NAN,
        points: cloud.len(),
        iterations: 0,
    };
    let offset = model.joint_offset(part).unwrap_or_else(Vector3::zeros);
    let joint = parent * Point3::from(offset);
    let ax = parent.rotation * Vector3::x();
    let inv_scale = 1.0 / settings.robust_scale;
    for it in 0..settings.icp.max_iterations {
        outcome.iterations = it + 1;
        let pose = child_cylinder_pose(model, part, parent, a);
        let rot = pose.rotation.to_rotation_matrix().into_inner();
        let (rt, t) = (rot.transpose(), pose.translation.vector);
        // A change of θx turns the child about the parent's x axis through the joint; of θy,
        // about the child's intermediate y axis (after Rx): ∂p/∂θ = axis × (p − joint), so
        // ∂r/∂θ = −n·(axis × (p − joint)). In the cylinder's frame (p = R m + t, n = R n_m)
        // that is −axisₘ·((m + cₘ) × n_m) with axisₘ = Rᵀ axis and cₘ = Rᵀ(t − joint).
        let ay = parent.rotation
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), a[0])
            * Vector3::y();
        let (axm, aym, cm) = (rt * ax, rt * ay, rt * (t - joint.coords));
        let mut sq = 0.0;
        // JᵀWJ and JᵀWr, entry by entry.
        let (mut a00, mut a01, mut a11, mut b0, mut b1) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let (radius, length) = (dims.radius, dims.length);
        for y in cloud {
            let q = Point3::from(rt * (y.coords - t));
            let rho = (q.x * q.x + q.y * q.y).sqrt();
            let (r, lever_n) = if q.z >= 0.0
                && q.z <= length
                && rho > 1e-15
                && (rho >= radius || radius - rho <= q.z.min(length - q.z))
            {
                // The lateral surface is nearest (the common case): m = (R u, z), n = (u, 0)
                // with u = (x, y)/ρ, and r = ρ − R — what `closest_with_normal` gives.
                let inv_rho = 1.0 / rho;
                let (ux, uy) = (q.x * inv_rho, q.y * inv_rho);
                let r = rho - radius;
                sq += r * r;
                let h = q.z + cm.z;
                (r, Vector3::new(-h * uy, h * ux, cm.x * uy - cm.y * ux))
            } else {
                let (m, n) = closest_with_normal(&q, &dims);
                let dq = q - m;
                sq += dq.norm_squared();
                (n.dot(&dq), (m.coords + cm).cross(&n))
            };
            let (j0, j1) = (-axm.dot(&lever_n), -aym.dot(&lever_n));
            // Cauchy weights (IRLS): points far from the model — another keypart's pixels
            // inside this one's trapezoid — pull little.
            let w = 1.0 / (1.0 + (r * inv_scale) * (r * inv_scale));
            let (wj0, wj1) = (w * j0, w * j1);
            a00 += wj0 * j0;
            a01 += wj0 * j1;
            a11 += wj1 * j1;
            b0 += wj0 * r;
            b1 += wj1 * r;
        }
        let mut jtj = Matrix2::new(a00, a01, a01, a11);
        let jtr = Vector2::new(b0, b1);
        let rms = (sq / cloud.len() as f64).sqrt();
        outcome.rms = rms;
        if (prev_rms - rms).abs() <= settings.icp.tolerance {
            outcome.status = PartStatus::Converged;
            break;
        }
        prev_rms = rms;
        jtj += Matrix2::identity() * (1e-9 * jtj.trace()).max(1e-12);
        let lo = Vector2::new(limits[0].0 - a[0], limits[1].0 - a[1]);
        let hi = Vector2::new(limits[0].1 - a[0], limits[1].1 - a[1]);
        // Minimise ‖J Δ + r‖²: gradient term g = Jᵀr.
        let step = box_qp_2(&jtj, &jtr, &lo, &hi);
        a = settings
            .limits
            .clamp(part, [a[0] + step[0], a[1] + step[1]]);
    }
    (a, outcome)
}

/// Extension: the torso's roll about its own axis is invisible to its cylinder, and the
/// shoulder and hip keypoints that set it are lifted from depth at the torso's silhouette,
/// where the depth slice is least reliable. The upper limbs hang from joints that move with
/// that roll, so try rolls in ±0.4 rad (0.05 rad grid, then ±0.025 and ±0.0125 around the
/// best) and keep the one under which the upper limbs' clouds lie closest to cylinders
/// pinned at their joints and pointing at their fused end keypoints (at most 200 points per
/// limb).
fn refine_torso_roll(
    model: &BodyModel,
    torso: &Isometry3<f64>,
    keypoints: &[Option<Point3<f64>>; Keypoint::COUNT],
    clouds: &KeypartClouds,
    nodes: &[NodeStatus; Keypart::COUNT],
    settings: &TreeSettings,
) -> Isometry3<f64> {
    let limbs: Vec<(Keypart, Vec<Point3<f64>>, Point3<f64>)> = [
        Keypart::LeftUpperArm,
        Keypart::RightUpperArm,
        Keypart::LeftUpperLeg,
        Keypart::RightUpperLeg,
    ]
    .into_iter()
    .filter(|p| nodes[p.index()] == NodeStatus::Observed)
    .filter_map(|p| {
        let cloud = clouds.get(p);
        let end = keypoints[p.end_keypoint()?.index()]?;
        (cloud.len() >= settings.icp.min_points).then(|| {
            let step = cloud.len().div_ceil(200);
            (p, cloud.iter().step_by(step).copied().collect(), end)
        })
    })
    .collect();
    if limbs.len() < 2 {
        return *torso;
    }
    let rolled = |psi: f64| {
        *torso
            * Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), psi),
            )
    };
    // `None` once the running total (non-negative terms) shows it cannot beat `bound`.
    let cost = |psi: f64, bound: f64| -> Option<f64> {
        let cut = bound * (1.0 + 1e-9);
        let frame = rolled(psi);
        let mut total = 0.0;
        for (part, pts, end) in &limbs {
            let joint =
                frame * Point3::from(model.joint_offset(*part).unwrap_or_else(Vector3::zeros));
            let axis = end - joint;
            if axis.norm() < 1e-6 {
                continue;
            }
            let dims = model.part(*part);
            // Model frame: base at the joint, +z along the limb.
            let rot = UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap_or_else(|| {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            });
            // World → model frame: q = Rᵀ (y − joint).
            let rt = rot.to_rotation_matrix().into_inner().transpose();
            let n = pts.len() as f64;
            let mut sum = 0.0;
            for chunk in pts.chunks(32) {
                for y in chunk {
                    sum += surface_distance_sq(&Point3::from(rt * (y - joint)), &dims);
                }
                if total + sum / n > cut {
                    return None;
                }
            }
            total += sum / n;
        }
        Some(total)
    };
    let mut best = (0.0, cost(0.0, f64::INFINITY).unwrap_or(f64::INFINITY));
    let consider = |psi: f64, best: &mut (f64, f64)| {
        if let Some(c) = cost(psi, best.1) {
            if c < best.1 {
                *best = (psi, c);
            }
        }
    };
    for k in -8..=8 {
        consider(0.05 * f64::from(k), &mut best);
    }
    for h in [0.025, 0.0125] {
        let centre = best.0;
        for psi in [centre - h, centre + h] {
            consider(psi, &mut best);
        }
    }
    rolled(best.0)
}

/// Extension: a two-bone multi-start for a limb chain. With the shoulder (hip) fixed by the
/// torso and the wrist (ankle) keypoint `end`, the elbow (knee) lies on a circle; 16 points
/// on it, plus the current estimate, are scored by the pooled chain cloud's mean squared
/// distance to the nearer segment (at most 300 points), and the best configuration (within
/// joint limits) replaces the current one. A wrist beyond reach straightens the chain
/// towards it.
fn ik_multistart(
    model: &BodyModel,
    state: &mut BodyState,
    upper: Keypart,
    lower: Keypart,
    end: &Point3<f64>,
    pooled: &[Point3<f64>],
    settings: &TreeSettings,
) -> Result<()> {
    if pooled.is_empty() {
        return Ok(());
    }
    let step = pooled.len().div_ceil(300);
    let sample: Vec<_> = pooled.iter().step_by(step).copied().collect();
    let frames = model.forward_kinematics(state)?.frames;
    let parent = frames[upper.parent().map_or(0, Keypart::index)];
    // The chain's two cylinders for its angles, as forward kinematics places them.
    // The mean over the sample; `None` as soon as the running sum shows it cannot beat
    // `bound` (terms are non-negative, so the sum only grows; the margin keeps rounding
    // from cutting a candidate that would tie).
    let score = |au: [f64; 2], al: [f64; 2], bound: f64| -> Option<f64> {
        let fu = child_frame(model, upper, &parent, au);
        let (cu, cl) = (
            limb_cylinder(model, upper, &fu),
            limb_cylinder(model, lower, &child_frame(model, lower, &fu, al)),
        );
        let n = sample.len() as f64;
        let cut = bound * n * (1.0 + 1e-9);
        let mut sum = 0.0;
        for chunk in sample.chunks(32) {
            for p in chunk {
                sum += cu
                    .signed_distance(p)
                    .abs()
                    .min(cl.signed_distance(p).abs())
                    .powi(2);
            }
            if sum > cut {
                return None;
            }
        }
        Some(sum / n)
    };
    let shoulder = parent * Point3::from(model.joint_offset(upper).unwrap_or_else(Vector3::zeros));
    let (lu, ll) = (model.part(upper).length, model.part(lower).length);
    let sw = end - shoulder;
    let dist = sw.norm();
    if dist < 1e-6 {
        return Ok(());
    }
    let axis = sw / dist;
    let reach = dist.clamp((lu - ll).abs() + 1e-6, lu + ll - 1e-6);
    let a = (lu * lu - ll * ll + reach * reach) / (2.0 * reach);
    let h = (lu * lu - a * a).max(0.0).sqrt();
    let centre = shoulder + axis * a;
    let helper = if axis.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = axis.cross(&helper).normalize();
    let e2 = axis.cross(&e1);
    let current = (
        state.angles(upper).unwrap_or([0.0; 2]),
        state.angles(lower).unwrap_or([0.0; 2]),
    );
    let mut best = (
        current,
        score(current.0, current.1, f64::INFINITY).unwrap_or(f64::INFINITY),
    );
    for k in 0..16 {
        let phi = std::f64::consts::TAU * f64::from(k) / 16.0;
        let elbow = centre + (e1 * phi.cos() + e2 * phi.sin()) * h;
        let au = settings.limits.angles_for_direction(
            upper,
            &parent.rotation,
            &(elbow - shoulder),
            current.0,
        )?;
        let f = child_frame(model, upper, &parent, au);
        let wrist = shoulder + axis * reach;
        let al = settings.limits.angles_for_direction(
            lower,
            &f.rotation,
            &(wrist - elbow),
            current.1,
        )?;
        if let Some(c) = score(au, al, best.1) {
            if c < best.1 {
                best = ((au, al), c);
            }
        }
    }
    state.set_angles(upper, best.0 .0)?;
    state.set_angles(lower, best.0 .1)?;
    Ok(())
}

/// Extension: 3D re-segmentation of each limb chain. The image masks split a limb at its
/// projected elbow or knee, so a mis-lifted joint keypoint leaks forearm points into the
/// upper arm's cloud (and back). For each chain with both segments observed, pool the two
/// clouds, give every point to the nearer of the two current cylinders, and re-register the
/// upper segment, then the lower, from their current angles; `chain_rounds` times.
fn resegment_chains(
    model: &BodyModel,
    state: &mut BodyState,
    keypoints: &[Option<Point3<f64>>; Keypoint::COUNT],
    clouds: &KeypartClouds,
    nodes: &[NodeStatus; Keypart::COUNT],
    parts: &mut [PartOutcome; Keypart::COUNT],
    settings: &TreeSettings,
) -> Result<()> {
    use Keypart::*;
    for (upper, lower) in [
        (LeftUpperArm, LeftLowerArm),
        (RightUpperArm, RightLowerArm),
        (LeftUpperLeg, LeftLowerLeg),
        (RightUpperLeg, RightLowerLeg),
    ] {
        if nodes[upper.index()] != NodeStatus::Observed
            || nodes[lower.index()] != NodeStatus::Observed
        {
            continue;
        }
        let pooled: Vec<Point3<f64>> = clouds
            .get(upper)
            .iter()
            .chain(clouds.get(lower))
            .copied()
            .collect();
        if let Some(end) = lower.end_keypoint().and_then(|k| keypoints[k.index()]) {
            ik_multistart(model, state, upper, lower, &end, &pooled, settings)?;
        }
        // The chain's root frame (the torso's) does not move here; the upper segment's
        // frame follows its angles, as forward kinematics would place it.
        let root =
            model.forward_kinematics(state)?.frames[upper.parent().map_or(0, Keypart::index)];
        let (mut pu, mut pl) = (
            Vec::with_capacity(pooled.len()),
            Vec::with_capacity(pooled.len()),
        );
        for _ in 0..settings.chain_rounds {
            let fu = child_frame(model, upper, &root, state.angles(upper).unwrap_or([0.0; 2]));
            let fl = child_frame(model, lower, &fu, state.angles(lower).unwrap_or([0.0; 2]));
            let (cu, cl) = (
                limb_cylinder(model, upper, &fu),
                limb_cylinder(model, lower, &fl),
            );
            pu.clear();
            pl.clear();
            for p in &pooled {
                if cu.signed_distance(p).abs() <= cl.signed_distance(p).abs() {
                    pu.push(*p);
                } else {
                    pl.push(*p);
                }
            }
            for (part, pts) in [(upper, &pu), (lower, &pl)] {
                if pts.len() < settings.icp.min_points {
                    continue;
                }
                let parent = if part == upper {
                    root
                } else {
                    child_frame(model, upper, &root, state.angles(upper).unwrap_or([0.0; 2]))
                };
                let start = state.angles(part).unwrap_or([0.0; 2]);
                let (angles, outcome) = register_child(model, part, &parent, start, pts, settings);
                state.set_angles(part, angles)?;
                parts[part.index()] = outcome;
            }
        }
    }
    Ok(())
}

/// Hierarchical estimation of the whole tree for one frame.
///
/// `keypoints`: fused world keypoints (`None` for absent ones); `clouds`: preprocessed
/// keypart clouds; `observed`: keypart presence in any camera; `previous`: last frame's state
/// (the rest pose for the first), used for angles nothing this frame determines.
///
/// Returns `Ok(None)` when no keypart is observed or the torso cannot be placed (no
/// shoulder or no hip keypoint). Errors on invalid settings or model.
pub fn estimate_tree(
    model: &BodyModel,
    keypoints: &[Option<Point3<f64>>; Keypoint::COUNT],
    clouds: &KeypartClouds,
    observed: &[bool; Keypart::COUNT],
    previous: &BodyState,
    settings: &TreeSettings,
) -> Result<Option<TreeEstimate>> {
    model.validate()?;
    settings.icp.validate()?;
    settings.limits.validate()?;
    for (name, band) in [
        ("torso_band", settings.torso_band),
        ("limb_band", settings.limb_band),
    ] {
        if let Some(b) = band.filter(|b| !(b.is_finite() && *b >= 0.0)) {
            return Err(HctError::InvalidSetting {
                name,
                reason: format!("must be finite and >= 0, got {b}"),
            });
        }
    }
    previous.validate()?;
    let nodes = supplement(observed);
    if nodes[0] == NodeStatus::Absent {
        return Ok(None);
    }
    let given = clouds;
    let thinned = (settings.max_points > 0
        && given.clouds.iter().any(|c| c.len() > settings.max_points))
    .then(|| {
        let mut t = KeypartClouds::default();
        for (out, c) in t.clouds.iter_mut().zip(&given.clouds) {
            let step = c.len().div_ceil(settings.max_points).max(1);
            *out = c.iter().step_by(step).copied().collect();
        }
        t
    });
    let clouds = thinned.as_ref().unwrap_or(given);
    // Extension (issue 15): a torso whose cloud was seen but none of whose shoulders and
    // hips were fused (a tall person's shoulders above the image, the hips behind a table)
    // is tracked: registered from the previous frame's pose, and kept only if that
    // registration converges within the ICP's plausible motion — otherwise no estimate, as
    // before (a confident torso at a stale pose would be worse than a held one).
    let torso_cloud = clouds.get(Keypart::Torso);
    let (torso0, tracked) = match torso_from_keypoints(keypoints, previous) {
        Some(t) => (t, false),
        None => match torso_from_one_end(model, keypoints, previous)? {
            Some(t) => (t, false),
            None if nodes[0] == NodeStatus::Observed
                && torso_cloud.len() >= settings.icp.min_points =>
            {
                (
                    Isometry3::from_parts(
                        Translation3::from(previous.torso_position),
                        crate::body::torso_rotation(previous.torso_rotation),
                    ),
                    true,
                )
            }
            None => return Ok(None),
        },
    };
    let mut state = previous.clone();
    let mut parts = [PartOutcome::without_registration(PartStatus::Absent, 0); Keypart::COUNT];

    // Root: 6-DOF ICP of the torso cloud from the keypoint frame.
    let half = 0.5 * model.part(Keypart::Torso).length;
    let to_base = Isometry3::translation(0.0, 0.0, -half);
    let torso = if nodes[0] == NodeStatus::Observed {
        let r = register_cylinder(
            torso_cloud,
            &model.part(Keypart::Torso),
            &(torso0 * to_base),
            &settings.icp,
        )?;
        parts[0] = PartOutcome {
            status: match r.status {
                IcpStatus::Converged => PartStatus::Converged,
                IcpStatus::IterationLimit => PartStatus::IterationLimit,
                IcpStatus::TooFewPoints => PartStatus::TooFewPoints,
                IcpStatus::Degenerate => PartStatus::Degenerate,
            },
            rms: r.rms,
            points: r.points,
            iterations: r.iterations,
        };
        match r.status {
            IcpStatus::Converged => r.pose * to_base.inverse(),
            IcpStatus::IterationLimit if !tracked => r.pose * to_base.inverse(),
            _ if tracked => return Ok(None),
            _ => torso0,
        }
    } else {
        parts[0] = PartOutcome::without_registration(PartStatus::Supplemented, 0);
        torso0
    };
    let torso = if settings.refine_torso_roll {
        refine_torso_roll(model, &torso, keypoints, clouds, &nodes, settings)
    } else {
        torso
    };
    state.torso_position = torso.translation.vector;
    let (rx, ry, rz) = torso.rotation.euler_angles();
    state.torso_rotation = Vector3::new(rx, ry, rz);
    let pruned;
    let clouds = match settings.torso_band {
        Some(band) => {
            let pose = model.forward_kinematics(&state)?;
            // The thinned copy is this call's own: pruned in place, not copied again.
            pruned = match thinned {
                Some(mut t) => {
                    drop_torso_points(&mut t, &pose, band);
                    t
                }
                None => without_torso_points(given, &pose, band),
            };
            &pruned
        }
        None => clouds,
    };

    // Children in tree order; each parent's frame comes from the state so far. `frame`
    // holds this frame's limits (a forearm's twisted range where its wrist shows it).
    let mut frame = *settings;
    for part in Keypart::ALL.into_iter().skip(1) {
        let i = part.index();
        if nodes[i] == NodeStatus::Absent {
            if is_upper_leg(part) {
                let torso = model.forward_kinematics(&state)?.frames[0].rotation;
                let a = frame.limits.clamp(part, standing_thigh(part, &torso)?);
                state.set_angles(part, a)?;
            } else if part.depth() == 2 && part.parent().is_some_and(is_upper_leg) {
                state.set_angles(part, [0.0; 2])?;
            }
            continue;
        }
        let frames = model.forward_kinematics(&state)?.frames;
        let parent = frames[part.parent().map_or(0, Keypart::index)];
        let offset = model.joint_offset(part).unwrap_or_else(Vector3::zeros);
        let joint = parent * Point3::from(offset);
        let hint = state.angles(part).unwrap_or([0.0; 2]);
        let head = if part == Keypart::Head {
            head_angles(model, &frame.limits, &parent, &joint, keypoints, hint)?
        } else {
            None
        };
        let start = match (head, child_direction(part, keypoints, &joint)) {
            (Some(a), _) => a,
            (None, Some(d)) => {
                let (a, twisted) = frame
                    .limits
                    .fit_direction(part, &parent.rotation, &d, hint)?;
                if twisted {
                    frame.limits = frame.limits.twisted(part);
                }
                a
            }
            (None, None) => hint,
        };
        let start = frame.limits.clamp(part, start);
        let own: Vec<Point3<f64>>;
        let cloud = match (frame.limb_band, part.parent()) {
            // A forearm's or shank's points on its upper segment, as registered this frame,
            // are the upper segment's (`without_parent_points`).
            (Some(band), Some(upper)) if LOWER_LIMBS.iter().any(|l| l.0 == part) => {
                let c = limb_cylinder(model, upper, &parent);
                own = clouds
                    .get(part)
                    .iter()
                    .filter(|p| c.signed_distance(p) > band)
                    .copied()
                    .collect();
                &own[..]
            }
            _ => clouds.get(part),
        };
        let (angles, outcome) = if nodes[i] == NodeStatus::Supplemented {
            (
                start,
                PartOutcome::without_registration(PartStatus::Supplemented, 0),
            )
        } else if cloud.len() < frame.icp.min_points {
            (
                start,
                PartOutcome::without_registration(PartStatus::TooFewPoints, cloud.len()),
            )
        } else {
            register_child(model, part, &parent, start, cloud, &frame)
        };
        state.set_angles(part, angles)?;
        parts[i] = outcome;
    }
    if frame.chain_rounds > 0 {
        resegment_chains(
            model, &mut state, keypoints, clouds, &nodes, &mut parts, &frame,
        )?;
    }
    let pose = model.forward_kinematics(&state)?;
    Ok(Some(TreeEstimate {
        state,
        pose,
        nodes,
        parts,
        padding: [0.0; Keypart::COUNT],
        limits: frame.limits,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` points on each keypart's lateral surface at `pose` (the model's radii), spread
    /// along its length on a golden-angle spiral; `front` keeps the half facing +x of each
    /// cylinder's frame (what one camera sees).
    fn surface_clouds(model: &BodyModel, pose: &BodyPose, n: usize, front: bool) -> KeypartClouds {
        use std::f64::consts::{FRAC_PI_2, PI};
        let mut clouds = KeypartClouds::default();
        for part in Keypart::ALL {
            let c = pose.cylinder(part);
            let rot = c.axis_rotation();
            let dims = model.part(part);
            for i in 0..n {
                let a = i as f64 * 2.399963;
                let a = if front {
                    a.rem_euclid(PI) - FRAC_PI_2
                } else {
                    a
                };
                let z = (i as f64 + 0.5) / n as f64 * dims.length;
                let local = Vector3::new(dims.radius * a.cos(), dims.radius * a.sin(), z);
                clouds.clouds[part.index()].push(c.base + rot * local);
            }
        }
        clouds
    }

    /// The arms lose their points inside the torso or its shoulder girdle or within the band
    /// of either's surface, the forearms also those on their upper arms; the other keyparts
    /// keep theirs; a band that is negative or not finite is an error.
    #[test]
    fn arm_points_on_the_torso_are_dropped() {
        let model = BodyModel::default();
        let standing = model.forward_kinematics(&BodyState::default()).unwrap();
        let torso = *standing.cylinder(Keypart::Torso);
        let girdle = standing.connectors[1];
        let mid = torso.center();
        let front = standing.frames[0].rotation * Vector3::x();
        let up = torso.axis.into_inner();
        let pts = vec![
            // Inside the torso, within the band outside it, beyond the band.
            mid + front * (torso.radius - 0.05),
            mid + front * (torso.radius + 0.01),
            mid + front * (torso.radius + 0.05),
            // On top of the shoulder girdle, within the band, and well above it.
            girdle.center() + up * (girdle.radius + 0.01),
            girdle.center() + up * (girdle.radius + 0.3),
        ];
        let kept = [pts[2], pts[4]];
        let arms = [
            Keypart::LeftUpperArm,
            Keypart::LeftLowerArm,
            Keypart::RightUpperArm,
            Keypart::RightLowerArm,
        ];
        let mut clouds = KeypartClouds::default();
        for part in arms.into_iter().chain([Keypart::LeftLowerLeg]) {
            clouds.clouds[part.index()] = pts.clone();
        }
        let out = without_torso_points(&clouds, &standing, 0.02);
        for part in arms {
            assert_eq!(out.get(part), &kept[..]);
        }
        assert_eq!(out.get(Keypart::LeftLowerLeg), &pts[..]);
        // A forearm also loses its points on its own upper arm (`without_parent_points`); the
        // upper arm keeps them (the torso and the girdle moved out of the way).
        let mut pose = standing.clone();
        pose.cylinders[Keypart::Torso.index()].base = Point3::new(5.0, 5.0, 0.0);
        pose.connectors[1].base = Point3::new(5.0, 5.0, 0.0);
        let upper = *pose.cylinder(Keypart::LeftUpperArm);
        let side = upper
            .axis
            .cross(&Vector3::x())
            .try_normalize(1e-9)
            .unwrap_or_else(Vector3::y);
        let mid = upper.base + upper.axis.into_inner() * (0.5 * upper.length);
        let on_upper = mid + side * upper.radius;
        let off_upper = mid + side * (upper.radius + 0.05);
        let mut limb = KeypartClouds::default();
        for part in [Keypart::LeftLowerArm, Keypart::LeftUpperArm] {
            limb.clouds[part.index()] = vec![on_upper, off_upper];
        }
        let out = without_parent_points(&limb, &pose, Some(0.02), Some(0.02));
        assert_eq!(out.get(Keypart::LeftLowerArm), &[off_upper][..]);
        assert_eq!(out.get(Keypart::LeftUpperArm), &[on_upper, off_upper][..]);
        assert_eq!(without_parent_points(&limb, &pose, Some(0.02), None), limb);
        // A shank likewise on its thigh.
        let thigh = *pose.cylinder(Keypart::RightUpperLeg);
        let on_thigh = thigh.center() + Vector3::x() * thigh.radius;
        let mut leg = KeypartClouds::default();
        leg.clouds[Keypart::RightLowerLeg.index()] = vec![on_thigh];
        let out = without_parent_points(&leg, &pose, None, Some(0.02));
        assert!(out.get(Keypart::RightLowerLeg).is_empty());
        let none = [None; Keypoint::COUNT];
        let seen = [true; Keypart::COUNT];
        for bad in [f64::NAN, -0.01] {
            for (name, settings) in [
                (
                    "torso_band",
                    TreeSettings {
                        torso_band: Some(bad),
                        ..TreeSettings::default()
                    },
                ),
                (
                    "limb_band",
                    TreeSettings {
                        limb_band: Some(bad),
                        ..TreeSettings::default()
                    },
                ),
            ] {
                let r = estimate_tree(
                    &model,
                    &none,
                    &clouds,
                    &seen,
                    &BodyState::default(),
                    &settings,
                );
                assert!(
                    matches!(r, Err(HctError::InvalidSetting { name: n, .. }) if n == name),
                    "{name}"
                );
            }
        }
    }

    /// A leg put back standing hangs straight down from its hip, whatever the torso's lean
    /// and the angles it had, and counts as unregistered; only a thigh names a leg.
    #[test]
    fn a_stood_leg_hangs_straight_down_from_its_hip() {
        let model = BodyModel::default();
        let mut state = BodyState {
            torso_position: Vector3::new(1.3, 0.1, 1.0),
            torso_rotation: Vector3::new(0.0, 0.4, 3.0),
            ..BodyState::default()
        };
        state
            .set_angles(Keypart::RightUpperLeg, [0.2, -1.2])
            .unwrap();
        state
            .set_angles(Keypart::RightLowerLeg, [0.0, 0.3])
            .unwrap();
        let pose = model.forward_kinematics(&state).unwrap();
        let clouds = surface_clouds(&model, &pose, 300, false);
        let mut est = estimate_tree(
            &model,
            &pose.keypoints.map(Some),
            &clouds,
            &[true; Keypart::COUNT],
            &state,
            &TreeSettings::default(),
        )
        .unwrap()
        .expect("an estimate");
        stand_leg(&model, &mut est, Keypart::RightUpperLeg).unwrap();
        for part in [Keypart::RightUpperLeg, Keypart::RightLowerLeg] {
            let c = est.pose.cylinder(part);
            assert!(c.axis.z < -0.999, "{part:?} axis {:?}", c.axis);
            assert_eq!(est.parts[part.index()].status, PartStatus::Absent);
        }
        let hip = est.pose.cylinder(Keypart::RightUpperLeg).base;
        let ankle = est.pose.cylinder(Keypart::RightLowerLeg).end();
        assert!((hip.xy() - ankle.xy()).norm() < 0.05, "{hip} {ankle}");
        // The other leg is untouched; a non-thigh is an error.
        assert_ne!(
            est.parts[Keypart::LeftUpperLeg.index()].status,
            PartStatus::Absent
        );
        assert!(stand_leg(&model, &mut est, Keypart::RightLowerLeg).is_err());
    }

    /// A torso whose cloud was seen but none of whose shoulders and hips were fused is
    /// registered from the previous frame's pose when that is near (an estimate within
    /// 1 cm); from a previous pose farther than the ICP's plausible motion there is no
    /// estimate, never a torso left at the stale pose.
    #[test]
    fn a_torso_without_shoulders_or_hips_is_tracked_from_the_previous_pose() {
        let model = BodyModel::default();
        let truth = BodyState {
            torso_position: Vector3::new(1.0, 0.2, 1.1),
            torso_rotation: Vector3::new(0.05, 0.2, 0.7),
            ..BodyState::default()
        };
        let pose = model.forward_kinematics(&truth).unwrap();
        let mut keypoints = pose.keypoints.map(Some);
        for k in [
            Keypoint::LeftShoulder,
            Keypoint::RightShoulder,
            Keypoint::LeftHip,
            Keypoint::RightHip,
        ] {
            keypoints[k.index()] = None;
        }
        let clouds = surface_clouds(&model, &pose, 400, true);
        let settings = TreeSettings::default();
        let run = |offset: Vector3<f64>| {
            let previous = BodyState {
                torso_position: truth.torso_position + offset,
                ..truth.clone()
            };
            estimate_tree(
                &model,
                &keypoints,
                &clouds,
                &[true; Keypart::COUNT],
                &previous,
                &settings,
            )
            .unwrap()
        };
        let near = run(Vector3::new(0.03, -0.02, 0.01)).expect("tracked");
        assert_eq!(near.parts[0].status, PartStatus::Converged);
        let err = (near.state.torso_position - truth.torso_position).norm();
        assert!(err < 0.01, "torso {err} m off");
        assert!(run(Vector3::new(1.5, 0.0, 0.0)).is_none());
    }

    /// A head seen by its nose alone (the ears hidden or out of the image): the face fit
    /// puts the head's axis where it is; pointing the axis at the nose, as the paper's
    /// direction does, tilts it about 11°. Same with the ears alone and with more.
    #[test]
    fn a_head_seen_only_by_its_nose_is_not_tilted_towards_it() {
        use Keypoint::*;
        let model = BodyModel::default();
        let limits = BodyJointLimits::default();
        for head in [[0.0, 0.0], [0.3, -0.4], [-0.2, 0.5], [0.5, 0.7]] {
            let mut truth = BodyState {
                torso_position: Vector3::new(1.0, 0.2, 1.1),
                torso_rotation: Vector3::new(0.1, 0.3, 0.7),
                ..BodyState::default()
            };
            truth.set_angles(Keypart::Head, head).unwrap();
            let pose = model.forward_kinematics(&truth).unwrap();
            let axis = pose.cylinder(Keypart::Head).axis;
            for seen in [&[Nose][..], &[LeftEar, RightEar], &[Nose, LeftEye, LeftEar]] {
                let mut kp = [None; Keypoint::COUNT];
                for k in [LeftShoulder, RightShoulder, LeftHip, RightHip]
                    .iter()
                    .chain(seen)
                {
                    kp[k.index()] = Some(pose.keypoints[k.index()]);
                }
                let est = predict_state(&model, &kp, &BodyState::default(), &limits).unwrap();
                let got = model.forward_kinematics(&est).unwrap();
                let err = got.cylinder(Keypart::Head).axis.angle(&axis);
                assert!(
                    err < 0.02,
                    "head {head:?} seen by {seen:?}: axis {err} rad off"
                );
            }
            let torso = pose.frames[0];
            let joint = torso * Point3::from(model.joint_offset(Keypart::Head).unwrap());
            let towards_nose = limits
                .angles_for_direction(
                    Keypart::Head,
                    &torso.rotation,
                    &(pose.keypoints[Nose.index()] - joint),
                    [0.0; 2],
                )
                .unwrap();
            let d = axis_in_parent(Keypart::Head, towards_nose);
            let paper = (torso.rotation * d).angle(&axis);
            assert!(paper > 0.15, "the nose direction is {paper} rad off");
        }
    }

    /// A person reaching across the body with the upper arm turned (the avoidance scene's
    /// reach: the elbow's twist θx ≈ 2.05, far outside the relaxed ±0.35): with exact
    /// keypoints and clouds the tree takes the twisted range for that forearm only and puts
    /// the wrist where it is; the relaxed forearm keeps the relaxed range.
    #[test]
    fn a_turned_upper_arm_is_followed_where_the_wrist_shows_it() {
        let model = BodyModel::default();
        let mut truth = BodyState {
            torso_position: Vector3::new(1.0, 0.2, 1.1),
            torso_rotation: Vector3::new(0.0, 0.0, 0.7),
            ..BodyState::default()
        };
        truth
            .set_angles(Keypart::RightUpperArm, [0.94, -1.0])
            .unwrap();
        truth
            .set_angles(Keypart::RightLowerArm, [2.05, -0.19])
            .unwrap();
        truth
            .set_angles(Keypart::LeftLowerArm, [0.1, -0.8])
            .unwrap();
        let pose = model.forward_kinematics(&truth).unwrap();
        let keypoints = pose.keypoints.map(Some);
        let clouds = surface_clouds(&model, &pose, 200, false);
        let settings = TreeSettings::default();
        let est = estimate_tree(
            &model,
            &keypoints,
            &clouds,
            &[true; Keypart::COUNT],
            &BodyState::default(),
            &settings,
        )
        .unwrap()
        .unwrap();
        let wrist = Keypoint::RightWrist.index();
        let err = (est.pose.keypoints[wrist] - pose.keypoints[wrist]).norm();
        assert!(err < 0.02, "right wrist {err} m from the truth");
        let twisted = settings.limits.twisted(Keypart::RightLowerArm);
        assert_eq!(
            est.limits.of(Keypart::RightLowerArm),
            twisted.of(Keypart::RightLowerArm)
        );
        assert_eq!(
            est.limits.of(Keypart::LeftLowerArm),
            settings.limits.of(Keypart::LeftLowerArm)
        );
        // The relaxed range alone cannot reach it (what the tree did before).
        let relaxed = TreeSettings {
            limits: BodyJointLimits {
                twist_evidence: 10.0,
                ..settings.limits
            },
            ..settings
        };
        let old = estimate_tree(
            &model,
            &keypoints,
            &clouds,
            &[true; Keypart::COUNT],
            &BodyState::default(),
            &relaxed,
        )
        .unwrap()
        .unwrap();
        let err = (old.pose.keypoints[wrist] - pose.keypoints[wrist]).norm();
        assert!(err > 0.1, "relaxed elbow reached the wrist within {err} m");
    }

    /// Legs nobody saw stand straight down in the world under a leaning torso (they do not
    /// swing forward with it), in the prediction and in the tree.
    #[test]
    fn unseen_legs_stand_under_a_leaning_torso() {
        let model = BodyModel::default();
        let previous = BodyState {
            torso_position: Vector3::new(1.2, 0.0, 1.1),
            torso_rotation: Vector3::new(0.0, 0.7, std::f64::consts::PI),
            ..BodyState::default()
        };
        let none = [None; Keypoint::COUNT];
        let limits = BodyJointLimits::default();
        let state = predict_state(&model, &none, &previous, &limits).unwrap();
        let pose = model.forward_kinematics(&state).unwrap();
        for part in [
            Keypart::LeftUpperLeg,
            Keypart::RightUpperLeg,
            Keypart::LeftLowerLeg,
        ] {
            let axis = pose.cylinder(part).axis;
            assert!(axis.z < -0.99, "{part:?} axis {axis:?}");
        }
        // The arms keep their angles relative to the torso (no standing rule for them).
        let arm = pose.cylinder(Keypart::LeftUpperArm).axis;
        assert!(arm.z > -0.9, "{arm:?}");
    }

    #[test]
    fn a_torso_seen_at_one_end_hangs_from_it_at_the_previous_orientation() {
        let model = BodyModel::default();
        let truth = BodyState {
            torso_position: Vector3::new(1.2, 0.1, 1.1),
            torso_rotation: Vector3::new(0.1, 0.4, 3.0),
            ..BodyState::default()
        };
        let kp = model.forward_kinematics(&truth).unwrap().keypoints;
        // The previous frame: the same orientation, 20 cm elsewhere.
        let previous = BodyState {
            torso_position: truth.torso_position + Vector3::new(0.2, -0.1, 0.05),
            ..truth.clone()
        };
        for (drop, keep) in [
            (
                [Keypoint::LeftHip, Keypoint::RightHip],
                Keypoint::LeftShoulder,
            ),
            (
                [Keypoint::LeftShoulder, Keypoint::RightShoulder],
                Keypoint::LeftHip,
            ),
        ] {
            for one in [false, true] {
                let mut seen: [Option<Point3<f64>>; Keypoint::COUNT] =
                    std::array::from_fn(|i| Some(kp[i]));
                for k in drop {
                    seen[k.index()] = None;
                }
                if one {
                    // Only one keypoint of the seen end.
                    let other = Keypoint::ALL[keep.index() + 1];
                    seen[other.index()] = None;
                }
                assert!(torso_from_keypoints(&seen, &previous).is_none());
                let t = torso_from_one_end(&model, &seen, &previous)
                    .unwrap()
                    .unwrap();
                assert!((t.translation.vector - truth.torso_position).norm() < 1e-9);
                let r = crate::body::torso_rotation(truth.torso_rotation);
                assert!(t.rotation.angle_to(&r) < 1e-9);
            }
        }
        // Neither end, or both: not this rule's case.
        assert!(
            torso_from_one_end(&model, &[None; Keypoint::COUNT], &previous)
                .unwrap()
                .is_none()
        );
        let all: [Option<Point3<f64>>; Keypoint::COUNT] = std::array::from_fn(|i| Some(kp[i]));
        assert!(torso_from_one_end(&model, &all, &previous)
            .unwrap()
            .is_none());
    }

    #[test]
    fn supplementation_fills_ancestors() {
        let mut obs = [false; Keypart::COUNT];
        obs[Keypart::LeftLowerArm.index()] = true;
        let n = supplement(&obs);
        assert_eq!(n[Keypart::LeftLowerArm.index()], NodeStatus::Observed);
        assert_eq!(n[Keypart::LeftUpperArm.index()], NodeStatus::Supplemented);
        assert_eq!(n[Keypart::Torso.index()], NodeStatus::Supplemented);
        assert_eq!(n[Keypart::Head.index()], NodeStatus::Absent);
        assert!(supplement(&[false; 10])
            .iter()
            .all(|s| *s == NodeStatus::Absent));
    }

    #[test]
    fn box_qp_matches_the_unconstrained_minimum_inside_and_clamps_outside() {
        let a = Matrix2::new(2.0, 0.5, 0.5, 1.0);
        let g = Vector2::new(-1.0, 0.3);
        let free = -(a.try_inverse().unwrap() * g);
        let big = Vector2::new(10.0, 10.0);
        assert!((box_qp_2(&a, &g, &-big, &big) - free).norm() < 1e-12);
        let d = box_qp_2(&a, &g, &Vector2::new(-1.0, -1.0), &Vector2::new(0.1, 1.0));
        assert!((d[0] - 0.1).abs() < 1e-12);
        // Brute force over a grid never beats it.
        let f = |d: &Vector2<f64>| 0.5 * d.dot(&(a * d)) + g.dot(d);
        for i in 0..=100 {
            for j in 0..=100 {
                let c = Vector2::new(
                    -1.0 + 1.1 * f64::from(i) / 100.0,
                    -1.0 + 2.0 * f64::from(j) / 100.0,
                );
                assert!(f(&c) >= f(&d) - 1e-12);
            }
        }
    }
}
