//! Robot models: the JAKA Zu7 against its DH table, and the MotionBenchMaker UR5 and Panda
//! (from `$HCT_MBM_DIR`, default `../shared/data/mbm`) with envelopes that contain every
//! collision-mesh vertex and sampled surface point.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::f64::consts::PI;
use std::path::PathBuf;

use hct_geom::rng::SplitMix64;
use hct_geom::robot::{Geometry, Robot};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

fn dh(a: f64, d: f64, alpha: f64, theta: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta),
    ) * Isometry3::translation(0.0, 0.0, d)
        * Isometry3::translation(a, 0.0, 0.0)
        * Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha),
        )
}

#[test]
fn jaka_forward_kinematics_matches_the_dh_table() {
    // shared/data/robots/jaka_zu7.md: a, d, alpha, theta offset (standard DH).
    let table = [
        (0.0, 0.12015, -PI / 2.0, PI),
        (0.360, 0.0, 0.0, PI),
        (0.30353, 0.0, 0.0, 0.0),
        (0.0, -0.11501, -PI / 2.0, PI),
        (0.0, 0.1135, -PI / 2.0, 0.0),
        (0.0, -0.107, 0.0, 0.0),
    ];
    let robot = Robot::jaka_zu7().unwrap();
    let tip = robot.link_index("Link_6").unwrap();
    let mut rng = SplitMix64::new(11);
    let mut worst: f64 = 0.0;
    for _ in 0..500 {
        let q: Vec<f64> = robot
            .active_joints()
            .map(|j| rng.range(j.limits.lower.max(-PI), j.limits.upper.min(PI)))
            .collect();
        let urdf = robot.link_poses(&q).unwrap()[tip];
        let dh_tip = table
            .iter()
            .zip(&q)
            .fold(Isometry3::identity(), |t, (&(a, d, al, off), &qi)| {
                t * dh(a, d, al, qi + off)
            });
        worst = worst.max((urdf.translation.vector - dh_tip.translation.vector).norm());
    }
    // The table says the fit agrees to 1e-6 m; the URDF rounds π/2 to 1.5708.
    assert!(worst < 5e-6, "tip differs by up to {worst} m");
}

fn mbm_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("HCT_MBM_DIR").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/mbm"),
        PathBuf::from,
    );
    if dir.is_dir() {
        return Some(dir);
    }
    let msg = format!(
        "MotionBenchMaker data not found at {} (set HCT_MBM_DIR)",
        dir.display()
    );
    assert!(std::env::var_os("HCT_REQUIRE_MBM").is_none(), "{msg}");
    eprintln!("SKIPPED: {msg}");
    None
}

/// Every vertex, and 20 random points on every triangle, lie inside the link's envelope
/// (the union of its capsules).
fn assert_envelopes_contain_meshes(robot: &Robot) -> usize {
    let mut rng = SplitMix64::new(5);
    let mut checked = 0;
    for (link, caps) in robot.links().iter().zip(robot.envelopes()) {
        for col in &link.collisions {
            let Geometry::Mesh(mesh, path) = &col.geometry else {
                continue;
            };
            let mut worst = f64::NEG_INFINITY;
            for tri in &mesh.triangles {
                let [a, b, c] = tri.map(|i| col.origin * mesh.vertices[i as usize]);
                for k in 0..23 {
                    let (u, v) = match k {
                        0 => (0.0, 0.0),
                        1 => (1.0, 0.0),
                        2 => (0.0, 1.0),
                        _ => {
                            let (u, v) = (rng.uniform(), rng.uniform());
                            if u + v > 1.0 {
                                (1.0 - u, 1.0 - v)
                            } else {
                                (u, v)
                            }
                        }
                    };
                    let p = a + (b - a) * u + (c - a) * v;
                    let inside = caps
                        .iter()
                        .map(|cap| cap.signed_distance(&p))
                        .fold(f64::INFINITY, f64::min);
                    worst = worst.max(inside);
                    checked += 1;
                }
            }
            assert!(
                worst <= 1e-9,
                "{}: {} sticks out by {worst} m",
                link.name,
                path.display()
            );
        }
    }
    checked
}

#[test]
fn mbm_ur5_and_panda_load_and_their_envelopes_contain_the_meshes() {
    let Some(dir) = mbm_dir() else { return };
    for (name, dof, tip) in [("ur5", 6, "ee_link"), ("panda", 7, "panda_hand")] {
        let mut robot =
            Robot::from_urdf_file(&dir.join(name).join(format!("{name}.urdf"))).unwrap();
        robot
            .apply_srdf_file(&dir.join(name).join(format!("{name}.srdf")))
            .unwrap();
        assert_eq!(robot.dof(), dof, "{name}");
        assert!(!robot.disabled_pairs().is_empty());
        let q = vec![0.3; dof];
        let poses = robot.link_poses(&q).unwrap();
        let t = poses[robot.link_index(tip).unwrap()].translation.vector;
        assert!(t.iter().all(|v| v.is_finite()) && t.norm() > 0.1);
        let checked = assert_envelopes_contain_meshes(&robot);
        assert!(checked > 10_000, "{name}: only {checked} points checked");
        let world = robot.world_envelopes(&q, 0.01).unwrap();
        let unpadded: usize = robot.envelopes().iter().map(Vec::len).sum();
        assert_eq!(world.len(), unpadded);
    }
}

#[test]
fn ur5_base_sits_on_its_pedestal() {
    let Some(dir) = mbm_dir() else { return };
    let robot = Robot::from_urdf_file(&dir.join("ur5/ur5.urdf")).unwrap();
    let poses = robot.link_poses(&[0.0; 6]).unwrap();
    let base = poses[robot.link_index("base_link").unwrap()];
    assert!((base.translation.vector - Vector3::new(0.0, 0.0, 0.9144)).norm() < 1e-12);
}
