//! Rendering cost: two D435 cameras at 640×480 and at the half-resolution sweep setting.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion};
use hct_geom::rng::SplitMix64;
use hct_sim::cell::Cell;
use hct_sim::render::render;
use hct_sim::scene::Scene;

fn bench(c: &mut Criterion) {
    for scale in [1.0, 0.5] {
        let mut scene = Scene::paper_scenes().unwrap()[1].clone();
        scene.resolution_scale = scale;
        let mut cell = Cell::new(&scene, 1).unwrap();
        let frame = cell.step(&[]).unwrap();
        let world = cell.world(&frame.robot_q, &frame.truth.pose).unwrap();
        let cams: Vec<_> = frame
            .truth
            .cameras
            .iter()
            .map(|t| t.actual.clone())
            .collect();
        let mut rng = SplitMix64::new(3);
        let k = cams[0].intrinsics();
        c.bench_function(
            &format!("render 2 cameras {}x{} + D435 noise", k.width, k.height),
            |b| {
                b.iter(|| {
                    for cam in &cams {
                        std::hint::black_box(
                            render(cam, &world, Some((&scene.depth, &mut rng))).unwrap(),
                        );
                    }
                })
            },
        );
        c.bench_function(
            &format!(
                "whole cell step {}x{} (2 cameras, truth)",
                k.width, k.height
            ),
            |b| b.iter(|| std::hint::black_box(cell.step(&[]).unwrap())),
        );
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
