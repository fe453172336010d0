//! The paper's human body model (section 3.1, Table 1).
//!
//! * [`Keypoint`]: the 17 COCO keypoints, in COCO order (index 0 = nose ... 16 = right ankle).
//! * [`Keypart`]: the 10 cylinder keyparts, numbered as in Table 1 (torso {0}, head {1}, left arm
//!   {2, 3}, right arm {4, 5}, left leg {6, 7}, right leg {8, 9}).
//! * The hierarchically connected tree: torso as root; head, upper arms and upper legs are its
//!   children; lower arms and legs are children of the upper ones. Each edge carries its joint
//!   ([`Joint`]): a keypoint, or for the head the midpoint of the shoulders.
//! * [`BodyModel`]: cylinder radius and length per keypart plus the torso's joint offsets.
//! * [`BodyState`]: the 24 degrees of freedom (torso 6, head 2, each of 8 limb segments 2
//!   rotations about its joint, no roll about its own axis) and its forward kinematics
//!   ([`BodyModel::forward_kinematics`]) to keypart cylinders and keypoint positions.
//!
//! # Frames
//! Every keypart has a frame whose origin is its joint (the torso's is its cylinder's centre)
//! and whose axes are: x forward (the way the chest faces), y to the person's left, z up along
//! the spine in the rest pose. A limb segment's cylinder starts at its joint and runs along
//! its frame's -z; the head's along +z. A child's rotation is its parent's times
//! `Rx(θx)·Ry(θy)`; the torso's is `Rz(θz)·Ry(θy)·Rx(θx)`.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, UnitVector3, Vector3};
use serde::{Deserialize, Serialize};

use hct_geom::error::{ensure_finite, HctError, Result};

/// The 17 COCO keypoints, in COCO order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
#[allow(missing_docs)]
pub enum Keypoint {
    Nose = 0,
    LeftEye,
    RightEye,
    LeftEar,
    RightEar,
    LeftShoulder,
    RightShoulder,
    LeftElbow,
    RightElbow,
    LeftWrist,
    RightWrist,
    LeftHip,
    RightHip,
    LeftKnee,
    RightKnee,
    LeftAnkle,
    RightAnkle,
}

impl Keypoint {
    /// Number of keypoints (K in the paper).
    pub const COUNT: usize = 17;

    /// All keypoints in COCO order.
    pub const ALL: [Keypoint; 17] = [
        Keypoint::Nose,
        Keypoint::LeftEye,
        Keypoint::RightEye,
        Keypoint::LeftEar,
        Keypoint::RightEar,
        Keypoint::LeftShoulder,
        Keypoint::RightShoulder,
        Keypoint::LeftElbow,
        Keypoint::RightElbow,
        Keypoint::LeftWrist,
        Keypoint::RightWrist,
        Keypoint::LeftHip,
        Keypoint::RightHip,
        Keypoint::LeftKnee,
        Keypoint::RightKnee,
        Keypoint::LeftAnkle,
        Keypoint::RightAnkle,
    ];

    /// COCO index (0..17).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The keypoint with COCO index `i`, or `None` when `i >= 17`.
    pub fn from_index(i: usize) -> Option<Keypoint> {
        Self::ALL.get(i).copied()
    }

    /// COCO name, e.g. `"left_shoulder"`.
    pub fn name(self) -> &'static str {
        const NAMES: [&str; 17] = [
            "nose",
            "left_eye",
            "right_eye",
            "left_ear",
            "right_ear",
            "left_shoulder",
            "right_shoulder",
            "left_elbow",
            "right_elbow",
            "left_wrist",
            "right_wrist",
            "left_hip",
            "right_hip",
            "left_knee",
            "right_knee",
            "left_ankle",
            "right_ankle",
        ];
        NAMES[self.index()]
    }

    /// The same keypoint on the other side of the body (nose maps to itself).
    /// Detectors' left/right swaps are modelled with this.
    pub fn mirrored(self) -> Keypoint {
        use Keypoint::*;
        match self {
            Nose => Nose,
            LeftEye => RightEye,
            RightEye => LeftEye,
            LeftEar => RightEar,
            RightEar => LeftEar,
            LeftShoulder => RightShoulder,
            RightShoulder => LeftShoulder,
            LeftElbow => RightElbow,
            RightElbow => LeftElbow,
            LeftWrist => RightWrist,
            RightWrist => LeftWrist,
            LeftHip => RightHip,
            RightHip => LeftHip,
            LeftKnee => RightKnee,
            RightKnee => LeftKnee,
            LeftAnkle => RightAnkle,
            RightAnkle => LeftAnkle,
        }
    }
}

impl std::str::FromStr for Keypoint {
    type Err = HctError;
    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .iter()
            .copied()
            .find(|k| k.name() == s)
            .ok_or_else(|| HctError::Unknown {
                what: "keypoint",
                name: s.to_owned(),
            })
    }
}

/// Where a child keypart articulates with its parent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Joint {
    /// At a keypoint (shoulder, elbow, hip, knee).
    At(Keypoint),
    /// At the midpoint of two keypoints (the head's joint, from the shoulders).
    Midpoint(Keypoint, Keypoint),
}

impl Joint {
    /// The keypoints that locate the joint.
    pub fn keypoints(self) -> &'static [Keypoint] {
        match self {
            Joint::At(k) => std::slice::from_ref(&Keypoint::ALL[k.index()]),
            Joint::Midpoint(_, _) => &[Keypoint::LeftShoulder, Keypoint::RightShoulder],
        }
    }

    /// The joint's position given keypoint positions (indexed by COCO index).
    pub fn position(self, keypoints: &[Point3<f64>; Keypoint::COUNT]) -> Point3<f64> {
        match self {
            Joint::At(k) => keypoints[k.index()],
            Joint::Midpoint(a, b) => nalgebra::center(&keypoints[a.index()], &keypoints[b.index()]),
        }
    }
}

/// The 10 cylinder keyparts, numbered as in the paper's Table 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
#[allow(missing_docs)]
pub enum Keypart {
    Torso = 0,
    Head,
    LeftUpperArm,
    LeftLowerArm,
    RightUpperArm,
    RightLowerArm,
    LeftUpperLeg,
    LeftLowerLeg,
    RightUpperLeg,
    RightLowerLeg,
}

impl Keypart {
    /// Number of keyparts (J in the paper).
    pub const COUNT: usize = 10;

    /// All keyparts in Table 1 order. This order is also a valid tree order: every parent
    /// comes before its children, so hierarchical estimation may iterate it directly.
    pub const ALL: [Keypart; 10] = [
        Keypart::Torso,
        Keypart::Head,
        Keypart::LeftUpperArm,
        Keypart::LeftLowerArm,
        Keypart::RightUpperArm,
        Keypart::RightLowerArm,
        Keypart::LeftUpperLeg,
        Keypart::LeftLowerLeg,
        Keypart::RightUpperLeg,
        Keypart::RightLowerLeg,
    ];

    /// Table 1 index (0..10).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The keypart with Table 1 index `i`, or `None` when `i >= 10`.
    pub fn from_index(i: usize) -> Option<Keypart> {
        Self::ALL.get(i).copied()
    }

    /// Snake-case name, e.g. `"left_upper_arm"`.
    pub fn name(self) -> &'static str {
        const NAMES: [&str; 10] = [
            "torso",
            "head",
            "left_upper_arm",
            "left_lower_arm",
            "right_upper_arm",
            "right_lower_arm",
            "left_upper_leg",
            "left_lower_leg",
            "right_upper_leg",
            "right_lower_leg",
        ];
        NAMES[self.index()]
    }

    /// The keypoints the keypart encompasses, K_(j) in the paper. Table 1 lists them per limb
    /// ({5, 7, 9} for the left arm); a segment takes the two at its ends (upper arm {5, 7},
    /// lower arm {7, 9}).
    pub fn keypoints(self) -> &'static [Keypoint] {
        use Keypoint::*;
        match self {
            Keypart::Torso => &[LeftShoulder, RightShoulder, LeftHip, RightHip],
            Keypart::Head => &[Nose, LeftEye, RightEye, LeftEar, RightEar],
            Keypart::LeftUpperArm => &[LeftShoulder, LeftElbow],
            Keypart::LeftLowerArm => &[LeftElbow, LeftWrist],
            Keypart::RightUpperArm => &[RightShoulder, RightElbow],
            Keypart::RightLowerArm => &[RightElbow, RightWrist],
            Keypart::LeftUpperLeg => &[LeftHip, LeftKnee],
            Keypart::LeftLowerLeg => &[LeftKnee, LeftAnkle],
            Keypart::RightUpperLeg => &[RightHip, RightKnee],
            Keypart::RightLowerLeg => &[RightKnee, RightAnkle],
        }
    }

    /// The parent in the hierarchical tree; `None` for the torso (the root).
    pub fn parent(self) -> Option<Keypart> {
        use Keypart::*;
        match self {
            Torso => None,
            Head | LeftUpperArm | RightUpperArm | LeftUpperLeg | RightUpperLeg => Some(Torso),
            LeftLowerArm => Some(LeftUpperArm),
            RightLowerArm => Some(RightUpperArm),
            LeftLowerLeg => Some(LeftUpperLeg),
            RightLowerLeg => Some(RightUpperLeg),
        }
    }

    /// The children in the hierarchical tree.
    pub fn children(self) -> &'static [Keypart] {
        use Keypart::*;
        match self {
            Torso => &[
                Head,
                LeftUpperArm,
                RightUpperArm,
                LeftUpperLeg,
                RightUpperLeg,
            ],
            LeftUpperArm => &[LeftLowerArm],
            RightUpperArm => &[RightLowerArm],
            LeftUpperLeg => &[LeftLowerLeg],
            RightUpperLeg => &[RightLowerLeg],
            _ => &[],
        }
    }

    /// The joint on the edge from the parent; `None` for the torso.
    pub fn joint(self) -> Option<Joint> {
        use Keypoint::*;
        let j = match self {
            Keypart::Torso => return None,
            Keypart::Head => Joint::Midpoint(LeftShoulder, RightShoulder),
            Keypart::LeftUpperArm => Joint::At(LeftShoulder),
            Keypart::LeftLowerArm => Joint::At(LeftElbow),
            Keypart::RightUpperArm => Joint::At(RightShoulder),
            Keypart::RightLowerArm => Joint::At(RightElbow),
            Keypart::LeftUpperLeg => Joint::At(LeftHip),
            Keypart::LeftLowerLeg => Joint::At(LeftKnee),
            Keypart::RightUpperLeg => Joint::At(RightHip),
            Keypart::RightLowerLeg => Joint::At(RightKnee),
        };
        Some(j)
    }

    /// The keypoint at the far end of a limb segment (elbow, wrist, knee, ankle); `None` for
    /// the torso and the head.
    pub fn end_keypoint(self) -> Option<Keypoint> {
        use Keypoint::*;
        match self {
            Keypart::LeftUpperArm => Some(LeftElbow),
            Keypart::LeftLowerArm => Some(LeftWrist),
            Keypart::RightUpperArm => Some(RightElbow),
            Keypart::RightLowerArm => Some(RightWrist),
            Keypart::LeftUpperLeg => Some(LeftKnee),
            Keypart::LeftLowerLeg => Some(LeftAnkle),
            Keypart::RightUpperLeg => Some(RightKnee),
            Keypart::RightLowerLeg => Some(RightAnkle),
            Keypart::Torso | Keypart::Head => None,
        }
    }

    /// Degrees of freedom of the keypart in the tree (Table 1): 6 for the torso, 2 otherwise.
    pub fn dof(self) -> usize {
        if self == Keypart::Torso {
            6
        } else {
            2
        }
    }

    /// Depth of the keypart in the tree (torso 0, head and upper limbs 1, lower limbs 2).
    pub fn depth(self) -> usize {
        match self.parent() {
            None => 0,
            Some(p) => 1 + p.depth(),
        }
    }
}

impl std::str::FromStr for Keypart {
    type Err = HctError;
    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .iter()
            .copied()
            .find(|k| k.name() == s)
            .ok_or_else(|| HctError::Unknown {
                what: "keypart",
                name: s.to_owned(),
            })
    }
}

/// Total degrees of freedom of the tree model: 6 + 9 × 2 = 24.
pub const BODY_DOF: usize = 24;

/// Cylinder dimensions of one keypart.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CylinderDims {
    /// Radius R_j in metres.
    pub radius: f64,
    /// Length (height) in metres.
    pub length: f64,
}

/// Per-keypart cylinders and the torso's joint offsets.
///
/// The defaults follow Drillis & Contini's segment-length fractions of body height
/// (upper arm 0.186 H, forearm 0.146 H, thigh 0.245 H, shank 0.246 H, shoulder width 0.259 H,
/// hip width 0.191 H, shoulder line to hip joints 0.288 H, head 0.130 H, neck 0.052 H), with
/// radii from typical adult girths; see [`BodyModel::for_height`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BodyModel {
    /// Cylinder per keypart, indexed by [`Keypart::index`].
    pub parts: [CylinderDims; Keypart::COUNT],
    /// Half the distance between the shoulder joints, metres.
    pub shoulder_half_width: f64,
    /// Half the distance between the hip joints, metres.
    pub hip_half_width: f64,
    /// Distance from the shoulder midpoint (the head's joint) to the head cylinder's base.
    pub neck_length: f64,
    /// Extension (issue 14): the hands and feet, which the paper's ten keyparts leave out
    /// and a safety envelope may not (see [`BodyPose::extremities`]).
    #[serde(default = "Extremities::adult")]
    pub extremities: Extremities,
}

/// Hands and feet as cylinders rigidly attached to the lower limbs: a hand continues its
/// forearm beyond the wrist; a foot runs forward (the shank frame's x) from behind the
/// ankle, below it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Extremities {
    /// Hand: length beyond the wrist and radius, metres.
    pub hand: CylinderDims,
    /// Foot: length (heel to toe) and radius, metres.
    pub foot: CylinderDims,
    /// How far the heel lies behind the ankle, metres.
    pub heel: f64,
    /// How far the foot's axis lies below the ankle, metres.
    pub foot_drop: f64,
    /// Radius of the neck ([`BodyPose::connectors`]), metres.
    #[serde(default = "default_neck_radius")]
    pub neck_radius: f64,
    /// Radius of the shoulder girdle ([`BodyPose::connectors`]), metres.
    #[serde(default = "default_shoulder_radius")]
    pub shoulder_radius: f64,
    /// Radius of the pelvic girdle ([`BodyPose::connectors`]), metres.
    #[serde(default = "default_hip_radius")]
    pub hip_radius: f64,
}

fn default_neck_radius() -> f64 {
    Extremities::adult().neck_radius
}

fn default_shoulder_radius() -> f64 {
    Extremities::adult().shoulder_radius
}

fn default_hip_radius() -> f64 {
    Extremities::adult().hip_radius
}

impl Extremities {
    /// Drillis & Contini's fractions of body height (hand 0.108 H, foot 0.152 H) with
    /// typical breadths, for height `h`; the connectors' radii are those of a neck
    /// (0.033 H), a shoulder over the deltoid (0.035 H) and a hip over the greater
    /// trochanter (0.05 H), which the paper's cylinders leave out.
    pub fn for_height(h: f64) -> Self {
        Extremities {
            hand: CylinderDims {
                radius: 0.028 * h,
                length: 0.108 * h,
            },
            foot: CylinderDims {
                radius: 0.026 * h,
                length: 0.152 * h,
            },
            heel: 0.031 * h,
            foot_drop: 0.018 * h,
            neck_radius: 0.033 * h,
            shoulder_radius: 0.035 * h,
            hip_radius: 0.05 * h,
        }
    }

    /// Those of a 1.75 m adult.
    pub fn adult() -> Self {
        Self::for_height(1.75)
    }
}

impl Default for BodyModel {
    /// An adult of 1.75 m.
    fn default() -> Self {
        Self::scaled(1.75)
    }
}

impl BodyModel {
    /// The anthropometric default for a body height in metres (1.0–2.5 m accepted).
    pub fn for_height(height: f64) -> Result<Self> {
        if !(1.0..=2.5).contains(&height) {
            return Err(HctError::InvalidSetting {
                name: "height",
                reason: format!("body height must be in [1.0, 2.5] m, got {height}"),
            });
        }
        Ok(Self::scaled(height))
    }

    fn scaled(h: f64) -> Self {
        let dims = |radius: f64, length: f64| CylinderDims {
            radius: radius * h,
            length: length * h,
        };
        let upper_arm = dims(0.029, 0.186);
        let lower_arm = dims(0.023, 0.146);
        let upper_leg = dims(0.043, 0.245);
        let lower_leg = dims(0.031, 0.246);
        BodyModel {
            parts: [
                dims(0.086, 0.288), // torso
                dims(0.054, 0.130), // head
                upper_arm,
                lower_arm,
                upper_arm,
                lower_arm,
                upper_leg,
                lower_leg,
                upper_leg,
                lower_leg,
            ],
            shoulder_half_width: 0.1295 * h,
            hip_half_width: 0.0955 * h,
            neck_length: 0.052 * h,
            extremities: Extremities::for_height(h),
        }
    }

    /// The cylinder of one keypart.
    pub fn part(&self, part: Keypart) -> CylinderDims {
        self.parts[part.index()]
    }

    /// Checks every dimension is finite and positive.
    pub fn validate(&self) -> Result<()> {
        for (part, dims) in Keypart::ALL.iter().zip(&self.parts) {
            if !(dims.radius.is_finite() && dims.radius > 0.0) {
                return Err(HctError::InvalidSetting {
                    name: "parts.radius",
                    reason: format!("{} radius must be > 0, got {}", part.name(), dims.radius),
                });
            }
            if !(dims.length.is_finite() && dims.length > 0.0) {
                return Err(HctError::InvalidSetting {
                    name: "parts.length",
                    reason: format!("{} length must be > 0, got {}", part.name(), dims.length),
                });
            }
        }
        let ex = &self.extremities;
        for (name, v) in [
            ("extremities.hand.radius", ex.hand.radius),
            ("extremities.hand.length", ex.hand.length),
            ("extremities.foot.radius", ex.foot.radius),
            ("extremities.foot.length", ex.foot.length),
            ("extremities.neck_radius", ex.neck_radius),
            ("extremities.shoulder_radius", ex.shoulder_radius),
            ("extremities.hip_radius", ex.hip_radius),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(HctError::InvalidSetting {
                    name,
                    reason: format!("must be finite and > 0, got {v}"),
                });
            }
        }
        for (name, v) in [
            ("extremities.heel", ex.heel),
            ("extremities.foot_drop", ex.foot_drop),
            ("shoulder_half_width", self.shoulder_half_width),
            ("hip_half_width", self.hip_half_width),
            ("neck_length", self.neck_length),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(HctError::InvalidSetting {
                    name,
                    reason: format!("must be finite and >= 0, got {v}"),
                });
            }
        }
        Ok(())
    }

    /// How far each keypoint lies behind the body surface a camera sees over it, metres: the
    /// larger radius of the limb cylinders that meet at a joint keypoint (shoulders and hips
    /// their upper limb's, elbows and knees the larger of the two segments', wrists and
    /// ankles their lower limb's); 0 for the face keypoints, which the model places on the
    /// head's surface. Used to lift keypoints to the joint, not the skin
    /// ([`KeypointEstimator::with_surface_depths`](crate::keypoints::estimator::KeypointEstimator::with_surface_depths)).
    pub fn keypoint_surface_depths(&self) -> [f64; Keypoint::COUNT] {
        let mut out = [0.0; Keypoint::COUNT];
        for k in Keypoint::ALL {
            let r = Keypart::ALL
                .iter()
                .filter(|p| p.depth() > 0 && **p != Keypart::Head && p.keypoints().contains(&k))
                .map(|p| self.part(*p).radius)
                .fold(0.0, f64::max);
            out[k.index()] = r;
        }
        out
    }

    /// The joint's position in the parent keypart's frame (`None` for the torso).
    pub fn joint_offset(&self, part: Keypart) -> Option<Vector3<f64>> {
        let half_torso = 0.5 * self.part(Keypart::Torso).length;
        let v = match part {
            Keypart::Torso => return None,
            Keypart::Head => Vector3::new(0.0, 0.0, half_torso),
            Keypart::LeftUpperArm => Vector3::new(0.0, self.shoulder_half_width, half_torso),
            Keypart::RightUpperArm => Vector3::new(0.0, -self.shoulder_half_width, half_torso),
            Keypart::LeftUpperLeg => Vector3::new(0.0, self.hip_half_width, -half_torso),
            Keypart::RightUpperLeg => Vector3::new(0.0, -self.hip_half_width, -half_torso),
            Keypart::LeftLowerArm => {
                Vector3::new(0.0, 0.0, -self.part(Keypart::LeftUpperArm).length)
            }
            Keypart::RightLowerArm => {
                Vector3::new(0.0, 0.0, -self.part(Keypart::RightUpperArm).length)
            }
            Keypart::LeftLowerLeg => {
                Vector3::new(0.0, 0.0, -self.part(Keypart::LeftUpperLeg).length)
            }
            Keypart::RightLowerLeg => {
                Vector3::new(0.0, 0.0, -self.part(Keypart::RightUpperLeg).length)
            }
        };
        Some(v)
    }

    /// Forward kinematics: keypart frames, cylinders and keypoint positions in the world.
    ///
    /// Errors: a non-finite state, or a model that fails [`BodyModel::validate`].
    pub fn forward_kinematics(&self, state: &BodyState) -> Result<BodyPose> {
        self.validate()?;
        state.validate()?;
        let mut frames = [Isometry3::identity(); Keypart::COUNT];
        frames[0] = Isometry3::from_parts(
            Translation3::from(state.torso_position),
            torso_rotation(state.torso_rotation),
        );
        for part in Keypart::ALL.into_iter().skip(1) {
            // Table 1 order lists parents first, so the parent's frame is already set.
            let parent = part.parent().map_or(0, Keypart::index);
            let offset = self.joint_offset(part).unwrap_or_else(Vector3::zeros);
            let [ax, ay] = state.joint_angles[part.index() - 1];
            let local = Isometry3::from_parts(Translation3::from(offset), joint_rotation(ax, ay));
            frames[part.index()] = frames[parent] * local;
        }

        let mut cylinders = [CylinderPose::default(); Keypart::COUNT];
        for part in Keypart::ALL {
            let frame = &frames[part.index()];
            let dims = self.part(part);
            let (base_local, axis_local) = match part {
                Keypart::Torso => (Vector3::new(0.0, 0.0, -0.5 * dims.length), Vector3::z()),
                Keypart::Head => (Vector3::new(0.0, 0.0, self.neck_length), Vector3::z()),
                _ => (Vector3::zeros(), -Vector3::z()),
            };
            cylinders[part.index()] = CylinderPose {
                base: frame * Point3::from(base_local),
                axis: UnitVector3::new_unchecked(frame.rotation * axis_local),
                radius: dims.radius,
                length: dims.length,
            };
        }

        let mut keypoints = [Point3::origin(); Keypoint::COUNT];
        let torso = &frames[Keypart::Torso.index()];
        for (kp, part) in [
            (Keypoint::LeftShoulder, Keypart::LeftUpperArm),
            (Keypoint::RightShoulder, Keypart::RightUpperArm),
            (Keypoint::LeftHip, Keypart::LeftUpperLeg),
            (Keypoint::RightHip, Keypart::RightUpperLeg),
        ] {
            let offset = self.joint_offset(part).unwrap_or_else(Vector3::zeros);
            keypoints[kp.index()] = torso * Point3::from(offset);
        }
        for part in Keypart::ALL {
            if let Some(kp) = part.end_keypoint() {
                keypoints[kp.index()] = cylinders[part.index()].end();
            }
        }
        let head = &frames[Keypart::Head.index()];
        let hd = self.part(Keypart::Head);
        for (kp, local) in face_layout(hd.radius, hd.length, self.neck_length) {
            keypoints[kp.index()] = head * Point3::from(local);
        }
        let ex = &self.extremities;
        let hand = |part: Keypart| {
            let c = &cylinders[part.index()];
            CylinderPose {
                base: c.end(),
                axis: c.axis,
                radius: ex.hand.radius,
                length: ex.hand.length,
            }
        };
        let foot = |part: Keypart| {
            let f = &frames[part.index()];
            let fwd = UnitVector3::new_unchecked(f.rotation * Vector3::x());
            let down = f.rotation * -Vector3::z();
            let ankle = cylinders[part.index()].end();
            CylinderPose {
                base: ankle - fwd.into_inner() * ex.heel + down * ex.foot_drop,
                axis: fwd,
                radius: ex.foot.radius,
                length: ex.foot.length,
            }
        };
        let [lh, rh, lf, rf] = BodyPose::EXTREMITY_LIMBS;
        let extremities = [hand(lh), hand(rh), foot(lf), foot(rf)];
        // The connectors: the neck from the head's joint to its cylinder, the girdles
        // across the shoulder and hip joints, each reaching its radius beyond the joints.
        let neck = CylinderPose {
            base: head * Point3::origin(),
            axis: UnitVector3::new_unchecked(head.rotation * Vector3::z()),
            radius: ex.neck_radius,
            length: self.neck_length.max(f64::EPSILON),
        };
        let across = |left: Keypoint, right: Keypoint, radius: f64| {
            let (l, r) = (keypoints[left.index()], keypoints[right.index()]);
            let lateral = UnitVector3::new_unchecked(torso.rotation * -Vector3::y());
            let width = (r - l).dot(&lateral).max(0.0);
            CylinderPose {
                base: l - lateral.into_inner() * radius,
                axis: lateral,
                radius,
                length: width + 2.0 * radius,
            }
        };
        let connectors = [
            neck,
            across(
                Keypoint::LeftShoulder,
                Keypoint::RightShoulder,
                ex.shoulder_radius,
            ),
            across(Keypoint::LeftHip, Keypoint::RightHip, ex.hip_radius),
        ];
        Ok(BodyPose {
            frames,
            cylinders,
            keypoints,
            extremities,
            connectors,
        })
    }
}

impl BodyModel {
    /// The face keypoints (nose, eyes, ears) in the head's frame (origin at the neck joint,
    /// z up the head), as [`BodyModel::forward_kinematics`] places them.
    pub fn face_keypoints(&self) -> [(Keypoint, Vector3<f64>); 5] {
        let hd = self.part(Keypart::Head);
        face_layout(hd.radius, hd.length, self.neck_length)
    }
}

/// Face keypoints in the head frame: the nose on the front of the head cylinder, the eyes
/// above it and apart, the ears on the sides. Fractions of the head's radius and length.
fn face_layout(radius: f64, length: f64, neck: f64) -> [(Keypoint, Vector3<f64>); 5] {
    let z = |f: f64| neck + f * length;
    [
        (Keypoint::Nose, Vector3::new(radius, 0.0, z(0.40))),
        (
            Keypoint::LeftEye,
            Vector3::new(0.85 * radius, 0.35 * radius, z(0.55)),
        ),
        (
            Keypoint::RightEye,
            Vector3::new(0.85 * radius, -0.35 * radius, z(0.55)),
        ),
        (Keypoint::LeftEar, Vector3::new(0.0, radius, z(0.50))),
        (Keypoint::RightEar, Vector3::new(0.0, -radius, z(0.50))),
    ]
}

/// The torso's rotation `Rz(θz)·Ry(θy)·Rx(θx)` from `(θx, θy, θz)`.
pub fn torso_rotation(theta: Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(theta.x, theta.y, theta.z)
}

/// A child's rotation relative to its parent: `Rx(θx)·Ry(θy)`.
pub fn joint_rotation(theta_x: f64, theta_y: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), theta_x)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), theta_y)
}

/// The two joint angles `[θx, θy]` that point a keypart's cylinder along `direction`.
///
/// `parent_rotation` is the parent frame's rotation in the world; `part` decides the rest
/// direction (-z for limbs, +z for the head). This inverts [`joint_rotation`] for the
/// cylinder axis: `θy ∈ [-π/2, π/2]`, `θx ∈ (-π, π]`; when `|θy| = π/2` the axis does not
/// determine `θx` and 0 is returned for it.
///
/// Errors: the torso (it has no joint angles), or a zero or non-finite direction.
pub fn joint_angles_for_direction(
    part: Keypart,
    parent_rotation: &UnitQuaternion<f64>,
    direction: &Vector3<f64>,
) -> Result<[f64; 2]> {
    if part == Keypart::Torso {
        return Err(HctError::Unknown {
            what: "joint of keypart",
            name: part.name().to_owned(),
        });
    }
    ensure_finite("joint direction", direction.as_slice())?;
    let norm = direction.norm();
    if norm < 1e-12 {
        return Err(HctError::Degenerate {
            what: "joint direction",
            reason: "zero-length vector".to_owned(),
        });
    }
    let d = parent_rotation.inverse_transform_vector(&(direction / norm));
    let near_pole = d.x.abs() > 1.0 - 1e-12;
    let angles = if part == Keypart::Head {
        // Rx(a)·Ry(b)·(0,0,1) = (sin b, -cos b sin a, cos b cos a)
        let b = d.x.clamp(-1.0, 1.0).asin();
        let a = if near_pole { 0.0 } else { (-d.y).atan2(d.z) };
        [a, b]
    } else {
        // Rx(a)·Ry(b)·(0,0,-1) = (-sin b, cos b sin a, -cos b cos a)
        let b = (-d.x).clamp(-1.0, 1.0).asin();
        let a = if near_pole { 0.0 } else { d.y.atan2(-d.z) };
        [a, b]
    };
    Ok(angles)
}

/// The 24-DOF state of the tree model (Table 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BodyState {
    /// Torso cylinder centre in the world, `(p^x, p^y, p^z)`, metres.
    pub torso_position: Vector3<f64>,
    /// Torso orientation `(θx, θy, θz)`, radians, applied as `Rz·Ry·Rx`.
    pub torso_rotation: Vector3<f64>,
    /// `[θx, θy]` of every non-root keypart about its joint, indexed by
    /// `Keypart::index() - 1` (head first).
    pub joint_angles: [[f64; 2]; Keypart::COUNT - 1],
}

impl Default for BodyState {
    /// Standing upright at the origin, arms hanging, facing +x.
    fn default() -> Self {
        BodyState {
            torso_position: Vector3::zeros(),
            torso_rotation: Vector3::zeros(),
            joint_angles: [[0.0; 2]; Keypart::COUNT - 1],
        }
    }
}

impl BodyState {
    /// The joint angles of a non-root keypart; `None` for the torso.
    pub fn angles(&self, part: Keypart) -> Option<[f64; 2]> {
        part.index().checked_sub(1).map(|i| self.joint_angles[i])
    }

    /// Sets the joint angles of a non-root keypart. Errors for the torso and for non-finite
    /// angles.
    pub fn set_angles(&mut self, part: Keypart, angles: [f64; 2]) -> Result<()> {
        ensure_finite("joint angles", &angles)?;
        let i = part
            .index()
            .checked_sub(1)
            .ok_or_else(|| HctError::Unknown {
                what: "joint of keypart",
                name: part.name().to_owned(),
            })?;
        self.joint_angles[i] = angles;
        Ok(())
    }

    /// The state as a flat 24-vector: `[p, θ_torso, θ_head, θ_left_upper_arm, ...]`.
    pub fn to_vector(&self) -> [f64; BODY_DOF] {
        let mut v = [0.0; BODY_DOF];
        v[0..3].copy_from_slice(self.torso_position.as_slice());
        v[3..6].copy_from_slice(self.torso_rotation.as_slice());
        for (i, a) in self.joint_angles.iter().enumerate() {
            v[6 + 2 * i] = a[0];
            v[7 + 2 * i] = a[1];
        }
        v
    }

    /// Inverse of [`BodyState::to_vector`]. Errors on a non-finite entry.
    pub fn from_vector(v: &[f64; BODY_DOF]) -> Result<Self> {
        ensure_finite("body state vector", v)?;
        let mut joint_angles = [[0.0; 2]; Keypart::COUNT - 1];
        for (i, a) in joint_angles.iter_mut().enumerate() {
            *a = [v[6 + 2 * i], v[7 + 2 * i]];
        }
        Ok(BodyState {
            torso_position: Vector3::new(v[0], v[1], v[2]),
            torso_rotation: Vector3::new(v[3], v[4], v[5]),
            joint_angles,
        })
    }

    /// Errors with [`HctError::NonFinite`] on any non-finite entry.
    pub fn validate(&self) -> Result<()> {
        ensure_finite("body state", &self.to_vector())
    }
}

pub use hct_geom::shape::Cylinder as CylinderPose;

/// Result of forward kinematics.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyPose {
    /// Each keypart's frame in the world (origin at its joint; the torso's at its centre).
    pub frames: [Isometry3<f64>; Keypart::COUNT],
    /// Each keypart's cylinder in the world.
    pub cylinders: [CylinderPose; Keypart::COUNT],
    /// Extension: the hands and feet (left hand, right hand, left foot, right foot), rigid
    /// on the lower limbs ([`Extremities`]).
    pub extremities: [CylinderPose; 4],
    /// Each keypoint's position in the world.
    pub keypoints: [Point3<f64>; Keypoint::COUNT],
    /// Extension: what joins the keypart cylinders, which the paper's model leaves out and
    /// a person's surface does not — the neck (from the head's joint to the head cylinder,
    /// rigid on the head) and the shoulder and pelvic girdles (across the shoulder and
    /// the hip joints, reaching a radius beyond each, rigid on the torso); radii from
    /// [`Extremities`]. Order and owners: [`BodyPose::CONNECTOR_PARTS`].
    pub connectors: [CylinderPose; 3],
}

impl BodyPose {
    /// The lower limb each of [`extremities`](Self::extremities) rides on (left forearm,
    /// right forearm, left shank, right shank).
    pub const EXTREMITY_LIMBS: [Keypart; 4] = [
        Keypart::LeftLowerArm,
        Keypart::RightLowerArm,
        Keypart::LeftLowerLeg,
        Keypart::RightLowerLeg,
    ];

    /// The keypart each of [`connectors`](Self::connectors) rides on and takes its padding
    /// from (neck: the head; shoulder and pelvic girdles: the torso).
    pub const CONNECTOR_PARTS: [Keypart; 3] = [Keypart::Head, Keypart::Torso, Keypart::Torso];

    /// The cylinder of one keypart.
    pub fn cylinder(&self, part: Keypart) -> &CylinderPose {
        &self.cylinders[part.index()]
    }

    /// Every cylinder of the body's envelope with the keypart that owns it (its padding
    /// and its velocity): the ten keyparts in [`Keypart::index`] order, then the hands and
    /// feet ([`extremities`](Self::extremities)), then the
    /// [`connectors`](Self::connectors) — 17 in all.
    pub fn envelope(&self) -> impl Iterator<Item = (CylinderPose, Keypart)> + '_ {
        self.cylinders
            .iter()
            .copied()
            .zip(Keypart::ALL)
            .chain(self.extremities.iter().copied().zip(Self::EXTREMITY_LIMBS))
            .chain(self.connectors.iter().copied().zip(Self::CONNECTOR_PARTS))
    }

    /// The envelope's cylinders that `part` owns ([`BodyPose::envelope`]).
    pub fn owned_by(&self, part: Keypart) -> impl Iterator<Item = CylinderPose> + '_ {
        self.envelope()
            .filter(move |(_, p)| *p == part)
            .map(|(c, _)| c)
    }

    /// The position of one keypoint.
    pub fn keypoint(&self, kp: Keypoint) -> Point3<f64> {
        self.keypoints[kp.index()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table1_order_is_a_tree_order() {
        for part in Keypart::ALL {
            if let Some(p) = part.parent() {
                assert!(p.index() < part.index());
                assert!(p.children().contains(&part));
            }
        }
        let dof: usize = Keypart::ALL.iter().map(|p| p.dof()).sum();
        assert_eq!(dof, BODY_DOF);
    }

    #[test]
    fn names_round_trip_and_unknown_is_an_error() {
        for k in Keypoint::ALL {
            assert_eq!(k.name().parse::<Keypoint>().unwrap(), k);
            assert_eq!(Keypoint::from_index(k.index()), Some(k));
            assert_eq!(k.mirrored().mirrored(), k);
        }
        for p in Keypart::ALL {
            assert_eq!(p.name().parse::<Keypart>().unwrap(), p);
        }
        assert!(matches!(
            "left_tail".parse::<Keypoint>(),
            Err(HctError::Unknown { .. })
        ));
        assert!(Keypoint::from_index(17).is_none());
        assert!(Keypart::from_index(10).is_none());
    }

    #[test]
    fn rest_pose_is_upright() {
        let model = BodyModel::default();
        let pose = model.forward_kinematics(&BodyState::default()).unwrap();
        let ls = pose.keypoint(Keypoint::LeftShoulder);
        let lw = pose.keypoint(Keypoint::LeftWrist);
        let la = pose.keypoint(Keypoint::LeftAnkle);
        assert!(ls.y > 0.0, "left is +y");
        assert!((lw.y - ls.y).abs() < 1e-12 && lw.z < ls.z);
        assert!(la.z < pose.keypoint(Keypoint::LeftHip).z);
        assert!(pose.keypoint(Keypoint::Nose).x > 0.0, "faces +x");
        assert!(pose.keypoint(Keypoint::Nose).z > ls.z);
        let arm =
            model.part(Keypart::LeftUpperArm).length + model.part(Keypart::LeftLowerArm).length;
        assert!(((ls - lw).norm() - arm).abs() < 1e-12);
    }

    #[test]
    fn connectors_span_the_joints_they_join_in_any_torso_pose() {
        let model = BodyModel::default();
        let state = BodyState {
            torso_rotation: Vector3::new(0.3, -0.5, 1.2),
            torso_position: Vector3::new(0.4, -0.2, 1.1),
            ..BodyState::default()
        };
        let pose = model.forward_kinematics(&state).unwrap();
        let [neck, shoulders, hips] = pose.connectors;
        // The neck runs from the head's joint to the head cylinder's base.
        assert!((neck.end() - pose.cylinder(Keypart::Head).base).norm() < 1e-12);
        let ex = model.extremities;
        for (girdle, (l, r), radius) in [
            (
                shoulders,
                (Keypoint::LeftShoulder, Keypoint::RightShoulder),
                ex.shoulder_radius,
            ),
            (hips, (Keypoint::LeftHip, Keypoint::RightHip), ex.hip_radius),
        ] {
            // Both joints on the axis, a radius inside either end.
            for k in [l, r] {
                let p = pose.keypoint(k);
                assert!((girdle.signed_distance(&p) + radius).abs() < 1e-12, "{k:?}");
            }
            let width = (pose.keypoint(r) - pose.keypoint(l)).norm();
            assert!((girdle.length - width - 2.0 * radius).abs() < 1e-12);
        }
        let owners: Vec<_> = pose.envelope().map(|(_, p)| p).collect();
        assert_eq!(owners.len(), 17);
        assert_eq!(owners[16], Keypart::Torso);
        assert_eq!(pose.owned_by(Keypart::Torso).count(), 3);
        assert_eq!(pose.owned_by(Keypart::LeftLowerArm).count(), 2);
        let mut bad = model.clone();
        bad.extremities.hip_radius = 0.0;
        assert!(bad.forward_kinematics(&state).is_err());
    }

    #[test]
    fn bad_model_and_state_are_errors() {
        let mut model = BodyModel::default();
        model.parts[3].radius = -1.0;
        assert!(matches!(
            model.forward_kinematics(&BodyState::default()),
            Err(HctError::InvalidSetting { .. })
        ));
        let mut s = BodyState::default();
        s.torso_position.x = f64::NAN;
        assert!(matches!(
            BodyModel::default().forward_kinematics(&s),
            Err(HctError::NonFinite { .. })
        ));
        assert!(s.set_angles(Keypart::Torso, [0.0, 0.0]).is_err());
        assert!(BodyModel::for_height(0.3).is_err());
        assert!(joint_angles_for_direction(
            Keypart::Head,
            &UnitQuaternion::identity(),
            &Vector3::zeros()
        )
        .is_err());
    }

    #[test]
    fn signed_distance_of_cylinder() {
        let c = CylinderPose {
            base: Point3::origin(),
            axis: Vector3::z_axis(),
            radius: 1.0,
            length: 2.0,
        };
        assert!((c.signed_distance(&Point3::new(0.0, 0.0, 1.0)) + 1.0).abs() < 1e-12);
        assert!((c.signed_distance(&Point3::new(3.0, 0.0, 1.0)) - 2.0).abs() < 1e-12);
        assert!((c.signed_distance(&Point3::new(0.0, 0.0, 5.0)) - 3.0).abs() < 1e-12);
        assert!((c.signed_distance(&Point3::new(4.0, 0.0, 6.0)) - 5.0).abs() < 1e-12);
    }
}
