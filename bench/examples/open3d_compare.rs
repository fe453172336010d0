//! hct's half of the Open3D comparison (`bench/open3d_compare.py` runs both halves).
//!
//! Writes the clouds it times to `bench/out/*.bin` (little-endian f64, N × 3) and prints one
//! JSON object with hct's timings (median of repeats, one thread) and results:
//! * ICP: a 2000-point noisy cylinder cloud (σ = 3 mm), 30 iterations, from a perturbed
//!   start; error = axis angle and base offset against the truth (roll ignored).
//! * voxel filter at 1 cm and Euclidean clustering (3 cm) of a 640×480 frame (307,200
//!   points: a synthetic person in front of a wall 4 m away).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use hct_core::body::CylinderDims;
use hct_core::cloud::{euclidean_clusters, voxel_filter};
use hct_core::icp::{register_cylinder, sample_cylinder, Correspondence, IcpSettings, Update};
use hct_core::synth::{self, SplitMix64};
use nalgebra::{Isometry3, Point3, Vector3};

fn write_bin(path: &Path, pts: &[Point3<f64>]) {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    for p in pts {
        for c in p.coords.iter() {
            f.write_all(&c.to_le_bytes()).unwrap();
        }
    }
}

fn median_ms(reps: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[reps / 2]
}

fn axis_errors(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let (za, zb) = (a.rotation * Vector3::z(), b.rotation * Vector3::z());
    (
        za.dot(&zb).clamp(-1.0, 1.0).acos().to_degrees(),
        (a.translation.vector - b.translation.vector).norm() * 1e3,
    )
}

fn main() {
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("out");
    std::fs::create_dir_all(&out).unwrap();

    // ICP data: the visible half of a forearm-sized cylinder with its rims.
    let dims = CylinderDims {
        radius: 0.05,
        length: 0.3,
    };
    let truth = Isometry3::new(Vector3::new(0.2, -0.1, 1.0), Vector3::new(0.3, -0.4, 0.2));
    let mut rng = SplitMix64::new(9);
    let data: Vec<_> = (0..2000)
        .map(|i| {
            let a = rng.range(-1.6, 1.6);
            let r = dims.radius + 0.003 * rng.normal();
            let z = match i % 10 {
                0 => 0.0,
                1 => dims.length,
                _ => rng.range(0.0, dims.length),
            };
            truth * Point3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect();
    let start = truth
        * Isometry3::new(
            Vector3::new(0.01, -0.005, 0.01),
            Vector3::new(0.05, -0.04, 0.0),
        );
    // The model cloud Open3D registers against: the same lattice hct's ModelPoints uses,
    // 40 rings × 50 points (2000 lateral points, plus caps).
    let model: Vec<_> = sample_cylinder(&dims, 40, 50);
    write_bin(&out.join("icp_data.bin"), &data);
    write_bin(&out.join("icp_model.bin"), &model);
    let iso_json = |i: &Isometry3<f64>| {
        let m = i.to_homogeneous();
        let rows: Vec<String> = (0..4)
            .map(|r| {
                format!(
                    "[{}]",
                    (0..4)
                        .map(|c| format!("{:.12}", m[(r, c)]))
                        .collect::<Vec<_>>()
                        .join(",")
                )
            })
            .collect();
        format!("[{}]", rows.join(","))
    };
    let mut icp_rows = Vec::new();
    for (name, correspondence, update) in [
        (
            "hct surface + Gauss-Newton (default)",
            Correspondence::Surface,
            Update::GaussNewton,
        ),
        (
            "hct surface + closed-form SVD (Eq. 1)",
            Correspondence::Surface,
            Update::ClosedForm,
        ),
        (
            "hct model cloud + closed-form SVD (brute-force pairs)",
            Correspondence::ModelPoints {
                rings: 40,
                per_ring: 50,
            },
            Update::ClosedForm,
        ),
    ] {
        let s = IcpSettings {
            max_iterations: 30,
            tolerance: 0.0,
            correspondence,
            update,
            ..IcpSettings::default()
        };
        let reps = if matches!(correspondence, Correspondence::ModelPoints { .. }) {
            3
        } else {
            21
        };
        let ms = median_ms(reps, || {
            std::hint::black_box(register_cylinder(&data, &dims, &start, &s).unwrap());
        });
        let r = register_cylinder(&data, &dims, &start, &s).unwrap();
        let (deg, mm) = axis_errors(&r.pose, &truth);
        icp_rows.push(format!(
            "{{\"name\":\"{name}\",\"ms\":{ms:.3},\"axis_deg\":{deg:.4},\"offset_mm\":{mm:.3},\"rms_mm\":{:.3}}}",
            r.rms * 1e3
        ));
    }

    // A full 640×480 frame: person in front of a wall at 4 m, every pixel valid.
    let cam = &synth::camera_rig(1).unwrap()[0];
    let mut rng = SplitMix64::new(4);
    let pose = synth::default_pose(&synth::random_person(&mut rng)).unwrap();
    let depth = synth::render_depth(cam, &pose, 4.0).unwrap();
    let k = cam.intrinsics();
    let mut frame = Vec::with_capacity(640 * 480);
    for v in 0..k.height {
        for u in 0..k.width {
            if let Some(d) = depth.depth(u, v) {
                frame.push(
                    cam.back_project_world(
                        &nalgebra::Point2::new(f64::from(u), f64::from(v)),
                        f64::from(d),
                    )
                    .unwrap(),
                );
            }
        }
    }
    write_bin(&out.join("frame.bin"), &frame);
    let mut voxels = 0;
    let voxel_ms = median_ms(7, || voxels = voxel_filter(&frame, 0.01).unwrap().len());
    let mut clusters = 0;
    let cluster_ms = median_ms(3, || {
        clusters = euclidean_clusters(&frame, 0.03, 1).unwrap().len()
    });
    let down = voxel_filter(&frame, 0.01).unwrap();
    let mut down_clusters = 0;
    let down_cluster_ms = median_ms(7, || {
        down_clusters = euclidean_clusters(&down, 0.03, 1).unwrap().len()
    });
    println!(
        "{{\"truth\":{},\"start\":{},\"icp\":[{}],\"frame_points\":{},\"voxel_ms\":{voxel_ms:.3},\"voxels\":{voxels},\"cluster_ms\":{cluster_ms:.3},\"clusters\":{clusters},\"down_points\":{},\"down_cluster_ms\":{down_cluster_ms:.3},\"down_clusters\":{down_clusters}}}",
        iso_json(&truth),
        iso_json(&start),
        icp_rows.join(","),
        frame.len(),
        down.len()
    );
}
