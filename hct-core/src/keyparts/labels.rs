//! Label images and cloud extraction (paper section 4.3, Algorithm 1 lines 14–21): the
//! trapezoids of [`masks`](super::masks) drawn into a label image from far to near, so nearer
//! keyparts occlude farther ones and every pixel belongs to at most one keypart, and one pass
//! over depth and labels that back-projects every labelled pixel into its keypart's
//! world-frame cloud.

use nalgebra::{Point2, Point3};

use super::masks::{inside_quad, Trapezoid};
use crate::body::Keypart;
use crate::keypoints::depth::DepthImage;
use hct_geom::camera::Camera;
use hct_geom::error::{HctError, Result};
use hct_geom::math::{ceil_i64, floor_i64};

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
        Self::draw_reusing(width, height, trapezoids, None)
    }

    /// [`draw`](Self::draw) into `old`'s buffers (an image of an earlier frame, its
    /// contents overwritten): a frame loop that hands its images back allocates none.
    pub fn draw_reusing(
        width: u32,
        height: u32,
        trapezoids: &[Trapezoid],
        old: Option<LabelImage>,
    ) -> Result<Self> {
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
        let (mut labels, mut spans) = old.map_or((Vec::new(), Vec::new()), |o| (o.labels, o.spans));
        labels.clear();
        labels.resize(ww * (rows.1 - rows.0) as usize, NO_PART);
        spans.clear();
        spans.resize((rows.1 - rows.0) as usize, (width, 0u32));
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
    extract_clouds_strided(camera, depth, labels, depth_range, 1, out)
}

/// [`extract_clouds`] on the pixels whose column and row are multiples of `stride` (a
/// stride of 1 takes every pixel). The voxel filter that follows keeps one point per
/// voxel, so where a voxel spans several pixels (a 1 cm voxel spans 3 pixels of a
/// 640×480 D435 at 2 m) a stride of 2 leaves it occupied and reads a quarter of the pixels.
///
/// Errors when the images' sizes differ from the camera's, or on a stride of 0.
pub fn extract_clouds_strided(
    camera: &Camera,
    depth: &DepthImage,
    labels: &LabelImage,
    depth_range: (f64, f64),
    stride: u32,
    out: &mut KeypartClouds,
) -> Result<()> {
    if stride == 0 {
        return Err(HctError::InvalidSetting {
            name: "pixel_stride",
            reason: "must be >= 1".into(),
        });
    }
    let stride = stride as usize;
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
        cloud.reserve(n / (stride * stride));
    }
    let (r0, r1) = (labels.rows.0 as usize, labels.rows.1 as usize);
    let (wc0, ww) = (
        labels.cols.0 as usize,
        (labels.cols.1 - labels.cols.0) as usize,
    );
    for v in (r0.next_multiple_of(stride)..r1).step_by(stride) {
        let (c0, c1) = labels.spans[v - r0];
        if c0 >= c1 {
            continue;
        }
        let (c0, c1) = ((c0 as usize).next_multiple_of(stride), c1 as usize);
        if c0 >= c1 {
            continue;
        }
        let y = (v as f64 - k.cy) / k.fy;
        let row_dir = rot * nalgebra::Vector3::new(0.0, y, 1.0);
        let row = v * w;
        let lrow_start = (v - r0) * ww + (c0 - wc0);
        let drow = &depth.data()[row + c0..row + c1];
        let lrow = &labels.labels[lrow_start..lrow_start + (c1 - c0)];
        let xrow = &xs[c0..c1];
        for i in (0..lrow.len()).step_by(stride) {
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
    use crate::keyparts::masks::tests::trap;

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
            hct_geom::camera::Intrinsics::new(50.0, 50.0, 10.0, 8.0, 20, 16).unwrap(),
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
        assert!(extract_clouds_strided(&cam, &depth, &one, (0.2, 6.0), 0, &mut out).is_err());
    }

    #[test]
    fn a_stride_takes_the_labelled_pixels_on_its_grid() {
        let cam = Camera::new(
            hct_geom::camera::Intrinsics::new(50.0, 50.0, 10.0, 8.0, 20, 16).unwrap(),
            nalgebra::Isometry3::identity(),
        )
        .unwrap();
        let depth = DepthImage::filled(20, 16, 1.0).unwrap();
        let img = LabelImage::draw(
            20,
            16,
            &[
                trap(Keypart::Head, 9.0, 1.0),
                trap(Keypart::Torso, 13.0, 2.0),
            ],
        )
        .unwrap();
        // Each point back to its pixel (identity pose, depth 1).
        let pixel = |p: &Point3<f64>| ((p.x * 50.0 + 10.0).round(), (p.y * 50.0 + 8.0).round());
        for stride in [1u32, 2, 3] {
            let mut out = KeypartClouds::default();
            extract_clouds_strided(&cam, &depth, &img, (0.2, 6.0), stride, &mut out).unwrap();
            for part in [Keypart::Head, Keypart::Torso] {
                let mut want: Vec<(f64, f64)> = (0..16)
                    .flat_map(|v| (0..20).map(move |u| (u, v)))
                    .filter(|&(u, v)| u % stride == 0 && v % stride == 0)
                    .filter(|&(u, v)| img.get(u, v) == Some(part))
                    .map(|(u, v)| (f64::from(u), f64::from(v)))
                    .collect();
                let mut got: Vec<(f64, f64)> = out.get(part).iter().map(pixel).collect();
                want.sort_by(|a, b| a.partial_cmp(b).unwrap());
                got.sort_by(|a, b| a.partial_cmp(b).unwrap());
                assert!(!want.is_empty());
                assert_eq!(got, want, "stride {stride}, {part:?}");
            }
        }
    }
}
