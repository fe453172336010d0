//! A smooth command profile within the servo limits: the QP (solved by Clarabel) that turns a
//! scheduler's gaze target into the next cycle's set-point.
//!
//! Per axis, over `cycles` cycles of `substeps` constant-acceleration pieces each, choose the
//! accelerations `a` minimising
//!
//! `Σ_k (θ_k − θ*)² + w_j Σ_k ((a_k − a_{k−1}) h)² + w_v ω_K²`
//!
//! subject to `|a_k| ≤ a_max`, `|ω_k| ≤ v_max` and `θ_lo ≤ θ_k ≤ θ_hi` at every piece end,
//! from the axis's current angle and rate, with `θ_k = θ_0 + k h ω_0 + h² Σ_{i<k} (k − i − ½) a_i`
//! and `ω_k = ω_0 + h Σ_{i<k} a_i` (exact for piecewise-constant acceleration). The command is
//! `θ` after one cycle: reachable within the limits by construction, and a jerk-penalised
//! approach instead of a jump to a far target. Receding horizon: re-solved every cycle.
//!
//! Clarabel gets the sparse form: the accelerations and the states as variables, the
//! dynamics `ω_{k+1} = ω_k + h a_k`, `θ_{k+1} = θ_k + h ω_k + ½ h² a_k` as equalities, each
//! bound a row of one entry. A loop keeps one solver per axis ([`AxisQp`], inside
//! [`Smoothed`]) and hands it only the new linear term and right-hand side each cycle.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
};

use hct_core::mount::{PanTiltMount, PanTiltState};

use crate::error::{GazeError, Result};
use crate::scheduler::{GazeDecision, GazeInput, GazeScheduler};

/// Settings of the command QP.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SmoothSettings {
    /// Cycles of look-ahead.
    pub cycles: usize,
    /// Constant-acceleration pieces per cycle.
    pub substeps: usize,
    /// Weight of the jerk term.
    pub jerk_weight: f64,
    /// Weight of the final rate (arrive at rest).
    pub rest_weight: f64,
}

impl Default for SmoothSettings {
    fn default() -> Self {
        SmoothSettings {
            cycles: 3,
            substeps: 4,
            jerk_weight: 1e-4,
            rest_weight: 1e-2,
        }
    }
}

impl SmoothSettings {
    /// Errors unless `cycles` and `substeps` are at least 1 and both weights finite and
    /// ≥ 0.
    pub fn validate(&self) -> Result<()> {
        if self.cycles == 0
            || self.substeps == 0
            || !(self.jerk_weight.is_finite() && self.jerk_weight >= 0.0)
            || !(self.rest_weight.is_finite() && self.rest_weight >= 0.0)
        {
            return Err(GazeError::InvalidSetting {
                name: "smooth",
                reason: format!(
                    "cycles, substeps >= 1 and finite weights >= 0, got {} cycles, {} substeps, \
                     weights {} and {}",
                    self.cycles, self.substeps, self.jerk_weight, self.rest_weight
                ),
            });
        }
        Ok(())
    }
}

/// How one axis's command came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SmoothOutcome {
    /// Clarabel solved the QP.
    Solved,
    /// The QP had no solution (a state already past its limits): the raw target, clamped to
    /// what one cycle can reach, was used.
    Fallback,
}

/// The command QP of one axis in Clarabel's form, `min ½ xᵀPx + qᵀx` s.t. `A x + s = b`,
/// `s ∈ {0}^{2n} × ℝ₊^{6n}`, over `x = (a_0, ω_1, θ_1, a_1, ω_2, θ_2, …)`: the
/// accelerations and the states they lead to, tied by the dynamics as equalities (the
/// sparse form: every row has at most four entries, so the KKT system factors with little
/// fill, where the condensed form in the accelerations alone is dense). `P` and `A` depend
/// only on the settings and `h = dt / substeps`; `q` and `b` on the axis's state, target,
/// range and limits.
struct AxisProblem {
    p: CscMatrix<f64>,
    q: Vec<f64>,
    a: CscMatrix<f64>,
    b: Vec<f64>,
    n: usize,
    substeps: usize,
}

/// Where `a_k`, `ω_{k+1}` and `θ_{k+1}` sit in `x`.
fn acc(k: usize) -> usize {
    3 * k
}
fn vel(k: usize) -> usize {
    3 * k + 1
}
fn pos(k: usize) -> usize {
    3 * k + 2
}

/// One mount axis's state: its angle (rad) and rate (rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisState {
    /// Angle, radians.
    pub angle: f64,
    /// Rate, radians per second.
    pub rate: f64,
}

/// One mount axis's limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisLimits {
    /// The angles it reaches, radians (`lo ≤ hi`).
    pub range: (f64, f64),
    /// Top speed, radians per second.
    pub max_speed: f64,
    /// Top acceleration, radians per second².
    pub max_accel: f64,
}

/// Checks a smoothing call's input, limits and settings.
fn check_axis_input(
    state: AxisState,
    target: f64,
    limits: &AxisLimits,
    dt: f64,
    s: &SmoothSettings,
) -> Result<()> {
    let AxisState { angle, rate } = state;
    let AxisLimits {
        range,
        max_speed,
        max_accel,
    } = *limits;
    if !(range.0.is_finite() && range.1.is_finite() && range.0 <= range.1)
        || !(max_speed.is_finite() && max_speed > 0.0 && max_accel.is_finite() && max_accel > 0.0)
    {
        return Err(GazeError::InvalidSetting {
            name: "smooth limits",
            reason: format!(
                "range {range:?} must be finite with lo <= hi, speed {max_speed} and acceleration {max_accel} finite and > 0"
            ),
        });
    }
    if !(angle.is_finite() && rate.is_finite() && target.is_finite() && dt.is_finite() && dt > 0.0)
    {
        return Err(GazeError::NonFinite {
            what: "command smoothing input",
        });
    }
    s.validate()
}

/// Builds the QP of one axis (input already checked; `target` already clamped).
fn axis_problem(
    state: AxisState,
    target: f64,
    limits: &AxisLimits,
    dt: f64,
    s: &SmoothSettings,
) -> AxisProblem {
    let AxisState { angle, rate } = state;
    let AxisLimits {
        range,
        max_speed,
        max_accel,
    } = *limits;
    let n = s.cycles * s.substeps;
    let h = dt / s.substeps as f64;
    let vars = 3 * n;
    // Objective: Σ_k (θ_k − θ*)² + w_j h² Σ_k (a_k − a_{k−1})² + w_v ω_n² (upper triangle).
    let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    let mut q = vec![0.0; vars];
    for k in 0..n {
        pi.push(pos(k));
        pj.push(pos(k));
        pv.push(2.0);
        q[pos(k)] = -2.0 * target;
    }
    let wj = 2.0 * s.jerk_weight * h * h;
    for k in 1..n {
        for (i, j, v) in [
            (acc(k - 1), acc(k - 1), wj),
            (acc(k), acc(k), wj),
            (acc(k - 1), acc(k), -wj),
        ] {
            pi.push(i);
            pj.push(j);
            pv.push(v);
        }
    }
    pi.push(vel(n - 1));
    pj.push(vel(n - 1));
    pv.push(2.0 * s.rest_weight);
    // Dynamics (2n equalities), exact for piecewise-constant acceleration:
    // ω_{k+1} = ω_k + h a_k, θ_{k+1} = θ_k + h ω_k + ½ h² a_k, from (θ_0, ω_0) = (angle, rate).
    let (mut ai, mut aj, mut av) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::with_capacity(8 * n);
    let mut entry = |i: usize, j: usize, v: f64| {
        ai.push(i);
        aj.push(j);
        av.push(v);
    };
    for k in 0..n {
        let (rw, rt) = (2 * k, 2 * k + 1);
        entry(rw, vel(k), 1.0);
        entry(rw, acc(k), -h);
        entry(rt, pos(k), 1.0);
        entry(rt, acc(k), -0.5 * h * h);
        if k == 0 {
            b.push(rate);
            b.push(angle + h * rate);
        } else {
            entry(rw, vel(k - 1), -1.0);
            entry(rt, pos(k - 1), -1.0);
            entry(rt, vel(k - 1), -h);
            b.push(0.0);
            b.push(0.0);
        }
    }
    // Bounds (6n inequalities): |a| ≤ a_max, |ω| ≤ v_max, θ in range.
    for k in 0..n {
        for (j, hi, lo) in [
            (acc(k), max_accel, max_accel),
            (vel(k), max_speed, max_speed),
            (pos(k), range.1, -range.0),
        ] {
            let r = b.len();
            entry(r, j, 1.0);
            b.push(hi);
            entry(r + 1, j, -1.0);
            b.push(lo);
        }
    }
    AxisProblem {
        p: CscMatrix::new_from_triplets(vars, vars, pi, pj, pv),
        q,
        a: CscMatrix::new_from_triplets(b.len(), vars, ai, aj, av),
        b,
        n,
        substeps: s.substeps,
    }
}

/// Clarabel's settings for the command QP: presolve off and structural zeros kept, so
/// that a kept solver accepts new `q` and `b` ([`AxisQp`]); the same for a fresh solve, so
/// both give the same answer.
fn qp_settings() -> Result<clarabel::solver::DefaultSettings<f64>> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .build()
        .map_err(|e| GazeError::InvalidSetting {
            name: "clarabel settings",
            reason: format!("{e:?}"),
        })
}

fn new_solver(pr: &AxisProblem) -> Result<DefaultSolver<f64>> {
    let cones = [ZeroConeT(2 * pr.n), NonnegativeConeT(6 * pr.n)];
    DefaultSolver::new(&pr.p, &pr.q, &pr.a, &pr.b, &cones, qp_settings()?).map_err(|e| {
        GazeError::InvalidSetting {
            name: "command QP",
            reason: format!("{e:?}"),
        }
    })
}

/// Reads the set-point after one cycle from a solved QP, or falls back.
fn read_out(
    solver: &DefaultSolver<f64>,
    pr: &AxisProblem,
    angle: f64,
    target: f64,
    limits: &AxisLimits,
    dt: f64,
) -> (f64, SmoothOutcome) {
    let (range, max_speed) = (limits.range, limits.max_speed);
    let solved = matches!(
        solver.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    );
    match solver.solution.x.get(pos(pr.substeps - 1)) {
        Some(theta) if solved && theta.is_finite() => {
            (theta.clamp(range.0, range.1), SmoothOutcome::Solved)
        }
        _ => {
            // (Expected where a state is already past its limits: a diagnostic, not a
            // warning every cycle.)
            log::debug!(
                target: "hct_gaze",
                "the command QP ended {:?}: the axis steps toward its target at its top speed",
                solver.solution.status
            );
            let reach = max_speed * dt;
            let step = (target - angle).clamp(-reach, reach);
            (
                (angle + step).clamp(range.0, range.1),
                SmoothOutcome::Fallback,
            )
        }
    }
}

/// The next set-point of one axis from `state` toward `target` within `limits` after one
/// cycle of `dt` seconds: `(angle, outcome)`. A fresh solver each call; a loop keeps an
/// [`AxisQp`] instead.
pub fn smooth_axis(
    state: AxisState,
    target: f64,
    limits: &AxisLimits,
    dt: f64,
    s: &SmoothSettings,
) -> Result<(f64, SmoothOutcome)> {
    AxisQp::default().solve(state, target, limits, dt, s)
}

/// One axis's command QP kept from cycle to cycle (issue 16: the QP warm-started). `P` and
/// `A` stay while the settings and `dt` do, so the next cycle only hands Clarabel the new
/// `q` and `b` (`update_q`, `update_b`): its equilibration, the KKT system's structure and
/// its symbolic factorisation are reused, and only the interior-point iterations run.
/// Clarabel is an interior-point method and starts them afresh; the answer is the fresh
/// solve's ([`smooth_axis`], the same settings) within the solver's tolerance (the kept
/// solver keeps the equilibration of the problem it was built for).
#[derive(Default)]
pub struct AxisQp {
    kept: Option<(QpKey, DefaultSolver<f64>)>,
}

/// What `P` and `A` depend on.
#[derive(Debug, Clone, Copy, PartialEq)]
struct QpKey {
    cycles: usize,
    substeps: usize,
    dt: f64,
    jerk_weight: f64,
    rest_weight: f64,
}

impl std::fmt::Debug for AxisQp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AxisQp")
            .field("kept", &self.kept.as_ref().map(|(k, _)| k))
            .finish()
    }
}

impl AxisQp {
    /// As [`smooth_axis`], reusing the solver of the previous call where `P` and `A` are
    /// the same.
    pub fn solve(
        &mut self,
        state: AxisState,
        target: f64,
        limits: &AxisLimits,
        dt: f64,
        s: &SmoothSettings,
    ) -> Result<(f64, SmoothOutcome)> {
        check_axis_input(state, target, limits, dt, s)?;
        let target = target.clamp(limits.range.0, limits.range.1);
        let pr = axis_problem(state, target, limits, dt, s);
        let key = QpKey {
            cycles: s.cycles,
            substeps: s.substeps,
            dt,
            jerk_weight: s.jerk_weight,
            rest_weight: s.rest_weight,
        };
        let updated = match &mut self.kept {
            Some((k, solver)) if *k == key => {
                solver.update_q(&pr.q).is_ok() && solver.update_b(&pr.b).is_ok()
            }
            _ => false,
        };
        if !updated {
            self.kept = Some((key, new_solver(&pr)?));
        }
        match self.kept.as_mut() {
            Some((_, solver)) => {
                solver.solve();
                Ok(read_out(solver, &pr, state.angle, target, limits, dt))
            }
            // Not reached (a solver was just kept); a fresh solver is the same answer.
            None => {
                let mut solver = new_solver(&pr)?;
                solver.solve();
                Ok(read_out(&solver, &pr, state.angle, target, limits, dt))
            }
        }
    }
}

/// The next set-points of a mount for a `(pan, tilt)` target.
pub fn smooth_command(
    mount: &PanTiltMount,
    state: &PanTiltState,
    target: (f64, f64),
    dt: f64,
    s: &SmoothSettings,
) -> Result<((f64, f64), [SmoothOutcome; 2])> {
    smooth_command_with(
        &mut [AxisQp::default(), AxisQp::default()],
        mount,
        state,
        target,
        dt,
        s,
    )
}

/// As [`smooth_command`], with the mount's two kept QPs (pan, tilt).
pub fn smooth_command_with(
    qps: &mut [AxisQp; 2],
    mount: &PanTiltMount,
    state: &PanTiltState,
    target: (f64, f64),
    dt: f64,
    s: &SmoothSettings,
) -> Result<((f64, f64), [SmoothOutcome; 2])> {
    let l = mount.limits();
    let [pan_qp, tilt_qp] = qps;
    let (p, op) = pan_qp.solve(
        AxisState {
            angle: state.pan,
            rate: state.pan_rate,
        },
        target.0,
        &AxisLimits {
            range: l.pan,
            max_speed: l.max_speed,
            max_accel: l.max_accel,
        },
        dt,
        s,
    )?;
    let (t, ot) = tilt_qp.solve(
        AxisState {
            angle: state.tilt,
            rate: state.tilt_rate,
        },
        target.1,
        &AxisLimits {
            range: l.tilt,
            max_speed: l.max_speed,
            max_accel: l.max_accel,
        },
        dt,
        s,
    )?;
    Ok(((p, t), [op, ot]))
}

/// Any scheduler with its targets turned into smooth set-points by the QP, one kept
/// [`AxisQp`] per mount axis.
#[derive(Debug)]
pub struct Smoothed<S> {
    /// The scheduler choosing targets.
    pub inner: S,
    /// QP settings.
    pub settings: SmoothSettings,
    name: String,
    qps: Vec<[AxisQp; 2]>,
}

impl<S: Clone> Clone for Smoothed<S> {
    /// A copy with the same scheduler and settings; its QPs are built afresh on its first
    /// decision (same answers).
    fn clone(&self) -> Self {
        Smoothed {
            inner: self.inner.clone(),
            settings: self.settings,
            name: self.name.clone(),
            qps: Vec::new(),
        }
    }
}

impl<S: GazeScheduler> Smoothed<S> {
    /// Wraps `inner`.
    pub fn new(inner: S, settings: SmoothSettings) -> Self {
        let name = format!("{}+qp", inner.name());
        Smoothed {
            inner,
            settings,
            name,
            qps: Vec::new(),
        }
    }
}

impl<S: GazeScheduler> GazeScheduler for Smoothed<S> {
    fn name(&self) -> &str {
        &self.name
    }

    fn decide(&mut self, input: &GazeInput<'_>) -> Result<GazeDecision> {
        let mut d = self.inner.decide(input)?;
        if self.qps.len() < d.commands.len() {
            self.qps.resize_with(d.commands.len(), Default::default);
        }
        for ((i, cmd), qps) in d.commands.iter_mut().enumerate().zip(&mut self.qps) {
            if let Some(target) = *cmd {
                let (Some(m), Some(st)) = (input.mounts.get(i), input.states.get(i)) else {
                    continue;
                };
                *cmd = Some(smooth_command_with(qps, m, st, target, input.dt, &self.settings)?.0);
            }
        }
        Ok(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An axis at `angle` turning at `rate`.
    fn at(angle: f64, rate: f64) -> AxisState {
        AxisState { angle, rate }
    }

    /// The tests' axis: ±2 rad, top speed `vmax`, top acceleration `amax`.
    fn limits(vmax: f64, amax: f64) -> AxisLimits {
        AxisLimits {
            range: (-2.0, 2.0),
            max_speed: vmax,
            max_accel: amax,
        }
    }

    #[test]
    fn set_points_approach_the_target_within_one_cycles_reach() {
        let s = SmoothSettings::default();
        let (vmax, amax, dt) = (std::f64::consts::PI, 15.0, 0.1);
        let mut angle = 0.0;
        let mut rate: f64 = 0.0;
        let mut last = 0.0;
        for _ in 0..30 {
            let (next, o) = smooth_axis(at(angle, rate), 1.5, &limits(vmax, amax), dt, &s).unwrap();
            assert_eq!(o, SmoothOutcome::Solved);
            // One cycle's reach from the current rate under the acceleration limit.
            assert!(
                (next - angle).abs() <= vmax * dt + 1e-6,
                "{next} from {angle}"
            );
            let new_rate = (next - angle) / dt;
            assert!((new_rate - rate).abs() <= 2.0 * amax * dt + 1e-6);
            rate = new_rate;
            last = angle;
            angle = next;
        }
        assert!(
            (angle - 1.5).abs() < 1e-3 && (angle - last).abs() < 1e-3,
            "{angle}"
        );
        // The range is respected even for a target beyond it.
        let (next, _) = smooth_axis(at(1.95, 1.0), 5.0, &limits(vmax, amax), dt, &s).unwrap();
        assert!(next <= 2.0);
        assert!(smooth_axis(at(f64::NAN, 0.0), 1.0, &limits(vmax, amax), dt, &s).is_err());
    }

    #[test]
    fn a_kept_qp_gives_the_fresh_solves_answers() {
        let s = SmoothSettings::default();
        let (vmax, amax) = (std::f64::consts::PI, 15.0);
        let mut kept = AxisQp::default();
        let mut rng = hct_core::rng::SplitMix64::new(7);
        let (mut angle, mut rate) = (0.0, 0.0);
        for i in 0..60 {
            // dt changes twice (a rebuild), targets jump about, one beyond the range.
            let dt = if (20..40).contains(&i) { 0.05 } else { 0.1 };
            let target = if i == 33 { 9.0 } else { rng.range(-2.0, 2.0) };
            let fresh = smooth_axis(at(angle, rate), target, &limits(vmax, amax), dt, &s).unwrap();
            let warm = kept
                .solve(at(angle, rate), target, &limits(vmax, amax), dt, &s)
                .unwrap();
            assert_eq!(fresh.1, warm.1);
            // Within the solver's tolerance (the kept solver keeps its first problem's
            // equilibration: up to 3e-6 rad apart measured); an encoder step is 1.5e-3 rad,
            // and a stale q or b would be off by the cycle's motion.
            assert!((fresh.0 - warm.0).abs() < 1e-4, "{i}: {fresh:?} {warm:?}");
            rate = (warm.0 - angle) / dt;
            angle = warm.0;
        }
        assert!(kept
            .solve(at(0.0, f64::INFINITY), 0.0, &limits(vmax, amax), 0.1, &s)
            .is_err());
        // Bad limits are errors, not a panic in `clamp`.
        assert!(kept
            .solve(
                at(0.0, 0.0),
                0.0,
                &AxisLimits {
                    range: (2.0, -2.0),
                    ..limits(vmax, amax)
                },
                0.1,
                &s
            )
            .is_err());
        assert!(kept
            .solve(
                at(0.0, 0.0),
                0.0,
                &AxisLimits {
                    range: (-2.0, f64::NAN),
                    ..limits(vmax, amax)
                },
                0.1,
                &s
            )
            .is_err());
        assert!(smooth_axis(
            at(0.0, 0.0),
            0.0,
            &AxisLimits {
                max_speed: -1.0,
                ..limits(vmax, amax)
            },
            0.1,
            &s
        )
        .is_err());
    }
}
