//! Regression: a one-sided torso cloud from the simulated cell (a person who is not made of
//! cylinders, seen by one camera) on which undamped Gauss–Newton registration diverged.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::{BodyModel, BodyState, Keypart, Keypoint};
use hct_core::icp::IcpSettings;
use hct_core::keypart::KeypartClouds;
use hct_core::tree::{estimate_tree, TreeSettings};
use nalgebra::Point3;

struct Fixture {
    keypoints: [Option<Point3<f64>>; Keypoint::COUNT],
    observed: [bool; Keypart::COUNT],
    clouds: KeypartClouds,
    truth: Point3<f64>,
}

fn fixture() -> Fixture {
    let text = include_str!("data/torso_one_sided.json");
    let v: serde_json::Value = serde_json::from_str(text).unwrap();
    let p = |x: &serde_json::Value| {
        let a: Vec<f64> = serde_json::from_value(x.clone()).unwrap();
        Point3::new(a[0], a[1], a[2])
    };
    let kps = v["keypoints"].as_array().unwrap();
    let keypoints = std::array::from_fn(|i| (!kps[i].is_null()).then(|| p(&kps[i])));
    let obs = v["observed"].as_array().unwrap();
    let observed = std::array::from_fn(|i| obs[i].as_bool().unwrap());
    let mut clouds = KeypartClouds::default();
    for (i, c) in v["clouds"].as_array().unwrap().iter().enumerate() {
        clouds.clouds[i] = c.as_array().unwrap().iter().map(p).collect();
    }
    Fixture {
        keypoints,
        observed,
        clouds,
        truth: p(&v["truth_torso_center"]),
    }
}

fn torso_error(settings: &TreeSettings) -> f64 {
    let f = fixture();
    let e = estimate_tree(
        &BodyModel::default(),
        &f.keypoints,
        &f.clouds,
        &f.observed,
        &BodyState::default(),
        settings,
    )
    .unwrap()
    .unwrap();
    (e.pose.cylinders[0].center() - f.truth).norm()
}

#[test]
fn trust_region_keeps_the_torso_in_place() {
    let err = torso_error(&TreeSettings::default());
    assert!(err < 0.15, "torso centre {err} m from the truth");
}

#[test]
fn without_the_trust_region_this_frame_diverges() {
    // The fixture still shows the failure it guards against.
    let loose = TreeSettings {
        icp: IcpSettings {
            max_step: (1e9, 1e9),
            max_motion: (1e9, 1e9),
            ..IcpSettings::default()
        },
        ..TreeSettings::default()
    };
    assert!(torso_error(&loose) > 1.0);
}
