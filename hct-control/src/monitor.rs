//! The safety monitor: how fast the arm may move, given where the person is sensed.

use hct_geom::shape::Capsule;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::person::PersonEstimate;
use crate::ssm::{protective_distance, speed_scale, SsmSettings, SsmTerms};

/// What a monitor sees in one cycle.
#[derive(Debug, Clone, Copy)]
pub struct MonitorInput<'a> {
    /// The arm's link envelopes in the world at its current state, unpadded.
    pub links: &'a [Capsule],
    /// The fastest any point of the arm moves at the planned speed (scale 1) over the next
    /// reaction and stopping time, m/s.
    pub arm_speed: f64,
    /// `T_s`: the time the arm takes to stop from the planned speed, seconds.
    pub stop_time: f64,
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
/// with its own padding (`Z_d`) and tracked speed (`v_h`).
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
        let s = &self.settings;
        let mut out = Assessment {
            speed_scale: 1.0,
            clearance: f64::INFINITY,
            binding: None,
            terms: SsmTerms::default(),
        };
        for (i, part) in input.person.parts.iter().enumerate() {
            let d = input.person.part_clearance(i, input.links, 0.0);
            out.clearance = out.clearance.min(d);
            let v_h = s.human_speed_of(part.velocity.map(|v| v.norm()));
            let k = speed_scale(s, d, v_h, input.arm_speed, input.stop_time);
            if k < out.speed_scale || (out.binding.is_none() && k < 1.0) {
                out.speed_scale = k;
                out.binding = Some(i);
                out.terms =
                    protective_distance(s, v_h, k * input.arm_speed, input.stop_time, part.padding);
            }
        }
        Ok(out)
    }
}
