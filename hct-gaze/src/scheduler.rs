//! Gaze schedulers: where each camera looks next.
//!
//! The paper's section 5.1 chooses the cameras' trajectory `τ` maximising
//! `Σ_{m=0}^{M} γ^m ln(1 − p̂^{m|m+1})`. [`RecedingHorizon`] does that over `M` cycles of
//! all cameras jointly: each camera gets a few candidate gaze targets (hold, the riskiest
//! keyparts, the body, the arm's tool), a beam search over target sequences simulates the
//! mounts with their speed and acceleration limits ([`PanTiltMount::step`]), predicts
//! which keyparts each camera would see (field of view; occlusion by the arm along its
//! planned motion and by the other keyparts), shrinks the σ of what it would see, and scores
//! the sequence; the first step of the best sequence is executed and the search is redone
//! every cycle. [`GreedyGaze`] is the one-step special case, [`FixedGaze`] never moves,
//! [`TorsoGaze`] (the baseline) always looks at the torso.

use nalgebra::Point3;

use hct_core::body::Keypart;
use hct_core::camera::{Camera, Intrinsics};
use hct_core::geometry::{segment_segment_distance, Capsule};
use hct_core::mount::{PanTiltMount, PanTiltState};

use crate::belief::HumanBelief;
use crate::error::{GazeError, Result};
use crate::risk::{interval_distances, part_collision_probability, ArmForecast};

/// What a scheduler sees each cycle.
pub struct GazeInput<'a> {
    /// Now (the time of the last frame), seconds.
    pub time: f64,
    /// Cycle period (one frame), seconds.
    pub dt: f64,
    /// The mounts.
    pub mounts: &'a [PanTiltMount],
    /// Their current servo states.
    pub states: &'a [PanTiltState],
    /// The cameras' intrinsics.
    pub intrinsics: &'a [Intrinsics],
    /// The human belief, updated with the last frame.
    pub belief: &'a HumanBelief,
    /// The arm's planned motion.
    pub arm: &'a dyn ArmForecast,
}

/// A scheduler's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct GazeDecision {
    /// Per camera, the `(pan, tilt)` target for the next cycle (`None`: hold).
    pub commands: Vec<Option<(f64, f64)>>,
    /// The chosen sequence's objective `Σ_{m=0}^{M} γ^m ln(1 − p̂^{m|m+1})` (≤ 0; 0 is
    /// safe).
    pub objective: f64,
    /// The heuristic value to go beyond the horizon that ranked it (≥ 0): what the cameras'
    /// targets would show once reached, discounted by the cycles that takes (its risk and,
    /// with [`HorizonSettings::information_weight`], its information). Without it a
    /// turn longer than `M` cycles scores like holding still.
    pub value_to_go: f64,
    /// The chosen sequence's information term `−λ Σ_{m=1}^{M} γ^m Σ_j ln σ_j^m` (0 with
    /// `λ = 0`); the beam is ranked by `objective + information + value_to_go`.
    pub information: f64,
    /// The chosen targets per step and camera (the plan beyond the first step).
    pub plan: Vec<Vec<(f64, f64)>>,
}

/// Decides where the cameras look next.
pub trait GazeScheduler {
    /// Name in reports.
    fn name(&self) -> &str;
    /// One decision.
    fn decide(&mut self, input: &GazeInput<'_>) -> Result<GazeDecision>;
}

/// Never moves (the paper's fixed systems).
#[derive(Debug, Clone, Copy, Default)]
pub struct FixedGaze;

impl GazeScheduler for FixedGaze {
    fn name(&self) -> &str {
        "fixed"
    }
    fn decide(&mut self, input: &GazeInput<'_>) -> Result<GazeDecision> {
        Ok(GazeDecision {
            commands: vec![None; input.mounts.len()],
            objective: f64::NAN,
            value_to_go: 0.0,
            information: 0.0,
            plan: Vec::new(),
        })
    }
}

/// The simple baseline (issue 16): every camera points at the belief's torso centre, the
/// middle of its mean capsule, whatever the arm does — what a user writes first. Until the
/// torso has been seen the belief's mean is the workspace centre, so the cameras look
/// there. A target outside a mount's limits is clamped into them.
#[derive(Debug, Clone, Copy, Default)]
pub struct TorsoGaze;

impl GazeScheduler for TorsoGaze {
    fn name(&self) -> &str {
        "torso"
    }
    fn decide(&mut self, input: &GazeInput<'_>) -> Result<GazeDecision> {
        let torso = &input.belief.part(Keypart::Torso).capsule;
        let centre = nalgebra::center(&torso.a, &torso.b);
        let commands = input
            .mounts
            .iter()
            .map(|m| {
                (!m.is_fixed())
                    .then(|| m.aim_at(&centre).ok().map(|(a, _)| a))
                    .flatten()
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

/// Which keyparts a camera would see.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ViewModel {
    /// A keypart's centre must project at least this far inside the image, pixels.
    pub margin: f64,
    /// Depth range of the sensor, metres.
    pub depth_range: (f64, f64),
}

impl Default for ViewModel {
    fn default() -> Self {
        ViewModel {
            margin: 20.0,
            depth_range: (0.3, 6.0),
        }
    }
}

/// Settings of [`RecedingHorizon`]. Loads from a file: a field left out takes its default,
/// an unknown one is an error.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HorizonSettings {
    /// Steps `M` after the current one.
    pub horizon: usize,
    /// Decay `γ ∈ (0, 1)`.
    pub gamma: f64,
    /// Beam width.
    pub beam: usize,
    /// Riskiest keyparts offered as gaze targets per camera.
    pub risky_targets: usize,
    /// Arm samples per interval for the distances.
    pub arm_samples: usize,
    /// Sub-steps of the servo simulation per cycle in the prediction.
    pub servo_substeps: usize,
    /// Visibility model.
    pub view: ViewModel,
    /// Cost per radian of a candidate target's distance from where the camera points now
    /// (objective units): among near-equal sequences it prefers the calmer one, so the
    /// cameras do not hunt between targets of the same value.
    pub switch_cost: f64,
    /// Extension (issue 16): weight `λ` of the belief's information in the objective.
    /// Each step adds `−λ Σ_j ln σ_j` (the negative entropy of every keypart's isotropic
    /// Gaussian, up to constants) beside the paper's `ln(1 − p̂)`, so seeing a keypart is
    /// worth `λ ln(σ_before / σ_after)` whatever its risk, and a part nobody looks at loses
    /// value as its σ grows. 0 is the paper's objective.
    pub information_weight: f64,
    /// Extension (issue 16): the most uncertain keyparts (largest σ) offered as gaze targets
    /// per camera, beside the riskiest.
    pub uncertain_targets: usize,
    /// Extension (issue 16): the most joint candidate combinations expanded per beam node
    /// and step. Up to this many (two or three cameras of ~8 candidates) every combination
    /// is scored, as the paper's search does; beyond it (four cameras: ~4096) each node's
    /// cameras are chosen by coordinate ascent (two sweeps, each camera's best candidate
    /// with the others held, from every camera continuing its last target) and the node's
    /// children are that optimum and every one-camera change of it. Exact for an
    /// objective that adds over cameras; the cameras interact only through "seen by any".
    pub max_joint_combinations: usize,
}

impl Default for HorizonSettings {
    fn default() -> Self {
        HorizonSettings {
            horizon: 5,
            gamma: 0.9,
            beam: 8,
            risky_targets: 3,
            arm_samples: 3,
            servo_substeps: 10,
            view: ViewModel::default(),
            switch_cost: 0.01,
            information_weight: 0.1,
            uncertain_targets: 2,
            max_joint_combinations: 512,
        }
    }
}

impl HorizonSettings {
    /// Errors on `γ ∉ (0, 1)`, a zero beam, or fewer than 2 arm samples.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, reason: &str| {
            Err(GazeError::InvalidSetting {
                name,
                reason: reason.to_owned(),
            })
        };
        if !(self.gamma > 0.0 && self.gamma < 1.0) {
            return bad("gamma", "must lie in (0, 1)");
        }
        if self.beam == 0 {
            return bad("beam", "must be at least 1");
        }
        if self.max_joint_combinations == 0 {
            return bad("max_joint_combinations", "must be at least 1");
        }
        if self.arm_samples < 2 {
            return bad("arm_samples", "needs both ends of an interval");
        }
        if !(self.switch_cost.is_finite() && self.switch_cost >= 0.0) {
            return bad("switch_cost", "must be finite and >= 0");
        }
        if !(self.information_weight.is_finite() && self.information_weight >= 0.0) {
            return bad("information_weight", "must be finite and >= 0");
        }
        if self.servo_substeps == 0 {
            return bad("servo_substeps", "must be at least 1");
        }
        let (lo, hi) = self.view.depth_range;
        if !(self.view.margin >= 0.0 && lo >= 0.0 && lo < hi) {
            return bad("view", "margin >= 0 and 0 <= near < far");
        }
        Ok(())
    }
}

/// The receding-horizon scheduler of the paper's section 5.1.
#[derive(Debug, Clone)]
pub struct RecedingHorizon {
    settings: HorizonSettings,
    name: String,
}

/// The one-step scheduler: [`RecedingHorizon`] with `M = 0` and a beam of 1.
#[derive(Debug, Clone)]
pub struct GreedyGaze(RecedingHorizon);

impl GreedyGaze {
    /// A greedy scheduler with `settings`' view model and candidates.
    pub fn new(settings: HorizonSettings) -> Result<Self> {
        let mut r = RecedingHorizon::new(HorizonSettings {
            horizon: 0,
            beam: 1,
            ..settings
        })?;
        r.name = "greedy".into();
        Ok(GreedyGaze(r))
    }
}

impl GazeScheduler for GreedyGaze {
    fn name(&self) -> &str {
        &self.0.name
    }
    fn decide(&mut self, input: &GazeInput<'_>) -> Result<GazeDecision> {
        self.0.decide(input)
    }
}

#[derive(Debug, Clone)]
struct Node {
    states: Vec<PanTiltState>,
    sigma: [f64; Keypart::COUNT],
    objective: f64,
    /// `−λ Σ_m γ^m Σ_j ln σ_j^m` so far (ranks the beam beside the objective).
    information: f64,
    to_go: f64,
    plan: Vec<Vec<(f64, f64)>>,
}

impl RecedingHorizon {
    /// A scheduler; errors on invalid settings.
    pub fn new(settings: HorizonSettings) -> Result<Self> {
        settings.validate()?;
        Ok(RecedingHorizon {
            settings,
            name: "receding-horizon".into(),
        })
    }

    /// The settings.
    pub fn settings(&self) -> &HorizonSettings {
        &self.settings
    }
}

/// Whether the segment from `eye` to `target` passes through `cap`.
fn blocks(eye: &Point3<f64>, target: &Point3<f64>, cap: &Capsule) -> bool {
    segment_segment_distance(eye, target, &cap.a, &cap.b) < cap.radius
}

fn adjacent(a: Keypart, b: Keypart) -> bool {
    a == b || a.parent() == Some(b) || b.parent() == Some(a)
}

/// Whether `camera` sees `p` inside its image (with `margin`) and depth range.
fn in_view(camera: &Camera, p: &Point3<f64>, view: &ViewModel) -> bool {
    let c = camera.world_to_camera(p);
    if c.z < view.depth_range.0 || c.z > view.depth_range.1 {
        return false;
    }
    let k = camera.intrinsics();
    let u = k.fx * c.x / c.z + k.cx;
    let v = k.fy * c.y / c.z + k.cy;
    u >= view.margin
        && v >= view.margin
        && u <= k.width as f64 - 1.0 - view.margin
        && v <= k.height as f64 - 1.0 - view.margin
}

impl GazeScheduler for RecedingHorizon {
    fn name(&self) -> &str {
        &self.name
    }

    fn decide(&mut self, input: &GazeInput<'_>) -> Result<GazeDecision> {
        let n = input.mounts.len();
        if input.states.len() != n || input.intrinsics.len() != n {
            return Err(GazeError::DimensionMismatch {
                what: "mounts, states and intrinsics",
                expected: n,
                got: input.states.len().min(input.intrinsics.len()),
            });
        }
        if !(input.dt.is_finite() && input.dt > 0.0 && input.time.is_finite()) {
            return Err(GazeError::NonFinite {
                what: "time or cycle period",
            });
        }
        let s = &self.settings;
        let m_steps = s.horizon;
        let belief = input.belief;
        let bs = belief.settings();
        // Distances per interval m = 0..=M, independent of where the cameras look.
        let dist = interval_distances(
            belief,
            input.arm,
            input.time,
            input.dt,
            m_steps,
            s.arm_samples,
        );
        // The keyparts' means at step m (moved on at their velocities while they coast).
        let centres_at = |m: usize| -> Vec<Point3<f64>> {
            Keypart::ALL
                .iter()
                .map(|&part| {
                    let c = belief.capsule_at(part, input.time + input.dt * m as f64);
                    nalgebra::center(&c.a, &c.b)
                })
                .collect()
        };
        // Targets aim where the keyparts will be half way through the horizon; each step
        // sees them where they will be then.
        let centres = centres_at(m_steps.div_ceil(2));
        let step_centres: Vec<Vec<Point3<f64>>> = (1..=m_steps.max(1)).map(centres_at).collect();
        // Occlusion per camera, step and keypart, from the mount's centre (the optical
        // offset is centimetres): the arm at the step's time, the other keyparts' means.
        let occluded: Vec<Vec<[bool; Keypart::COUNT]>> = input
            .mounts
            .iter()
            .map(|mount| {
                let eye = Point3::from(mount.base().translation.vector);
                (1..=m_steps.max(1))
                    .map(|m| {
                        let t = input.time + input.dt * m as f64;
                        let arm = input.arm.envelopes(t);
                        let at_m = &step_centres[m - 1];
                        std::array::from_fn(|j| {
                            let part = Keypart::ALL[j];
                            let target = at_m[j];
                            arm.iter().any(|c| blocks(&eye, &target, c))
                                || Keypart::ALL.iter().any(|&o| {
                                    !adjacent(part, o) && {
                                        let oc = belief.capsule_at(o, t);
                                        // Only keyparts nearer than this one occlude it.
                                        (at_m[o.index()] - eye).norm() < (target - eye).norm()
                                            && blocks(&eye, &target, &oc)
                                    }
                                })
                        })
                    })
                    .collect()
            })
            .collect();
        // Risk of each keypart at the end of the horizon if never seen: ranks targets.
        let horizon_t = input.dt * (m_steps + 1) as f64;
        let mut risk: Vec<(f64, usize)> = (0..Keypart::COUNT)
            .map(|j| {
                let d = dist.iter().map(|d| d[j]).fold(f64::INFINITY, f64::min);
                let sig = bs.grown(Keypart::ALL[j], belief.parts()[j].sigma, horizon_t);
                (part_collision_probability(d, sig), j)
            })
            .collect();
        risk.sort_by(|a, b| b.0.total_cmp(&a.0));
        // The most uncertain keyparts (largest σ first).
        let mut uncertain: Vec<usize> = (0..Keypart::COUNT).collect();
        uncertain.sort_by(|&a, &b| belief.parts()[b].sigma.total_cmp(&belief.parts()[a].sigma));
        // Candidate targets per camera: hold; the riskiest keyparts; the body; the
        // risk-weighted centre of the body (keeps several risky keyparts in one view); the
        // arm's tool and the point between it and the body.
        let body_centre = centres[Keypart::Torso.index()];
        let total_risk: f64 = risk.iter().map(|r| r.0).sum();
        let weighted_centre = if total_risk > 1e-12 {
            risk.iter().fold(Point3::origin(), |acc, &(p, j)| {
                acc + centres[j].coords * (p / total_risk)
            })
        } else {
            body_centre
        };
        let tool = input
            .arm
            .envelopes(input.time + input.dt)
            .last()
            .map(|c| c.b);
        let mut candidates: Vec<Vec<(f64, f64)>> = Vec::with_capacity(n);
        for (mount, state) in input.mounts.iter().zip(input.states) {
            let mut c = vec![(state.pan, state.tilt)];
            if !mount.is_fixed() {
                let mut aims: Vec<Point3<f64>> = risk
                    .iter()
                    .take(s.risky_targets)
                    .map(|&(_, j)| centres[j])
                    .collect();
                aims.extend(
                    uncertain
                        .iter()
                        .take(s.uncertain_targets)
                        .map(|&j| centres[j]),
                );
                aims.push(body_centre);
                aims.push(weighted_centre);
                aims.extend(tool);
                aims.extend(tool.map(|t| nalgebra::center(&t, &body_centre)));
                for p in aims {
                    if let Ok((a, _)) = mount.aim_at(&p) {
                        if c.iter()
                            .all(|q| (q.0 - a.0).abs() + (q.1 - a.1).abs() > 0.02)
                        {
                            c.push(a);
                        }
                    }
                }
            }
            candidates.push(c);
        }
        // Interval 0 happens before the cameras can see anything new.
        let sigma0: [f64; Keypart::COUNT] = std::array::from_fn(|j| belief.parts()[j].sigma);
        let log_safe = |d: f64, sig: f64| (-part_collision_probability(d, sig)).ln_1p();
        let mut beam = vec![Node {
            states: input.states.to_vec(),
            sigma: sigma0,
            objective: (0..Keypart::COUNT)
                .map(|j| log_safe(dist[0][j], sigma0[j]))
                .sum(),
            information: 0.0,
            to_go: 0.0,
            plan: Vec::new(),
        }];
        // (Saturating: a code never exceeds the product of the counts, and past
        // `max_joint_combinations` only single digits are changed, so many cameras cannot
        // overflow it.)
        let combos: usize = candidates
            .iter()
            .map(Vec::len)
            .fold(1usize, usize::saturating_mul);
        // Mixed-radix place of each camera's candidate index in a combination's code.
        let place: Vec<usize> = candidates
            .iter()
            .scan(1usize, |acc, c| {
                let p = *acc;
                *acc = acc.saturating_mul(c.len());
                Some(p)
            })
            .collect();
        let steps = m_steps.max(1);
        // Terminal value: a camera still turning when the horizon ends gets credit for what
        // its target would show (a servo may need longer than M cycles for a large turn,
        // and without this every sequence that starts turning scores like holding).
        let mut target_masks: Vec<Vec<u16>> = Vec::with_capacity(n);
        for c in 0..n {
            let mut v = Vec::with_capacity(candidates[c].len());
            for &(pan, tilt) in &candidates[c] {
                let cam = Camera::new(input.intrinsics[c], input.mounts[c].camera_pose(pan, tilt))?;
                let mut mask = 0u16;
                for j in 0..Keypart::COUNT {
                    if !occluded[c][steps - 1][j]
                        && in_view(&cam, &step_centres[steps - 1][j], &s.view)
                    {
                        mask |= 1 << j;
                    }
                }
                v.push(mask);
            }
            target_masks.push(v);
        }
        for m in 1..=steps {
            // With M = 0 the one step still scores the interval after it.
            let d = &dist[m.min(dist.len() - 1)];
            let weight = s.gamma.powi(m as i32);
            // (objective, information and value to go, node, combination, seen mask,
            // information) of every child.
            let mut children: Vec<(f64, f64, usize, usize, u16, f64)> =
                Vec::with_capacity(beam.len() * combos.min(s.max_joint_combinations));
            // Per node and camera and candidate: the servo state and what it would see;
            // the cameras only interact through "seen by any".
            let mut moved: Vec<Vec<Vec<(PanTiltState, u16, i32)>>> = Vec::with_capacity(beam.len());
            for (b, node) in beam.iter().enumerate() {
                let mut per_cam = Vec::with_capacity(n);
                for c in 0..n {
                    let mut v = Vec::with_capacity(candidates[c].len());
                    for &target in &candidates[c] {
                        let st = input.mounts[c].step_with(
                            &node.states[c],
                            target,
                            input.dt,
                            s.servo_substeps,
                        )?;
                        let cam = Camera::new(
                            input.intrinsics[c],
                            input.mounts[c].camera_pose(st.pan, st.tilt),
                        )?;
                        let mut mask = 0u16;
                        for j in 0..Keypart::COUNT {
                            if !occluded[c][m - 1][j]
                                && in_view(&cam, &step_centres[m - 1][j], &s.view)
                            {
                                mask |= 1 << j;
                            }
                        }
                        // Cycles still needed to reach the target after this step.
                        let left = (target.0 - st.pan).abs().max((target.1 - st.tilt).abs());
                        let per_cycle = input.mounts[c].limits().max_speed * input.dt;
                        let reach = (left / per_cycle).ceil().min(1000.0) as i32;
                        v.push((st, mask, reach));
                    }
                    per_cam.push(v);
                }
                // The step's term per keypart, seen or not, and the value of seeing it once
                // a camera reaches its target (discounted by the cycles that takes).
                let mut gain = [[0.0; 2]; Keypart::COUNT];
                let mut info = [[0.0; 2]; Keypart::COUNT];
                let mut later = [0.0; Keypart::COUNT];
                for j in 0..Keypart::COUNT {
                    let g = bs.grown(Keypart::ALL[j], node.sigma[j], input.dt);
                    let seen = bs.observed(g);
                    gain[j] = [weight * log_safe(d[j], g), weight * log_safe(d[j], seen)];
                    info[j] = [
                        -weight * s.information_weight * g.ln(),
                        -weight * s.information_weight * seen.ln(),
                    ];
                    let g2 = bs.grown(Keypart::ALL[j], g, input.dt);
                    let seen2 = bs.observed(g2);
                    later[j] = weight
                        * s.gamma
                        * (log_safe(d[j], seen2) - log_safe(d[j], g2)
                            + s.information_weight * (g2 / seen2).ln());
                }
                // (objective, information + value to go, mask, information) of a combination.
                let score = |combo: usize| {
                    let mut code = combo;
                    let mut mask = 0u16;
                    let mut reach = [i32::MAX; Keypart::COUNT];
                    for c in 0..n {
                        let k = code % candidates[c].len();
                        code /= candidates[c].len();
                        let (_, seen, cycles) = per_cam[c][k];
                        mask |= seen;
                        let tm = target_masks[c][k];
                        for (j, r) in reach.iter_mut().enumerate() {
                            if tm >> j & 1 == 1 {
                                *r = (*r).min(cycles);
                            }
                        }
                    }
                    let mut obj = node.objective
                        + (0..Keypart::COUNT)
                            .map(|j| gain[j][usize::from(mask >> j & 1 == 1)])
                            .sum::<f64>();
                    let information = node.information
                        + (0..Keypart::COUNT)
                            .map(|j| info[j][usize::from(mask >> j & 1 == 1)])
                            .sum::<f64>();
                    if m == 1 && s.switch_cost > 0.0 {
                        let mut code = combo;
                        for (cands, st) in candidates.iter().zip(input.states) {
                            let k = code % cands.len();
                            code /= cands.len();
                            let (p, t) = cands[k];
                            obj -= s.switch_cost * ((p - st.pan).abs() + (t - st.tilt).abs());
                        }
                    }
                    // Heuristic value to go: ranks the beam at every step (and picks the
                    // final sequence); not part of the reported objective.
                    let h: f64 = (0..Keypart::COUNT)
                        .filter(|&j| mask >> j & 1 == 0 && reach[j] < i32::MAX)
                        .map(|j| later[j] * s.gamma.powi(reach[j]))
                        .sum();
                    (obj, information + h, mask, information)
                };
                let push = |combo: usize, children: &mut Vec<_>| {
                    let (obj, ranked, mask, information) = score(combo);
                    children.push((obj, ranked, b, combo, mask, information));
                };
                if combos <= s.max_joint_combinations {
                    for combo in 0..combos {
                        push(combo, &mut children);
                    }
                } else {
                    // Coordinate ascent from every camera continuing its last target.
                    let mut code = 0;
                    for c in 0..n {
                        let k = node
                            .plan
                            .last()
                            .and_then(|t| candidates[c].iter().position(|q| *q == t[c]))
                            .unwrap_or(0);
                        code += k * place[c];
                    }
                    let total = |combo: usize| {
                        let (o, r, _, _) = score(combo);
                        o + r
                    };
                    let mut best = total(code);
                    for _ in 0..2 {
                        for c in 0..n {
                            let digit = code / place[c] % candidates[c].len();
                            let base = code - digit * place[c];
                            for k in 0..candidates[c].len() {
                                let v = total(base + k * place[c]);
                                if v > best {
                                    best = v;
                                    code = base + k * place[c];
                                }
                            }
                        }
                    }
                    push(code, &mut children);
                    for c in 0..n {
                        let digit = code / place[c] % candidates[c].len();
                        let base = code - digit * place[c];
                        for k in (0..candidates[c].len()).filter(|&k| k != digit) {
                            push(base + k * place[c], &mut children);
                        }
                    }
                }
                moved.push(per_cam);
            }
            children.sort_by(|a, b| (b.0 + b.1).total_cmp(&(a.0 + a.1)));
            children.truncate(s.beam);
            beam = children
                .into_iter()
                .map(|(objective, ranked, b, combo, mask, information)| {
                    let node = &beam[b];
                    let mut code = combo;
                    let mut states = Vec::with_capacity(n);
                    let mut targets = Vec::with_capacity(n);
                    for c in 0..n {
                        let k = code % candidates[c].len();
                        code /= candidates[c].len();
                        states.push(moved[b][c][k].0);
                        targets.push(candidates[c][k]);
                    }
                    let sigma = std::array::from_fn(|j| {
                        let g = bs.grown(Keypart::ALL[j], node.sigma[j], input.dt);
                        if mask >> j & 1 == 1 {
                            bs.observed(g)
                        } else {
                            g
                        }
                    });
                    let mut plan = node.plan.clone();
                    plan.push(targets);
                    Node {
                        states,
                        sigma,
                        objective,
                        information,
                        to_go: ranked - information,
                        plan,
                    }
                })
                .collect();
        }
        let best = beam.into_iter().next().ok_or(GazeError::InvalidSetting {
            name: "beam",
            reason: "empty".into(),
        })?;
        let first = best.plan.first().cloned().unwrap_or_default();
        let commands = input
            .mounts
            .iter()
            .zip(first)
            .map(|(m, t)| (!m.is_fixed()).then_some(t))
            .collect();
        Ok(GazeDecision {
            commands,
            objective: best.objective,
            value_to_go: best.to_go,
            information: best.information,
            plan: best.plan,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The settings load from a file: the defaults round-trip, a file that names a few
    /// fields keeps the defaults elsewhere, an unknown field is an error.
    #[test]
    fn horizon_settings_load_from_json_with_defaults() {
        let d = HorizonSettings::default();
        let text = serde_json::to_string(&d).unwrap();
        assert_eq!(serde_json::from_str::<HorizonSettings>(&text).unwrap(), d);
        let partial: HorizonSettings =
            serde_json::from_str(r#"{"horizon": 3, "view": {}}"#).unwrap();
        assert_eq!(partial.horizon, 3);
        assert_eq!(partial.view, d.view);
        assert_eq!(partial.gamma, d.gamma);
        assert!(serde_json::from_str::<HorizonSettings>(r#"{"horizn": 3}"#).is_err());
    }
}
