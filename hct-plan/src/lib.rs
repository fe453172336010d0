//! # hct-plan
//!
//! Motion planning for hct, in OMPL's shape:
//!
//! * a [`Problem`] (joint bounds, start, goals), validated into an [`Err`](PlanError) when
//!   malformed;
//! * validity injected as a [`StateValidator`] and a [`MotionValidator`]
//!   ([`DiscreteMotion`] checks a segment to a resolution), so any checker — the
//!   [`CollisionWorld`] of capsules here, a mesh checker, a closure — plugs into any planner;
//! * composable [`Termination`] conditions (time, iterations, first solution, a cancel
//!   flag), combined with [`Termination::or`];
//! * an outcome [`PlanStatus`] (invalid start / invalid goal / timeout / approximate / exact
//!   / infeasible / crash) beside the path and [`PlanStats`];
//! * planners behind one [`Planner`] trait, built by name with named parameters
//!   ([`planner_by_name`]); native [`RrtConnect`] with shortcutting. OMPL's planners join
//!   from hct-ffi behind the same trait.
//!
//! MoveIt scenes and requests load from YAML ([`moveit`]). The person's points go into an
//! [`OccupancyMap`] (OctoMap's log-odds semantics on a sparse block grid) that the
//! [`CollisionWorld`] checks the arm against.

pub mod batch;
pub mod blend;
pub mod bound;
pub mod certified;
pub mod error;
pub mod ik;
#[cfg(feature = "mesh")]
pub mod mbm;
#[cfg(feature = "mesh")]
pub mod mesh;
pub mod moveit;
pub mod nn;
pub mod occupancy;
pub mod pairs;
pub mod problem;
pub mod registry;
pub mod rrt_connect;
pub mod session;
pub mod smooth;
pub mod spheres;
pub mod validity;
pub mod world;

pub use blend::BlendedSmoother;
pub use bound::MotionBound;
pub use certified::{Certified, CertifiedMotion};
pub use error::{PlanError, Result};
pub use ik::{solve_ik, IkSettings, PoseGoal};
pub use occupancy::{CellState, InsertStats, OccupancyMap, OccupancySettings};
pub use pairs::{PairSweep, PairVerdict};
pub use problem::{
    Cancel, Either, IterationLimit, MotionCheckLimit, OnSolution, PlanResult, PlanStats,
    PlanStatus, Problem, Progress, Termination, TimeLimit,
};
pub use registry::{planner_by_name, ParamValue};
pub use rrt_connect::{path_length, shortcut, shortcut_until, RrtConnect, RrtConnectParams};
pub use session::PlanSession;
pub use smooth::{
    JointState, KinematicLimits, SepticSmoother, SmoothResult, SmoothStatus, TimedTrajectory,
    TrajectorySmoother,
};
pub use validity::{DiscreteMotion, FnState, MotionValidator, StateValidator, Validity};
pub use world::{person_obstacles, CollisionWorld, NarrowPhase, Obstacle};

/// The types a program that plans reaches for, in one `use`:
///
/// ```
/// use hct_plan::prelude::*;
/// let mut planner = planner_by_name("rrt_connect", &[("seed", 7u64.into())])?;
/// let problem = Problem {
///     bounds: vec![(0.0, 1.0); 2],
///     start: vec![0.1, 0.1],
///     goals: vec![vec![0.9, 0.9]],
/// };
/// // Free everywhere but a wall at x = 0.5 below y = 0.7.
/// let state = FnState(|q: &[f64]| !((q[0] - 0.5).abs() < 0.02 && q[1] < 0.7));
/// let motion = DiscreteMotion { state, resolution: 0.005 };
/// let validity = Validity { state: &state, motion: &motion };
/// let r = planner.solve(&problem, &validity, &IterationLimit(10_000))?;
/// assert_eq!(r.status, PlanStatus::ExactSolution);
/// # Ok::<(), PlanError>(())
/// ```
pub mod prelude {
    pub use crate::{
        path_length, planner_by_name, shortcut, solve_ik, CertifiedMotion, CollisionWorld,
        DiscreteMotion, FnState, IkSettings, IterationLimit, KinematicLimits, MotionCheckLimit,
        MotionValidator, Obstacle, ParamValue, PlanError, PlanResult, PlanSession, PlanStats,
        PlanStatus, Planner, PoseGoal, Problem, Progress, Result, RrtConnect, RrtConnectParams,
        SmoothResult, SmoothStatus, StateValidator, Termination, TimeLimit, TimedTrajectory,
        TrajectorySmoother, Validity,
    };
}

/// A motion planner (OMPL's `base::Planner`): `solve` answers a problem under injected
/// validity until the termination condition says stop.
pub trait Planner {
    /// The name it is registered under.
    fn name(&self) -> &str;

    /// Plans. Errors on a malformed problem or parameters; every outcome, success or not, is
    /// an `Ok` with a [`PlanStatus`].
    fn solve(
        &mut self,
        problem: &Problem,
        validity: &Validity<'_>,
        stop: &dyn Termination,
    ) -> Result<PlanResult>;
}
