//! Keypoint state estimation (Algorithm 1, lines 1–13; section 4.2): presence (Eq. 5, and
//! Eq. 11 for keyparts), the depth slice (Eq. 6), the lift (Eq. 7) and multi-camera fusion
//! (Eq. 8–10), composed from their stages.
//!
//! | stage | trait | the paper's choice |
//! |---|---|---|
//! | 2D keypoints from a frame | [`KeypointDetector`] | HRNet heatmaps + [`HeatmapDetector`](super::detector::HeatmapDetector) |
//! | heatmaps from a frame | [`HeatmapModel`](super::detector::HeatmapModel) | HRNet (an ONNX model: `hct-onnx`) |
//! | depth at a keypoint | [`DepthSampler`] | [`DiscMean`] (Eq. 6) |
//! | presence | [`PresenceWindow`] | Eq. 5 |
//! | multi-camera fusion | [`KeypointFuser`] | [`ConfidenceWeightedFusion`] (Eq. 8–10) |
//!
//! [`KeypointEstimator`] runs presence, depth slice, lift and fusion for a set of cameras;
//! [`KeypointPipeline`] puts a detector in front of it.

use nalgebra::Point3;

use super::detector::{KeypointDetector, RgbdFrame};
use crate::body::{Keypart, Keypoint};
use crate::keypoints::depth::{DepthImage, DepthSampler, DiscMean};
use crate::keypoints::fusion::{
    ConfidenceWeightedFusion, FusedKeypoint, KeypointFuser, KeypointObservation,
};
use crate::keypoints::heatmap::Detections2D;
use crate::keypoints::presence::{presence_decision, PresenceSettings, PresenceWindow};
use hct_geom::camera::Camera;
use hct_geom::error::{HctError, Result};

/// One camera's input to the estimator.
#[derive(Debug, Clone, Copy)]
pub struct CameraView<'a> {
    /// The camera at capture time.
    pub camera: &'a Camera,
    /// Its depth image (the camera's image size).
    pub depth: &'a DepthImage,
    /// Its 2D detections.
    pub detections: &'a Detections2D,
}

/// What the estimator knows of one camera this frame.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraKeypoints {
    /// Eq. 5's weighted score per keypoint.
    pub scores: [f64; Keypoint::COUNT],
    /// `E_k = 1`: the keypoint is in `K_i`.
    pub present: [bool; Keypoint::COUNT],
    /// Eq. 6's depth where present and a valid depth was found.
    pub depth: [Option<f64>; Keypoint::COUNT],
    /// Eq. 7's camera-frame point where the depth was found.
    pub lifted: [Option<Point3<f64>>; Keypoint::COUNT],
    /// Eq. 11's weighted score per keypart (window over `c_(j) = max_{k ∈ K_(j)} c_k`).
    pub part_scores: [f64; Keypart::COUNT],
    /// `E_j = 1`: the keypart is present in this camera's view.
    pub part_present: [bool; Keypart::COUNT],
}

/// The estimator's output for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct KeypointFrame {
    /// Per camera, in the order the views were given.
    pub cameras: Vec<CameraKeypoints>,
    /// Fused keypoints; `None` for a keypoint no camera could lift (not in `K_E`).
    pub fused: [Option<FusedKeypoint>; Keypoint::COUNT],
}

impl KeypointFrame {
    /// The set `K_E` of existing keypoints.
    pub fn existing(&self) -> impl Iterator<Item = (Keypoint, &FusedKeypoint)> {
        Keypoint::ALL
            .iter()
            .zip(&self.fused)
            .filter_map(|(&k, f)| f.as_ref().map(|f| (k, f)))
    }

    /// The fused positions `p̄*_k` (`None` outside `K_E`).
    pub fn fused_positions(&self) -> [Option<Point3<f64>>; Keypoint::COUNT] {
        self.fused.map(|f| f.map(|f| f.position))
    }
}

/// Presence, depth slice, lift and fusion for a fixed set of cameras (Algorithm 1,
/// lines 1–13 after the detector).
#[derive(Debug, Clone)]
pub struct KeypointEstimator<S = DiscMean, F = ConfidenceWeightedFusion> {
    sampler: S,
    fuser: F,
    cameras: usize,
    /// `cameras × 17` windows, camera-major.
    windows: Vec<PresenceWindow>,
    /// `cameras × 10` keypart windows (Eq. 11), camera-major.
    part_windows: Vec<PresenceWindow>,
    scratch: Vec<KeypointObservation>,
    /// Per keypoint, how far behind the visible surface it lies, metres (0: Eq. 7 as written).
    surface_depths: [f64; Keypoint::COUNT],
    /// The least confidence of this frame's detection at which a present keypoint is lifted.
    min_lift_confidence: f64,
}

impl KeypointEstimator {
    /// The paper's stages with default settings for `cameras` cameras.
    pub fn paper(cameras: usize) -> Result<Self> {
        Self::new(
            cameras,
            PresenceSettings::default(),
            DiscMean::default(),
            ConfidenceWeightedFusion,
        )
    }
}

impl<S: DepthSampler, F: KeypointFuser> KeypointEstimator<S, F> {
    /// An estimator for `cameras` cameras (at least one) with the given stages.
    pub fn new(cameras: usize, presence: PresenceSettings, sampler: S, fuser: F) -> Result<Self> {
        if cameras == 0 {
            return Err(HctError::Empty { what: "camera set" });
        }
        let window = PresenceWindow::new(presence)?;
        Ok(KeypointEstimator {
            sampler,
            fuser,
            cameras,
            part_windows: vec![window.clone(); cameras * Keypart::COUNT],
            windows: vec![window; cameras * Keypoint::COUNT],
            scratch: Vec::with_capacity(cameras),
            surface_depths: [0.0; Keypoint::COUNT],
            min_lift_confidence: 0.0,
        })
    }

    /// Extension (issue 14): a keypoint the sliding window holds present (Eq. 5) is lifted
    /// in a camera only where this frame's detection has at least `confidence`. The window
    /// keeps a keypoint that has just left the image or been hidden present for a few
    /// frames, and the detector still reports *a* pixel for it — the heatmap's noise peak,
    /// which the depth slice lifts onto whatever lies there (measured: ears lifted 0.4 and
    /// 3.7 m off at confidence 0.03–0.05, which then folded the head 50°). A keypoint not
    /// lifted in any camera is not fused, so the masks take it from the prior instead
    /// ([`mask_keypoints_with_prior`](crate::keyparts::masks::mask_keypoints_with_prior)).
    /// 0 (the default) is the paper's lift. Errors on a confidence outside `[0, 1]`.
    pub fn with_min_lift_confidence(mut self, confidence: f64) -> Result<Self> {
        if !(0.0..=1.0).contains(&confidence) {
            return Err(HctError::InvalidSetting {
                name: "min_lift_confidence",
                reason: format!("must be in [0, 1], got {confidence}"),
            });
        }
        self.min_lift_confidence = confidence;
        Ok(self)
    }

    /// The least detection confidence at which a present keypoint is lifted (see
    /// [`KeypointEstimator::with_min_lift_confidence`]).
    pub fn min_lift_confidence(&self) -> f64 {
        self.min_lift_confidence
    }

    /// Extension (issue 14): lift each keypoint `depths[k]` metres beyond the surface the
    /// depth slice reads, along its viewing ray. A keypoint of the body model is a joint
    /// centre inside a limb, the depth under it is the limb's near surface, so Eq. 7 as
    /// written lifts every joint about a limb radius towards the camera
    /// ([`BodyModel::keypoint_surface_depths`](crate::body::BodyModel::keypoint_surface_depths)
    /// gives those radii). All zeros (the default) is the paper's lift. Errors on a negative
    /// or non-finite depth.
    pub fn with_surface_depths(mut self, depths: [f64; Keypoint::COUNT]) -> Result<Self> {
        if let Some(d) = depths.iter().find(|d| !(d.is_finite() && **d >= 0.0)) {
            return Err(HctError::InvalidSetting {
                name: "surface_depths",
                reason: format!("every depth must be finite and >= 0, got {d}"),
            });
        }
        self.surface_depths = depths;
        Ok(self)
    }

    /// The depths behind the surface at which keypoints are lifted (see
    /// [`KeypointEstimator::with_surface_depths`]).
    pub fn surface_depths(&self) -> &[f64; Keypoint::COUNT] {
        &self.surface_depths
    }

    /// The depth sampler (Eq. 6's stage).
    pub fn sampler(&self) -> &S {
        &self.sampler
    }

    /// Number of cameras.
    pub fn cameras(&self) -> usize {
        self.cameras
    }

    /// The presence window of one keypart in one camera (`None` for an unknown camera).
    pub fn part_window(&self, camera: usize, part: Keypart) -> Option<&PresenceWindow> {
        (camera < self.cameras).then(|| &self.part_windows[camera * Keypart::COUNT + part.index()])
    }

    /// The presence window of one keypoint in one camera (`None` for an unknown camera).
    pub fn window(&self, camera: usize, kp: Keypoint) -> Option<&PresenceWindow> {
        (camera < self.cameras).then(|| &self.windows[camera * Keypoint::COUNT + kp.index()])
    }

    /// Forgets all history (a new sequence).
    pub fn reset(&mut self) {
        self.windows.iter_mut().for_each(PresenceWindow::reset);
        self.part_windows.iter_mut().for_each(PresenceWindow::reset);
    }

    /// Processes one synchronised frame: `views[i]` is camera `i`.
    ///
    /// Errors, without touching the presence history, when the number of views differs from
    /// the estimator's cameras or a depth image's size differs from its camera's.
    pub fn estimate(&mut self, views: &[CameraView<'_>]) -> Result<KeypointFrame> {
        if views.len() != self.cameras {
            return Err(HctError::DimensionMismatch {
                what: "camera views",
                expected: self.cameras,
                got: views.len(),
            });
        }
        for v in views {
            let k = v.camera.intrinsics();
            if v.depth.width() != k.width || v.depth.height() != k.height {
                return Err(HctError::DimensionMismatch {
                    what: "depth image size (width·height)",
                    expected: k.width as usize * k.height as usize,
                    got: v.depth.width() as usize * v.depth.height() as usize,
                });
            }
        }

        let mut cameras = Vec::with_capacity(views.len());
        for (i, view) in views.iter().enumerate() {
            let mut ck = CameraKeypoints {
                scores: [0.0; Keypoint::COUNT],
                present: [false; Keypoint::COUNT],
                depth: [None; Keypoint::COUNT],
                lifted: [None; Keypoint::COUNT],
                part_scores: [0.0; Keypart::COUNT],
                part_present: [false; Keypart::COUNT],
            };
            for part in Keypart::ALL {
                let window = &mut self.part_windows[i * Keypart::COUNT + part.index()];
                window.push(keypart_confidence(view.detections, part))?;
                let score = window.score();
                ck.part_scores[part.index()] = score;
                ck.part_present[part.index()] = presence_decision(score, window.settings().alpha);
            }
            for kp in Keypoint::ALL {
                let det = view.detections.get(kp);
                let window = &mut self.windows[i * Keypoint::COUNT + kp.index()];
                // Detections2D guarantees c ∈ [0, 1], so this cannot fail.
                window.push(det.confidence)?;
                let score = window.score();
                ck.scores[kp.index()] = score;
                let present = presence_decision(score, window.settings().alpha);
                ck.present[kp.index()] = present;
                if !present
                    || det.confidence < self.min_lift_confidence
                    || !view.camera.intrinsics().contains(&det.pixel)
                {
                    continue;
                }
                if let Some(d) = self.sampler.sample(view.depth, &det.pixel)? {
                    ck.depth[kp.index()] = Some(d);
                    let surface = view.camera.back_project(&det.pixel, d)?;
                    let behind = self.surface_depths[kp.index()];
                    let lifted = if behind > 0.0 {
                        // d > 0 (a valid depth), so the ray's length is positive.
                        surface + surface.coords.normalize() * behind
                    } else {
                        surface
                    };
                    ck.lifted[kp.index()] = Some(lifted);
                }
            }
            cameras.push(ck);
        }

        let mut fused = [None; Keypoint::COUNT];
        for kp in Keypoint::ALL {
            self.scratch.clear();
            for (i, (view, ck)) in views.iter().zip(&cameras).enumerate() {
                if let Some(p) = ck.lifted[kp.index()] {
                    self.scratch.push(KeypointObservation {
                        camera: i,
                        position: view.camera.camera_to_world(&p),
                        confidence: view.detections.get(kp).confidence,
                    });
                }
            }
            fused[kp.index()] = self.fuser.fuse(&self.scratch)?;
        }
        Ok(KeypointFrame { cameras, fused })
    }
}

/// Eq. 11's `c_(j)`: the largest confidence among the keypart's keypoints.
pub fn keypart_confidence(detections: &Detections2D, part: Keypart) -> f64 {
    part.keypoints()
        .iter()
        .map(|&k| detections.get(k).confidence)
        .fold(0.0, f64::max)
}

/// A detector in front of an estimator: frames in, fused keypoints out.
#[derive(Debug, Clone)]
pub struct KeypointPipeline<D, S = DiscMean, F = ConfidenceWeightedFusion> {
    /// The 2D detector, shared by all cameras.
    pub detector: D,
    /// The estimator.
    pub estimator: KeypointEstimator<S, F>,
}

impl<D: KeypointDetector, S: DepthSampler, F: KeypointFuser> KeypointPipeline<D, S, F> {
    /// Runs the detector on every frame, then the estimator. Returns the detections too.
    pub fn process(&mut self, frames: &[RgbdFrame]) -> Result<(Vec<Detections2D>, KeypointFrame)> {
        let detections = frames
            .iter()
            .enumerate()
            .map(|(i, f)| self.detector.detect(i, f))
            .collect::<Result<Vec<_>>>()?;
        let views: Vec<CameraView<'_>> = frames
            .iter()
            .zip(&detections)
            .map(|(f, d)| CameraView {
                camera: &f.camera,
                depth: &f.depth,
                detections: d,
            })
            .collect();
        let keypoints = self.estimator.estimate(&views)?;
        Ok((detections, keypoints))
    }
}
