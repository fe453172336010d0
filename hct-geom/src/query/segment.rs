//! Segment queries: segment–segment and segment–box distances (the capsule pairs' kernels).

use nalgebra::{Point3, Vector3};

use crate::shape::Capsule;

/// The parameters `(s, t)` in `[0, 1]` of the closest points `p1 + s (q1 − p1)` and
/// `p2 + t (q2 − p2)` of segments `p1 q1` and `p2 q2` (Ericson, *Real-Time Collision
/// Detection* §5.1.9; a degenerate segment is its first point, parallel ones take `s = 0`
/// where that is closest).
pub fn segment_segment_closest(
    p1: &Point3<f64>,
    q1: &Point3<f64>,
    p2: &Point3<f64>,
    q2: &Point3<f64>,
) -> (f64, f64) {
    let (d1, d2, r) = (q1 - p1, q2 - p2, p1 - p2);
    let (a, e, f) = (d1.norm_squared(), d2.norm_squared(), d2.dot(&r));
    let eps = 1e-18;
    if a <= eps && e <= eps {
        return (0.0, 0.0);
    }
    if a <= eps {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = d1.dot(&r);
    if e <= eps {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = d1.dot(&d2);
    let denom = a * e - b * b;
    let mut s = if denom > eps * a * e {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

/// Distance between segments `p1 q1` and `p2 q2` (at [`segment_segment_closest`]'s points).
pub fn segment_segment_distance(
    p1: &Point3<f64>,
    q1: &Point3<f64>,
    p2: &Point3<f64>,
    q2: &Point3<f64>,
) -> f64 {
    let (s, t) = segment_segment_closest(p1, q1, p2, q2);
    ((p1 + (q1 - p1) * s) - (p2 + (q2 - p2) * t)).norm()
}

/// Distance from segment `a b` to the axis-aligned box `[-half, half]` (0 if they meet),
/// exactly: along the segment the squared distance is a convex piecewise quadratic whose
/// pieces change where a coordinate crosses a face plane; each piece is minimised in closed
/// form.
pub fn segment_box_distance(a: &Point3<f64>, b: &Point3<f64>, half: &Vector3<f64>) -> f64 {
    let d = b - a;
    let mut cuts = [0.0f64; 8];
    let mut n = 0;
    cuts[n] = 0.0;
    n += 1;
    for i in 0..3 {
        if d[i].abs() > 1e-18 {
            for s in [-1.0, 1.0] {
                let t = (s * half[i] - a[i]) / d[i];
                if t > 0.0 && t < 1.0 {
                    cuts[n] = t;
                    n += 1;
                }
            }
        }
    }
    cuts[n] = 1.0;
    n += 1;
    let cuts = &mut cuts[..n];
    cuts.sort_by(f64::total_cmp);
    let g = |t: f64| -> f64 {
        (0..3)
            .map(|i| {
                let p = a[i] + d[i] * t;
                let o = (p.abs() - half[i]).max(0.0);
                o * o
            })
            .sum()
    };
    let mut best = g(0.0).min(g(1.0));
    for w in cuts.windows(2) {
        let (t0, t1) = (w[0], w[1]);
        if t1 <= t0 {
            continue;
        }
        let tm = 0.5 * (t0 + t1);
        // On this piece each axis is below, inside or above its slab: a fixed quadratic.
        let (mut qa, mut qb) = (0.0, 0.0);
        for i in 0..3 {
            let p = a[i] + d[i] * tm;
            let s = if p > half[i] {
                1.0
            } else if p < -half[i] {
                -1.0
            } else {
                continue;
            };
            qa += d[i] * d[i];
            qb += 2.0 * d[i] * (a[i] - s * half[i]);
        }
        let t = if qa > 0.0 {
            (-qb / (2.0 * qa)).clamp(t0, t1)
        } else {
            t0
        };
        best = best.min(g(t));
    }
    best.sqrt()
}

impl Capsule {
    /// Distance between the two capsules' surfaces (negative when they overlap: minus the
    /// penetration depth along the axes' closest points).
    pub fn distance(&self, other: &Capsule) -> f64 {
        segment_segment_distance(&self.a, &self.b, &other.a, &other.b) - self.radius - other.radius
    }
}
