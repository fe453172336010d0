//! Prints each robot's links with their envelope capsules and how tight they are:
//! envelope volume over the mesh's enclosed volume, and the deepest vertex (0 mm means the mesh
//! touches the capsule's surface: it cannot shrink without leaving the mesh out).
//!
//! ```text
//! cargo run --release -p hct-core --example robots            # JAKA Zu7 only
//! HCT_MBM_DIR=../shared/data/mbm cargo run --release -p hct-core --example robots
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::path::PathBuf;

use hct_core::robot::{Geometry, Robot};

fn mesh_volume(m: &hct_core::mesh::TriMesh) -> f64 {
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
    println!("| link | geometry | capsule radius (mm) | axis (mm) | envelope / geometry volume | nearest vertex to surface (mm) |");
    println!("|---|---|---|---|---|---|");
    for (link, caps) in robot.links().iter().zip(robot.envelopes()) {
        for (col, cap) in link.collisions.iter().zip(caps) {
            let (kind, vol) = match &col.geometry {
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
            let nearest = col.hull_points().map_or(f64::NAN, |pts| {
                pts.iter()
                    .map(|p| -cap.signed_distance(p))
                    .fold(f64::INFINITY, f64::min)
            });
            println!(
                "| {} | {kind} | {:.1} | {:.1} | {:.2} | {:.2} |",
                link.name,
                cap.radius * 1e3,
                (cap.b - cap.a).norm() * 1e3,
                cap.volume() / vol,
                nearest * 1e3
            );
        }
    }
    for n in robot.notes() {
        println!("note: {n}");
    }
}

fn main() -> Result<(), hct_core::HctError> {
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
