//! Prints each robot's links with their envelope capsules and how tight they are: the sum of
//! the capsules' volumes (an upper bound on their union's) over the geometry's enclosed
//! volume.
//!
//! ```text
//! cargo run --release -p hct-core --example robots            # JAKA Zu7 only
//! HCT_MBM_DIR=../shared/data/mbm cargo run --release -p hct-core --example robots
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::path::PathBuf;

use hct_geom::robot::{Geometry, Robot};

fn mesh_volume(m: &hct_geom::mesh::TriMesh) -> f64 {
    m.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| m.vertices[i as usize].coords);
            a.dot(&b.cross(&c)) / 6.0
        })
        .sum::<f64>()
        .abs()
}

fn report(robot: &Robot) {
    println!("\n## {} ({} DOF)", robot.name(), robot.dof());
    println!(
        "| link | geometry | capsules | largest radius (mm) | envelope volume / geometry volume |"
    );
    println!("|---|---|---|---|---|");
    for (link, caps) in robot.links().iter().zip(robot.envelopes()) {
        if caps.is_empty() {
            continue;
        }
        let mut kinds = Vec::new();
        let mut vol = 0.0;
        for col in &link.collisions {
            let (kind, v) = match &col.geometry {
                Geometry::Box(h) => ("box".to_owned(), 8.0 * h.x * h.y * h.z),
                Geometry::Cylinder { radius, length } => (
                    "cylinder".to_owned(),
                    std::f64::consts::PI * radius * radius * length,
                ),
                Geometry::Sphere(r) => (
                    "sphere".to_owned(),
                    4.0 / 3.0 * std::f64::consts::PI * r.powi(3),
                ),
                Geometry::Mesh(m, _) => {
                    (format!("mesh, {} tris", m.triangles.len()), mesh_volume(m))
                }
            };
            kinds.push(kind);
            vol += v;
        }
        let cap_vol: f64 = caps.iter().map(|c| c.volume()).sum();
        let largest = caps.iter().map(|c| c.radius).fold(0.0, f64::max);
        println!(
            "| {} | {} | {} | {:.1} | {:.2} |",
            link.name,
            kinds.join(" + "),
            caps.len(),
            largest * 1e3,
            cap_vol / vol
        );
    }
    for n in robot.notes() {
        println!("note: {n}");
    }
}

fn main() -> Result<(), hct_geom::HctError> {
    report(&Robot::jaka_zu7()?);
    let dir = std::env::var_os("HCT_MBM_DIR").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/mbm"),
        PathBuf::from,
    );
    if !dir.is_dir() {
        println!(
            "\n(MotionBenchMaker robots not found at {}; set HCT_MBM_DIR)",
            dir.display()
        );
        return Ok(());
    }
    for name in ["ur5", "panda"] {
        let mut r = Robot::from_urdf_file(&dir.join(name).join(format!("{name}.urdf")))?;
        r.apply_srdf_file(&dir.join(name).join(format!("{name}.srdf")))?;
        report(&r);
    }
    Ok(())
}
