//! Extension (issue 14): the person before the presence window confirms them.
//!
//! The sliding window of Eq. 5 holds a keypoint present only after several frames of
//! confidence, so a person walking into the cell is, for a few frames, seen by the detector
//! but by no keypart: the tree has no torso to place and nothing was estimated before to
//! hold. Measured on the paper's scene 3 with one camera: 2 % of the frames with the person
//! in the workspace had no estimate at all, the camera detecting 1–5 of their keypoints.
//! A safety system cannot report nobody there. [`tentative_estimate`] places the body model
//! standing on the floor at this frame's confident detections, lifted at their depth, and
//! pads every keypart by [`TentativeSettings::padding`]: where a person whose keypoints are
//! there can be, not an estimate of their pose (every keypart is reported
//! [`PartStatus::Absent`]).

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::body::{BodyModel, BodyState, Keypart, Keypoint};
use crate::keyparts::cloud::PreprocessSettings;
use crate::keypoints::depth::DepthSampler;
use crate::keypoints::estimator::CameraView;
use crate::tree::{BodyJointLimits, NodeStatus, PartOutcome, PartStatus, TreeEstimate};
use hct_geom::error::{HctError, Result};

/// Settings of [`tentative_estimate`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TentativeSettings {
    /// A detection is a sighting when this frame's confidence is at least this (in
    /// `[0, 1]`; default 0.5: the detector's guesses for hidden keypoints sit lower).
    pub min_confidence: f64,
    /// The padding of every keypart, metres (default 0.35: the sightings fix where the
    /// person is to about a shoulder's width and say nothing of their pose; a walking
    /// person's hands swing about 0.3 m off the model's hanging arms).
    pub padding: f64,
    /// The floor's height in the world, metres: the model stands on it (default 0).
    pub floor: f64,
}

impl Default for TentativeSettings {
    fn default() -> Self {
        TentativeSettings {
            min_confidence: 0.5,
            padding: 0.35,
            floor: 0.0,
        }
    }
}

impl TentativeSettings {
    /// Errors on a confidence outside `[0, 1]`, a negative or non-finite padding, or a
    /// non-finite floor.
    pub fn validate(&self) -> Result<()> {
        if !(0.0..=1.0).contains(&self.min_confidence) {
            return Err(HctError::InvalidSetting {
                name: "tentative.min_confidence",
                reason: format!("must be in [0, 1], got {}", self.min_confidence),
            });
        }
        if !(self.padding.is_finite() && self.padding >= 0.0) {
            return Err(HctError::InvalidSetting {
                name: "tentative.padding",
                reason: format!("must be finite and >= 0, got {}", self.padding),
            });
        }
        if !self.floor.is_finite() {
            return Err(HctError::InvalidSetting {
                name: "tentative.floor",
                reason: format!("must be finite, got {}", self.floor),
            });
        }
        Ok(())
    }
}

/// One lifted sighting: which keypoint, where in the world, seen by which camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sighting {
    /// The keypoint detected.
    pub keypoint: Keypoint,
    /// Its lift at the sampled depth, world frame.
    pub position: Point3<f64>,
    /// The camera that saw it.
    pub camera: usize,
}

/// This frame's detections with at least `min_confidence`, inside their image, lifted at
/// the depth `sampler` reads under them, and kept where `preprocess` keeps a cloud point:
/// inside its workspace box, off the robot's links (`robot`, grown by its robot padding) and
/// off its background boxes. Whatever the presence windows say.
///
/// Errors on bad settings or a non-finite pixel.
pub fn sightings<S: DepthSampler>(
    views: &[CameraView<'_>],
    sampler: &S,
    robot: &[hct_geom::shape::Capsule],
    preprocess: &PreprocessSettings,
    min_confidence: f64,
) -> Result<Vec<Sighting>> {
    preprocess.validate()?;
    let links: Vec<_> = robot
        .iter()
        .map(|c| c.padded(preprocess.robot_padding))
        .collect();
    let mut out = Vec::new();
    for (i, view) in views.iter().enumerate() {
        for kp in Keypoint::ALL {
            let det = view.detections.get(kp);
            if det.confidence < min_confidence || !view.camera.intrinsics().contains(&det.pixel) {
                continue;
            }
            let Some(d) = sampler.sample(view.depth, &det.pixel)? else {
                continue;
            };
            let p = view.camera.back_project_world(&det.pixel, d)?;
            let kept = preprocess.workspace.contains(&p)
                && !links.iter().any(|c| c.contains(&p))
                && !preprocess
                    .background
                    .iter()
                    .any(|b| b.near(&p, preprocess.background_padding));
            if kept {
                out.push(Sighting {
                    keypoint: kp,
                    position: p,
                    camera: i,
                });
            }
        }
    }
    Ok(out)
}

/// The tentative body at `sightings` (see the module docs), `None` without any.
///
/// The model stands upright on [`TentativeSettings::floor`], arms hanging. It faces along
/// `(L − R) × z` where a left and a right shoulder (or hip) were sighted, otherwise towards
/// the first camera that sighted anything (`camera_positions[i]` is camera `i`'s centre);
/// horizontally it is placed where its keypoints fit the sightings best (their mean
/// offset). From there the sightings, one mean point per keypoint, move it as a frame's
/// fused keypoints do ([`predict_state`](crate::tree::predict_state): the torso from
/// sighted shoulders and hips, each limb aimed at its sighted end, the rest as it stands).
/// Every keypart is padded by [`TentativeSettings::padding`] and reported
/// [`PartStatus::Absent`] with its node [`NodeStatus::Absent`].
///
/// Errors on bad settings, a sighting or camera position that is not finite, or a camera
/// index without a position.
pub fn tentative_estimate(
    model: &BodyModel,
    sightings: &[Sighting],
    camera_positions: &[Point3<f64>],
    limits: &BodyJointLimits,
    settings: &TentativeSettings,
) -> Result<Option<TreeEstimate>> {
    settings.validate()?;
    let Some(first) = sightings.first() else {
        return Ok(None);
    };
    for s in sightings {
        if !s.position.coords.iter().all(|x| x.is_finite()) {
            return Err(HctError::NonFinite {
                what: "tentative sighting",
            });
        }
    }
    let Some(eye) = camera_positions.get(first.camera) else {
        return Err(HctError::DimensionMismatch {
            what: "camera positions",
            expected: first.camera + 1,
            got: camera_positions.len(),
        });
    };
    if !eye.coords.iter().all(|x| x.is_finite()) {
        return Err(HctError::NonFinite {
            what: "tentative camera position",
        });
    }
    let mean_of = |k: Keypoint| -> Option<Point3<f64>> {
        let v: Vec<_> = sightings.iter().filter(|s| s.keypoint == k).collect();
        (!v.is_empty()).then(|| {
            Point3::from(v.iter().map(|s| s.position.coords).sum::<Vector3<f64>>() / v.len() as f64)
        })
    };
    let pairs = [
        (Keypoint::LeftShoulder, Keypoint::RightShoulder),
        (Keypoint::LeftHip, Keypoint::RightHip),
    ];
    let across = pairs.iter().find_map(|&(l, r)| {
        let d = mean_of(l)? - mean_of(r)?;
        let f = d.cross(&Vector3::z());
        (f.x.hypot(f.y) > 1e-3).then_some(f)
    });
    let centroid = Point3::from(
        sightings
            .iter()
            .map(|s| s.position.coords)
            .sum::<Vector3<f64>>()
            / sightings.len() as f64,
    );
    let facing = across.unwrap_or(eye - centroid);
    let yaw = if facing.x.hypot(facing.y) > 1e-9 {
        facing.y.atan2(facing.x)
    } else {
        0.0
    };
    let mut state = BodyState {
        torso_rotation: Vector3::new(0.0, 0.0, yaw),
        ..BodyState::default()
    };
    let at_origin = model.forward_kinematics(&state)?;
    let lowest = at_origin
        .cylinders
        .iter()
        .chain(at_origin.extremities.iter())
        .flat_map(|c| [c.base.z, c.end().z])
        .fold(f64::INFINITY, f64::min);
    let offset = sightings
        .iter()
        .map(|s| s.position.coords - at_origin.keypoint(s.keypoint).coords)
        .sum::<Vector3<f64>>()
        / sightings.len() as f64;
    state.torso_position = Vector3::new(offset.x, offset.y, settings.floor - lowest);
    // From the standing body, what the sightings imply as a frame's fused keypoints do
    // (the torso from sighted shoulders and hips, each limb aimed at its sighted end): a
    // person working at a table reaches 0.5 m forward of hanging arms.
    let sighted: [Option<Point3<f64>>; Keypoint::COUNT] =
        std::array::from_fn(|k| mean_of(Keypoint::ALL[k]));
    let state = crate::tree::predict_state(model, &sighted, &state, limits)?;
    let pose = model.forward_kinematics(&state)?;
    let part = PartOutcome::without_registration(PartStatus::Absent, 0);
    Ok(Some(TreeEstimate {
        state,
        pose,
        nodes: [NodeStatus::Absent; Keypart::COUNT],
        parts: [part; Keypart::COUNT],
        padding: [settings.padding; Keypart::COUNT],
        limits: *limits,
    }))
}
