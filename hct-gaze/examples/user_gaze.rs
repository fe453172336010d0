//! A gaze scheduler written outside hct-gaze against its public traits, beside the
//! built-in receding horizon on the same two-camera scenario (both cameras start looking
//! away; one forearm, unobserved, next to the arm).
//!
//! ```text
//! cargo run --release -p hct-gaze --example user_gaze
//! ```
//!
//! The user's scheduler, `NearestPart`, points every active camera at the keypart whose
//! belief (its capsule grown by its σ) comes nearest the arm over the next second: a
//! ten-line policy with no horizon and no information term. After 15 cycles it prints,
//! per scheduler, where the cameras ended up and the cycle they first saw the forearm.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use hct_core::body::Keypart;
use hct_core::camera::Camera;
use hct_core::mount::PanTiltState;
use hct_core::query::segment_segment_distance;
use hct_gaze::prelude::*;
use hct_gaze::scenario::Scenario;

/// Every active camera at the keypart nearest the arm over the next second.
struct NearestPart;

impl GazeScheduler for NearestPart {
    fn name(&self) -> &str {
        "nearest_part"
    }

    fn decide(&mut self, input: &GazeInput<'_>) -> Result<GazeDecision> {
        let arm: Vec<_> = (0..=10)
            .flat_map(|i| input.arm.envelopes(input.time + 0.1 * i as f64))
            .collect();
        // The part whose grown capsule comes nearest any of the arm's.
        let gap = |p: &PartBelief| {
            let q = &p.capsule;
            arm.iter()
                .map(|c| {
                    segment_segment_distance(&c.a, &c.b, &q.a, &q.b) - c.radius - q.radius - p.sigma
                })
                .fold(f64::INFINITY, f64::min)
        };
        let target = input
            .belief
            .parts()
            .iter()
            .min_by(|a, b| gap(a).total_cmp(&gap(b)))
            .map(|p| nalgebra::center(&p.capsule.a, &p.capsule.b));
        let commands = input
            .mounts
            .iter()
            .map(|m| {
                let t = target.filter(|_| !m.is_fixed())?;
                m.aim_at(&t).ok().map(|(a, _)| a)
            })
            .collect();
        Ok(GazeDecision {
            commands,
            objective: f64::NAN,
            value_to_go: 0.0,
            information: 0.0,
            plan: Vec::new(),
        })
    }
}

fn main() {
    let part = Keypart::LeftLowerArm;
    let dt = 0.1;
    let mut schedulers: Vec<Box<dyn GazeScheduler>> = vec![
        Box::new(NearestPart),
        Box::new(RecedingHorizon::new(HorizonSettings::default()).unwrap()),
    ];
    for scheduler in &mut schedulers {
        let mut sc = Scenario::new(1.0, &[part], 0.3).unwrap();
        sc.states[0] = PanTiltState {
            pan: 1.2,
            ..Default::default()
        };
        sc.states[1] = PanTiltState {
            pan: -1.2,
            ..Default::default()
        };
        let c = sc.belief.part(part).capsule;
        let centre = nalgebra::center(&c.a, &c.b);
        let mut first_seen = None;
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
            let d = scheduler.decide(&input).unwrap();
            for (i, command) in d.commands.iter().enumerate() {
                if let Some(target) = command {
                    sc.states[i] = sc.mounts[i].step(&sc.states[i], *target, dt).unwrap();
                }
            }
            let sees = (0..2).any(|i| {
                let cam = Camera::new(
                    sc.intrinsics[i],
                    sc.mounts[i].camera_pose(sc.states[i].pan, sc.states[i].tilt),
                )
                .unwrap();
                cam.project(&centre)
                    .is_some_and(|p| cam.intrinsics().contains(&p))
            });
            if sees && first_seen.is_none() {
                first_seen = Some(cycle);
            }
            sc.belief.predict((cycle + 1) as f64 * dt);
        }
        println!(
            "{:>16}: pans {:+.2} {:+.2}, the forearm first seen at cycle {:?}, its sigma {:.2} m",
            scheduler.name(),
            sc.states[0].pan,
            sc.states[1].pan,
            first_seen,
            sc.belief.part(part).sigma
        );
    }
}
