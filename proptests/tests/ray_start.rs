//! `ray_sphere_points` (issue 14's start for a limb whose end was detected, not lifted):
//! every point returned lies on the ray, a segment's length from the joint, not in front of
//! the surface seen; and wherever the limb's end truly is on the ray — at or behind that
//! surface — it is among them.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::Keypoint;
use hct_core::tree::ray_start::ray_sphere_points;
use hct_core::tree::refine::RayObservation;
use nalgebra::{Point3, Unit, Vector3};
use proptest::prelude::*;

fn unit(a: f64, b: f64) -> Vector3<f64> {
    Vector3::new(a.cos() * b.cos(), a.sin() * b.cos(), b.sin())
}

proptest! {
    /// A true end anywhere on the sphere about the joint, a camera anywhere looking at it
    /// from outside the sphere, the surface seen anywhere in front of the end.
    #[test]
    fn the_true_end_is_among_the_points_and_all_points_fit(
        (a1, b1) in (-3.1f64..3.1, -1.5f64..1.5),
        (a2, b2) in (-3.1f64..3.1, -1.5f64..1.5),
        length in 0.1f64..0.5,
        distance in 1.2f64..4.0,
        front in 0.0f64..1.0,
        slack in 0.0f64..0.05,
    ) {
        let joint = Point3::new(0.3, -0.2, 1.1);
        let truth = joint + unit(a1, b1) * length;
        let origin = truth + unit(a2, b2) * distance;
        prop_assume!((origin - joint).norm() > length + 0.05);
        let ray = RayObservation {
            keypoint: Keypoint::LeftElbow,
            origin,
            direction: Unit::new_normalize(truth - origin),
            range: front * distance,
            confidence: 0.5,
        };
        let points = ray_sphere_points(&ray, &joint, length, slack);
        prop_assert!(!points.is_empty() && points.len() <= 2);
        prop_assert!(points.iter().any(|p| (p - truth).norm() < 1e-6));
        let d = ray.direction.into_inner();
        for p in &points {
            let v = p - origin;
            let t = v.dot(&d);
            prop_assert!(((p - joint).norm() - length).abs() < 1e-9);
            prop_assert!((v - d * t).norm() < 1e-9, "off the ray");
            prop_assert!(t >= ray.range - slack - 1e-9, "in front of the surface seen");
        }
        // A surface seen behind everywhere the end can be: no point is left.
        let far = RayObservation { range: (origin - joint).norm() + length + slack + 0.01, ..ray };
        prop_assert!(ray_sphere_points(&far, &joint, length, slack).is_empty());
    }
}
