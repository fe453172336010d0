//! The composed pipeline in one place: the stages' seams and drivers, re-exported from
//! where they live ([`keypoints::detector`](crate::keypoints::detector),
//! [`keypoints::estimator`](crate::keypoints::estimator), [`tree::sense`](crate::tree::sense)).
//!
//! | stage | trait | the paper's choice |
//! |---|---|---|
//! | 2D keypoints from a frame | [`KeypointDetector`] | HRNet heatmaps + [`HeatmapDetector`] |
//! | heatmaps from a frame | [`HeatmapModel`] | HRNet (an ONNX model: `hct-onnx`) |
//! | depth at a keypoint | [`DepthSampler`] | [`DiscMean`] (Eq. 6) |
//! | multi-camera fusion | [`KeypointFuser`] | [`ConfidenceWeightedFusion`] (Eq. 8–10) |
//! | keypoints of all cameras | [`KeypointEstimator`] | Algorithm 1, lines 1–13 |
//! | keyparts and the tree | [`sense_body_with`] | Algorithm 1, lines 14–28 |
//! | all of it, frames to a body | [`BodyPipeline`] | Algorithm 1 |

pub use crate::keypoints::detector::*;
pub use crate::keypoints::estimator::*;
pub use crate::tree::sense::*;

use hct_geom::shape::Capsule;

use crate::body::{BodyModel, BodyPose, BodyState};
use crate::depth::{DepthSampler, DiscMean};
use crate::error::Result;
use crate::fusion::{ConfidenceWeightedFusion, KeypointFuser};

/// Frames in, the body out, in one call: the detector on every camera, the keypoint
/// estimator, and the keypart stage ([`sense_body_with`]) with the estimator's own depth
/// sampler, the last estimate as the next frame's start (tracking), and the working memory
/// kept between frames.
///
/// The lifts are checked as [`BodySettings`] says (the limb-length gate
/// [`BodySettings::limb_length_gate`], the torso check, the face seen from behind, a
/// keypoint inside the torso): [`BodyFrame::keypoints`] holds the keypoints as checked when
/// a check dropped one, and the tree is fitted to those. `examples/user` runs one on the
/// simulated cell; the example below shows the pieces.
///
/// ```
/// use hct_core::pipeline::{BodyPipeline, BodySettings, KeypointEstimator, KeypointPipeline};
/// # use hct_core::heatmap::Detections2D;
/// # use hct_core::pipeline::{KeypointDetector, RgbdFrame};
/// # struct NoOne;
/// # impl KeypointDetector for NoOne {
/// #     fn detect(&mut self, _: usize, _: &RgbdFrame) -> hct_core::error::Result<Detections2D> {
/// #         Err(hct_core::error::HctError::Empty { what: "person" })
/// #     }
/// # }
/// let estimator = KeypointEstimator::new(
///     2,
///     Default::default(),
///     hct_core::depth::DiscMean::default(),
///     hct_core::fusion::ConfidenceWeightedFusion,
/// )?;
/// let mut pipeline = BodyPipeline::new(
///     KeypointPipeline::new(NoOne, estimator),
///     Default::default(),
///     BodySettings::default(),
/// )?;
/// // No frames of the two cameras: an error, not a panic.
/// assert!(pipeline.process(&[], &[]).is_err());
/// # Ok::<(), hct_core::error::HctError>(())
/// ```
pub struct BodyPipeline<D, S = DiscMean, F = ConfidenceWeightedFusion, P = ReportedPose> {
    /// The detector, the camera poses and the keypoint estimator.
    pub stages: KeypointPipeline<D, S, F, P>,
    /// The body model the tree is fitted with.
    pub model: BodyModel,
    /// The keypart stage's settings.
    pub settings: BodySettings,
    /// The state the next frame's tree starts from: the last estimate's (the rest pose
    /// until there is one; [`BodyPipeline::reset`] goes back to it).
    pub previous: BodyState,
    workspace: BodyWorkspace,
    last: Option<BodyFrame>,
    last_keypoints: Option<KeypointFrame>,
}

impl<D: KeypointDetector, S: DepthSampler, F: KeypointFuser, P: ViewPose> BodyPipeline<D, S, F, P> {
    /// A pipeline of these stages; errors on invalid settings ([`BodySettings::validate`]).
    pub fn new(
        stages: KeypointPipeline<D, S, F, P>,
        model: BodyModel,
        settings: BodySettings,
    ) -> Result<Self> {
        settings.validate()?;
        Ok(BodyPipeline {
            stages,
            model,
            settings,
            previous: BodyState::default(),
            workspace: BodyWorkspace::default(),
            last: None,
            last_keypoints: None,
        })
    }

    /// Detects, estimates and registers one frame of every camera (in the estimator's
    /// camera order); `robot` holds the arm's link envelopes, whose points are not the
    /// person's. The last estimate becomes the next frame's start.
    ///
    /// Errors as the stages do: a wrong number of frames, frames whose sizes disagree with
    /// their cameras, invalid settings.
    pub fn process(&mut self, frames: &[RgbdFrame], robot: &[Capsule]) -> Result<&BodyFrame> {
        // A frame that fails leaves no stale keypoints behind (its body is gone too).
        self.last_keypoints = None;
        let out = self.stages.process(frames)?;
        let views = out.views(frames);
        if let Some(last) = self.last.take() {
            self.workspace.recycle(last);
        }
        let frame = sense_body_with(
            &mut self.workspace,
            &BodyInput {
                model: &self.model,
                views: &views,
                keypoints: &out.keypoints,
                sampler: self.stages.estimator.sampler(),
                robot,
                previous: &self.previous,
            },
            &self.settings,
        )?;
        if let Some(est) = &frame.estimate {
            self.previous = est.state.clone();
        }
        self.last_keypoints = Some(out.keypoints);
        Ok(self.last.insert(frame))
    }

    /// The last frame's body: its keypart cylinders and keypoints (`None` before the
    /// first estimate, or when the last frame had none).
    pub fn pose(&self) -> Option<&BodyPose> {
        self.last
            .as_ref()
            .and_then(|f| f.estimate.as_ref())
            .map(|e| &e.pose)
    }

    /// The last frame's fused keypoints as the tree saw them: as checked when a check
    /// dropped a lift ([`BodyFrame::keypoints`]), the estimator's otherwise.
    pub fn keypoints(&self) -> Option<&KeypointFrame> {
        self.last
            .as_ref()
            .and_then(|f| f.keypoints.as_ref())
            .or(self.last_keypoints.as_ref())
    }

    /// Forgets the tracked state (a new sequence): the next frame starts from the rest pose,
    /// and the estimator's presence windows start empty.
    pub fn reset(&mut self) {
        self.stages.estimator.reset();
        self.previous = BodyState::default();
        self.last = None;
        self.last_keypoints = None;
    }
}
