//! Runs the keypart stage on one seeded synthetic frame N times (default 20), for
//! instruction counts that do not depend on the machine's load:
//!
//! ```text
//! cargo build --release -p hct-bench --example keypart_frame
//! valgrind --tool=callgrind target/release/examples/keypart_frame 20
//! ```
//!
//! `--no-face-gate` leaves the face keypoints untested against the shoulders,
//! `--unchecked` every lift untested (the limb-length gate and the face seen from behind),
//! `--stride N` extracts every N-th pixel of each row and column, `--no-recycle` drops each
//! frame's output instead of handing it back to the workspace.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::{BodyModel, BodyState};
use hct_core::depth::DiscMean;
use hct_core::pipeline::{sense_body_with, BodyInput, BodySettings, BodyWorkspace};
use hct_core::synth;

/// The keypart stage on one seeded synthetic frame, N times.
#[derive(Debug, clap::Parser)]
struct Cli {
    /// Frames.
    #[arg(default_value_t = 20)]
    n: usize,
    /// Leaves the face keypoints untested against the shoulders.
    #[arg(long)]
    no_face_gate: bool,
    /// Leaves every lift untested (the limb-length gate and the face seen from behind).
    #[arg(long)]
    unchecked: bool,
    /// Extracts every N-th pixel of each row and column.
    #[arg(long)]
    stride: Option<u32>,
    /// Drops each frame's output instead of handing it back to the workspace.
    #[arg(long)]
    no_recycle: bool,
}

fn main() {
    let cli = <Cli as clap::Parser>::parse();
    let n = cli.n;
    let model = BodyModel::default();
    let f = synth::SyntheticFrame::new(1, 2, 5).unwrap();
    let (views, kf) = (f.views(), &f.keypoints);
    let mut settings = BodySettings::default();
    if cli.no_face_gate {
        if let Some(g) = settings.limb_length_gate.as_mut() {
            g.face = false;
        }
    }
    if cli.unchecked {
        settings.limb_length_gate = None;
        settings.face_from_behind = None;
    }
    // `--stride N`: every N-th pixel of each row and column becomes a point.
    if let Some(n) = cli.stride {
        settings.preprocess.pixel_stride = n;
    }
    // Working memory kept across frames, as a frame loop keeps it.
    let mut workspace = BodyWorkspace::default();
    let mut times = Vec::with_capacity(n);
    let mut points = 0;
    for _ in 0..n {
        let t = std::time::Instant::now();
        let b = sense_body_with(
            &mut workspace,
            &BodyInput {
                model: &model,
                views: &views,
                keypoints: kf,
                sampler: &DiscMean::default(),
                robot: &[],
                previous: &BodyState::default(),
            },
            &settings,
        )
        .unwrap();
        times.push(t.elapsed().as_secs_f64() * 1e3);
        points = b.clouds.clouds.iter().map(Vec::len).sum();
        // As a frame loop does: the output's buffers go back for the next frame.
        if !cli.no_recycle {
            workspace.recycle(b);
        }
    }
    times.sort_by(f64::total_cmp);
    let q = |f: f64| times[((n - 1) as f64 * f) as usize];
    println!(
        "{n} frames, {points} points after preprocessing, ms per frame: min {:.3} p10 {:.3} median {:.3} mean {:.3}",
        q(0.0),
        q(0.1),
        q(0.5),
        times.iter().sum::<f64>() / n as f64
    );
}
