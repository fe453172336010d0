//! Passing through waypoints without stopping: overlapped septic segments.
//!
//! [`SepticSmoother`] times every segment rest to rest, so a path of `n` segments stops
//! `n − 1` times on the way. [`BlendedSmoother`] keeps each segment's septic law and
//! duration but starts the next segment before the last one has ended: over an overlap of
//! `δᵢ` seconds at waypoint `i` both laws run at once and their displacements add,
//!
//! `q(t) = w₀ + Σᵢ (wᵢ₊₁ − wᵢ) · s((t − tᵢ)/dᵢ)`, `tᵢ₊₁ = tᵢ + dᵢ − δᵢ₊₁`,
//!
//! where `s` is the septic law (0 before its segment, 1 after). The sum is as smooth as
//! each law (velocity, acceleration and jerk continuous), still starts and ends at rest at
//! the path's ends, and cuts each corner inside the parallelogram of the two segments'
//! last and first stretches. Overlaps are at most half of each neighbouring segment, so no
//! more than two laws ever overlap. Each corner takes the first of `max_overlap` of its
//! shorter segment and up to four halvings of it at which the summed velocity, acceleration
//! and jerk of every joint stay within the limits on a 97-point grid of the overlap (the
//! limits between grid points are not checked: time against fractions of the real ones, as
//! hct's controller does); where none does, the arm stops there. A blend leaves the
//! segments the planner checked, so inside the overlaps the state checker is asked at a
//! quarter of the period (elsewhere at every sample): a corner with a colliding state is
//! made a stop (the septic rest-to-rest segments, exactly on the path) and the trajectory is
//! rebuilt. Repeated waypoints are passed as one. [`SmoothStatus::StopsAt`] lists every
//! interior waypoint where the arm comes to rest.

use crate::error::{PlanError, Result};
use crate::smooth::{
    sample_count, septic, validate_retiming, JointState, KinematicLimits, SepticSmoother,
    SmoothResult, SmoothStatus, TimedTrajectory, TrajectorySmoother,
};
use crate::validity::StateValidator;

/// Intervals of the grid over an overlap at which the summed limits are checked.
const LIMIT_GRID: usize = 96;

/// Halvings of the overlap tried at a corner before it is made a stop.
const HALVINGS: usize = 4;

/// State checks per control period inside an overlap.
const OVERLAP_CHECKS: usize = 4;

/// hct's native pass-through retiming (see the [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlendedSmoother {
    /// The longest overlap at a waypoint as a fraction of the shorter of its two segments,
    /// in `(0, 0.5]`.
    pub max_overlap: f64,
}

impl Default for BlendedSmoother {
    fn default() -> Self {
        BlendedSmoother { max_overlap: 0.5 }
    }
}

/// The segments of a path timed by septic laws that start at `starts[i]` and last
/// `durations[i]`.
struct Laws<'a> {
    path: &'a [Vec<f64>],
    starts: Vec<f64>,
    durations: &'a [f64],
}

impl<'a> Laws<'a> {
    fn new(path: &'a [Vec<f64>], durations: &'a [f64], overlaps: &[f64]) -> Laws<'a> {
        let mut starts = Vec::with_capacity(durations.len());
        let mut t = 0.0;
        for (i, d) in durations.iter().enumerate() {
            starts.push(t);
            t += d - overlaps.get(i + 1).copied().unwrap_or(0.0);
        }
        Laws {
            path,
            starts,
            durations,
        }
    }

    /// The overlap window at waypoint `i` (`0 < i < n − 1`): where law `i − 1` ends and
    /// law `i` has started.
    fn window(&self, i: usize) -> (f64, f64) {
        let end = self.starts[i - 1] + self.durations[i - 1];
        (self.starts[i].min(end), end)
    }

    fn duration(&self) -> f64 {
        match (self.starts.last(), self.durations.last()) {
            (Some(s), Some(d)) => s + d,
            _ => 0.0,
        }
    }

    /// Position, velocity, acceleration and jerk at `t`, summed over the laws (a finished
    /// law contributes its whole displacement, one not yet started nothing).
    fn state(&self, t: f64) -> [Vec<f64>; 4] {
        let dim = self.path[0].len();
        let mut out = [
            self.path[0].clone(),
            vec![0.0; dim],
            vec![0.0; dim],
            vec![0.0; dim],
        ];
        for (i, (&t0, &d)) in self.starts.iter().zip(self.durations).enumerate() {
            let (a, b) = (&self.path[i], &self.path[i + 1]);
            if d <= 0.0 || t >= t0 + d {
                for j in 0..dim {
                    out[0][j] += b[j] - a[j];
                }
                continue;
            }
            if t <= t0 {
                continue;
            }
            let s = septic((t - t0) / d);
            for j in 0..dim {
                let l = b[j] - a[j];
                out[0][j] += l * s[0];
                out[1][j] += l * s[1] / d;
                out[2][j] += l * s[2] / (d * d);
                out[3][j] += l * s[3] / (d * d * d);
            }
        }
        out
    }

    /// Whether the summed motion over `[from, to]` keeps every joint within `limits`.
    fn within(&self, from: f64, to: f64, limits: &KinematicLimits) -> bool {
        (0..=LIMIT_GRID).all(|k| {
            let t = from + (to - from) * k as f64 / LIMIT_GRID as f64;
            let [_, v, a, j] = self.state(t);
            (0..v.len()).all(|x| {
                v[x].abs() <= limits.velocity[x] * (1.0 + 1e-9)
                    && a[x].abs() <= limits.acceleration[x] * (1.0 + 1e-9)
                    && j[x].abs() <= limits.jerk[x] * (1.0 + 1e-9)
            })
        })
    }
}

impl BlendedSmoother {
    /// The overlap at each waypoint (0 at the ends and at `stops`): the longest of
    /// `max_overlap` of the shorter neighbouring segment, halved up to [`HALVINGS`] times,
    /// within `limits`.
    fn overlaps(
        &self,
        path: &[Vec<f64>],
        durations: &[f64],
        limits: &KinematicLimits,
        stops: &[bool],
    ) -> Vec<f64> {
        let n = path.len();
        let mut overlaps = vec![0.0; n];
        for i in 1..n.saturating_sub(1) {
            if stops[i] {
                continue;
            }
            let longest = self.max_overlap * durations[i - 1].min(durations[i]);
            let mut delta = longest;
            for _ in 0..=HALVINGS {
                if delta <= 0.0 {
                    break;
                }
                overlaps[i] = delta;
                // Only the two laws meeting here overlap in this window (every overlap is
                // at most half of each segment).
                let laws = Laws::new(path, durations, &overlaps);
                let (from, to) = laws.window(i);
                if laws.within(from, to, limits) {
                    break;
                }
                overlaps[i] = 0.0;
                delta *= 0.5;
            }
        }
        overlaps
    }
}

impl TrajectorySmoother for BlendedSmoother {
    fn name(&self) -> &str {
        "blended"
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
        if !(self.max_overlap > 0.0 && self.max_overlap <= 0.5) {
            return Err(PlanError::InvalidParameter {
                name: "max_overlap".into(),
                value: self.max_overlap,
                reason: "must lie in (0, 0.5]".into(),
            });
        }
        // Repeated waypoints passed as one: `kept[k]` is the path index of waypoint `k`.
        let mut kept: Vec<usize> = vec![0];
        for i in 1..path.len() {
            if path[i] != path[kept[kept.len() - 1]] {
                kept.push(i);
            }
        }
        let waypoints: Vec<Vec<f64>> = kept.iter().map(|&i| path[i].clone()).collect();
        let durations =
            SepticSmoother::rest_to_rest_durations(&waypoints, start, limits, "blended")?;
        let interior = 1..waypoints.len().saturating_sub(1);
        let mut stops = vec![false; waypoints.len()];
        loop {
            let overlaps = self.overlaps(&waypoints, &durations, limits, &stops);
            let laws = Laws::new(&waypoints, &durations, &overlaps);
            let total = laws.duration();
            let n = sample_count(total, period)?;
            // Inside an overlap (off the segments) every quarter period; a colliding state
            // there makes that corner a stop.
            let corner = interior.clone().find(|&i| {
                let (from, to) = laws.window(i);
                overlaps[i] > 0.0 && {
                    let steps = ((to - from) / period * OVERLAP_CHECKS as f64).ceil() as usize;
                    (0..=steps).any(|k| {
                        let t = from + (to - from) * k as f64 / steps.max(1) as f64;
                        !check.is_valid(&laws.state(t)[0])
                    })
                }
            });
            if let Some(i) = corner {
                stops[i] = true;
                continue;
            }
            let mut samples = Vec::with_capacity(n + 1);
            for k in 0..=n {
                let [p, v, a, _] = laws.state((k as f64 * period).min(total));
                samples.push(JointState {
                    position: p,
                    velocity: v,
                    acceleration: a,
                });
            }
            if let (Some(last), Some(goal)) = (samples.last_mut(), waypoints.last()) {
                *last = JointState::at_rest(goal);
            }
            let trajectory = TimedTrajectory {
                period,
                duration: total,
                samples,
            };
            // Elsewhere the samples lie on the segments.
            if let Some(sample) = trajectory
                .samples
                .iter()
                .position(|s| !check.is_valid(&s.position))
            {
                return Ok(SmoothResult {
                    status: SmoothStatus::Collides { sample },
                    trajectory,
                });
            }
            let stopped: Vec<usize> = interior
                .clone()
                .filter(|&i| overlaps[i] == 0.0)
                .map(|i| kept[i])
                .collect();
            let status = if stopped.is_empty() {
                SmoothStatus::Smooth
            } else {
                SmoothStatus::StopsAt(stopped)
            };
            return Ok(SmoothResult { status, trajectory });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::smooth::limit_ratio;
    use crate::validity::FnState;

    fn free() -> FnState<impl Fn(&[f64]) -> bool> {
        FnState(|_: &[f64]| true)
    }

    #[test]
    fn a_blended_path_is_faster_than_stopping_and_within_the_limits() {
        let path = vec![
            vec![0.0, 0.0],
            vec![1.0, 0.2],
            vec![1.8, 1.0],
            vec![2.0, 2.0],
        ];
        let limits = KinematicLimits::uniform(2, 1.0, 2.0, 20.0);
        let rest = JointState::at_rest(&path[0]);
        let septic = SepticSmoother
            .retime(&path, &rest, &limits, 0.002, &free())
            .unwrap();
        let blended = BlendedSmoother::default()
            .retime(&path, &rest, &limits, 0.002, &free())
            .unwrap();
        assert_eq!(blended.status, SmoothStatus::Smooth);
        assert!(
            blended.trajectory.duration < 0.8 * septic.trajectory.duration,
            "{} vs {}",
            blended.trajectory.duration,
            septic.trajectory.duration
        );
        let (v, a, j) = limit_ratio(&blended.trajectory, &limits);
        assert!(
            v <= 1.0 + 1e-6 && a <= 1.0 + 1e-6 && j <= 1.02,
            "{v} {a} {j}"
        );
        let first = &blended.trajectory.samples[0];
        assert_eq!(first.position, path[0]);
        assert!(first.velocity.iter().all(|x| x.abs() < 1e-12));
        let last = blended.trajectory.samples.last().unwrap();
        assert_eq!(last, &JointState::at_rest(&path[3]));
        // Continuous velocity: no sample-to-sample jump larger than the acceleration limit
        // allows.
        for w in blended.trajectory.samples.windows(2) {
            for k in 0..2 {
                assert!((w[1].velocity[k] - w[0].velocity[k]).abs() <= 2.0 * 0.002 * 1.01);
            }
        }
    }

    #[test]
    fn a_reversal_corner_stays_within_the_limits() {
        // Joint 0 goes out and straight back: the two laws' decelerations add up at the
        // corner, so the overlap must shrink (or vanish) to stay within the limits.
        let path = vec![vec![0.0, 0.0], vec![1.0, 0.1], vec![0.0, 0.2]];
        let limits = KinematicLimits::uniform(2, 1.0, 2.0, 20.0);
        let r = BlendedSmoother::default()
            .retime(
                &path,
                &JointState::at_rest(&path[0]),
                &limits,
                0.002,
                &free(),
            )
            .unwrap();
        let (v, a, j) = limit_ratio(&r.trajectory, &limits);
        assert!(
            v <= 1.0 + 1e-6 && a <= 1.0 + 1e-6 && j <= 1.02,
            "{v} {a} {j}"
        );
    }

    #[test]
    fn a_corner_cut_into_an_obstacle_becomes_a_stop_on_the_path() {
        // An L around a square obstacle whose corner touches the inside of the bend: the
        // blend would cut through it; the checker makes the corner a stop.
        let path = vec![vec![0.0, 0.0], vec![1.0, 0.0], vec![1.0, 1.0]];
        let limits = KinematicLimits::uniform(2, 1.0, 2.0, 20.0);
        let wall = FnState(|q: &[f64]| !(q[0] > 0.6 && q[0] < 0.98 && q[1] > 0.02 && q[1] < 0.4));
        let r = BlendedSmoother::default()
            .retime(&path, &JointState::at_rest(&path[0]), &limits, 0.002, &wall)
            .unwrap();
        assert_eq!(r.status, SmoothStatus::StopsAt(vec![1]));
        assert!(r
            .trajectory
            .samples
            .iter()
            .all(|s| wall.is_valid(&s.position)));
    }

    #[test]
    fn a_repeated_waypoint_is_passed_as_one_and_rests_are_reported() {
        let limits = KinematicLimits::uniform(2, 1.0, 2.0, 20.0);
        let path = vec![
            vec![0.0, 0.0],
            vec![1.0, 0.2],
            vec![1.0, 0.2],
            vec![1.8, 1.0],
        ];
        let rest = JointState::at_rest(&path[0]);
        let r = BlendedSmoother::default()
            .retime(&path, &rest, &limits, 0.002, &free())
            .unwrap();
        assert_eq!(r.status, SmoothStatus::Smooth);
        let once = BlendedSmoother::default()
            .retime(
                &[path[0].clone(), path[1].clone(), path[3].clone()],
                &rest,
                &limits,
                0.002,
                &free(),
            )
            .unwrap();
        assert_eq!(r.trajectory, once.trajectory);
        // A corner the checker forbids is a stop at its index in the given path, and the
        // arm is at rest there.
        let wall = FnState(|q: &[f64]| !(q[0] > 0.5 && q[0] < 0.99 && q[1] > 0.21 && q[1] < 0.5));
        let r = BlendedSmoother::default()
            .retime(&path, &rest, &limits, 0.002, &wall)
            .unwrap();
        assert_eq!(r.status, SmoothStatus::StopsAt(vec![1]));
        let gap = |s: &JointState| {
            s.position
                .iter()
                .zip(&path[1])
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        };
        let at = r
            .trajectory
            .samples
            .iter()
            .min_by(|a, b| gap(a).total_cmp(&gap(b)))
            .unwrap();
        assert!(gap(at) < 1e-6, "{:?}", at.position);
        assert!(
            at.velocity.iter().all(|v| v.abs() < 1e-3),
            "{:?}",
            at.velocity
        );
    }

    #[test]
    fn a_path_too_long_to_sample_is_an_error() {
        let path = vec![vec![0.0], vec![1.0], vec![2.0]];
        let crawl = KinematicLimits::uniform(1, 1e-300, 1e-300, 1e-300);
        assert!(BlendedSmoother::default()
            .retime(&path, &JointState::at_rest(&[0.0]), &crawl, 0.01, &free())
            .is_err());
    }

    #[test]
    fn bad_settings_and_a_moving_start_are_errors() {
        let path = vec![vec![0.0], vec![1.0]];
        let limits = KinematicLimits::uniform(1, 1.0, 2.0, 20.0);
        let rest = JointState::at_rest(&[0.0]);
        for bad in [0.0, 0.6, f64::NAN] {
            assert!(BlendedSmoother { max_overlap: bad }
                .retime(&path, &rest, &limits, 0.01, &free())
                .is_err());
        }
        let mut moving = rest.clone();
        moving.velocity[0] = 0.1;
        assert!(BlendedSmoother::default()
            .retime(&path, &moving, &limits, 0.01, &free())
            .is_err());
        // One waypoint: nothing to do, at rest.
        let r = BlendedSmoother::default()
            .retime(
                &[vec![0.5]],
                &JointState::at_rest(&[0.5]),
                &limits,
                0.01,
                &free(),
            )
            .unwrap();
        assert_eq!(r.trajectory.samples, vec![JointState::at_rest(&[0.5])]);
    }
}
