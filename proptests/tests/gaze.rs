//! The gaze scheduler: commands within the mounts' limits, a safe scene scores ~0, and an
//! unobserved keypart near the arm draws a camera within a bounded number of cycles.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::Keypart;
use hct_core::camera::Camera;
use hct_core::mount::PanTiltState;
use hct_gaze::risk::{PlannedArm, StaticArm};
use hct_gaze::scenario::Scenario;
use hct_gaze::scheduler::{GazeInput, GazeScheduler, HorizonSettings, RecedingHorizon, TorsoGaze};
use proptest::prelude::*;

fn arm(sc: &Scenario) -> PlannedArm<'_, fn(f64) -> Vec<f64>> {
    PlannedArm {
        robot: &sc.robot,
        base: sc.base,
        q_of_t: Scenario::arm_q,
        padding: 0.02,
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    #[test]
    fn commands_and_motion_stay_within_limits(
        x in 0.9f64..2.0, pans in prop::array::uniform2(-2.5f64..2.5), tilts in prop::array::uniform2(-1.0f64..1.3),
        unseen in prop::collection::vec(0usize..10, 0..6), cycles in 1usize..8,
    ) {
        let unseen: Vec<Keypart> = unseen.into_iter().map(|i| Keypart::ALL[i]).collect();
        let mut sc = Scenario::new(x, &unseen, 0.5).unwrap();
        for c in 0..2 {
            let l = sc.mounts[c].limits();
            let (p, t) = l.clamp(pans[c], tilts[c]);
            sc.states[c] = PanTiltState { pan: p, tilt: t, ..Default::default() };
        }
        let mut plain = RecedingHorizon::new(HorizonSettings::default()).unwrap();
        let mut smoothed = hct_gaze::smooth::Smoothed::new(
            RecedingHorizon::new(HorizonSettings::default()).unwrap(),
            hct_gaze::smooth::SmoothSettings::default(),
        );
        let rh: &mut dyn GazeScheduler = if cycles % 2 == 0 { &mut plain } else { &mut smoothed };
        let dt = 0.1;
        for cycle in 0..cycles {
            let forecast = arm(&sc);
            let input = GazeInput {
                time: cycle as f64 * dt, dt, mounts: &sc.mounts, states: &sc.states,
                intrinsics: &sc.intrinsics, belief: &sc.belief, arm: &forecast,
            };
            let d = rh.decide(&input).unwrap();
            prop_assert!(d.objective <= 1e-12);
            for c in 0..2 {
                let l = *sc.mounts[c].limits();
                let (p, t) = d.commands[c].unwrap();
                prop_assert!(p >= l.pan.0 - 1e-12 && p <= l.pan.1 + 1e-12);
                prop_assert!(t >= l.tilt.0 - 1e-12 && t <= l.tilt.1 + 1e-12);
                let before = sc.states[c];
                let after = sc.mounts[c].step(&before, (p, t), dt).unwrap();
                prop_assert!(after.pan_rate.abs() <= l.max_speed + 1e-9);
                prop_assert!(after.tilt_rate.abs() <= l.max_speed + 1e-9);
                prop_assert!((after.pan_rate - before.pan_rate).abs() <= l.max_accel * dt + 1e-9);
                prop_assert!((after.pan - before.pan).abs() <= l.max_speed * dt + 1e-9);
                sc.states[c] = after;
            }
            sc.belief.predict((cycle + 1) as f64 * dt);
        }
    }

    /// The baseline points every camera's optical axis at the torso's centre wherever the
    /// person stands within the mounts' reach.
    #[test]
    fn the_torso_baseline_looks_at_the_torso(x in 0.9f64..2.5) {
        let sc = Scenario::new(x, &[], 0.5).unwrap();
        let forecast = arm(&sc);
        let input = GazeInput {
            time: 0.0, dt: 0.1, mounts: &sc.mounts, states: &sc.states,
            intrinsics: &sc.intrinsics, belief: &sc.belief, arm: &forecast,
        };
        let d = TorsoGaze.decide(&input).unwrap();
        let torso = &sc.belief.part(Keypart::Torso).capsule;
        let centre = nalgebra::center(&torso.a, &torso.b);
        for c in 0..2 {
            let (pan, tilt) = d.commands[c].unwrap();
            let (_, reachable) = sc.mounts[c].aim_at(&centre).unwrap();
            let cam = sc.mounts[c].camera(sc.intrinsics[c], pan, tilt).unwrap();
            let px = cam.project(&centre).unwrap();
            let k = &sc.intrinsics[c];
            if reachable {
                prop_assert!((px.x - k.cx).abs() < 1.0 && (px.y - k.cy).abs() < 1.0, "{px:?}");
            } else {
                // Out of reach: clamped, so at least one axis sits on its limit.
                let l = sc.mounts[c].limits();
                let on = |v: f64, (lo, hi): (f64, f64)| (v - lo).abs() < 1e-9 || (v - hi).abs() < 1e-9;
                prop_assert!(on(pan, l.pan) || on(tilt, l.tilt), "({pan}, {tilt}) inside {l:?}");
            }
        }
    }

    #[test]
    fn far_from_the_arm_the_objective_is_near_zero(x in 3.5f64..4.5) {
        let sc = Scenario::new(x, &[], 0.0).unwrap();
        let forecast = arm(&sc);
        let input = GazeInput {
            time: 0.0, dt: 0.1, mounts: &sc.mounts, states: &sc.states,
            intrinsics: &sc.intrinsics, belief: &sc.belief, arm: &forecast,
        };
        // The paper's objective (no information term, which may turn a camera for what it
        // would learn and pay the switching cost for it).
        let paper = HorizonSettings { information_weight: 0.0, ..Default::default() };
        let d = RecedingHorizon::new(paper).unwrap().decide(&input).unwrap();
        prop_assert!(d.objective.abs() < 1e-6, "{}", d.objective);
    }

    #[test]
    fn an_unobserved_keypart_near_the_arm_draws_a_camera(
        part in prop::sample::select(vec![Keypart::LeftLowerArm, Keypart::RightLowerArm, Keypart::RightUpperArm]),
        x in 1.0f64..1.4, away in prop::array::uniform2(1.2f64..2.5), sign in prop::array::uniform2(prop::bool::ANY),
    ) {
        let mut sc = Scenario::new(x, &[part], 0.3).unwrap();
        // Both cameras look away from the cell.
        for c in 0..2 {
            let pan = if sign[c] { away[c] } else { -away[c] };
            sc.states[c] = PanTiltState { pan: sc.mounts[c].limits().clamp(pan, 0.0).0, tilt: 0.0, ..Default::default() };
        }
        let mut rh = RecedingHorizon::new(HorizonSettings::default()).unwrap();
        let dt = 0.1;
        let centre = {
            let c = &sc.belief.part(part).capsule;
            nalgebra::center(&c.a, &c.b)
        };
        let mut drawn = None;
        for cycle in 0..15 {
            let forecast = arm(&sc);
            let input = GazeInput {
                time: cycle as f64 * dt, dt, mounts: &sc.mounts, states: &sc.states,
                intrinsics: &sc.intrinsics, belief: &sc.belief, arm: &forecast,
            };
            let d = rh.decide(&input).unwrap();
            for c in 0..2 {
                sc.states[c] = sc.mounts[c].step(&sc.states[c], d.commands[c].unwrap(), dt).unwrap();
            }
            let sees = (0..2).any(|c| {
                let cam = Camera::new(sc.intrinsics[c], sc.mounts[c].camera_pose(sc.states[c].pan, sc.states[c].tilt)).unwrap();
                cam.project(&centre).is_some_and(|p| cam.intrinsics().contains(&p))
            });
            if sees {
                drawn = Some(cycle + 1);
                break;
            }
            sc.belief.predict((cycle + 1) as f64 * dt);
        }
        // 180°/s servos turn any camera onto the cell within about a second.
        prop_assert!(drawn.is_some_and(|n| n <= 12), "not drawn within 15 cycles");
    }
}

#[test]
fn mismatched_inputs_and_bad_settings_are_errors() {
    let sc = Scenario::new(1.3, &[], 0.0).unwrap();
    let forecast = StaticArm(Vec::new());
    let input = GazeInput {
        time: 0.0,
        dt: 0.1,
        mounts: &sc.mounts,
        states: &sc.states[..1],
        intrinsics: &sc.intrinsics,
        belief: &sc.belief,
        arm: &forecast,
    };
    let mut rh = RecedingHorizon::new(HorizonSettings::default()).unwrap();
    assert!(rh.decide(&input).is_err());
    let input = GazeInput {
        states: &sc.states,
        dt: f64::NAN,
        ..input
    };
    assert!(rh.decide(&input).is_err());
    assert!(RecedingHorizon::new(HorizonSettings {
        gamma: 1.0,
        ..Default::default()
    })
    .is_err());
}

/// The information term (issue 16): far from the arm nothing is risky, so the paper's
/// objective leaves a camera looking away from a person it has lost; with the information
/// weight the camera turns to the most uncertain keypart.
#[test]
fn far_from_the_arm_information_alone_turns_a_camera_to_the_person() {
    let run = |information_weight: f64| -> bool {
        let mut sc = Scenario::new(3.8, &[Keypart::Head, Keypart::Torso], 2.0).unwrap();
        for c in 0..2 {
            let pan = sc.mounts[c].limits().clamp(2.3, 0.0).0;
            sc.states[c] = PanTiltState {
                pan,
                tilt: 0.0,
                ..Default::default()
            };
        }
        let settings = HorizonSettings {
            information_weight,
            ..Default::default()
        };
        let mut rh = RecedingHorizon::new(settings).unwrap();
        let head = {
            let c = &sc.belief.part(Keypart::Head).capsule;
            nalgebra::center(&c.a, &c.b)
        };
        let dt = 0.1;
        for cycle in 0..20 {
            let forecast = StaticArm(Vec::new());
            let input = GazeInput {
                time: cycle as f64 * dt,
                dt,
                mounts: &sc.mounts,
                states: &sc.states,
                intrinsics: &sc.intrinsics,
                belief: &sc.belief,
                arm: &forecast,
            };
            let d = rh.decide(&input).unwrap();
            for c in 0..2 {
                sc.states[c] = sc.mounts[c]
                    .step(&sc.states[c], d.commands[c].unwrap(), dt)
                    .unwrap();
            }
            sc.belief.predict((cycle + 1) as f64 * dt);
        }
        (0..2).any(|c| {
            let cam = Camera::new(
                sc.intrinsics[c],
                sc.mounts[c].camera_pose(sc.states[c].pan, sc.states[c].tilt),
            )
            .unwrap();
            cam.project(&head)
                .is_some_and(|p| cam.intrinsics().contains(&p))
        })
    };
    assert!(run(0.1), "with information the head is looked at");
    assert!(!run(0.0), "the paper's objective has nothing to gain there");
}

/// Four cameras (issue 16): past `max_joint_combinations` the cameras are chosen by
/// coordinate ascent; its decision stays within the mounts' limits and its ranked value
/// lies close to the exhaustive search's (which it never needs to beat: both are beam
/// searches). A one-combination cap on two cameras takes the same path.
#[test]
fn coordinate_ascent_over_many_cameras_stays_near_the_exhaustive_search() {
    for x in [1.1, 1.3, 1.6] {
        let sc = Scenario::new(x, &[Keypart::RightLowerArm, Keypart::Head], 1.0).unwrap();
        let mounts: Vec<_> = sc.mounts.iter().chain(&sc.mounts).cloned().collect();
        let states: Vec<_> = sc.states.iter().chain(&sc.states).cloned().collect();
        let intrinsics: Vec<_> = sc
            .intrinsics
            .iter()
            .chain(&sc.intrinsics)
            .cloned()
            .collect();
        let forecast = arm(&sc);
        for (cams, cap) in [
            (4, HorizonSettings::default().max_joint_combinations),
            (2, 1),
        ] {
            let input = GazeInput {
                time: 0.0,
                dt: 0.1,
                mounts: &mounts[..cams],
                states: &states[..cams],
                intrinsics: &intrinsics[..cams],
                belief: &sc.belief,
                arm: &forecast,
            };
            let value =
                |d: &hct_gaze::scheduler::GazeDecision| d.objective + d.information + d.value_to_go;
            let exhaustive = RecedingHorizon::new(HorizonSettings {
                max_joint_combinations: usize::MAX,
                ..Default::default()
            })
            .unwrap()
            .decide(&input)
            .unwrap();
            let coordinate = RecedingHorizon::new(HorizonSettings {
                max_joint_combinations: cap,
                ..Default::default()
            })
            .unwrap()
            .decide(&input)
            .unwrap();
            let (e, c) = (value(&exhaustive), value(&coordinate));
            assert!(
                c >= e - 0.05 * e.abs().max(1.0),
                "x {x}, {cams} cameras: coordinate {c} against exhaustive {e}"
            );
            for (m, cmd) in mounts.iter().zip(&coordinate.commands) {
                let l = m.limits();
                let (p, t) = cmd.unwrap();
                assert!(p >= l.pan.0 - 1e-12 && p <= l.pan.1 + 1e-12);
                assert!(t >= l.tilt.0 - 1e-12 && t <= l.tilt.1 + 1e-12);
            }
        }
    }
    assert!(RecedingHorizon::new(HorizonSettings {
        max_joint_combinations: 0,
        ..Default::default()
    })
    .is_err());
}
