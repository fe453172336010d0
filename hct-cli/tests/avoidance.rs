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
