//! Errors of the gaze scheduler.

use thiserror::Error;

/// Bad input to a scheduler or a belief (outcomes are values, not errors).
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum GazeError {
    /// A setting is out of range.
    #[error("invalid gaze setting `{name}`: {reason}")]
    InvalidSetting {
        /// The setting.
        name: &'static str,
        /// Why.
        reason: String,
    },
    /// Inputs of different lengths (mounts, states, intrinsics).
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// What.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A non-finite number where a finite one is needed.
    #[error("non-finite value in {what}")]
    NonFinite {
        /// What.
        what: &'static str,
    },
    /// An error from hct-core.
    #[error(transparent)]
    Core(#[from] hct_core::HctError),
}

/// Result alias of hct-gaze.
pub type Result<T, E = GazeError> = std::result::Result<T, E>;
