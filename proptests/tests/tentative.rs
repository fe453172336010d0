//! The tentative person (issue 14's extension for the frames before the presence windows
//! hold anyone): `sightings` lifts this frame's confident detections at their depth and
//! keeps what a cloud would keep; `tentative_estimate` stands the body model on the floor
//! where its keypoints fit the sightings.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::{BodyModel, BodyState, Keypart, Keypoint};
use hct_core::camera::Camera;
use hct_core::cloud::PreprocessSettings;
use hct_core::depth::{DepthImage, DiscMedian};
use hct_core::heatmap::{Detections2D, Keypoint2D};
use hct_core::pipeline::CameraView;
use hct_core::tree::tentative::{sightings, tentative_estimate, Sighting, TentativeSettings};
use hct_core::tree::{BodyJointLimits, PartStatus};
use hct_core::HctError;
use nalgebra::{Point2, Point3, Vector3};
use proptest::prelude::*;

/// The model standing upright at `(x, y)` facing `yaw`, its lowest point on the floor.
fn standing(model: &BodyModel, x: f64, y: f64, yaw: f64, floor: f64) -> BodyState {
    let mut s = BodyState {
        torso_rotation: Vector3::new(0.0, 0.0, yaw),
        ..Default::default()
    };
    let pose = model.forward_kinematics(&s).unwrap();
    let lowest = pose
        .cylinders
        .iter()
        .chain(pose.extremities.iter())
        .flat_map(|c| [c.base.z, c.end().z])
        .fold(f64::INFINITY, f64::min);
    s.torso_position = Vector3::new(x, y, floor - lowest);
    s
}

fn at(model: &BodyModel, s: &BodyState, kps: &[Keypoint]) -> Vec<Sighting> {
    let pose = model.forward_kinematics(s).unwrap();
    kps.iter()
        .map(|&k| Sighting {
            keypoint: k,
            position: pose.keypoint(k),
            camera: 0,
        })
        .collect()
}

proptest! {
    /// Sightings of every keypoint of a standing model give back that model: its keypoints
    /// where they were sighted, its heading, on its floor; every keypart padded and absent.
    #[test]
    fn a_standing_body_is_found_where_its_keypoints_are(
        x in -2.0f64..2.0,
        y in -2.0f64..2.0,
        yaw in -3.1f64..3.1,
        floor in -0.5f64..0.5,
    ) {
        let model = BodyModel::default();
        let truth = standing(&model, x, y, yaw, floor);
        let settings = TentativeSettings { floor, ..Default::default() };
        let est = tentative_estimate(
            &model,
            &at(&model, &truth, &Keypoint::ALL),
            &[Point3::new(5.0, 5.0, 2.0)],
            &BodyJointLimits::default(),
            &settings,
        )
        .unwrap()
        .unwrap();
        let pose = model.forward_kinematics(&truth).unwrap();
        for k in Keypoint::ALL {
            let e = (est.pose.keypoint(k) - pose.keypoint(k)).norm();
            prop_assert!(e < 1e-6, "{:?} {}", k, e);
        }
        let dyaw = est.state.torso_rotation.z - yaw;
        prop_assert!(dyaw.sin().abs() < 1e-6 && dyaw.cos() > 0.0);
        for p in Keypart::ALL {
            prop_assert_eq!(est.parts[p.index()].status, PartStatus::Absent);
            prop_assert_eq!(est.padding[p.index()], settings.padding);
        }
    }

    /// Whatever one keypoint is sighted, from whichever side, the padded tentative body
    /// holds it: the sighted point lies within the padding of a keypart cylinder.
    #[test]
    fn a_sighting_lies_inside_the_padded_body(
        x in -2.0f64..2.0,
        y in -2.0f64..2.0,
        z in 0.2f64..1.8,
        heading in -3.1f64..3.1,
        k in 0usize..Keypoint::COUNT,
    ) {
        let model = BodyModel::default();
        let p = Point3::new(x, y, z);
        let eye = p + Vector3::new(heading.cos(), heading.sin(), 0.0) * 3.0;
        let s = Sighting { keypoint: Keypoint::ALL[k], position: p, camera: 0 };
        let est = tentative_estimate(
            &model,
            &[s],
            &[eye],
            &BodyJointLimits::default(),
            &TentativeSettings::default(),
        )
        .unwrap()
        .unwrap();
        let inside = est
            .pose
            .envelope()
            .any(|(c, part)| c.signed_distance(&p) <= est.padding[part.index()]);
        prop_assert!(inside);
    }

    /// `sightings` lifts a confident detection at the depth under it (on its camera's ray,
    /// that far along the optical axis) and drops detections below the confidence, outside
    /// the image and outside the workspace box.
    #[test]
    fn sightings_lift_confident_detections_at_their_depth(
        u in 0.0f64..639.0,
        v in 0.0f64..479.0,
        depth in 0.5f64..4.0,
        conf in 0.0f64..1.0,
    ) {
        let cam = Camera::look_at(
            Default::default(),
            Point3::new(0.0, 0.0, 1.5),
            Point3::new(3.0, 0.0, 1.5),
            Vector3::z(),
        )
        .unwrap();
        let image = DepthImage::filled(640, 480, depth as f32).unwrap();
        let mut all = [Keypoint2D { pixel: Point2::new(-10.0, -10.0), confidence: 0.9 }; Keypoint::COUNT];
        all[0] = Keypoint2D { pixel: Point2::new(u, v), confidence: conf };
        let det = Detections2D::new(all).unwrap();
        let views = [CameraView { camera: &cam, depth: &image, detections: &det }];
        let settings = TentativeSettings::default();
        let mut pre = PreprocessSettings::default();
        pre.workspace.min = Point3::new(-10.0, -10.0, -10.0);
        pre.workspace.max = Point3::new(10.0, 10.0, 10.0);
        let seen = sightings(&views, &DiscMedian::default(), &[], &pre, settings.min_confidence).unwrap();
        if conf < settings.min_confidence {
            prop_assert!(seen.is_empty());
        } else {
            prop_assert_eq!(seen.len(), 1);
            prop_assert_eq!(seen[0].keypoint, Keypoint::ALL[0]);
            let local = cam.world_to_camera(&seen[0].position);
            prop_assert!((local.z - depth).abs() < 1e-5);
            let back = cam.project_camera(&local).unwrap();
            prop_assert!((back - Point2::new(u, v)).norm() < 1e-6);
        }
        // The same sighting outside the workspace box is not kept.
        pre.workspace.max = Point3::new(0.1, 10.0, 10.0);
        let seen = sightings(&views, &DiscMedian::default(), &[], &pre, settings.min_confidence).unwrap();
        prop_assert!(seen.is_empty());
    }
}

#[test]
fn nothing_sighted_is_nobody_and_bad_input_is_an_error() {
    let model = BodyModel::default();
    let limits = BodyJointLimits::default();
    let ok = TentativeSettings::default();
    assert!(tentative_estimate(&model, &[], &[], &limits, &ok)
        .unwrap()
        .is_none());
    let s = Sighting {
        keypoint: Keypoint::Nose,
        position: Point3::new(1.0, 0.0, 1.6),
        camera: 1,
    };
    // Camera 1 has no position.
    assert!(matches!(
        tentative_estimate(&model, &[s], &[Point3::origin()], &limits, &ok),
        Err(HctError::DimensionMismatch { .. })
    ));
    let nan = Sighting {
        position: Point3::new(f64::NAN, 0.0, 1.6),
        camera: 0,
        ..s
    };
    assert!(matches!(
        tentative_estimate(&model, &[nan], &[Point3::origin()], &limits, &ok),
        Err(HctError::NonFinite { .. })
    ));
    for bad in [
        TentativeSettings {
            min_confidence: 1.5,
            ..ok
        },
        TentativeSettings {
            padding: -0.1,
            ..ok
        },
        TentativeSettings {
            floor: f64::INFINITY,
            ..ok
        },
    ] {
        assert!(matches!(
            tentative_estimate(&model, &[], &[], &limits, &bad),
            Err(HctError::InvalidSetting { .. })
        ));
    }
}
