//! A short trial end to end: counts add up, the same seed gives the same result, a second
//! camera does not hurt recognition, and the report renders.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_cli::experiment::{run_trial, VisualSystem};
use hct_cli::report::{accuracy_svg, markdown, Summary};
use hct_core::body::Keypart;
use hct_sim::scene::Scene;

fn short(i: usize) -> Scene {
    let mut s = Scene::paper_scenes().unwrap()[i].clone();
    s.duration = 2.0;
    s.resolution_scale = 0.5;
    s
}

#[test]
fn trial_counts_every_decision_and_is_reproducible() {
    let scene = short(0);
    let sys = VisualSystem::multi_fixed(&scene);
    let a = run_trial(&scene, &sys, 7, &Default::default(), &mut |_, _| {}).unwrap();
    let b = run_trial(&scene, &sys, 7, &Default::default(), &mut |_, _| {}).unwrap();
    let m = &a.metrics;
    assert_eq!(m.tp + m.tn + m.fp + m.fn_, a.frames * Keypart::COUNT);
    assert_eq!(a.metrics, b.metrics);
    let acc = m.accuracy().unwrap();
    assert!((0.0..=1.0).contains(&acc));
    // The person stands at the table the whole time: most keyparts are found.
    assert!(acc > 0.6, "{acc}");
    assert!(!m.tree_mm.is_empty() && !m.axis_deg.is_empty());
}

/// The same person, the same seeds: a second camera does not make recognition worse.
#[test]
fn a_second_camera_does_not_hurt_recognition() {
    let scene = short(0);
    for seed in [3, 7] {
        let acc = |sys: &VisualSystem| {
            run_trial(&scene, sys, seed, &Default::default(), &mut |_, _| {})
                .unwrap()
                .metrics
                .accuracy()
                .unwrap()
        };
        let (one, two) = (
            acc(&VisualSystem::single_fixed()),
            acc(&VisualSystem::multi_fixed(&scene)),
        );
        eprintln!("seed {seed}: single-fixed {one:.4}, multi-fixed {two:.4}");
        assert!(two >= one, "seed {seed}: two cameras {two} below one {one}");
    }
}

#[test]
fn unknown_system_and_missing_camera_are_errors() {
    let scene = short(0);
    assert!(VisualSystem::by_name("multi-psychic", &scene).is_none());
    let sys = VisualSystem {
        name: "third".into(),
        cameras: vec![5],
        kind: hct_cli::SystemKind::Fixed,
    };
    let e = run_trial(&scene, &sys, 1, &Default::default(), &mut |_, _| {}).unwrap_err();
    assert!(e.to_string().contains("cameras[5]"), "{e}");
}

#[test]
fn report_has_the_tables_and_the_figure() {
    let scene = short(2);
    let mut summary = Summary {
        scenes: vec![scene.name.clone()],
        systems: vec!["single-fixed".into(), "multi-fixed".into()],
        trials: Vec::new(),
    };
    for sys in [
        VisualSystem::single_fixed(),
        VisualSystem::multi_fixed(&scene),
    ] {
        summary
            .trials
            .push(run_trial(&scene, &sys, 3, &Default::default(), &mut |_, _| {}).unwrap());
    }
    let md = markdown(&summary, "hct --test");
    assert!(md.contains("Table 2") && md.contains("single-fixed") && md.contains("0.7982"));
    // Each system's row of Table 2 carries this run's own accuracy (one trial: sd 0).
    for t in &summary.trials {
        let acc = t.metrics.accuracy().unwrap();
        let row = format!("| {} | {acc:.4} ± 0.0000 |", t.system);
        assert!(md.contains(&row), "no `{row}` in the report");
    }
    let svg = accuracy_svg(&summary).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    // Per system a bar for the scene and one for the total, and its legend's swatch.
    for colour in ["#4477AA", "#EE6677"] {
        let bars = doc
            .descendants()
            .filter(|n| n.has_tag_name("rect") && n.attribute("fill") == Some(colour))
            .count();
        assert_eq!(bars, 2 + 1, "{colour}");
    }
    let texts: Vec<&str> = doc
        .descendants()
        .filter_map(|n| n.text())
        .map(str::trim)
        .collect();
    for name in [scene.name.as_str(), "total", "single-fixed", "multi-fixed"] {
        assert!(texts.contains(&name), "no label {name}: {texts:?}");
    }
}

#[test]
fn active_systems_move_their_cameras_and_are_reproducible() {
    let scene = short(1);
    let sys = VisualSystem::by_name("multi-active", &scene).unwrap();
    let a = run_trial(&scene, &sys, 5, &Default::default(), &mut |_, _| {}).unwrap();
    let b = run_trial(&scene, &sys, 5, &Default::default(), &mut |_, _| {}).unwrap();
    assert_eq!(a.metrics, b.metrics);
    assert!(a.travel_deg_s > 0.0, "the cameras never moved");
    let fixed = VisualSystem::by_name("multi-fixed", &scene).unwrap();
    let f = run_trial(&scene, &fixed, 5, &Default::default(), &mut |_, _| {}).unwrap();
    assert_eq!(f.travel_deg_s, 0.0);
    for name in VisualSystem::NAMES {
        assert!(VisualSystem::by_name(name, &scene).is_some(), "{name}");
    }
}

/// A trial that keeps its views gets its errors over time and its two pictures in the
/// report folder, named after the scene and the system, the worst frame no better than the
/// typical one; the pictures do not change the trial's scores.
#[test]
fn the_report_shows_the_errors_over_time_and_the_worst_and_typical_frames() {
    let mut scene = short(1);
    scene.name = "reach <b>".into();
    let sys = VisualSystem::multi_fixed(&scene);
    let options = hct_cli::TrialOptions {
        pictures: true,
        ..Default::default()
    };
    let with = run_trial(&scene, &sys, 5, &options, &mut |_, _| {}).unwrap();
    let without = run_trial(&scene, &sys, 5, &Default::default(), &mut |_, _| {}).unwrap();
    assert_eq!(with.metrics, without.metrics);
    assert!(without.views.is_none());
    let views = with.views.as_ref().unwrap();
    assert_eq!(views.timeline.len(), with.frames);
    let (worst, typical) = (
        views.worst.as_ref().unwrap(),
        views.typical.as_ref().unwrap(),
    );
    assert!(worst.error_mm >= typical.error_mm);
    let max = views
        .timeline
        .iter()
        .filter_map(|f| f.tree_mm)
        .fold(0.0, f64::max);
    assert_eq!(worst.error_mm, max);
    let summary = Summary {
        scenes: vec![scene.name.clone()],
        systems: vec![sys.name.clone()],
        trials: vec![with],
    };
    let dir = std::env::temp_dir().join(format!("hct-report-pictures-{}", std::process::id()));
    hct_cli::report::write(&dir, &summary, "hct --test", &Default::default()).unwrap();
    let stem = hct_cli::report::picture_stem(&scene.name, &sys.name);
    assert_eq!(stem, "reach__b_-multi-fixed");
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    for file in ["errors.svg", "worst.png", "typical.png"] {
        let name = format!("{stem}-{file}");
        assert!(md.contains(&name), "{name} not in the report");
        assert!(std::fs::metadata(dir.join(&name)).unwrap().len() > 100);
    }
    let svg = std::fs::read_to_string(dir.join(format!("{stem}-errors.svg"))).unwrap();
    assert!(svg.contains("reach &lt;b&gt;"));
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let texts: Vec<&str> = doc
        .descendants()
        .filter_map(|n| n.text())
        .map(str::trim)
        .collect();
    for name in [
        "fused keypoints",
        "tree keypoints",
        "separation error",
        "keypart axis",
        "time (s)",
    ] {
        assert!(texts.contains(&name), "no {name}: {texts:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The mask prior's threshold: the run's 0.1 by default, a `[body]` table's own when it
/// names one, none with `--paper-masks` whatever the table says.
#[test]
fn the_body_tables_mask_prior_is_used_and_paper_masks_win() {
    use hct_cli::experiment::{Perception, TrialOptions};
    let scene = short(0);
    let mut options = TrialOptions::default();
    let used = |o: &TrialOptions| Perception::trial_settings(&scene, o).prior_below_confidence;
    assert_eq!(used(&options), Some(0.1));
    options.settings.body.prior_below_confidence = Some(0.3);
    assert_eq!(used(&options), Some(0.3));
    options.prior_below_confidence = None;
    assert_eq!(used(&options), None);
}
