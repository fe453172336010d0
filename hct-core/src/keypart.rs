//! Keypart point-cloud extraction (paper section 4.3; Eq. 11–13, the issues' Eq. 12–14).
//!
//! Per camera: the mask keypoints of Eq. 12 (fused keypoints projected into the camera, the
//! detector's own 2D estimate where a keypoint was not fused), one isosceles trapezoid per
//! present keypart (Eq. 13), the trapezoids drawn into a label image from far to near so
//! nearer keypparts occlude farther ones, and one pass over depth and labels that
//! back-projects every labelled pixel into its keypart's world-frame cloud.
//!
//! **Reading of Eq. 13.** `L_{j,b} = f·R_j / d_{j,b}` is taken as the *half*-width of base
//! `b`: a cylinder of radius `R` at depth `d` projects to a band `2fR/d` pixels wide, so a
//! trapezoid whose bases extend `L` either side of their midpoints is exactly as wide as the
//! cylinder's image. Reading `L` as the full width would mask only the middle half of each
//! limb.

use nalgebra::{Point2, Point3, Vector2};

use crate::body::{BodyModel, Keypart, Keypoint};
use crate::camera::Camera;
use crate::depth::{DepthImage, DepthSampler};
use crate::error::{HctError, Result};
use crate::fusion::FusedKeypoint;
use crate::heatmap::Detections2D;
use crate::math::{ceil_i64, floor_i64};

/// A mask keypoint (Eq. 12): where keypoint `k` lies in this camera's image, and the depth of
/// the fused point when the position came from fusion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MaskKeypoint {
    /// Pixel position.
    pub pixel: Point2<f64>,
    /// Camera-frame depth of the fused keypoint, when it was fused and lies in front.
    pub depth: Option<f64>,
}

/// Eq. 12 for one camera: fused keypoints (`k ∈ K_E`) projected, `K p̄* / d*`; the others
/// (and fused ones behind the camera) keep the detector's 2D estimate.
pub fn mask_keypoints(
    camera: &Camera,
    detections: &Detections2D,
    fused: &[Option<FusedKeypoint>; Keypoint::COUNT],
) -> [MaskKeypoint; Keypoint::COUNT] {
    let mut out = [MaskKeypoint {
        pixel: Point2::origin(),
        depth: None,
    }; Keypoint::COUNT];
    for kp in Keypoint::ALL {
        let det = detections.get(kp).pixel;
        out[kp.index()] = fused[kp.index()]
            .and_then(|f| {
                let pc = camera.world_to_camera(&f.position);
                camera.project_camera(&pc).map(|px| MaskKeypoint {
                    pixel: px,
                    depth: Some(pc.z),
                })
            })
            .unwrap_or(MaskKeypoint {
                pixel: det,
                depth: None,
            });
    }
    out
}

/// Extension of Eq. 12: as [`mask_keypoints`], but a keypoint that is neither fused nor
/// detected with at least `min_confidence` takes the projection of `prior` (the previous
/// frame's estimate) when it has one in front of the camera.
///
/// Why: a keypoint out of the image or hidden has no 2D estimate worth the name (a network
/// reports *some* pixel, at near-zero confidence), and a trapezoid drawn towards it
/// collects another body part's pixels; the previous estimate is a far better guess at
/// 10 frames/s.
pub fn mask_keypoints_with_prior(
    camera: &Camera,
    detections: &Detections2D,
    fused: &[Option<FusedKeypoint>; Keypoint::COUNT],
    prior: Option<&[Point3<f64>; Keypoint::COUNT]>,
    min_confidence: f64,
) -> [MaskKeypoint; Keypoint::COUNT] {
    let mut out = mask_keypoints(camera, detections, fused);
    let Some(prior) = prior else {
        return out;
    };
    for kp in Keypoint::ALL {
        let i = kp.index();
        if fused[i].is_some() || detections.get(kp).confidence >= min_confidence {
            continue;
        }
        let pc = camera.world_to_camera(&prior[i]);
        if let Some(px) = camera.project_camera(&pc) {
            out[i] = MaskKeypoint {
                pixel: px,
                depth: Some(pc.z),
            };
        }
    }
    out
}

/// An isosceles trapezoid in the image enveloping one keypart's projection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trapezoid {
    /// The keypart.
    pub part: Keypart,
    /// Midpoint of the upper base (the joint end).
    pub upper: Point2<f64>,
    /// Midpoint of the lower base.
    pub lower: Point2<f64>,
    /// Half-width of the upper base, `f R / d_upper`, pixels.
    pub upper_half_width: f64,
    /// Half-width of the lower base, pixels.
    pub lower_half_width: f64,
    /// Depth used for drawing order: the mean of the two bases' depths, metres.
    pub depth: f64,
}

impl Trapezoid {
    /// The four corners, in order around the boundary.
    pub fn corners(&self) -> [Point2<f64>; 4] {
        let axis = self.lower - self.upper;
        let len = axis.norm();
        // A keypart seen end-on has no image axis: use a square (x as the axis).
        let (dir, upper, lower) = if len < 1e-9 {
            let h = self.upper_half_width.max(self.lower_half_width);
            let d = Vector2::x();
            (d, self.upper - d * h, self.lower + d * h)
        } else {
            (axis / len, self.upper, self.lower)
        };
        let n = Vector2::new(-dir.y, dir.x);
        [
            upper - n * self.upper_half_width,
            upper + n * self.upper_half_width,
            lower + n * self.lower_half_width,
            lower - n * self.lower_half_width,
        ]
    }

    /// Whether the pixel centre `p` lies inside (or on) the trapezoid.
    pub fn contains(&self, p: &Point2<f64>) -> bool {
        inside_quad(&self.corners(), p)
    }
}

/// Whether `p` lies inside (or on) the convex quadrilateral `c` (either orientation).
fn inside_quad(c: &[Point2<f64>; 4], p: &Point2<f64>) -> bool {
    let mut sign = 0.0;
    for i in 0..4 {
        let (a, b) = (c[i], c[(i + 1) % 4]);
        let cross = (b - a).perp(&(p - a));
        if cross.abs() < 1e-12 {
            continue;
        }
        if sign == 0.0 {
            sign = cross.signum();
        } else if cross.signum() != sign {
            return false;
        }
    }
    sign != 0.0
}

/// A base midpoint in the image and, where known, its depth from fused keypoints.
type BaseMidpoint = (Point2<f64>, Option<f64>);

/// The base midpoints of a keypart in the image, from its mask keypoints: limb segments
/// run from their joint keypoint to their end keypoint; the torso from the shoulders'
/// midpoint to the hips'; the head along the line from the shoulders' midpoint through the
/// ears' midpoint, placed by the body model's neck and head lengths.
fn base_midpoints(
    part: Keypart,
    kps: &[MaskKeypoint; Keypoint::COUNT],
    model: &BodyModel,
) -> (BaseMidpoint, BaseMidpoint) {
    use Keypoint::*;
    let at = |k: Keypoint| (kps[k.index()].pixel, kps[k.index()].depth);
    let mid = |a: Keypoint, b: Keypoint| {
        let (pa, da) = at(a);
        let (pb, db) = at(b);
        let d = match (da, db) {
            (Some(x), Some(y)) => Some(0.5 * (x + y)),
            (x, y) => x.or(y),
        };
        (nalgebra::center(&pa, &pb), d)
    };
    match part {
        Keypart::Torso => (mid(LeftShoulder, RightShoulder), mid(LeftHip, RightHip)),
        Keypart::Head => {
            let (neck, dn) = mid(LeftShoulder, RightShoulder);
            let (ears, de) = mid(LeftEar, RightEar);
            let head = model.part(Keypart::Head);
            let centre = model.neck_length + 0.5 * head.length;
            let along = |s: f64| neck + (ears - neck) * (s / centre);
            let d = de.or(dn);
            (
                (along(model.neck_length + head.length), d),
                (along(model.neck_length), d),
            )
        }
        _ => {
            let joint = part.joint().map_or(Nose, |j| j.keypoints()[0]);
            let end = part.end_keypoint().unwrap_or(joint);
            (at(joint), at(end))
        }
    }
}

/// Eq. 13: the trapezoid of a present keypart in one camera. Each base's depth is the depth
/// slice at its midpoint; where the image has no valid depth there, the fused keypoints'
/// depth stands in. `Ok(None)` when neither gives a depth (the keypart is not drawn in this
/// camera).
pub fn trapezoid<S: DepthSampler>(
    part: Keypart,
    camera: &Camera,
    model: &BodyModel,
    kps: &[MaskKeypoint; Keypoint::COUNT],
    depth: &DepthImage,
    sampler: &S,
) -> Result<Option<Trapezoid>> {
    let ((upper, du), (lower, dl)) = base_midpoints(part, kps, model);
    let f = camera.intrinsics().focal();
    let radius = model.part(part).radius;
    let base_depth = |p: &Point2<f64>, fallback: Option<f64>| -> Result<Option<f64>> {
        Ok(sampler.sample(depth, p)?.or(fallback).filter(|d| *d > 0.0))
    };
    let (Some(d_up), Some(d_lo)) = (base_depth(&upper, du)?, base_depth(&lower, dl)?) else {
        return Ok(None);
    };
    Ok(Some(Trapezoid {
        part,
        upper,
        lower,
        upper_half_width: f * radius / d_up,
        lower_half_width: f * radius / d_lo,
        depth: 0.5 * (d_up + d_lo),
    }))
}

/// Label of a pixel with no keypart.
pub const NO_PART: u8 = u8::MAX;

/// Half-width, pixels, of the band around a trapezoid row's crossings where pixel centres
/// are settled by the exact inside test: far wider than the crossings' rounding, far
/// narrower than a pixel.
const EDGE_BAND: f64 = 1e-6;

/// One keypart label per pixel (`NO_PART` for none).
#[derive(Debug, Clone, PartialEq)]
pub struct LabelImage {
    width: u32,
    height: u32,
    /// Rows `rows.0..rows.1` and columns `cols.0..cols.1` (the union of the trapezoids'
    /// boxes, clipped to the image) may hold labels; every pixel outside is `NO_PART`.
    rows: (u32, u32),
    /// Likewise for columns.
    cols: (u32, u32),
    /// The window's labels, row-major, `cols.1 − cols.0` a row.
    labels: Vec<u8>,
    /// Per window row, the image columns `spans[i].0..spans[i].1` that may hold labels
    /// (empty when `.0 >= .1`).
    spans: Vec<(u32, u32)>,
    /// Per keypart, the pixels drawn for it (an upper bound on its labels).
    painted: [usize; Keypart::COUNT],
}

impl LabelImage {
    /// Draws `trapezoids` from the farthest to the nearest (painter's order), so each pixel
    /// ends up with the nearest keypart that covers it — at most one. Only the window that
    /// the trapezoids cover is stored.
    pub fn draw(width: u32, height: u32, trapezoids: &[Trapezoid]) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(HctError::Empty {
                what: "label image",
            });
        }
        let mut order: Vec<&Trapezoid> = trapezoids.iter().collect();
        order.sort_by(|a, b| b.depth.total_cmp(&a.depth));
        // Each trapezoid's corners and pixel box (clipped), then the window of them all.
        let mut boxes = Vec::with_capacity(order.len());
        let (mut rows, mut cols) = ((height, 0), (width, 0));
        for t in order {
            let c = t.corners();
            if c.iter().any(|p| !p.x.is_finite() || !p.y.is_finite()) {
                return Err(HctError::NonFinite { what: "trapezoid" });
            }
            let fold = |f: fn(f64, f64) -> f64, init: f64, g: fn(&Point2<f64>) -> f64| {
                c.iter().map(g).fold(init, f)
            };
            let u0 = fold(f64::min, f64::INFINITY, |p| p.x).floor().max(0.0);
            let u1 = fold(f64::max, f64::NEG_INFINITY, |p| p.x)
                .ceil()
                .min(f64::from(width) - 1.0);
            let v0 = fold(f64::min, f64::INFINITY, |p| p.y).floor().max(0.0);
            let v1 = fold(f64::max, f64::NEG_INFINITY, |p| p.y)
                .ceil()
                .min(f64::from(height) - 1.0);
            if u0 > u1 || v0 > v1 {
                continue;
            }
            rows = (rows.0.min(v0 as u32), rows.1.max(v1 as u32 + 1));
            cols = (cols.0.min(u0 as u32), cols.1.max(u1 as u32 + 1));
            boxes.push((t, c, (u0, u1, v0, v1)));
        }
        if boxes.is_empty() {
            rows = (0, 0);
            cols = (0, 0);
        }
        let ww = (cols.1 - cols.0) as usize;
        let mut labels = vec![NO_PART; ww * (rows.1 - rows.0) as usize];
        let mut spans = vec![(width, 0u32); (rows.1 - rows.0) as usize];
        let mut painted = [0usize; Keypart::COUNT];
        for (t, c, (u0, u1, v0, v1)) in boxes {
            for v in v0 as usize..=v1 as usize {
                // The row's run inside the convex quad, from its edges' crossings.
                let y = v as f64;
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for i in 0..4 {
                    let (a, b) = (c[i], c[(i + 1) % 4]);
                    if (a.y <= y && y <= b.y) || (b.y <= y && y <= a.y) {
                        // A horizontal edge on this row spans both its ends; any other edge
                        // crosses the row at one x.
                        let (x0, x1) = if (b.y - a.y).abs() < 1e-12 {
                            (a.x.min(b.x), a.x.max(b.x))
                        } else {
                            let x = a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y);
                            (x, x)
                        };
                        lo = lo.min(x0);
                        hi = hi.max(x1);
                    }
                }
                if lo > hi {
                    continue;
                }
                // The row meets the convex quad in [lo, hi]: pixels more than `EDGE_BAND`
                // inside are in, those more than `EDGE_BAND` outside are out, and only the
                // (rare) pixel centres within the band take the exact test.
                let (first, last) = (
                    ceil_i64(lo - EDGE_BAND).max(u0 as i64),
                    floor_i64(hi + EDGE_BAND).min(u1 as i64),
                );
                if first > last {
                    continue;
                }
                let wv = v - rows.0 as usize;
                let row = &mut labels[wv * ww..(wv + 1) * ww];
                let c0 = cols.0 as i64;
                let (i0, i1) = (
                    (floor_i64(lo + EDGE_BAND) + 1).max(first),
                    (ceil_i64(hi - EDGE_BAND) - 1).min(last),
                );
                let part = t.part as u8;
                let exact = |u: i64, row: &mut [u8]| {
                    if inside_quad(&c, &Point2::new(u as f64, y)) {
                        row[(u - c0) as usize] = part;
                    }
                };
                if i0 <= i1 {
                    for u in first..i0 {
                        exact(u, row);
                    }
                    row[(i0 - c0) as usize..=(i1 - c0) as usize].fill(part);
                    for u in i1 + 1..=last {
                        exact(u, row);
                    }
                } else {
                    for u in first..=last {
                        exact(u, row);
                    }
                }
                let span = &mut spans[wv];
                *span = (span.0.min(first as u32), span.1.max(last as u32 + 1));
                painted[t.part.index()] += (last - first + 1) as usize;
            }
        }
        Ok(LabelImage {
            width,
            height,
            rows,
            cols,
            labels,
            spans,
            painted,
        })
    }

    /// The keypart at `(u, v)`, if any (and `None` outside the image).
    pub fn get(&self, u: u32, v: u32) -> Option<Keypart> {
        if u < self.cols.0 || u >= self.cols.1 || v < self.rows.0 || v >= self.rows.1 {
            return None;
        }
        let ww = (self.cols.1 - self.cols.0) as usize;
        Keypart::from_index(usize::from(
            self.labels[(v - self.rows.0) as usize * ww + (u - self.cols.0) as usize],
        ))
    }

    /// The stored window: its rows, its columns and its labels, row-major (every pixel
    /// outside it has no keypart; [`Keypart::index`] values, 255 for none).
    pub fn window(&self) -> (std::ops::Range<u32>, std::ops::Range<u32>, &[u8]) {
        (
            self.rows.0..self.rows.1,
            self.cols.0..self.cols.1,
            &self.labels,
        )
    }

    /// Image size, pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
}

/// Per-keypart world-frame clouds, merged across cameras.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct KeypartClouds {
    /// Indexed by [`Keypart::index`].
    pub clouds: [Vec<Point3<f64>>; Keypart::COUNT],
}

impl KeypartClouds {
    /// The cloud of one keypart.
    pub fn get(&self, part: Keypart) -> &[Point3<f64>] {
        &self.clouds[part.index()]
    }

    /// Empties every cloud, keeping the allocations.
    pub fn clear(&mut self) {
        self.clouds.iter_mut().for_each(Vec::clear);
    }
}

/// One pass over a camera's depth and label images (Algorithm 1, lines 14–21): every
/// labelled pixel with a valid depth in `[min_depth, max_depth]` (the depth pass-through) is
/// back-projected, moved to the world and appended to its keypart's cloud.
///
/// Errors when the images' sizes differ from the camera's.
pub fn extract_clouds(
    camera: &Camera,
    depth: &DepthImage,
    labels: &LabelImage,
    depth_range: (f64, f64),
    out: &mut KeypartClouds,
) -> Result<()> {
    let k = camera.intrinsics();
    for (what, w, h) in [
        ("depth image size", depth.width(), depth.height()),
        ("label image size", labels.width, labels.height),
    ] {
        if w != k.width || h != k.height {
            return Err(HctError::DimensionMismatch {
                what,
                expected: k.width as usize * k.height as usize,
                got: w as usize * h as usize,
            });
        }
    }
    let (lo, hi) = depth_range;
    let rot = camera.pose().rotation.to_rotation_matrix().into_inner();
    let t = camera.pose().translation.vector;
    // The world direction of pixel (u, v)'s ray at unit depth is R·(x_u, y_v, 1): a column
    // term R·(x_u, 0, 0), tabulated, plus a row term R·(0, y_v, 1).
    let col0 = rot.column(0).into_owned();
    let xs: Vec<nalgebra::Vector3<f64>> = (0..k.width)
        .map(|u| col0 * ((f64::from(u) - k.cx) / k.fx))
        .collect();
    let w = k.width as usize;
    for (cloud, &n) in out.clouds.iter_mut().zip(&labels.painted) {
        cloud.reserve(n);
    }
    let (r0, r1) = (labels.rows.0 as usize, labels.rows.1 as usize);
    let (wc0, ww) = (
        labels.cols.0 as usize,
        (labels.cols.1 - labels.cols.0) as usize,
    );
    for v in r0..r1 {
        let (c0, c1) = labels.spans[v - r0];
        if c0 >= c1 {
            continue;
        }
        let (c0, c1) = (c0 as usize, c1 as usize);
        let y = (v as f64 - k.cy) / k.fy;
        let row_dir = rot * nalgebra::Vector3::new(0.0, y, 1.0);
        let row = v * w;
        let lrow_start = (v - r0) * ww + (c0 - wc0);
        let drow = &depth.data()[row + c0..row + c1];
        let lrow = &labels.labels[lrow_start..lrow_start + (c1 - c0)];
        let xrow = &xs[c0..c1];
        for i in 0..lrow.len() {
            let l = lrow[i];
            if l == NO_PART {
                continue;
            }
            // `is_valid_depth` (finite, > 0) and the depth pass-through in one test.
            let d = f64::from(drow[i]);
            if !(d.is_finite() && d > 0.0 && d >= lo && d <= hi) {
                continue;
            }
            let p = (xrow[i] + row_dir) * d + t;
            out.clouds[usize::from(l)].push(Point3::from(p));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trap(part: Keypart, u: f64, depth: f64) -> Trapezoid {
        Trapezoid {
            part,
            upper: Point2::new(u, 10.0),
            lower: Point2::new(u, 40.0),
            upper_half_width: 5.0,
            lower_half_width: 3.0,
            depth,
        }
    }

    #[test]
    fn prior_replaces_only_unfused_low_confidence_keypoints() {
        use crate::heatmap::Keypoint2D;
        let cam = Camera::look_at(
            crate::camera::Intrinsics::default(),
            Point3::new(3.0, 0.0, 1.0),
            Point3::new(0.0, 0.0, 1.0),
            nalgebra::Vector3::z(),
        )
        .unwrap();
        let mut pts = [Keypoint2D {
            pixel: Point2::new(5.0, 5.0),
            confidence: 0.02,
        }; Keypoint::COUNT];
        pts[Keypoint::LeftWrist.index()].confidence = 0.6;
        let det = Detections2D::new(pts).unwrap();
        let mut fused = [None; Keypoint::COUNT];
        fused[Keypoint::Nose.index()] = Some(FusedKeypoint {
            position: Point3::new(0.0, 0.1, 1.6),
            confidence: 0.9,
            views: 1,
        });
        let prior = [Point3::new(0.0, 0.0, 1.0); Keypoint::COUNT];
        let centre = cam.project(&prior[0]).unwrap();
        let m = mask_keypoints_with_prior(&cam, &det, &fused, Some(&prior), 0.1);
        // Fused: projected fusion; confident: the detector; the rest: the prior.
        assert!(
            (m[Keypoint::Nose.index()].pixel - cam.project(&Point3::new(0.0, 0.1, 1.6)).unwrap())
                .norm()
                < 1e-9
        );
        assert_eq!(m[Keypoint::LeftWrist.index()].pixel, Point2::new(5.0, 5.0));
        assert!((m[Keypoint::LeftAnkle.index()].pixel - centre).norm() < 1e-9);
        assert!((m[Keypoint::LeftAnkle.index()].depth.unwrap() - 3.0).abs() < 1e-9);
        // Without a prior it is Eq. 12 as written.
        let plain = mask_keypoints_with_prior(&cam, &det, &fused, None, 0.1);
        assert_eq!(plain, mask_keypoints(&cam, &det, &fused));
    }

    #[test]
    fn nearer_parts_win_overlaps() {
        let far = trap(Keypart::Torso, 20.0, 3.0);
        let near = trap(Keypart::LeftLowerArm, 24.0, 2.0);
        for order in [[far, near], [near, far]] {
            let img = LabelImage::draw(50, 50, &order).unwrap();
            assert_eq!(img.get(23, 20), Some(Keypart::LeftLowerArm));
            assert_eq!(img.get(17, 20), Some(Keypart::Torso));
            assert_eq!(img.get(45, 45), None);
        }
    }

    #[test]
    fn extraction_checks_sizes_and_handles_empty_labels() {
        let cam = Camera::new(
            crate::camera::Intrinsics::new(50.0, 50.0, 10.0, 8.0, 20, 16).unwrap(),
            nalgebra::Isometry3::identity(),
        )
        .unwrap();
        let depth = DepthImage::filled(20, 16, 1.0).unwrap();
        let mut out = KeypartClouds::default();
        let none = LabelImage::draw(20, 16, &[]).unwrap();
        extract_clouds(&cam, &depth, &none, (0.2, 6.0), &mut out).unwrap();
        assert!(out.clouds.iter().all(Vec::is_empty));
        let one = LabelImage::draw(20, 16, &[trap(Keypart::Head, 10.0, 1.0)]).unwrap();
        extract_clouds(&cam, &depth, &one, (0.2, 6.0), &mut out).unwrap();
        assert!(!out.get(Keypart::Head).is_empty());
        assert!(out
            .get(Keypart::Head)
            .iter()
            .all(|p| (p.z - 1.0).abs() < 1e-12));
        let small = LabelImage::draw(10, 16, &[]).unwrap();
        assert!(extract_clouds(&cam, &depth, &small, (0.2, 6.0), &mut out).is_err());
        let bad = DepthImage::filled(20, 15, 1.0).unwrap();
        assert!(extract_clouds(&cam, &bad, &none, (0.2, 6.0), &mut out).is_err());
    }

    #[test]
    fn trapezoid_contains_its_axis_and_not_beyond_its_width() {
        let t = trap(Keypart::Head, 20.0, 1.0);
        assert!(t.contains(&Point2::new(20.0, 25.0)));
        assert!(t.contains(&Point2::new(24.5, 10.5)));
        assert!(!t.contains(&Point2::new(26.0, 11.0)));
        assert!(!t.contains(&Point2::new(20.0, 41.0)));
        assert!(LabelImage::draw(0, 5, &[t]).is_err());
    }
}
