//! One scheduling decision: 2 cameras, M = 5 (target ≤ 1 ms with the command QP), 4 cameras
//! (target ≤ 2 ms), the greedy one-step, and the command QP alone, kept between cycles or
//! built afresh.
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
    // Four cameras: the scenario's two mounts, each twice over (the beam's joint candidates
    // grow with the cameras; where they stand matters less).
    let (mounts4, states4, intr4): (Vec<_>, Vec<_>, Vec<_>) = (
        sc.mounts.iter().chain(&sc.mounts).cloned().collect(),
        sc.states.iter().chain(&sc.states).cloned().collect(),
        sc.intrinsics
            .iter()
            .chain(&sc.intrinsics)
            .cloned()
            .collect(),
    );
    let input4 = GazeInput {
        mounts: &mounts4,
        states: &states4,
        intrinsics: &intr4,
        ..input
    };
    let mut qp4 = hct_gaze::smooth::Smoothed::new(
        RecedingHorizon::new(HorizonSettings::default()).unwrap(),
        hct_gaze::smooth::SmoothSettings::default(),
    );
    c.bench_function("receding horizon + command QP (clarabel), 4 cameras", |b| {
        b.iter(|| std::hint::black_box(qp4.decide(&input4).unwrap()))
    });
    let s = hct_gaze::smooth::SmoothSettings::default();
    let limits = sc.mounts[0].limits();
    let st = sc.states[0];
    c.bench_function("command QP, one axis, built afresh", |b| {
        b.iter(|| {
            hct_gaze::smooth::smooth_axis(
                hct_gaze::smooth::AxisState {
                    angle: st.pan,
                    rate: st.pan_rate,
                },
                0.7,
                &hct_gaze::smooth::AxisLimits {
                    range: limits.pan,
                    max_speed: limits.max_speed,
                    max_accel: limits.max_accel,
                },
                0.1,
                &s,
            )
            .unwrap()
        })
    });
    let mut kept = hct_gaze::smooth::AxisQp::default();
    c.bench_function("command QP, one axis, kept (update_q, update_b)", |b| {
        b.iter(|| {
            kept.solve(
                hct_gaze::smooth::AxisState {
                    angle: st.pan,
                    rate: st.pan_rate,
                },
                0.7,
                &hct_gaze::smooth::AxisLimits {
                    range: limits.pan,
                    max_speed: limits.max_speed,
                    max_accel: limits.max_accel,
                },
                0.1,
                &s,
            )
            .unwrap()
        })
    });
    let mut g = GreedyGaze::new(HorizonSettings::default()).unwrap();
    c.bench_function("greedy one-step, 2 cameras", |b| {
        b.iter(|| std::hint::black_box(g.decide(&input).unwrap()))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
