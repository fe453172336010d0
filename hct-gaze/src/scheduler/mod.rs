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

mod beam;

use nalgebra::Point3;

use hct_core::body::Keypart;
use hct_core::camera::{Camera, Intrinsics};
use hct_core::geometry::{segment_segment_distance, Capsule};
use hct_core::mount::{PanTiltMount, PanTiltState};

use crate::belief::HumanBelief;
use crate::error::{GazeError, Result};
use crate::risk::ArmForecast;
use beam::{best, candidate_targets, Combos, Forecast, Node, Search};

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
pub(crate) fn blocks(eye: &Point3<f64>, target: &Point3<f64>, cap: &Capsule) -> bool {
    segment_segment_distance(eye, target, &cap.a, &cap.b) < cap.radius
}

pub(crate) fn adjacent(a: Keypart, b: Keypart) -> bool {
    a == b || a.parent() == Some(b) || b.parent() == Some(a)
}

/// Whether `camera` sees `p` inside its image (with `margin`) and depth range.
pub(crate) fn in_view(camera: &Camera, p: &Point3<f64>, view: &ViewModel) -> bool {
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
        check_input(input)?;
        let s = &self.settings;
        // What the horizon holds whatever the cameras do; the keyparts by their risk at its
        // end if never seen (they rank the candidates).
        let forecast = Forecast::new(s, input);
        let risk = forecast.ranked_risk(input.belief, input.dt * (s.horizon + 1) as f64);
        let candidates = candidate_targets(s, input, &forecast, &risk);
        let combos = Combos::new(&candidates);
        let search = Search::new(s, input, &forecast, &candidates, &combos)?;
        // The beam search over joint target sequences, one step per cycle.
        let mut beam = vec![Node::root(input, &forecast)];
        for m in 1..=forecast.step_centres.len() {
            let mut children =
                Vec::with_capacity(beam.len() * combos.count.min(s.max_joint_combinations));
            let mut moved = Vec::with_capacity(beam.len());
            for (b, node) in beam.iter().enumerate() {
                moved.push(search.children(b, node, m, &mut children)?);
            }
            beam = search.advance(&beam, &moved, children);
        }
        let best = best(beam)?;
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

/// Errors unless there is one state and one set of intrinsics per mount and the time and
/// cycle period are finite (the period positive).
fn check_input(input: &GazeInput<'_>) -> Result<()> {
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
    Ok(())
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
