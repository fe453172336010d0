//! Capsules: the convex envelope of robot links, person keyparts and obstacles.

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{ensure_finite, HctError, Result};

/// The set of points within `radius` of the segment `a`–`b`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Capsule {
    /// One end of the axis segment.
    pub a: Point3<f64>,
    /// The other end (equal to `a` for a sphere).
    pub b: Point3<f64>,
    /// Radius, metres.
    pub radius: f64,
}

impl Capsule {
    /// A capsule. Errors on non-finite input or a negative radius.
    pub fn new(a: Point3<f64>, b: Point3<f64>, radius: f64) -> Result<Self> {
        ensure_finite("capsule", a.coords.as_slice())?;
        ensure_finite("capsule", b.coords.as_slice())?;
        ensure_finite("capsule radius", &[radius])?;
        if radius < 0.0 {
            return Err(HctError::InvalidSetting {
                name: "radius",
                reason: format!("capsule radius must be >= 0, got {radius}"),
            });
        }
        Ok(Capsule { a, b, radius })
    }

    /// The closest point of the axis segment to `p`.
    pub fn closest_on_axis(&self, p: &Point3<f64>) -> Point3<f64> {
        let ab = self.b - self.a;
        let len2 = ab.norm_squared();
        if len2 <= 0.0 {
            return self.a;
        }
        let t = ((p - self.a).dot(&ab) / len2).clamp(0.0, 1.0);
        self.a + ab * t
    }

    /// Signed distance from `p` to the surface (negative inside).
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        (p - self.closest_on_axis(p)).norm() - self.radius
    }

    /// Whether `p` is inside or on the capsule.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        self.signed_distance(p) <= 0.0
    }

    /// The capsule moved by `iso`.
    pub fn transformed(&self, iso: &Isometry3<f64>) -> Capsule {
        Capsule {
            a: iso * self.a,
            b: iso * self.b,
            radius: self.radius,
        }
    }

    /// The capsule grown by `padding` metres.
    pub fn padded(&self, padding: f64) -> Capsule {
        Capsule {
            radius: self.radius + padding,
            ..*self
        }
    }

    /// Volume, m³.
    pub fn volume(&self) -> f64 {
        let r = self.radius;
        std::f64::consts::PI * r * r * ((self.b - self.a).norm() + 4.0 / 3.0 * r)
    }

    /// The capsule containing a box of half extents `half` centred at `pose`: its axis runs
    /// along the box's longest side, its radius is the half-diagonal of the other two sides.
    pub fn enclosing_box(pose: &Isometry3<f64>, half: &Vector3<f64>) -> Result<Capsule> {
        ensure_finite("box half extents", half.as_slice())?;
        if half.iter().any(|&h| h < 0.0) {
            return Err(HctError::InvalidSetting {
                name: "size",
                reason: "box sizes must be >= 0".to_owned(),
            });
        }
        let long = half.imax();
        let (i, j) = ((long + 1) % 3, (long + 2) % 3);
        let radius = half[i].hypot(half[j]);
        let mut axis = Vector3::zeros();
        axis[long] = half[long];
        Capsule::new(
            pose * Point3::from(-axis),
            pose * Point3::from(axis),
            radius,
        )
    }

    /// The capsule containing a cylinder (radius `r`, length `l`, axis along local z, centred
    /// at `pose`, as in URDF).
    pub fn enclosing_cylinder(pose: &Isometry3<f64>, r: f64, l: f64) -> Result<Capsule> {
        let h = Point3::new(0.0, 0.0, 0.5 * l);
        Capsule::new(pose * Point3::from(-h.coords), pose * h, r)
    }
}
