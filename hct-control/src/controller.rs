//! One control cycle per camera frame: check the path ahead (and whether a detour is
//! outdated), replan from rest when stopped on a blocked path, monitor, execute.

use std::time::{Duration, Instant};

use hct_geom::shape::Capsule;
use hct_plan::{
    CertifiedMotion, CollisionWorld, JointState, KinematicLimits, MotionValidator, Obstacle,
    PlanStatus, Planner, Problem, SepticSmoother, StateValidator, TimeLimit, TrajectorySmoother,
    Validity,
};
use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{invalid, Result};
use crate::executor::{Executor, ScaleLimits, TimingFractions};
use crate::monitor::{Assessment, MonitorInput, SafetyMonitor};
use crate::person::PersonEstimate;
use crate::ssm::{SsmSettings, StopTime};

/// The arm's collision world with `obstacles` (robot base frame), set up as MoveIt's setup
/// assistant sets up a cell from its default pose `rest`: pairs of link envelopes that
/// overlap there are disabled (envelopes fatter than their links touch in every pose, the
/// JAKA's among them), and links resting on an obstacle there (a base on its pedestal) may
/// touch that obstacle. Errors on a bad `rest`.
///
/// The capsules decide, with no narrow phase behind them: against the JAKA's boxes
/// ([`CollisionWorld::with_geometry`]) certified motion steps by the few millimetres
/// between boxes the capsules overlap, and in the avoidance loop a replan ran out of its
/// 0.2 s in nearly every blocked cycle (300–1300 iterations; multi-active, 25 trials per
/// phase: 0 of 100 successes against 99 of 100 with the capsules).
pub fn world_at_rest(
    robot: hct_geom::robot::Robot,
    obstacles: Vec<Obstacle>,
    rest: &[f64],
) -> Result<CollisionWorld> {
    let mut robot = robot;
    let probe = CollisionWorld::new(robot.clone(), 0.01)?;
    let names: Vec<String> = robot.links().iter().map(|l| l.name.clone()).collect();
    let mut srdf = String::from("<robot name=\"cell\">");
    for (a, b, _) in probe.contacts(rest)? {
        if names.contains(&b) {
            srdf.push_str(&format!(
                "<disable_collisions link1=\"{a}\" link2=\"{b}\" reason=\"Default\"/>"
            ));
        }
    }
    srdf.push_str("</robot>");
    robot.apply_srdf(&srdf)?;
    let mut world = CollisionWorld::new(robot, 0.01)?;
    for o in obstacles {
        world.add_obstacle(o)?;
    }
    for (link, other, _) in world.contacts(rest)? {
        if let Some(o) = other
            .strip_prefix("obstacle ")
            .and_then(|n| n.parse::<usize>().ok())
        {
            world.allow_contact(&link, o)?;
        }
    }
    Ok(world)
}

/// Controller settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerSettings {
    /// The period the arm is commanded at, seconds.
    pub control_period: f64,
    /// The fractions of the limits a plan is timed within.
    pub timing: TimingFractions,
    /// The monitor's and the path check's ISO/TS 15066 terms.
    pub ssm: SsmSettings,
    /// A replan's time limit, seconds.
    pub planning_time: f64,
    /// Extra clearance a replanned path keeps from the grown person, metres.
    pub planning_clearance: f64,
    /// Trajectory time between the states checked on the path ahead, seconds.
    pub check_stride: f64,
    /// How fast a tracked part may drift from where its velocity takes it, m/s: the path
    /// check and a replan grow the predicted part by this times the time ahead (a held
    /// forearm may still move this fast).
    pub path_speed_floor: f64,
}

impl Default for ControllerSettings {
    fn default() -> Self {
        ControllerSettings {
            control_period: 0.01,
            timing: TimingFractions::default(),
            ssm: SsmSettings::default(),
            planning_time: 0.2,
            planning_clearance: 0.03,
            check_stride: 0.04,
            path_speed_floor: 0.2,
        }
    }
}

impl ControllerSettings {
    /// Errors naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        self.ssm.validate()?;
        for (name, v) in [
            ("control_period", self.control_period),
            ("planning_time", self.planning_time),
            ("check_stride", self.check_stride),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return invalid(name, format!("must be finite and > 0, got {v}"));
            }
        }
        for (name, v) in [
            ("planning_clearance", self.planning_clearance),
            ("path_speed_floor", self.path_speed_floor),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return invalid(name, format!("must be finite and >= 0, got {v}"));
            }
        }
        Ok(())
    }
}

/// What the arm is doing after a cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlStatus {
    /// Following its trajectory at the speed the monitor allows.
    Moving,
    /// Braking along the path: it is blocked within the arm's braking reach (or
    /// anywhere, with the arm stopped), or a detour is being left.
    Braking,
    /// Stopped with no free path to the goal yet, or waiting for the straight path to clear
    /// rather than taking a detour that costs more than the wait so far (retrying each cycle).
    Waiting,
    /// At the goal, at rest.
    Done,
    /// No goal set.
    Idle,
}

/// Milliseconds spent in each stage of a cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimes {
    /// The safety monitor.
    pub monitor_ms: f64,
    /// Checking the path ahead.
    pub check_ms: f64,
    /// Planning (0 when no plan was made).
    pub plan_ms: f64,
    /// Retiming.
    pub retime_ms: f64,
}

/// One cycle's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleReport {
    /// What the arm is doing now.
    pub status: ControlStatus,
    /// The monitor's verdict.
    pub assessment: Option<Assessment>,
    /// Whether the arm brakes to replan: the path blocked within the reaction and stopping
    /// time (anywhere, with the arm stopped), or an outdated detour left.
    pub blocked: bool,
    /// A plan made this cycle and how it ended (`None`: no planning call).
    pub plan: Option<PlanStatus>,
    /// Whether a new trajectory started this cycle (a straight one or a replanned one).
    pub new_trajectory: bool,
    /// The commanded states, one per control period, over the cycle.
    pub samples: Vec<JointState>,
    /// Stage timings.
    pub times: StageTimes,
}

/// The controller: a task goal, the trajectory towards it, and the stages that keep it
/// safe, generic over the planner `P`, the smoother `S` and the monitor `M`.
pub struct Controller<P: Planner, S: TrajectorySmoother, M: SafetyMonitor> {
    world: CollisionWorld,
    base: Isometry3<f64>,
    limits: KinematicLimits,
    planned_limits: KinematicLimits,
    scale: ScaleLimits,
    bounds: Vec<(f64, f64)>,
    /// The planner.
    pub planner: P,
    /// The smoother.
    pub smoother: S,
    /// The monitor.
    pub monitor: M,
    settings: ControllerSettings,
    goal: Option<Vec<f64>>,
    exec: Option<Executor>,
    state: JointState,
    replans: usize,
    /// How far ahead the person was predicted for the current plan (0: the person as now).
    plan_horizon: f64,
    /// How much each part could be grown for the current plan (empty: no cap).
    caps: Vec<f64>,
    /// Whether the current plan is the straight motion to the goal.
    direct: bool,
    /// Braking to leave an outdated detour.
    rerouting: bool,
    /// Seconds until a detour may be called outdated again (after a reroute that found
    /// the straight motion blocked where the arm stopped).
    reroute_cooldown: f64,
    /// A reroute found the straight motion blocked where the arm stopped: the next plan
    /// adopted starts the cooldown.
    reroute_failed: bool,
    /// Seconds the arm has stood without a trajectory since its last one (or goal).
    waited: f64,
    /// The detour planned during this wait with the least extra time over the straight
    /// motion, seconds, and its path: the arm waits for the straight motion to clear until
    /// it has waited that long ([`make_trajectory`](Self::make_trajectory)).
    best_detour: Option<(f64, Vec<Vec<f64>>)>,
    /// `waited` at which to plan again during a wait.
    replan_at: f64,
}

/// Seconds a plan made by a reroute that found the straight motion blocked is kept before
/// it may be called an outdated detour.
const REROUTE_COOLDOWN: f64 = 1.0;

/// Seconds of waiting between planner calls while the arm waits for the straight motion
/// (each may find a cheaper detour than the one kept).
const REPLAN_WHILE_WAITING: f64 = 0.5;

impl<P: Planner, S: TrajectorySmoother, M: SafetyMonitor> Controller<P, S, M> {
    /// A controller for the arm of `world` (its static obstacles in the robot's base frame),
    /// whose base is at `base` in the world, at rest at `start`, commanded within `limits`.
    /// Errors on bad settings or limits, or a start outside the joint limits.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        world: CollisionWorld,
        base: Isometry3<f64>,
        limits: KinematicLimits,
        start: &[f64],
        planner: P,
        smoother: S,
        monitor: M,
        settings: ControllerSettings,
    ) -> Result<Self> {
        settings.validate()?;
        let dof = world.robot().dof();
        limits.validate(dof)?;
        if start.len() != dof || !world.robot().within_limits(start) {
            return invalid(
                "start",
                "needs one finite value per joint within its limits",
            );
        }
        let scale = ScaleLimits::for_limits(&limits, &settings.timing)?;
        // Finite bounds also for a continuous joint (two turns either side of zero), which
        // `Problem::validate` accepts; a replan centres them on its start (`bounds_about`).
        let bounds = Problem::joint_bounds(world.robot());
        Ok(Controller {
            planned_limits: settings.timing.apply(&limits),
            world,
            base,
            limits,
            scale,
            bounds,
            planner,
            smoother,
            monitor,
            settings,
            goal: None,
            exec: None,
            state: JointState::at_rest(start),
            replans: 0,
            plan_horizon: 0.0,
            caps: Vec::new(),
            direct: false,
            rerouting: false,
            reroute_cooldown: 0.0,
            reroute_failed: false,
            waited: 0.0,
            best_detour: None,
            replan_at: 0.0,
        })
    }

    /// Sets the goal the arm works towards (a new task segment); the trajectory to it is
    /// made in the next cycle. Errors on a goal outside the joint limits.
    pub fn set_goal(&mut self, goal: &[f64]) -> Result<()> {
        if goal.len() != self.state.position.len() || !self.world.robot().within_limits(goal) {
            return invalid("goal", "needs one finite value per joint within its limits");
        }
        self.goal = Some(goal.to_vec());
        if self.exec.as_ref().is_some_and(Executor::stopped) {
            self.exec = None;
        }
        self.rerouting = false;
        self.reroute_cooldown = 0.0;
        self.reroute_failed = false;
        self.end_wait();
        Ok(())
    }

    /// The arm's current state.
    pub fn state(&self) -> &JointState {
        &self.state
    }

    /// The commanded limits.
    pub fn limits(&self) -> &KinematicLimits {
        &self.limits
    }

    /// The bounds of a replan from `start`: the joints' limits, and a continuous joint's
    /// side without a limit two turns from where it is (not from zero: an arm that has
    /// wound its joint past two turns still plans).
    fn bounds_about(&self, start: &[f64]) -> Vec<(f64, f64)> {
        let turns = 2.0 * std::f64::consts::TAU;
        self.world
            .robot()
            .active_joints()
            .zip(&self.bounds)
            .zip(start)
            .map(|((j, &(lo, hi)), &q)| {
                (
                    if j.limits.lower.is_finite() {
                        lo
                    } else {
                        q - turns
                    },
                    if j.limits.upper.is_finite() {
                        hi
                    } else {
                        q + turns
                    },
                )
            })
            .collect()
    }

    /// Planning calls made so far.
    pub fn replans(&self) -> usize {
        self.replans
    }

    /// The settings.
    pub fn settings(&self) -> &ControllerSettings {
        &self.settings
    }

    /// The static world (robot and obstacles, robot base frame).
    pub fn world(&self) -> &CollisionWorld {
        &self.world
    }

    /// The time to stop from full speed (`T_s` of the monitor).
    pub fn full_stop_time(&self) -> f64 {
        self.scale.stop_time(1.0)
    }

    /// `T_s` by the speed scale: how the monitor's stopping time follows the arm's speed
    /// (the current trajectory's own scale limits, [`ScaleLimits::for_trajectory`]; the
    /// general ones without a trajectory).
    pub fn stop_model(&self) -> StopTime {
        StopTime::Braking(
            self.exec
                .as_ref()
                .map_or(self.scale, Executor::scale_limits),
        )
    }

    /// The speed scale the arm moves at now (0 without a trajectory).
    pub fn speed_scale(&self) -> f64 {
        self.exec.as_ref().map_or(0.0, Executor::sigma)
    }

    /// Whether the arm is at its goal and at rest.
    pub fn done(&self) -> bool {
        self.goal.as_ref().is_some_and(|g| {
            self.exec.as_ref().is_none_or(Executor::finished)
                && g.iter()
                    .zip(&self.state.position)
                    .all(|(a, b)| (a - b).abs() < 1e-6)
        })
    }

    /// Where the arm plans to be `ahead` seconds from now at full speed (the gaze
    /// scheduler's forecast of the arm).
    pub fn planned_at(&self, ahead: f64) -> Vec<f64> {
        match &self.exec {
            Some(e) => e.planned_at(ahead),
            None => self.state.position.clone(),
        }
    }

    /// The arm's link envelopes in the world at `q`, unpadded.
    pub fn links_at(&self, q: &[f64]) -> Result<Vec<Capsule>> {
        Ok(self
            .world
            .robot()
            .world_envelopes(q, 0.0)?
            .into_iter()
            .map(|(_, c)| c.transformed(&self.base))
            .collect())
    }

    /// The velocities of every link's axis ends at the planned speed at a few times over the
    /// next `window` seconds (finite differences of the forward kinematics), m/s; `now` are
    /// the envelopes at the current state, the plan's first sample.
    fn link_velocities(
        &self,
        e: &Executor,
        window: f64,
        now: &[Capsule],
    ) -> Result<Vec<Vec<[Vector3<f64>; 2]>>> {
        let h = 1e-3;
        e.planned_motion(window, 4)
            .into_iter()
            .enumerate()
            .map(|(k, (q, qd))| {
                let a = if k == 0 {
                    now.to_vec()
                } else {
                    self.links_at(&q)?
                };
                let q2: Vec<f64> = q.iter().zip(&qd).map(|(x, v)| x + v * h).collect();
                let b = self.links_at(&q2)?;
                Ok(a.iter()
                    .zip(&b)
                    .map(|(x, y)| [(y.a - x.a) / h, (y.b - x.b) / h])
                    .collect())
            })
            .collect()
    }

    /// How far along its path (trajectory time) the arm playing `e` can still get if the
    /// next check, `period` seconds from now, brakes it: the reaction time (at least the
    /// period) at full scale, the time to cancel a ramp's rate (`s₁/s₂`), and the stopping
    /// distance from full scale under `e`'s own scale limits
    /// ([`ScaleLimits::stop_distance`]). A state on the path farther ahead cannot be
    /// reached before a later check brakes: the path check brakes only for a blockage
    /// within this reach. (The person is still predicted over the whole reaction and
    /// stopping time, [`horizon`](Self::horizon).)
    fn braking_reach(&self, e: &Executor, period: f64) -> f64 {
        let l = e.scale_limits();
        self.settings.ssm.reaction_time.max(period) + l.rate / l.accel + l.stop_distance(1.0)
    }

    /// The reaction and stopping time at full speed (the general scale limits): how far
    /// ahead the person is predicted.
    fn horizon(&self) -> f64 {
        self.settings.ssm.reaction_time + self.full_stop_time()
    }

    /// Where part `i` is predicted `ahead` seconds from now and how much it is grown
    /// there: a tracked part moved on at its velocity and grown by what the path floor
    /// allows it to deviate (a held forearm may still move that fast), an untracked one
    /// grown at ISO 13855's speed; both grown by `C` and `Z_r`. `ahead` is clamped to the
    /// reaction and stopping time (later, the monitor will have seen the part again).
    fn predicted(&self, person: &PersonEstimate, i: usize, ahead: f64) -> (Vector3<f64>, f64) {
        let s = &self.settings.ssm;
        let t = ahead.clamp(0.0, self.horizon());
        let fixed = s.intrusion + s.robot_uncertainty;
        match person.parts[i].velocity {
            Some(v) => (v * t, self.settings.path_speed_floor * t + fixed),
            None => (Vector3::zeros(), s.human_speed * t + fixed),
        }
    }

    /// The times in `[0, ahead]` at which part `i` is put into the planning world: enough
    /// that consecutive predictions overlap (at most 12 steps: a part faster than about 24
    /// of its own reaches over the horizon is sampled more sparsely); one (the latest) for a part that does not
    /// move.
    fn prediction_times(&self, person: &PersonEstimate, i: usize, ahead: f64) -> Vec<f64> {
        let ahead = ahead.clamp(0.0, self.horizon());
        let p = &person.parts[i];
        let travel = p.velocity.map_or(0.0, |v| v.norm()) * ahead;
        if travel == 0.0 {
            return vec![ahead];
        }
        let reach = (p.cylinder.radius + p.padding).max(0.02);
        let steps = ((2.0 * travel / reach).ceil() as usize).clamp(1, 12);
        (0..=steps)
            .map(|k| ahead * k as f64 / steps as f64)
            .collect()
    }

    /// The first trajectory time ahead at which the path comes within the person's
    /// margins (`None`: free). A state `t` ahead is checked against each part as predicted
    /// at the planning world's time nearest `t` (so a fresh plan passes), grown by at most
    /// the cap its plan kept from that part.
    fn path_blocked(&self, exec: &Executor, person: &PersonEstimate) -> Result<Option<f64>> {
        if person.parts.is_empty() {
            return Ok(None);
        }
        let times: Vec<Vec<f64>> = (0..person.parts.len())
            .map(|i| self.prediction_times(person, i, self.plan_horizon))
            .collect();
        for (ahead, q) in exec.remaining(self.settings.check_stride) {
            let links = self.links_at(&q)?;
            for (i, ts) in times.iter().enumerate() {
                let t = ts
                    .iter()
                    .copied()
                    .min_by(|a, b| (a - ahead).abs().total_cmp(&(b - ahead).abs()))
                    .unwrap_or(0.0);
                let (shift, grow) = self.predicted(person, i, t);
                let cap = self
                    .caps
                    .get(i)
                    .map_or(f64::INFINITY, |c| c - self.settings.planning_clearance);
                if !person.part_clear_of(i, &links, &shift, grow.min(cap)) {
                    return Ok(Some(ahead));
                }
            }
        }
        Ok(None)
    }

    /// The static world plus the person as predicted over the next `ahead` seconds (each
    /// part at `prediction_times`), each grown by the
    /// prediction's margin and the planning clearance, at most by `caps[i]`, in the robot's
    /// base frame.
    pub fn world_with_person(
        &self,
        person: &PersonEstimate,
        ahead: f64,
        caps: &[f64],
    ) -> Result<CollisionWorld> {
        let mut w = self.world.clone();
        let inv = self.base.inverse();
        for (i, c) in person.capsules().into_iter().enumerate() {
            let cap = caps.get(i).copied().unwrap_or(f64::INFINITY);
            for t in self.prediction_times(person, i, ahead) {
                let (shift, grow) = self.predicted(person, i, t);
                let moved = Capsule {
                    a: c.a + shift,
                    b: c.b + shift,
                    radius: (c.radius + (grow + self.settings.planning_clearance).min(cap))
                        .max(0.0),
                }
                .transformed(&inv);
                w.add_obstacle(Obstacle::Capsule(moved))?;
            }
        }
        Ok(w)
    }

    /// How much each part may be grown for a plan that starts (or ends) at `q`: a little
    /// less than the clearance of the arm at `q` from the part's padded capsule, less the
    /// world's padding of the arm's envelopes (a plan may not take the arm closer to a part
    /// than it is, nor need to keep farther away than it can). Negative where the capsule,
    /// which reaches past a short cylinder's ends, already covers the arm (a held hand's):
    /// that capsule is shrunk, at most to nothing; the monitor keeps measuring the cylinder.
    fn clearance_caps(&self, person: &PersonEstimate, q: &[f64]) -> Result<Vec<f64>> {
        let links = self.links_at(q)?;
        let padding = self.world.padding();
        Ok(person
            .capsules()
            .iter()
            .map(|c| {
                let d = links
                    .iter()
                    .map(|l| l.distance(c))
                    .fold(f64::INFINITY, f64::min);
                (d - padding - 0.005).max(-c.radius)
            })
            .collect())
    }

    /// The world a plan from `start` to `goal` is made in, with the prediction horizon and
    /// the caps it used: the person as predicted over the reaction and stopping time; when
    /// `start` or `goal` is inside that (the person came close to the stopped arm, or holds
    /// a hand near the goal), the person as now, no part grown past the clearance `start`
    /// has from it, nor past the clearance `goal` has from its padded surface (never
    /// shrunk for the goal: a goal inside a padded part stays invalid). The monitor keeps
    /// the speed safe wherever the plan runs inside a part's grown margin.
    fn planning_world(
        &self,
        person: &PersonEstimate,
        start: &[f64],
        goal: &[f64],
    ) -> Result<(CollisionWorld, f64, Vec<f64>)> {
        let world = self.world_with_person(person, self.horizon(), &[])?;
        if world.is_valid(start) && world.is_valid(goal) {
            return Ok((world, self.horizon(), Vec::new()));
        }
        let at_goal = self.clearance_caps(person, goal)?;
        let caps: Vec<f64> = self
            .clearance_caps(person, start)?
            .into_iter()
            .zip(at_goal)
            .map(|(s, g)| s.min(g.max(0.0)))
            .collect();
        Ok((self.world_with_person(person, 0.0, &caps)?, 0.0, caps))
    }

    /// Forgets the wait (a trajectory was adopted, or a new goal set).
    fn end_wait(&mut self) {
        self.waited = 0.0;
        self.best_detour = None;
        self.replan_at = 0.0;
    }

    /// A trajectory from the current state (at rest) to the goal: the straight segment when
    /// it is free of the grown person, else a detour; `None` when neither is, or while
    /// waiting for the straight segment is still the better bet. A person's forearm across
    /// the path is usually withdrawn again, and a detour around it (RRT-Connect's,
    /// shortcut) often takes seconds longer than the straight motion; waiting is a rent
    /// paid by the cycle, the detour a price paid once, so the arm waits until it has waited
    /// as long as the best detour's extra time over the straight motion (its planned
    /// duration against the straight septic segment's), then takes that detour — the
    /// ski-rental rule, which for a fixed price never pays more than twice the better of
    /// waiting for the person and detouring at once. The planner runs on the first
    /// blocked cycle and again every `REPLAN_WHILE_WAITING` seconds of waiting, the detour
    /// with the least extra time kept (re-checked against the person as now before it is
    /// taken; dropped if blocked).
    fn make_trajectory(
        &mut self,
        goal: &[f64],
        person: &PersonEstimate,
        times: &mut StageTimes,
        plan: &mut Option<PlanStatus>,
    ) -> Result<Option<Executor>> {
        let start = self.state.position.clone();
        let (world, horizon, caps) = self.planning_world(person, &start, goal)?;
        let motion = CertifiedMotion::new(&world);
        let t0 = Instant::now();
        let mut from_kept = false;
        let path = if world.is_valid(&start) && motion.is_valid_motion(&start, goal) {
            vec![start.clone(), goal.to_vec()]
        } else if let Some(kept) = self.kept_detour(&start, &world, &motion) {
            from_kept = true;
            kept
        } else {
            if self.best_detour.is_some() && self.waited < self.replan_at {
                return Ok(None);
            }
            let problem = Problem {
                bounds: self.bounds_about(&start),
                start: start.clone(),
                goals: vec![goal.to_vec()],
            };
            let validity = Validity {
                state: &world,
                motion: &motion,
            };
            let stop = TimeLimit(Duration::from_secs_f64(self.settings.planning_time));
            let r = self.planner.solve(&problem, &validity, &stop)?;
            self.replans += 1;
            *plan = Some(r.status);
            times.plan_ms += 1e3 * t0.elapsed().as_secs_f64();
            if !r.status.is_solved() {
                log::debug!(
                    target: "hct_control",
                    "replan {}: {:?} after {:.1} ms; the arm holds its stop",
                    self.replans,
                    r.status,
                    1e3 * t0.elapsed().as_secs_f64()
                );
                return Ok(None);
            }
            r.path
        };
        let t1 = Instant::now();
        let r = self.smoother.retime(
            &path,
            &JointState::at_rest(&start),
            &self.planned_limits,
            self.settings.control_period,
            &world,
        )?;
        times.retime_ms += 1e3 * t1.elapsed().as_secs_f64();
        if !r.status.is_executable() {
            log::debug!(
                target: "hct_control",
                "the retimed path is not executable ({:?}); the arm holds its stop",
                r.status
            );
            return Ok(None);
        }
        if path.len() > 2 && !from_kept {
            let straight = SepticSmoother::segment_duration(&start, goal, &self.planned_limits);
            let extra = r.trajectory.duration - straight;
            if self.best_detour.as_ref().is_none_or(|(e, _)| extra < *e) {
                self.best_detour = Some((extra, path.clone()));
            }
            let least = self.best_detour.as_ref().map_or(extra, |(e, _)| *e);
            if self.waited < least {
                self.replan_at = self.waited + REPLAN_WHILE_WAITING;
                return Ok(None);
            }
            if extra > least {
                // The kept detour is the better one; take it next cycle if it still holds.
                return Ok(None);
            }
        }
        self.plan_horizon = horizon;
        self.caps = caps;
        self.direct = path.len() == 2;
        let scale = ScaleLimits::for_trajectory(&r.trajectory, &self.limits, self.scale);
        Ok(Some(Executor::new(r.trajectory, scale)?))
    }

    /// The kept detour's path once the wait has paid for it, if it starts where the arm
    /// stands and is still free of the person as now (every waypoint valid, every segment
    /// certified); a blocked one is dropped.
    fn kept_detour(
        &mut self,
        start: &[f64],
        world: &CollisionWorld,
        motion: &CertifiedMotion<'_>,
    ) -> Option<Vec<Vec<f64>>> {
        let (extra, path) = self.best_detour.as_ref()?;
        if self.waited < *extra {
            return None;
        }
        let here = path
            .first()
            .is_some_and(|q| q.iter().zip(start).all(|(a, b)| (a - b).abs() <= 1e-9));
        let free = here
            && path.iter().all(|q| world.is_valid(q))
            && path
                .windows(2)
                .all(|w| motion.is_valid_motion(&w[0], &w[1]));
        if free {
            Some(path.clone())
        } else {
            self.best_detour = None;
            None
        }
    }

    /// Whether the current trajectory is a detour that the straight motion to `goal` now
    /// beats: free of the person (as predicted over the reaction and stopping time) from
    /// where the arm would stop braking now (the executor's own braking, simulated), and
    /// shorter, with the stop, than what remains by a fifth of a second at least.
    fn detour_outdated(&mut self, goal: &[f64], person: &PersonEstimate) -> Result<bool> {
        let Some(e) = &self.exec else {
            return Ok(false);
        };
        let remaining = e.trajectory().duration - e.tau();
        let full_stop = self.full_stop_time();
        if self.direct || e.finished() || remaining < 2.0 * full_stop || self.reroute_cooldown > 0.0
        {
            return Ok(false);
        }
        let (q, stop) = e.stop_point(self.settings.control_period);
        let (world, _, _) = self.planning_world(person, &q, goal)?;
        if !(world.is_valid(&q) && CertifiedMotion::new(&world).is_valid_motion(&q, goal)) {
            return Ok(false);
        }
        let r = self.smoother.retime(
            &[q.clone(), goal.to_vec()],
            &JointState::at_rest(&q),
            &self.planned_limits,
            self.settings.control_period,
            &world,
        )?;
        Ok(r.status.is_executable() && r.trajectory.duration + stop < remaining - 0.2)
    }

    /// One cycle: the person as sensed at this frame, then `duration` seconds of commanded
    /// motion at the control period. Errors on a malformed estimate or a stage's error.
    pub fn cycle(&mut self, person: &PersonEstimate, duration: f64) -> Result<CycleReport> {
        person.validate()?;
        if !(duration.is_finite() && duration >= 0.0) {
            return invalid("duration", "must be finite and >= 0");
        }
        let mut times = StageTimes::default();
        let mut plan = None;
        let mut new_trajectory = false;
        let Some(goal) = self.goal.clone() else {
            return Ok(CycleReport {
                status: ControlStatus::Idle,
                assessment: None,
                blocked: false,
                plan,
                new_trajectory,
                samples: Vec::new(),
                times,
            });
        };
        // The path ahead against where the person can get before the arm could stop.
        let t0 = Instant::now();
        // Blocked within the arm's braking reach (what it can still cover before the next
        // check could brake it): brake now. Blocked farther ahead: go on (the check repeats
        // every cycle, the monitor keeps the speed safe), so a blockage that clears, or a
        // jittery estimate, costs nothing — unless the arm stands still already (the
        // monitor holds it), when it replans.
        let mut blocked = match &self.exec {
            Some(e) if !e.finished() => self.path_blocked(e, person)?.is_some_and(|t| {
                t <= self.braking_reach(e, duration) + self.settings.check_stride || e.stopped()
            }),
            _ => false,
        };
        // On a detour the person no longer forces: brake and go straight.
        if !blocked && !self.rerouting && self.detour_outdated(&goal, person)? {
            self.rerouting = true;
        }
        blocked |= self.rerouting;
        times.check_ms = 1e3 * t0.elapsed().as_secs_f64();
        // Stopped on a blocked path, or without a trajectory: (re)plan from rest.
        let at_goal = self.done();
        let needs_plan = !at_goal
            && match &self.exec {
                None => true,
                Some(e) => blocked && e.stopped(),
            };
        self.reroute_cooldown = (self.reroute_cooldown - duration).max(0.0);
        if needs_plan {
            let made = self.make_trajectory(&goal, person, &mut times, &mut plan)?;
            // A reroute that did not find the straight motion free where the arm stopped
            // (the person moved in, or the estimate changed): the next plan adopted (now,
            // or after a wait) is kept for a while before it may be called outdated, so
            // the arm does not brake to reroute again and again.
            if self.rerouting && !(made.is_some() && self.direct) {
                self.reroute_failed = true;
            }
            if made.is_some() {
                if std::mem::take(&mut self.reroute_failed) {
                    self.reroute_cooldown = REROUTE_COOLDOWN;
                }
                self.end_wait();
            } else {
                self.waited += duration;
            }
            match made {
                Some(e) => {
                    self.exec = Some(e);
                    blocked = false;
                    new_trajectory = true;
                }
                None => {
                    if self.exec.as_ref().is_some_and(Executor::stopped) {
                        self.exec = None;
                    }
                }
            }
            self.rerouting = false;
        }
        // The monitor's speed scale at the current state.
        let t2 = Instant::now();
        let assessment = match &self.exec {
            Some(e) => {
                let links = self.links_at(&self.state.position)?;
                let link_velocities = self.link_velocities(e, self.horizon(), &links)?;
                // The fastest point of the arm over the window: a link's point velocities
                // are affine along it, so its ends bound them.
                let arm_speed = link_velocities
                    .iter()
                    .flatten()
                    .map(|[va, vb]| va.norm().max(vb.norm()))
                    .fold(0.0, f64::max);
                Some(self.monitor.assess(&MonitorInput {
                    links: &links,
                    arm_speed,
                    link_velocities: &link_velocities,
                    stop_time: self.stop_model(),
                    person,
                })?)
            }
            None => None,
        };
        times.monitor_ms = 1e3 * t2.elapsed().as_secs_f64();
        let target = if blocked {
            0.0
        } else {
            assessment.map_or(0.0, |a| a.speed_scale)
        };
        // A trajectory that starts this cycle starts at the allowed scale (not at 1, from
        // which it would take the ramp's time to come down while the monitor holds it).
        if new_trajectory {
            if let Some(e) = &mut self.exec {
                e.start_at(target);
            }
        }
        // Execute.
        let n = (duration / self.settings.control_period).round() as usize;
        let mut samples = Vec::with_capacity(n);
        for _ in 0..n {
            match &mut self.exec {
                Some(e) => {
                    self.state = e.tick(self.settings.control_period, target).clone();
                }
                None => {
                    self.state = JointState::at_rest(&self.state.position);
                }
            }
            samples.push(self.state.clone());
        }
        let status = if self.done() {
            ControlStatus::Done
        } else if self.exec.is_none() {
            ControlStatus::Waiting
        } else if blocked {
            ControlStatus::Braking
        } else {
            ControlStatus::Moving
        };
        Ok(CycleReport {
            status,
            assessment,
            blocked,
            plan,
            new_trajectory,
            samples,
            times,
        })
    }
}
