//! # hct-gaze — the active-vision scheduler
//!
//! The paper's section 5.1 points each camera's 2-DOF pan-tilt mount where collision is
//! likeliest, maximising `Σ_{m=0}^{M} γ^m ln(1 − p̂_collide^{m|m+1})` over the cameras'
//! trajectory. This crate holds
//!
//! * [`belief::HumanBelief`]: each keypart's capsule with a σ that grows at human speed
//!   while unobserved and shrinks when observed;
//! * [`risk`]: the conservative collision probability `p̂_j = Φ(−d/σ)` between the arm's
//!   planned motion ([`risk::ArmForecast`]) and each keypart;
//! * [`scheduler`]: the [`GazeScheduler`](scheduler::GazeScheduler) trait with
//!   [`FixedGaze`](scheduler::FixedGaze), [`GreedyGaze`](scheduler::GreedyGaze) and the
//!   receding-horizon beam search [`RecedingHorizon`](scheduler::RecedingHorizon).
//!
//! Pan-tilt kinematics and servo dynamics are [`hct_core::mount`], shared with the
//! simulated cell, so perception always uses the pose at capture time.

pub mod belief;
pub mod error;
pub mod risk;
pub mod scenario;
pub mod scheduler;
pub mod smooth;

pub use error::{GazeError, Result};

/// The types a program that points cameras reaches for, in one `use` (the schedulers, their
/// input and decision, the belief and the arm's forecast).
pub mod prelude {
    pub use crate::belief::{BeliefSettings, HumanBelief, PartBelief};
    pub use crate::error::{GazeError, Result};
    pub use crate::risk::{ArmForecast, PlannedArm, StaticArm};
    pub use crate::scheduler::{
        FixedGaze, GazeDecision, GazeInput, GazeScheduler, GreedyGaze, HorizonSettings,
        RecedingHorizon, TorsoGaze, ViewModel,
    };
    pub use crate::smooth::{SmoothSettings, Smoothed};
}
