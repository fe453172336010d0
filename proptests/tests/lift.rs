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

/// Two cameras `dist` from `x` at headings `a0` and `a0 + gap`, `h` up, looking at it.
fn cameras_on(
    x: &Point3<f64>,
    dist: f64,
    a0: f64,
    gap: f64,
    h: f64,
) -> [hct_core::camera::Camera; 2] {
    [a0, a0 + gap].map(|a| {
        let eye = x + Vector3::new(a.cos(), a.sin(), h) * dist;
        hct_core::camera::Camera::look_at(Default::default(), eye, *x, Vector3::z()).unwrap()
    })
}

/// The fused keypoint 0 after six frames of `views`, with and without triangulation.
fn fused_both(views: &[CameraView<'_>]) -> (Point3<f64>, Point3<f64>) {
    use hct_core::pipeline::TriangulationSettings;
    let mut plain = KeypointEstimator::paper(views.len()).unwrap();
    let mut tri = KeypointEstimator::paper(views.len())
        .unwrap()
        .with_triangulation(Some(TriangulationSettings::default()))
        .unwrap();
    let (mut a, mut b) = (None, None);
    for _ in 0..6 {
        a = Some(plain.estimate(views).unwrap());
        b = Some(tri.estimate(views).unwrap());
    }
    (
        a.unwrap().fused[0].unwrap().position,
        b.unwrap().fused[0].unwrap().position,
    )
}

/// Each camera's exact detection of `x`, camera 1's `offset` pixels down.
fn detections_of(
    cams: &[hct_core::camera::Camera; 2],
    x: &Point3<f64>,
    offset: f64,
) -> Vec<Detections2D> {
    cams.iter()
        .enumerate()
        .map(|(i, c)| {
            let down = if i == 1 { offset } else { 0.0 };
            let px = c.project(x).unwrap() + nalgebra::Vector2::new(0.0, down);
            Detections2D::new(
                [Keypoint2D {
                    pixel: px,
                    confidence: 0.8,
                }; Keypoint::COUNT],
            )
            .unwrap()
        })
        .collect()
}

proptest! {
    /// The triangulation of occluded lifts (issue 14's extension of Eq. 7–10): a keypoint
    /// hidden from one camera behind a surface `occ` in front of it, seen by another, is
    /// fused at its true position, not on the occluder; both cameras seeing it leaves
    /// Eq. 10's fusion untouched (a noise-free view is never overruled); and a detection
    /// whose ray misses the other's, or a meeting point in the free space before a
    /// camera's measured surface, corrects nothing.
    #[test]
    fn triangulation_moves_only_occluded_lifts(
        (x, y, z) in (-1.0f64..1.0, -1.0f64..1.0, 0.5f64..1.8),
        dist in 1.2f64..3.0,
        a0 in -3.1f64..3.1,
        gap in 0.6f64..2.6,
        h in -0.3f64..0.6,
        occ in 0.15f64..0.6,
    ) {
        let target = Point3::new(x, y, z);
        let cams = cameras_on(&target, dist, a0, gap, h);
        let depth_of = |c: &hct_core::camera::Camera| c.world_to_camera(&target).z;
        let filled = |c: &hct_core::camera::Camera, d: f64| {
            let k = c.intrinsics();
            DepthImage::filled(k.width, k.height, d as f32).unwrap()
        };
        let det = detections_of(&cams, &target, 0.0);
        let views = |imgs: &[DepthImage; 2], det: &[Detections2D]| -> (Point3<f64>, Point3<f64>) {
            let v: Vec<CameraView<'_>> = (0..2)
                .map(|i| CameraView { camera: &cams[i], depth: &imgs[i], detections: &det[i] })
                .collect();
            fused_both(&v)
        };
        // f32 depth images: the lift is exact to about 1e-7 of the range.
        let tol = 1e-5;
        // Occluded in camera 0, seen by camera 1.
        let hidden = [filled(&cams[0], depth_of(&cams[0]) - occ), filled(&cams[1], depth_of(&cams[1]))];
        let (plain, tri) = views(&hidden, &det);
        prop_assert!((tri - target).norm() < tol, "fused {tri} vs {target}");
        prop_assert!((plain - target).norm() > 0.25 * occ);
        // Seen by both: untouched.
        let seen = [filled(&cams[0], depth_of(&cams[0])), filled(&cams[1], depth_of(&cams[1]))];
        let (plain, tri) = views(&seen, &det);
        prop_assert!((tri - plain).norm() < 1e-12);
        // Camera 1's detection 200 pixels low: its ray passes camera 0's more than twice
        // the 4 cm the meeting allows at these ranges and angles.
        let off = detections_of(&cams, &target, 200.0);
        let (plain, tri) = views(&hidden, &off);
        prop_assert!((tri - plain).norm() < 1e-12);
        // Camera 1 sees a wall half a metre beyond the target: the target would be in the
        // free space before it.
        let through = [filled(&cams[0], depth_of(&cams[0]) - occ), filled(&cams[1], depth_of(&cams[1]) + 0.5)];
        let (plain, tri) = views(&through, &det);
        prop_assert!((tri - plain).norm() < 1e-12);
    }
}

#[test]
fn triangulation_settings_are_validated() {
    use hct_core::pipeline::TriangulationSettings;
    let ok = TriangulationSettings::default();
    assert!(ok.validate().is_ok());
    for bad in [
        TriangulationSettings {
            max_ray_distance: 0.0,
            ..ok
        },
        TriangulationSettings {
            free_space_margin: f64::NAN,
            ..ok
        },
        TriangulationSettings {
            occlusion_margin: -1.0,
            ..ok
        },
        TriangulationSettings {
            min_angle: 0.0,
            ..ok
        },
        TriangulationSettings {
            min_angle: 2.0,
            ..ok
        },
        TriangulationSettings {
            min_confidence: 1.5,
            ..ok
        },
    ] {
        assert!(bad.validate().is_err(), "{bad:?}");
        assert!(KeypointEstimator::paper(2)
            .unwrap()
            .with_triangulation(Some(bad))
            .is_err());
    }
}
