//! Extension (issue 14): limb ends a camera detected but no camera lifted, placed on their
//! pixel rays for the hierarchical pass's start.
//!
//! A hidden elbow or wrist is detected where it projects, but the depth under its pixel is
//! whatever hides it (the torso, seen from behind), and its lift is dropped
//! ([`without_lifts_inside`](crate::tree::sense::without_lifts_inside),
//! [`without_implausible_lifts`](crate::tree::sense::without_implausible_lifts)). Without a
//! fused end, the hierarchical pass starts the limb at its last angles and registers it to
//! its cloud, which is then the occluder's surface: the arm is fitted across the back. The
//! ray says more than that: the keypoint lies on it, a segment's length from its parent
//! keypoint, and not in front of the surface the camera saw there (free space). That leaves
//! at most two points, where the ray meets the sphere about the parent; the one nearer the
//! prediction is taken.

use crate::body::{BodyModel, BodyPose, Keypart, Keypoint};
use crate::error::{HctError, Result};
use crate::tree::refine::RayObservation;
use nalgebra::Point3;

/// Settings of the ray starts ([`BodySettings::ray_start`](crate::tree::sense::BodySettings::ray_start)).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RayStartSettings {
    /// How far in front of the surface seen at its pixel a limb end may be placed, metres
    /// (depth noise and the limb's own radius; default 0.03).
    pub slack: f64,
    /// The least detection confidence of a ray used (default 0.1: a start, not a
    /// measurement — a hidden joint's detection is weak but still points the limb; the
    /// refinement takes rays from [`BodySettings::pixel_ray_confidence`](crate::tree::sense::BodySettings::pixel_ray_confidence) up).
    pub min_confidence: f64,
}

impl Default for RayStartSettings {
    fn default() -> Self {
        RayStartSettings {
            slack: 0.03,
            min_confidence: 0.1,
        }
    }
}

impl RayStartSettings {
    /// Errors on a slack that is negative or not finite, or a confidence outside `[0, 1]`.
    pub fn validate(&self) -> Result<()> {
        if !(self.slack.is_finite() && self.slack >= 0.0) {
            return Err(HctError::InvalidSetting {
                name: "ray_start.slack",
                reason: format!("must be finite and >= 0, got {}", self.slack),
            });
        }
        if !(0.0..=1.0).contains(&self.min_confidence) {
            return Err(HctError::InvalidSetting {
                name: "ray_start.min_confidence",
                reason: format!("must be in [0, 1], got {}", self.min_confidence),
            });
        }
        Ok(())
    }
}

/// The limbs, each after the limb it hangs from.
const LIMBS: [Keypart; 8] = [
    Keypart::LeftUpperArm,
    Keypart::RightUpperArm,
    Keypart::LeftUpperLeg,
    Keypart::RightUpperLeg,
    Keypart::LeftLowerArm,
    Keypart::RightLowerArm,
    Keypart::LeftLowerLeg,
    Keypart::RightLowerLeg,
];

/// The points of `ray` at `length` from `joint` that do not lie in front of the surface the
/// ray saw (`ray.range`) by more than `slack`, nor behind the camera. Where the ray passes
/// farther than `length` from `joint`, the one point of the sphere nearest the ray stands
/// for both (the limb points as near the ray as it can). At most two points; none for a
/// length that is not positive and finite.
pub fn ray_sphere_points(
    ray: &RayObservation,
    joint: &Point3<f64>,
    length: f64,
    slack: f64,
) -> Vec<Point3<f64>> {
    if !(length.is_finite() && length > 0.0) {
        return Vec::new();
    }
    let d = ray.direction.into_inner();
    let v = joint - ray.origin;
    let t0 = v.dot(&d);
    let across2 = (v - d * t0).norm_squared();
    let ok = |t: f64| t > 0.0 && t >= ray.range - slack;
    let disc = length * length - across2;
    if disc < 0.0 {
        if !ok(t0) {
            return Vec::new();
        }
        let q = ray.origin + d * t0;
        return (q - joint)
            .try_normalize(1e-12)
            .map(|u| vec![joint + u * length])
            .unwrap_or_default();
    }
    let h = disc.sqrt();
    [t0 - h, t0 + h]
        .into_iter()
        .filter(|&t| ok(t))
        .map(|t| ray.origin + d * t)
        .collect()
}

/// `keypoints` (this frame's fused keypoints) with each elbow, wrist, knee and ankle that is
/// not fused but has a ray in `rays` (detected, not lifted:
/// [`pixel_rays`](crate::tree::refine::pixel_rays)) placed on the most confident such ray
/// by [`ray_sphere_points`], from its parent keypoint (fused, placed so before it, or else
/// `predicted`'s) at its segment's length in `model`. A point more than `inside` metres
/// inside `predicted`'s torso cylinder is not a place for a limb's axis (the seen surface
/// was the torso's near side, and the near crossing lies within it); of two points left,
/// the one nearer `predicted`'s keypoint is taken. A keypoint whose rays leave no point
/// stays unfused. The result is a start for the hierarchical pass, not a measurement: the
/// refinement still takes the detections as rays.
///
/// Errors on a `slack` or `inside` that is negative or NaN (`inside` may be infinite: no
/// test), or a `slack` that is infinite.
pub fn keypoints_on_rays(
    model: &BodyModel,
    keypoints: &[Option<Point3<f64>>; Keypoint::COUNT],
    rays: &[RayObservation],
    predicted: &BodyPose,
    slack: f64,
    inside: f64,
) -> Result<[Option<Point3<f64>>; Keypoint::COUNT]> {
    if !(slack.is_finite() && slack >= 0.0) {
        return Err(HctError::InvalidSetting {
            name: "ray_start.slack",
            reason: format!("must be finite and >= 0, got {slack}"),
        });
    }
    if inside.is_nan() || inside < 0.0 {
        return Err(HctError::InvalidSetting {
            name: "inside_torso",
            reason: format!("must be >= 0 (infinite: no test), got {inside}"),
        });
    }
    let torso = predicted.cylinder(Keypart::Torso);
    let predicted = &predicted.keypoints;
    let mut out = *keypoints;
    for part in LIMBS {
        let &[parent, end] = part.keypoints() else {
            continue;
        };
        if out[end.index()].is_some() {
            continue;
        }
        let joint = out[parent.index()].unwrap_or(predicted[parent.index()]);
        let length = model.part(part).length;
        let target = predicted[end.index()];
        let best = rays
            .iter()
            .filter(|r| r.keypoint == end && r.confidence.is_finite())
            .filter_map(|r| {
                let p = ray_sphere_points(r, &joint, length, slack)
                    .into_iter()
                    .filter(|p| torso.signed_distance(p) >= -inside)
                    .min_by(|a, b| (a - target).norm().total_cmp(&(b - target).norm()))?;
                Some((r.confidence, p))
            })
            .max_by(|a, b| a.0.total_cmp(&b.0));
        out[end.index()] = best.map(|(_, p)| p);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Unit, Vector3};

    fn ray(origin: Point3<f64>, toward: Point3<f64>, range: f64) -> RayObservation {
        RayObservation {
            keypoint: Keypoint::LeftElbow,
            origin,
            direction: Unit::new_normalize(toward - origin),
            range,
            confidence: 0.5,
        }
    }

    /// The settings are validated: a slack that is negative or not finite, a confidence
    /// outside `[0, 1]` are errors; the defaults pass.
    #[test]
    fn the_settings_are_validated() {
        assert!(RayStartSettings::default().validate().is_ok());
        for (slack, min_confidence) in [
            (-0.01, 0.1),
            (f64::NAN, 0.1),
            (f64::INFINITY, 0.1),
            (0.03, 1.5),
            (0.03, f64::NAN),
        ] {
            assert!(RayStartSettings {
                slack,
                min_confidence
            }
            .validate()
            .is_err());
        }
    }

    /// A ray through the sphere gives both crossings without a seen surface, only the far
    /// one when the near one lies in front of the surface seen, and the sphere's nearest
    /// point when it passes outside; a bad length gives none.
    #[test]
    fn the_ray_meets_the_sphere_behind_what_the_camera_saw() {
        let joint = Point3::new(0.0, 0.0, 0.0);
        let r = ray(Point3::new(-2.0, 0.1, 0.0), Point3::new(0.0, 0.1, 0.0), 0.0);
        let both = ray_sphere_points(&r, &joint, 0.3, 0.0);
        assert_eq!(both.len(), 2);
        for p in &both {
            assert!(((p - joint).norm() - 0.3).abs() < 1e-12);
        }
        // The camera saw a surface at x = -0.1: the near crossing (x < -0.28) is free space.
        let seen = ray(Point3::new(-2.0, 0.1, 0.0), Point3::new(0.0, 0.1, 0.0), 1.9);
        let far = ray_sphere_points(&seen, &joint, 0.3, 0.03);
        assert_eq!(far.len(), 1);
        assert!(far[0].x > 0.0);
        let outside = ray(Point3::new(-2.0, 0.5, 0.0), Point3::new(0.0, 0.5, 0.0), 0.0);
        let near = ray_sphere_points(&outside, &joint, 0.3, 0.0);
        assert_eq!(near.len(), 1);
        assert!((near[0] - Point3::new(0.0, 0.3, 0.0)).norm() < 1e-12);
        for bad in [0.0, -1.0, f64::NAN] {
            assert!(ray_sphere_points(&r, &joint, bad, 0.0).is_empty());
        }
    }

    /// An unlifted elbow is placed where its ray meets the sphere about the shoulder and
    /// not in front of the surface seen, the wrist then from that elbow, whatever the
    /// prediction says; fused keypoints are kept; a bad slack is an error.
    #[test]
    fn hidden_limb_ends_are_placed_on_their_rays() {
        let model = BodyModel::default();
        let pose = model
            .forward_kinematics(&crate::body::BodyState::default())
            .unwrap();
        let truth = pose.keypoints;
        let mut fused = truth.map(Some);
        fused[Keypoint::LeftElbow.index()] = None;
        fused[Keypoint::LeftWrist.index()] = None;
        // The camera looks along +x at the truth and saw a surface 2 cm in front of each
        // keypoint (the limb's near side): the ray's near crossing is free space.
        let shoulder = truth[Keypoint::LeftShoulder.index()];
        let origin = shoulder + Vector3::new(-2.0, 0.3, 0.2);
        let rays: Vec<RayObservation> = [Keypoint::LeftElbow, Keypoint::LeftWrist]
            .into_iter()
            .map(|k| {
                let t = truth[k.index()];
                let range = (t - origin).norm() - 0.02;
                RayObservation {
                    keypoint: k,
                    ..ray(origin, t, range)
                }
            })
            .collect();
        // The prediction has the arm elsewhere (raised sideways): the rays decide.
        let mut predicted = pose.clone();
        predicted.keypoints[Keypoint::LeftElbow.index()] = shoulder + Vector3::new(0.0, 0.3, 0.0);
        predicted.keypoints[Keypoint::LeftWrist.index()] = shoulder + Vector3::new(0.0, 0.55, 0.0);
        let out = keypoints_on_rays(&model, &fused, &rays, &predicted, 0.03, 0.04).unwrap();
        for k in [Keypoint::LeftElbow, Keypoint::LeftWrist] {
            let e = (out[k.index()].unwrap() - truth[k.index()]).norm();
            assert!(e < 1e-9, "{k:?} {e}");
        }
        assert_eq!(out[Keypoint::Nose.index()], fused[Keypoint::Nose.index()]);
        assert!(out[Keypoint::RightElbow.index()] == fused[Keypoint::RightElbow.index()]);
        for bad in [-0.1, f64::INFINITY, f64::NAN] {
            assert!(keypoints_on_rays(&model, &fused, &rays, &predicted, bad, 0.04).is_err());
        }
        assert!(keypoints_on_rays(&model, &fused, &rays, &predicted, 0.03, -1.0).is_err());
        assert!(keypoints_on_rays(&model, &fused, &rays, &predicted, 0.03, f64::INFINITY).is_ok());
    }
}
