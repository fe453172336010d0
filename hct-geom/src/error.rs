//! Typed errors for bad input.
//!
//! hct separates *bad input* (an [`HctError`]) from *outcomes* (status enums such as
//! "keypoint absent"). A function returns `Err` only when its arguments break its contract:
//! non-finite numbers, mis-sized buffers, invalid settings, degenerate geometry.

use thiserror::Error;

/// Every way an hct call can reject its input (the error of hct-geom and hct-core; hct-plan,
/// hct-gaze and hct-sim wrap it in their own).
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum HctError {
    /// A settings field is outside its documented range.
    #[error("invalid setting `{name}`: {reason}")]
    InvalidSetting {
        /// The field's name, as spelled in the settings struct and its files.
        name: &'static str,
        /// What the valid range is and what was given.
        reason: String,
    },
    /// A value that must be finite is NaN or infinite.
    #[error("non-finite value in {what}")]
    NonFinite {
        /// Which input held the value.
        what: &'static str,
    },
    /// A confidence score is outside `[0, 1]` (or NaN).
    #[error("confidence {value} of {what} is outside [0, 1]")]
    ConfidenceOutOfRange {
        /// Which confidence.
        what: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A buffer or collection has the wrong length.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// Which input.
        what: &'static str,
        /// The length the call requires.
        expected: usize,
        /// The length it was given.
        got: usize,
    },
    /// An input that must be non-empty is empty.
    #[error("empty {what}")]
    Empty {
        /// Which input.
        what: &'static str,
    },
    /// Geometry that the computation cannot use (coincident points, parallel vectors, ...).
    #[error("degenerate {what}: {reason}")]
    Degenerate {
        /// Which input.
        what: &'static str,
        /// Why it is degenerate.
        reason: String,
    },
    /// A file or string that does not parse as the format it claims (URDF, SRDF, STL, ...).
    #[error("cannot parse {what}: {reason}")]
    Parse {
        /// What was being parsed (file name or format).
        what: String,
        /// Why it failed, with the offending element where known.
        reason: String,
    },
    /// A file that cannot be read.
    #[error("cannot read `{path}`: {reason}")]
    Io {
        /// The path.
        path: String,
        /// The operating system's reason.
        reason: String,
    },
    /// An external component (an inference runtime, a native library) failed.
    #[error("{what} failed: {reason}")]
    Backend {
        /// Which component.
        what: &'static str,
        /// Its message.
        reason: String,
    },
    /// An input used again where a fresh one was due (a simulated detector's truth asked
    /// for a second frame without being set again).
    #[error("stale {what}: {reason}")]
    Stale {
        /// What is stale.
        what: &'static str,
        /// Why, and what to do.
        reason: String,
    },
    /// A name (keypoint, keypart, joint, ...) that hct does not know.
    #[error("unknown {what} `{name}`")]
    Unknown {
        /// What kind of name.
        what: &'static str,
        /// The name given.
        name: String,
    },
}

/// `Result` with [`HctError`].
pub type Result<T> = std::result::Result<T, HctError>;

/// Err with [`HctError::NonFinite`] unless every value is finite.
pub fn ensure_finite(what: &'static str, values: &[f64]) -> Result<()> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(HctError::NonFinite { what })
    }
}

/// Err with [`HctError::ConfidenceOutOfRange`] unless `value` is in `[0, 1]`.
pub fn ensure_confidence(what: &'static str, value: f64) -> Result<()> {
    if (0.0..=1.0).contains(&value) {
        Ok(())
    } else {
        Err(HctError::ConfidenceOutOfRange { what, value })
    }
}
