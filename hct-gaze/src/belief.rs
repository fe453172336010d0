//! The scheduler's uncertainty-aware human state: each keypart's cylinder (as a capsule) with
//! an isotropic position standard deviation that grows while the keypart is unobserved and
//! shrinks when it is observed.
//!
//! Motion model: a keypart moves at most at human speed (`sensors.md`: ISO 13855's 1.6 m/s
//! walking, 2.0 m/s for hand and arm), and its 1σ grows by `growth · speed · dt` per step, so
//! with the default `growth = 0.5` the worst-case travel is 2σ. An observation is fused as a
//! scalar Kalman update with the measurement's σ. A keypart never observed starts at the
//! workspace centre with `initial_sigma`, so it can never look safe.

use nalgebra::Point3;

use hct_core::body::{BodyModel, CylinderPose, Keypart};
use hct_core::geometry::Capsule;

use crate::error::{GazeError, Result};

/// Settings of the belief.
#[derive(Debug, Clone, Copy, PartialEq)]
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
        }
    }
}

impl BeliefSettings {
    /// Errors on non-positive or non-finite values.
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

    /// Grows every σ to `time` (no-op for a time in the past).
    pub fn predict(&mut self, time: f64) {
        let dt = time - self.time;
        if dt > 0.0 {
            for part in Keypart::ALL {
                let p = &mut self.parts[part.index()];
                p.sigma = self.settings.grown(part, p.sigma, dt);
            }
            self.time = time;
        }
    }

    /// Fuses one observation of `part` (its registered cylinder) at the belief's time.
    pub fn observe(&mut self, part: Keypart, cylinder: &CylinderPose) -> Result<()> {
        let (a, b) = axis_ends(cylinder, "observed cylinder")?;
        let s = &self.settings;
        let p = &mut self.parts[part.index()];
        let (s2, m2) = (p.sigma * p.sigma, s.measurement_sigma.powi(2));
        let k = s2 / (s2 + m2);
        let blend = |old: &Point3<f64>, new: &Point3<f64>| old + (new - old) * k;
        // A stale belief (or the initial sphere) is replaced outright.
        p.capsule = if k > 0.99 || p.last_seen.is_none() {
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
