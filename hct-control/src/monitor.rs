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
/// the line of least separation (the gradient of the pair's distance; the line between
/// their axes' nearest points only where that is not a unit vector): the part's velocity
/// towards the link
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
                // The direction in which the link approaches the part fastest: the gradient
                // of their distance (nearest surface points), not the line between the
                // axes' nearest points — the two differ for a part wider than it is long (a
                // hand or a head seen from its side: its rim is nearer than its axis says).
                let toward = if s.directed {
                    approach_direction(link, cyl, part.padding).or_else(|| {
                        let (sl, tp) = segment_segment_closest(&link.a, &link.b, &base, &end);
                        let (pl, pp) = (link.a + (link.b - link.a) * sl, base + (end - base) * tp);
                        let gap = pp - pl;
                        (gap.norm() > 1e-9).then(|| gap / gap.norm())
                    })
                } else {
                    None
                };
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

/// The unit direction in which translating `link` shrinks its distance to the padded `cyl`
/// fastest (minus the distance's gradient by central differences, 0.1 mm), `None` where the
/// gradient is not a unit vector (a tie between two nearest pairs, a non-finite distance).
fn approach_direction(
    link: &Capsule,
    cyl: &hct_geom::shape::Cylinder,
    padding: f64,
) -> Option<Vector3<f64>> {
    const H: f64 = 1e-4;
    let shifted = |e: Vector3<f64>| Capsule {
        a: link.a + e,
        b: link.b + e,
        radius: link.radius,
    };
    let mut g = Vector3::zeros();
    for k in 0..3 {
        let mut e = Vector3::zeros();
        e[k] = H;
        g[k] = (capsule_cylinder_distance(&shifted(e), cyl, padding)
            - capsule_cylinder_distance(&shifted(-e), cyl, padding))
            / (2.0 * H);
    }
    let n = g.norm();
    (n.is_finite() && n > 0.5).then(|| -g / n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use hct_geom::shape::Cylinder;
    use nalgebra::{Point3, Unit};

    #[test]
    fn a_wide_parts_rim_sets_the_approach_direction() {
        // A hand-like disk (radius 12 cm, 5 cm long, axis vertical) and a link beside and
        // above its rim: the nearest surface point is on the rim, the axes' nearest points
        // are straight across.
        let disk = Cylinder {
            base: Point3::new(0.0, 0.0, 0.0),
            axis: Unit::new_normalize(Vector3::z()),
            radius: 0.12,
            length: 0.05,
        };
        let link = Capsule {
            a: Point3::new(0.25, -0.2, 0.18),
            b: Point3::new(0.25, 0.2, 0.18),
            radius: 0.05,
        };
        let u = approach_direction(&link, &disk, 0.0).unwrap();
        // From the link's nearest axis point (0.25, 0, 0.18) to the rim's (0.12, 0, 0.05).
        let want = Vector3::new(-0.13, 0.0, -0.13).normalize();
        assert!(u.dot(&want) > 1.0 - 1e-6, "{u:?}");
        // A link moving towards the rim at 1 m/s along `want` closes the gap at 1 m/s; the
        // axes' line (towards the disk's centre) credits it with less (0.95 here; 3× less
        // in the property test's case that found this).
        let (sl, tp) = segment_segment_closest(&link.a, &link.b, &disk.base, &disk.end());
        let axes = (disk.base + (disk.end() - disk.base) * tp) - (link.a + (link.b - link.a) * sl);
        assert!(want.dot(&axes.normalize()) < 0.96);
    }
}
