//! Issue 18 (part 5): randomised invariants of the planning stack over seeded cases.
//!
//! * every sample a native smoother retimes is within the velocity and acceleration limits,
//!   the jerk between samples within the jerk limit, and the trajectory runs from the path's
//!   first waypoint to its last, at rest at both;
//! * a motion `CertifiedMotion` certifies is free at a fine resolution;
//! * RRT-Connect's solved paths start at the start, end at the goal, and are valid (every
//!   waypoint, every segment certified) in the world they were planned in.
//!
//! `HCT_PLAN_CASES` sets the number of cases per test (default 200; the long run:
//! `HCT_PLAN_CASES=10000 cargo test --release -p hct-proptests --test planning`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::rng::SplitMix64;
use hct_core::robot::Robot;
use hct_plan::{
    BlendedSmoother, CertifiedMotion, CollisionWorld, FnState, IterationLimit, JointState,
    KinematicLimits, MotionValidator, Obstacle, Planner, Problem, RrtConnect, RrtConnectParams,
    SepticSmoother, StateValidator, TrajectorySmoother, Validity,
};
use nalgebra::{Isometry3, Point3, Vector3};

fn cases() -> usize {
    std::env::var("HCT_PLAN_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200)
}

/// Every sample of `r` within `limits` (velocity and acceleration as sampled, jerk as the
/// acceleration's difference over a period, each with `slack` for the blend's grid), from
/// `path`'s first waypoint to its last, at rest at both ends.
fn assert_retimed_within(
    what: &str,
    path: &[Vec<f64>],
    limits: &KinematicLimits,
    t: &hct_plan::TimedTrajectory,
    slack: f64,
) {
    let (first, last) = (&t.samples[0], t.samples.last().unwrap());
    let end = path.last().unwrap();
    for j in 0..end.len() {
        assert!(
            (first.position[j] - path[0][j]).abs() < 1e-9,
            "{what}: start"
        );
        assert!((last.position[j] - end[j]).abs() < 1e-6, "{what}: end");
        for s in [first, last] {
            assert!(
                s.velocity[j].abs() < 1e-9 && s.acceleration[j].abs() < 1e-9,
                "{what}: rest"
            );
        }
    }
    assert!(
        t.duration.is_finite() && t.duration > 0.0,
        "{what}: duration {}",
        t.duration
    );
    for (k, w) in t.samples.windows(2).enumerate() {
        for j in 0..end.len() {
            let (v, a) = (w[1].velocity[j], w[1].acceleration[j]);
            assert!(
                v.abs() <= limits.velocity[j] * (1.0 + slack) + 1e-12,
                "{what}: sample {k} joint {j} velocity {v}"
            );
            assert!(
                a.abs() <= limits.acceleration[j] * (1.0 + slack) + 1e-12,
                "{what}: sample {k} joint {j} acceleration {a}"
            );
            let jerk = (w[1].acceleration[j] - w[0].acceleration[j]) / t.period;
            assert!(
                jerk.abs() <= limits.jerk[j] * (1.0 + slack) + 1e-9,
                "{what}: sample {k} joint {j} jerk {jerk}"
            );
        }
    }
}

#[test]
fn retimed_samples_stay_within_the_limits() {
    let mut rng = SplitMix64::new(18);
    let free = FnState(|_: &[f64]| true);
    for case in 0..cases() {
        let dim = 1 + (rng.next_u64() % 7) as usize;
        let n = 2 + (rng.next_u64() % 5) as usize;
        let path: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..dim).map(|_| rng.range(-2.0, 2.0)).collect())
            .collect();
        let limits = KinematicLimits {
            velocity: (0..dim).map(|_| rng.range(0.3, 3.0)).collect(),
            acceleration: (0..dim).map(|_| rng.range(1.0, 15.0)).collect(),
            jerk: (0..dim).map(|_| rng.range(10.0, 300.0)).collect(),
        };
        let period = [0.004, 0.01][case % 2];
        let start = JointState::at_rest(&path[0]);
        let septic = SepticSmoother
            .retime(&path, &start, &limits, period, &free)
            .unwrap();
        assert!(septic.status.is_executable());
        // Exact at the samples (the septic law's own derivatives); the jerk between two
        // samples is bounded by its largest value between them.
        assert_retimed_within(
            &format!("septic case {case}"),
            &path,
            &limits,
            &septic.trajectory,
            1e-9,
        );
        let blended = BlendedSmoother::default()
            .retime(&path, &start, &limits, period, &free)
            .unwrap();
        assert!(blended.status.is_executable());
        // The overlaps are checked on a 97-point grid, not between its points: 1 %.
        assert_retimed_within(
            &format!("blended case {case}"),
            &path,
            &limits,
            &blended.trajectory,
            0.01,
        );
        assert!(
            blended.trajectory.duration <= septic.trajectory.duration + 1e-9,
            "case {case}: blending is never slower than stopping at every waypoint"
        );
    }
}

/// The JAKA Zu7 among one to three random spheres and boxes within reach (padding 1 cm).
fn random_world(rng: &mut SplitMix64) -> CollisionWorld {
    let mut world = CollisionWorld::new(Robot::jaka_zu7().unwrap(), 0.01).unwrap();
    for _ in 0..1 + rng.next_u64() % 3 {
        let centre = Point3::new(
            rng.range(-0.9, 0.9),
            rng.range(-0.9, 0.9),
            rng.range(0.0, 1.2),
        );
        // Not on the base.
        if centre.coords.xy().norm() < 0.25 {
            continue;
        }
        let o = if rng.uniform() < 0.5 {
            Obstacle::Sphere {
                centre,
                radius: rng.range(0.05, 0.2),
            }
        } else {
            Obstacle::Box {
                pose: Isometry3::new(centre.coords, Vector3::new(0.0, 0.0, rng.range(-1.0, 1.0))),
                half: Vector3::new(
                    rng.range(0.03, 0.2),
                    rng.range(0.03, 0.2),
                    rng.range(0.03, 0.2),
                ),
            }
        };
        world.add_obstacle(o).unwrap();
    }
    world
}

fn joint_bounds(world: &CollisionWorld) -> Vec<(f64, f64)> {
    world
        .robot()
        .active_joints()
        .map(|j| (j.limits.lower.max(-3.2), j.limits.upper.min(3.2)))
        .collect()
}

#[test]
fn a_certified_motion_is_free_at_a_fine_resolution() {
    let mut rng = SplitMix64::new(5);
    let mut certified = 0;
    for case in 0..cases() {
        let world = random_world(&mut rng);
        let bounds = joint_bounds(&world);
        let Some(a) = world
            .sample_valid(&bounds, &mut rng, 0.0, 200, |_, _| true)
            .unwrap()
        else {
            continue;
        };
        // A segment of up to 1.5 rad in joint space from it, within the limits.
        let b: Vec<f64> = a
            .iter()
            .zip(&bounds)
            .map(|(x, (lo, hi))| (x + rng.range(-0.6, 0.6)).clamp(*lo, *hi))
            .collect();
        if !CertifiedMotion::new(&world).is_valid_motion(&a, &b) {
            continue;
        }
        certified += 1;
        let length = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f64>()
            .sqrt();
        let steps = ((length / 5e-4).ceil() as usize).max(1);
        for k in 0..=steps {
            let s = k as f64 / steps as f64;
            let q: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x + s * (y - x)).collect();
            assert!(
                world.is_valid(&q),
                "case {case}: certified {a:?} → {b:?} collides at {s:.5} (0.5 mrad steps)"
            );
        }
    }
    eprintln!("certified: {certified} of {} segments", cases());
    assert!(
        certified * 5 >= cases(),
        "only {certified} of {} segments certified",
        cases()
    );
}

#[test]
fn planned_paths_connect_start_and_goal_and_are_valid() {
    let mut rng = SplitMix64::new(9);
    let mut solved = 0;
    // Planning costs more than a state check: a fifth of the cases.
    let n = cases().div_ceil(5);
    for case in 0..n {
        let world = random_world(&mut rng);
        let bounds = joint_bounds(&world);
        let (Some(start), Some(goal)) = (
            world
                .sample_valid(&bounds, &mut rng, 0.0, 200, |_, _| true)
                .unwrap(),
            world
                .sample_valid(&bounds, &mut rng, 0.0, 200, |_, _| true)
                .unwrap(),
        ) else {
            continue;
        };
        let motion = CertifiedMotion::new(&world);
        let validity = Validity {
            state: &world,
            motion: &motion,
        };
        let problem = Problem {
            bounds: bounds.clone(),
            start: start.clone(),
            goals: vec![goal.clone()],
        };
        let mut planner = RrtConnect {
            params: RrtConnectParams {
                seed: case as u64,
                ..Default::default()
            },
        };
        let r = planner
            .solve(&problem, &validity, &IterationLimit(20_000))
            .unwrap();
        if !r.status.is_solved() {
            continue;
        }
        solved += 1;
        let path = &r.path;
        assert!(
            path.len() >= 2,
            "case {case}: a path of {} waypoints",
            path.len()
        );
        assert_eq!(path[0], start, "case {case}: starts at the start");
        assert_eq!(path.last().unwrap(), &goal, "case {case}: ends at the goal");
        for (i, q) in path.iter().enumerate() {
            assert!(world.is_valid(q), "case {case}: waypoint {i} invalid");
            assert!(
                world.robot().within_limits(q),
                "case {case}: waypoint {i} outside the limits"
            );
        }
        for (i, w) in path.windows(2).enumerate() {
            assert!(
                motion.is_valid_motion(&w[0], &w[1]),
                "case {case}: segment {i} not certified"
            );
        }
    }
    // (Not every random problem has a solution — an obstacle may cut the free space — and
    // RRT-Connect gives up after 20 000 iterations: 991 of 2000 solved in the long run.)
    eprintln!("planned: {solved} of {n} problems solved");
    assert!(solved * 3 >= n, "only {solved} of {n} problems solved");
}
