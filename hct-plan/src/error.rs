//! Errors for bad input to the planners (outcomes are [`crate::PlanStatus`]).

use thiserror::Error;

/// Every way hct-plan rejects its input.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum PlanError {
    /// The problem is malformed (wrong dimension, NaN, start outside its bounds, ...).
    #[error("invalid problem: {field}: {reason}")]
    InvalidProblem {
        /// Which part of the problem.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// No planner of that name is registered.
    #[error("unknown planner `{0}` (known: {1})")]
    UnknownPlanner(String, String),
    /// The planner has no parameter of that name.
    #[error("planner `{planner}` has no parameter `{name}` (known: {known})")]
    UnknownParameter {
        /// The planner.
        planner: String,
        /// The parameter asked for.
        name: String,
        /// The parameters it has.
        known: String,
    },
    /// A parameter value is out of its range.
    #[error("parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: String,
        /// The value given.
        value: f64,
        /// Its valid range.
        reason: String,
    },
    /// A scene or request file that cannot be read or parsed.
    #[error("cannot load `{file}`: {reason}")]
    Load {
        /// The file.
        file: String,
        /// Why.
        reason: String,
    },
    /// A validity checker or termination callback panicked inside a planner (the panic is
    /// caught at the language boundary; the planner was stopped).
    #[error("a planning callback panicked: {0}")]
    Callback(String),
    /// A trajectory smoother failed on its input (limits, a path it cannot time).
    #[error("trajectory smoothing: {0}")]
    Smoothing(String),
    /// No configuration within the joint limits puts the link at the pose goal
    /// ([`Problem::to_pose`](crate::Problem::to_pose)).
    #[error("no configuration within the joint limits puts `{link}` at the pose")]
    Unreachable {
        /// The goal's link.
        link: String,
    },
    /// An error from hct-core (robot model, geometry).
    #[error(transparent)]
    Core(#[from] hct_geom::HctError),
}

/// `Result` with [`PlanError`].
pub type Result<T> = std::result::Result<T, PlanError>;
