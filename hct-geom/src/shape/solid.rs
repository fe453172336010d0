//! Solids: round cones, ellipsoids and boxes (the simulated cell's bodies), with exact ray
//! intersection and signed distance.
//!
//! Rays are `o + t·d` with a *unit* direction, so `t` is the distance along the ray. Every
//! primitive reports its first hit with `t > 0` (the cameras are never inside a solid) and a
//! signed distance (exact for the round cone and the box, a lower bound away from the
//! surface and exact on it for the ellipsoid), which the property tests use to check that a
//! rendered depth is the *first* surface along its ray.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

/// A solid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Solid {
    /// Two spheres joined by the cone tangent to both (a tapered capsule; a capsule when the
    /// radii are equal, a sphere when the ends coincide).
    RoundCone {
        /// One end.
        a: Point3<f64>,
        /// The other end.
        b: Point3<f64>,
        /// Radius at `a`.
        ra: f64,
        /// Radius at `b`.
        rb: f64,
    },
    /// An ellipsoid: centre, orientation (local to world) and semi-axes along local x, y, z.
    Ellipsoid {
        /// Centre.
        center: Point3<f64>,
        /// Local frame to world.
        rotation: UnitQuaternion<f64>,
        /// Semi-axes.
        radii: Vector3<f64>,
    },
    /// An oriented box: pose (local to world) and half extents.
    Cuboid {
        /// Box frame to world (origin at the centre).
        pose: Isometry3<f64>,
        /// Half extents along local x, y, z.
        half: Vector3<f64>,
    },
}

impl Solid {
    /// The shape moved by `iso`.
    pub fn transformed(&self, iso: &Isometry3<f64>) -> Solid {
        match *self {
            Solid::RoundCone { a, b, ra, rb } => Solid::RoundCone {
                a: iso * a,
                b: iso * b,
                ra,
                rb,
            },
            Solid::Ellipsoid {
                center,
                rotation,
                radii,
            } => Solid::Ellipsoid {
                center: iso * center,
                rotation: iso.rotation * rotation,
                radii,
            },
            Solid::Cuboid { pose, half } => Solid::Cuboid {
                pose: iso * pose,
                half,
            },
        }
    }

    /// A sphere `(centre, radius)` containing the shape.
    pub fn bounding_sphere(&self) -> (Point3<f64>, f64) {
        match *self {
            Solid::RoundCone { a, b, ra, rb } => {
                let c = nalgebra::center(&a, &b);
                (c, 0.5 * (b - a).norm() + ra.max(rb))
            }
            Solid::Ellipsoid { center, radii, .. } => (center, radii.max()),
            Solid::Cuboid { pose, half } => (pose.translation.vector.into(), half.norm()),
        }
    }

    /// A capsule `(a, b, radius)` containing the shape (for frustum culling).
    pub fn bounding_capsule(&self) -> (Point3<f64>, Point3<f64>, f64) {
        match *self {
            Solid::RoundCone { a, b, ra, rb } => (a, b, ra.max(rb)),
            Solid::Ellipsoid { center, radii, .. } => (center, center, radii.max()),
            Solid::Cuboid { pose, half } => {
                let c = pose.translation.vector.into();
                (c, c, half.norm())
            }
        }
    }

    /// The axis-aligned box `(centre, half extents)` containing the shape in its frame.
    pub fn aabb(&self) -> (Point3<f64>, Vector3<f64>) {
        match *self {
            Solid::RoundCone { a, b, ra, rb } => {
                let lo = (a.coords - Vector3::repeat(ra)).inf(&(b.coords - Vector3::repeat(rb)));
                let hi = (a.coords + Vector3::repeat(ra)).sup(&(b.coords + Vector3::repeat(rb)));
                (((lo + hi) * 0.5).into(), (hi - lo) * 0.5)
            }
            Solid::Ellipsoid {
                center,
                rotation,
                radii,
            } => {
                let m = rotation.to_rotation_matrix();
                let m = m.matrix();
                let half = Vector3::from_fn(|i, _| {
                    (0..3)
                        .map(|j| (m[(i, j)] * radii[j]).powi(2))
                        .sum::<f64>()
                        .sqrt()
                });
                (center, half)
            }
            Solid::Cuboid { pose, half } => {
                let m = pose.rotation.to_rotation_matrix();
                let m = m.matrix();
                let h = Vector3::from_fn(|i, _| (0..3).map(|j| m[(i, j)].abs() * half[j]).sum());
                (pose.translation.vector.into(), h)
            }
        }
    }

    /// Signed distance from `p` (negative inside).
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        match *self {
            Solid::RoundCone { a, b, ra, rb } => round_cone_sdf(p, &a, &b, ra, rb),
            Solid::Ellipsoid {
                center,
                rotation,
                radii,
            } => {
                let q = rotation.inverse_transform_vector(&(p - center));
                let k0 = q.component_div(&radii).norm();
                let k1 = q.component_div(&radii.component_mul(&radii)).norm();
                if k1 < 1e-300 {
                    -radii.min()
                } else {
                    k0 * (k0 - 1.0) / k1
                }
            }
            // (`query::point_box_signed_distance`'s formula: `query` depends on `shape`.)
            Solid::Cuboid { pose, half } => {
                let q = pose.inverse_transform_point(p).coords.abs() - half;
                let outside = q.map(|v| v.max(0.0)).norm();
                outside + q.max().min(0.0)
            }
        }
    }

    /// Signed distance from `p` (negative inside), exact outside every solid: the
    /// ellipsoid's by the closest point (Eberly's root of `Σ (rᵢqᵢ / (t + rᵢ²))² = 1` by
    /// bisection) where [`Solid::signed_distance`] gives only a lower bound. Inside an
    /// ellipsoid it is that lower bound's value (a depth, not exact).
    pub fn exact_signed_distance(&self, p: &Point3<f64>) -> f64 {
        match *self {
            Solid::Ellipsoid {
                center,
                rotation,
                radii,
            } => {
                let q = rotation.inverse_transform_vector(&(p - center)).abs();
                if q.component_div(&radii).norm_squared() <= 1.0 {
                    return self.signed_distance(p);
                }
                let f = |t: f64| {
                    (0..3)
                        .map(|i| (radii[i] * q[i] / (t + radii[i] * radii[i])).powi(2))
                        .sum::<f64>()
                        - 1.0
                };
                // f(0) > 0 outside and f(|r∘q|) ≤ 0: bisect.
                let (mut lo, mut hi) = (0.0, radii.component_mul(&q).norm());
                for _ in 0..100 {
                    let mid = 0.5 * (lo + hi);
                    if f(mid) > 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                let t = 0.5 * (lo + hi);
                let x =
                    Vector3::from_fn(|i, _| radii[i] * radii[i] * q[i] / (t + radii[i] * radii[i]));
                (q - x).norm()
            }
            _ => self.signed_distance(p),
        }
    }

    /// Whether `p` is inside or on the shape.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        match *self {
            Solid::Ellipsoid {
                center,
                rotation,
                radii,
            } => {
                let q = rotation.inverse_transform_vector(&(p - center));
                q.component_div(&radii).norm_squared() <= 1.0
            }
            _ => self.signed_distance(p) <= 0.0,
        }
    }

    /// The surface area, m² (exact for a box; Knud Thomsen's formula, within 1.1 %, for an
    /// ellipsoid; the lateral cone plus the two end spheres' outer halves for a round cone,
    /// within a few per cent when the radii are alike).
    pub fn surface_area(&self) -> f64 {
        use std::f64::consts::PI;
        match *self {
            Solid::RoundCone { a, b, ra, rb } => {
                let l = (b - a).norm();
                let slant = (l * l + (ra - rb) * (ra - rb)).sqrt();
                PI * (ra + rb) * slant + 2.0 * PI * (ra * ra + rb * rb)
            }
            Solid::Ellipsoid { radii, .. } => {
                let p = 1.6075;
                let (x, y, z) = (radii.x, radii.y, radii.z);
                4.0 * PI
                    * (((x * y).powf(p) + (x * z).powf(p) + (y * z).powf(p)) / 3.0).powf(1.0 / p)
            }
            Solid::Cuboid { half, .. } => {
                8.0 * (half.x * half.y + half.x * half.z + half.y * half.z)
            }
        }
    }

    /// `n` seeded points on the surface (for coverage checks). An ellipsoid's are the images
    /// of uniform points on the unit sphere; a round cone's start on the axis at a uniform
    /// parameter, leave it in a uniform direction and are projected onto the surface along
    /// the signed distance's gradient; a box's lie on its faces, uniform by area. Each point
    /// is within 1e-6 m of the surface.
    pub fn surface_samples(&self, n: usize, rng: &mut crate::rng::SplitMix64) -> Vec<Point3<f64>> {
        let mut sphere = || loop {
            let v = Vector3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            );
            let l = v.norm();
            if l > 1e-3 && l <= 1.0 {
                break (v / l, rng.uniform());
            }
        };
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            let (u, t) = sphere();
            let p = match *self {
                Solid::Ellipsoid {
                    center,
                    rotation,
                    radii,
                } => center + rotation * u.component_mul(&radii),
                Solid::RoundCone { a, b, ra, rb } => {
                    let mut p = a + (b - a) * t + u * (ra + (rb - ra) * t);
                    for _ in 0..8 {
                        let d = self.signed_distance(&p);
                        if d.abs() < 1e-9 {
                            break;
                        }
                        let h = 1e-6;
                        let g = Vector3::new(
                            self.signed_distance(&(p + Vector3::x() * h)) - d,
                            self.signed_distance(&(p + Vector3::y() * h)) - d,
                            self.signed_distance(&(p + Vector3::z() * h)) - d,
                        ) / h;
                        let gn = g.norm();
                        if gn < 1e-12 {
                            break;
                        }
                        p -= g * (d / (gn * gn));
                    }
                    p
                }
                Solid::Cuboid { pose, half } => {
                    // A face chosen by area, a uniform point on it.
                    let areas = [half.y * half.z, half.x * half.z, half.x * half.y];
                    let total: f64 = areas.iter().sum();
                    let mut pick = t * total;
                    let mut axis = 2;
                    for (i, a) in areas.iter().enumerate() {
                        if pick < *a {
                            axis = i;
                            break;
                        }
                        pick -= a;
                    }
                    let mut q = Vector3::new(u.x * half.x, u.y * half.y, u.z * half.z);
                    q[axis] = half[axis].copysign(u[axis]);
                    pose * Point3::from(q)
                }
            };
            out.push(p);
        }
        out
    }

    /// The first hit `t > 0` of the ray `o + t·d` (`d` a unit vector). One ray: for many
    /// from the same origin, prepare a [`RayCaster`] once.
    pub fn ray_hit(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
        RayCaster::new(self, o).hit(d)
    }
}

fn first_positive(t0: f64, t1: f64) -> Option<f64> {
    if t0 > 0.0 {
        Some(t0)
    } else if t1 > 0.0 {
        Some(t1)
    } else {
        None
    }
}

/// Exact signed distance to a round cone (after Quílez, "distance functions").
fn round_cone_sdf(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>, r1: f64, r2: f64) -> f64 {
    let ba = b - a;
    let l2 = ba.norm_squared();
    if l2 < 1e-18 {
        return (p - a).norm() - r1.max(r2);
    }
    let rr = r1 - r2;
    let a2 = l2 - rr * rr;
    if a2 <= 1e-12 {
        return if r1 >= r2 {
            (p - a).norm() - r1
        } else {
            (p - b).norm() - r2
        };
    }
    let il2 = 1.0 / l2;
    let pa = p - a;
    let y = pa.dot(&ba);
    let z = y - l2;
    let x2 = (pa * l2 - ba * y).norm_squared();
    let y2 = y * y * l2;
    let z2 = z * z * l2;
    let k = rr.signum() * rr * rr * x2;
    if z.signum() * a2 * z2 > k {
        return (x2 + z2).sqrt() * il2 - r2;
    }
    if y.signum() * a2 * y2 < k {
        return (x2 + y2).sqrt() * il2 - r1;
    }
    ((x2 * a2 * il2).sqrt() + y * rr) * il2 - r1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_ellipsoid_distance_is_the_closest_surface_point() {
        let e = Solid::Ellipsoid {
            center: Point3::new(0.2, -0.1, 0.5),
            rotation: UnitQuaternion::from_euler_angles(0.4, 0.1, -0.7),
            radii: Vector3::new(0.02, 0.05, 0.09),
        };
        let mut rng = crate::rng::SplitMix64::new(2);
        let surface = e.surface_samples(20_000, &mut rng);
        for _ in 0..50 {
            let p = Point3::new(
                rng.range(-0.5, 0.9),
                rng.range(-0.8, 0.6),
                rng.range(0.0, 1.0),
            );
            let d = e.exact_signed_distance(&p);
            let brute = surface
                .iter()
                .map(|s| (s - p).norm())
                .fold(f64::INFINITY, f64::min);
            if e.contains(&p) {
                continue;
            }
            // Never above the nearest sample; close to it (the samples are 20,000).
            assert!(d <= brute + 1e-9 && d >= brute - 3e-3, "{d} vs {brute}");
            assert!(
                e.signed_distance(&p) <= d + 1e-12,
                "the fast one is a lower bound"
            );
        }
        // Along an axis it is the gap to the vertex.
        let p = Point3::new(0.2, -0.1, 0.5)
            + UnitQuaternion::from_euler_angles(0.4, 0.1, -0.7) * Vector3::new(0.0, 0.0, 0.3);
        assert!((e.exact_signed_distance(&p) - 0.21).abs() < 1e-9);
    }

    #[test]
    fn surface_samples_lie_on_the_surface() {
        let mut rng = crate::rng::SplitMix64::new(9);
        let solids = [
            Solid::RoundCone {
                a: Point3::new(0.1, 0.2, 0.3),
                b: Point3::new(0.4, -0.1, 0.9),
                ra: 0.06,
                rb: 0.03,
            },
            Solid::Ellipsoid {
                center: Point3::new(0.0, 1.0, 1.0),
                rotation: UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0),
                radii: Vector3::new(0.1, 0.2, 0.3),
            },
            Solid::Cuboid {
                pose: Isometry3::new(Vector3::new(1.0, 0.0, 0.5), Vector3::new(0.2, 0.1, -0.3)),
                half: Vector3::new(0.3, 0.2, 0.1),
            },
        ];
        for s in solids {
            let pts = s.surface_samples(500, &mut rng);
            assert_eq!(pts.len(), 500);
            for p in pts {
                assert!(
                    s.signed_distance(&p).abs() < 1e-6,
                    "{s:?} {p:?} {}",
                    s.signed_distance(&p)
                );
            }
        }
    }

    fn shapes() -> Vec<Solid> {
        vec![
            Solid::RoundCone {
                a: Point3::new(0.0, 0.0, 0.0),
                b: Point3::new(0.0, 0.3, 0.1),
                ra: 0.06,
                rb: 0.03,
            },
            Solid::RoundCone {
                a: Point3::new(0.1, 0.0, 0.0),
                b: Point3::new(0.1, 0.0, 0.0),
                ra: 0.05,
                rb: 0.05,
            },
            // One end sphere swallows the other: a sphere.
            Solid::RoundCone {
                a: Point3::new(0.0, -0.1, 0.0),
                b: Point3::new(0.0, -0.1, 0.01),
                ra: 0.06,
                rb: 0.03,
            },
            Solid::Ellipsoid {
                center: Point3::new(0.0, 0.1, 0.0),
                rotation: UnitQuaternion::from_euler_angles(0.3, 0.2, 0.1),
                radii: Vector3::new(0.1, 0.2, 0.3),
            },
            Solid::Cuboid {
                pose: Isometry3::new(Vector3::new(0.0, 0.0, 0.1), Vector3::new(0.0, 0.0, 0.4)),
                half: Vector3::new(0.2, 0.1, 0.02),
            },
        ]
    }

    #[test]
    fn ray_hits_lie_on_the_surface_and_nothing_is_hit_earlier() {
        let o = Point3::new(2.0, 0.3, 0.4);
        let mut hits = 0;
        for s in shapes() {
            let (c, _) = s.bounding_sphere();
            for i in 0..200 {
                let j = i as f64;
                let target =
                    c + Vector3::new((j * 0.37).sin(), (j * 0.73).cos(), (j * 1.1).sin()) * 0.15;
                let d = (target - o).normalize();
                match s.ray_hit(&o, &d) {
                    Some(t) => {
                        hits += 1;
                        let p = o + d * t;
                        assert!(s.signed_distance(&p).abs() < 1e-9, "{s:?} {t}");
                        let steps = 400;
                        for k in 0..steps {
                            let q = o + d * (t * k as f64 / steps as f64);
                            assert!(s.signed_distance(&q) > -1e-9);
                        }
                    }
                    None => {
                        for k in 0..2000 {
                            let q = o + d * (k as f64 * 0.002);
                            assert!(!s.contains(&q), "{s:?} missed a point inside");
                        }
                    }
                }
            }
        }
        assert!(hits > 200);
    }

    #[test]
    fn bounding_sphere_and_box_contain_the_shape() {
        for s in shapes() {
            let (c, r) = s.bounding_sphere();
            let (bc, bh) = s.aabb();
            for i in 0..2000 {
                let j = i as f64;
                let p = c + Vector3::new((j * 0.37).sin(), (j * 0.73).cos(), (j * 1.1).sin())
                    * (1.2 * r);
                if s.contains(&p) {
                    assert!((p - c).norm() <= r + 1e-12);
                    let (a, b, cr) = s.bounding_capsule();
                    let cap = crate::shape::Capsule::new(a, b, cr).unwrap();
                    assert!(cap.signed_distance(&p) <= 1e-12);
                    assert!(((p - bc).abs() - bh).max() <= 1e-12);
                }
            }
        }
    }
}

/// A shape prepared for many rays from one origin: every term that does not depend on the
/// direction is computed once, which is what makes per-pixel ray casting cheap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RayCaster {
    /// A round cone (see [`Solid::RoundCone`]).
    RoundCone {
        /// `b − a`.
        ba: Vector3<f64>,
        /// `o − a`.
        oa: Vector3<f64>,
        /// `o − b`.
        ob: Vector3<f64>,
        /// `|b − a|² − (ra − rb)²`.
        d2: f64,
        /// `ba · oa`.
        m1: f64,
        /// `ra − rb`.
        rr: f64,
        /// `ra`.
        ra: f64,
        /// The direction-free term of the body quadratic.
        k0: f64,
        /// `|oa|² − ra²`.
        ca: f64,
        /// `|ob|² − rb²`.
        cb: f64,
    },
    /// A sphere (a round cone whose one end sphere contains the other).
    Sphere {
        /// `o − c`.
        oc: Vector3<f64>,
        /// `|oc|² − r²`.
        c: f64,
    },
    /// An ellipsoid in unit-sphere coordinates.
    Ellipsoid {
        /// Rows of `diag(1/r) · Rᵀ`.
        m: nalgebra::Matrix3<f64>,
        /// The origin in unit-sphere coordinates.
        lo: Vector3<f64>,
        /// `|lo|² − 1`.
        c: f64,
    },
    /// A box in its own frame.
    Cuboid {
        /// `Rᵀ`.
        rt: nalgebra::Matrix3<f64>,
        /// The origin in the box frame.
        lo: Vector3<f64>,
        /// Half extents.
        half: Vector3<f64>,
    },
}

impl RayCaster {
    /// Prepares `shape` for rays from `o`.
    pub fn new(shape: &Solid, o: &Point3<f64>) -> RayCaster {
        match *shape {
            Solid::RoundCone { a, b, ra, rb } => {
                let ba = b - a;
                let rr = ra - rb;
                let m0 = ba.norm_squared();
                let d2 = m0 - rr * rr;
                if d2 <= 1e-12 {
                    let (c, r) = if ra >= rb { (a, ra) } else { (b, rb) };
                    let oc = o - c;
                    return RayCaster::Sphere {
                        oc,
                        c: oc.norm_squared() - r * r,
                    };
                }
                let oa = o - a;
                let ob = o - b;
                let m1 = ba.dot(&oa);
                let m5 = oa.norm_squared();
                RayCaster::RoundCone {
                    ba,
                    oa,
                    ob,
                    d2,
                    m1,
                    rr,
                    ra,
                    k0: d2 * m5 - m1 * m1 + m1 * rr * ra * 2.0 - m0 * ra * ra,
                    ca: m5 - ra * ra,
                    cb: ob.norm_squared() - rb * rb,
                }
            }
            Solid::Ellipsoid {
                center,
                rotation,
                radii,
            } => {
                let rt = rotation.to_rotation_matrix().matrix().transpose();
                let m = nalgebra::Matrix3::from_fn(|i, j| rt[(i, j)] / radii[i]);
                let lo = m * (o - center);
                RayCaster::Ellipsoid {
                    m,
                    lo,
                    c: lo.norm_squared() - 1.0,
                }
            }
            Solid::Cuboid { pose, half } => {
                let rt = pose.rotation.to_rotation_matrix().matrix().transpose();
                RayCaster::Cuboid {
                    rt,
                    lo: rt * (o - pose.translation.vector).coords,
                    half,
                }
            }
        }
    }

    /// The first hit `t > 0` along the unit direction `d` (same as [`Solid::ray_hit`]).
    #[inline]
    pub fn hit(&self, d: &Vector3<f64>) -> Option<f64> {
        match *self {
            RayCaster::Sphere { oc, c } => sphere_quadratic(oc.dot(d), c),
            RayCaster::RoundCone {
                ba,
                oa,
                ob,
                d2,
                m1,
                rr,
                ra,
                k0,
                ca,
                cb,
            } => {
                let m2 = ba.dot(d);
                let m3 = d.dot(&oa);
                let k2 = d2 - m2 * m2;
                let k1 = d2 * m3 - m1 * m2 + m2 * rr * ra;
                let h = k1 * k1 - k0 * k2;
                if h < 0.0 {
                    return None;
                }
                if k2.abs() > 1e-14 {
                    let t = (-h.sqrt() - k1) / k2;
                    let y = m1 - ra * rr + t * m2;
                    if t > 0.0 && y > 0.0 && y < d2 {
                        return Some(t);
                    }
                }
                match (sphere_quadratic(m3, ca), sphere_quadratic(d.dot(&ob), cb)) {
                    (Some(x), Some(y)) => Some(x.min(y)),
                    (x, y) => x.or(y),
                }
            }
            RayCaster::Ellipsoid { m, lo, c } => {
                let ld = m * d;
                let qa = ld.norm_squared();
                let qb = lo.dot(&ld);
                let disc = qb * qb - qa * c;
                if disc < 0.0 {
                    return None;
                }
                let sq = disc.sqrt();
                first_positive((-qb - sq) / qa, (-qb + sq) / qa)
            }
            RayCaster::Cuboid { rt, lo, half } => {
                let ld = rt * d;
                let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
                for i in 0..3 {
                    if ld[i].abs() < 1e-15 {
                        if lo[i].abs() > half[i] {
                            return None;
                        }
                        continue;
                    }
                    let inv = 1.0 / ld[i];
                    let (mut ta, mut tb) = ((-half[i] - lo[i]) * inv, (half[i] - lo[i]) * inv);
                    if ta > tb {
                        std::mem::swap(&mut ta, &mut tb);
                    }
                    t0 = t0.max(ta);
                    t1 = t1.min(tb);
                }
                if t0 > t1 {
                    return None;
                }
                first_positive(t0, t1)
            }
        }
    }
}

/// First positive root of `t² + 2bt + c = 0`.
#[inline]
fn sphere_quadratic(b: f64, c: f64) -> Option<f64> {
    let h = b * b - c;
    if h < 0.0 {
        return None;
    }
    let sq = h.sqrt();
    first_positive(-b - sq, -b + sq)
}
