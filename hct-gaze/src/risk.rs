//! Collision probability between the arm's planned motion and the uncertain keyparts.
//!
//! For keypart `j` with mean capsule `C_j` and isotropic position σ, and the arm's link
//! capsules sampled along its planned trajectory in `[t_m, t_{m+1}]`, let `d` be the
//! smallest surface distance between `C_j` and any link capsule. The keypart can only touch
//! the arm if it moves by at least `d` along the direction separating them, so
//!
//! `p̂_j^{m|m+1} = Φ(−d / σ_j^m)`
//!
//! is an *upper bound* of the collision probability under a Gaussian displacement (the
//! event "displacement along the separating normal ≥ d" contains the collision event):
//! conservative by construction, and an unobserved keypart, whose σ grows at human speed,
//! can only look more dangerous with time. Per interval the keyparts combine as independent
//! events, `1 − p̂^{m|m+1} = Π_j (1 − p̂_j^{m|m+1})`, so the objective's `ln(1 − p̂)` is the
//! sum of the keyparts' `ln(1 − p̂_j)`.

use hct_core::body::Keypart;
use hct_core::geometry::Capsule;

use crate::belief::HumanBelief;

/// Where the arm will be: its link envelopes at a future time (from its planned
/// trajectory).
pub trait ArmForecast {
    /// The arm's capsules at time `t`, world frame.
    fn envelopes(&self, t: f64) -> Vec<Capsule>;
}

/// A motionless arm (for tests and for a stopped robot).
#[derive(Debug, Clone, PartialEq)]
pub struct StaticArm(pub Vec<Capsule>);

impl ArmForecast for StaticArm {
    fn envelopes(&self, _t: f64) -> Vec<Capsule> {
        self.0.clone()
    }
}

/// A robot following a planned joint trajectory `q(t)`: its padded link envelopes, placed by
/// its base pose. If `q(t)` is outside the robot's description (wrong length), the forecast
/// is empty for that time — callers build `q` from the same robot.
pub struct PlannedArm<'a, F: Fn(f64) -> Vec<f64>> {
    /// The robot.
    pub robot: &'a hct_core::robot::Robot,
    /// Its base in the world.
    pub base: nalgebra::Isometry3<f64>,
    /// The plan.
    pub q_of_t: F,
    /// Padding of the envelopes, metres.
    pub padding: f64,
}

impl<F: Fn(f64) -> Vec<f64>> ArmForecast for PlannedArm<'_, F> {
    fn envelopes(&self, t: f64) -> Vec<Capsule> {
        self.robot
            .world_envelopes(&(self.q_of_t)(t), self.padding)
            .map(|v| {
                v.into_iter()
                    .map(|(_, c)| c.transformed(&self.base))
                    .collect()
            })
            .unwrap_or_default()
    }
}

/// `erfc` (Numerical Recipes' Chebyshev fit, relative error < 1.2e-7 everywhere).
///
/// Kept rather than `libm::erfc` (issue 18, part 4): measured 2026-12-25 over 2·10⁷ values
/// in [−6, 6], 12 ns a call here against 19 ns for libm 0.2.16 (1.6×), the two within
/// 1.04e-7 relative; the risk needs a probability, not its last digits.
pub fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

/// The standard normal CDF.
pub fn normal_cdf(x: f64) -> f64 {
    0.5 * erfc(-x * std::f64::consts::FRAC_1_SQRT_2)
}

/// `p̂_j = Φ(−d / σ)` (see the module docs); 1 for a non-positive σ with `d ≤ 0`.
pub fn part_collision_probability(distance: f64, sigma: f64) -> f64 {
    if sigma <= 0.0 {
        return if distance <= 0.0 { 1.0 } else { 0.0 };
    }
    normal_cdf(-distance / sigma)
}

/// Per interval `m = 0..=horizon` (`[t + m·dt, t + (m+1)·dt]`) and keypart, the smallest
/// distance between the keypart's mean capsule ([`HumanBelief::capsule_at`]: moved on at
/// its velocity while it coasts) and the arm, sampling both at `samples` times per interval
/// (ends included).
pub fn interval_distances(
    belief: &HumanBelief,
    arm: &dyn ArmForecast,
    t: f64,
    dt: f64,
    horizon: usize,
    samples: usize,
) -> Vec<[f64; Keypart::COUNT]> {
    let samples = samples.max(2);
    // Arm samples shared by neighbouring intervals.
    let n = horizon + 1;
    let times: Vec<f64> = (0..=n * (samples - 1))
        .map(|k| t + dt * k as f64 / (samples - 1) as f64)
        .collect();
    let arms: Vec<Vec<Capsule>> = times.iter().map(|&s| arm.envelopes(s)).collect();
    (0..n)
        .map(|m| {
            let mut d = [f64::INFINITY; Keypart::COUNT];
            let range = m * (samples - 1)..=(m + 1) * (samples - 1);
            for (caps, &time) in arms[range.clone()].iter().zip(&times[range]) {
                for part in Keypart::ALL {
                    let mean = belief.capsule_at(part, time);
                    let j = part.index();
                    for c in caps {
                        d[j] = d[j].min(mean.distance(c));
                    }
                }
            }
            d
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn erfc_and_cdf_match_known_values() {
        for (x, v) in [
            (0.0, 1.0),
            (0.5, 0.479_500_122_186_953_5),
            (1.0, 0.157_299_207_050_285_1),
            (2.0, 0.004_677_734_981_047_266),
            (-1.0, 1.842_700_792_949_715),
        ] {
            assert!((erfc(x) - v).abs() <= 1.2e-7 * v, "{x}");
        }
        assert!((normal_cdf(1.96) - 0.975).abs() < 1e-4);
        assert_eq!(part_collision_probability(0.1, 0.0), 0.0);
        assert!(part_collision_probability(0.0, 0.1) > 0.499);
        assert!(part_collision_probability(1.0, 0.05) < 1e-20);
    }
}
