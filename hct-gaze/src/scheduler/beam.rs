//! The steps of [`RecedingHorizon::decide`](super::RecedingHorizon): the
//! forecast of the horizon (distances, the keyparts' means, occlusion), the candidate targets
//! per camera, and the beam search over joint target sequences, one named step each.

use nalgebra::Point3;

use hct_core::body::Keypart;
use hct_core::camera::Camera;
use hct_core::mount::PanTiltState;

use super::{adjacent, blocks, in_view, GazeInput, HorizonSettings, ViewModel};
use crate::belief::{BeliefSettings, HumanBelief};
use crate::error::{GazeError, Result};
use crate::risk::{interval_distances, part_collision_probability};

/// Two aims of one camera closer than this (|Δpan| + |Δtilt|, radians) are one candidate.
pub(crate) const MIN_TARGET_SEPARATION: f64 = 0.02;

/// A turn that needs more cycles than this is told apart no further (its credit,
/// discounted by `γ` per cycle, is nil long before): keeps the count within an `i32`.
const MAX_REACH_CYCLES: f64 = 1000.0;

/// A keypart's per-cycle pair `[unseen, seen]`.
type Pair = [f64; 2];

/// What the horizon holds whatever the cameras do.
pub(crate) struct Forecast {
    /// Least arm–keypart distance per interval `m = 0..=M` and keypart.
    pub dist: Vec<[f64; Keypart::COUNT]>,
    /// The keyparts' means half way through the horizon: where the targets aim.
    pub centres: Vec<Point3<f64>>,
    /// The keyparts' means at each step `1..=max(M, 1)` (moved on at their velocities while
    /// they coast): where each step sees them.
    pub step_centres: Vec<Vec<Point3<f64>>>,
    /// Per camera, step and keypart: hidden from the mount's centre by the arm at the step's
    /// time or by a nearer, non-adjacent keypart.
    pub occluded: Vec<Vec<[bool; Keypart::COUNT]>>,
}

impl Forecast {
    /// The forecast of `input` over `s.horizon` cycles.
    pub fn new(s: &HorizonSettings, input: &GazeInput<'_>) -> Self {
        let belief = input.belief;
        let m_steps = s.horizon;
        let dist = interval_distances(
            belief,
            input.arm,
            input.time,
            input.dt,
            m_steps,
            s.arm_samples,
        );
        let centres_at = |m: usize| -> Vec<Point3<f64>> {
            Keypart::ALL
                .iter()
                .map(|&part| {
                    let c = belief.capsule_at(part, input.time + input.dt * m as f64);
                    nalgebra::center(&c.a, &c.b)
                })
                .collect()
        };
        let centres = centres_at(m_steps.div_ceil(2));
        let step_centres: Vec<Vec<Point3<f64>>> = (1..=m_steps.max(1)).map(centres_at).collect();
        let occluded = occlusion(input, &step_centres);
        Forecast {
            dist,
            centres,
            step_centres,
            occluded,
        }
    }

    /// The keyparts by the risk each would have at the end of the horizon if never seen,
    /// the riskiest first: `(probability, keypart index)`.
    pub fn ranked_risk(&self, belief: &HumanBelief, horizon_t: f64) -> Vec<(f64, usize)> {
        let bs = belief.settings();
        let mut risk: Vec<(f64, usize)> = (0..Keypart::COUNT)
            .map(|j| {
                let d = self.dist.iter().map(|d| d[j]).fold(f64::INFINITY, f64::min);
                let sig = bs.grown(Keypart::ALL[j], belief.parts()[j].sigma, horizon_t);
                (part_collision_probability(d, sig), j)
            })
            .collect();
        risk.sort_by(|a, b| b.0.total_cmp(&a.0));
        risk
    }

    /// Which keyparts camera `cam` (camera `c`) sees at step `m ≥ 1`: a bit per keypart.
    fn seen(&self, cam: &Camera, c: usize, m: usize, view: &ViewModel) -> u16 {
        let mut mask = 0u16;
        for j in 0..Keypart::COUNT {
            if !self.occluded[c][m - 1][j] && in_view(cam, &self.step_centres[m - 1][j], view) {
                mask |= 1 << j;
            }
        }
        mask
    }
}

/// Per camera, step and keypart, whether the view from the mount's centre (the optical
/// offset is centimetres) to the keypart's mean passes through the arm at the step's time
/// or through a nearer keypart's capsule (adjacent keyparts do not hide each other).
fn occlusion(
    input: &GazeInput<'_>,
    step_centres: &[Vec<Point3<f64>>],
) -> Vec<Vec<[bool; Keypart::COUNT]>> {
    let belief = input.belief;
    input
        .mounts
        .iter()
        .map(|mount| {
            let eye = Point3::from(mount.base().translation.vector);
            (1..=step_centres.len())
                .map(|m| {
                    let t = input.time + input.dt * m as f64;
                    let arm = input.arm.envelopes(t);
                    let at_m = &step_centres[m - 1];
                    std::array::from_fn(|j| {
                        let part = Keypart::ALL[j];
                        let target = at_m[j];
                        arm.iter().any(|c| blocks(&eye, &target, c))
                            || Keypart::ALL.iter().any(|&o| {
                                !adjacent(part, o) && {
                                    let oc = belief.capsule_at(o, t);
                                    (at_m[o.index()] - eye).norm() < (target - eye).norm()
                                        && blocks(&eye, &target, &oc)
                                }
                            })
                    })
                })
                .collect()
        })
        .collect()
}

/// Candidate `(pan, tilt)` targets per camera: hold first; for a mount that moves, the
/// riskiest keyparts, the most uncertain ones, the body, the risk-weighted centre of the
/// body (keeps several risky keyparts in one view), the arm's tool and the point between it
/// and the body, each kept if it lies [`MIN_TARGET_SEPARATION`] from those before it.
pub(crate) fn candidate_targets(
    s: &HorizonSettings,
    input: &GazeInput<'_>,
    forecast: &Forecast,
    risk: &[(f64, usize)],
) -> Vec<Vec<(f64, f64)>> {
    let belief = input.belief;
    let centres = &forecast.centres;
    let mut uncertain: Vec<usize> = (0..Keypart::COUNT).collect();
    uncertain.sort_by(|&a, &b| belief.parts()[b].sigma.total_cmp(&belief.parts()[a].sigma));
    let body_centre = centres[Keypart::Torso.index()];
    let total_risk: f64 = risk.iter().map(|r| r.0).sum();
    let weighted_centre = if total_risk > 1e-12 {
        risk.iter().fold(Point3::origin(), |acc, &(p, j)| {
            acc + centres[j].coords * (p / total_risk)
        })
    } else {
        body_centre
    };
    let tool = input
        .arm
        .envelopes(input.time + input.dt)
        .last()
        .map(|c| c.b);
    let mut candidates: Vec<Vec<(f64, f64)>> = Vec::with_capacity(input.mounts.len());
    for (mount, state) in input.mounts.iter().zip(input.states) {
        let mut c = vec![(state.pan, state.tilt)];
        if !mount.is_fixed() {
            let mut aims: Vec<Point3<f64>> = risk
                .iter()
                .take(s.risky_targets)
                .map(|&(_, j)| centres[j])
                .collect();
            aims.extend(
                uncertain
                    .iter()
                    .take(s.uncertain_targets)
                    .map(|&j| centres[j]),
            );
            aims.push(body_centre);
            aims.push(weighted_centre);
            aims.extend(tool);
            aims.extend(tool.map(|t| nalgebra::center(&t, &body_centre)));
            for p in aims {
                if let Ok((a, _)) = mount.aim_at(&p) {
                    if c.iter()
                        .all(|q| (q.0 - a.0).abs() + (q.1 - a.1).abs() > MIN_TARGET_SEPARATION)
                    {
                        c.push(a);
                    }
                }
            }
        }
        candidates.push(c);
    }
    candidates
}

/// Joint targets (one candidate per camera) as mixed-radix codes: camera `c`'s candidate
/// index is digit `c`, of place `place[c]` (camera 0 the lowest).
pub(crate) struct Combos {
    lens: Vec<usize>,
    place: Vec<usize>,
    /// The number of joint targets (saturating: a code never exceeds the product of the
    /// counts, and past `max_joint_combinations` only single digits are changed, so many
    /// cameras cannot overflow it).
    pub count: usize,
}

impl Combos {
    /// The codes of `candidates`' joint targets.
    pub fn new(candidates: &[Vec<(f64, f64)>]) -> Self {
        let lens: Vec<usize> = candidates.iter().map(Vec::len).collect();
        let count = lens.iter().fold(1usize, |a, &l| a.saturating_mul(l));
        let place = lens
            .iter()
            .scan(1usize, |acc, &l| {
                let p = *acc;
                *acc = acc.saturating_mul(l);
                Some(p)
            })
            .collect();
        Combos { lens, place, count }
    }

    /// Each camera's candidate index in `code`, camera 0 first.
    pub fn digits(&self, code: usize) -> impl Iterator<Item = usize> + '_ {
        let mut rest = code;
        self.lens.iter().map(move |&l| {
            let k = rest % l;
            rest /= l;
            k
        })
    }

    /// Camera `c`'s candidate index in `code`.
    fn digit(&self, code: usize, c: usize) -> usize {
        code / self.place[c] % self.lens[c]
    }

    /// `code` with camera `c`'s candidate index set to `k`.
    fn with_digit(&self, code: usize, c: usize, k: usize) -> usize {
        code - self.digit(code, c) * self.place[c] + k * self.place[c]
    }

    /// The code of the candidate indices `digits`, camera 0 first.
    fn code(&self, digits: impl Iterator<Item = usize>) -> usize {
        digits.zip(&self.place).map(|(k, p)| k * p).sum()
    }
}

/// A node of the beam: the mounts' states after its steps and what its targets led to.
#[derive(Debug, Clone)]
pub(crate) struct Node {
    pub states: Vec<PanTiltState>,
    pub sigma: [f64; Keypart::COUNT],
    pub objective: f64,
    /// `−λ Σ_m γ^m Σ_j ln σ_j^m` so far (ranks the beam beside the objective).
    pub information: f64,
    pub to_go: f64,
    pub plan: Vec<Vec<(f64, f64)>>,
}

/// `ln(1 − p)` of a keypart at distance `d` with spread `sig`: a step's safety term.
fn log_safe(d: f64, sig: f64) -> f64 {
    (-part_collision_probability(d, sig)).ln_1p()
}

impl Node {
    /// The root: the mounts where they are, interval 0's term (it passes before the cameras
    /// can see anything new).
    pub fn root(input: &GazeInput<'_>, forecast: &Forecast) -> Self {
        let sigma: [f64; Keypart::COUNT] = std::array::from_fn(|j| input.belief.parts()[j].sigma);
        Node {
            states: input.states.to_vec(),
            sigma,
            objective: (0..Keypart::COUNT)
                .map(|j| log_safe(forecast.dist[0][j], sigma[j]))
                .sum(),
            information: 0.0,
            to_go: 0.0,
            plan: Vec::new(),
        }
    }
}

/// A scored joint target of one node: `(objective, information + value to go, node,
/// code, seen mask, information)`.
type Child = (f64, f64, usize, usize, u16, f64);

/// One camera's candidate after a step: the servo state, what it sees, and the cycles it
/// still needs to reach its target.
type Move = (PanTiltState, u16, i32);

/// What stays the same over one step of the search.
pub(crate) struct Search<'a> {
    pub s: &'a HorizonSettings,
    pub bs: &'a BeliefSettings,
    pub input: &'a GazeInput<'a>,
    pub forecast: &'a Forecast,
    pub candidates: &'a [Vec<(f64, f64)>],
    pub combos: &'a Combos,
    /// Per camera and candidate, what its target shows at the horizon's last step: the
    /// terminal value's credit for a camera still turning when the horizon ends (a servo may
    /// need longer than `M` cycles for a large turn; without it every sequence that starts
    /// turning scores like holding).
    pub target_masks: Vec<Vec<u16>>,
}

impl<'a> Search<'a> {
    /// The search over `candidates` (whose codes are `combos`).
    pub fn new(
        s: &'a HorizonSettings,
        input: &'a GazeInput<'a>,
        forecast: &'a Forecast,
        candidates: &'a [Vec<(f64, f64)>],
        combos: &'a Combos,
    ) -> Result<Self> {
        let steps = forecast.step_centres.len();
        let mut target_masks = Vec::with_capacity(candidates.len());
        for (c, cands) in candidates.iter().enumerate() {
            let mut v = Vec::with_capacity(cands.len());
            for &(pan, tilt) in cands {
                let cam = Camera::new(input.intrinsics[c], input.mounts[c].camera_pose(pan, tilt))?;
                v.push(forecast.seen(&cam, c, steps, &s.view));
            }
            target_masks.push(v);
        }
        Ok(Search {
            s,
            bs: input.belief.settings(),
            input,
            forecast,
            candidates,
            combos,
            target_masks,
        })
    }

    /// Per camera and candidate, where `node`'s mount goes in step `m` and what it sees.
    fn moves(&self, node: &Node, m: usize) -> Result<Vec<Vec<Move>>> {
        let input = self.input;
        let mut per_cam = Vec::with_capacity(self.candidates.len());
        for (c, cands) in self.candidates.iter().enumerate() {
            let mut v = Vec::with_capacity(cands.len());
            for &target in cands {
                let st = input.mounts[c].step_with(
                    &node.states[c],
                    target,
                    input.dt,
                    self.s.servo_substeps,
                )?;
                let cam = Camera::new(
                    input.intrinsics[c],
                    input.mounts[c].camera_pose(st.pan, st.tilt),
                )?;
                let mask = self.forecast.seen(&cam, c, m, &self.s.view);
                let left = (target.0 - st.pan).abs().max((target.1 - st.tilt).abs());
                let per_cycle = input.mounts[c].limits().max_speed * input.dt;
                let reach = (left / per_cycle).ceil().min(MAX_REACH_CYCLES) as i32;
                v.push((st, mask, reach));
            }
            per_cam.push(v);
        }
        Ok(per_cam)
    }

    /// Step `m`'s terms of `node` per keypart (interval distances `d`, weight `γ^m`): its
    /// safety term unseen and seen, its information term unseen and seen, and the value of
    /// seeing it once a camera reaches its target.
    fn terms(
        &self,
        node: &Node,
        d: &[f64; Keypart::COUNT],
        weight: f64,
    ) -> (
        [Pair; Keypart::COUNT],
        [Pair; Keypart::COUNT],
        [f64; Keypart::COUNT],
    ) {
        let (s, bs, dt) = (self.s, self.bs, self.input.dt);
        let mut gain = [[0.0; 2]; Keypart::COUNT];
        let mut info = [[0.0; 2]; Keypart::COUNT];
        let mut later = [0.0; Keypart::COUNT];
        for j in 0..Keypart::COUNT {
            let g = bs.grown(Keypart::ALL[j], node.sigma[j], dt);
            let seen = bs.observed(g);
            gain[j] = [weight * log_safe(d[j], g), weight * log_safe(d[j], seen)];
            info[j] = [
                -weight * s.information_weight * g.ln(),
                -weight * s.information_weight * seen.ln(),
            ];
            let g2 = bs.grown(Keypart::ALL[j], g, dt);
            let seen2 = bs.observed(g2);
            later[j] = weight
                * s.gamma
                * (log_safe(d[j], seen2) - log_safe(d[j], g2)
                    + s.information_weight * (g2 / seen2).ln());
        }
        (gain, info, later)
    }

    /// The children of node `b` in step `m`: every joint target while there are at most
    /// `max_joint_combinations`, else a coordinate ascent from every camera continuing its
    /// last target, and the best code's neighbours that change one camera's target.
    pub fn children(
        &self,
        b: usize,
        node: &Node,
        m: usize,
        out: &mut Vec<Child>,
    ) -> Result<Vec<Vec<Move>>> {
        let s = self.s;
        let d = &self.forecast.dist[m.min(self.forecast.dist.len() - 1)];
        let weight = s.gamma.powi(m as i32);
        let per_cam = self.moves(node, m)?;
        let (gain, info, later) = self.terms(node, d, weight);
        // (objective, information + value to go, mask, information) of a joint target.
        let score = |combo: usize| {
            let mut mask = 0u16;
            let mut reach = [i32::MAX; Keypart::COUNT];
            for (c, k) in self.combos.digits(combo).enumerate() {
                let (_, seen, cycles) = per_cam[c][k];
                mask |= seen;
                let tm = self.target_masks[c][k];
                for (j, r) in reach.iter_mut().enumerate() {
                    if tm >> j & 1 == 1 {
                        *r = (*r).min(cycles);
                    }
                }
            }
            let mut obj = node.objective
                + (0..Keypart::COUNT)
                    .map(|j| gain[j][usize::from(mask >> j & 1 == 1)])
                    .sum::<f64>();
            let information = node.information
                + (0..Keypart::COUNT)
                    .map(|j| info[j][usize::from(mask >> j & 1 == 1)])
                    .sum::<f64>();
            if m == 1 && s.switch_cost > 0.0 {
                for ((cands, st), k) in self
                    .candidates
                    .iter()
                    .zip(self.input.states)
                    .zip(self.combos.digits(combo))
                {
                    let (p, t) = cands[k];
                    obj -= s.switch_cost * ((p - st.pan).abs() + (t - st.tilt).abs());
                }
            }
            // Heuristic value to go: ranks the beam at every step (and picks the final
            // sequence); not part of the reported objective.
            let h: f64 = (0..Keypart::COUNT)
                .filter(|&j| mask >> j & 1 == 0 && reach[j] < i32::MAX)
                .map(|j| later[j] * s.gamma.powi(reach[j]))
                .sum();
            (obj, information + h, mask, information)
        };
        let mut push = |combo: usize| {
            let (obj, ranked, mask, information) = score(combo);
            out.push((obj, ranked, b, combo, mask, information));
        };
        if self.combos.count <= s.max_joint_combinations {
            (0..self.combos.count).for_each(&mut push);
        } else {
            let code = self.ascend(node, &score);
            push(code);
            for (c, cands) in self.candidates.iter().enumerate() {
                let digit = self.combos.digit(code, c);
                for k in (0..cands.len()).filter(|&k| k != digit) {
                    push(self.combos.with_digit(code, c, k));
                }
            }
        }
        Ok(per_cam)
    }

    /// Two rounds of coordinate ascent on `score`'s ranked total from the code where every
    /// camera continues `node`'s last target.
    fn ascend(&self, node: &Node, score: &dyn Fn(usize) -> (f64, f64, u16, f64)) -> usize {
        let mut code = self
            .combos
            .code(self.candidates.iter().enumerate().map(|(c, cands)| {
                node.plan
                    .last()
                    .and_then(|t| cands.iter().position(|q| *q == t[c]))
                    .unwrap_or(0)
            }));
        let total = |combo: usize| {
            let (o, r, _, _) = score(combo);
            o + r
        };
        let mut best = total(code);
        for _ in 0..2 {
            for (c, cands) in self.candidates.iter().enumerate() {
                let base = self.combos.with_digit(code, c, 0);
                for k in 0..cands.len() {
                    let v = total(base + k * self.combos.place[c]);
                    if v > best {
                        best = v;
                        code = base + k * self.combos.place[c];
                    }
                }
            }
        }
        code
    }

    /// The beam after one step: the `beam` best `children` (of `parents`, whose moves are
    /// `moved`), each a node.
    pub fn advance(
        &self,
        parents: &[Node],
        moved: &[Vec<Vec<Move>>],
        mut children: Vec<Child>,
    ) -> Vec<Node> {
        let bs = self.bs;
        children.sort_by(|a, b| (b.0 + b.1).total_cmp(&(a.0 + a.1)));
        children.truncate(self.s.beam);
        children
            .into_iter()
            .map(|(objective, ranked, b, combo, mask, information)| {
                let node = &parents[b];
                let mut states = Vec::with_capacity(self.candidates.len());
                let mut targets = Vec::with_capacity(self.candidates.len());
                for (c, k) in self.combos.digits(combo).enumerate() {
                    states.push(moved[b][c][k].0);
                    targets.push(self.candidates[c][k]);
                }
                let sigma = std::array::from_fn(|j| {
                    let g = bs.grown(Keypart::ALL[j], node.sigma[j], self.input.dt);
                    if mask >> j & 1 == 1 {
                        bs.observed(g)
                    } else {
                        g
                    }
                });
                let mut plan = node.plan.clone();
                plan.push(targets);
                Node {
                    states,
                    sigma,
                    objective,
                    information,
                    to_go: ranked - information,
                    plan,
                }
            })
            .collect()
    }
}

/// Errors unless the best node exists (a beam of at least one).
pub(crate) fn best(beam: Vec<Node>) -> Result<Node> {
    beam.into_iter().next().ok_or(GazeError::InvalidSetting {
        name: "beam",
        reason: "empty".into(),
    })
}
