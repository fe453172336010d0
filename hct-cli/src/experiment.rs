//! One trial: a scene, a visual system and a seed through the whole pipeline.
//!
//! Per frame: the cell renders each of the system's cameras, the simulated HRNet (decoded
//! by hct-core's [`HeatmapDetector`]) gives 2D keypoints, the keypoint estimator (presence
//! window Eq. 5, depth slice Eq. 6, lift Eq. 7, fusion Eq. 8–10) and the keypart stage
//! (masks Eq. 12–14, clouds, preprocessing, the hierarchically connected tree) run, and the
//! outcome is scored against ground truth:
//!
//! * keypart recognition (section 5.2): keypart `j` counts as *recognised present* when
//!   `E_j = 1` in at least one camera (Eq. 12 after the presence window) and, when the tree
//!   placed it, its estimated centre lies in the monitored workspace grown by
//!   [`WORKSPACE_TOLERANCE`]; it is *present in truth* when its true centre lies in the
//!   workspace. Accuracy = (TP + TN) / N, recall = TP / (TP + FN), over all keyparts and
//!   frames.
//! * keypoint 3D error of the fused keypoints (Eq. 10) and of the tree's updated keypoints,
//!   for keypoints whose part was recognised and is present, in millimetres;
//! * keypart axis angle error of every recognised, present keypart, in degrees.

use std::time::Instant;

use serde::Serialize;

use crate::settings::RunSettings;
use crate::stats::Sample;
use hct_core::body::{BodyModel, BodyShapeEstimator, BodyState, Keypart, Keypoint};
use hct_core::depth::DiscMean;
use hct_core::fusion::ConfidenceWeightedFusion;
use hct_core::pipeline::{
    sense_body_with, BodyInput, BodySettings, BodyWorkspace, HeatmapDetector, KeypointEstimator,
    KeypointPipeline,
};
use hct_core::pointing::{PointingFix, PointingRefinement, PointingTracker, StaticScene};
use hct_core::tree::uncertainty::PaddingEstimator;
use hct_core::tree::PartStatus;
use hct_gaze::belief::{BeliefSettings, HumanBelief};
use hct_gaze::risk::PlannedArm;
use hct_gaze::scheduler::{
    FixedGaze, GazeInput, GazeScheduler, GreedyGaze, RecedingHorizon, TorsoGaze,
};
use hct_gaze::smooth::Smoothed;
use hct_sim::cell::Cell;
use hct_sim::detector::SimHeatmapModel;
use hct_sim::scene::Scene;

/// Pipeline options of a trial.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialOptions {
    /// Every stage's settings the trial starts from (`hct --config`'s tables; default:
    /// each library default). The scene's workspace, background boxes and floor, and the
    /// options below, are applied over the body estimate's
    /// ([`Perception::trial_settings`]); see [`RunSettings`] for the other values a trial
    /// sets itself.
    pub settings: Box<RunSettings>,
    /// Mask keypoints below this detector confidence come from the previous estimate (see
    /// [`BodySettings::prior_below_confidence`]) unless the settings' `[body]` table names
    /// its own; `None` runs Eq. 12 as written whatever the table says (`hct
    /// --paper-masks`).
    pub prior_below_confidence: Option<f64>,
    /// Lift keypoints to the joints, a limb radius past the surface the depth reads
    /// ([`KeypointEstimator::with_surface_depths`]); `false` is Eq. 7 as written
    /// (`hct --paper-lift`).
    pub surface_lift: bool,
    /// Lift a present keypoint only where this frame's detection has at least this
    /// confidence ([`KeypointEstimator::with_min_lift_confidence`]); 0 is Eq. 7 as written
    /// (`hct --paper-lift` sets it so).
    pub min_lift_confidence: f64,
    /// Correct lifts onto an occluder by triangulating the cameras' rays
    /// ([`KeypointEstimator::with_triangulation`]); `false` is Eq. 7 as written
    /// (`hct --paper-lift` sets it so).
    pub triangulate: bool,
    /// Estimate the person's body model from the fused keypoints
    /// ([`BodyShapeEstimator`]); `false` fits everyone with the 1.75 m default, as the paper
    /// does (`hct --fixed-model`).
    pub person_model: bool,
    /// Refine all 24 DOF jointly after the hierarchical pass
    /// ([`BodySettings::refine`]); `false` keeps the hierarchical estimate (`hct --no-refine`).
    pub refine: bool,
    /// Drop the points on the scene's static boxes (the table, the pedestal) from the keypart
    /// clouds ([`hct_core::cloud::BackgroundBox`]); `false` keeps them, as the paper does
    /// (`hct --no-background`).
    pub background: bool,
    /// Refine each active camera's pointing against the cell's static geometry (the room,
    /// the scene's boxes) every frame ([`hct_core::pointing::PointingTracker`]), and the
    /// fixed ones' with [`refine_fixed`](Self::refine_fixed); `false` trusts the encoders
    /// and the extrinsics, as the paper does (`hct --no-pointing`).
    pub pointing: bool,
    /// With [`pointing`](Self::pointing), refine the fixed cameras too: a fixed camera's
    /// extrinsic calibration error (`hct --calibration-error`) is a constant offset that the
    /// same fit against the room finds once and keeps while its fit holds, so fixed and
    /// active cameras are compared under the same correction; `false` trusts the fixed
    /// cameras' extrinsics (`hct --no-refine-fixed`). (Measured with `body_errors`, scenes
    /// 1–3, seeds 1000 and 2000: with exact extrinsics refining them changes the tree error
    /// by −0.8 to −0.2 mm at the median; with 0.5° of calibration error it takes
    /// multi-fixed from 14.0 to 9.0 mm, single-fixed from 19.8 to 13.5 mm.)
    pub refine_fixed: bool,
    /// The avoidance loop only: give the controller the simulator's TRUE keypart cylinders,
    /// padded by the body-shape margins ([`crate::avoid::true_person_estimate`]), instead of
    /// the estimate (perception and gaze still run) — the loop's ceiling with a perfect
    /// estimate (`hct avoid --true-person`).
    pub true_person: bool,
    /// Keep the trial's timeline and its worst and typical frames for the report's
    /// pictures ([`crate::picture::Picker`]; `hct` asks for it on each scene's and system's
    /// first trial). Only what the report shows changes.
    pub pictures: bool,
}

impl Default for TrialOptions {
    fn default() -> Self {
        TrialOptions {
            settings: Box::default(),
            prior_below_confidence: Some(0.1),
            surface_lift: true,
            min_lift_confidence: 0.1,
            triangulate: true,
            person_model: true,
            refine: true,
            background: true,
            pointing: true,
            refine_fixed: true,
            true_person: false,
            pictures: false,
        }
    }
}

/// Margin around the workspace for the recognised-present decision, metres.
pub const WORKSPACE_TOLERANCE: f64 = 0.1;

/// The gaze scheduler of an active system.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheduler {
    /// [`RecedingHorizon`] (the paper's section 5.1), default settings, its targets turned
    /// into set-points by the command QP ([`Smoothed`]).
    RecedingHorizon,
    /// [`GreedyGaze`], one step, through the same QP.
    Greedy,
    /// [`TorsoGaze`], the baseline: every camera at the estimated torso, through the same
    /// QP.
    Torso,
}

/// Fixed or active cameras.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SystemKind {
    /// Mounts never move (calibrated where they stand).
    Fixed,
    /// Mounts pointed by a gaze scheduler.
    Active(Scheduler),
}

/// What can stop a trial: the cell, perception or the scheduler got bad input.
#[derive(Debug, thiserror::Error)]
pub enum TrialError {
    /// From the simulated cell (scene, rendering).
    #[error(transparent)]
    Sim(#[from] hct_sim::SimError),
    /// From hct-core (perception).
    #[error(transparent)]
    Core(#[from] hct_core::HctError),
    /// From the gaze scheduler.
    #[error(transparent)]
    Gaze(#[from] hct_gaze::GazeError),
    /// From the controller (the avoidance experiment).
    #[error(transparent)]
    Control(#[from] hct_control::ControlError),
    /// From the planning library.
    #[error(transparent)]
    Plan(#[from] hct_plan::PlanError),
    /// A scene that cannot run the avoidance experiment.
    #[error("avoidance: {0}")]
    Avoidance(String),
}

/// A visual system: which of the scene's cameras, and how they are pointed.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct VisualSystem {
    /// Name in reports (`single-fixed`, `multi-fixed`, …).
    pub name: String,
    /// Indices into the scene's cameras.
    pub cameras: Vec<usize>,
    /// Fixed or active.
    pub kind: SystemKind,
}

impl VisualSystem {
    /// The paper's "single fixed camera": the scene's first camera, fixed.
    pub fn single_fixed() -> Self {
        VisualSystem {
            name: "single-fixed".into(),
            cameras: vec![0],
            kind: SystemKind::Fixed,
        }
    }

    /// The paper's "multiple fixed cameras": every camera of the scene, fixed.
    pub fn multi_fixed(scene: &Scene) -> Self {
        VisualSystem {
            name: "multi-fixed".into(),
            cameras: (0..scene.cameras.len()).collect(),
            kind: SystemKind::Fixed,
        }
    }

    /// The systems this build can run, by name: `{single,multi}-{fixed,active,greedy,torso}`
    /// (`active` is the receding-horizon scheduler, `torso` the baseline that always looks
    /// at the estimated torso; `single` is the scene's first camera).
    pub fn by_name(name: &str, scene: &Scene) -> Option<Self> {
        let (cams, kind) = name.split_once('-')?;
        let cameras = match cams {
            "single" => vec![0],
            "multi" => (0..scene.cameras.len()).collect(),
            _ => return None,
        };
        let kind = match kind {
            "fixed" => SystemKind::Fixed,
            "active" => SystemKind::Active(Scheduler::RecedingHorizon),
            "greedy" => SystemKind::Active(Scheduler::Greedy),
            "torso" => SystemKind::Active(Scheduler::Torso),
            _ => return None,
        };
        Some(VisualSystem {
            name: name.to_owned(),
            cameras,
            kind,
        })
    }

    /// The names [`VisualSystem::by_name`] accepts.
    pub const NAMES: [&'static str; 8] = [
        "single-fixed",
        "single-active",
        "multi-fixed",
        "multi-active",
        "single-greedy",
        "multi-greedy",
        "single-torso",
        "multi-torso",
    ];

    /// The scene restricted to this system's cameras (fixed systems get fixed mounts).
    pub fn scene_for(&self, scene: &Scene) -> Result<Scene, hct_sim::SimError> {
        let mut s = scene.clone();
        s.cameras = Vec::with_capacity(self.cameras.len());
        for &i in &self.cameras {
            let mut c = scene
                .cameras
                .get(i)
                .cloned()
                .ok_or_else(|| hct_sim::SimError::Field {
                    field: format!("cameras[{i}]"),
                    reason: format!("system `{}` needs camera {i}", self.name),
                })?;
            if self.kind == SystemKind::Fixed {
                c.fixed = true;
            }
            s.cameras.push(c);
        }
        Ok(s)
    }
}

/// Counts and error samples of one trial (or of several merged). The samples are
/// [`Sample`]s: exact per-frame values within a trial, bounded memory however many frames.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Metrics {
    /// Recognised present and present.
    pub tp: usize,
    /// Recognised absent and absent.
    pub tn: usize,
    /// Recognised present but absent.
    pub fp: usize,
    /// Recognised absent but present.
    pub fn_: usize,
    /// Fused keypoint (Eq. 10) errors, mm.
    pub lifted_mm: Sample,
    /// Tree keypoint errors, mm.
    pub tree_mm: Sample,
    /// Keypart axis angle errors, degrees.
    pub axis_deg: Sample,
    /// Per keypart: (TP + TN, N).
    pub per_part: [(usize, usize); Keypart::COUNT],
    /// Per keypart, its tree keypoint errors, mm.
    pub part_tree_mm: [Sample; Keypart::COUNT],
    /// Per keypart, its axis errors, degrees.
    pub part_axis_deg: [Sample; Keypart::COUNT],
    /// Separation error `d_est − d_true`, mm, one per frame with the true person within
    /// [`NEAR_ARM`] of the arm and an estimate ([`crate::safety`]).
    pub separation_error_mm: Sample,
    /// Frames with the true person within [`NEAR_ARM`] of the arm but no estimate (the
    /// estimate claims no person: an unbounded separation error).
    pub separation_missing: usize,
    /// Coverage of the true surface by the padded estimate, one per frame with the person in
    /// the workspace (0 where there is no estimate).
    pub coverage: Sample,
    /// The paddings of the recognised, present keyparts, mm.
    pub padding_mm: Sample,
    /// Per keypart: (frames some camera saw it, frames it was in the workspace). Seen: at
    /// least half of its keypoints (rounded up) [`Visible`](hct_sim::cell::Visibility) to
    /// one camera (ground truth).
    pub seen: [(usize, usize); Keypart::COUNT],
    /// Per camera and frame, the angle between the camera perception used (the reported
    /// pose, or the pointing fit's) and the actual one, degrees: what the encoders, the
    /// pointing fit and a calibration error leave.
    pub pointing_deg: Sample,
}

/// The true separation below which a frame counts for the separation error, metres.
pub const NEAR_ARM: f64 = 1.0;

impl Metrics {
    /// (TP + TN) / N; `None` without samples.
    pub fn accuracy(&self) -> Option<f64> {
        let n = self.tp + self.tn + self.fp + self.fn_;
        (n > 0).then(|| (self.tp + self.tn) as f64 / n as f64)
    }

    /// TP / (TP + FN); `None` when nothing was present.
    pub fn recall(&self) -> Option<f64> {
        let p = self.tp + self.fn_;
        (p > 0).then(|| self.tp as f64 / p as f64)
    }

    /// Adds one presence decision.
    pub fn score(&mut self, part: Keypart, recognised: bool, truth: bool) {
        match (recognised, truth) {
            (true, true) => self.tp += 1,
            (false, false) => self.tn += 1,
            (true, false) => self.fp += 1,
            (false, true) => self.fn_ += 1,
        }
        let e = &mut self.per_part[part.index()];
        e.0 += usize::from(recognised == truth);
        e.1 += 1;
    }

    /// Merges another trial's counts and samples.
    pub fn merge(&mut self, o: &Metrics) {
        self.tp += o.tp;
        self.tn += o.tn;
        self.fp += o.fp;
        self.fn_ += o.fn_;
        self.lifted_mm.merge(&o.lifted_mm);
        self.tree_mm.merge(&o.tree_mm);
        self.axis_deg.merge(&o.axis_deg);
        for (a, b) in self.per_part.iter_mut().zip(&o.per_part) {
            a.0 += b.0;
            a.1 += b.1;
        }
        for j in 0..Keypart::COUNT {
            self.part_tree_mm[j].merge(&o.part_tree_mm[j]);
            self.part_axis_deg[j].merge(&o.part_axis_deg[j]);
        }
        self.separation_error_mm.merge(&o.separation_error_mm);
        self.separation_missing += o.separation_missing;
        self.coverage.merge(&o.coverage);
        self.padding_mm.merge(&o.padding_mm);
        for (a, b) in self.seen.iter_mut().zip(&o.seen) {
            a.0 += b.0;
            a.1 += b.1;
        }
        self.pointing_deg.merge(&o.pointing_deg);
    }

    /// The fraction of its present frames in which `part` was seen; `None` if never present.
    pub fn seen_fraction(&self, part: Keypart) -> Option<f64> {
        let (seen, present) = self.seen[part.index()];
        (present > 0).then(|| seen as f64 / present as f64)
    }

    /// Fraction of near frames whose separation error exceeds `mm` (a frame without an
    /// estimate counts as exceeding); `None` without near frames.
    pub fn separation_exceeding(&self, mm: f64) -> Option<f64> {
        // A non-finite error (an infinite claimed clearance) counts as exceeding.
        let odd = usize::try_from(self.separation_error_mm.non_finite()).unwrap_or(usize::MAX);
        let n = self.separation_error_mm.len() + self.separation_missing + odd;
        (n > 0).then(|| {
            let over = self.separation_error_mm.count_above(mm) as usize;
            (over + self.separation_missing + odd) as f64 / n as f64
        })
    }
}

/// The seed of trial `trial` of a run seeded `seed`: a SplitMix64 step from the two mixed,
/// so every `(seed, trial)` gets its own stream (a product such as `seed · 1000 + trial`
/// overflows for large seeds and maps different seeds onto the same trials when it wraps).
pub fn trial_seed(seed: u64, trial: u64) -> u64 {
    let mixed = seed ^ trial.wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(29);
    hct_core::rng::SplitMix64::new(mixed).next_u64()
}

pub use crate::stats::{mean, quantile};

/// What one trial produced.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialResult {
    /// Scene name.
    pub scene: String,
    /// System name.
    pub system: String,
    /// Seed.
    pub seed: u64,
    /// Frames run.
    pub frames: usize,
    /// The person's body height, m.
    pub height: f64,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// Mean time of one gaze decision, milliseconds.
    pub gaze_ms: f64,
    /// Mean servo travel per camera, degrees per second (pan + tilt).
    pub travel_deg_s: f64,
    /// Mean number of keypoints visible per camera and frame (ground truth).
    pub visible_keypoints: f64,
    /// Scores.
    pub metrics: Metrics,
    /// The timeline and the worst and typical frames' pictures, when
    /// [`TrialOptions::pictures`] asked for them (not in `results.json`).
    #[serde(skip)]
    pub views: Option<crate::picture::TrialViews>,
}

/// Perception's keypoint stages: the simulated detector, the pointing refinement of the
/// cameras (`None`: the encoders are trusted) and the paper's estimator.
pub type SimKeypoints = KeypointPipeline<
    HeatmapDetector<SimHeatmapModel>,
    DiscMean,
    ConfidenceWeightedFusion,
    Option<PointingRefinement>,
>;

/// The perception of one simulated frame: hct-core's keypoint pipeline (the simulated HRNet
/// decoded by hct-core, the pointing refinement, the keypoint estimator), then the keypart
/// stage. `run_trial` and the debugging examples share it, so they run the same pipeline.
pub struct Perception {
    /// The simulated detector (told each frame's truth), the pointing refinement over the
    /// cell's static geometry, and presence, depth slice, lift, fusion.
    pub keypoints: SimKeypoints,
    /// The body model perception assumes (the adult default: it does not know the
    /// person's height).
    pub model: BodyModel,
    /// Keypart-stage settings.
    pub settings: BodySettings,
    /// The keypart stage's working memory, kept from frame to frame.
    pub workspace: BodyWorkspace,
    /// The person's body model, estimated from the fused keypoints (`None`: the fixed
    /// default model throughout, the paper's).
    pub shape: Option<BodyShapeEstimator>,
    /// Each keypart's padding (its uncertainty as a distance), from frame to frame.
    pub padding: PaddingEstimator,
    /// The last estimate a frame gave, and its time: a frame that gives none reports it
    /// held ([`PaddingEstimator::hold`]).
    pub last: Option<(f64, hct_core::tree::TreeEstimate)>,
}

/// What [`Perception::step`] produced for one frame.
pub struct Perceived {
    /// Per camera, the 2D detections.
    pub detections: Vec<hct_core::heatmap::Detections2D>,
    /// The keypoint stage.
    pub keypoints: hct_core::pipeline::KeypointFrame,
    /// The keypart stage.
    pub body: hct_core::pipeline::BodyFrame,
    /// Seconds the 2D keypoint detector took (the simulated network; what the latency
    /// budget excludes).
    pub detector_seconds: f64,
    /// The estimate is tentative ([`hct_core::tree::tentative`]): a person seen before
    /// the presence windows hold them and before anything was estimated. It is not a
    /// pose to track from (a trial keeps its previous state).
    pub tentative: bool,
}

impl Perception {
    /// Hands a frame's keypart output back when the caller is done with it, so the next
    /// [`step`](Self::step) reuses its buffers ([`BodyWorkspace::recycle`]).
    pub fn recycle(&mut self, body: hct_core::pipeline::BodyFrame) {
        self.workspace.recycle(body);
    }

    /// Perception for `scene`'s cameras with the detector seeded by `seed`, set up as
    /// `options` say (settings from [`Perception::trial_settings`]).
    pub fn new(scene: &Scene, seed: u64, options: &TrialOptions) -> Result<Self, TrialError> {
        let settings = Self::trial_settings(scene, options);
        let model = BodyModel::default();
        let mut estimator = KeypointEstimator::paper(scene.cameras.len())?
            .with_min_lift_confidence(options.min_lift_confidence)?;
        if options.surface_lift {
            estimator = estimator.with_surface_depths(model.keypoint_surface_depths())?;
        }
        if options.triangulate {
            estimator = estimator.with_triangulation(Some(options.settings.triangulation))?;
        }
        let pointing = if options.pointing {
            let statics = StaticScene {
                room: Some((
                    nalgebra::Point3::from(scene.cell.room_min),
                    nalgebra::Point3::from(scene.cell.room_max),
                )),
                boxes: background_boxes(scene),
            };
            Some(PointingRefinement::new(
                PointingTracker::new(statics, options.settings.pointing)?,
                scene
                    .cameras
                    .iter()
                    .map(|c| !c.fixed || options.refine_fixed)
                    .collect(),
            ))
        } else {
            None
        };
        let detector = HeatmapDetector {
            model: SimHeatmapModel::new(scene.detector, seed),
            decode: Default::default(),
        };
        Ok(Perception {
            keypoints: KeypointPipeline::new(detector, estimator).with_pose(pointing),
            model,
            settings,
            workspace: BodyWorkspace::default(),
            shape: if options.person_model {
                Some(BodyShapeEstimator::new(options.settings.shape)?)
            } else {
                None
            },
            padding: PaddingEstimator::new(options.settings.padding)?,
            last: None,
        })
    }

    /// The settings `run_trial` uses for `scene`: the workspace as pass-through box, less
    /// the lowest 3 cm (the floor is not part of anyone), and `options`' mask prior.
    pub fn trial_settings(scene: &Scene, options: &TrialOptions) -> BodySettings {
        let (lo, hi) = (scene.cell.workspace_min, scene.cell.workspace_max);
        let base = options.settings.body.clone();
        let mut settings = BodySettings {
            // The table's own threshold wins over the run's default; `--paper-masks`
            // (`None`) over both.
            prior_below_confidence: options
                .prior_below_confidence
                .map(|d| base.prior_below_confidence.unwrap_or(d)),
            ..base
        };
        if !options.refine {
            settings.refine.iterations = 0;
        }
        settings.preprocess.workspace = hct_core::cloud::Aabb {
            min: nalgebra::Point3::new(lo[0], lo[1], lo[2] + 0.03),
            max: nalgebra::Point3::new(hi[0], hi[1], hi[2]),
        };
        if options.background {
            settings.preprocess.background = background_boxes(scene);
        }
        if let Some(t) = settings.tentative.as_mut() {
            // The workspace's floor is the floor the person stands on.
            t.floor = lo[2];
        }
        settings
    }

    /// Camera `index`'s pointing fix of the last frame, when it was refined (`None`: its
    /// reported pose was used).
    pub fn pointing_fix(&self, index: usize) -> Option<&PointingFix> {
        self.keypoints.pose.as_ref()?.refined(index)
    }

    /// Detects, estimates and registers one frame; `previous` seeds the tree.
    pub fn step(
        &mut self,
        frame: &hct_sim::cell::SimFrame,
        previous: &BodyState,
    ) -> Result<Perceived, TrialError> {
        self.keypoints.detector.model.set_truth(&frame.truth);
        // The pointing the static cell shows, not only the encoders' (active cameras) or
        // the calibration (fixed ones, with `refine_fixed`).
        let out = self.keypoints.process(&frame.frames)?;
        if let Some(pointing) = &self.keypoints.pose {
            for (i, outcome) in pointing.outcomes.iter().enumerate() {
                if let Some(Err(e)) = outcome {
                    log::debug!(
                        target: "hct_cli",
                        "camera {i}: pointing not refined ({e}); its reported pose is used"
                    );
                }
            }
        }
        let views = out.views(&frame.frames);
        let keypoints = &out.keypoints;
        if let Some(shape) = &mut self.shape {
            shape.observe_confident(
                &keypoints
                    .fused
                    .map(|f| f.map(|f| (f.position, f.view_confidence()))),
            );
            self.model = shape.model();
        }
        let mut body = sense_body_with(
            &mut self.workspace,
            &BodyInput {
                model: &self.model,
                views: &views,
                keypoints,
                sampler: &DiscMean::default(),
                robot: &frame.robot_envelopes,
                previous,
            },
            &self.settings,
        )?;
        let mut tentative = false;
        match body.estimate.as_mut() {
            Some(est) => {
                // The lifts the keypart stage kept (it drops implausible ones).
                let used = body.keypoints.as_ref().unwrap_or(keypoints);
                let rays = hct_core::tree::refine::keypoint_rays(&views, used);
                let fused = used.fused_positions();
                // Every detection of some confidence: a ray only ever raises a padding.
                let pixel_rays = hct_core::tree::refine::pixel_rays(&views, used, 0.1);
                self.padding
                    .update_with_pixel_rays(est, &body.clouds, &fused, &rays, &pixel_rays);
                self.padding.check_jumps(est, frame.time)?;
                self.padding.grow_unseen(est, &fused, frame.time)?;
                self.last = Some((frame.time, est.clone()));
            }
            None => {
                if let Some((t, last)) = &self.last {
                    body.estimate = Some(self.padding.hold(last, frame.time - t)?);
                } else if let Some(ts) = &self.settings.tentative {
                    // Nobody held yet: the person the detector sees before the presence
                    // windows do.
                    let seen = hct_core::tree::tentative::sightings(
                        &views,
                        &hct_core::depth::DiscMedian::default(),
                        &frame.robot_envelopes,
                        &self.settings.preprocess,
                        ts.min_confidence,
                    )?;
                    let eyes: Vec<_> = views.iter().map(|v| v.camera.center()).collect();
                    body.estimate = hct_core::tree::tentative::tentative_estimate(
                        &self.model,
                        &seen,
                        &eyes,
                        &self.settings.tree.limits,
                        ts,
                    )?;
                    tentative = body.estimate.is_some();
                }
            }
        }
        Ok(Perceived {
            detections: out.detections,
            keypoints: out.keypoints,
            body,
            detector_seconds: out.detector_seconds,
            tentative,
        })
    }
}

/// The scene's static boxes (the table, the pedestal) as hct-core's background boxes.
pub fn background_boxes(scene: &Scene) -> Vec<hct_core::cloud::BackgroundBox> {
    scene
        .cell
        .boxes
        .iter()
        .map(|b| hct_core::cloud::BackgroundBox {
            center: nalgebra::Point3::new(b.center[0], b.center[1], b.center[2]),
            half: nalgebra::Vector3::new(b.half[0], b.half[1], b.half[2]),
            yaw: b.yaw.to_radians(),
        })
        .collect()
}

/// The human belief a trial starts from: centred in the scene's workspace at 1 m height
/// (clamped into it), shaped by `model`.
pub fn initial_belief(
    scene: &Scene,
    model: &BodyModel,
    settings: BeliefSettings,
) -> Result<HumanBelief, TrialError> {
    let (lo, hi) = (scene.cell.workspace_min, scene.cell.workspace_max);
    let centre = nalgebra::Point3::new(
        0.5 * (lo[0] + hi[0]),
        0.5 * (lo[1] + hi[1]),
        1.0f64.clamp(lo[2], hi[2]),
    );
    Ok(HumanBelief::new(centre, model, 0.0, settings)?)
}

/// The mounts' commands for the cell's next frame: `scheduler` on the cell's mounts, the
/// belief and the arm's forecast at `time` (one frame period ahead).
pub fn decide_gaze(
    scheduler: &mut dyn GazeScheduler,
    cell: &Cell,
    belief: &HumanBelief,
    arm: &dyn hct_gaze::risk::ArmForecast,
    time: f64,
) -> Result<Vec<Option<(f64, f64)>>, TrialError> {
    let input = GazeInput {
        time,
        dt: 1.0 / cell.scene().fps,
        mounts: cell.mounts(),
        states: cell.mount_states(),
        intrinsics: cell.intrinsics(),
        belief,
        arm,
    };
    Ok(scheduler.decide(&input)?.commands)
}

/// The gaze scheduler of `system`: none for a fixed one; the receding-horizon or greedy
/// scheduler behind the command QP for an active one.
pub fn scheduler_for(
    system: &VisualSystem,
    settings: &RunSettings,
) -> Result<Box<dyn GazeScheduler>, TrialError> {
    settings.command.validate()?;
    Ok(match system.kind {
        SystemKind::Fixed => Box::new(FixedGaze),
        SystemKind::Active(Scheduler::RecedingHorizon) => Box::new(Smoothed::new(
            RecedingHorizon::new(settings.horizon)?,
            settings.command,
        )),
        SystemKind::Active(Scheduler::Greedy) => Box::new(Smoothed::new(
            GreedyGaze::new(settings.horizon)?,
            settings.command,
        )),
        SystemKind::Active(Scheduler::Torso) => {
            Box::new(Smoothed::new(TorsoGaze, settings.command))
        }
    })
}

/// One frame's errors as `run_trial` gathers them, for the picker's timeline.
#[derive(Default)]
struct FrameSample {
    fused: Vec<f64>,
    tree: Vec<f64>,
    axis: Vec<f64>,
    separation: Option<f64>,
}

impl FrameSample {
    fn summary(&self, time: f64) -> crate::picture::FrameErrors {
        crate::picture::FrameErrors {
            time,
            fused_mm: quantile(&self.fused, 0.5),
            tree_mm: quantile(&self.tree, 0.5),
            axis_deg: quantile(&self.axis, 0.5),
            separation_error_mm: self.separation,
        }
    }
}

/// Each camera's pointing error in degrees: the pose perception used (refined, or the
/// reported one) against the one the frame was rendered from.
fn score_pointing(metrics: &mut Metrics, frame: &hct_sim::cell::SimFrame, perception: &Perception) {
    for (i, (view, cam)) in frame.frames.iter().zip(&frame.truth.cameras).enumerate() {
        let used = perception
            .pointing_fix(i)
            .map_or(&view.camera, |fix| &fix.camera);
        let off = used.pose().rotation.inverse() * cam.actual.pose().rotation;
        metrics.pointing_deg.push(off.angle().to_degrees());
    }
}

/// The keypoints the cameras see (visible, not occluded) in this frame, summed over them.
fn visible_keypoints(truth: &hct_sim::cell::FrameTruth) -> usize {
    truth
        .cameras
        .iter()
        .map(|c| {
            c.visibility
                .iter()
                .filter(|v| **v == hct_sim::cell::Visibility::Visible)
                .count()
        })
        .sum()
}

/// Per keypart: whether a camera saw it (half its keypoints visible), the recognition
/// decision against the truth (present in the workspace; recognised where observed and
/// placed inside it), and for a recognised present keypart its axis and tree keypoint
/// errors and its padding.
fn score_keyparts(
    metrics: &mut Metrics,
    frame_errors: &mut FrameSample,
    truth: &hct_sim::cell::FrameTruth,
    body: &hct_core::pipeline::BodyFrame,
    inside: &dyn Fn(&nalgebra::Point3<f64>) -> bool,
) {
    for part in Keypart::ALL {
        let j = part.index();
        if truth.in_workspace[j] {
            let need = part.keypoints().len().div_ceil(2);
            let seen = truth.cameras.iter().any(|c| {
                part.keypoints()
                    .iter()
                    .filter(|k| c.visibility[k.index()] == hct_sim::cell::Visibility::Visible)
                    .count()
                    >= need
            });
            metrics.seen[j].0 += usize::from(seen);
            metrics.seen[j].1 += 1;
        }
        let placed = body.estimate.as_ref().map(|e| e.pose.cylinders[j].center());
        let recognised = body.observed[j] && placed.is_none_or(|c| inside(&c));
        let present = truth.in_workspace[j];
        metrics.score(part, recognised, present);
        if recognised && present {
            if let Some(est) = &body.estimate {
                let (a, b) = (est.pose.cylinders[j].axis, truth.pose.cylinders[j].axis);
                let axis = a.dot(&b).clamp(-1.0, 1.0).acos().to_degrees();
                metrics.axis_deg.push(axis);
                metrics.part_axis_deg[j].push(axis);
                frame_errors.axis.push(axis);
                metrics.padding_mm.push(est.padding[j] * 1000.0);
                for &k in part.keypoints() {
                    let t = truth.pose.keypoint(k);
                    let e = (est.pose.keypoint(k) - t).norm() * 1000.0;
                    metrics.tree_mm.push(e);
                    metrics.part_tree_mm[j].push(e);
                    frame_errors.tree.push(e);
                }
            }
        }
    }
}

/// The fused keypoints' errors (Eq. 10) where their keypart is present.
fn score_fused(
    metrics: &mut Metrics,
    frame_errors: &mut FrameSample,
    kf: &hct_core::pipeline::KeypointFrame,
    truth: &hct_sim::cell::FrameTruth,
) {
    for k in Keypoint::ALL {
        if let Some(fk) = &kf.fused[k.index()] {
            let part_present = Keypart::ALL
                .iter()
                .any(|p| p.keypoints().contains(&k) && truth.in_workspace[p.index()]);
            if part_present {
                let e = (fk.position - truth.pose.keypoint(k)).norm() * 1000.0;
                metrics.lifted_mm.push(e);
                frame_errors.fused.push(e);
            }
        }
    }
}

/// Safety: the estimate against the TRUE person. The separation error `d_est − d_true`
/// where the person is within [`NEAR_ARM`] of the arm (a missing estimate counted apart),
/// and the coverage of the person's surface (seeded by the trial's `seed` and frame `f`)
/// while anyone is in the workspace.
fn score_safety(
    metrics: &mut Metrics,
    frame_errors: &mut FrameSample,
    cell: &Cell,
    frame: &hct_sim::cell::SimFrame,
    body: &hct_core::pipeline::BodyFrame,
    seed: u64,
    f: usize,
) -> Result<(), TrialError> {
    let truth = &frame.truth;
    let solids = hct_sim::person::human_shapes(&truth.pose, cell.motion().height());
    let links = cell.robot_envelopes(&frame.robot_q, 0.0)?;
    let d_true = crate::safety::true_separation(&links, &solids);
    if d_true <= NEAR_ARM {
        match &body.estimate {
            Some(est) => {
                let e = (crate::safety::estimated_separation(&links, est) - d_true) * 1000.0;
                metrics.separation_error_mm.push(e);
                frame_errors.separation = Some(e);
            }
            None => metrics.separation_missing += 1,
        }
    }
    if truth.in_workspace.iter().any(|x| *x) {
        let mut rng =
            hct_core::rng::SplitMix64::new(seed ^ (f as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let samples =
            crate::safety::surface_samples(&solids, crate::safety::SAMPLES_PER_M2, &mut rng);
        metrics.coverage.push(
            body.estimate
                .as_ref()
                .map_or(0.0, |est| crate::safety::coverage(&samples, est)),
        );
    }
    Ok(())
}

/// The keyparts the tree registered this frame (observed, neither supplemented nor
/// absent): the belief's observations.
fn registered_parts(body: &hct_core::pipeline::BodyFrame) -> [bool; Keypart::COUNT] {
    std::array::from_fn(|j| {
        body.observed[j]
            && body.estimate.as_ref().is_some_and(|e| {
                !matches!(
                    e.parts[j].status,
                    PartStatus::Supplemented | PartStatus::Absent
                )
            })
    })
}

/// Runs one trial of `system` on `scene` with `seed`. Active systems point their cameras
/// with their [`Scheduler`] from the human belief the perception keeps updating; `progress`
/// is called every frame with (frame, total).
pub fn run_trial(
    scene: &Scene,
    system: &VisualSystem,
    seed: u64,
    options: &TrialOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<TrialResult, TrialError> {
    let start = Instant::now();
    let scene_sys = system.scene_for(scene)?;
    let mut cell = Cell::new(&scene_sys, seed)?;
    let n_cams = scene_sys.cameras.len();
    let mut perception = Perception::new(&scene_sys, seed, options)?;
    let lo = scene_sys.cell.workspace_min;
    let hi = scene_sys.cell.workspace_max;
    let inside = |p: &nalgebra::Point3<f64>| {
        (0..3).all(|a| p[a] >= lo[a] - WORKSPACE_TOLERANCE && p[a] <= hi[a] + WORKSPACE_TOLERANCE)
    };
    let mut previous = BodyState::default();
    let mut metrics = Metrics::default();
    let mut belief = initial_belief(&scene_sys, &perception.model, options.settings.belief)?;
    let mut scheduler = scheduler_for(system, &options.settings)?;
    let mut gaze_time = 0.0;
    let mut travel = 0.0;
    let mut visible = 0usize;
    let mut last_mounts: Option<Vec<hct_core::mount::PanTiltState>> = None;
    let total = cell.frame_count();
    let mut pending: Vec<Option<(f64, f64)>> = Vec::new();
    let mut picker = options.pictures.then(|| crate::picture::Picker::new(total));
    for f in 0..total {
        let frame = cell.step(&pending)?;
        let mut frame_errors = FrameSample::default();
        let Perceived {
            keypoints: kf,
            body,
            tentative,
            ..
        } = perception.step(&frame, &previous)?;
        let truth = &frame.truth;
        score_pointing(&mut metrics, &frame, &perception);
        if let Some(prev) = &last_mounts {
            for (a, b) in prev.iter().zip(&frame.mounts) {
                travel += (a.pan - b.pan).abs() + (a.tilt - b.tilt).abs();
            }
        }
        last_mounts = Some(frame.mounts.clone());
        visible += visible_keypoints(truth);
        score_keyparts(&mut metrics, &mut frame_errors, truth, &body, &inside);
        score_fused(&mut metrics, &mut frame_errors, &kf, truth);
        score_safety(
            &mut metrics,
            &mut frame_errors,
            &cell,
            &frame,
            &body,
            seed,
            f,
        )?;
        if let Some(picker) = picker.as_mut() {
            let errors = frame_errors.summary(frame.time);
            picker.record(errors, |error_mm| {
                let view = frame.frames.first()?;
                // The depth was rendered from the actual pose, not the reported one.
                let actual = truth.cameras.first()?.actual.clone();
                Some(crate::picture::Snapshot {
                    time: frame.time,
                    error_mm,
                    camera: actual,
                    depth: view.depth.clone(),
                    estimate: body.estimate.as_ref().map(|e| e.pose.clone()),
                    truth: truth.pose.clone(),
                })
            });
        }
        if let Some(est) = body.estimate.as_ref().filter(|_| !tentative) {
            previous = est.state.clone();
        }
        // The belief: registered keyparts are observations, the rest only age.
        belief.update(
            frame.time,
            body.estimate.as_ref().map(|e| &e.pose.cylinders),
            &registered_parts(&body),
        )?;
        perception.recycle(body);
        let t_gaze = Instant::now();
        let arm = PlannedArm {
            robot: cell.robot(),
            base: *cell.robot_base(),
            q_of_t: |t: f64| cell.robot_q(t),
            padding: scene_sys.robot.padding,
        };
        pending = decide_gaze(scheduler.as_mut(), &cell, &belief, &arm, frame.time)?;
        gaze_time += t_gaze.elapsed().as_secs_f64();
        progress(f + 1, total);
    }
    Ok(TrialResult {
        scene: scene.name.clone(),
        system: system.name.clone(),
        seed,
        frames: total,
        height: cell.motion().height(),
        seconds: start.elapsed().as_secs_f64(),
        gaze_ms: 1000.0 * gaze_time / total as f64,
        travel_deg_s: travel.to_degrees() / (n_cams as f64 * scene_sys.duration),
        visible_keypoints: visible as f64 / (n_cams * total) as f64,
        metrics,
        views: picker.map(crate::picture::Picker::finish),
    })
}
