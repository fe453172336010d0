//! A reproducible two-camera scenario for examples, property tests and benchmarks: the
//! simulated cell's rig (JAKA Zu7 on its pedestal, two mounts either side) and a person
//! standing across the table, some keyparts observed.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use hct_core::body::{BodyModel, BodyState, Keypart};
use hct_core::camera::Intrinsics;
use hct_core::mount::{PanTiltLimits, PanTiltMount, PanTiltState};
use hct_core::robot::Robot;

use crate::belief::{BeliefSettings, HumanBelief};
use crate::error::Result;

/// Everything a [`GazeInput`](crate::scheduler::GazeInput) needs, owned.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The two mounts.
    pub mounts: Vec<PanTiltMount>,
    /// Their states (initially looking at the table).
    pub states: Vec<PanTiltState>,
    /// D435 colour intrinsics, 640×480.
    pub intrinsics: Vec<Intrinsics>,
    /// The belief.
    pub belief: HumanBelief,
    /// The arm.
    pub robot: Robot,
    /// The arm's base.
    pub base: Isometry3<f64>,
}

impl Scenario {
    /// The rig with a person at `person_x` metres from the arm, every keypart observed at
    /// time 0 except those in `unseen`, which were last seen `age` seconds ago.
    pub fn new(person_x: f64, unseen: &[Keypart], age: f64) -> Result<Scenario> {
        let limits = PanTiltLimits::default();
        let mounts = vec![
            PanTiltMount::upright(
                Point3::new(0.5, 1.0, 1.6),
                -51f64.to_radians(),
                limits,
                false,
            )?,
            PanTiltMount::upright(
                Point3::new(0.5, -1.0, 1.6),
                51f64.to_radians(),
                limits,
                false,
            )?,
        ];
        let states = vec![
            PanTiltState {
                tilt: 22f64.to_radians(),
                ..Default::default()
            };
            2
        ];
        let k = Intrinsics::new(613.8, 613.9, 317.1, 248.8, 640, 480)?;
        let model = BodyModel::default();
        let person = BodyState {
            torso_position: Vector3::new(person_x, 0.0, 1.1),
            torso_rotation: Vector3::new(0.0, 0.15, std::f64::consts::PI),
            ..BodyState::default()
        };
        let pose = model.forward_kinematics(&person)?;
        let mut belief = HumanBelief::new(
            Point3::new(person_x, 0.0, 1.0),
            &model,
            -age,
            BeliefSettings::default(),
        )?;
        let mut seen = [true; Keypart::COUNT];
        for p in unseen {
            seen[p.index()] = false;
        }
        belief.update(-age, Some(&pose.cylinders), &[true; Keypart::COUNT])?;
        belief.update(0.0, Some(&pose.cylinders), &seen)?;
        let base = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.74),
            UnitQuaternion::identity(),
        );
        Ok(Scenario {
            mounts,
            states,
            intrinsics: vec![k; 2],
            belief,
            robot: Robot::jaka_zu7()?,
            base,
        })
    }

    /// The arm's pick-and-place of the simulated cell's scenes (degrees → radians), cyclic
    /// with 1.2 s per segment.
    pub fn arm_q(t: f64) -> Vec<f64> {
        const W: [[f64; 6]; 6] = [
            [25.0, 50.0, -90.0, 130.0, 90.0, 0.0],
            [25.0, 30.0, -40.0, 100.0, 90.0, 0.0],
            [25.0, 50.0, -90.0, 130.0, 90.0, 0.0],
            [-25.0, 50.0, -90.0, 130.0, 90.0, 0.0],
            [-25.0, 30.0, -40.0, 100.0, 90.0, 0.0],
            [-25.0, 50.0, -90.0, 130.0, 90.0, 0.0],
        ];
        let x = (t / 1.2).max(0.0);
        let i = (x.floor() as usize) % W.len();
        let s = x - x.floor();
        let s = s * s * (3.0 - 2.0 * s);
        let (a, b) = (&W[i], &W[(i + 1) % W.len()]);
        a.iter()
            .zip(b)
            .map(|(a, b)| (a + (b - a) * s).to_radians())
            .collect()
    }
}
