//! Extension (issue 14): a joint refinement of all 24 DOF after the hierarchical pass.
//!
//! The hierarchical pass fixes each keypart in turn with its parent held, so an error high in
//! the tree (the torso, a thigh) is carried to everything below it, and a keypart whose cloud
//! has little leverage (a shank seen only near the knee) can turn freely about its joint.
//! This refinement moves every DOF at once to minimise, by Levenberg–Marquardt with the joint
//! limits as bounds (an active set: a variable at a bound whose step points out of the box is
//! held there),
//!
//! ```text
//! E(x) = Σ_j (n_eff / N_j) Σ_{y ∈ C_j} ρ(r(y, cyl_j(x)) / σ_c)        clouds
//!      + Σ_k c*_k ρ(‖FK_k(x) − p̄*_k‖ / σ_k)                         fused keypoints
//!      + Σ_i ((x_i − x̂_i) / σ_a)²                                        prior on the angles
//!      + (θx_torso / σ_r)² + (θx_head / σ_t)²                            upright sideways
//! ```
//!
//! with `ρ(s) = log(1 + s²)` (Cauchy), `r` the signed point-to-surface distance of a keypart
//! cloud point to its cylinder, `p̄*_k` and `c*_k` the fused keypoints and confidences
//! (Eq. 9–10), and `x̂` the predicted state ([`predict_state`](super::predict_state)): the
//! angles this frame's keypoints imply, the previous frame's for the head and upper limbs,
//! a straight joint for a lower limb whose end keypoint is not fused. Each cloud is counted as
//! `n_eff` points whatever its size, because its points are not independent evidence (the
//! person is not a cylinder, and every point of a limb shares its modelling error).
//!
//! Derivatives are analytic: a DOF that turns the chain about the world axis `ω` through `o`
//! moves a point `p` of every keypart below it by `ω × (p − o)` per radian; the torso's
//! translation moves everything by the identity. The normal equations are 24 × 24 and dense,
//! solved by Cholesky (nalgebra's fixed-size matrices: no allocation, and at this size a
//! general dense library brings nothing but build time).

use nalgebra::{Point3, SMatrix, SVector, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::hierarchy::{BodyJointLimits, NodeStatus};
use crate::body::{BodyModel, BodyState, Keypart, Keypoint, BODY_DOF};
use crate::keyparts::icp::closest_with_normal;
use crate::keyparts::labels::KeypartClouds;
use hct_geom::error::{HctError, Result};

type Mat = SMatrix<f64, BODY_DOF, BODY_DOF>;
type Vect = SVector<f64, BODY_DOF>;

/// Settings of the joint refinement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RefineSettings {
    /// Levenberg–Marquardt iterations at most (0 turns the refinement off).
    pub iterations: usize,
    /// Points per keypart cloud used (an even stride through it).
    pub points_per_part: usize,
    /// Each cloud counts as this many independent points, `n_eff`.
    pub effective_points: f64,
    /// Cloud residual scale `σ_c`, metres.
    pub cloud_sigma: f64,
    /// Fused keypoint scale `σ_k`, metres (their error: lifting at the surface, not the joint).
    pub keypoint_sigma: f64,
    /// Prior scale of the joint angles about the predicted state, `σ_a`, radians.
    pub angle_sigma: f64,
    /// With [`RefineInput::rays`], a keypoint's scale across its viewing ray, metres (the
    /// pixel is well known).
    pub ray_sigma: f64,
    /// With rays, its scale along the ray, metres (the depth is the least known: a surface,
    /// and for a hidden keypoint the occluder's).
    pub depth_sigma: f64,
    /// Extension (issue 14): the scale of a prior holding the head upright sideways
    /// (its `θx` about 0), radians; infinite: none. A head is short and nearly as wide as it
    /// is long, so a cloud seen from one side hardly fixes its axis, and the face keypoints
    /// one camera lifts (an ear or an eye onto the shoulder or the wall) tilted it sideways
    /// to its limit; the angle prior about the previous frame then held it there (single
    /// camera, scene 2: head axis p95 35–41°, θx at −0.57..−0.70 against a true ±0.1–0.3).
    /// A nod (`θy`) has no such prior: people look down at their work.
    #[serde(default = "default_head_tilt_sigma")]
    pub head_tilt_sigma: f64,
    /// Extension (issue 14): the scale of a prior holding the torso upright sideways (its
    /// roll `θx` about 0), radians; infinite: none. A torso is a cylinder: its cloud fixes
    /// its axis, not its turn about it, and a torso leaning forward turned about its own
    /// axis is the same axis reached by a roll, a smaller lean and another heading (single
    /// camera, scene 2: heading 1 rad off with roll −0.4, the axis within 2°; the head
    /// nodding sideways in the world as a result). People lean forward over their work and
    /// seldom sideways: the prior picks the heading the lean implies.
    #[serde(default = "default_torso_roll_sigma")]
    pub torso_roll_sigma: f64,
}

fn default_head_tilt_sigma() -> f64 {
    0.3
}

fn default_torso_roll_sigma() -> f64 {
    0.2
}

impl Default for RefineSettings {
    fn default() -> Self {
        RefineSettings {
            iterations: 50,
            points_per_part: 60,
            effective_points: 2.0,
            cloud_sigma: 0.01,
            keypoint_sigma: 0.02,
            angle_sigma: 0.6,
            ray_sigma: 0.02,
            depth_sigma: 0.06,
            head_tilt_sigma: default_head_tilt_sigma(),
            torso_roll_sigma: default_torso_roll_sigma(),
        }
    }
}

impl RefineSettings {
    /// Errors unless the scales are finite and positive.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("refine.effective_points", self.effective_points),
            ("refine.cloud_sigma", self.cloud_sigma),
            ("refine.keypoint_sigma", self.keypoint_sigma),
            ("refine.angle_sigma", self.angle_sigma),
            ("refine.ray_sigma", self.ray_sigma),
            ("refine.depth_sigma", self.depth_sigma),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(HctError::InvalidSetting {
                    name,
                    reason: format!("must be finite and > 0, got {v}"),
                });
            }
        }
        for (name, v) in [
            ("refine.head_tilt_sigma", self.head_tilt_sigma),
            ("refine.torso_roll_sigma", self.torso_roll_sigma),
        ] {
            if v.is_nan() || v <= 0.0 {
                return Err(HctError::InvalidSetting {
                    name,
                    reason: format!("must be > 0 (infinite: no prior), got {v}"),
                });
            }
        }
        Ok(())
    }
}

/// The keypart whose frame carries keypoint `k` in forward kinematics.
pub fn keypoint_part(k: Keypoint) -> Keypart {
    use Keypoint::*;
    match k {
        Nose | LeftEye | RightEye | LeftEar | RightEar => Keypart::Head,
        LeftShoulder | RightShoulder | LeftHip | RightHip => Keypart::Torso,
        LeftElbow => Keypart::LeftUpperArm,
        RightElbow => Keypart::RightUpperArm,
        LeftWrist => Keypart::LeftLowerArm,
        RightWrist => Keypart::RightLowerArm,
        LeftKnee => Keypart::LeftUpperLeg,
        RightKnee => Keypart::RightUpperLeg,
        LeftAnkle => Keypart::LeftLowerLeg,
        RightAnkle => Keypart::RightLowerLeg,
    }
}

/// One rotational DOF: its index in the state vector, its world axis, a point on the axis.
#[derive(Debug, Clone, Copy)]
struct Dof {
    index: usize,
    axis: Vector3<f64>,
    origin: Point3<f64>,
}

/// Per keypart, its own two rotational DOFs (the torso's entry unused).
type ChainDofs = [[Dof; 2]; Keypart::COUNT];

/// The rotational DOFs above and of a keypart: per DOF its index in the state vector, its
/// world axis and the point the axis passes through, for the state whose frames are given.
fn rotational_dofs(
    model: &BodyModel,
    state: &BodyState,
    frames: &[nalgebra::Isometry3<f64>; Keypart::COUNT],
) -> ChainDofs {
    let none = Dof {
        index: 0,
        axis: Vector3::zeros(),
        origin: Point3::origin(),
    };
    let mut out = [[none; 2]; Keypart::COUNT];
    for part in Keypart::ALL.into_iter().skip(1) {
        let parent = frames[part.parent().map_or(0, Keypart::index)];
        let offset = model.joint_offset(part).unwrap_or_else(Vector3::zeros);
        let joint = parent * Point3::from(offset);
        let [ax, _] = state.joint_angles[part.index() - 1];
        let wx = parent.rotation * Vector3::x();
        let wy = parent.rotation
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), ax)
            * Vector3::y();
        let i = 6 + 2 * (part.index() - 1);
        out[part.index()] = [
            Dof {
                index: i,
                axis: wx,
                origin: joint,
            },
            Dof {
                index: i + 1,
                axis: wy,
                origin: joint,
            },
        ];
    }
    out
}

/// The most DOFs that move one keypart: the torso's 6 and two per keypart on its chain.
const CHAIN: usize = 10;

/// The DOFs that move a point of `part` (state-vector indices) and, for a point `p`, its
/// velocity per unit of each: translation the identity, a rotation `ω × (p − o)`. Returns
/// how many of the `CHAIN` entries are used.
fn point_jacobian(
    p: &Point3<f64>,
    part: Keypart,
    torso_axes: &[Vector3<f64>; 3],
    centre: &Point3<f64>,
    dofs: &ChainDofs,
    index: &mut [usize; CHAIN],
    out: &mut [Vector3<f64>; CHAIN],
) -> usize {
    out[0] = Vector3::x();
    out[1] = Vector3::y();
    out[2] = Vector3::z();
    for (a, w) in torso_axes.iter().enumerate() {
        out[3 + a] = w.cross(&(p - centre));
    }
    for (i, slot) in index.iter_mut().take(6).enumerate() {
        *slot = i;
    }
    let mut n = 6;
    let mut q = Some(part);
    while let Some(k) = q {
        if k == Keypart::Torso {
            break;
        }
        for d in &dofs[k.index()] {
            index[n] = d.index;
            out[n] = d.axis.cross(&(p - d.origin));
            n += 1;
        }
        q = k.parent();
    }
    n
}

/// The torso rotation's world axes for `(θx, θy, θz)`, `R = Rz·Ry·Rx`: `∂R/∂θz` turns
/// about `z`, `∂R/∂θy` about `Rz·y`, `∂R/∂θx` about `Rz·Ry·x`.
fn torso_axes(theta: &Vector3<f64>) -> [Vector3<f64>; 3] {
    let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta.z);
    let ry = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), theta.y);
    [rz * ry * Vector3::x(), rz * Vector3::y(), Vector3::z()]
}

/// One camera's lift of one keypoint: the ray from the camera centre through its pixel and
/// the point Eq. 7 (with the surface lift) put on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayObservation {
    /// Which keypoint.
    pub keypoint: Keypoint,
    /// The camera centre, world.
    pub origin: Point3<f64>,
    /// The unit ray direction, world.
    pub direction: nalgebra::UnitVector3<f64>,
    /// Distance along the ray of the lifted point, metres.
    pub range: f64,
    /// The detection's confidence `c_{k,i}`.
    pub confidence: f64,
}

/// Every lifted keypoint of `keypoints` as a ray of the camera that lifted it (the views
/// are the same frame's, in the same order).
pub fn keypoint_rays(
    views: &[crate::keypoints::estimator::CameraView<'_>],
    keypoints: &crate::keypoints::estimator::KeypointFrame,
) -> Vec<RayObservation> {
    views
        .iter()
        .zip(&keypoints.cameras)
        .flat_map(|(view, ck)| {
            Keypoint::ALL.into_iter().filter_map(move |k| {
                let p = ck.lifted[k.index()]?;
                let origin = view.camera.center();
                let w = view.camera.camera_to_world(&p);
                let range = (w - origin).norm();
                (range > 0.0).then(|| RayObservation {
                    keypoint: k,
                    origin,
                    direction: nalgebra::Unit::new_normalize(w - origin),
                    range,
                    confidence: view.detections.get(k).confidence,
                })
            })
        })
        .collect()
}

/// Extension (issue 14): every keypoint of `keypoints` a camera detected inside its image
/// with at least `min_confidence` but did not lift (not present by the sliding window, or
/// no valid depth under it) as that camera's ray through the detected pixel, `range` the
/// distance to the surface the camera saw at that pixel (0 without a valid depth): the
/// refinement pulls the keypoint onto the ray and keeps it from lying in front of that
/// surface, where the camera would have seen it ([`RefineInput::pixel_rays`]). A hidden
/// shoulder is detected where it projects though its depth is its occluder's: the pixel is
/// evidence of the torso's turn that a single camera otherwise lacks.
pub fn pixel_rays(
    views: &[crate::keypoints::estimator::CameraView<'_>],
    keypoints: &crate::keypoints::estimator::KeypointFrame,
    min_confidence: f64,
) -> Vec<RayObservation> {
    pixel_rays_open(views, keypoints, min_confidence, &[])
}

/// [`pixel_rays`], with the rays of the `(camera, keypoint)` pairs in `open` at `range` 0
/// (across the ray only): their camera saw a surface behind the keypoint at the pixel (a
/// lift dropped for lying beyond where the keypoint can be,
/// [`without_implausible_lifts`](crate::tree::sense::without_implausible_lifts)).
pub fn pixel_rays_open(
    views: &[crate::keypoints::estimator::CameraView<'_>],
    keypoints: &crate::keypoints::estimator::KeypointFrame,
    min_confidence: f64,
    open: &[(usize, Keypoint)],
) -> Vec<RayObservation> {
    views
        .iter()
        .zip(&keypoints.cameras)
        .enumerate()
        .flat_map(|(i, (view, ck))| {
            Keypoint::ALL.into_iter().filter_map(move |k| {
                if ck.lifted[k.index()].is_some() {
                    return None;
                }
                let det = view.detections.get(k);
                if !(det.confidence >= min_confidence
                    && view.camera.intrinsics().contains(&det.pixel))
                {
                    return None;
                }
                let origin = view.camera.center();
                let far = view.camera.back_project_world(&det.pixel, 1.0).ok()?;
                let d = far - origin;
                // The surface the camera saw at the pixel (nearest pixel; 0 without one).
                let (u, v) = (det.pixel.x.round(), det.pixel.y.round());
                let range = view
                    .depth
                    .depth(u as u32, v as u32)
                    .and_then(|z| {
                        view.camera
                            .back_project_world(&det.pixel, f64::from(z))
                            .ok()
                    })
                    .map_or(0.0, |p| (p - origin).norm());
                let range = if open.contains(&(i, k)) { 0.0 } else { range };
                (d.norm() > 0.0).then(|| RayObservation {
                    keypoint: k,
                    origin,
                    direction: nalgebra::Unit::new_normalize(d),
                    range,
                    confidence: det.confidence,
                })
            })
        })
        .collect()
}

impl RayObservation {
    /// The lifted point, `origin + range · direction`.
    pub fn point(&self) -> Point3<f64> {
        self.origin + self.direction.into_inner() * self.range
    }

    /// How far `p` is from what this ray saw, metres: its distance across the ray, and
    /// along it only as far as `p` lies *in front of* the lifted point (the camera saw
    /// farther than `p`: free space where `p` is claimed). A point behind the lifted one is
    /// consistent with it: the depth under a pixel may be an occluder's (a hand in front
    /// of a hip; a hidden keypoint's informed guess reads the part that hides it), and
    /// whatever the camera saw in front of `p` does not say `p` is elsewhere.
    pub fn disagreement(&self, p: &Point3<f64>) -> f64 {
        let v = p - self.origin;
        let t = v.dot(&self.direction);
        let across = (v - self.direction.into_inner() * t).norm();
        let in_front = (self.range - t).max(0.0);
        across.hypot(in_front)
    }
}

/// What the refinement uses of a frame.
pub struct RefineInput<'a> {
    /// Fused keypoints and their confidences (`None`: not in `K_E`). Used when `rays` is
    /// empty.
    pub keypoints: &'a [Option<(Point3<f64>, f64)>; Keypoint::COUNT],
    /// Per camera and keypoint, its ray: when given, the keypoint term is each ray's, with
    /// `σ` across the ray and along it apart (`ray_sigma`, `depth_sigma`), instead of the
    /// fused point's.
    pub rays: &'a [RayObservation],
    /// Extension (issue 14): detected pixels without a lifted depth ([`pixel_rays`]): the
    /// across-ray term (`σ = ray_sigma`), and free space: a keypoint in front of the surface
    /// seen at its pixel by `e = range − t > 0` costs `ln(1 + (e/depth_sigma)²)` (behind it,
    /// hidden, nothing); weighted by the confidence.
    pub pixel_rays: &'a [RayObservation],
    /// Preprocessed keypart clouds.
    pub clouds: &'a KeypartClouds,
    /// Each node's role: only observed keyparts' clouds are used.
    pub nodes: &'a [NodeStatus; Keypart::COUNT],
    /// The predicted state `x̂` (the angles' prior).
    pub prior: &'a BodyState,
}

/// Robust cost and, with `grad`, the Gauss–Newton normal equations of `E` at `state`.
fn evaluate(
    model: &BodyModel,
    input: &RefineInput<'_>,
    state: &BodyState,
    settings: &RefineSettings,
    mut grad: Option<(&mut Mat, &mut Vect)>,
) -> Result<f64> {
    let pose = model.forward_kinematics(state)?;
    let dofs = rotational_dofs(model, state, &pose.frames);
    let axes = torso_axes(&state.torso_rotation);
    let centre = Point3::from(state.torso_position);
    let mut jac = [Vector3::zeros(); CHAIN];
    let mut index = [0usize; CHAIN];
    let mut cost = 0.0;
    // Adds `w·jᵀj` to the upper triangle and `w·jᵀr` to the gradient for one residual `r`
    // whose row `j` is non-zero only at the distinct indices `index[..n]` (each unordered
    // pair once: where the second index is not below the first).
    let accumulate = |jrow: &[f64; CHAIN],
                      index: &[usize; CHAIN],
                      n: usize,
                      r: f64,
                      w: f64,
                      grad: &mut Option<(&mut Mat, &mut Vect)>| {
        if let Some((h, g)) = grad.as_mut() {
            for a in 0..n {
                let ia = index[a];
                g[ia] += w * jrow[a] * r;
                let wa = w * jrow[a];
                for b in 0..n {
                    let ib = index[b];
                    if ib >= ia {
                        h[(ia, ib)] += wa * jrow[b];
                    }
                }
            }
        }
    };
    // Clouds.
    let sc = settings.cloud_sigma;
    for part in Keypart::ALL {
        let cloud = input.clouds.get(part);
        if input.nodes[part.index()] != NodeStatus::Observed || cloud.is_empty() {
            continue;
        }
        let step = cloud.len().div_ceil(settings.points_per_part.max(1)).max(1);
        let n = cloud.len().div_ceil(step) as f64;
        let scale = settings.effective_points / n;
        let cyl = &pose.cylinders[part.index()];
        let rot = cyl.axis_rotation();
        let dims = model.part(part);
        for y in cloud.iter().step_by(step) {
            let q = Point3::from(rot.transpose() * (y - cyl.base));
            let (m, nrm) = closest_with_normal(&q, &dims);
            let r = nrm.dot(&(q - m));
            let s = r / sc;
            cost += scale * (1.0 + s * s).ln();
            if grad.is_some() {
                let mw = cyl.base + rot * m.coords;
                let nw = rot * nrm;
                let n = point_jacobian(&mw, part, &axes, &centre, &dofs, &mut index, &mut jac);
                let mut row = [0.0; CHAIN];
                for (r, j) in row.iter_mut().zip(&jac).take(n) {
                    *r = -nw.dot(j) / sc;
                }
                // IRLS weight of the Cauchy loss.
                let w = scale / (1.0 + s * s);
                accumulate(&row, &index, n, s, w, &mut grad);
            }
        }
    }
    // Keypoints: per camera ray, or the fused points.
    if input.rays.is_empty() {
        let sk = settings.keypoint_sigma;
        for k in Keypoint::ALL {
            let Some((p, c)) = input.keypoints[k.index()] else {
                continue;
            };
            let part = keypoint_part(k);
            let fk = pose.keypoints[k.index()];
            let e = fk - p;
            let s2 = e.norm_squared() / (sk * sk);
            cost += c * (1.0 + s2).ln();
            if grad.is_some() {
                let n = point_jacobian(&fk, part, &axes, &centre, &dofs, &mut index, &mut jac);
                let w = c / (1.0 + s2);
                for d in 0..3 {
                    let mut row = [0.0; CHAIN];
                    for (r, j) in row.iter_mut().zip(&jac).take(n) {
                        *r = j[d] / sk;
                    }
                    accumulate(&row, &index, n, e[d] / sk, w, &mut grad);
                }
            }
        }
    }
    let (sr, sd) = (settings.ray_sigma, settings.depth_sigma);
    // The lifted rays' along term is two-sided (the lift's depth); a pixel ray's is
    // one-sided (free space in front of the surface seen at the pixel), absent without a
    // depth there.
    let lifted = input.rays.iter().map(|r| (r, false));
    for (ray, pixel) in lifted.chain(input.pixel_rays.iter().map(|r| (r, true))) {
        let k = ray.keypoint;
        let fk = pose.keypoints[k.index()];
        let u = ray.direction.into_inner();
        let v = fk - ray.origin;
        let along = v.dot(&u);
        let across = v - u * along;
        let sa = across.norm_squared() / (sr * sr);
        // (residual, its sign along u·v): lifted (t − range)/σ_d; pixel (range − t)/σ_d
        // where positive.
        let depth = if !pixel {
            Some(((along - ray.range) / sd, 1.0))
        } else if ray.range > 0.0 && ray.range > along {
            Some(((ray.range - along) / sd, -1.0))
        } else {
            None
        };
        let c = ray.confidence;
        cost += c * ((1.0 + sa).ln() + depth.map_or(0.0, |(r, _)| (1.0 + r * r).ln()));
        if grad.is_some() {
            let n = point_jacobian(
                &fk,
                keypoint_part(k),
                &axes,
                &centre,
                &dofs,
                &mut index,
                &mut jac,
            );
            // Across: the three components of (I − uuᵀ)·v; along: ±u·v.
            let wa = c / (1.0 + sa);
            for d in 0..3 {
                let mut row = [0.0; CHAIN];
                for (r, j) in row.iter_mut().zip(&jac).take(n) {
                    *r = (j[d] - u[d] * u.dot(j)) / sr;
                }
                accumulate(&row, &index, n, across[d] / sr, wa, &mut grad);
            }
            if let Some((r, sign)) = depth {
                let wl = c / (1.0 + r * r);
                let mut row = [0.0; CHAIN];
                for (x, j) in row.iter_mut().zip(&jac).take(n) {
                    *x = sign * u.dot(j) / sd;
                }
                accumulate(&row, &index, n, r, wl, &mut grad);
            }
        }
    }
    // Prior on the angles.
    let wa = 1.0 / (settings.angle_sigma * settings.angle_sigma);
    let (x, xp) = (state.to_vector(), input.prior.to_vector());
    for i in 6..BODY_DOF {
        let d = x[i] - xp[i];
        cost += wa * d * d;
        if let Some((h, g)) = grad.as_mut() {
            h[(i, i)] += wa;
            g[i] += wa * d;
        }
    }
    // Upright sideways: the torso's roll (its θx, after the position) and the head's θx
    // (the first angle after the torso's six DOF), about 0.
    for (i, sigma) in [
        (3, settings.torso_roll_sigma),
        (6, settings.head_tilt_sigma),
    ] {
        if sigma.is_finite() {
            let wt = 1.0 / (sigma * sigma);
            let d = x[i];
            cost += wt * d * d;
            if let Some((h, g)) = grad.as_mut() {
                h[(i, i)] += wt;
                g[i] += wt * d;
            }
        }
    }
    if let Some((h, _)) = grad.as_mut() {
        for a in 0..BODY_DOF {
            for b in 0..a {
                h[(a, b)] = h[(b, a)];
            }
        }
    }
    Ok(cost)
}

/// Lower and upper bounds of every DOF (the torso's unbounded).
fn bounds(limits: &BodyJointLimits) -> ([f64; BODY_DOF], [f64; BODY_DOF]) {
    let mut lo = [f64::NEG_INFINITY; BODY_DOF];
    let mut hi = [f64::INFINITY; BODY_DOF];
    for part in Keypart::ALL.into_iter().skip(1) {
        if let Some(l) = limits.of(part) {
            let i = 6 + 2 * (part.index() - 1);
            (lo[i], hi[i]) = l[0];
            (lo[i + 1], hi[i + 1]) = l[1];
        }
    }
    (lo, hi)
}

/// The outcome of [`refine_state`].
#[derive(Debug, Clone, PartialEq)]
pub struct Refined {
    /// The refined state.
    pub state: BodyState,
    /// `E` at the start and at the end.
    pub cost: (f64, f64),
    /// Iterations run.
    pub iterations: usize,
}

/// `E` at `state` clamped into `limits` (the refinement's robust cost where
/// [`refine_state`] would start from `state`). Errors on invalid settings or a non-finite
/// state.
pub fn refine_cost(
    model: &BodyModel,
    input: &RefineInput<'_>,
    state: &BodyState,
    limits: &BodyJointLimits,
    settings: &RefineSettings,
) -> Result<f64> {
    settings.validate()?;
    evaluate(model, input, &clamped(state, limits)?, settings, None)
}

/// `state` with its angles clamped into `limits` (where [`refine_state`] starts from it).
fn clamped(state: &BodyState, limits: &BodyJointLimits) -> Result<BodyState> {
    let (lo, hi) = bounds(limits);
    let mut x = state.to_vector();
    for i in 0..BODY_DOF {
        x[i] = x[i].clamp(lo[i], hi[i]);
    }
    BodyState::from_vector(&x)
}

/// Extension (issue 14): `state` with the torso turned by `angle` about the world's vertical
/// through its centre and every limb and the head re-aimed along its world direction before
/// the turn (within `limits`: the head and the upper limbs exactly; a forearm or shank,
/// whose hinge turned with its parent's twist, as near as its limits allow): the body turned as a whole would show the camera its
/// limbs elsewhere, while a torso seen from one side is what is in doubt. Errors as
/// [`BodyJointLimits::fit_direction`] does.
pub fn turned_torso(
    model: &BodyModel,
    state: &BodyState,
    limits: &BodyJointLimits,
    angle: f64,
) -> Result<BodyState> {
    let before = model.forward_kinematics(state)?;
    let mut out = state.clone();
    let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle)
        * crate::body::torso_rotation(state.torso_rotation);
    let (rx, ry, rz) = rot.euler_angles();
    out.torso_rotation = Vector3::new(rx, ry, rz);
    for part in Keypart::ALL.into_iter().skip(1) {
        let Some(parent) = part.parent() else {
            continue;
        };
        let frames = model.forward_kinematics(&out)?.frames;
        let hint = out.angles(part).unwrap_or([0.0; 2]);
        let axis = before.cylinders[part.index()].axis;
        let (a, _) = limits.fit_direction(part, &frames[parent.index()].rotation, &axis, hint)?;
        out.set_angles(part, a)?;
    }
    Ok(out)
}

/// Levenberg–Marquardt on `E` from `start`, angles within `limits`. The result never costs
/// more than the start. Errors on invalid settings or a non-finite state.
pub fn refine_state(
    model: &BodyModel,
    input: &RefineInput<'_>,
    start: &BodyState,
    limits: &BodyJointLimits,
    settings: &RefineSettings,
) -> Result<Refined> {
    settings.validate()?;
    let (lo, hi) = bounds(limits);
    let mut x = start.to_vector();
    for i in 0..BODY_DOF {
        x[i] = x[i].clamp(lo[i], hi[i]);
    }
    let mut state = BodyState::from_vector(&x)?;
    let mut h = Mat::zeros();
    let mut g = Vect::zeros();
    let mut cost = evaluate(model, input, &state, settings, Some((&mut h, &mut g)))?;
    let (mut hn, mut gn) = (Mat::zeros(), Vect::zeros());
    let start_cost = cost;
    let mut lambda = 1e-3;
    let mut iterations = 0;
    for _ in 0..settings.iterations {
        iterations += 1;
        // Active set: a variable at a bound whose descent direction leaves the box is held.
        let held: [bool; BODY_DOF] = std::array::from_fn(|i| {
            (x[i] <= lo[i] + 1e-12 && g[i] > 0.0) || (x[i] >= hi[i] - 1e-12 && g[i] < 0.0)
        });
        let mut accepted = false;
        for _ in 0..6 {
            let mut a = h;
            let mut b = -g;
            for i in 0..BODY_DOF {
                a[(i, i)] += lambda * (h[(i, i)] + 1e-9);
                if held[i] {
                    for j in 0..BODY_DOF {
                        a[(i, j)] = 0.0;
                        a[(j, i)] = 0.0;
                    }
                    a[(i, i)] = 1.0;
                    b[i] = 0.0;
                }
            }
            let Some(chol) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let step = chol.solve(&b);
            let mut xn = x;
            for i in 0..BODY_DOF {
                xn[i] = (x[i] + step[i]).clamp(lo[i], hi[i]);
            }
            let Ok(sn) = BodyState::from_vector(&xn) else {
                lambda *= 10.0;
                continue;
            };
            // The trial's normal equations come with its cost (most trials are accepted,
            // and the cost does not depend on them): an accepted step is not evaluated
            // twice.
            hn.fill(0.0);
            gn.fill(0.0);
            let cn = evaluate(model, input, &sn, settings, Some((&mut hn, &mut gn)))?;
            if cn < cost {
                x = xn;
                state = sn;
                lambda = (lambda * 0.3).max(1e-7);
                accepted = true;
                let improvement = cost - cn;
                std::mem::swap(&mut h, &mut hn);
                std::mem::swap(&mut g, &mut gn);
                cost = cn;
                if improvement < 1e-4 * cost.max(1e-12) {
                    return Ok(Refined {
                        state,
                        cost: (start_cost, cost),
                        iterations,
                    });
                }
                break;
            }
            lambda *= 10.0;
        }
        if !accepted {
            break;
        }
    }
    Ok(Refined {
        state,
        cost: (start_cost, cost),
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What a ray saw against a point: 0 on the ray at or behind the lifted point, the
    /// distance in front of it, the distance across it, and never more than the distance
    /// to the lifted point.
    #[test]
    fn a_rays_disagreement_counts_across_and_in_front_only() {
        let r = RayObservation {
            keypoint: Keypoint::Nose,
            origin: Point3::new(1.0, -2.0, 0.5),
            direction: nalgebra::Unit::new_normalize(Vector3::new(0.3, 1.0, -0.2)),
            range: 2.0,
            confidence: 0.9,
        };
        let u = r.direction.into_inner();
        let side = u.cross(&Vector3::z()).normalize();
        let at = |t: f64, s: f64| r.origin + u * t + side * s;
        assert!(r.disagreement(&at(2.0, 0.0)).abs() < 1e-12);
        assert!(
            r.disagreement(&at(2.4, 0.0)).abs() < 1e-12,
            "behind: consistent"
        );
        assert!((r.disagreement(&at(1.7, 0.0)) - 0.3).abs() < 1e-12);
        assert!((r.disagreement(&at(2.5, 0.04)) - 0.04).abs() < 1e-12);
        assert!((r.disagreement(&at(1.9, 0.1)) - 0.1f64.hypot(0.1)).abs() < 1e-12);
        for (t, s) in [(0.3, 0.2), (1.0, -0.5), (3.0, 0.1), (2.0, 2.0)] {
            let p = at(t, s);
            assert!(r.disagreement(&p) <= (p - r.point()).norm() + 1e-12);
        }
    }
    use crate::body::CylinderDims;

    /// A person in a bent pose, its exact keypoints and clouds on its cylinders' surfaces.
    type Scene = (
        BodyModel,
        BodyState,
        [Option<(Point3<f64>, f64)>; Keypoint::COUNT],
        KeypartClouds,
    );

    fn scene() -> Scene {
        let model = BodyModel::default();
        let mut truth = BodyState {
            torso_position: Vector3::new(1.0, 0.2, 1.1),
            torso_rotation: Vector3::new(0.05, -0.1, 0.7),
            ..BodyState::default()
        };
        truth
            .set_angles(Keypart::LeftUpperArm, [0.4, -0.6])
            .unwrap();
        truth
            .set_angles(Keypart::LeftLowerArm, [0.1, -1.0])
            .unwrap();
        truth
            .set_angles(Keypart::RightUpperLeg, [-0.2, -0.5])
            .unwrap();
        truth
            .set_angles(Keypart::RightLowerLeg, [0.0, 0.8])
            .unwrap();
        let pose = model.forward_kinematics(&truth).unwrap();
        let keypoints = pose.keypoints.map(|p| Some((p, 0.9)));
        let mut clouds = KeypartClouds::default();
        for part in Keypart::ALL {
            let c = pose.cylinder(part);
            let rot = c.axis_rotation();
            let CylinderDims { radius, length } = model.part(part);
            for i in 0..200 {
                let (a, z) = (i as f64 * 2.399963, (i as f64 + 0.5) / 200.0 * length);
                let local = Vector3::new(radius * a.cos(), radius * a.sin(), z);
                clouds.clouds[part.index()].push(c.base + rot * local);
            }
        }
        (model, truth, keypoints, clouds)
    }

    /// The cost's finite-difference gradient at `x` is `2·Jᵀr` as `evaluate` accumulates it
    /// (with scales so large that `ln(1 + s²) ≈ s²`).
    fn assert_gradient(
        model: &BodyModel,
        input: &RefineInput<'_>,
        settings: &RefineSettings,
        x: &[f64; BODY_DOF],
    ) {
        let state = BodyState::from_vector(x).unwrap();
        let (mut h, mut g) = (Mat::zeros(), Vect::zeros());
        evaluate(model, input, &state, settings, Some((&mut h, &mut g))).unwrap();
        let c = |v: &[f64; BODY_DOF]| {
            evaluate(
                model,
                input,
                &BodyState::from_vector(v).unwrap(),
                settings,
                None,
            )
            .unwrap()
        };
        for i in 0..BODY_DOF {
            let step = 1e-6;
            let (mut xp, mut xm) = (*x, *x);
            xp[i] += step;
            xm[i] -= step;
            let fd = (c(&xp) - c(&xm)) / (2.0 * step);
            assert!(
                (fd - 2.0 * g[i]).abs() <= 1e-6 * (1.0 + fd.abs()),
                "dof {i}: fd {fd} vs {}",
                2.0 * g[i]
            );
        }
    }

    #[test]
    fn recovers_the_true_state_from_a_perturbed_start() {
        let (model, truth, keypoints, clouds) = scene();
        let nodes = [NodeStatus::Observed; Keypart::COUNT];
        let mut start = truth.to_vector();
        for (i, x) in start.iter_mut().enumerate() {
            *x += if i < 3 { 0.03 } else { 0.12 } * if i % 2 == 0 { 1.0 } else { -1.0 };
        }
        let start = BodyState::from_vector(&start).unwrap();
        let input = RefineInput {
            keypoints: &keypoints,
            rays: &[],
            pixel_rays: &[],
            clouds: &clouds,
            nodes: &nodes,
            prior: &truth,
        };
        let settings = RefineSettings {
            iterations: 50,
            ..RefineSettings::default()
        };
        let limits = BodyJointLimits::default();
        let r = refine_state(&model, &input, &start, &limits, &settings).unwrap();
        assert!(r.cost.1 < r.cost.0);
        let (a, b) = (
            model.forward_kinematics(&r.state).unwrap(),
            model.forward_kinematics(&truth).unwrap(),
        );
        for k in Keypoint::ALL {
            let e = (a.keypoint(k) - b.keypoint(k)).norm();
            assert!(e < 2e-3, "{k:?} {e}");
        }
    }

    #[test]
    fn analytic_gradient_matches_finite_differences() {
        let (model, truth, keypoints, clouds) = scene();
        let nodes = [NodeStatus::Observed; Keypart::COUNT];
        let mut x = truth.to_vector();
        for (i, v) in x.iter_mut().enumerate() {
            *v += 0.02 * ((i * 7 % 5) as f64 - 2.0);
        }
        let prior = BodyState::default();
        let input = RefineInput {
            keypoints: &keypoints,
            rays: &[],
            pixel_rays: &[],
            clouds: &clouds,
            nodes: &nodes,
            prior: &prior,
        };
        // Plain least squares (huge robust scales): the cost's gradient is 2·Jᵀr.
        let settings = RefineSettings {
            cloud_sigma: 1e3,
            keypoint_sigma: 1e3,
            ..RefineSettings::default()
        };
        assert_gradient(&model, &input, &settings, &x);
    }

    /// Every keypoint of `pose` seen from one camera: its ray, the range `offset(i)` beyond
    /// the keypoint (negative: in front of it).
    fn rays_through(
        pose: &crate::body::BodyPose,
        confidence: f64,
        offset: impl Fn(usize) -> f64,
    ) -> Vec<RayObservation> {
        let origin = Point3::new(-1.0, 2.0, 1.8);
        Keypoint::ALL
            .iter()
            .enumerate()
            .map(|(i, &k)| {
                let d = pose.keypoint(k) - origin;
                RayObservation {
                    keypoint: k,
                    origin,
                    direction: nalgebra::Unit::new_normalize(d),
                    range: d.norm() + offset(i),
                    confidence,
                }
            })
            .collect()
    }

    /// `state` moved by up to 0.06 in every coordinate (a fixed pattern).
    fn perturbed(state: &BodyState) -> [f64; BODY_DOF] {
        let mut x = state.to_vector();
        for (i, v) in x.iter_mut().enumerate() {
            *v += 0.02 * ((i * 5 % 7) as f64 - 3.0);
        }
        x
    }

    #[test]
    fn ray_terms_have_the_right_gradient_and_pull_only_across_the_ray_hard() {
        let (model, truth, _, clouds) = scene();
        let nodes = [NodeStatus::Observed; Keypart::COUNT];
        let pose = model.forward_kinematics(&truth).unwrap();
        // A lift 5 cm short of the joint (the surface in front of it).
        let rays = rays_through(&pose, 0.8, |_| -0.05);
        let none = [None; Keypoint::COUNT];
        let input = RefineInput {
            keypoints: &none,
            rays: &rays,
            pixel_rays: &[],
            clouds: &clouds,
            nodes: &nodes,
            prior: &truth,
        };
        let settings = RefineSettings {
            cloud_sigma: 1e3,
            ray_sigma: 1e3,
            depth_sigma: 1e3,
            ..RefineSettings::default()
        };
        assert_gradient(&model, &input, &settings, &perturbed(&truth));
        // With the defaults, a 5 cm depth bias moves the truth by far less than 5 cm: the
        // clouds and the ray's pixel hold it; the depth is the loosest term.
        let r = refine_state(
            &model,
            &input,
            &truth,
            &BodyJointLimits::default(),
            &RefineSettings::default(),
        )
        .unwrap();
        let p = model.forward_kinematics(&r.state).unwrap();
        for k in Keypoint::ALL {
            assert!((p.keypoint(k) - pose.keypoint(k)).norm() < 0.02, "{k:?}");
        }
    }

    #[test]
    fn pixel_rays_have_the_right_gradient_and_keep_a_keypoint_out_of_seen_free_space() {
        let (model, truth, _, clouds) = scene();
        let nodes = [NodeStatus::Observed; Keypart::COUNT];
        let pose = model.forward_kinematics(&truth).unwrap();
        // Each keypoint's pixel, and a surface seen 10 cm behind it on half of them (free
        // space in front: the keypoint may not lie there) or 10 cm in front (an occluder).
        let rays = rays_through(&pose, 0.6, |i| if i % 2 == 0 { 0.1 } else { -0.1 });
        let none = [None; Keypoint::COUNT];
        let input = RefineInput {
            keypoints: &none,
            rays: &[],
            pixel_rays: &rays,
            clouds: &clouds,
            nodes: &nodes,
            prior: &truth,
        };
        // (Without the upright priors: the truth's torso rolls 0.05 rad, which they price.)
        let settings = RefineSettings {
            cloud_sigma: 1e3,
            ray_sigma: 0.05,
            depth_sigma: 0.05,
            torso_roll_sigma: f64::INFINITY,
            head_tilt_sigma: f64::INFINITY,
            ..RefineSettings::default()
        };
        assert_gradient(&model, &input, &settings, &perturbed(&truth));
        // Free space costs, an occluder in front does not: at the truth, the keypoints whose
        // seen surface lies 10 cm behind them (even rays) pay the free-space term, the ones
        // hidden 10 cm behind an occluder (odd rays) pay nothing.
        let lim = BodyJointLimits::default();
        let at_truth = refine_cost(&model, &input, &truth, &lim, &settings).unwrap();
        let occluded_only: Vec<RayObservation> = rays.iter().skip(1).step_by(2).copied().collect();
        let hidden = RefineInput {
            pixel_rays: &occluded_only,
            ..input
        };
        let hidden_cost = refine_cost(&model, &hidden, &truth, &lim, &settings).unwrap();
        let free_space_cost = at_truth - hidden_cost;
        assert!(free_space_cost > 1.0, "{free_space_cost}");
        // ... and the hidden ones cost (almost) nothing: one-sided.
        assert!(hidden_cost < 1e-3, "{hidden_cost}");
    }

    #[test]
    fn a_turned_torso_keeps_every_limb_pointing_where_it_pointed() {
        let (model, truth, _, _) = scene();
        let limits = BodyJointLimits::default();
        let before = model.forward_kinematics(&truth).unwrap();
        for angle in [-1.0, -0.5, 0.5, 1.0] {
            let turned = turned_torso(&model, &truth, &limits, angle).unwrap();
            let after = model.forward_kinematics(&turned).unwrap();
            // The torso turned by `angle` about the vertical, its centre where it was.
            let (a, b) = (before.frames[0].rotation, after.frames[0].rotation);
            let rel = b * a.inverse();
            assert!(
                (rel.angle() - angle.abs()).abs() < 1e-9,
                "{angle}: {}",
                rel.angle()
            );
            assert!(rel.axis().is_some_and(|ax| ax.z.abs() > 1.0 - 1e-9));
            assert_eq!(turned.torso_position, truth.torso_position);
            for part in Keypart::ALL.into_iter().skip(1) {
                let (u, v) = (
                    before.cylinders[part.index()].axis,
                    after.cylinders[part.index()].axis,
                );
                // The head and the upper limbs hang from the torso: exact. A forearm or
                // shank hangs from a hinge that turned with its parent's twist: the nearest
                // direction within its limits.
                if part.depth() == 1 {
                    assert!(u.dot(&v) > 1.0 - 1e-6, "{angle} {part:?}: {u:?} -> {v:?}");
                }
                // Within the limits (a forearm's twisted range where its direction needs
                // it; the refinement clamps its start into its own).
                let a = turned.angles(part).unwrap();
                if let Some(r) = limits.twisted(part).of(part) {
                    for (x, (lo, hi)) in a.iter().zip(r) {
                        assert!(*x >= lo - 1e-12 && *x <= hi + 1e-12, "{part:?} {a:?} {r:?}");
                    }
                }
            }
        }
    }

    /// A head with nothing of it seen (no face keypoint, no cloud) keeps the predicted nod
    /// and leans back upright sideways, as the two quadratic priors weigh: `θx = θ̂x ·
    /// σ_t² / (σ_t² + σ_a²)`; without the upright prior (`σ_t = ∞`) it keeps `θ̂x`.
    #[test]
    fn an_unseen_heads_sideways_tilt_returns_upright() {
        let (model, truth, mut keypoints, mut clouds) = scene();
        for &k in Keypart::Head.keypoints() {
            keypoints[k.index()] = None;
        }
        clouds.clouds[Keypart::Head.index()].clear();
        let mut prior = truth.clone();
        prior.set_angles(Keypart::Head, [0.6, 0.4]).unwrap();
        let nodes = [NodeStatus::Observed; Keypart::COUNT];
        let input = RefineInput {
            keypoints: &keypoints,
            rays: &[],
            pixel_rays: &[],
            clouds: &clouds,
            nodes: &nodes,
            prior: &prior,
        };
        let limits = BodyJointLimits::default();
        let settings = RefineSettings::default();
        let r = refine_state(&model, &input, &prior, &limits, &settings).unwrap();
        let a = r.state.angles(Keypart::Head).unwrap();
        let (st, sa) = (settings.head_tilt_sigma, settings.angle_sigma);
        let expected = 0.6 * st * st / (st * st + sa * sa);
        assert!((a[0] - expected).abs() < 1e-6, "{a:?} vs {expected}");
        assert!((a[1] - 0.4).abs() < 1e-6, "{a:?}");
        let free = RefineSettings {
            head_tilt_sigma: f64::INFINITY,
            ..settings
        };
        let r = refine_state(&model, &input, &prior, &limits, &free).unwrap();
        let a = r.state.angles(Keypart::Head).unwrap();
        assert!((a[0] - 0.6).abs() < 1e-6, "{a:?}");
        for bad in [0.0, -1.0, f64::NAN] {
            for s in [
                RefineSettings {
                    head_tilt_sigma: bad,
                    ..settings
                },
                RefineSettings {
                    torso_roll_sigma: bad,
                    ..settings
                },
            ] {
                assert!(refine_state(&model, &input, &prior, &limits, &s).is_err());
            }
        }
    }

    #[test]
    fn stays_within_the_joint_limits_and_rejects_bad_settings() {
        let (model, truth, keypoints, clouds) = scene();
        let nodes = [NodeStatus::Observed; Keypart::COUNT];
        let input = RefineInput {
            keypoints: &keypoints,
            rays: &[],
            pixel_rays: &[],
            clouds: &clouds,
            nodes: &nodes,
            prior: &truth,
        };
        // Limits that exclude the truth: the result sits on them.
        let mut limits = BodyJointLimits::default();
        limits.limits[Keypart::LeftLowerArm.index() - 1] = [(-0.1, 0.1), (-0.5, 0.0)];
        let r = refine_state(&model, &input, &truth, &limits, &RefineSettings::default()).unwrap();
        let a = r.state.angles(Keypart::LeftLowerArm).unwrap();
        assert!(
            (-0.1..=0.1).contains(&a[0]) && (-0.5..=0.0).contains(&a[1]),
            "{a:?}"
        );
        let bad = RefineSettings {
            keypoint_sigma: 0.0,
            ..RefineSettings::default()
        };
        assert!(refine_state(&model, &input, &truth, &limits, &bad).is_err());
    }
}
