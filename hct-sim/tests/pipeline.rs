//! `BodyPipeline` on the simulated cell: the one call gives what the stages called by hand
//! give (the estimator's own depth sampler in the keypart stage, the last estimate as the
//! next start), and a body near the true person.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::{BodyModel, BodyState};
use hct_core::depth::DiscMean;
use hct_core::fusion::ConfidenceWeightedFusion;
use hct_core::pipeline::{
    sense_body_with, BodyInput, BodyPipeline, BodySettings, BodyWorkspace, CameraView,
    HeatmapDetector, KeypointDetector, KeypointEstimator, KeypointPipeline,
};
use hct_sim::cell::Cell;
use hct_sim::detector::SimHeatmapModel;
use hct_sim::scene::Scene;

#[test]
fn one_call_gives_what_the_stages_give_and_tracks_the_person() {
    let mut scene = Scene::paper_scenes().unwrap()[0].clone();
    scene.resolution_scale = 0.5;
    let n = scene.cameras.len();
    let detector = || HeatmapDetector {
        model: SimHeatmapModel::new(scene.detector, 9),
        decode: Default::default(),
    };
    let estimator = || {
        KeypointEstimator::new(
            n,
            Default::default(),
            DiscMean::default(),
            ConfidenceWeightedFusion,
        )
        .unwrap()
    };
    let settings = BodySettings::default();
    let model = BodyModel::default();
    let mut pipeline = BodyPipeline::new(
        KeypointPipeline::new(detector(), estimator()),
        model.clone(),
        settings.clone(),
    )
    .unwrap();
    // The same stages by hand.
    let (mut det, mut est) = (detector(), estimator());
    let mut workspace = BodyWorkspace::default();
    let mut previous = BodyState::default();
    let mut cell = Cell::new(&scene, 9).unwrap();
    let mut errors = Vec::new();
    for _ in 0..40 {
        let f = cell.step(&[]).unwrap();
        pipeline.stages.detector.model.set_truth(&f.truth);
        let got = pipeline.process(&f.frames, &f.robot_envelopes).unwrap();
        det.model.set_truth(&f.truth);
        let detections: Vec<_> = (0..n)
            .map(|i| det.detect(i, &f.frames[i]).unwrap())
            .collect();
        let views: Vec<CameraView<'_>> = f
            .frames
            .iter()
            .zip(&detections)
            .map(|(fr, d)| CameraView {
                camera: &fr.camera,
                depth: &fr.depth,
                detections: d,
            })
            .collect();
        let keypoints = est.estimate(&views).unwrap();
        let want = sense_body_with(
            &mut workspace,
            &BodyInput {
                model: &model,
                views: &views,
                keypoints: &keypoints,
                sampler: est.sampler(),
                robot: &f.robot_envelopes,
                previous: &previous,
            },
            &settings,
        )
        .unwrap();
        assert_eq!(
            got.estimate.as_ref().map(|e| &e.state),
            want.estimate.as_ref().map(|e| &e.state)
        );
        if let Some(e) = &want.estimate {
            previous = e.state.clone();
        }
        if let Some(pose) = pipeline.pose() {
            for (a, b) in pose.keypoints.iter().zip(&f.truth.pose.keypoints) {
                errors.push((a - b).norm());
            }
        }
    }
    assert!(
        errors.len() > 17 * 20,
        "estimates in {} frames",
        errors.len() / 17
    );
    errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    assert!(median < 0.06, "median tree keypoint error {median} m");
    pipeline.reset();
    assert!(pipeline.pose().is_none());
}
