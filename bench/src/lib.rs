//! Fixtures shared by hct's benchmarks: seeded synthetic inputs of the sizes the issues name.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use hct_core::heatmap::Heatmaps;
use hct_core::synth::SplitMix64;
use nalgebra::Point2;

/// HRNet-W32's output size: 17 × 64 × 48.
pub const HEATMAP_SHAPE: (usize, usize, usize) = (17, 64, 48);

/// 17 × 64 × 48 heatmaps with one Gaussian peak (σ = 2 cells) per channel on low noise,
/// peaks drawn from `seed`.
pub fn hrnet_heatmaps(seed: u64) -> Heatmaps {
    let (k, h, w) = HEATMAP_SHAPE;
    let mut rng = SplitMix64::new(seed);
    let data = (0..k * h * w)
        .map(|_| (0.02 * rng.uniform()) as f32)
        .collect();
    let mut hm = Heatmaps::new(k, h, w, data).unwrap();
    for c in 0..k {
        let centre = Point2::new(
            rng.range(2.0, w as f64 - 2.0),
            rng.range(2.0, h as f64 - 2.0),
        );
        hm.splat_gaussian(c, centre, 2.0, rng.range(0.3, 0.95))
            .unwrap();
    }
    hm
}
