//! Extension (issue 14): how far the person may lie outside each estimated keypart cylinder.
//!
//! A keypart's padding is the sum of two terms:
//!
//! * a **shape margin**, learned: the person is not made of cylinders (a chest is wider than
//!   the torso cylinder, a head is an egg), and where a keypart's cloud is seen its points
//!   show by how much. Each frame the `cloud_quantile` of the cloud's distances outside its
//!   registered cylinder is recorded; the margin is the `margin_quantile` of the last
//!   `window` records (a ring: bounded memory). Before any record, `default_margin`. Never
//!   less than `radius_margin` times the keypart's radius: what a cloud never shows (the back
//!   of a head, a neck, a chest wider than its cylinder seen edge-on) it cannot teach.
//! * this frame's **uncertainty**: for a keypart registered to its cloud, the largest
//!   disagreement between a fused keypoint of the keypart and the same keypoint of the
//!   tree (a misfit shows there first; the median of the head's and the torso's several
//!   keypoints, so one bad lift does not count as a misfit), plus `unseen_end` when its end
//!   keypoint was not fused or lies inside the torso deeper than the limb is thick (a limb
//!   whose hand or foot end nobody saw may point anywhere its cloud allows);
//!   for a keypart placed without registration (supplemented, too few points, absent),
//!   `unregistered`.
//!
//! The sum is clamped into `[floor, max]`. [`PaddingEstimator::update`] writes it into the
//! estimate's [`TreeEstimate::padding`]. A frame without an estimate reports the last one
//! held ([`PaddingEstimator::hold`]), its paddings grown at walking speed.

use std::collections::VecDeque;

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::hierarchy::{PartStatus, TreeEstimate};
use crate::body::{Keypart, Keypoint};
use crate::keyparts::labels::KeypartClouds;
use hct_geom::error::{HctError, Result};

/// Settings of [`PaddingEstimator`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PaddingSettings {
    /// The quantile of one frame's outside distances recorded, in `[0, 1]`.
    pub cloud_quantile: f64,
    /// The quantile over the recorded frames that is the margin, in `[0, 1]`.
    pub margin_quantile: f64,
    /// Frames recorded per keypart.
    pub window: usize,
    /// The margin before anything is recorded, metres.
    pub default_margin: f64,
    /// The least shape margin, as a fraction of the keypart's radius: where a cloud never
    /// shows the person's side (the back of a head, the neck between head and torso, a
    /// chest wider than the torso cylinder seen edge-on), the learned margin cannot know it.
    pub radius_margin: f64,
    /// Added when a keypart's end keypoint was not fused, metres.
    pub unseen_end: f64,
    /// The uncertainty of a keypart placed without registration, metres.
    pub unregistered: f64,
    /// Least padding, metres.
    pub floor: f64,
    /// Largest padding, metres.
    pub max: f64,
    /// How fast an unseen person may move, m/s: a held estimate's paddings grow by this per
    /// second since it was made (ISO 13855's walking speed, 1.6 m/s).
    pub person_speed: f64,
    /// Largest padding of a held estimate, metres.
    pub max_held: f64,
}

impl Default for PaddingSettings {
    fn default() -> Self {
        PaddingSettings {
            cloud_quantile: 0.9,
            margin_quantile: 0.5,
            window: 100,
            default_margin: 0.08,
            radius_margin: 0.8,
            unseen_end: 0.15,
            unregistered: 0.25,
            floor: 0.01,
            max: 0.6,
            person_speed: 1.6,
            max_held: 1.5,
        }
    }
}

impl PaddingSettings {
    /// Errors on a quantile outside `[0, 1]`, an empty window, or a negative, non-finite or
    /// misordered length.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, reason: String| Err(HctError::InvalidSetting { name, reason });
        for (name, q) in [
            ("padding.cloud_quantile", self.cloud_quantile),
            ("padding.margin_quantile", self.margin_quantile),
        ] {
            if !(0.0..=1.0).contains(&q) {
                return bad(name, format!("must be in [0, 1], got {q}"));
            }
        }
        if self.window == 0 {
            return bad("padding.window", "must be at least 1".to_owned());
        }
        for (name, v) in [
            ("padding.default_margin", self.default_margin),
            ("padding.radius_margin", self.radius_margin),
            ("padding.unseen_end", self.unseen_end),
            ("padding.unregistered", self.unregistered),
            ("padding.floor", self.floor),
            ("padding.max", self.max),
            ("padding.person_speed", self.person_speed),
            ("padding.max_held", self.max_held),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(name, format!("must be finite and >= 0, got {v}"));
            }
        }
        if self.floor > self.max {
            return bad(
                "padding.floor",
                format!("floor {} exceeds max {}", self.floor, self.max),
            );
        }
        Ok(())
    }
}

/// The keypart paddings of a stream of estimates (see the module docs).
#[derive(Debug, Clone)]
pub struct PaddingEstimator {
    settings: PaddingSettings,
    margins: Vec<VecDeque<f64>>,
}

/// The `q`-quantile (nearest rank) of `v`, reordered; `None` if empty.
fn quantile(v: &mut [f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    let (_, x, _) = v.select_nth_unstable_by(i, f64::total_cmp);
    Some(*x)
}

impl PaddingEstimator {
    /// An estimator with nothing recorded.
    pub fn new(settings: PaddingSettings) -> Result<Self> {
        settings.validate()?;
        Ok(PaddingEstimator {
            settings,
            margins: vec![VecDeque::with_capacity(settings.window); Keypart::COUNT],
        })
    }

    /// The current shape margin of `part`, metres.
    pub fn margin(&self, part: Keypart) -> f64 {
        let mut v: Vec<f64> = self.margins[part.index()].iter().copied().collect();
        quantile(&mut v, self.settings.margin_quantile).unwrap_or(self.settings.default_margin)
    }

    /// The estimate to report when a frame gives none (the torso could not be placed): the
    /// last estimate, made `age` seconds ago, with every padding grown by
    /// `person_speed · age` (at most `max_held`) and every keypart marked
    /// [`PartStatus::Absent`]. A person who is not seen is where they were, give or take how
    /// far they can have walked — never nowhere. Errors on a negative or non-finite age.
    pub fn hold(&self, last: &TreeEstimate, age: f64) -> Result<TreeEstimate> {
        if !(age.is_finite() && age >= 0.0) {
            return Err(HctError::InvalidSetting {
                name: "age",
                reason: format!("must be finite and >= 0, got {age}"),
            });
        }
        let mut held = last.clone();
        let grow = self.settings.person_speed * age;
        for (pad, part) in held.padding.iter_mut().zip(held.parts.iter_mut()) {
            *pad = (*pad + grow).min(self.settings.max_held.max(*pad));
            part.status = PartStatus::Absent;
        }
        Ok(held)
    }

    /// Records this frame's clouds against the estimate and sets `estimate.padding`.
    /// `clouds` are the clouds the estimate was registered to, `fused` the fused keypoints.
    pub fn update(
        &mut self,
        estimate: &mut TreeEstimate,
        clouds: &KeypartClouds,
        fused: &[Option<Point3<f64>>; Keypoint::COUNT],
    ) {
        let s = self.settings;
        for part in Keypart::ALL {
            let j = part.index();
            let registered = matches!(
                estimate.parts[j].status,
                PartStatus::Converged | PartStatus::IterationLimit
            );
            if registered {
                let cyl = &estimate.pose.cylinders[j];
                let mut outside: Vec<f64> = clouds
                    .get(part)
                    .iter()
                    .map(|p| cyl.signed_distance(p).max(0.0))
                    .collect();
                if let Some(m) = quantile(&mut outside, s.cloud_quantile) {
                    let ring = &mut self.margins[j];
                    if ring.len() == s.window {
                        ring.pop_front();
                    }
                    ring.push_back(m);
                }
            }
            let uncertainty = if registered {
                let mut d: Vec<f64> = part
                    .keypoints()
                    .iter()
                    .filter_map(|k| {
                        fused[k.index()].map(|p| (p - estimate.pose.keypoint(*k)).norm())
                    })
                    .collect();
                // A limb's two keypoints: the larger. The head's five and the torso's four:
                // the median, so one keypoint lifted onto the wall (which the refinement's
                // robust loss already discounted) does not pad the whole keypart.
                let disagreement = if d.len() > 2 {
                    quantile(&mut d, 0.5).unwrap_or(0.0)
                } else {
                    d.iter().copied().fold(0.0, f64::max)
                };
                // An end the cameras did not see, or one inside the torso deeper than the
                // limb is thick: bodies do not interpenetrate, so such an end was lifted onto
                // an occluder (an arm in front of a person seen from behind) and the limb
                // may be anywhere its reach allows.
                let torso = &estimate.pose.cylinders[Keypart::Torso.index()];
                let end_unseen = part.end_keypoint().is_some_and(|k| {
                    fused[k.index()].is_none()
                        || (part.depth() > 0
                            && torso.signed_distance(&estimate.pose.keypoint(k))
                                < -estimate.pose.cylinders[j].radius)
                });
                disagreement + if end_unseen { s.unseen_end } else { 0.0 }
            } else {
                s.unregistered
            };
            let margin = self
                .margin(part)
                .max(s.radius_margin * estimate.pose.cylinders[j].radius);
            estimate.padding[j] = (margin + uncertainty).clamp(s.floor, s.max);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::{BodyModel, BodyState};
    use crate::tree::hierarchy::{NodeStatus, PartOutcome};

    fn estimate() -> (TreeEstimate, KeypartClouds) {
        let model = BodyModel::default();
        let state = BodyState::default();
        let pose = model.forward_kinematics(&state).unwrap();
        let mut clouds = KeypartClouds::default();
        for part in Keypart::ALL {
            let c = pose.cylinder(part);
            let rot = c.axis_rotation();
            for i in 0..100 {
                let a = i as f64 * 0.7;
                let z = (i as f64 + 0.5) / 100.0 * c.length;
                let local = nalgebra::Vector3::new(c.radius * a.cos(), c.radius * a.sin(), z);
                clouds.clouds[part.index()].push(c.base + rot * local);
            }
        }
        let outcome = PartOutcome {
            status: PartStatus::Converged,
            rms: 0.0,
            points: 100,
            iterations: 3,
        };
        (
            TreeEstimate {
                state,
                pose,
                nodes: [NodeStatus::Observed; Keypart::COUNT],
                parts: [outcome; Keypart::COUNT],
                padding: [0.0; Keypart::COUNT],
            },
            clouds,
        )
    }

    #[test]
    fn an_exact_fit_gets_its_radius_margin_and_an_unseen_end_more() {
        let (mut est, clouds) = estimate();
        let settings = PaddingSettings::default();
        let mut p = PaddingEstimator::new(settings).unwrap();
        let mut fused = est.pose.keypoints.map(Some);
        fused[Keypoint::LeftWrist.index()] = None;
        p.update(&mut est, &clouds, &fused);
        for part in Keypart::ALL {
            let pad = est.padding[part.index()];
            // The cloud lies on the cylinder: the learned margin is 0, the radius floor rules.
            let floor =
                (settings.radius_margin * est.pose.cylinder(part).radius).max(settings.floor);
            let expected = if part == Keypart::LeftLowerArm {
                floor + settings.unseen_end
            } else {
                floor
            };
            assert!(
                (pad - expected).abs() < 1e-6,
                "{part:?} {pad} vs {expected}"
            );
        }
        // Without the radius floor an exact fit gets the least padding.
        let bare = PaddingSettings {
            radius_margin: 0.0,
            ..settings
        };
        let mut q = PaddingEstimator::new(bare).unwrap();
        q.update(&mut est, &clouds, &fused);
        assert!(est.padding[Keypart::Torso.index()] < settings.floor + 1e-6);
        // A keypart placed without registration is uncertain by `unregistered`.
        est.parts[Keypart::Head.index()].status = PartStatus::Supplemented;
        p.update(&mut est, &clouds, &fused);
        assert!(est.padding[Keypart::Head.index()] >= settings.unregistered);
    }

    #[test]
    fn a_held_estimate_grows_at_walking_speed_and_bad_input_is_an_error() {
        let (mut est, clouds) = estimate();
        let p = PaddingEstimator::new(PaddingSettings::default()).unwrap();
        est.padding = [0.05; Keypart::COUNT];
        let held = p.hold(&est, 0.25).unwrap();
        assert!(held
            .padding
            .iter()
            .all(|x| (x - (0.05 + 1.6 * 0.25)).abs() < 1e-12));
        assert!(held.parts.iter().all(|o| o.status == PartStatus::Absent));
        assert_eq!(held.pose, est.pose);
        let long = p.hold(&est, 100.0).unwrap();
        assert!(long.padding.iter().all(|x| (*x - 1.5).abs() < 1e-12));
        assert!(p.hold(&est, -1.0).is_err() && p.hold(&est, f64::NAN).is_err());
        let _ = clouds;
        for bad in [
            PaddingSettings {
                window: 0,
                ..PaddingSettings::default()
            },
            PaddingSettings {
                cloud_quantile: 1.5,
                ..PaddingSettings::default()
            },
            PaddingSettings {
                floor: 1.0,
                max: 0.5,
                ..PaddingSettings::default()
            },
            PaddingSettings {
                unseen_end: f64::NAN,
                ..PaddingSettings::default()
            },
        ] {
            assert!(PaddingEstimator::new(bad).is_err());
        }
    }
}
