//! How far the simulated person's body surface reaches outside the body model's keypart
//! cylinders at the person's own pose: the measurement behind
//! `hct_core::tree::uncertainty::SHAPE_MARGINS`.
//!
//! `cargo run --release -p hct-cli --example shape_margin -- [PERSONS] [FRAMES]` (12 and 40 by
//! default): seeded persons (1.55–1.95 m) in the avoidance scene's phases; per frame about 900
//! points per m² on the body's outer surface (`hct_sim::person::human_shapes`), each counted
//! for the keypart that owns the envelope cylinder nearest to it (`BodyPose::envelope`: a
//! hand or foot for its lower limb, the neck for the head, the girdles for the torso);
//! printed per keypart: the distance outside that cylinder as a fraction of the keypart's
//! radius, median, p90, p99 and max.

use hct_core::body::Keypart;
use hct_core::rng::SplitMix64;
use hct_sim::cell::Cell;
use hct_sim::scene::Scene;

/// How far the simulated body's surface lies outside the model cylinders at its own pose.
#[derive(Debug, clap::Parser)]
struct Cli {
    /// Seeded persons.
    #[arg(default_value_t = 12)]
    persons: u64,
    /// Frames per person.
    #[arg(default_value_t = 40)]
    frames: usize,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cli = <Cli as clap::Parser>::parse();
    let (persons, frames) = (cli.persons, cli.frames);
    let base = Scene::avoidance_scene()?;
    let phases = hct_cli::avoid::phase_names(&base).len().max(1);
    let mut outside: Vec<Vec<f64>> = vec![Vec::new(); Keypart::COUNT];
    for seed in 1..=persons {
        let scene = base.phase_scene(seed as usize % phases)?;
        let mut cell = Cell::new(&scene, seed)?;
        let mut rng = SplitMix64::new(seed);
        for _ in 0..frames {
            let f = cell.step_with_arm(&[], None)?;
            let solids = hct_sim::person::human_shapes(&f.truth.pose, cell.motion().height());
            let envelope: Vec<_> = f.truth.pose.envelope().collect();
            for p in hct_cli::safety::surface_samples(&solids, 900.0, &mut rng) {
                let Some((c, part)) = envelope
                    .iter()
                    .min_by(|a, b| a.0.signed_distance(&p).total_cmp(&b.0.signed_distance(&p)))
                else {
                    continue;
                };
                let j = part.index();
                outside[j].push(c.signed_distance(&p).max(0.0) / f.truth.pose.cylinders[j].radius);
            }
        }
    }
    println!("distance outside the nearest keypart cylinder, in its radii");
    println!("| keypart | points | median | p90 | p99 | max |");
    println!("|---|---|---|---|---|---|");
    for (part, v) in Keypart::ALL.iter().zip(&mut outside) {
        if v.is_empty() {
            continue;
        }
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[(p * (v.len() - 1) as f64).round() as usize];
        println!(
            "| {part:?} | {} | {:.3} | {:.3} | {:.3} | {:.3} |",
            v.len(),
            q(0.5),
            q(0.9),
            q(0.99),
            q(1.0)
        );
    }
    Ok(())
}
