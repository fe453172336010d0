//! The controller against a person standing still: the commanded arm never enters the
//! padded estimate, keeps the ISO/TS 15066 separation whenever it moves, and every
//! commanded sample is within the joint limits.

use hct_control::{
    world_at_rest, Controller, ControllerSettings, PersonEstimate, PersonPart, SsmMonitor,
};
use hct_geom::rng::SplitMix64;
use hct_geom::robot::Robot;
use hct_geom::shape::Cylinder;
use hct_plan::{KinematicLimits, RrtConnect, RrtConnectParams, SepticSmoother};
use nalgebra::{Isometry3, Unit, Vector3};

#[test]
fn a_still_person_is_never_entered_and_limits_hold() {
    let deg = |v: [f64; 6]| v.iter().map(|d| d.to_radians()).collect::<Vec<_>>();
    let up = deg([25.0, 35.0, 0.0, 50.0, 90.0, 0.0]);
    let down = deg([25.0, 15.0, 0.0, 30.0, 90.0, 0.0]);
    let limits = KinematicLimits::uniform(6, 1.57, 6.0, 60.0);
    let mut rng = SplitMix64::new(11);
    let mut reached = 0;
    let trials = 6;
    for trial in 0..trials {
        let settings = ControllerSettings::default();
        let world = world_at_rest(Robot::jaka_zu7().unwrap(), Vec::new(), &up).unwrap();
        let mut c = Controller::new(
            world,
            Isometry3::identity(),
            limits.clone(),
            &up,
            RrtConnect {
                params: RrtConnectParams {
                    seed: trial,
                    ..Default::default()
                },
            },
            SepticSmoother,
            SsmMonitor::new(settings.ssm).unwrap(),
            settings,
        )
        .unwrap();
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
        let dt = c.settings().control_period;
        let mut prev = c.state().clone();
        for _ in 0..80 {
            let r = c.cycle(&person, 0.1).unwrap();
            for s in &r.samples {
                let links = c.links_at(&s.position).unwrap();
                let d = person.part_clearance(0, &links, 0.0);
                assert!(
                    d > 0.0,
                    "trial {trial}: the arm entered the padded estimate ({d})"
                );
                for j in 0..6 {
                    assert!(s.velocity[j].abs() <= limits.velocity[j] * 1.001);
                    assert!(s.acceleration[j].abs() <= limits.acceleration[j] * 1.02);
                    let jerk = (s.acceleration[j] - prev.acceleration[j]) / dt;
                    assert!(
                        jerk.abs() <= limits.jerk[j] * 1.05,
                        "trial {trial}: jerk {jerk}"
                    );
                }
                prev = s.clone();
            }
            if let Some(a) = r.assessment {
                // Moving at scale σ > 0 only with the clearance S_p asks for at σ.
                if a.speed_scale > 0.0 {
                    assert!(a.clearance >= a.terms.total() - a.terms.z_d - 1e-9);
                }
            }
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
