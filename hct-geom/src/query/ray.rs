//! Ray queries: the first hit of a ray from the origin with a capped cylinder.

use nalgebra::Vector3;

use crate::shape::Cylinder;

/// The least `t > 0` at which the ray `t·d` from the origin meets the solid capped cylinder
/// `c` (it spans `c.base + s·c.axis`, `s ∈ [0, c.length]`), or `None` when it misses. Give every point in the
/// ray's frame (a camera's, with `d.z = 1`, makes `t` the depth). Side and caps are tested
/// exactly; a ray parallel to the axis hits only a cap, one in the cap plane only the side.
pub fn ray_capped_cylinder(d: &Vector3<f64>, c: &Cylinder) -> Option<f64> {
    let (radius, length) = (c.radius, c.length);
    let a = c.axis.into_inner();
    let w = -c.base.coords; // origin − base
    let (da, wa) = (d.dot(&a), w.dot(&a));
    let dp = d - a * da;
    let wp = w - a * wa;
    let r2 = radius * radius;
    let mut best = f64::INFINITY;
    let qa = dp.norm_squared();
    if qa > 1e-18 {
        let qb = 2.0 * wp.dot(&dp);
        let qc = wp.norm_squared() - r2;
        let disc = qb * qb - 4.0 * qa * qc;
        if disc >= 0.0 {
            let sq = disc.sqrt();
            for t in [(-qb - sq) / (2.0 * qa), (-qb + sq) / (2.0 * qa)] {
                let s = wa + t * da;
                if t > 0.0 && (0.0..=length).contains(&s) && t < best {
                    best = t;
                }
            }
        }
    }
    if da.abs() > 1e-18 {
        for s in [0.0, length] {
            let t = (s - wa) / da;
            if t > 0.0 && t < best && (wp + dp * t).norm_squared() <= r2 {
                best = t;
            }
        }
    }
    best.is_finite().then_some(best)
}

#[cfg(test)]
mod tests {
    use super::*;

    use nalgebra::Point3;

    fn cylinder(base: Point3<f64>, axis: nalgebra::UnitVector3<f64>, r: f64, l: f64) -> Cylinder {
        Cylinder {
            base,
            axis,
            radius: r,
            length: l,
        }
    }

    #[test]
    fn hits_the_side_and_the_cap() {
        // A cylinder along x at depth 2: the ray straight ahead meets its near side at 1.9.
        let c = cylinder(Point3::new(-0.5, 0.0, 2.0), Vector3::x_axis(), 0.1, 1.0);
        let t = ray_capped_cylinder(&Vector3::z(), &c);
        assert!((t.unwrap_or(0.0) - 1.9).abs() < 1e-12);
        // Along the axis: the near cap.
        let c = cylinder(Point3::new(0.0, 0.0, 3.0), Vector3::z_axis(), 0.1, 0.5);
        let t = ray_capped_cylinder(&Vector3::z(), &c);
        assert!((t.unwrap_or(0.0) - 3.0).abs() < 1e-12);
        // Beside it: a miss.
        assert!(ray_capped_cylinder(&Vector3::new(0.2, 0.0, 1.0), &c).is_none());
    }
}
