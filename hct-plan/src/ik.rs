//! Pose goals: inverse kinematics of a serial chain, and a [`Problem`] whose goals are every
//! configuration that puts a link at a pose (MoveIt's pose goal).
//!
//! [`solve_ik`] is numeric and works for any chain of revolute, continuous and prismatic
//! joints read from a URDF: damped least squares (Levenberg–Marquardt on the 6-D pose error,
//! with the chain's geometric Jacobian) from several seeded starts, the converged
//! configurations deduplicated modulo full turns and moved into the joint limits by whole
//! turns. For a 6-R arm it returns every branch its starts reach: on the UR-type arms (the
//! UR5, the JAKA Zu7) the tests check that 64 starts find every one of the up to eight
//! branches that 1024 starts find. A redundant arm (the Panda's 7 joints) has a continuum of
//! solutions: fix one joint ([`IkSettings::fixed`], the redundancy parameter) for a finite
//! set, or take the sample the starts converge to.

use nalgebra::{Isometry3, Matrix6, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use hct_geom::rng::SplitMix64;
use hct_geom::robot::{JointKind, Robot};

use crate::error::{PlanError, Result};
use crate::problem::Problem;

/// A pose for one link of the robot, in the robot's root frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseGoal {
    /// The link that must reach the pose (an end effector, a tool flange).
    pub link: String,
    /// Its pose in the root frame.
    pub pose: Isometry3<f64>,
}

/// Settings of [`solve_ik`]; validated by [`IkSettings::validate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IkSettings {
    /// Starts of the local solver (64): the reference (or the zero configuration clamped
    /// into the limits) first, then seeded uniform draws within the limits (a revolute
    /// joint over one turn from its lower limit, a continuous one over a turn).
    pub starts: usize,
    /// Iterations per start at most (100).
    pub max_iterations: usize,
    /// Largest position error of a solution, metres (1e-6).
    pub position_tolerance: f64,
    /// Largest orientation error of a solution, radians (1e-6).
    pub orientation_tolerance: f64,
    /// Seed of the starts.
    pub seed: u64,
    /// The redundancy parameter: `(joint, value)` holds that movable joint (index in the
    /// configuration) at `value` (`None`: every joint free).
    pub fixed: Option<(usize, f64)>,
    /// Every whole-turn copy of each solution within the limits as a solution of its own
    /// (false: each revolute joint takes the copy nearest the reference).
    pub all_turns: bool,
    /// Solutions returned at most (256; the nearest to the reference are kept).
    pub max_solutions: usize,
}

impl Default for IkSettings {
    fn default() -> Self {
        IkSettings {
            starts: 64,
            max_iterations: 100,
            position_tolerance: 1e-6,
            orientation_tolerance: 1e-6,
            seed: 1,
            fixed: None,
            all_turns: false,
            max_solutions: 256,
        }
    }
}

impl IkSettings {
    /// Errors on zero starts, iterations or solutions (or more than 10^6), or a tolerance
    /// that is not finite and positive.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, value: f64, reason: &str| {
            Err(PlanError::InvalidParameter {
                name: name.to_owned(),
                value,
                reason: reason.to_owned(),
            })
        };
        for (name, v) in [
            ("starts", self.starts),
            ("max_iterations", self.max_iterations),
            ("max_solutions", self.max_solutions),
        ] {
            if v == 0 {
                return bad(name, 0.0, "must be >= 1");
            }
            if v > 1_000_000 {
                return bad(
                    name,
                    v as f64,
                    "must be at most 10^6 (one call would run for hours)",
                );
            }
        }
        for (name, v) in [
            ("position_tolerance", self.position_tolerance),
            ("orientation_tolerance", self.orientation_tolerance),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, v, "must be finite and > 0");
            }
        }
        if let Some((_, v)) = self.fixed {
            if !v.is_finite() {
                return bad("fixed", v, "the held joint's value must be finite");
            }
        }
        Ok(())
    }
}

/// One movable joint of the chain from the root to the goal's link.
struct ChainJoint {
    /// Index into [`Robot::joints`].
    joint: usize,
    /// Index in the configuration.
    q: usize,
    kind: JointKind,
}

/// The movable joints between the robot's root and `link`, root first.
fn chain(robot: &Robot, link: usize) -> Vec<ChainJoint> {
    let joints = robot.joints();
    // Configuration index of each joint (movable joints in tree order).
    let mut q_of = vec![None; joints.len()];
    let mut n = 0;
    for (i, j) in joints.iter().enumerate() {
        if j.kind != JointKind::Fixed {
            q_of[i] = Some(n);
            n += 1;
        }
    }
    let mut out = Vec::new();
    let mut at = link;
    while let Some(ji) = joints.iter().position(|j| j.child == at) {
        if let Some(q) = q_of[ji] {
            out.push(ChainJoint {
                joint: ji,
                q,
                kind: joints[ji].kind,
            });
        }
        at = joints[ji].parent;
    }
    out.reverse();
    out
}

/// The pose error `(target position − position, rotation vector of target · rotationᵀ)`.
fn pose_error(target: &Isometry3<f64>, at: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - at.translation.vector;
    let dr = (target.rotation * at.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// `x` wrapped into `(−π, π]`.
fn wrap(x: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let w = x - t * (x / t).round();
    if w <= -std::f64::consts::PI {
        w + t
    } else {
        w
    }
}

/// The configurations that put `goal.link` at `goal.pose`, within the robot's joint
/// limits, nearest to `reference` first (without one, to the zero configuration clamped
/// into the limits): one per branch the starts reach, each revolute joint at its copy
/// nearest the reference (every copy with [`IkSettings::all_turns`]). Joints not on the
/// chain to the link keep the reference's values (likewise without one).
///
/// An empty list is an outcome: no start converged to a pose within the tolerances (the
/// pose is out of reach, or only reached outside the limits). Errors on an unknown link, a
/// non-finite pose, a reference of the wrong length or not finite, a held joint that is not
/// on the chain or outside its limits, a reference outside the limits, or invalid settings.
pub fn solve_ik(
    robot: &Robot,
    goal: &PoseGoal,
    reference: Option<&[f64]>,
    settings: &IkSettings,
) -> Result<Vec<Vec<f64>>> {
    settings.validate()?;
    let link = robot
        .link_index(&goal.link)
        .ok_or_else(|| PlanError::InvalidProblem {
            field: "pose goal",
            reason: format!("the robot has no link `{}`", goal.link),
        })?;
    let pose_values = [
        goal.pose.translation.vector.as_slice(),
        goal.pose.rotation.coords.as_slice(),
    ]
    .concat();
    if pose_values.iter().any(|v| !v.is_finite()) {
        return Err(PlanError::InvalidProblem {
            field: "pose goal",
            reason: "the pose is not finite".to_owned(),
        });
    }
    let dof = robot.dof();
    let limits: Vec<(f64, f64)> = robot
        .active_joints()
        .map(|j| (j.limits.lower, j.limits.upper))
        .collect();
    let base: Vec<f64> = match reference {
        Some(r) => {
            if r.len() != dof || r.iter().any(|v| !v.is_finite()) {
                return Err(PlanError::InvalidProblem {
                    field: "reference",
                    reason: format!("needs {dof} finite values, got {r:?}"),
                });
            }
            if let Some((i, (v, l))) = r
                .iter()
                .zip(&limits)
                .enumerate()
                .find(|(_, (v, l))| **v < l.0 || **v > l.1)
            {
                return Err(PlanError::InvalidProblem {
                    field: "reference",
                    reason: format!("joint {i} = {v} is outside its limits {l:?}"),
                });
            }
            r.to_vec()
        }
        None => limits.iter().map(|&(lo, hi)| 0f64.clamp(lo, hi)).collect(),
    };
    let chain = chain(robot, link);
    if let Some((i, v)) = settings.fixed {
        if !chain.iter().any(|c| c.q == i) {
            return Err(PlanError::InvalidProblem {
                field: "fixed",
                reason: format!(
                    "joint {i} is not a movable joint between the root and `{}`",
                    goal.link
                ),
            });
        }
        if v < limits[i].0 || v > limits[i].1 {
            return Err(PlanError::InvalidProblem {
                field: "fixed",
                reason: format!("joint {i} = {v} is outside its limits {:?}", limits[i]),
            });
        }
    }
    let free: Vec<&ChainJoint> = chain
        .iter()
        .filter(|c| settings.fixed.is_none_or(|(i, _)| i != c.q))
        .collect();
    let turns = |k: JointKind| matches!(k, JointKind::Revolute | JointKind::Continuous);
    let mut rng = SplitMix64::new(settings.seed);
    let mut branches: Vec<Vec<f64>> = Vec::new();
    for s in 0..settings.starts {
        let mut q = base.clone();
        if s > 0 {
            for c in &free {
                // Within the limits: a revolute joint over one turn from its lower limit
                // (every angle once), a continuous one over (−π, π], a slide its travel.
                let (lo, hi) = limits[c.q];
                let (lo, hi) = match c.kind {
                    JointKind::Continuous => (-std::f64::consts::PI, std::f64::consts::PI),
                    JointKind::Revolute => (lo, hi.min(lo + std::f64::consts::TAU)),
                    _ => (lo, hi),
                };
                q[c.q] = if lo < hi { rng.range(lo, hi) } else { lo };
            }
        }
        if let Some((i, v)) = settings.fixed {
            q[i] = v;
        }
        let Some(q) = converge(robot, link, &free, &goal.pose, q, settings)? else {
            continue;
        };
        // Into the limits by whole turns, nearest the reference; none fits: discarded.
        let held = settings.fixed.map(|(i, _)| i);
        let Some(q) = into_limits(&q, &base, &chain, &limits, held) else {
            continue;
        };
        let same = |a: &[f64], b: &[f64]| {
            chain.iter().all(|c| {
                let d = a[c.q] - b[c.q];
                (if turns(c.kind) { wrap(d) } else { d }).abs() < 1e-3
            })
        };
        if !branches.iter().any(|b| same(b, &q)) {
            branches.push(q);
        }
    }
    let mut out: Vec<Vec<f64>> = Vec::new();
    for b in &branches {
        if settings.all_turns {
            // Each branch's copies (at most `max_solutions` of them, the branch itself
            // first); the nearest of all are kept below.
            let mut copies = vec![b.clone()];
            let held = settings.fixed.map(|(i, _)| i);
            expand_turns(
                b,
                &chain,
                &limits,
                held,
                settings.max_solutions,
                &mut copies,
            );
            out.extend(copies);
        } else {
            out.push(b.clone());
        }
    }
    let same = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9);
    let mut unique: Vec<Vec<f64>> = Vec::new();
    for q in out {
        if !unique.iter().any(|u| same(u, &q)) {
            unique.push(q);
        }
    }
    let mut out = unique;
    let distance = |q: &[f64]| -> f64 { q.iter().zip(&base).map(|(a, b)| (a - b).powi(2)).sum() };
    out.sort_by(|a, b| distance(a).total_cmp(&distance(b)));
    out.truncate(settings.max_solutions);
    Ok(out)
}

/// Damped least squares from `q` on the `free` joints; the configuration when the pose
/// error falls within the tolerances, `None` when the start does not converge.
fn converge(
    robot: &Robot,
    link: usize,
    free: &[&ChainJoint],
    target: &Isometry3<f64>,
    mut q: Vec<f64>,
    settings: &IkSettings,
) -> Result<Option<Vec<f64>>> {
    let joints = robot.joints();
    let within_scaled = |e: &Vector6<f64>, f: f64| {
        Vector3::new(e[0], e[1], e[2]).norm() <= f * settings.position_tolerance
            && Vector3::new(e[3], e[4], e[5]).norm() <= f * settings.orientation_tolerance
    };
    let within = |e: &Vector6<f64>| within_scaled(e, 1.0);
    // Rotation errors weigh as much as a position error of 0.3 m (an arm's scale).
    let weight = Vector6::new(1.0, 1.0, 1.0, 0.3, 0.3, 0.3);
    let cost = |e: &Vector6<f64>| e.component_mul(&weight).norm_squared();
    let mut poses = robot.link_poses(&q)?;
    let mut e = pose_error(target, &poses[link]);
    let mut lambda = 1e-2;
    for _ in 0..settings.max_iterations {
        // Polished well inside the tolerances, so copies of one branch from two starts
        // agree closely.
        if within_scaled(&e, 1e-3) {
            return Ok(Some(q));
        }
        // Geometric Jacobian of the free joints at the link's origin, rows weighted.
        let p = poses[link].translation.vector;
        let mut jac = nalgebra::DMatrix::<f64>::zeros(6, free.len());
        for (col, c) in free.iter().enumerate() {
            let j = &joints[c.joint];
            let frame = poses[j.parent] * j.origin;
            let axis = frame.rotation * j.axis.into_inner();
            let column = match c.kind {
                JointKind::Prismatic => Vector6::new(axis.x, axis.y, axis.z, 0.0, 0.0, 0.0),
                _ => {
                    let v = axis.cross(&(p - frame.translation.vector));
                    Vector6::new(v.x, v.y, v.z, axis.x, axis.y, axis.z)
                }
            };
            jac.set_column(col, &column.component_mul(&weight));
        }
        let ew = e.component_mul(&weight);
        let jjt: Matrix6<f64> = (&jac * jac.transpose())
            .fixed_view::<6, 6>(0, 0)
            .into_owned();
        let mut improved = false;
        for _ in 0..8 {
            let a = jjt + Matrix6::identity() * lambda;
            let Some(chol) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let y = chol.solve(&ew);
            let step = jac.transpose() * y;
            let mut qn = q.clone();
            for (c, d) in free.iter().zip(step.iter()) {
                let v = qn[c.q] + d;
                qn[c.q] = match c.kind {
                    JointKind::Prismatic => v,
                    _ => wrap(v),
                };
            }
            let pn = robot.link_poses(&qn)?;
            let en = pose_error(target, &pn[link]);
            if cost(&en) < cost(&e) {
                (q, poses, e) = (qn, pn, en);
                lambda = (lambda * 0.3).max(1e-12);
                improved = true;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    Ok(within(&e).then_some(q))
}

/// The whole turns `k` for which `x + 2πk` may lie within `[lo, hi]` (one more either side
/// for rounding), at most a thousand either way.
fn turns_within(x: f64, lo: f64, hi: f64) -> std::ops::RangeInclusive<i32> {
    let t = std::f64::consts::TAU;
    let k = |v: f64| ((v - x) / t).clamp(-1000.0, 1000.0);
    (k(lo).floor() as i32 - 1)..=(k(hi).ceil() as i32 + 1)
}

/// `q` with each revolute joint on the chain but the held one moved by whole turns into its
/// limits (the copy nearest `reference`); `None` when a joint has no copy within them.
fn into_limits(
    q: &[f64],
    reference: &[f64],
    chain: &[ChainJoint],
    limits: &[(f64, f64)],
    held: Option<usize>,
) -> Option<Vec<f64>> {
    let t = std::f64::consts::TAU;
    let mut out = q.to_vec();
    for c in chain.iter().filter(|c| Some(c.q) != held) {
        let (lo, hi) = limits[c.q];
        let v = q[c.q];
        out[c.q] = match c.kind {
            JointKind::Prismatic => (v >= lo && v <= hi).then_some(v)?,
            JointKind::Continuous => reference[c.q] + wrap(v - reference[c.q]),
            _ => {
                // The copy nearest the reference, then the nearest copy inside the limits.
                let near = reference[c.q] + wrap(v - reference[c.q]);
                let mut best: Option<f64> = None;
                for k in turns_within(near, lo, hi) {
                    let x = near + t * f64::from(k);
                    if x >= lo - 1e-12 && x <= hi + 1e-12 {
                        let x = x.clamp(lo, hi);
                        if best.is_none_or(|b| (x - near).abs() < (b - near).abs()) {
                            best = Some(x);
                        }
                    }
                }
                best?
            }
        };
    }
    Some(out)
}

/// Every whole-turn copy of `q` within the limits (revolute joints on the chain), appended
/// to `out` until it holds `cap`.
fn expand_turns(
    q: &[f64],
    chain: &[ChainJoint],
    limits: &[(f64, f64)],
    held: Option<usize>,
    cap: usize,
    out: &mut Vec<Vec<f64>>,
) {
    let t = std::f64::consts::TAU;
    let mut options: Vec<(usize, Vec<f64>)> = Vec::new();
    let revolute = chain
        .iter()
        .filter(|c| c.kind == JointKind::Revolute && Some(c.q) != held);
    for c in revolute {
        let (lo, hi) = limits[c.q];
        let copies: Vec<f64> = turns_within(q[c.q], lo, hi)
            .map(|k| q[c.q] + t * f64::from(k))
            .filter(|x| *x >= lo && *x <= hi)
            .collect();
        options.push((c.q, copies));
    }
    let mut index = vec![0usize; options.len()];
    loop {
        if out.len() >= cap {
            return;
        }
        let mut x = q.to_vec();
        for ((qi, copies), &i) in options.iter().zip(&index) {
            x[*qi] = copies[i];
        }
        out.push(x);
        // Next combination (mixed radix).
        let mut d = 0;
        loop {
            if d == index.len() {
                return;
            }
            index[d] += 1;
            if index[d] < options[d].1.len() {
                break;
            }
            index[d] = 0;
            d += 1;
        }
    }
}

impl Problem {
    /// The robot's joint limits as a problem's bounds, a continuous joint's (±∞ in the
    /// robot) as two turns either side of zero: a problem needs finite bounds
    /// ([`Problem::validate`]), and a planner moves along the shorter way anyway.
    pub fn joint_bounds(robot: &Robot) -> Vec<(f64, f64)> {
        let turns = 2.0 * std::f64::consts::TAU;
        robot
            .active_joints()
            .map(|j| {
                let (lo, hi) = (j.limits.lower, j.limits.upper);
                (
                    if lo.is_finite() { lo } else { -turns },
                    if hi.is_finite() { hi } else { turns },
                )
            })
            .collect()
    }

    /// A problem from `start` to every configuration [`solve_ik`] finds for `goal` (nearest
    /// the start first), within the robot's joint limits as the bounds. Which of the goals
    /// are free of collision is the planner's to check ([`PlanStatus::InvalidGoal`] when
    /// none is).
    ///
    /// A continuous joint's bounds are one turn either side of the start.
    ///
    /// Errors as [`solve_ik`] does, on a start outside the limits, and with
    /// [`PlanError::Unreachable`] when no configuration within the limits reaches the pose.
    ///
    /// [`PlanStatus::InvalidGoal`]: crate::PlanStatus::InvalidGoal
    pub fn to_pose(
        robot: &Robot,
        start: &[f64],
        goal: &PoseGoal,
        settings: &IkSettings,
    ) -> Result<Problem> {
        if start.len() != robot.dof() || !robot.within_limits(start) {
            return Err(PlanError::InvalidProblem {
                field: "start",
                reason: format!(
                    "{start:?} is not a configuration of the robot's {} joints within their limits",
                    robot.dof()
                ),
            });
        }
        // A continuous joint's bounds one turn either side of the start: its solutions lie
        // within half a turn of it.
        let bounds: Vec<(f64, f64)> = robot
            .active_joints()
            .zip(start)
            .map(|(j, &v)| match j.kind {
                JointKind::Continuous => (v - std::f64::consts::TAU, v + std::f64::consts::TAU),
                _ => (j.limits.lower, j.limits.upper),
            })
            .collect();
        let goals = solve_ik(robot, goal, Some(start), settings)?;
        if goals.is_empty() {
            return Err(PlanError::Unreachable {
                link: goal.link.clone(),
            });
        }
        let p = Problem {
            bounds,
            start: start.to_vec(),
            goals,
        };
        p.validate()?;
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jaka() -> Robot {
        Robot::jaka_zu7().unwrap()
    }

    fn tip(robot: &Robot) -> String {
        robot.links().last().unwrap().name.clone()
    }

    fn random_q(robot: &Robot, rng: &mut SplitMix64) -> Vec<f64> {
        robot
            .active_joints()
            .map(|j| rng.range(j.limits.lower.max(-3.0), j.limits.upper.min(3.0)))
            .collect()
    }

    #[test]
    fn every_solution_reaches_the_pose_and_the_drawn_one_is_among_them() {
        let robot = jaka();
        let link = tip(&robot);
        let li = robot.link_index(&link).unwrap();
        let mut rng = SplitMix64::new(3);
        for _ in 0..20 {
            let q = random_q(&robot, &mut rng);
            let pose = robot.link_poses(&q).unwrap()[li];
            let goal = PoseGoal {
                link: link.clone(),
                pose,
            };
            let sols = solve_ik(&robot, &goal, None, &IkSettings::default()).unwrap();
            assert!(
                !sols.is_empty() && sols.len() <= 8,
                "{} solutions",
                sols.len()
            );
            for s in &sols {
                assert!(robot.within_limits(s));
                let e = pose_error(&pose, &robot.link_poses(s).unwrap()[li]);
                assert!(e.norm() < 2e-6, "error {e}");
            }
            assert!(
                sols.iter()
                    .any(|s| s.iter().zip(&q).all(|(a, b)| wrap(a - b).abs() < 1e-4)),
                "{q:?} not among {sols:?}"
            );
        }
    }

    #[test]
    fn sixty_four_starts_find_every_branch_a_thousand_find() {
        // With the limits the JAKA has, some of a UR-type arm's eight branches are out of
        // reach; whatever 1024 starts find, 64 must find too.
        let robot = jaka();
        let link = tip(&robot);
        let li = robot.link_index(&link).unwrap();
        let mut rng = SplitMix64::new(11);
        let many = IkSettings {
            starts: 1024,
            seed: 99,
            ..IkSettings::default()
        };
        for _ in 0..6 {
            let q = random_q(&robot, &mut rng);
            let goal = PoseGoal {
                link: link.clone(),
                pose: robot.link_poses(&q).unwrap()[li],
            };
            let few = solve_ik(&robot, &goal, None, &IkSettings::default()).unwrap();
            let all = solve_ik(&robot, &goal, None, &many).unwrap();
            // The same branches, not only as many.
            assert_eq!(few.len(), all.len(), "{few:?} vs {all:?}");
            for a in &all {
                assert!(
                    few.iter()
                        .any(|f| f.iter().zip(a).all(|(x, y)| wrap(x - y).abs() < 1e-3)),
                    "{a:?} not among {few:?}"
                );
            }
        }
    }

    #[test]
    fn a_pose_out_of_reach_has_no_solution_and_bad_input_errs() {
        let robot = jaka();
        let link = tip(&robot);
        let far = PoseGoal {
            link: link.clone(),
            pose: Isometry3::translation(3.0, 0.0, 0.5),
        };
        let s = IkSettings {
            starts: 8,
            ..IkSettings::default()
        };
        assert!(solve_ik(&robot, &far, None, &s).unwrap().is_empty());
        let start = vec![0.0, 1.57, 0.0, 1.57, 0.0, 0.0];
        assert!(matches!(
            Problem::to_pose(&robot, &start, &far, &s),
            Err(PlanError::Unreachable { .. })
        ));
        let unknown = PoseGoal {
            link: "no_such_link".into(),
            pose: Isometry3::identity(),
        };
        assert!(solve_ik(&robot, &unknown, None, &s).is_err());
        let nan = PoseGoal {
            link,
            pose: Isometry3::translation(f64::NAN, 0.0, 0.0),
        };
        assert!(solve_ik(&robot, &nan, None, &s).is_err());
        assert!(solve_ik(&robot, &far, Some(&[0.0; 3]), &s).is_err());
        let bad = IkSettings {
            starts: 0,
            ..IkSettings::default()
        };
        assert!(bad.validate().is_err());
        let held = IkSettings {
            fixed: Some((9, 0.0)),
            ..IkSettings::default()
        };
        assert!(solve_ik(&robot, &far, None, &held).is_err());
    }

    #[test]
    fn continuous_and_prismatic_joints_get_finite_bounds_and_solutions() {
        let urdf = r#"<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
            <joint name="j1" type="continuous"><parent link="a"/><child link="b"/>
              <axis xyz="0 0 1"/></joint>
            <joint name="j2" type="prismatic"><parent link="b"/><child link="c"/>
              <origin xyz="0.5 0 0"/><axis xyz="1 0 0"/>
              <limit lower="0" upper="0.3" velocity="1" effort="1"/></joint></robot>"#;
        let robot = Robot::from_urdf_str(urdf, None).unwrap();
        let bounds = Problem::joint_bounds(&robot);
        assert!(bounds
            .iter()
            .all(|(lo, hi)| lo.is_finite() && hi.is_finite()));
        assert_eq!(bounds[1], (0.0, 0.3));
        let q = [std::f64::consts::FRAC_PI_2 + std::f64::consts::TAU, 0.1];
        let li = robot.link_index("c").unwrap();
        let goal = PoseGoal {
            link: "c".into(),
            pose: robot.link_poses(&q).unwrap()[li],
        };
        let p = Problem::to_pose(&robot, &[0.0, 0.0], &goal, &IkSettings::default()).unwrap();
        // One branch: the continuous joint's copy nearest the start, the slide within its
        // limits.
        assert_eq!(p.goals.len(), 1);
        let g = &p.goals[0];
        assert!((g[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-6, "{g:?}");
        assert!((g[1] - 0.1).abs() < 1e-6, "{g:?}");
        // Beyond the slide's limit: unreachable.
        let far = robot.link_poses(&[0.0, 0.5]).unwrap()[li];
        let far = PoseGoal {
            link: "c".into(),
            pose: far,
        };
        assert!(matches!(
            Problem::to_pose(&robot, &[0.0, 0.0], &far, &IkSettings::default()),
            Err(PlanError::Unreachable { .. })
        ));
    }

    #[test]
    fn a_held_joint_keeps_its_value_and_all_turns_lists_copies() {
        let robot = jaka();
        let link = tip(&robot);
        let li = robot.link_index(&link).unwrap();
        let q = vec![0.4, 1.2, -0.9, 1.9, 0.7, -0.5];
        let goal = PoseGoal {
            link,
            pose: robot.link_poses(&q).unwrap()[li],
        };
        // Holding the last joint at its true value still reaches the pose.
        let held = IkSettings {
            fixed: Some((5, -0.5)),
            ..IkSettings::default()
        };
        let sols = solve_ik(&robot, &goal, Some(&q), &held).unwrap();
        assert!(!sols.is_empty());
        assert!(sols.iter().all(|s| (s[5] + 0.5).abs() < 1e-12));
        // Nearest the reference first: the drawn configuration itself.
        assert!(sols[0].iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-5));
        // Joints 1, 5 and 6 span ±2π: every branch has its copies a whole turn away.
        let turns = IkSettings {
            all_turns: true,
            ..IkSettings::default()
        };
        let branches = solve_ik(&robot, &goal, Some(&q), &IkSettings::default()).unwrap();
        let copies = solve_ik(&robot, &goal, Some(&q), &turns).unwrap();
        assert!(copies.len() >= 2 * branches.len());
        assert!(copies.iter().all(|s| robot.within_limits(s)));
        let problem = Problem::to_pose(&robot, &q, &goal, &IkSettings::default()).unwrap();
        assert_eq!(problem.goals, branches);
        // A held joint keeps the value it is held at, also where a copy a turn away would
        // be nearer the reference, and has no copies of its own.
        let q = vec![0.4, 1.2, -0.9, 1.9, 0.7, 4.0];
        let goal = PoseGoal {
            link: goal.link.clone(),
            pose: robot.link_poses(&q).unwrap()[li],
        };
        for all_turns in [false, true] {
            let held = IkSettings {
                fixed: Some((5, 4.0)),
                all_turns,
                ..IkSettings::default()
            };
            let sols = solve_ik(&robot, &goal, None, &held).unwrap();
            assert!(!sols.is_empty());
            assert!(sols.iter().all(|s| s[5] == 4.0), "{sols:?}");
        }
        // Under a cap smaller than all copies, the nearest are kept: the same nearest
        // solution as without copies, and no farther one before a nearer.
        let capped = IkSettings {
            all_turns: true,
            max_solutions: 3,
            ..IkSettings::default()
        };
        let nearest = solve_ik(&robot, &goal, Some(&q), &capped).unwrap();
        let plain = solve_ik(&robot, &goal, Some(&q), &IkSettings::default()).unwrap();
        assert_eq!(nearest.len(), 3);
        assert_eq!(nearest[0], plain[0]);
        let d = |s: &[f64]| -> f64 { s.iter().zip(&q).map(|(a, b)| (a - b).powi(2)).sum() };
        assert!(nearest.windows(2).all(|w| d(&w[0]) <= d(&w[1])));
        assert!(solve_ik(
            &robot,
            &goal,
            Some(&[0.0, 9.0, 0.0, 0.0, 0.0, 0.0]),
            &capped
        )
        .is_err());
    }
}
