//! Runs the keypart stage on one seeded synthetic frame N times (default 20), for
//! instruction counts that do not depend on the machine's load:
//!
//! ```text
//! cargo build --release -p hct-bench --example keypart_frame
//! valgrind --tool=callgrind target/release/examples/keypart_frame 20
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::{BodyModel, BodyState};
use hct_core::depth::DiscMean;
use hct_core::pipeline::{sense_body, BodySettings, CameraView, KeypointEstimator};
use hct_core::synth;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .map_or(20, |s| s.parse().expect("a count"));
    let model = BodyModel::default();
    let mut rng = synth::SplitMix64::new(1);
    let cams = synth::camera_rig(2).unwrap();
    let pose = model
        .forward_kinematics(&synth::random_person(&mut rng))
        .unwrap();
    let depth: Vec<_> = cams
        .iter()
        .map(|c| synth::render_depth(c, &pose, 0.0).unwrap())
        .collect();
    let dets: Vec<_> = cams
        .iter()
        .map(|c| synth::detections(c, &pose, 0.9, 1.0, &mut rng).unwrap())
        .collect();
    let views: Vec<_> = (0..2)
        .map(|i| CameraView {
            camera: &cams[i],
            depth: &depth[i],
            detections: &dets[i],
        })
        .collect();
    let mut est = KeypointEstimator::paper(2).unwrap();
    let mut kf = est.estimate(&views).unwrap();
    for _ in 0..4 {
        kf = est.estimate(&views).unwrap();
    }
    let settings = BodySettings::default();
    let t = std::time::Instant::now();
    let mut points = 0;
    for _ in 0..n {
        let b = sense_body(
            &model,
            &views,
            &kf,
            &DiscMean::default(),
            &[],
            &BodyState::default(),
            &settings,
        )
        .unwrap();
        points = b.clouds.clouds.iter().map(Vec::len).sum();
    }
    println!(
        "{n} frames, {points} points after preprocessing, {:.3} ms per frame",
        t.elapsed().as_secs_f64() * 1e3 / n as f64
    );
}
