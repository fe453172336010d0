//! Shared proptest strategies for hct's property tests. The tests themselves live in
//! `tests/`, one file per part of the paper; `spec/equations.md` names each property.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use hct_core::camera::{Camera, Intrinsics};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;

/// A finite coordinate in `[-lim, lim]`.
pub fn coord(lim: f64) -> impl Strategy<Value = f64> {
    -lim..lim
}

/// A point in the cube `[-lim, lim]³`.
pub fn point(lim: f64) -> impl Strategy<Value = Point3<f64>> {
    (coord(lim), coord(lim), coord(lim)).prop_map(|(x, y, z)| Point3::new(x, y, z))
}

/// A uniformly random rotation (from a normalised Gaussian-ish 4-vector).
pub fn rotation() -> impl Strategy<Value = UnitQuaternion<f64>> {
    (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0)
        .prop_filter("non-degenerate quaternion", |(w, i, j, k)| {
            w * w + i * i + j * j + k * k > 1e-3
        })
        .prop_map(|(w, i, j, k)| {
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, i, j, k))
        })
}

/// A rigid transform with translation in `[-lim, lim]³`.
pub fn isometry(lim: f64) -> impl Strategy<Value = Isometry3<f64>> {
    (point(lim), rotation())
        .prop_map(|(p, r)| Isometry3::from_parts(Translation3::from(p.coords), r))
}

/// Plausible intrinsics: focal 200–1200 px, principal point near the centre, 64–1280 px.
pub fn intrinsics() -> impl Strategy<Value = Intrinsics> {
    (
        200.0f64..1200.0,
        0.9f64..1.1,
        64u32..1280,
        48u32..960,
        -0.1f64..0.1,
        -0.1f64..0.1,
    )
        .prop_map(|(f, aspect, w, h, ox, oy)| Intrinsics {
            fx: f,
            fy: f * aspect,
            cx: f64::from(w) * (0.5 + ox),
            cy: f64::from(h) * (0.5 + oy),
            width: w,
            height: h,
        })
}

/// A camera with random intrinsics and pose.
pub fn camera() -> impl Strategy<Value = Camera> {
    (intrinsics(), isometry(5.0)).prop_map(|(k, pose)| Camera::new(k, pose).unwrap())
}

/// A confidence in `[0, 1]`.
pub fn confidence() -> impl Strategy<Value = f64> {
    0.0f64..=1.0
}

/// A unit vector.
pub fn unit_vector() -> impl Strategy<Value = Vector3<f64>> {
    point(1.0)
        .prop_filter("non-zero", |p| p.coords.norm() > 1e-3)
        .prop_map(|p| p.coords.normalize())
}
