//! Native RRT-Connect on the MotionBenchMaker problems (UR5 and Panda, 7 scene families):
//! per family, problems whose start or goal the collision model rejects, solved count,
//! median and 95th-percentile planning time, path length before and after shortcutting,
//! and the audit: every returned path re-checked, untimed, against the collision meshes
//! (parry3d, states every 0.005 rad along each segment), counting the paths that collide.
//!
//! `--check pieces` (default) re-checks the pairs the capsules say touch on the meshes'
//! convex pieces (conservative: they contain the meshes; no TriMesh query); `--check
//! meshes` on the meshes themselves (exact, as the problems were generated); `--check
//! capsules` plans with the capsule envelopes alone (conservative). The audit is on the
//! meshes whatever the check.
//!
//! `--motion certified` (default) checks segments by conservative advancement
//! ([`CertifiedMotion`]: every state between the checked ones is certified free);
//! `--motion discrete` checks states 0.01 rad apart.
//!
//! ```text
//! cargo run --release -p hct-bench --example mbm -- [--robot ur5|panda] [--per-family N] [--seed S] [--seconds T] [--range R] [--check pieces|meshes|capsules] [--motion certified|discrete] [--paths-out FILE]
//! ```
//!
//! `--range R` sets RRT-Connect's extension range in radians (default 0: the planner's
//! default, 0.2 × the bounds' diagonal as OMPL's: 3.1 rad on the UR5, 2.7 on the Panda; 0.5
//! solved more: issue 17's note).
//!
//! `--paths-out FILE` writes every returned path, and the same seeded search's raw path
//! (re-planned without shortcutting, outside the table's timing), as a JSON list of
//! `{"family", "index", "path", "label": "raw" | "shortcut"}` for a checker that shares no
//! code with hct.
//!
//! Finds the data through `HCT_MBM_DIR` (default `../shared/data/mbm`) and extracts each
//! robot's `problems.tar.bz2` into `bench/out/mbm/` with the system `tar` (bzip2).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::time::Duration;

use hct_bench::mbm::{data_dir, load_suite, pct, Checker};
use hct_plan::mesh::audit_path;
use hct_plan::{
    planner_by_name, OnSolution, ParamValue, PlanStatus, Termination, TimeLimit, Validity,
};

/// Native RRT-Connect on the MotionBenchMaker problems, every solved path audited on the
/// meshes.
#[derive(Debug, clap::Parser)]
struct Cli {
    /// The robot's suite.
    #[arg(long, default_value = "ur5", value_parser = ["ur5", "panda"])]
    robot: String,
    /// Problems per scene family (from the first; a family has 100).
    #[arg(long, default_value_t = 10)]
    per_family: usize,
    /// Seed: problem k plans with seed + k.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Planning time limit per problem, seconds.
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
    /// RRT-Connect's extension range, radians (0: its default, 0.2 × the bounds' diagonal).
    #[arg(long, default_value_t = 0.0)]
    range: f64,
    #[command(flatten)]
    checker: Checker,
    /// Writes every returned path (and its raw search path) as JSON records here.
    #[arg(long)]
    paths_out: Option<std::path::PathBuf>,
}

fn main() {
    let cli = <Cli as clap::Parser>::parse();
    hct_bench::init_logger();
    let (robot_name, per_family, seed, seconds, range) = (
        cli.robot.clone(),
        cli.per_family,
        cli.seed,
        cli.seconds,
        cli.range,
    );
    let checker = cli.checker.clone();
    let (check, motion_kind) = (checker.check, checker.motion);
    let paths_out = cli.paths_out.clone();
    let with_range = |mut p: Vec<(&'static str, ParamValue)>| {
        if range > 0.0 {
            p.push(("range", range.into()));
        }
        p
    };
    let mut records: Vec<String> = Vec::new();
    let mut suite = load_suite(&data_dir(), &robot_name).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2);
    });
    let fit = std::time::Instant::now();
    checker.prepare(&mut suite).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2);
    });
    let spheres = checker.spheres;
    if spheres != hct_bench::mbm::SphereUse::None {
        println!(
            "sphere envelopes ({spheres}): {} balls, fitted in {:.2} s",
            suite
                .pieces
                .balls()
                .map_or(0, |b| b.iter().map(Vec::len).sum::<usize>()),
            fit.elapsed().as_secs_f64()
        );
    }
    let range_text = if range > 0.0 {
        format!("range {range} rad")
    } else {
        "range 0.2 × the bounds' diagonal".to_owned()
    };
    println!("native rrt_connect on MotionBenchMaker {robot_name}: {per_family} problems per family, seed {seed}, {seconds} s limit, {range_text}, checked with {check} (no padding), motions {motion_kind} (discrete: every 0.01 rad; certified: swept check {} m, batched screen {}, sphere envelopes {spheres}); audit on the meshes every 0.005 rad", checker.sweep, checker.batch);
    println!("(times: median and p95 over every planned problem, a timeout counting as the limit; and the median over the solved ones)");
    println!("| family | problems | start/goal rejected | solved | median ms | p95 ms | median ms solved | median length raw → shortcut (rad) | paths colliding in the audit |");
    println!("|---|---|---|---|---|---|---|---|---|");
    let (mut all_solved, mut all_n, mut all_rejected, mut all_bad) = (0, 0, 0, 0);
    let mut all_times = Vec::new();
    let mut all_solved_times = Vec::new();
    for fam in &suite.families {
        let name = fam.file_name().unwrap().to_string_lossy().to_string();
        let (mut rejected, mut solved, mut n, mut bad) = (0, 0, 0, 0);
        let (mut times, mut raw, mut short) = (Vec::new(), Vec::new(), Vec::new());
        let mut solved_times = Vec::new();
        for k in 1..=per_family {
            let Some((capsules, problem)) = suite.problem(fam, k).unwrap() else {
                break;
            };
            let world = &checker.world(&suite, &capsules);
            n += 1;
            let motion = checker.motion(world, &suite);
            let v = Validity {
                state: world,
                motion: &motion,
            };
            let mut planner = planner_by_name(
                "rrt_connect",
                &with_range(vec![("seed", (seed + k as u64).into())]),
            )
            .unwrap();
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
                    solved_times.push(r.stats.seconds * 1e3);
                    raw.push(r.stats.raw_length);
                    short.push(r.stats.length);
                    if paths_out.is_some() {
                        let family = name
                            .strip_suffix(&format!("_{robot_name}"))
                            .unwrap_or(&name);
                        records.push(path_record(family, k, &r.path, "shortcut"));
                        // The raw path: the same seeded search without shortcutting,
                        // untimed (it found a solution above and finds the same one), not in
                        // the table.
                        let raw = planner_by_name(
                            "rrt_connect",
                            &with_range(vec![
                                ("seed", (seed + k as u64).into()),
                                ("shortcut_attempts", 0u64.into()),
                            ]),
                        )
                        .unwrap()
                        .solve(&problem, &v, &OnSolution)
                        .unwrap();
                        assert_eq!(
                            raw.status,
                            PlanStatus::ExactSolution,
                            "{name} {k}: raw re-plan"
                        );
                        assert!(
                            (raw.stats.length - r.stats.raw_length).abs()
                                <= 1e-9 * (1.0 + r.stats.raw_length),
                            "{name} {k}: the raw re-plan found another path"
                        );
                        records.push(path_record(family, k, &raw.path, "raw"));
                    }
                    // Every self pair the SRDF leaves, those proved never to touch included.
                    let audit_world = suite.audit_world(&capsules).unwrap();
                    let audit = audit_path(&audit_world, &r.path, 0.005).unwrap();
                    if audit.colliding > 0 {
                        bad += 1;
                        if std::env::var_os("HCT_MBM_CONTACTS").is_some() {
                            eprintln!("{name} {k} audit: {audit:?}");
                        }
                    }
                }
                _ => times.push(r.stats.seconds * 1e3),
            }
        }
        println!(
            "| {name} | {n} | {rejected} | {solved} | {:.2} | {:.2} | {:.2} | {:.2} → {:.2} | {bad} |",
            pct(&mut times.clone(), 0.5),
            pct(&mut times.clone(), 0.95),
            pct(&mut solved_times.clone(), 0.5),
            pct(&mut raw, 0.5),
            pct(&mut short, 0.5)
        );
        all_n += n;
        all_solved += solved;
        all_rejected += rejected;
        all_bad += bad;
        all_times.extend(times);
        all_solved_times.extend(solved_times);
    }
    println!(
        "| all | {all_n} | {all_rejected} | {all_solved} | {:.2} | {:.2} | {:.2} | | {all_bad} |",
        pct(&mut all_times.clone(), 0.5),
        pct(&mut all_times, 0.95),
        pct(&mut all_solved_times, 0.5)
    );
    if let Some(out) = &paths_out {
        std::fs::write(out, format!("[\n{}\n]\n", records.join(",\n")))
            .unwrap_or_else(|e| panic!("writing {}: {e}", out.display()));
        println!("{} paths written to {}", records.len(), out.display());
    }
}

/// One returned path as a JSON record for an independent checker: the family (the
/// archive's folder without the robot suffix), the problem's number (`sceneNNNN.yaml`),
/// the waypoints in the planning group's joint order, and whether it is the raw or the
/// shortcut path.
fn path_record(family: &str, index: usize, path: &[Vec<f64>], label: &str) -> String {
    let q: Vec<String> = path
        .iter()
        .map(|q| {
            let v: Vec<String> = q.iter().map(|x| format!("{x:?}")).collect();
            format!("[{}]", v.join(", "))
        })
        .collect();
    format!(
        "  {{\"family\": \"{family}\", \"index\": {index}, \"path\": [{}], \"label\": \"{label}\"}}",
        q.join(", ")
    )
}
