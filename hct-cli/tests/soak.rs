//! Memory soak (issue 19): 10⁵ frames of the whole recognition loop — the simulated cell,
//! perception (keypoints, fusion, the tree), the human belief and the active gaze
//! scheduler — at a reduced resolution, its resident set sampled as it runs. After the
//! warm-up (the first 2·10⁴ frames: the metrics' exact samples fill to their cap and turn
//! into histograms, [`hct_cli::stats::Sample`]) it must grow by less than 1 MB.
//!
//! Slow (minutes in release): `cargo test --release -p hct-cli --test soak -- --ignored
//! --nocapture`; `HCT_SOAK_FRAMES` sets the frame count.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_cli::experiment::{run_trial, VisualSystem};
use hct_sim::scene::Scene;

/// Resident set size in bytes (Linux `/proc/self/statm`; `None` elsewhere).
fn rss_bytes() -> Option<u64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096)
}

#[test]
#[ignore = "a soak of 10^5 frames: minutes in release (see the file's header)"]
fn the_loop_runs_in_flat_memory() {
    let Some(_) = rss_bytes() else {
        eprintln!("no /proc/self/statm here: the soak measures nothing on this system");
        return;
    };
    let frames: f64 = std::env::var("HCT_SOAK_FRAMES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1e5);
    let mut scene = Scene::paper_scenes().unwrap()[1].clone();
    scene.duration = frames / scene.fps;
    scene.resolution_scale = 0.25;
    let sys = VisualSystem::by_name("multi-active", &scene).unwrap();
    let warm_up = (frames as usize / 5).max(1);
    let mut warm: Option<u64> = None;
    let mut peak_after = 0u64;
    let mut trace = Vec::with_capacity(128);
    let start = std::time::Instant::now();
    let result = run_trial(&scene, &sys, 11, &Default::default(), &mut |f, total| {
        if f % 1000 == 0 || f == total {
            let rss = rss_bytes().unwrap_or(0);
            if f >= warm_up {
                warm.get_or_insert(rss);
                peak_after = peak_after.max(rss);
            }
            if trace.len() < trace.capacity() {
                trace.push((f, rss));
            }
        }
    })
    .unwrap();
    let warm = warm.unwrap();
    let end = rss_bytes().unwrap();
    for (f, rss) in trace.iter().step_by(10) {
        eprintln!("frame {f:>7}: RSS {:.2} MB", *rss as f64 / 1e6);
    }
    eprintln!(
        "{} frames in {:.0} s; RSS at warm-up (frame {warm_up}) {:.2} MB, peak after {:.2} MB, at the end {:.2} MB; tree samples {} (exact kept: {})",
        result.frames,
        start.elapsed().as_secs_f64(),
        warm as f64 / 1e6,
        peak_after as f64 / 1e6,
        end as f64 / 1e6,
        result.metrics.tree_mm.len(),
        result.metrics.tree_mm.values().is_some(),
    );
    assert_eq!(result.frames, frames as usize);
    assert!(
        peak_after.saturating_sub(warm) < 1_000_000,
        "RSS grew by {:.2} MB after warm-up",
        (peak_after - warm) as f64 / 1e6
    );
}
