//! Capped solid cylinders: the body model's keyparts, the person as an obstacle.

use nalgebra::{Point3, Rotation3, UnitVector3, Vector3};
use serde::{Deserialize, Serialize};

/// A capped solid cylinder placed in the world (a keypart of the body model, a person
/// obstacle): base disc centre, unit axis, radius and length.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Cylinder {
    /// Centre of the base disc (the joint end for limbs).
    pub base: Point3<f64>,
    /// Unit axis from base to end.
    pub axis: UnitVector3<f64>,
    /// Radius, metres.
    pub radius: f64,
    /// Length, metres.
    pub length: f64,
}

impl Cylinder {
    /// A zero-size cylinder at the origin along z (a placeholder).
    fn zero() -> Self {
        Cylinder {
            base: Point3::origin(),
            axis: Vector3::z_axis(),
            radius: 0.0,
            length: 0.0,
        }
    }

    /// Centre of the far disc.
    pub fn end(&self) -> Point3<f64> {
        self.base + self.axis.into_inner() * self.length
    }

    /// Midpoint of the axis.
    pub fn center(&self) -> Point3<f64> {
        self.base + self.axis.into_inner() * (0.5 * self.length)
    }

    /// Distance from `p` to the cylinder's surface, negative inside (exact, capped cylinder).
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        let d = p - self.base;
        let t = d.dot(&self.axis);
        let radial = (d - self.axis.into_inner() * t).norm() - self.radius;
        let axial = (t - 0.5 * self.length).abs() - 0.5 * self.length;
        if radial > 0.0 && axial > 0.0 {
            // Not `hypot`: a libm call ten times the cost, guarding overflow that distances
            // in a room cannot reach.
            (radial * radial + axial * axial).sqrt()
        } else {
            radial.max(axial)
        }
    }

    /// A rotation taking the world z axis onto the cylinder's axis (roll left at zero).
    pub fn axis_rotation(&self) -> Rotation3<f64> {
        Rotation3::rotation_between(&Vector3::z(), &self.axis).unwrap_or_else(|| {
            // Axis is -z: rotate π about x.
            Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        })
    }
}

impl Default for Cylinder {
    /// A zero-size cylinder at the origin along z.
    fn default() -> Self {
        Cylinder::zero()
    }
}
