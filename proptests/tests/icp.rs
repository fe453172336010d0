//! ICP (Eq. 1): recovery of a known rigid transform of a sampled cylinder, modulo roll.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::CylinderDims;
use hct_core::icp::{register_cylinder, rigid_fit, Correspondence, IcpSettings, IcpStatus};
use hct_core::rng::SplitMix64;
use hct_proptests::{isometry, unit_vector};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;

/// Points on the visible half of the lateral surface (as a depth camera sees a limb),
/// including its two end rims, with Gaussian noise `sigma` along the surface normal.
///
/// The rims matter: without data at the ends, a cylinder can slide along its axis at zero
/// cost (an ambiguity of the model, not of the solver; on a body the joint constraint fixes
/// it).
fn visible_half(dims: &CylinderDims, n: usize, sigma: f64, seed: u64) -> Vec<Point3<f64>> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|i| {
            let a = rng.range(-1.6, 1.6);
            let r = dims.radius + sigma * rng.normal();
            let z = match i % 10 {
                0 => 0.0,
                1 => dims.length,
                _ => rng.range(0.0, dims.length),
            };
            Point3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect()
}

/// Axis angle and base offset between two model-to-world poses, blind to roll.
fn axis_errors(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let (za, zb) = (a.rotation * Vector3::z(), b.rotation * Vector3::z());
    let angle = za.dot(&zb).clamp(-1.0, 1.0).acos();
    (angle, (a.translation.vector - b.translation.vector).norm())
}

fn dims() -> impl Strategy<Value = CylinderDims> {
    (0.03f64..0.16, 0.12f64..0.6).prop_map(|(radius, length)| CylinderDims { radius, length })
}

fn perturbation(max_angle: f64, max_shift: f64) -> impl Strategy<Value = Isometry3<f64>> {
    (unit_vector(), 0.0..max_angle, unit_vector(), 0.0..max_shift).prop_map(
        |(axis, angle, dir, shift)| {
            Isometry3::from_parts(
                Translation3::from(dir * shift),
                UnitQuaternion::from_scaled_axis(axis * angle),
            )
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Without noise, ICP from a nearby start recovers the true pose exactly (to 1e-6),
    /// modulo roll, and its residual vanishes.
    #[test]
    fn icp_recovers_a_rigid_transform_without_noise(
        d in dims(), truth in isometry(2.0), start in perturbation(0.15, 0.02), seed in 0u64..1000,
    ) {
        let cloud: Vec<_> = visible_half(&d, 400, 0.0, seed).iter().map(|p| truth * p).collect();
        let settings = IcpSettings { max_iterations: 500, tolerance: 1e-12, ..IcpSettings::default() };
        let r = register_cylinder(&cloud, &d, &(truth * start), &settings).unwrap();
        let (angle, offset) = axis_errors(&r.pose, &truth);
        prop_assert!(angle < 1e-5 && offset < 1e-5, "angle {} offset {} after {} its ({:?})", angle, offset, r.iterations, r.status);
        prop_assert!(r.rms < 1e-6);
    }

    /// With noise σ along the normal, the error stays within a bound proportional to σ.
    #[test]
    fn icp_error_scales_with_noise(
        d in dims(), truth in isometry(2.0), start in perturbation(0.1, 0.01),
        sigma in 0.0005f64..0.005, seed in 0u64..1000,
    ) {
        let cloud: Vec<_> = visible_half(&d, 600, sigma, seed).iter().map(|p| truth * p).collect();
        let settings = IcpSettings { max_iterations: 300, ..IcpSettings::default() };
        let r = register_cylinder(&cloud, &d, &(truth * start), &settings).unwrap();
        let (angle, offset) = axis_errors(&r.pose, &truth);
        // n = 600 points: the fit averages the noise; 1.5σ over the whole cylinder and 6σ/L
        // for the axis are several times the errors seen across seeds.
        prop_assert!(offset < 1.5 * sigma + 1e-6, "offset {} for σ {}", offset, sigma);
        prop_assert!(angle < 6.0 * sigma / d.length + 1e-6, "angle {} for σ {} L {}", angle, sigma, d.length);
        prop_assert!((r.rms - sigma).abs() < 0.5 * sigma, "rms {} vs σ {}", r.rms, sigma);
    }

    /// The closed-form rigid update (Eq. 1 with known pairs) is exact for any rigid motion.
    #[test]
    fn rigid_fit_is_exact(t in isometry(5.0), seed in 0u64..1000) {
        let mut rng = SplitMix64::new(seed);
        let src: Vec<_> = (0..20).map(|_| Point3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-1.0, 1.0))).collect();
        let dst: Vec<_> = src.iter().map(|p| t * p).collect();
        let fit = rigid_fit(&src, &dst).unwrap();
        for (s, d) in src.iter().zip(&dst) {
            prop_assert!((fit * s - d).norm() < 1e-9);
        }
    }
}

/// A forearm-sized cylinder at a fixed pose, `n` noise-free visible points, and a start
/// 1–2 cm and ~4° away.
fn forearm_case(
    n: usize,
    seed: u64,
) -> (
    CylinderDims,
    Isometry3<f64>,
    Vec<Point3<f64>>,
    Isometry3<f64>,
) {
    let d = CylinderDims {
        radius: 0.05,
        length: 0.3,
    };
    let truth = Isometry3::new(Vector3::new(0.2, -0.1, 1.0), Vector3::new(0.3, -0.4, 0.2));
    let cloud = visible_half(&d, n, 0.0, seed)
        .iter()
        .map(|p| truth * p)
        .collect();
    let start = truth
        * Isometry3::new(
            Vector3::new(0.01, -0.005, 0.01),
            Vector3::new(0.05, -0.04, 0.0),
        );
    (d, truth, cloud, start)
}

/// The paper's point-to-point form (sampled model cloud) converges too, to within the
/// lattice's resolution, and agrees with the analytic surface pairing.
#[test]
fn model_point_pairing_agrees_with_surface_pairing() {
    let (d, truth, cloud, start) = forearm_case(300, 1);
    let surface = register_cylinder(&cloud, &d, &start, &IcpSettings::default()).unwrap();
    let lattice = IcpSettings {
        correspondence: Correspondence::ModelPoints {
            rings: 60,
            per_ring: 64,
        },
        max_iterations: 200,
        ..IcpSettings::default()
    };
    let points = register_cylinder(&cloud, &d, &start, &lattice).unwrap();
    assert_eq!(surface.status, IcpStatus::Converged);
    let (angle, offset) = axis_errors(&points.pose, &truth);
    // Lattice spacing: 5 mm along the axis, 4.9 mm around it.
    assert!(
        angle < 0.03 && offset < 0.006,
        "angle {angle} offset {offset}"
    );
    let (sa, so) = axis_errors(&surface.pose, &truth);
    assert!(sa < 1e-6 && so < 1e-6);
}

/// The paper's closed-form update converges too, but slowly: it is given 300 iterations (and
/// must be within 0.5 mm and 1 mrad; it reaches 1e-14 m here), where Gauss–Newton converges
/// to 1e-9 in a handful (5 on this case).
#[test]
fn closed_form_update_converges_slowly_but_surely() {
    let (d, truth, cloud, start) = forearm_case(400, 2);
    let paper = IcpSettings {
        update: hct_core::icp::Update::ClosedForm,
        max_iterations: 300,
        tolerance: 0.0,
        ..IcpSettings::default()
    };
    let r = register_cylinder(&cloud, &d, &start, &paper).unwrap();
    let (angle, offset) = axis_errors(&r.pose, &truth);
    eprintln!(
        "closed form after {} iterations: angle {angle:.2e} rad, offset {offset:.2e} m",
        r.iterations
    );
    assert!(
        angle < 1e-3 && offset < 5e-4,
        "angle {angle} offset {offset}"
    );
    let gn = register_cylinder(&cloud, &d, &start, &IcpSettings::default()).unwrap();
    let (ga, go) = axis_errors(&gn.pose, &truth);
    eprintln!(
        "gauss-newton after {} iterations: angle {ga:.2e} rad, offset {go:.2e} m",
        gn.iterations
    );
    assert!(ga < 1e-9 && go < 1e-9);
}
