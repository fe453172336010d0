//! A planner written outside hct-plan against its public traits, swapped with the native
//! RRT-Connect in one line: the JAKA Zu7 around a box, the same problem for both.
//!
//! ```text
//! cargo run --release -p hct-plan --example user_planner -- [--seed N]
//! ```
//!
//! `--seed` (default 5) draws the start and goal and seeds both planners. The world checks
//! the arm's own collision geometry behind its capsules (`CollisionWorld::with_geometry`).
//!
//! The user's planner, `ViaPoint`, tries the straight motion, then paths through one random
//! via state (seeded), until the termination says stop: complete only for problems that one
//! via state solves, which a box in front of the arm usually is. [`PlanSession`] does the
//! bookkeeping every planner repeats (the start and goal checks and their outcomes, counts,
//! the progress a termination reads, the re-check of the returned path).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_geom::rng::SplitMix64;
use hct_geom::robot::Robot;
use hct_plan::prelude::*;
use hct_plan::OnSolution;
use nalgebra::{Isometry3, Vector3};

/// Straight, or through one random via state.
struct ViaPoint {
    seed: u64,
}

impl Planner for ViaPoint {
    fn name(&self) -> &str {
        "via_point"
    }

    fn solve(
        &mut self,
        problem: &Problem,
        v: &Validity<'_>,
        stop: &dyn Termination,
    ) -> Result<PlanResult> {
        let mut s = PlanSession::start(problem, v)?;
        let goals = match s.valid_goals() {
            Ok(goals) => goals,
            Err(outcome) => return Ok(outcome),
        };
        let start = &problem.start;
        for g in &goals {
            if s.motion_valid(start, g) {
                return Ok(s.finish(PlanStatus::ExactSolution, vec![start.clone(), g.clone()]));
            }
        }
        let mut rng = SplitMix64::new(self.seed);
        while !s.should_stop(stop) {
            s.iterate();
            let via: Vec<f64> = problem
                .bounds
                .iter()
                .map(|&(lo, hi)| rng.range(lo, hi))
                .collect();
            if !s.state_valid(&via) || !s.motion_valid(start, &via) {
                continue;
            }
            for g in &goals {
                if s.motion_valid(&via, g) {
                    let path = vec![start.clone(), via, g.clone()];
                    return Ok(s.finish(PlanStatus::ExactSolution, path));
                }
            }
        }
        Ok(s.finish(PlanStatus::Timeout, Vec::new()))
    }
}

/// A planner written by a user beside the native one, on the JAKA around a box.
#[derive(Debug, clap::Parser)]
struct Cli {
    /// Seed.
    #[arg(long, default_value_t = 5)]
    seed: u64,
}

fn main() -> Result<()> {
    let seed = <Cli as clap::Parser>::parse().seed;
    let mut world = CollisionWorld::with_geometry(Robot::jaka_zu7()?, 0.01)?;
    world.add_obstacle(Obstacle::Box {
        pose: Isometry3::translation(0.45, 0.0, 0.35),
        half: Vector3::new(0.08, 0.25, 0.08),
    })?;
    let bounds: Vec<(f64, f64)> = world
        .robot()
        .active_joints()
        .map(|j| (j.limits.lower, j.limits.upper))
        .collect();
    // The tool in front of the arm, on either side of the box.
    let tip = world.robot().link_index("Link_6").expect("JAKA has Link_6");
    let mut rng = SplitMix64::new(seed);
    let mut pick = |side: f64| -> Result<Vec<f64>> {
        let q = world.sample_valid(&bounds, &mut rng, 0.03, 1_000_000, |_, poses| {
            let t = poses[tip].translation.vector;
            t.x > 0.3 && side * t.y > 0.3 && t.z > 0.2
        })?;
        Ok(q.expect("no valid pose found in a million draws"))
    };
    let (start, goal) = (pick(1.0)?, pick(-1.0)?);
    let problem = Problem {
        bounds,
        start,
        goals: vec![goal],
    };
    let motion = DiscreteMotion {
        state: &world,
        resolution: 0.02,
    };
    let validity = Validity {
        state: &world,
        motion: &motion,
    };
    // The swap: any `Box<dyn Planner>`, the user's or one by name.
    let planners: Vec<Box<dyn Planner>> = vec![
        Box::new(ViaPoint { seed }),
        planner_by_name("rrt_connect", &[("seed", seed.into())])?,
    ];
    for mut planner in planners {
        let r = planner.solve(&problem, &validity, &IterationLimit(20_000).or(OnSolution))?;
        println!(
            "{:>11}: {:?} after {} iterations, {} checks, {:.2} ms; {} waypoints, {:.3} rad",
            planner.name(),
            r.status,
            r.stats.iterations,
            r.stats.state_checks,
            r.stats.seconds * 1e3,
            r.path.len(),
            r.stats.length
        );
    }
    Ok(())
}
