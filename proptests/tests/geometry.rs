//! Closed-form distances of the collision world against brute force.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_plan::world::{segment_box_distance, segment_segment_distance};
use hct_proptests::point;
use nalgebra::{Point3, Vector3};
use proptest::prelude::*;

fn lerp(a: &Point3<f64>, b: &Point3<f64>, t: f64) -> Point3<f64> {
    a + (b - a) * t
}

fn point_box(p: &Point3<f64>, h: &Vector3<f64>) -> f64 {
    Vector3::from_fn(|i, _| (p[i].abs() - h[i]).max(0.0)).norm()
}

proptest! {
    /// The exact segment–box distance is never above a dense sample of the segment and
    /// within the sampling error of its minimum.
    #[test]
    fn segment_box_matches_sampling(a in point(2.0), b in point(2.0), h in prop::array::uniform3(0.01f64..1.0)) {
        let h = Vector3::from(h);
        let exact = segment_box_distance(&a, &b, &h);
        let n = 4000;
        let sampled = (0..=n).map(|k| point_box(&lerp(&a, &b, k as f64 / n as f64), &h)).fold(f64::INFINITY, f64::min);
        prop_assert!(exact <= sampled + 1e-12);
        prop_assert!(sampled - exact <= (b - a).norm() / n as f64 + 1e-9, "exact {} sampled {}", exact, sampled);
    }

    /// Segment–segment distance against a grid over both parameters.
    #[test]
    fn segment_segment_matches_sampling(a in point(1.0), b in point(1.0), c in point(1.0), d in point(1.0)) {
        let exact = segment_segment_distance(&a, &b, &c, &d);
        let n = 300;
        let mut best = f64::INFINITY;
        for i in 0..=n {
            let p = lerp(&a, &b, i as f64 / n as f64);
            // For fixed p the closest point on cd is a clamped projection.
            let cd = d - c;
            let t = if cd.norm_squared() > 0.0 { ((p - c).dot(&cd) / cd.norm_squared()).clamp(0.0, 1.0) } else { 0.0 };
            best = best.min((p - lerp(&c, &d, t)).norm());
        }
        prop_assert!(exact <= best + 1e-12);
        prop_assert!(best - exact <= (b - a).norm() / n as f64 + 1e-9);
    }
}
