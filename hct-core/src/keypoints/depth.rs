//! Depth images and the depth slice of Eq. 6 (the issues' Eq. 7).
//!
//! `d_k = (1 / N_r) Σ_{‖(u_i, v_i) − p_k‖ < r} D(u_i, v_i)`: the mean depth of the pixels
//! whose centres lie strictly within radius `r` of the keypoint.
//!
//! **Deviation from the paper:** a depth camera reports "no data" as 0 (and a processed image
//! may hold NaN). Such pixels are excluded from both the sum and `N_r`; averaging them in would
//! pull the depth towards the camera. A disc with no valid pixel (or one wholly outside the
//! image) gives `None`: the keypoint is not lifted, and never becomes a NaN.

use nalgebra::Point2;

use hct_geom::error::{ensure_finite, HctError, Result};
use hct_geom::math::{ceil_i64, floor_i64};

/// A depth image in metres, row-major. Zero, negative, NaN and infinite values mean "no data".
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    width: u32,
    height: u32,
    data: Vec<f32>,
}

/// Whether a depth value is a measurement (finite and positive).
#[inline]
pub fn is_valid_depth(d: f32) -> bool {
    d.is_finite() && d > 0.0
}

#[cfg(test)]
#[test]
fn bit_test_matches_is_valid_depth() {
    let specials = [
        0.0f32,
        -0.0,
        1e-45,
        -1e-45,
        f32::MIN_POSITIVE,
        f32::MAX,
        -f32::MAX,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::NAN,
        -f32::NAN,
        1.0,
        -1.0,
        0.3,
    ];
    for d in specials {
        let expect = if is_valid_depth(d) { f64::from(d) } else { 0.0 };
        assert_eq!(
            sum_valid(&[d]),
            (expect, usize::from(is_valid_depth(d))),
            "{d}"
        );
        // The masked version over a row: only column 5 counts.
        let mut row = [7.0f32; 12];
        row[5] = d;
        assert_eq!(
            sum_valid_in_row(&row, 5, 5),
            (expect, usize::from(is_valid_depth(d)))
        );
        assert_eq!(
            sum_valid_in_row(&row, 4, 6).1,
            2 + usize::from(is_valid_depth(d))
        );
        assert_eq!(sum_valid_in_row(&row, 9, 11), (21.0, 3));
        assert_eq!(sum_valid_in_row(&row[..3], 0, 2), (21.0, 3));
    }
}

impl DepthImage {
    /// Wraps `data` (length `width · height`). Errors on an empty image or a mis-sized buffer.
    pub fn new(width: u32, height: u32, data: Vec<f32>) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(HctError::Empty {
                what: "depth image",
            });
        }
        let expected = width as usize * height as usize;
        if data.len() != expected {
            return Err(HctError::DimensionMismatch {
                what: "depth image buffer",
                expected,
                got: data.len(),
            });
        }
        Ok(DepthImage {
            width,
            height,
            data,
        })
    }

    /// An image filled with one value.
    pub fn filled(width: u32, height: u32, value: f32) -> Result<Self> {
        Self::new(width, height, vec![value; width as usize * height as usize])
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The raw buffer.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// The raw buffer, mutable.
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// The raw value at `(u, v)`, or `None` outside the image.
    pub fn get(&self, u: u32, v: u32) -> Option<f32> {
        (u < self.width && v < self.height)
            .then(|| self.data[v as usize * self.width as usize + u as usize])
    }

    /// The measurement at `(u, v)`: `None` outside the image or where there is no data.
    pub fn depth(&self, u: u32, v: u32) -> Option<f32> {
        self.get(u, v).filter(|&d| is_valid_depth(d))
    }

    /// Sets the value at `(u, v)`; returns `false` outside the image.
    pub fn set(&mut self, u: u32, v: u32, value: f32) -> bool {
        if u < self.width && v < self.height {
            self.data[v as usize * self.width as usize + u as usize] = value;
            true
        } else {
            false
        }
    }

    /// Calls `f(d)` for each valid depth whose pixel centre is strictly within `radius` of
    /// `centre`. Errors on a non-finite centre or radius.
    pub fn for_each_in_disc(
        &self,
        centre: &Point2<f64>,
        radius: f64,
        mut f: impl FnMut(f32),
    ) -> Result<()> {
        self.for_each_span_in_disc(centre, radius, |row, lo, hi| {
            row[lo..=hi]
                .iter()
                .copied()
                .filter(|&d| is_valid_depth(d))
                .for_each(&mut f)
        })
    }

    /// Calls `f(row, lo, hi)` for each image row holding a run `row[lo..=hi]` of pixels whose
    /// centres lie strictly within `radius` of `centre` (holes included: the caller filters
    /// them).
    ///
    /// Row `v` holds the columns `u` with `|u − c_x| < √(r² − (v − c_y)²)`: the run's ends
    /// come from one square root per row rather than a distance test per pixel. For exact
    /// inputs (a pixel exactly on the circle, as in the tests) this is exact; a centre
    /// within about one rounding error (1e-12 px) of the circle may go either way.
    /// Errors on a non-finite centre or radius.
    pub fn for_each_span_in_disc(
        &self,
        centre: &Point2<f64>,
        radius: f64,
        mut f: impl FnMut(&[f32], usize, usize),
    ) -> Result<()> {
        ensure_finite("depth slice centre", centre.coords.as_slice())?;
        ensure_finite("depth slice radius", &[radius])?;
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        let (cx, cy) = (centre.x, centre.y);
        if cx + radius < -1.0 || cy + radius < -1.0 || cx - radius > w || cy - radius > h {
            return Ok(());
        }
        let r2 = radius * radius;
        let last_col = i64::from(self.width) - 1;
        // Rows with |v − c_y| < r: the smallest integer above c_y − r to the largest below c_y + r.
        let v0 = (floor_i64(cy - radius) + 1).max(0);
        let v1 = (ceil_i64(cy + radius) - 1).min(i64::from(self.height) - 1);
        let stride = self.width as usize;
        for v in v0..=v1 {
            let dv = v as f64 - cy;
            let rest = r2 - dv * dv;
            if rest <= 0.0 {
                continue;
            }
            let half = rest.sqrt();
            let lo = (floor_i64(cx - half) + 1).max(0);
            let hi = (ceil_i64(cx + half) - 1).min(last_col);
            if lo > hi {
                continue;
            }
            let row = v as usize * stride;
            f(&self.data[row..row + stride], lo as usize, hi as usize);
        }
        Ok(())
    }
}

/// Sum and count of the valid depths of `row[lo..=hi]`, branch-free: whole 4-pixel chunks
/// as straight-line code that LLVM packs, then at most three pixels one by one. Sums are kept
/// in `f64`, so the mean of a constant patch is exactly that constant.
#[inline]
fn sum_valid_in_row(row: &[f32], lo: usize, hi: usize) -> (f64, usize) {
    let span = &row[lo..=hi];
    let mut sum = [0.0f64; 4];
    let mut count = [0u32; 4];
    let mut chunks = span.chunks_exact(4);
    for c in &mut chunks {
        for i in 0..4 {
            let valid = valid_bits(c[i]);
            sum[i] += if valid { f64::from(c[i]) } else { 0.0 };
            count[i] += u32::from(valid);
        }
    }
    let (tail_sum, tail_count) = sum_valid(chunks.remainder());
    (
        (sum[0] + sum[1]) + (sum[2] + sum[3]) + tail_sum,
        count.iter().map(|&c| c as usize).sum::<usize>() + tail_count,
    )
}

/// Finite and > 0 exactly when the bit pattern is in `1..=0x7F7F_FFFF` (+0 is 0, +∞ is
/// `0x7F80_0000`, NaNs lie above it, negatives have the sign bit set).
#[inline(always)]
fn valid_bits(d: f32) -> bool {
    d.to_bits().wrapping_sub(1) < 0x7F7F_FFFF
}

/// Scalar sum and count of the valid depths of `span`.
fn sum_valid(span: &[f32]) -> (f64, usize) {
    let mut sum = 0.0f64;
    let mut count = 0usize;
    for &d in span {
        let valid = valid_bits(d);
        sum += if valid { f64::from(d) } else { 0.0 };
        count += usize::from(valid);
    }
    (sum, count)
}

/// Turns a neighbourhood of a depth image into one depth for a keypoint.
pub trait DepthSampler {
    /// The depth at `pixel`, `Ok(None)` when there is no valid depth to use.
    ///
    /// Errors only on bad input (a non-finite pixel).
    fn sample(&self, depth: &DepthImage, pixel: &Point2<f64>) -> Result<Option<f64>>;
}

/// The paper's Eq. 6: mean of valid depths in a disc of radius `r` (pixels).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscMean {
    radius: f64,
}

impl DiscMean {
    /// Errors unless `radius` is finite and positive.
    pub fn new(radius: f64) -> Result<Self> {
        validate_radius(radius)?;
        Ok(DiscMean { radius })
    }

    /// The radius `r`, pixels.
    pub fn radius(&self) -> f64 {
        self.radius
    }
}

impl Default for DiscMean {
    /// `r = 5` pixels.
    fn default() -> Self {
        DiscMean { radius: 5.0 }
    }
}

impl DepthSampler for DiscMean {
    fn sample(&self, depth: &DepthImage, pixel: &Point2<f64>) -> Result<Option<f64>> {
        let mut sum = 0.0f64;
        let mut n = 0usize;
        depth.for_each_span_in_disc(pixel, self.radius, |row, lo, hi| {
            let (s, c) = sum_valid_in_row(row, lo, hi);
            sum += s;
            n += c;
        })?;
        Ok((n > 0).then(|| sum / n as f64))
    }
}

/// Extension: the median of the valid depths in the disc. Robust where the disc straddles a
/// depth edge (a wrist in front of the torso), where the mean lands between the two surfaces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscMedian {
    radius: f64,
}

impl DiscMedian {
    /// Errors unless `radius` is finite and positive.
    pub fn new(radius: f64) -> Result<Self> {
        validate_radius(radius)?;
        Ok(DiscMedian { radius })
    }

    /// The radius `r`, pixels.
    pub fn radius(&self) -> f64 {
        self.radius
    }
}

impl Default for DiscMedian {
    /// `r = 5` pixels, as [`DiscMean`]'s default.
    fn default() -> Self {
        DiscMedian { radius: 5.0 }
    }
}

impl DepthSampler for DiscMedian {
    fn sample(&self, depth: &DepthImage, pixel: &Point2<f64>) -> Result<Option<f64>> {
        let mut values = Vec::new();
        depth.for_each_in_disc(pixel, self.radius, |d| values.push(d))?;
        if values.is_empty() {
            return Ok(None);
        }
        let mid = values.len() / 2;
        let (_, &mut upper, _) = values.select_nth_unstable_by(mid, f32::total_cmp);
        let median = if values.len() % 2 == 1 {
            f64::from(upper)
        } else {
            let lower = values[..mid]
                .iter()
                .copied()
                .fold(f32::NEG_INFINITY, f32::max);
            0.5 * (f64::from(lower) + f64::from(upper))
        };
        Ok(Some(median))
    }
}

fn validate_radius(radius: f64) -> Result<()> {
    if radius.is_finite() && radius > 0.0 {
        Ok(())
    } else {
        Err(HctError::InvalidSetting {
            name: "radius",
            reason: format!("depth slice radius must be finite and > 0, got {radius}"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holes_are_ignored_and_empty_discs_are_none() {
        let mut img = DepthImage::filled(20, 10, 2.0).unwrap();
        img.set(5, 5, 0.0);
        img.set(6, 5, f32::NAN);
        img.set(5, 6, -1.0);
        let s = DiscMean::new(3.0).unwrap();
        assert_eq!(s.sample(&img, &Point2::new(5.0, 5.0)).unwrap(), Some(2.0));
        let holes = DepthImage::filled(20, 10, 0.0).unwrap();
        assert_eq!(s.sample(&holes, &Point2::new(5.0, 5.0)).unwrap(), None);
        assert_eq!(s.sample(&img, &Point2::new(-50.0, 5.0)).unwrap(), None);
        assert_eq!(s.sample(&img, &Point2::new(5.0, 500.0)).unwrap(), None);
        assert!(s.sample(&img, &Point2::new(f64::NAN, 5.0)).is_err());
    }

    #[test]
    fn disc_is_strict() {
        let mut img = DepthImage::filled(9, 9, 1.0).unwrap();
        img.set(6, 4, 4.0); // exactly at distance 2 from (4, 4): excluded for r = 2
        let s = DiscMean::new(2.0).unwrap();
        assert_eq!(s.sample(&img, &Point2::new(4.0, 4.0)).unwrap(), Some(1.0));
        let s = DiscMean::new(2.0001).unwrap();
        assert!(s.sample(&img, &Point2::new(4.0, 4.0)).unwrap().unwrap() > 1.0);
    }

    #[test]
    fn median_resists_an_edge() {
        let mut img = DepthImage::filled(11, 11, 1.0).unwrap();
        for v in 0..11 {
            for u in 7..11 {
                img.set(u, v, 3.0);
            }
        }
        let c = Point2::new(5.0, 5.0);
        let mean = DiscMean::new(3.0)
            .unwrap()
            .sample(&img, &c)
            .unwrap()
            .unwrap();
        let median = DiscMedian::new(3.0)
            .unwrap()
            .sample(&img, &c)
            .unwrap()
            .unwrap();
        assert!(mean > 1.1);
        assert_eq!(median, 1.0);
    }

    #[test]
    fn bad_images_and_settings_are_errors() {
        assert!(DepthImage::new(0, 4, vec![]).is_err());
        assert!(matches!(
            DepthImage::new(2, 2, vec![1.0; 3]),
            Err(HctError::DimensionMismatch { .. })
        ));
        assert!(DiscMean::new(0.0).is_err());
        assert!(DiscMedian::new(f64::NAN).is_err());
    }
}
