//! The safety monitor: how fast the arm may move, given where the person is sensed.

use hct_geom::query::{capsule_cylinder_distance, segment_segment_closest};
use hct_geom::shape::Capsule;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::person::PersonEstimate;
use crate::ssm::{protective_distance, speed_scale_with, SsmSettings, SsmTerms, StopTime};

/// What a monitor sees in one cycle.
#[derive(Debug, Clone, Copy)]
pub struct MonitorInput<'a> {
    /// The arm's link envelopes in the world at its current state, unpadded.
    pub links: &'a [Capsule],
    /// The fastest any point of the arm moves at the planned speed (scale 1) over the next
    /// reaction and stopping time, m/s (an undirected bound).
    pub arm_speed: f64,
    /// The velocities of each link's two axis ends (`[a, b]` of `links[i]`, world frame,
    /// m/s) at the planned speed, at a few times over the next reaction and stopping time:
    /// one `Vec` per time, one entry per link. Empty: only `arm_speed` is known.
    pub link_velocities: &'a [Vec<[Vector3<f64>; 2]>],
    /// `T_s`: the time the arm takes to stop, by the speed scale it moves at.
    pub stop_time: StopTime,
    /// The sensed person.
    pub person: &'a PersonEstimate,
}

/// A monitor's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Assessment {
    /// The fraction of the planned speed allowed, `[0, 1]` (0: stop).
    pub speed_scale: f64,
    /// The least distance from the arm to any part's padded surface, metres (`+∞`: nobody).
    pub clearance: f64,
    /// The part that sets the scale (`None`: nobody near enough to matter).
    pub binding: Option<usize>,
    /// `S_p`'s terms for the binding part at the allowed speed.
    pub terms: SsmTerms,
}

/// Decides the speed scale of each cycle.
pub trait SafetyMonitor {
    /// Name in reports.
    fn name(&self) -> &str;

    /// The verdict for this cycle. Errors on malformed input.
    fn assess(&mut self, input: &MonitorInput<'_>) -> Result<Assessment>;
}

/// `v_r` of link `l` towards the unit direction `u` from the velocities of its two ends at
/// the sampled times (uniform over the window, both ends included): the fastest approach of
/// either end at any sample when some sample approaches (`> 0`); when none does, the
/// trapezoid mean over the window of the slower-receding end (`≤ 0`): the arm's directed
/// displacement over the window divided by its length, which is what `S_r + S_s` integrate.
/// (The fastest sample of a receding link is its slowest: from rest it is 0, and an arm
/// stopped closer than `S_p` of standing still could never start moving away.)
/// `NEG_INFINITY` without samples for `l`.
pub fn directed_link_speed(
    velocities: &[Vec<[Vector3<f64>; 2]>],
    l: usize,
    u: &Vector3<f64>,
) -> f64 {
    let speeds: Vec<f64> = velocities
        .iter()
        .filter_map(|vs| vs.get(l))
        .map(|[va, vb]| va.dot(u).max(vb.dot(u)))
        .collect();
    let fastest = speeds.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if fastest > 0.0 || speeds.len() < 2 {
        return fastest;
    }
    let n = speeds.len() - 1;
    let inner: f64 = speeds[1..n].iter().sum();
    (0.5 * (speeds[0] + speeds[n]) + inner) / n as f64
}

/// Speed and separation monitoring (ISO/TS 15066) against every part of the estimate, each
/// with its own padding (`Z_d`) and tracked speed (`v_h`), for every pair of an arm link and
/// a part. With [`SsmSettings::directed`] the speeds are the standard's directed ones along
/// the line between the pair's nearest axis points: the part's velocity towards the link
/// (never below the tracked floor) and the fastest velocity of either end of the link
/// towards the part over the next reaction and stopping time (a bound on every point of
/// the link, rotating or not). Moving away at every sampled time, `S_p` takes the negative
/// `S_r` and `S_s` of the link's mean directed speed over that time
/// ([`directed_link_speed`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SsmMonitor {
    /// The terms not taken from the estimate.
    pub settings: SsmSettings,
}

impl SsmMonitor {
    /// A monitor. Errors on bad settings.
    pub fn new(settings: SsmSettings) -> Result<Self> {
        settings.validate()?;
        Ok(SsmMonitor { settings })
    }
}

impl SafetyMonitor for SsmMonitor {
    fn name(&self) -> &str {
        "ssm"
    }

    fn assess(&mut self, input: &MonitorInput<'_>) -> Result<Assessment> {
        input.person.validate()?;
        input.stop_time.validate()?;
        let s = &self.settings;
        let mut out = Assessment {
            speed_scale: 1.0,
            clearance: f64::INFINITY,
            binding: None,
            terms: SsmTerms::default(),
        };
        for (i, part) in input.person.parts.iter().enumerate() {
            let cyl = &part.cylinder;
            let (base, end) = (cyl.base, cyl.end());
            for (l, link) in input.links.iter().enumerate() {
                let d = capsule_cylinder_distance(link, cyl, part.padding);
                out.clearance = out.clearance.min(d);
                // The nearest points of the link's and the part's axes, and the unit
                // vector from the link towards the part.
                let (sl, tp) = segment_segment_closest(&link.a, &link.b, &base, &end);
                let (pl, pp) = (link.a + (link.b - link.a) * sl, base + (end - base) * tp);
                let gap = pp - pl;
                let toward = (s.directed && gap.norm() > 1e-9).then(|| gap / gap.norm());
                let (v_h, v_r) = match toward {
                    Some(u) => {
                        let v_h = s.human_speed_of(part.velocity.map(|v| -v.dot(&u)));
                        let v_r = if input.link_velocities.is_empty() {
                            input.arm_speed
                        } else {
                            directed_link_speed(input.link_velocities, l, &u)
                        };
                        let v_r = if v_r.is_finite() {
                            v_r
                        } else {
                            input.arm_speed
                        };
                        (v_h, v_r)
                    }
                    None => (
                        s.human_speed_of(part.velocity.map(|v| v.norm())),
                        input.arm_speed,
                    ),
                };
                let k = speed_scale_with(s, d, v_h, v_r, &input.stop_time);
                if k < out.speed_scale || (out.binding.is_none() && k < 1.0) {
                    out.speed_scale = k;
                    out.binding = Some(i);
                    out.terms = protective_distance(
                        s,
                        v_h,
                        k * v_r.max(0.0),
                        input.stop_time.at(k),
                        part.padding,
                    );
                }
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples(speeds: &[f64]) -> Vec<Vec<[Vector3<f64>; 2]>> {
        speeds
            .iter()
            .map(|v| vec![[Vector3::new(*v, 0.0, 0.0), Vector3::new(*v, 0.0, 0.0)]])
            .collect()
    }

    #[test]
    fn a_receding_link_gets_its_mean_speed() {
        let u = Vector3::x();
        // From rest, speeding up away from the part: the trapezoid mean, not the 0 at rest.
        let away = directed_link_speed(&samples(&[0.0, -0.1, -0.2, -0.3, -0.4]), 0, &u);
        assert!((away - -0.2).abs() < 1e-12, "{away}");
        // Any approaching sample: the fastest approach.
        let mixed = directed_link_speed(&samples(&[-0.4, -0.1, 0.05, -0.3, -0.4]), 0, &u);
        assert_eq!(mixed, 0.05);
        // The slower-receding end decides each sample.
        let ends = vec![vec![[Vector3::new(-0.5, 0.0, 0.0), Vector3::new(-0.1, 0.0, 0.0)]]; 3];
        assert!((directed_link_speed(&ends, 0, &u) - -0.1).abs() < 1e-12);
        // No samples for the link.
        assert_eq!(directed_link_speed(&ends, 3, &u), f64::NEG_INFINITY);
        // Standing still: 0.
        assert_eq!(directed_link_speed(&samples(&[0.0; 5]), 0, &u), 0.0);
    }
}
