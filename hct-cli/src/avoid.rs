//! The avoidance experiment (the paper's section 5.4, Table 4): the closed loop.
//!
//! Per trial, one phase of the pick-and-place cycle: the arm rests at the phase's first
//! waypoint and is sent to the next at `arm_start`, while the simulated person reaches out
//! and holds a forearm across its path ([`Scene::phase_scene`]). Each camera frame:
//!
//! 1. the cell renders the cameras with the arm where the controller put it
//!    ([`Cell::step_with_arm`]);
//! 2. perception ([`Perception::step`]) gives the tree with its padding; the
//!    [`PersonTracker`] adds each part's velocity;
//! 3. the [`Controller`] checks the path ahead, monitors the separation (ISO/TS 15066),
//!    replans around the person when blocked (native RRT-Connect, certified motion, the
//!    septic retiming) and commands the arm at 100 Hz until the next frame;
//! 4. the system's gaze scheduler points the cameras for the next frame against the
//!    controller's *current plan*.
//!
//! Contact is judged against the TRUE person at every control sample: the arm's link
//! envelopes (which contain its meshes) against the simulator's body shapes. A trial
//! succeeds when there is no contact and the phase completes within 3× its nominal time.

use std::time::Instant;

use serde::Serialize;

use hct_control::{
    BoundCarrier, Controller, PersonEstimate, PersonPart, PersonTracker, SsmMonitor,
};
use hct_core::body::{BodyState, Keypart};
use hct_core::tree::uncertainty::SHAPE_MARGINS;
use hct_gaze::risk::PlannedArm;
use hct_plan::{
    BlendedSmoother, CollisionWorld, KinematicLimits, Obstacle, RrtConnect, SepticSmoother,
};
use hct_sim::cell::Cell;
use hct_sim::scene::Scene;
use nalgebra::Vector3;
use plotters::prelude::{
    ChartBuilder, Circle, Color, IntoDrawingArea, PathElement, RGBColor, SVGBackend, WHITE,
};

use crate::experiment::{
    decide_gaze, initial_belief, quantile, scheduler_for, Perception, TrialError, TrialOptions,
    VisualSystem,
};
use crate::figure::{draw_legend, failed, Swatch, COLOURS};
use crate::safety::{padded_cylinders, true_separation};

/// A phase must complete within this multiple of its nominal time to succeed.
pub const TIME_FACTOR: f64 = 3.0;

/// The sensing latency budget added to the frame period for `T_r`, seconds (the report
/// compares it with the measured cycle latency).
pub const LATENCY_BUDGET: f64 = 0.02;

/// One avoidance trial.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AvoidanceRecord {
    /// Visual system.
    pub system: String,
    /// Phase name.
    pub phase: String,
    /// Trial number within the phase.
    pub trial: usize,
    /// Seed.
    pub seed: u64,
    /// The person's height, m.
    pub height: f64,
    /// No contact and the phase completed within [`TIME_FACTOR`] × nominal.
    pub success: bool,
    /// Any contact with the true person.
    pub contact: bool,
    /// Contact while the arm moved (a joint faster than 1 µrad/s at the sample); a contact
    /// that is not one of these is the person moving into the arm at rest, which speed and
    /// separation monitoring permits (ISO/TS 15066 5.5.4) and the experiment still counts.
    pub contact_moving: bool,
    /// The largest joint speed at any contact sample, rad/s (0 without contact).
    pub contact_joint_speed: f64,
    /// The least distance between the arm and the true person, m.
    pub min_true_separation_m: f64,
    /// The unobstructed phase's duration, s.
    pub nominal_s: f64,
    /// When the phase completed after the arm's start, s (`None`: not in the time allowed).
    pub completed_s: Option<f64>,
    /// Time lost against nominal, s (the time allowed less nominal when not completed).
    pub time_lost_s: f64,
    /// Planning calls.
    pub replans: usize,
    /// The end effector's path length, m.
    pub ee_path_m: f64,
    /// The largest `|velocity|`, `|acceleration|` and `|jerk|` (finite difference) of any
    /// joint over the executed samples, as fractions of the arm's limits.
    pub limit_ratio: [f64; 3],
    /// Latency of a sense-to-command cycle (perception without the 2D keypoint detector,
    /// tracking, gaze, monitor, path check, a replan when one happens, retiming), median, ms.
    pub cycle_ms_p50: f64,
    /// … its 99th percentile, ms.
    pub cycle_ms_p99: f64,
    /// Every cycle's latency (as `cycle_ms_p50` counts it), ms.
    pub cycle_ms: Vec<f64>,
    /// Mean milliseconds per cycle by stage.
    pub stage_ms: StageMs,
    /// The end effector's `[y, z]` at every frame.
    pub ee_yz: Vec<[f64; 2]>,
    /// `[t, least true separation]` at every frame.
    pub separation: Vec<[f64; 2]>,
    /// The held wrist target `[x, y, z]` (the obstructing forearm's end, for the figure).
    pub wrist: [f64; 3],
    /// What the controller did at every frame (why an arm waited or crawled).
    pub trace: Vec<CycleTrace>,
}

/// One frame of a trial as the controller saw it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CycleTrace {
    /// Frame time, s.
    pub t: f64,
    /// What the arm does after the cycle.
    pub status: hct_control::ControlStatus,
    /// Whether it braked for a blocked path (or to leave a detour).
    pub blocked: bool,
    /// A planning call's outcome this cycle, if one was made.
    pub plan: Option<hct_plan::PlanStatus>,
    /// The monitor's speed scale (`None`: no trajectory).
    pub speed_scale: Option<f64>,
    /// The least clearance to a padded part, m (`None`: no trajectory).
    pub clearance: Option<f64>,
    /// The part that set the scale (index into the estimate's parts: the 10 keyparts, the
    /// hands and feet, the neck and the girdles) and its padding, m.
    pub binding: Option<(usize, f64)>,
    /// The least distance between the arm and the TRUE person, m.
    pub true_separation: f64,
}

/// Mean milliseconds per cycle by stage.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StageMs {
    /// The 2D keypoint detector (the simulated network; outside the latency budget).
    pub detector: f64,
    /// Perception without the detector (heatmap decoding, lifting, fusion, keyparts, tree,
    /// padding).
    pub perception: f64,
    /// The tracker.
    pub tracking: f64,
    /// Gaze decision.
    pub gaze: f64,
    /// The safety monitor.
    pub monitor: f64,
    /// Checking the path ahead.
    pub check: f64,
    /// Planning.
    pub planning: f64,
    /// Retiming.
    pub retiming: f64,
}

/// The phase names of `scene`.
pub fn phase_names(scene: &Scene) -> Vec<String> {
    scene
        .avoidance
        .as_ref()
        .map(|a| a.phases.iter().map(|p| p.name.clone()).collect())
        .unwrap_or_default()
}

/// The arm's collision world for `cell`: the scene's boxes as obstacles in the base frame.
/// What touches at the task's first waypoint is taken as the cell's design, as MoveIt's
/// setup assistant takes collisions in the default pose: self pairs of link envelopes
/// overlapping there are disabled (the JAKA's capsules are fatter than its links), and
/// links resting on an obstacle there (the base and shoulder on the pedestal) may touch it.
pub fn cell_world(cell: &Cell) -> Result<CollisionWorld, TrialError> {
    let robot = cell.robot().clone();
    let inv = cell.robot_base().inverse();
    let mut obstacles = Vec::new();
    for b in &cell.scene().cell.boxes {
        obstacles.push(Obstacle::Box {
            pose: inv * b.pose(),
            half: Vector3::new(b.half[0], b.half[1], b.half[2]),
        });
    }
    let first = cell.waypoints().first().cloned().unwrap_or_default();
    Ok(hct_control::world_at_rest(robot, obstacles, &first)?)
}

/// The scene's joint limits for commanded motion, radians.
pub fn cell_limits(cell: &Cell) -> KinematicLimits {
    let l = cell.scene().robot.limits;
    KinematicLimits::uniform(
        cell.robot().dof(),
        l.velocity.to_radians(),
        l.acceleration.to_radians(),
        l.jerk.to_radians(),
    )
}

/// The person as the controller would see a perfect estimate of them: the TRUE envelope of
/// `pose` (its keypart cylinders, hands and feet, neck and girdles), each padded by what the body's surface
/// reaches outside its cylinder ([`SHAPE_MARGINS`] times its radius, plus 1 cm; a hand, a
/// foot or a connector by its owner's margin plus 3 cm), with velocities from `tracker`.
/// ([`TrialOptions::true_person`].) Errors as the tracker does.
pub fn true_person_estimate(
    pose: &hct_core::body::BodyPose,
    time: f64,
    tracker: &mut PersonTracker,
) -> Result<PersonEstimate, TrialError> {
    let parts: Vec<(hct_geom::shape::Cylinder, f64)> = pose
        .envelope()
        .enumerate()
        .map(|(i, (c, part))| {
            let extra = if i < Keypart::COUNT { 0.01 } else { 0.03 };
            (
                c,
                SHAPE_MARGINS[part.index()] * pose.cylinder(part).radius + extra,
            )
        })
        .collect();
    tracked_person(&parts, time, tracker)
}

/// Padded cylinders at `time` as the controller's person, with `tracker`'s velocities.
fn tracked_person(
    parts: &[(hct_geom::shape::Cylinder, f64)],
    time: f64,
    tracker: &mut PersonTracker,
) -> Result<PersonEstimate, TrialError> {
    let v = tracker.update(
        time,
        &parts.iter().map(|(c, _)| Some(*c)).collect::<Vec<_>>(),
    )?;
    Ok(PersonEstimate {
        time,
        parts: parts
            .iter()
            .zip(v)
            .map(|((cylinder, padding), velocity)| PersonPart {
                cylinder: *cylinder,
                padding: *padding,
                velocity,
            })
            .collect(),
    })
}

/// A keypart the tree did not estimate this frame ([`PartStatus::Absent`](hct_core::tree::PartStatus::Absent): its previous
/// angles kept, or a leg placed standing under its hip) moves with its nearest estimated
/// ancestor in the tree (the torso for a leg whose thigh is absent too): its placed pose
/// is no measurement, and the tracker's velocity for it is mostly the jumps between its
/// placed and its registered poses. `person` is the envelope of `est` in
/// [`BodyPose::envelope`](hct_core::body::BodyPose::envelope)'s order (the keyparts
/// first); an absent keypart's hand or foot moves with it. Parts whose every ancestor is
/// absent keep the tracker's velocity. (Only the reported velocity changes: the tracker
/// still follows the placed pose, so in the frames after a part is registered again its
/// velocity still carries part of the last jump, by the filter's gain `β`.)
pub fn move_absent_with_ancestors(person: &mut PersonEstimate, est: &hct_core::tree::TreeEstimate) {
    use hct_core::tree::PartStatus;
    let absent = |k: Keypart| est.parts[k.index()].status == PartStatus::Absent;
    let velocity: Vec<Option<Vector3<f64>>> = person.parts.iter().map(|p| p.velocity).collect();
    for (i, (_, part)) in est.pose.envelope().enumerate() {
        if !absent(part) {
            continue;
        }
        let mut ancestor = part.parent();
        while let Some(a) = ancestor.filter(|a| absent(*a)) {
            ancestor = a.parent();
        }
        if let (Some(a), Some(p)) = (ancestor, person.parts.get_mut(i)) {
            if let Some(v) = velocity.get(a.index()) {
                p.velocity = *v;
            }
        }
    }
}

/// Runs avoidance trial `trial` of phase `phase` of `base` for `system` with `seed`.
pub fn run_avoidance_trial(
    base: &Scene,
    phase: usize,
    system: &VisualSystem,
    trial: usize,
    seed: u64,
    options: &TrialOptions,
) -> Result<AvoidanceRecord, TrialError> {
    let spec = base
        .avoidance
        .as_ref()
        .ok_or_else(|| TrialError::Avoidance(format!("scene `{}` has no phases", base.name)))?;
    let ph = spec
        .phases
        .get(phase)
        .ok_or_else(|| TrialError::Avoidance(format!("no phase {phase}")))?
        .clone();
    let scene = system.scene_for(&base.phase_scene(phase)?)?;
    let mut cell = Cell::new(&scene, seed)?;
    let dt = 1.0 / scene.fps;
    let (from, to) = (
        cell.waypoints()[ph.from].clone(),
        cell.waypoints()[ph.to].clone(),
    );
    let limits = cell_limits(&cell);
    // The file's controller and planner, with the loop's own reaction time and the
    // trial's seed.
    let mut settings = options.settings.controller;
    settings.ssm.reaction_time = dt + LATENCY_BUDGET;
    let planner = RrtConnect {
        params: hct_plan::RrtConnectParams {
            seed,
            ..options.settings.planner
        },
    };
    let mut controller = Controller::new(
        cell_world(&cell)?,
        *cell.robot_base(),
        limits.clone(),
        &from,
        planner,
        BlendedSmoother::default(),
        SsmMonitor::new(settings.ssm)?,
        settings,
    )?;
    let nominal = SepticSmoother::segment_duration(&from, &to, &settings.timing.apply(&limits));
    let deadline = spec.arm_start + TIME_FACTOR * nominal;
    let mut perception = Perception::new(&scene, seed, options)?;
    let mut tracker = PersonTracker::new(options.settings.tracker)?;
    // Its own tracker: the estimate's must not move the true person's velocities.
    let mut truth_tracker = PersonTracker::new(options.settings.tracker)?;
    let mut carrier = BoundCarrier::default();
    let mut belief = initial_belief(&scene, &perception.model, options.settings.belief)?;
    let mut scheduler = scheduler_for(system, &options.settings)?;
    let mut previous = BodyState::default();
    let mut pending: Vec<Option<(f64, f64)>> = Vec::new();
    let mut stage = StageMs::default();
    let mut cycles = Vec::new();
    let (mut contact, mut min_sep) = (false, f64::INFINITY);
    let (mut moving_contact, mut contact_speed) = (false, 0.0f64);
    let mut completed = None;
    let mut goal_set = false;
    let mut ee_yz = Vec::new();
    let mut separation = Vec::new();
    let mut trace = Vec::new();
    let mut ee_path = 0.0;
    let mut limit_ratio = [0.0f64; 3];
    let mut last_sample: Option<hct_plan::JointState> = None;
    let mut last_ee: Option<nalgebra::Point3<f64>> = None;
    let ee_of = |links: &[hct_geom::shape::Capsule]| links.last().map(|c| c.a);
    while cell.next_time() <= deadline + 0.5 && cell.next_time() < scene.duration {
        let q = controller.state().position.clone();
        let frame = cell.step_with_arm(&pending, Some(&q))?;
        let t_cycle = Instant::now();
        let perceived = perception.step(&frame, &previous)?;
        let t_det = perceived.detector_seconds;
        let t_perc = t_cycle.elapsed().as_secs_f64() - t_det;
        let t1 = Instant::now();
        let person = match &perceived.body.estimate {
            Some(est) => {
                if !perceived.tentative {
                    previous = est.state.clone();
                }
                let mut person = tracked_person(&padded_cylinders(est), frame.time, &mut tracker)?;
                move_absent_with_ancestors(&mut person, est);
                person
            }
            None => PersonEstimate {
                time: frame.time,
                parts: Vec::new(),
            },
        };
        let person = if options.true_person {
            true_person_estimate(&frame.truth.pose, frame.time, &mut truth_tracker)?
        } else {
            carrier.apply(&person)?
        };
        let t_track = t1.elapsed().as_secs_f64();
        if !goal_set && frame.time + 1e-9 >= spec.arm_start {
            controller.set_goal(&to)?;
            goal_set = true;
        }
        let report = controller.cycle(&person, dt)?;
        let assessed = report.assessment.as_ref();
        let mut step = CycleTrace {
            t: frame.time,
            status: report.status,
            blocked: report.blocked,
            plan: report.plan,
            speed_scale: assessed.map(|a| a.speed_scale),
            clearance: assessed.map(|a| a.clearance),
            binding: assessed
                .and_then(|a| a.binding)
                .and_then(|b| person.parts.get(b).map(|p| (b, p.padding))),
            true_separation: f64::INFINITY,
        };
        // Contact against the TRUE person at every control sample.
        let period = controller.settings().control_period;
        for (k, s) in report.samples.iter().enumerate() {
            let t = frame.time + (k + 1) as f64 * period;
            let links = controller.links_at(&s.position)?;
            let d = true_separation(&links, &cell.person_shapes_at(t)?);
            min_sep = f64::min(min_sep, d);
            contact |= d <= 0.0;
            if d <= 0.0 {
                let speed = s.velocity.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                contact_speed = contact_speed.max(speed);
                moving_contact |= speed > 1e-6;
            }
            // The executed sample against the arm's limits (jerk by finite difference).
            for (j, (v, a)) in s.velocity.iter().zip(&s.acceleration).enumerate() {
                let (Some(lv), Some(la), Some(lj)) = (
                    limits.velocity.get(j),
                    limits.acceleration.get(j),
                    limits.jerk.get(j),
                ) else {
                    break;
                };
                limit_ratio[0] = limit_ratio[0].max(v.abs() / lv);
                limit_ratio[1] = limit_ratio[1].max(a.abs() / la);
                if let Some(prev) = last_sample.as_ref().and_then(|p| p.acceleration.get(j)) {
                    limit_ratio[2] = limit_ratio[2].max(((a - prev) / period).abs() / lj);
                }
            }
            last_sample = Some(s.clone());
            if let Some(p) = ee_of(&links) {
                if let Some(l) = last_ee {
                    ee_path += (p - l).norm();
                }
                last_ee = Some(p);
            }
        }
        let links_now = controller.links_at(&frame.robot_q)?;
        if let Some(p) = ee_of(&links_now) {
            ee_yz.push([p.y, p.z]);
        }
        step.true_separation = true_separation(&links_now, &cell.person_shapes_at(frame.time)?);
        separation.push([frame.time, step.true_separation]);
        trace.push(step);
        // Gaze for the next frame, against the controller's current plan.
        let registered: [bool; Keypart::COUNT] = std::array::from_fn(|j| {
            perceived.body.observed[j] && perceived.body.estimate.is_some()
        });
        belief.update(
            frame.time,
            perceived.body.estimate.as_ref().map(|e| &e.pose.cylinders),
            &registered,
        )?;
        perception.recycle(perceived.body);
        let t_gaze = Instant::now();
        let now = frame.time + dt;
        let arm = PlannedArm {
            robot: cell.robot(),
            base: *cell.robot_base(),
            q_of_t: |t: f64| controller.planned_at(t - now),
            padding: scene.robot.padding,
        };
        pending = decide_gaze(scheduler.as_mut(), &cell, &belief, &arm, frame.time)?;
        let t_g = t_gaze.elapsed().as_secs_f64();
        let times = report.times;
        let control_ms = times.monitor_ms + times.check_ms + times.plan_ms + times.retime_ms;
        cycles.push(1e3 * (t_perc + t_track + t_g) + control_ms);
        stage.detector += 1e3 * t_det;
        stage.perception += 1e3 * t_perc;
        stage.tracking += 1e3 * t_track;
        stage.gaze += 1e3 * t_g;
        stage.monitor += times.monitor_ms;
        stage.check += times.check_ms;
        stage.planning += times.plan_ms;
        stage.retiming += times.retime_ms;
        if goal_set && completed.is_none() && controller.done() {
            completed = Some(now - spec.arm_start);
            break;
        }
    }
    let n = cycles.len().max(1) as f64;
    for v in [
        &mut stage.detector,
        &mut stage.perception,
        &mut stage.tracking,
        &mut stage.gaze,
        &mut stage.monitor,
        &mut stage.check,
        &mut stage.planning,
        &mut stage.retiming,
    ] {
        *v /= n;
    }
    let in_time = completed.is_some_and(|c| c <= TIME_FACTOR * nominal + 1e-9);
    Ok(AvoidanceRecord {
        system: system.name.clone(),
        phase: ph.name.clone(),
        trial,
        seed,
        height: cell.motion().height(),
        success: !contact && in_time,
        contact,
        contact_moving: moving_contact,
        contact_joint_speed: contact_speed,
        min_true_separation_m: min_sep,
        nominal_s: nominal,
        completed_s: completed,
        time_lost_s: completed
            .map_or(TIME_FACTOR * nominal, |c| c - nominal)
            .max(0.0),
        replans: controller.replans(),
        ee_path_m: ee_path,
        limit_ratio,
        cycle_ms_p50: quantile(&cycles, 0.5).unwrap_or(0.0),
        cycle_ms_p99: quantile(&cycles, 0.99).unwrap_or(0.0),
        cycle_ms: cycles,
        stage_ms: stage,
        ee_yz,
        separation,
        wrist: ph.reach.wrist,
        trace,
    })
}

/// The hands and feet, then the connectors, that follow the 10 keyparts in a
/// [`PersonEstimate`] built by [`padded_cylinders`].
const EXTREMITIES: [&str; 7] = [
    "left_hand",
    "right_hand",
    "left_foot",
    "right_foot",
    "neck",
    "shoulder_girdle",
    "pelvic_girdle",
];

/// The name of part `i` of a [`PersonEstimate`] built by [`padded_cylinders`] (the keyparts'
/// [`Keypart::name`], then the hands and feet, then the connectors).
fn estimate_part_name(i: usize) -> &'static str {
    Keypart::from_index(i).map_or_else(
        || EXTREMITIES.get(i - Keypart::COUNT).copied().unwrap_or("?"),
        Keypart::name,
    )
}

/// The paper's Table 4: successful trials of 12 per visual system.
pub const PAPER_TABLE4: [(&str, usize); 4] = [
    ("multi-active", 12),
    ("single-active", 7),
    ("multi-fixed", 6),
    ("single-fixed", 2),
];

/// Writes `avoidance.md` (Table 4 beside the paper's, the loop's figures per system and
/// phase) and `avoidance.json` (`{"command", "settings": every library setting of the run,
/// "avoidance": [records]}`) into `dir`.
pub fn write_report(
    dir: &std::path::Path,
    records: &[AvoidanceRecord],
    command: &str,
    settings: &crate::settings::RunSettings,
) -> std::io::Result<()> {
    use std::fmt::Write as _;
    std::fs::create_dir_all(dir)?;
    let mut systems: Vec<&str> = Vec::new();
    for r in records {
        if !systems.contains(&r.system.as_str()) {
            systems.push(&r.system);
        }
    }
    let mut md = String::new();
    let _ = writeln!(md, "# hct: avoidance (the paper's section 5.4, Table 4)\n");
    let _ = writeln!(md, "Command: `{command}`\n");
    let _ = writeln!(
        md,
        "Success: no contact with the TRUE person (the arm's envelopes against the simulator's \
         body shapes at every 10 ms control sample) and the phase completed within {TIME_FACTOR}× \
         its nominal time.\n"
    );
    let _ = writeln!(
        md,
        "| system | success | paper (of 12) | contacts | of which the arm moving | least true separation (m) | time lost mean (s) | replans mean | EE path mean (m) | cycle p50 / p99 (ms) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|");
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    for sys in &systems {
        let rs: Vec<&AvoidanceRecord> = records.iter().filter(|r| r.system == *sys).collect();
        let paper = PAPER_TABLE4
            .iter()
            .find(|(n, _)| n == sys)
            .map_or("—".to_owned(), |(_, k)| k.to_string());
        let least = rs
            .iter()
            .map(|r| r.min_true_separation_m)
            .fold(f64::INFINITY, f64::min);
        let p50: Vec<f64> = rs.iter().map(|r| r.cycle_ms_p50).collect();
        let p99 = rs.iter().map(|r| r.cycle_ms_p99).fold(0.0, f64::max);
        let _ = writeln!(
            md,
            "| {sys} | {}/{} | {paper} | {} | {} | {least:.3} | {:.2} | {:.1} | {:.2} | {:.1} / {:.1} |",
            rs.iter().filter(|r| r.success).count(),
            rs.len(),
            rs.iter().filter(|r| r.contact).count(),
            rs.iter().filter(|r| r.contact_moving).count(),
            mean(&rs.iter().map(|r| r.time_lost_s).collect::<Vec<_>>()),
            mean(&rs.iter().map(|r| r.replans as f64).collect::<Vec<_>>()),
            mean(&rs.iter().map(|r| r.ee_path_m).collect::<Vec<_>>()),
            mean(&p50),
            p99,
        );
    }
    let all: Vec<f64> = records
        .iter()
        .flat_map(|r| r.cycle_ms.iter().copied())
        .collect();
    if let (Some(p50), Some(p99)) = (quantile(&all, 0.5), quantile(&all, 0.99)) {
        let _ = writeln!(
            md,
            "\nSense-to-command latency over every cycle (without the 2D keypoint detector): \
             p50 {p50:.1} ms, p99 {p99:.1} ms (target 5 / 20 ms). At ISO 13855's 1.6 m/s \
             (2.0 m/s for a reaching hand) that latency costs {:.0}–{:.0} mm of separation at \
             the p50 and {:.0}–{:.0} mm at the p99.",
            1.6 * p50,
            2.0 * p50,
            1.6 * p99,
            2.0 * p99
        );
    }
    let _ = writeln!(md, "\n## What held the arm\n");
    let _ = writeln!(
        md,
        "Frames from the arm's start until the phase ended: the share in which the arm waited \
         (no free path to the goal, or waiting for the straight one rather than a longer detour), braked for a blocked path, or was held below half speed by \
         the monitor, and which estimated part set the monitor's scale in the last two (the \
         10 keyparts, the hands and feet, the neck and the girdles), with its median padding.\n"
    );
    let _ = writeln!(
        md,
        "| system | frames | waiting | braking | below half speed | parts that held it (share of held frames, median padding) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for sys in &systems {
        let (mut frames, mut waiting, mut braking, mut slow) = (0usize, 0usize, 0usize, 0usize);
        let mut by_part: Vec<Vec<f64>> = vec![Vec::new(); Keypart::COUNT + EXTREMITIES.len()];
        for r in records.iter().filter(|r| r.system == *sys) {
            for c in r.trace.iter().filter(|c| {
                c.status != hct_control::ControlStatus::Idle
                    && c.status != hct_control::ControlStatus::Done
            }) {
                frames += 1;
                match c.status {
                    hct_control::ControlStatus::Waiting => waiting += 1,
                    _ if c.blocked => braking += 1,
                    _ if c.speed_scale.is_some_and(|k| k < 0.5) => slow += 1,
                    _ => continue,
                }
                if let Some((i, pad)) = c.binding {
                    if let Some(v) = by_part.get_mut(i) {
                        v.push(pad);
                    }
                }
            }
        }
        let held: usize = by_part.iter().map(Vec::len).sum();
        let mut parts: Vec<(usize, f64, &str)> = by_part
            .iter()
            .enumerate()
            .filter(|(_, v)| !v.is_empty())
            .map(|(i, v)| {
                (
                    v.len(),
                    quantile(v, 0.5).unwrap_or(0.0),
                    estimate_part_name(i),
                )
            })
            .collect();
        parts.sort_by_key(|p| std::cmp::Reverse(p.0));
        let share = |k: usize| 100.0 * k as f64 / frames.max(1) as f64;
        let list: Vec<String> = parts
            .iter()
            .take(6)
            .map(|(k, pad, n)| {
                format!(
                    "{n} {:.0} % ({:.0} mm)",
                    100.0 * *k as f64 / held.max(1) as f64,
                    pad * 1e3
                )
            })
            .collect();
        let _ = writeln!(
            md,
            "| {sys} | {frames} | {:.0} % | {:.0} % | {:.0} % | {} |",
            share(waiting),
            share(braking),
            share(slow),
            list.join(", ")
        );
    }
    let _ = writeln!(md, "\n## Trials\n");
    let _ = writeln!(
        md,
        "| system | phase | trial | seed | height (m) | success | contact | least separation (m) | completed (s) | nominal (s) | replans |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|");
    for r in records {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.2} | {} | {} | {:.3} | {} | {:.2} | {} |",
            r.system,
            r.phase,
            r.trial,
            r.seed,
            r.height,
            r.success,
            r.contact,
            r.min_true_separation_m,
            r.completed_s.map_or("—".to_owned(), |c| format!("{c:.2}")),
            r.nominal_s,
            r.replans
        );
    }
    let _ = writeln!(md, "\n## Mean milliseconds per cycle by stage\n");
    let _ = writeln!(
        md,
        "| system | detector (outside the budget) | perception | tracking | gaze | monitor | path check | planning | retiming |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
    for sys in &systems {
        let rs: Vec<&AvoidanceRecord> = records.iter().filter(|r| r.system == *sys).collect();
        let m =
            |f: fn(&StageMs) -> f64| mean(&rs.iter().map(|r| f(&r.stage_ms)).collect::<Vec<_>>());
        let _ = writeln!(
            md,
            "| {sys} | {:.2} | {:.2} | {:.3} | {:.2} | {:.3} | {:.3} | {:.2} | {:.3} |",
            m(|s| s.detector),
            m(|s| s.perception),
            m(|s| s.tracking),
            m(|s| s.gaze),
            m(|s| s.monitor),
            m(|s| s.check),
            m(|s| s.planning),
            m(|s| s.retiming)
        );
    }
    let _ = writeln!(
        md,
        "\n## Trajectories and separation\n\n![the end effector's y–z paths per phase, the held \
         wrist as a circle; the least true separation over time](avoidance.svg)\n"
    );
    std::fs::write(dir.join("avoidance.md"), md)?;
    std::fs::write(dir.join("avoidance.svg"), avoidance_svg(records)?)?;
    let json =
        serde_json::json!({ "command": command, "settings": settings, "avoidance": records });
    std::fs::write(
        dir.join("avoidance.json"),
        serde_json::to_string_pretty(&json).map_err(std::io::Error::other)?,
    )
}

/// Adds `records` to `dir/results.json` as its `avoidance` list and links `avoidance.md`
/// from `dir/report.md` (plain `hct` writes one report for both experiments).
pub fn merge_into_results(
    dir: &std::path::Path,
    records: &[AvoidanceRecord],
) -> std::io::Result<()> {
    let path = dir.join("results.json");
    let text = std::fs::read_to_string(&path)?;
    let mut json: serde_json::Value = serde_json::from_str(&text).map_err(std::io::Error::other)?;
    let list = serde_json::to_value(records).map_err(std::io::Error::other)?;
    match json.as_object_mut() {
        Some(o) => {
            o.insert("avoidance".into(), list);
        }
        None => return Err(std::io::Error::other("results.json is not an object")),
    }
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&json).map_err(std::io::Error::other)?,
    )?;
    let report = dir.join("report.md");
    let mut md = std::fs::read_to_string(&report)?;
    md.push_str(
        "\n## Avoidance (the closed loop, Table 4)\n\nSee [avoidance.md](avoidance.md); the records are \
         `results.json`'s `avoidance` list.\n",
    );
    std::fs::write(report, md)
}

/// The figure of `avoidance.md`: one panel per phase with the end effector's `y–z` path of
/// every trial (a colour per system; y to the right as seen from the person) and the held
/// wrist as a circle of a forearm's radius, as in the paper's figure; below, the least true
/// separation over time of every trial.
pub fn avoidance_svg(records: &[AvoidanceRecord]) -> std::io::Result<String> {
    let mut systems: Vec<&str> = Vec::new();
    let mut phases: Vec<&str> = Vec::new();
    for r in records {
        if !systems.contains(&r.system.as_str()) {
            systems.push(&r.system);
        }
        if !phases.contains(&r.phase.as_str()) {
            phases.push(&r.phase);
        }
    }
    let colour =
        |sys: &str| COLOURS[systems.iter().position(|s| *s == sys).unwrap_or(0) % COLOURS.len()];
    let finite = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();
    let w = 40 + phases.len().max(1) as u32 * 240;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w.max(520), 560)).into_drawing_area();
        root.fill(&WHITE).map_err(failed)?;
        let (top, bottom) = root.split_vertically(300);
        let (bottom, side) = bottom.split_horizontally(bottom.dim_in_pixel().0.saturating_sub(150));
        let entries: Vec<_> = systems
            .iter()
            .map(|s| (*s, colour(s), Swatch::Square))
            .collect();
        draw_legend(&side.margin(30, 0, 0, 0), &entries)?;
        let panels = top.split_evenly((1, phases.len().max(1)));
        for (panel, phase) in panels.iter().zip(&phases) {
            let rs: Vec<&AvoidanceRecord> = records.iter().filter(|r| r.phase == *phase).collect();
            // A square window around every path and the wrist, equal scales on y and z.
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for r in &rs {
                for p in r.ee_yz.iter().chain([&[r.wrist[1], r.wrist[2]]]) {
                    if finite(p) {
                        for a in 0..2 {
                            lo[a] = lo[a].min(p[a]);
                            hi[a] = hi[a].max(p[a]);
                        }
                    }
                }
            }
            if !(lo[0].is_finite() && hi[0].is_finite()) {
                continue;
            }
            let span = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(0.1) * 1.15;
            let c = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
            // −y on the right: the person's view.
            let mut chart = ChartBuilder::on(panel)
                .caption(*phase, ("sans-serif", 12))
                .margin(8)
                .x_label_area_size(24)
                .y_label_area_size(36)
                .build_cartesian_2d(
                    (c[0] + span / 2.0)..(c[0] - span / 2.0),
                    (c[1] - span / 2.0)..(c[1] + span / 2.0),
                )
                .map_err(failed)?;
            chart
                .configure_mesh()
                .x_desc("y (m)")
                .y_desc("z (m)")
                // (+ 0.0: no "-0.0")
                .x_label_formatter(&|v| format!("{:.1}", v + 0.0))
                .x_labels(4)
                .y_labels(4)
                .draw()
                .map_err(failed)?;
            for r in &rs {
                let pts: Vec<(f64, f64)> = r
                    .ee_yz
                    .iter()
                    .filter(|p| finite(p))
                    .map(|p| (p[0], p[1]))
                    .collect();
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        pts,
                        colour(&r.system).mix(0.8).stroke_width(1),
                    )))
                    .map_err(failed)?;
            }
            if let Some(r) = rs.first() {
                // A forearm's radius (4 cm) in pixels of this panel.
                let (px, _) = panel.dim_in_pixel();
                let radius = (0.04 / span * f64::from(px.saturating_sub(44))).max(1.0) as i32;
                let (y, z) = (r.wrist[1], r.wrist[2]);
                chart
                    .draw_series([
                        Circle::new((y, z), radius, RGBColor(0xbb, 0xbb, 0xbb).filled()),
                        Circle::new((y, z), radius, RGBColor(0x33, 0x33, 0x33)),
                    ])
                    .map_err(failed)?;
            }
        }
        let t_max = records
            .iter()
            .flat_map(|r| r.separation.iter().map(|p| p[0]))
            .filter(|t| t.is_finite())
            .fold(1.0f64, f64::max);
        let d_max = 0.6;
        let mut chart = ChartBuilder::on(&bottom)
            .caption("least true separation over time", ("sans-serif", 12))
            .margin(10)
            .x_label_area_size(28)
            .y_label_area_size(45)
            .build_cartesian_2d(0.0..t_max, 0.0..d_max)
            .map_err(failed)?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc("separation (m)")
            .draw()
            .map_err(failed)?;
        for sys in &systems {
            let c = colour(sys);
            let lines = records.iter().filter(|r| r.system == *sys).map(|r| {
                let pts: Vec<(f64, f64)> = r
                    .separation
                    .iter()
                    .filter(|p| finite(p))
                    .map(|p| (p[0], p[1].clamp(0.0, d_max)))
                    .collect();
                PathElement::new(pts, c.mix(0.6).stroke_width(1))
            });
            chart.draw_series(lines).map_err(failed)?;
        }
        root.present().map_err(failed)?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use hct_core::body::BodyModel;
    use hct_core::tree::{NodeStatus, PartOutcome, PartStatus, TreeEstimate};

    /// A leg the tree did not estimate moves with its estimated thigh, or with the torso
    /// when the thigh is absent too; its foot with it; estimated parts keep their own.
    #[test]
    fn an_absent_part_moves_with_its_nearest_estimated_ancestor() {
        let model = BodyModel::default();
        let state = BodyState::default();
        let pose = model.forward_kinematics(&state).unwrap();
        let outcome = |status| PartOutcome {
            status,
            rms: 0.0,
            points: 100,
            iterations: 3,
        };
        let mut parts = [outcome(PartStatus::Converged); Keypart::COUNT];
        parts[Keypart::LeftLowerLeg.index()] = outcome(PartStatus::Absent);
        parts[Keypart::RightUpperLeg.index()] = outcome(PartStatus::Absent);
        parts[Keypart::RightLowerLeg.index()] = outcome(PartStatus::Absent);
        let est = TreeEstimate {
            state,
            pose,
            nodes: [NodeStatus::Observed; Keypart::COUNT],
            parts,
            padding: [0.05; Keypart::COUNT],
            limits: Default::default(),
        };
        let cylinders = padded_cylinders(&est);
        let mut person = PersonEstimate {
            time: 0.0,
            parts: cylinders
                .iter()
                .enumerate()
                .map(|(i, (c, p))| PersonPart {
                    cylinder: *c,
                    padding: *p,
                    velocity: Some(Vector3::new(i as f64, 0.0, 0.0)),
                })
                .collect(),
        };
        move_absent_with_ancestors(&mut person, &est);
        let v = |i: usize| person.parts[i].velocity.unwrap().x;
        for (i, (_, part)) in est.pose.envelope().enumerate() {
            let want = match part {
                Keypart::LeftLowerLeg => Keypart::LeftUpperLeg.index() as f64,
                Keypart::RightUpperLeg | Keypart::RightLowerLeg => Keypart::Torso.index() as f64,
                _ => i as f64,
            };
            assert_eq!(v(i), want, "{part:?} (envelope part {i})");
        }
        // Two feet among the extremities moved with their legs.
        let moved = (Keypart::COUNT..person.parts.len())
            .filter(|&i| v(i) != i as f64)
            .count();
        assert_eq!(moved, 2);
    }
}
