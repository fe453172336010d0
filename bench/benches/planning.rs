//! The planning stack's inner loops (issue 18): a state check of the JAKA Zu7 in a cluttered
//! cell (capsule broad phase, and with the exact mesh narrow phase, which only runs where
//! capsules touch), a certified segment (conservative advancement) and a discrete one at
//! 10 mrad, blocked by a ball and free, and both native smoothers on a five-waypoint path
//! (unchecked, and checked in the cell). One thread. 2026-12-24, this machine: a state
//! 0.58 µs; a free 0.87 rad segment 48 µs certified, 58 µs at 10 mrad; a blocked one about
//! 1 µs either way; septic 20 µs, blended 74 µs (115 µs checked).
//!
//! With the MotionBenchMaker data (`HCT_MBM_DIR`), the UR5's and the Panda's state check
//! and certified segment on their meshes too (issue 17).
//!
//! Run: `cargo bench -p hct-bench --bench planning`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use hct_core::robot::Robot;
use hct_plan::{
    BlendedSmoother, CertifiedMotion, CollisionWorld, DiscreteMotion, FnState, JointState,
    KinematicLimits, MotionValidator, Obstacle, SepticSmoother, StateValidator, TrajectorySmoother,
};
use nalgebra::{Isometry3, Point3, Vector3};

/// The JAKA beside a table top (below its base) with two boxes in reach, and with a ball
/// across the benchmark's segment when `ball`.
fn cell(ball: bool) -> CollisionWorld {
    let mut w = CollisionWorld::new(Robot::jaka_zu7().unwrap(), 0.01).unwrap();
    for o in [
        Obstacle::Box {
            pose: Isometry3::translation(0.6, 0.0, -0.15),
            half: Vector3::new(0.4, 0.6, 0.05),
        },
        Obstacle::Box {
            pose: Isometry3::translation(0.55, 0.3, 0.1),
            half: Vector3::new(0.08, 0.08, 0.1),
        },
        Obstacle::Box {
            pose: Isometry3::translation(-0.45, 0.3, 0.15),
            half: Vector3::new(0.1, 0.05, 0.15),
        },
    ] {
        w.add_obstacle(o).unwrap();
    }
    if ball {
        w.add_obstacle(Obstacle::Sphere {
            centre: Point3::new(0.35, 0.0, 0.45),
            radius: 0.08,
        })
        .unwrap();
    }
    w
}

fn deg(v: [f64; 6]) -> Vec<f64> {
    v.iter().map(|d| d.to_radians()).collect()
}

fn planning(c: &mut Criterion) {
    let world = cell(true);
    let robot = world.robot().clone();
    let meshes = std::sync::Arc::new(hct_plan::mesh::MeshModel::new(&robot).unwrap());
    let exact = meshes.exact(&world);
    let a = deg([25.0, 35.0, 0.0, 50.0, 90.0, 0.0]);
    let b = deg([-25.0, 15.0, 0.0, 30.0, 90.0, 0.0]);
    assert!(
        world.is_valid(&a) && world.is_valid(&b),
        "{:?} {:?}",
        world.contacts(&a),
        world.contacts(&b)
    );
    c.bench_function("is_valid, JAKA, capsules", |bch| {
        bch.iter(|| world.is_valid(black_box(&a)))
    });
    c.bench_function("is_valid, JAKA, exact meshes", |bch| {
        bch.iter(|| exact.is_valid(black_box(&a)))
    });
    // The segment through the ball (the prefilter's bisection finds it) and past it.
    let clear = cell(false);
    for (name, w) in [("blocked", &world), ("free", &clear)] {
        let certified = CertifiedMotion::new(w);
        let discrete = DiscreteMotion {
            state: w,
            resolution: 0.01,
        };
        assert_eq!(certified.is_valid_motion(&a, &b), name == "free");
        c.bench_function(
            &format!("certified segment, JAKA, 0.87 rad, {name}"),
            |bch| bch.iter(|| certified.is_valid_motion(black_box(&a), black_box(&b))),
        );
        c.bench_function(&format!("discrete segment, JAKA, 10 mrad, {name}"), |bch| {
            bch.iter(|| discrete.is_valid_motion(black_box(&a), black_box(&b)))
        });
    }
    let path = vec![
        a.clone(),
        deg([10.0, 50.0, -10.0, 60.0, 80.0, 20.0]),
        deg([-5.0, 40.0, 10.0, 40.0, 95.0, -10.0]),
        deg([-15.0, 25.0, 5.0, 35.0, 90.0, 5.0]),
        b.clone(),
    ];
    let limits = KinematicLimits::uniform(6, 1.57, 6.0, 60.0);
    let any = FnState(|_: &[f64]| true);
    let start = JointState::at_rest(&a);
    c.bench_function("septic retiming, 5 waypoints, 10 ms", |bch| {
        bch.iter(|| {
            SepticSmoother
                .retime(black_box(&path), &start, &limits, 0.01, &any)
                .unwrap()
        })
    });
    let mut blended = BlendedSmoother::default();
    c.bench_function("blended retiming, 5 waypoints, 10 ms", |bch| {
        bch.iter(|| {
            blended
                .retime(black_box(&path), &start, &limits, 0.01, &any)
                .unwrap()
        })
    });
    c.bench_function(
        "blended retiming, 5 waypoints, 10 ms, checked in the cell",
        |bch| {
            bch.iter(|| {
                blended
                    .retime(black_box(&path), &start, &limits, 0.01, &world)
                    .unwrap()
            })
        },
    );
}

/// The MotionBenchMaker UR5 and Panda (issue 17): a state check and a certified segment on
/// the meshes, over seeded states of the first problem of each robot's `table_pick`
/// family: 64 random states within the bounds (valid and not), and 16 segments of 0.3 rad
/// from the problem's start towards random states. Skipped when the data is absent.
fn mbm_checks(c: &mut Criterion) {
    let Some(dir) = hct_bench::mbm::data_dir_or_skip() else {
        return;
    };
    for robot in ["ur5", "panda"] {
        let suite = hct_bench::mbm::load_suite(&dir, robot).unwrap();
        let family = suite
            .families
            .iter()
            .find(|f| f.to_string_lossy().contains("table_pick"))
            .unwrap()
            .clone();
        let (world, problem) = suite.problem(&family, 1).unwrap().unwrap();
        let exact = suite.mesh.exact(&world);
        let mut rng = hct_core::rng::SplitMix64::new(3);
        let mut draw = || -> Vec<f64> {
            suite
                .bounds
                .iter()
                .map(|&(lo, hi)| rng.range(lo, hi))
                .collect()
        };
        let states: Vec<Vec<f64>> = (0..64).map(|_| draw()).collect();
        let segments: Vec<(Vec<f64>, Vec<f64>)> = (0..16)
            .map(|_| {
                let to = draw();
                let d: f64 = to
                    .iter()
                    .zip(&problem.start)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
                    .sqrt();
                let s = (0.3 / d).min(1.0);
                let end = problem
                    .start
                    .iter()
                    .zip(&to)
                    .map(|(a, b)| a + (b - a) * s)
                    .collect();
                (problem.start.clone(), end)
            })
            .collect();
        c.bench_function(
            &format!("is_valid, {robot}, meshes, 64 random states"),
            |bch| {
                bch.iter(|| {
                    states
                        .iter()
                        .filter(|q| exact.is_valid(black_box(q)))
                        .count()
                })
            },
        );
        // The batched screen (8 lanes, f32) against its scalar f64 reference, same states.
        let screen = std::sync::Arc::new(
            hct_plan::batch::BallScreen::from_capsules(&suite.robot, 0.5).unwrap(),
        );
        let scene = screen.scene(&exact).unwrap();
        let nl = suite.robot.links().len();
        let (gl, gp) = (vec![0.0f64; nl], vec![0.0f64; scene.pairs().len()]);
        let (gl32, gp32) = (vec![0.0f32; nl], vec![0.0f32; scene.pairs().len()]);
        let lanes: Vec<Vec<[f32; hct_plan::batch::LANES]>> = states
            .chunks(hct_plan::batch::LANES)
            .map(|c| {
                let refs: Vec<&[f64]> = c.iter().map(Vec::as_slice).collect();
                hct_plan::batch::to_lanes(&refs, suite.robot.dof())
            })
            .collect();
        let mut scratch = hct_plan::batch::Scratch::default();
        c.bench_function(
            &format!("ball screen, {robot}, batched f32, 64 random states"),
            |bch| {
                bch.iter(|| {
                    lanes
                        .iter()
                        .map(|l| {
                            screen
                                .clear_lanes(&scene, black_box(l), 0xFF, &gl32, &gp32, &mut scratch)
                                .unwrap()
                                .count_ones()
                        })
                        .sum::<u32>()
                })
            },
        );
        // The same code one state a pass (the other lanes masked off): what batching buys.
        let single: Vec<Vec<[f32; hct_plan::batch::LANES]>> = states
            .iter()
            .map(|q| hct_plan::batch::to_lanes(&[q.as_slice()], suite.robot.dof()))
            .collect();
        c.bench_function(
            &format!("ball screen, {robot}, f32 one state a pass, 64 random states"),
            |bch| {
                bch.iter(|| {
                    single
                        .iter()
                        .map(|l| {
                            screen
                                .clear_lanes(&scene, black_box(l), 0b1, &gl32, &gp32, &mut scratch)
                                .unwrap()
                                .count_ones()
                        })
                        .sum::<u32>()
                })
            },
        );
        c.bench_function(
            &format!("ball screen, {robot}, scalar f64, 64 random states"),
            |bch| {
                bch.iter(|| {
                    states
                        .iter()
                        .filter(|q| screen.clears_scalar(&scene, &exact, black_box(q), &gl, &gp))
                        .count()
                })
            },
        );
        let motion = CertifiedMotion::new(&exact);
        let swept = CertifiedMotion {
            sweep: 0.02,
            ..CertifiedMotion::new(&exact)
        };
        for (name, m) in [
            ("swept", swept),
            ("swept + screen", swept.with_screen(&screen).unwrap()),
        ] {
            c.bench_function(
                &format!(
                    "certified segment, {robot}, meshes, {name}, 16 of 0.3 rad from the start"
                ),
                |bch| {
                    bch.iter(|| {
                        segments
                            .iter()
                            .filter(|(a, b)| m.is_valid_motion(black_box(a), black_box(b)))
                            .count()
                    })
                },
            );
        }
        c.bench_function(
            &format!("certified segment, {robot}, meshes, 16 of 0.3 rad from the start"),
            |bch| {
                bch.iter(|| {
                    segments
                        .iter()
                        .filter(|(a, b)| motion.is_valid_motion(black_box(a), black_box(b)))
                        .count()
                })
            },
        );
    }
}

criterion_group!(benches, planning, mbm_checks);
criterion_main!(benches);
