//! The planner-swap experiment: the same MotionBenchMaker problems, the same collision
//! checker, different planners by name, each solved path retimed by ruckig. The checker is
//! by default the capsule envelopes with the collision meshes' convex pieces where they
//! touch (`--check pieces`, conservative; `meshes`: the meshes themselves, as the problems
//! were made; `capsules`: the envelopes alone, which reject problems whose start or goal
//! only the envelopes overlap) — and segments are certified by
//! conservative advancement (`--motion certified`; `discrete`: states every 0.01 rad). One row per planner: problems, start/goal rejected by
//! the checker, solved, median and p95 planning time, median path length, median retimed
//! duration, and how the retiming ended.
//!
//! ```text
//! cargo run --release -p hct-bench --features ffi --example planner_swap -- \
//!     [--robot panda|ur5] [--per-family N] [--seconds T] [--seed S] \
//!     [--planners rrt_connect,ompl:RRTConnect,ompl:BITstar,ompl:PRM] \
//!     [--check pieces|meshes|capsules] [--motion certified|discrete] [--range R]
//! ```
//!
//! `--range R` gives the native RRT-Connect and OMPL's RRT planners the same extension
//! range in radians (default 0: each its own, 0.2 × the bounds' diagonal in both).
//!
//! Retiming limits: the URDF's joint velocity limits, 5 rad/s² and 50 rad/s³ on every joint
//! (hct's choice: the URDFs give no acceleration or jerk), control period 4 ms.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::time::Duration;

use hct_bench::mbm::{data_dir, load_suite, pct, Checker};
use hct_ffi::ruckig::RuckigSmoother;
use hct_plan::{
    DiscreteMotion, JointState, KinematicLimits, MotionValidator, OnSolution, PlanStatus,
    SmoothStatus, Termination, TimeLimit, TrajectorySmoother, Validity,
};

#[derive(Default)]
struct Row {
    problems: usize,
    rejected: usize,
    solved: usize,
    times: Vec<f64>,
    lengths: Vec<f64>,
    durations: Vec<f64>,
    smooth: usize,
    stops: usize,
    collides: usize,
    path_fails_fine: usize,
}

/// The same MotionBenchMaker problems and checker, planners swapped by name.
#[derive(Debug, clap::Parser)]
struct Cli {
    /// The robot's suite.
    #[arg(long, default_value = "panda", value_parser = ["ur5", "panda"])]
    robot: String,
    /// Problems per scene family (from the first; a family has 100).
    #[arg(long, default_value_t = 5)]
    per_family: usize,
    /// Planning time limit per problem, seconds.
    #[arg(long, default_value_t = 1.0)]
    seconds: f64,
    /// Seed: problem k plans with seed + k.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The extension range of the RRT planners, radians (0: each planner's default).
    #[arg(long, default_value_t = 0.0)]
    range: f64,
    /// Planners by name, comma-separated (native names or `ompl:<OMPL class>`).
    #[arg(
        long,
        default_value = "rrt_connect,ompl:RRTConnect,ompl:BITstar,ompl:PRM"
    )]
    planners: String,
    #[command(flatten)]
    checker: Checker,
}

fn main() {
    let cli = <Cli as clap::Parser>::parse();
    hct_bench::init_logger();
    let (robot_name, per_family, seconds, seed, range) = (
        cli.robot.clone(),
        cli.per_family,
        cli.seconds,
        cli.seed,
        cli.range,
    );
    let planners: Vec<&str> = cli.planners.split(',').collect();
    // Every name is checked before any work starts.
    for name in &planners {
        if let Err(e) = hct_ffi::planner_by_name(name, &[]) {
            eprintln!("--planners: {e}");
            std::process::exit(2);
        }
    }
    let checker = cli.checker.clone();
    let (check, motion_kind) = (&checker.check, &checker.motion);
    let mut suite = load_suite(&data_dir(), &robot_name).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2);
    });
    checker.prepare(&mut suite).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2);
    });
    let dim = suite.bounds.len();
    let mut limits = KinematicLimits::uniform(dim, 1.0, 5.0, 50.0);
    for (v, j) in limits.velocity.iter_mut().zip(suite.robot.active_joints()) {
        *v = j.limits.velocity.unwrap_or(1.0);
    }
    let mut rows: Vec<Row> = planners.iter().map(|_| Row::default()).collect();
    for fam in &suite.families {
        for k in 1..=per_family {
            let Some((capsules, problem)) = suite.problem(fam, k).unwrap() else {
                break;
            };
            let world = &checker.world(&suite, &capsules);
            let motion = checker.motion(world, &suite);
            let v = Validity {
                state: world,
                motion: &motion,
            };
            for (name, row) in planners.iter().zip(rows.iter_mut()) {
                row.problems += 1;
                let s = seed + k as u64;
                // Optimising planners stop at their first solution, like the native one.
                let mut params: Vec<(&str, hct_plan::ParamValue)> = if name.starts_with("ompl:") {
                    vec![("seed", s.into()), ("first_solution", true.into())]
                } else {
                    vec![("seed", s.into())]
                };
                // One range for every planner that takes one (0: each its own default).
                if range > 0.0 && (*name == "rrt_connect" || name.contains("RRT")) {
                    params.push(("range", range.into()));
                }
                let mut planner = hct_ffi::planner_by_name(name, &params).unwrap();
                let stop = TimeLimit(Duration::from_secs_f64(seconds)).or(OnSolution);
                let r = planner.solve(&problem, &v, &stop).unwrap();
                match r.status {
                    PlanStatus::InvalidStart | PlanStatus::InvalidGoal => {
                        row.rejected += 1;
                        continue;
                    }
                    PlanStatus::ExactSolution => {}
                    _ => {
                        row.times.push(r.stats.seconds * 1e3);
                        continue;
                    }
                }
                row.solved += 1;
                row.times.push(r.stats.seconds * 1e3);
                row.lengths.push(r.stats.length);
                let t = RuckigSmoother::default()
                    .retime(
                        &r.path,
                        &JointState::at_rest(&r.path[0]),
                        &limits,
                        0.004,
                        world,
                    )
                    .unwrap();
                row.durations.push(t.trajectory.duration);
                match t.status {
                    SmoothStatus::Smooth => row.smooth += 1,
                    SmoothStatus::StopsAt(_) => row.stops += 1,
                    SmoothStatus::Collides { .. } => {
                        row.collides += 1;
                        if std::env::var_os("HCT_SWAP_DEBUG").is_some() {
                            if let SmoothStatus::Collides { sample } = t.status {
                                let q = &t.trajectory.samples[sample].position;
                                // Distance to the nearest straight segment of the path.
                                let d = r
                                    .path
                                    .windows(2)
                                    .map(|w| {
                                        let ab: Vec<f64> =
                                            w[0].iter().zip(&w[1]).map(|(a, b)| b - a).collect();
                                        let aq: Vec<f64> =
                                            w[0].iter().zip(q).map(|(a, b)| b - a).collect();
                                        let l2: f64 = ab.iter().map(|x| x * x).sum();
                                        let tt =
                                            (ab.iter().zip(&aq).map(|(x, y)| x * y).sum::<f64>()
                                                / l2.max(1e-18))
                                            .clamp(0.0, 1.0);
                                        ab.iter()
                                            .zip(&aq)
                                            .map(|(x, y)| (y - tt * x).powi(2))
                                            .sum::<f64>()
                                            .sqrt()
                                    })
                                    .fold(f64::INFINITY, f64::min);
                                eprintln!("{name}: colliding sample {sample}/{} is {d:.2e} rad off the path ({} waypoints)", t.trajectory.samples.len(), r.path.len());
                            }
                        }
                        // Is the geometric path itself valid at a finer resolution?
                        let fine = DiscreteMotion {
                            state: world,
                            resolution: 0.0005,
                        };
                        if r.path
                            .windows(2)
                            .any(|w| !MotionValidator::is_valid_motion(&fine, &w[0], &w[1]))
                        {
                            row.path_fails_fine += 1;
                        }
                    }
                }
            }
        }
        eprint!(".");
    }
    eprintln!();
    println!(
        "MotionBenchMaker {robot_name}: {per_family} problems per family × {} families, {seconds} s per problem, first solution, seed {seed}; one collision checker for all ({check}, {motion_kind} motions)",
        suite.families.len()
    );
    println!("| planner | problems | start/goal rejected | solved | median ms | p95 ms | median length (rad) | median retimed duration (s) | retiming smooth / stops / collides | of those colliding, path invalid at 0.5 mrad |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (name, mut r) in planners.iter().zip(rows) {
        println!(
            "| {name} | {} | {} | {} | {:.1} | {:.1} | {:.2} | {:.2} | {} / {} / {} | {} |",
            r.problems,
            r.rejected,
            r.solved,
            pct(&mut r.times.clone(), 0.5),
            pct(&mut r.times, 0.95),
            pct(&mut r.lengths, 0.5),
            pct(&mut r.durations, 0.5),
            r.smooth,
            r.stops,
            r.collides,
            r.path_fails_fine
        );
    }
}
