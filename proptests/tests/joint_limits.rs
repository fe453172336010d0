//! Extension (issue 14): joint angles for a direction within the tree's joint limits
//! (`BodyJointLimits::angles_for_direction`, `fit_direction`) against their definition.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::{joint_rotation, Keypart};
use hct_core::tree::BodyJointLimits;
use nalgebra::{UnitQuaternion, Vector3};
use proptest::prelude::*;

/// A keypart's rest direction: +z for the head, −z for a limb.
fn rest(part: Keypart) -> Vector3<f64> {
    if part == Keypart::Head {
        Vector3::z()
    } else {
        -Vector3::z()
    }
}

fn parent() -> impl Strategy<Value = UnitQuaternion<f64>> {
    (-3.0..3.0f64, -1.5..1.5f64, -3.0..3.0f64)
        .prop_map(|(r, p, y)| UnitQuaternion::from_euler_angles(r, p, y))
}

fn within(limits: &BodyJointLimits, part: Keypart, a: [f64; 2]) -> bool {
    let l = limits.of(part).unwrap();
    (0..2).all(|k| a[k] >= l[k].0 - 1e-12 && a[k] <= l[k].1 + 1e-12)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// A keypart without children, posed anywhere within its limits, is given angles within
    /// them that point it the same way (either of the two angle pairs of a direction), from
    /// any parent rotation and any hint.
    #[test]
    fn a_leaf_within_its_limits_is_pointed_exactly(
        pick in 0usize..5,
        u in 0.0..1.0f64,
        v in 0.0..1.0f64,
        q in parent(),
        hint in (-3.0..3.0f64, -3.0..3.0f64),
    ) {
        let part = [Keypart::Head, Keypart::LeftLowerArm, Keypart::RightLowerArm,
            Keypart::LeftLowerLeg, Keypart::RightLowerLeg][pick];
        let limits = BodyJointLimits::default().twisted(part);
        let l = limits.of(part).unwrap();
        let a = [l[0].0 + u * (l[0].1 - l[0].0), l[1].0 + v * (l[1].1 - l[1].0)];
        let d = q * (joint_rotation(a[0], a[1]) * rest(part));
        let got = limits.angles_for_direction(part, &q, &d, [hint.0, hint.1]).unwrap();
        prop_assert!(within(&limits, part, got), "{:?} {:?} outside {:?}", part, got, l);
        let e = q * (joint_rotation(got[0], got[1]) * rest(part));
        prop_assert!((e - d).norm() < 1e-7, "{:?}: {:?} -> {:?}, off {}", part, a, got, (e - d).norm());
    }

    /// Whatever the direction, the angles are within the limits and point at least as near
    /// it as clamping `joint_angles_for_direction`'s pair does (what the tree did before).
    #[test]
    fn never_further_than_the_clamped_angles(
        pick in 0usize..6,
        dir in (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
        q in parent(),
    ) {
        let part = [Keypart::Head, Keypart::RightLowerArm, Keypart::LeftLowerLeg,
            Keypart::LeftLowerArm, Keypart::RightUpperArm, Keypart::LeftUpperLeg][pick];
        let d = Vector3::new(dir.0, dir.1, dir.2);
        prop_assume!(d.norm() > 0.1);
        let d = d.normalize();
        let limits = BodyJointLimits::default();
        let got = limits.angles_for_direction(part, &q, &d, [0.0; 2]).unwrap();
        prop_assert!(within(&limits, part, got));
        let cos = |a: [f64; 2]| (q * (joint_rotation(a[0], a[1]) * rest(part))).dot(&d);
        let plain = hct_core::body::joint_angles_for_direction(part, &q, &d).unwrap();
        let l = limits.of(part).unwrap();
        let clamped = [plain[0].clamp(l[0].0, l[0].1), plain[1].clamp(l[1].0, l[1].1)];
        prop_assert!(cos(got) >= cos(clamped) - 1e-9, "{:?}: {} < {}", part, cos(got), cos(clamped));
    }

    /// `fit_direction` on a forearm: a direction the relaxed elbow reaches keeps the relaxed
    /// range; one only the twisted range reaches (by more than `twist_evidence`) takes it and
    /// is pointed exactly; one neither reaches (a hyperextended arm) keeps the relaxed range.
    #[test]
    fn a_forearm_is_twisted_only_on_evidence(
        u in 0.0..1.0f64,
        v in 0.0..1.0f64,
        q in parent(),
        left in any::<bool>(),
    ) {
        let part = if left { Keypart::LeftLowerArm } else { Keypart::RightLowerArm };
        let limits = BodyJointLimits::default();
        let (relaxed, wide) = (limits.of(part).unwrap(), limits.twisted(part).of(part).unwrap());
        // Within the relaxed box.
        let a = [relaxed[0].0 + u * (relaxed[0].1 - relaxed[0].0), relaxed[1].0 + v * (relaxed[1].1 - relaxed[1].0)];
        let d = q * (joint_rotation(a[0], a[1]) * -Vector3::z());
        let (got, twisted) = limits.fit_direction(part, &q, &d, [0.0; 2]).unwrap();
        prop_assert!(!twisted);
        prop_assert!((q * (joint_rotation(got[0], got[1]) * -Vector3::z()) - d).norm() < 1e-7);
        // Turned: θx in 1.0..2.4, flexed 0.3..1.2; twisted exactly when the relaxed range
        // misses it by more than `twist_evidence` (a grid over the relaxed box; directions
        // within 0.02 rad of the threshold either way are skipped).
        let t = [(1.0 + 1.4 * u) * if left { -1.0 } else { 1.0 }, -0.3 - 0.9 * v];
        let d = q * (joint_rotation(t[0], t[1]) * -Vector3::z());
        let mut best = f64::NEG_INFINITY;
        for i in 0..=60 {
            for j in 0..=120 {
                let a = [
                    relaxed[0].0 + f64::from(i) / 60.0 * (relaxed[0].1 - relaxed[0].0),
                    relaxed[1].0 + f64::from(j) / 120.0 * (relaxed[1].1 - relaxed[1].0),
                ];
                best = best.max((q * (joint_rotation(a[0], a[1]) * -Vector3::z())).dot(&d));
            }
        }
        let miss = best.clamp(-1.0, 1.0).acos();
        prop_assume!((miss - limits.twist_evidence).abs() > 0.02);
        let (got, twisted) = limits.fit_direction(part, &q, &d, [0.0; 2]).unwrap();
        prop_assert_eq!(twisted, miss > limits.twist_evidence, "{:?} relaxed miss {}", t, miss);
        if twisted {
            prop_assert!(within(&limits.twisted(part), part, got) && wide[0].1 >= got[0].abs());
            prop_assert!((q * (joint_rotation(got[0], got[1]) * -Vector3::z()) - d).norm() < 1e-7);
        }
        // Hyperextended backwards by more than 30°: neither range reaches it.
        let h = q * (joint_rotation(0.2 * (u - 0.5), 0.6 + v) * -Vector3::z());
        let (_, twisted) = limits.fit_direction(part, &q, &h, [0.0; 2]).unwrap();
        prop_assert!(!twisted);
    }
}
