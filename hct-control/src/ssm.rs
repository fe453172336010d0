//! Speed and separation monitoring after ISO/TS 15066 (clause 5.5.4).
//!
//! The protective separation distance at a time `t₀` is
//! `S_p = S_h + S_r + S_s + C + Z_d + Z_r`:
//!
//! * `S_h = v_h (T_r + T_s)`: the person's travel while the arm reacts and stops, `v_h` the
//!   tracked speed of the part (never below `tracked_speed_floor`) or ISO 13855's 1.6 m/s
//!   when the part is not tracked;
//! * `S_r = v_r T_r`: the arm's travel during the reaction time (sensing, processing and
//!   command latency — the loop's measured latency plus a frame period);
//! * `S_s`: the arm's travel while it stops from `v_r`, `v_r T_s / 2` for the speed scale's
//!   symmetric ramp;
//! * `C`: intrusion distance (what the sensing can miss past a detected part);
//! * `Z_d`: the sensing's position uncertainty — each part's padding, which the distances
//!   the monitor measures already subtract;
//! * `Z_r`: the arm's position uncertainty.
//!
//! [`speed_scale`] inverts it: the largest fraction of the planned speed at which the
//! separation stays above `S_p`. The standard's `v_h` and `v_r` are *directed* speeds (each
//! towards the other); with [`SsmSettings::directed`] the monitor takes them along the line
//! between a link's and a part's nearest points, so an arm moving away from a part
//! (`v_r < 0`, negative `S_r` and `S_s`) may go on inside the `S_p` of an arm at rest.

use serde::{Deserialize, Serialize};

use crate::error::{invalid, Result};
use crate::executor::ScaleLimits;

/// The terms that do not come from the estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SsmSettings {
    /// `v_h` of a part that is not tracked (ISO 13855's walking approach), m/s.
    pub human_speed: f64,
    /// The least `v_h` of a tracked part (the tracker's noise), m/s.
    pub tracked_speed_floor: f64,
    /// `T_r`, seconds.
    pub reaction_time: f64,
    /// `C`, metres.
    pub intrusion: f64,
    /// `Z_r`, metres.
    pub robot_uncertainty: f64,
    /// Whether `v_h` and `v_r` are ISO/TS 15066's *directed* speeds (each part's speed
    /// towards the arm's nearest point, the arm's towards the part) rather than the
    /// speeds' magnitudes. Directed, a part walking away does not stop the arm, and the
    /// arm may move away from a part closer than `S_p`.
    pub directed: bool,
}

impl Default for SsmSettings {
    fn default() -> Self {
        SsmSettings {
            human_speed: 1.6,
            tracked_speed_floor: 0.2,
            reaction_time: 0.12,
            intrusion: 0.02,
            robot_uncertainty: 0.005,
            directed: true,
        }
    }
}

impl SsmSettings {
    /// Errors naming the first field that is negative or not finite.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("ssm.human_speed", self.human_speed),
            ("ssm.tracked_speed_floor", self.tracked_speed_floor),
            ("ssm.reaction_time", self.reaction_time),
            ("ssm.intrusion", self.intrusion),
            ("ssm.robot_uncertainty", self.robot_uncertainty),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return invalid(name, format!("must be finite and >= 0, got {v}"));
            }
        }
        Ok(())
    }

    /// `v_h` of a part with tracked speed `tracked` (`None`: not tracked).
    pub fn human_speed_of(&self, tracked: Option<f64>) -> f64 {
        match tracked {
            Some(v) => v.max(self.tracked_speed_floor),
            None => self.human_speed,
        }
    }
}

/// The terms of `S_p` for one part (`Z_d` is the part's padding).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SsmTerms {
    /// `S_h`.
    pub s_h: f64,
    /// `S_r`.
    pub s_r: f64,
    /// `S_s`.
    pub s_s: f64,
    /// `C`.
    pub c: f64,
    /// `Z_d`.
    pub z_d: f64,
    /// `Z_r`.
    pub z_r: f64,
}

impl SsmTerms {
    /// `S_p`, the sum.
    pub fn total(&self) -> f64 {
        self.s_h + self.s_r + self.s_s + self.c + self.z_d + self.z_r
    }
}

/// The terms of `S_p` for a part moving at `v_h`, an arm moving at `v_r` that stops in
/// `t_s`, and sensing uncertainty `z_d`.
pub fn protective_distance(s: &SsmSettings, v_h: f64, v_r: f64, t_s: f64, z_d: f64) -> SsmTerms {
    SsmTerms {
        s_h: v_h * (s.reaction_time + t_s),
        s_r: v_r * s.reaction_time,
        s_s: 0.5 * v_r * t_s,
        c: s.intrusion,
        z_d,
        z_r: s.robot_uncertainty,
    }
}

/// `T_s`, the arm's stopping time, as a function of the speed scale `σ` it moves at.
///
/// ISO/TS 15066 takes `T_s` from the arm's speed at the moment of the stop: a slow arm stops
/// sooner, so the person covers less ground meanwhile (`S_h`) and a slow arm may come closer
/// than a fast one. [`StopTime::Constant`] is the conservative special case, the time from
/// full speed at every speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopTime {
    /// The same time from every speed, seconds.
    Constant(f64),
    /// The executor's braking of the speed scale within [`ScaleLimits`]: from a scale `σ`
    /// reached at rest rate, [`ScaleLimits::stop_time`]`(σ)`; while the scale still ramps
    /// up towards `σ` its rate is at most `min(s₁, √(2 s₂ σ))` and cancelling it first
    /// takes that over `s₂` more, which is added (the scale then peaks no higher than `σ`,
    /// as the executor arrives at its target without overshoot).
    Braking(ScaleLimits),
}

impl StopTime {
    /// `T_s` from scale `sigma` (clamped into `[0, 1]`), seconds.
    pub fn at(&self, sigma: f64) -> f64 {
        let sigma = sigma.clamp(0.0, 1.0);
        match *self {
            StopTime::Constant(t) => t,
            StopTime::Braking(l) => {
                let rate = l.rate.min((2.0 * l.accel * sigma).sqrt());
                l.stop_time(sigma) + rate / l.accel
            }
        }
    }

    /// Errors on a negative or non-finite constant or limit.
    pub fn validate(&self) -> Result<()> {
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        match *self {
            StopTime::Constant(t) if !ok(t) => {
                invalid("stop_time", format!("must be finite and >= 0, got {t}"))
            }
            StopTime::Braking(l)
                if !(ok(l.rate) && l.rate > 0.0 && ok(l.accel) && l.accel > 0.0) =>
            {
                invalid(
                    "stop_time",
                    "the scale's rate and acceleration must be finite and > 0",
                )
            }
            _ => Ok(()),
        }
    }
}

/// `S_p − Z_d` for a part moving at `v_h` and an arm moving at `σ v_r`, with `T_s = stop(σ)`.
fn protective_at(s: &SsmSettings, v_h: f64, v_r: f64, sigma: f64, stop: &StopTime) -> f64 {
    let t_s = stop.at(sigma);
    v_h * (s.reaction_time + t_s)
        + sigma * v_r * (s.reaction_time + 0.5 * t_s)
        + s.intrusion
        + s.robot_uncertainty
}

/// The largest `σ ∈ [0, 1]` with `clearance ≥ S_p − Z_d` when the arm moves at `σ · v_r`
/// and stops in `t_s` from every speed (`clearance` is measured to the padded part, so
/// `Z_d` is already in it): [`speed_scale_with`] and [`StopTime::Constant`].
pub fn speed_scale(s: &SsmSettings, clearance: f64, v_h: f64, v_r: f64, t_s: f64) -> f64 {
    speed_scale_with(s, clearance, v_h, v_r, &StopTime::Constant(t_s))
}

/// The largest `σ ∈ [0, 1]` with `clearance ≥ S_p(σ) − Z_d`, where the arm moves at `σ v_r`
/// and stops in `stop.at(σ)`. `S_p(σ)` does not decrease in `σ` for `v_r ≥ 0` (`T_s` does
/// not), so the answer is 1 when `S_p(1)` fits, 0 when `S_p(0)` does not, else the root,
/// found by bisection to 1e-9 (closed form for a constant `T_s`:
/// `σ = (clearance − S_h − C − Z_r) / (v_r (T_r + T_s/2))`).
///
/// A negative `v_r` is a directed speed *away* from the part: `S_r` and `S_s` are then
/// negative (the arm's motion adds to the separation). At full speed, `S_p(1)` with the
/// negative terms decides; when it does not fit, the arm is held to what it would get
/// moving sideways (`v_r = 0`), so the scale does not jump as `v_r` crosses 0.
pub fn speed_scale_with(
    s: &SsmSettings,
    clearance: f64,
    v_h: f64,
    v_r: f64,
    stop: &StopTime,
) -> f64 {
    if v_r < 0.0 && clearance >= protective_at(s, v_h, v_r, 1.0, stop) {
        return 1.0;
    }
    let v_r = v_r.max(0.0);
    let fits = |sigma: f64| clearance >= protective_at(s, v_h, v_r, sigma, stop);
    if fits(1.0) {
        return 1.0;
    }
    if !fits(0.0) {
        return 0.0;
    }
    if let StopTime::Constant(t_s) = *stop {
        let room = clearance - (v_h * (s.reaction_time + t_s) + s.intrusion + s.robot_uncertainty);
        let per_speed = v_r * (s.reaction_time + 0.5 * t_s);
        if per_speed > 1e-12 {
            return (room / per_speed).clamp(0.0, 1.0);
        }
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    while hi - lo > 1e-9 {
        let mid = 0.5 * (lo + hi);
        if fits(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// At the scale `speed_scale` returns, the separation is at least `S_p − Z_d`
        /// (equality when the scale is strictly between 0 and 1), and any faster scale
        /// breaks it.
        #[test]
        fn speed_scale_inverts_the_protective_distance(
            d in -0.2f64..1.5, v_h in 0.0f64..2.0, v_r in 0.0f64..2.0, t_s in 0.0f64..1.0,
            t_r in 0.0f64..0.3,
        ) {
            let s = SsmSettings { reaction_time: t_r, ..SsmSettings::default() };
            // Moving away: at full speed exactly when S_p (with the negative S_r, S_s)
            // fits, never slower than standing still would be allowed.
            let back = -v_r - 1e-6;
            let away = speed_scale(&s, d, v_h, back, t_s);
            let sp = protective_distance(&s, v_h, back, t_s, 0.0).total();
            prop_assert_eq!(away, if d >= sp { 1.0 } else { 0.0 });
            prop_assert!(away >= speed_scale(&s, d, v_h, 0.0, t_s));
            let k = speed_scale(&s, d, v_h, v_r, t_s);
            prop_assert!((0.0..=1.0).contains(&k));
            let sp = protective_distance(&s, v_h, k * v_r, t_s, 0.0).total();
            if k > 0.0 {
                prop_assert!(d >= sp - 1e-9, "d {d} < S_p {sp} at scale {k}");
            }
            if k > 0.0 && k < 1.0 {
                prop_assert!((d - sp).abs() < 1e-9);
            }
            if k < 1.0 && v_r > 1e-6 {
                let faster = (k + 0.05).min(1.0);
                let sp2 = protective_distance(&s, v_h, faster * v_r, t_s, 0.0).total();
                prop_assert!(d < sp2 + 1e-9);
            }
        }
    }

    proptest! {
        /// With `T_s` following the speed scale, the scale returned keeps the separation at
        /// least `S_p(σ) − Z_d` (equality inside (0, 1)), a faster one breaks it, and it is
        /// never slower than the constant `T_s` from full speed allows.
        #[test]
        fn speed_scale_with_braking_inverts_the_protective_distance(
            d in -0.2f64..1.5, v_h in 0.0f64..2.0, v_r in -1.0f64..2.0,
            rate in 0.5f64..5.0, accel in 2.0f64..40.0,
        ) {
            let s = SsmSettings::default();
            let stop = StopTime::Braking(ScaleLimits { rate, accel });
            let k = speed_scale_with(&s, d, v_h, v_r, &stop);
            prop_assert!((0.0..=1.0).contains(&k));
            let sp = |sigma: f64| {
                protective_distance(&s, v_h, sigma * v_r.max(0.0), stop.at(sigma), 0.0).total()
            };
            if k > 0.0 && v_r >= 0.0 {
                prop_assert!(d >= sp(k) - 1e-6, "d {d} < S_p {} at {k}", sp(k));
            }
            if k > 0.0 && k < 1.0 {
                // The root to the bisection's 1e-9 in σ (not in metres: near σ = 0, T_s
                // grows as √σ, so S_p is steep there and 1e-9 in σ is 1e-5 m).
                prop_assert!(d < sp((k + 1e-8).min(1.0)) + 1e-12);
                prop_assert!(d < sp((k + 0.01).min(1.0)) + 1e-6);
            }
            let constant = speed_scale(&s, d, v_h, v_r, stop.at(1.0));
            prop_assert!(k >= constant - 1e-6, "{k} < {constant}");
            // T_s grows with the scale and is the braking time plus the ramp's rate.
            prop_assert!(stop.at(0.0) == 0.0 && stop.at(0.3) <= stop.at(0.6) + 1e-12);
        }
    }

    #[test]
    fn untracked_parts_use_iso_13855_speed_and_bad_settings_fail() {
        let s = SsmSettings::default();
        assert_eq!(s.human_speed_of(None), 1.6);
        assert_eq!(s.human_speed_of(Some(0.05)), 0.2);
        assert_eq!(s.human_speed_of(Some(0.9)), 0.9);
        let bad = SsmSettings {
            reaction_time: f64::NAN,
            ..s
        };
        assert!(bad.validate().is_err());
        assert!(StopTime::Constant(-1.0).validate().is_err());
        let no_room = ScaleLimits {
            rate: 0.0,
            accel: 1.0,
        };
        assert!(StopTime::Braking(no_room).validate().is_err());
        assert!(StopTime::Constant(0.5).validate().is_ok());
    }
}
