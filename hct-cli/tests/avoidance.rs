//! The closed loop against the TRUE person: one seeded trial per phase of the avoidance
//! scene, multi-active, half resolution. Fails on any contact (the arm's envelopes against
//! the simulator's body shapes at every control sample) and on any executed sample outside
//! the arm's velocity, acceleration and jerk limits, and checks that the records are the
//! loop's (the arm moved, every cycle was timed).

use hct_cli::avoid::{phase_names, run_avoidance_trial};
use hct_cli::experiment::{trial_seed, VisualSystem};
use hct_sim::scene::Scene;

#[test]
fn no_contact_with_the_true_person_in_any_phase() {
    let mut base = Scene::avoidance_scene().unwrap();
    base.resolution_scale = 0.5;
    let system = VisualSystem::by_name("multi-active", &base).unwrap();
    let phases = phase_names(&base);
    assert_eq!(phases.len(), 4);
    let mut moved = 0.0;
    for (i, name) in phases.iter().enumerate() {
        let seed = trial_seed(7, i as u64);
        let r = run_avoidance_trial(&base, i, &system, 0, seed, &Default::default()).unwrap();
        assert_eq!(&r.phase, name);
        assert!(
            !r.contact && r.min_true_separation_m > 0.0,
            "{name}: contact, least true separation {} m",
            r.min_true_separation_m
        );
        assert!(r.cycle_ms_p50 > 0.0 && r.cycle_ms_p99 >= r.cycle_ms_p50);
        // Every executed sample within the joint limits (jerk by finite difference).
        let [v, a, j] = r.limit_ratio;
        assert!(
            v <= 1.0 + 1e-6 && a <= 1.0 + 1e-6 && j <= 1.05,
            "{name}: limits exceeded, v {v} a {a} j {j}"
        );
        assert!(!r.separation.is_empty() && r.separation.len() == r.ee_yz.len());
        assert!(
            r.success
                == (!r.contact && r.completed_s.is_some_and(|c| c <= 3.0 * r.nominal_s + 1e-9))
        );
        moved += r.ee_path_m;
    }
    assert!(moved > 0.1, "the arm never moved ({moved} m in all phases)");
}

/// The ceiling run's person (`hct avoid --true-person`): the simulator's own keypart
/// cylinders and extremities, each padded by its body-shape margin, no velocity on first
/// sight and the exact one after.
#[test]
fn the_true_person_is_the_simulators_cylinders_padded_by_the_shape_margins() {
    use hct_core::body::{BodyModel, BodyState, Keypart};
    use hct_core::tree::uncertainty::SHAPE_MARGINS;
    let model = BodyModel::default();
    let at = |x: f64| BodyState {
        torso_position: nalgebra::Vector3::new(x, 0.2, 1.0),
        ..BodyState::default()
    };
    let mut tracker = hct_control::PersonTracker::new(Default::default()).unwrap();
    let pose = model.forward_kinematics(&at(1.0)).unwrap();
    let first = hct_cli::avoid::true_person_estimate(&pose, 0.0, &mut tracker).unwrap();
    assert_eq!(first.parts.len(), Keypart::COUNT + 7);
    for (i, p) in first.parts.iter().take(Keypart::COUNT).enumerate() {
        assert_eq!(p.cylinder, pose.cylinders[i]);
        assert!((p.padding - (SHAPE_MARGINS[i] * p.cylinder.radius + 0.01)).abs() < 1e-12);
        assert!(p.velocity.is_none());
    }
    let hand = &first.parts[Keypart::COUNT];
    assert_eq!(hand.cylinder, pose.extremities[0]);
    let forearm = Keypart::LeftLowerArm;
    let margin = SHAPE_MARGINS[forearm.index()] * pose.cylinder(forearm).radius;
    assert!((hand.padding - (margin + 0.03)).abs() < 1e-12);
    // The connectors follow, padded by their owner's margin: the neck by the head's.
    let neck = &first.parts[Keypart::COUNT + 4];
    assert_eq!(neck.cylinder, pose.connectors[0]);
    let head = SHAPE_MARGINS[Keypart::Head.index()] * pose.cylinder(Keypart::Head).radius;
    assert!((neck.padding - (head + 0.03)).abs() < 1e-12);
    // Walking at 0.5 m/s: every part's velocity is exact from the second frame.
    let next = model.forward_kinematics(&at(1.05)).unwrap();
    let second = hct_cli::avoid::true_person_estimate(&next, 0.1, &mut tracker).unwrap();
    for p in &second.parts {
        let v = p.velocity.unwrap();
        assert!(
            (v - nalgebra::Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-9,
            "{v:?}"
        );
    }
}
