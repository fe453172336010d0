//! Jerk-limited retiming on the official ruckig (C++, through its own `cxx` bridge), behind
//! [`hct_plan::TrajectorySmoother`].
//!
//! Ruckig's intermediate-waypoint path is never used (in the free edition it calls a cloud
//! service): the path is timed as a chain of state-to-state problems, one per segment, each
//! ending at its waypoint with a chosen pass-through velocity — along the bisector of the
//! segment directions, scaled to half the velocity limit and by the cosine of the corner
//! angle (a right angle or sharper stops), zero at the goal. Every control period is sampled
//! and checked with the planner's state checker; a segment with a colliding sample makes
//! its two waypoints stops, and the chain is recomputed. A rest-to-rest segment is timed as
//! a 1-DOF profile of the arc length along it, so it is exactly the straight segment the
//! planner checked.

use hct_plan::smooth::validate_retiming;
use hct_plan::{
    JointState, KinematicLimits, PlanError, Result, SmoothResult, SmoothStatus, StateValidator,
    TimedTrajectory, TrajectorySmoother,
};
use ruckig::{InputParameter, Ruckig, Synchronization, Trajectory};

/// The ruckig smoother.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RuckigSmoother {
    /// Pass-through speed as a fraction of each joint's velocity limit (≤ 1).
    pub pass_through: f64,
}

impl Default for RuckigSmoother {
    fn default() -> Self {
        RuckigSmoother { pass_through: 0.5 }
    }
}

/// One timed segment: a ruckig trajectory in joint space, or — rest to rest — a 1-DOF ruckig
/// profile of the arc length along the straight segment `a → b`, which is exactly straight
/// and within every joint's limits (each joint's derivatives are the profile's times
/// `|b_j − a_j| / L`, and the profile's limits are the tightest of the joints' limits
/// divided by that factor).
struct Segment {
    trajectory: Trajectory,
    duration: f64,
    straight: Option<(Vec<f64>, Vec<f64>, f64)>,
}

fn solve_straight(a: &[f64], b: &[f64], limits: &KinematicLimits) -> Result<Segment> {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
    let len = d.iter().map(|x| x * x).sum::<f64>().sqrt();
    let scale = |lim: &[f64]| {
        d.iter()
            .zip(lim)
            .filter(|(x, _)| x.abs() > 1e-15)
            .map(|(x, l)| l * len / x.abs())
            .fold(f64::INFINITY, f64::min)
    };
    let mut otg = Ruckig::new_direct_and_offline(1);
    let mut input = InputParameter::new(1);
    input.current_position = vec![0.0];
    input.target_position = vec![len];
    let (v, acc, j) = if len > 0.0 {
        (
            scale(&limits.velocity),
            scale(&limits.acceleration),
            scale(&limits.jerk),
        )
    } else {
        (1.0, 1.0, 1.0)
    };
    input.max_velocity = vec![v];
    input.max_acceleration = vec![acc];
    input.max_jerk = vec![j];
    let mut trajectory = Trajectory::new_direct(1);
    match otg.calculate(&mut input, &mut trajectory) {
        ruckig::Result::Working | ruckig::Result::Finished => {
            let duration = trajectory.get_duration();
            Ok(Segment {
                trajectory,
                duration,
                straight: Some((a.to_vec(), d, len)),
            })
        }
        other => Err(PlanError::Smoothing(format!(
            "ruckig rejected a straight segment: {other:?}"
        ))),
    }
}

fn solve_segment(
    from: &JointState,
    to: &[f64],
    to_velocity: &[f64],
    limits: &KinematicLimits,
) -> Result<Segment> {
    let dim = to.len();
    let mut otg = Ruckig::new_direct_and_offline(dim);
    let mut input = InputParameter::new(dim);
    input.current_position = from.position.clone();
    input.current_velocity = from.velocity.clone();
    input.current_acceleration = from.acceleration.clone();
    input.target_position = to.to_vec();
    input.target_velocity = to_velocity.to_vec();
    input.target_acceleration = vec![0.0; dim];
    input.max_velocity = limits.velocity.clone();
    input.max_acceleration = limits.acceleration.clone();
    input.max_jerk = limits.jerk.clone();
    input.synchronization = Synchronization::Time;
    let mut trajectory = Trajectory::new_direct(dim);
    let r = otg.calculate(&mut input, &mut trajectory);
    match r {
        ruckig::Result::Working | ruckig::Result::Finished => {
            let duration = trajectory.get_duration();
            Ok(Segment {
                trajectory,
                duration,
                straight: None,
            })
        }
        other => Err(PlanError::Smoothing(format!(
            "ruckig rejected a segment: {other:?}"
        ))),
    }
}

fn state_of(seg: &Segment, t: f64) -> JointState {
    let (position, velocity, acceleration) = seg.trajectory.at_time(t.clamp(0.0, seg.duration));
    match &seg.straight {
        None => JointState {
            position,
            velocity,
            acceleration,
        },
        Some((a, d, len)) => {
            let u = |x: f64| if *len > 0.0 { x / len } else { 0.0 };
            let (s, sv, sa) = (u(position[0]), u(velocity[0]), u(acceleration[0]));
            JointState {
                position: a.iter().zip(d).map(|(a, d)| a + d * s).collect(),
                velocity: d.iter().map(|d| d * sv).collect(),
                acceleration: d.iter().map(|d| d * sa).collect(),
            }
        }
    }
}

impl RuckigSmoother {
    /// Pass-through velocities for the interior waypoints (zero where `stops` says so and at
    /// the goal).
    fn pass_velocities(
        &self,
        path: &[Vec<f64>],
        limits: &KinematicLimits,
        stops: &[bool],
    ) -> Vec<Vec<f64>> {
        let n = path.len();
        let dim = path[0].len();
        (0..n)
            .map(|i| {
                if i == 0 || i + 1 >= n || stops[i] {
                    return vec![0.0; dim];
                }
                let u: Vec<f64> = (0..dim).map(|j| path[i][j] - path[i - 1][j]).collect();
                let w: Vec<f64> = (0..dim).map(|j| path[i + 1][j] - path[i][j]).collect();
                let nu = u.iter().map(|x| x * x).sum::<f64>().sqrt();
                let nw = w.iter().map(|x| x * x).sum::<f64>().sqrt();
                if nu < 1e-12 || nw < 1e-12 {
                    return vec![0.0; dim];
                }
                let cos = u.iter().zip(&w).map(|(a, b)| a * b).sum::<f64>() / (nu * nw);
                let dir: Vec<f64> = (0..dim).map(|j| u[j] / nu + w[j] / nw).collect();
                // Largest scale keeping every joint within pass_through · v_max.
                let scale = (0..dim)
                    .filter(|&j| dir[j].abs() > 1e-12)
                    .map(|j| self.pass_through * limits.velocity[j] / dir[j].abs())
                    .fold(f64::INFINITY, f64::min);
                let scale = if scale.is_finite() { scale } else { 0.0 };
                dir.iter().map(|d| d * scale * cos.max(0.0)).collect()
            })
            .collect()
    }

    /// Times the chain with the given stops; returns the trajectory and the first segment
    /// with a colliding sample (and that sample's index), if any.
    fn chain(
        &self,
        path: &[Vec<f64>],
        start: &JointState,
        limits: &KinematicLimits,
        period: f64,
        stops: &[bool],
        check: &dyn StateValidator,
    ) -> Result<(TimedTrajectory, Option<(usize, usize)>)> {
        let v = self.pass_velocities(path, limits, stops);
        let mut segments = Vec::with_capacity(path.len().saturating_sub(1));
        let mut state = start.clone();
        for i in 1..path.len() {
            // A stop is exactly at rest at its waypoint (ruckig's end state carries round-off
            // that would otherwise turn off phase synchronisation).
            if i > 1 && v[i - 1].iter().all(|x| *x == 0.0) {
                state = JointState::at_rest(&path[i - 1]);
            }
            let rest_to_rest = state.velocity.iter().all(|x| x.abs() < 1e-9)
                && state.acceleration.iter().all(|x| x.abs() < 1e-9)
                && v[i].iter().all(|x| *x == 0.0);
            let seg = if rest_to_rest {
                solve_straight(&state.position, &path[i], limits)?
            } else {
                solve_segment(&state, &path[i], &v[i], limits)?
            };
            state = state_of(&seg, seg.duration);
            segments.push(seg);
        }
        let total: f64 = segments.iter().map(|s| s.duration).sum();
        let mut samples = Vec::new();
        let mut collision = None;
        let mut t0 = 0.0;
        let mut k = 0usize;
        for (i, seg) in segments.iter().enumerate() {
            while (k as f64) * period < t0 + seg.duration - 1e-12 {
                let s = state_of(seg, k as f64 * period - t0);
                if collision.is_none() && !check.is_valid(&s.position) {
                    collision = Some((i, samples.len()));
                }
                samples.push(s);
                k += 1;
            }
            t0 += seg.duration;
        }
        // The goal itself, at rest.
        let end = segments
            .last()
            .map_or_else(|| start.clone(), |s| state_of(s, s.duration));
        if collision.is_none() && !check.is_valid(&end.position) {
            collision = Some((segments.len().saturating_sub(1), samples.len()));
        }
        samples.push(end);
        Ok((
            TimedTrajectory {
                period,
                duration: total,
                samples,
            },
            collision,
        ))
    }
}

impl TrajectorySmoother for RuckigSmoother {
    fn name(&self) -> &str {
        "ruckig"
    }

    fn retime(
        &mut self,
        path: &[Vec<f64>],
        start: &JointState,
        limits: &KinematicLimits,
        period: f64,
        check: &dyn StateValidator,
    ) -> Result<SmoothResult> {
        validate_retiming(path, start, limits, period)?;
        if !(self.pass_through > 0.0 && self.pass_through <= 1.0) {
            return Err(PlanError::InvalidParameter {
                name: "pass_through".into(),
                value: self.pass_through,
                reason: "must lie in (0, 1]".into(),
            });
        }
        if path.len() == 1 {
            // Already there: brake to rest on the spot is all that is left.
            let (trajectory, collision) = self.chain(
                &[path[0].clone(), path[0].clone()],
                start,
                limits,
                period,
                &[true, true],
                check,
            )?;
            let status = collision.map_or(SmoothStatus::Smooth, |(_, sample)| {
                SmoothStatus::Collides { sample }
            });
            return Ok(SmoothResult { status, trajectory });
        }
        let mut stops = vec![false; path.len()];
        loop {
            let (trajectory, collision) = self.chain(path, start, limits, period, &stops, check)?;
            let Some((segment, sample)) = collision else {
                let stopped: Vec<usize> = (1..path.len() - 1).filter(|&i| stops[i]).collect();
                let status = if stopped.is_empty() {
                    SmoothStatus::Smooth
                } else {
                    SmoothStatus::StopsAt(stopped)
                };
                return Ok(SmoothResult { status, trajectory });
            };
            // Segment `segment` runs from waypoint `segment` to `segment + 1`.
            let (a, b) = (segment, segment + 1);
            if stops[b] && (stops[a] || a == 0) {
                // Already rest-to-rest (or leaving a moving start): nothing left to give.
                return Ok(SmoothResult {
                    status: SmoothStatus::Collides { sample },
                    trajectory,
                });
            }
            stops[a] = true;
            stops[b] = true;
        }
    }
}
