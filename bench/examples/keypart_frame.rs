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
use hct_core::pipeline::{sense_body, BodySettings};
use hct_core::synth;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .map_or(20, |s| s.parse().expect("a count"));
    let model = BodyModel::default();
    let f = synth::SyntheticFrame::new(1, 2, 5).unwrap();
    let (views, kf) = (f.views(), &f.keypoints);
    let settings = BodySettings::default();
    let t = std::time::Instant::now();
    let mut points = 0;
    for _ in 0..n {
        let b = sense_body(
            &model,
            &views,
            kf,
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
