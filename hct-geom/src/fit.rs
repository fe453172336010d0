//! The tightest-we-can bounding capsule of a point set (a collision mesh's vertices).
//!
//! Containment argument: a capsule is convex, and a triangle mesh's surface lies in the convex
//! hull of its vertices, so a capsule that contains every vertex contains the whole mesh.
//! [`fit_capsule`] enforces vertex containment by a final exact check, not by construction
//! alone, so rounding cannot break it.

use nalgebra::{Point2, Point3, SymmetricEigen, Vector3};

use crate::error::{ensure_finite, HctError, Result};
use crate::shape::Capsule;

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
/// `capsule_along`. Every point is finally checked against the result and the radius grown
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
    let mut rng = crate::rng::SplitMix64::new(0x5EED);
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
    use crate::rng::SplitMix64;
    use nalgebra::Isometry3;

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
