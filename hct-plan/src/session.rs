//! The bookkeeping every planner repeats, for planners written outside this crate: a
//! [`PlanSession`] validates the problem, checks the start and the goals (the
//! [`PlanStatus::InvalidStart`] / [`PlanStatus::InvalidGoal`] outcomes), counts validity
//! checks and iterations into [`PlanStats`], gives the [`Progress`] a [`Termination`]
//! reads, and finishes with a [`PlanResult`] whose path is re-checked (an invalid state or
//! segment is [`PlanStatus::Crash`], never a silent success; a valid path that misses the
//! goal is an [`PlanStatus::ApproximateSolution`]).
//!
//! ```
//! use hct_plan::prelude::*;
//!
//! /// Tries the straight segment to each goal; nothing else.
//! struct Straight;
//!
//! impl Planner for Straight {
//!     fn name(&self) -> &str {
//!         "straight"
//!     }
//!     fn solve(&mut self, problem: &Problem, v: &Validity<'_>, stop: &dyn Termination) -> Result<PlanResult> {
//!         let mut s = PlanSession::start(problem, v)?;
//!         let goals = match s.valid_goals() {
//!             Ok(goals) => goals,
//!             Err(outcome) => return Ok(outcome),
//!         };
//!         for g in goals {
//!             if s.should_stop(stop) {
//!                 break;
//!             }
//!             s.iterate();
//!             if s.motion_valid(&problem.start, &g) {
//!                 return Ok(s.finish(PlanStatus::ExactSolution, vec![problem.start.clone(), g]));
//!             }
//!         }
//!         Ok(s.finish(PlanStatus::Timeout, Vec::new()))
//!     }
//! }
//!
//! let problem = Problem { bounds: vec![(0.0, 1.0); 2], start: vec![0.1, 0.1], goals: vec![vec![0.9, 0.9]] };
//! let state = FnState(|_: &[f64]| true);
//! let motion = DiscreteMotion { state, resolution: 0.01 };
//! let r = Straight.solve(&problem, &Validity { state: &state, motion: &motion }, &IterationLimit(10))?;
//! assert_eq!(r.status, PlanStatus::ExactSolution);
//! assert!(r.stats.state_checks > 0 && (r.stats.length - 0.8 * 2f64.sqrt()).abs() < 1e-12);
//! # Ok::<(), PlanError>(())
//! ```

use std::time::Instant;

use crate::error::Result;
use crate::problem::{PlanResult, PlanStats, PlanStatus, Problem, Progress, Termination};
use crate::rrt_connect::path_length;
use crate::validity::Validity;

/// One `solve` call's bookkeeping (see the module docs).
pub struct PlanSession<'a> {
    problem: &'a Problem,
    validity: &'a Validity<'a>,
    started: Instant,
    solved: bool,
    /// The statistics so far (iterations, checks; times and lengths are set by
    /// [`finish`](Self::finish)). A planner may add its own counts, e.g. `states`.
    pub stats: PlanStats,
}

impl<'a> PlanSession<'a> {
    /// Starts the clock. Errors on a malformed problem ([`Problem::validate`]).
    pub fn start(problem: &'a Problem, validity: &'a Validity<'a>) -> Result<Self> {
        problem.validate()?;
        Ok(PlanSession {
            problem,
            validity,
            started: Instant::now(),
            solved: false,
            stats: PlanStats::default(),
        })
    }

    /// The valid goals, after checking the start: `Err` holds the finished outcome when the
    /// start is invalid ([`PlanStatus::InvalidStart`]) or every goal is
    /// ([`PlanStatus::InvalidGoal`]) — return it as the planner's `Ok` result.
    pub fn valid_goals(&mut self) -> std::result::Result<Vec<Vec<f64>>, PlanResult> {
        if !self.state_valid(&self.problem.start) {
            return Err(self.finish_ref(PlanStatus::InvalidStart, Vec::new()));
        }
        let problem = self.problem;
        let goals: Vec<Vec<f64>> = problem
            .goals
            .iter()
            .filter(|g| self.state_valid(g))
            .cloned()
            .collect();
        if goals.is_empty() {
            return Err(self.finish_ref(PlanStatus::InvalidGoal, Vec::new()));
        }
        Ok(goals)
    }

    /// Whether `q` is valid, counted as a state check.
    pub fn state_valid(&mut self, q: &[f64]) -> bool {
        self.stats.state_checks += 1;
        self.validity.state.is_valid(q)
    }

    /// Whether the straight motion `a → b` is valid (counted as one motion check; what the
    /// motion validator checks inside is its own).
    pub fn motion_valid(&mut self, a: &[f64], b: &[f64]) -> bool {
        self.stats.motion_checks += 1;
        self.validity.motion.is_valid_motion(a, b)
    }

    /// Counts one main-loop iteration.
    pub fn iterate(&mut self) {
        self.stats.iterations += 1;
    }

    /// Records that an exact solution exists, for a planner that goes on improving it (a
    /// `Termination` such as [`OnSolution`](crate::OnSolution) reads it).
    pub fn mark_solved(&mut self) {
        self.solved = true;
    }

    /// What a [`Termination`] reads now.
    pub fn progress(&self) -> Progress {
        Progress {
            iterations: self.stats.iterations,
            motion_checks: self.stats.motion_checks,
            started: self.started,
            solved: self.solved,
        }
    }

    /// Whether `stop` says stop now.
    pub fn should_stop(&self, stop: &dyn Termination) -> bool {
        stop.should_stop(&self.progress())
    }

    /// The result, with the wall time and the path's length filled in. A path claimed as an
    /// [`PlanStatus::ExactSolution`] is re-checked: a state outside the problem's bounds (or
    /// of the wrong dimension), an invalid state or an invalid segment makes it
    /// [`PlanStatus::Crash`] (a bug, reported, not hidden); a valid path whose ends are not
    /// the start and a goal (within 1e-9 rad) is an [`PlanStatus::ApproximateSolution`]. As
    /// [`PlanResult::path`] says, the path (and its lengths) is kept only for an exact or
    /// approximate solution. `raw_length` keeps a value the planner set, else the length.
    pub fn finish(self, status: PlanStatus, path: Vec<Vec<f64>>) -> PlanResult {
        self.finish_ref(status, path)
    }

    fn finish_ref(&self, status: PlanStatus, mut path: Vec<Vec<f64>>) -> PlanResult {
        let status = match status {
            PlanStatus::ExactSolution if !self.path_valid(&path) => PlanStatus::Crash,
            PlanStatus::ExactSolution if !self.path_ends_right(&path) => {
                PlanStatus::ApproximateSolution
            }
            other => other,
        };
        let mut stats = self.stats;
        if !matches!(
            status,
            PlanStatus::ExactSolution | PlanStatus::ApproximateSolution
        ) {
            path.clear();
            stats.raw_length = 0.0;
        }
        stats.length = path_length(&path);
        if stats.raw_length == 0.0 {
            stats.raw_length = stats.length;
        }
        stats.seconds = self.started.elapsed().as_secs_f64();
        PlanResult {
            status,
            path,
            stats,
        }
    }

    /// Every state within the bounds and valid, every segment valid; not empty.
    fn path_valid(&self, path: &[Vec<f64>]) -> bool {
        let v = self.validity;
        let bounds = &self.problem.bounds;
        let inside = |q: &Vec<f64>| {
            q.len() == bounds.len()
                && q.iter()
                    .zip(bounds)
                    .all(|(x, (lo, hi))| (*lo..=*hi).contains(x))
        };
        !path.is_empty()
            && path.iter().all(|q| inside(q) && v.state.is_valid(q))
            && path
                .windows(2)
                .all(|w| v.motion.is_valid_motion(&w[0], &w[1]))
    }

    /// The path starts at the start and ends at a goal, within 1e-9.
    fn path_ends_right(&self, path: &[Vec<f64>]) -> bool {
        let near = |a: &[f64], b: &[f64]| {
            a.len() == b.len()
                && a.iter()
                    .zip(b)
                    .map(|(x, y)| (x - y) * (x - y))
                    .sum::<f64>()
                    .sqrt()
                    <= 1e-9
        };
        let (Some(first), Some(last)) = (path.first(), path.last()) else {
            return false;
        };
        near(first, &self.problem.start) && self.problem.goals.iter().any(|g| near(last, g))
    }
}
