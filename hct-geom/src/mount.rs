//! Pan-tilt camera mounts (paper section 5.1: two orthogonal servos per camera).
//!
//! The mount frame is fixed in the world: its z axis is the pan axis (up), its x axis is
//! where the camera looks at `pan = tilt = 0`. Tilt turns about the panned y axis; positive
//! tilt looks *down*. The camera's optical centre sits at `optical_offset` from the
//! intersection of the two axes, in the tilted frame. A "fixed" camera is a mount whose
//! angles never change.
//!
//! Servo motion is a per-axis velocity- and acceleration-limited approach to the commanded
//! angle ([`PanTiltMount::step`]), so every command profile it produces stays within the
//! limits; the FEETECH STS3215 figures of `sensors.md` are the defaults.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::{Camera, Intrinsics};
use crate::error::{ensure_finite, HctError, Result};

/// Limits of one pan-tilt mount.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PanTiltLimits {
    /// Pan range `(lower, upper)`, radians.
    pub pan: (f64, f64),
    /// Tilt range `(lower, upper)`, radians (positive looks down).
    pub tilt: (f64, f64),
    /// Largest angular speed of either servo, rad/s.
    pub max_speed: f64,
    /// Largest angular acceleration of either servo, rad/s².
    pub max_accel: f64,
}

impl Default for PanTiltLimits {
    /// ±150° pan, −60°…+80° tilt; 180 °/s (the STS3215 does 0.22 s per 60° at 12 V, about
    /// 270 °/s without load; a camera is a load) and 15 rad/s² (our assumption: the servo
    /// data sheet gives no acceleration figure).
    fn default() -> Self {
        PanTiltLimits {
            pan: (-150f64.to_radians(), 150f64.to_radians()),
            tilt: (-60f64.to_radians(), 80f64.to_radians()),
            max_speed: std::f64::consts::PI,
            max_accel: 15.0,
        }
    }
}

impl PanTiltLimits {
    /// Errors on non-finite values, empty ranges or non-positive speed / acceleration.
    pub fn validate(&self) -> Result<()> {
        ensure_finite(
            "pan-tilt limits",
            &[
                self.pan.0,
                self.pan.1,
                self.tilt.0,
                self.tilt.1,
                self.max_speed,
                self.max_accel,
            ],
        )?;
        if self.pan.0 > self.pan.1 || self.tilt.0 > self.tilt.1 {
            return Err(HctError::InvalidSetting {
                name: "pan-tilt range",
                reason: "lower limit above upper limit".to_owned(),
            });
        }
        if self.tilt.0 < -std::f64::consts::FRAC_PI_2 || self.tilt.1 > std::f64::consts::FRAC_PI_2 {
            return Err(HctError::InvalidSetting {
                name: "tilt range",
                reason: "tilt must stay within ±90°".to_owned(),
            });
        }
        if self.max_speed <= 0.0 || self.max_accel <= 0.0 {
            return Err(HctError::InvalidSetting {
                name: "pan-tilt speed",
                reason: "max_speed and max_accel must be > 0".to_owned(),
            });
        }
        Ok(())
    }

    /// `(pan, tilt)` clamped into the ranges.
    pub fn clamp(&self, pan: f64, tilt: f64) -> (f64, f64) {
        (
            pan.clamp(self.pan.0, self.pan.1),
            tilt.clamp(self.tilt.0, self.tilt.1),
        )
    }
}

/// Angles and rates of a mount at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PanTiltState {
    /// Pan angle, radians.
    pub pan: f64,
    /// Tilt angle, radians.
    pub tilt: f64,
    /// Pan rate, rad/s.
    pub pan_rate: f64,
    /// Tilt rate, rad/s.
    pub tilt_rate: f64,
}

/// One camera's pan-tilt mount.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PanTiltMount {
    base: Isometry3<f64>,
    optical_offset: Vector3<f64>,
    limits: PanTiltLimits,
    fixed: bool,
}

/// Optical frame (x right, y down, z forward) in the mount's forward-left-up frame.
fn optical() -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    ))
}

impl PanTiltMount {
    /// A mount at `base` (mount frame to world). `fixed` mounts ignore commands.
    ///
    /// Errors on a non-finite pose or offset, or invalid limits.
    pub fn new(
        base: Isometry3<f64>,
        optical_offset: Vector3<f64>,
        limits: PanTiltLimits,
        fixed: bool,
    ) -> Result<Self> {
        ensure_finite("mount pose", base.translation.vector.as_slice())?;
        ensure_finite("mount pose", base.rotation.coords.as_slice())?;
        ensure_finite("mount optical offset", optical_offset.as_slice())?;
        limits.validate()?;
        Ok(PanTiltMount {
            base,
            optical_offset,
            limits,
            fixed,
        })
    }

    /// A mount at `position` whose pan axis is the world's z axis and whose zero pan looks
    /// along `heading` radians about z.
    pub fn upright(
        position: Point3<f64>,
        heading: f64,
        limits: PanTiltLimits,
        fixed: bool,
    ) -> Result<Self> {
        ensure_finite("mount heading", &[heading])?;
        let base = Isometry3::from_parts(
            Translation3::from(position.coords),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), heading),
        );
        Self::new(base, Vector3::new(0.03, 0.0, 0.04), limits, fixed)
    }

    /// The mount frame in the world.
    pub fn base(&self) -> &Isometry3<f64> {
        &self.base
    }

    /// The limits.
    pub fn limits(&self) -> &PanTiltLimits {
        &self.limits
    }

    /// Whether the mount never moves.
    pub fn is_fixed(&self) -> bool {
        self.fixed
    }

    /// The same mount, fixed (ignoring commands) or not.
    pub fn with_fixed(mut self, fixed: bool) -> Self {
        self.fixed = fixed;
        self
    }

    /// The camera pose `T_C^W` at `(pan, tilt)` (angles used as given, not clamped).
    pub fn camera_pose(&self, pan: f64, tilt: f64) -> Isometry3<f64> {
        let rot = self.base.rotation
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), pan)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), tilt);
        let centre = self.base.translation.vector + rot * self.optical_offset;
        let rot = rot * UnitQuaternion::from_rotation_matrix(&optical());
        Isometry3::from_parts(Translation3::from(centre), rot)
    }

    /// The camera with `intrinsics` at `(pan, tilt)`.
    pub fn camera(&self, intrinsics: Intrinsics, pan: f64, tilt: f64) -> Result<Camera> {
        ensure_finite("pan-tilt angles", &[pan, tilt])?;
        Camera::new(intrinsics, self.camera_pose(pan, tilt))
    }

    /// The `(pan, tilt)` that points the optical axis at `target`, clamped into the limits,
    /// and whether it was reachable unclamped.
    ///
    /// Errors ([`HctError::Degenerate`]) for a target on the pan axis at the mount itself.
    pub fn aim_at(&self, target: &Point3<f64>) -> Result<((f64, f64), bool)> {
        ensure_finite("aim target", target.coords.as_slice())?;
        let d = self.base.inverse_transform_point(target).coords;
        if d.norm() < 1e-6 {
            return Err(HctError::Degenerate {
                what: "aim target",
                reason: "target at the mount".to_owned(),
            });
        }
        // Solve ignoring the offset, then correct for it by fixed-point iteration (the offset is centimetres, so it contracts fast).
        let mut pan = d.y.atan2(d.x);
        let mut tilt = (-d.z).atan2(d.x.hypot(d.y));
        for _ in 0..12 {
            let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), pan)
                * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), tilt);
            let e = d - rot * self.optical_offset;
            pan = e.y.atan2(e.x);
            tilt = (-e.z).atan2(e.x.hypot(e.y));
        }
        let (cp, ct) = self.limits.clamp(pan, tilt);
        let reachable = (cp - pan).abs() < 1e-12 && (ct - tilt).abs() < 1e-12;
        Ok(((cp, ct), reachable))
    }

    /// Advances the servos `dt` seconds towards the commanded `(pan, tilt)` (clamped into the
    /// ranges). Each axis accelerates at most `max_accel`, never exceeds `max_speed`, brakes
    /// so as to stop at the target, and stays inside its range. A fixed mount does not move.
    ///
    /// Errors on a non-finite command or a non-positive `dt`.
    pub fn step(&self, state: &PanTiltState, command: (f64, f64), dt: f64) -> Result<PanTiltState> {
        let n = (dt / 1e-3).ceil().clamp(1.0, 10_000.0) as usize;
        self.step_with(state, command, dt, n)
    }

    /// [`PanTiltMount::step`] with `substeps` sub-steps instead of one per millisecond (a
    /// planner's cheaper prediction; the limits hold the same way). Errors as `step`, and
    /// on `substeps == 0`.
    pub fn step_with(
        &self,
        state: &PanTiltState,
        command: (f64, f64),
        dt: f64,
        substeps: usize,
    ) -> Result<PanTiltState> {
        if substeps == 0 {
            return Err(HctError::InvalidSetting {
                name: "substeps",
                reason: "must be at least 1".to_owned(),
            });
        }
        ensure_finite("pan-tilt command", &[command.0, command.1, dt])?;
        if dt <= 0.0 {
            return Err(HctError::InvalidSetting {
                name: "dt",
                reason: format!("must be > 0, got {dt}"),
            });
        }
        if self.fixed {
            return Ok(PanTiltState {
                pan_rate: 0.0,
                tilt_rate: 0.0,
                ..*state
            });
        }
        let (tp, tt) = self.limits.clamp(command.0, command.1);
        let l = &self.limits;
        let (pan, pan_rate) = axis_step(state.pan, state.pan_rate, tp, l.pan, l, dt, substeps);
        let (tilt, tilt_rate) = axis_step(state.tilt, state.tilt_rate, tt, l.tilt, l, dt, substeps);
        Ok(PanTiltState {
            pan,
            tilt,
            pan_rate,
            tilt_rate,
        })
    }
}

/// One servo axis over `dt` in `n` sub-steps.
fn axis_step(
    mut x: f64,
    mut v: f64,
    target: f64,
    range: (f64, f64),
    l: &PanTiltLimits,
    dt: f64,
    n: usize,
) -> (f64, f64) {
    let h = dt / n as f64;
    let (vmax, amax) = (l.max_speed, l.max_accel);
    for _ in 0..n {
        let e = target - x;
        // The speed from which braking at amax stops exactly at the target ...
        let mut v_des = e.signum() * (2.0 * amax * e.abs()).sqrt().min(vmax);
        // ... and never so fast that the range's end cannot be braked for.
        v_des = v_des.clamp(
            -(2.0 * amax * (x - range.0).max(0.0)).sqrt(),
            (2.0 * amax * (range.1 - x).max(0.0)).sqrt(),
        );
        let v_new = v_des.clamp(v - amax * h, v + amax * h).clamp(-vmax, vmax);
        let step = 0.5 * (v + v_new) * h;
        if step.abs() >= e.abs() && step * e >= 0.0 && v.abs() <= amax * h + 1e-12 {
            // Reaches the target within this sub-step slowly enough to stop there.
            x = target;
            v = 0.0;
            continue;
        }
        x += step;
        v = v_new;
        if x < range.0 || x > range.1 {
            // Only reachable from a state already past its braking distance.
            x = x.clamp(range.0, range.1);
            v = 0.0;
        }
    }
    (x, v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mount() -> PanTiltMount {
        PanTiltMount::upright(
            Point3::new(1.0, 0.5, 1.8),
            0.3,
            PanTiltLimits::default(),
            false,
        )
        .unwrap()
    }

    #[test]
    fn zero_angles_look_along_the_heading_with_image_down_towards_the_floor() {
        let m = mount();
        let pose = m.camera_pose(0.0, 0.0);
        let z = pose.rotation * Vector3::z();
        assert!((z - Vector3::new(0.3f64.cos(), 0.3f64.sin(), 0.0)).norm() < 1e-12);
        let y = pose.rotation * Vector3::y();
        assert!((y + Vector3::z()).norm() < 1e-12);
        // Positive tilt looks down.
        let z = m.camera_pose(0.0, 0.5).rotation * Vector3::z();
        assert!(z.z < -0.4);
    }

    #[test]
    fn aim_at_points_the_optical_axis_at_the_target() {
        let m = mount();
        let target = Point3::new(2.5, 1.0, 0.9);
        let ((p, t), ok) = m.aim_at(&target).unwrap();
        assert!(ok);
        let cam = m.camera(Intrinsics::default(), p, t).unwrap();
        let c = cam.world_to_camera(&target);
        assert!(c.x.abs() < 1e-9 && c.y.abs() < 1e-9 && c.z > 0.0, "{c}");
        assert!(m.aim_at(&m.base().translation.vector.into()).is_err());
    }

    #[test]
    fn step_respects_speed_and_accel_and_arrives() {
        let m = mount();
        let l = *m.limits();
        let mut s = PanTiltState::default();
        let dt = 0.1;
        for _ in 0..40 {
            let n = m.step(&s, (1.5, 0.7), dt).unwrap();
            assert!(n.pan_rate.abs() <= l.max_speed + 1e-9);
            assert!((n.pan_rate - s.pan_rate).abs() <= l.max_accel * dt + 1e-9);
            assert!((n.pan - s.pan).abs() <= l.max_speed * dt + 1e-9);
            s = n;
        }
        assert!(
            (s.pan - 1.5).abs() < 1e-9 && (s.tilt - 0.7).abs() < 1e-9,
            "{s:?}"
        );
        // Out-of-range commands are clamped.
        for _ in 0..40 {
            s = m.step(&s, (10.0, -10.0), dt).unwrap();
        }
        assert!((s.pan - l.pan.1).abs() < 1e-9 && (s.tilt - l.tilt.0).abs() < 1e-9);
        assert!(m.step(&s, (f64::NAN, 0.0), dt).is_err());
        assert!(m.step(&s, (0.0, 0.0), 0.0).is_err());
    }

    #[test]
    fn fixed_mount_never_moves_and_bad_limits_are_rejected() {
        let m =
            PanTiltMount::upright(Point3::origin(), 0.0, PanTiltLimits::default(), true).unwrap();
        let s = PanTiltState {
            pan: 0.2,
            ..Default::default()
        };
        assert_eq!(m.step(&s, (1.0, 1.0), 0.1).unwrap().pan, 0.2);
        let bad = PanTiltLimits {
            max_speed: 0.0,
            ..Default::default()
        };
        assert!(PanTiltMount::upright(Point3::origin(), 0.0, bad, false).is_err());
    }
}
