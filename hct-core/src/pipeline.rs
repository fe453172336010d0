//! Composable stages of the keypoint pipeline (Algorithm 1, lines 1–13) and their default
//! composition.
//!
//! | stage | trait | the paper's choice |
//! |---|---|---|
//! | 2D keypoints from a frame | [`KeypointDetector`] | HRNet heatmaps + [`HeatmapDetector`] |
//! | heatmaps from a frame | [`HeatmapModel`] | HRNet (an ONNX model, hct's later `ort` detector) |
//! | depth at a keypoint | [`DepthSampler`] | [`DiscMean`] (Eq. 6) |
//! | presence | [`PresenceWindow`] | Eq. 5 |
//! | multi-camera fusion | [`KeypointFuser`] | [`ConfidenceWeightedFusion`] (Eq. 8–10) |
//!
//! [`KeypointEstimator`] runs presence, depth slice, lift and fusion for a set of cameras;
//! [`KeypointPipeline`] puts a detector in front of it.

use nalgebra::Point3;

use crate::body::{Keypart, Keypoint};
use crate::camera::Camera;
use crate::depth::{DepthImage, DepthSampler, DiscMean};
use crate::error::{HctError, Result};
use crate::fusion::{ConfidenceWeightedFusion, FusedKeypoint, KeypointFuser, KeypointObservation};
use crate::heatmap::{decode_heatmaps, CropTransform, DecodeSettings, Detections2D, Heatmaps};
use crate::presence::{presence_decision, PresenceSettings, PresenceWindow};

/// An 8-bit RGB image, row-major, 3 bytes a pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct ColorImage {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl ColorImage {
    /// Wraps `data` (length `3 · width · height`). Errors on an empty or mis-sized image.
    pub fn new(width: u32, height: u32, data: Vec<u8>) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(HctError::Empty {
                what: "colour image",
            });
        }
        let expected = 3 * width as usize * height as usize;
        if data.len() != expected {
            return Err(HctError::DimensionMismatch {
                what: "colour image buffer",
                expected,
                got: data.len(),
            });
        }
        Ok(ColorImage {
            width,
            height,
            data,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The RGB bytes.
    pub fn data(&self) -> &[u8] {
        &self.data
    }
}

/// What one RGB-D camera delivers for one frame, with the camera's pose at capture time.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbdFrame {
    /// The camera, posed where it was when the frame was captured.
    pub camera: Camera,
    /// The colour image, if rendered (a simulated detector may not need one).
    pub color: Option<ColorImage>,
    /// The depth image aligned to the colour image, metres.
    pub depth: DepthImage,
    /// Capture time, seconds.
    pub timestamp: f64,
}

/// Finds the 17 COCO keypoints in one camera's frame.
pub trait KeypointDetector {
    /// 2D detections for `frame`, seen by camera number `camera`.
    fn detect(&mut self, camera: usize, frame: &RgbdFrame) -> Result<Detections2D>;
}

/// A network that turns a frame into COCO-17 heatmaps of a crop, with the crop's transform
/// from heatmap coordinates to image pixels.
pub trait HeatmapModel {
    /// Heatmaps for `frame` from camera number `camera`.
    fn infer(&mut self, camera: usize, frame: &RgbdFrame) -> Result<(Heatmaps, CropTransform)>;
}

/// A [`KeypointDetector`] that decodes a [`HeatmapModel`]'s heatmaps (Eq. 2–3).
#[derive(Debug, Clone)]
pub struct HeatmapDetector<M> {
    /// The network.
    pub model: M,
    /// Decoding settings.
    pub decode: DecodeSettings,
}

impl<M: HeatmapModel> KeypointDetector for HeatmapDetector<M> {
    fn detect(&mut self, camera: usize, frame: &RgbdFrame) -> Result<Detections2D> {
        let (heatmaps, crop) = self.model.infer(camera, frame)?;
        decode_heatmaps(&heatmaps, &crop, &self.decode)
    }
}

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
        })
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
                if !present || !view.camera.intrinsics().contains(&det.pixel) {
                    continue;
                }
                if let Some(d) = self.sampler.sample(view.depth, &det.pixel)? {
                    ck.depth[kp.index()] = Some(d);
                    ck.lifted[kp.index()] = Some(view.camera.back_project(&det.pixel, d)?);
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

/// Settings of the keypart stage ([`sense_body`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BodySettings {
    /// Voxel, pass-through, clustering and robot-removal settings.
    pub preprocess: crate::cloud::PreprocessSettings,
    /// Hierarchical estimation settings.
    pub tree: crate::tree::TreeSettings,
    /// Depth pass-through at extraction, metres (D435: 0.2–10 m; default `(0.2, 6.0)`).
    pub depth_range: Option<(f64, f64)>,
    /// Extension: mask keypoints that are neither fused nor detected with at least this
    /// confidence come from the previous estimate instead of the detector's guess
    /// ([`mask_keypoints_with_prior`](crate::keypart::mask_keypoints_with_prior)); `None`
    /// keeps the paper's Eq. 12 as written.
    pub prior_below_confidence: Option<f64>,
}

/// The keypart stage's output for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyFrame {
    /// Per camera, its label image.
    pub labels: Vec<crate::keypart::LabelImage>,
    /// Keypart clouds after preprocessing (what registration saw).
    pub clouds: crate::keypart::KeypartClouds,
    /// `E_j = 1` in at least one camera.
    pub observed: [bool; Keypart::COUNT],
    /// The tree estimate, `None` when the torso could not be placed.
    pub estimate: Option<crate::tree::TreeEstimate>,
}

/// Algorithm 1, lines 14–28: mask keypoints and trapezoids per camera (Eq. 12–13), label
/// images in depth order, cloud extraction, preprocessing (voxel, pass-through, robot
/// removal, the keypart's Euclidean cluster) and hierarchical estimation of the tree.
///
/// `views` and `keypoints` are the same frame's keypoint-stage input and output;
/// `robot` holds the robot's link envelopes at its current joint state (already padded, or
/// padded here by `preprocess.robot_padding`).
///
/// Allocates its working memory afresh; a loop over frames should keep a [`BodyWorkspace`]
/// and call [`sense_body_with`].
pub fn sense_body<S: DepthSampler>(
    model: &crate::body::BodyModel,
    views: &[CameraView<'_>],
    keypoints: &KeypointFrame,
    sampler: &S,
    robot: &[crate::geometry::Capsule],
    previous: &crate::body::BodyState,
    settings: &BodySettings,
) -> Result<BodyFrame> {
    sense_body_with(
        &mut BodyWorkspace::default(),
        model,
        views,
        keypoints,
        sampler,
        robot,
        previous,
        settings,
    )
}

/// Working memory of the keypart stage (raw keypart clouds, the voxel filter's and the
/// clustering's buffers), kept from frame to frame so a steady stream of frames does not
/// allocate, and free, megabytes each frame. Holds no state that changes a result.
#[derive(Debug, Default)]
pub struct BodyWorkspace {
    raw: crate::keypart::KeypartClouds,
    voxels: Vec<Point3<f64>>,
    scratch: crate::cloud::CloudScratch,
}

/// [`sense_body`] with its working memory in `workspace`.
#[allow(clippy::too_many_arguments)]
pub fn sense_body_with<S: DepthSampler>(
    workspace: &mut BodyWorkspace,
    model: &crate::body::BodyModel,
    views: &[CameraView<'_>],
    keypoints: &KeypointFrame,
    sampler: &S,
    robot: &[crate::geometry::Capsule],
    previous: &crate::body::BodyState,
    settings: &BodySettings,
) -> Result<BodyFrame> {
    use crate::cloud::{euclidean_clusters_with, select_cluster, voxel_filter_with};
    use crate::keypart::{
        extract_clouds, mask_keypoints_with_prior, trapezoid, KeypartClouds, LabelImage,
    };
    settings.preprocess.validate()?;
    if views.len() != keypoints.cameras.len() {
        return Err(HctError::DimensionMismatch {
            what: "camera views vs keypoint frame",
            expected: keypoints.cameras.len(),
            got: views.len(),
        });
    }
    let depth_range = settings.depth_range.unwrap_or((0.2, 6.0));
    let prior = match settings.prior_below_confidence {
        Some(_) => Some(model.forward_kinematics(previous)?.keypoints),
        None => None,
    };
    let BodyWorkspace {
        raw,
        voxels: pts,
        scratch,
    } = workspace;
    raw.clear();
    let mut labels = Vec::with_capacity(views.len());
    let mut observed = [false; Keypart::COUNT];
    for (view, ck) in views.iter().zip(&keypoints.cameras) {
        let kps = mask_keypoints_with_prior(
            view.camera,
            view.detections,
            &keypoints.fused,
            prior.as_ref(),
            settings.prior_below_confidence.unwrap_or(0.0),
        );
        let mut traps = Vec::new();
        for part in Keypart::ALL {
            if !ck.part_present[part.index()] {
                continue;
            }
            observed[part.index()] = true;
            if let Some(t) = trapezoid(part, view.camera, model, &kps, view.depth, sampler)? {
                traps.push(t);
            }
        }
        let k = view.camera.intrinsics();
        let img = LabelImage::draw(k.width, k.height, &traps)?;
        extract_clouds(view.camera, view.depth, &img, depth_range, raw)?;
        labels.push(img);
    }
    let pre = &settings.preprocess;
    let padded: Vec<_> = robot.iter().map(|c| c.padded(pre.robot_padding)).collect();
    let fused_at = |k: Keypoint| keypoints.fused[k.index()].map(|f| f.position);
    let mut clouds = KeypartClouds::default();
    for part in Keypart::ALL {
        voxel_filter_with(raw.get(part), pre.voxel, scratch, pts)?;
        // `pass_through` and `remove_robot` in place, in one pass.
        pts.retain(|p| pre.workspace.contains(p) && !padded.iter().any(|c| c.contains(p)));
        let clusters =
            euclidean_clusters_with(pts, pre.cluster_tolerance, pre.min_cluster, scratch)?;
        let ends: Vec<_> = part
            .keypoints()
            .iter()
            .filter_map(|&k| fused_at(k))
            .collect();
        let axis = match ends.as_slice() {
            [] => None,
            [a, rest @ ..] => {
                let b = rest.last().copied().unwrap_or(*a);
                crate::geometry::Capsule::new(*a, b, model.part(part).radius + pre.axis_reach).ok()
            }
        };
        let chosen: Option<&[usize]> = match &axis {
            Some(axis) => select_cluster(pts, &clusters, axis),
            None => clusters.first().map(Vec::as_slice),
        };
        clouds.clouds[part.index()] =
            chosen.map_or_else(Vec::new, |c| c.iter().map(|&i| pts[i]).collect());
    }
    let fused: [Option<Point3<f64>>; Keypoint::COUNT] =
        keypoints.fused.map(|f| f.map(|f| f.position));
    let estimate =
        crate::tree::estimate_tree(model, &fused, &clouds, &observed, previous, &settings.tree)?;
    Ok(BodyFrame {
        labels,
        clouds,
        observed,
        estimate,
    })
}
