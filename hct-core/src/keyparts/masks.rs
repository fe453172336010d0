//! Keypart masks (paper section 4.3; Eq. 12–13, the issues' Eq. 13–14): the mask keypoints of
//! Eq. 12 (fused keypoints projected into the camera, the detector's own 2D estimate where a
//! keypoint was not fused) and one isosceles trapezoid per present keypart (Eq. 13). The
//! label images and the cloud extraction that use them are [`labels`](super::labels).
//!
//! **Reading of Eq. 13.** `L_{j,b} = f·R_j / d_{j,b}` is taken as the *half*-width of base
//! `b`: a cylinder of radius `R` at depth `d` projects to a band `2fR/d` pixels wide, so a
//! trapezoid whose bases extend `L` either side of their midpoints is exactly as wide as the
//! cylinder's image. Reading `L` as the full width would mask only the middle half of each
//! limb.

use nalgebra::{Point2, Point3, Vector2};

use crate::body::{BodyModel, Keypart, Keypoint};
use crate::keypoints::depth::{DepthImage, DepthSampler};
use crate::keypoints::fusion::FusedKeypoint;
use crate::keypoints::heatmap::Detections2D;
use hct_geom::camera::Camera;
use hct_geom::error::Result;

/// A mask keypoint (Eq. 12): where keypoint `k` lies in this camera's image, and the depth of
/// the fused point when the position came from fusion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MaskKeypoint {
    /// Pixel position.
    pub pixel: Point2<f64>,
    /// Camera-frame depth of the fused keypoint, when it was fused and lies in front.
    pub depth: Option<f64>,
}

/// Eq. 12 for one camera: fused keypoints (`k ∈ K_E`) projected, `K p̄* / d*`; the others
/// (and fused ones behind the camera) keep the detector's 2D estimate.
pub fn mask_keypoints(
    camera: &Camera,
    detections: &Detections2D,
    fused: &[Option<FusedKeypoint>; Keypoint::COUNT],
) -> [MaskKeypoint; Keypoint::COUNT] {
    let mut out = [MaskKeypoint {
        pixel: Point2::origin(),
        depth: None,
    }; Keypoint::COUNT];
    for kp in Keypoint::ALL {
        let det = detections.get(kp).pixel;
        out[kp.index()] = fused[kp.index()]
            .and_then(|f| {
                let pc = camera.world_to_camera(&f.position);
                camera.project_camera(&pc).map(|px| MaskKeypoint {
                    pixel: px,
                    depth: Some(pc.z),
                })
            })
            .unwrap_or(MaskKeypoint {
                pixel: det,
                depth: None,
            });
    }
    out
}

/// Extension of Eq. 12: as [`mask_keypoints`], but a keypoint that is neither fused nor
/// detected with at least `min_confidence` takes the projection of `prior` (the previous
/// frame's estimate) when it has one in front of the camera.
///
/// Why: a keypoint out of the image or hidden has no 2D estimate worth the name (a network
/// reports *some* pixel, at near-zero confidence), and a trapezoid drawn towards it
/// collects another body part's pixels; the previous estimate is a far better guess at
/// 10 frames/s.
pub fn mask_keypoints_with_prior(
    camera: &Camera,
    detections: &Detections2D,
    fused: &[Option<FusedKeypoint>; Keypoint::COUNT],
    prior: Option<&[Point3<f64>; Keypoint::COUNT]>,
    min_confidence: f64,
) -> [MaskKeypoint; Keypoint::COUNT] {
    let mut out = mask_keypoints(camera, detections, fused);
    let Some(prior) = prior else {
        return out;
    };
    for kp in Keypoint::ALL {
        let i = kp.index();
        if fused[i].is_some() || detections.get(kp).confidence >= min_confidence {
            continue;
        }
        let pc = camera.world_to_camera(&prior[i]);
        if let Some(px) = camera.project_camera(&pc) {
            out[i] = MaskKeypoint {
                pixel: px,
                depth: Some(pc.z),
            };
        }
    }
    out
}

/// An isosceles trapezoid in the image enveloping one keypart's projection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trapezoid {
    /// The keypart.
    pub part: Keypart,
    /// Midpoint of the upper base (the joint end).
    pub upper: Point2<f64>,
    /// Midpoint of the lower base.
    pub lower: Point2<f64>,
    /// Half-width of the upper base, `f R / d_upper`, pixels.
    pub upper_half_width: f64,
    /// Half-width of the lower base, pixels.
    pub lower_half_width: f64,
    /// Depth used for drawing order: the mean of the two bases' depths, metres.
    pub depth: f64,
}

impl Trapezoid {
    /// The four corners, in order around the boundary.
    pub fn corners(&self) -> [Point2<f64>; 4] {
        let axis = self.lower - self.upper;
        let len = axis.norm();
        // A keypart seen end-on has no image axis: use a square (x as the axis).
        let (dir, upper, lower) = if len < 1e-9 {
            let h = self.upper_half_width.max(self.lower_half_width);
            let d = Vector2::x();
            (d, self.upper - d * h, self.lower + d * h)
        } else {
            (axis / len, self.upper, self.lower)
        };
        let n = Vector2::new(-dir.y, dir.x);
        [
            upper - n * self.upper_half_width,
            upper + n * self.upper_half_width,
            lower + n * self.lower_half_width,
            lower - n * self.lower_half_width,
        ]
    }

    /// Whether the pixel centre `p` lies inside (or on) the trapezoid.
    pub fn contains(&self, p: &Point2<f64>) -> bool {
        inside_quad(&self.corners(), p)
    }
}

/// Whether `p` lies inside (or on) the convex quadrilateral `c` (either orientation).
pub(super) fn inside_quad(c: &[Point2<f64>; 4], p: &Point2<f64>) -> bool {
    let mut sign = 0.0;
    for i in 0..4 {
        let (a, b) = (c[i], c[(i + 1) % 4]);
        let cross = (b - a).perp(&(p - a));
        if cross.abs() < 1e-12 {
            continue;
        }
        if sign == 0.0 {
            sign = cross.signum();
        } else if cross.signum() != sign {
            return false;
        }
    }
    sign != 0.0
}

/// A base midpoint in the image and, where known, its depth from fused keypoints.
type BaseMidpoint = (Point2<f64>, Option<f64>);

/// The base midpoints of a keypart in the image, from its mask keypoints: limb segments
/// run from their joint keypoint to their end keypoint; the torso from the shoulders'
/// midpoint to the hips'; the head along the line from the shoulders' midpoint through the
/// ears' midpoint, placed by the body model's neck and head lengths.
fn base_midpoints(
    part: Keypart,
    kps: &[MaskKeypoint; Keypoint::COUNT],
    model: &BodyModel,
) -> (BaseMidpoint, BaseMidpoint) {
    use Keypoint::*;
    let at = |k: Keypoint| (kps[k.index()].pixel, kps[k.index()].depth);
    let mid = |a: Keypoint, b: Keypoint| {
        let (pa, da) = at(a);
        let (pb, db) = at(b);
        let d = match (da, db) {
            (Some(x), Some(y)) => Some(0.5 * (x + y)),
            (x, y) => x.or(y),
        };
        (nalgebra::center(&pa, &pb), d)
    };
    match part {
        Keypart::Torso => (mid(LeftShoulder, RightShoulder), mid(LeftHip, RightHip)),
        Keypart::Head => {
            let (neck, dn) = mid(LeftShoulder, RightShoulder);
            let (ears, de) = mid(LeftEar, RightEar);
            let head = model.part(Keypart::Head);
            let centre = model.neck_length + 0.5 * head.length;
            let along = |s: f64| neck + (ears - neck) * (s / centre);
            let d = de.or(dn);
            (
                (along(model.neck_length + head.length), d),
                (along(model.neck_length), d),
            )
        }
        _ => {
            let joint = part.joint().map_or(Nose, |j| j.keypoints()[0]);
            let end = part.end_keypoint().unwrap_or(joint);
            (at(joint), at(end))
        }
    }
}

/// Eq. 13: the trapezoid of a present keypart in one camera. Each base's depth is the depth
/// slice at its midpoint; where the image has no valid depth there, the fused keypoints'
/// depth stands in. `Ok(None)` when neither gives a depth (the keypart is not drawn in this
/// camera).
pub fn trapezoid<S: DepthSampler>(
    part: Keypart,
    camera: &Camera,
    model: &BodyModel,
    kps: &[MaskKeypoint; Keypoint::COUNT],
    depth: &DepthImage,
    sampler: &S,
) -> Result<Option<Trapezoid>> {
    let ((upper, du), (lower, dl)) = base_midpoints(part, kps, model);
    let f = camera.intrinsics().focal();
    let radius = model.part(part).radius;
    let base_depth = |p: &Point2<f64>, fallback: Option<f64>| -> Result<Option<f64>> {
        Ok(sampler.sample(depth, p)?.or(fallback).filter(|d| *d > 0.0))
    };
    let (Some(d_up), Some(d_lo)) = (base_depth(&upper, du)?, base_depth(&lower, dl)?) else {
        return Ok(None);
    };
    Ok(Some(Trapezoid {
        part,
        upper,
        lower,
        upper_half_width: f * radius / d_up,
        lower_half_width: f * radius / d_lo,
        depth: 0.5 * (d_up + d_lo),
    }))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::keyparts::labels::LabelImage;

    /// A trapezoid for the label-image tests.
    pub(crate) fn trap(part: Keypart, u: f64, depth: f64) -> Trapezoid {
        Trapezoid {
            part,
            upper: Point2::new(u, 10.0),
            lower: Point2::new(u, 40.0),
            upper_half_width: 5.0,
            lower_half_width: 3.0,
            depth,
        }
    }

    /// A camera at `x = 3`, 1 m up, looking along `−x`.
    fn camera_at_x3() -> Camera {
        Camera::look_at(
            hct_geom::camera::Intrinsics::default(),
            Point3::new(3.0, 0.0, 1.0),
            Point3::new(0.0, 0.0, 1.0),
            nalgebra::Vector3::z(),
        )
        .unwrap()
    }

    #[test]
    fn prior_replaces_only_unfused_low_confidence_keypoints() {
        use crate::keypoints::heatmap::Keypoint2D;
        let cam = camera_at_x3();
        let mut pts = [Keypoint2D {
            pixel: Point2::new(5.0, 5.0),
            confidence: 0.02,
        }; Keypoint::COUNT];
        pts[Keypoint::LeftWrist.index()].confidence = 0.6;
        let det = Detections2D::new(pts).unwrap();
        let mut fused = [None; Keypoint::COUNT];
        fused[Keypoint::Nose.index()] = Some(FusedKeypoint {
            position: Point3::new(0.0, 0.1, 1.6),
            confidence: 0.9,
            views: 1,
        });
        let prior = [Point3::new(0.0, 0.0, 1.0); Keypoint::COUNT];
        let centre = cam.project(&prior[0]).unwrap();
        let m = mask_keypoints_with_prior(&cam, &det, &fused, Some(&prior), 0.1);
        // Fused: projected fusion; confident: the detector; the rest: the prior.
        assert!(
            (m[Keypoint::Nose.index()].pixel - cam.project(&Point3::new(0.0, 0.1, 1.6)).unwrap())
                .norm()
                < 1e-9
        );
        assert_eq!(m[Keypoint::LeftWrist.index()].pixel, Point2::new(5.0, 5.0));
        assert!((m[Keypoint::LeftAnkle.index()].pixel - centre).norm() < 1e-9);
        assert!((m[Keypoint::LeftAnkle.index()].depth.unwrap() - 3.0).abs() < 1e-9);
        // Without a prior it is Eq. 12 as written.
        let plain = mask_keypoints_with_prior(&cam, &det, &fused, None, 0.1);
        assert_eq!(plain, mask_keypoints(&cam, &det, &fused));
    }

    /// The two documented deviations from Eq. 13–14 (issue 19): a fused keypoint behind the
    /// camera, or closer than `MIN_PROJECTION_DEPTH` in front of it, keeps the detector's
    /// pixel; a keypart seen end-on is drawn as a square of its wider base.
    #[test]
    fn behind_the_camera_keeps_the_detection_and_end_on_is_a_square() {
        use crate::keypoints::heatmap::Keypoint2D;
        let cam = camera_at_x3();
        let det = Detections2D::new(
            [Keypoint2D {
                pixel: Point2::new(5.0, 7.0),
                confidence: 0.9,
            }; Keypoint::COUNT],
        )
        .unwrap();
        let mut fused = [None; Keypoint::COUNT];
        for (k, x) in [
            (Keypoint::Nose, 4.0),
            (Keypoint::LeftEye, 3.0 - 1e-7),
            (Keypoint::RightEye, 2.0),
        ] {
            fused[k.index()] = Some(FusedKeypoint {
                position: Point3::new(x, 0.0, 1.0),
                confidence: 0.9,
                views: 1,
            });
        }
        let m = mask_keypoints(&cam, &det, &fused);
        for k in [Keypoint::Nose, Keypoint::LeftEye] {
            assert_eq!(m[k.index()].pixel, Point2::new(5.0, 7.0), "{k:?}");
            assert_eq!(m[k.index()].depth, None);
        }
        assert!((m[Keypoint::RightEye.index()].depth.unwrap() - 1.0).abs() < 1e-12);
        let end_on = Trapezoid {
            part: Keypart::LeftLowerArm,
            upper: Point2::new(20.0, 30.0),
            lower: Point2::new(20.0, 30.0),
            upper_half_width: 4.0,
            lower_half_width: 6.0,
            depth: 1.0,
        };
        let c = end_on.corners();
        let (xs, ys): (Vec<f64>, Vec<f64>) = c.iter().map(|p| (p.x, p.y)).unzip();
        let span = |v: &[f64]| {
            v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                - v.iter().copied().fold(f64::INFINITY, f64::min)
        };
        assert!((span(&xs) - 12.0).abs() < 1e-9 && span(&ys) > 0.0, "{c:?}");
        assert!(end_on.contains(&Point2::new(20.0, 30.0)));
    }

    #[test]
    fn trapezoid_contains_its_axis_and_not_beyond_its_width() {
        let t = trap(Keypart::Head, 20.0, 1.0);
        assert!(t.contains(&Point2::new(20.0, 25.0)));
        assert!(t.contains(&Point2::new(24.5, 10.5)));
        assert!(!t.contains(&Point2::new(26.0, 11.0)));
        assert!(!t.contains(&Point2::new(20.0, 41.0)));
        assert!(LabelImage::draw(0, 5, &[t]).is_err());
    }
}
