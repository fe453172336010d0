//! The receding-horizon scheduler in a closed loop on the two-camera scenario: both cameras
//! start looking away, one forearm is unobserved next to the arm; prints each cycle's
//! commands, objective and what the cameras see.
//!
//! ```text
//! cargo run --release -p hct-gaze --example closed_loop
//! ```
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use hct_core::body::Keypart;
use hct_core::camera::Camera;
use hct_core::mount::PanTiltState;
use hct_gaze::risk::PlannedArm;
use hct_gaze::scenario::Scenario;
use hct_gaze::scheduler::{GazeInput, GazeScheduler, HorizonSettings, RecedingHorizon};

fn main() {
    let part = Keypart::LeftLowerArm;
    let mut sc = Scenario::new(1.0, &[part], 0.3).unwrap();
    sc.states[0] = PanTiltState {
        pan: 1.2,
        ..Default::default()
    };
    sc.states[1] = PanTiltState {
        pan: -1.2,
        ..Default::default()
    };
    let mut rh = RecedingHorizon::new(HorizonSettings::default()).unwrap();
    let dt = 0.1;
    let c = sc.belief.part(part).capsule;
    let centre = nalgebra::center(&c.a, &c.b);
    for cycle in 0..15 {
        let arm = PlannedArm {
            robot: &sc.robot,
            base: sc.base,
            q_of_t: Scenario::arm_q,
            padding: 0.02,
        };
        let input = GazeInput {
            time: cycle as f64 * dt,
            dt,
            mounts: &sc.mounts,
            states: &sc.states,
            intrinsics: &sc.intrinsics,
            belief: &sc.belief,
            arm: &arm,
        };
        let d = rh.decide(&input).unwrap();
        for c in 0..2 {
            sc.states[c] = sc.mounts[c]
                .step(&sc.states[c], d.commands[c].unwrap(), dt)
                .unwrap();
        }
        let sees: Vec<bool> = (0..2)
            .map(|c| {
                let cam = Camera::new(
                    sc.intrinsics[c],
                    sc.mounts[c].camera_pose(sc.states[c].pan, sc.states[c].tilt),
                )
                .unwrap();
                cam.project(&centre)
                    .is_some_and(|p| cam.intrinsics().contains(&p))
            })
            .collect();
        println!(
            "cycle {cycle:2}: objective {:+.5}  commands {:?}  pans {:.2} {:.2}  sees {} {:?}  sigma {:.2}",
            d.objective,
            d.commands.iter().map(|c| c.map(|(p, t)| (format!("{p:.2}"), format!("{t:.2}")))).collect::<Vec<_>>(),
            sc.states[0].pan, sc.states[1].pan, part.name(), sees,
            sc.belief.part(part).sigma
        );
        sc.belief.predict((cycle + 1) as f64 * dt);
    }
}
