//! What the controller's integration tests share.

use hct_plan::{JointState, KinematicLimits};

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
