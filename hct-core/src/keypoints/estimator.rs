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
    /// Occluded lifts corrected by triangulation (`None`: Eq. 7 as written).
    triangulation: Option<TriangulationSettings>,
}

/// Extension (issue 14): settings of the correction of occluded lifts by triangulation
/// ([`KeypointEstimator::with_triangulation`]).
///
/// A keypoint hidden behind the body in one camera is still detected where it projects
/// (the network guesses it from the limb around it), but the depth under that pixel is the
/// occluder's: Eq. 7 lifts it onto the occluder's surface, tens of centimetres in front of
/// the joint (a wrist reaching forward, seen from behind, lands on the back). When two or
/// more cameras detect the keypoint, their rays through the detected pixels meet at the
/// joint whether or not it is hidden; where they meet consistently, a lift that lies well
/// in front of the meeting point is the occluder's, and the meeting point replaces it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TriangulationSettings {
    /// A ray farther than this from the rays' least-squares meeting point makes them
    /// inconsistent (a swapped or misplaced detection): nothing is corrected, metres.
    pub max_ray_distance: f64,
    /// The least angle between the rays, radians: nearly parallel rays meet anywhere along
    /// them.
    pub min_angle: f64,
    /// The meeting point may lie at most this far in front of the surface a camera sees at
    /// the detected pixel (it would be in the free space that camera looks through, so the
    /// detections are wrong): metres, for the depth noise.
    pub free_space_margin: f64,
    /// A lift this far or more in front of the meeting point, along the camera's depth, is
    /// taken as the occluder's and replaced, metres.
    pub occlusion_margin: f64,
    /// The least detection confidence of a ray (also at least the estimator's lift gate).
    pub min_confidence: f64,
}

impl Default for TriangulationSettings {
    fn default() -> Self {
        TriangulationSettings {
            max_ray_distance: 0.04,
            min_angle: 20f64.to_radians(),
            free_space_margin: 0.06,
            occlusion_margin: 0.08,
            min_confidence: 0.1,
        }
    }
}

impl TriangulationSettings {
    /// Errors unless every length is finite and positive, the angle in `(0, π/2]` and the
    /// confidence in `[0, 1]`.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("triangulation.max_ray_distance", self.max_ray_distance),
            ("triangulation.free_space_margin", self.free_space_margin),
            ("triangulation.occlusion_margin", self.occlusion_margin),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(HctError::InvalidSetting {
                    name,
                    reason: format!("must be finite and > 0, got {v}"),
                });
            }
        }
        if !(self.min_angle > 0.0 && self.min_angle <= std::f64::consts::FRAC_PI_2) {
            return Err(HctError::InvalidSetting {
                name: "triangulation.min_angle",
                reason: format!("must be in (0, π/2], got {}", self.min_angle),
            });
        }
        if !(0.0..=1.0).contains(&self.min_confidence) {
            return Err(HctError::InvalidSetting {
                name: "triangulation.min_confidence",
                reason: format!("must be in [0, 1], got {}", self.min_confidence),
            });
        }
        Ok(())
    }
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
            triangulation: None,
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

    /// Extension (issue 14): correct occluded lifts by triangulating the cameras' rays
    /// ([`TriangulationSettings`]); `None` (the default) is Eq. 7 as written. Errors on
    /// settings that do not validate.
    pub fn with_triangulation(mut self, settings: Option<TriangulationSettings>) -> Result<Self> {
        if let Some(s) = &settings {
            s.validate()?;
        }
        self.triangulation = settings;
        Ok(self)
    }

    /// The triangulation settings (see [`KeypointEstimator::with_triangulation`]).
    pub fn triangulation(&self) -> Option<&TriangulationSettings> {
        self.triangulation.as_ref()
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

    /// The fuser (Eq. 9–10's stage).
    pub fn fuser(&self) -> &F {
        &self.fuser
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
        if let Some(tri) = &self.triangulation {
            let gate = tri.min_confidence.max(self.min_lift_confidence);
            for kp in Keypoint::ALL {
                correct_occluded_lift(kp, views, &mut cameras, tri, gate)?;
            }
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

/// [`TriangulationSettings`]' correction of one keypoint's lifts, in place: the rays of the
/// cameras that detect it inside the image with at least `gate` confidence this frame —
/// whether or not their sliding window (Eq. 5) holds it present: a hidden keypoint's
/// confidence is low on average, and the geometry decides here — are met by least squares
/// (weighted by confidence); where at least two meet at a wide enough angle, within
/// `max_ray_distance` of each, in front of every camera and not in the free space before
/// any camera's measured surface, each lift at least `occlusion_margin` nearer its camera
/// than the meeting point, and each of those cameras' missing lifts, becomes the meeting
/// point (so the keypoint is fused there). Returns how many lifts were replaced or added;
/// errors when `cameras` and `views` differ in length.
pub fn correct_occluded_lift(
    kp: Keypoint,
    views: &[CameraView<'_>],
    cameras: &mut [CameraKeypoints],
    settings: &TriangulationSettings,
    gate: f64,
) -> Result<usize> {
    use nalgebra::{Matrix3, Vector3};
    if cameras.len() != views.len() {
        return Err(HctError::DimensionMismatch {
            what: "camera keypoints vs views",
            expected: views.len(),
            got: cameras.len(),
        });
    }
    let k = kp.index();
    let mut rays: Vec<(usize, Point3<f64>, Vector3<f64>, f64)> = Vec::new();
    for (i, view) in views.iter().enumerate() {
        let det = view.detections.get(kp);
        if !(det.confidence >= gate
            && det.confidence > 0.0
            && view.camera.intrinsics().contains(&det.pixel))
        {
            continue;
        }
        let origin = view.camera.center();
        let far = view.camera.back_project_world(&det.pixel, 1.0)?;
        let Some(dir) = (far - origin).try_normalize(1e-12) else {
            continue;
        };
        rays.push((i, origin, dir, det.confidence));
    }
    if rays.len() < 2 {
        return Ok(0);
    }
    let (mut a, mut b, mut spread_of) = (Matrix3::zeros(), Vector3::zeros(), Matrix3::zeros());
    for (_, o, d, w) in &rays {
        let p = Matrix3::identity() - d * d.transpose();
        a += *w * p;
        b += *w * (p * o.coords);
        spread_of += p;
    }
    if !(a.iter().chain(b.iter()).all(|v| v.is_finite())) {
        return Ok(0);
    }
    // The rays' spread, unweighted (a confident ray beside a doubtful one is still two
    // directions): two unit rays at an angle θ give `Σ(I − d dᵀ)/n` a least eigenvalue of
    // (1 − |cos θ|)/2; below that of `min_angle` the meeting point is ill-defined along them.
    let spread = (1.0 - settings.min_angle.cos()) * 0.5;
    let Some(eigen) = nalgebra::SymmetricEigen::try_new(spread_of / rays.len() as f64, 1e-12, 64)
    else {
        return Ok(0);
    };
    let least = eigen
        .eigenvalues
        .iter()
        .fold(f64::INFINITY, |m, &e| m.min(e));
    if least < spread {
        return Ok(0);
    }
    let Some(x) = a.lu().solve(&b).map(Point3::from) else {
        return Ok(0);
    };
    for (i, o, d, _) in &rays {
        let v = x - o;
        let along = v.dot(d);
        if !(along > 0.0 && (v - d * along).norm() <= settings.max_ray_distance) {
            return Ok(0);
        }
        if let Some(depth) = cameras[*i].depth[k] {
            if views[*i].camera.world_to_camera(&x).z < depth - settings.free_space_margin {
                return Ok(0);
            }
        }
    }
    let mut replaced = 0;
    for (i, ..) in &rays {
        let xc = views[*i].camera.world_to_camera(&x);
        match cameras[*i].lifted[k].as_mut() {
            Some(lift) if xc.z - lift.z >= settings.occlusion_margin => {
                *lift = xc;
                replaced += 1;
            }
            Some(_) => {}
            None => {
                cameras[*i].lifted[k] = Some(xc);
                replaced += 1;
            }
        }
    }
    Ok(replaced)
}

/// Eq. 11's `c_(j)`: the largest confidence among the keypart's keypoints.
pub fn keypart_confidence(detections: &Detections2D, part: Keypart) -> f64 {
    part.keypoints()
        .iter()
        .map(|&k| detections.get(k).confidence)
        .fold(0.0, f64::max)
}

/// The seam between the detector and the estimator: the pose each camera is seen from this
/// frame. The paper trusts the reported pose (the encoders, the calibration:
/// [`ReportedPose`]); [`PointingRefinement`](crate::pointing::PointingRefinement) corrects
/// it against the cell's static geometry first.
pub trait ViewPose {
    /// Per frame, the camera to use instead of its reported `frame.camera` (`None`: the
    /// reported one; a shorter list leaves the rest reported). A camera it cannot place
    /// keeps its reported pose: a refinement is optional, never a failed frame.
    fn cameras(&mut self, frames: &[RgbdFrame]) -> Vec<Option<Camera>>;
}

/// Every camera as reported (the paper's).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReportedPose;

impl ViewPose for ReportedPose {
    fn cameras(&mut self, _: &[RgbdFrame]) -> Vec<Option<Camera>> {
        Vec::new()
    }
}

/// `None` trusts the reported poses; `Some` asks the pose stage it holds.
impl<P: ViewPose> ViewPose for Option<P> {
    fn cameras(&mut self, frames: &[RgbdFrame]) -> Vec<Option<Camera>> {
        self.as_mut().map_or_else(Vec::new, |p| p.cameras(frames))
    }
}

/// A detector in front of an estimator, with the camera poses between them: frames in,
/// fused keypoints out.
#[derive(Debug, Clone)]
pub struct KeypointPipeline<D, S = DiscMean, F = ConfidenceWeightedFusion, P = ReportedPose> {
    /// The 2D detector, shared by all cameras.
    pub detector: D,
    /// The estimator.
    pub estimator: KeypointEstimator<S, F>,
    /// The pose each camera is seen from (the reported one by default).
    pub pose: P,
}

/// What [`KeypointPipeline::process`] gives for one frame of every camera.
#[derive(Debug, Clone)]
pub struct KeypointOutput {
    /// Per camera, the 2D detections.
    pub detections: Vec<Detections2D>,
    /// Per camera, the pose stage's camera (`None`: the frame's reported one).
    pub cameras: Vec<Option<Camera>>,
    /// The fused keypoints.
    pub keypoints: KeypointFrame,
    /// Seconds the detector took over all cameras (a network's share of the latency).
    pub detector_seconds: f64,
}

impl KeypointOutput {
    /// The views the estimator saw: each frame's depth and detections, from the pose
    /// stage's camera where it gave one (pairs up to the shorter list, as
    /// [`camera_views`]).
    pub fn views<'a>(&'a self, frames: &'a [RgbdFrame]) -> Vec<CameraView<'a>> {
        posed_views(frames, &self.detections, &self.cameras)
    }
}

/// [`camera_views`] with `cameras[i]` in place of frame `i`'s reported camera where given.
fn posed_views<'a>(
    frames: &'a [RgbdFrame],
    detections: &'a [Detections2D],
    cameras: &'a [Option<Camera>],
) -> Vec<CameraView<'a>> {
    frames
        .iter()
        .zip(detections)
        .enumerate()
        .map(|(i, (f, d))| CameraView {
            camera: cameras.get(i).and_then(Option::as_ref).unwrap_or(&f.camera),
            depth: &f.depth,
            detections: d,
        })
        .collect()
}

impl<D: KeypointDetector, S: DepthSampler, F: KeypointFuser> KeypointPipeline<D, S, F> {
    /// The detector and the estimator, the cameras as reported.
    pub fn new(detector: D, estimator: KeypointEstimator<S, F>) -> Self {
        KeypointPipeline {
            detector,
            estimator,
            pose: ReportedPose,
        }
    }
}

impl<D: KeypointDetector, S: DepthSampler, F: KeypointFuser, P: ViewPose>
    KeypointPipeline<D, S, F, P>
{
    /// The same stages with `pose` placing the cameras.
    pub fn with_pose<Q: ViewPose>(self, pose: Q) -> KeypointPipeline<D, S, F, Q> {
        KeypointPipeline {
            detector: self.detector,
            estimator: self.estimator,
            pose,
        }
    }

    /// Runs the detector on every frame, the pose stage, then the estimator on the views
    /// from the cameras it gave. Errors as the detector and the estimator do.
    pub fn process(&mut self, frames: &[RgbdFrame]) -> Result<KeypointOutput> {
        let t0 = std::time::Instant::now();
        let detections = frames
            .iter()
            .enumerate()
            .map(|(i, f)| self.detector.detect(i, f))
            .collect::<Result<Vec<_>>>()?;
        let detector_seconds = t0.elapsed().as_secs_f64();
        let cameras = self.pose.cameras(frames);
        let keypoints = self
            .estimator
            .estimate(&posed_views(frames, &detections, &cameras))?;
        Ok(KeypointOutput {
            detections,
            cameras,
            keypoints,
            detector_seconds,
        })
    }
}

/// Each frame's camera and depth with its detections, as the estimator and the keypart
/// stage take them (pairs up to the shorter list).
pub fn camera_views<'a>(
    frames: &'a [RgbdFrame],
    detections: &'a [Detections2D],
) -> Vec<CameraView<'a>> {
    posed_views(frames, detections, &[])
}
