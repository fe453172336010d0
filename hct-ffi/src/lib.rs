//! # hct-ffi
//!
//! Foreign planners and smoothers for hct: OMPL through a cxx bridge and ruckig retiming.
//!
//! **Not implemented yet.** This crate reserves its place in the workspace; it exports
//! nothing. Its work is tracked as issue 7. Nothing here pretends to work.
