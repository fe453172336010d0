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
    let svg = accuracy_svg(&summary);
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert_eq!(svg.matches("<rect").count(), 2 * 2 + 2); // 2 systems × (scene + total) + legend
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
