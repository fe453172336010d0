//! The lift past the surface (issue 14's extension of Eq. 7): a keypoint inside a limb is
//! lifted a limb radius beyond the surface the depth slice reads, along its viewing ray.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::Keypoint;
use hct_core::depth::DepthImage;
use hct_core::heatmap::{Detections2D, Keypoint2D};
use hct_core::pipeline::{CameraView, KeypointEstimator};
use hct_core::query::ray_capped_cylinder;
use hct_core::shape::Cylinder;
use hct_proptests::{camera, unit_vector};
use nalgebra::{Point2, Point3, Unit, Vector3};
use proptest::prelude::*;

proptest! {
    /// A cylinder seen from any side: the ray through a point of its axis meets the surface
    /// `r / sin θ` before it (θ between ray and axis). Lifting the surface point by `r`
    /// never lands farther from the axis point than the surface point, and lands on it
    /// when the ray crosses the axis at a right angle.
    #[test]
    fn radius_correction_on_a_cylinder_seen_from_any_side(
        axis in unit_vector(),
        dist in 0.5f64..5.0,
        radius in 0.01f64..0.2,
        dir in unit_vector(),
    ) {
        // The axis point straight along `dir` at `dist`, in the camera frame (origin = camera).
        let p = Point3::from(dir * dist);
        let axis = Unit::new_normalize(axis);
        let sin = dir.cross(&axis).norm();
        let cos = dir.dot(&axis).abs();
        // The ray meets the side (not a cap) and the camera is outside.
        prop_assume!(sin > 0.2 && dist > radius / sin + 0.05 && radius * cos / sin < 0.25);
        let length = 0.6;
        let cyl = Cylinder { base: p - axis.into_inner() * (0.5 * length), axis, radius, length };
        let t = ray_capped_cylinder(&dir, &cyl).unwrap();
        let surface = Point3::from(dir * t);
        let lifted = surface + dir * radius;
        prop_assert!((lifted - p).norm() <= (surface - p).norm() + 1e-12);
        prop_assert!(((surface - p).norm() - radius / sin).abs() < 1e-9);
        // Perpendicular view: exact.
        let perp = Unit::new_normalize(axis.cross(&dir));
        let cyl = Cylinder { base: p - perp.into_inner() * (0.5 * length), axis: perp, radius, length };
        let t = ray_capped_cylinder(&dir, &cyl).unwrap();
        prop_assert!((Point3::from(dir * (t + radius)) - p).norm() < 1e-9);
    }

    /// Through the estimator: a keypoint lifted with a surface depth `r` lies on the viewing
    /// ray `r` beyond the paper's lift (Eq. 7), for any camera and pixel.
    #[test]
    fn the_estimator_lifts_past_the_surface_along_the_ray(
        cam in camera(),
        (u, v) in (0.1f64..0.9, 0.1f64..0.9),
        depth in 0.3f64..6.0,
        r in 0.0f64..0.2,
    ) {
        let k = *cam.intrinsics();
        let px = Point2::new(u * f64::from(k.width - 1), v * f64::from(k.height - 1));
        let img = DepthImage::filled(k.width, k.height, depth as f32).unwrap();
        let pts = [Keypoint2D { pixel: px, confidence: 1.0 }; Keypoint::COUNT];
        let det = Detections2D::new(pts).unwrap();
        let view = [CameraView { camera: &cam, depth: &img, detections: &det }];
        let mut paper = KeypointEstimator::paper(1).unwrap();
        let mut lifted = KeypointEstimator::paper(1)
            .unwrap()
            .with_surface_depths([r; Keypoint::COUNT])
            .unwrap();
        let (mut a, mut b) = (None, None);
        for _ in 0..6 {
            a = Some(paper.estimate(&view).unwrap());
            b = Some(lifted.estimate(&view).unwrap());
        }
        let (a, b) = (a.unwrap(), b.unwrap());
        let pa = a.fused[0].unwrap().position;
        let pb = b.fused[0].unwrap().position;
        let origin = Point3::from(cam.pose().translation.vector);
        let ray: Vector3<f64> = (pa - origin).normalize();
        prop_assert!((pb - (pa + ray * r)).norm() < 1e-9 * (1.0 + pa.coords.norm()));
    }
}

#[test]
fn negative_or_non_finite_surface_depths_are_errors() {
    let e = KeypointEstimator::paper(1).unwrap();
    let mut d = [0.0; Keypoint::COUNT];
    d[3] = -0.1;
    assert!(e.with_surface_depths(d).is_err());
    d[3] = f64::NAN;
    assert!(KeypointEstimator::paper(1)
        .unwrap()
        .with_surface_depths(d)
        .is_err());
}

/// The lift floor: a keypoint the window still holds present (six confident frames) is not
/// lifted, so not fused, in a frame whose own detection falls below the floor; the paper's
/// estimator (floor 0) lifts it at the noise pixel. Invalid floors are errors.
#[test]
fn a_present_keypoint_detected_below_the_floor_is_not_lifted() {
    let cam = hct_core::camera::Camera::new(
        hct_core::camera::Intrinsics::new(600.0, 600.0, 320.0, 240.0, 640, 480).unwrap(),
        nalgebra::Isometry3::identity(),
    )
    .unwrap();
    let k = *cam.intrinsics();
    let img = DepthImage::filled(k.width, k.height, 2.0).unwrap();
    let at = |c: f64| {
        Detections2D::new(
            [Keypoint2D {
                pixel: Point2::new(0.5 * f64::from(k.width), 0.5 * f64::from(k.height)),
                confidence: c,
            }; Keypoint::COUNT],
        )
        .unwrap()
    };
    let (sure, faint) = (at(0.9), at(0.05));
    let mut paper = KeypointEstimator::paper(1).unwrap();
    let mut floored = KeypointEstimator::paper(1)
        .unwrap()
        .with_min_lift_confidence(0.1)
        .unwrap();
    assert_eq!(floored.min_lift_confidence(), 0.1);
    let view = [CameraView {
        camera: &cam,
        depth: &img,
        detections: &sure,
    }];
    let (mut a, mut b) = (None, None);
    for _ in 0..6 {
        a = Some(paper.estimate(&view).unwrap());
        b = Some(floored.estimate(&view).unwrap());
    }
    assert!(a.unwrap().fused[0].is_some() && b.unwrap().fused[0].is_some());
    let view = [CameraView {
        camera: &cam,
        depth: &img,
        detections: &faint,
    }];
    let a = paper.estimate(&view).unwrap();
    let b = floored.estimate(&view).unwrap();
    assert!(
        a.cameras[0].present[0] && b.cameras[0].present[0],
        "the window holds it"
    );
    assert!(a.fused[0].is_some(), "the paper lifts it");
    assert!(b.fused[0].is_none() && b.cameras[0].lifted[0].is_none());
    for bad in [-0.1, 1.5, f64::NAN] {
        assert!(KeypointEstimator::paper(1)
            .unwrap()
            .with_min_lift_confidence(bad)
            .is_err());
    }
}
