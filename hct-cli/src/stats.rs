//! Bounded statistics for the experiments (issue 19: flat memory).
//!
//! A [`Sample`] keeps its values exactly while there are at most [`Sample::KEEP`] of them
//! (every trial of the experiments fits, so `results.json` lists each frame's value), and
//! a log-bucketed histogram of every value it was given: once the values exceed the cap
//! the list is dropped and the quantiles come from the histogram, to within
//! [`Sample::RELATIVE_ERROR`] of the exact nearest-rank quantile. Its memory is bounded
//! whatever the number of frames (the cap's values plus at most one bucket per
//! representable magnitude class), so a cell that runs for days does not grow.

use std::collections::BTreeMap;

use serde::ser::SerializeMap;
use serde::{Serialize, Serializer};

/// Mean of a sample (`None` if empty).
pub fn mean(x: &[f64]) -> Option<f64> {
    (!x.is_empty()).then(|| x.iter().sum::<f64>() / x.len() as f64)
}

/// The `q`-quantile (nearest rank) of a sample (`None` if empty).
pub fn quantile(x: &[f64], q: f64) -> Option<f64> {
    if x.is_empty() {
        return None;
    }
    let mut v = x.to_vec();
    v.sort_by(f64::total_cmp);
    let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    Some(v[i])
}

/// Histogram buckets per factor of two: bucket width 2^(1/SUB).
const SUB: f64 = 128.0;
/// Magnitudes below 2^MIN_EXP fall into the zero bucket.
const MIN_EXP: i32 = -40;
/// Magnitudes above 2^MAX_EXP fall into the last finite bucket.
const MAX_EXP: i32 = 80;
/// 2^MIN_EXP.
const ZERO_BELOW: f64 = 1.0 / (1u64 << 40) as f64;

/// A sample of finite reals with exact values up to a cap and a bounded histogram beyond.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Sample {
    /// The values, in arrival order, while `len() <= KEEP`; emptied (for good) past it.
    kept: Vec<f64>,
    /// Whether `kept` holds every value.
    overflowed: bool,
    /// Count of finite values.
    n: u64,
    sum: f64,
    min: f64,
    max: f64,
    /// Signed bucket key → count (see [`bucket`]).
    buckets: BTreeMap<i32, u64>,
    /// Values that were NaN or infinite (not in the statistics; reported apart).
    non_finite: u64,
}

/// The signed key of `x`'s bucket: 0 for |x| < 2^MIN_EXP, else ±(1 + index of its
/// magnitude class), so keys sort as the values do.
fn bucket(x: f64) -> i32 {
    let a = x.abs();
    if a < ZERO_BELOW {
        return 0;
    }
    let k = (a.log2() * SUB).floor();
    let lo = f64::from(MIN_EXP) * SUB;
    let hi = f64::from(MAX_EXP) * SUB;
    // In range by the clamp; an i32 holds ±(120·128 + 1).
    #[allow(clippy::cast_possible_truncation)]
    let idx = (k.clamp(lo, hi) - lo) as i32 + 1;
    if x < 0.0 {
        -idx
    } else {
        idx
    }
}

/// The value a bucket stands for: the geometric middle of its magnitude class (0 for the
/// zero bucket).
fn representative(key: i32) -> f64 {
    if key == 0 {
        return 0.0;
    }
    let idx = f64::from(key.abs() - 1) + f64::from(MIN_EXP) * SUB;
    let m = ((idx + 0.5) / SUB).exp2();
    if key < 0 {
        -m
    } else {
        m
    }
}

impl Sample {
    /// Values kept exactly (per sample; 8 bytes each).
    pub const KEEP: usize = 1 << 14;
    /// Bound on the relative error of a quantile from the histogram (half a bucket's width,
    /// for values of magnitude 2^-40 to 2^80; smaller ones read as 0).
    pub const RELATIVE_ERROR: f64 = 0.0028;

    /// An empty sample.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one value; a NaN or infinite one is only counted ([`Sample::non_finite`]).
    pub fn push(&mut self, x: f64) {
        if !x.is_finite() {
            self.non_finite += 1;
            return;
        }
        if self.n == 0 {
            self.min = x;
            self.max = x;
        } else {
            self.min = self.min.min(x);
            self.max = self.max.max(x);
        }
        self.n += 1;
        self.sum += x;
        *self.buckets.entry(bucket(x)).or_insert(0) += 1;
        if !self.overflowed {
            if self.kept.len() < Self::KEEP {
                self.kept.push(x);
            } else {
                self.overflowed = true;
                self.kept = Vec::new();
            }
        }
    }

    /// Adds every value of `o` (its exact values if it has them, else its histogram).
    pub fn merge(&mut self, o: &Sample) {
        if o.n == 0 {
            self.non_finite += o.non_finite;
            return;
        }
        if !o.overflowed && !self.overflowed && self.kept.len() + o.kept.len() <= Self::KEEP {
            self.kept.extend_from_slice(&o.kept);
        } else {
            self.overflowed = true;
            self.kept = Vec::new();
        }
        if self.n == 0 {
            self.min = o.min;
            self.max = o.max;
        } else {
            self.min = self.min.min(o.min);
            self.max = self.max.max(o.max);
        }
        self.n += o.n;
        self.sum += o.sum;
        for (k, c) in &o.buckets {
            *self.buckets.entry(*k).or_insert(0) += c;
        }
        self.non_finite += o.non_finite;
    }

    /// Number of finite values.
    pub fn len(&self) -> usize {
        usize::try_from(self.n).unwrap_or(usize::MAX)
    }

    /// Whether no finite value was added.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// NaN or infinite values given to [`Sample::push`].
    pub fn non_finite(&self) -> u64 {
        self.non_finite
    }

    /// Every value in arrival order, while the sample holds them all (`None` past
    /// [`Sample::KEEP`]).
    pub fn values(&self) -> Option<&[f64]> {
        (!self.overflowed).then_some(self.kept.as_slice())
    }

    /// The mean (`None` if empty).
    pub fn mean(&self) -> Option<f64> {
        (self.n > 0).then(|| self.sum / self.n as f64)
    }

    /// The smallest value (`None` if empty).
    pub fn min(&self) -> Option<f64> {
        (self.n > 0).then_some(self.min)
    }

    /// The largest value (`None` if empty).
    pub fn max(&self) -> Option<f64> {
        (self.n > 0).then_some(self.max)
    }

    /// The `q`-quantile, nearest rank (`None` if empty): exact while every value is kept,
    /// else its histogram bucket's middle, clamped into [min, max] (within
    /// [`Sample::RELATIVE_ERROR`]). `q` is clamped into [0, 1].
    pub fn quantile(&self, q: f64) -> Option<f64> {
        if self.n == 0 {
            return None;
        }
        if let Some(v) = self.values() {
            return quantile(v, q);
        }
        if q >= 1.0 {
            return Some(self.max);
        }
        let q = if q.is_nan() { 0.0 } else { q.max(0.0) };
        let rank = ((q * self.n as f64).ceil() as u64).clamp(1, self.n);
        let mut seen = 0u64;
        for (k, c) in &self.buckets {
            seen += c;
            if seen >= rank {
                return Some(representative(*k).clamp(self.min, self.max));
            }
        }
        Some(self.max)
    }

    /// The number of values above `x`: exact while every value is kept, else counted by
    /// bucket (a bucket counts when its middle is above `x`).
    pub fn count_above(&self, x: f64) -> u64 {
        match self.values() {
            Some(v) => v.iter().filter(|e| **e > x).count() as u64,
            None => self
                .buckets
                .iter()
                .filter(|(k, _)| representative(**k) > x)
                .map(|(_, c)| c)
                .sum(),
        }
    }
}

impl FromIterator<f64> for Sample {
    fn from_iter<I: IntoIterator<Item = f64>>(iter: I) -> Self {
        let mut s = Sample::new();
        for x in iter {
            s.push(x);
        }
        s
    }
}

/// A list of the values while the sample holds them all (`results.json`'s per-frame
/// values); past [`Sample::KEEP`], an object `{n, mean, min, max, p50, p95, p99,
/// histogram: true}`.
impl Serialize for Sample {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.values() {
            Some(v) => v.serialize(s),
            None => {
                let mut m = s.serialize_map(Some(8))?;
                m.serialize_entry("n", &self.n)?;
                m.serialize_entry("mean", &self.mean())?;
                m.serialize_entry("min", &self.min())?;
                m.serialize_entry("max", &self.max())?;
                m.serialize_entry("p50", &self.quantile(0.5))?;
                m.serialize_entry("p95", &self.quantile(0.95))?;
                m.serialize_entry("p99", &self.quantile(0.99))?;
                m.serialize_entry("histogram", &true)?;
                m.end()
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use hct_core::rng::SplitMix64;

    #[test]
    fn below_the_cap_it_is_the_exact_sample() {
        let xs = [3.0, -1.0, 2.5, 0.0, 7.0];
        let s: Sample = xs.iter().copied().collect();
        assert_eq!(s.values(), Some(&xs[..]));
        for q in [0.0, 0.2, 0.5, 0.95, 1.0] {
            assert_eq!(s.quantile(q), quantile(&xs, q));
        }
        assert_eq!(s.mean(), Some(2.3));
        assert_eq!(s.count_above(2.5), 2);
        assert_eq!(serde_json::to_string(&s).unwrap(), "[3.0,-1.0,2.5,0.0,7.0]");
    }

    #[test]
    fn past_the_cap_quantiles_stay_within_the_stated_error_and_memory_is_bounded() {
        let mut rng = SplitMix64::new(7);
        let mut all = Vec::new();
        let mut s = Sample::new();
        for _ in 0..(3 * Sample::KEEP) {
            // Signed, over five decades, as errors are.
            let x = (rng.uniform() - 0.3) * 10f64.powf(rng.uniform() * 5.0 - 1.0);
            all.push(x);
            s.push(x);
        }
        assert!(s.values().is_none());
        assert_eq!(s.len(), all.len());
        for q in [0.01, 0.1, 0.5, 0.9, 0.95, 0.99, 1.0] {
            let exact = quantile(&all, q).unwrap();
            let got = s.quantile(q).unwrap();
            assert!(
                (got - exact).abs() <= Sample::RELATIVE_ERROR * exact.abs() + 1e-12,
                "q {q}: {got} vs {exact}"
            );
        }
        // However many values: at most one bucket per magnitude class (2 signs × 120
        // octaves × 128, and zero), whatever their spread.
        for i in 0..200_000 {
            let x = (rng.uniform() - 0.5) * 2f64.powf(rng.uniform() * 240.0 - 120.0);
            s.push(if i % 2 == 0 { x } else { x * 1e10 });
        }
        assert!(s.buckets.len() <= 2 * 120 * 128 + 3, "{}", s.buckets.len());
        assert_eq!(s.kept.capacity(), 0);
        let json = serde_json::to_value(&s).unwrap();
        assert_eq!(json["histogram"], true);
        assert_eq!(json["n"], 3 * Sample::KEEP + 200_000);
    }

    #[test]
    fn merging_is_pushing_every_value() {
        let a: Sample = (0..100).map(f64::from).collect();
        let b: Sample = (100..250).map(f64::from).collect();
        let mut m = a.clone();
        m.merge(&b);
        let all: Sample = (0..250).map(f64::from).collect();
        assert_eq!(m, all);
        // Past the cap by merging: the histogram of the union.
        let big: Sample = (0..Sample::KEEP).map(|i| i as f64).collect();
        let mut m = big.clone();
        m.merge(&big);
        assert!(m.values().is_none());
        assert_eq!(m.len(), 2 * Sample::KEEP);
        let med = m.quantile(0.5).unwrap();
        let exact = (Sample::KEEP / 2 - 1) as f64;
        assert!(
            (med - exact).abs() <= Sample::RELATIVE_ERROR * exact,
            "{med} vs {exact}"
        );
    }

    #[test]
    fn the_zero_bucket_is_below_two_to_min_exp() {
        assert_eq!(ZERO_BELOW, 2f64.powi(MIN_EXP));
        assert_eq!(bucket(0.5 * ZERO_BELOW), 0);
        assert!(bucket(ZERO_BELOW) > 0 && bucket(-ZERO_BELOW) < 0);
        assert!(bucket(1e300) == bucket(1e200) && bucket(1e300) > bucket(1e20));
    }

    #[test]
    fn non_finite_values_are_counted_apart() {
        let s: Sample = [1.0, f64::NAN, f64::INFINITY, 2.0].into_iter().collect();
        assert_eq!(s.len(), 2);
        assert_eq!(s.non_finite(), 2);
        assert_eq!(s.max(), Some(2.0));
        let e = Sample::new();
        assert_eq!((e.quantile(0.5), e.mean(), e.min()), (None, None, None));
    }
}
