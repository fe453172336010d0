//! The composed pipeline in one place: the stages' seams and drivers, re-exported from
//! where they live ([`keypoints::detector`](crate::keypoints::detector),
//! [`keypoints::estimator`](crate::keypoints::estimator), [`tree::sense`](crate::tree::sense)).
//!
//! | stage | trait | the paper's choice |
//! |---|---|---|
//! | 2D keypoints from a frame | [`KeypointDetector`] | HRNet heatmaps + [`HeatmapDetector`] |
//! | heatmaps from a frame | [`HeatmapModel`] | HRNet (an ONNX model: `hct-onnx`) |
//! | depth at a keypoint | [`DepthSampler`](crate::depth::DepthSampler) | [`DiscMean`](crate::depth::DiscMean) (Eq. 6) |
//! | multi-camera fusion | [`KeypointFuser`](crate::fusion::KeypointFuser) | [`ConfidenceWeightedFusion`](crate::fusion::ConfidenceWeightedFusion) (Eq. 8–10) |
//! | keypoints of all cameras | [`KeypointEstimator`] | Algorithm 1, lines 1–13 |
//! | keyparts and the tree | [`sense_body_with`] | Algorithm 1, lines 14–28 |

pub use crate::keypoints::detector::*;
pub use crate::keypoints::estimator::*;
pub use crate::tree::sense::*;
