//! The controller against a person standing still: the commanded arm never comes closer to
//! the padded estimate than the part of ISO/TS 15066's `S_p` that no arm motion removes
//! (`v_h T_r + C + Z_r`), and at the end of every cycle not closer than `S_h + C + Z_r` with
//! `S_h = v_h (T_r + T_s(σ))` at the speed scale `σ` it moves at then (nor, in either case,
//! closer than it started); every commanded sample is within the joint limits.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

mod common;

use hct_control::{PersonEstimate, PersonPart};
use hct_geom::rng::SplitMix64;
use hct_geom::shape::Cylinder;
use hct_plan::{BlendedSmoother, SepticSmoother, TrajectorySmoother};
use nalgebra::{Unit, Vector3};

#[test]
fn a_still_person_is_never_entered_and_limits_hold() {
    still_person_trials(|| SepticSmoother);
}

/// The same with the loop's smoother, which passes through the waypoints off the planned
/// segments.
#[test]
fn a_still_person_is_never_entered_and_limits_hold_passing_through_waypoints() {
    still_person_trials(BlendedSmoother::default);
}

fn still_person_trials<S: TrajectorySmoother>(smoother: impl Fn() -> S) {
    let up = common::deg([25.0, 35.0, 0.0, 50.0, 90.0, 0.0]);
    let down = common::deg([25.0, 15.0, 0.0, 30.0, 90.0, 0.0]);
    let limits = common::jaka_limits();
    let mut rng = SplitMix64::new(11);
    let mut reached = 0;
    let trials = 6;
    for trial in 0..trials {
        let mut c = common::jaka_controller(&up, trial, smoother());
        let settings = *c.settings();
        // A forearm standing still somewhere near the arm's path, not touching its ends.
        let ee_up = c.links_at(&up).unwrap().last().unwrap().a;
        let ee_down = c.links_at(&down).unwrap().last().unwrap().a;
        let mid = nalgebra::center(&ee_up, &ee_down);
        let person = loop {
            let base = mid
                + Vector3::new(
                    rng.range(0.05, 0.45),
                    rng.range(-0.45, 0.45),
                    rng.range(-0.2, 0.3),
                );
            let axis = Unit::new_normalize(Vector3::new(-1.0, rng.range(-0.5, 0.5), 0.0));
            let p = PersonEstimate {
                time: 0.0,
                parts: vec![PersonPart {
                    cylinder: Cylinder {
                        base,
                        axis,
                        radius: 0.04,
                        length: 0.26,
                    },
                    padding: 0.03,
                    velocity: Some(Vector3::zeros()),
                }],
            };
            let ends = [&up, &down].map(|q| p.part_clearance(0, &c.links_at(q).unwrap(), 0.0));
            if ends.iter().all(|d| *d > 0.05) {
                break p;
            }
        };
        c.set_goal(&down).unwrap();
        // S_p's part that no arm motion removes, for a still part (tracked at the floor
        // speed): the arm never comes closer to it than that, nor closer than it started.
        let s = settings.ssm;
        let fixed = s.intrusion + s.robot_uncertainty;
        let band = s.tracked_speed_floor * s.reaction_time + fixed;
        let start = person.part_clearance(0, &c.links_at(&up).unwrap(), 0.0);
        let least = band.min(start) - 0.005;
        let dt = c.settings().control_period;
        let mut prev = c.state().clone();
        for _ in 0..80 {
            let r = c.cycle(&person, 0.1).unwrap();
            for s in &r.samples {
                let links = c.links_at(&s.position).unwrap();
                let d = person.part_clearance(0, &links, 0.0);
                assert!(
                    d > least,
                    "trial {trial}: the arm came within {d} of the padded estimate, S_p's \
                     still-person part is {band}, it started {start} away"
                );
                common::assert_within_limits(&limits, &prev, s, dt, &format!("trial {trial}"));
                prev = s.clone();
            }
            // At the cycle's end, S_h at the speed the arm moves at.
            let d = person.part_clearance(0, &c.links_at(&c.state().position).unwrap(), 0.0);
            let s_h = settings.ssm.tracked_speed_floor
                * (settings.ssm.reaction_time + c.stop_model().at(c.speed_scale()));
            assert!(
                d > (s_h + fixed).min(start) - 0.005,
                "trial {trial}: {d} from the padded estimate at scale {}, S_h + C + Z_r is {}",
                c.speed_scale(),
                s_h + fixed
            );
            if c.done() {
                reached += 1;
                break;
            }
        }
    }
    // The goal is free and the person still: most trials reach it within 8 s.
    assert!(
        reached * 2 >= trials,
        "only {reached} of {trials} reached the goal"
    );
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 24, ..Default::default() })]

    /// A still part anywhere in the arm's workspace (any position, direction, size and
    /// padding): whatever the monitor, the path check and the planner decide, the commanded
    /// arm never comes closer to the padded part than `v_h T_r + C + Z_r`, at the end of a
    /// cycle not closer than `S_h + C + Z_r` at the speed scale it then moves at, and in
    /// neither case closer than it started.
    #[test]
    fn a_still_part_anywhere_is_kept_at_the_protective_distance(
        x in -0.9f64..0.9, y in -0.9f64..0.9, z in 0.0f64..1.4,
        ax in -1.0f64..1.0, ay in -1.0f64..1.0, az in -1.0f64..1.0,
        radius in 0.03f64..0.12, length in 0.05f64..0.5, padding in 0.0f64..0.2,
        seed in 0u64..1000,
    ) {
        let up = common::deg([25.0, 35.0, 0.0, 50.0, 90.0, 0.0]);
        let down = common::deg([-25.0, 15.0, 0.0, 30.0, 90.0, 0.0]);
        let mut c = common::jaka_controller(&up, seed, SepticSmoother);
        let settings = *c.settings();
        let axis = Vector3::new(ax, ay, az);
        proptest::prop_assume!(axis.norm() > 0.1);
        let person = PersonEstimate {
            time: 0.0,
            parts: vec![PersonPart {
                cylinder: Cylinder {
                    base: nalgebra::Point3::new(x, y, z),
                    axis: Unit::new_normalize(axis),
                    radius,
                    length,
                },
                padding,
                velocity: Some(Vector3::zeros()),
            }],
        };
        let start = person.part_clearance(0, &c.links_at(&up).unwrap(), 0.0);
        proptest::prop_assume!(start > 0.0);
        let s = settings.ssm;
        let fixed = s.intrusion + s.robot_uncertainty;
        let band = s.tracked_speed_floor * s.reaction_time + fixed;
        let least = band.min(start) - 0.005;
        c.set_goal(&down).unwrap();
        let mut before = start;
        for _ in 0..40 {
            let r = c.cycle(&person, 0.1).unwrap();
            for q in &r.samples {
                let d = person.part_clearance(0, &c.links_at(&q.position).unwrap(), 0.0);
                proptest::prop_assert!(d > least, "came within {} (band {}, start {})", d, band, start);
            }
            let d = person.part_clearance(0, &c.links_at(&c.state().position).unwrap(), 0.0);
            let s_h = s.tracked_speed_floor * (s.reaction_time + c.stop_model().at(c.speed_scale()));
            proptest::prop_assert!(
                d > (s_h + fixed).min(start) - 0.005,
                "{} away at scale {} (S_h + C + Z_r {}, start {}, {} a cycle before)",
                d, c.speed_scale(), s_h + fixed, start, before
            );
            before = d;
            if c.done() {
                break;
            }
        }
    }
}
