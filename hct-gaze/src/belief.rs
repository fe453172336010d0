//! The scheduler's uncertainty-aware human state: each keypart's cylinder (as a capsule) with
//! an isotropic position standard deviation that grows while the keypart is unobserved and
//! shrinks when it is observed.
//!
//! Motion model: a keypart moves at most at human speed (`sensors.md`: ISO 13855's 1.6 m/s
//! walking, 2.0 m/s for hand and arm), and its 1σ grows by `growth · speed · dt` per step, so
//! with the default `growth = 0.5` the worst-case travel is 2σ. An observation is fused as a
//! scalar Kalman update with the measurement's σ. A keypart never observed starts at the
//! workspace centre with `initial_sigma`, so it can never look safe.
//!
//! Extension (issue 16): each keypart also has a velocity, the finite difference of its last
//! two observations (exponentially smoothed by `velocity_gain`, at most its speed bound;
//! after a gap longer than `coast` the gap's difference replaces it).
//! While unobserved its mean moves on at that velocity for up to `coast` seconds after it
//! was last seen, then stops (a person's motion does not stay constant for long);
//! [`HumanBelief::capsule_at`] gives the mean at a future time the same way, which the
//! scheduler's horizon and the risk use. On constant-velocity motion the prediction is
//! exact.

use nalgebra::{Point3, Vector3};

use hct_core::body::{BodyModel, CylinderPose, Keypart};
use hct_core::geometry::Capsule;

use crate::error::{GazeError, Result};

/// Settings of the belief.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BeliefSettings {
    /// σ of a keypart never observed, metres.
    pub initial_sigma: f64,
    /// σ never grows beyond this, metres.
    pub max_sigma: f64,
    /// σ of one observation (the tree's registration), metres.
    pub measurement_sigma: f64,
    /// 1σ growth as a fraction of the worst-case travel.
    pub growth: f64,
    /// Speed bound of torso, head and legs, m/s (ISO 13855 walking).
    pub body_speed: f64,
    /// Speed bound of the arms, m/s (ISO 13855 hand/arm reach).
    pub arm_speed: f64,
    /// How long after its last observation an unobserved keypart's mean keeps moving at its
    /// velocity, seconds (0: means never move unobserved).
    pub coast: f64,
    /// Weight of the newest finite difference in the velocity, in `(0, 1]` (1: the last
    /// difference alone).
    pub velocity_gain: f64,
}

impl Default for BeliefSettings {
    fn default() -> Self {
        BeliefSettings {
            initial_sigma: 1.0,
            max_sigma: 2.0,
            measurement_sigma: 0.03,
            growth: 0.5,
            body_speed: 1.6,
            arm_speed: 2.0,
            coast: 0.5,
            velocity_gain: 0.6,
        }
    }
}

impl BeliefSettings {
    /// Errors on non-positive or non-finite values (`coast` may be 0; `velocity_gain` must
    /// lie in `(0, 1]`).
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("initial_sigma", self.initial_sigma),
            ("max_sigma", self.max_sigma),
            ("measurement_sigma", self.measurement_sigma),
            ("growth", self.growth),
            ("body_speed", self.body_speed),
            ("arm_speed", self.arm_speed),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(GazeError::InvalidSetting {
                    name,
                    reason: format!("must be finite and > 0, got {v}"),
                });
            }
        }
        if !(self.coast.is_finite() && self.coast >= 0.0) {
            return Err(GazeError::InvalidSetting {
                name: "coast",
                reason: format!("must be finite and >= 0, got {}", self.coast),
            });
        }
        if !(self.velocity_gain > 0.0 && self.velocity_gain <= 1.0) {
            return Err(GazeError::InvalidSetting {
                name: "velocity_gain",
                reason: format!("must be in (0, 1], got {}", self.velocity_gain),
            });
        }
        if self.initial_sigma > self.max_sigma {
            return Err(GazeError::InvalidSetting {
                name: "initial_sigma",
                reason: "must not exceed max_sigma".into(),
            });
        }
        Ok(())
    }

    /// The speed bound of one keypart.
    pub fn speed(&self, part: Keypart) -> f64 {
        match part {
            Keypart::LeftUpperArm
            | Keypart::LeftLowerArm
            | Keypart::RightUpperArm
            | Keypart::RightLowerArm => self.arm_speed,
            _ => self.body_speed,
        }
    }

    /// σ after `dt` seconds unobserved.
    pub fn grown(&self, part: Keypart, sigma: f64, dt: f64) -> f64 {
        (sigma + self.growth * self.speed(part) * dt.max(0.0)).min(self.max_sigma)
    }

    /// σ after an observation.
    pub fn observed(&self, sigma: f64) -> f64 {
        let (s2, m2) = (sigma * sigma, self.measurement_sigma.powi(2));
        (s2 * m2 / (s2 + m2)).sqrt()
    }
}

/// The ends of `cylinder`'s axis; errors naming `what` unless they and the radius are
/// finite.
fn axis_ends(cylinder: &CylinderPose, what: &'static str) -> Result<(Point3<f64>, Point3<f64>)> {
    let (a, b) = (cylinder.base, cylinder.end());
    if !(a.iter().chain(b.iter()).all(|x| x.is_finite()) && cylinder.radius.is_finite()) {
        return Err(GazeError::NonFinite { what });
    }
    Ok((a, b))
}

/// One keypart's belief.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartBelief {
    /// Mean capsule (the keypart's cylinder axis and radius).
    pub capsule: Capsule,
    /// Isotropic position σ, metres.
    pub sigma: f64,
    /// When it was last observed (`None`: never).
    pub last_seen: Option<f64>,
    /// Velocity of the mean, m/s (zero until observed twice).
    pub velocity: Vector3<f64>,
    /// The capsule's middle at its last observation (the velocity's finite difference).
    pub seen_at: Option<Point3<f64>>,
    /// How many finite differences the velocity holds (0: none yet).
    pub velocity_samples: usize,
}

impl PartBelief {
    /// How long the mean moves on from `from` to `to` (seconds): the part of that interval
    /// that lies within `coast` of the last observation.
    fn coasting(&self, coast: f64, from: f64, to: f64) -> f64 {
        match self.last_seen {
            Some(seen) => ((seen + coast).min(to) - from).max(0.0),
            None => 0.0,
        }
    }
}

/// The whole body's belief.
#[derive(Debug, Clone, PartialEq)]
pub struct HumanBelief {
    parts: [PartBelief; Keypart::COUNT],
    time: f64,
    settings: BeliefSettings,
}

impl HumanBelief {
    /// Nothing observed yet: every keypart a sphere of its cylinder's size at `centre`
    /// (the workspace centre) with `initial_sigma`.
    pub fn new(
        centre: Point3<f64>,
        model: &BodyModel,
        time: f64,
        settings: BeliefSettings,
    ) -> Result<Self> {
        settings.validate()?;
        if !centre.iter().all(|x| x.is_finite()) || !time.is_finite() {
            return Err(GazeError::NonFinite {
                what: "belief centre or time",
            });
        }
        let parts = std::array::from_fn(|j| {
            let d = model.parts[j];
            PartBelief {
                capsule: Capsule {
                    a: centre,
                    b: centre,
                    radius: d.radius + 0.5 * d.length,
                },
                sigma: settings.initial_sigma,
                last_seen: None,
                velocity: Vector3::zeros(),
                seen_at: None,
                velocity_samples: 0,
            }
        });
        Ok(HumanBelief {
            parts,
            time,
            settings,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &BeliefSettings {
        &self.settings
    }

    /// The belief's time.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// One keypart.
    pub fn part(&self, part: Keypart) -> &PartBelief {
        &self.parts[part.index()]
    }

    /// All keyparts, in [`Keypart::index`] order.
    pub fn parts(&self) -> &[PartBelief; Keypart::COUNT] {
        &self.parts
    }

    /// Grows every σ to `time` and moves every mean on at its velocity while it coasts
    /// (no-op for a time in the past).
    pub fn predict(&mut self, time: f64) {
        let dt = time - self.time;
        if dt > 0.0 {
            for part in Keypart::ALL {
                let p = &mut self.parts[part.index()];
                let shift = p.velocity * p.coasting(self.settings.coast, self.time, time);
                p.capsule.a += shift;
                p.capsule.b += shift;
                p.sigma = self.settings.grown(part, p.sigma, dt);
            }
            self.time = time;
        }
    }

    /// The mean capsule of `part` at `time` (at or after the belief's time: moved on at its
    /// velocity while it coasts; an earlier time gives the current mean).
    pub fn capsule_at(&self, part: Keypart, time: f64) -> Capsule {
        let p = &self.parts[part.index()];
        let shift = p.velocity * p.coasting(self.settings.coast, self.time, time.max(self.time));
        Capsule {
            a: p.capsule.a + shift,
            b: p.capsule.b + shift,
            radius: p.capsule.radius,
        }
    }

    /// Fuses one observation of `part` (its registered cylinder) at the belief's time.
    pub fn observe(&mut self, part: Keypart, cylinder: &CylinderPose) -> Result<()> {
        let (a, b) = axis_ends(cylinder, "observed cylinder")?;
        let s = &self.settings;
        let p = &mut self.parts[part.index()];
        // The velocity: the finite difference of the last two observations, smoothed.
        let middle = nalgebra::center(&a, &b);
        // After a gap longer than the coast the old velocity says nothing of now: the
        // difference over the gap replaces it.
        if p.last_seen.is_some_and(|seen| self.time - seen > s.coast) {
            p.velocity_samples = 0;
        }
        let first_velocity = p.velocity_samples == 0;
        if let (Some(seen), Some(at)) = (p.last_seen, p.seen_at) {
            let dt = self.time - seen;
            if dt > 1e-9 {
                let measured = (middle - at) / dt;
                let v = if first_velocity {
                    measured
                } else {
                    p.velocity + (measured - p.velocity) * s.velocity_gain
                };
                let bound = s.speed(part);
                p.velocity = if v.norm() > bound {
                    v * (bound / v.norm())
                } else {
                    v
                };
                p.velocity_samples += 1;
            }
        }
        let (s2, m2) = (p.sigma * p.sigma, s.measurement_sigma.powi(2));
        let k = s2 / (s2 + m2);
        let blend = |old: &Point3<f64>, new: &Point3<f64>| old + (new - old) * k;
        // A stale belief (or the initial sphere), or a mean predicted before the velocity
        // was known, is replaced outright.
        let fresh = first_velocity && p.velocity_samples > 0;
        p.capsule = if k > 0.99 || p.last_seen.is_none() || fresh {
            Capsule {
                a,
                b,
                radius: cylinder.radius,
            }
        } else {
            Capsule {
                a: blend(&p.capsule.a, &a),
                b: blend(&p.capsule.b, &b),
                radius: cylinder.radius,
            }
        };
        p.sigma = s.observed(p.sigma);
        p.seen_at = Some(middle);
        p.last_seen = Some(self.time);
        Ok(())
    }

    /// Moves the mean of `part` to `cylinder` without observing it: σ and `last_seen` stay.
    /// The tree places a keypart it could not register (supplemented from its parent, or
    /// held at its last orientation while the torso moves on); that placement, which
    /// carries the part along with what was seen, is a better mean than where the part was
    /// last observed, and σ keeps growing as for any unobserved part. Errors on a
    /// non-finite cylinder.
    pub fn place(&mut self, part: Keypart, cylinder: &CylinderPose) -> Result<()> {
        let (a, b) = axis_ends(cylinder, "placed cylinder")?;
        self.parts[part.index()].capsule = Capsule {
            a,
            b,
            radius: cylinder.radius,
        };
        Ok(())
    }

    /// The usual per-frame update: predict to `time`, then observe every keypart flagged in
    /// `observed` from `cylinders` (a tree estimate's) and [`place`](Self::place) the others
    /// there (supplemented keyparts are not observations, but the tree's placement moves
    /// their means).
    pub fn update(
        &mut self,
        time: f64,
        cylinders: Option<&[CylinderPose; Keypart::COUNT]>,
        observed: &[bool; Keypart::COUNT],
    ) -> Result<()> {
        self.predict(time);
        if let Some(c) = cylinders {
            for part in Keypart::ALL {
                if observed[part.index()] {
                    self.observe(part, &c[part.index()])?;
                } else {
                    self.place(part, &c[part.index()])?;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A keypart moving at a constant velocity below its speed bound, observed every
    /// 0.1 s: from the second observation the velocity is exact, and unobserved its mean
    /// is where the part is for `coast` seconds after it was last seen, then stops.
    #[test]
    fn the_motion_model_is_exact_on_constant_velocity_motion() {
        let model = BodyModel::default();
        let pose = model
            .forward_kinematics(&hct_core::body::BodyState::default())
            .unwrap();
        let v = Vector3::new(0.7, -0.4, 0.1);
        let at = |t: f64| {
            let mut c = pose.cylinders;
            for cyl in &mut c {
                cyl.base += v * t;
            }
            c
        };
        let mut b =
            HumanBelief::new(Point3::new(1.0, 0.0, 1.0), &model, 0.0, Default::default()).unwrap();
        for k in 0..5 {
            let t = 0.1 * k as f64;
            b.update(t, Some(&at(t)), &[true; Keypart::COUNT]).unwrap();
        }
        let coast = b.settings().coast;
        for part in Keypart::ALL {
            let p = b.part(part);
            assert!((p.velocity - v).norm() < 1e-9, "{part:?}");
            for dt in [0.05, 0.2, coast] {
                let c = b.capsule_at(part, 0.4 + dt);
                let truth = at(0.4 + dt)[part.index()];
                assert!((c.a - truth.base).norm() < 1e-9 && (c.b - truth.end()).norm() < 1e-9);
            }
            // Past the coast it stops where the coast ended.
            let stopped = b.capsule_at(part, 0.4 + coast + 1.0);
            assert!((stopped.a - at(0.4 + coast)[part.index()].base).norm() < 1e-9);
        }
        // Predicting moves the means the same way.
        let mut unseen = b.clone();
        unseen.predict(0.6);
        let c = unseen.part(Keypart::Head).capsule;
        assert!((c.a - at(0.6)[Keypart::Head.index()].base).norm() < 1e-9);
        // The velocity never exceeds the part's speed bound.
        let mut fast = HumanBelief::new(Point3::origin(), &model, 0.0, Default::default()).unwrap();
        let jump = |t: f64| {
            let mut c = pose.cylinders;
            for cyl in &mut c {
                cyl.base += Vector3::new(10.0 * t, 0.0, 0.0);
            }
            c
        };
        fast.update(0.0, Some(&jump(0.0)), &[true; Keypart::COUNT])
            .unwrap();
        fast.update(0.1, Some(&jump(0.1)), &[true; Keypart::COUNT])
            .unwrap();
        let torso = fast.part(Keypart::Torso).velocity.norm();
        assert!((torso - fast.settings().body_speed).abs() < 1e-9, "{torso}");
        let bad = BeliefSettings {
            velocity_gain: 0.0,
            ..Default::default()
        };
        assert!(HumanBelief::new(Point3::origin(), &model, 0.0, bad).is_err());
    }

    #[test]
    fn sigma_grows_unobserved_and_shrinks_when_observed() {
        let model = BodyModel::default();
        let mut b =
            HumanBelief::new(Point3::new(1.0, 0.0, 1.0), &model, 0.0, Default::default()).unwrap();
        assert_eq!(b.part(Keypart::Torso).sigma, 1.0);
        let pose = model
            .forward_kinematics(&hct_core::body::BodyState::default())
            .unwrap();
        b.update(0.1, Some(&pose.cylinders), &[true; Keypart::COUNT])
            .unwrap();
        let s = b.part(Keypart::Torso).sigma;
        assert!(s < 0.031, "{s}");
        b.predict(1.1);
        let arm = b.part(Keypart::LeftLowerArm).sigma;
        let torso = b.part(Keypart::Torso).sigma;
        assert!((torso - (s + 0.5 * 1.6)).abs() < 1e-9);
        assert!(arm > torso);
        b.predict(100.0);
        assert_eq!(b.part(Keypart::Torso).sigma, 2.0);
        // An unobserved keypart placed by the tree: its mean moves there, σ stays.
        let mut moved = pose.cylinders;
        moved[Keypart::Head.index()].base += nalgebra::Vector3::new(0.1, 0.0, 0.05);
        let mut seen = [true; Keypart::COUNT];
        seen[Keypart::Head.index()] = false;
        b.update(100.1, Some(&moved), &seen).unwrap();
        let head = b.part(Keypart::Head);
        assert_eq!(head.capsule.a, moved[Keypart::Head.index()].base);
        assert_eq!(head.sigma, 2.0);
        assert_eq!(head.last_seen, Some(0.1));
        let mut bad_cylinder = moved[Keypart::Head.index()];
        bad_cylinder.base.x = f64::NAN;
        assert!(b.place(Keypart::Head, &bad_cylinder).is_err());
        let bad = BeliefSettings {
            growth: 0.0,
            ..Default::default()
        };
        assert!(HumanBelief::new(Point3::origin(), &model, 0.0, bad).is_err());
    }
}
