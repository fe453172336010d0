//! Depth rendering of the cell by ray casting, with the RealSense D435 error model.
//!
//! The room is the inside of a box (floor, walls, ceiling); furniture, the arm's link
//! envelopes and the person's solids are [`Solid`]s. Per camera each solid is ray-cast only
//! inside the pixel rectangle of its axis-aligned bounding box in the camera frame, front to
//! back; the room is then solved in closed form for the pixels no solid covers (the nearest
//! wall is `1 / max_i(den_i / num_i)` with `den_i` affine in the pixel: one division). Noise: `σ_z = z² s / (f B)` (`sensors.md`), holes on the far side of
//! depth edges, random dropouts, and 0 outside the valid range.

use nalgebra::{Point3, Vector3};

use hct_core::camera::Camera;
use hct_core::depth::DepthImage;
use hct_geom::rng::SplitMix64;

use crate::error::Result;
use crate::scene::DepthNoiseSpec;
use hct_geom::shape::{RayCaster, Solid};

/// What a pixel or a ray hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Surface {
    /// Floor, walls or ceiling.
    Room = 0,
    /// Tables and other boxes.
    Furniture = 1,
    /// The arm.
    Robot = 2,
    /// The person.
    Person = 3,
}

/// The solid world at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    /// Room interior, lower corner.
    pub room_min: Point3<f64>,
    /// Room interior, upper corner.
    pub room_max: Point3<f64>,
    /// The solids and what they are.
    pub solids: Vec<(Solid, Surface)>,
}

impl World {
    /// The first solid hit by the ray `o + t·d` (`d` unit) with `0 < t < t_max`.
    pub fn first_hit(
        &self,
        o: &Point3<f64>,
        d: &Vector3<f64>,
        t_max: f64,
    ) -> Option<(f64, Surface)> {
        let mut best: Option<(f64, Surface)> = None;
        for (shape, kind) in &self.solids {
            let (c, r) = shape.bounding_sphere();
            // Cheap reject: the ray misses the bounding sphere.
            let oc = o - c;
            let b = oc.dot(d);
            if b * b - oc.norm_squared() + r * r < 0.0 {
                continue;
            }
            if let Some(t) = shape.ray_hit(o, d) {
                if t < t_max && best.is_none_or(|(bt, _)| t < bt) {
                    best = Some((t, *kind));
                }
            }
        }
        best
    }

    /// Signed distance from `p` to the nearest surface, room walls included (positive in
    /// free space).
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        let mut d = f64::INFINITY;
        for i in 0..3 {
            d = d.min(p[i] - self.room_min[i]).min(self.room_max[i] - p[i]);
        }
        for (s, _) in &self.solids {
            d = d.min(s.signed_distance(p));
        }
        d
    }
}

/// A rendered frame of one camera.
#[derive(Debug, Clone, PartialEq)]
pub struct Render {
    /// Depth (camera-frame z, metres; 0 = no data).
    pub depth: DepthImage,
    /// Per pixel, the [`Surface`] it shows (as `u8`), before holes.
    pub labels: Vec<u8>,
}

/// Fixed table of standard normal samples (Box–Muller from a fixed seed): per-pixel noise
/// costs a table lookup instead of a logarithm and a cosine.
fn normal_table() -> &'static [f32; 4096] {
    use std::sync::OnceLock;
    static TABLE: OnceLock<[f32; 4096]> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut rng = SplitMix64::new(0x5EED_D435);
        let mut t = [0f32; 4096];
        for v in t.iter_mut() {
            *v = rng.normal() as f32;
        }
        t
    })
}

/// Renders `world` as seen by `camera`. With `noise` (and its `enabled` flag) the D435 model
/// is applied using `rng`; without, depth is exact.
pub fn render(
    camera: &Camera,
    world: &World,
    noise: Option<(&DepthNoiseSpec, &mut SplitMix64)>,
) -> Result<Render> {
    let k = *camera.intrinsics();
    let (w, h) = (k.width as usize, k.height as usize);
    let pose = camera.pose();
    let inv = pose.inverse();
    let rot = pose.rotation.to_rotation_matrix();
    let r = rot.matrix();
    let o = pose.translation.vector;
    let mut z = vec![f32::INFINITY; w * h];
    // Normalised image coordinates of every column and row (no division per pixel).
    let xs: Vec<f64> = (0..w).map(|u| (u as f64 - k.cx) / k.fx).collect();
    let ys: Vec<f64> = (0..h).map(|v| (v as f64 - k.cy) / k.fy).collect();
    // 1 / |(x, y, 1)| per pixel, once: solids overlap, so most pixels are cast several times.
    let inv_norm: Vec<f64> = ys
        .iter()
        .flat_map(|y| xs.iter().map(move |x| 1.0 / (x * x + y * y + 1.0).sqrt()))
        .collect();
    let mut labels = vec![Surface::Room as u8; w * h];

    // Solids, in the camera frame, inside their bounding rectangles.
    let origin = Point3::origin();
    let mut solids: Vec<(Solid, Surface, Point3<f64>, Vector3<f64>)> = world
        .solids
        .iter()
        .map(|(shape, kind)| {
            let s = shape.transformed(&inv);
            let (c, half) = s.aabb();
            (s, *kind, c, half)
        })
        .collect();
    // Front to back, so nearer solids let farther ones skip covered pixels.
    solids.sort_by(|a, b| (a.2.z - a.3.z).total_cmp(&(b.2.z - b.3.z)));
    for (s, kind, c, half) in &solids {
        let (c, half) = (*c, *half);
        let caster = RayCaster::new(s, &origin);
        let Some((u0, u1, v0, v1)) = pixel_rect(&k, &c, &half) else {
            continue;
        };
        let zmin = (c.z - half.z) as f32;
        for (v, &y) in ys.iter().enumerate().take(v1 + 1).skip(v0) {
            let row = v * w;
            for (u, &x) in xs.iter().enumerate().take(u1 + 1).skip(u0) {
                let i = row + u;
                // Something nearer than the whole shape is already there.
                if z[i] <= zmin {
                    continue;
                }
                let inv_n = inv_norm[i];
                let d = Vector3::new(x * inv_n, y * inv_n, inv_n);
                if let Some(t) = caster.hit(&d) {
                    let depth = (t * inv_n) as f32;
                    if depth < z[i] {
                        z[i] = depth;
                        labels[i] = *kind as u8;
                    }
                }
            }
        }
    }
    // Room, last and only where no solid is (the inside of a box, camera inside): along
    // world axis i the ray leaves through the wall it heads for at depth num_i / den_i, with
    // den_i = a_i·x + b_i·y + c_i affine in the pixel and num_i the signed distance to that
    // wall. The nearest wall is 1 / max_i(den_i / num_i): one division per pixel.
    let mut planes = [[0.0f64; 3]; 3];
    let mut inv_num = [(0.0f64, 0.0f64); 3];
    for i in 0..3 {
        planes[i] = [r[(i, 0)], r[(i, 1)], r[(i, 2)]];
        let (lo, hi) = (world.room_min[i] - o[i], world.room_max[i] - o[i]);
        let inv = |x: f64| if x.abs() > 1e-12 { 1.0 / x } else { 0.0 };
        inv_num[i] = (inv(lo), inv(hi));
    }
    for v in 0..h {
        let y = ys[v];
        let row = &mut z[v * w..(v + 1) * w];
        let base: [f64; 3] = std::array::from_fn(|i| planes[i][1] * y + planes[i][2]);
        for (cell, &x) in row.iter_mut().zip(&xs) {
            // A solid is already nearer than any wall.
            if cell.is_finite() {
                continue;
            }
            let mut best = 0.0f64;
            for i in 0..3 {
                let den = planes[i][0] * x + base[i];
                let q = den
                    * if den > 0.0 {
                        inv_num[i].1
                    } else {
                        inv_num[i].0
                    };
                best = best.max(q);
            }
            *cell = if best > 0.0 {
                1.0 / best as f32
            } else {
                f32::INFINITY
            };
        }
    }

    for d in z.iter_mut() {
        if !d.is_finite() {
            *d = 0.0;
        }
    }
    if let Some((spec, rng)) = noise {
        if spec.enabled {
            apply_noise(&mut z, w, h, spec, rng);
        }
    }
    Ok(Render {
        depth: DepthImage::new(k.width, k.height, z)?,
        labels,
    })
}

/// The pixel rectangle covered by an axis-aligned box (centre, half extents) in the camera
/// frame, clipped to the image; `None` when it is behind the camera or off the image.
fn pixel_rect(
    k: &hct_core::camera::Intrinsics,
    c: &Point3<f64>,
    half: &Vector3<f64>,
) -> Option<(usize, usize, usize, usize)> {
    let (w, h) = (k.width as usize, k.height as usize);
    if c.z + half.z <= 0.0 {
        return None;
    }
    if c.z - half.z <= 1e-3 {
        return Some((0, w - 1, 0, h - 1));
    }
    let zs = [c.z - half.z, c.z + half.z];
    let ext = |lo: f64, hi: f64, f: f64, c0: f64| {
        let vals = [lo / zs[0], lo / zs[1], hi / zs[0], hi / zs[1]];
        let mn = vals.iter().copied().fold(f64::INFINITY, f64::min);
        let mx = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (c0 + f * mn, c0 + f * mx)
    };
    let (ua, ub) = ext(c.x - half.x, c.x + half.x, k.fx, k.cx);
    let (va, vb) = ext(c.y - half.y, c.y + half.y, k.fy, k.cy);
    if ub < 0.0 || vb < 0.0 || ua > (w - 1) as f64 || va > (h - 1) as f64 {
        return None;
    }
    Some((
        ua.floor().max(0.0) as usize,
        (ub.ceil() as usize).min(w - 1),
        va.floor().max(0.0) as usize,
        (vb.ceil() as usize).min(h - 1),
    ))
}

fn apply_noise(z: &mut [f32], w: usize, h: usize, spec: &DepthNoiseSpec, rng: &mut SplitMix64) {
    let table = normal_table();
    let scale = (spec.subpixel / (spec.focal * spec.baseline)) as f32;
    let p_drop = (spec.dropout * (1u64 << 20) as f64) as u64;
    let p_edge = (spec.edge_holes * (1u64 << 20) as f64) as u64;
    let thr = spec.edge_threshold as f32;
    let (lo, hi) = (spec.range[0] as f32, spec.range[1] as f32);
    // Holes on the far side of depth edges, decided on the true depth.
    let mut hole = vec![false; w * h];
    if p_edge > 0 {
        let mut edge = |i: usize, j: usize, rng: &mut SplitMix64| {
            if (z[i] - z[j]).abs() > thr && (rng.next_u64() >> 44) < p_edge {
                hole[if z[i] > z[j] { i } else { j }] = true;
            }
        };
        for v in 0..h {
            for u in 0..w {
                let i = v * w + u;
                if u + 1 < w {
                    edge(i, i + 1, rng);
                }
                if v + 1 < h {
                    edge(i, i + w, rng);
                }
            }
        }
    }
    for (d, hole) in z.iter_mut().zip(&hole) {
        let bits = rng.next_u64();
        if *hole || (bits >> 44) < p_drop || *d <= 0.0 {
            *d = 0.0;
            continue;
        }
        let n = table[(bits & 4095) as usize];
        let noisy = *d + *d * *d * scale * n;
        *d = if (lo..=hi).contains(&noisy) {
            noisy
        } else {
            0.0
        };
    }
}
