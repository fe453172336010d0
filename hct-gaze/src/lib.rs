//! # hct-gaze
//!
//! Active-vision scheduler of hct: pan-tilt camera kinematics and the receding-horizon gaze optimiser (paper section 5.1).
//!
//! **Not implemented yet.** This crate reserves its place in the workspace; it exports
//! nothing. Its work is tracked as issue 5. Nothing here pretends to work.
