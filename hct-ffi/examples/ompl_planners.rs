//! Every OMPL planner of this build on a 2-D wall with a gap: status, time, path length.
//!
//! ```text
//! cargo run --release -p hct-ffi --features ompl --example ompl_planners [-- NAME...]
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::time::Duration;

use hct_ffi::ompl::{ompl_planner_names, OmplPlanner};
use hct_plan::{
    DiscreteMotion, FnState, OnSolution, Planner, Problem, Termination, TimeLimit, Validity,
};

fn wall(q: &[f64]) -> bool {
    !(0.45..=0.55).contains(&q[0]) || (0.8..=0.9).contains(&q[1])
}

/// Every OMPL planner (or the ones named) on a wall with a gap.
#[derive(Debug, clap::Parser)]
struct Cli {
    /// OMPL planner names (all of them without any).
    names: Vec<String>,
}

fn main() {
    let names = <Cli as clap::Parser>::parse().names;
    let names = if names.is_empty() {
        ompl_planner_names()
    } else {
        names
    };
    let p = Problem {
        bounds: vec![(0.0, 1.0); 2],
        start: vec![0.1, 0.1],
        goals: vec![vec![0.9, 0.1]],
    };
    let motion = DiscreteMotion {
        state: FnState(wall),
        resolution: 0.001,
    };
    let v = Validity {
        state: &FnState(wall),
        motion: &motion,
    };
    println!(
        "{:<16} {:>22} {:>9} {:>8}",
        "planner", "status", "seconds", "length"
    );
    for name in names {
        let mut planner = OmplPlanner::new(
            &name,
            &[("seed", 1u64.into()), ("first_solution", true.into())],
        )
        .unwrap();
        let r = planner
            .solve(&p, &v, &OnSolution.or(TimeLimit(Duration::from_secs(5))))
            .unwrap();
        println!(
            "{:<16} {:>22} {:>9.3} {:>8.3}",
            name,
            format!("{:?}", r.status),
            r.stats.seconds,
            r.stats.length
        );
    }
}
