//! Planning problems, outcomes and termination conditions (OMPL's shape).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::error::{PlanError, Result};

/// The largest magnitude of a joint bound [`Problem::validate`] accepts (radians or metres:
/// ±10^4 is some 1600 turns; ±10^12 passed before and every planner behind it aborted or
/// hung on segments of that length).
pub const MAX_BOUND: f64 = 1e4;

/// A joint-space query: bounds per joint, a start, and one or more goal states.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Problem {
    /// `(lower, upper)` per joint.
    pub bounds: Vec<(f64, f64)>,
    /// Start configuration.
    pub start: Vec<f64>,
    /// Goal configurations (reaching any one solves the problem).
    pub goals: Vec<Vec<f64>>,
}

impl Problem {
    /// Number of joints.
    pub fn dim(&self) -> usize {
        self.bounds.len()
    }

    /// Errors on empty or inverted bounds, wrong dimensions, non-finite values, or a start
    /// or goal outside the bounds. (A start or goal in collision is an outcome:
    /// [`PlanStatus::InvalidStart`] / [`PlanStatus::InvalidGoal`].)
    pub fn validate(&self) -> Result<()> {
        let bad = |field, reason: String| Err(PlanError::InvalidProblem { field, reason });
        if self.bounds.is_empty() {
            return bad("bounds", "no joints".to_owned());
        }
        for (i, &(lo, hi)) in self.bounds.iter().enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return bad(
                    "bounds",
                    format!("joint {i}: ({lo}, {hi}) is not a finite range"),
                );
            }
            if lo.abs().max(hi.abs()) > MAX_BOUND {
                return bad(
                    "bounds",
                    format!("joint {i}: ({lo}, {hi}) reaches beyond ±{MAX_BOUND}"),
                );
            }
        }
        if self.goals.is_empty() {
            return bad("goals", "no goal state".to_owned());
        }
        for (field, q) in
            std::iter::once(("start", &self.start)).chain(self.goals.iter().map(|g| ("goals", g)))
        {
            if q.len() != self.dim() {
                return bad(
                    field,
                    format!("has {} values for {} joints", q.len(), self.dim()),
                );
            }
            for (i, (&v, &(lo, hi))) in q.iter().zip(&self.bounds).enumerate() {
                if !v.is_finite() {
                    return bad(field, format!("joint {i} is {v}"));
                }
                if v < lo || v > hi {
                    return bad(field, format!("joint {i} = {v} is outside [{lo}, {hi}]"));
                }
            }
        }
        Ok(())
    }
}

/// How a planning call ended (OMPL's `PlannerStatus`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlanStatus {
    /// The start state is in collision.
    InvalidStart,
    /// Every goal state is in collision.
    InvalidGoal,
    /// Terminated before a solution.
    Timeout,
    /// A path that ends near, not at, a goal. Not a success.
    ApproximateSolution,
    /// A valid path from the start to a goal.
    ExactSolution,
    /// Proven impossible (not claimed by sampling planners).
    Infeasible,
    /// The planner's final re-check found an invalid segment: a bug, reported, not hidden.
    Crash,
}

impl PlanStatus {
    /// Whether the result is a usable path.
    pub fn is_solved(self) -> bool {
        self == PlanStatus::ExactSolution
    }
}

/// Counters a planner reports.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PlanStats {
    /// Main-loop iterations (what [`IterationLimit`] counts).
    pub iterations: u64,
    /// Motion checks: calls of the motion validator, by the search and by the path's
    /// simplification (what [`MotionCheckLimit`] counts; the same unit under every planner).
    #[serde(default)]
    pub motion_checks: u64,
    /// States in the trees (or roadmap).
    pub states: usize,
    /// State validity checks.
    pub state_checks: u64,
    /// Wall time, seconds.
    pub seconds: f64,
    /// Path length (joint-space Euclidean) before simplification.
    pub raw_length: f64,
    /// Path length after simplification.
    pub length: f64,
}

/// A planning result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanResult {
    /// Outcome.
    pub status: PlanStatus,
    /// Waypoints from the start to the goal (empty unless solved).
    pub path: Vec<Vec<f64>>,
    /// Statistics.
    pub stats: PlanStats,
}

/// What a termination condition sees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// The planner's main-loop iterations so far.
    pub iterations: u64,
    /// Motion checks so far (calls of the motion validator).
    pub motion_checks: u64,
    /// When planning began.
    pub started: Instant,
    /// Whether an exact solution exists yet.
    pub solved: bool,
}

/// When to stop planning. Conditions compose with [`Termination::or`].
pub trait Termination {
    /// `true` to stop now.
    fn should_stop(&self, progress: &Progress) -> bool;

    /// Stops when either condition does.
    fn or<T: Termination>(self, other: T) -> Either<Self, T>
    where
        Self: Sized,
    {
        Either(self, other)
    }
}

/// Stops after a wall-clock duration. (Time limits make runs depend on the machine: use an
/// [`IterationLimit`] where results must repeat.)
#[derive(Debug, Clone, Copy)]
pub struct TimeLimit(pub Duration);

impl Termination for TimeLimit {
    fn should_stop(&self, p: &Progress) -> bool {
        p.started.elapsed() >= self.0
    }
}

/// Stops after this many of the planner's own main-loop iterations: RRT-Connect's
/// sample–extend–connect rounds; through hct-ffi's OMPL bridge, the times the planner polled
/// its termination condition and went on (OMPL's tree planners poll it once per iteration;
/// a planner that polls it from a second thread as well, as PRM does, counts those polls
/// too, so its count depends on time). What an iteration costs differs between planners,
/// so a swap of planners under the same limit changes the budget: compare planners under a
/// [`MotionCheckLimit`] or a [`TimeLimit`].
#[derive(Debug, Clone, Copy)]
pub struct IterationLimit(pub u64);

impl Termination for IterationLimit {
    fn should_stop(&self, p: &Progress) -> bool {
        p.iterations >= self.0
    }
}

/// Stops after this many motion checks (calls of the motion validator): the same unit under
/// every planner, native or OMPL, and deterministic, so the budget of a planner swap. It is
/// read when the planner polls its termination, so the checks of one step (a connection's
/// extensions) may run a little past it; OMPL's path simplification runs under its own
/// time budget (`simplify_time`), not this one, while the native shortcutting stops at it.
#[derive(Debug, Clone, Copy)]
pub struct MotionCheckLimit(pub u64);

impl Termination for MotionCheckLimit {
    fn should_stop(&self, p: &Progress) -> bool {
        p.motion_checks >= self.0
    }
}

/// Stops at the first exact solution (the default for non-optimising planners).
#[derive(Debug, Clone, Copy)]
pub struct OnSolution;

impl Termination for OnSolution {
    fn should_stop(&self, p: &Progress) -> bool {
        p.solved
    }
}

/// Stops when the flag is set (from another thread, say).
#[derive(Debug, Clone, Default)]
pub struct Cancel(pub Arc<AtomicBool>);

impl Termination for Cancel {
    fn should_stop(&self, _: &Progress) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// Either of two conditions.
#[derive(Debug, Clone)]
pub struct Either<A, B>(pub A, pub B);

impl<A: Termination, B: Termination> Termination for Either<A, B> {
    fn should_stop(&self, p: &Progress) -> bool {
        self.0.should_stop(p) || self.1.should_stop(p)
    }
}

impl<T: Termination + ?Sized> Termination for &T {
    fn should_stop(&self, p: &Progress) -> bool {
        (**self).should_stop(p)
    }
}

impl<T: Termination + ?Sized> Termination for Box<T> {
    fn should_stop(&self, p: &Progress) -> bool {
        (**self).should_stop(p)
    }
}
