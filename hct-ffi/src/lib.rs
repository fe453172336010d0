//! # hct-ffi — OMPL and ruckig behind hct-plan's interfaces
//!
//! * feature `ompl`: `ompl::OmplPlanner`, OMPL 1.5's geometric planners (RRTConnect,
//!   RRTstar, PRM, BITstar, … `ompl::ompl_planner_names`) through a `cxx` bridge, with
//!   hct-plan's validity checkers and termination as callbacks, OMPL's log routed into the
//!   `log` facade and its RNG seeded per run. Needs Debian's `libompl-dev` (OMPL 1.5.2).
//! * feature `ruckig`: `ruckig::RuckigSmoother`, jerk-limited retiming on the official
//!   ruckig crate (C++ via cxx), chained state-to-state, every sample collision-checked.
//! * [`planner_by_name`]: native planners and `ompl:<Name>` in one call, so an experiment
//!   swaps planners in one line.

#[cfg(feature = "ompl")]
pub mod ompl;
#[cfg(feature = "ruckig")]
pub mod ruckig;

use hct_plan::{ParamValue, PlanError, Planner, Result};

/// A planner by name: hct-plan's native ones (`rrt_connect`, …) or `ompl:<OMPL class name>`
/// (with feature `ompl`), with named parameters.
pub fn planner_by_name(name: &str, params: &[(&str, ParamValue)]) -> Result<Box<dyn Planner>> {
    match name.strip_prefix("ompl:") {
        #[cfg(feature = "ompl")]
        Some(ompl_name) => Ok(Box::new(ompl::OmplPlanner::new(ompl_name, params)?)),
        #[cfg(not(feature = "ompl"))]
        Some(_) => Err(PlanError::UnknownPlanner(
            name.to_owned(),
            "hct-ffi was built without the `ompl` feature".to_owned(),
        )),
        // An unknown native name: say what else there is.
        None => hct_plan::planner_by_name(name, params).map_err(|e| match e {
            PlanError::UnknownPlanner(name, native) => {
                PlanError::UnknownPlanner(name, format!("{native}; {}", ompl_names()))
            }
            other => other,
        }),
    }
}

/// The OMPL planners a name can pick, for an error message.
#[cfg(feature = "ompl")]
fn ompl_names() -> String {
    let names: Vec<String> = ompl::ompl_planner_names()
        .iter()
        .map(|n| format!("ompl:{n}"))
        .collect();
    names.join(", ")
}

/// The OMPL planners a name can pick, for an error message.
#[cfg(not(feature = "ompl"))]
fn ompl_names() -> String {
    "ompl:<Name> with the `ompl` feature".to_owned()
}
