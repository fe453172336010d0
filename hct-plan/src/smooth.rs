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
    /// The trajectory comes to rest at these interior waypoints (indices into the path) —
    /// passing through them collided, or (the blended smoother) the limits left no room to
    /// blend there — and no sample collides.
    StopsAt(Vec<usize>),
    /// Even stopping at every waypoint, this sample collides: the start state is moving
    /// off the path, or a straight segment of the path itself collides at the samples'
    /// spacing (a path accepted by a coarser motion check, e.g. `DiscreteMotion` at a
    /// resolution larger than the gaps it passes; certified motion never does this). The
    /// trajectory is returned for inspection, not for execution.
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

/// The most samples a retimed trajectory may have (10⁷: a day at 10 ms).
pub const MAX_SAMPLES: f64 = 1e7;

/// The number of periods in `duration` (the samples are one more), or an error when that is
/// not finite or exceeds [`MAX_SAMPLES`] (limits so small, or a period so short, that the
/// trajectory cannot be sampled).
pub fn sample_count(duration: f64, period: f64) -> Result<usize> {
    let n = (duration / period).ceil();
    if !(0.0..MAX_SAMPLES).contains(&n) {
        return Err(PlanError::InvalidProblem {
            field: "retiming",
            reason: format!(
                "a {duration} s trajectory at a {period} s period is not {MAX_SAMPLES} samples or fewer"
            ),
        });
    }
    Ok(n as usize)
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

/// The septic timing law `s(u) = 35u⁴ − 84u⁵ + 70u⁶ − 20u⁷` on `u ∈ [0, 1]`: zero velocity,
/// acceleration and jerk at both ends. Returns `(s, s', s'', s''')`.
pub(crate) fn septic(u: f64) -> [f64; 4] {
    let u = u.clamp(0.0, 1.0);
    let v = 1.0 - u;
    let s = u.powi(4) * (35.0 - 84.0 * u + 70.0 * u * u - 20.0 * u.powi(3));
    let d1 = 140.0 * u.powi(3) * v.powi(3);
    let d2 = 420.0 * u * u * v * v * (1.0 - 2.0 * u);
    let d3 = 840.0 * u * v * (5.0 * u * u - 5.0 * u + 1.0);
    [s, d1, d2, d3]
}

/// The largest `|s'|`, `|s''|`, `|s'''|` of the septic law on `[0, 1]`.
pub const SEPTIC_PEAKS: [f64; 3] = [2.1875, 7.513_188_404, 52.5];

/// hct's native retiming: every segment of the path rest to rest along its straight line,
/// timed by a septic polynomial (zero velocity, acceleration and jerk at both waypoints), as
/// short as the joints' limits allow. Every sample lies on the segments the planner checked,
/// so a valid path gives a valid trajectory; it never passes through a waypoint moving
/// ([`BlendedSmoother`](crate::BlendedSmoother) and ruckig's [`TrajectorySmoother`] in
/// hct-ffi do, and are faster). Only a start at rest is accepted.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SepticSmoother;

impl SepticSmoother {
    /// The duration of the straight rest-to-rest motion `a → b` within `limits`.
    pub fn segment_duration(a: &[f64], b: &[f64], limits: &KinematicLimits) -> f64 {
        let mut t: f64 = 0.0;
        for j in 0..a.len() {
            let l = (b[j] - a[j]).abs();
            if l == 0.0 {
                continue;
            }
            t = t
                .max(SEPTIC_PEAKS[0] * l / limits.velocity[j])
                .max((SEPTIC_PEAKS[1] * l / limits.acceleration[j]).sqrt())
                .max((SEPTIC_PEAKS[2] * l / limits.jerk[j]).cbrt());
        }
        t
    }
}

impl SepticSmoother {
    /// Each segment's [`segment_duration`](Self::segment_duration), for a smoother named
    /// `smoother` that starts at rest only: errors on a moving `start`.
    pub(crate) fn rest_to_rest_durations(
        path: &[Vec<f64>],
        start: &JointState,
        limits: &KinematicLimits,
        smoother: &str,
    ) -> Result<Vec<f64>> {
        if start
            .velocity
            .iter()
            .chain(&start.acceleration)
            .any(|x| x.abs() > 1e-9)
        {
            return Err(PlanError::InvalidProblem {
                field: "retiming",
                reason: format!(
                    "the {smoother} smoother starts at rest only (use ruckig from a moving state)"
                ),
            });
        }
        Ok(path
            .windows(2)
            .map(|w| Self::segment_duration(&w[0], &w[1], limits))
            .collect())
    }
}

impl TrajectorySmoother for SepticSmoother {
    fn name(&self) -> &str {
        "septic"
    }

    fn retime(
        &mut self,
        path: &[Vec<f64>],
        start: &JointState,
        limits: &KinematicLimits,
        period: f64,
        check: &dyn StateValidator,
    ) -> Result<SmoothResult> {
        let dim = validate_retiming(path, start, limits, period)?;
        let durations = Self::rest_to_rest_durations(path, start, limits, "septic")?;
        let total: f64 = durations.iter().sum();
        let n = sample_count(total, period)?;
        let mut samples = Vec::with_capacity(n + 1);
        let mut status = SmoothStatus::Smooth;
        for k in 0..=n {
            let t = (k as f64 * period).min(total);
            let mut s = JointState::at_rest(path.last().map_or(&[][..], |q| q));
            let mut t0 = 0.0;
            for (i, &d) in durations.iter().enumerate() {
                if t <= t0 + d || i + 1 == durations.len() {
                    let (a, b) = (&path[i], &path[i + 1]);
                    if d > 0.0 {
                        let [p, v, acc, _] = septic((t - t0) / d);
                        for j in 0..dim {
                            let l = b[j] - a[j];
                            s.position[j] = a[j] + l * p;
                            s.velocity[j] = l * v / d;
                            s.acceleration[j] = l * acc / (d * d);
                        }
                    } else {
                        s = JointState::at_rest(b);
                    }
                    break;
                }
                t0 += d;
            }
            if matches!(status, SmoothStatus::Smooth) && !check.is_valid(&s.position) {
                status = SmoothStatus::Collides { sample: k };
            }
            samples.push(s);
        }
        // The last sample is the goal, exactly.
        if let (Some(last), Some(goal)) = (samples.last_mut(), path.last()) {
            *last = JointState::at_rest(goal);
        }
        Ok(SmoothResult {
            status,
            trajectory: TimedTrajectory {
                period,
                duration: total,
                samples,
            },
        })
    }
}

#[cfg(test)]
mod septic_tests {
    use super::*;
    use crate::validity::FnState;

    #[test]
    fn septic_law_peaks_and_ends() {
        let n = 20_000;
        let mut peak = [0.0f64; 3];
        for i in 0..=n {
            let d = septic(i as f64 / n as f64);
            for k in 0..3 {
                peak[k] = peak[k].max(d[k + 1].abs());
            }
        }
        for k in 0..3 {
            assert!(
                (peak[k] - SEPTIC_PEAKS[k]).abs() < 1e-3 * SEPTIC_PEAKS[k],
                "{peak:?}"
            );
        }
        assert_eq!(septic(0.0), [0.0; 4]);
        let e = septic(1.0);
        assert!((e[0] - 1.0).abs() < 1e-12 && e[1..].iter().all(|x| x.abs() < 1e-9));
    }

    #[test]
    fn septic_retiming_stays_within_limits_and_on_the_path() {
        let path = vec![vec![0.0, 0.0], vec![1.0, -0.5], vec![1.2, 0.3]];
        let limits = KinematicLimits::uniform(2, 1.0, 2.0, 20.0);
        let free = FnState(|_: &[f64]| true);
        let r = SepticSmoother
            .retime(&path, &JointState::at_rest(&path[0]), &limits, 0.004, &free)
            .unwrap();
        assert_eq!(r.status, SmoothStatus::Smooth);
        let (v, a, j) = limit_ratio(&r.trajectory, &limits);
        assert!(
            v <= 1.0 + 1e-9 && a <= 1.0 + 1e-9 && j <= 1.02,
            "{v} {a} {j}"
        );
        assert!(v > 0.5, "not time-optimal to within a factor 2: {v}");
        let last = r.trajectory.samples.last().unwrap();
        assert_eq!(last.position, path[2]);
        // Every sample on one of the two straight segments.
        for s in &r.trajectory.samples {
            let q = &s.position;
            let on = |a: &[f64], b: &[f64]| {
                let d = [b[0] - a[0], b[1] - a[1]];
                let w = [q[0] - a[0], q[1] - a[1]];
                (d[0] * w[1] - d[1] * w[0]).abs() < 1e-9
            };
            assert!(on(&path[0], &path[1]) || on(&path[1], &path[2]));
        }
    }

    #[test]
    fn a_trajectory_too_long_to_sample_is_an_error() {
        let path = vec![vec![0.0], vec![1.0]];
        let free = FnState(|_: &[f64]| true);
        let rest = JointState::at_rest(&[0.0]);
        let limits = KinematicLimits::uniform(1, 1.0, 2.0, 20.0);
        assert!(SepticSmoother
            .retime(&path, &rest, &limits, 1e-12, &free)
            .is_err());
        let crawl = KinematicLimits::uniform(1, 1e-300, 1e-300, 1e-300);
        assert!(SepticSmoother
            .retime(&path, &rest, &crawl, 0.01, &free)
            .is_err());
        assert!(sample_count(f64::INFINITY, 0.01).is_err());
        assert_eq!(sample_count(1.0, 0.25).unwrap(), 4);
    }

    #[test]
    fn septic_rejects_a_moving_start_and_reports_a_collision() {
        let path = vec![vec![0.0], vec![1.0]];
        let limits = KinematicLimits::uniform(1, 1.0, 2.0, 20.0);
        let free = FnState(|_: &[f64]| true);
        let mut moving = JointState::at_rest(&[0.0]);
        moving.velocity[0] = 0.3;
        assert!(SepticSmoother
            .retime(&path, &moving, &limits, 0.01, &free)
            .is_err());
        let wall = FnState(|q: &[f64]| q[0] < 0.5);
        let r = SepticSmoother
            .retime(&path, &JointState::at_rest(&[0.0]), &limits, 0.01, &wall)
            .unwrap();
        assert!(!r.status.is_executable());
    }
}
