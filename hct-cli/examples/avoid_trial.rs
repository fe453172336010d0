//! One avoidance trial per phase of the embedded avoidance scene for one visual system
//! (the closed loop, work in progress for issue 15):
//! `cargo run --release -p hct-cli --example avoid_trial -- [SYSTEM] [SEED] [PHASE] [--trace] [--true-person]`
//! (all phases unless `PHASE`, an index, is given; `--trace` prints every frame: the
//! controller's status, the monitor's scale, the part that set it and its padding;
//! `--true-person` gives the controller the simulator's true person, as `hct avoid --true-person`). A `SEED`
//! written `=N` is a trial's own seed (the `seed` column of `avoidance.md`), used as is.

use hct_cli::avoid::run_avoidance_trial;
use hct_cli::experiment::{trial_seed, VisualSystem};
use hct_sim::scene::Scene;

/// One avoidance trial per phase.
#[derive(Debug, clap::Parser)]
struct Cli {
    /// Visual system.
    #[arg(default_value = "multi-fixed")]
    system: String,
    /// The run's seed, or `=N`: a trial's own seed (the `seed` column of `avoidance.md`).
    #[arg(default_value = "1")]
    seed: String,
    /// Only this phase (an index); all phases without it.
    phase: Option<usize>,
    /// Print every frame: the controller's status, the monitor's scale, the part that set it
    /// and its padding.
    #[arg(long)]
    trace: bool,
    /// Give the controller the simulator's true person.
    #[arg(long)]
    true_person: bool,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cli = <Cli as clap::Parser>::parse();
    let base = Scene::avoidance_scene()?;
    let trace = cli.trace;
    let options = hct_cli::TrialOptions {
        true_person: cli.true_person,
        ..Default::default()
    };
    let sys = cli.system;
    let raw: Option<u64> = cli.seed.strip_prefix('=').map(str::parse).transpose()?;
    let seed: u64 = if raw.is_some() { 0 } else { cli.seed.parse()? };
    let system = VisualSystem::by_name(&sys, &base).ok_or(format!("unknown system `{sys}`"))?;
    let only = cli.phase;
    for ph in 0..hct_cli::avoid::phase_names(&base).len() {
        if only.is_some_and(|o| o != ph) {
            continue;
        }
        let t = std::time::Instant::now();
        let s = raw.unwrap_or_else(|| trial_seed(seed, ph as u64));
        let r = run_avoidance_trial(&base, ph, &system, 0, s, &options)?;
        if trace {
            for c in &r.trace {
                println!(
                    "  t {:5.2} {:?}{} {} scale {} clearance {} binding {} true {:.3} m",
                    c.t,
                    c.status,
                    if c.blocked { " (blocked)" } else { "" },
                    c.plan.map_or(String::new(), |p| format!("plan {p:?}")),
                    c.speed_scale.map_or("-".into(), |k| format!("{k:.2}")),
                    c.clearance.map_or("-".into(), |d| format!("{d:.3}")),
                    c.binding.map_or("-".into(), |(i, p)| format!(
                        "part {i} padded {:.0} mm",
                        p * 1e3
                    )),
                    c.true_separation
                );
            }
        }
        println!(
            "{} {}: success {} contact {} least separation {:.3} m, nominal {:.2} s, \
             completed {:?}, lost {:.2} s, replans {}, ee path {:.2} m, limits {:.2?} \
             (velocity, acceleration, jerk), cycle {:.1}/{:.1} ms (p50/p99), {:.1} s",
            r.system,
            r.phase,
            r.success,
            r.contact,
            r.min_true_separation_m,
            r.nominal_s,
            r.completed_s,
            r.time_lost_s,
            r.replans,
            r.ee_path_m,
            r.limit_ratio,
            r.cycle_ms_p50,
            r.cycle_ms_p99,
            t.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
