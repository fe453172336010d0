//! Keypart registration benchmarks (issue 3): ICP of a 2000-point cylinder cloud, 30
//! iterations, one thread, for the update rules hct offers. For scale, Open3D 0.20's
//! point-to-point ICP takes 21.7 ms for 2000 points and 30 iterations on a machine like this
//! one (issue 3's figure).
//!
//! Run: `cargo bench -p hct-bench --bench registration`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use hct_core::body::CylinderDims;
use hct_core::icp::{register_cylinder, Correspondence, IcpSettings, Update};
use hct_core::rng::SplitMix64;
use nalgebra::{Isometry3, Point3, Vector3};

fn cloud(dims: &CylinderDims, n: usize, sigma: f64, truth: &Isometry3<f64>) -> Vec<Point3<f64>> {
    let mut rng = SplitMix64::new(9);
    (0..n)
        .map(|_| {
            let a = rng.range(-1.6, 1.6);
            let r = dims.radius + sigma * rng.normal();
            truth * Point3::new(r * a.cos(), r * a.sin(), rng.range(0.0, dims.length))
        })
        .collect()
}

fn icp(c: &mut Criterion) {
    let dims = CylinderDims {
        radius: 0.05,
        length: 0.3,
    };
    let truth = Isometry3::new(Vector3::new(0.2, -0.1, 1.0), Vector3::new(0.3, -0.4, 0.2));
    let data = cloud(&dims, 2000, 0.003, &truth);
    let start = truth
        * Isometry3::new(
            Vector3::new(0.01, -0.005, 0.01),
            Vector3::new(0.05, -0.04, 0.0),
        );
    let mut g = c.benchmark_group("icp 2000 pts x 30 iterations");
    for (name, correspondence, update) in [
        (
            "surface pairing, Gauss-Newton (default)",
            Correspondence::Surface,
            Update::GaussNewton,
        ),
        (
            "surface pairing, closed-form SVD (Eq. 1)",
            Correspondence::Surface,
            Update::ClosedForm,
        ),
        (
            "model cloud 2000 pts brute force, closed-form SVD",
            Correspondence::ModelPoints {
                rings: 40,
                per_ring: 40,
            },
            Update::ClosedForm,
        ),
    ] {
        let settings = IcpSettings {
            max_iterations: 30,
            tolerance: 0.0,
            correspondence,
            update,
            ..IcpSettings::default()
        };
        if matches!(correspondence, Correspondence::ModelPoints { .. }) {
            g.sample_size(10);
        }
        g.bench_function(name, |b| {
            b.iter(|| register_cylinder(black_box(&data), &dims, &start, &settings).unwrap())
        });
    }
    g.finish();
}

/// The keypart stage for one frame: 2 cameras at 640×480, masks, extraction,
/// preprocessing (1 cm voxels, clustering) and hierarchical registration of the 10 keyparts.
fn body_frame(c: &mut Criterion) {
    use hct_core::body::{BodyModel, BodyState};
    use hct_core::depth::DiscMean;
    use hct_core::pipeline::{sense_body, sense_body_with, BodyInput, BodySettings, BodyWorkspace};
    use hct_core::synth;
    let model = BodyModel::default();
    let f = synth::SyntheticFrame::new(1, 2, 5).unwrap();
    let (views, kf) = (f.views(), &f.keypoints);
    let settings = BodySettings::default();
    let sampler = DiscMean::default();
    let rest = BodyState::default();
    let points: usize = {
        let b = sense_body(
            &BodyInput {
                model: &model,
                views: &views,
                keypoints: kf,
                sampler: &sampler,
                robot: &[],
                previous: &rest,
            },
            &settings,
        )
        .unwrap();
        b.clouds.clouds.iter().map(Vec::len).sum()
    };
    eprintln!("keypart stage: {points} points after preprocessing");
    // As a frame loop runs it: one workspace kept across frames; and the same without the
    // checks of the lifts against the body (the limb-length gate and the face seen from
    // behind): what they cost.
    let unchecked = BodySettings {
        limb_length_gate: None,
        face_from_behind: None,
        ..settings.clone()
    };
    // ... and without the face keypoints' test against the shoulders alone.
    let face_unchecked = BodySettings {
        limb_length_gate: settings
            .limb_length_gate
            .map(|g| hct_core::pipeline::LimbLengthGate { face: false, ..g }),
        ..settings.clone()
    };
    for (name, settings) in [
        (
            "keypart stage 2 cams 640x480 (masks+extraction+preprocessing+tree)",
            &settings,
        ),
        ("keypart stage 2 cams 640x480, lifts unchecked", &unchecked),
        (
            "keypart stage 2 cams 640x480, face lifts unchecked",
            &face_unchecked,
        ),
    ] {
        let mut workspace = BodyWorkspace::default();
        c.bench_function(name, |b| {
            b.iter(|| {
                let frame = sense_body_with(
                    &mut workspace,
                    &BodyInput {
                        model: &model,
                        views: black_box(&views),
                        keypoints: kf,
                        sampler: &sampler,
                        robot: &[],
                        previous: &rest,
                    },
                    settings,
                )
                .unwrap();
                black_box(&frame);
                // As a frame loop does: the output's buffers go back for the next frame.
                workspace.recycle(frame);
            })
        });
    }
    // A fresh workspace every frame (`sense_body`): the allocations included.
    c.bench_function("keypart stage, fresh workspace each frame", |b| {
        b.iter(|| {
            sense_body(
                &BodyInput {
                    model: &model,
                    views: black_box(&views),
                    keypoints: kf,
                    sampler: &sampler,
                    robot: &[],
                    previous: &rest,
                },
                &settings,
            )
            .unwrap()
        })
    });
}

criterion_group!(benches, icp, body_frame);
criterion_main!(benches);
