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

use std::path::{Path, PathBuf};
use std::time::Duration;

use hct_core::robot::Robot;
use hct_plan::moveit::{load_request, load_scene};
use hct_plan::{
    planner_by_name, CollisionWorld, DiscreteMotion, Obstacle, OnSolution, PlanStatus, Problem,
    Termination, TimeLimit, Validity,
};
use nalgebra::{Isometry3, Vector3};

fn arg<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> T {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| panic!("bad value for {name}: {v}"))
        })
        .unwrap_or(default)
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() as f64 * p).ceil() as usize).clamp(1, v.len()) - 1]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let robot_name: String = arg(&args, "--robot", "ur5".to_owned());
    let per_family: usize = arg(&args, "--per-family", 10);
    let seed: u64 = arg(&args, "--seed", 1);
    let seconds: f64 = arg(&args, "--seconds", 2.0);
    let dir = std::env::var_os("HCT_MBM_DIR").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/mbm"),
        PathBuf::from,
    );
    if !dir.is_dir() {
        eprintln!(
            "MotionBenchMaker data not found at {} (set HCT_MBM_DIR)",
            dir.display()
        );
        std::process::exit(2);
    }
    let out = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("out/mbm")
        .join(&robot_name);
    if !out.join("problems").is_dir() {
        std::fs::create_dir_all(&out).unwrap();
        let st = std::process::Command::new("tar")
            .arg("xjf")
            .arg(dir.join(&robot_name).join("problems.tar.bz2"))
            .arg("-C")
            .arg(&out)
            .status()
            .expect("runs tar");
        assert!(st.success(), "tar could not extract the problems");
    }
    let mut robot =
        Robot::from_urdf_file(&dir.join(&robot_name).join(format!("{robot_name}.urdf"))).unwrap();
    robot
        .apply_srdf_file(&dir.join(&robot_name).join(format!("{robot_name}.srdf")))
        .unwrap();
    let bounds: Vec<(f64, f64)> = robot
        .active_joints()
        .map(|j| (j.limits.lower, j.limits.upper))
        .collect();
    let mut families: Vec<_> = std::fs::read_dir(out.join("problems"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    families.sort();
    println!("native rrt_connect on MotionBenchMaker {robot_name}: {per_family} problems per family, seed {seed}, {seconds} s limit, capsule envelopes (no padding)");
    println!("| family | problems | start/goal rejected by the capsules | solved | median ms | p95 ms | median length raw → shortcut (rad) |");
    println!("|---|---|---|---|---|---|---|");
    for fam in families {
        let name = fam.file_name().unwrap().to_string_lossy().to_string();
        let (mut rejected, mut solved, mut n) = (0, 0, 0);
        let (mut times, mut raw, mut short) = (Vec::new(), Vec::new(), Vec::new());
        for k in 1..=per_family {
            let (scene, req) = (
                fam.join(format!("scene{k:04}.yaml")),
                fam.join(format!("request{k:04}.yaml")),
            );
            if !scene.exists() {
                break;
            }
            n += 1;
            let mut world = CollisionWorld::new(robot.clone(), 0.0).unwrap();
            if robot_name == "ur5" {
                // The pedestal the UR5 stands on (not in its URDF; see the data's README).
                world
                    .add_obstacle(Obstacle::Box {
                        pose: Isometry3::translation(0.0, 0.0, 0.4572),
                        half: Vector3::new(0.2, 0.2, 0.4572),
                    })
                    .unwrap();
                world.allow_contact("base_link", 0).unwrap();
                world.allow_contact("shoulder_link", 0).unwrap();
            }
            for (_, o) in load_scene(&scene).unwrap() {
                world.add_obstacle(o).unwrap();
            }
            let (start, goal) = load_request(&req, &robot).unwrap();
            let problem = Problem {
                bounds: bounds.clone(),
                start,
                goals: vec![goal],
            };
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
