//! Playing a timed trajectory with a speed scale that can slow it down along its path.
//!
//! The arm is at `p(τ)` of the planned trajectory `p`, and the path parameter advances at
//! `τ̇ = σ`, the speed scale the monitor allows. Slowing never leaves the path: the arm
//! only moves slower along what the planner checked. With the plan timed within fractions
//! `α` of the joint limits ([`TimingFractions`]) and `|σ̇| ≤ s₁`, `|σ̈| ≤ s₂`
//! ([`ScaleLimits`]), the joints stay within their limits:
//!
//! * `q̇ = σ p'`, so `|q̇| ≤ α_v V`;
//! * `q̈ = σ² p'' + σ̇ p'`, so `|q̈| ≤ α_a A + s₁ α_v V ≤ A` for `s₁ ≤ (1 − α_a) A / (α_v V)`;
//! * `q⃛ = σ³ p''' + 3 σ σ̇ p'' + σ̈ p'`, so `|q⃛| ≤ α_j J + 3 s₁ α_a A + s₂ α_v V ≤ J` for
//!   `s₂ ≤ ((1 − α_j) J − 3 s₁ α_a A) / (α_v V)`.
//!
//! Each control tick changes `σ̇` by at most `s₂ dt`, the landing on a target included
//! ([`Executor::tick`]: the scale's rate is chosen so that braking after the tick still stops
//! at the target).
//!
//! Between the trajectory's samples `p` is the quintic Hermite interpolant of the samples'
//! positions, velocities and accelerations.

use hct_plan::{JointState, KinematicLimits, TimedTrajectory};
use serde::{Deserialize, Serialize};

use crate::error::{invalid, Result};

/// The fractions of the joint limits a plan is timed within; the rest is the speed scale's
/// room to brake.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TimingFractions {
    /// Of the velocity limit.
    pub velocity: f64,
    /// Of the acceleration limit.
    pub acceleration: f64,
    /// Of the jerk limit.
    pub jerk: f64,
}

impl Default for TimingFractions {
    fn default() -> Self {
        TimingFractions {
            velocity: 0.8,
            acceleration: 0.4,
            jerk: 0.3,
        }
    }
}

impl TimingFractions {
    /// `limits` scaled by the fractions (what the plan is timed within).
    pub fn apply(&self, limits: &KinematicLimits) -> KinematicLimits {
        let scale = |v: &[f64], f: f64| v.iter().map(|x| x * f).collect();
        KinematicLimits {
            velocity: scale(&limits.velocity, self.velocity),
            acceleration: scale(&limits.acceleration, self.acceleration),
            jerk: scale(&limits.jerk, self.jerk),
        }
    }
}

/// The speed scale's own limits, `|σ̇| ≤ rate`, `|σ̈| ≤ accel`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScaleLimits {
    /// `s₁`, 1/s.
    pub rate: f64,
    /// `s₂`, 1/s².
    pub accel: f64,
}

impl ScaleLimits {
    /// The largest `s₁`, `s₂` that keep every joint within `limits` (the bounds in the
    /// module documentation). Errors when the fractions leave no room (`s₂ ≤ 0`) or are
    /// outside `(0, 1)`.
    pub fn for_limits(limits: &KinematicLimits, f: &TimingFractions) -> Result<Self> {
        for (name, v) in [
            ("timing.velocity", f.velocity),
            ("timing.acceleration", f.acceleration),
            ("timing.jerk", f.jerk),
        ] {
            if !(v > 0.0 && v < 1.0) {
                return invalid(name, format!("must lie in (0, 1), got {v}"));
            }
        }
        limits.validate(limits.velocity.len())?;
        let mut rate = f64::INFINITY;
        for j in 0..limits.velocity.len() {
            let (v, a) = (limits.velocity[j], limits.acceleration[j]);
            rate = rate.min((1.0 - f.acceleration) * a / (f.velocity * v));
        }
        let mut accel = f64::INFINITY;
        for j in 0..limits.velocity.len() {
            let (v, a, jk) = (limits.velocity[j], limits.acceleration[j], limits.jerk[j]);
            accel = accel
                .min(((1.0 - f.jerk) * jk - 3.0 * rate * f.acceleration * a) / (f.velocity * v));
        }
        if !(accel > 0.0 && rate > 0.0) {
            return invalid(
                "timing",
                "the fractions leave the speed scale no room to brake (lower the acceleration fraction)",
            );
        }
        Ok(ScaleLimits { rate, accel })
    }

    /// The scale limits for one trajectory: the pair `(s₁, s₂)` with the shortest stop from
    /// full speed (as the monitor's `T_s(1)` counts it: the stop and cancelling a ramp's
    /// rate, `1/s₁ + 2 s₁/s₂`) among those that keep this trajectory's joints within 97 % of `limits` at
    /// four points per sample period of the interpolant it plays (`|p″| + s₁ |p′| ≤ A` and
    /// `|p‴| + 3 s₁ |p″| + s₂ |p′| ≤ J`, `p‴` by differences between those points; 3 % for
    /// what lies between them), or
    /// `general` (what [`ScaleLimits::for_limits`] gives for any trajectory within the
    /// fractions) when that stops sooner. A plan that never reaches full speed and full
    /// acceleration at once brakes faster than the worst case `general` assumes (the
    /// monitor's `T_s`, and so `S_p`, shrink with it).
    pub fn for_trajectory(
        trajectory: &TimedTrajectory,
        limits: &KinematicLimits,
        general: ScaleLimits,
    ) -> ScaleLimits {
        const USE: f64 = 0.97;
        let samples = &trajectory.samples;
        let dt = trajectory.period;
        let dim = limits.velocity.len();
        if samples.len() < 2 || !(dt.is_finite() && dt > 0.0) {
            return general;
        }
        // Per point and joint: |p′|, |p″| and |p‴| of the interpolant the executor plays,
        // at four points per sample period (`p‴` the larger neighbouring difference of `p″`
        // there: the quintic Hermite's `p″` is a cubic between samples, whose slope the
        // samples' own differences underestimate by up to half again).
        const SUB: usize = 4;
        let h = dt / SUB as f64;
        let points = (trajectory.duration / h).ceil() as usize + 1;
        let spanned = (samples.len() - 1) as f64 * dt;
        if samples.iter().any(|x| {
            x.position.len() != dim || x.velocity.len() != dim || x.acceleration.len() != dim
        }) || !(trajectory.duration.is_finite() && trajectory.duration <= spanned + dt)
        {
            return general;
        }
        let at: Vec<[Vec<f64>; 3]> = (0..points)
            .map(|k| evaluate(trajectory, (k as f64 * h).min(trajectory.duration)))
            .collect();
        let mut rows: Vec<[f64; 3]> = Vec::with_capacity(points * dim);
        for (k, [_, vel, acc]) in at.iter().enumerate() {
            let next = at.get(k + 1).map(|n| &n[2]);
            let prev = k.checked_sub(1).map(|i| &at[i][2]);
            for (j, (v, a)) in vel.iter().zip(acc).enumerate() {
                let slope = |o: Option<&Vec<f64>>| o.map_or(0.0, |o| ((o[j] - a) / h).abs());
                rows.push([v.abs(), a.abs(), slope(next).max(slope(prev))]);
            }
        }
        let joint = |i: usize| i % dim;
        let mut rate_max = f64::INFINITY;
        for (i, [v, a, _]) in rows.iter().enumerate() {
            let room = USE * limits.acceleration[joint(i)] - a;
            if room < 0.0 {
                return general;
            }
            if *v > 1e-9 {
                rate_max = rate_max.min(room / v);
            }
        }
        if !rate_max.is_finite() {
            return general;
        }
        let mut best = general;
        for m in 1..=32 {
            let rate = rate_max * f64::from(m) / 32.0;
            let mut accel = f64::INFINITY;
            for (i, [v, a, jk]) in rows.iter().enumerate() {
                let room = USE * limits.jerk[joint(i)] - jk - 3.0 * rate * a;
                if room <= 0.0 {
                    accel = 0.0;
                    break;
                }
                if *v > 1e-9 {
                    accel = accel.min(room / v);
                }
            }
            if !(accel.is_finite() && accel > 0.0) {
                continue;
            }
            let candidate = ScaleLimits { rate, accel };
            // Ranked by the monitor's `T_s(1)` (the stop plus cancelling a ramp's rate).
            let monitored = |l: &ScaleLimits| l.stop_time(1.0) + l.rate / l.accel;
            if monitored(&candidate) < monitored(&best) {
                best = candidate;
            }
        }
        best
    }

    /// Time to bring the scale from `sigma` (at rate 0) to 0.
    pub fn stop_time(&self, sigma: f64) -> f64 {
        let sigma = sigma.max(0.0);
        if sigma >= self.rate * self.rate / self.accel {
            sigma / self.rate + self.rate / self.accel
        } else {
            2.0 * (sigma / self.accel).sqrt()
        }
    }

    /// How far along its path (seconds of trajectory time) the arm gets while the scale
    /// comes from `sigma` (at rate 0) to 0: the rate's profile is symmetric (ramp in,
    /// hold, ramp out at `accel`), so the scale falls point-symmetrically about half its
    /// value at half the stopping time and covers `sigma · stop_time(sigma) / 2`.
    pub fn stop_distance(&self, sigma: f64) -> f64 {
        0.5 * sigma.max(0.0) * self.stop_time(sigma)
    }
}

/// A trajectory being played.
#[derive(Debug, Clone)]
pub struct Executor {
    trajectory: TimedTrajectory,
    scale: ScaleLimits,
    tau: f64,
    sigma: f64,
    rate: f64,
    state: JointState,
}

/// Position, `dp/dτ` and `d²p/dτ²` of `t` at `tau`.
fn evaluate(t: &TimedTrajectory, tau: f64) -> [Vec<f64>; 3] {
    let n = t.samples.len();
    let last = &t.samples[n - 1];
    if n == 1 || tau >= t.duration {
        return [
            last.position.clone(),
            last.velocity.clone(),
            last.acceleration.clone(),
        ];
    }
    let tau = tau.max(0.0);
    let i = ((tau / t.period).floor() as usize).min(n - 2);
    let t0 = i as f64 * t.period;
    let t1 = ((i + 1) as f64 * t.period).min(t.duration);
    let h = (t1 - t0).max(1e-12);
    let u = ((tau - t0) / h).clamp(0.0, 1.0);
    let (a, b) = (&t.samples[i], &t.samples[i + 1]);
    // Quintic Hermite basis on [0, 1] and its first two derivatives.
    let (u2, u3, u4, u5) = (u * u, u * u * u, u.powi(4), u.powi(5));
    let h00 = [
        1.0 - 10.0 * u3 + 15.0 * u4 - 6.0 * u5,
        -30.0 * u2 + 60.0 * u3 - 30.0 * u4,
        -60.0 * u + 180.0 * u2 - 120.0 * u3,
    ];
    let h10 = [
        u - 6.0 * u3 + 8.0 * u4 - 3.0 * u5,
        1.0 - 18.0 * u2 + 32.0 * u3 - 15.0 * u4,
        -36.0 * u + 96.0 * u2 - 60.0 * u3,
    ];
    let h20 = [
        0.5 * (u2 - 3.0 * u3 + 3.0 * u4 - u5),
        0.5 * (2.0 * u - 9.0 * u2 + 12.0 * u3 - 5.0 * u4),
        0.5 * (2.0 - 18.0 * u + 36.0 * u2 - 20.0 * u3),
    ];
    let h01 = [
        10.0 * u3 - 15.0 * u4 + 6.0 * u5,
        30.0 * u2 - 60.0 * u3 + 30.0 * u4,
        60.0 * u - 180.0 * u2 + 120.0 * u3,
    ];
    let h11 = [
        -4.0 * u3 + 7.0 * u4 - 3.0 * u5,
        -12.0 * u2 + 28.0 * u3 - 15.0 * u4,
        -24.0 * u + 84.0 * u2 - 60.0 * u3,
    ];
    let h21 = [
        0.5 * (u3 - 2.0 * u4 + u5),
        0.5 * (3.0 * u2 - 8.0 * u3 + 5.0 * u4),
        0.5 * (6.0 * u - 24.0 * u2 + 20.0 * u3),
    ];
    let dim = a.position.len();
    let mut out = [vec![0.0; dim], vec![0.0; dim], vec![0.0; dim]];
    for j in 0..dim {
        for (d, o) in out.iter_mut().enumerate() {
            let scale = h.powi(d as i32);
            o[j] = (h00[d] * a.position[j]
                + h10[d] * h * a.velocity[j]
                + h20[d] * h * h * a.acceleration[j]
                + h01[d] * b.position[j]
                + h11[d] * h * b.velocity[j]
                + h21[d] * h * h * b.acceleration[j])
                / scale;
        }
    }
    out
}

impl Executor {
    /// Plays `trajectory` from its start at full speed scale with rate 0 (a trajectory
    /// starting at rest). Errors on an empty trajectory or ragged samples.
    pub fn new(trajectory: TimedTrajectory, scale: ScaleLimits) -> Result<Self> {
        let Some(first) = trajectory.samples.first() else {
            return invalid("trajectory", "has no samples");
        };
        let dim = first.position.len();
        if trajectory.samples.iter().any(|s| {
            s.position.len() != dim || s.velocity.len() != dim || s.acceleration.len() != dim
        }) {
            return invalid("trajectory", "samples of different dimensions");
        }
        if !(trajectory.period.is_finite() && trajectory.period > 0.0) {
            return invalid("trajectory.period", "must be finite and > 0");
        }
        let state = first.clone();
        Ok(Executor {
            trajectory,
            scale,
            tau: 0.0,
            sigma: 1.0,
            rate: 0.0,
            state,
        })
    }

    /// Advances by `dt` seconds with the scale steered towards `target` (`[0, 1]`) within
    /// its limits, and returns the arm's new state.
    pub fn tick(&mut self, dt: f64, target: f64) -> &JointState {
        // A NaN target is a stop.
        let target = if target.is_nan() {
            0.0
        } else {
            target.clamp(0.0, 1.0)
        };
        let s = self.scale;
        let a = s.accel * dt;
        // In the frame where the target lies ahead (`dir`), the new rate is the largest
        // within one step `a` of the current one (and within `±s₁`) from which braking by
        // `a` per step after this tick still stops at or before the target; when even the
        // hardest braking cannot (the target moved mid-ramp), that braking, and the target
        // is passed and come back to. Every tick, landing included, changes the rate by at
        // most `a`, and the scale lands on the target exactly with rate 0.
        let dir = if target > self.sigma || (target == self.sigma && self.rate < 0.0) {
            1.0
        } else {
            -1.0
        };
        let gap = dir * (target - self.sigma);
        let v = dir * self.rate;
        let (lo, hi) = ((v - a).max(-s.rate), (v + a).min(s.rate));
        // Distance covered after this tick from rate `w`, braking by `a` per step.
        let coast = |w: f64| {
            if w <= a {
                0.0
            } else {
                let m = (w / a).floor();
                dt * (m * w - a * m * (m + 1.0) / 2.0)
            }
        };
        let fits = |w: f64| w * dt + coast(w) <= gap + 1e-15;
        let w = if hi <= a || gap / dt <= a {
            // At most one step from rest: a rate that ends this tick on the target or short.
            hi.min(gap / dt)
        } else if fits(hi) {
            hi
        } else {
            let (mut l, mut h) = (a.max(lo), hi);
            for _ in 0..60 {
                let mid = 0.5 * (l + h);
                if fits(mid) {
                    l = mid;
                } else {
                    h = mid;
                }
            }
            l
        };
        self.rate = dir * w.max(lo);
        let mut sigma = self.sigma + self.rate * dt;
        if (sigma - target) * dir > 0.0 && (sigma - target).abs() < 1e-12 {
            sigma = target;
        }
        if !(0.0..=1.0).contains(&sigma) {
            // Rounding only (the profile stops at or before 0 and 1 when its target is
            // there): the step that ends on the bound.
            let bound = sigma.clamp(0.0, 1.0);
            self.rate = (bound - self.sigma) / dt;
            sigma = bound;
        }
        self.sigma = sigma;
        self.tau = (self.tau + sigma * dt).min(self.trajectory.duration);
        let [p, d1, d2] = evaluate(&self.trajectory, self.tau);
        let acc = (0..p.len())
            .map(|j| sigma * sigma * d2[j] + self.rate * d1[j])
            .collect();
        let vel = d1.iter().map(|v| sigma * v).collect();
        self.state = JointState {
            position: p,
            velocity: vel,
            acceleration: acc,
        };
        if self.finished() {
            self.state = JointState::at_rest(&self.state.position);
        }
        &self.state
    }

    /// Sets the speed scale of a trajectory not yet started (its path parameter 0, where a
    /// trajectory from rest has zero velocity and acceleration, so any scale continues the
    /// arm's state); a started one keeps its scale. `sigma` is clamped into `[0, 1]`.
    pub fn start_at(&mut self, sigma: f64) {
        if self.tau == 0.0 {
            self.sigma = if sigma.is_nan() {
                0.0
            } else {
                sigma.clamp(0.0, 1.0)
            };
            self.rate = 0.0;
        }
    }

    /// The arm's current state.
    pub fn state(&self) -> &JointState {
        &self.state
    }

    /// The limits its speed scale changes within.
    pub fn scale_limits(&self) -> ScaleLimits {
        self.scale
    }

    /// The speed scale now.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// Whether the end of the trajectory is reached.
    pub fn finished(&self) -> bool {
        self.tau >= self.trajectory.duration
    }

    /// Whether the arm is stopped (scale and its rate zero, or the trajectory finished).
    pub fn stopped(&self) -> bool {
        self.finished() || (self.sigma <= 1e-9 && self.rate.abs() <= 1e-9)
    }

    /// The path parameter, seconds of the planned trajectory.
    pub fn tau(&self) -> f64 {
        self.tau
    }

    /// The trajectory.
    pub fn trajectory(&self) -> &TimedTrajectory {
        &self.trajectory
    }

    /// The planned position `ahead` seconds of trajectory time from now.
    pub fn planned_at(&self, ahead: f64) -> Vec<f64> {
        let [p, _, _] = evaluate(&self.trajectory, self.tau + ahead.max(0.0));
        p
    }

    /// The planned positions from now to the end, every `stride` seconds of trajectory
    /// time, with their trajectory time from now.
    pub fn remaining(&self, stride: f64) -> Vec<(f64, Vec<f64>)> {
        let stride = stride.max(1e-3);
        let mut out = Vec::new();
        let mut t = self.tau;
        loop {
            let [p, _, _] = evaluate(&self.trajectory, t);
            out.push((t - self.tau, p));
            if t >= self.trajectory.duration {
                break;
            }
            t = (t + stride).min(self.trajectory.duration);
        }
        out
    }

    /// Where the arm comes to rest if it brakes now at the scale's limits, ticking at `dt`
    /// seconds (`tick` with target 0 on a copy), and how long that takes. A `dt` that is
    /// not finite and positive, or a stop that would take over 10⁵ ticks, ends the
    /// simulation where it got to.
    pub fn stop_point(&self, dt: f64) -> (Vec<f64>, f64) {
        let mut braked = self.clone();
        let mut elapsed = 0.0;
        if dt.is_finite() && dt > 0.0 {
            for _ in 0..100_000 {
                if braked.stopped() {
                    break;
                }
                braked.tick(dt, 0.0);
                elapsed += dt;
            }
        }
        (braked.state.position, elapsed)
    }

    /// The time to stop from the current scale.
    pub fn stop_time(&self) -> f64 {
        self.scale.stop_time(self.sigma)
    }

    /// The planned positions and velocities (at scale 1) at `n + 1` evenly spaced trajectory
    /// times over the next `window` seconds (the monitor's directed arm speeds).
    pub fn planned_motion(&self, window: f64, n: usize) -> Vec<(Vec<f64>, Vec<f64>)> {
        let n = n.max(1);
        (0..=n)
            .map(|k| {
                let [p, v, _] = evaluate(&self.trajectory, self.tau + window * k as f64 / n as f64);
                (p, v)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hct_plan::{SepticSmoother, TrajectorySmoother};

    fn plan(limits: &KinematicLimits) -> TimedTrajectory {
        let path = vec![vec![0.0, 0.0], vec![1.0, -0.6], vec![0.2, 0.4]];
        let free = hct_plan::FnState(|_: &[f64]| true);
        SepticSmoother
            .retime(
                &path,
                &JointState::at_rest(&path[0]),
                &TimingFractions::default().apply(limits),
                0.01,
                &free,
            )
            .unwrap()
            .trajectory
    }

    /// `s` (a tick of `dt` after `p`) within `limits`: velocity and acceleration as
    /// states, jerk as the acceleration's finite difference (2 % and 5 % for the samples'
    /// interpolation and the difference).
    fn assert_within(limits: &KinematicLimits, p: &JointState, s: &JointState, dt: f64, at: &str) {
        for j in 0..s.position.len() {
            assert!(
                s.velocity[j].abs() <= limits.velocity[j] * 1.001,
                "{at}: vel"
            );
            assert!(
                s.acceleration[j].abs() <= limits.acceleration[j] * 1.02,
                "{at}: acc {}",
                s.acceleration[j]
            );
            let jerk = (s.acceleration[j] - p.acceleration[j]) / dt;
            assert!(jerk.abs() <= limits.jerk[j] * 1.05, "{at}: jerk {jerk}");
        }
    }

    /// Braking and resuming at any time keeps every joint within its limits (finite
    /// differences of the executed samples) and on the planned path.
    #[test]
    fn braking_and_resuming_stay_within_the_limits() {
        let limits = KinematicLimits::uniform(2, 1.5, 4.0, 40.0);
        let scale = ScaleLimits::for_limits(&limits, &TimingFractions::default()).unwrap();
        let traj = plan(&limits);
        let dt = 0.002;
        for pattern in 0..4u32 {
            let mut ex = Executor::new(traj.clone(), scale).unwrap();
            let mut prev: Vec<JointState> = Vec::new();
            let mut k = 0;
            while !ex.finished() && k < 20_000 {
                let t = k as f64 * dt;
                let target = match pattern {
                    0 => 1.0,
                    1 => {
                        if (0.3..1.2).contains(&t) {
                            0.0
                        } else {
                            1.0
                        }
                    }
                    2 => 0.5 + 0.5 * (7.0 * t).sin(),
                    _ => {
                        if ((t * 5.0) as u32).is_multiple_of(2) {
                            0.2
                        } else {
                            1.0
                        }
                    }
                };
                let s = ex.tick(dt, target).clone();
                if let Some(p) = prev.last() {
                    assert_within(&limits, p, &s, dt, &format!("pattern {pattern} t {t}"));
                }
                prev.push(s);
                k += 1;
            }
            assert!(ex.finished(), "pattern {pattern} never finished");
            let end = &ex.state().position;
            assert!((end[0] - 0.2).abs() < 1e-9 && (end[1] - 0.4).abs() < 1e-9);
        }
    }

    /// Braking the executor from full scale covers the trajectory time the scale limits'
    /// stopping distance says (to a tick's travel), from a ramp up too with its rate's
    /// cancelling time added.
    #[test]
    fn braking_covers_the_stop_distance() {
        let limits = KinematicLimits::uniform(2, 1.5, 4.0, 40.0);
        for scale in [
            ScaleLimits::for_limits(&limits, &TimingFractions::default()).unwrap(),
            ScaleLimits {
                rate: 0.5,
                accel: 20.0,
            },
            ScaleLimits {
                rate: 4.0,
                accel: 3.0,
            },
        ] {
            let dt = 0.002;
            for ramp_ticks in [None, Some(3usize), Some(40)] {
                let mut ex = Executor::new(plan(&limits), scale).unwrap();
                ex.start_at(0.3);
                // Up to full scale (steady), or braking from the middle of a ramp up.
                match ramp_ticks {
                    Some(n) => (0..n).for_each(|_| {
                        ex.tick(dt, 1.0);
                    }),
                    None => {
                        while ex.sigma() < 1.0 {
                            ex.tick(dt, 1.0);
                        }
                    }
                }
                assert!(!ex.finished());
                let (tau, sigma) = (ex.tau(), ex.sigma());
                while !ex.stopped() {
                    ex.tick(dt, 0.0);
                }
                let covered = ex.tau() - tau;
                let bound = match ramp_ticks {
                    None => scale.stop_distance(1.0),
                    Some(_) => scale.rate / scale.accel + scale.stop_distance(1.0),
                };
                assert!(
                    covered <= bound + dt,
                    "{scale:?} {ramp_ticks:?}: {covered} > {bound}"
                );
                if ramp_ticks.is_none() {
                    assert!((sigma - 1.0).abs() < 1e-12);
                    assert!(covered >= bound - 2.0 * dt, "tight: {covered} vs {bound}");
                }
            }
        }
    }

    /// The simulated stop is where braking the executor itself ends, after about the
    /// scale's stopping time, and leaves the executor as it was.
    #[test]
    fn the_stop_point_is_where_braking_ends() {
        let limits = KinematicLimits::uniform(2, 1.5, 4.0, 40.0);
        let scale = ScaleLimits::for_limits(&limits, &TimingFractions::default()).unwrap();
        let dt = 0.01;
        for ticks in [0usize, 5, 40, 90] {
            let mut ex = Executor::new(plan(&limits), scale).unwrap();
            for _ in 0..ticks {
                ex.tick(dt, 1.0);
            }
            let (tau, sigma) = (ex.tau(), ex.sigma());
            let (q, took) = ex.stop_point(dt);
            assert_eq!((ex.tau(), ex.sigma()), (tau, sigma), "left unchanged");
            let mut braked = ex.clone();
            let mut n = 0;
            while !braked.stopped() {
                braked.tick(dt, 0.0);
                n += 1;
            }
            assert_eq!(q, braked.state().position, "after {ticks} ticks");
            assert!((took - n as f64 * dt).abs() < 1e-12);
            assert!(
                took <= scale.stop_time(sigma) + 2.0 * dt,
                "{took} vs {}",
                scale.stop_time(sigma)
            );
            if ticks > 0 {
                assert!(q != ex.state().position, "a moving arm stops farther on");
            }
        }
        let ex = Executor::new(plan(&limits), scale).unwrap();
        assert_eq!(
            ex.stop_point(f64::NAN).1,
            0.0,
            "a bad tick simulates nothing"
        );
    }

    /// The limits fitted to one trajectory stop it sooner than the general ones, and
    /// braking and resuming at them keeps every joint within its limits.
    #[test]
    fn limits_for_one_trajectory_brake_sooner_within_the_limits() {
        let limits = KinematicLimits::uniform(2, 1.5, 4.0, 40.0);
        let general = ScaleLimits::for_limits(&limits, &TimingFractions::default()).unwrap();
        let traj = plan(&limits);
        let fitted = ScaleLimits::for_trajectory(&traj, &limits, general);
        assert!(
            fitted.stop_time(1.0) < general.stop_time(1.0),
            "{fitted:?} vs {general:?}"
        );
        let dt = 0.002;
        for pattern in 0..3u32 {
            let mut ex = Executor::new(traj.clone(), fitted).unwrap();
            let mut prev: Option<JointState> = None;
            let mut k = 0;
            while !ex.finished() && k < 20_000 {
                let t = k as f64 * dt;
                let target = match pattern {
                    0 => f64::from(u8::from(((t * 4.0) as u32).is_multiple_of(2))),
                    1 => 0.5 + 0.5 * (11.0 * t).sin(),
                    _ => f64::from(u8::from(!(0.2..0.9).contains(&t))),
                };
                let s = ex.tick(dt, target).clone();
                if let Some(p) = &prev {
                    assert_within(&limits, p, &s, dt, &format!("pattern {pattern} t {t}"));
                }
                prev = Some(s);
                k += 1;
            }
            assert!(ex.finished(), "pattern {pattern} never finished");
        }
        // The target switching mid-ramp at the loop's 10 ms ticks (landings from a moved
        // target): the jerk stays within the limit (a landing used to zero two steps of
        // the rate at once: 1.16 J).
        for (general_or_fitted, scale) in [general, fitted].into_iter().enumerate() {
            let dt = 0.01;
            let mut ex = Executor::new(traj.clone(), scale).unwrap();
            ex.start_at(0.3);
            let mut prev = ex.state().clone();
            let mut k = 0;
            while !ex.finished() && k < 10_000 {
                let target = if (k / 10) % 2 == 0 { 1.0 } else { 0.3 };
                let rate = ex.rate;
                let s = ex.tick(dt, target).clone();
                assert!(
                    (ex.rate - rate).abs() <= scale.accel * dt * (1.0 + 1e-9),
                    "{general_or_fitted} tick {k}: the rate stepped {} (one step is {})",
                    ex.rate - rate,
                    scale.accel * dt
                );
                assert!((0.0..=1.0).contains(&ex.sigma));
                for j in 0..2 {
                    let jerk = (s.acceleration[j] - prev.acceleration[j]) / dt;
                    assert!(
                        jerk.abs() <= limits.jerk[j] * 1.02,
                        "{general_or_fitted} tick {k}: jerk {jerk}"
                    );
                    assert!(s.acceleration[j].abs() <= limits.acceleration[j] * 1.02);
                }
                prev = s;
                k += 1;
            }
            assert!(ex.finished());
        }
        // Nothing to fit: the general limits.
        let one = TimedTrajectory {
            samples: vec![traj.samples[0].clone()],
            ..traj
        };
        assert_eq!(ScaleLimits::for_trajectory(&one, &limits, general), general);
    }

    #[test]
    fn stop_time_matches_braking_and_fractions_are_checked() {
        let limits = KinematicLimits::uniform(2, 1.5, 4.0, 40.0);
        let scale = ScaleLimits::for_limits(&limits, &TimingFractions::default()).unwrap();
        let traj = plan(&limits);
        let mut ex = Executor::new(traj, scale).unwrap();
        let expected = ex.stop_time();
        let dt = 0.001;
        let mut t = 0.0;
        while !ex.stopped() {
            ex.tick(dt, 0.0);
            t += dt;
        }
        assert!(
            (t - expected).abs() < 0.05 * expected + 0.01,
            "{t} vs {expected}"
        );
        let bad = TimingFractions {
            acceleration: 1.0,
            ..TimingFractions::default()
        };
        assert!(ScaleLimits::for_limits(&limits, &bad).is_err());
    }
}
