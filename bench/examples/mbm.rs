//! Native RRT-Connect on the MotionBenchMaker problems (UR5 and Panda, 7 scene families):
//! per family, problems whose start or goal the capsule model rejects, solved count, median
//! and 95th-percentile planning time, and path length before and after shortcutting.
//!
//! ```text
//! cargo run --release -p hct-bench --example mbm -- [--robot ur5|panda] [--per-family N] [--seed S] [--seconds T]
//! ```
//!
//! Finds the data through `HCT_MBM_DIR` (default `../shared/data/mbm`) and extracts each
//! robot's `problems.tar.bz2` into `bench/out/mbm/` with the system `tar` (bzip2).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::time::Duration;

use hct_bench::arg;
use hct_bench::mbm::{data_dir, pct, Suite};
use hct_plan::{
    planner_by_name, DiscreteMotion, OnSolution, PlanStatus, Termination, TimeLimit, Validity,
};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let robot_name: String = arg(&args, "--robot", "ur5".to_owned());
    let per_family: usize = arg(&args, "--per-family", 10);
    let seed: u64 = arg(&args, "--seed", 1);
    let seconds: f64 = arg(&args, "--seconds", 2.0);
    let suite = Suite::load(&data_dir(), &robot_name).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2);
    });
    println!("native rrt_connect on MotionBenchMaker {robot_name}: {per_family} problems per family, seed {seed}, {seconds} s limit, capsule envelopes (no padding)");
    println!("| family | problems | start/goal rejected by the capsules | solved | median ms | p95 ms | median length raw → shortcut (rad) |");
    println!("|---|---|---|---|---|---|---|");
    for fam in &suite.families {
        let name = fam.file_name().unwrap().to_string_lossy().to_string();
        let (mut rejected, mut solved, mut n) = (0, 0, 0);
        let (mut times, mut raw, mut short) = (Vec::new(), Vec::new(), Vec::new());
        for k in 1..=per_family {
            let Some((world, problem)) = suite.problem(fam, k).unwrap() else {
                break;
            };
            n += 1;
            let motion = DiscreteMotion {
                state: &world,
                resolution: 0.01,
            };
            let v = Validity {
                state: &world,
                motion: &motion,
            };
            let mut planner =
                planner_by_name("rrt_connect", &[("seed", (seed + k as u64) as f64)]).unwrap();
            let r = planner
                .solve(
                    &problem,
                    &v,
                    &TimeLimit(Duration::from_secs_f64(seconds)).or(OnSolution),
                )
                .unwrap();
            if std::env::var_os("HCT_MBM_CONTACTS").is_some()
                && matches!(r.status, PlanStatus::InvalidStart | PlanStatus::InvalidGoal)
            {
                let q = if r.status == PlanStatus::InvalidStart {
                    &problem.start
                } else {
                    &problem.goals[0]
                };
                eprintln!(
                    "{name} {k} {:?}: {:?}",
                    r.status,
                    world.contacts(q).unwrap()
                );
            }
            match r.status {
                PlanStatus::InvalidStart | PlanStatus::InvalidGoal => rejected += 1,
                PlanStatus::ExactSolution => {
                    solved += 1;
                    times.push(r.stats.seconds * 1e3);
                    raw.push(r.stats.raw_length);
                    short.push(r.stats.length);
                }
                _ => times.push(r.stats.seconds * 1e3),
            }
        }
        println!(
            "| {name} | {n} | {rejected} | {solved} | {:.2} | {:.2} | {:.2} → {:.2} |",
            pct(&mut times.clone(), 0.5),
            pct(&mut times, 0.95),
            pct(&mut raw, 0.5),
            pct(&mut short, 0.5)
        );
    }
}
