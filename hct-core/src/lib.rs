//! # hct-core
//!
//! The perception core of **hct** (hierarchically connected tree): the COCO-17 body model and
//! its 24-DOF tree of cylinder keyparts, and the estimation of that body from RGB-D frames
//! seen by several cameras, after Ying, Huang & Dong, *Multi-View Active Sensing for
//! Human-Robot Interaction via Hierarchically Connected Tree*. Geometry, the robot and the
//! camera hardware are `hct-geom`'s, re-exported here at their usual paths.
//!
//! The folders follow Algorithm 1 and the layers go one way (each uses only those above it):
//!
//! | module | paper |
//! |---|---|
//! | [`body`] | section 3.1, Table 1: keypoints, keyparts, the tree, body model, forward kinematics |
//! | [`keypoints`] | section 4.2, lines 1–13: [`heatmap`] (Eq. 2–4), [`presence`] (Eq. 5, 11), [`depth`] (Eq. 6), lift (Eq. 7), [`fusion`] (Eq. 8–10), the detector seam and the estimator |
//! | [`keyparts`] | sections 3.3, 4.3, lines 14–21: masks (Eq. 12–13), label images and clouds, [`cloud`] preprocessing, [`icp`] (Eq. 1) |
//! | [`tree`] | section 4.1, lines 22–28: supplementation, hierarchical estimation with joint constraints and limits, the keypart stage of a frame |
//! | [`pipeline`] | the stages' seams and drivers in one place |
//! | `synth` (feature `synth`) | seeded synthetic frames for examples, tests and benches |
//! | [`camera`], [`mount`], [`robot`], [`shape`], [`query`], [`fit`], [`mesh`], [`math`], [`rng`], [`error`] | hct-geom's modules, re-exported |
//!
//! Equation numbers follow the paper's LaTeX source order; `spec/equations.md` maps each to
//! its function and property test, and gives the issues' numbering (one higher) beside it.
//!
//! ```
//! use hct_core::{pipeline::{CameraView, KeypointEstimator}, synth};
//! let mut rng = hct_core::rng::SplitMix64::new(1);
//! let cameras = synth::camera_rig(2)?;
//! let pose = synth::default_pose(&synth::random_person(&mut rng))?;
//! let depth: Vec<_> = cameras.iter().map(|c| synth::render_depth(c, &pose, 0.0)).collect::<Result<_, _>>()?;
//! let dets: Vec<_> = cameras.iter().map(|c| synth::detections(c, &pose, 0.9, 0.5, &mut rng)).collect::<Result<_, _>>()?;
//! let mut est = KeypointEstimator::paper(2)?;
//! let views: Vec<_> = (0..2).map(|i| CameraView { camera: &cameras[i], depth: &depth[i], detections: &dets[i] }).collect();
//! let mut frame = est.estimate(&views)?;
//! for _ in 0..4 { frame = est.estimate(&views)?; } // fill the presence window
//! assert!(frame.fused[0].is_some(), "the nose is seen");
//! # Ok::<(), hct_core::HctError>(())
//! ```

pub mod body;
pub mod keyparts;
pub mod keypoints;
pub mod pipeline;
#[cfg(feature = "synth")]
pub mod synth;
pub mod tree;

pub use hct_geom::{camera, error, fit, math, mesh, mount, query, rng, robot, shape};
pub use keyparts::{cloud, icp};
pub use keypoints::{depth, fusion, heatmap, pointing, presence};

/// The former home of the capsule and its queries, re-exported from hct-geom
/// ([`shape`], [`query`], [`fit`]).
pub mod geometry {
    pub use hct_geom::fit::{fit_capsule, fit_capsules};
    pub use hct_geom::query::segment_segment_distance;
    pub use hct_geom::shape::Capsule;
}

/// The former home of the keypart masks, label images and cloud extraction, re-exported from
/// [`keyparts::masks`] and [`keyparts::labels`].
pub mod keypart {
    pub use crate::keyparts::labels::*;
    pub use crate::keyparts::masks::*;
}

pub use error::{HctError, Result};

/// The types a program composing a pipeline reaches for, in one `use`:
///
/// ```
/// use hct_core::prelude::*;
/// let model = BodyModel::default();
/// let pose = model.forward_kinematics(&BodyState::default())?;
/// assert_eq!(pose.cylinders.len(), Keypart::COUNT);
/// let _fuse: &dyn KeypointFuser = &ConfidenceWeightedFusion;
/// # Ok::<(), HctError>(())
/// ```
pub mod prelude {
    pub use crate::body::{BodyModel, BodyPose, BodyState, CylinderPose, Keypart, Keypoint};
    pub use crate::camera::{Camera, Intrinsics};
    pub use crate::depth::{DepthImage, DepthSampler, DiscMean, DiscMedian};
    pub use crate::error::{HctError, Result};
    pub use crate::fusion::{
        ConfidenceWeightedFusion, FusedKeypoint, KeypointFuser, KeypointObservation,
    };
    pub use crate::heatmap::{Detections2D, Keypoint2D};
    pub use crate::pipeline::{
        sense_body, sense_body_with, BodyFrame, BodyInput, BodySettings, BodyWorkspace, CameraView,
        HeatmapDetector, HeatmapModel, KeypointDetector, KeypointEstimator, KeypointFrame,
    };
    pub use crate::tree::{NodeStatus, PartStatus, TreeEstimate};
}
