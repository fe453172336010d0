//! The keypart stage of one frame (Algorithm 1, lines 14–28): masks, label images and clouds
//! per camera, preprocessing per keypart, then the hierarchical tree.

use nalgebra::Point3;

use crate::body::{Keypart, Keypoint};
use crate::keypoints::depth::DepthSampler;
use crate::keypoints::estimator::{CameraView, KeypointFrame};
use hct_geom::error::{HctError, Result};

/// Settings of the keypart stage ([`sense_body`]). Loads from a file (JSON, TOML, YAML): a
/// field left out takes its default ([`BodySettings::default`]), an unknown one, at any
/// depth, is an error. An extension on by default (an `Option` that is `Some`) is switched
/// off by `null` in JSON or YAML; TOML has no null, so a TOML file can set such a field but
/// not switch it off. JSON has no infinity: an infinite σ (no prior, e.g.
/// [`RefineSettings::torso_roll_sigma`](crate::tree::refine::RefineSettings::torso_roll_sigma))
/// is written as `null` and cannot be read back; write a large finite value instead.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BodySettings {
    /// Voxel, pass-through, clustering and robot-removal settings.
    pub preprocess: crate::keyparts::cloud::PreprocessSettings,
    /// Hierarchical estimation settings.
    pub tree: crate::tree::TreeSettings,
    /// Depth pass-through at extraction, metres (D435: 0.2–10 m; default `(0.2, 6.0)`).
    pub depth_range: (f64, f64),
    /// Extension: mask keypoints that are neither fused nor detected with at least this
    /// confidence come from the previous estimate instead of the detector's guess
    /// ([`mask_keypoints_with_prior`](crate::keyparts::masks::mask_keypoints_with_prior)); `None`
    /// keeps the paper's Eq. 12 as written.
    pub prior_below_confidence: Option<f64>,
    /// Extension (issue 14): the joint refinement of all 24 DOF after the hierarchical pass
    /// ([`refine_state`](crate::tree::refine::refine_state)); `iterations = 0` turns it off.
    pub refine: crate::tree::refine::RefineSettings,
    /// The refinement's keypoint term per camera ray (`σ` across and along the ray apart)
    /// instead of per fused point. Default on.
    pub refine_rays: bool,
    /// Extension (issue 14): the torso turns (radians, about the vertical) tried as further
    /// starts of the refinement (the best-scored one is refined beside the hierarchical
    /// pass's where it scores below that one's start; empty: only that one; a turn that is
    /// not finite is skipped). Default `±0.5, ±1.0`.
    pub torso_turns: Vec<f64>,
    /// Extension (issue 14): with [`refine_rays`](Self::refine_rays), keypoints detected
    /// with at least this confidence but not lifted join the refinement as pixel rays
    /// ([`pixel_rays`](crate::tree::refine::pixel_rays)); `None`: not (nor a value that is
    /// not finite: no detection's confidence compares above NaN). Default 0.3.
    pub pixel_ray_confidence: Option<f64>,
    /// Extension (issue 14): an elbow, wrist, knee or ankle that no camera lifted but one
    /// detected (a pixel ray) starts the hierarchical pass, and the refinement's prior,
    /// where its ray meets the sphere about its parent keypoint, not in front of the surface
    /// seen at its pixel nor inside the predicted torso by more than
    /// [`inside_torso`](Self::inside_torso)
    /// ([`keypoints_on_rays`](crate::tree::ray_start::keypoints_on_rays)); `None`: such a
    /// limb starts at its last angles (a lower one straight).
    pub ray_start: Option<crate::tree::ray_start::RayStartSettings>,
    /// Extension (issue 14): elbows and wrists fused more than this many metres inside the
    /// predicted torso's cylinder are taken as unlifted ([`without_lifts_inside`]), and the
    /// ray starts place no limb end deeper than this; `None`: kept (and no such test). Default
    /// 0 (0.04 before the ray starts: a dropped lift now still places its keypoint).
    pub inside_torso: Option<f64>,
    /// Extension (issue 14): a camera's lift of an elbow, wrist, knee or ankle whose distance
    /// from its fused parent keypoint differs from the segment's length by more than this
    /// gate is dropped, and the keypoint fused again from the cameras left
    /// ([`without_implausible_lifts`]); `None`: kept. Default: 35 % of the length plus 3 cm.
    pub limb_length_gate: Option<LimbLengthGate>,
    /// Extension (issue 14): the nose and eye lifts of a camera that views the person from
    /// behind — its horizontal direction from the shoulders more than `acos(−behind)` from
    /// the torso's facing — are dropped ([`without_faces_seen_from_behind`]); `None`: kept.
    /// In `[-1, 1]`; default 0.5 (120°).
    pub face_from_behind: Option<f64>,
    /// Extension (issue 14): where a frame places no torso and nothing is held, the person
    /// the detector sees before the presence windows hold them
    /// ([`tentative_estimate`](crate::tree::tentative::tentative_estimate)); `None`: nobody.
    /// The keypart stage does not use it: the caller that holds estimates across frames
    /// decides when a tentative one is due.
    pub tentative: Option<crate::tree::tentative::TentativeSettings>,
}

impl BodySettings {
    /// Errors on the settings [`sense_body_with`] refuses: the preprocessing's
    /// ([`PreprocessSettings::validate`](crate::keyparts::cloud::PreprocessSettings::validate)),
    /// an `inside_torso` depth that is not finite and non-negative, the limb-length gate's,
    /// the face-from-behind threshold's and the ray starts'.
    pub fn validate(&self) -> Result<()> {
        self.preprocess.validate()?;
        let (near, far) = self.depth_range;
        if !(near.is_finite() && near >= 0.0 && near < far) {
            return Err(HctError::InvalidSetting {
                name: "depth_range",
                reason: format!("must be 0 <= near < far with near finite, got ({near}, {far})"),
            });
        }
        if let Some(d) = self.inside_torso.filter(|d| !(d.is_finite() && *d >= 0.0)) {
            return Err(HctError::InvalidSetting {
                name: "inside_torso",
                reason: format!("must be finite and >= 0, got {d}"),
            });
        }
        if let Some(g) = &self.limb_length_gate {
            g.validate()?;
        }
        if let Some(b) = self.face_from_behind {
            check_face_from_behind(b)?;
        }
        if let Some(rs) = &self.ray_start {
            rs.validate()?;
        }
        Ok(())
    }
}

/// The tolerance of [`without_implausible_lifts`]: a lift is plausible when its distance
/// from the parent keypoint is within `relative · L + absolute` of the segment length `L`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LimbLengthGate {
    /// The share of the segment's length allowed, in `[0, 1]`.
    pub relative: f64,
    /// Metres allowed on top (the lifts' noise), `>= 0`.
    pub absolute: f64,
    /// The face keypoints are tested too, against the fused shoulders (default true).
    #[serde(default = "default_face_gate")]
    pub face: bool,
    /// The torso keypoints are tested against each other first (default true; see
    /// [`without_implausible_lifts`]).
    #[serde(default = "default_torso_gate")]
    pub torso: bool,
}

fn default_face_gate() -> bool {
    true
}

fn default_torso_gate() -> bool {
    true
}

impl Default for LimbLengthGate {
    fn default() -> Self {
        LimbLengthGate {
            relative: 0.35,
            absolute: 0.03,
            face: default_face_gate(),
            torso: default_torso_gate(),
        }
    }
}

impl LimbLengthGate {
    /// Errors unless `relative` is in `[0, 1]` and `absolute` finite and `>= 0`.
    pub fn validate(&self) -> Result<()> {
        if !(0.0..=1.0).contains(&self.relative) {
            return Err(HctError::InvalidSetting {
                name: "limb_length_gate.relative",
                reason: format!("must be in [0, 1], got {}", self.relative),
            });
        }
        if !(self.absolute.is_finite() && self.absolute >= 0.0) {
            return Err(HctError::InvalidSetting {
                name: "limb_length_gate.absolute",
                reason: format!("must be finite and >= 0, got {}", self.absolute),
            });
        }
        Ok(())
    }

    /// The largest allowed `|d − L|` for a segment of length `length`.
    pub fn tolerance(&self, length: f64) -> f64 {
        self.relative * length + self.absolute
    }
}

impl Default for BodySettings {
    fn default() -> Self {
        BodySettings {
            preprocess: Default::default(),
            tree: Default::default(),
            depth_range: (0.2, 6.0),
            prior_below_confidence: None,
            refine: Default::default(),
            refine_rays: true,
            torso_turns: vec![-1.0, -0.5, 0.5, 1.0],
            pixel_ray_confidence: Some(0.3),
            ray_start: Some(Default::default()),
            inside_torso: Some(0.0),
            limb_length_gate: Some(LimbLengthGate::default()),
            face_from_behind: Some(0.5),
            tentative: Some(Default::default()),
        }
    }
}

/// The keypart stage's output for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyFrame {
    /// Per camera, its label image.
    pub labels: Vec<crate::keyparts::labels::LabelImage>,
    /// Keypart clouds after preprocessing (what registration saw).
    pub clouds: crate::keyparts::labels::KeypartClouds,
    /// `E_j = 1` in at least one camera.
    pub observed: [bool; Keypart::COUNT],
    /// The tree estimate, `None` when the torso could not be placed.
    pub estimate: Option<crate::tree::TreeEstimate>,
    /// Keypoints the stage took as neither fused nor lifted in any camera, whatever the
    /// keypoint frame says ([`BodySettings::inside_torso`], [`BodySettings::limb_length_gate`],
    /// [`BodySettings::face_from_behind`]). A keypoint that lost only some cameras' lifts
    /// stays fused and is not listed: a caller that uses the lifts after this stage (the
    /// padding's rays) takes [`BodyFrame::keypoints`].
    pub unlifted: Vec<Keypoint>,
    /// The keypoint frame the stage used, where its checks changed the one it was given
    /// (lifts dropped, keypoints fused again); `None`: the one given. A caller that uses the
    /// lifts after this stage (the padding's rays) takes this one.
    pub keypoints: Option<KeypointFrame>,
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
    input: &BodyInput<'_, S>,
    settings: &BodySettings,
) -> Result<BodyFrame> {
    sense_body_with(&mut BodyWorkspace::default(), input, settings)
}

/// What the keypart stage senses one frame from.
#[derive(Clone, Copy)]
pub struct BodyInput<'a, S> {
    /// The body model fitted.
    pub model: &'a crate::body::BodyModel,
    /// The cameras' views of the frame (the keypoint stage's input).
    pub views: &'a [CameraView<'a>],
    /// The frame's keypoints (the keypoint stage's output).
    pub keypoints: &'a KeypointFrame,
    /// The depth under a mask keypoint (Eq. 6).
    pub sampler: &'a S,
    /// The robot's link envelopes at its current joint state (already padded, or padded here
    /// by `preprocess.robot_padding`); their points are dropped.
    pub robot: &'a [hct_geom::shape::Capsule],
    /// The last estimate: the tree's start and the checks' reference.
    pub previous: &'a crate::body::BodyState,
}

/// Working memory of the keypart stage (raw keypart clouds, the voxel filter's and the
/// clustering's buffers), kept from frame to frame so a steady stream of frames does not
/// allocate, and free, megabytes each frame. Holds no state that changes a result.
#[derive(Debug, Default)]
pub struct BodyWorkspace {
    raw: crate::keyparts::labels::KeypartClouds,
    voxels: Vec<Point3<f64>>,
    scratch: crate::keyparts::cloud::CloudScratch,
    /// A handed-back frame's clouds and label images, whose buffers the next frame fills.
    spare_clouds: crate::keyparts::labels::KeypartClouds,
    spare_labels: Vec<crate::keyparts::labels::LabelImage>,
}

impl BodyWorkspace {
    /// Hands a frame's output back once the caller is done with it: the next
    /// [`sense_body_with`] fills its clouds' and label images' buffers instead of allocating
    /// new ones (a frame's output is a few hundred kilobytes; allocated and freed every
    /// frame, the allocator returns it to the system and faults it in again, measured at
    /// 5–7 % of the stage's time). Changes no result.
    pub fn recycle(&mut self, frame: BodyFrame) {
        self.spare_clouds = frame.clouds;
        self.spare_labels = frame.labels;
    }
}

/// [`sense_body`] with its working memory in `workspace`.
pub fn sense_body_with<S: DepthSampler>(
    workspace: &mut BodyWorkspace,
    input: &BodyInput<'_, S>,
    settings: &BodySettings,
) -> Result<BodyFrame> {
    settings.validate()?;
    check_views(input.views, input.keypoints)?;
    let model = input.model;
    let checked = check_keypoints(input, settings)?;
    let keypoints = checked.frame.as_ref().unwrap_or(input.keypoints);
    let mut predicted = checked.predicted;
    let BodyWorkspace {
        raw,
        voxels,
        scratch,
        spare_clouds,
        spare_labels,
    } = workspace;
    let (labels, observed) = label_and_extract(
        input,
        keypoints,
        &predicted,
        settings,
        std::mem::take(spare_labels),
        raw,
    )?;
    let mut clouds = std::mem::take(spare_clouds);
    keypart_clouds(
        model,
        keypoints,
        input.robot,
        &settings.preprocess,
        raw,
        voxels,
        scratch,
        &mut clouds,
    )?;
    // Detected, not lifted (from weak detections up): the hierarchical pass's starts for the
    // limb ends among them; the prediction (the refinement's prior) starts those limbs there
    // too.
    let tree_keypoints = match &settings.ray_start {
        Some(rs) => {
            let weak = crate::tree::refine::pixel_rays_open(
                input.views,
                keypoints,
                rs.min_confidence,
                &checked.open,
            );
            let placed = crate::tree::ray_start::keypoints_on_rays(
                model,
                &checked.fused_positions,
                &weak,
                &model.forward_kinematics(&predicted)?,
                rs.slack,
                settings.inside_torso.unwrap_or(f64::INFINITY),
            )?;
            if placed != checked.fused_positions {
                predicted = crate::tree::predict_state(
                    model,
                    &placed,
                    input.previous,
                    &settings.tree.limits,
                )?;
            }
            placed
        }
        None => checked.fused_positions,
    };
    let mut estimate = crate::tree::estimate_tree(
        model,
        &tree_keypoints,
        &clouds,
        &observed,
        input.previous,
        &settings.tree,
    )?;
    // The refinement and the padding see the clouds without the arms' points on the torso
    // and the lower limbs' on their upper segments, as the children were registered (here against
    // the final estimate; the chains' re-segmentation assigns pooled points by distance).
    if let Some(est) = estimate.as_ref() {
        let t = &settings.tree;
        if t.torso_band.is_some() || t.limb_band.is_some() {
            crate::tree::drop_parent_points(&mut clouds, &est.pose, t.torso_band, t.limb_band);
        }
    }
    if let Some(est) = estimate.as_mut().filter(|_| settings.refine.iterations > 0) {
        let sources = RefineSources {
            views: input.views,
            keypoints,
            open: &checked.open,
            clouds: &clouds,
            predicted: &predicted,
        };
        refine_estimate(model, est, &sources, settings)?;
    }
    if let Some(est) = estimate.as_mut() {
        legs_out_of_boxes(model, est, &settings.preprocess.background)?;
    }
    let original = input.keypoints;
    let unlifted = Keypoint::ALL
        .into_iter()
        .filter(|k| original.fused[k.index()].is_some() && keypoints.fused[k.index()].is_none())
        .collect();
    Ok(BodyFrame {
        labels,
        clouds,
        observed,
        estimate,
        unlifted,
        keypoints: checked.frame,
    })
}

/// The keypoint frame after the stage's checks, and what follows from it.
struct CheckedKeypoints {
    /// The frame with the implausible lifts dropped; `None`: the frame given passed.
    frame: Option<KeypointFrame>,
    /// Keypoints whose dropped lift lay beyond where the keypoint can be (the surface seen
    /// there is behind it: [`Checked::open`]).
    open: Vec<(usize, Keypoint)>,
    /// The checked frame's fused positions.
    fused_positions: [Option<Point3<f64>>; Keypoint::COUNT],
    /// The tree's state predicted from them and the last estimate.
    predicted: crate::body::BodyState,
}

/// Extensions (issue 14): an arm keypoint fused inside the torso was lifted onto it
/// ([`BodySettings::inside_torso`]); a limb keypoint lifted farther from (or nearer to) its
/// parent than the limb is long was lifted onto something else
/// ([`BodySettings::limb_length_gate`]); a face seen from behind was lifted onto the back of
/// the head ([`BodySettings::face_from_behind`]). Each check runs on the frame the ones
/// before it left.
fn check_keypoints<S>(
    input: &BodyInput<'_, S>,
    settings: &BodySettings,
) -> Result<CheckedKeypoints> {
    let (model, keypoints, previous) = (input.model, input.keypoints, input.previous);
    let mut fused_positions = keypoints.fused_positions();
    let mut predicted =
        crate::tree::predict_state(model, &fused_positions, previous, &settings.tree.limits)?;
    let mut checked: Option<KeypointFrame> = None;
    let mut open: Vec<(usize, Keypoint)> = Vec::new();
    if let Some(depth) = settings.inside_torso {
        let torso = *model
            .forward_kinematics(&predicted)?
            .cylinder(Keypart::Torso);
        checked = without_lifts_inside(keypoints, &torso, depth);
    }
    if let Some(gate) = &settings.limb_length_gate {
        let current = checked.as_ref().unwrap_or(keypoints);
        if let Some(k) = without_implausible_lifts(current, input.views, model, previous, gate)? {
            checked = Some(k.frame);
            open = k.open;
        }
    }
    if let Some(behind) = settings.face_from_behind {
        let current = checked.as_ref().unwrap_or(keypoints);
        if let Some(k) = without_faces_seen_from_behind(current, input.views, model, behind)? {
            checked = Some(k);
        }
    }
    if let Some(k) = &checked {
        fused_positions = k.fused_positions();
        predicted =
            crate::tree::predict_state(model, &fused_positions, previous, &settings.tree.limits)?;
    }
    Ok(CheckedKeypoints {
        frame: checked,
        open,
        fused_positions,
        predicted,
    })
}

/// Algorithm 1, lines 14–21, per camera: the mask keypoints (Eq. 12, the prediction
/// `predicted` standing in below [`BodySettings::prior_below_confidence`]), the trapezoids
/// (Eq. 13) of the keyparts present in the camera, the label image in depth order (into
/// `spare` images' buffers), and the labelled pixels' points appended to `raw`. Also which
/// keyparts are present in some camera (`E_j = 1`).
fn label_and_extract<S: DepthSampler>(
    input: &BodyInput<'_, S>,
    keypoints: &KeypointFrame,
    predicted: &crate::body::BodyState,
    settings: &BodySettings,
    spare: Vec<crate::keyparts::labels::LabelImage>,
    raw: &mut crate::keyparts::labels::KeypartClouds,
) -> Result<(
    Vec<crate::keyparts::labels::LabelImage>,
    [bool; Keypart::COUNT],
)> {
    use crate::keyparts::labels::{extract_clouds_strided, LabelImage};
    use crate::keyparts::masks::{mask_keypoints_with_prior, trapezoid};
    let model = input.model;
    let prior = match settings.prior_below_confidence {
        Some(_) => Some(model.forward_kinematics(predicted)?.keypoints),
        None => None,
    };
    raw.clear();
    let mut spare_images = spare.into_iter();
    let mut labels = Vec::with_capacity(input.views.len());
    let mut observed = [false; Keypart::COUNT];
    for (view, ck) in input.views.iter().zip(&keypoints.cameras) {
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
            if let Some(t) = trapezoid(part, view.camera, model, &kps, view.depth, input.sampler)? {
                traps.push(t);
            }
        }
        let k = view.camera.intrinsics();
        let img = LabelImage::draw_reusing(k.width, k.height, &traps, spare_images.next())?;
        let farthest = ck
            .lifted
            .iter()
            .flatten()
            .map(|p| p.z)
            .filter(|z| z.is_finite())
            .reduce(f64::max);
        extract_clouds_strided(
            view.camera,
            view.depth,
            &img,
            settings.depth_range,
            settings.preprocess.stride_for((k.fx, k.fy), farthest),
            raw,
        )?;
        labels.push(img);
    }
    Ok((labels, observed))
}

/// Algorithm 1, lines 22–26, per keypart: the raw cloud voxel-filtered, passed through the
/// workspace, without the robot's (padded) links and the background boxes, clustered, and
/// the cluster along the keypart's fused keypoints kept (the first cluster where it has
/// none) into `clouds`.
#[allow(clippy::too_many_arguments)]
fn keypart_clouds(
    model: &crate::body::BodyModel,
    keypoints: &KeypointFrame,
    robot: &[hct_geom::shape::Capsule],
    pre: &crate::keyparts::cloud::PreprocessSettings,
    raw: &crate::keyparts::labels::KeypartClouds,
    pts: &mut Vec<Point3<f64>>,
    scratch: &mut crate::keyparts::cloud::CloudScratch,
    clouds: &mut crate::keyparts::labels::KeypartClouds,
) -> Result<()> {
    use crate::keyparts::cloud::{euclidean_clusters_with, select_cluster, voxel_filter_with};
    // The padded links with their bounding boxes: most points are far from every link
    // and are let through by two comparisons per axis instead of a segment distance.
    let padded: Vec<_> = robot
        .iter()
        .map(|c| {
            let c = c.padded(pre.robot_padding);
            // (A nanometre more: a point on the capsule's surface is never let through by
            // rounding.)
            let r = nalgebra::Vector3::repeat(c.radius + 1e-9);
            (c.a.inf(&c.b) - r, c.a.sup(&c.b) + r, c)
        })
        .collect();
    let in_link = |p: &Point3<f64>| {
        padded
            .iter()
            .any(|(lo, hi, c)| (0..3).all(|i| p[i] >= lo[i] && p[i] <= hi[i]) && c.contains(p))
    };
    let fused_at = |k: Keypoint| keypoints.fused[k.index()].map(|f| f.position);
    for part in Keypart::ALL {
        voxel_filter_with(raw.get(part), pre.voxel, scratch, pts)?;
        // `pass_through`, `remove_robot` and the background boxes in place, in one pass.
        pts.retain(|p| {
            pre.workspace.contains(p)
                && !in_link(p)
                && !pre
                    .background
                    .iter()
                    .any(|b| b.near(p, pre.background_padding))
        });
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
                hct_geom::shape::Capsule::new(*a, b, model.part(part).radius + pre.axis_reach).ok()
            }
        };
        let chosen: Option<&[usize]> = match &axis {
            Some(axis) => select_cluster(pts, &clusters, axis),
            None => clusters.first().map(Vec::as_slice),
        };
        let out = &mut clouds.clouds[part.index()];
        out.clear();
        if let Some(c) = chosen {
            out.extend(c.iter().map(|&i| pts[i]));
        }
    }
    Ok(())
}

/// What the joint refinement fits the tree to.
struct RefineSources<'a> {
    views: &'a [CameraView<'a>],
    keypoints: &'a KeypointFrame,
    open: &'a [(usize, Keypoint)],
    clouds: &'a crate::keyparts::labels::KeypartClouds,
    predicted: &'a crate::body::BodyState,
}

/// Extension (issue 14): the joint refinement of all 24 DOF of `est` (its state and pose
/// replaced) against the clouds, the fused keypoints (per camera ray with
/// [`BodySettings::refine_rays`]), the detected-not-lifted keypoints' pixel rays and the
/// prediction. A torso seen from one side turns about its axis with little cost to its
/// cloud, and the shoulder or hip it hides is lifted onto whatever is in front of it: the
/// start may sit in the wrong turn. The starts with the torso turned by
/// [`BodySettings::torso_turns`] (limbs re-aimed along their world directions) are scored by
/// the refinement's cost, and the best one, where it scores below the hierarchical pass's
/// start, is refined too; the lower final cost wins. A turn that is not finite, or a start
/// that cannot be built, is skipped.
fn refine_estimate(
    model: &crate::body::BodyModel,
    est: &mut crate::tree::TreeEstimate,
    src: &RefineSources<'_>,
    settings: &BodySettings,
) -> Result<()> {
    let fused_with_confidence = src
        .keypoints
        .fused
        .map(|f| f.map(|f| (f.position, f.confidence)));
    let rays = if settings.refine_rays {
        crate::tree::refine::keypoint_rays(src.views, src.keypoints)
    } else {
        Vec::new()
    };
    let pixel_rays = match settings.pixel_ray_confidence {
        Some(c) if settings.refine_rays => {
            crate::tree::refine::pixel_rays_open(src.views, src.keypoints, c, src.open)
        }
        _ => Vec::new(),
    };
    let input = crate::tree::refine::RefineInput {
        rays: &rays,
        pixel_rays: &pixel_rays,
        keypoints: &fused_with_confidence,
        clouds: src.clouds,
        nodes: &est.nodes,
        prior: src.predicted,
    };
    let refine_from = |start: &crate::body::BodyState| {
        crate::tree::refine::refine_state(model, &input, start, &est.limits, &settings.refine)
    };
    let mut refined = refine_from(&est.state)?;
    let mut best_start: Option<(f64, crate::body::BodyState)> = None;
    for &turn in settings.torso_turns.iter().filter(|t| t.is_finite()) {
        let Ok(start) = crate::tree::refine::turned_torso(model, &est.state, &est.limits, turn)
        else {
            continue;
        };
        let cost =
            crate::tree::refine::refine_cost(model, &input, &start, &est.limits, &settings.refine)?;
        if best_start.as_ref().is_none_or(|(c, _)| cost < *c) {
            best_start = Some((cost, start));
        }
    }
    if let Some((cost, start)) = best_start {
        if cost < refined.cost.0 {
            let other = refine_from(&start)?;
            if other.cost.1 < refined.cost.1 {
                refined = other;
            }
        }
    }
    est.state = refined.state;
    est.pose = model.forward_kinematics(&est.state)?;
    Ok(())
}

/// Extension (issue 15): nobody is inside the cell's static geometry. A leg whose axis
/// passes through a background box was registered to someone else's points seen above it
/// (a withdrawing forearm over the table, under the leg's image mask): its registration is
/// discarded (status absent, padded as unregistered) and it is placed as an unseen leg is,
/// standing under its hip — unless standing puts it inside a box too (a knee up on the
/// table), where it keeps its registered pose, its status absent.
fn legs_out_of_boxes(
    model: &crate::body::BodyModel,
    est: &mut crate::tree::TreeEstimate,
    background: &[crate::keyparts::cloud::BackgroundBox],
) -> Result<()> {
    let through = |est: &crate::tree::TreeEstimate, leg: &[Keypart]| {
        leg.iter().any(|&p| {
            let c = est.pose.cylinder(p);
            background
                .iter()
                .any(|b| segment_meets_box(&c.base, &c.end(), b))
        })
    };
    for thigh in [Keypart::LeftUpperLeg, Keypart::RightUpperLeg] {
        let leg: Vec<Keypart> = [Some(thigh), crate::tree::shank_of(thigh)]
            .into_iter()
            .flatten()
            .collect();
        if through(est, &leg) {
            let mut stood = est.clone();
            crate::tree::stand_leg(model, &mut stood, thigh)?;
            if through(&stood, &leg) {
                for p in &leg {
                    est.parts[p.index()] = stood.parts[p.index()];
                }
            } else {
                *est = stood;
            }
        }
    }
    Ok(())
}

/// Extension (issue 14): `keypoints` without the cameras' lifts of a limb keypoint (elbow,
/// wrist, knee, ankle) that disagree with its segment's length, or `None` when there are
/// none. First (with [`LimbLengthGate::torso`]), a torso keypoint that is a wrong lift by
/// the torso's own rigid distances is dropped (`without_torso_outlier`), and the limbs are
/// judged against the torso keypoints as checked. A segment is rigid: its end keypoint lies `L` from its parent keypoint (`L` from
/// `model`). Each camera's lift farther from (or nearer to) the fused parent than `L` by
/// more than `gate`'s tolerance is dropped and the keypoint is fused again from the rest
/// (Eq. 9–10, the cameras' detection confidences as weights), or is neither fused nor
/// lifted when none is left — so the refinement takes its detections as pixel rays, behind
/// what the cameras saw (a dropped lift that lay beyond where the keypoint can be is listed
/// in [`Checked::open`]: the surface seen there is behind the keypoint). Where the fused
/// keypoint itself does not fit and its parent moved farther than it from `previous` (the
/// last estimate, both measured after the torso's own move), the parent is taken as the
/// wrong one instead: an elbow or knee is dropped, a shoulder or hip (the torso's) is left as it
/// is, and the segment's own keypoint is kept. Why: a hidden wrist is detected where it
/// projects but lifted onto whatever hides it (the back of the person seen from behind,
/// the upper arm, the wall past the forearm's edge), 0.3–0.7 m from the elbow it hangs
/// from. Upper limbs are tested before lower ones, and a keypoint whose parent is not fused
/// is kept. The face keypoints are tested last, against the fused shoulders (the head
/// turns about a joint rigid on the torso: a face keypoint lies within its distance from
/// that joint, give or take the shoulders' own distance from it, and the gate's
/// tolerance); without a fused shoulder, or without [`LimbLengthGate::face`], they are
/// kept.
pub fn without_implausible_lifts(
    keypoints: &KeypointFrame,
    views: &[CameraView<'_>],
    model: &crate::body::BodyModel,
    previous: &crate::body::BodyState,
    gate: &LimbLengthGate,
) -> Result<Option<Checked>> {
    gate.validate()?;
    check_views(views, keypoints)?;
    let rest = model.forward_kinematics(&crate::body::BodyState::default())?;
    let previous = model.forward_kinematics(previous)?;
    // A torso keypoint that does not fit the others first (`gate.torso`).
    let mut out = if gate.torso {
        without_torso_outlier(keypoints, views, &rest, gate)?
    } else {
        None
    };
    // How far the torso's fused keypoints (as checked) moved from the previous estimate's,
    // on average: a jump is measured after it, so that the first frame (the previous state
    // a rest pose at the origin) or a stale held estimate does not make every keypoint jump
    // alike.
    let torso_moved = {
        let checked = out.as_ref().unwrap_or(keypoints);
        let moved: Vec<_> = Keypart::Torso
            .keypoints()
            .iter()
            .filter_map(|k| checked.fused[k.index()].map(|f| f.position - previous.keypoint(*k)))
            .collect();
        if moved.is_empty() {
            nalgebra::Vector3::zeros()
        } else {
            moved.iter().sum::<nalgebra::Vector3<f64>>() / moved.len() as f64
        }
    };
    let mut open = Vec::new();
    // Upper limbs before lower ones: a wrist is judged against its elbow as checked.
    let mut limbs: Vec<Keypart> = Keypart::ALL
        .into_iter()
        .filter(|p| p.end_keypoint().is_some())
        .collect();
    limbs.sort_by_key(|p| p.depth());
    for part in limbs {
        let [parent, child] = part.keypoints() else {
            continue;
        };
        let frame = out.as_ref().unwrap_or(keypoints);
        let (Some(from), Some(fused)) = (
            frame.fused[parent.index()].map(|f| f.position),
            frame.fused[child.index()],
        ) else {
            continue;
        };
        let length = (rest.keypoint(*child) - rest.keypoint(*parent)).norm();
        let tolerance = gate.tolerance(length);
        let shell = Shell {
            centre: from,
            radius: length,
            tolerance,
        };
        // Either end may be the wrong one: the one that jumped farther from where the
        // previous estimate put it is (an elbow lifted onto the person's back can still lie
        // an upper arm's length from the shoulder; a hip lifted onto the table makes the
        // knee under it look misplaced). A wrong elbow or knee is dropped; a shoulder or
        // hip is the torso's and is left to its registration, its limb keypoint kept.
        let jump = |k: Keypoint, p: &Point3<f64>| (p - previous.keypoint(k) - torso_moved).norm();
        if !shell.holds(&fused.position) && jump(*parent, &from) > jump(*child, &fused.position) {
            if part.depth() > 1 {
                let frame = out.get_or_insert_with(|| keypoints.clone());
                frame.fused[parent.index()] = None;
                for c in &mut frame.cameras {
                    c.lifted[parent.index()] = None;
                }
            }
            continue;
        }
        if let Some(changed) = without_lifts_off_shell(frame, views, *child, &shell, &mut open)? {
            out = Some(changed);
        }
    }
    // The head is rigid too: a face keypoint lies `L = |k − J|` from the head's joint `J`
    // however the head turns, and the fused shoulders (their midpoint, or the one fused)
    // are rigid on the torso, `s` from `J`: a face keypoint lies within `L ± s` of them.
    // A nose lifted onto the wall behind the head (measured 2.25 m off, one camera) or an
    // ear onto the shoulder tilted the head to its limit.
    let frame = out.as_ref().unwrap_or(keypoints);
    let shoulders = [Keypoint::LeftShoulder, Keypoint::RightShoulder];
    let fused_shoulders: Vec<(Keypoint, Point3<f64>)> = shoulders
        .iter()
        .filter_map(|k| frame.fused[k.index()].map(|f| (*k, f.position)))
        .collect();
    let reference = match fused_shoulders.as_slice() {
        [(l, a), (r, b)] => Some((
            nalgebra::center(a, b),
            nalgebra::center(&rest.keypoint(*l), &rest.keypoint(*r)),
        )),
        [(k, a)] => Some((*a, rest.keypoint(*k))),
        _ => None,
    };
    if let Some((from, rest_from)) = reference.filter(|_| gate.face) {
        let joint = Point3::from(rest.frames[Keypart::Head.index()].translation.vector);
        let s = (rest_from - joint).norm();
        for &k in Keypart::Head.keypoints() {
            let frame = out.as_ref().unwrap_or(keypoints);
            let length = (rest.keypoint(k) - joint).norm();
            let shell = Shell {
                centre: from,
                radius: length,
                tolerance: gate.tolerance(length) + s,
            };
            if let Some(changed) = without_lifts_off_shell(frame, views, k, &shell, &mut open)? {
                out = Some(changed);
            }
        }
    }
    Ok(out.map(|frame| Checked { frame, open }))
}

/// Where a keypoint may lie: within `tolerance` of the sphere of `radius` about `centre`.
struct Shell {
    centre: Point3<f64>,
    radius: f64,
    tolerance: f64,
}

impl Shell {
    fn holds(&self, p: &Point3<f64>) -> bool {
        ((p - self.centre).norm() - self.radius).abs() <= self.tolerance
    }
}

/// Extension (issue 14): the torso is rigid, so its four keypoints keep their rest
/// distances from each other, give or take `gate`'s tolerance (which also covers the
/// difference a person's height makes). Of three or four fused torso keypoints, the one of
/// the largest summed misfit (each pair's distance error over its tolerance) is a wrong
/// lift when one of its pairs is off, every pair without it fits, and its sum exceeds the
/// runner-up's by a quarter of a tolerance — a far hip lifted onto the near thigh by a
/// camera at the side can still lie a hip width from the near hip, but not a diagonal
/// from the near shoulder. Its cameras' lifts off the others' shells are dropped and it is
/// fused again from the rest ([`without_lifts_where`]). `None` when no keypoint is
/// dropped; with two fused keypoints that disagree there is no telling which is wrong, and
/// both are kept.
fn without_torso_outlier(
    keypoints: &KeypointFrame,
    views: &[CameraView<'_>],
    rest: &crate::body::BodyPose,
    gate: &LimbLengthGate,
) -> Result<Option<KeypointFrame>> {
    let fused: Vec<(Keypoint, Point3<f64>)> = Keypart::Torso
        .keypoints()
        .iter()
        .filter_map(|&k| keypoints.fused[k.index()].map(|f| (k, f.position)))
        .collect();
    if fused.len() < 3 {
        return Ok(None);
    }
    let shell = |(a, pa): (Keypoint, Point3<f64>), b: Keypoint| {
        let radius = (rest.keypoint(a) - rest.keypoint(b)).norm();
        Shell {
            centre: pa,
            radius,
            tolerance: gate.tolerance(radius),
        }
    };
    // Each pair's misfit in units of its tolerance (above 1: the pair disagrees).
    let misfit = |x: (Keypoint, Point3<f64>), y: (Keypoint, Point3<f64>)| {
        let s = shell(x, y.0);
        ((y.1 - s.centre).norm() - s.radius).abs() / s.tolerance.max(1e-9)
    };
    let n = fused.len();
    let pairs = || (0..n).flat_map(move |a| (a + 1..n).map(move |b| (a, b)));
    let score = |i: usize| -> f64 {
        pairs()
            .filter(|&(a, b)| a == i || b == i)
            .map(|(a, b)| misfit(fused[a], fused[b]))
            .sum()
    };
    // The candidate: the keypoint of the largest summed misfit. It is the outlier when a
    // pair of it disagrees, every pair without it agrees, and it stands out from the
    // runner-up by a quarter of a tolerance (a triangle with one long side is ambiguous
    // between the side's two ends unless the third side tells them apart).
    let mut scores: Vec<(usize, f64)> = (0..n).map(|i| (i, score(i))).collect();
    scores.sort_by(|x, y| y.1.total_cmp(&x.1));
    let (i, best) = scores[0];
    let clear = best - scores[1].1 > 0.25;
    let disagrees = pairs()
        .filter(|&(a, b)| a == i || b == i)
        .any(|(a, b)| misfit(fused[a], fused[b]) > 1.0);
    let rest_agree = pairs()
        .filter(|&(a, b)| a != i && b != i)
        .all(|(a, b)| misfit(fused[a], fused[b]) <= 1.0);
    if !(clear && disagrees && rest_agree) {
        return Ok(None);
    }
    let k = fused[i].0;
    let others: Vec<Shell> = fused
        .iter()
        .enumerate()
        .filter(|(j, _)| *j != i)
        .map(|(_, &o)| shell(o, k))
        .collect();
    without_lifts_where(keypoints, views, k, |_, p| {
        others.iter().any(|s| !s.holds(p))
    })
}

/// `frame` without the cameras' lifts of `k` off `shell`, fused again from the rest
/// (`None`: none dropped). Each camera's lift on its own: one camera's wrong lift averaged
/// with another's right one can still look plausible. A dropped lift beyond the shell's
/// far side (the wall past a forearm's edge) says nothing about where along the ray the
/// keypoint is, only across it: its `(camera, k)` is added to `open`.
fn without_lifts_off_shell(
    frame: &KeypointFrame,
    views: &[CameraView<'_>],
    k: Keypoint,
    shell: &Shell,
    open: &mut Vec<(usize, Keypoint)>,
) -> Result<Option<KeypointFrame>> {
    for (i, (view, cam)) in views.iter().zip(&frame.cameras).enumerate() {
        if let Some(p) = cam.lifted[k.index()] {
            let w = view.camera.camera_to_world(&p);
            let far = shell.radius + shell.tolerance;
            if !shell.holds(&w) && beyond_sphere(&view.camera.center(), &w, &shell.centre, far) {
                open.push((i, k));
            }
        }
    }
    without_lifts_where(frame, views, k, |_, p| !shell.holds(p))
}

/// A keypoint frame after the checks of its lifts against the body
/// ([`without_implausible_lifts`]), with the detections whose lift lay beyond where the
/// keypoint can be.
#[derive(Debug, Clone, PartialEq)]
pub struct Checked {
    /// The frame without the dropped lifts.
    pub frame: KeypointFrame,
    /// `(camera, keypoint)` of each dropped lift that lay farther along its ray than the
    /// sphere its parent allows: the surface seen there is behind the keypoint, so the
    /// refinement takes the detection's ray across only
    /// ([`pixel_rays_open`](crate::tree::refine::pixel_rays_open)).
    pub open: Vec<(usize, Keypoint)>,
}

/// Whether `point`, on the ray from `origin`, lies past the far side of the sphere
/// (`centre`, `radius`) along it (or past its nearest approach where the ray misses it).
fn beyond_sphere(
    origin: &Point3<f64>,
    point: &Point3<f64>,
    centre: &Point3<f64>,
    radius: f64,
) -> bool {
    let d = point - origin;
    let t = d.norm();
    if t <= 0.0 {
        return false;
    }
    let dir = d / t;
    let along = (centre - origin).dot(&dir);
    let across2 = (centre - origin).norm_squared() - along * along;
    let half = (radius * radius - across2).max(0.0).sqrt();
    t > along + half
}

/// Errors unless there is one view per camera of the keypoint frame.
fn check_views(views: &[CameraView<'_>], keypoints: &KeypointFrame) -> Result<()> {
    if views.len() != keypoints.cameras.len() {
        return Err(HctError::DimensionMismatch {
            what: "camera views vs keypoint frame",
            expected: keypoints.cameras.len(),
            got: views.len(),
        });
    }
    Ok(())
}

/// Errors unless the face check's threshold (a cosine) is in `[-1, 1]`; NaN is not.
fn check_face_from_behind(behind: f64) -> Result<()> {
    if !(-1.0..=1.0).contains(&behind) {
        return Err(HctError::InvalidSetting {
            name: "face_from_behind",
            reason: format!("must be in [-1, 1], got {behind}"),
        });
    }
    Ok(())
}

/// `frame` without the cameras' lifts of `k` that `wrong` picks (by camera index and world
/// position), `k` fused again from the rest (Eq. 9–10, the detection confidences as
/// weights), or neither fused nor lifted when none is left; `None` when `wrong` picks none.
fn without_lifts_where(
    frame: &KeypointFrame,
    views: &[CameraView<'_>],
    k: Keypoint,
    wrong: impl Fn(usize, &Point3<f64>) -> bool,
) -> Result<Option<KeypointFrame>> {
    use crate::keypoints::fusion::{ConfidenceWeightedFusion, KeypointFuser, KeypointObservation};
    let mut kept = Vec::new();
    let mut dropped = Vec::new();
    for (i, (view, cam)) in views.iter().zip(&frame.cameras).enumerate() {
        if let Some(p) = cam.lifted[k.index()] {
            let position = view.camera.camera_to_world(&p);
            if wrong(i, &position) {
                dropped.push(i);
            } else {
                kept.push(KeypointObservation {
                    camera: i,
                    position,
                    confidence: view.detections.get(k).confidence,
                });
            }
        }
    }
    if dropped.is_empty() {
        return Ok(None);
    }
    let refused = ConfidenceWeightedFusion.fuse(&kept)?;
    let mut out = frame.clone();
    for i in dropped {
        out.cameras[i].lifted[k.index()] = None;
    }
    out.fused[k.index()] = refused;
    if refused.is_none() {
        for c in &mut out.cameras {
            c.lifted[k.index()] = None;
        }
    }
    Ok(Some(out))
}

/// Extension (issue 14): `keypoints` without the nose and eye lifts of the cameras that
/// view the person from behind — the horizontal direction from the shoulders' midpoint to
/// the camera more than `acos(−behind)` from the torso's facing (the horizontal
/// `(left − right shoulder) × up`) — each such keypoint fused again from the other cameras
/// ([`without_implausible_lifts`] does the same for limbs); `None` when there are none,
/// without both shoulders fused, or with them fused nearer each other across the facing
/// than a quarter of the model's `shoulder_half_width` (the facing is then unknown). Errors on `behind`
/// outside `[-1, 1]` (NaN included) or a view count that does not match. Why: the body model's head turns only with the torso (its
/// joint pitches and rolls), so the face looks the torso's way; a camera behind the person
/// that detects the face where it projects lifts it onto the back of the head, a head's
/// depth short of it, and the head fitted to it pitches the wrong way (measured: a person
/// looking down at the bench, seen only from behind, fitted with the head 50–60° back).
pub fn without_faces_seen_from_behind(
    keypoints: &KeypointFrame,
    views: &[CameraView<'_>],
    model: &crate::body::BodyModel,
    behind: f64,
) -> Result<Option<KeypointFrame>> {
    check_face_from_behind(behind)?;
    check_views(views, keypoints)?;
    let at = |k: Keypoint| keypoints.fused[k.index()].map(|f| f.position);
    let (Some(l), Some(r)) = (at(Keypoint::LeftShoulder), at(Keypoint::RightShoulder)) else {
        return Ok(None);
    };
    // Shoulders fused nearer each other, across, than a quarter of the model's half
    // shoulder width (a person edge-on, a hidden shoulder lifted onto the other) do not say
    // which way the torso faces. (Half the half width dropped the check in most frames of a
    // tall person seen from behind, whose shoulders the cameras fuse closer than they are.)
    let mut forward = (l - r).cross(&nalgebra::Vector3::z());
    forward.z = 0.0;
    let Some(forward) = nalgebra::Unit::try_new(forward, 0.25 * model.shoulder_half_width) else {
        return Ok(None);
    };
    let mid = nalgebra::center(&l, &r);
    let from_behind: Vec<bool> = views
        .iter()
        .map(|v| {
            let mut c = v.camera.pose().translation.vector - mid.coords;
            c.z = 0.0;
            c.try_normalize(1e-6)
                .is_some_and(|c| c.dot(&forward) < -behind)
        })
        .collect();
    if !from_behind.iter().any(|b| *b) {
        return Ok(None);
    }
    let mut out = keypoints.clone();
    let mut changed = false;
    for k in [Keypoint::Nose, Keypoint::LeftEye, Keypoint::RightEye] {
        if let Some(next) = without_lifts_where(&out, views, k, |i, _| from_behind[i])? {
            out = next;
            changed = true;
        }
    }
    Ok(changed.then_some(out))
}

/// Extension (issue 14): `keypoints` without the elbows and wrists fused at least `depth`
/// metres inside `torso` (the predicted torso's cylinder) — neither fused nor lifted in any
/// camera, so that the refinement takes them as pixel rays, behind what the camera saw —
/// or `None` when there are none. A joint cannot be inside the torso: a hand resting on the
/// belly has its wrist a forearm radius in front of it, but a wrist hidden behind the body
/// from the only camera that detects it is lifted onto the torso's near surface and a
/// radius past it, well inside the cylinder (the chest is shallower than it is wide, the
/// cylinder's radius between the two).
pub fn without_lifts_inside(
    keypoints: &KeypointFrame,
    torso: &crate::body::CylinderPose,
    depth: f64,
) -> Option<KeypointFrame> {
    let inside: Vec<Keypoint> = [
        Keypoint::LeftElbow,
        Keypoint::RightElbow,
        Keypoint::LeftWrist,
        Keypoint::RightWrist,
    ]
    .into_iter()
    .filter(|k| {
        keypoints.fused[k.index()].is_some_and(|f| torso.signed_distance(&f.position) < -depth)
    })
    .collect();
    if inside.is_empty() {
        return None;
    }
    let mut out = keypoints.clone();
    for k in inside {
        out.fused[k.index()] = None;
        for c in &mut out.cameras {
            c.lifted[k.index()] = None;
        }
    }
    Some(out)
}

/// Whether the segment `a → b` meets the box (inside or on it): the slab test in the box's
/// own frame.
fn segment_meets_box(
    a: &Point3<f64>,
    b: &Point3<f64>,
    boxed: &crate::keyparts::cloud::BackgroundBox,
) -> bool {
    let (s, c) = boxed.yaw.sin_cos();
    let local = |p: &Point3<f64>| {
        let d = p - boxed.center;
        [c * d.x + s * d.y, -s * d.x + c * d.y, d.z]
    };
    let (p, q) = (local(a), local(b));
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for i in 0..3 {
        let d = q[i] - p[i];
        let h = boxed.half[i];
        if d.abs() < 1e-15 {
            if p[i].abs() > h {
                return false;
            }
            continue;
        }
        let (t0, t1) = ((-h - p[i]) / d, (h - p[i]) / d);
        lo = lo.max(t0.min(t1));
        hi = hi.min(t0.max(t1));
        if lo > hi {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keyparts::cloud::BackgroundBox;
    use nalgebra::Vector3;

    /// The settings load from a file: the defaults round-trip, a file that names a few
    /// fields (a nested one among them) keeps the defaults elsewhere, and an unknown field is
    /// an error.
    #[test]
    fn body_settings_load_from_json_with_defaults() {
        let d = BodySettings::default();
        let text = serde_json::to_string(&d).unwrap();
        assert_eq!(serde_json::from_str::<BodySettings>(&text).unwrap(), d);
        let partial: BodySettings =
            serde_json::from_str(r#"{"preprocess": {"voxel": 0.02}, "inside_torso": 0.05}"#)
                .unwrap();
        assert_eq!(partial.preprocess.voxel, 0.02);
        assert_eq!(partial.inside_torso, Some(0.05));
        assert_eq!(partial.tree, d.tree);
        assert_eq!(partial.limb_length_gate, d.limb_length_gate);
        assert_eq!(
            partial.preprocess.cluster_tolerance,
            d.preprocess.cluster_tolerance
        );
        assert!(serde_json::from_str::<BodySettings>(r#"{"voxel": 0.02}"#).is_err());
        // A misspelt field inside a nested table too.
        assert!(serde_json::from_str::<BodySettings>(r#"{"preprocess": {"voxl": 0.02}}"#).is_err());
        // An extension switched off.
        let off: BodySettings = serde_json::from_str(r#"{"limb_length_gate": null}"#).unwrap();
        assert!(off.limb_length_gate.is_none());
    }

    /// An elbow or wrist fused well inside the torso is neither fused nor lifted after the
    /// check; one outside it, or barely inside (a hand on the belly), is kept; with none
    /// inside there is nothing to change.
    #[test]
    fn arm_keypoints_fused_inside_the_torso_are_unlifted() {
        use crate::keypoints::estimator::CameraKeypoints;
        use crate::keypoints::fusion::FusedKeypoint;
        let torso = crate::body::CylinderPose {
            base: Point3::new(0.0, 0.0, 0.8),
            axis: nalgebra::Unit::new_normalize(Vector3::z()),
            radius: 0.15,
            length: 0.6,
        };
        let at = |x: f64| {
            Some(FusedKeypoint {
                position: Point3::new(x, 0.0, 1.1),
                confidence: 0.8,
                views: 1,
            })
        };
        let mut frame = KeypointFrame {
            cameras: vec![CameraKeypoints {
                scores: [0.9; Keypoint::COUNT],
                present: [true; Keypoint::COUNT],
                depth: [Some(2.0); Keypoint::COUNT],
                lifted: [Some(Point3::new(0.0, 0.0, 2.0)); Keypoint::COUNT],
                part_scores: [0.9; Keypart::COUNT],
                part_present: [true; Keypart::COUNT],
            }],
            fused: [None; Keypoint::COUNT],
        };
        frame.fused[Keypoint::LeftWrist.index()] = at(0.05);
        frame.fused[Keypoint::RightWrist.index()] = at(0.13);
        frame.fused[Keypoint::LeftElbow.index()] = at(0.25);
        frame.fused[Keypoint::LeftHip.index()] = at(0.0);
        let out = without_lifts_inside(&frame, &torso, 0.04).unwrap();
        let lw = Keypoint::LeftWrist.index();
        assert!(out.fused[lw].is_none() && out.cameras[0].lifted[lw].is_none());
        for k in [Keypoint::RightWrist, Keypoint::LeftElbow, Keypoint::LeftHip] {
            assert_eq!(out.fused[k.index()], frame.fused[k.index()]);
            assert!(out.cameras[0].lifted[k.index()].is_some());
        }
        frame.fused[lw] = at(0.3);
        assert!(without_lifts_inside(&frame, &torso, 0.04).is_none());
    }

    #[test]
    fn a_segment_through_a_box_meets_it_and_one_beside_it_does_not() {
        let table = BackgroundBox {
            center: Point3::new(0.8, 0.0, 0.73),
            half: Vector3::new(0.3, 0.6, 0.02),
            yaw: 0.0,
        };
        let meets = |a: [f64; 3], b: [f64; 3], boxed: &BackgroundBox| {
            segment_meets_box(&Point3::from(a), &Point3::from(b), boxed)
        };
        // A shank lying forward through the 4 cm table top; one ending inside it.
        assert!(meets([1.2, 0.0, 0.8], [0.7, 0.0, 0.65], &table));
        assert!(meets([1.2, 0.0, 0.9], [1.0, 0.0, 0.73], &table));
        // Standing behind the table's edge; at table height just beside its footprint; a
        // segment that would cross the table's plane beyond the box.
        assert!(!meets([1.2, 0.0, 1.0], [1.2, 0.0, 0.1], &table));
        assert!(!meets([1.15, -0.5, 0.73], [1.15, 0.5, 0.73], &table));
        assert!(!meets([1.3, 0.0, 0.8], [1.2, 0.0, 0.6], &table));
        // A box turned by 90°: its long side now along x.
        let turned = BackgroundBox {
            yaw: std::f64::consts::FRAC_PI_2,
            ..table
        };
        assert!(meets([1.35, 0.0, 0.8], [1.35, 0.0, 0.6], &turned));
        assert!(!meets([1.35, 0.0, 0.8], [1.35, 0.0, 0.6], &table));
    }
}
