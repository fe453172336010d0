//! Convex primitives for robot envelopes: capsules, and the tightest-we-can bounding capsule
//! of a point set (a collision mesh's vertices).
//!
//! Containment argument: a capsule is convex, and a triangle mesh's surface lies in the convex
//! hull of its vertices, so a capsule that contains every vertex contains the whole mesh.
//! [`fit_capsule`] enforces vertex containment by a final exact check, not by construction
//! alone, so rounding cannot break it.

use nalgebra::{Isometry3, Point2, Point3, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{ensure_finite, HctError, Result};

/// Distance between segments `p1 q1` and `p2 q2` (Ericson, *Real-Time Collision Detection*
/// §5.1.9).
pub fn segment_segment_distance(
    p1: &Point3<f64>,
    q1: &Point3<f64>,
    p2: &Point3<f64>,
    q2: &Point3<f64>,
) -> f64 {
    let (d1, d2, r) = (q1 - p1, q2 - p2, p1 - p2);
    let (a, e, f) = (d1.norm_squared(), d2.norm_squared(), d2.dot(&r));
    let eps = 1e-18;
    let (s, t);
    if a <= eps && e <= eps {
        return r.norm();
    }
    if a <= eps {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(&r);
        if e <= eps {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > eps * a * e {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    ((p1 + d1 * s) - (p2 + d2 * t)).norm()
}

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

    /// Distance between the two capsules' surfaces (negative when they overlap: minus the
    /// penetration depth along the axes' closest points).
    pub fn distance(&self, other: &Capsule) -> f64 {
        segment_segment_distance(&self.a, &self.b, &other.a, &other.b) - self.radius - other.radius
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

/// The smallest circle containing `pts` (Welzl's algorithm, iterative, with a fixed
/// deterministic order); returns centre and radius. `pts` must be non-empty.
fn min_enclosing_circle(pts: &[Point2<f64>]) -> (Point2<f64>, f64) {
    let circle2 = |a: &Point2<f64>, b: &Point2<f64>| (nalgebra::center(a, b), 0.5 * (a - b).norm());
    let circle3 = |a: &Point2<f64>, b: &Point2<f64>, c: &Point2<f64>| {
        let (bx, by) = (b.x - a.x, b.y - a.y);
        let (cx, cy) = (c.x - a.x, c.y - a.y);
        let d = 2.0 * (bx * cy - by * cx);
        if d.abs() < 1e-18 {
            // Collinear: the circle over the farthest pair.
            let cands = [circle2(a, b), circle2(a, c), circle2(b, c)];
            return cands
                .into_iter()
                .fold((*a, -1.0), |best, c| if c.1 > best.1 { c } else { best });
        }
        let ux = (cy * (bx * bx + by * by) - by * (cx * cx + cy * cy)) / d;
        let uy = (bx * (cx * cx + cy * cy) - cx * (bx * bx + by * by)) / d;
        let centre = Point2::new(a.x + ux, a.y + uy);
        (centre, ux.hypot(uy))
    };
    let inside =
        |c: &(Point2<f64>, f64), p: &Point2<f64>| (p - c.0).norm() <= c.1 * (1.0 + 1e-12) + 1e-15;
    let mut c = (pts[0], 0.0);
    for i in 1..pts.len() {
        if inside(&c, &pts[i]) {
            continue;
        }
        c = (pts[i], 0.0);
        for j in 0..i {
            if inside(&c, &pts[j]) {
                continue;
            }
            c = circle2(&pts[i], &pts[j]);
            for k in 0..j {
                if !inside(&c, &pts[k]) {
                    c = circle3(&pts[i], &pts[j], &pts[k]);
                }
            }
        }
    }
    c
}

/// The least-volume capsule around `points` whose axis has direction `u`: the axis line
/// passes through the centre of the smallest circle around the points' projections on the
/// plane normal to `u`; the radius is scanned from that circle's up to 1.6×.
fn capsule_along(
    points: &[Point3<f64>],
    proj_buf: &mut Vec<Point2<f64>>,
    u: &Vector3<f64>,
) -> Capsule {
    let helper = if u.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = u.cross(&helper).normalize();
    let e2 = u.cross(&e1);
    proj_buf.clear();
    proj_buf.extend(
        points
            .iter()
            .map(|p| Point2::new(p.coords.dot(&e1), p.coords.dot(&e2))),
    );
    let (c2, _) = min_enclosing_circle(proj_buf);
    let origin = e1 * c2.x + e2 * c2.y;
    let tr: Vec<(f64, f64)> = points
        .iter()
        .map(|p| {
            let d = p.coords - origin;
            let t = d.dot(u);
            (t, (d - u * t).norm())
        })
        .collect();
    let r0 = tr.iter().map(|x| x.1).fold(0.0, f64::max);
    let mut best: Option<Capsule> = None;
    for step in 0..=30 {
        let r = r0 * (1.0 + 0.02 * f64::from(step)) + 1e-9;
        let mut hi = f64::NEG_INFINITY;
        let mut lo = f64::INFINITY;
        for &(t, rho) in &tr {
            let s = (r * r - rho * rho).max(0.0).sqrt();
            hi = hi.max(t - s);
            lo = lo.min(t + s);
        }
        let (ta, tb) = if lo <= hi {
            (lo, hi)
        } else {
            (0.5 * (lo + hi), 0.5 * (lo + hi))
        };
        let cap = Capsule {
            a: Point3::from(origin + u * ta),
            b: Point3::from(origin + u * tb),
            radius: r,
        };
        if best.is_none_or(|b| cap.volume() < b.volume()) {
            best = Some(cap);
        }
    }
    // r0 is finite for finite points, so the scan produced a capsule.
    best.unwrap_or(Capsule {
        a: Point3::from(origin),
        b: Point3::from(origin),
        radius: r0,
    })
}

/// A bounding capsule of `points`, as tight as this method gets: start from each of the three
/// principal axes, refine the best axis by a pattern search over directions (steps from 0.1
/// down to 0.0005 rad), and for each direction take the least-volume capsule of
/// [`capsule_along`]. Every point is finally checked against the result and the radius grown
/// by the largest excess, so containment is exact, not just intended.
///
/// Errors on an empty or non-finite point set.
pub fn fit_capsule(points: &[Point3<f64>]) -> Result<Capsule> {
    if points.is_empty() {
        return Err(HctError::Empty {
            what: "point set to envelope",
        });
    }
    for p in points {
        ensure_finite("point to envelope", p.coords.as_slice())?;
    }
    // Welzl's bound is for a random order: shuffle (seeded, so the fit is reproducible).
    let mut pts = points.to_vec();
    let mut rng = crate::synth::SplitMix64::new(0x5EED);
    for i in (1..pts.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        pts.swap(i, j);
    }
    let n = pts.len() as f64;
    let mean = pts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let cov = pts.iter().fold(nalgebra::Matrix3::zeros(), |a, p| {
        let d = p.coords - mean;
        a + d * d.transpose()
    }) / n;
    let eig = SymmetricEigen::new(cov);
    let mut buf = Vec::with_capacity(pts.len());
    let mut best_u = Vector3::z();
    let mut best = capsule_along(&pts, &mut buf, &best_u);
    for k in 0..3 {
        let u = eig.eigenvectors.column(k).into_owned();
        if u.norm() < 0.5 {
            continue;
        }
        let u = u.normalize();
        let cap = capsule_along(&pts, &mut buf, &u);
        if cap.volume() < best.volume() {
            best = cap;
            best_u = u;
        }
    }
    let mut step: f64 = 0.1;
    while step > 0.0005 {
        let mut improved = false;
        let helper = if best_u.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let e1 = best_u.cross(&helper).normalize();
        let e2 = best_u.cross(&e1);
        for dir in [e1, -e1, e2, -e2] {
            let u = (best_u * step.cos() + dir * step.sin()).normalize();
            let cap = capsule_along(&pts, &mut buf, &u);
            if cap.volume() < best.volume() * (1.0 - 1e-9) {
                best = cap;
                best_u = u;
                improved = true;
                break;
            }
        }
        if !improved {
            step *= 0.5;
        }
    }
    let mut cap = best;
    let excess = points
        .iter()
        .map(|p| cap.signed_distance(p))
        .fold(f64::NEG_INFINITY, f64::max);
    if excess > 0.0 {
        cap.radius += excess * (1.0 + 1e-12) + 1e-12;
    }
    Ok(cap)
}

/// Up to `max_pieces` capsules whose union contains the triangle mesh `(vertices,
/// triangles)`: triangles are split into `k` groups by where their centroids fall along the
/// single fitted capsule's axis, one capsule is fitted ([`fit_capsule`]) to the vertices of
/// each group's triangles, and the `k` with the least total volume wins. (Slicing along the
/// other principal axes was tried and gained nothing on the UR5 and Panda meshes.) Each triangle lies in the convex
/// hull of its own vertices, hence in its group's capsule, so the union contains the mesh.
///
/// Errors on an empty mesh, a bad index or non-finite vertices.
pub fn fit_capsules(
    vertices: &[Point3<f64>],
    triangles: &[[u32; 3]],
    max_pieces: usize,
) -> Result<Vec<Capsule>> {
    if triangles.is_empty() {
        return Err(HctError::Empty {
            what: "mesh to envelope",
        });
    }
    if triangles
        .iter()
        .flatten()
        .any(|&i| i as usize >= vertices.len())
    {
        return Err(HctError::DimensionMismatch {
            what: "mesh triangle index",
            expected: vertices.len(),
            got: triangles
                .iter()
                .flatten()
                .map(|&i| i as usize + 1)
                .max()
                .unwrap_or(0),
        });
    }
    let single = fit_capsule(vertices)?;
    let mut best = vec![single];
    let mut best_volume = single.volume();
    let axis = single.b - single.a;
    if axis.norm() < 1e-12 {
        return Ok(best);
    }
    let axis = axis.normalize();
    let t: Vec<f64> = triangles
        .iter()
        .map(|tri| {
            tri.iter()
                .map(|&i| vertices[i as usize].coords.dot(&axis))
                .sum::<f64>()
                / 3.0
        })
        .collect();
    let (lo, hi) = t
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    for k in 2..=max_pieces.max(1) {
        let mut groups: Vec<Vec<u32>> = vec![Vec::new(); k];
        for (tri, &ti) in triangles.iter().zip(&t) {
            let g = (((ti - lo) / (hi - lo).max(1e-12)) * k as f64)
                .floor()
                .clamp(0.0, (k - 1) as f64) as usize;
            groups[g].extend_from_slice(tri);
        }
        let mut caps = Vec::with_capacity(k);
        for g in &mut groups {
            if g.is_empty() {
                continue;
            }
            // Shared vertices once each.
            g.sort_unstable();
            g.dedup();
            let pts: Vec<_> = g.iter().map(|&i| vertices[i as usize]).collect();
            caps.push(fit_capsule(&pts)?);
        }
        let volume: f64 = caps.iter().map(Capsule::volume).sum();
        if volume < best_volume {
            best_volume = volume;
            best = caps;
        }
    }
    Ok(best)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::SplitMix64;

    #[test]
    fn fitted_capsule_contains_and_is_tight_for_a_cylinder() {
        let mut rng = SplitMix64::new(3);
        let pts: Vec<_> = (0..2000)
            .map(|_| {
                let a = rng.range(0.0, std::f64::consts::TAU);
                Point3::new(0.05 * a.cos() + 0.3, 0.05 * a.sin(), rng.range(-0.2, 0.2))
            })
            .collect();
        let c = fit_capsule(&pts).unwrap();
        assert!(pts.iter().all(|p| c.contains(p)));
        assert!(c.radius < 0.0505 && c.radius >= 0.05, "{c:?}");
        assert!((c.a - c.b).norm() < 0.4 + 1e-9);
    }

    #[test]
    fn box_capsule_contains_corners() {
        let pose = Isometry3::new(Vector3::new(0.1, 0.2, 0.3), Vector3::new(0.3, -0.2, 0.5));
        let half = Vector3::new(0.05, 0.2, 0.03);
        let c = Capsule::enclosing_box(&pose, &half).unwrap();
        for sx in [-1.0, 1.0] {
            for sy in [-1.0, 1.0] {
                for sz in [-1.0, 1.0] {
                    let p = pose * Point3::new(sx * half.x, sy * half.y, sz * half.z);
                    assert!(c.signed_distance(&p) <= 1e-12);
                }
            }
        }
    }

    #[test]
    fn bad_inputs() {
        assert!(fit_capsule(&[]).is_err());
        assert!(fit_capsule(&[Point3::new(f64::NAN, 0.0, 0.0)]).is_err());
        assert!(Capsule::new(Point3::origin(), Point3::origin(), -1.0).is_err());
        let single = fit_capsule(&[Point3::new(1.0, 2.0, 3.0)]).unwrap();
        assert!(single.contains(&Point3::new(1.0, 2.0, 3.0)));
    }
}
