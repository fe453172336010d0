//! Heatmap decoding (Eq. 2–3) and the body model's forward kinematics (Table 1).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::{
    joint_angles_for_direction, BodyModel, BodyState, Keypart, Keypoint, BODY_DOF,
};
use hct_core::heatmap::{
    decode_heatmaps, decode_peaks, CropTransform, DecodeSettings, Heatmaps, SubPixel,
};
use nalgebra::{Point2, Vector3};
use proptest::prelude::*;

proptest! {
    /// A strict maximum planted anywhere is found, with its value (clamped to [0, 1]) as the
    /// confidence and its cell mapped through the crop.
    #[test]
    fn decoding_finds_the_planted_peak(
        noise in prop::collection::vec(-0.5f32..0.5, 17 * 16 * 12),
        peaks in prop::collection::vec((0usize..12, 0usize..16, 0.51f32..1.5), 17),
        left in -50.0f64..300.0, top in -50.0f64..300.0, scale in 1.0f64..8.0,
    ) {
        let mut hm = Heatmaps::new(17, 16, 12, noise).unwrap();
        for (k, &(x, y, v)) in peaks.iter().enumerate() {
            hm.channel_mut(k).unwrap()[y * 12 + x] = v;
        }
        let crop = CropTransform::from_box(left, top, 12.0 * scale, 16.0 * scale, 12, 16).unwrap();
        let d = decode_heatmaps(&hm, &crop, &DecodeSettings::default()).unwrap();
        for (k, &(x, y, v)) in peaks.iter().enumerate() {
            let det = d.points()[k];
            let expected = crop.apply(&Point2::new(x as f64, y as f64));
            prop_assert!((det.pixel - expected).norm() < 1e-9);
            prop_assert_eq!(det.confidence, f64::from(v).min(1.0));
        }
    }

    /// Quadratic refinement recovers the vertex of a sampled paraboloid exactly.
    #[test]
    fn quadratic_subpixel_recovers_a_paraboloid_vertex(
        x0 in 2.0f64..13.0, y0 in 2.0f64..9.0, a in 0.01f64..0.1, b in 0.01f64..0.1,
    ) {
        let (w, h) = (16usize, 12usize);
        let data = (0..w * h).map(|i| {
            let (x, y) = ((i % w) as f64, (i / w) as f64);
            (1.0 - a * (x - x0).powi(2) - b * (y - y0).powi(2)) as f32
        }).collect();
        let hm = Heatmaps::new(1, h, w, data).unwrap();
        let p = decode_peaks(&hm, &DecodeSettings { subpixel: SubPixel::Quadratic }).unwrap()[0];
        prop_assert!((p.x - x0).abs() < 1e-3 && (p.y - y0).abs() < 1e-3, "{:?} vs ({}, {})", p, x0, y0);
    }

    /// Confidences of any finite heatmaps lie in [0, 1].
    #[test]
    fn confidences_always_in_unit_interval(data in prop::collection::vec(-1e6f32..1e6, 17 * 4 * 3)) {
        let hm = Heatmaps::new(17, 4, 3, data).unwrap();
        let d = decode_heatmaps(&hm, &CropTransform::identity(), &DecodeSettings::default()).unwrap();
        prop_assert!(d.confidences().iter().all(|c| (0.0..=1.0).contains(c)));
    }

    /// Forward kinematics keeps every segment's length, and every child's joint end sits on
    /// its parent's joint keypoint.
    #[test]
    fn kinematics_is_a_connected_tree(v in prop::collection::vec(-3.0f64..3.0, BODY_DOF), height in 1.55f64..1.95) {
        let model = BodyModel::for_height(height).unwrap();
        let state = BodyState::from_vector(&v.clone().try_into().unwrap()).unwrap();
        let pose = model.forward_kinematics(&state).unwrap();
        for part in Keypart::ALL {
            let cyl = pose.cylinder(part);
            if let (Some(joint), Some(end)) = (part.joint(), part.end_keypoint()) {
                let j = joint.position(&pose.keypoints);
                prop_assert!((cyl.base - j).norm() < 1e-9, "{:?} base off its joint", part);
                prop_assert!((cyl.end() - pose.keypoint(end)).norm() < 1e-9);
                prop_assert!(((pose.keypoint(end) - j).norm() - model.part(part).length).abs() < 1e-9);
            }
        }
        let shoulders = (pose.keypoint(Keypoint::LeftShoulder) - pose.keypoint(Keypoint::RightShoulder)).norm();
        prop_assert!((shoulders - 2.0 * model.shoulder_half_width).abs() < 1e-9);
        prop_assert_eq!(BodyState::from_vector(&state.to_vector()).unwrap(), state);
    }

    /// Shifting the torso shifts every keypoint by the same vector.
    #[test]
    fn torso_translation_moves_everything(v in prop::collection::vec(-3.0f64..3.0, BODY_DOF), shift in prop::array::uniform3(-2.0f64..2.0)) {
        let model = BodyModel::default();
        let a = BodyState::from_vector(&v.try_into().unwrap()).unwrap();
        let mut b = a.clone();
        let shift = Vector3::from(shift);
        b.torso_position += shift;
        let (pa, pb) = (model.forward_kinematics(&a).unwrap(), model.forward_kinematics(&b).unwrap());
        for (x, y) in pa.keypoints.iter().zip(&pb.keypoints) {
            prop_assert!((y - x - shift).norm() < 1e-9);
        }
    }

    /// Joint angles recovered from a keypart's axis reproduce that axis.
    #[test]
    fn joint_angles_invert_the_axis(v in prop::collection::vec(-3.0f64..3.0, BODY_DOF), part_i in 1usize..10) {
        let model = BodyModel::default();
        let part = Keypart::from_index(part_i).unwrap();
        let mut state = BodyState::from_vector(&v.try_into().unwrap()).unwrap();
        let pose = model.forward_kinematics(&state).unwrap();
        let parent = part.parent().unwrap();
        let parent_rot = pose.frames[parent.index()].rotation;
        let axis = pose.cylinder(part).axis.into_inner();
        let angles = joint_angles_for_direction(part, &parent_rot, &axis).unwrap();
        state.set_angles(part, angles).unwrap();
        let again = model.forward_kinematics(&state).unwrap();
        prop_assert!((again.cylinder(part).axis.into_inner() - axis).norm() < 1e-7);
    }
}
