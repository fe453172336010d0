//! Lifts that do not fit the body (issue 14's extensions of Eq. 7–10): the limb-length gate
//! (`without_implausible_lifts`: a limb keypoint lifted farther from, or nearer to, its
//! parent than the segment is long was lifted onto something else, and its lift is dropped)
//! and the face seen from behind (`without_faces_seen_from_behind`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::{BodyModel, BodyState, Keypart, Keypoint};
use hct_core::camera::Camera;
use hct_core::depth::DepthImage;
use hct_core::fusion::FusedKeypoint;
use hct_core::heatmap::{Detections2D, Keypoint2D};
use hct_core::pipeline::{
    without_faces_seen_from_behind, without_implausible_lifts, CameraKeypoints, CameraView,
    KeypointFrame, LimbLengthGate,
};
use nalgebra::{Point2, Point3, Vector3};
use proptest::prelude::*;

/// A person at `x` along the world's x axis with random arm and leg angles.
fn state() -> impl Strategy<Value = BodyState> {
    (
        0.5f64..2.5,
        -3.1f64..3.1,
        proptest::collection::vec((-1.2f64..1.2, -1.2f64..1.2), Keypart::COUNT - 1),
    )
        .prop_map(|(x, yaw, angles)| {
            let mut s = BodyState {
                torso_position: Vector3::new(x, 0.0, 1.2),
                torso_rotation: Vector3::new(0.0, 0.0, yaw),
                ..Default::default()
            };
            for (j, (a, b)) in s.joint_angles.iter_mut().zip(angles) {
                *j = [a, b];
            }
            s
        })
}

/// Two cameras 3 m from the person's torso, `gap` apart in heading, looking at it.
fn cameras(at: &Point3<f64>, heading: f64, gap: f64) -> [Camera; 2] {
    [heading, heading + gap].map(|a| {
        let eye = at + Vector3::new(a.cos() * 3.0, a.sin() * 3.0, 0.5);
        Camera::look_at(Default::default(), eye, *at, Vector3::z()).unwrap()
    })
}

/// The keypoint frame of two cameras that lift every keypoint at `world[k]` (per camera),
/// fused as Eq. 9 does with equal confidences.
fn frame(cams: &[Camera; 2], world: [[Point3<f64>; Keypoint::COUNT]; 2]) -> KeypointFrame {
    let cameras = cams
        .iter()
        .zip(&world)
        .map(|(c, w)| CameraKeypoints {
            scores: [0.8; Keypoint::COUNT],
            present: [true; Keypoint::COUNT],
            depth: [Some(3.0); Keypoint::COUNT],
            lifted: w.map(|p| Some(c.world_to_camera(&p))),
            part_scores: [0.8; Keypart::COUNT],
            part_present: [true; Keypart::COUNT],
        })
        .collect();
    let fused = std::array::from_fn(|k| {
        Some(FusedKeypoint {
            position: Point3::from((world[0][k].coords + world[1][k].coords) / 2.0),
            confidence: 0.8 * hct_core::fusion::effectiveness_factor(2),
            views: 2,
        })
    });
    KeypointFrame { cameras, fused }
}

/// A flat depth image and the detections every view shares.
fn scene() -> (DepthImage, Detections2D) {
    (DepthImage::filled(640, 480, 3.0).unwrap(), detections())
}

/// The views of `cams` on `depth` and `det`.
fn views<'a>(
    cams: &'a [Camera; 2],
    depth: &'a DepthImage,
    det: &'a Detections2D,
) -> Vec<CameraView<'a>> {
    cams.iter()
        .map(|c| CameraView {
            camera: c,
            depth,
            detections: det,
        })
        .collect()
}

fn detections() -> Detections2D {
    Detections2D::new(
        [Keypoint2D {
            pixel: Point2::new(320.0, 240.0),
            confidence: 0.8,
        }; Keypoint::COUNT],
    )
    .unwrap()
}

proptest! {
    // The moved keypoints are drawn at random and kept where they break the gate.
    #![proptest_config(ProptestConfig { max_global_rejects: 1 << 20, ..ProptestConfig::default() })]

    /// Lifts at the model's own keypoints, each moved by less than the gate's absolute
    /// allowance, are never dropped, wherever the previous estimate was.
    #[test]
    fn lifts_that_fit_the_segments_are_kept(
        truth in state(),
        previous in state(),
        heading in -3.1f64..3.1,
        gap in 0.3f64..2.0,
        noise in proptest::collection::vec((-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0), 2 * Keypoint::COUNT),
    ) {
        let model = BodyModel::default();
        let gate = LimbLengthGate::default();
        let pose = model.forward_kinematics(&truth).unwrap();
        let cams = cameras(&pose.cylinder(Keypart::Torso).center(), heading, gap);
        // Each keypoint and its parent moved by at most absolute / 2 each.
        let r = gate.absolute / 2.0 / 3f64.sqrt();
        let world: [[Point3<f64>; Keypoint::COUNT]; 2] = std::array::from_fn(|c| {
            std::array::from_fn(|k| {
                let (a, b, d) = noise[c * Keypoint::COUNT + k];
                pose.keypoints[k] + Vector3::new(a, b, d) * r
            })
        });
        let kf = frame(&cams, world);
        let (depth, det) = scene();
        let views = views(&cams, &depth, &det);
        prop_assert!(without_implausible_lifts(&kf, &views, &model, &previous, &gate)
            .unwrap()
            .is_none());
        // The first frame's previous state: the rest pose at the origin.
        prop_assert!(without_implausible_lifts(&kf, &views, &model, &BodyState::default(), &gate)
            .unwrap()
            .is_none());
    }

    /// A wrist one camera lifted onto an occluder in front of it (along that camera's ray,
    /// farther from the elbow than the forearm is long by more than the gate), with the
    /// previous estimate at the truth: that camera's lift is dropped and the wrist is fused
    /// from the other camera alone; the elbow and every other lift are untouched. With the
    /// other camera's lift moved too, the wrist is neither fused nor lifted.
    #[test]
    fn a_wrist_lifted_onto_an_occluder_is_dropped(
        truth in state(),
        heading in -3.1f64..3.1,
        gap in 0.3f64..2.0,
        toward in 0.2f64..1.5,
        left in any::<bool>(),
    ) {
        let model = BodyModel::default();
        let gate = LimbLengthGate::default();
        let pose = model.forward_kinematics(&truth).unwrap();
        let cams = cameras(&pose.cylinder(Keypart::Torso).center(), heading, gap);
        let (elbow, wrist) = if left {
            (Keypoint::LeftElbow, Keypoint::LeftWrist)
        } else {
            (Keypoint::RightElbow, Keypoint::RightWrist)
        };
        let (e, w) = (pose.keypoint(elbow), pose.keypoint(wrist));
        let length = (w - e).norm();
        let eye = Point3::from(cams[0].pose().translation.vector);
        let ray = (w - eye).normalize();
        let moved = w - ray * toward;
        // Only where the move breaks the gate (a move along the ray can also keep the
        // distance from the elbow).
        prop_assume!(((moved - e).norm() - length).abs() > gate.tolerance(length) + 1e-6);
        let mut world = [pose.keypoints; 2];
        world[0][wrist.index()] = moved;
        let kf = frame(&cams, world);
        let (depth, det) = scene();
        let views = views(&cams, &depth, &det);
        let checked = without_implausible_lifts(&kf, &views, &model, &truth, &gate)
            .unwrap()
            .expect("the occluded lift is dropped");
        // In front of where the wrist can be: the surface seen there hides it, the ray is
        // not open.
        prop_assert!(checked.open.is_empty());
        let out = checked.frame;
        prop_assert!(out.cameras[0].lifted[wrist.index()].is_none());
        prop_assert_eq!(out.cameras[1].lifted[wrist.index()], kf.cameras[1].lifted[wrist.index()]);
        let f = out.fused[wrist.index()].unwrap();
        prop_assert!((f.position - w).norm() < 1e-9);
        prop_assert_eq!(f.views, 1);
        for k in Keypoint::ALL.into_iter().filter(|k| *k != wrist) {
            prop_assert_eq!(out.fused[k.index()], kf.fused[k.index()]);
            for c in 0..2 {
                prop_assert_eq!(out.cameras[c].lifted[k.index()], kf.cameras[c].lifted[k.index()]);
            }
        }
        // Both cameras wrong: nothing is left of the wrist.
        let far = e + (w - e).normalize() * (length + gate.tolerance(length) + 0.05);
        let mut world = [pose.keypoints; 2];
        world[0][wrist.index()] = far;
        world[1][wrist.index()] = far;
        let kf = frame(&cams, world);
        let out = without_implausible_lifts(&kf, &views, &model, &truth, &gate).unwrap().unwrap().frame;
        prop_assert!(out.fused[wrist.index()].is_none());
        prop_assert!(out.cameras.iter().all(|c| c.lifted[wrist.index()].is_none()));
        // Lifted beyond where it can be (the wall past the forearm): dropped, its ray open.
        let past = w + ray * (2.0 * (length + gate.tolerance(length)) + 0.05);
        let mut world = [pose.keypoints; 2];
        world[0][wrist.index()] = past;
        let kf = frame(&cams, world);
        let checked = without_implausible_lifts(&kf, &views, &model, &truth, &gate).unwrap().unwrap();
        prop_assert_eq!(checked.open, vec![(0, wrist)]);
        prop_assert!(checked.frame.cameras[0].lifted[wrist.index()].is_none());
    }

    /// A torso keypoint lifted off its rest distances from all three others (a far hip
    /// lifted past the person): the camera that lifted it there loses that lift and the
    /// keypoint is fused from the other camera; with both cameras wrong it is neither fused
    /// nor lifted. The other torso keypoints are untouched.
    #[test]
    fn a_torso_keypoint_off_the_others_distances_is_dropped(
        truth in state(),
        heading in -3.1f64..3.1,
        gap in 0.3f64..2.0,
        k in 0usize..4,
        (dx, dy, dz) in (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0),
        size in 0.6f64..1.5,
        unfused in 0usize..3,
        three in any::<bool>(),
    ) {
        let model = BodyModel::default();
        let gate = LimbLengthGate::default();
        let pose = model.forward_kinematics(&truth).unwrap();
        let torso = Keypart::Torso.keypoints();
        let kp = torso[k];
        let shift = Vector3::new(dx, dy, dz);
        prop_assume!(shift.norm() > 0.1);
        let moved = pose.keypoint(kp) + shift.normalize() * size;
        // Only where the move breaks all three distances, and so does half of it (the
        // fused keypoint while one camera lifts it right).
        let half = Point3::from((moved.coords + pose.keypoint(kp).coords) / 2.0);
        prop_assume!(torso.iter().filter(|&&o| o != kp).all(|&o| {
            let rest = (pose.keypoint(o) - pose.keypoint(kp)).norm();
            [moved, half].iter().all(|p| {
                ((p - pose.keypoint(o)).norm() - rest).abs() > gate.tolerance(rest) + 1e-6
            })
        }));
        let cams = cameras(&pose.cylinder(Keypart::Torso).center(), heading, gap);
        let (depth, det) = scene();
        let views = views(&cams, &depth, &det);
        // Three fused torso keypoints (one of the others neither fused nor lifted) as well
        // as four.
        let others: Vec<Keypoint> = torso.iter().copied().filter(|&o| o != kp).collect();
        let gone = three.then_some(others[unfused]);
        let unfuse = |mut kf: hct_core::pipeline::KeypointFrame, o: Keypoint| {
            kf.fused[o.index()] = None;
            for c in &mut kf.cameras {
                c.lifted[o.index()] = None;
            }
            kf
        };
        let seen = |kf| match gone {
            Some(o) => unfuse(kf, o),
            None => kf,
        };
        let torso: Vec<Keypoint> = torso.iter().copied().filter(|&o| Some(o) != gone).collect();
        let mut world = [pose.keypoints; 2];
        world[0][kp.index()] = moved;
        let kf = seen(frame(&cams, world));
        let out = without_implausible_lifts(&kf, &views, &model, &truth, &gate)
            .unwrap()
            .expect("the wrong lift is dropped")
            .frame;
        prop_assert!(out.cameras[0].lifted[kp.index()].is_none());
        let f = out.fused[kp.index()].unwrap();
        prop_assert!((f.position - pose.keypoint(kp)).norm() < 1e-9);
        for &o in torso.iter().filter(|&&o| o != kp) {
            prop_assert_eq!(out.fused[o.index()], kf.fused[o.index()]);
        }
        world[1][kp.index()] = moved;
        let kf = seen(frame(&cams, world));
        let out = without_implausible_lifts(&kf, &views, &model, &truth, &gate)
            .unwrap()
            .expect("the wrong lifts are dropped")
            .frame;
        prop_assert!(out.fused[kp.index()].is_none());
        prop_assert!(out.cameras.iter().all(|c| c.lifted[kp.index()].is_none()));
        for &o in torso.iter().filter(|&&o| o != kp) {
            prop_assert_eq!(out.fused[o.index()], kf.fused[o.index()]);
        }
        // With the torso check off, or with only two torso keypoints fused (no telling
        // which is wrong), the torso keypoint stays as fused.
        let off = LimbLengthGate { torso: false, ..gate };
        let kept = without_implausible_lifts(&kf, &views, &model, &truth, &off)
            .unwrap()
            .map_or(kf.clone(), |c| c.frame);
        prop_assert_eq!(kept.fused[kp.index()], kf.fused[kp.index()]);
        let two = torso.iter().filter(|&&o| o != kp).skip(1).fold(kf.clone(), |kf, &o| unfuse(kf, o));
        let kept = without_implausible_lifts(&two, &views, &model, &truth, &gate)
            .unwrap()
            .map_or(two.clone(), |c| c.frame);
        prop_assert_eq!(kept.fused[kp.index()], two.fused[kp.index()]);
    }

    /// A face keypoint one camera lifted onto the wall behind the head (along its ray, past
    /// where the head lets it be from the fused shoulders): that lift is dropped and its ray
    /// open, the keypoint fused from the other camera; with the face check off it is kept.
    #[test]
    fn a_face_keypoint_lifted_onto_the_wall_is_dropped(
        truth in state(),
        heading in -3.1f64..3.1,
        gap in 0.3f64..2.0,
        k in 0usize..5,
        past in 1.0f64..2.5,
    ) {
        let model = BodyModel::default();
        let gate = LimbLengthGate::default();
        let kp = Keypart::Head.keypoints()[k];
        let pose = model.forward_kinematics(&truth).unwrap();
        let cams = cameras(&pose.cylinder(Keypart::Torso).center(), heading, gap);
        let p = pose.keypoint(kp);
        let eye = Point3::from(cams[0].pose().translation.vector);
        let mut world = [pose.keypoints; 2];
        world[0][kp.index()] = p + (p - eye).normalize() * past;
        let kf = frame(&cams, world);
        let (depth, det) = scene();
        let views = views(&cams, &depth, &det);
        let checked = without_implausible_lifts(&kf, &views, &model, &truth, &gate)
            .unwrap()
            .expect("the lift on the wall is dropped");
        prop_assert_eq!(checked.open, vec![(0, kp)]);
        prop_assert!(checked.frame.cameras[0].lifted[kp.index()].is_none());
        let f = checked.frame.fused[kp.index()].unwrap();
        prop_assert!((f.position - p).norm() < 1e-9);
        let off = LimbLengthGate { face: false, ..gate };
        prop_assert!(without_implausible_lifts(&kf, &views, &model, &truth, &off).unwrap().is_none());
    }

    /// An elbow lifted onto an occluder while its wrist is right (the previous estimate at
    /// the truth): the elbow, which jumped, is dropped, and the wrist is kept.
    #[test]
    fn of_an_implausible_forearm_the_end_that_jumped_is_dropped(
        truth in state(),
        heading in -3.1f64..3.1,
        gap in 0.3f64..2.0,
        shift in (0.3f64..0.7, -1.0f64..1.0, -1.0f64..1.0),
    ) {
        let model = BodyModel::default();
        let gate = LimbLengthGate::default();
        let pose = model.forward_kinematics(&truth).unwrap();
        let cams = cameras(&pose.cylinder(Keypart::Torso).center(), heading, gap);
        let (s, e, w) = (
            pose.keypoint(Keypoint::LeftShoulder),
            pose.keypoint(Keypoint::LeftElbow),
            pose.keypoint(Keypoint::LeftWrist),
        );
        // Moved on the sphere of the upper arm's length about the shoulder: the upper arm
        // still fits, the forearm does not.
        let upper = (e - s).norm();
        let dir = ((e - s).normalize() + Vector3::new(shift.0, shift.1, shift.2)).normalize();
        let moved = s + dir * upper;
        let forearm = (w - e).norm();
        prop_assume!(((w - moved).norm() - forearm).abs() > gate.tolerance(forearm) + 1e-6);
        prop_assume!((moved - e).norm() > 0.05);
        let mut world = [pose.keypoints; 2];
        world[0][Keypoint::LeftElbow.index()] = moved;
        world[1][Keypoint::LeftElbow.index()] = moved;
        let kf = frame(&cams, world);
        let (depth, det) = scene();
        let views = views(&cams, &depth, &det);
        let out = without_implausible_lifts(&kf, &views, &model, &truth, &gate)
            .unwrap()
            .expect("the elbow is dropped")
            .frame;
        prop_assert!(out.fused[Keypoint::LeftElbow.index()].is_none());
        prop_assert!(out.cameras.iter().all(|c| c.lifted[Keypoint::LeftElbow.index()].is_none()));
        prop_assert_eq!(out.fused[Keypoint::LeftWrist.index()], kf.fused[Keypoint::LeftWrist.index()]);
    }
}

proptest! {
    /// Of two cameras at random headings around the person, the one viewing from behind —
    /// its horizontal direction from the shoulders more than `acos(−behind)` from the
    /// torso's facing — loses its nose and eye lifts, which are fused from the other camera
    /// alone (or not at all when both are behind); a camera in front keeps every lift, and
    /// no other keypoint changes.
    #[test]
    fn face_lifts_of_cameras_behind_the_person_are_dropped(
        truth in state(),
        a in 0.0f64..std::f64::consts::TAU,
        b in 0.0f64..std::f64::consts::TAU,
        behind in -0.2f64..0.9,
    ) {
        let model = BodyModel::default();
        let pose = model.forward_kinematics(&truth).unwrap();
        let (l, r) = (pose.keypoint(Keypoint::LeftShoulder), pose.keypoint(Keypoint::RightShoulder));
        let mid = nalgebra::center(&l, &r);
        let yaw = truth.torso_rotation.z;
        let cams = [a, b].map(|h| {
            let eye = mid + Vector3::new((yaw + h).cos() * 3.0, (yaw + h).sin() * 3.0, 0.3);
            Camera::look_at(Default::default(), eye, mid, Vector3::z()).unwrap()
        });
        // The torso only turns (about the vertical) in `state()`, so it faces `yaw` and a
        // camera at heading `yaw + h` lies `h` from its facing.
        let back = [a.cos() < -behind, b.cos() < -behind];
        // Away from the boundary, where rounding decides.
        prop_assume!((a.cos() + behind).abs() > 1e-6 && (b.cos() + behind).abs() > 1e-6);
        let kf = frame(&cams, [pose.keypoints; 2]);
        let (depth, det) = scene();
        let views = views(&cams, &depth, &det);
        let out = without_faces_seen_from_behind(&kf, &views, &model, behind).unwrap();
        let Some(out) = out else {
            prop_assert!(!back[0] && !back[1]);
            return Ok(());
        };
        prop_assert!(back[0] || back[1]);
        let face = [Keypoint::Nose, Keypoint::LeftEye, Keypoint::RightEye];
        for k in Keypoint::ALL {
            let j = k.index();
            if !face.contains(&k) {
                prop_assert_eq!(out.fused[j], kf.fused[j]);
                for c in 0..2 {
                    prop_assert_eq!(out.cameras[c].lifted[j], kf.cameras[c].lifted[j]);
                }
                continue;
            }
            for (cam, behind) in out.cameras.iter().zip(back) {
                prop_assert_eq!(cam.lifted[j].is_none(), behind);
            }
            match (back[0], back[1]) {
                (true, true) => prop_assert!(out.fused[j].is_none()),
                _ => {
                    let fused = out.fused[j].unwrap();
                    prop_assert_eq!(fused.views, 1);
                    prop_assert!((fused.position - pose.keypoints[j]).norm() < 1e-9);
                }
            }
        }
    }
}

proptest! {
    /// A shoulder lifted half a metre off (its elbow right) that jumped from the previous
    /// estimate while the elbow did not: nothing is dropped on the upper arm's account —
    /// the elbow is kept, and the shoulder, the torso's, is kept too unless the torso's own
    /// check (its distances from the other torso keypoints) unfuses it.
    #[test]
    fn a_shoulder_that_jumped_does_not_drop_its_elbow(
        truth in state(),
        heading in -3.1f64..3.1,
        gap in 0.3f64..2.0,
        shift in (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0),
    ) {
        let model = BodyModel::default();
        let gate = LimbLengthGate::default();
        let pose = model.forward_kinematics(&truth).unwrap();
        let cams = cameras(&pose.cylinder(Keypart::Torso).center(), heading, gap);
        let (s, e) = (pose.keypoint(Keypoint::LeftShoulder), pose.keypoint(Keypoint::LeftElbow));
        let dir = Vector3::new(shift.0, shift.1, shift.2);
        prop_assume!(dir.norm() > 0.1);
        let moved = s + dir.normalize() * 0.5;
        let upper = (e - s).norm();
        prop_assume!(((e - moved).norm() - upper).abs() > gate.tolerance(upper) + 1e-6);
        let mut world = [pose.keypoints; 2];
        world[0][Keypoint::LeftShoulder.index()] = moved;
        world[1][Keypoint::LeftShoulder.index()] = moved;
        let kf = frame(&cams, world);
        let (depth, det) = scene();
        let views = views(&cams, &depth, &det);
        let out = without_implausible_lifts(&kf, &views, &model, &truth, &gate).unwrap();
        let kept = out.map_or(kf.clone(), |c| c.frame);
        let e = Keypoint::LeftElbow.index();
        prop_assert_eq!(kept.fused[e], kf.fused[e]);
        let s = Keypoint::LeftShoulder.index();
        prop_assert!(kept.fused[s].is_none() || kept.fused[s] == kf.fused[s]);
    }
}

#[test]
fn bad_settings_of_the_checks_are_errors() {
    let model = BodyModel::default();
    let pose = model.forward_kinematics(&BodyState::default()).unwrap();
    let cams = cameras(&pose.cylinder(Keypart::Torso).center(), 0.0, 1.0);
    let kf = frame(&cams, [pose.keypoints; 2]);
    let (depth, det) = scene();
    let views = views(&cams, &depth, &det);
    let nan = LimbLengthGate {
        relative: f64::NAN,
        absolute: 0.03,
        face: true,
        torso: true,
    };
    assert!(without_implausible_lifts(&kf, &views, &model, &BodyState::default(), &nan).is_err());
    for behind in [f64::NAN, 1.5, -2.0] {
        assert!(without_faces_seen_from_behind(&kf, &views, &model, behind).is_err());
    }
    // One view for a two-camera frame.
    let gate = LimbLengthGate::default();
    assert!(
        without_implausible_lifts(&kf, &views[..1], &model, &BodyState::default(), &gate).is_err()
    );
    assert!(without_faces_seen_from_behind(&kf, &views[..1], &model, 0.5).is_err());
}

#[test]
fn the_gate_is_validated() {
    for (relative, absolute) in [(-0.1, 0.03), (1.5, 0.03), (0.3, -0.01), (0.3, f64::NAN)] {
        assert!(LimbLengthGate {
            relative,
            absolute,
            face: true,
            torso: true,
        }
        .validate()
        .is_err());
    }
    assert!(LimbLengthGate::default().validate().is_ok());
}
