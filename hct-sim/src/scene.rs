//! Scene files: the cell, the robot, the cameras, the sensor and detector models and the
//! person's keyframed motion, as TOML.
//!
//! Every section but `person.keyframes` has defaults (the paper's rig, `sensors.md`'s
//! figures), unknown keys are errors, and [`Scene::validate`] names the offending field
//! (`cameras[1].limits.max_speed`), so a bad file fails before a frame is rendered.
//! Angles in files are degrees; lengths metres; times seconds.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Result, SimError};
use hct_core::body::Keypart;

/// A whole scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Short name, used in reports.
    pub name: String,
    /// What happens in it.
    #[serde(default)]
    pub description: String,
    /// Frames per second (the paper records at 10; at most [`MAX_FPS`]).
    #[serde(default = "default_fps")]
    pub fps: f64,
    /// Length of one trial, seconds (at most [`MAX_FRAMES`] frames at `fps`).
    #[serde(default = "default_duration")]
    pub duration: f64,
    /// Scales every camera's resolution and focal length (0.5 gives 320×240 for long sweeps).
    #[serde(default = "one")]
    pub resolution_scale: f64,
    /// Cell geometry.
    #[serde(default)]
    pub cell: CellSpec,
    /// The arm and its task.
    #[serde(default)]
    pub robot: RobotSpec,
    /// The cameras on their mounts.
    #[serde(default = "default_cameras")]
    pub cameras: Vec<CameraSpec>,
    /// The depth error model.
    #[serde(default)]
    pub depth: DepthNoiseSpec,
    /// The simulated keypoint detector.
    #[serde(default)]
    pub detector: DetectorSpec,
    /// The person and its motion.
    pub person: PersonSpec,
    /// The avoidance experiment's phases (absent: the scene is for recognition only).
    #[serde(default)]
    pub avoidance: Option<AvoidanceSpec>,
    /// Where the file was read from (relative paths in it resolve against its folder).
    #[serde(skip)]
    pub source: Option<PathBuf>,
}

/// The first place where `written` (a file's TOML) holds more than `read` (the scene parsed
/// from it, serialised back): an array with more elements than its field takes, or a key the
/// scene does not keep. `None` when everything written was read. Sound while the scene's
/// types serialise what they deserialise (no `alias`, `flatten` or `skip_serializing_if`:
/// adding one needs a look here).
fn unread(written: &toml::Value, read: &toml::Value, path: String) -> Option<(String, String)> {
    use toml::Value;
    let at = |k: &str| {
        if path.is_empty() {
            k.to_owned()
        } else {
            format!("{path}.{k}")
        }
    };
    match (written, read) {
        (Value::Table(w), Value::Table(r)) => w.iter().find_map(|(k, v)| match r.get(k) {
            Some(rv) => unread(v, rv, at(k)),
            None => Some((at(k), "is not a field the scene reads".to_owned())),
        }),
        (Value::Array(w), Value::Array(r)) => {
            if w.len() != r.len() {
                return Some((
                    path,
                    format!("has {} elements where the scene takes {}", w.len(), r.len()),
                ));
            }
            w.iter()
                .zip(r)
                .enumerate()
                .find_map(|(i, (a, b))| unread(a, b, format!("{path}[{i}]")))
        }
        _ => None,
    }
}

fn default_fps() -> f64 {
    10.0
}
fn default_duration() -> f64 {
    30.0
}
fn one() -> f64 {
    1.0
}

/// Room, furniture and the monitored workspace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CellSpec {
    /// Room interior, lower corner (floor at its z).
    pub room_min: [f64; 3],
    /// Room interior, upper corner.
    pub room_max: [f64; 3],
    /// The monitored workspace (ground truth "present" means a keypart's centre is inside).
    pub workspace_min: [f64; 3],
    /// Upper corner of the workspace.
    pub workspace_max: [f64; 3],
    /// Boxes: tables, pedestals, shelves.
    pub boxes: Vec<BoxSpec>,
}

impl Default for CellSpec {
    fn default() -> Self {
        CellSpec {
            room_min: [-2.0, -3.0, 0.0],
            room_max: [5.0, 3.0, 3.0],
            workspace_min: [-0.6, -1.4, 0.0],
            workspace_max: [2.1, 1.4, 2.2],
            boxes: vec![
                BoxSpec {
                    name: "table".into(),
                    center: [0.8, 0.0, 0.73],
                    half: [0.3, 0.6, 0.02],
                    yaw: 0.0,
                },
                BoxSpec {
                    name: "pedestal".into(),
                    center: [0.0, 0.0, 0.37],
                    half: [0.15, 0.15, 0.37],
                    yaw: 0.0,
                },
            ],
        }
    }
}

/// An oriented box standing upright.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    /// Name, for error messages.
    pub name: String,
    /// Centre.
    pub center: [f64; 3],
    /// Half extents.
    pub half: [f64; 3],
    /// Rotation about z, degrees.
    #[serde(default)]
    pub yaw: f64,
}

impl BoxSpec {
    /// The box's pose in the world (its centre, turned by `yaw` about z).
    pub fn pose(&self) -> nalgebra::Isometry3<f64> {
        nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(self.center[0], self.center[1], self.center[2]),
            nalgebra::UnitQuaternion::from_axis_angle(
                &nalgebra::Vector3::z_axis(),
                self.yaw.to_radians(),
            ),
        )
    }

    /// The box as a solid of the world.
    pub fn solid(&self) -> hct_geom::shape::Solid {
        hct_geom::shape::Solid::Cuboid {
            pose: self.pose(),
            half: nalgebra::Vector3::new(self.half[0], self.half[1], self.half[2]),
        }
    }
}

/// The arm: description, base, and its pick-and-place cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSpec {
    /// `"jaka_zu7"` (the built-in description) or a URDF path relative to the scene file.
    pub description: String,
    /// Base position in the world.
    pub base: [f64; 3],
    /// Base rotation about z, degrees.
    pub yaw: f64,
    /// Padding of the link envelopes given to perception for robot-point removal, metres.
    pub padding: f64,
    /// Time from one waypoint to the next, seconds.
    pub segment_time: f64,
    /// Joint waypoints of the repetitive task (cyclic), degrees.
    pub waypoints: Vec<Vec<f64>>,
    /// Every joint's kinematic limits for commanded motion.
    pub limits: JointLimitsSpec,
}

/// Per-joint kinematic limits (the same on every joint), degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JointLimitsSpec {
    /// Velocity, °/s (the JAKA's MoveIt limit is 90 °/s).
    pub velocity: f64,
    /// Acceleration, °/s².
    pub acceleration: f64,
    /// Jerk, °/s³.
    pub jerk: f64,
}

/// The largest pixel noise of the simulated detector, pixels (a 640-pixel image's width:
/// beyond it a keypoint lands anywhere, and 1e300 made every metric NaN).
pub const MAX_PIXEL_SIGMA: f64 = 640.0;

/// The highest frame rate a scene may ask for, frames per second (a D435 delivers 90).
pub const MAX_FPS: f64 = 1000.0;

/// The most frames one scene may run (`duration × fps`: 27.8 hours at 10 fps).
pub const MAX_FRAMES: f64 = 1.0e6;

impl Default for JointLimitsSpec {
    fn default() -> Self {
        JointLimitsSpec {
            velocity: 90.0,
            acceleration: 240.0,
            jerk: 2400.0,
        }
    }
}

impl Default for RobotSpec {
    fn default() -> Self {
        RobotSpec {
            description: "jaka_zu7".into(),
            base: [0.0, 0.0, 0.74],
            yaw: 0.0,
            padding: 0.02,
            segment_time: 1.2,
            waypoints: vec![
                vec![25.0, 50.0, -90.0, 130.0, 90.0, 0.0],
                vec![25.0, 30.0, -40.0, 100.0, 90.0, 0.0],
                vec![25.0, 50.0, -90.0, 130.0, 90.0, 0.0],
                vec![-25.0, 50.0, -90.0, 130.0, 90.0, 0.0],
                vec![-25.0, 30.0, -40.0, 100.0, 90.0, 0.0],
                vec![-25.0, 50.0, -90.0, 130.0, 90.0, 0.0],
            ],
            limits: JointLimitsSpec::default(),
        }
    }
}

/// One camera on its pan-tilt mount.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Name.
    pub name: String,
    /// Mount position (the intersection of the pan and tilt axes).
    pub position: [f64; 3],
    /// Direction of zero pan about the world's z axis, degrees.
    pub heading: f64,
    /// Initial pan, degrees.
    #[serde(default)]
    pub pan: f64,
    /// Initial tilt, degrees (positive looks down).
    #[serde(default)]
    pub tilt: f64,
    /// Whether the mount is fixed: it ignores pan/tilt commands and holds its initial pose,
    /// and it has no pointing error (a fixed camera is calibrated where it stands; the
    /// servos' `limits.pointing_error` applies to active mounts only, redrawn on each move;
    /// the extrinsic calibration error, `limits.calibration_error`, applies to both).
    #[serde(default)]
    pub fixed: bool,
    /// Intrinsics at full resolution (default: the D435 colour stream at 640×480, with
    /// depth aligned to it, as the paper's pipeline runs HRNet on colour).
    #[serde(default)]
    pub intrinsics: IntrinsicsSpec,
    /// Servo limits and errors.
    #[serde(default)]
    pub limits: MountSpec,
}

fn default_cameras() -> Vec<CameraSpec> {
    vec![
        CameraSpec {
            name: "cam1".into(),
            position: [-0.5, 1.3, 1.9],
            heading: -30.0,
            pan: 0.0,
            tilt: 28.0,
            fixed: false,
            intrinsics: IntrinsicsSpec::default(),
            limits: MountSpec::default(),
        },
        CameraSpec {
            name: "cam2".into(),
            position: [-0.5, -1.3, 1.9],
            heading: 30.0,
            pan: 0.0,
            tilt: 28.0,
            fixed: false,
            intrinsics: IntrinsicsSpec::default(),
            limits: MountSpec::default(),
        },
    ]
}

/// Pinhole intrinsics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntrinsicsSpec {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x.
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
}

impl Default for IntrinsicsSpec {
    /// The D435 colour stream at 640×480 (`sensors.md`: fx 613.8, fy 613.9, cx 317.1,
    /// cy 248.8; about 55° × 43°), the frame depth is aligned to.
    fn default() -> Self {
        IntrinsicsSpec {
            width: 640,
            height: 480,
            fx: 613.8,
            fy: 613.9,
            cx: 317.1,
            cy: 248.8,
        }
    }
}

/// Pan-tilt servo figures (FEETECH STS3215 defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MountSpec {
    /// Pan range, degrees.
    pub pan: [f64; 2],
    /// Tilt range, degrees.
    pub tilt: [f64; 2],
    /// Speed limit, degrees/s.
    pub max_speed: f64,
    /// Acceleration limit, degrees/s².
    pub max_accel: f64,
    /// Standard deviation of the pointing error per axis (backlash and load), degrees,
    /// drawn anew whenever the servo moves.
    pub pointing_error: f64,
    /// Encoder resolution, degrees (the reported angle is quantised to it).
    pub encoder_step: f64,
    /// Extension (issue 16): standard deviation per axis of the camera's extrinsic
    /// calibration error, degrees — drawn once per trial for fixed and active cameras alike
    /// and invisible to the encoders and the reported pose (what a hand-eye calibration
    /// leaves, mount flex). 0 by default (the paper's cameras are calibrated exactly);
    /// `hct --calibration-error DEG` sets it for every camera.
    pub calibration_error: f64,
}

impl Default for MountSpec {
    fn default() -> Self {
        MountSpec {
            pan: [-150.0, 150.0],
            tilt: [-60.0, 80.0],
            max_speed: 180.0,
            max_accel: 860.0,
            pointing_error: 1.0,
            encoder_step: 360.0 / 4096.0,
            calibration_error: 0.0,
        }
    }
}

/// The D435 depth error model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthNoiseSpec {
    /// Add noise and holes at all (false gives exact depth).
    pub enabled: bool,
    /// Subpixel disparity error `s` in `σ_z = z² s / (f B)`.
    pub subpixel: f64,
    /// Stereo baseline `B`, metres.
    pub baseline: f64,
    /// Focal length `f` of the depth imager, pixels (382.6 for the D435's 640×480 depth
    /// stream; the error is the stereo matcher's, whatever image depth is aligned to).
    pub focal: f64,
    /// Valid range, metres (outside reads 0).
    pub range: [f64; 2],
    /// Probability that a pixel drops out (reads 0).
    pub dropout: f64,
    /// Probability of a hole on the far side of a depth edge.
    pub edge_holes: f64,
    /// Depth jump that counts as an edge, metres.
    pub edge_threshold: f64,
}

impl Default for DepthNoiseSpec {
    fn default() -> Self {
        DepthNoiseSpec {
            enabled: true,
            subpixel: 0.08,
            baseline: 0.05,
            focal: 382.6,
            range: [0.2, 10.0],
            dropout: 0.003,
            edge_holes: 0.5,
            edge_threshold: 0.06,
        }
    }
}

/// The simulated HRNet-like detector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorSpec {
    /// Heatmap size `[height, width]` (HRNet-W32 at 256×192: 64×48).
    pub heatmap: [usize; 2],
    /// Gaussian width of a peak, heatmap cells.
    pub sigma: f64,
    /// Confidence of a visible keypoint: mean and standard deviation.
    pub visible_confidence: [f64; 2],
    /// Probability that a self-occluded keypoint gets an informed guess.
    pub self_occluded_guess: f64,
    /// Probability that a keypoint occluded by the arm or furniture gets an informed guess.
    pub external_occluded_guess: f64,
    /// Confidence range of an informed guess.
    pub guess_confidence: [f64; 2],
    /// Confidence range of an occluded keypoint without a guess.
    pub occluded_confidence: [f64; 2],
    /// Confidence range out of view.
    pub out_of_view_confidence: [f64; 2],
    /// Keypoints within this many pixels of the border lose confidence linearly to the edge.
    pub border: f64,
    /// Pixel noise of a visible keypoint (occluded: twice it), image pixels (at most
    /// [`MAX_PIXEL_SIGMA`]).
    pub pixel_sigma: f64,
    /// Probability per camera and frame that a left/right pair is swapped.
    pub swap_probability: f64,
}

impl Default for DetectorSpec {
    fn default() -> Self {
        DetectorSpec {
            heatmap: [64, 48],
            sigma: 2.0,
            visible_confidence: [0.86, 0.07],
            self_occluded_guess: 0.5,
            external_occluded_guess: 0.3,
            guess_confidence: [0.4, 0.75],
            occluded_confidence: [0.03, 0.3],
            out_of_view_confidence: [0.0, 0.05],
            border: 10.0,
            pixel_sigma: 2.0,
            swap_probability: 0.02,
        }
    }
}

/// The person: body height, motion keyframes and their seeded variation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PersonSpec {
    /// Body height range `[lo, hi]`, metres; each trial draws one (1.55–1.95 accepted).
    #[serde(default = "default_height")]
    pub height: [f64; 2],
    /// Whether the keyframes repeat (period: the last keyframe's time).
    #[serde(default = "yes")]
    pub looped: bool,
    /// Seeded per-trial variation of the keyframes.
    #[serde(default)]
    pub variation: VariationSpec,
    /// The keyframes, in time order.
    pub keyframes: Vec<KeyframeSpec>,
}

/// The longest side of a scene's room, metres.
pub const MAX_ROOM_SIDE: f64 = 100.0;

/// The largest padding of the robot's envelopes for point removal, metres.
pub const MAX_ROBOT_PADDING: f64 = 0.5;

/// The most heatmap cells a side a scene's detector may have (HRNet's are 64×48).
pub const MAX_HEATMAP_SIDE: usize = 1024;

fn default_height() -> [f64; 2] {
    [1.55, 1.95]
}
fn yes() -> bool {
    true
}

/// Standard deviations of the per-trial keyframe variation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VariationSpec {
    /// Relative jitter of keyframe intervals.
    pub time: f64,
    /// Joint angles, degrees.
    pub angle: f64,
    /// Floor position, metres.
    pub position: f64,
    /// Heading, degrees.
    pub heading: f64,
}

impl Default for VariationSpec {
    fn default() -> Self {
        VariationSpec {
            time: 0.08,
            angle: 6.0,
            position: 0.04,
            heading: 5.0,
        }
    }
}

/// One key pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeyframeSpec {
    /// Time, seconds.
    pub t: f64,
    /// Torso position on the floor `[x, y]`.
    pub position: [f64; 2],
    /// Facing direction about z, degrees (0 faces +x).
    pub heading: f64,
    /// Forward lean of the torso, degrees (a bend at the hips: leg angles stay relative to
    /// the vertical).
    #[serde(default)]
    pub lean: f64,
    /// Joint angles `[θx, θy]` by keypart name (`left_upper_arm`, …), degrees; missing
    /// joints are at rest (arms hanging, legs straight).
    #[serde(default)]
    pub joints: BTreeMap<String, [f64; 2]>,
    /// A hand held at a point: the arm's two joints are solved (two-link inverse kinematics,
    /// elbow down) so that its wrist lies at `wrist`, or as near as the arm reaches; the
    /// arm's entries in `joints` are ignored.
    #[serde(default)]
    pub reach: Option<ReachSpec>,
}

/// A wrist target of one keyframe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReachSpec {
    /// `"left"` or `"right"`.
    pub arm: String,
    /// Wrist position in the world, metres.
    pub wrist: [f64; 3],
    /// The torso's forward lean while reaching, degrees (in [`Scene::phase_scene`]; absent:
    /// the stance's).
    #[serde(default)]
    pub lean: Option<f64>,
}

/// The avoidance experiment of the paper's section 5.4: the arm runs one phase of its
/// pick-and-place cycle (from one waypoint to the next) while the person reaches out and
/// holds a forearm across its path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AvoidanceSpec {
    /// The phases.
    pub phases: Vec<PhaseSpec>,
    /// When the reach starts and when the wrist arrives, seconds from the trial's start.
    #[serde(default = "default_approach")]
    pub approach: [f64; 2],
    /// How long the forearm is held in place, seconds.
    #[serde(default = "default_hold")]
    pub hold: f64,
    /// How long the withdrawal takes, seconds.
    #[serde(default = "default_withdraw")]
    pub withdraw: f64,
    /// When the arm starts the phase, seconds from the trial's start.
    #[serde(default = "default_arm_start")]
    pub arm_start: f64,
}

fn default_approach() -> [f64; 2] {
    [0.2, 1.0]
}
fn default_hold() -> f64 {
    3.0
}
fn default_withdraw() -> f64 {
    1.0
}
fn default_arm_start() -> f64 {
    0.6
}

/// One phase of the task and where the person's wrist is held during it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhaseSpec {
    /// Name (`pick_descent`, …).
    pub name: String,
    /// Index of the waypoint the phase starts at.
    pub from: usize,
    /// Index of the waypoint it ends at.
    pub to: usize,
    /// The reaching arm and the wrist's position while it is held.
    pub reach: ReachSpec,
}

impl Scene {
    /// Parses a scene from TOML text. Errors name the line and key (from the parser) or the
    /// field (from validation).
    pub fn from_toml_str(text: &str) -> Result<Scene> {
        let parse = |e: &dyn std::fmt::Display| SimError::Parse {
            what: "scene".into(),
            reason: e.to_string(),
        };
        let scene: Scene = toml::from_str(text).map_err(|e| parse(&e))?;
        // Fixed-size arrays read only as many elements as they hold (`base = [0, 0, 0.74,
        // 123, 456]` was read as its first three): what the file wrote and the scene did not
        // read is an error naming the field.
        let written: toml::Value = toml::from_str(text).map_err(|e| parse(&e))?;
        let read = toml::Value::try_from(&scene).map_err(|e| parse(&e))?;
        if let Some((field, reason)) = unread(&written, &read, String::new()) {
            return Err(SimError::Field { field, reason });
        }
        scene.validate()?;
        Ok(scene)
    }

    /// Reads and validates a scene file.
    pub fn load(path: &Path) -> Result<Scene> {
        let text = std::fs::read_to_string(path).map_err(|e| SimError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        let mut scene = Self::from_toml_str(&text).map_err(|e| match e {
            SimError::Parse { reason, .. } => SimError::Parse {
                what: path.display().to_string(),
                reason,
            },
            other => other,
        })?;
        scene.source = Some(path.to_path_buf());
        Ok(scene)
    }

    /// The avoidance experiment's scene (paper section 5.4), embedded in the library: the
    /// cell of scene 2 with four phases (pick descent and ascent, place descent and ascent).
    pub fn avoidance_scene() -> Result<Scene> {
        Scene::from_toml_str(include_str!("../scenes/avoid_reach.toml"))
    }

    /// The three scenes of the paper's section 5, embedded in the library.
    pub fn paper_scenes() -> Result<Vec<Scene>> {
        [
            include_str!("../scenes/scene1_assembly.toml"),
            include_str!("../scenes/scene2_reach.toml"),
            include_str!("../scenes/scene3_enter_leave.toml"),
        ]
        .iter()
        .map(|t| Scene::from_toml_str(t))
        .collect()
    }

    /// Checks every field's range, naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: String, reason: &str| -> Result<()> {
            Err(SimError::Field {
                field,
                reason: reason.to_owned(),
            })
        };
        let pos = |field: &str, v: f64| -> Result<()> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                bad(field.into(), "must be a finite number > 0")
            }
        };
        let prob = |field: String, v: f64| -> Result<()> {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                bad(field, "must be a probability in [0, 1]")
            }
        };
        let finite = |field: String, v: &[f64]| -> Result<()> {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                bad(field, "must be finite")
            }
        };
        let range = |field: String, v: [f64; 2]| -> Result<()> {
            if v[0].is_finite() && v[1].is_finite() && v[0] <= v[1] {
                Ok(())
            } else {
                bad(field, "must be [lower, upper] with lower <= upper")
            }
        };
        pos("fps", self.fps)?;
        pos("duration", self.duration)?;
        if self.fps > MAX_FPS {
            bad(
                "fps".into(),
                &format!("must be <= {MAX_FPS} frames per second"),
            )?;
        }
        if self.duration * self.fps > MAX_FRAMES {
            bad(
                "duration".into(),
                &format!("duration × fps must be <= {MAX_FRAMES} frames (run longer experiments as several scenes)"),
            )?;
        }
        pos("resolution_scale", self.resolution_scale)?;
        if self.resolution_scale > 4.0 {
            bad("resolution_scale".into(), "must be <= 4")?;
        }
        let c = &self.cell;
        for (name, lo, hi) in [
            ("cell.room", c.room_min, c.room_max),
            ("cell.workspace", c.workspace_min, c.workspace_max),
        ] {
            finite(format!("{name}_min"), &lo)?;
            finite(format!("{name}_max"), &hi)?;
            if (0..3).any(|i| lo[i] >= hi[i]) {
                bad(
                    format!("{name}_max"),
                    "must exceed the lower corner on every axis",
                )?;
            }
        }
        for (i, b) in c.boxes.iter().enumerate() {
            finite(format!("cell.boxes[{i}].center"), &b.center)?;
            finite(format!("cell.boxes[{i}].yaw"), &[b.yaw])?;
            if !b.half.iter().all(|h| h.is_finite() && *h > 0.0) {
                bad(format!("cell.boxes[{i}].half"), "half extents must be > 0")?;
            }
        }
        let r = &self.robot;
        finite("robot.base".into(), &r.base)?;
        finite("robot.yaw".into(), &[r.yaw])?;
        if !(r.padding.is_finite() && r.padding >= 0.0) {
            bad("robot.padding".into(), "must be >= 0")?;
        }
        pos("robot.segment_time", r.segment_time)?;
        if r.waypoints.is_empty() {
            bad("robot.waypoints".into(), "needs at least one waypoint")?;
        }
        for (i, w) in r.waypoints.iter().enumerate() {
            finite(format!("robot.waypoints[{i}]"), w)?;
        }
        pos("robot.limits.velocity", r.limits.velocity)?;
        pos("robot.limits.acceleration", r.limits.acceleration)?;
        pos("robot.limits.jerk", r.limits.jerk)?;
        let reach = |field: String, rs: &ReachSpec| -> Result<()> {
            if rs.arm != "left" && rs.arm != "right" {
                bad(format!("{field}.arm"), "must be \"left\" or \"right\"")?;
            }
            finite(format!("{field}.wrist"), &rs.wrist)?;
            if rs.lean.is_some_and(|l| !(-45.0..=80.0).contains(&l)) {
                bad(format!("{field}.lean"), "must lie in [-45, 80] degrees")?;
            }
            Ok(())
        };
        if let Some(a) = &self.avoidance {
            if a.phases.is_empty() {
                bad("avoidance.phases".into(), "needs at least one phase")?;
            }
            for (i, ph) in a.phases.iter().enumerate() {
                let f = |s: &str| format!("avoidance.phases[{i}].{s}");
                for (name, w) in [("from", ph.from), ("to", ph.to)] {
                    if w >= r.waypoints.len() {
                        bad(f(name), "no such waypoint in robot.waypoints")?;
                    }
                }
                if ph.from == ph.to {
                    bad(f("to"), "a phase must move to another waypoint")?;
                }
                reach(f("reach"), &ph.reach)?;
            }
            range("avoidance.approach".into(), a.approach)?;
            if a.approach[0] < 0.0 {
                bad("avoidance.approach".into(), "must start at t >= 0")?;
            }
            pos("avoidance.hold", a.hold)?;
            pos("avoidance.withdraw", a.withdraw)?;
            if !(a.arm_start.is_finite() && a.arm_start >= 0.0) {
                bad("avoidance.arm_start".into(), "must be >= 0")?;
            }
        }
        if self.cameras.is_empty() {
            bad("cameras".into(), "needs at least one camera")?;
        }
        for (i, cam) in self.cameras.iter().enumerate() {
            let f = |s: &str| format!("cameras[{i}].{s}");
            finite(f("position"), &cam.position)?;
            finite(f("heading"), &[cam.heading, cam.pan, cam.tilt])?;
            let k = &cam.intrinsics;
            if k.width == 0 || k.height == 0 {
                bad(f("intrinsics.width"), "image size must be > 0")?;
            }
            // At the scene's resolution scale too (the frames are rendered at it).
            let side = hct_core::camera::MAX_IMAGE_SIDE;
            let scaled = |n: u32| (f64::from(n) * self.resolution_scale).round();
            for (name, n) in [
                ("intrinsics.width", k.width),
                ("intrinsics.height", k.height),
            ] {
                if n > side || scaled(n) > f64::from(side) {
                    bad(
                        f(name),
                        &format!("image sides must be at most {side} px (at resolution_scale too)"),
                    )?;
                }
            }
            pos(&f("intrinsics.fx"), k.fx)?;
            pos(&f("intrinsics.fy"), k.fy)?;
            finite(f("intrinsics.cx"), &[k.cx, k.cy])?;
            let most = hct_core::camera::MAX_FOCAL_PX;
            for (name, v) in [
                ("intrinsics.fx", k.fx),
                ("intrinsics.fy", k.fy),
                ("intrinsics.cx", k.cx.abs()),
                ("intrinsics.cy", k.cy.abs()),
            ] {
                if v > most {
                    bad(f(name), &format!("must be at most {most} px in magnitude"))?;
                }
            }
            let l = &cam.limits;
            range(f("limits.pan"), l.pan)?;
            range(f("limits.tilt"), l.tilt)?;
            if l.tilt[0] < -90.0 || l.tilt[1] > 90.0 {
                bad(f("limits.tilt"), "must stay within ±90°")?;
            }
            pos(&f("limits.max_speed"), l.max_speed)?;
            pos(&f("limits.max_accel"), l.max_accel)?;
            if !(l.pointing_error.is_finite() && l.pointing_error >= 0.0) {
                bad(f("limits.pointing_error"), "must be >= 0")?;
            }
            if !(l.calibration_error.is_finite() && l.calibration_error >= 0.0) {
                bad(f("limits.calibration_error"), "must be >= 0")?;
            }
            if !(l.encoder_step.is_finite() && l.encoder_step >= 0.0) {
                bad(f("limits.encoder_step"), "must be >= 0")?;
            }
            if cam.pan < l.pan[0] || cam.pan > l.pan[1] {
                bad(f("pan"), "initial pan outside limits.pan")?;
            }
            if cam.tilt < l.tilt[0] || cam.tilt > l.tilt[1] {
                bad(f("tilt"), "initial tilt outside limits.tilt")?;
            }
        }
        let d = &self.depth;
        pos("depth.subpixel", d.subpixel)?;
        pos("depth.baseline", d.baseline)?;
        pos("depth.focal", d.focal)?;
        range("depth.range".into(), d.range)?;
        prob("depth.dropout".into(), d.dropout)?;
        prob("depth.edge_holes".into(), d.edge_holes)?;
        pos("depth.edge_threshold", d.edge_threshold)?;
        let det = &self.detector;
        if det.heatmap[0] < 4 || det.heatmap[1] < 4 {
            bad("detector.heatmap".into(), "needs at least 4×4 cells")?;
        }
        if det.heatmap[0] > MAX_HEATMAP_SIDE || det.heatmap[1] > MAX_HEATMAP_SIDE {
            bad(
                "detector.heatmap".into(),
                &format!("at most {MAX_HEATMAP_SIDE} cells a side"),
            )?;
        }
        pos("detector.sigma", det.sigma)?;
        prob(
            "detector.visible_confidence".into(),
            det.visible_confidence[0],
        )?;
        if !(det.visible_confidence[1].is_finite() && det.visible_confidence[1] >= 0.0) {
            bad("detector.visible_confidence".into(), "sd must be >= 0")?;
        }
        prob(
            "detector.self_occluded_guess".into(),
            det.self_occluded_guess,
        )?;
        prob(
            "detector.external_occluded_guess".into(),
            det.external_occluded_guess,
        )?;
        for (name, v) in [
            ("guess_confidence", det.guess_confidence),
            ("occluded_confidence", det.occluded_confidence),
            ("out_of_view_confidence", det.out_of_view_confidence),
        ] {
            range(format!("detector.{name}"), v)?;
            prob(format!("detector.{name}"), v[0])?;
            prob(format!("detector.{name}"), v[1])?;
        }
        if !(det.border.is_finite() && det.border >= 0.0) {
            bad("detector.border".into(), "must be >= 0")?;
        }
        if !(det.pixel_sigma.is_finite() && (0.0..=MAX_PIXEL_SIGMA).contains(&det.pixel_sigma)) {
            bad(
                "detector.pixel_sigma".into(),
                &format!("must be in [0, {MAX_PIXEL_SIGMA}] pixels"),
            )?;
        }
        prob("detector.swap_probability".into(), det.swap_probability)?;
        let p = &self.person;
        range("person.height".into(), p.height)?;
        if p.height[0] < 1.55 || p.height[1] > 1.95 {
            bad(
                "person.height".into(),
                "body height must lie in [1.55, 1.95] m",
            )?;
        }
        let v = &p.variation;
        if ![v.time, v.angle, v.position, v.heading]
            .iter()
            .all(|x| x.is_finite() && *x >= 0.0)
        {
            bad(
                "person.variation".into(),
                "standard deviations must be >= 0",
            )?;
        }
        if v.time >= 0.5 {
            bad("person.variation.time".into(), "must be < 0.5")?;
        }
        if p.keyframes.is_empty() {
            bad("person.keyframes".into(), "needs at least one keyframe")?;
        }
        let mut last = f64::NEG_INFINITY;
        for (i, k) in p.keyframes.iter().enumerate() {
            let f = |s: &str| format!("person.keyframes[{i}].{s}");
            finite(f("t"), &[k.t])?;
            if k.t < 0.0 || k.t <= last {
                bad(f("t"), "keyframe times must be >= 0 and increasing")?;
            }
            last = k.t;
            finite(f("position"), &k.position)?;
            finite(f("heading"), &[k.heading, k.lean])?;
            for (name, a) in &k.joints {
                let part = part_by_name(name).ok_or_else(|| SimError::Field {
                    field: f(&format!("joints.{name}")),
                    reason: "unknown keypart (use head, left_upper_arm, …; not torso)".into(),
                })?;
                if part == Keypart::Torso {
                    bad(
                        f("joints.torso"),
                        "the torso is placed by position/heading/lean",
                    )?;
                }
                finite(f(&format!("joints.{name}")), a)?;
            }
            if let Some(rs) = &k.reach {
                reach(f("reach"), rs)?;
            }
        }
        if p.looped && p.keyframes.len() > 1 && last <= 0.0 {
            bad(
                "person.keyframes".into(),
                "a looped motion needs a positive period",
            )?;
        }
        self.validate_layout()
    }

    /// Where things are, against each other: a room of at most [`MAX_ROOM_SIDE`] a side, the
    /// workspace, the cameras, the robot's base, the boxes, the person's keyframe positions
    /// and reach targets inside the room, no camera inside a box, the robot's padding at
    /// most [`MAX_ROBOT_PADDING`] (a camera inside the table, a person outside the room,
    /// `padding = 1e300` and positions of 1e300 all ran before, issue 19).
    fn validate_layout(&self) -> Result<()> {
        let bad = |field: String, reason: String| -> Result<()> {
            Err(SimError::Field { field, reason })
        };
        let c = &self.cell;
        if (0..3).any(|i| c.room_max[i] - c.room_min[i] > MAX_ROOM_SIDE) {
            bad(
                "cell.room_max".into(),
                format!("the room may be at most {MAX_ROOM_SIDE} m a side"),
            )?;
        }
        let inside = |p: &[f64]| {
            p.iter()
                .enumerate()
                .all(|(i, v)| *v >= c.room_min[i] && *v <= c.room_max[i])
        };
        let room = format!("must lie inside the room {:?}–{:?}", c.room_min, c.room_max);
        if !(inside(&c.workspace_min) && inside(&c.workspace_max)) {
            bad("cell.workspace_min".into(), room.clone())?;
        }
        for (i, b) in c.boxes.iter().enumerate() {
            if !inside(&b.center) {
                bad(format!("cell.boxes[{i}].center"), room.clone())?;
            }
        }
        if !inside(&self.robot.base) {
            bad("robot.base".into(), room.clone())?;
        }
        if self.robot.padding > MAX_ROBOT_PADDING {
            bad(
                "robot.padding".into(),
                format!("must be at most {MAX_ROBOT_PADDING} m"),
            )?;
        }
        for (i, cam) in self.cameras.iter().enumerate() {
            if !inside(&cam.position) {
                bad(format!("cameras[{i}].position"), room.clone())?;
            }
            let at = nalgebra::Point3::from(cam.position);
            for (j, b) in c.boxes.iter().enumerate() {
                if b.solid().signed_distance(&at) < 0.0 {
                    bad(
                        format!("cameras[{i}].position"),
                        format!("lies inside cell.boxes[{j}]"),
                    )?;
                }
            }
        }
        for (i, k) in self.person.keyframes.iter().enumerate() {
            if !inside(&k.position) {
                bad(format!("person.keyframes[{i}].position"), room.clone())?;
            }
            if let Some(r) = &k.reach {
                if !inside(&r.wrist) {
                    bad(format!("person.keyframes[{i}].reach.wrist"), room.clone())?;
                }
            }
        }
        if let Some(a) = &self.avoidance {
            for (i, ph) in a.phases.iter().enumerate() {
                if !inside(&ph.reach.wrist) {
                    bad(format!("avoidance.phases[{i}].reach.wrist"), room.clone())?;
                }
            }
        }
        Ok(())
    }

    /// The scene of avoidance phase `phase`: the person's first keyframe as the stance, the
    /// reach to the phase's wrist target over `approach` (coming in over it), held for `hold`, withdrawn over
    /// `withdraw`, not looped; the duration covers the arm's start, the person's motion and
    /// 6 s more. Errors: no `[avoidance]` table, or no such phase.
    pub fn phase_scene(&self, phase: usize) -> Result<Scene> {
        let no = |reason: &str| SimError::Field {
            field: "avoidance".into(),
            reason: reason.into(),
        };
        let a = self
            .avoidance
            .as_ref()
            .ok_or_else(|| no("the scene has no avoidance phases"))?;
        let ph = a
            .phases
            .get(phase)
            .ok_or_else(|| no(&format!("no phase {phase} (it has {})", a.phases.len())))?;
        let stance = self
            .person
            .keyframes
            .first()
            .cloned()
            .ok_or_else(|| no("the person needs a keyframe to stand in"))?;
        let key = |t: f64, reach: Option<ReachSpec>| KeyframeSpec {
            t,
            lean: reach.as_ref().and_then(|r| r.lean).unwrap_or(stance.lean),
            reach,
            ..stance.clone()
        };
        let [t0, t1] = a.approach;
        let t2 = t1 + a.hold;
        let t3 = t2 + a.withdraw;
        // The hand comes in and goes out over the target, 15 cm higher and 25 cm nearer the
        // person, as a person reaches over a table (not through what is on it).
        let over = ReachSpec {
            wrist: [
                ph.reach.wrist[0] + 0.25 * (stance.position[0] - ph.reach.wrist[0]).signum(),
                ph.reach.wrist[1],
                ph.reach.wrist[2] + 0.15,
            ],
            ..ph.reach.clone()
        };
        let mut keyframes = vec![key(0.0, None)];
        if t0 > 0.0 {
            keyframes.push(key(t0, None));
        }
        let t1 = t1.max(t0 + 2e-3);
        let t2 = t2.max(t1 + 2e-3);
        let t3 = t3.max(t2 + 2e-3);
        keyframes.push(key(0.5 * (t0 + t1), Some(over.clone())));
        keyframes.push(key(t1, Some(ph.reach.clone())));
        keyframes.push(key(t2, Some(ph.reach.clone())));
        keyframes.push(key(0.5 * (t2 + t3), Some(over)));
        keyframes.push(key(t3, None));
        let mut scene = self.clone();
        scene.name = format!("{}:{}", self.name, ph.name);
        scene.person.looped = false;
        scene.person.keyframes = keyframes;
        scene.duration = t3.max(a.arm_start) + 6.0;
        scene.validate()?;
        Ok(scene)
    }

    /// The scene's cameras at the resolution scale.
    pub fn scaled_intrinsics(&self, camera: usize) -> Result<hct_core::camera::Intrinsics> {
        let k = self
            .cameras
            .get(camera)
            .ok_or_else(|| SimError::Field {
                field: format!("cameras[{camera}]"),
                reason: "no such camera".into(),
            })?
            .intrinsics;
        let s = self.resolution_scale;
        let w = ((k.width as f64 * s).round() as u32).max(1);
        let h = ((k.height as f64 * s).round() as u32).max(1);
        Ok(hct_core::camera::Intrinsics::new(
            k.fx * s,
            k.fy * s,
            (k.cx + 0.5) * s - 0.5,
            (k.cy + 0.5) * s - 0.5,
            w,
            h,
        )?)
    }
}

/// The keypart with a file name such as `left_upper_arm`.
pub fn part_by_name(name: &str) -> Option<Keypart> {
    Keypart::ALL.into_iter().find(|p| p.name() == name)
}
