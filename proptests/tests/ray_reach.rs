//! `ray_reach` (issue 14's padding of a limb held by nothing but its end's detected rays):
//! wherever on a ray the limb's end truly is — within its length of the joint, at or behind
//! the surface the camera saw — the bound covers how far the limb's envelope moved.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::Keypoint;
use hct_core::tree::refine::RayObservation;
use hct_core::tree::uncertainty::ray_reach;
use nalgebra::{Point3, Unit, Vector3};
use proptest::prelude::*;

fn unit(a: f64, b: f64) -> Vector3<f64> {
    Vector3::new(a.cos() * b.cos(), a.sin() * b.cos(), b.sin())
}

proptest! {
    /// A true end anywhere on the sphere about the joint, a camera anywhere looking at it,
    /// the surface seen anywhere in front of it: the bound is at least the distance from the
    /// drawn end to the true one, times the envelope's reach over the length.
    #[test]
    fn the_true_end_on_a_ray_is_within_the_bound(
        (a1, b1) in (-3.1f64..3.1, -1.5f64..1.5),
        (a2, b2) in (-3.1f64..3.1, -1.5f64..1.5),
        (a3, b3) in (-3.1f64..3.1, -1.5f64..1.5),
        length in 0.1f64..0.5,
        extra in 0.0f64..0.2,
        distance in 1.0f64..4.0,
        front in 0.0f64..1.0,
    ) {
        let joint = Point3::new(0.3, -0.2, 1.1);
        let end = joint + unit(a1, b1) * length;
        let truth = joint + unit(a2, b2) * length;
        let origin = truth + unit(a3, b3) * distance;
        let ray = RayObservation {
            keypoint: Keypoint::LeftWrist,
            origin,
            direction: Unit::new_normalize(truth - origin),
            range: front * distance,
            confidence: 0.5,
        };
        let reach = length + extra;
        let bound = ray_reach(&joint, &end, reach, [&ray], 1e-6).unwrap();
        let moved = (truth - end).norm() * reach / length;
        prop_assert!(bound >= moved - 1e-9, "{} < {}", bound, moved);
        // A surface seen behind where the end can be: the ray says nothing consistent.
        let behind = RayObservation { range: distance + 2.0 * length + 0.01, ..ray };
        prop_assert!(ray_reach(&joint, &end, reach, [&behind], 0.0).is_none());
    }
}

#[test]
fn a_ray_that_misses_the_sphere_or_no_ray_gives_nothing() {
    let joint = Point3::new(0.0, 0.0, 1.0);
    let end = Point3::new(0.0, 0.0, 0.7);
    let miss = RayObservation {
        keypoint: Keypoint::LeftWrist,
        origin: Point3::new(3.0, 1.0, 1.0),
        direction: Unit::new_normalize(Vector3::new(-1.0, 0.0, 0.0)),
        range: 0.0,
        confidence: 0.5,
    };
    assert!(ray_reach(&joint, &end, 0.3, [&miss], 0.05).is_none());
    assert!(ray_reach(&joint, &end, 0.3, std::iter::empty(), 0.05).is_none());
    // A limb of no length holds nothing.
    assert!(ray_reach(&joint, &joint, 0.3, [&miss], 0.05).is_none());
}
