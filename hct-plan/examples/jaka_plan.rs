//! Plans the JAKA Zu7 around a box with native RRT-Connect and prints the outcome.
//!
//! ```text
//! cargo run --release -p hct-plan --example jaka_plan -- [--seed N] [--planner-seed M]
//! ```
//!
//! `--seed` draws the start and goal, `--planner-seed` (default: the same) seeds the planner,
//! `--no-box` leaves the box out (self collision and limits only).
//!
//! ```text
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_geom::robot::Robot;
use hct_plan::{
    planner_by_name, CollisionWorld, DiscreteMotion, IterationLimit, Obstacle, OnSolution, Problem,
    Termination, Validity,
};
use nalgebra::{Isometry3, Vector3};

/// A random valid JAKA Zu7 query around a box, planned by RRT-Connect.
#[derive(Debug, clap::Parser)]
struct Cli {
    /// Seed of the random start and goal.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The planner's seed [default: --seed].
    #[arg(long)]
    planner_seed: Option<u64>,
    /// No box in the cell.
    #[arg(long)]
    no_box: bool,
}

fn main() -> Result<(), hct_plan::PlanError> {
    let cli = <Cli as clap::Parser>::parse();
    let seed = cli.seed;
    let mut world = CollisionWorld::with_geometry(Robot::jaka_zu7()?, 0.01)?;
    let with_box = !cli.no_box;
    if with_box {
        world.add_obstacle(Obstacle::Box {
            pose: Isometry3::translation(0.45, 0.0, 0.35),
            half: Vector3::new(0.08, 0.25, 0.08),
        })?;
    }
    let bounds: Vec<(f64, f64)> = world
        .robot()
        .active_joints()
        .map(|j| (j.limits.lower, j.limits.upper))
        .collect();
    // Seeded search for poses with the tool in front of the arm on either side of the box.
    let tip = world.robot().link_index("Link_6").expect("JAKA has Link_6");
    let mut rng = hct_geom::rng::SplitMix64::new(seed);
    let mut pick = |side: f64| -> Result<Vec<f64>, hct_plan::PlanError> {
        let q = world.sample_valid(&bounds, &mut rng, 0.03, 1_000_000, |_, poses| {
            let t = poses[tip].translation.vector;
            t.x > 0.3 && side * t.y > 0.3 && t.z > 0.2
        })?;
        Ok(q.expect("no valid pose found in a million draws"))
    };
    let (start, goal) = (pick(1.0)?, pick(-1.0)?);
    for (name, q) in [("start", &start), ("goal", &goal)] {
        println!("{name} clearance: {:.1} mm", world.clearance(q)? * 1e3);
    }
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
    let planner_seed = cli.planner_seed.unwrap_or(seed);
    let mut planner = planner_by_name("rrt_connect", &[("seed", planner_seed.into())])?;
    let r = planner.solve(&problem, &validity, &IterationLimit(100_000).or(OnSolution))?;
    println!(
        "{}: {:?} after {} iterations, {} states, {:.2} ms; path {} waypoints, length {:.3} rad (raw {:.3})",
        planner.name(),
        r.status,
        r.stats.iterations,
        r.stats.states,
        r.stats.seconds * 1e3,
        r.path.len(),
        r.stats.length,
        r.stats.raw_length
    );
    // The test script runs this: anything but a solution fails it.
    if r.status != hct_plan::PlanStatus::ExactSolution {
        eprintln!("error: no solution ({:?})", r.status);
        std::process::exit(1);
    }
    Ok(())
}
