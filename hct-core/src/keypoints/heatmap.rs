//! Heatmap decoding (Eq. 2–3 of the paper's source numbering; the issues cite them as Eq. 3–4).
//!
//! A top-down keypoint network (HRNet) returns one heatmap `H_k` of `W' × H'` cells per
//! keypoint for a crop of the image. The keypoint's position is the peak's location,
//! `p_k = argmax H_k`, and its confidence the peak's value, `c_k = max H_k`. The crop's affine
//! transform ([`CropTransform`]) maps heatmap coordinates back to image pixels.
//!
//! Ties are broken by the first cell in row-major order. The peak value is clamped to
//! `[0, 1]` (regressed heatmaps overshoot slightly; Eq. 3 defines `c_k ∈ (0, 1)`), and a
//! heatmap holding NaN or ±∞ is an error, never a guess.

use nalgebra::{Matrix2, Point2, Vector2};
use serde::{Deserialize, Serialize};

use crate::body::Keypoint;
use hct_geom::error::{ensure_confidence, ensure_finite, HctError, Result};

/// `K` heatmaps of `height × width` cells, row-major, channel-major (`K × H' × W'`).
#[derive(Debug, Clone, PartialEq)]
pub struct Heatmaps {
    channels: usize,
    height: usize,
    width: usize,
    data: Vec<f32>,
}

impl Heatmaps {
    /// Wraps `data` (length `channels · height · width`). Errors on a zero dimension or a
    /// mis-sized buffer.
    pub fn new(channels: usize, height: usize, width: usize, data: Vec<f32>) -> Result<Self> {
        if channels == 0 || height == 0 || width == 0 {
            return Err(HctError::Empty { what: "heatmaps" });
        }
        let expected = channels
            .checked_mul(height)
            .and_then(|n| n.checked_mul(width))
            .ok_or(HctError::DimensionMismatch {
                what: "heatmap size",
                expected: usize::MAX,
                got: data.len(),
            })?;
        if data.len() != expected {
            return Err(HctError::DimensionMismatch {
                what: "heatmap buffer",
                expected,
                got: data.len(),
            });
        }
        Ok(Heatmaps {
            channels,
            height,
            width,
            data,
        })
    }

    /// All-zero heatmaps.
    pub fn zeros(channels: usize, height: usize, width: usize) -> Result<Self> {
        let n = channels
            .checked_mul(height)
            .and_then(|n| n.checked_mul(width))
            .filter(|n| *n <= MAX_HEATMAP_ELEMENTS)
            .ok_or(HctError::InvalidSetting {
                name: "heatmap size",
                reason: format!(
                    "{channels} × {height} × {width} exceeds {MAX_HEATMAP_ELEMENTS} values"
                ),
            })?;
        Self::new(channels, height, width, vec![0.0; n])
    }

    /// Number of channels `K`.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Heatmap height `H'` (rows).
    pub fn height(&self) -> usize {
        self.height
    }

    /// Heatmap width `W'` (columns).
    pub fn width(&self) -> usize {
        self.width
    }

    /// The raw buffer.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// One channel, row-major; `None` when `k >= channels`.
    pub fn channel(&self, k: usize) -> Option<&[f32]> {
        let n = self.height * self.width;
        self.data.get(k * n..(k + 1) * n)
    }

    /// One channel, mutable; `None` when `k >= channels`.
    pub fn channel_mut(&mut self, k: usize) -> Option<&mut [f32]> {
        let n = self.height * self.width;
        self.data.get_mut(k * n..(k + 1) * n)
    }

    /// Adds `amplitude · exp(-|x - centre|² / 2σ²)` to channel `k` (the training target of
    /// HRNet-style networks). Used by the simulated detector, tests and benches.
    ///
    /// Errors on an unknown channel, non-finite input or `sigma` outside
    /// `(0, MAX_SPLAT_SIGMA]`; a centre far outside the map touches nothing.
    pub fn splat_gaussian(
        &mut self,
        k: usize,
        centre: Point2<f64>,
        sigma: f64,
        amplitude: f64,
    ) -> Result<()> {
        ensure_finite("gaussian splat", &[centre.x, centre.y, sigma, amplitude])?;
        if !(sigma > 0.0 && sigma <= MAX_SPLAT_SIGMA) {
            return Err(HctError::InvalidSetting {
                name: "sigma",
                reason: format!("must be in (0, {MAX_SPLAT_SIGMA}] heatmap cells, got {sigma}"),
            });
        }
        let (w, h) = (self.width, self.height);
        let ch = self.channel_mut(k).ok_or(HctError::DimensionMismatch {
            what: "heatmap channel",
            expected: k + 1,
            got: 0,
        })?;
        let reach = 3.0 * sigma;
        // The covered cells, clamped in floating point before any cast (a centre of 1e19 px
        // must not wrap an index).
        let first = |c: f64, n: usize| (c - reach).floor().clamp(0.0, n as f64) as i64;
        let last = |c: f64, n: usize| (c + reach).ceil().clamp(-1.0, n as f64 - 1.0) as i64;
        let (x0, x1) = (first(centre.x, w), last(centre.x, w));
        let (y0, y1) = (first(centre.y, h), last(centre.y, h));
        let inv = 1.0 / (2.0 * sigma * sigma);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let d2 = (x as f64 - centre.x).powi(2) + (y as f64 - centre.y).powi(2);
                let cell = &mut ch[y as usize * w + x as usize];
                *cell += (amplitude * (-d2 * inv).exp()) as f32;
            }
        }
        Ok(())
    }
}

/// The widest Gaussian [`Heatmaps::splat_gaussian`] draws, heatmap cells (wider, `2σ²`
/// is no longer a number to divide by).
pub const MAX_SPLAT_SIGMA: f64 = 1e6;

/// The most values one [`Heatmaps`] may hold (256 MB of `f32`; a 17-channel 256 × 192 stack
/// holds 0.8 M).
pub const MAX_HEATMAP_ELEMENTS: usize = 1 << 26;

/// An affine map from heatmap coordinates to image pixels: `p_img = A · p_heat + b`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CropTransform {
    /// Linear part `A`.
    pub linear: Matrix2<f64>,
    /// Offset `b`.
    pub offset: Vector2<f64>,
}

impl CropTransform {
    /// The identity (heatmap cells are image pixels).
    pub fn identity() -> Self {
        CropTransform {
            linear: Matrix2::identity(),
            offset: Vector2::zeros(),
        }
    }

    /// A general affine map. Errors on non-finite entries or a singular `A`.
    pub fn new(linear: Matrix2<f64>, offset: Vector2<f64>) -> Result<Self> {
        ensure_finite("crop transform", linear.as_slice())?;
        ensure_finite("crop transform", offset.as_slice())?;
        if linear.determinant().abs() < 1e-12 {
            return Err(HctError::Degenerate {
                what: "crop transform",
                reason: "singular linear part".to_owned(),
            });
        }
        Ok(CropTransform { linear, offset })
    }

    /// The map for an axis-aligned crop box whose *edges* are at `left, top` and which spans
    /// `box_width × box_height` pixels, resized to a `heat_width × heat_height` heatmap.
    /// Cell centres map to the centres of the image regions they cover:
    /// `u = left + (x + 0.5) · box_width / heat_width`. A whole image of size `W × H` is the
    /// box `(-0.5, -0.5, W, H)`.
    pub fn from_box(
        left: f64,
        top: f64,
        box_width: f64,
        box_height: f64,
        heat_width: usize,
        heat_height: usize,
    ) -> Result<Self> {
        ensure_finite("crop box", &[left, top, box_width, box_height])?;
        if box_width <= 0.0 || box_height <= 0.0 || heat_width == 0 || heat_height == 0 {
            return Err(HctError::Degenerate {
                what: "crop box",
                reason: "box and heatmap must have positive size".to_owned(),
            });
        }
        let sx = box_width / heat_width as f64;
        let sy = box_height / heat_height as f64;
        Self::new(
            Matrix2::new(sx, 0.0, 0.0, sy),
            Vector2::new(left + 0.5 * sx, top + 0.5 * sy),
        )
    }

    /// Heatmap coordinates to image pixels.
    pub fn apply(&self, p: &Point2<f64>) -> Point2<f64> {
        Point2::from(self.linear * p.coords + self.offset)
    }

    /// Image pixels to heatmap coordinates. Errors if `A` is singular (only possible for a
    /// transform built field-by-field, bypassing [`CropTransform::new`]).
    pub fn invert(&self, p: &Point2<f64>) -> Result<Point2<f64>> {
        let inv = self.linear.try_inverse().ok_or(HctError::Degenerate {
            what: "crop transform",
            reason: "singular linear part".to_owned(),
        })?;
        Ok(Point2::from(inv * (p.coords - self.offset)))
    }
}

/// How the peak location is refined below one heatmap cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SubPixel {
    /// The paper's Eq. 2: the argmax cell itself.
    #[default]
    None,
    /// HRNet's reference post-processing: shift a quarter cell towards the larger neighbour
    /// along each axis.
    QuarterOffset,
    /// Fit a parabola through the peak and its two neighbours along each axis and take its
    /// vertex (clamped to ±0.5 cell). Exact for a sampled quadratic; within a few hundredths of
    /// a cell for a Gaussian with σ ≥ 1.5 cells.
    Quadratic,
}

/// Settings for heatmap decoding.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct DecodeSettings {
    /// Sub-pixel refinement.
    pub subpixel: SubPixel,
}

/// A heatmap peak, in heatmap coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    /// Column (x) of the peak, refined if asked.
    pub x: f64,
    /// Row (y) of the peak, refined if asked.
    pub y: f64,
    /// Peak value, unclamped.
    pub value: f32,
}

/// A 2D keypoint in image pixels with its confidence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Keypoint2D {
    /// Image position `p_k`, pixels.
    pub pixel: Point2<f64>,
    /// Confidence `c_k ∈ [0, 1]`.
    pub confidence: f64,
}

/// One camera's 2D detections of the 17 COCO keypoints (the paper's `p`, `c`, Eq. 4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detections2D {
    points: [Keypoint2D; Keypoint::COUNT],
}

impl Detections2D {
    /// Validated detections: every pixel finite and every confidence in `[0, 1]`. A pixel
    /// outside the image is allowed (a detector's guess at an out-of-view keypoint); it is
    /// simply never lifted.
    pub fn new(points: [Keypoint2D; Keypoint::COUNT]) -> Result<Self> {
        for p in &points {
            ensure_finite("keypoint pixel", p.pixel.coords.as_slice())?;
            ensure_confidence("keypoint", p.confidence)?;
        }
        Ok(Detections2D { points })
    }

    /// One keypoint's detection.
    pub fn get(&self, kp: Keypoint) -> &Keypoint2D {
        &self.points[kp.index()]
    }

    /// All 17, in COCO order.
    pub fn points(&self) -> &[Keypoint2D; Keypoint::COUNT] {
        &self.points
    }

    /// The confidence vector `c` of Eq. 4.
    pub fn confidences(&self) -> [f64; Keypoint::COUNT] {
        self.points.map(|p| p.confidence)
    }
}

/// The argmax and max of every channel (Eq. 2–3), in heatmap coordinates.
///
/// Errors on a NaN or infinite cell.
pub fn decode_peaks(heatmaps: &Heatmaps, settings: &DecodeSettings) -> Result<Vec<Peak>> {
    let (w, h) = (heatmaps.width, heatmaps.height);
    let n = w * h;
    heatmaps
        .data
        .chunks_exact(n)
        .map(|ch| {
            let (idx, value) = argmax_channel(ch, w)?;
            let (cx, cy) = (idx % w, idx / w);
            let (dx, dy) = match settings.subpixel {
                SubPixel::None => (0.0, 0.0),
                SubPixel::QuarterOffset => (
                    quarter(ch, cx, cy, w, h, true),
                    quarter(ch, cx, cy, w, h, false),
                ),
                SubPixel::Quadratic => (
                    parabola(ch, cx, cy, w, h, true),
                    parabola(ch, cx, cy, w, h, false),
                ),
            };
            Ok(Peak {
                x: cx as f64 + dx,
                y: cy as f64 + dy,
                value,
            })
        })
        .collect()
}

/// Decodes 17-channel COCO heatmaps into image-space [`Detections2D`] through `crop`.
///
/// Errors when the heatmaps do not have 17 channels or hold a non-finite cell.
pub fn decode_heatmaps(
    heatmaps: &Heatmaps,
    crop: &CropTransform,
    settings: &DecodeSettings,
) -> Result<Detections2D> {
    if heatmaps.channels != Keypoint::COUNT {
        return Err(HctError::DimensionMismatch {
            what: "COCO heatmap channels",
            expected: Keypoint::COUNT,
            got: heatmaps.channels,
        });
    }
    let peaks = decode_peaks(heatmaps, settings)?;
    let mut points = [Keypoint2D {
        pixel: Point2::origin(),
        confidence: 0.0,
    }; Keypoint::COUNT];
    for (out, peak) in points.iter_mut().zip(&peaks) {
        *out = Keypoint2D {
            pixel: crop.apply(&Point2::new(peak.x, peak.y)),
            confidence: f64::from(peak.value).clamp(0.0, 1.0),
        };
    }
    Detections2D::new(points)
}

const LANES: usize = 8;

/// Index and value of the first maximum of `ch` (row-major, `w` columns).
///
/// One pass: per-row maxima over `LANES` independent lanes (vectorises to packed max), a
/// poison accumulator (`x · 0` is NaN exactly for non-finite `x`) for the error check, then
/// a scan of the winning row alone for the first cell equal to its maximum.
fn argmax_channel(ch: &[f32], w: usize) -> Result<(usize, f32)> {
    let mut best_row = 0;
    let mut best = f32::NEG_INFINITY;
    let mut poison = [0.0f32; LANES];
    for (r, row) in ch.chunks_exact(w).enumerate() {
        let mut m = [f32::NEG_INFINITY; LANES];
        let mut chunks = row.chunks_exact(LANES);
        for c in &mut chunks {
            for i in 0..LANES {
                let v = c[i];
                m[i] = if v > m[i] { v } else { m[i] };
                poison[i] += v * 0.0;
            }
        }
        for (i, &v) in chunks.remainder().iter().enumerate() {
            m[i] = if v > m[i] { v } else { m[i] };
            poison[i] += v * 0.0;
        }
        let row_max = m
            .iter()
            .copied()
            .fold(f32::NEG_INFINITY, |a, b| if b > a { b } else { a });
        if row_max > best {
            best = row_max;
            best_row = r;
        }
    }
    if poison.iter().any(|p| p.is_nan()) {
        return Err(HctError::NonFinite { what: "heatmap" });
    }
    let row = &ch[best_row * w..(best_row + 1) * w];
    let col = row.iter().position(|&v| v == best).unwrap_or(0);
    Ok((best_row * w + col, best))
}

fn neighbours(
    ch: &[f32],
    x: usize,
    y: usize,
    w: usize,
    h: usize,
    along_x: bool,
) -> Option<[f64; 3]> {
    let at = |x: usize, y: usize| f64::from(ch[y * w + x]);
    if along_x {
        (x > 0 && x + 1 < w).then(|| [at(x - 1, y), at(x, y), at(x + 1, y)])
    } else {
        (y > 0 && y + 1 < h).then(|| [at(x, y - 1), at(x, y), at(x, y + 1)])
    }
}

fn quarter(ch: &[f32], x: usize, y: usize, w: usize, h: usize, along_x: bool) -> f64 {
    match neighbours(ch, x, y, w, h, along_x) {
        Some([l, _, r]) if r > l => 0.25,
        Some([l, _, r]) if r < l => -0.25,
        _ => 0.0,
    }
}

fn parabola(ch: &[f32], x: usize, y: usize, w: usize, h: usize, along_x: bool) -> f64 {
    match neighbours(ch, x, y, w, h, along_x) {
        Some([l, c, r]) => {
            let curvature = l - 2.0 * c + r;
            if curvature < -1e-12 {
                (0.5 * (l - r) / curvature).clamp(-0.5, 0.5)
            } else {
                0.0
            }
        }
        None => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmax_is_first_maximum_in_row_major_order() {
        let mut hm = Heatmaps::zeros(1, 5, 13).unwrap();
        let ch = hm.channel_mut(0).unwrap();
        ch[2 * 13 + 11] = 0.7;
        ch[3 * 13 + 1] = 0.7;
        ch[4 * 13 + 12] = 0.3;
        let p = decode_peaks(&hm, &DecodeSettings::default()).unwrap();
        assert_eq!((p[0].x, p[0].y, p[0].value), (11.0, 2.0, 0.7));
    }

    /// Issue 19, P1 and P2: a splat far outside the map touches nothing (a centre of 1e19 px
    /// once wrapped an index), a σ too wide to divide by and a size that overflows or is
    /// absurd are errors, not a panic or an abort.
    #[test]
    fn far_splats_and_huge_sizes_do_not_panic() {
        let mut hm = Heatmaps::zeros(1, 8, 8).unwrap();
        for c in [1e19, -1e19, 1e300, -1e300, 9.0, -4.0] {
            hm.splat_gaussian(0, Point2::new(c, c), 2.0, 1.0).unwrap();
            hm.splat_gaussian(0, Point2::new(c, 3.0), MAX_SPLAT_SIGMA, 1e-9)
                .unwrap();
            assert!(hm
                .splat_gaussian(0, Point2::new(c, 3.0), 1e300, 1.0)
                .is_err());
        }
        hm.splat_gaussian(0, Point2::new(3.0, 3.0), 1.0, 1.0)
            .unwrap();
        assert!(hm.data().iter().all(|v| v.is_finite()));
        assert!(hm.channel(0).unwrap()[3 * 8 + 3] > 0.99);
        assert!(Heatmaps::zeros(17, 1 << 62, 1).is_err());
        assert!(Heatmaps::zeros(17, 4_294_967_295, 48).is_err());
        assert!(Heatmaps::zeros(17, 256, 192).is_ok());
    }

    #[test]
    fn non_finite_heatmaps_and_bad_shapes_are_errors() {
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let mut hm = Heatmaps::zeros(2, 4, 9).unwrap();
            hm.channel_mut(1).unwrap()[35] = bad;
            assert_eq!(
                decode_peaks(&hm, &DecodeSettings::default()),
                Err(HctError::NonFinite { what: "heatmap" })
            );
        }
        assert!(Heatmaps::new(1, 2, 2, vec![0.0; 3]).is_err());
        assert!(Heatmaps::new(0, 2, 2, vec![]).is_err());
        let hm = Heatmaps::zeros(3, 4, 4).unwrap();
        assert!(matches!(
            decode_heatmaps(&hm, &CropTransform::identity(), &DecodeSettings::default()),
            Err(HctError::DimensionMismatch { .. })
        ));
        assert!(CropTransform::from_box(0.0, 0.0, 0.0, 1.0, 4, 4).is_err());
        assert!(CropTransform::new(Matrix2::zeros(), Vector2::zeros()).is_err());
    }

    #[test]
    fn confidence_is_clamped_and_crop_maps_cells_to_pixels() {
        let mut hm = Heatmaps::zeros(17, 64, 48).unwrap();
        hm.channel_mut(0).unwrap()[10 * 48 + 20] = 1.3;
        hm.channel_mut(1).unwrap()[0] = -0.2;
        for k in 1..17 {
            hm.channel_mut(k)
                .unwrap()
                .iter_mut()
                .for_each(|v| *v = -0.2);
        }
        // A 192×256 crop at (100, 50): 4 px per cell.
        let crop = CropTransform::from_box(100.0, 50.0, 192.0, 256.0, 48, 64).unwrap();
        let d = decode_heatmaps(&hm, &crop, &DecodeSettings::default()).unwrap();
        assert_eq!(d.get(Keypoint::Nose).confidence, 1.0);
        assert_eq!(d.get(Keypoint::LeftEye).confidence, 0.0);
        let px = d.get(Keypoint::Nose).pixel;
        assert!((px.x - (100.0 + 20.5 * 4.0)).abs() < 1e-12);
        assert!((px.y - (50.0 + 10.5 * 4.0)).abs() < 1e-12);
        let back = crop.invert(&px).unwrap();
        assert!((back.x - 20.0).abs() < 1e-12 && (back.y - 10.0).abs() < 1e-12);
        let whole = CropTransform::from_box(-0.5, -0.5, 48.0, 64.0, 48, 64).unwrap();
        assert_eq!(whole.apply(&Point2::new(3.0, 7.0)), Point2::new(3.0, 7.0));
    }

    #[test]
    fn subpixel_refines_towards_the_true_peak() {
        let mut hm = Heatmaps::zeros(1, 32, 32).unwrap();
        hm.splat_gaussian(0, Point2::new(10.3, 20.8), 2.0, 1.0)
            .unwrap();
        let q = decode_peaks(
            &hm,
            &DecodeSettings {
                subpixel: SubPixel::Quadratic,
            },
        )
        .unwrap()[0];
        assert!(
            (q.x - 10.3).abs() < 0.05 && (q.y - 20.8).abs() < 0.05,
            "{q:?}"
        );
        let a = decode_peaks(
            &hm,
            &DecodeSettings {
                subpixel: SubPixel::QuarterOffset,
            },
        )
        .unwrap()[0];
        assert_eq!((a.x, a.y), (10.25, 20.75));
        let n = decode_peaks(&hm, &DecodeSettings::default()).unwrap()[0];
        assert_eq!((n.x, n.y), (10.0, 21.0));
    }

    #[test]
    fn detections_reject_bad_values() {
        let ok = Keypoint2D {
            pixel: Point2::new(1.0, 2.0),
            confidence: 0.5,
        };
        let mut pts = [ok; 17];
        assert!(Detections2D::new(pts).is_ok());
        pts[3].confidence = 1.5;
        assert!(matches!(
            Detections2D::new(pts),
            Err(HctError::ConfidenceOutOfRange { .. })
        ));
        pts[3].confidence = f64::NAN;
        assert!(Detections2D::new(pts).is_err());
        pts[3] = ok;
        pts[4].pixel.x = f64::INFINITY;
        assert!(matches!(
            Detections2D::new(pts),
            Err(HctError::NonFinite { .. })
        ));
    }
}
