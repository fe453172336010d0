//! Extension (issue 14): an active camera's pointing, refined against the cell's known
//! static geometry.
//!
//! A pan-tilt mount reports its angles from its encoders, but backlash and load leave the
//! camera pointing up to a degree or two off (the FEETECH servos: 0.9–1 ° of backlash, 1.8–
//! 2.6 ° under load); at 2 m one degree moves every lifted keypoint by 35 mm, and a fixed
//! camera's calibration cannot remove an error that changes whenever the servo moves. The
//! room and its furniture do not move: their depth pixels say where the camera points.
//!
//! [`refine_pointing`] rotates the reported camera about its optical centre by the small
//! rotation `ω` (3 DOF, the camera frame's axes) that best lays a grid of its depth pixels
//! onto the static surfaces — the walls and floor of the room (an axis-aligned box seen from
//! inside) and the outer faces of solid boxes (the table, the pedestal) — minimising
//! `Σ ρ(d_i(ω) / σ_i) + |ω|² / σ_ω²` by Gauss–Newton with Huber weights `ρ` (threshold 1),
//! the analytic Jacobian (a pixel's residual changes with `ω` as `J_r(ω)ᵀ (p × Rᵀ n)`, `n`
//! the nearest static surface's normal, `J_r` the right Jacobian of SO(3)'s exponential) and
//! a prior `σ_ω` on the correction (weighted as one pixel at the threshold: it only keeps an
//! unobserved angle from wandering). Each pixel's scale is its
//! depth noise, `σ_i = max(h, k Z_i²)` (`huber`, `depth_noise`): a stereo camera's error
//! grows with the square of range, and unscaled the far walls' many noisy pixels decided the
//! fit (0.4–0.5° left of a 1.6° error in the paper scenes). Pixels farther than
//! `max(gate, 3σ_i)` from every
//! static surface at the reported pose (the person, the arm, clutter) take no part. It
//! reports [`PointingStatus::Refined`] only with enough pixels, a well-conditioned normal
//! matrix (the static surfaces seen must fix all three angles) and a correction within
//! `max_correction` that fits the surfaces no worse than the reported camera; otherwise the
//! reported camera is kept.

use nalgebra::{Isometry3, Matrix3, Point2, Point3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::cloud::BackgroundBox;
use crate::depth::DepthImage;
use crate::keypoints::detector::RgbdFrame;
use crate::keypoints::estimator::ViewPose;
use hct_geom::error::{HctError, Result};

/// The cell's static geometry, in the world frame.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct StaticScene {
    /// The room seen from inside: `(min, max)` corners of an axis-aligned box whose faces are
    /// the floor, the ceiling and the walls (`None`: no room).
    pub room: Option<(Point3<f64>, Point3<f64>)>,
    /// Solid boxes (the table, the pedestal): their outer faces.
    pub boxes: Vec<BackgroundBox>,
}

impl StaticScene {
    /// The distance from `p` to the nearest static surface, metres (`+∞` with none).
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        let mut best = room_distance(&self.room, p);
        for b in &self.boxes {
            best = best.min(box_surface_distance(b, p));
        }
        best
    }

    /// Errors on a non-finite or inverted room or box.
    pub fn validate(&self) -> Result<()> {
        let bad = |reason: String| {
            Err(HctError::InvalidSetting {
                name: "static_scene",
                reason,
            })
        };
        if let Some((lo, hi)) = &self.room {
            if !(lo.iter().chain(hi.iter()).all(|x| x.is_finite()) && (0..3).all(|a| lo[a] < hi[a]))
            {
                return bad(format!("room {lo:?}–{hi:?} must be finite with min < max"));
            }
        }
        for (i, b) in self.boxes.iter().enumerate() {
            let ok = b.center.iter().all(|x| x.is_finite())
                && b.half.iter().all(|x| x.is_finite() && *x >= 0.0)
                && b.yaw.is_finite();
            if !ok {
                return bad(format!(
                    "box {i} needs a finite centre, yaw and half extents >= 0"
                ));
            }
        }
        Ok(())
    }
}

/// The distance from `p` to the nearest wall, floor or ceiling of `room` (`+∞` without one).
fn room_distance(room: &Option<(Point3<f64>, Point3<f64>)>, p: &Point3<f64>) -> f64 {
    let mut best = f64::INFINITY;
    if let Some((lo, hi)) = room {
        for a in 0..3 {
            best = best.min((p[a] - lo[a]).abs()).min((hi[a] - p[a]).abs());
        }
    }
    best
}

/// [`room_distance`] with its gradient in `p` (zero without a room): the nearest wall's
/// normal, pointing from it towards `p`.
fn room_distance_gradient(
    room: &Option<(Point3<f64>, Point3<f64>)>,
    p: &Point3<f64>,
) -> (f64, Vector3<f64>) {
    let mut best = (f64::INFINITY, Vector3::zeros());
    if let Some((lo, hi)) = room {
        for a in 0..3 {
            for (d, outward) in [(p[a] - lo[a], 1.0), (hi[a] - p[a], -1.0)] {
                if d.abs() < best.0 {
                    let mut g = Vector3::zeros();
                    g[a] = outward * d.signum();
                    best = (d.abs(), g);
                }
            }
        }
    }
    best
}

/// [`rotated_box_distance`] with its gradient in `p`, in the world frame.
fn rotated_box_distance_gradient(
    b: &BackgroundBox,
    s: f64,
    c: f64,
    p: &Point3<f64>,
) -> (f64, Vector3<f64>) {
    let (q, e) = box_frame(b, s, c, p);
    let clipped = e.map(|x| x.max(0.0));
    let outside = clipped.norm();
    // The signed distance's gradient in the box's frame: away from the nearest point
    // outside, through the nearest face inside.
    let local = if outside > 0.0 {
        Vector3::new(
            clipped.x * q.x.signum(),
            clipped.y * q.y.signum(),
            clipped.z * q.z.signum(),
        ) / outside
    } else {
        let a = e.imax();
        let mut g = Vector3::zeros();
        g[a] = q[a].signum();
        g
    };
    let signed = outside + e.x.max(e.y).max(e.z).min(0.0);
    let local = local * signed.signum();
    (
        signed.abs(),
        Vector3::new(
            c * local.x - s * local.y,
            s * local.x + c * local.y,
            local.z,
        ),
    )
}

/// The right Jacobian of SO(3)'s exponential at `w`: `exp(w + δ) ≈ exp(w) exp(J_r(w) δ)`.
fn right_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
    let theta = w.norm();
    let k = w.cross_matrix();
    if theta < 1e-6 {
        return Matrix3::identity() - 0.5 * k;
    }
    let t2 = theta * theta;
    Matrix3::identity() - (1.0 - theta.cos()) / t2 * k
        + (theta - theta.sin()) / (t2 * theta) * k * k
}

/// The camera-frame points of `depth`'s valid pixels on a grid of `stride`, from `camera`.
fn grid_points<'a>(
    camera: &'a Camera,
    depth: &'a DepthImage,
    stride: u32,
) -> impl Iterator<Item = Point3<f64>> + 'a {
    let first = stride / 2;
    let step = stride.max(1) as usize;
    (first..depth.height()).step_by(step).flat_map(move |v| {
        (first..depth.width()).step_by(step).filter_map(move |u| {
            let d = depth.depth(u, v)?;
            camera
                .back_project(&Point2::new(f64::from(u), f64::from(v)), f64::from(d))
                .ok()
        })
    })
}

/// Unsigned distance from `p` to the surface of box `b`.
fn box_surface_distance(b: &BackgroundBox, p: &Point3<f64>) -> f64 {
    let (s, c) = b.yaw.sin_cos();
    rotated_box_distance(b, s, c, p)
}

/// `p` in the frame of box `b` (yaw sine `s`, cosine `c`), and by how much each of its
/// coordinates exceeds the box's half extent (negative inside).
fn box_frame(b: &BackgroundBox, s: f64, c: f64, p: &Point3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let d = p - b.center;
    let q = Vector3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z);
    let e = Vector3::new(
        q.x.abs() - b.half.x,
        q.y.abs() - b.half.y,
        q.z.abs() - b.half.z,
    );
    (q, e)
}

/// [`box_surface_distance`] with the yaw's sine `s` and cosine `c` given.
fn rotated_box_distance(b: &BackgroundBox, s: f64, c: f64, p: &Point3<f64>) -> f64 {
    let (q, _) = box_frame(b, s, c, p);
    hct_geom::query::point_box_signed_distance(&q, &b.half).abs()
}

/// Gauss–Newton iterations of a fit that see every grid pixel: the last ones.
const FULL_ITERATIONS: usize = 2;

/// The earlier iterations use every this-many-th grid pixel.
const COARSE_EVERY: usize = 4;

/// Settings of [`refine_pointing`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PointingSettings {
    /// Every `stride`-th pixel in each direction is used.
    pub stride: u32,
    /// Pixels farther than this (or three times their depth noise, whichever is more) from
    /// every static surface at the reported pose are not used, metres.
    pub gate: f64,
    /// Huber threshold, metres: the depth noise near the camera, and the least scale of a
    /// pixel's residual.
    pub huber: f64,
    /// The depth's RMS error per square metre of range, 1/m (a stereo camera's grows as
    /// `Z² s / (f B)`: the D435 at 640×480, `s` = 0.08 px, `f` = 382.6 px, `B` = 0.05 m,
    /// gives 0.0042). Each pixel's residual is scaled by `max(huber, depth_noise · Z²)`,
    /// so a far wall's pixels (15 cm of noise at 6 m) do not outvote the near floor's;
    /// 0 scales every residual by `huber` alone.
    pub depth_noise: f64,
    /// Prior standard deviation of each angle of the correction, radians.
    pub prior: f64,
    /// The largest correction accepted, radians.
    pub max_correction: f64,
    /// Gauss–Newton iterations, at most.
    pub iterations: usize,
    /// The iterations stop after a step shorter than this, radians (1e-7). They converge
    /// linearly, about fourfold per step: on the avoidance cell 1834 of 1993 fits ran all
    /// six, the last steps 1e-5–6e-5 rad. Measured 2026-12-25, 1e-4 instead saved at most
    /// 0.9 ms of perception per cycle (within the machine's noise, `hct avoid`) and left the
    /// paper scenes' pointing medians 0.01° worse (0.073–0.111° → 0.083–0.123°
    /// multi-active, `hct recognise --system multi-active --system single-active`).
    pub tolerance: f64,
    /// The fewest pixels a refinement needs.
    pub min_points: usize,
    /// The smallest eigenvalue of the data's normal matrix per pixel, m² per rad² (below it
    /// an angle is not fixed by what the camera sees).
    pub min_information: f64,
}

impl Default for PointingSettings {
    fn default() -> Self {
        PointingSettings {
            stride: 8,
            gate: 0.12,
            huber: 0.02,
            depth_noise: 0.08 / (382.6 * 0.05),
            prior: 3f64.to_radians(),
            max_correction: 5f64.to_radians(),
            iterations: 6,
            tolerance: 1e-7,
            min_points: 200,
            min_information: 0.01,
        }
    }
}

impl PointingSettings {
    /// Errors on a zero stride or pixel count, or a non-positive or non-finite length or
    /// angle.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, reason: String| Err(HctError::InvalidSetting { name, reason });
        if self.stride == 0 || self.min_points == 0 {
            return bad(
                "pointing.stride",
                "stride and min_points must be > 0".into(),
            );
        }
        for (name, v) in [
            ("pointing.gate", self.gate),
            ("pointing.huber", self.huber),
            ("pointing.prior", self.prior),
            ("pointing.max_correction", self.max_correction),
            ("pointing.min_information", self.min_information),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, format!("must be finite and > 0, got {v}"));
            }
        }
        for (name, v) in [
            ("pointing.depth_noise", self.depth_noise),
            ("pointing.tolerance", self.tolerance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(name, format!("must be finite and >= 0, got {v}"));
            }
        }
        Ok(())
    }
}

/// How a refinement ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PointingStatus {
    /// The corrected camera is returned.
    Refined,
    /// Fewer than `min_points` pixels near the static surfaces.
    TooFewPoints,
    /// The static surfaces in view do not fix all three angles.
    IllConditioned,
    /// The correction came out larger than `max_correction` (a wrong match).
    TooLarge,
    /// The corrected camera fits the static surfaces worse than the reported one.
    Worse,
}

/// A refinement's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct PointingFix {
    /// The camera to use: corrected when [`PointingStatus::Refined`], else the reported one.
    pub camera: Camera,
    /// How it ended.
    pub status: PointingStatus,
    /// The correction, radians (camera-frame rotation vector; zero unless refined).
    pub correction: Vector3<f64>,
    /// Pixels used.
    pub points: usize,
    /// Root-mean-square distance of the used pixels from the static surfaces before and
    /// after, metres.
    pub rms: (f64, f64),
}

/// `reported` rotated about its optical centre by the camera-frame rotation vector `w`.
fn rotated(reported: &Camera, w: &Vector3<f64>) -> Result<Camera> {
    let pose = reported.pose();
    let rot = pose.rotation * UnitQuaternion::from_scaled_axis(*w);
    let mut c = reported.clone();
    c.set_pose(Isometry3::from_parts(pose.translation, rot))?;
    Ok(c)
}

/// Refines `reported`'s orientation against `scene` from `depth` (module docs). Errors on
/// bad settings, a bad scene, or a depth image whose size differs from the camera's.
pub fn refine_pointing(
    reported: &Camera,
    depth: &DepthImage,
    scene: &StaticScene,
    settings: &PointingSettings,
) -> Result<PointingFix> {
    Ok(fit_from(reported, depth, scene, settings, Vector3::zeros())?.0)
}

/// [`refine_pointing`] from the correction `start`, and the length of its first
/// Gauss–Newton step (radians; `+∞` where it took none): near 0 when `start` is already
/// this frame's fit.
fn fit_from(
    reported: &Camera,
    depth: &DepthImage,
    scene: &StaticScene,
    settings: &PointingSettings,
    start: Vector3<f64>,
) -> Result<(PointingFix, f64)> {
    settings.validate()?;
    scene.validate()?;
    let k = reported.intrinsics();
    if depth.width() != k.width || depth.height() != k.height {
        return Err(HctError::DimensionMismatch {
            what: "depth image vs camera intrinsics",
            expected: (k.width * k.height) as usize,
            got: (depth.width() * depth.height()) as usize,
        });
    }
    let mut first = f64::INFINITY;
    let keep = |status, points, rms| PointingFix {
        camera: reported.clone(),
        status,
        correction: Vector3::zeros(),
        points,
        rms,
    };
    // Camera-frame points on the grid with their residual scales, kept where the reported
    // pose puts them near a static surface.
    let scale = |p: &Point3<f64>| settings.huber.max(settings.depth_noise * p.z * p.z);
    let pts: Vec<(Point3<f64>, f64)> = grid_points(reported, depth, settings.stride)
        .map(|p| (p, scale(&p)))
        .filter(|(p, sc)| {
            scene.distance(&reported.camera_to_world(p)) <= settings.gate.max(3.0 * sc)
        })
        .collect();
    let n = pts.len();
    // The scene's boxes with their yaw's sine and cosine, once.
    let boxes: Vec<(BackgroundBox, f64, f64)> = scene
        .boxes
        .iter()
        .map(|b| {
            let (sin, cos) = b.yaw.sin_cos();
            (*b, sin, cos)
        })
        .collect();
    let distance = |p: &Point3<f64>| {
        let mut best = room_distance(&scene.room, p);
        for (b, sin, cos) in &boxes {
            best = best.min(rotated_box_distance(b, *sin, *cos, p));
        }
        best
    };
    // The distance and its world gradient: the nearest surface's.
    let distance_gradient = |p: &Point3<f64>| {
        let mut best = room_distance_gradient(&scene.room, p);
        for (b, sin, cos) in &boxes {
            let d = rotated_box_distance_gradient(b, *sin, *cos, p);
            if d.0 < best.0 {
                best = d;
            }
        }
        best
    };
    let pose = *reported.pose();
    // Camera frame to world at correction `w`, as a matrix and a translation.
    let frame = |w: &Vector3<f64>| {
        let r = (pose.rotation * UnitQuaternion::from_scaled_axis(*w)).to_rotation_matrix();
        (r.into_inner(), pose.translation.vector)
    };
    let residual = |m: &(Matrix3<f64>, Vector3<f64>), p: &Point3<f64>| -> f64 {
        distance(&Point3::from(m.0 * p.coords + m.1))
    };
    // RMS in metres (reported) and of the scaled residuals (the fit's own measure).
    let rms = |w: &Vector3<f64>| {
        let m = frame(w);
        let (mut metres, mut scaled) = (0.0, 0.0);
        for (p, sc) in &pts {
            let r = residual(&m, p);
            metres += r * r;
            scaled += (r / sc).powi(2);
        }
        let k = n.max(1) as f64;
        ((metres / k).sqrt(), (scaled / k).sqrt())
    };
    let (before, before_scaled) = rms(&Vector3::zeros());
    if n < settings.min_points {
        return Ok((
            keep(PointingStatus::TooFewPoints, n, (before, before)),
            first,
        ));
    }
    let prior = 1.0 / (settings.prior * settings.prior);
    let mut w = start;
    let mut info = Matrix3::zeros();
    // All but the last FULL_ITERATIONS on every COARSE_EVERY-th pixel, their sums scaled
    // up to all of them (the prior keeps its weight): the early steps only need to get
    // near, the last ones see every pixel (and give `info`).
    let coarse_until = settings.iterations.saturating_sub(FULL_ITERATIONS);
    let mut iteration = 0;
    while iteration < settings.iterations {
        let coarse = iteration < coarse_until;
        let (every, scale_up) = if coarse {
            (COARSE_EVERY, COARSE_EVERY as f64)
        } else {
            (1, 1.0)
        };
        let mut jtj = Matrix3::zeros();
        let mut jtr = Vector3::zeros();
        let (rot, shift) = frame(&w);
        let jr_t = right_jacobian(&w).transpose();
        // In scaled residuals r/σ, the Huber threshold at 1σ; `info` in metres (the
        // conditioning test's units), the normal equations scaled.
        let mut metric = Matrix3::zeros();
        for (p, sc) in pts.iter().step_by(every) {
            // x(w) = R₀ exp(w) p + t: dx/dw = −R [p]× J_r(w), so the residual's gradient
            // is J_r(w)ᵀ (p × Rᵀ n) with n the nearest surface's normal at x.
            let (r, n) = distance_gradient(&Point3::from(rot * p.coords + shift));
            let g = jr_t * p.coords.cross(&(rot.transpose() * n));
            metric += g * g.transpose();
            let (r, g) = (r / sc, g / *sc);
            let weight = if r.abs() <= 1.0 { 1.0 } else { 1.0 / r.abs() };
            jtj += weight * g * g.transpose();
            jtr += weight * g * r;
        }
        info = metric * scale_up;
        // The prior in scaled residual units: weighted as one pixel at the threshold.
        let a = jtj * scale_up + Matrix3::identity() * prior;
        let b = jtr * scale_up + w * prior;
        let Some(step) = a.lu().solve(&(-b)) else {
            return Ok((
                keep(PointingStatus::IllConditioned, n, (before, before)),
                first,
            ));
        };
        if first.is_infinite() {
            first = step.norm();
        }
        w += step;
        iteration += 1;
        if step.norm() < settings.tolerance {
            if !coarse {
                break;
            }
            // Near enough on the coarse grid: on to the full one.
            iteration = iteration.max(coarse_until);
        }
    }
    if !info.iter().all(|x| x.is_finite()) {
        return Ok((
            keep(PointingStatus::IllConditioned, n, (before, before)),
            first,
        ));
    }
    let least = info.symmetric_eigenvalues().min() / n as f64;
    if !(least.is_finite() && least >= settings.min_information) {
        return Ok((
            keep(PointingStatus::IllConditioned, n, (before, before)),
            first,
        ));
    }
    if w.norm().is_nan() || w.norm() > settings.max_correction {
        return Ok((keep(PointingStatus::TooLarge, n, (before, before)), first));
    }
    let (after, after_scaled) = rms(&w);
    // (A hundredth of a pixel's noise is the fit's own numerical jitter, not a worse fit.)
    if after_scaled.is_nan() || after_scaled > before_scaled + 0.01 {
        // A fit that lays the pixels worse than the encoders did is a wrong match.
        return Ok((keep(PointingStatus::Worse, n, (before, after)), first));
    }
    Ok((
        PointingFix {
            camera: rotated(reported, &w)?,
            status: PointingStatus::Refined,
            correction: w,
            points: n,
            rms: (before, after),
        },
        first,
    ))
}

/// The RMS of the scaled distances (each over its pixel's depth noise, as the fit scales
/// them) from the static surfaces of `depth`'s pixels on a grid of `stride` (those within
/// the fit's gate of a surface) with `camera` as posed, the RMS in metres, and how many
/// pixels there were.
fn fit_quality(
    camera: &Camera,
    depth: &DepthImage,
    scene: &StaticScene,
    stride: u32,
    settings: &PointingSettings,
) -> (f64, f64, usize) {
    let (mut scaled, mut metres, mut n) = (0.0, 0.0, 0usize);
    for p in grid_points(camera, depth, stride) {
        let sc = settings.huber.max(settings.depth_noise * p.z * p.z);
        let r = scene.distance(&camera.camera_to_world(&p));
        if r <= settings.gate.max(3.0 * sc) {
            scaled += (r / sc).powi(2);
            metres += r * r;
            n += 1;
        }
    }
    let k = n.max(1) as f64;
    ((scaled / k).sqrt(), (metres / k).sqrt(), n)
}

/// The longest first Gauss–Newton step from a kept correction, on a grid of twice the
/// stride, under which [`PointingTracker`] reuses it, radians (0.25°: above the step's own
/// noise on that grid, about twice the full fit's 0.055°; below the 1° a servo's move draws).
pub const REUSE_STEP: f64 = 0.25 * std::f64::consts::PI / 180.0;

/// A correction [`PointingTracker`] keeps: the reported pose it was fitted at, the rotation
/// vector, and the sparse grid's RMS with it (of the noise-scaled residuals, and in metres).
type KeptCorrection = (Isometry3<f64>, Vector3<f64>, f64, f64);

/// [`refine_pointing`] for a set of cameras frame after frame: while a camera's reported
/// pose is unchanged and its last correction still lays a sparse grid (4× the stride) of
/// this frame's pixels onto the static surfaces about as well as when it was fitted (the
/// RMS of the residuals scaled by their depth noise at most 1.2× that, plus 0.1: a stale
/// correction a degree off shows on the near surfaces) and one Gauss–Newton step from it
/// on a grid of twice the stride is at most [`REUSE_STEP`] long, the correction is reused; otherwise it is fitted anew. A
/// servo's pointing error changes only when it moves, so a still camera costs a check, not a
/// fit.
#[derive(Debug, Clone)]
pub struct PointingTracker {
    scene: StaticScene,
    settings: PointingSettings,
    /// Per camera, the last correction kept.
    last: Vec<Option<KeptCorrection>>,
}

impl PointingTracker {
    /// A tracker for `scene`. Errors on bad settings or a bad scene.
    pub fn new(scene: StaticScene, settings: PointingSettings) -> Result<Self> {
        settings.validate()?;
        scene.validate()?;
        Ok(PointingTracker {
            scene,
            settings,
            last: Vec::new(),
        })
    }

    /// The camera to use for camera `index` this frame (see the type's docs). Errors as
    /// [`refine_pointing`] does.
    pub fn camera(
        &mut self,
        index: usize,
        reported: &Camera,
        depth: &DepthImage,
    ) -> Result<PointingFix> {
        if self.last.len() <= index {
            self.last.resize(index + 1, None);
        }
        let sparse = self.settings.stride.saturating_mul(4);
        if let Some((pose, w, rms, _)) = self.last[index] {
            if pose == *reported.pose() {
                let camera = rotated(reported, &w)?;
                let (now, now_m, n) =
                    fit_quality(&camera, depth, &self.scene, sparse, &self.settings);
                // One Gauss–Newton step from the kept correction on a grid of twice the
                // stride: a servo that settled elsewhere under the same encoder reading
                // shows as a step towards its new error.
                // (A quarter of the pixels: the prior's weight a quarter too, σ twice.)
                let probe = PointingSettings {
                    stride: self.settings.stride.saturating_mul(2),
                    iterations: 1,
                    min_points: self.settings.min_points.div_ceil(4),
                    prior: 2.0 * self.settings.prior,
                    ..self.settings
                };
                let settled = n * 16 >= self.settings.min_points
                    && now <= 1.2 * rms + 0.1
                    && fit_from(reported, depth, &self.scene, &probe, w)?.1 <= REUSE_STEP;
                if settled {
                    return Ok(PointingFix {
                        camera,
                        status: PointingStatus::Refined,
                        correction: w,
                        points: n,
                        rms: (now_m, now_m),
                    });
                }
            }
        }
        let fix = refine_pointing(reported, depth, &self.scene, &self.settings)?;
        if fix.status == PointingStatus::Refined {
            let (rms, rms_m, _) =
                fit_quality(&fix.camera, depth, &self.scene, sparse, &self.settings);
            self.last[index] = Some((*reported.pose(), fix.correction, rms, rms_m));
            return Ok(fix);
        }
        // Not refined this frame (the person hides the static surfaces, say): a camera that
        // has not moved keeps its last correction, reported as such.
        match self.last[index] {
            Some((pose, w, _, rms_m)) if pose == *reported.pose() => Ok(PointingFix {
                camera: rotated(reported, &w)?,
                status: PointingStatus::Refined,
                correction: w,
                points: fix.points,
                rms: (rms_m, rms_m),
            }),
            _ => {
                self.last[index] = None;
                Ok(fix)
            }
        }
    }
}

/// A [`PointingTracker`] as the keypoint pipeline's pose stage ([`ViewPose`]): the cameras
/// it is told to refine get the tracker's camera when it refined one; every other camera,
/// and one whose refinement failed or was not [`PointingStatus::Refined`], keeps its
/// reported pose.
#[derive(Debug, Clone)]
pub struct PointingRefinement {
    /// The tracker.
    pub tracker: PointingTracker,
    /// Per camera, whether it is refined (one past the list's end is not): a servo's
    /// pointing drifts, a calibrated fixed camera's need not.
    pub refine: Vec<bool>,
    /// Per camera, the last frame's outcome (`None`: not refined).
    pub outcomes: Vec<Option<Result<PointingFix>>>,
}

impl PointingRefinement {
    /// Refines the cameras `refine` marks with `tracker`.
    pub fn new(tracker: PointingTracker, refine: Vec<bool>) -> Self {
        PointingRefinement {
            tracker,
            refine,
            outcomes: Vec::new(),
        }
    }

    /// Camera `index`'s fix of the last frame, when it was refined.
    pub fn refined(&self, index: usize) -> Option<&PointingFix> {
        match self.outcomes.get(index) {
            Some(Some(Ok(fix))) if fix.status == PointingStatus::Refined => Some(fix),
            _ => None,
        }
    }
}

impl ViewPose for PointingRefinement {
    fn cameras(&mut self, frames: &[RgbdFrame]) -> Vec<Option<Camera>> {
        self.outcomes = frames
            .iter()
            .enumerate()
            .map(|(i, f)| {
                self.refine
                    .get(i)
                    .copied()
                    .unwrap_or(false)
                    .then(|| self.tracker.camera(i, &f.camera, &f.depth))
            })
            .collect();
        (0..frames.len())
            .map(|i| self.refined(i).map(|fix| fix.camera.clone()))
            .collect()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::camera::Intrinsics;

    /// A corner of a room with a table: depth rendered by ray casting the static scene.
    fn render(camera: &Camera, scene: &StaticScene) -> DepthImage {
        let k = camera.intrinsics();
        let mut data = vec![0f32; (k.width * k.height) as usize];
        for v in 0..k.height {
            for u in 0..k.width {
                let p1 = camera
                    .back_project_world(&Point2::new(f64::from(u), f64::from(v)), 1.0)
                    .unwrap();
                let o = camera.center();
                let dir = p1 - o;
                // March to the first surface (sphere tracing on the unsigned distance).
                let mut t = 0.05;
                let mut hit = None;
                for _ in 0..400 {
                    let p = o + dir * t;
                    let d = scene.distance(&p);
                    if d < 1e-5 {
                        hit = Some(t);
                        break;
                    }
                    t += d.max(1e-5);
                    if t > 20.0 {
                        break;
                    }
                }
                if let Some(t) = hit {
                    data[(v * k.width + u) as usize] = t as f32;
                }
            }
        }
        DepthImage::new(k.width, k.height, data).unwrap()
    }

    fn scene() -> StaticScene {
        StaticScene {
            room: Some((Point3::new(-2.0, -2.5, 0.0), Point3::new(3.0, 2.5, 3.0))),
            boxes: vec![BackgroundBox {
                center: Point3::new(1.0, 0.0, 0.37),
                half: Vector3::new(0.4, 0.6, 0.37),
                yaw: 0.2,
            }],
        }
    }

    fn camera(w: Vector3<f64>) -> Camera {
        let k = Intrinsics::new(160.0, 160.0, 79.5, 59.5, 160, 120).unwrap();
        let c = Camera::look_at(
            k,
            Point3::new(-1.5, 1.8, 1.8),
            Point3::new(1.0, 0.0, 0.7),
            Vector3::z(),
        )
        .unwrap();
        rotated(&c, &w).unwrap()
    }

    /// A distance of the static scene at a point.
    type Field = fn(&StaticScene, &Point3<f64>) -> f64;

    #[test]
    fn the_analytic_gradients_match_finite_differences() {
        // The room and the yawed table, at points around and inside both: the gradient
        // the fit uses against central differences, away from the distance's kinks (where
        // two surfaces are equally near, the difference quotients of two steps disagree).
        let scene = scene();
        let b = scene.boxes[0];
        let (s, c) = b.yaw.sin_cos();
        let mut rng = crate::rng::SplitMix64::new(7);
        let mut checked = 0;
        let mut inside_box = 0;
        for i in 0..2000 {
            let p = if i % 4 == 0 {
                // Inside the table (its local frame, turned by the yaw).
                let l = Vector3::new(
                    b.half.x * (2.0 * rng.uniform() - 1.0),
                    b.half.y * (2.0 * rng.uniform() - 1.0),
                    b.half.z * (2.0 * rng.uniform() - 1.0),
                );
                b.center + Vector3::new(c * l.x - s * l.y, s * l.x + c * l.y, l.z)
            } else {
                Point3::new(
                    -2.2 + 5.4 * rng.uniform(),
                    -2.7 + 5.4 * rng.uniform(),
                    -0.2 + 3.4 * rng.uniform(),
                )
            };
            let fields: [(f64, Vector3<f64>, Field); 2] = [
                {
                    let (d, g) = room_distance_gradient(&scene.room, &p);
                    (d, g, |sc, q| room_distance(&sc.room, q))
                },
                {
                    let (d, g) = rotated_box_distance_gradient(&b, s, c, &p);
                    (d, g, |sc, q| box_surface_distance(&sc.boxes[0], q))
                },
            ];
            for (d, g, f) in fields {
                assert!((d - f(&scene, &p)).abs() < 1e-12);
                let fd = |h: f64| {
                    Vector3::from_fn(|a, _| {
                        let mut e = Vector3::zeros();
                        e[a] = h;
                        (f(&scene, &(p + e)) - f(&scene, &(p - e))) / (2.0 * h)
                    })
                };
                let (g1, g2) = (fd(1e-6), fd(1e-4));
                if (g1 - g2).norm() > 1e-6 {
                    continue; // a kink within 0.1 mm
                }
                assert!((g - g1).norm() < 1e-5, "{p}: {g} vs {g1}");
                checked += 1;
                inside_box += usize::from(i % 4 == 0);
            }
        }
        assert!(checked > 3000, "{checked}");
        assert!(inside_box > 700, "{inside_box}");
    }

    #[test]
    fn the_residual_gradient_matches_finite_differences_in_the_correction() {
        // `d(R₀ exp(ω) p + t)` against `ω`, at corrections away from 0, for pixels of a
        // camera looking at the room and the table: `J_r(ω)ᵀ (p × Rᵀ n)` as the fit forms it.
        let scene = scene();
        let cam = camera(Vector3::zeros());
        let pose = *cam.pose();
        let field = |x: &Point3<f64>| {
            let mut best = room_distance_gradient(&scene.room, x);
            for b in &scene.boxes {
                let (s, c) = b.yaw.sin_cos();
                let d = rotated_box_distance_gradient(b, s, c, x);
                if d.0 < best.0 {
                    best = d;
                }
            }
            best
        };
        let frame = |w: &Vector3<f64>| {
            (pose.rotation * UnitQuaternion::from_scaled_axis(*w)).to_rotation_matrix()
        };
        let at = |w: &Vector3<f64>, p: &Point3<f64>| {
            field(&Point3::from(frame(w) * p.coords + pose.translation.vector))
        };
        let mut rng = crate::rng::SplitMix64::new(5);
        let mut checked = 0;
        for _ in 0..400 {
            let w = Vector3::from_fn(|_, _| 0.08 * (rng.uniform() - 0.5));
            let p = Point3::new(
                2.0 * (rng.uniform() - 0.5),
                1.5 * (rng.uniform() - 0.5),
                1.0 + 4.0 * rng.uniform(),
            );
            let (_, n) = at(&w, &p);
            let g = right_jacobian(&w).transpose() * p.coords.cross(&(frame(&w).transpose() * n));
            let fd = |h: f64| {
                Vector3::from_fn(|a, _| {
                    let mut e = Vector3::zeros();
                    e[a] = h;
                    (at(&(w + e), &p).0 - at(&(w - e), &p).0) / (2.0 * h)
                })
            };
            let (g1, g2) = (fd(1e-7), fd(1e-5));
            if (g1 - g2).norm() > 1e-5 * (1.0 + g1.norm()) {
                continue; // a kink nearby
            }
            assert!(
                (g - g1).norm() < 1e-5 * (1.0 + g1.norm()),
                "{w} {p}: {g} vs {g1}"
            );
            checked += 1;
        }
        assert!(checked > 300, "{checked}");
    }

    #[test]
    fn the_right_jacobian_linearises_the_exponential() {
        let mut rng = crate::rng::SplitMix64::new(3);
        for _ in 0..200 {
            let w = Vector3::from_fn(|_, _| 0.2 * (rng.uniform() - 0.5));
            let d = Vector3::from_fn(|_, _| 1e-4 * (rng.uniform() - 0.5));
            let exact = UnitQuaternion::from_scaled_axis(w + d);
            let linear = UnitQuaternion::from_scaled_axis(w)
                * UnitQuaternion::from_scaled_axis(right_jacobian(&w) * d);
            // Second order in |d| (1e-8); without J_r the error is |w||d|/2 (1e-5).
            assert!(
                exact.angle_to(&linear) < 1e-7,
                "{}",
                exact.angle_to(&linear)
            );
        }
    }

    #[test]
    fn a_pointing_error_is_recovered_from_the_room_and_the_table() {
        let scene = scene();
        let settings = PointingSettings {
            stride: 4,
            ..Default::default()
        };
        for err in [
            Vector3::new(0.015, -0.01, 0.0),
            Vector3::new(-0.02, 0.005, 0.01),
            Vector3::new(0.0, 0.0, 0.0),
        ] {
            let actual = camera(err);
            let depth = render(&actual, &scene);
            let reported = camera(Vector3::zeros());
            let fix = refine_pointing(&reported, &depth, &scene, &settings).unwrap();
            assert_eq!(fix.status, PointingStatus::Refined, "{fix:?}");
            let off = (fix.camera.pose().rotation.inverse() * actual.pose().rotation).angle();
            assert!(
                off < 0.1f64.to_radians(),
                "error {err:?}: left {:.3}°",
                off.to_degrees()
            );
            assert!(fix.rms.1 <= fix.rms.0 + 1e-4, "{:?}", fix.rms);
        }
    }

    /// A larger room seen towards its far corner (3–7 m) by a camera pointing `err` off
    /// the reported pose, depth with a stereo camera's error σ = k Z² (k of the D435 at
    /// 640×480, seeded): (scene, reported, actual, depth).
    fn far_view(
        err: Vector3<f64>,
        rng: &mut crate::rng::SplitMix64,
    ) -> (StaticScene, Camera, Camera, DepthImage) {
        let scene = StaticScene {
            room: Some((Point3::new(-2.0, -3.0, 0.0), Point3::new(5.0, 3.0, 3.0))),
            boxes: scene().boxes,
        };
        let k = Intrinsics::new(160.0, 160.0, 79.5, 59.5, 160, 120).unwrap();
        let look = |w: Vector3<f64>| {
            let c = Camera::look_at(
                k,
                Point3::new(-1.5, 1.8, 1.8),
                Point3::new(3.0, -1.0, 0.6),
                Vector3::z(),
            )
            .unwrap();
            rotated(&c, &w).unwrap()
        };
        let actual = look(err);
        let noise = PointingSettings::default().depth_noise as f32;
        let noisy: Vec<f32> = render(&actual, &scene)
            .data()
            .iter()
            .map(|&z| {
                let n = rng.normal() as f32;
                if z > 0.0 {
                    z + z * z * noise * n
                } else {
                    0.0
                }
            })
            .collect();
        let depth = DepthImage::new(k.width, k.height, noisy).unwrap();
        (scene, look(Vector3::zeros()), actual, depth)
    }

    fn left_deg(fix: &PointingFix, actual: &Camera) -> f64 {
        (fix.camera.pose().rotation.inverse() * actual.pose().rotation)
            .angle()
            .to_degrees()
    }

    #[test]
    fn residuals_scaled_by_the_depth_noise_keep_far_walls_from_biasing_the_fit() {
        // Scaled residuals recover the pointing where unscaled ones are pulled by the far
        // walls' noise.
        let settings = PointingSettings {
            stride: 2,
            ..Default::default()
        };
        let unscaled = PointingSettings {
            depth_noise: 0.0,
            ..settings
        };
        let mut rng = crate::rng::SplitMix64::new(3);
        let (mut left, mut left_unscaled) = (0.0f64, 0.0f64);
        for err in [
            Vector3::new(0.02, -0.015, 0.005),
            Vector3::new(-0.015, 0.02, -0.01),
        ] {
            let (scene, reported, actual, depth) = far_view(err, &mut rng);
            let off = |s: &PointingSettings| {
                left_deg(
                    &refine_pointing(&reported, &depth, &scene, s).unwrap(),
                    &actual,
                )
            };
            left = left.max(off(&settings));
            left_unscaled = left_unscaled.max(off(&unscaled));
        }
        assert!(
            left < 0.15,
            "scaled: {left:.3}° left (unscaled {left_unscaled:.3}°)"
        );
        assert!(
            left <= left_unscaled,
            "scaled {left:.3}°, unscaled {left_unscaled:.3}°"
        );
        let bad = PointingSettings {
            depth_noise: -1.0,
            ..settings
        };
        assert!(bad.validate().is_err());
        for tolerance in [-1e-4, f64::NAN] {
            assert!(PointingSettings {
                tolerance,
                ..settings
            }
            .validate()
            .is_err());
        }
    }

    #[test]
    fn the_tracker_notices_a_new_error_under_the_same_encoder_reading_in_noisy_depth() {
        // The servo moved by less than an encoder step and settled 0.6° elsewhere: the
        // reported pose is the same, the kept correction is stale.
        let settings = PointingSettings {
            stride: 2,
            ..Default::default()
        };
        let mut rng = crate::rng::SplitMix64::new(5);
        let (scene, reported, first, depth) = far_view(Vector3::new(0.02, -0.01, 0.0), &mut rng);
        let mut tracker = PointingTracker::new(scene, settings).unwrap();
        let a = tracker.camera(0, &reported, &depth).unwrap();
        assert!(left_deg(&a, &first) < 0.15);
        let (_, again, second, depth) = far_view(Vector3::new(0.012, -0.004, 0.0), &mut rng);
        assert_eq!(again.pose(), reported.pose());
        let b = tracker.camera(0, &reported, &depth).unwrap();
        assert!(
            left_deg(&b, &second) < 0.15,
            "left {:.3}° of the new error (the kept correction is {:.3}° off)",
            left_deg(&b, &second),
            left_deg(&a, &second)
        );
    }

    #[test]
    fn the_tracker_reuses_a_correction_until_the_pointing_changes() {
        let scene = scene();
        let settings = PointingSettings {
            stride: 4,
            ..Default::default()
        };
        let mut tracker = PointingTracker::new(scene.clone(), settings).unwrap();
        let reported = camera(Vector3::zeros());
        let first = camera(Vector3::new(0.015, -0.01, 0.0));
        let depth = render(&first, &scene);
        let a = tracker.camera(0, &reported, &depth).unwrap();
        let b = tracker.camera(0, &reported, &depth).unwrap();
        assert_eq!(a.status, PointingStatus::Refined);
        assert_eq!(b.correction, a.correction, "reused");
        // The servo settled elsewhere with the encoders unchanged: fitted anew.
        let second = camera(Vector3::new(-0.012, 0.008, 0.0));
        let depth = render(&second, &scene);
        let c = tracker.camera(0, &reported, &depth).unwrap();
        assert_ne!(c.correction, a.correction);
        let off = (c.camera.pose().rotation.inverse() * second.pose().rotation).angle();
        assert!(off < 0.1f64.to_radians(), "{:.3}°", off.to_degrees());
        // The static surfaces hidden (no depth), the camera still: the last correction holds.
        let k = reported.intrinsics();
        let blank = DepthImage::filled(k.width, k.height, 0.0).unwrap();
        let d = tracker.camera(0, &reported, &blank).unwrap();
        assert_eq!(d.status, PointingStatus::Refined);
        assert_eq!(d.correction, c.correction);
        // Moved (another reported pose) with nothing to fit: the reported camera.
        let moved = camera(Vector3::new(0.2, 0.0, 0.0));
        let e = tracker.camera(0, &moved, &blank).unwrap();
        assert_eq!(e.status, PointingStatus::TooFewPoints);
        assert_eq!(e.camera, moved);
    }

    #[test]
    fn a_blank_wall_or_nothing_in_view_keeps_the_reported_camera() {
        let reported = camera(Vector3::zeros());
        let k = reported.intrinsics();
        let empty = DepthImage::filled(k.width, k.height, 0.0).unwrap();
        let fix = refine_pointing(&reported, &empty, &scene(), &Default::default()).unwrap();
        assert_eq!(fix.status, PointingStatus::TooFewPoints);
        assert_eq!(fix.camera, reported);
        // One plane in view (only the floor): yaw about its normal is not fixed.
        let floor = StaticScene {
            room: None,
            boxes: vec![BackgroundBox {
                center: Point3::new(0.0, 0.0, -0.5),
                half: Vector3::new(20.0, 20.0, 0.5),
                yaw: 0.0,
            }],
        };
        let depth = render(&camera(Vector3::new(0.01, 0.0, 0.0)), &floor);
        let fix = refine_pointing(&reported, &depth, &floor, &Default::default()).unwrap();
        assert_eq!(fix.status, PointingStatus::IllConditioned, "{fix:?}");
        // Bad input.
        let small = DepthImage::filled(4, 4, 1.0).unwrap();
        assert!(refine_pointing(&reported, &small, &scene(), &Default::default()).is_err());
        let bad = PointingSettings {
            stride: 0,
            ..Default::default()
        };
        assert!(refine_pointing(&reported, &empty, &scene(), &bad).is_err());
        let inverted = StaticScene {
            room: Some((Point3::new(1.0, 0.0, 0.0), Point3::new(0.0, 1.0, 1.0))),
            boxes: Vec::new(),
        };
        assert!(refine_pointing(&reported, &empty, &inverted, &Default::default()).is_err());
    }

    #[test]
    fn the_refinement_stage_places_only_the_cameras_it_refines() {
        use crate::keypoints::estimator::{KeypointOutput, ViewPose};
        use crate::keypoints::heatmap::{Detections2D, Keypoint2D};
        let scene = scene();
        let settings = PointingSettings {
            stride: 4,
            ..Default::default()
        };
        let reported = camera(Vector3::zeros());
        let actual = camera(Vector3::new(0.015, -0.01, 0.0));
        let k = reported.intrinsics();
        let frame = |depth: DepthImage| RgbdFrame {
            camera: reported.clone(),
            color: None,
            depth,
            timestamp: 0.0,
        };
        let seen = render(&actual, &scene);
        let frames = [
            frame(seen.clone()),                                        // refined
            frame(seen.clone()),                                        // not asked to
            frame(DepthImage::filled(k.width, k.height, 0.0).unwrap()), // nothing to fit
            frame(DepthImage::filled(4, 4, 1.0).unwrap()),              // bad depth: an Err
            frame(seen),                                                // past the list
        ];
        let mut stage = PointingRefinement::new(
            PointingTracker::new(scene, settings).unwrap(),
            vec![true, false, true, true],
        );
        let cameras = stage.cameras(&frames);
        assert_eq!(cameras.len(), 5);
        let fixed = cameras[0].as_ref().expect("camera 0 refined");
        let off = (fixed.pose().rotation.inverse() * actual.pose().rotation).angle();
        assert!(off < 0.1f64.to_radians(), "{:.3}°", off.to_degrees());
        assert!(cameras[1..].iter().all(Option::is_none));
        assert!(stage.outcomes[1].is_none() && stage.outcomes[4].is_none());
        assert!(matches!(
            &stage.outcomes[2],
            Some(Ok(PointingFix {
                status: PointingStatus::TooFewPoints,
                ..
            }))
        ));
        assert!(matches!(stage.outcomes[3], Some(Err(_))));
        assert_eq!(stage.refined(0).map(|f| &f.camera), Some(fixed));
        assert!(stage.refined(2).is_none() && stage.refined(9).is_none());
        // The views the estimator gets: camera 0 from the fix, the rest as reported.
        let none = Detections2D::new(
            [Keypoint2D {
                pixel: nalgebra::Point2::new(0.0, 0.0),
                confidence: 0.0,
            }; crate::body::Keypoint::COUNT],
        )
        .unwrap();
        let estimator = crate::keypoints::estimator::KeypointEstimator::paper(5).unwrap();
        let mut out_cameras = cameras.clone();
        out_cameras.truncate(1);
        let out = KeypointOutput {
            detections: vec![none.clone(); 5],
            cameras: out_cameras,
            keypoints: {
                // Any frame will do for the keypoints (nothing detected): five of the
                // right size.
                let good: Vec<RgbdFrame> = (0..5).map(|_| frames[0].clone()).collect();
                let d = vec![none; 5];
                let mut e = estimator;
                e.estimate(&crate::keypoints::estimator::camera_views(&good, &d))
                    .unwrap()
            },
            detector_seconds: 0.0,
        };
        let views = out.views(&frames);
        assert_eq!(views.len(), 5);
        assert_eq!(views[0].camera, fixed);
        assert!(views[1..].iter().all(|v| *v.camera == reported));
        // No stage, or the reported poses: nothing replaced.
        assert!(None::<PointingRefinement>.cameras(&frames).is_empty());
    }
}
