//! Planners by name with named parameters (OMPL's planner allocator), so an experiment swaps
//! planners in one line: `planner_by_name("rrt_connect", &[("range", 0.5.into())])`.

use crate::error::{PlanError, Result};
use crate::rrt_connect::{RrtConnect, RrtConnectParams};
use crate::Planner;

/// Names of the native planners. (OMPL's come from hct-ffi.)
pub const NATIVE_PLANNERS: &[&str] = &["rrt_connect"];

/// The parameters `rrt_connect` accepts.
pub const RRT_CONNECT_PARAMS: &[&str] =
    &["range", "goal_bias", "shortcut_attempts", "seed", "best_of"];

/// A named planner parameter's value: a real number (a range, a bias, a time), a whole
/// number (a seed, a count) or a flag. `From` gives each from its Rust type:
/// `("range", 0.5.into())`, `("seed", 7u64.into())`, `("simplify", false.into())`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamValue {
    /// A real number.
    Real(f64),
    /// A whole number.
    Whole(u64),
    /// A flag.
    Flag(bool),
}

impl From<f64> for ParamValue {
    fn from(v: f64) -> Self {
        ParamValue::Real(v)
    }
}

impl From<u64> for ParamValue {
    fn from(v: u64) -> Self {
        ParamValue::Whole(v)
    }
}

impl From<u32> for ParamValue {
    fn from(v: u32) -> Self {
        ParamValue::Whole(u64::from(v))
    }
}

impl From<usize> for ParamValue {
    fn from(v: usize) -> Self {
        ParamValue::Whole(v as u64)
    }
}

impl From<bool> for ParamValue {
    fn from(v: bool) -> Self {
        ParamValue::Flag(v)
    }
}

impl ParamValue {
    /// As a real number: a real or a whole number (a flag is `None`).
    pub fn real(self) -> Option<f64> {
        match self {
            ParamValue::Real(v) => Some(v),
            ParamValue::Whole(n) => Some(n as f64),
            ParamValue::Flag(_) => None,
        }
    }

    /// As a whole number (a real number, even an integral one, is `None`: a seed or a count
    /// is given as one).
    pub fn whole(self) -> Option<u64> {
        match self {
            ParamValue::Whole(n) => Some(n),
            _ => None,
        }
    }

    /// As a flag.
    pub fn flag(self) -> Option<bool> {
        match self {
            ParamValue::Flag(b) => Some(b),
            _ => None,
        }
    }

    /// The value as a number, for error messages (a flag as 0 or 1).
    pub fn as_f64(self) -> f64 {
        match self {
            ParamValue::Real(v) => v,
            ParamValue::Whole(n) => n as f64,
            ParamValue::Flag(b) => f64::from(u8::from(b)),
        }
    }
}

impl std::fmt::Display for ParamValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ParamValue::Real(v) => write!(f, "{v}"),
            ParamValue::Whole(n) => write!(f, "{n}"),
            ParamValue::Flag(b) => write!(f, "{}", u8::from(*b)),
        }
    }
}

/// Builds a native planner by name; parameters not given keep their defaults.
///
/// Errors on an unknown planner or parameter, a value of the wrong kind (a seed, an attempt
/// count or `best_of` not given as a whole number, a range or a bias not as a number), or
/// out of range (a negative range, a goal bias outside [0, 1], a `best_of` below 1 or above
/// `u32::MAX`).
pub fn planner_by_name(name: &str, params: &[(&str, ParamValue)]) -> Result<Box<dyn Planner>> {
    match name {
        "rrt_connect" | "RRTConnect" | "birrt" => {
            let mut p = RrtConnectParams::default();
            for &(k, v) in params {
                let bad = |reason: &str| PlanError::InvalidParameter {
                    name: k.to_owned(),
                    value: v.as_f64(),
                    reason: reason.to_owned(),
                };
                let real = || v.real().ok_or_else(|| bad("must be a number"));
                let whole = || {
                    v.whole()
                        .ok_or_else(|| bad("must be a whole number (ParamValue::Whole)"))
                };
                match k {
                    "range" => p.range = real()?,
                    "goal_bias" => p.goal_bias = real()?,
                    "shortcut_attempts" => {
                        p.shortcut_attempts =
                            u32::try_from(whole()?).map_err(|_| bad("must be below 2^32"))?
                    }
                    "seed" => p.seed = whole()?,
                    "best_of" => {
                        p.best_of = u32::try_from(whole()?)
                            .ok()
                            .filter(|&n| n >= 1)
                            .ok_or_else(|| bad("must be a whole number in [1, 2^32)"))?
                    }
                    _ => {
                        return Err(PlanError::UnknownParameter {
                            planner: name.to_owned(),
                            name: k.to_owned(),
                            known: RRT_CONNECT_PARAMS.join(", "),
                        })
                    }
                }
            }
            // The range and the bias (the same checks as every solve).
            p.validate()?;
            Ok(Box::new(RrtConnect { params: p }))
        }
        other => Err(PlanError::UnknownPlanner(
            other.to_owned(),
            NATIVE_PLANNERS.join(", "),
        )),
    }
}
