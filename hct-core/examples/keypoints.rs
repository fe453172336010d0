//! The perception pipeline on seeded synthetic frames: a cylinder-model person seen by one or
//! more D435-like cameras, depth ray-cast exactly, detections = projected keypoints with
//! pixel noise. Runs keypoint state estimation (presence, depth slice, lift, fusion) and the
//! keypart stage (masks, clouds, preprocessing, the hierarchically connected tree) and prints
//! the fused keypoints' 3D error and each keypart's axis error.
//!
//! ```text
//! cargo run --release -p hct-core --example keypoints -- [--seed N] [--frames N] [--cameras N]
//! ```
//!
//! The lifted keypoint lies on the body's *surface* (the depth camera sees the skin, not the
//! joint centre), so its error is about one cylinder radius along the viewing ray: the paper's
//! lift has this bias by construction; the keypart registration that follows is what
//! corrects it.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::time::Instant;

use hct_core::body::{BodyModel, BodyState, Keypart, Keypoint};
use hct_core::depth::DiscMean;
use hct_core::pipeline::{sense_body, BodyInput, BodySettings, CameraView, KeypointEstimator};
use hct_core::synth;

/// The keypoint stage and the tree on seeded synthetic frames.
#[derive(Debug, clap::Parser)]
struct Cli {
    /// Seed of the synthetic person and detections.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Frames.
    #[arg(long, default_value_t = 200)]
    frames: usize,
    /// Cameras.
    #[arg(long, default_value_t = 2)]
    cameras: usize,
}

fn main() -> Result<(), hct_core::HctError> {
    let cli = <Cli as clap::Parser>::parse();
    let (seed, frames, n_cams) = (cli.seed, cli.frames, cli.cameras);

    let mut rng = synth::SplitMix64::new(seed);
    let cameras = synth::camera_rig(n_cams)?;
    let mut est = KeypointEstimator::paper(n_cams)?;
    let mut errors: Vec<Vec<f64>> = vec![Vec::new(); Keypoint::COUNT];
    let mut present_frames = 0usize;
    let mut estimate_time = 0.0;
    let mut body_time = 0.0;
    let model = BodyModel::default();
    let mut axis_errors: Vec<Vec<f64>> = vec![Vec::new(); Keypart::COUNT];
    let mut previous = BodyState::default();
    let mut state = synth::random_person(&mut rng);
    for frame in 0..frames {
        // A new pose every 10 frames (1 s at the paper's 10 fps).
        if frame % 10 == 0 {
            state = synth::random_person(&mut rng);
        }
        let pose = synth::default_pose(&state)?;
        let depth: Vec<_> = cameras
            .iter()
            .map(|c| synth::render_depth(c, &pose, 0.0))
            .collect::<Result<_, _>>()?;
        let dets: Vec<_> = cameras
            .iter()
            .map(|c| synth::detections(c, &pose, 0.85, 1.0, &mut rng))
            .collect::<Result<_, _>>()?;
        let views: Vec<_> = (0..n_cams)
            .map(|i| CameraView {
                camera: &cameras[i],
                depth: &depth[i],
                detections: &dets[i],
            })
            .collect();
        let t = Instant::now();
        let out = est.estimate(&views)?;
        estimate_time += t.elapsed().as_secs_f64();
        for (kp, fused) in out.existing() {
            present_frames += 1;
            errors[kp.index()].push((fused.position - pose.keypoint(kp)).norm() * 1000.0);
        }
        let t = Instant::now();
        let body = sense_body(
            &BodyInput {
                model: &model,
                views: &views,
                keypoints: &out,
                sampler: &DiscMean::default(),
                robot: &[],
                previous: &previous,
            },
            &BodySettings::default(),
        )?;
        body_time += t.elapsed().as_secs_f64();
        if let Some(e) = body.estimate {
            for part in Keypart::ALL {
                let (a, b) = (e.pose.cylinder(part), pose.cylinder(part));
                axis_errors[part.index()]
                    .push(a.axis.dot(&b.axis).clamp(-1.0, 1.0).acos().to_degrees());
            }
            previous = e.state;
        }
    }

    println!("hct-core keypoint estimation: seed {seed}, {frames} frames, {n_cams} camera(s)");
    println!("| keypoint | fused in | mean error (mm) | p95 (mm) |");
    println!("|---|---|---|---|");
    let mut all = Vec::new();
    for kp in Keypoint::ALL {
        let e = &mut errors[kp.index()];
        all.extend_from_slice(e);
        let (mean, p95) = stats(e);
        println!("| {} | {} | {mean:.1} | {p95:.1} |", kp.name(), e.len());
    }
    let (mean, p95) = stats(&mut all);
    println!("| all | {present_frames} | {mean:.1} | {p95:.1} |");
    println!(
        "estimator time: {:.2} µs per frame (presence + depth slice + lift + fusion)",
        1e6 * estimate_time / frames as f64
    );
    println!();
    println!("| keypart | estimated in | mean axis error (deg) | p95 (deg) |");
    println!("|---|---|---|---|");
    for part in Keypart::ALL {
        let e = &mut axis_errors[part.index()];
        let (mean, p95) = stats(e);
        println!("| {} | {} | {mean:.2} | {p95:.2} |", part.name(), e.len());
    }
    println!(
        "keypart stage time: {:.2} ms per frame (masks + clouds + preprocessing + tree)",
        1e3 * body_time / frames as f64
    );
    Ok(())
}

fn stats(e: &mut [f64]) -> (f64, f64) {
    if e.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    e.sort_by(f64::total_cmp);
    let mean = e.iter().sum::<f64>() / e.len() as f64;
    let p95 = e[((e.len() as f64 * 0.95).ceil() as usize).clamp(1, e.len()) - 1];
    (mean, p95)
}
