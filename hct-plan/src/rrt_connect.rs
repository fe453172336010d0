//! Native RRT-Connect (Kuffner & LaValle 2000) with goal bias, k-d-tree nearest neighbours,
//! seeded shortcutting and a final re-check of every segment.

use std::cell::Cell;
use std::time::Instant;

use hct_geom::rng::SplitMix64;

use crate::error::{PlanError, Result};
use crate::nn::KdTree;
use crate::problem::{PlanResult, PlanStats, PlanStatus, Problem, Progress, Termination};
use crate::validity::{MotionValidator, Validity};
use crate::Planner;

/// RRT-Connect's parameters. Loads from a file: a field left out takes its default, an
/// unknown one is an error.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RrtConnectParams {
    /// Longest extension step, radians (joint-space Euclidean); 0 means 0.2 × the bounds'
    /// diagonal, OMPL's default.
    pub range: f64,
    /// Probability of growing the start tree towards a goal rather than a random sample.
    pub goal_bias: f64,
    /// Random shortcut attempts after a solution (0: keep the raw path).
    pub shortcut_attempts: u32,
    /// Seed; the same seed (and an iteration-based termination) gives the same run.
    pub seed: u64,
    /// Independent searches (each with its own seed drawn from `seed`), the shortest
    /// shortcut path of those that finish kept (1: one search, the classic planner). RRT-
    /// Connect returns the first path its trees meet on, and in a cluttered cell that is
    /// often a wide swing: a person's forearm across a JAKA's path gave detours of 6.5–9.7
    /// rad in joint space against 1.0 for the direct motion, 10–12 s of motion. A search
    /// costs milliseconds, so several fit a replan's deadline; when the termination ends
    /// a later search, the best path so far is returned (then the count that finished
    /// depends on the termination, as any time-limited run does).
    pub best_of: u32,
}

impl Default for RrtConnectParams {
    fn default() -> Self {
        RrtConnectParams {
            range: 0.0,
            goal_bias: 0.05,
            shortcut_attempts: 100,
            seed: 1,
            best_of: 1,
        }
    }
}

impl RrtConnectParams {
    /// Errors unless `goal_bias` lies in `[0, 1]` and `range` is finite and ≥ 0
    /// ([`PlanError::InvalidParameter`], naming the parameter).
    pub fn validate(&self) -> Result<()> {
        if !(0.0..=1.0).contains(&self.goal_bias) {
            return Err(PlanError::InvalidParameter {
                name: "goal_bias".to_owned(),
                value: self.goal_bias,
                reason: "must be in [0, 1]".to_owned(),
            });
        }
        if !(self.range.is_finite() && self.range >= 0.0) {
            return Err(PlanError::InvalidParameter {
                name: "range".to_owned(),
                value: self.range,
                reason: "must be finite and >= 0 (0: 0.2 × the bounds' diagonal)".to_owned(),
            });
        }
        Ok(())
    }
}

/// The RRT-Connect planner.
#[derive(Debug, Clone, Default)]
pub struct RrtConnect {
    /// Parameters.
    pub params: RrtConnectParams,
}

struct Tree {
    nodes: Vec<f64>,
    parents: Vec<usize>,
    index: KdTree,
    dim: usize,
}

impl Tree {
    fn new(dim: usize) -> Self {
        Tree {
            nodes: Vec::new(),
            parents: Vec::new(),
            index: KdTree::new(dim),
            dim,
        }
    }
    /// Adds a state under `parent`; `None` (nothing added) for a state the index rejects,
    /// one of another dimension or with a non-finite coordinate, which a validated problem
    /// does not produce.
    fn add(&mut self, q: &[f64], parent: usize) -> Option<usize> {
        let id = self.index.insert(q).ok()?;
        self.nodes.extend_from_slice(q);
        self.parents.push(parent);
        Some(id)
    }
    fn q(&self, i: usize) -> &[f64] {
        &self.nodes[i * self.dim..(i + 1) * self.dim]
    }
    fn path_to_root(&self, mut i: usize) -> Vec<Vec<f64>> {
        let mut out = vec![self.q(i).to_vec()];
        while self.parents[i] != usize::MAX {
            i = self.parents[i];
            out.push(self.q(i).to_vec());
        }
        out
    }
}

#[derive(PartialEq)]
enum Grow {
    Trapped,
    Advanced(usize),
    Reached(usize),
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// Joint-space length of a path (`0.0` for fewer than two states: a float `sum` of
/// nothing is `-0.0`).
pub fn path_length(path: &[Vec<f64>]) -> f64 {
    path.windows(2)
        .map(|w| dist(&w[0], &w[1]))
        .fold(0.0, |a, b| a + b)
}

fn extend(tree: &mut Tree, target: &[f64], range: f64, v: &Validity<'_>, checks: &mut u64) -> Grow {
    let Some((near, d2)) = tree.index.nearest(target) else {
        return Grow::Trapped;
    };
    let d = d2.sqrt();
    let from = tree.q(near).to_vec();
    let (new, reached) = if d <= range {
        (target.to_vec(), true)
    } else {
        let s = range / d;
        (
            from.iter()
                .zip(target)
                .map(|(a, b)| a + (b - a) * s)
                .collect(),
            false,
        )
    };
    *checks += 1;
    if !v.state.is_valid(&new) || !v.motion.is_valid_motion(&from, &new) {
        return Grow::Trapped;
    }
    let Some(id) = tree.add(&new, near) else {
        return Grow::Trapped;
    };
    if reached {
        Grow::Reached(id)
    } else {
        Grow::Advanced(id)
    }
}

/// Random shortcutting: pick two waypoints, or points on two segments, and splice in the
/// straight motion between them when it and the pieces of the cut segments are valid.
/// Seeded.
pub fn shortcut(path: &mut Vec<Vec<f64>>, v: &Validity<'_>, attempts: u32, rng: &mut SplitMix64) {
    shortcut_until(path, v, attempts, rng, &mut || false);
}

/// [`shortcut`], stopping before an attempt once `stop()` says so (a deadline): what is
/// left is the path as shortened so far, every segment checked.
pub fn shortcut_until(
    path: &mut Vec<Vec<f64>>,
    v: &Validity<'_>,
    attempts: u32,
    rng: &mut SplitMix64,
    stop: &mut dyn FnMut() -> bool,
) {
    for _ in 0..attempts {
        if stop() {
            return;
        }
        if path.len() < 3 {
            return;
        }
        let n = path.len();
        let i = (rng.next_u64() % (n as u64 - 1)) as usize;
        let j = (rng.next_u64() % (n as u64 - 1)) as usize;
        let (i, j) = (i.min(j), i.max(j));
        if j <= i + 1 {
            continue;
        }
        // Points a fraction along segments i→i+1 and j→j+1.
        let (ti, tj) = (rng.uniform(), rng.uniform());
        let lerp = |a: &[f64], b: &[f64], t: f64| -> Vec<f64> {
            a.iter().zip(b).map(|(x, y)| x + (y - x) * t).collect()
        };
        let a = lerp(&path[i], &path[i + 1], ti);
        let b = lerp(&path[j], &path[j + 1], tj);
        let before = path_length(&[&[a.clone()][..], &path[i + 1..=j], &[b.clone()][..]].concat());
        // The pieces of the two cut segments are checked again too: a discrete motion
        // check samples a sub-segment at other points than the segment it was cut from.
        if dist(&a, &b) + 1e-12 < before
            && v.motion.is_valid_motion(&a, &b)
            && (ti == 0.0 || v.motion.is_valid_motion(&path[i], &a))
            && v.motion.is_valid_motion(&b, &path[j + 1])
        {
            let mut next = path[..=i].to_vec();
            if ti > 0.0 {
                next.push(a);
            }
            next.push(b);
            next.extend_from_slice(&path[j + 1..]);
            *path = next;
        }
    }
}

impl Planner for RrtConnect {
    fn name(&self) -> &str {
        "rrt_connect"
    }

    fn solve(
        &mut self,
        problem: &Problem,
        v: &Validity<'_>,
        stop: &dyn Termination,
    ) -> Result<PlanResult> {
        problem.validate()?;
        let p = self.params;
        p.validate()?;
        let started = Instant::now();
        let mut stats = PlanStats::default();
        // Every motion check counted, the search's and the shortcuts' alike.
        let counted = CountedMotion {
            inner: v.motion,
            checks: Cell::new(0),
        };
        let v = &Validity {
            state: v.state,
            motion: &counted,
        };
        let done = |status, path: Vec<Vec<f64>>, mut stats: PlanStats| {
            stats.seconds = started.elapsed().as_secs_f64();
            stats.motion_checks = counted.checks.get();
            Ok(PlanResult {
                status,
                path,
                stats,
            })
        };
        let goals = match valid_roots(problem, v, &mut stats) {
            Ok(goals) => goals,
            Err(status) => return done(status, Vec::new(), stats),
        };
        // A direct connection first: many queries need nothing else.
        if let Some(path) = direct(problem, &goals, v) {
            stats.raw_length = path_length(&path);
            stats.length = stats.raw_length;
            return done(PlanStatus::ExactSolution, path, stats);
        }
        let searches = Searches {
            problem,
            goals: &goals,
            v,
            stop,
            range: extension_range(problem, p.range),
            params: p,
            started,
            motion_checks: &counted.checks,
        };
        let Some(path) = searches.best(&mut stats) else {
            return done(PlanStatus::Timeout, Vec::new(), stats);
        };
        stats.length = path_length(&path);
        // Final re-check of every segment of what is returned.
        let ok = path.iter().all(|q| v.state.is_valid(q))
            && path
                .windows(2)
                .all(|w| v.motion.is_valid_motion(&w[0], &w[1]));
        let status = if ok {
            PlanStatus::ExactSolution
        } else {
            PlanStatus::Crash
        };
        done(status, if ok { path } else { Vec::new() }, stats)
    }
}

/// A motion validator that counts its calls (for [`Progress::motion_checks`]).
struct CountedMotion<'a> {
    inner: &'a dyn MotionValidator,
    checks: Cell<u64>,
}

impl MotionValidator for CountedMotion<'_> {
    fn is_valid_motion(&self, a: &[f64], b: &[f64]) -> bool {
        self.checks.set(self.checks.get() + 1);
        self.inner.is_valid_motion(a, b)
    }
}

/// What a search tells its termination besides its iterations: when planning began,
/// whether an earlier search found a path, and the motion checks so far.
struct Clock<'a> {
    started: Instant,
    solved: bool,
    motion_checks: &'a Cell<u64>,
}

impl Clock<'_> {
    fn progress(&self, iterations: u64) -> Progress {
        Progress {
            iterations,
            motion_checks: self.motion_checks.get(),
            started: self.started,
            solved: self.solved,
        }
    }
}

/// The valid goals, or the status that ends the query: an invalid start, no valid goal.
fn valid_roots<'p>(
    problem: &'p Problem,
    v: &Validity<'_>,
    stats: &mut PlanStats,
) -> std::result::Result<Vec<&'p Vec<f64>>, PlanStatus> {
    stats.state_checks += 1;
    if !v.state.is_valid(&problem.start) {
        return Err(PlanStatus::InvalidStart);
    }
    let goals: Vec<&Vec<f64>> = problem
        .goals
        .iter()
        .filter(|g| {
            stats.state_checks += 1;
            v.state.is_valid(g)
        })
        .collect();
    if goals.is_empty() {
        return Err(PlanStatus::InvalidGoal);
    }
    Ok(goals)
}

/// The straight motion from the start to the first goal it reaches validly.
fn direct(problem: &Problem, goals: &[&Vec<f64>], v: &Validity<'_>) -> Option<Vec<Vec<f64>>> {
    goals
        .iter()
        .find(|g| v.motion.is_valid_motion(&problem.start, g))
        .map(|g| vec![problem.start.clone(), g.to_vec()])
}

/// The extension step: `range`, or 0.2 × the bounds' diagonal when it is 0.
fn extension_range(problem: &Problem, range: f64) -> f64 {
    if range > 0.0 {
        return range;
    }
    let diag = problem
        .bounds
        .iter()
        .map(|(lo, hi)| (hi - lo) * (hi - lo))
        .sum::<f64>()
        .sqrt();
    0.2 * diag.max(1e-9)
}

/// `best_of` searches of one query and what they share.
struct Searches<'a> {
    problem: &'a Problem,
    goals: &'a [&'a Vec<f64>],
    v: &'a Validity<'a>,
    stop: &'a dyn Termination,
    range: f64,
    params: RrtConnectParams,
    started: Instant,
    motion_checks: &'a Cell<u64>,
}

impl Searches<'_> {
    /// The shortest shortcut path of the searches that finish (the first seeded by
    /// `seed`, the others by seeds drawn from it); `None` when the first does not.
    fn best(&self, stats: &mut PlanStats) -> Option<Vec<Vec<f64>>> {
        let p = self.params;
        let mut best: Option<Vec<Vec<f64>>> = None;
        let mut seeds = SplitMix64::new(p.seed);
        for k in 0..p.best_of.max(1) {
            let seed = if k == 0 { p.seed } else { seeds.next_u64() };
            let clock = Clock {
                started: self.started,
                solved: best.is_some(),
                motion_checks: self.motion_checks,
            };
            let Some(path) = search(
                self.problem,
                self.goals,
                self.v,
                self.stop,
                self.range,
                seed,
                p,
                &clock,
                stats,
            ) else {
                break;
            };
            if best
                .as_ref()
                .is_none_or(|b| path_length(&path) < path_length(b))
            {
                best = Some(path);
            }
        }
        best
    }
}

/// One RRT-Connect search with `seed`, its path shortcut; `None` when `stop` ends it first
/// (`clock.solved`: an earlier search found a path, which `stop` is told). Adds to `stats`
/// (iterations, checks, states; the raw length of the first path found).
#[allow(clippy::too_many_arguments)]
fn search(
    problem: &Problem,
    goals: &[&Vec<f64>],
    v: &Validity<'_>,
    stop: &dyn Termination,
    range: f64,
    seed: u64,
    p: RrtConnectParams,
    clock: &Clock<'_>,
    stats: &mut PlanStats,
) -> Option<Vec<Vec<f64>>> {
    let dim = problem.dim();
    let mut rng = SplitMix64::new(seed);
    let mut start_tree = Tree::new(dim);
    // The roots of a validated problem are finite states of its dimension: always added.
    let _ = start_tree.add(&problem.start, usize::MAX);
    let mut goal_tree = Tree::new(dim);
    for g in goals {
        let _ = goal_tree.add(g, usize::MAX);
    }
    let mut solution: Option<Vec<Vec<f64>>> = None;
    let mut a_is_start = true;
    let mut sample = vec![0.0; dim];
    while solution.is_none() {
        if stop.should_stop(&clock.progress(stats.iterations)) {
            stats.states += start_tree.nodes.len() / dim + goal_tree.nodes.len() / dim;
            return None;
        }
        stats.iterations += 1;
        if a_is_start && rng.uniform() < p.goal_bias {
            let g = goals[(rng.next_u64() % goals.len() as u64) as usize];
            sample.copy_from_slice(g);
        } else {
            for (s, &(lo, hi)) in sample.iter_mut().zip(&problem.bounds) {
                *s = rng.range(lo, hi);
            }
        }
        let (ta, tb) = if a_is_start {
            (&mut start_tree, &mut goal_tree)
        } else {
            (&mut goal_tree, &mut start_tree)
        };
        let new = match extend(ta, &sample, range, v, &mut stats.state_checks) {
            Grow::Trapped => None,
            Grow::Advanced(i) | Grow::Reached(i) => Some(i),
        };
        if let Some(new) = new {
            let target = ta.q(new).to_vec();
            // Connect: grow the other tree towards the new state until it is reached or
            // trapped.
            loop {
                match extend(tb, &target, range, v, &mut stats.state_checks) {
                    Grow::Trapped => break,
                    // A long connection (many extensions, each a motion check) must not run
                    // past the termination either; asked between its extensions, so an
                    // iteration the termination allowed still tries to connect.
                    Grow::Advanced(_) => {
                        if stop.should_stop(&clock.progress(stats.iterations)) {
                            stats.states += ta.nodes.len() / dim + tb.nodes.len() / dim;
                            return None;
                        }
                        continue;
                    }
                    Grow::Reached(j) => {
                        let mut from_a = ta.path_to_root(new);
                        from_a.reverse();
                        let to_b = tb.path_to_root(j);
                        let mut path = from_a;
                        path.extend(to_b.into_iter().skip(1));
                        if !a_is_start {
                            path.reverse();
                        }
                        solution = Some(path);
                        break;
                    }
                }
            }
        }
        a_is_start = !a_is_start;
    }
    let mut path = solution.unwrap_or_default();
    stats.states += start_tree.nodes.len() / dim + goal_tree.nodes.len() / dim;
    if stats.raw_length == 0.0 {
        stats.raw_length = path_length(&path);
    }
    // The termination bounds the shortcutting too, asked as while searching: the path is
    // not yet returned, so `solved` stays what it was (`OnSolution` still gets a shortcut
    // path; a deadline or a cancel stops the attempts where they are).
    let iterations = stats.iterations;
    shortcut_until(&mut path, v, p.shortcut_attempts, &mut rng, &mut || {
        stop.should_stop(&clock.progress(iterations))
    });
    Some(path)
}
