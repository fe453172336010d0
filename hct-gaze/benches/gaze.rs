//! One scheduling decision: 2 cameras, M = 5 (target ≤ 1 ms), and the greedy one-step.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion};
use hct_core::body::Keypart;
use hct_gaze::risk::PlannedArm;
use hct_gaze::scenario::Scenario;
use hct_gaze::scheduler::{GazeInput, GazeScheduler, GreedyGaze, HorizonSettings, RecedingHorizon};

fn bench(c: &mut Criterion) {
    let sc = Scenario::new(
        1.3,
        &[
            Keypart::RightLowerArm,
            Keypart::RightUpperArm,
            Keypart::LeftLowerLeg,
        ],
        1.0,
    )
    .unwrap();
    let arm = PlannedArm {
        robot: &sc.robot,
        base: sc.base,
        q_of_t: Scenario::arm_q,
        padding: 0.02,
    };
    let input = GazeInput {
        time: 0.0,
        dt: 0.1,
        mounts: &sc.mounts,
        states: &sc.states,
        intrinsics: &sc.intrinsics,
        belief: &sc.belief,
        arm: &arm,
    };
    let mut rh = RecedingHorizon::new(HorizonSettings::default()).unwrap();
    c.bench_function("receding horizon, 2 cameras, M = 5, beam 8", |b| {
        b.iter(|| std::hint::black_box(rh.decide(&input).unwrap()))
    });
    let mut qp = hct_gaze::smooth::Smoothed::new(
        RecedingHorizon::new(HorizonSettings::default()).unwrap(),
        hct_gaze::smooth::SmoothSettings::default(),
    );
    c.bench_function("receding horizon + command QP (clarabel), 2 cameras", |b| {
        b.iter(|| std::hint::black_box(qp.decide(&input).unwrap()))
    });
    let mut g = GreedyGaze::new(HorizonSettings::default()).unwrap();
    c.bench_function("greedy one-step, 2 cameras", |b| {
        b.iter(|| std::hint::black_box(g.decide(&input).unwrap()))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
