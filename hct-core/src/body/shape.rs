//! Extension (issue 14): a person-specific body model, estimated online from the fused
//! keypoints.
//!
//! The paper fits every person with one predefined model; a 1.55 m person fitted with a
//! 1.75 m model has every limb 11 % too long, so the tree cannot meet its own keypoints. Each
//! frame, [`BodyShapeEstimator::observe`] measures the segments its fused keypoints span —
//! upper arm (shoulder–elbow), forearm (elbow–wrist), thigh (hip–knee), shank (knee–ankle),
//! shoulder and hip width, torso (shoulder midpoint to hip midpoint) — left and right pooled.
//! [`BodyShapeEstimator::model`] is the anthropometric model ([`BodyModel::for_height`]) of
//! the height the pooled measurements imply (the median over every sample of every segment,
//! each divided by its fraction of body height), with each segment that has at least
//! `min_samples` measurements set to its own median, kept within ±`max_deviation` of its
//! height-scaled length (people differ in proportion, not beyond that). Radii scale with the
//! height. Each segment keeps its last `window` samples (a ring: memory stays bounded for
//! days of frames); medians make single bad lifts harmless.
//!
//! A keypoint that nobody sees cleanly is lifted onto whatever hides it: the hips of a
//! person leaning over a table land on the front of the belly, 60–120 mm higher and
//! nearer the cameras, for as long as the lean lasts — a bias the median cannot remove.
//! [`BodyShapeEstimator::observe_confident`] therefore measures only keypoints whose cameras
//! were confident: the mean confidence of the cameras that placed it (Eq. 10's `c*_k`
//! without its effectiveness factor, so that one camera and three are judged alike) at least
//! `min_confidence` (a detector is unsure of what it does not see).

use std::collections::VecDeque;

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::model::{BodyModel, Keypart, Keypoint};
use hct_geom::error::{HctError, Result};

/// Settings of [`BodyShapeEstimator`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShapeSettings {
    /// Samples kept per segment.
    pub window: usize,
    /// A segment takes its own median from this many samples on; fewer, the height's.
    pub min_samples: usize,
    /// A segment's own length stays within this fraction of its height-scaled length.
    pub max_deviation: f64,
    /// Heights outside this range (metres) are clamped into it.
    pub height_range: (f64, f64),
    /// [`BodyShapeEstimator::observe_confident`] measures only keypoints whose cameras'
    /// mean confidence is at least this, in `[0, 1]`.
    #[serde(default = "default_min_confidence")]
    pub min_confidence: f64,
}

fn default_min_confidence() -> f64 {
    0.75
}

impl Default for ShapeSettings {
    fn default() -> Self {
        ShapeSettings {
            window: 300,
            min_samples: 15,
            max_deviation: 0.15,
            height_range: (1.4, 2.1),
            min_confidence: default_min_confidence(),
        }
    }
}

impl ShapeSettings {
    /// Errors unless the window holds at least one sample, `min_samples ≤ window`, the
    /// deviation is in `[0, 1)`, the confidence in `[0, 1]` and the height range is ordered
    /// within `[1.0, 2.5]` m.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, reason: String| Err(HctError::InvalidSetting { name, reason });
        if self.window == 0 || self.min_samples > self.window {
            return bad(
                "shape.window",
                format!(
                    "need 0 < min_samples ({}) <= window ({})",
                    self.min_samples, self.window
                ),
            );
        }
        if !(0.0..1.0).contains(&self.max_deviation) {
            return bad(
                "shape.max_deviation",
                format!("must be in [0, 1), got {}", self.max_deviation),
            );
        }
        if !(0.0..=1.0).contains(&self.min_confidence) {
            return bad(
                "shape.min_confidence",
                format!("must be in [0, 1], got {}", self.min_confidence),
            );
        }
        let (lo, hi) = self.height_range;
        if !(1.0 <= lo && lo <= hi && hi <= 2.5) {
            return bad(
                "shape.height_range",
                format!("must be ordered within [1.0, 2.5] m, got ({lo}, {hi})"),
            );
        }
        Ok(())
    }
}

/// A measured segment: name, keypoint pairs (pooled), fraction of body height.
type Segment = (&'static str, &'static [(Keypoint, Keypoint)], f64);

/// The measured segments, with their fractions of body height as [`BodyModel::for_height`]
/// uses them.
const SEGMENTS: [Segment; 6] = {
    use Keypoint::*;
    [
        (
            "upper_arm",
            &[(LeftShoulder, LeftElbow), (RightShoulder, RightElbow)],
            0.186,
        ),
        (
            "lower_arm",
            &[(LeftElbow, LeftWrist), (RightElbow, RightWrist)],
            0.146,
        ),
        (
            "upper_leg",
            &[(LeftHip, LeftKnee), (RightHip, RightKnee)],
            0.245,
        ),
        (
            "lower_leg",
            &[(LeftKnee, LeftAnkle), (RightKnee, RightAnkle)],
            0.246,
        ),
        ("shoulder_width", &[(LeftShoulder, RightShoulder)], 0.259),
        ("hip_width", &[(LeftHip, RightHip)], 0.191),
    ]
};

/// The torso length's fraction of body height (shoulder line to hip joints).
const TORSO_FRACTION: f64 = 0.288;

/// Online estimate of the person's body model from fused keypoints.
#[derive(Debug, Clone)]
pub struct BodyShapeEstimator {
    settings: ShapeSettings,
    /// Per segment (the six of `SEGMENTS`, then the torso), its last samples, metres.
    samples: Vec<VecDeque<f64>>,
}

impl BodyShapeEstimator {
    /// An estimator with no samples (its model is the 1.75 m default until it has some).
    pub fn new(settings: ShapeSettings) -> Result<Self> {
        settings.validate()?;
        Ok(BodyShapeEstimator {
            settings,
            samples: vec![VecDeque::with_capacity(settings.window); SEGMENTS.len() + 1],
        })
    }

    /// Forgets every sample (a new person).
    pub fn reset(&mut self) {
        self.samples.iter_mut().for_each(VecDeque::clear);
    }

    fn push(&mut self, i: usize, v: f64) {
        let ring = &mut self.samples[i];
        if ring.len() == self.settings.window {
            ring.pop_front();
        }
        ring.push_back(v);
    }

    /// Adds the segments this frame's fused keypoints span. Non-finite points are ignored.
    pub fn observe(&mut self, fused: &[Option<Point3<f64>>; Keypoint::COUNT]) {
        let at = |k: Keypoint| fused[k.index()].filter(|p| p.coords.iter().all(|c| c.is_finite()));
        for (i, (_, pairs, _)) in SEGMENTS.iter().enumerate() {
            for &(a, b) in pairs.iter() {
                if let (Some(a), Some(b)) = (at(a), at(b)) {
                    self.push(i, (a - b).norm());
                }
            }
        }
        use Keypoint::*;
        if let (Some(ls), Some(rs), Some(lh), Some(rh)) = (
            at(LeftShoulder),
            at(RightShoulder),
            at(LeftHip),
            at(RightHip),
        ) {
            let top = nalgebra::center(&ls, &rs);
            let bottom = nalgebra::center(&lh, &rh);
            self.push(SEGMENTS.len(), (top - bottom).norm());
        }
    }

    /// [`observe`](Self::observe) with only the keypoints whose cameras were confident:
    /// each keypoint's position with its cameras' mean confidence (for a fused keypoint,
    /// `FusedKeypoint::view_confidence` in `keypoints::fusion`), measured where that is at
    /// least `min_confidence` (see the module docs).
    pub fn observe_confident(&mut self, keypoints: &[Option<(Point3<f64>, f64)>; Keypoint::COUNT]) {
        let c = self.settings.min_confidence;
        let confident = keypoints.map(|k| k.filter(|(_, conf)| *conf >= c).map(|(p, _)| p));
        self.observe(&confident);
    }

    /// Samples held per segment (the six limb and width segments, then the torso).
    pub fn sample_counts(&self) -> Vec<usize> {
        self.samples.iter().map(VecDeque::len).collect()
    }

    /// The body height the samples imply, metres (`None` without samples).
    pub fn height(&self) -> Option<f64> {
        let fractions = SEGMENTS
            .iter()
            .map(|s| s.2)
            .chain(std::iter::once(TORSO_FRACTION));
        let mut h: Vec<f64> = self
            .samples
            .iter()
            .zip(fractions)
            .flat_map(|(ring, f)| ring.iter().map(move |v| v / f))
            .collect();
        let (lo, hi) = self.settings.height_range;
        median(&mut h).map(|m| m.clamp(lo, hi))
    }

    /// The person's model: the height's anthropometric model with each well-measured
    /// segment at its own median length (see the module docs).
    pub fn model(&self) -> BodyModel {
        let Some(height) = self.height() else {
            return BodyModel::default();
        };
        // `height` is clamped into `height_range` ⊂ [1.0, 2.5] by `validate`.
        let mut model = BodyModel::for_height(height).unwrap_or_default();
        let dev = self.settings.max_deviation;
        let own = |i: usize, scaled: f64| -> f64 {
            let mut v: Vec<f64> = self.samples[i].iter().copied().collect();
            if v.len() < self.settings.min_samples {
                return scaled;
            }
            median(&mut v).map_or(scaled, |m| {
                m.clamp(scaled * (1.0 - dev), scaled * (1.0 + dev))
            })
        };
        use Keypart::*;
        let ua = own(0, model.part(LeftUpperArm).length);
        let la = own(1, model.part(LeftLowerArm).length);
        let ul = own(2, model.part(LeftUpperLeg).length);
        let ll = own(3, model.part(LeftLowerLeg).length);
        for (parts, len) in [
            ([LeftUpperArm, RightUpperArm], ua),
            ([LeftLowerArm, RightLowerArm], la),
            ([LeftUpperLeg, RightUpperLeg], ul),
            ([LeftLowerLeg, RightLowerLeg], ll),
        ] {
            for p in parts {
                model.parts[p.index()].length = len;
            }
        }
        model.shoulder_half_width = 0.5 * own(4, 2.0 * model.shoulder_half_width);
        model.hip_half_width = 0.5 * own(5, 2.0 * model.hip_half_width);
        model.parts[Torso.index()].length = own(SEGMENTS.len(), model.part(Torso).length);
        model
    }
}

/// The median of `v` (reordered; `None` if empty).
fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
    Some(*m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::BodyState;

    #[test]
    fn recovers_the_model_of_a_person_from_exact_keypoints() {
        for h in [1.55, 1.75, 1.95] {
            let truth = BodyModel::for_height(h).unwrap();
            let pose = truth.forward_kinematics(&BodyState::default()).unwrap();
            let fused = pose.keypoints.map(Some);
            let mut est = BodyShapeEstimator::new(ShapeSettings::default()).unwrap();
            for _ in 0..20 {
                est.observe(&fused);
            }
            assert!((est.height().unwrap() - h).abs() < 1e-9, "height {h}");
            let m = est.model();
            for p in Keypart::ALL {
                assert!((m.part(p).length - truth.part(p).length).abs() < 1e-9);
            }
            assert!((m.shoulder_half_width - truth.shoulder_half_width).abs() < 1e-9);
            assert!((m.hip_half_width - truth.hip_half_width).abs() < 1e-9);
        }
    }

    #[test]
    fn keypoints_the_cameras_were_unsure_of_are_not_measured() {
        let truth = BodyModel::for_height(1.85).unwrap();
        let pose = truth.forward_kinematics(&BodyState::default()).unwrap();
        let mut est = BodyShapeEstimator::new(ShapeSettings::default()).unwrap();
        for i in 0..60 {
            // Cameras sure of what they see (0.86): measured.
            let mut fused = pose.keypoints.map(|p| Some((p, 0.86)));
            // Every other frame the hips are an occluded guess lifted onto the belly,
            // 100 mm higher and nearer: a torso 20 % short, always, if it were measured.
            if i % 2 == 0 {
                for k in [Keypoint::LeftHip, Keypoint::RightHip] {
                    fused[k.index()] = Some((
                        pose.keypoint(k) + nalgebra::Vector3::new(-0.1, 0.0, 0.1),
                        0.55,
                    ));
                }
            }
            est.observe_confident(&fused);
        }
        let m = est.model();
        let torso = |m: &BodyModel| m.part(Keypart::Torso).length;
        assert!((torso(&m) - torso(&truth)).abs() < 1e-9, "{}", torso(&m));
        assert!((est.height().unwrap() - 1.85).abs() < 1e-9);
        // The same stream measured without the gate puts the torso where the guesses are.
        let mut all = BodyShapeEstimator::new(ShapeSettings {
            min_confidence: 0.0,
            ..ShapeSettings::default()
        })
        .unwrap();
        for _ in 0..31 {
            let mut fused = pose.keypoints.map(Some);
            for k in [Keypoint::LeftHip, Keypoint::RightHip] {
                fused[k.index()] = Some(pose.keypoint(k) + nalgebra::Vector3::new(-0.1, 0.0, 0.1));
            }
            all.observe(&fused);
        }
        assert!(torso(&all.model()) < torso(&truth) - 0.05);
        assert!(BodyShapeEstimator::new(ShapeSettings {
            min_confidence: 1.5,
            ..ShapeSettings::default()
        })
        .is_err());
    }

    #[test]
    fn outliers_and_gaps_do_not_move_it_and_memory_is_bounded() {
        let truth = BodyModel::for_height(1.6).unwrap();
        let pose = truth.forward_kinematics(&BodyState::default()).unwrap();
        let settings = ShapeSettings {
            window: 50,
            ..ShapeSettings::default()
        };
        let mut est = BodyShapeEstimator::new(settings).unwrap();
        assert_eq!(est.model(), BodyModel::default(), "no samples: the default");
        for i in 0..500 {
            let mut fused = pose.keypoints.map(Some);
            if i % 5 == 0 {
                // A wrist lifted onto the wall, an ankle never seen, a NaN.
                fused[Keypoint::LeftWrist.index()] = Some(Point3::new(5.0, 5.0, 5.0));
                fused[Keypoint::LeftEar.index()] = Some(Point3::new(f64::NAN, 0.0, 0.0));
            }
            fused[Keypoint::LeftAnkle.index()] = None;
            fused[Keypoint::RightAnkle.index()] = None;
            est.observe(&fused);
        }
        assert!(est.sample_counts().iter().all(|&n| n <= 50));
        let m = est.model();
        assert!(
            (m.part(Keypart::LeftLowerArm).length - truth.part(Keypart::LeftLowerArm).length).abs()
                < 1e-9
        );
        // The shank was never measured: it takes the height's length.
        assert!(
            (m.part(Keypart::LeftLowerLeg).length - truth.part(Keypart::LeftLowerLeg).length).abs()
                < 1e-9
        );
        assert!(BodyShapeEstimator::new(ShapeSettings {
            window: 0,
            ..ShapeSettings::default()
        })
        .is_err());
        assert!(BodyShapeEstimator::new(ShapeSettings {
            max_deviation: 1.5,
            ..ShapeSettings::default()
        })
        .is_err());
    }
}
