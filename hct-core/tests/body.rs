//! End to end on seeded synthetic frames: keypoints → masks → clouds → preprocessing →
//! hierarchical tree, against the ground-truth cylinder person.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::{BodyModel, BodyState, Keypart};
use hct_core::depth::DiscMean;
use hct_core::pipeline::{sense_body, BodySettings};
use hct_core::synth;
use hct_core::tree::{NodeStatus, PartStatus};

/// The keypart stage with the paper's depth sampler, a rest-pose previous state and default
/// settings.
fn sense(
    model: &BodyModel,
    views: &[hct_core::pipeline::CameraView<'_>],
    kf: &hct_core::pipeline::KeypointFrame,
    robot: &[hct_core::geometry::Capsule],
) -> hct_core::Result<hct_core::pipeline::BodyFrame> {
    sense_body(
        &hct_core::pipeline::BodyInput {
            model,
            views,
            keypoints: kf,
            sampler: &DiscMean::default(),
            robot,
            previous: &BodyState::default(),
        },
        &BodySettings::default(),
    )
}

struct Errors {
    axis_deg: [f64; Keypart::COUNT],
    end_mm: [f64; Keypart::COUNT],
    statuses: [PartStatus; Keypart::COUNT],
    points: [usize; Keypart::COUNT],
}

fn run(seed: u64, cameras: usize) -> Errors {
    let model = BodyModel::default();
    let f = synth::SyntheticFrame::new(seed, cameras, 5).unwrap();
    let pose = &f.pose;
    let body = sense(&model, &f.views(), &f.keypoints, &[]).unwrap();
    let e = body.estimate.expect("the torso is seen");
    let mut errors = Errors {
        axis_deg: [0.0; 10],
        end_mm: [0.0; 10],
        statuses: [PartStatus::Absent; 10],
        points: [0; 10],
    };
    for part in Keypart::ALL {
        let (a, b) = (e.pose.cylinder(part), pose.cylinder(part));
        errors.axis_deg[part.index()] = a.axis.dot(&b.axis).clamp(-1.0, 1.0).acos().to_degrees();
        errors.end_mm[part.index()] = (a.end() - b.end()).norm() * 1e3;
        errors.statuses[part.index()] = e.parts[part.index()].status;
        errors.points[part.index()] = e.parts[part.index()].points;
        // Constraint maintenance: every child starts where its parent's joint is.
        if let Some(j) = part.joint() {
            let joint = j.position(&e.pose.keypoints);
            let expected = if part == Keypart::Head {
                // The head cylinder starts a neck length above its joint.
                joint + a.axis.into_inner() * model.neck_length
            } else {
                joint
            };
            assert!((a.base - expected).norm() < 1e-9, "{part:?} detached");
        }
        assert_ne!(e.nodes[part.index()], NodeStatus::Absent);
    }
    errors
}

#[test]
fn hierarchical_estimate_matches_the_synthetic_person() {
    let mut all = Vec::new();
    for seed in 1..=8 {
        let e = run(seed, 2);
        for part in Keypart::ALL {
            let i = part.index();
            eprintln!(
                "seed {seed} {:16} {:?} pts {:5} axis {:6.2} deg end {:6.1} mm",
                part.name(),
                e.statuses[i],
                e.points[i],
                e.axis_deg[i],
                e.end_mm[i]
            );
            assert!(matches!(
                e.statuses[i],
                PartStatus::Converged | PartStatus::IterationLimit
            ));
            // About twice the worst seen over these seeds (cylinder person, exact depth,
            // 1 px detector noise): axis 6.2 deg, end 24 mm.
            assert!(
                e.axis_deg[i] < 12.0,
                "seed {seed} {part:?} axis {}",
                e.axis_deg[i]
            );
            assert!(
                e.end_mm[i] < 50.0,
                "seed {seed} {part:?} end {}",
                e.end_mm[i]
            );
            all.push(e.axis_deg[i]);
        }
    }
    all.sort_by(f64::total_cmp);
    let median = all[all.len() / 2];
    eprintln!(
        "median axis error {median:.2} deg over {} keyparts",
        all.len()
    );
    assert!(median < 3.0, "median axis error {median}");
}

#[test]
fn robot_points_never_reach_registration() {
    let model = BodyModel::default();
    let f = synth::SyntheticFrame::new(3, 2, 5).unwrap();
    let (pose, views, kf) = (&f.pose, f.views(), &f.keypoints);
    // A "link" straight through the torso's front.
    let c = pose.cylinder(Keypart::Torso).center();
    let link = hct_core::geometry::Capsule::new(
        c + nalgebra::Vector3::new(0.3, -0.3, 0.0),
        c + nalgebra::Vector3::new(0.0, 0.3, 0.1),
        0.06,
    )
    .unwrap();
    let settings = BodySettings::default();
    let body = sense(&model, &views, kf, &[link]).unwrap();
    let padded = link.padded(settings.preprocess.robot_padding);
    let mut total = 0;
    for part in Keypart::ALL {
        for p in body.clouds.get(part) {
            assert!(!padded.contains(p), "{part:?} kept a robot point");
            total += 1;
        }
    }
    let without = sense(&model, &views, kf, &[]).unwrap();
    let before: usize = Keypart::ALL
        .iter()
        .map(|p| without.clouds.get(*p).len())
        .sum();
    assert!(
        total < before,
        "the capsule removed nothing ({total} vs {before})"
    );
}

/// Extension (issue 14): the cell's static boxes are background: no keypart cloud keeps a
/// point within `background_padding` of one, and a box through the person removes points;
/// a box that is not finite is an error.
#[test]
fn background_boxes_never_reach_registration() {
    use hct_core::cloud::BackgroundBox;
    let model = BodyModel::default();
    let f = synth::SyntheticFrame::new(3, 2, 5).unwrap();
    let (pose, views, kf) = (&f.pose, f.views(), &f.keypoints);
    let c = pose.cylinder(Keypart::Torso).center();
    // A "table" through the person's middle, turned 30° about z.
    let table = BackgroundBox {
        center: c,
        half: nalgebra::Vector3::new(0.5, 0.5, 0.05),
        yaw: 0.5,
    };
    let mut settings = BodySettings::default();
    settings.preprocess.background = vec![table];
    let run = |settings: &BodySettings| {
        sense_body(
            &hct_core::pipeline::BodyInput {
                model: &model,
                views: &views,
                keypoints: kf,
                sampler: &DiscMean::default(),
                robot: &[],
                previous: &BodyState::default(),
            },
            settings,
        )
    };
    let body = run(&settings).unwrap();
    let pad = settings.preprocess.background_padding;
    let mut total = 0;
    for part in Keypart::ALL {
        for p in body.clouds.get(part) {
            assert!(!table.near(p, pad), "{part:?} kept a point on the table");
            total += 1;
        }
    }
    let before: usize = Keypart::ALL
        .iter()
        .map(|p| run(&BodySettings::default()).unwrap().clouds.get(*p).len())
        .sum();
    assert!(
        total < before,
        "the box removed nothing ({total} vs {before})"
    );
    settings.preprocess.background[0].half.x = f64::NAN;
    assert!(run(&settings).is_err());
    settings.preprocess.background[0].half.x = 0.5;
    settings.preprocess.background[0].center.y = f64::INFINITY;
    assert!(run(&settings).is_err());
}

#[test]
fn bad_input_and_nothing_to_see() {
    use hct_core::keypart::KeypartClouds;
    use hct_core::tree::{estimate_tree, TreeSettings};
    let model = BodyModel::default();
    let f = synth::SyntheticFrame::new(1, 2, 1).unwrap();
    let (pose, views, kf) = (&f.pose, f.views(), &f.keypoints);
    // One view for a two-camera keypoint frame.
    let e = sense(&model, &views[..1], kf, &[]);
    assert!(matches!(
        e,
        Err(hct_core::HctError::DimensionMismatch { .. })
    ));
    // Settings of the checks on the lifts out of range.
    for bad in [
        BodySettings {
            face_from_behind: Some(1.5),
            ..Default::default()
        },
        BodySettings {
            face_from_behind: Some(f64::NAN),
            ..Default::default()
        },
        BodySettings {
            limb_length_gate: Some(hct_core::pipeline::LimbLengthGate {
                relative: -0.1,
                absolute: 0.03,
                face: true,
                torso: true,
            }),
            ..Default::default()
        },
        // A depth pass-through that passes nothing, or reaches behind the camera.
        BodySettings {
            depth_range: (6.0, 0.2),
            ..Default::default()
        },
        BodySettings {
            depth_range: (-0.1, 6.0),
            ..Default::default()
        },
        BodySettings {
            depth_range: (f64::NAN, 6.0),
            ..Default::default()
        },
    ] {
        let e = sense_body(
            &hct_core::pipeline::BodyInput {
                model: &model,
                views: &views,
                keypoints: kf,
                sampler: &DiscMean::default(),
                robot: &[],
                previous: &BodyState::default(),
            },
            &bad,
        );
        assert!(
            matches!(e, Err(hct_core::HctError::InvalidSetting { .. })),
            "{e:?}"
        );
    }
    // A first frame: nothing is present yet (the window needs more than one frame).
    let b = sense(&model, &views, kf, &[]).unwrap();
    assert!(b.observed.iter().all(|o| !o) && b.estimate.is_none());
    // Observed parts but no shoulder or hip keypoint: the torso cannot be placed.
    let none = [None; hct_core::body::Keypoint::COUNT];
    let clouds = KeypartClouds::default();
    let r = estimate_tree(
        &model,
        &none,
        &clouds,
        &[true; Keypart::COUNT],
        &BodyState::default(),
        &TreeSettings::default(),
    )
    .unwrap();
    assert!(r.is_none());
    // Non-finite cloud points are an error.
    let mut kp = [None; hct_core::body::Keypoint::COUNT];
    for k in [
        hct_core::body::Keypoint::LeftShoulder,
        hct_core::body::Keypoint::RightShoulder,
        hct_core::body::Keypoint::LeftHip,
        hct_core::body::Keypoint::RightHip,
    ] {
        kp[k.index()] = Some(pose.keypoint(k));
    }
    let mut bad = KeypartClouds::default();
    bad.clouds[0] = vec![nalgebra::Point3::new(f64::NAN, 0.0, 0.0); 20];
    assert!(estimate_tree(
        &model,
        &kp,
        &bad,
        &[true; Keypart::COUNT],
        &BodyState::default(),
        &TreeSettings::default()
    )
    .is_err());
    // Torso only from keypoints, nothing else observed: every other node absent.
    let mut obs = [false; Keypart::COUNT];
    obs[0] = true;
    let t = estimate_tree(
        &model,
        &kp,
        &KeypartClouds::default(),
        &obs,
        &BodyState::default(),
        &TreeSettings::default(),
    )
    .unwrap()
    .unwrap();
    assert_eq!(t.parts[0].status, PartStatus::TooFewPoints);
    assert!(t.parts[1..].iter().all(|p| p.status == PartStatus::Absent));
}
