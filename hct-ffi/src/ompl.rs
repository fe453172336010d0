//! OMPL 1.5 planners behind [`hct_plan::Planner`], through a `cxx` bridge.
//!
//! The C++ shim (`cpp/ompl_shim.cpp`) builds a real-vector state space with the problem's
//! bounds, installs a state validity checker and a motion validator that call back into the
//! [`Validity`] given to [`Planner::solve`], polls the [`Termination`] (with OMPL's own timer
//! as a backstop), allocates the planner by name, sets its named parameters, seeds OMPL's RNG
//! before anything is created, and returns the (optionally simplified) path.
//!
//! A panic inside a Rust callback is caught (unwinding through C++ would abort), makes every
//! later check fail and the planner stop, and is returned as [`PlanError::Callback`].

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

use hct_plan::{
    MotionValidator, ParamValue, PlanError, PlanResult, PlanStats, PlanStatus, Planner, Problem,
    Progress, Result, StateValidator, Termination, Validity,
};

#[allow(unsafe_code, missing_docs)]
#[cxx::bridge(namespace = "hct_ompl")]
mod ffi {
    /// One planning request.
    struct PlanRequest {
        lower: Vec<f64>,
        upper: Vec<f64>,
        start: Vec<f64>,
        /// Goal states, flattened.
        goals: Vec<f64>,
        goal_tolerance: f64,
        planner: String,
        param_names: Vec<String>,
        param_values: Vec<String>,
        time_limit: f64,
        seed: u32,
        /// Longest valid segment as a fraction of the space's extent (0: OMPL's default).
        resolution: f64,
        simplify: bool,
        simplify_time: f64,
        first_solution: bool,
    }

    /// What came back.
    struct PlanReply {
        status: i32,
        approximate: bool,
        path: Vec<f64>,
        raw_length: f64,
        length: f64,
        states: u32,
    }

    extern "Rust" {
        type Callbacks<'a>;
        fn state_valid(cb: &mut Callbacks<'_>, q: &[f64]) -> bool;
        fn motion_valid(cb: &mut Callbacks<'_>, a: &[f64], b: &[f64]) -> bool;
        fn should_stop(cb: &mut Callbacks<'_>, solved: bool) -> bool;
        fn log_message(level: i32, text: &str);
    }

    unsafe extern "C++" {
        include!("hct-ffi/cpp/ompl_shim.h");
        fn plan(req: &PlanRequest, cb: &mut Callbacks<'_>) -> Result<PlanReply>;
        fn planner_names() -> Vec<String>;
        fn planner_params(planner: &str) -> Result<Vec<String>>;
        fn install_log_handler();
    }
}

/// What the C++ side calls back into during one `solve`.
pub struct Callbacks<'a> {
    state: &'a dyn StateValidator,
    motion: &'a dyn MotionValidator,
    stop: &'a dyn Termination,
    started: Instant,
    state_checks: u64,
    motion_checks: u64,
    /// Times the planner polled its termination condition and was let go on: the
    /// iterations it began.
    polls: u64,
    panic: Option<String>,
}

fn panic_text(p: Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a callback panicked".to_owned())
}

fn state_valid(cb: &mut Callbacks<'_>, q: &[f64]) -> bool {
    if cb.panic.is_some() {
        return false;
    }
    cb.state_checks += 1;
    let state = cb.state;
    match catch_unwind(AssertUnwindSafe(|| state.is_valid(q))) {
        Ok(v) => v,
        Err(p) => {
            cb.panic = Some(panic_text(p));
            false
        }
    }
}

fn motion_valid(cb: &mut Callbacks<'_>, a: &[f64], b: &[f64]) -> bool {
    if cb.panic.is_some() {
        return false;
    }
    cb.motion_checks += 1;
    let motion = cb.motion;
    match catch_unwind(AssertUnwindSafe(|| motion.is_valid_motion(a, b))) {
        Ok(v) => v,
        Err(p) => {
            cb.panic = Some(panic_text(p));
            false
        }
    }
}

fn should_stop(cb: &mut Callbacks<'_>, solved: bool) -> bool {
    if cb.panic.is_some() {
        return true;
    }
    // The iterations begun so far: the polls that let the planner go on.
    let progress = Progress {
        iterations: cb.polls,
        motion_checks: cb.motion_checks,
        started: cb.started,
        solved,
    };
    let stop = cb.stop;
    match catch_unwind(AssertUnwindSafe(|| stop.should_stop(&progress))) {
        Ok(v) => {
            cb.polls += u64::from(!v);
            v
        }
        Err(p) => {
            cb.panic = Some(panic_text(p));
            true
        }
    }
}

fn log_message(level: i32, text: &str) {
    // OMPL's LogLevel: DEV2, DEV1, DEBUG, INFO, WARN, ERROR, NONE.
    match level {
        0 | 1 => log::trace!(target: "ompl", "{text}"),
        2 => log::debug!(target: "ompl", "{text}"),
        3 => log::info!(target: "ompl", "{text}"),
        4 => log::warn!(target: "ompl", "{text}"),
        _ => log::error!(target: "ompl", "{text}"),
    }
}

/// OMPL's RNG seed generator and console are process-wide, and allocating any planner
/// draws seeds: every call into OMPL holds this lock, so a seed gives the same run whatever
/// other threads do.
fn ompl_lock() -> std::sync::MutexGuard<'static, ()> {
    static OMPL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    OMPL.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The OMPL planners this build can allocate (OMPL's class names).
pub fn ompl_planner_names() -> Vec<String> {
    ffi::planner_names()
}

/// An OMPL planner's parameter names. Errors on an unknown planner.
pub fn ompl_planner_params(planner: &str) -> Result<Vec<String>> {
    Ok(ompl_param_ranges(planner)?
        .into_iter()
        .map(|(name, _)| name)
        .collect())
}

/// An OMPL planner's parameters with the range OMPL suggests for each (`"min:step:max"`, or
/// `"a,b,…"` for a choice; empty for none). Errors on an unknown planner.
fn ompl_param_ranges(planner: &str) -> Result<Vec<(String, String)>> {
    let _guard = ompl_lock();
    let raw = ffi::planner_params(planner).map_err(|_| unknown(planner))?;
    Ok(raw
        .into_iter()
        .map(|s| match s.split_once('\t') {
            Some((n, r)) => (n.to_owned(), r.to_owned()),
            None => (s, String::new()),
        })
        .collect())
}

/// Whether `v` is allowed by OMPL's range suggestion `range`. OMPL enforces no range
/// itself (a negative `range` was accepted and solved) and its suggestions are hints for a
/// GUI (PRM's `max_nearest_neighbors` suggests `8:1000` and works with 5), so only what
/// cannot be meant is refused: a negative value where the suggested range starts at 0 or
/// above (lengths, probabilities, counts), and a value off a choice (`0,1` for a flag).
/// Anything where the suggestion does not parse as numbers passes.
fn within_suggestion(v: f64, range: &str) -> std::result::Result<(), String> {
    let nums = |sep: char| -> Option<Vec<f64>> {
        range
            .split(sep)
            .map(|x| x.trim().parse::<f64>().ok())
            .collect()
    };
    if range.contains(':') {
        if let Some(lo) = nums(':').and_then(|n| n.first().copied()) {
            if lo >= 0.0 && v < 0.0 {
                return Err(format!("must be >= 0 (OMPL's suggested range {range})"));
            }
        }
    } else if range.contains(',') {
        if let Some(choices) = nums(',') {
            if !choices.contains(&v) {
                return Err(format!("must be one of {range}"));
            }
        }
    }
    Ok(())
}

fn unknown(planner: &str) -> PlanError {
    PlanError::UnknownPlanner(planner.to_owned(), ompl_planner_names().join(", "))
}

/// hct's own settings of an OMPL run (OMPL's planner parameters are passed through by name).
/// Loads from a settings file by its field names (a field left out keeps its default).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OmplSettings {
    /// Seed of OMPL's RNG (0 is replaced by 1).
    pub seed: u32,
    /// Run OMPL's path simplifier on an exact solution.
    pub simplify: bool,
    /// Time for the simplifier, seconds (0: one pass of each step).
    pub simplify_time: f64,
    /// Goal tolerance (distance in the state space).
    pub goal_tolerance: f64,
    /// Longest valid segment as a fraction of the space's extent (0: OMPL's 1 %). Only
    /// used where OMPL interpolates itself (the last valid state of a failed motion).
    pub resolution: f64,
    /// Optimising planners stop at their first solution (cost threshold +∞).
    pub first_solution: bool,
    /// OMPL's own time limit, a backstop behind the [`Termination`], seconds.
    pub time_limit: f64,
}

impl Default for OmplSettings {
    fn default() -> Self {
        OmplSettings {
            seed: 1,
            simplify: true,
            simplify_time: 0.0,
            goal_tolerance: 1e-6,
            resolution: 0.0,
            first_solution: false,
            time_limit: 3600.0,
        }
    }
}

impl OmplSettings {
    /// Errors unless the times, the goal tolerance and the resolution are finite and ≥ 0
    /// (as [`OmplPlanner::new`] checks them one by one).
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("simplify_time", self.simplify_time),
            ("goal_tolerance", self.goal_tolerance),
            ("resolution", self.resolution),
            ("time_limit", self.time_limit),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(PlanError::InvalidParameter {
                    name: name.to_owned(),
                    value: v,
                    reason: "must be finite and >= 0".to_owned(),
                });
            }
        }
        Ok(())
    }
}

/// An OMPL geometric planner.
#[derive(Debug, Clone, PartialEq)]
pub struct OmplPlanner {
    planner: String,
    name: String,
    params: Vec<(String, String)>,
    /// hct's settings of the run.
    pub settings: OmplSettings,
}

/// The hct-level parameters an OMPL planner accepts besides OMPL's own.
pub const HCT_OMPL_PARAMS: &[&str] = &[
    "seed",
    "simplify",
    "simplify_time",
    "goal_tolerance",
    "resolution",
    "first_solution",
    "time_limit",
];

impl OmplPlanner {
    /// The OMPL planner `planner` (e.g. `"RRTConnect"`, `"BITstar"`) with named parameters:
    /// hct's ([`HCT_OMPL_PARAMS`]) and the planner's own (`range`, `goal_bias`, …, checked
    /// against OMPL's parameter set).
    ///
    /// A seed is a whole number (`ParamValue::Whole`), `simplify` and `first_solution` are
    /// flags, the rest numbers.
    pub fn new(planner: &str, params: &[(&str, ParamValue)]) -> Result<Self> {
        {
            let _guard = ompl_lock();
            ffi::install_log_handler();
        }
        let ranges = ompl_param_ranges(planner)?;
        let known: Vec<String> = ranges.iter().map(|(n, _)| n.clone()).collect();
        let mut p = OmplPlanner {
            planner: planner.to_owned(),
            name: format!("ompl:{planner}"),
            params: Vec::new(),
            settings: OmplSettings::default(),
        };
        for &(k, value) in params {
            let bad = |reason: &str| PlanError::InvalidParameter {
                name: k.to_owned(),
                value: value.as_f64(),
                reason: reason.to_owned(),
            };
            let flag = || {
                value
                    .flag()
                    .ok_or_else(|| bad("must be a flag (ParamValue::Flag)"))
            };
            let s = &mut p.settings;
            if !matches!(k, "seed" | "simplify" | "first_solution") && value.real().is_none() {
                return Err(bad("must be a number"));
            }
            let v = value.as_f64();
            match k {
                "seed" => {
                    s.seed = value
                        .whole()
                        .and_then(|n| u32::try_from(n).ok())
                        .ok_or_else(|| bad("must be a whole number in [0, 2^32)"))?
                }
                "simplify" => s.simplify = flag()?,
                "first_solution" => s.first_solution = flag()?,
                "simplify_time" | "goal_tolerance" | "resolution" | "time_limit"
                    if !(v.is_finite() && v >= 0.0) =>
                {
                    return Err(bad("must be finite and >= 0"))
                }
                "simplify_time" => s.simplify_time = v,
                "goal_tolerance" => s.goal_tolerance = v,
                "resolution" => s.resolution = v,
                "time_limit" => s.time_limit = v,
                _ if known.iter().any(|n| n == k) => {
                    if !v.is_finite() {
                        return Err(bad("must be finite"));
                    }
                    let range = ranges
                        .iter()
                        .find(|(n, _)| n == k)
                        .map_or("", |(_, r)| r.as_str());
                    within_suggestion(v, range).map_err(|r| bad(&r))?;
                    p.params.push((k.to_owned(), value.to_string()));
                }
                _ => {
                    return Err(PlanError::UnknownParameter {
                        planner: p.name.clone(),
                        name: k.to_owned(),
                        known: HCT_OMPL_PARAMS
                            .iter()
                            .map(|s| (*s).to_owned())
                            .chain(known)
                            .collect::<Vec<_>>()
                            .join(", "),
                    })
                }
            }
        }
        Ok(p)
    }
}

impl Planner for OmplPlanner {
    fn name(&self) -> &str {
        &self.name
    }

    fn solve(
        &mut self,
        problem: &Problem,
        validity: &Validity<'_>,
        stop: &dyn Termination,
    ) -> Result<PlanResult> {
        problem.validate()?;
        let dim = problem.dim();
        let started = Instant::now();
        // Start and goals are checked here, the same way for every planner (OMPL's planners
        // differ: some time out on an invalid goal instead of saying so).
        let early = |status| {
            Ok(PlanResult {
                status,
                path: Vec::new(),
                stats: PlanStats {
                    seconds: started.elapsed().as_secs_f64(),
                    ..PlanStats::default()
                },
            })
        };
        let checked = |q: &[f64]| catch_unwind(AssertUnwindSafe(|| validity.state.is_valid(q)));
        match checked(&problem.start) {
            Ok(true) => {}
            Ok(false) => return early(PlanStatus::InvalidStart),
            Err(p) => return Err(PlanError::Callback(panic_text(p))),
        }
        let mut any_goal = false;
        for g in &problem.goals {
            match checked(g) {
                Ok(ok) => any_goal |= ok,
                Err(p) => return Err(PlanError::Callback(panic_text(p))),
            }
        }
        if !any_goal {
            return early(PlanStatus::InvalidGoal);
        }
        let req = ffi::PlanRequest {
            lower: problem.bounds.iter().map(|b| b.0).collect(),
            upper: problem.bounds.iter().map(|b| b.1).collect(),
            start: problem.start.clone(),
            goals: problem.goals.iter().flatten().copied().collect(),
            goal_tolerance: self.settings.goal_tolerance,
            planner: self.planner.clone(),
            param_names: self.params.iter().map(|p| p.0.clone()).collect(),
            param_values: self.params.iter().map(|p| p.1.clone()).collect(),
            time_limit: self.settings.time_limit,
            seed: self.settings.seed,
            resolution: self.settings.resolution,
            simplify: self.settings.simplify,
            simplify_time: self.settings.simplify_time,
            first_solution: self.settings.first_solution,
        };
        let mut cb = Callbacks {
            state: validity.state,
            motion: validity.motion,
            stop,
            started,
            state_checks: 0,
            motion_checks: 0,
            polls: 0,
            panic: None,
        };
        let _guard = ompl_lock();
        let reply = ffi::plan(&req, &mut cb).map_err(|e| PlanError::InvalidParameter {
            name: self.name.clone(),
            value: f64::NAN,
            reason: e.what().to_owned(),
        })?;
        if let Some(msg) = cb.panic {
            return Err(PlanError::Callback(msg));
        }
        let path: Vec<Vec<f64>> = reply.path.chunks(dim).map(<[f64]>::to_vec).collect();
        // OMPL's PlannerStatus::StatusType.
        let status = match reply.status {
            1 => PlanStatus::InvalidStart,
            2 => PlanStatus::InvalidGoal,
            4 | 8 => PlanStatus::Timeout,
            // An approximate solution that misses the goal is not a success.
            5 => PlanStatus::ApproximateSolution,
            6 if !reply.approximate => PlanStatus::ExactSolution,
            6 => PlanStatus::ApproximateSolution,
            _ => PlanStatus::Crash,
        };
        // The approximate path is returned for inspection; its status says it is not a
        // solution.
        let path = match status {
            PlanStatus::ExactSolution | PlanStatus::ApproximateSolution => path,
            _ => Vec::new(),
        };
        Ok(PlanResult {
            status,
            stats: PlanStats {
                iterations: cb.polls,
                motion_checks: cb.motion_checks,
                states: reply.states as usize,
                state_checks: cb.state_checks,
                seconds: started.elapsed().as_secs_f64(),
                raw_length: reply.raw_length,
                length: if path.is_empty() { 0.0 } else { reply.length },
            },
            path,
        })
    }
}
