//! Every library setting a run of `hct` uses, in one place: what `hct --config FILE` reads
//! (one TOML table per field below, by the settings structs' own field names; a table or
//! field left out keeps its default) and what `results.json` records, so that a run can be
//! replayed from its file.
//!
//! A few values are the experiment's own and replace the file's: the body estimate's
//! workspace, background boxes and floor come from the scene ([`Perception::trial_settings`]),
//! its `prior_below_confidence` is 0.1 unless the `[body]` table names one (`--paper-masks`
//! turns it off whatever the table says) and `refine.iterations` is 0 with `--no-refine`; the controller's reaction
//! time is the loop's frame period plus its latency budget; the planner's seed is the
//! trial's. `results.json` records the file's settings as read. (JSON has no infinity: a
//! setting that is infinite is recorded as `null`.)
//!
//! [`Perception::trial_settings`]: crate::experiment::Perception::trial_settings

use serde::{Deserialize, Serialize};

use hct_control::{ControllerSettings, TrackerSettings};
use hct_core::body::ShapeSettings;
use hct_core::pipeline::{BodySettings, TriangulationSettings};
use hct_core::pointing::PointingSettings;
use hct_core::tree::uncertainty::PaddingSettings;
use hct_gaze::belief::BeliefSettings;
use hct_gaze::scheduler::HorizonSettings;
use hct_gaze::smooth::SmoothSettings;
use hct_plan::RrtConnectParams;

/// The settings of every stage of a trial, each the library's own settings struct.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunSettings {
    /// `[body]`: the keypart stage and the tree (`hct_core::pipeline::sense_body_with`).
    pub body: BodySettings,
    /// `[padding]`: the uncertainty padding of each keypart.
    pub padding: PaddingSettings,
    /// `[shape]`: the person's body model from the fused keypoints (with `--fixed-model`
    /// unused).
    pub shape: ShapeSettings,
    /// `[pointing]`: the cameras' pointing refined against the cell's static geometry (with
    /// `--no-pointing` unused).
    pub pointing: PointingSettings,
    /// `[triangulation]`: lifts onto an occluder corrected from the cameras' rays (with
    /// `--paper-lift` unused).
    pub triangulation: TriangulationSettings,
    /// `[horizon]`: the receding-horizon (and greedy) gaze scheduler.
    pub horizon: HorizonSettings,
    /// `[command]`: the mounts' command QP behind every active scheduler.
    pub command: SmoothSettings,
    /// `[belief]`: the gaze scheduler's belief over the person.
    pub belief: BeliefSettings,
    /// `[controller]`: the closed loop's controller, its monitor (`[controller.ssm]`) and
    /// timing (`[controller.timing]`); the avoidance experiment only.
    pub controller: ControllerSettings,
    /// `[planner]`: RRT-Connect's parameters for the controller's replans; the avoidance
    /// experiment only.
    pub planner: RrtConnectParams,
    /// `[tracker]`: the person tracker that gives the controller its velocities; the
    /// avoidance experiment only.
    pub tracker: TrackerSettings,
}

impl RunSettings {
    /// Each table's own validation; the error names the table.
    pub fn validate(&self) -> Result<(), String> {
        let table = |name: &str, r: Result<(), String>| r.map_err(|e| format!("[{name}]: {e}"));
        table("body", self.body.validate().map_err(|e| e.to_string()))?;
        table(
            "padding",
            self.padding.validate().map_err(|e| e.to_string()),
        )?;
        table("shape", self.shape.validate().map_err(|e| e.to_string()))?;
        table(
            "pointing",
            self.pointing.validate().map_err(|e| e.to_string()),
        )?;
        table(
            "triangulation",
            self.triangulation.validate().map_err(|e| e.to_string()),
        )?;
        table(
            "horizon",
            self.horizon.validate().map_err(|e| e.to_string()),
        )?;
        table(
            "command",
            self.command.validate().map_err(|e| e.to_string()),
        )?;
        table("belief", self.belief.validate().map_err(|e| e.to_string()))?;
        table(
            "controller",
            self.controller.validate().map_err(|e| e.to_string()),
        )?;
        table(
            "planner",
            self.planner.validate().map_err(|e| e.to_string()),
        )?;
        table(
            "tracker",
            self.tracker.validate().map_err(|e| e.to_string()),
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_validate_and_round_trip_through_json() {
        let s = RunSettings::default();
        s.validate().unwrap();
        let text = serde_json::to_string(&s).unwrap();
        let back: RunSettings = serde_json::from_str(&text).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn a_misspelt_key_or_a_bad_value_names_its_table() {
        let e = toml::from_str::<RunSettings>("[belief]\ninitial_sigmaa = 1.0\n").unwrap_err();
        assert!(e.to_string().contains("initial_sigmaa"), "{e}");
        let s: RunSettings = toml::from_str("[command]\ncycles = 0\n").unwrap();
        let e = s.validate().unwrap_err();
        assert!(e.starts_with("[command]"), "{e}");
        let s: RunSettings = toml::from_str("[controller.ssm]\nreaction_time = -1.0\n").unwrap();
        assert!(s.validate().unwrap_err().starts_with("[controller]"));
    }
}
