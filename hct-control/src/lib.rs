//! # hct-control
//!
//! The control side of hct's closed loop: the arm keeps working while a person reaches into
//! it (the paper's section 5.4), and every decision is made against the *estimated* person
//! with its uncertainty.
//!
//! One control cycle per camera frame ([`Controller::cycle`]):
//!
//! 1. the sensed person ([`PersonEstimate`]: keypart cylinders, their padding, and the
//!    velocities a [`PersonTracker`] follows) comes in;
//! 2. the [`SafetyMonitor`] ([`SsmMonitor`]: speed and separation monitoring after ISO/TS
//!    15066, [`ssm`]) gives the speed scale that keeps the arm beyond the protective
//!    separation distance;
//! 3. the rest of the arm's trajectory is checked against the person grown by how far it can
//!    move before the arm could stop; a blocked path makes the arm stop along its path and
//!    replan from rest with any [`hct_plan::Planner`], retimed by any
//!    [`hct_plan::TrajectorySmoother`];
//! 4. the [`Executor`] plays the trajectory at the control period with a jerk-limited speed
//!    scale.
//!
//! Bad input is an [`Err`]([`ControlError`]); outcomes (blocked, replanned, waiting, done)
//! are in the [`CycleReport`].

pub mod controller;
pub mod error;
pub mod executor;
pub mod monitor;
pub mod person;
pub mod ssm;
pub mod track;

pub use controller::{
    world_at_rest, ControlStatus, Controller, ControllerSettings, CycleReport, StageTimes,
};
pub use error::{ControlError, Result};
pub use executor::{Executor, ScaleLimits, TimingFractions};
pub use monitor::{Assessment, MonitorInput, SafetyMonitor, SsmMonitor};
pub use person::{PersonEstimate, PersonPart};
pub use ssm::{SsmSettings, SsmTerms, StopTime};
pub use track::{BoundCarrier, PersonTracker, TrackerSettings};
