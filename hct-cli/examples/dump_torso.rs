//! Finds a frame of the single-fixed system in scene 1 where registration *without* the ICP
//! trust region throws the torso away, and prints that frame's tree input as JSON (the
//! fixture of hct-core's `tree_regression` test).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]
use hct_core::body::{BodyModel, BodyState, Keypart};
use hct_core::depth::DiscMean;
use hct_core::icp::IcpSettings;
use hct_core::pipeline::{
    sense_body, BodySettings, CameraView, HeatmapDetector, KeypointDetector, KeypointEstimator,
};
use hct_core::tree::{estimate_tree, TreeSettings};
use hct_sim::cell::Cell;
use hct_sim::detector::SimHeatmapModel;
use hct_sim::scene::Scene;
fn main() {
    let scene = Scene::paper_scenes().unwrap()[0].clone();
    let sys = hct_cli::VisualSystem::single_fixed();
    let scene = sys.scene_for(&scene).unwrap();
    let mut cell = Cell::new(&scene, 1000).unwrap();
    let mut det = HeatmapDetector {
        model: SimHeatmapModel::new(scene.detector, 1000),
        decode: Default::default(),
    };
    let mut est = KeypointEstimator::paper(1).unwrap();
    let model = BodyModel::default();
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
        det.model.set_truth(&f.truth);
        let d = det.detect(0, &f.frames[0]).unwrap();
        let views = [CameraView {
            camera: &f.frames[0].camera,
            depth: &f.frames[0].depth,
            detections: &d,
        }];
        let kf = est.estimate(&views).unwrap();
        let body = sense_body(
            &model,
            &views,
            &kf,
            &DiscMean::default(),
            &f.robot_envelopes,
            &BodyState::default(),
            &BodySettings::default(),
        )
        .unwrap();
        let fused = kf.fused.map(|x| x.map(|x| x.position));
        let Some(e) = estimate_tree(
            &model,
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
