//! RRT-Connect on random JAKA Zu7 queries around a sphere, the arm checked against its
//! capsules alone and against its boxes behind them (`CollisionWorld::with_geometry`):
//! the free fraction of random states and the queries solved, side by side (issue 15's
//! first obstacle).
//!
//! ```text
//! cargo run --release -p hct-bench --example jaka_queries -- [--queries N] [--iterations N]
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::rng::SplitMix64;
use hct_core::robot::Robot;
use hct_plan::prelude::*;
use nalgebra::Point3;

/// RRT-Connect on random JAKA Zu7 queries, capsules against boxes.
#[derive(Debug, clap::Parser)]
struct Cli {
    /// Random valid queries per world.
    #[arg(long, default_value_t = 26)]
    queries: usize,
    /// RRT-Connect iterations per query.
    #[arg(long, default_value_t = 20_000)]
    iterations: u64,
}

fn main() -> Result<()> {
    let cli = <Cli as clap::Parser>::parse();
    hct_bench::init_logger();
    let (queries, iterations) = (cli.queries, cli.iterations);
    let robot = Robot::jaka_zu7()?;
    let sphere = Obstacle::Sphere {
        centre: Point3::new(0.4, 0.0, 0.4),
        radius: 0.1,
    };
    let mut capsules = CollisionWorld::new(robot.clone(), 0.01)?;
    capsules.add_obstacle(sphere)?;
    let mut boxes = CollisionWorld::with_geometry(robot.clone(), 0.01)?;
    boxes.add_obstacle(sphere)?;
    let bounds: Vec<(f64, f64)> = robot
        .active_joints()
        .map(|j| (j.limits.lower, j.limits.upper))
        .collect();
    println!("| world | random states free | solved | median ms | max ms |");
    println!("|---|---|---|---|---|");
    for (name, world) in [("capsules", &capsules), ("boxes", &boxes)] {
        let mut rng = SplitMix64::new(7);
        let free = (0..2000)
            .filter(|_| {
                let q: Vec<f64> = bounds.iter().map(|&(lo, hi)| rng.range(lo, hi)).collect();
                world.is_valid(&q)
            })
            .count();
        let mut rng = SplitMix64::new(7);
        let motion = CertifiedMotion::new(world);
        let validity = Validity {
            state: world,
            motion: &motion,
        };
        let (mut solved, mut times) = (0, Vec::new());
        for i in 0..queries {
            let mut draw = || loop {
                let q: Vec<f64> = bounds.iter().map(|&(lo, hi)| rng.range(lo, hi)).collect();
                if world.is_valid(&q) {
                    break q;
                }
            };
            let (start, goal) = (draw(), draw());
            let problem = Problem {
                bounds: bounds.clone(),
                start,
                goals: vec![goal],
            };
            let mut planner = planner_by_name("rrt_connect", &[("seed", (i as u64).into())])?;
            let t = std::time::Instant::now();
            let r = planner.solve(&problem, &validity, &IterationLimit(iterations))?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
            solved += usize::from(r.status == PlanStatus::ExactSolution);
        }
        times.sort_by(f64::total_cmp);
        println!(
            "| {name} | {:.0} % | {solved}/{queries} | {:.1} | {:.1} |",
            free as f64 / 20.0,
            times[times.len() / 2],
            times[times.len() - 1]
        );
    }
    Ok(())
}
