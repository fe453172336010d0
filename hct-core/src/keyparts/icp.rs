//! Registration of a keypart's point cloud to its cylinder model: the ICP of Eq. 1 (the
//! issues' Eq. 2), `χ = argmin Σ ‖y_i − T(x_i, χ)‖²`, with the rigid update in closed form
//! (Kabsch: SVD of the 3×3 cross-covariance).
//!
//! The cylinder model lives in its own frame: base disc centred at the origin, axis +z,
//! length `L`, radius `R` (as [`CylinderPose`](crate::body::CylinderPose) places it).
//! A registration's pose maps model to world. Rotation about the axis (roll) is unobservable
//! for a cylinder: the paper's model drops it, and results are compared modulo it.
//!
//! Correspondences ([`Correspondence`]):
//! * `Surface` (default): each data point is paired with its closest point on the capped
//!   cylinder's surface, computed analytically. No sampling error, no nearest-neighbour
//!   search, and the cost is exactly the squared point-to-surface distance.
//! * `ModelPoints { .. }`: the paper's literal form, a model cloud `C_model` sampled on the
//!   surface (a seeded regular lattice) and nearest-neighbour pairing (brute force: a
//!   reference, not the fast path).

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::body::CylinderDims;
use hct_geom::error::{ensure_finite, HctError, Result};

/// How data points are paired with the model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Correspondence {
    /// Closest point on the analytic capped cylinder surface.
    Surface,
    /// Nearest of a model cloud sampled on the surface: `rings × per_ring` lateral points
    /// plus both caps at the same spacing.
    ModelPoints {
        /// Rings along the axis.
        rings: usize,
        /// Points around each ring.
        per_ring: usize,
    },
}

/// ICP settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IcpSettings {
    /// Iteration limit.
    pub max_iterations: usize,
    /// Converged when the RMS residual changes by less than this (metres).
    pub tolerance: f64,
    /// Fewer data points than this is [`IcpStatus::TooFewPoints`] (at least 3).
    pub min_points: usize,
    /// Pairing rule.
    pub correspondence: Correspondence,
    /// How each iteration updates the pose.
    pub update: Update,
    /// Trust region of one Gauss–Newton step: `(translation m, rotation rad)`. A longer step
    /// is scaled down to it, so a direction the cloud barely constrains (a one-sided view
    /// of a limb, a torso that is not a cylinder) cannot throw the pose away.
    pub max_step: (f64, f64),
    /// Largest accepted total motion from the initial pose, `(translation m, rotation
    /// rad)`; a registration that ends farther away is [`IcpStatus::Degenerate`] (the
    /// caller keeps its initial guess).
    pub max_motion: (f64, f64),
}

/// The per-iteration pose update.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Update {
    /// The paper's Eq. 1: the closed-form rigid fit of the paired points (SVD). Converges
    /// slowly along the cylinder's axis, which only the ends constrain.
    ClosedForm,
    /// Extension: one damped Gauss–Newton step on the point-to-surface distance (residual
    /// along the surface normal at the paired point). The ends' normals weigh an axial error
    /// fully, so it converges in a few iterations where `ClosedForm` needs hundreds.
    GaussNewton,
}

impl Default for IcpSettings {
    fn default() -> Self {
        IcpSettings {
            max_iterations: 50,
            tolerance: 1e-7,
            min_points: 10,
            correspondence: Correspondence::Surface,
            update: Update::GaussNewton,
            max_step: (0.05, 0.2),
            max_motion: (0.4, 1.2),
        }
    }
}

impl IcpSettings {
    /// Errors unless `max_iterations ≥ 1`, `tolerance ≥ 0` and finite, `min_points ≥ 3`, and a
    /// model cloud has at least 2 rings of 3 points.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, reason: &str| {
            Err(HctError::InvalidSetting {
                name,
                reason: reason.to_owned(),
            })
        };
        if self.max_iterations == 0 {
            return bad("max_iterations", "must be at least 1");
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return bad("tolerance", "must be finite and >= 0");
        }
        if self.min_points < 3 {
            return bad("min_points", "a rigid fit needs at least 3 points");
        }
        let pos = |x: f64| x.is_finite() && x > 0.0;
        if !(pos(self.max_step.0) && pos(self.max_step.1)) {
            return bad("max_step", "both limits must be finite and > 0");
        }
        if !(pos(self.max_motion.0) && pos(self.max_motion.1)) {
            return bad("max_motion", "both limits must be finite and > 0");
        }
        if let Correspondence::ModelPoints { rings, per_ring } = self.correspondence {
            if rings < 2 || per_ring < 3 {
                return bad(
                    "correspondence",
                    "model cloud needs >= 2 rings of >= 3 points",
                );
            }
        }
        Ok(())
    }
}

/// How a registration ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IcpStatus {
    /// The residual stopped changing.
    Converged,
    /// `max_iterations` ran out first; the pose is the last iterate.
    IterationLimit,
    /// Too few data points; the pose is the initial one.
    TooFewPoints,
    /// The correspondences could not fix a rotation (all paired model points collinear); the
    /// pose is the last good iterate.
    Degenerate,
}

/// The result of a registration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IcpResult {
    /// Model-to-world pose.
    pub pose: Isometry3<f64>,
    /// Outcome.
    pub status: IcpStatus,
    /// Iterations run.
    pub iterations: usize,
    /// RMS distance of the data to the model at `pose` (under the chosen pairing), metres.
    pub rms: f64,
    /// Data points used.
    pub points: usize,
}

/// The rigid transform `T` minimising `Σ ‖dst_i − T src_i‖²` (Kabsch / Umeyama without
/// scale; reflections excluded).
///
/// Errors on mismatched lengths, fewer than 3 pairs, non-finite points, or a `src` set whose
/// spread does not fix a rotation (collinear or coincident points).
pub fn rigid_fit(src: &[Point3<f64>], dst: &[Point3<f64>]) -> Result<Isometry3<f64>> {
    if src.len() != dst.len() {
        return Err(HctError::DimensionMismatch {
            what: "rigid fit point pairs",
            expected: src.len(),
            got: dst.len(),
        });
    }
    if src.len() < 3 {
        return Err(HctError::Empty {
            what: "rigid fit (needs 3 pairs)",
        });
    }
    for p in src.iter().chain(dst) {
        ensure_finite("rigid fit point", p.coords.as_slice())?;
    }
    let n = src.len() as f64;
    let cs = src.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let cd = dst.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let mut h = Matrix3::zeros();
    let mut spread = Matrix3::zeros();
    for (s, d) in src.iter().zip(dst) {
        let a = s.coords - cs;
        h += a * (d.coords - cd).transpose();
        spread += a * a.transpose();
    }
    let sv = spread.symmetric_eigenvalues();
    let (_, mid, hi) = sorted3(sv[0], sv[1], sv[2]);
    if hi.is_nan() || hi <= 0.0 || mid <= 1e-12 * hi {
        return Err(HctError::Degenerate {
            what: "rigid fit",
            reason: "source points are collinear or coincident".to_owned(),
        });
    }
    let rot = kabsch_rotation(&h);
    let t = cd - rot * cs;
    Ok(Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_rotation_matrix(&rot),
    ))
}

fn sorted3(a: f64, b: f64, c: f64) -> (f64, f64, f64) {
    let mut v = [a, b, c];
    v.sort_by(f64::total_cmp);
    (v[0], v[1], v[2])
}

/// The proper rotation `R` maximising `tr(R H)` for `H = Σ aᵢ bᵢᵀ` (centred source and
/// destination), by Horn's unit-quaternion method (1987): the eigenvector of the largest
/// eigenvalue of the symmetric 4×4 matrix built from `H`. nalgebra's 3×3 SVD goes through
/// `HᵀH`, which squares the conditioning: a source spread of 1e-4 against 3 (noise-free)
/// came out 13.7° off. The eigenvalue gap here is `2(σ₂ + σ₃)`, so the error is about
/// `ε‖H‖ / (σ₂ + σ₃)`, not its square. Reflections cannot occur (a unit quaternion is a
/// proper rotation).
#[cfg(not(feature = "faer"))]
fn kabsch_rotation(h: &Matrix3<f64>) -> Rotation3<f64> {
    let s = |i: usize, j: usize| h[(i, j)];
    let (sxx, sxy, sxz) = (s(0, 0), s(0, 1), s(0, 2));
    let (syx, syy, syz) = (s(1, 0), s(1, 1), s(1, 2));
    let (szx, szy, szz) = (s(2, 0), s(2, 1), s(2, 2));
    #[rustfmt::skip]
    let n = nalgebra::Matrix4::new(
        sxx + syy + szz, syz - szy,        szx - sxz,        sxy - syx,
        syz - szy,       sxx - syy - szz,  sxy + syx,        szx + sxz,
        szx - sxz,       sxy + syx,        -sxx + syy - szz, syz + szy,
        sxy - syx,       szx + sxz,        syz + szy,        -sxx - syy + szz,
    );
    let eig = n.symmetric_eigen();
    let best = (0..4)
        .max_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]))
        .unwrap_or(0);
    let q = eig.eigenvectors.column(best);
    let quat = nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]);
    if quat.norm().is_nan() || quat.norm() <= 0.0 {
        return Rotation3::identity();
    }
    UnitQuaternion::from_quaternion(quat).to_rotation_matrix()
}

/// `R = V diag(1, 1, det(V Uᵀ)) Uᵀ` for `H = U Σ Vᵀ`, with faer's SVD.
#[cfg(feature = "faer")]
fn kabsch_rotation(h: &Matrix3<f64>) -> Rotation3<f64> {
    let m = faer::Mat::<f64>::from_fn(3, 3, |i, j| h[(i, j)]);
    let Ok(svd) = m.svd() else {
        return Rotation3::identity();
    };
    let u = Matrix3::from_fn(|i, j| svd.U()[(i, j)]);
    let v = Matrix3::from_fn(|i, j| svd.V()[(i, j)]);
    let d = (v * u.transpose()).determinant().signum();
    Rotation3::from_matrix_unchecked(
        v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose(),
    )
}

/// The closest point to `p` (model frame) on the surface of the capped cylinder.
pub fn closest_on_cylinder(p: &Point3<f64>, dims: &CylinderDims) -> Point3<f64> {
    closest_with_normal(p, dims).0
}

/// The closest surface point and the unit outward normal there (for a point outside the
/// solid, the direction from the closest point to it: the distance's gradient, which at a rim
/// is neither the lateral nor the cap normal).
#[inline]
pub fn closest_with_normal(p: &Point3<f64>, dims: &CylinderDims) -> (Point3<f64>, Vector3<f64>) {
    let (r, l) = (dims.radius, dims.length);
    let rho = (p.x * p.x + p.y * p.y).sqrt();
    let (ux, uy) = if rho > 1e-15 {
        (p.x / rho, p.y / rho)
    } else {
        (1.0, 0.0)
    };
    let zc = p.z.clamp(0.0, l);
    // Lateral candidate and its squared distance.
    let lat = Point3::new(r * ux, r * uy, zc);
    let d_lat = (rho - r) * (rho - r) + (p.z - zc) * (p.z - zc);
    // Cap candidates share the clamped disc point.
    let (dx, dy, drho) = if rho > r {
        (r * ux, r * uy, rho - r)
    } else {
        (p.x, p.y, 0.0)
    };
    let d_bot = drho * drho + p.z * p.z;
    let d_top = drho * drho + (p.z - l) * (p.z - l);
    let (m, piece_normal) = if d_lat <= d_bot && d_lat <= d_top {
        (lat, Vector3::new(ux, uy, 0.0))
    } else if d_bot <= d_top {
        (Point3::new(dx, dy, 0.0), -Vector3::z())
    } else {
        (Point3::new(dx, dy, l), Vector3::z())
    };
    let outside = rho > r || p.z < 0.0 || p.z > l;
    let d = p - m;
    let n2 = d.norm_squared();
    let normal = if outside && n2 > 1e-24 {
        d / n2.sqrt()
    } else {
        piece_normal
    };
    (m, normal)
}

/// Squared distance from `p` (cylinder frame) to the surface: `|p − m|²` for the `m` of
/// [`closest_with_normal`], without the normal.
#[inline]
pub fn surface_distance_sq(p: &Point3<f64>, dims: &CylinderDims) -> f64 {
    let (r, l) = (dims.radius, dims.length);
    let rho = (p.x * p.x + p.y * p.y).sqrt();
    let zc = p.z.clamp(0.0, l);
    let d_lat = (rho - r) * (rho - r) + (p.z - zc) * (p.z - zc);
    let drho = (rho - r).max(0.0);
    let d_bot = drho * drho + p.z * p.z;
    let d_top = drho * drho + (p.z - l) * (p.z - l);
    d_lat.min(d_bot).min(d_top)
}

/// One damped Gauss–Newton step on `Σ (nᵢ·(yᵢ − T mᵢ))²` over a world-side twist
/// `(ω, v)`: `T ← exp(ω, v) · T`. Rotation about the cylinder's own axis is in the normal
/// matrix's null space (roll is unobservable); the damping `λ = 1e-9 · trace` keeps the
/// solve regular and leaves roll alone, since the gradient has no component along it.
fn gauss_newton_step(
    pose: &Isometry3<f64>,
    matched: &[(Point3<f64>, Vector3<f64>)],
    cloud: &[Point3<f64>],
    max_step: (f64, f64),
) -> Result<Isometry3<f64>> {
    let mut jtj = nalgebra::Matrix6::<f64>::zeros();
    let mut jtr = nalgebra::Vector6::<f64>::zeros();
    let rot = pose.rotation.to_rotation_matrix().into_inner();
    let t = pose.translation.vector;
    for ((m, n), y) in matched.iter().zip(cloud) {
        let p = Point3::from(rot * m.coords + t);
        let nw = rot * n;
        let r = nw.dot(&(y - p));
        let c = p.coords.cross(&nw);
        let j = nalgebra::Vector6::new(c.x, c.y, c.z, nw.x, nw.y, nw.z);
        jtj += j * j.transpose();
        jtr += j * r;
    }
    let damping = 1e-9 * jtj.trace().max(1e-30);
    jtj += nalgebra::Matrix6::identity() * damping;
    let step = jtj
        .cholesky()
        .map(|c| c.solve(&jtr))
        .ok_or(HctError::Degenerate {
            what: "Gauss-Newton step",
            reason: "normal matrix not positive definite".to_owned(),
        })?;
    let omega = Vector3::new(step[0], step[1], step[2]);
    let v = Vector3::new(step[3], step[4], step[5]);
    // Trust region: scale the whole twist so neither part exceeds its limit. The twist is
    // world-side, so its translation part includes the rotation's lever arm about the
    // origin: measure the motion of the cloud's centroid instead.
    let centroid =
        cloud.iter().fold(Vector3::zeros(), |a, y| a + y.coords) / cloud.len().max(1) as f64;
    let moved = (v + omega.cross(&centroid)).norm();
    let scale = (max_step.0 / moved.max(1e-300))
        .min(max_step.1 / omega.norm().max(1e-300))
        .min(1.0);
    let (omega, v) = (omega * scale, v * scale);
    let delta = Isometry3::from_parts(
        Translation3::from(v),
        UnitQuaternion::from_scaled_axis(omega),
    );
    Ok(delta * pose)
}

/// The model cloud of `ModelPoints`: `rings × per_ring` lattice points on the lateral
/// surface and caps filled at the ring spacing (from 7 points per ring; the count depends
/// on `rings` and `per_ring` only, never on the radius).
pub fn sample_cylinder(dims: &CylinderDims, rings: usize, per_ring: usize) -> Vec<Point3<f64>> {
    let mut pts = Vec::new();
    let rings = rings.max(2);
    let per_ring = per_ring.max(3);
    for i in 0..rings {
        let z = dims.length * i as f64 / (rings - 1) as f64;
        for k in 0..per_ring {
            let a = std::f64::consts::TAU * k as f64 / per_ring as f64;
            pts.push(Point3::new(dims.radius * a.cos(), dims.radius * a.sin(), z));
        }
    }
    // Cap rings at the lateral spacing `2π r / per_ring`: `⌊per_ring / 2π⌋` of them (none
    // below 7 points per ring: a spacing wider than the radius), ring `j` at radius
    // `r (j − ½) / n_r` with `per_ring (2j − 1) / (2 n_r)` points rounded half up in
    // integers (in floating point an exact .5 rounded by the radius's last bit: 166 or 170
    // points for the same lattice).
    let n_r = (per_ring as f64 / std::f64::consts::TAU).floor() as usize;
    for j in 1..=n_r {
        let rr = dims.radius * (j as f64 - 0.5) / n_r as f64;
        let count = ((per_ring * (2 * j - 1) + n_r) / (2 * n_r)).max(1);
        for k in 0..count {
            let a = std::f64::consts::TAU * k as f64 / count as f64;
            for z in [0.0, dims.length] {
                pts.push(Point3::new(rr * a.cos(), rr * a.sin(), z));
            }
        }
    }
    pts
}

/// Registers `cloud` (world frame) to the cylinder `dims`, starting from `initial`
/// (model-to-world). Eq. 1 with the chosen correspondences, iterated to convergence.
///
/// Errors on invalid settings or dimensions and on non-finite points; an empty or small
/// cloud is the outcome [`IcpStatus::TooFewPoints`].
pub fn register_cylinder(
    cloud: &[Point3<f64>],
    dims: &CylinderDims,
    initial: &Isometry3<f64>,
    settings: &IcpSettings,
) -> Result<IcpResult> {
    settings.validate()?;
    ensure_finite("cylinder dimensions", &[dims.radius, dims.length])?;
    if dims.radius <= 0.0 || dims.length <= 0.0 {
        return Err(HctError::InvalidSetting {
            name: "cylinder",
            reason: "radius and length must be > 0".to_owned(),
        });
    }
    for p in cloud {
        ensure_finite("point cloud", p.coords.as_slice())?;
    }
    ensure_finite("initial pose", initial.translation.vector.as_slice())?;
    ensure_finite("initial pose", initial.rotation.coords.as_slice())?;
    if cloud.len() < settings.min_points {
        return Ok(IcpResult {
            pose: *initial,
            status: IcpStatus::TooFewPoints,
            iterations: 0,
            rms: f64::NAN,
            points: cloud.len(),
        });
    }
    let model = match settings.correspondence {
        Correspondence::Surface => Vec::new(),
        Correspondence::ModelPoints { rings, per_ring } => sample_cylinder(dims, rings, per_ring),
    };
    let pair = |q: &Point3<f64>| -> (Point3<f64>, Vector3<f64>) {
        match settings.correspondence {
            Correspondence::Surface => closest_with_normal(q, dims),
            Correspondence::ModelPoints { .. } => {
                let m = model
                    .iter()
                    .copied()
                    .min_by(|a, b| (a - q).norm_squared().total_cmp(&(b - q).norm_squared()))
                    .unwrap_or(*q);
                (m, closest_with_normal(&m, dims).1)
            }
        }
    };
    let mut pose = *initial;
    let mut matched = vec![(Point3::origin(), Vector3::zeros()); cloud.len()];
    let mut prev_rms = f64::INFINITY;
    let mut status = IcpStatus::IterationLimit;
    let mut iterations = 0;
    let mut rms = f64::NAN;
    for it in 0..settings.max_iterations {
        iterations = it + 1;
        // y ↦ Rᵀ(y − t) with the rotation as a matrix: cheaper per point than a quaternion.
        let rt = pose.rotation.to_rotation_matrix().into_inner().transpose();
        let t = pose.translation.vector;
        let mut sq = 0.0;
        for (m, y) in matched.iter_mut().zip(cloud) {
            let q = Point3::from(rt * (y.coords - t));
            *m = pair(&q);
            sq += (q - m.0).norm_squared();
        }
        rms = (sq / cloud.len() as f64).sqrt();
        if (prev_rms - rms).abs() <= settings.tolerance {
            status = IcpStatus::Converged;
            break;
        }
        prev_rms = rms;
        let next = match settings.update {
            Update::ClosedForm => {
                let src: Vec<_> = matched.iter().map(|m| m.0).collect();
                rigid_fit(&src, cloud)
            }
            Update::GaussNewton => gauss_newton_step(&pose, &matched, cloud, settings.max_step),
        };
        match next {
            Ok(next) => pose = next,
            Err(HctError::Degenerate { .. }) => {
                status = IcpStatus::Degenerate;
                break;
            }
            Err(e) => return Err(e),
        }
    }
    // Plausibility: a registration that wandered far from its start found something else.
    let rel = initial.inverse() * pose;
    let centroid = cloud.iter().fold(Vector3::zeros(), |a, y| a + y.coords) / cloud.len() as f64;
    let shift = (pose * (initial.inverse() * Point3::from(centroid))) - Point3::from(centroid);
    if !pose.translation.vector.iter().all(|x| x.is_finite())
        || shift.norm() > settings.max_motion.0
        || rel.rotation.angle() > settings.max_motion.1
    {
        status = IcpStatus::Degenerate;
    }
    Ok(IcpResult {
        pose,
        status,
        iterations,
        rms,
        points: cloud.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 19: the cap ring counts rounded an exact .5 in floating point, so the model
    /// cloud's size depended on the radius's last bit (166 vs 170 points).
    #[test]
    fn the_model_cloud_size_depends_on_the_lattice_only() {
        for per_ring in [3usize, 6, 7, 12, 20, 24, 33] {
            let n = |radius: f64| {
                sample_cylinder(
                    &CylinderDims {
                        radius,
                        length: 0.3,
                    },
                    10,
                    per_ring,
                )
                .len()
            };
            let first = n(0.05);
            for k in 1..2000 {
                let r = 0.0005 * k as f64;
                assert_eq!(n(r), first, "per_ring {per_ring} radius {r}");
            }
            // Caps only from 7 points per ring.
            assert_eq!(first > 10 * per_ring, per_ring >= 7, "per_ring {per_ring}");
        }
    }

    /// Issue 19 (against an independent reference): a source spread of 1e-4 against 3, with
    /// no noise, came out 13.7° off through nalgebra's SVD. The exact rotation is known, and
    /// the data's rounding (~1e-16 m on offsets of 1e-4 m) bounds what any method can do at
    /// about 1e-8 rad.
    #[test]
    fn rigid_fit_is_accurate_near_a_degenerate_spread() {
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.3);
        let t = Isometry3::from_parts(Translation3::new(0.1, 0.2, 0.3), rot);
        for eps in [1e-4, 1e-3, 1e-5] {
            let src = [
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(2.0, eps, 0.0),
                Point3::new(3.0, 0.0, eps),
            ];
            let dst: Vec<_> = src.iter().map(|p| t * p).collect();
            let fit = rigid_fit(&src, &dst).unwrap();
            let err = (fit.rotation.inverse() * rot).angle();
            assert!(
                err < 1e-6 * (1e-4 / eps).max(1.0),
                "spread {eps}: {err} rad off"
            );
            assert!((fit.translation.vector - t.translation.vector).norm() < 1e-6);
        }
    }

    #[test]
    fn rigid_fit_recovers_a_transform_and_rejects_bad_input() {
        let src = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 2.0, 0.0),
            Point3::new(0.0, 0.0, 3.0),
        ];
        let t = Isometry3::new(Vector3::new(0.3, -1.0, 2.0), Vector3::new(0.4, 0.2, -1.1));
        let dst: Vec<_> = src.iter().map(|p| t * p).collect();
        let fit = rigid_fit(&src, &dst).unwrap();
        for (s, d) in src.iter().zip(&dst) {
            assert!((fit * s - d).norm() < 1e-12);
        }
        let line = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(2.0, 0.0, 0.0),
        ];
        assert!(matches!(
            rigid_fit(&line, &line),
            Err(HctError::Degenerate { .. })
        ));
        assert!(rigid_fit(&src[..2], &dst[..2]).is_err());
        assert!(rigid_fit(&src, &dst[..3]).is_err());
    }

    #[test]
    fn one_sided_patch_stays_finite_and_a_bad_trust_region_is_rejected() {
        // A single camera's view of a torso that is not a cylinder: the front third of an
        // elliptic cylinder (semi-axes 0.17 × 0.11 m) against a model of radius 0.15 m.
        // (The divergence this guards against is reproduced by tests/tree_regression.rs.)
        let dims = CylinderDims {
            radius: 0.15,
            length: 0.5,
        };
        let mut cloud = Vec::new();
        for i in 0..20 {
            for j in 0..15 {
                let a = -0.9 + 1.8 * j as f64 / 14.0;
                cloud.push(Point3::new(
                    0.11 * a.cos(),
                    0.17 * a.sin(),
                    0.025 * i as f64,
                ));
            }
        }
        let start = Isometry3::translation(0.02, 0.0, 0.0);
        let r = register_cylinder(&cloud, &dims, &start, &IcpSettings::default()).unwrap();
        let moved = (r.pose.translation.vector - start.translation.vector).norm();
        match r.status {
            IcpStatus::Degenerate => {}
            _ => assert!(moved < 0.4, "moved {moved} m with status {:?}", r.status),
        }
        assert!(r.pose.translation.vector.iter().all(|x| x.is_finite()));
        let bad = IcpSettings {
            max_step: (0.0, 0.1),
            ..IcpSettings::default()
        };
        assert!(register_cylinder(&cloud, &dims, &start, &bad).is_err());
    }

    #[test]
    fn closest_point_lies_on_the_surface() {
        let dims = CylinderDims {
            radius: 0.1,
            length: 0.5,
        };
        let cases = [
            (Point3::new(0.3, 0.0, 0.2), Point3::new(0.1, 0.0, 0.2)),
            (Point3::new(0.0, 0.05, 0.9), Point3::new(0.0, 0.05, 0.5)),
            (Point3::new(0.0, 0.01, 0.25), Point3::new(0.0, 0.1, 0.25)),
            (Point3::new(0.3, 0.0, -0.2), Point3::new(0.1, 0.0, 0.0)),
        ];
        for (p, want) in cases {
            assert!(
                (closest_on_cylinder(&p, &dims) - want).norm() < 1e-12,
                "{p:?}"
            );
        }
    }

    #[test]
    fn small_and_bad_clouds() {
        let dims = CylinderDims {
            radius: 0.05,
            length: 0.3,
        };
        let r =
            register_cylinder(&[], &dims, &Isometry3::identity(), &IcpSettings::default()).unwrap();
        assert_eq!(r.status, IcpStatus::TooFewPoints);
        let nan = vec![Point3::new(f64::NAN, 0.0, 0.0); 20];
        assert!(
            register_cylinder(&nan, &dims, &Isometry3::identity(), &IcpSettings::default())
                .is_err()
        );
        let bad = IcpSettings {
            min_points: 2,
            ..Default::default()
        };
        assert!(register_cylinder(&[], &dims, &Isometry3::identity(), &bad).is_err());
        let zero = CylinderDims {
            radius: 0.0,
            length: 0.3,
        };
        assert!(
            register_cylinder(&[], &zero, &Isometry3::identity(), &IcpSettings::default()).is_err()
        );
    }
}
