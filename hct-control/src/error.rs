//! Errors: bad input to the controller (outcomes are in [`crate::CycleReport`]).

use thiserror::Error;

/// Bad input or a failure of a stage the controller calls.
#[derive(Debug, Error)]
pub enum ControlError {
    /// A setting or argument out of its range.
    #[error("invalid {field}: {reason}")]
    Invalid {
        /// The field.
        field: String,
        /// Why.
        reason: String,
    },
    /// A planning or retiming call failed (malformed problem).
    #[error(transparent)]
    Plan(#[from] hct_plan::PlanError),
    /// Geometry or kinematics failed.
    #[error(transparent)]
    Geom(#[from] hct_geom::error::HctError),
}

/// `Result` with [`ControlError`].
pub type Result<T> = std::result::Result<T, ControlError>;

pub(crate) fn invalid<T>(field: &str, reason: impl Into<String>) -> Result<T> {
    Err(ControlError::Invalid {
        field: field.to_owned(),
        reason: reason.into(),
    })
}
