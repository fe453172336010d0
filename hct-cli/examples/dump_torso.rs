//! Finds a frame of the single-fixed system in scene 1 where registration *without* the ICP
//! trust region throws the torso away, and prints that frame's tree input as JSON (the
//! fixture of hct-core's `tree_regression` test).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]
use hct_cli::experiment::{Perceived, Perception};
use hct_core::body::{BodyState, Keypart};
use hct_core::icp::IcpSettings;
use hct_core::pipeline::BodySettings;
use hct_core::tree::{estimate_tree, TreeSettings};
use hct_sim::cell::Cell;
use hct_sim::scene::Scene;
fn main() {
    let scene = Scene::paper_scenes().unwrap()[0].clone();
    let sys = hct_cli::VisualSystem::single_fixed();
    let scene = sys.scene_for(&scene).unwrap();
    let mut cell = Cell::new(&scene, 1000).unwrap();
    // Default keypart settings: the fixture was made with them.
    let mut perception = Perception::new(&scene, 1000, &Default::default()).unwrap();
    perception.settings = BodySettings::default();
    let loose = TreeSettings {
        icp: IcpSettings {
            max_step: (1e9, 1e9),
            max_motion: (1e9, 1e9),
            ..IcpSettings::default()
        },
        ..TreeSettings::default()
    };
    for _ in 0..100 {
        let f = cell.step(&[]).unwrap();
        let Perceived {
            keypoints: kf,
            body,
            ..
        } = perception.step(&f, &BodyState::default()).unwrap();
        let fused = kf.fused.map(|x| x.map(|x| x.position));
        let Some(e) = estimate_tree(
            &perception.model,
            &fused,
            &body.clouds,
            &body.observed,
            &BodyState::default(),
            &loose,
        )
        .unwrap() else {
            continue;
        };
        let c = e.pose.cylinders[0].center();
        let t = f.truth.pose.cylinders[0].center();
        if (c - t).norm() > 1.0 {
            let r = |v: f64| (v * 1e4).round() / 1e4;
            let clouds: Vec<Vec<[f64; 3]>> = Keypart::ALL
                .iter()
                .map(|p| {
                    body.clouds
                        .get(*p)
                        .iter()
                        .step_by(1)
                        .map(|q| [r(q.x), r(q.y), r(q.z)])
                        .collect()
                })
                .collect();
            let kps: Vec<Option<[f64; 3]>> = fused
                .iter()
                .map(|k| k.map(|q| [r(q.x), r(q.y), r(q.z)]))
                .collect();
            println!(
                "{}",
                serde_json::json!({"keypoints": kps, "observed": body.observed, "clouds": clouds, "truth_torso_center": [t.x, t.y, t.z]})
            );
            eprintln!("t={} loose torso at {c} truth {t}", f.time);
            return;
        }
    }
    eprintln!("no divergent frame");
}
