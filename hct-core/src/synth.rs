//! Seeded synthetic frames for examples, tests, property tests and benches.
//!
//! Not the simulated cell (that is a crate of its own, with a human-shaped person, the arm and
//! the D435 error model): here the person *is* the cylinder model, depth is ray-cast exactly
//! against its capped cylinders, and detections are the projected keypoints with a given
//! confidence and Gaussian pixel noise. One generator serves every consumer so a bench and a
//! test that share a seed see the same frame.

use nalgebra::{Point2, Point3, Vector3};

use crate::body::{BodyModel, BodyPose, BodyState, CylinderPose, Keypart, Keypoint};
use crate::keypoints::depth::{is_valid_depth, DepthImage};
use crate::keypoints::heatmap::{Detections2D, Keypoint2D};
use hct_geom::camera::{Camera, Intrinsics};
use hct_geom::error::Result;
use hct_geom::query::ray_capped_cylinder;
pub use hct_geom::rng::SplitMix64;

/// `n` D435 cameras (640×480) on a circle of radius 2.5 m at 1.8 m height, spread over the
/// half-plane in front of a person at the origin, all looking at `(0, 0, 1.0)`.
pub fn camera_rig(n: usize) -> Result<Vec<Camera>> {
    (0..n)
        .map(|i| {
            let a = if n == 1 {
                0.0
            } else {
                -0.6 + 1.2 * i as f64 / (n - 1) as f64
            };
            Camera::look_at(
                Intrinsics::default(),
                Point3::new(2.5 * a.cos(), 2.5 * a.sin(), 1.8),
                Point3::new(0.0, 0.0, 1.0),
                Vector3::z(),
            )
        })
        .collect()
}

/// A standing person at the origin facing +x, with random arm and head angles (seeded).
pub fn random_person(rng: &mut SplitMix64) -> BodyState {
    let mut s = BodyState {
        torso_position: Vector3::new(rng.range(-0.1, 0.1), rng.range(-0.1, 0.1), 1.15),
        torso_rotation: Vector3::new(0.0, 0.0, rng.range(-0.3, 0.3)),
        ..BodyState::default()
    };
    let mut set = |part: Keypart, ax: (f64, f64), ay: (f64, f64), rng: &mut SplitMix64| {
        let angles = [rng.range(ax.0, ax.1), rng.range(ay.0, ay.1)];
        // In-range finite angles: set_angles cannot fail for a non-root keypart.
        let _ = s.set_angles(part, angles);
    };
    set(Keypart::Head, (-0.2, 0.2), (-0.2, 0.3), rng);
    set(Keypart::LeftUpperArm, (0.0, 0.6), (-1.2, 0.2), rng);
    set(Keypart::RightUpperArm, (-0.6, 0.0), (-1.2, 0.2), rng);
    set(Keypart::LeftLowerArm, (0.0, 0.1), (-1.5, 0.0), rng);
    set(Keypart::RightLowerArm, (-0.1, 0.0), (-1.5, 0.0), rng);
    set(Keypart::LeftUpperLeg, (0.0, 0.1), (-0.3, 0.2), rng);
    set(Keypart::RightUpperLeg, (-0.1, 0.0), (-0.3, 0.2), rng);
    set(Keypart::LeftLowerLeg, (0.0, 0.0), (0.0, 0.4), rng);
    set(Keypart::RightLowerLeg, (0.0, 0.0), (0.0, 0.4), rng);
    s
}

/// Depth (camera-frame z) of the first hit of the camera ray through `pixel` with a capped
/// cylinder given in the camera frame, if any.
pub fn ray_cylinder_depth(
    camera: &Camera,
    pixel: &Point2<f64>,
    cylinder: &CylinderPose,
) -> Option<f64> {
    let k = camera.intrinsics();
    let d = Vector3::new((pixel.x - k.cx) / k.fx, (pixel.y - k.cy) / k.fy, 1.0);
    ray_capped_cylinder(&d, cylinder)
}

/// Renders the depth image of the cylinder body in front of a flat background at
/// `background` metres (0 for "no data"). Each cylinder is only tested inside the pixel box
/// of its bounding sphere.
pub fn render_depth(camera: &Camera, pose: &BodyPose, background: f32) -> Result<DepthImage> {
    let k = *camera.intrinsics();
    let mut img = DepthImage::filled(k.width, k.height, background)?;
    let (w, h) = (k.width as usize, k.height as usize);
    let to_cam = camera.pose().inverse();
    for cyl in &pose.cylinders {
        let c = CylinderPose {
            base: to_cam * cyl.base,
            axis: nalgebra::Unit::new_unchecked(to_cam.rotation * cyl.axis.into_inner()),
            ..*cyl
        };
        let centre = c.center();
        let rho = (0.25 * c.length * c.length + c.radius * c.radius).sqrt();
        let (u0, u1, v0, v1) = if centre.z - rho > 1e-3 {
            let zs = [centre.z - rho, centre.z + rho];
            let ext = |lo: f64, hi: f64, f: f64, c0: f64| {
                let vals = [lo / zs[0], lo / zs[1], hi / zs[0], hi / zs[1]];
                let mn = vals.iter().copied().fold(f64::INFINITY, f64::min);
                let mx = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                (c0 + f * mn, c0 + f * mx)
            };
            let (ua, ub) = ext(centre.x - rho, centre.x + rho, k.fx, k.cx);
            let (va, vb) = ext(centre.y - rho, centre.y + rho, k.fy, k.cy);
            (
                ua.floor().max(0.0) as usize,
                (ub.ceil().max(0.0) as usize).min(w - 1),
                va.floor().max(0.0) as usize,
                (vb.ceil().max(0.0) as usize).min(h - 1),
            )
        } else if centre.z + rho <= 0.0 {
            continue;
        } else {
            (0, w - 1, 0, h - 1)
        };
        if u0 > u1 || v0 > v1 {
            continue;
        }
        let data = img.data_mut();
        for v in v0..=v1 {
            let dy = (v as f64 - k.cy) / k.fy;
            for u in u0..=u1 {
                let d = Vector3::new((u as f64 - k.cx) / k.fx, dy, 1.0);
                if let Some(t) = ray_capped_cylinder(&d, &c) {
                    let cell = &mut data[v * w + u];
                    let t = t as f32;
                    // Keep the nearest surface; a cell without data (0 or NaN) takes any hit.
                    if !is_valid_depth(*cell) || t < *cell {
                        *cell = t;
                    }
                }
            }
        }
    }
    Ok(img)
}

/// Detections of the projected keypoints: `confidence` for keypoints inside the image,
/// 0.02 outside (or behind the camera), Gaussian pixel noise of `pixel_sigma`.
pub fn detections(
    camera: &Camera,
    pose: &BodyPose,
    confidence: f64,
    pixel_sigma: f64,
    rng: &mut SplitMix64,
) -> Result<Detections2D> {
    let k = camera.intrinsics();
    let mut points = [Keypoint2D {
        pixel: Point2::new(k.cx, k.cy),
        confidence: 0.0,
    }; Keypoint::COUNT];
    for (out, p) in points.iter_mut().zip(&pose.keypoints) {
        let noise = Point2::new(pixel_sigma * rng.normal(), pixel_sigma * rng.normal());
        *out = match camera.project(p) {
            Some(px) if k.contains(&px) => Keypoint2D {
                pixel: px + noise.coords,
                confidence,
            },
            Some(px) if px.x.is_finite() && px.y.is_finite() => Keypoint2D {
                pixel: px,
                confidence: 0.02,
            },
            _ => Keypoint2D {
                pixel: Point2::new(k.cx, k.cy),
                confidence: 0.0,
            },
        };
    }
    Detections2D::new(points)
}

/// A seeded synthetic frame: `n` cameras of [`camera_rig`], a [`random_person`] (default
/// model), exact depth, and the keypoint estimator run for `frames` frames with detections
/// (confidence 0.9, 1 px noise) drawn anew each frame. Tests, benches and examples that need
/// "a person seen by two cameras" share this one.
#[derive(Debug, Clone)]
pub struct SyntheticFrame {
    /// The cameras.
    pub cameras: Vec<Camera>,
    /// The true 24-DOF state.
    pub truth: BodyState,
    /// Its forward kinematics.
    pub pose: BodyPose,
    /// Rendered depth per camera (0 where nothing is hit).
    pub depth: Vec<DepthImage>,
    /// The last frame's detections per camera.
    pub detections: Vec<Detections2D>,
    /// The estimator's output for the last frame (keypoints lifted past the surface by the
    /// default model's radii: `KeypointEstimator::with_surface_depths`).
    pub keypoints: crate::keypoints::estimator::KeypointFrame,
}

impl SyntheticFrame {
    /// Builds the frame from `seed` (`frames` ≥ 1: presence needs a few to fill its window).
    pub fn new(seed: u64, cameras: usize, frames: usize) -> Result<Self> {
        let mut rng = SplitMix64::new(seed);
        let cams = camera_rig(cameras)?;
        let truth = random_person(&mut rng);
        let pose = default_pose(&truth)?;
        let depth = cams
            .iter()
            .map(|c| render_depth(c, &pose, 0.0))
            .collect::<Result<Vec<_>>>()?;
        // Keypoints lifted to the joints, as the simulated cell's experiment lifts them.
        let mut est = crate::keypoints::estimator::KeypointEstimator::paper(cameras)?
            .with_surface_depths(BodyModel::default().keypoint_surface_depths())?;
        let mut detections = Vec::new();
        let mut keypoints = None;
        for _ in 0..frames.max(1) {
            detections = cams
                .iter()
                .map(|c| self::detections(c, &pose, 0.9, 1.0, &mut rng))
                .collect::<Result<Vec<_>>>()?;
            let views: Vec<_> = (0..cameras)
                .map(|i| crate::keypoints::estimator::CameraView {
                    camera: &cams[i],
                    depth: &depth[i],
                    detections: &detections[i],
                })
                .collect();
            keypoints = Some(est.estimate(&views)?);
        }
        let keypoints = keypoints.ok_or(crate::HctError::Empty { what: "frames" })?;
        Ok(SyntheticFrame {
            cameras: cams,
            truth,
            pose,
            depth,
            detections,
            keypoints,
        })
    }

    /// The last frame's camera views.
    pub fn views(&self) -> Vec<crate::keypoints::estimator::CameraView<'_>> {
        (0..self.cameras.len())
            .map(|i| crate::keypoints::estimator::CameraView {
                camera: &self.cameras[i],
                depth: &self.depth[i],
                detections: &self.detections[i],
            })
            .collect()
    }
}

/// Forward kinematics of `state` with the default adult model.
pub fn default_pose(state: &BodyState) -> Result<BodyPose> {
    BodyModel::default().forward_kinematics(state)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_sequence() {
        let mut a = SplitMix64::new(7);
        let mut b = SplitMix64::new(7);
        for _ in 0..100 {
            assert_eq!(a.next_u64(), b.next_u64());
        }
        let u = SplitMix64::new(1).uniform();
        assert!((0.0..1.0).contains(&u));
    }

    #[test]
    fn rendered_torso_is_in_front_of_background() {
        let cams = camera_rig(2).unwrap();
        let pose = default_pose(&BodyState {
            torso_position: Vector3::new(0.0, 0.0, 1.1),
            ..BodyState::default()
        })
        .unwrap();
        let img = render_depth(&cams[0], &pose, 6.0).unwrap();
        let px = cams[0]
            .project(&pose.cylinder(Keypart::Torso).center())
            .unwrap();
        let d = img.depth(px.x.round() as u32, px.y.round() as u32).unwrap();
        let true_centre = cams[0]
            .world_to_camera(&pose.cylinder(Keypart::Torso).center())
            .z;
        assert!(
            d < true_centre as f32 && d > (true_centre - 0.2) as f32,
            "{d}"
        );
        let bg = img.depth(2, 2).unwrap();
        assert_eq!(bg, 6.0);
    }
}
