//! Time parameterisation of geometric paths (the "retiming" after planning).
//!
//! A [`TrajectorySmoother`] turns a path (waypoints in joint space) into a trajectory
//! sampled at the control period, within per-joint velocity, acceleration and jerk limits,
//! starting from the robot's current (possibly moving) state and ending at the goal at rest.
//! Between waypoints a timed trajectory can leave the straight segments the planner checked,
//! so every sample is checked again with the planner's [`StateValidator`]; where it collides
//! the smoother falls back to stopping at waypoints (straight, rest-to-rest segments), and
//! reports which it did in [`SmoothStatus`]. hct-ffi implements it on ruckig.

use serde::{Deserialize, Serialize};

use crate::error::{PlanError, Result};
use crate::validity::StateValidator;

/// Per-joint kinematic limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KinematicLimits {
    /// Velocity, units/s.
    pub velocity: Vec<f64>,
    /// Acceleration, units/s².
    pub acceleration: Vec<f64>,
    /// Jerk, units/s³.
    pub jerk: Vec<f64>,
}

impl KinematicLimits {
    /// The same limits on `dim` joints.
    pub fn uniform(dim: usize, velocity: f64, acceleration: f64, jerk: f64) -> Self {
        KinematicLimits {
            velocity: vec![velocity; dim],
            acceleration: vec![acceleration; dim],
            jerk: vec![jerk; dim],
        }
    }

    /// Errors unless every limit is finite and > 0 and there are `dim` of each.
    pub fn validate(&self, dim: usize) -> Result<()> {
        for (field, v) in [
            ("velocity", &self.velocity),
            ("acceleration", &self.acceleration),
            ("jerk", &self.jerk),
        ] {
            if v.len() != dim {
                return Err(PlanError::InvalidProblem {
                    field: "limits",
                    reason: format!("{field} has {} values for {dim} joints", v.len()),
                });
            }
            if let Some(x) = v.iter().find(|x| !(x.is_finite() && **x > 0.0)) {
                return Err(PlanError::InvalidProblem {
                    field: "limits",
                    reason: format!("{field} limit {x} is not finite and > 0"),
                });
            }
        }
        Ok(())
    }
}

/// Position, velocity and acceleration of every joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// Positions.
    pub position: Vec<f64>,
    /// Velocities.
    pub velocity: Vec<f64>,
    /// Accelerations.
    pub acceleration: Vec<f64>,
}

impl JointState {
    /// At rest at `q`.
    pub fn at_rest(q: &[f64]) -> Self {
        JointState {
            position: q.to_vec(),
            velocity: vec![0.0; q.len()],
            acceleration: vec![0.0; q.len()],
        }
    }
}

/// A trajectory sampled at a fixed period: sample `k` is the state at `k · period`; the last
/// sample is the goal (the end of the motion, which may fall between periods).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimedTrajectory {
    /// Control period, seconds.
    pub period: f64,
    /// Total duration, seconds.
    pub duration: f64,
    /// The samples.
    pub samples: Vec<JointState>,
}

/// How a retiming ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SmoothStatus {
    /// Passing through the waypoints without stopping; no sample collides.
    Smooth,
    /// Some samples collided passing through; the trajectory stops at these waypoints
    /// (indices into the path) and no sample collides.
    StopsAt(Vec<usize>),
    /// Even stopping at every waypoint, this sample collides (possible only when the start
    /// state is moving off the path): the trajectory is returned for inspection, not for
    /// execution.
    Collides {
        /// Index of the first colliding sample.
        sample: usize,
    },
}

impl SmoothStatus {
    /// Whether the trajectory may be executed.
    pub fn is_executable(&self) -> bool {
        !matches!(self, SmoothStatus::Collides { .. })
    }
}

/// A retimed path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SmoothResult {
    /// Outcome.
    pub status: SmoothStatus,
    /// The trajectory.
    pub trajectory: TimedTrajectory,
}

/// Turns geometric paths into jerk-limited trajectories.
pub trait TrajectorySmoother {
    /// Name in reports.
    fn name(&self) -> &str;

    /// Retimes `path` (its first waypoint is where `start` is) at `period`, within `limits`,
    /// checking every sample with `check`. Errors on malformed input (dimensions, limits,
    /// a start away from the path's first waypoint).
    fn retime(
        &mut self,
        path: &[Vec<f64>],
        start: &JointState,
        limits: &KinematicLimits,
        period: f64,
        check: &dyn StateValidator,
    ) -> Result<SmoothResult>;
}

/// Errors unless `path` is a non-empty list of finite `dim`-vectors, `start` has `dim`
/// finite entries per field and sits at the path's first waypoint, and `period > 0`.
pub fn validate_retiming(
    path: &[Vec<f64>],
    start: &JointState,
    limits: &KinematicLimits,
    period: f64,
) -> Result<usize> {
    let bad = |reason: String| {
        Err(PlanError::InvalidProblem {
            field: "retiming",
            reason,
        })
    };
    let Some(first) = path.first() else {
        return bad("empty path".into());
    };
    let dim = first.len();
    limits.validate(dim)?;
    if !(period.is_finite() && period > 0.0) {
        return bad(format!("period {period} is not finite and > 0"));
    }
    for (i, q) in path.iter().enumerate() {
        if q.len() != dim || !q.iter().all(|x| x.is_finite()) {
            return bad(format!("waypoint {i} is not {dim} finite values"));
        }
    }
    for v in [&start.position, &start.velocity, &start.acceleration] {
        if v.len() != dim || !v.iter().all(|x| x.is_finite()) {
            return bad(format!("start state is not {dim} finite values per field"));
        }
    }
    let gap = start
        .position
        .iter()
        .zip(first)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    if gap > 1e-6 {
        return bad(format!(
            "start is {gap} away from the path's first waypoint"
        ));
    }
    Ok(dim)
}

/// The largest violation of `limits` over the trajectory's samples (velocity and
/// acceleration directly; jerk from consecutive accelerations), as a fraction of the limit
/// (≤ 1 means within limits up to the finite difference).
pub fn limit_ratio(t: &TimedTrajectory, limits: &KinematicLimits) -> (f64, f64, f64) {
    let mut r = (0.0f64, 0.0f64, 0.0f64);
    for (k, s) in t.samples.iter().enumerate() {
        for j in 0..s.position.len() {
            r.0 = r.0.max(s.velocity[j].abs() / limits.velocity[j]);
            r.1 = r.1.max(s.acceleration[j].abs() / limits.acceleration[j]);
            if k > 0 && k + 1 < t.samples.len() {
                let da = (s.acceleration[j] - t.samples[k - 1].acceleration[j]) / t.period;
                r.2 = r.2.max(da.abs() / limits.jerk[j]);
            }
        }
    }
    r
}
