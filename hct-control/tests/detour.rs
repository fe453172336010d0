//! A forearm held across the arm's straight path, then withdrawn: the controller waits for
//! it or plans around it (never touching its padded estimate), and once it is gone goes
//! straight (braking at most once to leave a detour, from the exact point where braking
//! ends) and reaches the goal within the joint limits; a forearm that stays is detoured
//! after the arm has waited about as long as the detour costs.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod common;

use hct_control::{ControlStatus, PersonEstimate, PersonPart};
use hct_geom::robot::Robot;
use hct_geom::shape::Cylinder;
use hct_plan::BlendedSmoother;
use nalgebra::{Unit, Vector3};

/// What one trial did: the cycle the goal was reached at (`None`: not within `cycles`),
/// braking episodes after the forearm left, planner calls, and the first cycle the arm
/// moved off its start.
struct Outcome {
    reached: Option<usize>,
    braking_after: usize,
    replans: usize,
    first_move: Option<usize>,
}

/// The JAKA from `up` to `down` with a forearm across the straight motion's middle for
/// the first `present` cycles of 0.1 s; every sample within the joint limits and (while
/// the forearm is there) clear of its padded cylinder.
fn trial(seed: u64, present: usize, cycles: usize) -> Outcome {
    trial_of(Robot::jaka_zu7().unwrap(), 0.0, seed, present, cycles)
}

/// [`trial`] for another six-joint robot, its last joint wound by `wound` radians at both
/// ends.
fn trial_of(robot: Robot, wound: f64, seed: u64, present: usize, cycles: usize) -> Outcome {
    let mut up = common::deg([25.0, 35.0, 0.0, 50.0, 90.0, 0.0]);
    let mut down = common::deg([-25.0, 15.0, 0.0, 30.0, 90.0, 0.0]);
    up[5] += wound;
    down[5] += wound;
    let limits = common::jaka_limits();
    let mut c = common::robot_controller(robot, &up, seed, BlendedSmoother::default());
    // Across the end effector's way at the middle of the straight joint motion.
    let mid: Vec<f64> = up.iter().zip(&down).map(|(a, b)| 0.5 * (a + b)).collect();
    let ee = c.links_at(&mid).unwrap().last().unwrap().a;
    let axis = Unit::new_normalize(Vector3::new(0.0, 0.3, 1.0));
    let forearm = PersonEstimate {
        time: 0.0,
        parts: vec![PersonPart {
            cylinder: Cylinder {
                base: ee - axis.into_inner() * 0.13,
                axis,
                radius: 0.04,
                length: 0.26,
            },
            padding: 0.02,
            velocity: Some(Vector3::zeros()),
        }],
    };
    let gone = PersonEstimate {
        time: 0.0,
        parts: Vec::new(),
    };
    let ends = [&up, &down].map(|q| forearm.part_clearance(0, &c.links_at(q).unwrap(), 0.0));
    assert!(ends.iter().all(|d| *d > 0.0), "the ends are free: {ends:?}");
    c.set_goal(&down).unwrap();
    let dt = c.settings().control_period;
    let mut prev = c.state().clone();
    let (mut braking_after, mut was_braking) = (0, false);
    let (mut reached, mut first_move) = (None, None);
    for k in 0..cycles {
        let present = k < present;
        let person = if present { &forearm } else { &gone };
        let r = c.cycle(person, 0.1).unwrap();
        for s in &r.samples {
            if present {
                let d = forearm.part_clearance(0, &c.links_at(&s.position).unwrap(), 0.0);
                assert!(d > 0.0, "seed {seed}: into the padded forearm ({d})");
            }
            common::assert_within_limits(&limits, &prev, s, dt, &format!("seed {seed}"));
            prev = s.clone();
        }
        if first_move.is_none()
            && c.state()
                .position
                .iter()
                .zip(&up)
                .any(|(a, b)| (a - b).abs() > 1e-3)
        {
            first_move = Some(k);
        }
        let braking = r.status == ControlStatus::Braking;
        if !present && braking && !was_braking {
            braking_after += 1;
        }
        was_braking = braking;
        if c.done() {
            reached = Some(k);
            break;
        }
    }
    Outcome {
        reached,
        braking_after,
        replans: c.replans(),
        first_move,
    }
}

#[test]
fn a_withdrawn_forearm_lets_the_arm_go_straight() {
    for seed in 0..3u64 {
        let o = trial(seed, 20, 120);
        let Some(k) = o.reached else {
            panic!("seed {seed}: the goal was not reached after the forearm left");
        };
        assert!(o.replans > 0, "seed {seed}: the forearm forced no plan");
        // With nobody there, at most one stop to leave a detour.
        assert!(
            o.braking_after <= 1,
            "seed {seed}: braked {} times after",
            o.braking_after
        );
        assert!(k < 60, "seed {seed}: reached only at cycle {k}");
    }
}

/// A JAKA whose last joint turns without limits (a continuous joint, ±∞ in the URDF):
/// the controller's replans get finite bounds for it and plan around the forearm, also with
/// the joint wound five turns, past the bounds about zero.
#[test]
fn a_continuous_joint_is_planned_within_finite_bounds() {
    let urdf = include_str!("../../hct-geom/robots/jaka_zu7.urdf").replace(
        r#"<joint name="joint_6" type="revolute">"#,
        r#"<joint name="joint_6" type="continuous">"#,
    );
    let mut robot = Robot::from_urdf_str(&urdf, None).unwrap();
    robot
        .apply_srdf(include_str!("../../hct-geom/robots/jaka_zu7.srdf"))
        .unwrap();
    let last = robot.active_joints().last().unwrap();
    assert!(last.limits.upper.is_infinite(), "{:?}", last.limits);
    for wound in [0.0, 5.0 * std::f64::consts::TAU] {
        let o = trial_of(robot.clone(), wound, 0, 20, 120);
        assert!(o.replans > 0, "wound {wound}: the forearm forced no plan");
        assert!(
            o.reached.is_some(),
            "wound {wound}: the goal was not reached"
        );
    }
}

/// A forearm that stays: the arm waits for it about as long as the detour costs over the
/// straight motion, then takes the detour and gets there.
#[test]
fn a_forearm_that_stays_is_detoured_after_a_wait() {
    for seed in 0..3u64 {
        // (The detours pass the forearm closely, where the monitor slows the arm: up to a
        // minute at the end.)
        let o = trial(seed, usize::MAX, 900);
        let moved = o.first_move.expect("the arm never moved");
        assert!(moved >= 20, "seed {seed}: it detoured after {moved} cycles");
        assert!(
            o.reached.is_some(),
            "seed {seed}: never got there (moved at cycle {moved})"
        );
    }
}

/// On the detour (taken after the wait) when the forearm leaves: the arm leaves the detour
/// for the straight motion, braking once, and gets there.
#[test]
fn a_forearm_withdrawn_during_the_detour_is_left_for_the_straight_motion() {
    let mut left = 0;
    for seed in 0..3u64 {
        // When this seed's arm first moves with the forearm there, it is on its detour.
        let moved = trial(seed, usize::MAX, 300)
            .first_move
            .expect("never moved");
        let withdraw = moved + 10;
        let o = trial(seed, withdraw, withdraw + 200);
        assert_eq!(
            o.first_move,
            Some(moved),
            "seed {seed}: the same run up to the withdrawal"
        );
        let Some(k) = o.reached else {
            panic!("seed {seed}: the goal was not reached after the forearm left");
        };
        assert!(
            o.braking_after <= 1,
            "seed {seed}: braked {} times after",
            o.braking_after
        );
        left += usize::from(o.braking_after == 1);
        // The rest of a detour alone takes longer (see the test above).
        assert!(
            k < withdraw + 60,
            "seed {seed}: reached {} cycles after",
            k - withdraw
        );
    }
    assert!(left >= 2, "the detour was left in {left} of 3");
}
