//! What the controller's integration tests share.

use hct_control::{world_at_rest, Controller, ControllerSettings, SsmMonitor};
use hct_geom::robot::Robot;
use hct_plan::{JointState, KinematicLimits, RrtConnect, RrtConnectParams, TrajectorySmoother};
use nalgebra::Isometry3;

/// Six joint angles in degrees, in radians.
pub fn deg(v: [f64; 6]) -> Vec<f64> {
    v.iter().map(|d| d.to_radians()).collect()
}

/// The tests' JAKA limits: 1.57 rad/s, 6 rad/s², 60 rad/s³ on every joint.
pub fn jaka_limits() -> KinematicLimits {
    KinematicLimits::uniform(6, 1.57, 6.0, 60.0)
}

/// A controller of the JAKA Zu7 at rest at `start` in an empty cell, at its base's
/// origin, with [`jaka_limits`] and default settings, planning with RRT-Connect seeded
/// `seed` and retiming with `smoother`.
#[allow(dead_code)] // each test file compiles its own copy; detour.rs goes through robot_controller
pub fn jaka_controller<S: TrajectorySmoother>(
    start: &[f64],
    seed: u64,
    smoother: S,
) -> Controller<RrtConnect, S, SsmMonitor> {
    robot_controller(Robot::jaka_zu7().unwrap(), start, seed, smoother)
}

/// [`jaka_controller`] for another six-joint robot.
pub fn robot_controller<S: TrajectorySmoother>(
    robot: Robot,
    start: &[f64],
    seed: u64,
    smoother: S,
) -> Controller<RrtConnect, S, SsmMonitor> {
    let settings = ControllerSettings::default();
    let world = world_at_rest(robot, Vec::new(), start).unwrap();
    Controller::new(
        world,
        Isometry3::identity(),
        jaka_limits(),
        start,
        RrtConnect {
            params: RrtConnectParams {
                seed,
                ..Default::default()
            },
        },
        smoother,
        SsmMonitor::new(settings.ssm).unwrap(),
        settings,
    )
    .unwrap()
}

/// Commanded sample `s`, a control period `dt` after `prev`, within `limits`: velocity
/// and acceleration as commanded (0.1 % and 2 % for the interpolation between the plan's
/// samples), jerk as the acceleration's difference over the period (5 %).
pub fn assert_within_limits(
    limits: &KinematicLimits,
    prev: &JointState,
    s: &JointState,
    dt: f64,
    what: &str,
) {
    for j in 0..s.position.len() {
        assert!(
            s.velocity[j].abs() <= limits.velocity[j] * 1.001,
            "{what}: joint {j} velocity {}",
            s.velocity[j]
        );
        assert!(
            s.acceleration[j].abs() <= limits.acceleration[j] * 1.02,
            "{what}: joint {j} acceleration {}",
            s.acceleration[j]
        );
        let jerk = (s.acceleration[j] - prev.acceleration[j]) / dt;
        assert!(
            jerk.abs() <= limits.jerk[j] * 1.05,
            "{what}: joint {j} jerk {jerk}"
        );
    }
}
