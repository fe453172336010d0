//! hct's half of the OctoMap comparison (`bash bench/octomap/compare.sh` runs both halves).
//!
//! Renders one frame of the simulated cell (scene 2, camera 0, 640×480 with D435 noise:
//! room, table, arm and person), back-projects every valid pixel to the world frame, writes
//! the cloud to `bench/out/occupancy_cloud.bin` (little-endian f64: origin, then N × 3) and
//! times hct's [`OccupancyMap::insert_cloud`] on it at 2 cm, with free-space rays and
//! without (median of repeats, one thread, a new map each time as OctoMap's timing does),
//! and with rays on two threads.
//! With `--compare FILE` it reads OctoMap's occupied cell centres (written by the C++ half)
//! and prints how many cells the two maps share.
//!
//! ```text
//! cargo run --release -p hct-bench --example occupancy_bench -- [--resolution 0.02] [--reps 7] [--compare FILE]
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::collections::HashSet;
use std::io::{Read, Write};
use std::path::Path;
use std::time::Instant;

use hct_plan::occupancy::{OccupancyMap, OccupancySettings};
use hct_sim::cell::Cell;
use hct_sim::scene::Scene;
use nalgebra::{Point2, Point3};

/// hct's half of the OctoMap comparison.
#[derive(Debug, clap::Parser)]
struct Cli {
    /// Cell size, metres.
    #[arg(long, default_value_t = 0.02)]
    resolution: f64,
    /// Repeats of each timing (the median is printed).
    #[arg(long, default_value_t = 7)]
    reps: usize,
    /// OctoMap's occupied cell centres (written by the C++ half) to compare with.
    #[arg(long)]
    compare: Option<std::path::PathBuf>,
}

fn main() {
    let cli = <Cli as clap::Parser>::parse();
    let (resolution, reps) = (cli.resolution, cli.reps);
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("out");
    std::fs::create_dir_all(&out).unwrap();

    let scene = Scene::paper_scenes().unwrap()[1].clone();
    let mut cell = Cell::new(&scene, 1).unwrap();
    let mut frame = cell.step(&[]).unwrap();
    for _ in 0..45 {
        frame = cell.step(&[]).unwrap();
    }
    let f = &frame.frames[0];
    let origin = f.camera.pose() * Point3::origin();
    let mut pts = Vec::new();
    let d = &f.depth;
    for v in 0..d.height() {
        for u in 0..d.width() {
            if let Some(z) = d.depth(u, v) {
                let px = Point2::new(f64::from(u) + 0.5, f64::from(v) + 0.5);
                pts.push(f.camera.back_project_world(&px, f64::from(z)).unwrap());
            }
        }
    }
    let path = out.join("occupancy_cloud.bin");
    let mut w = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    for p in std::iter::once(&origin).chain(&pts) {
        for c in p.coords.iter() {
            w.write_all(&c.to_le_bytes()).unwrap();
        }
    }
    drop(w);
    let mean_range = pts.iter().map(|p| (p - origin).norm()).sum::<f64>() / pts.len() as f64;

    let mut rows = Vec::new();
    let mut last = None;
    for (free_space, threads) in [(true, 1), (false, 1), (true, 2)] {
        let s = OccupancySettings {
            resolution,
            free_space,
            threads,
            ..Default::default()
        };
        let mut times = Vec::new();
        for _ in 0..reps {
            let mut map = OccupancyMap::new(s).unwrap();
            let t = Instant::now();
            let stats = map.insert_cloud(&origin, &pts, 0.0).unwrap();
            times.push(t.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(&stats);
            if free_space && threads == 1 {
                last = Some((map, stats));
            }
        }
        times.sort_by(f64::total_cmp);
        rows.push(times[reps / 2]);
    }
    let (map, stats) = last.unwrap();
    println!(
        "{{\"points\": {}, \"mean_range_m\": {:.3}, \"resolution\": {resolution}, \"rays_ms\": {:.2}, \"no_rays_ms\": {:.2}, \"rays_2_threads_ms\": {:.2}, \"hits\": {}, \"misses\": {}, \"occupied\": {}, \"blocks\": {}, \"cloud\": \"{}\"}}",
        pts.len(),
        mean_range,
        rows[0],
        rows[1],
        rows[2],
        stats.hits,
        stats.misses,
        map.occupied().len(),
        map.memory().0,
        path.display()
    );
    if let Some(compare) = &cli.compare {
        let mut bytes = Vec::new();
        std::fs::File::open(compare)
            .unwrap()
            .read_to_end(&mut bytes)
            .unwrap();
        let vals: Vec<f64> = bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        let theirs: HashSet<[i32; 3]> = vals
            .chunks_exact(3)
            .map(|c| map.key(&Point3::new(c[0], c[1], c[2])).unwrap())
            .collect();
        let ours: HashSet<[i32; 3]> = map.occupied().into_iter().collect();
        let both = ours.intersection(&theirs).count();
        println!(
            "{{\"occupied_hct\": {}, \"occupied_octomap\": {}, \"shared\": {}, \"only_hct\": {}, \"only_octomap\": {}}}",
            ours.len(),
            theirs.len(),
            both,
            ours.len() - both,
            theirs.len() - both
        );
    }
}
