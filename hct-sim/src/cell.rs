//! The simulated cell: a scene stepped through time.
//!
//! Each [`Cell::step`] advances the pan-tilt mounts towards their commands, moves the arm
//! along its pick-and-place cycle and the person along its keyframed motion, renders every
//! camera from its *actual* pose (servo state plus pointing error) and reports the frames
//! with the pose the mount's *encoders* report (quantised, without the pointing error), as a
//! real rig would. Ground truth comes with every frame.

use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector3};

use hct_core::body::{BodyPose, BodyState, Keypart, Keypoint};
use hct_core::camera::{Camera, Intrinsics};
use hct_core::mount::{PanTiltLimits, PanTiltMount, PanTiltState};
use hct_core::pipeline::RgbdFrame;
use hct_core::robot::Robot;
use hct_geom::rng::SplitMix64;
use hct_geom::shape::Capsule;

use crate::error::{Result, SimError};
use crate::person::{human_shapes, Motion};
use crate::render::{render, Surface, World};
use crate::scene::{BoxSpec, Scene};
use hct_geom::shape::Solid;

/// How a keypoint appears to one camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Visibility {
    /// In the image and not hidden.
    Visible,
    /// Hidden by the person's own body.
    SelfOccluded,
    /// Hidden by the arm or furniture.
    Occluded,
    /// Behind the camera or outside the image.
    OutOfView,
}

/// Ground truth of one camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraTruth {
    /// The camera at its actual pose (what rendered the image).
    pub actual: Camera,
    /// Each keypoint's projection into the actual camera (`None` behind it).
    pub pixels: [Option<Point2<f64>>; Keypoint::COUNT],
    /// Each keypoint's visibility.
    pub visibility: [Visibility; Keypoint::COUNT],
}

/// Ground truth of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameTruth {
    /// The person's 24-DOF state.
    pub state: BodyState,
    /// Its forward kinematics with the person's own body model: keypoints and cylinders.
    pub pose: BodyPose,
    /// Whether each keypart's cylinder centre lies in the monitored workspace.
    pub in_workspace: [bool; Keypart::COUNT],
    /// Per camera.
    pub cameras: Vec<CameraTruth>,
}

/// One simulated frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SimFrame {
    /// Frame number from 0.
    pub index: usize,
    /// Time, seconds.
    pub time: f64,
    /// What each camera delivers (camera posed as its encoders report).
    pub frames: Vec<RgbdFrame>,
    /// Ground truth.
    pub truth: FrameTruth,
    /// The arm's joint positions.
    pub robot_q: Vec<f64>,
    /// The arm's link envelopes in the world at `robot_q`, padded by the scene's padding.
    pub robot_envelopes: Vec<Capsule>,
    /// Each mount's servo state.
    pub mounts: Vec<PanTiltState>,
}

/// A scene in motion.
#[derive(Debug, Clone)]
pub struct Cell {
    scene: Scene,
    robot: Robot,
    base: Isometry3<f64>,
    waypoints: Vec<Vec<f64>>,
    mounts: Vec<PanTiltMount>,
    intrinsics: Vec<Intrinsics>,
    states: Vec<PanTiltState>,
    errors: Vec<(f64, f64)>,
    /// Per camera, its extrinsic calibration error (pan, tilt), radians, for the trial.
    calibration: Vec<(f64, f64)>,
    furniture: Vec<Solid>,
    motion: Motion,
    rng: SplitMix64,
    frame: usize,
}

impl Cell {
    /// The cell of `scene` for the trial with `seed` (the person's height and motion
    /// variation, depth noise and pointing errors all follow from it).
    pub fn new(scene: &Scene, seed: u64) -> Result<Cell> {
        scene.validate()?;
        let robot = match scene.robot.description.as_str() {
            "jaka_zu7" => Robot::jaka_zu7()?,
            path => {
                let p = std::path::Path::new(path);
                let p = match (&scene.source, p.is_relative()) {
                    (Some(src), true) => src.parent().unwrap_or(std::path::Path::new(".")).join(p),
                    _ => p.to_path_buf(),
                };
                Robot::from_urdf_file(&p)?
            }
        };
        let waypoints: Vec<Vec<f64>> = scene
            .robot
            .waypoints
            .iter()
            .map(|w| w.iter().map(|d| d.to_radians()).collect())
            .collect();
        for (i, w) in waypoints.iter().enumerate() {
            if w.len() != robot.dof() {
                return Err(SimError::Field {
                    field: format!("robot.waypoints[{i}]"),
                    reason: format!("has {} joints, the robot {}", w.len(), robot.dof()),
                });
            }
            if !robot.within_limits(w) {
                return Err(SimError::Field {
                    field: format!("robot.waypoints[{i}]"),
                    reason: "outside the robot's joint limits".into(),
                });
            }
        }
        let r = &scene.robot;
        let base = Isometry3::from_parts(
            Translation3::new(r.base[0], r.base[1], r.base[2]),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), r.yaw.to_radians()),
        );
        let mut mounts = Vec::new();
        let mut intrinsics = Vec::new();
        let mut states = Vec::new();
        for (i, c) in scene.cameras.iter().enumerate() {
            let l = &c.limits;
            let limits = PanTiltLimits {
                pan: (l.pan[0].to_radians(), l.pan[1].to_radians()),
                tilt: (l.tilt[0].to_radians(), l.tilt[1].to_radians()),
                max_speed: l.max_speed.to_radians(),
                max_accel: l.max_accel.to_radians(),
            };
            let p = c.position;
            mounts.push(PanTiltMount::upright(
                Point3::new(p[0], p[1], p[2]),
                c.heading.to_radians(),
                limits,
                c.fixed,
            )?);
            intrinsics.push(scene.scaled_intrinsics(i)?);
            states.push(PanTiltState {
                pan: c.pan.to_radians(),
                tilt: c.tilt.to_radians(),
                ..Default::default()
            });
        }
        let furniture = scene.cell.boxes.iter().map(BoxSpec::solid).collect();
        let mut rng = SplitMix64::new(seed ^ 0x00C0_FFEE);
        let motion = Motion::from_spec_on_floor(
            &scene.person,
            scene.cell.room_min[2],
            &mut SplitMix64::new(seed),
        )?;
        let errors = scene
            .cameras
            .iter()
            .map(|c| pointing_error(c.fixed, c.limits.pointing_error, &mut rng))
            .collect();
        // The calibration errors from a stream of their own: a figure of 0 leaves every
        // other draw of the trial as it was.
        let mut calibration_rng = SplitMix64::new(seed ^ 0x0CA1_1B2A);
        let calibration = scene
            .cameras
            .iter()
            .map(|c| {
                let s = c.limits.calibration_error.to_radians();
                (s * calibration_rng.normal(), s * calibration_rng.normal())
            })
            .collect();
        Ok(Cell {
            scene: scene.clone(),
            robot,
            base,
            waypoints,
            mounts,
            intrinsics,
            states,
            errors,
            calibration,
            furniture,
            motion,
            rng,
            frame: 0,
        })
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The robot description.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The robot's base in the world.
    pub fn robot_base(&self) -> &Isometry3<f64> {
        &self.base
    }

    /// The camera mounts.
    pub fn mounts(&self) -> &[PanTiltMount] {
        &self.mounts
    }

    /// The cameras' intrinsics (at the scene's resolution scale).
    pub fn intrinsics(&self) -> &[Intrinsics] {
        &self.intrinsics
    }

    /// The mounts' current servo states.
    pub fn mount_states(&self) -> &[PanTiltState] {
        &self.states
    }

    /// The person's motion (height, body model).
    pub fn motion(&self) -> &Motion {
        &self.motion
    }

    /// Frames in one trial (`duration · fps`).
    pub fn frame_count(&self) -> usize {
        (self.scene.duration * self.scene.fps).round().max(1.0) as usize
    }

    /// The arm's joint positions at time `t` (the cyclic pick-and-place).
    pub fn robot_q(&self, t: f64) -> Vec<f64> {
        let n = self.waypoints.len();
        let seg = self.scene.robot.segment_time;
        let x = (t / seg).max(0.0);
        let i = (x.floor() as usize) % n;
        let s = x - x.floor();
        let s = s * s * (3.0 - 2.0 * s);
        let (a, b) = (&self.waypoints[i], &self.waypoints[(i + 1) % n]);
        a.iter().zip(b).map(|(a, b)| a + (b - a) * s).collect()
    }

    /// The arm's world envelopes at `q`, grown by `padding`.
    pub fn robot_envelopes(&self, q: &[f64], padding: f64) -> Result<Vec<Capsule>> {
        Ok(self
            .robot
            .world_envelopes(q, padding)?
            .into_iter()
            .map(|(_, c)| c.transformed(&self.base))
            .collect())
    }

    /// The solid world at time `t` with the person in `state` (for rendering and queries).
    pub fn world(&self, q: &[f64], pose: &BodyPose) -> Result<World> {
        let c = &self.scene.cell;
        let mut solids: Vec<(Solid, Surface)> = self
            .furniture
            .iter()
            .map(|s| (*s, Surface::Furniture))
            .collect();
        for cap in self.robot_envelopes(q, 0.0)? {
            solids.push((
                Solid::RoundCone {
                    a: cap.a,
                    b: cap.b,
                    ra: cap.radius,
                    rb: cap.radius,
                },
                Surface::Robot,
            ));
        }
        for s in human_shapes(pose, self.motion.height()) {
            solids.push((s, Surface::Person));
        }
        Ok(World {
            room_min: c.room_min.into(),
            room_max: c.room_max.into(),
            solids,
        })
    }

    /// The arm's task waypoints, radians.
    pub fn waypoints(&self) -> &[Vec<f64>] {
        &self.waypoints
    }

    /// The TRUE person's solids at time `t` (the simulator's body shapes, for contact
    /// checks between frames).
    pub fn person_shapes_at(&self, t: f64) -> Result<Vec<Solid>> {
        let state = self.motion.state_at(t, self.scene.cell.room_min[2])?;
        let pose = self.motion.model().forward_kinematics(&state)?;
        Ok(human_shapes(&pose, self.motion.height()))
    }

    /// The time of the next frame [`Cell::step`] renders, seconds.
    pub fn next_time(&self) -> f64 {
        self.frame as f64 / self.scene.fps
    }

    /// Advances one frame. `commands[i]` is camera `i`'s `(pan, tilt)` target in radians
    /// (`None`: hold); fixed mounts ignore commands. The first call renders time 0 without
    /// moving the mounts. The arm plays its scripted cycle ([`Cell::robot_q`]).
    pub fn step(&mut self, commands: &[Option<(f64, f64)>]) -> Result<SimFrame> {
        self.step_with_arm(commands, None)
    }

    /// [`Cell::step`] with the arm where a controller put it: `arm` is its joint positions at
    /// this frame's time (`None`: the scripted cycle). Errors: a wrong joint count or
    /// non-finite positions.
    pub fn step_with_arm(
        &mut self,
        commands: &[Option<(f64, f64)>],
        arm: Option<&[f64]>,
    ) -> Result<SimFrame> {
        if let Some(q) = arm {
            if q.len() != self.robot.dof() || !q.iter().all(|x| x.is_finite()) {
                return Err(SimError::Field {
                    field: "arm".into(),
                    reason: format!(
                        "needs {} finite joint positions, got {:?}",
                        self.robot.dof(),
                        q
                    ),
                });
            }
        }
        let dt = 1.0 / self.scene.fps;
        if self.frame > 0 {
            for i in 0..self.mounts.len() {
                let target = commands
                    .get(i)
                    .copied()
                    .flatten()
                    .unwrap_or((self.states[i].pan, self.states[i].tilt));
                let before = self.states[i];
                self.states[i] = self.mounts[i].step(&before, target, dt)?;
                let moved = (self.states[i].pan - before.pan).abs()
                    + (self.states[i].tilt - before.tilt).abs()
                    > 1e-6;
                if moved {
                    let spec = &self.scene.cameras[i];
                    self.errors[i] =
                        pointing_error(spec.fixed, spec.limits.pointing_error, &mut self.rng);
                }
            }
        }
        let time = self.frame as f64 * dt;
        let state = self.motion.state_at(time, self.scene.cell.room_min[2])?;
        let pose = self.motion.model().forward_kinematics(&state)?;
        let q = arm.map_or_else(|| self.robot_q(time), <[f64]>::to_vec);
        let world = self.world(&q, &pose)?;
        let mut frames = Vec::with_capacity(self.mounts.len());
        let mut cameras = Vec::with_capacity(self.mounts.len());
        for i in 0..self.mounts.len() {
            let s = self.states[i];
            let (ep, et) = self.errors[i];
            let (cp, ct) = self.calibration[i];
            let actual =
                self.mounts[i].camera(self.intrinsics[i], s.pan + ep + cp, s.tilt + et + ct)?;
            let step = self.scene.cameras[i].limits.encoder_step.to_radians();
            let quant = |a: f64| {
                if step > 0.0 {
                    (a / step).round() * step
                } else {
                    a
                }
            };
            let reported =
                self.mounts[i].camera(self.intrinsics[i], quant(s.pan), quant(s.tilt))?;
            let r = render(&actual, &world, Some((&self.scene.depth, &mut self.rng)))?;
            cameras.push(camera_truth(&actual, &pose, &world));
            frames.push(RgbdFrame {
                camera: reported,
                color: None,
                depth: r.depth,
                timestamp: time,
            });
        }
        let ws_lo = self.scene.cell.workspace_min;
        let ws_hi = self.scene.cell.workspace_max;
        let in_workspace = std::array::from_fn(|j| {
            let c = pose.cylinders[j].center();
            (0..3).all(|a| c[a] >= ws_lo[a] && c[a] <= ws_hi[a])
        });
        let robot_envelopes = self.robot_envelopes(&q, self.scene.robot.padding)?;
        let frame = SimFrame {
            index: self.frame,
            time,
            frames,
            truth: FrameTruth {
                state,
                pose,
                in_workspace,
                cameras,
            },
            robot_q: q,
            robot_envelopes,
            mounts: self.states.clone(),
        };
        self.frame += 1;
        Ok(frame)
    }
}

fn pointing_error(fixed: bool, sigma_deg: f64, rng: &mut SplitMix64) -> (f64, f64) {
    if fixed {
        // A fixed camera is calibrated where it stands.
        return (0.0, 0.0);
    }
    let s = sigma_deg.to_radians();
    (s * rng.normal(), s * rng.normal())
}

/// Visibility of every keypoint from `camera`: out of view; occluded when the first solid
/// along the ray to it is the arm or furniture; self-occluded when it is the person's skin
/// but nearer than the keypoint's depth below the skin allows (1.5 × that depth + 3 cm);
/// visible otherwise.
pub fn camera_truth(camera: &Camera, pose: &BodyPose, world: &World) -> CameraTruth {
    let k = camera.intrinsics();
    let centre = camera.center();
    let mut pixels = [None; Keypoint::COUNT];
    let mut visibility = [Visibility::OutOfView; Keypoint::COUNT];
    for kp in Keypoint::ALL {
        let p = pose.keypoint(kp);
        let px = camera.project(&p);
        pixels[kp.index()] = px;
        let Some(px) = px else { continue };
        if !k.contains(&px) {
            continue;
        }
        let to = p - centre;
        let dist = to.norm();
        if dist < 1e-6 {
            continue;
        }
        let below_skin = world
            .solids
            .iter()
            .filter(|(_, s)| *s == Surface::Person)
            .map(|(s, _)| -s.signed_distance(&p))
            .fold(0.0, f64::max);
        let tol = 1.5 * below_skin + 0.03;
        visibility[kp.index()] = match world.first_hit(&centre, &(to / dist), dist) {
            // The keypoint is inside the body: the ray enters the person's skin first.
            Some((t, Surface::Person)) if t >= dist - tol => Visibility::Visible,
            Some((_, Surface::Person)) => Visibility::SelfOccluded,
            Some(_) => Visibility::Occluded,
            // Inside no solid (cannot happen for a body keypoint; counts as seen).
            None => Visibility::Visible,
        };
    }
    CameraTruth {
        actual: camera.clone(),
        pixels,
        visibility,
    }
}
