//! Multi-camera fusion (Eq. 8–10) and the estimator that feeds it.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::Keypoint;
use hct_core::camera::Camera;
use hct_core::depth::{DepthImage, DiscMean};
use hct_core::fusion::{
    effectiveness_factor, fused_confidence, fusion_cost, ConfidenceWeightedFusion, KeypointFuser,
    KeypointObservation,
};
use hct_core::heatmap::{Detections2D, Keypoint2D};
use hct_core::pipeline::{CameraView, KeypointEstimator};
use hct_core::presence::PresenceSettings;
use hct_proptests::{camera, intrinsics, point, unit_vector};
use nalgebra::{Point2, Vector3};
use proptest::prelude::*;

fn observations(max: usize) -> impl Strategy<Value = Vec<KeypointObservation>> {
    prop::collection::vec((point(5.0), 0.01f64..=1.0), 1..=max).prop_map(|v| {
        v.into_iter()
            .enumerate()
            .map(|(camera, (position, confidence))| KeypointObservation {
                camera,
                position,
                confidence,
            })
            .collect()
    })
}

proptest! {
    /// Eq. 9 solves Eq. 8: moving the fused point by δ raises the cost by exactly Σc·|δ|².
    #[test]
    fn fused_point_is_the_argmin_of_eq8(
        obs in observations(6),
        delta in point(1.0),
    ) {
        let f = ConfidenceWeightedFusion.fuse(&obs).unwrap().unwrap();
        let base = fusion_cost(&f.position, &obs);
        let moved = fusion_cost(&(f.position + delta.coords), &obs);
        let total: f64 = obs.iter().map(|o| o.confidence).sum();
        let expected = total * delta.coords.norm_squared();
        prop_assert!(moved >= base);
        prop_assert!((moved - base - expected).abs() < 1e-9 * (1.0 + moved));
        prop_assert_eq!(f.views, obs.len());
    }

    /// The fused point does not depend on camera order or on scaling every weight.
    #[test]
    fn fusion_ignores_order_and_weight_scale(
        obs in observations(6),
        scale in 0.05f64..=1.0,
        rot in 0usize..6,
    ) {
        let f = ConfidenceWeightedFusion.fuse(&obs).unwrap().unwrap();
        let mut shuffled = obs.clone();
        shuffled.reverse();
        let n = shuffled.len();
        shuffled.rotate_left(rot % n);
        let g = ConfidenceWeightedFusion.fuse(&shuffled).unwrap().unwrap();
        prop_assert!((f.position - g.position).norm() < 1e-9);
        let scaled: Vec<_> = obs.iter().map(|o| KeypointObservation { confidence: o.confidence * scale, ..*o }).collect();
        let h = ConfidenceWeightedFusion.fuse(&scaled).unwrap().unwrap();
        prop_assert!((f.position - h.position).norm() < 1e-9);
        // The fused point lies in the observations' bounding box (a convex combination).
        for axis in 0..3 {
            let lo = obs.iter().map(|o| o.position[axis]).fold(f64::INFINITY, f64::min);
            let hi = obs.iter().map(|o| o.position[axis]).fold(f64::NEG_INFINITY, f64::max);
            prop_assert!(f.position[axis] >= lo - 1e-9 && f.position[axis] <= hi + 1e-9);
        }
    }

    /// Eq. 10: c* ∈ (0, 1), never above the mean confidence, and rising with N_k when the
    /// added view has the same confidence as the mean.
    #[test]
    fn fused_confidence_bounds_and_growth(confs in prop::collection::vec(0.001f64..=1.0, 1..8)) {
        let c = fused_confidence(&confs).unwrap().unwrap();
        let mean = confs.iter().sum::<f64>() / confs.len() as f64;
        prop_assert!(c > 0.0 && c < 1.0);
        prop_assert!(c <= mean);
        let mut more = confs.clone();
        more.push(mean);
        let c2 = fused_confidence(&more).unwrap().unwrap();
        prop_assert!(c2 > c);
        let n = confs.len();
        prop_assert!(effectiveness_factor(n + 1) > effectiveness_factor(n));
        prop_assert!(effectiveness_factor(n) < 1.0);
    }

    /// One camera: the estimator's fused keypoint is the camera's back-projected point moved
    /// to the world through its pose (Eq. 7 then Eq. 9 with N = 1).
    #[test]
    fn one_camera_gives_its_transformed_point(
        cam in camera(),
        u in 0.1f64..0.9,
        v in 0.1f64..0.9,
        depth in 0.3f32..8.0,
        conf in 0.5f64..=1.0,
    ) {
        let k = *cam.intrinsics();
        let px = Point2::new(u * f64::from(k.width - 1), v * f64::from(k.height - 1));
        let img = DepthImage::filled(k.width, k.height, depth).unwrap();
        let mut pts = [Keypoint2D { pixel: px, confidence: 0.0 }; Keypoint::COUNT];
        pts[Keypoint::LeftWrist.index()].confidence = conf;
        let dets = Detections2D::new(pts).unwrap();
        let settings = PresenceSettings { window: 1, gamma: 0.5, alpha: 0.4 };
        let mut est = KeypointEstimator::new(1, settings, DiscMean::new(2.0).unwrap(), ConfidenceWeightedFusion).unwrap();
        let frame = est.estimate(&[CameraView { camera: &cam, depth: &img, detections: &dets }]).unwrap();
        let fused = frame.fused[Keypoint::LeftWrist.index()].unwrap();
        let expected = cam.back_project_world(&px, f64::from(depth)).unwrap();
        prop_assert!((fused.position - expected).norm() < 1e-6 * (1.0 + expected.coords.norm()));
        prop_assert_eq!(fused.views, 1);
        prop_assert!(frame.fused[Keypoint::Nose.index()].is_none(), "zero confidence is absent");
    }

    /// Two cameras placed anywhere around a world point, each detecting it at its own pixel
    /// (the point projected through its intrinsics and pose) and lifting it from its own
    /// depth image, fuse to it through the estimator (Eq. 7, then Eq. 9 with N = 2). The
    /// cameras take part: a wrong projection, lift or pose moves the fused point off the
    /// target.
    #[test]
    fn two_cameras_lifting_their_own_pixels_fuse_to_the_common_point(
        ka in intrinsics(), kb in intrinsics(), target in point(1.0),
        eyes in prop::collection::vec((unit_vector(), 0.5f64..5.0, point(0.1)), 2),
        ca in 0.5f64..=1.0, cb in 0.5f64..=1.0,
    ) {
        let cams: Vec<Camera> = eyes
            .iter()
            .zip([ka, kb])
            .map(|((dir, dist, aim), k)| {
                Camera::look_at(k, target + dir * *dist, target + aim.coords, Vector3::z())
            })
            .collect::<Result<_, _>>()
            .map_err(|e| TestCaseError::reject(e.to_string()))?;
        let mut depths = Vec::new();
        let mut dets = Vec::new();
        for (cam, conf) in cams.iter().zip([ca, cb]) {
            let k = *cam.intrinsics();
            let px = cam.project(&target).filter(|p| {
                p.x >= 2.0 && p.y >= 2.0 && p.x <= f64::from(k.width) - 3.0 && p.y <= f64::from(k.height) - 3.0
            });
            prop_assume!(px.is_some(), "the target is out of a camera's view");
            let z = cam.world_to_camera(&target).z;
            depths.push(DepthImage::filled(k.width, k.height, z as f32).unwrap());
            let mut pts = [Keypoint2D { pixel: px.unwrap(), confidence: 0.0 }; Keypoint::COUNT];
            pts[Keypoint::LeftWrist.index()].confidence = conf;
            dets.push(Detections2D::new(pts).unwrap());
        }
        let settings = PresenceSettings { window: 1, gamma: 0.5, alpha: 0.4 };
        let mut est = KeypointEstimator::new(2, settings, DiscMean::new(2.0).unwrap(), ConfidenceWeightedFusion).unwrap();
        let views: Vec<_> = (0..2)
            .map(|i| CameraView { camera: &cams[i], depth: &depths[i], detections: &dets[i] })
            .collect();
        let frame = est.estimate(&views).unwrap();
        let fused = frame.fused[Keypoint::LeftWrist.index()].unwrap();
        prop_assert_eq!(fused.views, 2);
        // The depth images hold f32: a relative rounding of 6e-8 of up to 5.2 m.
        prop_assert!((fused.position - target).norm() < 1e-5, "{} from {}", fused.position, target);
    }
}
