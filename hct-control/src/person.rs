//! The sensed person as the controller sees it.

use hct_geom::query::capsule_cylinder_distance;
use hct_geom::shape::{Capsule, Cylinder};
use nalgebra::Vector3;

use crate::error::{invalid, Result};

/// One keypart of the estimate (hands and feet are parts too).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PersonPart {
    /// Its cylinder in the world.
    pub cylinder: Cylinder,
    /// Its uncertainty as a distance (the estimate's padding, ISO/TS 15066's `Z_d`), metres.
    pub padding: f64,
    /// Its velocity, m/s (`None`: not tracked, the monitor assumes ISO 13855's speed).
    pub velocity: Option<Vector3<f64>>,
}

/// The person at one time: all parts the perception placed (none: nobody seen).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PersonEstimate {
    /// Capture time of the frame it came from, seconds.
    pub time: f64,
    /// The parts.
    pub parts: Vec<PersonPart>,
}

impl PersonEstimate {
    /// Errors unless every cylinder, padding and velocity is finite, radii and lengths are
    /// ≥ 0 and paddings ≥ 0.
    pub fn validate(&self) -> Result<()> {
        if !self.time.is_finite() {
            return invalid("person.time", "must be finite");
        }
        for (i, p) in self.parts.iter().enumerate() {
            let c = &p.cylinder;
            let ok = c.base.coords.iter().all(|x| x.is_finite())
                && c.axis.iter().all(|x| x.is_finite())
                && c.radius.is_finite()
                && c.radius >= 0.0
                && c.length.is_finite()
                && c.length >= 0.0
                && p.padding.is_finite()
                && p.padding >= 0.0
                && p.velocity.is_none_or(|v| v.iter().all(|x| x.is_finite()));
            if !ok {
                return invalid(
                    &format!("person.parts[{i}]"),
                    "needs a finite cylinder (radius, length >= 0), padding >= 0 and a finite velocity",
                );
            }
        }
        Ok(())
    }

    /// The least distance from any of `links` to part `i`'s padded surface, less `grow`.
    pub fn part_clearance(&self, i: usize, links: &[Capsule], grow: f64) -> f64 {
        let p = &self.parts[i];
        links
            .iter()
            .map(|l| capsule_cylinder_distance(l, &p.cylinder, p.padding + grow))
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether part `i`, moved by `shift` (where it is predicted to be) and grown by `grow`,
    /// keeps clear of every one of `links` ([`part_clearance`](Self::part_clearance) of the
    /// moved part ≥ 0), deciding with the closed-form distance to
    /// the capsule that contains the grown part wherever that suffices and with the exact
    /// cylinder distance only near it.
    pub(crate) fn part_clear_of(
        &self,
        i: usize,
        links: &[Capsule],
        shift: &Vector3<f64>,
        grow: f64,
    ) -> bool {
        let p = &self.parts[i];
        let cylinder = Cylinder {
            base: p.cylinder.base + shift,
            ..p.cylinder
        };
        let pad = p.padding + grow;
        let hull = Capsule {
            a: cylinder.base,
            b: cylinder.end(),
            radius: (cylinder.radius + pad).max(0.0),
        };
        links.iter().all(|l| {
            l.distance(&hull) >= 0.0 || capsule_cylinder_distance(l, &cylinder, pad) >= 0.0
        })
    }

    /// Each part as a capsule containing its cylinder grown by its padding (a planner's
    /// obstacle).
    pub fn capsules(&self) -> Vec<Capsule> {
        self.parts
            .iter()
            .map(|p| {
                let c = &p.cylinder;
                Capsule {
                    a: c.base,
                    b: c.end(),
                    radius: c.radius + p.padding,
                }
            })
            .collect()
    }
}
