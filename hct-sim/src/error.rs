//! Errors of the simulator.

use thiserror::Error;

/// What can go wrong loading or running a simulated cell.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum SimError {
    /// A file could not be read.
    #[error("cannot read `{path}`: {reason}")]
    Io {
        /// The path.
        path: String,
        /// The OS error.
        reason: String,
    },
    /// A file is not valid TOML or does not match the scene schema.
    #[error("cannot parse {what}: {reason}")]
    Parse {
        /// What was parsed (a path or "scene").
        what: String,
        /// The parser's message (line, column, key).
        reason: String,
    },
    /// A field holds a value outside its range.
    #[error("scene field `{field}`: {reason}")]
    Field {
        /// The field's path, e.g. `cameras[1].limits.max_speed`.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// An error from hct-core (robot description, camera, heatmaps).
    #[error(transparent)]
    Core(#[from] hct_core::HctError),
}

/// Result alias of the simulator.
pub type Result<T, E = SimError> = std::result::Result<T, E>;
