//! Pinhole cameras: intrinsics `K`, world pose `T_C^W`, projection and back-projection (Eq. 7).
//!
//! # Conventions
//! * Camera (optical) frame: z forward along the optical axis, x right, y down.
//! * Pixel coordinates are 0-based and continuous: pixel `(u, v)` with integer `u, v` is the
//!   *centre* of column `u`, row `v`; the image spans `[-0.5, W - 0.5] × [-0.5, H - 0.5]`.
//!   The paper indexes heatmap cells from 1; hct indexes from 0 (see `spec/equations.md`).
//! * `depth` is the z coordinate in the camera frame (what a RealSense reports), not range.
//! * The pose is `T_C^W`: it maps camera-frame points to the world, as in Eq. 8.

use nalgebra::{Isometry3, Matrix3, Point2, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{ensure_finite, HctError, Result};

/// Points with camera-frame depth below this (metres) are not projected.
pub const MIN_PROJECTION_DEPTH: f64 = 1e-6;

/// Pinhole intrinsics and image size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

impl Default for Intrinsics {
    /// The RealSense D435 colour stream at 640×480 (`../shared/data/sensors.md`); hct assumes
    /// the depth stream is aligned to colour, so both share these intrinsics.
    fn default() -> Self {
        Intrinsics {
            fx: 613.8,
            fy: 613.9,
            cx: 317.1,
            cy: 248.8,
            width: 640,
            height: 480,
        }
    }
}

/// The largest focal length or principal-point coordinate [`Intrinsics::validate`] accepts,
/// pixels (a D435's is about 600).
pub const MAX_FOCAL_PX: f64 = 1e6;

/// The longest image side [`Intrinsics::validate`] accepts, pixels.
pub const MAX_IMAGE_SIDE: u32 = 8192;

impl Intrinsics {
    /// Validated intrinsics.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, width: u32, height: u32) -> Result<Self> {
        let k = Intrinsics {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
        };
        k.validate()?;
        Ok(k)
    }

    /// Errors unless the focal lengths are positive and at most [`MAX_FOCAL_PX`], the
    /// principal point within [`MAX_FOCAL_PX`] of the origin and the image non-empty with
    /// sides of at most [`MAX_IMAGE_SIDE`] pixels (a principal point of `f64::MAX` made
    /// back-projection return NaN, and sides of 100000 px aborted on allocation).
    pub fn validate(&self) -> Result<()> {
        ensure_finite("camera intrinsics", &[self.fx, self.fy, self.cx, self.cy])?;
        if self.fx > MAX_FOCAL_PX
            || self.fy > MAX_FOCAL_PX
            || self.cx.abs() > MAX_FOCAL_PX
            || self.cy.abs() > MAX_FOCAL_PX
        {
            return Err(HctError::InvalidSetting {
                name: "fx/fy/cx/cy",
                reason: format!(
                    "must be at most {MAX_FOCAL_PX} px in magnitude, got {}, {}, {}, {}",
                    self.fx, self.fy, self.cx, self.cy
                ),
            });
        }
        if self.width > MAX_IMAGE_SIDE || self.height > MAX_IMAGE_SIDE {
            return Err(HctError::InvalidSetting {
                name: "width/height",
                reason: format!(
                    "image sides must be at most {MAX_IMAGE_SIDE} px, got {}x{}",
                    self.width, self.height
                ),
            });
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(HctError::InvalidSetting {
                name: "fx/fy",
                reason: format!("focal lengths must be > 0, got {} and {}", self.fx, self.fy),
            });
        }
        if self.width == 0 || self.height == 0 {
            return Err(HctError::InvalidSetting {
                name: "width/height",
                reason: format!(
                    "image must be non-empty, got {}x{}",
                    self.width, self.height
                ),
            });
        }
        Ok(())
    }

    /// The matrix `K`.
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Mean focal length `(fx + fy) / 2`, the `f` of Eq. 14.
    pub fn focal(&self) -> f64 {
        0.5 * (self.fx + self.fy)
    }

    /// Whether a (continuous) pixel lies inside the image.
    pub fn contains(&self, pixel: &Point2<f64>) -> bool {
        pixel.x >= -0.5
            && pixel.y >= -0.5
            && pixel.x < f64::from(self.width) - 0.5
            && pixel.y < f64::from(self.height) - 0.5
    }
}

/// A calibrated camera: intrinsics and its pose in the world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    intrinsics: Intrinsics,
    pose: Isometry3<f64>,
}

impl Camera {
    /// A camera with pose `T_C^W` (camera frame to world). Errors on invalid intrinsics or a
    /// non-finite pose.
    pub fn new(intrinsics: Intrinsics, pose: Isometry3<f64>) -> Result<Self> {
        intrinsics.validate()?;
        validate_pose(&pose)?;
        Ok(Camera { intrinsics, pose })
    }

    /// A camera at `eye` looking at `target`, with image "up" as close to `up` as possible.
    ///
    /// Errors ([`HctError::Degenerate`]) when `eye == target` or the viewing direction is
    /// parallel to `up`; [`HctError::NonFinite`] on non-finite input.
    pub fn look_at(
        intrinsics: Intrinsics,
        eye: Point3<f64>,
        target: Point3<f64>,
        up: Vector3<f64>,
    ) -> Result<Self> {
        ensure_finite("camera look-at eye", eye.coords.as_slice())?;
        ensure_finite("camera look-at target", target.coords.as_slice())?;
        ensure_finite("camera look-at up", up.as_slice())?;
        let forward = target - eye;
        if forward.norm() < 1e-9 {
            return Err(HctError::Degenerate {
                what: "camera pose",
                reason: "eye and target coincide".to_owned(),
            });
        }
        let z = forward.normalize();
        let x = z.cross(&up);
        if x.norm() < 1e-9 * up.norm().max(1e-300) || up.norm() < 1e-12 {
            return Err(HctError::Degenerate {
                what: "camera pose",
                reason: "viewing direction is parallel to `up` (or `up` is zero)".to_owned(),
            });
        }
        let x = x.normalize();
        let y = z.cross(&x); // points down in the image
        let rot = nalgebra::Rotation3::from_basis_unchecked(&[x, y, z]);
        let pose = Isometry3::from_parts(
            Translation3::from(eye.coords),
            UnitQuaternion::from_rotation_matrix(&rot),
        );
        Camera::new(intrinsics, pose)
    }

    /// The intrinsics.
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.intrinsics
    }

    /// The pose `T_C^W`.
    pub fn pose(&self) -> &Isometry3<f64> {
        &self.pose
    }

    /// Moves the camera (a pan-tilt mount does this every frame). Errors on a non-finite pose.
    pub fn set_pose(&mut self, pose: Isometry3<f64>) -> Result<()> {
        validate_pose(&pose)?;
        self.pose = pose;
        Ok(())
    }

    /// The camera's optical centre in the world.
    pub fn center(&self) -> Point3<f64> {
        Point3::from(self.pose.translation.vector)
    }

    /// World point to camera frame.
    pub fn world_to_camera(&self, p: &Point3<f64>) -> Point3<f64> {
        self.pose.inverse_transform_point(p)
    }

    /// Camera-frame point to world.
    pub fn camera_to_world(&self, p: &Point3<f64>) -> Point3<f64> {
        self.pose.transform_point(p)
    }

    /// Pinhole projection of a camera-frame point, `(fx·x/z + cx, fy·y/z + cy)`.
    /// `None` for a point behind (or on) the image plane or with a non-finite coordinate.
    pub fn project_camera(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        let usable =
            p.z.is_finite() && p.z >= MIN_PROJECTION_DEPTH && p.x.is_finite() && p.y.is_finite();
        if !usable {
            return None;
        }
        let k = &self.intrinsics;
        Some(Point2::new(
            k.fx * p.x / p.z + k.cx,
            k.fy * p.y / p.z + k.cy,
        ))
    }

    /// Projection of a world point (see [`Camera::project_camera`]); may fall outside the image.
    pub fn project(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        self.project_camera(&self.world_to_camera(p))
    }

    /// Eq. 7: `p̄^C = d · K⁻¹ · [u, v, 1]ᵀ`, the camera-frame point at depth `d` behind `pixel`.
    ///
    /// Errors on a non-finite pixel or a depth that is not finite and positive.
    pub fn back_project(&self, pixel: &Point2<f64>, depth: f64) -> Result<Point3<f64>> {
        ensure_finite("pixel", pixel.coords.as_slice())?;
        if !(depth.is_finite() && depth > 0.0) {
            return Err(HctError::InvalidSetting {
                name: "depth",
                reason: format!("back-projection needs a finite depth > 0, got {depth}"),
            });
        }
        let k = &self.intrinsics;
        Ok(Point3::new(
            depth * (pixel.x - k.cx) / k.fx,
            depth * (pixel.y - k.cy) / k.fy,
            depth,
        ))
    }

    /// [`Camera::back_project`] moved to the world frame.
    pub fn back_project_world(&self, pixel: &Point2<f64>, depth: f64) -> Result<Point3<f64>> {
        Ok(self.camera_to_world(&self.back_project(pixel, depth)?))
    }

    /// Field-of-view test: the point is in front of the camera and projects inside the image.
    pub fn in_fov(&self, p: &Point3<f64>) -> bool {
        self.project(p)
            .is_some_and(|px| self.intrinsics.contains(&px))
    }
}

fn validate_pose(pose: &Isometry3<f64>) -> Result<()> {
    ensure_finite(
        "camera pose translation",
        pose.translation.vector.as_slice(),
    )?;
    let q = pose.rotation.quaternion();
    ensure_finite("camera pose rotation", q.coords.as_slice())?;
    if (q.norm() - 1.0).abs() > 1e-6 {
        return Err(HctError::Degenerate {
            what: "camera pose",
            reason: format!("rotation quaternion has norm {}, not 1", q.norm()),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 19, W6: `Intrinsics::new(500, 500, f64::MAX, …)` was accepted and
    /// back-projection returned NaN; sides of 100000 px aborted on allocation (D1).
    #[test]
    fn intrinsics_out_of_any_camera_range_are_errors() {
        assert!(Intrinsics::new(500.0, 500.0, f64::MAX, 240.0, 640, 480).is_err());
        assert!(Intrinsics::new(1e7, 500.0, 320.0, 240.0, 640, 480).is_err());
        assert!(Intrinsics::new(500.0, 500.0, 320.0, 240.0, 100_000, 480).is_err());
        assert!(Intrinsics::new(500.0, 500.0, 320.0, 240.0, MAX_IMAGE_SIDE, 480).is_ok());
        assert!(Intrinsics::new(MAX_FOCAL_PX, 500.0, -MAX_FOCAL_PX, 240.0, 640, 480).is_ok());
    }

    #[test]
    fn look_at_points_the_optical_axis() {
        let cam = Camera::look_at(
            Intrinsics::default(),
            Point3::new(2.0, 0.0, 1.0),
            Point3::new(0.0, 0.0, 1.0),
            Vector3::z(),
        )
        .unwrap();
        let px = cam.project(&Point3::new(0.0, 0.0, 1.0)).unwrap();
        assert!((px.x - 317.1).abs() < 1e-9 && (px.y - 248.8).abs() < 1e-9);
        // A point above the target is above the centre in the image (smaller v).
        let up = cam.project(&Point3::new(0.0, 0.0, 1.5)).unwrap();
        assert!(up.y < px.y);
        assert!(cam.in_fov(&Point3::new(0.0, 0.0, 1.0)));
        assert!(
            !cam.in_fov(&Point3::new(4.0, 0.0, 1.0)),
            "behind the camera"
        );
    }

    #[test]
    fn bad_cameras_are_errors() {
        let k = Intrinsics::default();
        assert!(Intrinsics::new(0.0, 1.0, 0.0, 0.0, 10, 10).is_err());
        assert!(Intrinsics::new(f64::NAN, 1.0, 0.0, 0.0, 10, 10).is_err());
        assert!(Intrinsics::new(1.0, 1.0, 0.0, 0.0, 0, 10).is_err());
        let p = Point3::new(1.0, 1.0, 1.0);
        assert!(matches!(
            Camera::look_at(k, p, p, Vector3::z()),
            Err(HctError::Degenerate { .. })
        ));
        assert!(matches!(
            Camera::look_at(k, p, Point3::new(1.0, 1.0, 0.0), Vector3::z()),
            Err(HctError::Degenerate { .. })
        ));
        let mut bad = Isometry3::identity();
        bad.translation.vector.x = f64::INFINITY;
        assert!(Camera::new(k, bad).is_err());
        let cam = Camera::new(k, Isometry3::identity()).unwrap();
        assert!(cam.back_project(&Point2::new(1.0, 1.0), 0.0).is_err());
        assert!(cam.back_project(&Point2::new(f64::NAN, 1.0), 1.0).is_err());
        assert!(cam.project(&Point3::new(f64::NAN, 0.0, 1.0)).is_none());
    }
}
