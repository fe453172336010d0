//! Planners by name with named parameters (OMPL's planner allocator), so an experiment swaps
//! planners in one line: `planner_by_name("rrt_connect", &[("range", 0.5)])`.

use crate::error::{PlanError, Result};
use crate::rrt_connect::{RrtConnect, RrtConnectParams};
use crate::Planner;

/// Names of the native planners. (OMPL's come from hct-ffi.)
pub const NATIVE_PLANNERS: &[&str] = &["rrt_connect"];

/// The parameters `rrt_connect` accepts.
pub const RRT_CONNECT_PARAMS: &[&str] =
    &["range", "goal_bias", "shortcut_attempts", "seed", "best_of"];

/// Builds a native planner by name; parameters not given keep their defaults.
///
/// Errors on an unknown planner or parameter, or a value out of range (a negative range, a
/// goal bias outside [0, 1], a non-integral seed or attempt count, a `best_of` below 1).
pub fn planner_by_name(name: &str, params: &[(&str, f64)]) -> Result<Box<dyn Planner>> {
    match name {
        "rrt_connect" | "RRTConnect" | "birrt" => {
            let mut p = RrtConnectParams::default();
            for &(k, v) in params {
                let whole = |v: f64| v >= 0.0 && v.fract() == 0.0 && v < 2f64.powi(53);
                let bad = |reason: &str| PlanError::InvalidParameter {
                    name: k.to_owned(),
                    value: v,
                    reason: reason.to_owned(),
                };
                match k {
                    "range" if v.is_finite() && v >= 0.0 => p.range = v,
                    "range" => return Err(bad("must be finite and >= 0 (0: automatic)")),
                    "goal_bias" if (0.0..=1.0).contains(&v) => p.goal_bias = v,
                    "goal_bias" => return Err(bad("must be in [0, 1]")),
                    "shortcut_attempts" if whole(v) && v <= f64::from(u32::MAX) => {
                        p.shortcut_attempts = v as u32
                    }
                    "shortcut_attempts" => return Err(bad("must be a whole number")),
                    "seed" if whole(v) => p.seed = v as u64,
                    "seed" => return Err(bad("must be a whole number below 2^53")),
                    "best_of" if whole(v) && (1.0..=f64::from(u32::MAX)).contains(&v) => {
                        p.best_of = v as u32
                    }
                    "best_of" => return Err(bad("must be a whole number >= 1")),
                    _ => {
                        return Err(PlanError::UnknownParameter {
                            planner: name.to_owned(),
                            name: k.to_owned(),
                            known: RRT_CONNECT_PARAMS.join(", "),
                        })
                    }
                }
            }
            Ok(Box::new(RrtConnect { params: p }))
        }
        other => Err(PlanError::UnknownPlanner(
            other.to_owned(),
            NATIVE_PLANNERS.join(", "),
        )),
    }
}
