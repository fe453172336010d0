//! Least distances between a capsule and a convex solid, by minimising the solid's signed
//! distance along the capsule's axis: the signed distance of a convex set is a convex
//! function, so along a segment it has one minimum, found by golden-section search (after a
//! coarse scan, which keeps the search right for a signed distance that is only nearly
//! convex, as the ellipsoid's lower bound is).

use nalgebra::Point3;

use crate::shape::{Capsule, Cylinder, Solid};

/// The least of `f(a + t·(b − a))` over `t ∈ [0, 1]` for a convex (or nearly convex) `f`.
pub fn segment_min<F: Fn(&Point3<f64>) -> f64>(a: &Point3<f64>, b: &Point3<f64>, f: F) -> f64 {
    let d = b - a;
    let at = |t: f64| f(&(a + d * t));
    if d.norm_squared() == 0.0 {
        return at(0.0);
    }
    // Coarse scan, then golden section in the bracket around the best sample.
    const N: usize = 8;
    let mut best = (0usize, f64::INFINITY);
    for i in 0..=N {
        let v = at(i as f64 / N as f64);
        if v < best.1 {
            best = (i, v);
        }
    }
    let (mut lo, mut hi) = (
        best.0.saturating_sub(1) as f64 / N as f64,
        (best.0 + 1).min(N) as f64 / N as f64,
    );
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut x1, mut x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
    let (mut f1, mut f2) = (at(x1), at(x2));
    for _ in 0..48 {
        if f1 < f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - g * (hi - lo);
            f1 = at(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + g * (hi - lo);
            f2 = at(x2);
        }
    }
    best.1.min(f1).min(f2)
}

/// Distance between a capsule's surface and a solid's, exact when they are apart (through
/// [`Solid::exact_signed_distance`]); negative when they overlap.
pub fn capsule_solid_distance(c: &Capsule, s: &Solid) -> f64 {
    segment_min(&c.a, &c.b, |p| s.exact_signed_distance(p)) - c.radius
}

/// Distance between a capsule's surface and a capped cylinder's grown by `padding`
/// (negative when they overlap).
pub fn capsule_cylinder_distance(c: &Capsule, cyl: &Cylinder, padding: f64) -> f64 {
    segment_min(&c.a, &c.b, |p| cyl.signed_distance(p)) - c.radius - padding
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;
    use nalgebra::Vector3;

    #[test]
    fn agrees_with_dense_sampling_and_closed_forms() {
        let mut rng = SplitMix64::new(4);
        for _ in 0..200 {
            let mut p = || {
                Point3::new(
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                )
            };
            let (a, b, q0, q1) = (p(), p(), p(), p());
            let cap = Capsule::new(a, b, 0.05).unwrap();
            // A round cone with equal radii is a capsule: the closed form must agree.
            let s = Solid::RoundCone {
                a: q0,
                b: q1,
                ra: 0.1,
                rb: 0.1,
            };
            let exact = cap.distance(&Capsule::new(q0, q1, 0.1).unwrap());
            assert!((capsule_solid_distance(&cap, &s) - exact).abs() < 1e-9);
            // A cylinder against dense samples along the axis.
            let axis = nalgebra::Unit::new_normalize(q1 - q0 + Vector3::new(1e-3, 0.0, 0.0));
            let cyl = Cylinder {
                base: q0,
                axis,
                radius: 0.1,
                length: 0.4,
            };
            let dense = (0..=20_000)
                .map(|i| cyl.signed_distance(&(a + (b - a) * (i as f64 / 20_000.0))))
                .fold(f64::INFINITY, f64::min)
                - 0.05;
            let got = capsule_cylinder_distance(&cap, &cyl, 0.0);
            assert!(
                got <= dense + 1e-9 && got >= dense - 1e-4,
                "{got} vs {dense}"
            );
        }
    }
}
