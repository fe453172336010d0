//! The closed loop's sense-to-command latency (issue 15): every cycle of seeded avoidance
//! trials (each phase of the embedded avoidance scene, 2 cameras at 640×480, one thread),
//! per stage and in all, as a table of medians and 99th percentiles. The 2D keypoint
//! detector (the simulated network) is timed apart and left out of the cycle, as the
//! target (p50 ≤ 5 ms, p99 ≤ 20 ms) leaves the network out.
//!
//! Run: `cargo bench -p hct-bench --bench control_cycle [-- SYSTEM TRIALS_PER_PHASE]`
//! (default `multi-active 1`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_cli::avoid::{phase_names, run_avoidance_trial, AvoidanceRecord};
use hct_cli::experiment::{quantile, trial_seed, VisualSystem};
use hct_sim::scene::Scene;

/// The closed loop's latency per stage.
#[derive(Debug, clap::Parser)]
struct Cli {
    /// Visual system.
    #[arg(default_value = "multi-active")]
    system: String,
    /// Trials per phase.
    #[arg(default_value_t = 1)]
    trials: usize,
    /// (What `cargo bench` passes.)
    #[arg(long, hide = true)]
    bench: bool,
}

fn main() {
    let cli = <Cli as clap::Parser>::parse();
    let (system, trials) = (cli.system.as_str(), cli.trials);
    let base = Scene::avoidance_scene().unwrap();
    let sys = VisualSystem::by_name(system, &base).expect("a known system");
    let mut records: Vec<AvoidanceRecord> = Vec::new();
    for phase in 0..phase_names(&base).len() {
        for trial in 0..trials {
            let seed = trial_seed(1, (phase * trials + trial) as u64);
            records.push(
                run_avoidance_trial(&base, phase, &sys, trial, seed, &Default::default()).unwrap(),
            );
        }
    }
    let cycles: Vec<f64> = records
        .iter()
        .flat_map(|r| r.cycle_ms.iter().copied())
        .collect();
    println!(
        "control cycle, {system}, {} trials, {} cycles (ms)",
        records.len(),
        cycles.len()
    );
    println!("| stage | mean per cycle |");
    println!("|---|---|");
    let n = records.len() as f64;
    let mean = |f: fn(&AvoidanceRecord) -> f64| records.iter().map(f).sum::<f64>() / n;
    for (name, v) in [
        ("detector (outside)", mean(|r| r.stage_ms.detector)),
        ("perception", mean(|r| r.stage_ms.perception)),
        ("tracking", mean(|r| r.stage_ms.tracking)),
        ("gaze", mean(|r| r.stage_ms.gaze)),
        ("monitor", mean(|r| r.stage_ms.monitor)),
        ("path check", mean(|r| r.stage_ms.check)),
        ("planning", mean(|r| r.stage_ms.planning)),
        ("retiming", mean(|r| r.stage_ms.retiming)),
    ] {
        println!("| {name} | {v:.3} |");
    }
    let p50 = quantile(&cycles, 0.5).unwrap_or(f64::NAN);
    let p99 = quantile(&cycles, 0.99).unwrap_or(f64::NAN);
    println!("| **cycle p50 / p99** | **{p50:.2} / {p99:.2}** (target 5 / 20) |");
    println!(
        "separation the latency costs at 1.6–2.0 m/s: p50 {:.0}–{:.0} mm, p99 {:.0}–{:.0} mm",
        1.6 * p50,
        2.0 * p50,
        1.6 * p99,
        2.0 * p99
    );
}
