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

/// Speed and separation monitoring (ISO/TS 15066) against every part of the estimate, each
/// with its own padding (`Z_d`) and tracked speed (`v_h`), for every pair of an arm link and
/// a part. With [`SsmSettings::directed`] the speeds are the standard's directed ones along
/// the line between the pair's nearest axis points: the part's velocity towards the link
/// (never below the tracked floor) and the fastest velocity of either end of the link
/// towards the part over the next reaction and stopping time (a bound on every point of
/// the link, rotating or not). Moving away, `S_p` takes the negative `S_r` and `S_s`.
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
                            input
                                .link_velocities
                                .iter()
                                .filter_map(|vs| vs.get(l))
                                .map(|[va, vb]| va.dot(&u).max(vb.dot(&u)))
                                .fold(f64::NEG_INFINITY, f64::max)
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
