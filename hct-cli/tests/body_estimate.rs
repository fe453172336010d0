//! Regression of the body estimate (issue 14): one seeded multi-fixed trial of each paper
//! scene at full resolution must keep the tree's median keypoint error within 25 mm and below
//! the fused keypoints' (median and p95), the
//! p99 separation error against the TRUE person within +20 mm (a frame without an estimate
//! counting as above it), and cover at least 98 % of the true surface on average.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_cli::experiment::{run_trial, TrialOptions, VisualSystem};
use hct_sim::scene::Scene;

#[test]
fn body_estimate_stays_within_its_targets_on_the_paper_scenes() {
    for scene in Scene::paper_scenes().unwrap() {
        let sys = VisualSystem::multi_fixed(&scene);
        let r = run_trial(&scene, &sys, 1000, &TrialOptions::default(), &mut |_, _| {}).unwrap();
        let m = &r.metrics;
        let tree = m.tree_mm.quantile(0.5).unwrap();
        let fused = m.lifted_mm.quantile(0.5).unwrap();
        let sep = m
            .separation_error_mm
            .quantile(0.99)
            .unwrap_or(f64::NEG_INFINITY);
        let near = m.separation_error_mm.len() + m.separation_missing;
        let coverage = m.coverage.mean().unwrap();
        eprintln!(
            "{}: tree p50 {tree:.1} mm (fused {fused:.1}), separation p99 {sep:.1} mm over {near} frames ({} without an estimate), coverage {coverage:.4}",
            scene.name, m.separation_missing
        );
        assert!(tree <= 25.0, "{}: tree median {tree}", scene.name);
        // The tree improves on the fused keypoints it starts from, at the median and the p95.
        assert!(
            tree <= fused,
            "{}: tree {tree} vs fused {fused}",
            scene.name
        );
        let (t95, f95) = (
            m.tree_mm.quantile(0.95).unwrap(),
            m.lifted_mm.quantile(0.95).unwrap(),
        );
        assert!(t95 <= f95, "{}: p95 tree {t95} vs fused {f95}", scene.name);
        assert!(sep <= 20.0, "{}: separation p99 {sep}", scene.name);
        assert!(
            (m.separation_missing as f64) < 0.01 * near as f64,
            "{}: {} of {near} near frames without an estimate",
            scene.name,
            m.separation_missing
        );
        assert!(coverage >= 0.98, "{}: coverage {coverage}", scene.name);
    }
}

#[test]
fn the_paper_options_turn_the_extensions_off() {
    let mut scene = Scene::paper_scenes().unwrap()[0].clone();
    scene.duration = 1.5;
    scene.resolution_scale = 0.5;
    let sys = VisualSystem::multi_fixed(&scene);
    let ours = run_trial(&scene, &sys, 3, &TrialOptions::default(), &mut |_, _| {}).unwrap();
    let paper = TrialOptions {
        settings: Box::default(),
        prior_below_confidence: None,
        surface_lift: false,
        min_lift_confidence: 0.0,
        triangulate: false,
        person_model: false,
        refine: false,
        background: false,
        pointing: false,
        refine_fixed: false,
        true_person: false,
        pictures: false,
    };
    let theirs = run_trial(&scene, &sys, 3, &paper, &mut |_, _| {}).unwrap();
    // Same frames, same recognition windows; the geometry differs.
    assert_eq!(ours.frames, theirs.frames);
    assert_ne!(ours.metrics.tree_mm, theirs.metrics.tree_mm);
    let q = |v: &hct_cli::stats::Sample| v.quantile(0.5).unwrap();
    assert!(q(&ours.metrics.lifted_mm) < q(&theirs.metrics.lifted_mm));
}

/// The body model's shape margins (`SHAPE_MARGINS`) contain the simulated body: at the
/// person's own pose, at least 99 % of its surface lies within some cylinder of the body's
/// envelope grown by its owner's margin (hands and feet by their limb's, the neck and the
/// girdles by the head's and the torso's), for persons of several heights.
#[test]
fn shape_margins_cover_the_simulated_body_at_its_own_pose() {
    use hct_core::tree::uncertainty::SHAPE_MARGINS;
    let base = Scene::avoidance_scene().unwrap();
    for seed in [21u64, 22, 23] {
        let scene = base.phase_scene(seed as usize % 4).unwrap();
        let mut cell = hct_sim::cell::Cell::new(&scene, seed).unwrap();
        let mut rng = hct_core::rng::SplitMix64::new(seed);
        let (mut inside, mut total) = (0usize, 0usize);
        for _ in 0..8 {
            let f = cell.step_with_arm(&[], None).unwrap();
            let pose = &f.truth.pose;
            let solids = hct_sim::person::human_shapes(pose, cell.motion().height());
            let grown: Vec<(hct_core::shape::Cylinder, f64)> = pose
                .envelope()
                .map(|(c, p)| {
                    (
                        c,
                        SHAPE_MARGINS[p.index()] * pose.cylinders[p.index()].radius,
                    )
                })
                .collect();
            for p in hct_cli::safety::surface_samples(&solids, 900.0, &mut rng) {
                total += 1;
                if grown.iter().any(|(c, m)| c.signed_distance(&p) <= m + 1e-9) {
                    inside += 1;
                }
            }
        }
        let share = inside as f64 / total as f64;
        assert!(
            share >= 0.99,
            "seed {seed} ({:.2} m): {share:.4} of the surface inside",
            cell.motion().height()
        );
    }
}

/// `scene` at half resolution with both cameras moved behind the person (who works around
/// x = 1.4 facing −x), as `body_errors --layout behind --scale 0.5` moves them.
fn behind_at_half_resolution(scene: &Scene) -> Scene {
    let mut scene = scene.clone();
    scene.resolution_scale = 0.5;
    for (c, (y, heading)) in scene.cameras.iter_mut().zip([(1.0, -135.0), (-1.0, 135.0)]) {
        c.position = [2.4, y, 1.6];
        c.heading = heading;
    }
    scene
}

/// A camera layout the paper scenes do not have (issue 14: the targets must hold on unseen
/// layouts): both cameras behind the person, who reaches forwards, away from them. A wrist
/// hidden behind the body is still detected where it projects; lifted onto the back it
/// folded the forearm (before this session's extensions, `body_errors --layout behind
/// --scale 0.5`, seed 1000: axis p95 26–69°, separation error p95 +23 to +92 mm over all
/// keyparts; this test's own figures without the triangulation alone: 21.4°, +54 mm in
/// scene 1). With them, 11.8–12.5° and −29 to −39 mm.
#[test]
fn cameras_behind_the_person_keep_hidden_forearms_right() {
    for scene in Scene::paper_scenes().unwrap().into_iter().take(2) {
        let scene = behind_at_half_resolution(&scene);
        let sys = VisualSystem::multi_fixed(&scene);
        let r = run_trial(&scene, &sys, 1000, &TrialOptions::default(), &mut |_, _| {}).unwrap();
        let m = &r.metrics;
        let axis = m.axis_deg.quantile(0.95).unwrap();
        let sep = m.separation_error_mm.quantile(0.95).unwrap();
        eprintln!(
            "{}: axis p95 {axis:.1}°, separation error p95 {sep:.0} mm",
            scene.name
        );
        assert!(axis <= 20.0, "{}: axis p95 {axis}", scene.name);
        assert!(sep <= 0.0, "{}: separation error p95 {sep}", scene.name);
    }
}

/// One camera behind the person (issue 14's single-camera targets on an unseen layout): the
/// arm reaching forward is hidden by the torso for seconds. Its elbow and wrist are detected
/// where they project, lifted onto the back and dropped; before the ray starts, the wider
/// torso band, the shank band and the unseen limbs' padding (`body_errors 1|2 single-fixed
/// --seed 1000 --layout behind --scale 0.5`) the arm was fitted across the back: tree p95
/// 476 / 461 mm, axis p95 100 / 102°, separation error p99 +386 / +331 mm. With them (this
/// test's own figures) 86 / 79 mm, 23.0 / 22.3°, +21 / −5 mm. The targets for one camera:
/// separation error p99 within +40 mm, tree p95 within 150 mm; the axis p95 (target 25°) is
/// held to 30° here.
#[test]
fn one_camera_behind_the_person_keeps_the_hidden_arm_covered() {
    for scene in Scene::paper_scenes().unwrap().into_iter().take(2) {
        let scene = behind_at_half_resolution(&scene);
        let sys = VisualSystem::single_fixed();
        let r = run_trial(&scene, &sys, 1000, &TrialOptions::default(), &mut |_, _| {}).unwrap();
        let m = &r.metrics;
        let axis = m.axis_deg.quantile(0.95).unwrap();
        let tree = m.tree_mm.quantile(0.95).unwrap();
        let sep = m
            .separation_error_mm
            .quantile(0.99)
            .unwrap_or(f64::NEG_INFINITY);
        eprintln!(
            "{}: axis p95 {axis:.1}°, tree p95 {tree:.0} mm, separation error p99 {sep:.0} mm",
            scene.name
        );
        assert!(sep <= 40.0, "{}: separation error p99 {sep}", scene.name);
        assert!(tree <= 150.0, "{}: tree p95 {tree}", scene.name);
        assert!(axis <= 30.0, "{}: axis p95 {axis}", scene.name);
    }
}

/// `TrialOptions::settings.body` (`hct --config`'s `[body]` table) is what the trial's body estimate
/// starts from: no refinement asked for there gives the run `refine: false` gives, and
/// differs from the default's.
#[test]
fn the_body_settings_of_the_options_reach_the_trial() {
    let mut scene = Scene::paper_scenes().unwrap()[0].clone();
    scene.duration = 1.0;
    scene.resolution_scale = 0.5;
    let sys = VisualSystem::multi_fixed(&scene);
    let run = |o: &TrialOptions| run_trial(&scene, &sys, 5, o, &mut |_, _| {}).unwrap();
    let mut body = hct_core::pipeline::BodySettings::default();
    body.refine.iterations = 0;
    let from_body = run(&TrialOptions {
        settings: Box::new(hct_cli::settings::RunSettings {
            body,
            ..Default::default()
        }),
        ..TrialOptions::default()
    });
    let switched = run(&TrialOptions {
        refine: false,
        ..TrialOptions::default()
    });
    let default = run(&TrialOptions::default());
    assert_eq!(from_body.metrics.tree_mm, switched.metrics.tree_mm);
    assert_ne!(from_body.metrics.tree_mm, default.metrics.tree_mm);
}
