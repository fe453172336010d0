//! Perception-core benchmarks (issue 2): heatmap decoding of 17×64×48 heatmaps, and
//! presence + depth slice + lift + fusion for 2 cameras × 17 keypoints, per frame.
//!
//! Run: `cargo bench -p hct-bench --bench perception`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use hct_bench::hrnet_heatmaps;
use hct_core::body::Keypoint;
use hct_core::depth::DiscMean;
use hct_core::fusion::{ConfidenceWeightedFusion, KeypointFuser, KeypointObservation};
use hct_core::heatmap::{decode_heatmaps, CropTransform, DecodeSettings, SubPixel};
use hct_core::pipeline::{CameraView, KeypointEstimator};
use hct_core::presence::PresenceSettings;
use hct_core::synth;

fn decoding(c: &mut Criterion) {
    let hm = hrnet_heatmaps(42);
    let crop = CropTransform::from_box(100.0, 20.0, 192.0, 256.0, 48, 64).unwrap();
    let mut g = c.benchmark_group("decode_17x64x48");
    for (name, subpixel) in [
        ("argmax (Eq. 2-3)", SubPixel::None),
        ("quarter offset", SubPixel::QuarterOffset),
        ("quadratic", SubPixel::Quadratic),
    ] {
        let s = DecodeSettings { subpixel };
        g.bench_function(name, |b| {
            b.iter(|| decode_heatmaps(black_box(&hm), &crop, &s).unwrap())
        });
    }
    g.finish();
}

fn lift_and_fusion(c: &mut Criterion) {
    let mut rng = synth::SplitMix64::new(7);
    let cameras = synth::camera_rig(2).unwrap();
    let pose = synth::default_pose(&synth::random_person(&mut rng)).unwrap();
    let depth: Vec<_> = cameras
        .iter()
        .map(|c| synth::render_depth(c, &pose, 0.0).unwrap())
        .collect();
    let dets: Vec<_> = cameras
        .iter()
        .map(|c| synth::detections(c, &pose, 0.9, 0.5, &mut rng).unwrap())
        .collect();
    let views: Vec<_> = (0..2)
        .map(|i| CameraView {
            camera: &cameras[i],
            depth: &depth[i],
            detections: &dets[i],
        })
        .collect();
    let mut g = c.benchmark_group("presence+depth+lift+fusion 2 cams x 17 kp");
    for radius in [1.0, 3.0, 5.0] {
        let sampler = DiscMean::new(radius).unwrap();
        let mut est = KeypointEstimator::new(
            2,
            PresenceSettings::default(),
            sampler,
            ConfidenceWeightedFusion,
        )
        .unwrap();
        for _ in 0..5 {
            est.estimate(&views).unwrap();
        }
        let lifted = est.estimate(&views).unwrap().existing().count();
        assert!(
            lifted >= 12,
            "the bench frame must lift most keypoints, got {lifted}"
        );
        g.bench_function(format!("disc r = {radius} px"), |b| {
            b.iter(|| est.estimate(black_box(&views)).unwrap())
        });
    }
    g.finish();

    // Eq. 7 then Eq. 8-10 alone, from depths already sampled (what "lift + fusion" names).
    let mut frame = KeypointEstimator::paper(2).unwrap();
    for _ in 0..5 {
        frame.estimate(&views).unwrap();
    }
    let out = frame.estimate(&views).unwrap();
    let depths: Vec<[Option<f64>; Keypoint::COUNT]> = out.cameras.iter().map(|c| c.depth).collect();
    let mut scratch = Vec::with_capacity(2);
    c.bench_function(
        "lift (Eq. 7) + fusion (Eq. 8-10) only, 2 cams x 17 kp",
        |b| {
            b.iter(|| {
                let mut fused = [None; Keypoint::COUNT];
                for kp in Keypoint::ALL {
                    scratch.clear();
                    for (i, cam) in cameras.iter().enumerate() {
                        if let Some(d) = depths[i][kp.index()] {
                            let det = dets[i].get(kp);
                            scratch.push(KeypointObservation {
                                camera: i,
                                position: cam.back_project_world(&det.pixel, d).unwrap(),
                                confidence: det.confidence,
                            });
                        }
                    }
                    fused[kp.index()] = ConfidenceWeightedFusion.fuse(black_box(&scratch)).unwrap();
                }
                fused
            })
        },
    );
}

criterion_group!(benches, decoding, lift_and_fusion);
criterion_main!(benches);
