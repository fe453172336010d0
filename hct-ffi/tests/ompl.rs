//! OMPL through the bridge, for real: planners by name, callbacks, statuses, seeding,
//! cancellation, panics caught at the boundary, first-solution stops, the log route.
#![cfg(feature = "ompl")]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use hct_ffi::ompl::{ompl_planner_names, OmplPlanner};
use hct_ffi::planner_by_name;
use hct_plan::{
    Cancel, DiscreteMotion, FnState, MotionValidator, OnSolution, PlanError, PlanStatus, Planner,
    Problem, Termination, TimeLimit, Validity,
};

/// The unit square with a wall at x = 0.5 and a gap at y ∈ [0.8, 0.9].
fn wall(q: &[f64]) -> bool {
    !(0.45..=0.55).contains(&q[0]) || (0.8..=0.9).contains(&q[1])
}

fn closed(q: &[f64]) -> bool {
    !(0.45..=0.55).contains(&q[0])
}

fn square(start: [f64; 2], goal: [f64; 2]) -> Problem {
    Problem {
        bounds: vec![(0.0, 1.0); 2],
        start: start.to_vec(),
        goals: vec![goal.to_vec()],
    }
}

fn run(
    planner: &mut dyn Planner,
    p: &Problem,
    valid: fn(&[f64]) -> bool,
    stop: &dyn Termination,
) -> Result<hct_plan::PlanResult, PlanError> {
    let motion = DiscreteMotion {
        state: FnState(valid),
        resolution: 0.001,
    };
    planner.solve(
        p,
        &Validity {
            state: &FnState(valid),
            motion: &motion,
        },
        stop,
    )
}

#[test]
fn rrt_connect_finds_the_gap_and_every_segment_is_valid() {
    let mut planner = planner_by_name(
        "ompl:RRTConnect",
        &[("range", 0.1.into()), ("seed", 3u64.into())],
    )
    .unwrap();
    assert_eq!(planner.name(), "ompl:RRTConnect");
    let p = square([0.1, 0.1], [0.9, 0.1]);
    let r = run(
        planner.as_mut(),
        &p,
        wall,
        &TimeLimit(Duration::from_secs(5)),
    )
    .unwrap();
    assert_eq!(r.status, PlanStatus::ExactSolution);
    assert!((r.path[0][0] - 0.1).abs() < 1e-12 && (r.path.last().unwrap()[0] - 0.9).abs() < 1e-6);
    let fine = DiscreteMotion {
        state: FnState(wall),
        resolution: 0.001,
    };
    for w in r.path.windows(2) {
        assert!(fine.is_valid_motion(&w[0], &w[1]));
    }
    assert!(r.stats.length >= 2.0 * (0.8f64 - 0.1).hypot(0.4) - 1e-9);
    assert!(r.stats.length <= r.stats.raw_length + 1e-9);
    assert!(r.stats.state_checks > 0 && r.stats.iterations > 0);
}

#[test]
fn same_seed_same_path_in_one_process() {
    let p = square([0.1, 0.1], [0.9, 0.2]);
    let mut paths = Vec::new();
    for seed in [7u64, 7, 8] {
        let mut planner = OmplPlanner::new(
            "RRTConnect",
            &[("seed", seed.into()), ("simplify", false.into())],
        )
        .unwrap();
        paths.push(
            run(&mut planner, &p, wall, &TimeLimit(Duration::from_secs(5)))
                .unwrap()
                .path,
        );
    }
    assert_eq!(paths[0], paths[1]);
    assert_ne!(paths[0], paths[2]);
}

#[test]
fn several_planners_by_name_solve_it() {
    let names = ompl_planner_names();
    for name in [
        "RRTConnect",
        "RRTstar",
        "PRM",
        "BITstar",
        "BiEST",
        "LazyPRMstar",
    ] {
        assert!(
            names.iter().any(|n| n == name),
            "{name} missing from {names:?}"
        );
        let mut planner = OmplPlanner::new(
            name,
            &[("seed", 2u64.into()), ("first_solution", true.into())],
        )
        .unwrap();
        let p = square([0.1, 0.1], [0.9, 0.1]);
        let r = run(&mut planner, &p, wall, &TimeLimit(Duration::from_secs(10))).unwrap();
        assert_eq!(r.status, PlanStatus::ExactSolution, "{name}");
    }
}

#[test]
fn statuses_map_and_approximate_is_not_success() {
    let mut planner = OmplPlanner::new("RRTConnect", &[("seed", 1u64.into())]).unwrap();
    let stop = TimeLimit(Duration::from_millis(300));
    let r = run(&mut planner, &square([0.5, 0.5], [0.9, 0.1]), wall, &stop).unwrap();
    assert_eq!(r.status, PlanStatus::InvalidStart);
    let r = run(&mut planner, &square([0.1, 0.1], [0.5, 0.1]), wall, &stop).unwrap();
    assert_eq!(r.status, PlanStatus::InvalidGoal);
    // A closed wall: RRTConnect times out (or reports how near it got); RRT reports an
    // approximate solution; neither is a success.
    let r = run(&mut planner, &square([0.1, 0.1], [0.9, 0.1]), closed, &stop).unwrap();
    assert!(matches!(
        r.status,
        PlanStatus::Timeout | PlanStatus::ApproximateSolution
    ));
    assert!(!r.status.is_solved());
    let mut rrt = OmplPlanner::new("RRT", &[("seed", 1u64.into())]).unwrap();
    let r = run(&mut rrt, &square([0.1, 0.1], [0.9, 0.1]), closed, &stop).unwrap();
    assert_eq!(r.status, PlanStatus::ApproximateSolution);
    assert!(!r.status.is_solved());
}

#[test]
fn bad_names_and_parameters_are_errors() {
    assert!(matches!(
        planner_by_name("ompl:NoSuchPlanner", &[]),
        Err(PlanError::UnknownPlanner(..))
    ));
    match OmplPlanner::new("RRTConnect", &[("rnage", 0.1.into())]) {
        Err(PlanError::UnknownParameter { known, .. }) => assert!(known.contains("range")),
        other => panic!("{other:?}"),
    }
    assert!(OmplPlanner::new("RRTConnect", &[("seed", (-1.0).into())]).is_err());
    assert!(OmplPlanner::new("RRTConnect", &[("simplify", 0.5.into())]).is_err());
    assert!(OmplPlanner::new("RRTConnect", &[("range", f64::NAN.into())]).is_err());
    // Below OMPL's suggested minimum, or off a choice: errors.
    match OmplPlanner::new("RRTstar", &[("range", (-1.0).into())]) {
        Err(PlanError::InvalidParameter { name, .. }) => assert_eq!(name, "range"),
        other => panic!("{other:?}"),
    }
    assert!(OmplPlanner::new("RRT", &[("goal_bias", (-0.1).into())]).is_err());
    // A value below OMPL's suggested minimum but not negative is OMPL's to judge.
    assert!(OmplPlanner::new("PRM", &[("max_nearest_neighbors", 5.0.into())]).is_ok());
    assert!(OmplPlanner::new("RRTConnect", &[("intermediate_states", 0.5.into())]).is_err());
    assert!(OmplPlanner::new(
        "RRTstar",
        &[("range", 0.5.into()), ("goal_bias", 0.1.into())]
    )
    .is_ok());
    // An unknown native name lists the OMPL planners too.
    match planner_by_name("rrt_conect", &[]) {
        Err(PlanError::UnknownPlanner(_, known)) => {
            assert!(known.contains("rrt_connect") && known.contains("ompl:RRTConnect"))
        }
        Err(other) => panic!("{other:?}"),
        Ok(p) => panic!("{} built", p.name()),
    }
    let mut planner = OmplPlanner::new("RRTConnect", &[]).unwrap();
    let mut p = square([0.1, 0.1], [0.9, 0.1]);
    p.start.push(0.0);
    assert!(run(&mut planner, &p, wall, &TimeLimit(Duration::from_secs(1))).is_err());
}

#[test]
fn the_cancel_flag_stops_a_hopeless_search() {
    let flag = Arc::new(AtomicBool::new(false));
    let f2 = flag.clone();
    let t = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(100));
        f2.store(true, Ordering::Relaxed);
    });
    let mut planner = OmplPlanner::new("RRTConnect", &[("seed", 1u64.into())]).unwrap();
    let started = Instant::now();
    let stop = Cancel(flag).or(TimeLimit(Duration::from_secs(30)));
    let r = run(&mut planner, &square([0.1, 0.1], [0.9, 0.1]), closed, &stop).unwrap();
    t.join().unwrap();
    assert!(!r.status.is_solved(), "{:?}", r.status);
    assert!(started.elapsed() < Duration::from_secs(10));
}

#[test]
fn a_panicking_checker_is_an_error_not_an_abort() {
    static CALLS: AtomicUsize = AtomicUsize::new(0);
    fn boom(q: &[f64]) -> bool {
        if CALLS.fetch_add(1, Ordering::Relaxed) == 50 {
            panic!("checker exploded");
        }
        wall(q)
    }
    let mut planner = OmplPlanner::new("RRTConnect", &[("seed", 1u64.into())]).unwrap();
    let e = run(
        &mut planner,
        &square([0.1, 0.1], [0.9, 0.1]),
        boom,
        &TimeLimit(Duration::from_secs(5)),
    )
    .unwrap_err();
    assert!(
        matches!(&e, PlanError::Callback(m) if m.contains("exploded")),
        "{e}"
    );
}

#[test]
fn optimising_planners_stop_at_the_first_solution_when_asked() {
    let p = square([0.1, 0.1], [0.9, 0.1]);
    let mut planner = OmplPlanner::new("RRTstar", &[("seed", 4u64.into())]).unwrap();
    let started = Instant::now();
    let r = run(
        &mut planner,
        &p,
        wall,
        &OnSolution.or(TimeLimit(Duration::from_secs(20))),
    )
    .unwrap();
    assert_eq!(r.status, PlanStatus::ExactSolution);
    assert!(
        started.elapsed() < Duration::from_secs(10),
        "{:?}",
        started.elapsed()
    );
}

struct Capture(std::sync::Mutex<Vec<String>>);
impl log::Log for Capture {
    fn enabled(&self, _: &log::Metadata<'_>) -> bool {
        true
    }
    fn log(&self, r: &log::Record<'_>) {
        if r.target() == "ompl" {
            if let Ok(mut v) = self.0.lock() {
                v.push(format!("{}", r.args()));
            }
        }
    }
    fn flush(&self) {}
}

#[test]
fn ompl_log_reaches_the_log_facade() {
    static LOGGER: std::sync::OnceLock<Capture> = std::sync::OnceLock::new();
    let logger = LOGGER.get_or_init(|| Capture(std::sync::Mutex::new(Vec::new())));
    let _ = log::set_logger(logger);
    log::set_max_level(log::LevelFilter::Trace);
    let mut planner = OmplPlanner::new("RRTConnect", &[("seed", 5u64.into())]).unwrap();
    run(
        &mut planner,
        &square([0.1, 0.1], [0.9, 0.1]),
        wall,
        &TimeLimit(Duration::from_secs(5)),
    )
    .unwrap();
    let lines = logger.0.lock().unwrap();
    assert!(lines.iter().any(|l| l.contains("RRTConnect")), "{lines:?}");
}

/// A planner swap under the same budget: `MotionCheckLimit` counts the same thing (calls of
/// the motion validator) under the native planner and OMPL's, and `IterationLimit` each
/// planner's own iterations (OMPL's: the polls of its termination condition). On a goal
/// that cannot be reached both run to the budget and stop there.
#[test]
fn the_limits_count_the_same_units_under_the_native_planner_and_ompl() {
    use hct_plan::{IterationLimit, MotionCheckLimit};
    let p = square([0.1, 0.1], [0.9, 0.1]);
    for name in ["rrt_connect", "ompl:RRTConnect"] {
        let mut planner =
            planner_by_name(name, &[("range", 0.1.into()), ("seed", 3u64.into())]).unwrap();
        // (OMPL calls the nearest miss an approximate solution.)
        let r = run(planner.as_mut(), &p, closed, &MotionCheckLimit(400)).unwrap();
        assert!(!r.status.is_solved(), "{name}: {:?}", r.status);
        // Read at each poll: one connection's extensions may run a little past it.
        assert!(
            (400..=440).contains(&r.stats.motion_checks),
            "{name}: {} motion checks",
            r.stats.motion_checks
        );
        let r = run(planner.as_mut(), &p, closed, &IterationLimit(60)).unwrap();
        assert!(!r.status.is_solved(), "{name}: {:?}", r.status);
        assert_eq!(r.stats.iterations, 60, "{name}");
        assert!(r.stats.motion_checks > 0, "{name}");
    }
}

/// hct's OMPL settings load from a file by their field names: the defaults round-trip, a
/// misspelt field is an error, and the loaded values are validated.
#[test]
fn ompl_settings_load_from_a_file_and_are_validated() {
    use hct_ffi::ompl::OmplSettings;
    let d = OmplSettings::default();
    d.validate().unwrap();
    let text = serde_json::to_string(&d).unwrap();
    assert_eq!(serde_json::from_str::<OmplSettings>(&text).unwrap(), d);
    let some: OmplSettings = serde_json::from_str(r#"{"seed": 9, "simplify": false}"#).unwrap();
    assert_eq!(
        (some.seed, some.simplify, some.time_limit),
        (9, false, d.time_limit)
    );
    assert!(serde_json::from_str::<OmplSettings>(r#"{"sed": 9}"#).is_err());
    let bad: OmplSettings = serde_json::from_str(r#"{"simplify_time": -1.0}"#).unwrap();
    assert!(bad.validate().is_err());
}
