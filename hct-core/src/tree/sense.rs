//! The keypart stage of one frame (Algorithm 1, lines 14–28): masks, label images and clouds
//! per camera, preprocessing per keypart, then the hierarchical tree.

use nalgebra::Point3;

use crate::body::{Keypart, Keypoint};
use crate::keypoints::depth::DepthSampler;
use crate::keypoints::estimator::{CameraView, KeypointFrame};
use hct_geom::error::{HctError, Result};

/// Settings of the keypart stage ([`sense_body`]).
#[derive(Debug, Clone, PartialEq)]
pub struct BodySettings {
    /// Voxel, pass-through, clustering and robot-removal settings.
    pub preprocess: crate::keyparts::cloud::PreprocessSettings,
    /// Hierarchical estimation settings.
    pub tree: crate::tree::TreeSettings,
    /// Depth pass-through at extraction, metres (D435: 0.2–10 m; default `(0.2, 6.0)`).
    pub depth_range: Option<(f64, f64)>,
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
}

impl Default for BodySettings {
    fn default() -> Self {
        BodySettings {
            preprocess: Default::default(),
            tree: Default::default(),
            depth_range: None,
            prior_below_confidence: None,
            refine: Default::default(),
            refine_rays: true,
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
    robot: &[hct_geom::shape::Capsule],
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
    raw: crate::keyparts::labels::KeypartClouds,
    voxels: Vec<Point3<f64>>,
    scratch: crate::keyparts::cloud::CloudScratch,
}

/// [`sense_body`] with its working memory in `workspace`.
#[allow(clippy::too_many_arguments)]
pub fn sense_body_with<S: DepthSampler>(
    workspace: &mut BodyWorkspace,
    model: &crate::body::BodyModel,
    views: &[CameraView<'_>],
    keypoints: &KeypointFrame,
    sampler: &S,
    robot: &[hct_geom::shape::Capsule],
    previous: &crate::body::BodyState,
    settings: &BodySettings,
) -> Result<BodyFrame> {
    use crate::keyparts::cloud::{euclidean_clusters_with, select_cluster, voxel_filter_with};
    use crate::keyparts::labels::{extract_clouds, KeypartClouds, LabelImage};
    use crate::keyparts::masks::{mask_keypoints_with_prior, trapezoid};
    settings.preprocess.validate()?;
    if views.len() != keypoints.cameras.len() {
        return Err(HctError::DimensionMismatch {
            what: "camera views vs keypoint frame",
            expected: keypoints.cameras.len(),
            got: views.len(),
        });
    }
    let depth_range = settings.depth_range.unwrap_or((0.2, 6.0));
    let fused_positions = keypoints.fused_positions();
    let predicted =
        crate::tree::predict_state(model, &fused_positions, previous, &settings.tree.limits)?;
    let prior = match settings.prior_below_confidence {
        Some(_) => Some(model.forward_kinematics(&predicted)?.keypoints),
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
        // `pass_through`, `remove_robot` and the background boxes in place, in one pass.
        pts.retain(|p| {
            pre.workspace.contains(p)
                && !padded.iter().any(|c| c.contains(p))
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
        clouds.clouds[part.index()] =
            chosen.map_or_else(Vec::new, |c| c.iter().map(|&i| pts[i]).collect());
    }
    let mut estimate = crate::tree::estimate_tree(
        model,
        &fused_positions,
        &clouds,
        &observed,
        previous,
        &settings.tree,
    )?;
    if let Some(est) = estimate.as_mut().filter(|_| settings.refine.iterations > 0) {
        let fused_with_confidence = keypoints
            .fused
            .map(|f| f.map(|f| (f.position, f.confidence)));
        let rays = if settings.refine_rays {
            crate::tree::refine::keypoint_rays(views, keypoints)
        } else {
            Vec::new()
        };
        let input = crate::tree::refine::RefineInput {
            rays: &rays,
            keypoints: &fused_with_confidence,
            clouds: &clouds,
            nodes: &est.nodes,
            prior: &predicted,
        };
        let refined = crate::tree::refine::refine_state(
            model,
            &input,
            &est.state,
            &est.limits,
            &settings.refine,
        )?;
        est.state = refined.state;
        est.pose = model.forward_kinematics(&est.state)?;
    }
    // Extension (issue 15): nobody is inside the cell's static geometry. A leg whose axis
    // passes through a background box was registered to someone else's points seen above
    // it (a withdrawing forearm over the table, under the leg's image mask); it is placed
    // as an unseen leg is, standing under its hip, and counts as unregistered.
    if let Some(est) = estimate.as_mut() {
        for thigh in [Keypart::LeftUpperLeg, Keypart::RightUpperLeg] {
            let shank = thigh.children().first().copied();
            let through = [Some(thigh), shank]
                .into_iter()
                .flatten()
                .any(|p| axis_inside(est.pose.cylinder(p), &pre.background));
            if through {
                let limits = est.limits;
                crate::tree::stand_leg(model, est, thigh, &limits)?;
            }
        }
    }
    Ok(BodyFrame {
        labels,
        clouds,
        observed,
        estimate,
    })
}

/// Whether any of 17 points evenly spaced along `c`'s axis lies inside one of `boxes`.
fn axis_inside(
    c: &hct_geom::shape::Cylinder,
    boxes: &[crate::keyparts::cloud::BackgroundBox],
) -> bool {
    (0..=16).any(|k| {
        let p = c.base + c.axis.into_inner() * (c.length * k as f64 / 16.0);
        boxes.iter().any(|b| b.near(&p, 0.0))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keyparts::cloud::BackgroundBox;
    use hct_geom::shape::Cylinder;
    use nalgebra::Vector3;

    #[test]
    fn an_axis_through_a_box_is_inside_and_one_beside_it_is_not() {
        let table = BackgroundBox {
            center: Point3::new(0.8, 0.0, 0.73),
            half: Vector3::new(0.3, 0.6, 0.02),
            yaw: 0.0,
        };
        let leg = |base: Point3<f64>, axis: Vector3<f64>| Cylinder {
            base,
            axis: nalgebra::Unit::new_normalize(axis),
            radius: 0.06,
            length: 0.45,
        };
        // A shank lying forward over the table top, through it.
        assert!(axis_inside(
            &leg(Point3::new(1.2, 0.0, 0.8), Vector3::new(-1.0, 0.0, -0.3)),
            &[table]
        ));
        // A shank standing behind the table's edge, and no boxes at all.
        let standing = leg(Point3::new(1.2, 0.0, 0.5), -Vector3::z());
        assert!(!axis_inside(&standing, &[table]));
        assert!(!axis_inside(&standing, &[]));
    }
}
