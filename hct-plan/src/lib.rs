//! # hct-plan
//!
//! Motion planning for hct: collision world, occupancy map, planner interface and native Bi-RRT.
//!
//! **Not implemented yet.** This crate reserves its place in the workspace; it exports
//! nothing. Its work is tracked as issue 6. Nothing here pretends to work.
