//! RRT-Connect on a 2D wall with a gap and on the JAKA Zu7 around a box; statuses, bad
//! input, determinism, the registry.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_geom::robot::Robot;
use hct_plan::{
    planner_by_name, CollisionWorld, DiscreteMotion, FnState, IterationLimit, Obstacle, OnSolution,
    PlanError, PlanStatus, Problem, Termination, TimeLimit, Validity,
};
use nalgebra::{Isometry3, Vector3};

/// The unit square with a wall at x = 0.5 and a gap at y ∈ [0.8, 0.9].
fn wall(q: &[f64]) -> bool {
    !(0.45..=0.55).contains(&q[0]) || (0.8..=0.9).contains(&q[1])
}

fn square(start: [f64; 2], goal: [f64; 2]) -> Problem {
    Problem {
        bounds: vec![(0.0, 1.0); 2],
        start: start.to_vec(),
        goals: vec![goal.to_vec()],
    }
}

fn solve(p: &Problem, seed: u64, stop: &dyn Termination) -> hct_plan::PlanResult {
    let motion = DiscreteMotion {
        state: FnState(wall),
        resolution: 0.005,
    };
    let v = Validity {
        state: &FnState(wall),
        motion: &motion,
    };
    planner_by_name(
        "rrt_connect",
        &[("seed", seed.into()), ("range", 0.1.into())],
    )
    .unwrap()
    .solve(p, &v, stop)
    .unwrap()
}

#[test]
fn finds_the_gap_and_shortcuts() {
    let p = square([0.1, 0.1], [0.9, 0.1]);
    let r = solve(&p, 3, &IterationLimit(100_000).or(OnSolution));
    assert_eq!(r.status, PlanStatus::ExactSolution);
    assert_eq!(r.path.first().unwrap(), &p.start);
    assert_eq!(r.path.last().unwrap(), &p.goals[0]);
    let motion = DiscreteMotion {
        state: FnState(wall),
        resolution: 0.001,
    };
    for w in r.path.windows(2) {
        assert!(hct_plan::MotionValidator::is_valid_motion(
            &motion, &w[0], &w[1]
        ));
    }
    // Through the gap: at least 2 × the distance up to y = 0.8.
    assert!(r.stats.length >= 2.0 * (0.8f64 - 0.1).hypot(0.4) - 1e-9);
    assert!(r.stats.length <= r.stats.raw_length + 1e-12);
    assert!(r.stats.iterations > 0 && r.stats.states > 2);
}

/// The termination bounds the whole solve, shortcutting included: a cancel raised by the
/// first motion check after the search is done returns the path as the search found it,
/// checked, where an uncancelled run shortcuts it; raised any earlier, the search stops
/// (timeout). The first check that lets the search finish is found by bisection: the
/// outcome is a step in it (deterministic: a seed and no clock).
#[test]
fn a_cancel_during_shortcutting_returns_the_path_found_so_far() {
    use hct_plan::{Cancel, MotionValidator};
    use std::cell::Cell;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    type WallMotion = DiscreteMotion<FnState<fn(&[f64]) -> bool>>;
    struct Raising<'a> {
        inner: &'a WallMotion,
        calls: Cell<u64>,
        raise_at: u64,
        flag: Arc<AtomicBool>,
    }
    impl MotionValidator for Raising<'_> {
        fn is_valid_motion(&self, a: &[f64], b: &[f64]) -> bool {
            self.calls.set(self.calls.get() + 1);
            if self.calls.get() >= self.raise_at {
                self.flag.store(true, Ordering::SeqCst);
            }
            self.inner.is_valid_motion(a, b)
        }
    }
    let p = square([0.1, 0.1], [0.9, 0.1]);
    let inner = DiscreteMotion {
        state: FnState(wall as fn(&[f64]) -> bool),
        resolution: 0.005,
    };
    let run = |raise_at: u64| {
        let flag = Arc::new(AtomicBool::new(false));
        let motion = Raising {
            inner: &inner,
            calls: Cell::new(0),
            raise_at,
            flag: flag.clone(),
        };
        let v = Validity {
            state: &FnState(wall),
            motion: &motion,
        };
        planner_by_name(
            "rrt_connect",
            &[("seed", 3u64.into()), ("range", 0.1.into())],
        )
        .unwrap()
        .solve(&p, &v, &IterationLimit(100_000).or(Cancel(flag)))
        .unwrap()
    };
    let full = run(u64::MAX);
    assert_eq!(full.status, PlanStatus::ExactSolution);
    assert!(full.stats.length < full.stats.raw_length - 1e-9);
    let (mut lo, mut hi) = (1u64, 1u64 << 32);
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if run(mid).status == PlanStatus::ExactSolution {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    assert_eq!(run(lo - 1).status, PlanStatus::Timeout);
    let cut = run(lo);
    assert_eq!(cut.status, PlanStatus::ExactSolution);
    // Raised at the search's last check: no shortcut attempt ran.
    assert!((cut.stats.length - cut.stats.raw_length).abs() < 1e-12);
    assert!((cut.stats.raw_length - full.stats.raw_length).abs() < 1e-12);
    for w in cut.path.windows(2) {
        assert!(inner.is_valid_motion(&w[0], &w[1]));
    }
}

#[test]
fn same_seed_same_path() {
    let p = square([0.1, 0.1], [0.9, 0.2]);
    let a = solve(&p, 7, &IterationLimit(100_000).or(OnSolution));
    let b = solve(&p, 7, &IterationLimit(100_000).or(OnSolution));
    let c = solve(&p, 8, &IterationLimit(100_000).or(OnSolution));
    assert_eq!(a.path, b.path);
    assert_eq!(a.stats.iterations, b.stats.iterations);
    assert_ne!(a.path, c.path);
}

/// Best of several searches: around a wall through one of two gaps, each seed's best of 16
/// is never longer than its single search (the first search is the single one), shorter
/// for most seeds, and no more than 1 % above the shortest route (2 · hypot(0.4, 0.1) + 0.1,
/// through the near gap's upper edge). Deterministic under an iteration limit.
#[test]
fn best_of_several_searches_keeps_the_shortest() {
    let walls = |q: &[f64]| {
        !(0.45..=0.55).contains(&q[0])
            || (0.3..=0.4).contains(&q[1])
            || (0.85..=0.95).contains(&q[1])
    };
    let motion = DiscreteMotion {
        state: FnState(walls),
        resolution: 0.005,
    };
    let v = Validity {
        state: &FnState(walls),
        motion: &motion,
    };
    let p = Problem {
        bounds: vec![(0.0, 1.0); 2],
        start: vec![0.05, 0.5],
        goals: vec![vec![0.95, 0.5]],
    };
    let run = |seed: u64, best_of: u64| {
        planner_by_name(
            "rrt_connect",
            &[
                ("seed", seed.into()),
                ("range", 0.1.into()),
                ("best_of", best_of.into()),
            ],
        )
        .unwrap()
        .solve(&p, &v, &IterationLimit(400_000))
        .unwrap()
    };
    let shortest = 2.0 * 0.4f64.hypot(0.1) + 0.1;
    let mut shorter = 0;
    for seed in 1..=12u64 {
        let one = run(seed, 1);
        let best = run(seed, 16);
        assert_eq!(one.status, PlanStatus::ExactSolution);
        assert_eq!(best.status, PlanStatus::ExactSolution);
        assert!(best.stats.length <= one.stats.length + 1e-12, "seed {seed}");
        assert!(best.stats.length >= shortest - 1e-9);
        assert!(
            best.stats.length <= 1.01 * shortest,
            "seed {seed}: {}",
            best.stats.length
        );
        shorter += usize::from(best.stats.length < one.stats.length - 1e-9);
        assert_eq!(best.path, run(seed, 16).path);
    }
    assert!(shorter >= 6, "only {shorter} of 12 seeds gained");
    assert!(planner_by_name("rrt_connect", &[("best_of", 0u64.into())]).is_err());
}

#[test]
fn outcomes_and_bad_input() {
    let stop = IterationLimit(2000);
    assert_eq!(
        solve(&square([0.5, 0.5], [0.9, 0.1]), 1, &stop).status,
        PlanStatus::InvalidStart
    );
    assert_eq!(
        solve(&square([0.1, 0.1], [0.5, 0.1]), 1, &stop).status,
        PlanStatus::InvalidGoal
    );
    // A goal walled in: the budget runs out.
    let boxed = |q: &[f64]| {
        wall(q) && !((0.7..0.75).contains(&q[0]) || (0.7..0.75).contains(&q[1]) && q[0] > 0.7)
    };
    let motion = DiscreteMotion {
        state: FnState(boxed),
        resolution: 0.002,
    };
    let v = Validity {
        state: &FnState(boxed),
        motion: &motion,
    };
    let r = planner_by_name("rrt_connect", &[])
        .unwrap()
        .solve(&square([0.1, 0.1], [0.9, 0.9]), &v, &IterationLimit(3000))
        .unwrap();
    assert_eq!(r.status, PlanStatus::Timeout);
    assert!(r.path.is_empty());
    // Time limits compose too.
    let r = solve(
        &square([0.1, 0.1], [0.9, 0.1]),
        1,
        &TimeLimit(std::time::Duration::from_secs(5)).or(OnSolution),
    );
    assert!(r.status.is_solved());

    let mut p = square([0.1, 0.1], [0.9, 0.1]);
    p.start = vec![0.1];
    let motion = DiscreteMotion {
        state: FnState(wall),
        resolution: 0.01,
    };
    let v = Validity {
        state: &FnState(wall),
        motion: &motion,
    };
    let mut planner = planner_by_name("rrt_connect", &[]).unwrap();
    assert!(matches!(
        planner.solve(&p, &v, &stop),
        Err(PlanError::InvalidProblem { .. })
    ));
    p.start = vec![f64::NAN, 0.1];
    assert!(planner.solve(&p, &v, &stop).is_err());
    p.start = vec![1.5, 0.1];
    assert!(planner.solve(&p, &v, &stop).is_err());
    p.start = vec![0.1, 0.1];
    p.goals.clear();
    assert!(planner.solve(&p, &v, &stop).is_err());

    assert!(matches!(
        planner_by_name("nope", &[]),
        Err(PlanError::UnknownPlanner(..))
    ));
    assert!(matches!(
        planner_by_name("rrt_connect", &[("speed", 1.0.into())]),
        Err(PlanError::UnknownParameter { .. })
    ));
    assert!(matches!(
        planner_by_name("rrt_connect", &[("goal_bias", 2.0.into())]),
        Err(PlanError::InvalidParameter { .. })
    ));
    assert!(planner_by_name("rrt_connect", &[("seed", 1.5.into())]).is_err());
}

#[test]
fn jaka_plans_around_a_box_and_every_state_is_valid() {
    let robot = Robot::jaka_zu7().unwrap();
    let mut world = CollisionWorld::new(robot, 0.01).unwrap();
    // A box in front of the arm, between the two poses.
    world
        .add_obstacle(Obstacle::Box {
            pose: Isometry3::translation(0.45, 0.0, 0.35),
            half: Vector3::new(0.08, 0.25, 0.08),
        })
        .unwrap();
    assert!(world
        .add_obstacle(Obstacle::Sphere {
            centre: nalgebra::Point3::origin(),
            radius: -1.0
        })
        .is_err());
    // Sizes that passed before (issue 19): an infinite capsule (W5) and a cylinder of
    // radius −0.0 (P3, which reached parry3d's assertion in the mesh world).
    assert!(world
        .add_obstacle(Obstacle::Capsule(hct_geom::shape::Capsule {
            a: nalgebra::Point3::origin(),
            b: nalgebra::Point3::new(0.0, 0.0, 1.0),
            radius: f64::INFINITY,
        }))
        .is_err());
    assert!(world
        .add_obstacle(Obstacle::Cylinder {
            pose: Isometry3::identity(),
            radius: -0.0,
            half_length: 0.05,
        })
        .is_err());
    let bounds: Vec<(f64, f64)> = world
        .robot()
        .active_joints()
        .map(|j| (j.limits.lower.max(-3.2), j.limits.upper.min(3.2)))
        .collect();
    // Seeded search for a valid pose with the tool in front of the arm on each side of the box.
    let tip = world.robot().link_index("Link_6").unwrap();
    let mut rng = hct_geom::rng::SplitMix64::new(5);
    let mut pick = |side: f64| {
        world
            .sample_valid(&bounds, &mut rng, 0.03, 100_000, |_, poses| {
                let t = poses[tip].translation.vector;
                t.x > 0.3 && side * t.y > 0.3 && t.z > 0.2
            })
            .unwrap()
            .expect("a valid pose on each side")
    };
    let (start, goal) = (pick(1.0), pick(-1.0));
    let direct = DiscreteMotion {
        state: &world,
        resolution: 0.02,
    };
    assert!(
        !hct_plan::MotionValidator::is_valid_motion(&direct, &start, &goal),
        "the box must block the direct motion"
    );
    let p = Problem {
        bounds: bounds.clone(),
        start,
        goals: vec![goal],
    };
    let motion = DiscreteMotion {
        state: &world,
        resolution: 0.02,
    };
    let v = Validity {
        state: &world,
        motion: &motion,
    };
    let r = planner_by_name("rrt_connect", &[("seed", 2u64.into())])
        .unwrap()
        .solve(&p, &v, &IterationLimit(50_000).or(OnSolution))
        .unwrap();
    assert_eq!(r.status, PlanStatus::ExactSolution, "{:?}", r.stats);
    // Audit at 5 mrad.
    for w in r.path.windows(2) {
        let n = (hct_plan::path_length(w) / 0.005).ceil() as usize;
        for k in 0..=n {
            let t = k as f64 / n.max(1) as f64;
            let q: Vec<f64> = w[0]
                .iter()
                .zip(&w[1])
                .map(|(a, b)| a + (b - a) * t)
                .collect();
            assert!(
                world.clearance(&q).unwrap() > -0.002,
                "audit: penetrates at {q:?}"
            );
        }
    }
    assert!(world.clearance(&[0.0; 5]).is_err());
    assert!(world
        .sample_valid(
            &bounds[..3],
            &mut hct_geom::rng::SplitMix64::new(1),
            0.0,
            10,
            |_, _| true
        )
        .is_err());
    assert_eq!(
        world
            .sample_valid(
                &bounds,
                &mut hct_geom::rng::SplitMix64::new(1),
                0.0,
                10,
                |_, _| false
            )
            .unwrap(),
        None
    );
}

/// A 6-D unit hypercube with a ball in the middle, corner to corner: connected by
/// construction, so a correct RRT-Connect solves it quickly for any seed.
#[test]
fn six_dimensional_ball_is_always_solved() {
    let ball = |q: &[f64]| q.iter().map(|x| (x - 0.5) * (x - 0.5)).sum::<f64>() > 0.35 * 0.35;
    let motion = DiscreteMotion {
        state: FnState(ball),
        resolution: 0.01,
    };
    let v = Validity {
        state: &FnState(ball),
        motion: &motion,
    };
    let p = Problem {
        bounds: vec![(0.0, 1.0); 6],
        start: vec![0.05; 6],
        goals: vec![vec![0.95; 6]],
    };
    for seed in 1..=20u64 {
        let r = planner_by_name("rrt_connect", &[("seed", seed.into())])
            .unwrap()
            .solve(&p, &v, &IterationLimit(20_000).or(OnSolution))
            .unwrap();
        assert_eq!(
            r.status,
            PlanStatus::ExactSolution,
            "seed {seed}: {:?}",
            r.stats
        );
    }
}

/// Issue 19, D3: a motion of 10^12 rad allocated 8 GiB and aborted, a non-finite one looped
/// for ever, and bounds of ±10^12 passed validation. Now the motion is invalid (too long to
/// check at the resolution), at once, and the bounds are an error naming the field.
#[test]
fn motions_too_long_to_check_are_invalid_and_huge_bounds_are_errors() {
    use hct_plan::MotionValidator as _;
    let calls = std::cell::Cell::new(0usize);
    let free = hct_plan::FnState(|_: &[f64]| {
        calls.set(calls.get() + 1);
        true
    });
    let motion = hct_plan::DiscreteMotion {
        state: &free,
        resolution: 0.01,
    };
    assert!(!motion.is_valid_motion(&[0.0], &[1e12]));
    assert!(!motion.is_valid_motion(&[0.0], &[f64::INFINITY]));
    assert!(!motion.is_valid_motion(&[0.0], &[f64::NAN]));
    assert!(!motion.is_valid_motion(&[0.0, 0.0], &[1.0]));
    assert_eq!(
        calls.get(),
        0,
        "nothing is checked on a motion that cannot be"
    );
    let zero = hct_plan::DiscreteMotion {
        state: &free,
        resolution: 0.0,
    };
    assert!(!zero.is_valid_motion(&[0.0], &[1.0]));
    let infinite = hct_plan::DiscreteMotion {
        state: &free,
        resolution: f64::INFINITY,
    };
    assert!(!infinite.is_valid_motion(&[0.0], &[1.0]));
    // The longest checkable motion is still checked, state by state.
    let n = hct_plan::validity::MAX_MOTION_STEPS as f64 * 0.01;
    assert!(motion.is_valid_motion(&[0.0], &[n]));
    assert!(calls.get() >= hct_plan::validity::MAX_MOTION_STEPS);
    assert!(motion.is_valid_motion(&[0.0], &[1.0]));
    let problem = hct_plan::Problem {
        bounds: vec![(-1e12, 1e12)],
        start: vec![0.0],
        goals: vec![vec![1.0]],
    };
    let e = problem.validate().unwrap_err().to_string();
    assert!(e.contains("bounds"), "{e}");
    let fine = hct_plan::Problem {
        bounds: vec![(-hct_plan::problem::MAX_BOUND, hct_plan::problem::MAX_BOUND)],
        ..problem
    };
    assert!(fine.validate().is_ok());
}

/// A URDF tree of `n` links: link `i` hangs from link `parent(i)` by a revolute joint (or a
/// fixed one where `fixed(i)`).
fn tree_urdf(n: usize, parent: impl Fn(usize) -> usize, fixed: impl Fn(usize) -> bool) -> String {
    let mut xml = String::from("<robot name='t'><link name='l0'/>");
    for i in 1..n {
        xml.push_str(&format!(
            "<link name='l{i}'><collision><geometry><box size='0.02 0.02 0.1'/></geometry></collision></link>"
        ));
        let kind = if fixed(i) { "fixed" } else { "revolute" };
        xml.push_str(&format!(
            "<joint name='j{i}' type='{kind}'><parent link='l{p}'/><child link='l{i}'/>\
             <origin xyz='0 0 0.1'/><axis xyz='0 1 0'/>\
             <limit lower='-1' upper='1' effort='1' velocity='1'/></joint>",
            p = parent(i)
        ));
    }
    xml.push_str("</robot>");
    xml
}

/// Issue 19, D4: `CollisionWorld::new` compared the joint lists of every pair of links
/// element by element (O(n⁴), 27 s for a 1000-link chain). Now a 1000-link chain builds, and
/// on a branching tree with fixed joints the pairs it checks are exactly those with a
/// movable joint between them (the definition, by sets).
#[test]
fn a_long_chain_builds_and_the_checked_pairs_are_those_that_move_relative() {
    let chain = Robot::from_urdf_str(&tree_urdf(1000, |i| i - 1, |_| false), None).unwrap();
    let world = CollisionWorld::new(chain, 0.0).unwrap();
    assert_eq!(world.robot().dof(), 999);
    let n = 40;
    let robot = Robot::from_urdf_str(
        &tree_urdf(n, |i| (i * 7 + 3) % i.max(1) / 2, |i| i % 3 == 0),
        None,
    )
    .unwrap();
    let bound = hct_plan::MotionBound::new(&robot, 0.0);
    // The movable joints above each link, by walking up the tree.
    let above = |mut l: usize| {
        let mut set = std::collections::BTreeSet::new();
        while let Some(j) = robot.joints().iter().find(|j| j.child == l) {
            if j.kind != hct_geom::robot::JointKind::Fixed {
                set.insert(j.name.clone());
            }
            l = j.parent;
        }
        set
    };
    let mut moving = 0;
    for a in 0..n {
        for b in 0..n {
            let want = above(a) != above(b);
            assert_eq!(bound.moves_relative(a, b), want, "links {a} {b}");
            moving += usize::from(want);
        }
    }
    assert!(moving > 0 && moving < n * n);
}

/// A path of fewer than two states has length `+0.0` (not the `-0.0` a float sum of nothing
/// gives); a path's length is the sum of its steps.
#[test]
fn path_length_of_short_paths_is_zero() {
    assert!(hct_plan::path_length(&[]).is_sign_positive());
    assert_eq!(hct_plan::path_length(&[]), 0.0);
    assert_eq!(hct_plan::path_length(&[vec![1.0, 2.0]]), 0.0);
    let l = hct_plan::path_length(&[vec![0.0, 0.0], vec![3.0, 4.0], vec![3.0, 5.0]]);
    assert!((l - 6.0).abs() < 1e-12);
}

/// RRT-Connect's parameters load from a file (YAML here, as MoveIt's are): the defaults
/// round-trip, a partial file keeps the defaults elsewhere, an unknown key is an error.
#[test]
fn rrt_connect_params_load_from_yaml_with_defaults() {
    use hct_plan::RrtConnectParams;
    let d = RrtConnectParams::default();
    let text = serde_norway::to_string(&d).unwrap();
    assert_eq!(
        serde_norway::from_str::<RrtConnectParams>(&text).unwrap(),
        d
    );
    let partial: RrtConnectParams = serde_norway::from_str("range: 0.3\nbest_of: 4\n").unwrap();
    assert_eq!((partial.range, partial.best_of), (0.3, 4));
    assert_eq!(partial.goal_bias, d.goal_bias);
    assert!(serde_norway::from_str::<RrtConnectParams>("rnage: 0.3\n").is_err());
}

/// `PlanSession`: a malformed problem is an error; an invalid start or every goal invalid
/// is the finished outcome; a claimed solution that is not valid (a state or segment in
/// collision, a state outside the bounds) is reported as a crash with no path, one that is
/// valid but stops short of the goal as approximate; checks and iterations are counted and
/// the length filled in.
#[test]
fn plan_session_does_the_bookkeeping() {
    use hct_plan::PlanSession;
    // A wall at x = 0.5 for y < 0.7.
    let state = FnState(|q: &[f64]| !((q[0] - 0.5).abs() < 0.02 && q[1] < 0.7));
    let motion = DiscreteMotion {
        state,
        resolution: 0.005,
    };
    let v = Validity {
        state: &state,
        motion: &motion,
    };
    let problem = |start: [f64; 2], goal: [f64; 2]| Problem {
        bounds: vec![(0.0, 1.0); 2],
        start: start.to_vec(),
        goals: vec![goal.to_vec()],
    };
    let bad = problem([0.1, 0.1], [1.5, 0.1]);
    assert!(PlanSession::start(&bad, &v).is_err());
    let p = problem([0.5, 0.1], [0.9, 0.1]);
    let mut s = PlanSession::start(&p, &v).unwrap();
    assert_eq!(
        s.valid_goals().unwrap_err().status,
        PlanStatus::InvalidStart
    );
    let p = problem([0.1, 0.1], [0.5, 0.2]);
    let mut s = PlanSession::start(&p, &v).unwrap();
    assert_eq!(s.valid_goals().unwrap_err().status, PlanStatus::InvalidGoal);
    let p = problem([0.1, 0.1], [0.9, 0.1]);
    let mut s = PlanSession::start(&p, &v).unwrap();
    let goals = s.valid_goals().unwrap();
    assert!(!s.motion_valid(&p.start, &goals[0]));
    s.iterate();
    assert_eq!(s.progress().iterations, 1);
    // Straight through the wall: claimed, caught.
    let through = vec![p.start.clone(), goals[0].clone()];
    let r = s.finish(PlanStatus::ExactSolution, through);
    assert_eq!(r.status, PlanStatus::Crash);
    assert!(r.path.is_empty() && r.stats.length == 0.0);
    // The start and the goal checked, the motion between them.
    assert_eq!((r.stats.state_checks, r.stats.motion_checks), (2, 1));
    // Around the wall but outside the bounds: caught too.
    let s = PlanSession::start(&p, &v).unwrap();
    let outside = vec![p.start.clone(), vec![0.5, 1.2], goals[0].clone()];
    assert_eq!(
        s.finish(PlanStatus::ExactSolution, outside).status,
        PlanStatus::Crash
    );
    // Over the wall: valid.
    let s = PlanSession::start(&p, &v).unwrap();
    let over = vec![p.start.clone(), vec![0.5, 0.8], goals[0].clone()];
    let r = s.finish(PlanStatus::ExactSolution, over.clone());
    assert_eq!(r.status, PlanStatus::ExactSolution);
    assert!((r.stats.length - hct_plan::path_length(&over)).abs() < 1e-12);
    // A valid path that stops short of the goal is approximate, kept for inspection; one
    // that ends within 1e-9 of it is exact.
    let s = PlanSession::start(&p, &v).unwrap();
    let short = vec![p.start.clone(), vec![0.3, 0.1]];
    let r = s.finish(PlanStatus::ExactSolution, short);
    assert_eq!(r.status, PlanStatus::ApproximateSolution);
    assert_eq!(r.path.len(), 2);
    let s = PlanSession::start(&p, &v).unwrap();
    let near = vec![p.start.clone(), vec![0.5, 0.8], vec![0.9, 0.1 + 1e-12]];
    assert_eq!(
        s.finish(PlanStatus::ExactSolution, near).status,
        PlanStatus::ExactSolution
    );
    // A timeout keeps no path.
    let s = PlanSession::start(&p, &v).unwrap();
    let r = s.finish(PlanStatus::Timeout, over);
    assert!(r.path.is_empty() && r.stats.raw_length == 0.0);
}

/// Issue 15's first obstacle: random queries on the JAKA around a sphere. Against its
/// boxes (`CollisionWorld::with_geometry`) every one is solved in 20 000 iterations with
/// certified motion; against the capsules alone 11 of these 26 were (measured with
/// `bench/examples/jaka_queries.rs`).
#[cfg(feature = "mesh")]
#[test]
fn random_jaka_queries_plan_against_its_boxes() {
    let mut world = CollisionWorld::with_geometry(Robot::jaka_zu7().unwrap(), 0.01).unwrap();
    world
        .add_obstacle(Obstacle::Sphere {
            centre: nalgebra::Point3::new(0.4, 0.0, 0.4),
            radius: 0.1,
        })
        .unwrap();
    let bounds: Vec<(f64, f64)> = world
        .robot()
        .active_joints()
        .map(|j| (j.limits.lower, j.limits.upper))
        .collect();
    let mut rng = hct_geom::rng::SplitMix64::new(7);
    let motion = hct_plan::CertifiedMotion::new(&world);
    let validity = Validity {
        state: &world,
        motion: &motion,
    };
    for i in 0..26u64 {
        let mut draw = || loop {
            let q: Vec<f64> = bounds.iter().map(|&(lo, hi)| rng.range(lo, hi)).collect();
            if hct_plan::StateValidator::is_valid(&world, &q) {
                break q;
            }
        };
        let (start, goal) = (draw(), draw());
        let problem = Problem {
            bounds: bounds.clone(),
            start,
            goals: vec![goal],
        };
        let mut planner = planner_by_name("rrt_connect", &[("seed", i.into())]).unwrap();
        let r = planner
            .solve(&problem, &validity, &IterationLimit(20_000))
            .unwrap();
        assert_eq!(r.status, PlanStatus::ExactSolution, "query {i}");
    }
}

/// Parameters are typed: a seed or a count is a whole number (all 64 bits of a seed; a real
/// number, even an integral one, is an error), a range or a bias a number (a flag is an
/// error), and the values are range-checked as before.
#[test]
fn planner_parameters_are_typed() {
    use hct_plan::ParamValue;
    assert!(planner_by_name("rrt_connect", &[("seed", u64::MAX.into())]).is_ok());
    assert!(planner_by_name("rrt_connect", &[("seed", ((1u64 << 53) + 1).into())]).is_ok());
    for (name, value) in [
        ("seed", ParamValue::Real(3.0)),
        ("best_of", ParamValue::Real(2.0)),
        ("shortcut_attempts", ParamValue::Whole(u64::MAX)),
        ("range", ParamValue::Flag(true)),
        ("goal_bias", ParamValue::Real(f64::NAN)),
        ("best_of", ParamValue::Whole(0)),
    ] {
        assert!(
            matches!(
                planner_by_name("rrt_connect", &[(name, value)]),
                Err(hct_plan::PlanError::InvalidParameter { .. })
            ),
            "{name} = {value:?}"
        );
    }
    // A whole number where a number goes is that number.
    assert!(planner_by_name("rrt_connect", &[("range", 1u64.into())]).is_ok());
    assert_eq!(ParamValue::Flag(true).to_string(), "1");
    assert_eq!(ParamValue::Whole(7).real(), Some(7.0));
}
