//! The cell end to end: noise statistics, the detector's confidence behaviour, mounts.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::Keypoint;
use hct_core::pipeline::{HeatmapDetector, KeypointDetector};
use hct_sim::cell::{Cell, Visibility};
use hct_sim::detector::SimHeatmapModel;
use hct_sim::render::render;
use hct_sim::scene::Scene;

fn scene(i: usize, scale: f64) -> Scene {
    let mut s = Scene::paper_scenes().unwrap()[i].clone();
    s.resolution_scale = scale;
    s
}

#[test]
fn depth_noise_grows_with_the_square_of_range() {
    let mut exact = scene(0, 0.5);
    exact.depth.enabled = false;
    let noisy = scene(0, 0.5);
    let cell = Cell::new(&noisy, 3).unwrap();
    let state = cell.motion().state_at(0.0, 0.0).unwrap();
    let pose = cell.motion().model().forward_kinematics(&state).unwrap();
    let world = cell.world(&cell.robot_q(0.0), &pose).unwrap();
    let s = cell.mount_states()[0];
    let cam = cell.mounts()[0]
        .camera(cell.intrinsics()[0], s.pan, s.tilt)
        .unwrap();
    let truth = render(&cam, &world, None).unwrap().depth;
    let mut rng = hct_geom::rng::SplitMix64::new(9);
    let spec = noisy.depth;
    let n = render(&cam, &world, Some((&spec, &mut rng))).unwrap().depth;
    // Binned relative error: var(dz) / z^4 is the model's constant (s / (f B))^2.
    let k = spec.subpixel / (spec.focal * spec.baseline);
    let (mut sum, mut count, mut holes) = (0.0, 0usize, 0usize);
    for (t, d) in truth.data().iter().zip(n.data()) {
        if *d == 0.0 {
            holes += 1;
            continue;
        }
        let z = *t as f64;
        sum += ((*d as f64 - z) / (z * z)).powi(2);
        count += 1;
    }
    let ratio = (sum / count as f64).sqrt() / k;
    assert!((0.9..1.1).contains(&ratio), "noise ratio {ratio}");
    let frac = holes as f64 / truth.data().len() as f64;
    assert!(frac > spec.dropout * 0.5 && frac < 0.1, "holes {frac}");
}

#[test]
fn detector_is_confident_when_visible_and_not_out_of_view() {
    let sc = scene(2, 0.5);
    let mut cell = Cell::new(&sc, 4).unwrap();
    let mut det = HeatmapDetector {
        model: SimHeatmapModel::new(sc.detector, 4),
        decode: Default::default(),
    };
    let mut by_vis: std::collections::HashMap<Visibility, Vec<f64>> = Default::default();
    let mut pixel_err = Vec::new();
    for _ in 0..120 {
        let f = cell.step(&[]).unwrap();
        det.model.set_truth(&f.truth);
        for (i, t) in f.truth.cameras.iter().enumerate() {
            let d = det.detect(i, &f.frames[i]).unwrap();
            for k in Keypoint::ALL {
                let v = t.visibility[k.index()];
                by_vis.entry(v).or_default().push(d.get(k).confidence);
                if v == Visibility::Visible && d.get(k).confidence > 0.5 {
                    pixel_err.push((d.get(k).pixel - t.pixels[k.index()].unwrap()).norm());
                }
            }
        }
    }
    let mean = |v: &Vec<f64>| v.iter().sum::<f64>() / v.len() as f64;
    let vis = mean(&by_vis[&Visibility::Visible]);
    let out = mean(&by_vis[&Visibility::OutOfView]);
    let occ = mean(&by_vis[&Visibility::SelfOccluded]);
    assert!(vis > 0.7, "visible {vis}");
    assert!(out < 0.06, "out of view {out}");
    assert!(occ > out && occ < vis, "self-occluded {occ}");
    // Scene 3 leaves the view: both kinds of samples exist.
    assert!(by_vis[&Visibility::OutOfView].len() > 100);
    // Pixel error: noise 2 px plus heatmap quantisation, swaps aside.
    pixel_err.sort_by(f64::total_cmp);
    let median = pixel_err[pixel_err.len() / 2];
    assert!(median < 6.0, "median pixel error {median}");
}

#[test]
fn fixed_mounts_ignore_commands_and_active_ones_follow_within_limits() {
    let mut sc = scene(0, 0.25);
    sc.cameras[1].fixed = true;
    let mut cell = Cell::new(&sc, 1).unwrap();
    let first = cell.step(&[]).unwrap();
    let cmd = [Some((1.0, 0.6)), Some((1.0, 0.6))];
    let mut prev = first.mounts.clone();
    let dt = 1.0 / sc.fps;
    for _ in 0..20 {
        let f = cell.step(&cmd).unwrap();
        assert_eq!(f.mounts[1], first.mounts[1]);
        let l = cell.mounts()[0].limits();
        assert!((f.mounts[0].pan - prev[0].pan).abs() <= l.max_speed * dt + 1e-9);
        prev = f.mounts.clone();
    }
    assert!((prev[0].pan - 1.0).abs() < 1e-9 && (prev[0].tilt - 0.6).abs() < 1e-9);
    // The reported camera is the encoder's, not the true pose (pointing error).
    let f = cell.step(&cmd).unwrap();
    let reported = f.frames[0].camera.pose();
    let actual = f.truth.cameras[0].actual.pose();
    let angle = (reported.rotation.inverse() * actual.rotation).angle();
    assert!(angle > 0.0 && angle < 8f64.to_radians(), "{angle}");
}

/// A calibration error (issue 16) turns a fixed camera's actual pose away from the one it
/// reports, by about the figure; without it a fixed camera is exact, and the figure leaves
/// every other draw of the trial as it was (the person, the depth noise).
#[test]
fn a_calibration_error_moves_fixed_cameras_too_and_nothing_else() {
    let mut sc = scene(0, 0.25);
    for c in &mut sc.cameras {
        c.fixed = true;
    }
    let exact = Cell::new(&sc, 4).unwrap().step(&[]).unwrap();
    // Without the figure a fixed camera is where it reports, up to the encoder's step.
    let step = (360.0f64 / 4096.0).to_radians();
    let between = |a: &nalgebra::Isometry3<f64>, b: &nalgebra::Isometry3<f64>| {
        (a.rotation.inverse() * b.rotation).angle()
    };
    for i in 0..2 {
        let reported = exact.frames[i].camera.pose();
        assert!(between(reported, exact.truth.cameras[i].actual.pose()) < step);
    }
    for c in &mut sc.cameras {
        c.limits.calibration_error = 0.5;
    }
    let off = Cell::new(&sc, 4).unwrap().step(&[]).unwrap();
    for i in 0..2 {
        // The same reported pose; the actual one turned by about the figure.
        assert_eq!(off.frames[i].camera.pose(), exact.frames[i].camera.pose());
        let a = between(
            off.truth.cameras[i].actual.pose(),
            exact.truth.cameras[i].actual.pose(),
        )
        .to_degrees();
        assert!(a > 1e-3 && a < 3.0, "camera {i}: {a}°");
    }
    assert_eq!(off.truth.pose, exact.truth.pose);
    for c in &mut sc.cameras {
        c.limits.calibration_error = -1.0;
    }
    assert!(sc.validate().is_err());
}

/// The detector's truth travels with each frame: detecting a camera again before the next
/// frame's truth is set is an error, not the last frame's keypoints; the first detection
/// without any truth is one too.
#[test]
fn a_stale_detector_truth_is_an_error() {
    let sc = scene(1, 0.5);
    let mut cell = Cell::new(&sc, 4).unwrap();
    let mut det = HeatmapDetector {
        model: SimHeatmapModel::new(sc.detector, 4),
        decode: Default::default(),
    };
    let f = cell.step(&[]).unwrap();
    assert!(det.detect(0, &f.frames[0]).is_err());
    det.model.set_truth(&f.truth);
    det.detect(0, &f.frames[0]).unwrap();
    det.detect(1, &f.frames[1]).unwrap();
    let g = cell.step(&[]).unwrap();
    match det.detect(0, &g.frames[0]) {
        Err(hct_core::HctError::Stale { .. }) => {}
        other => panic!("{other:?}"),
    }
    det.model.set_truth(&g.truth);
    det.detect(0, &g.frames[0]).unwrap();
}
