//! Extension (issue 14): how far the person may lie outside each estimated keypart cylinder.
//!
//! A keypart's padding is the sum of two terms:
//!
//! * a **shape margin**, learned: the person is not made of cylinders (a chest is wider than
//!   the torso cylinder, a head is an egg), and where a keypart's cloud is seen its points
//!   show by how much. Each frame the `cloud_quantile` of the cloud's distances outside its
//!   registered cylinders (its own with its hand or foot, and the
//!   [connectors](crate::body::BodyPose::connectors)) is recorded; the margin is the `margin_quantile` of the last
//!   `window` records (a ring: bounded memory). Before any record, `default_margin`. Never
//!   less than `radius_margin[part]` times the keypart's radius: what a cloud never shows (the back
//!   of a head, a neck, a chest wider than its cylinder seen edge-on) it cannot teach.
//! * this frame's **uncertainty**: for a keypart registered to its cloud, the largest
//!   disagreement between a fused keypoint of the keypart and the same keypoint of the
//!   tree (a misfit shows there first; the median of the head's and the torso's several
//!   keypoints, so one bad lift does not count as a misfit; of those two, only keypoints
//!   within `keypoint_gate` of the keypart's own cloud, so a face lifted onto the wall
//!   does not pad a head its cloud placed), plus `unseen_end` when its end
//!   keypoint was not fused or lies inside the torso deeper than the limb is thick (a limb
//!   whose hand or foot end nobody saw may point anywhere its cloud allows), scaled by the
//!   share of the limb its cloud does not reach ([`cloud_reach`]: a rigid limb is pinned
//!   where its cloud is), plus `one_side` torso radii for a torso whose shoulder and hip
//!   were fused on one side and nothing of the other (its turn about that side is not
//!   fixed);
//!   for a keypart placed without registration (supplemented, too few points, absent),
//!   `unregistered`, and at least that for one registered but left with fewer than
//!   `min_cloud` points (a limb whose end keypoint two or more cameras lifted excepted).
//!
//! With `frame_margin`, the margin is never less than this frame's own median outside
//! distance (the window's median hides one frame registered beside its points).
//! The sum is clamped into `[floor, max]`. [`PaddingEstimator::update`] writes it into the
//! estimate's [`TreeEstimate::padding`]. A frame without an estimate reports the last one
//! held ([`PaddingEstimator::hold`]), its paddings grown at walking speed. A keypart that
//! moved faster than a person can is padded to cover where it last was plausible as well
//! ([`PaddingEstimator::check_jumps`]), and an arm nothing placed this frame to cover how
//! far it can have moved since it was last registered ([`PaddingEstimator::grow_unseen`]).

use std::collections::VecDeque;

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::hierarchy::{PartStatus, TreeEstimate};
use super::refine::RayObservation;
use crate::body::{BodyPose, Keypart, Keypoint};
use crate::keyparts::labels::KeypartClouds;
use hct_geom::error::{HctError, Result};

/// How far a body's surface reaches outside the model's envelope at the body's own pose, as
/// fractions of each keypart's radius ([`Keypart::index`] order: torso, head, upper and lower
/// arms, upper and lower legs), each surface point counted for the keypart that owns the
/// envelope cylinder nearest to it ([`BodyPose::envelope`](crate::body::BodyPose::envelope):
/// the keypart cylinders, the hands and feet, the neck and the girdles): the 99th percentile
/// over the surface of the simulated cell's bodies (`hct_sim::person::human_shapes`: a chest
/// wider than deep, shoulder caps, an egg-shaped head, limbs tapering from their proximal
/// joint), 12 seeded persons of 1.55–1.95 m in the avoidance scene's poses, rounded up, at
/// least 0.05 (`cargo run --release -p hct-cli --example shape_margin` measures it; a
/// deployment measures it on its own body-shape data). Before the connectors (issue 14) the
/// shoulder caps, the neck and the hips lay outside every cylinder and these were 0.1–1.1.
pub const SHAPE_MARGINS: [f64; Keypart::COUNT] =
    [0.13, 0.08, 0.05, 0.05, 0.05, 0.05, 0.1, 0.05, 0.1, 0.05];

/// Settings of [`PaddingEstimator`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PaddingSettings {
    /// The quantile of one frame's outside distances recorded, in `[0, 1]`.
    pub cloud_quantile: f64,
    /// The quantile over the recorded frames that is the margin, in `[0, 1]`.
    pub margin_quantile: f64,
    /// Frames recorded per keypart.
    pub window: usize,
    /// The margin before anything is recorded, metres.
    pub default_margin: f64,
    /// The least shape margin per keypart ([`Keypart::index`] order), as a fraction of the
    /// keypart's radius: where a cloud never shows the person's side (the back of a head,
    /// the neck between head and torso, a chest wider than the torso cylinder seen
    /// edge-on, a shoulder's cap), the learned margin cannot know it. The defaults
    /// ([`SHAPE_MARGINS`]) are how far a body's surface reaches outside the model's
    /// cylinders at the body's own pose.
    pub radius_margin: [f64; Keypart::COUNT],
    /// Added when a keypart's end keypoint was not fused, metres.
    pub unseen_end: f64,
    /// For the head and the torso, registered to a cloud of at least
    /// [`MIN_REACH_POINTS`] points: a fused keypoint farther than this, metres, from every
    /// point of the keypart's cloud is not counted in the disagreement (a nose or an ear
    /// lifted onto the wall behind it is far from the head's own points; the cloud that
    /// placed the keypart is where it is). Limbs count every keypoint: a limb's end may
    /// lie beyond where its cloud reaches.
    pub keypoint_gate: f64,
    /// The uncertainty of a keypart placed without registration, metres.
    pub unregistered: f64,
    /// Least padding, metres.
    pub floor: f64,
    /// Largest padding, metres.
    pub max: f64,
    /// How fast an unseen person may move, m/s: a held estimate's paddings grow by this per
    /// second since it was made (ISO 13855's walking speed, 1.6 m/s).
    pub person_speed: f64,
    /// Largest padding of a held estimate, metres.
    pub max_held: f64,
    /// A keypart registered but left with fewer cloud points than this (after the arms'
    /// points on the torso are dropped), unless two or more cameras lifted its end keypoint,
    /// is padded at least as much as an [`unregistered`](Self::unregistered) one; 0: never.
    #[serde(default = "default_min_cloud")]
    pub min_cloud: usize,
    /// The shape margin is never less than this frame's median distance of the keypart's
    /// cloud outside its cylinders (the window's median of `cloud_quantile`s is the margin
    /// otherwise).
    #[serde(default = "default_true")]
    pub frame_margin: bool,
    /// Added to the torso's padding, as a multiple of its radius, when its shoulder and hip
    /// were fused on one side and nothing of the other: its turn about that side is not
    /// fixed. 0: never.
    #[serde(default = "default_one_side")]
    pub one_side: f64,
    /// [`PaddingEstimator::check_jumps`]: the fastest a keypart's ends move, m/s (default
    /// 2.0, ISO 13855's hand and arm reach speed; infinite: no check).
    #[serde(default = "default_jump_speed")]
    pub jump_speed: f64,
    /// What two estimates of a still keypart may differ by, metres (default 0.1).
    #[serde(default = "default_jump_slack")]
    pub jump_slack: f64,
}

fn default_jump_speed() -> f64 {
    2.0
}

fn default_jump_slack() -> f64 {
    0.1
}

fn default_min_cloud() -> usize {
    MIN_REACH_POINTS
}

fn default_true() -> bool {
    true
}

fn default_one_side() -> f64 {
    2.0
}

impl Default for PaddingSettings {
    fn default() -> Self {
        PaddingSettings {
            cloud_quantile: 0.9,
            margin_quantile: 0.5,
            window: 100,
            default_margin: 0.08,
            radius_margin: SHAPE_MARGINS,
            unseen_end: 0.15,
            keypoint_gate: 0.1,
            unregistered: 0.25,
            floor: 0.01,
            max: 0.6,
            person_speed: 1.6,
            max_held: 1.5,
            min_cloud: default_min_cloud(),
            frame_margin: default_true(),
            one_side: default_one_side(),
            jump_speed: default_jump_speed(),
            jump_slack: default_jump_slack(),
        }
    }
}

impl PaddingSettings {
    /// Errors on a quantile outside `[0, 1]`, an empty window, or a negative, non-finite or
    /// misordered length.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, reason: String| Err(HctError::InvalidSetting { name, reason });
        for (name, q) in [
            ("padding.cloud_quantile", self.cloud_quantile),
            ("padding.margin_quantile", self.margin_quantile),
        ] {
            if !(0.0..=1.0).contains(&q) {
                return bad(name, format!("must be in [0, 1], got {q}"));
            }
        }
        if self.window == 0 {
            return bad("padding.window", "must be at least 1".to_owned());
        }
        if let Some(m) = self
            .radius_margin
            .iter()
            .find(|m| !(m.is_finite() && **m >= 0.0))
        {
            return bad(
                "padding.radius_margin",
                format!("must be finite and >= 0, got {m}"),
            );
        }
        for (name, v) in [
            ("padding.default_margin", self.default_margin),
            ("padding.unseen_end", self.unseen_end),
            ("padding.keypoint_gate", self.keypoint_gate),
            ("padding.unregistered", self.unregistered),
            ("padding.floor", self.floor),
            ("padding.max", self.max),
            ("padding.person_speed", self.person_speed),
            ("padding.max_held", self.max_held),
            ("padding.one_side", self.one_side),
            ("padding.jump_slack", self.jump_slack),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(name, format!("must be finite and >= 0, got {v}"));
            }
        }
        if self.jump_speed.is_nan() || self.jump_speed <= 0.0 {
            return bad(
                "padding.jump_speed",
                format!("must be > 0 (infinite: no check), got {}", self.jump_speed),
            );
        }
        if self.floor > self.max {
            return bad(
                "padding.floor",
                format!("floor {} exceeds max {}", self.floor, self.max),
            );
        }
        Ok(())
    }
}

/// The fewest cloud points that pin a limb's axis ([`cloud_reach`]).
pub const MIN_REACH_POINTS: usize = 20;

/// The share of `cylinder`'s length, in `[0, 1]`, that `cloud` reaches along its axis from the
/// base: the 90th percentile of the points' axial coordinates over the length; 0 for fewer
/// than [`MIN_REACH_POINTS`] points or a cylinder of no length.
pub fn cloud_reach(cylinder: &crate::shape::Cylinder, cloud: &[Point3<f64>]) -> f64 {
    if cloud.len() < MIN_REACH_POINTS || cylinder.length <= 0.0 {
        return 0.0;
    }
    let mut t: Vec<f64> = cloud
        .iter()
        .map(|p| (p - cylinder.base).dot(&cylinder.axis))
        .filter(|t| t.is_finite())
        .collect();
    quantile(&mut t, 0.9).map_or(0.0, |r| (r / cylinder.length).clamp(0.0, 1.0))
}

/// Extension (issue 14): how far a limb's end at `end`, hanging from `joint`, may be from
/// where it is drawn when all that holds it is the detections' rays (`rays`, one-sided: the
/// end lies at or behind each ray's `range`, the surface its camera saw there; range 0: no
/// surface known), the limb `length` from `joint` to `end` (its envelope's farthest point
/// from the joint lies `reach` from it). On each ray the end lies on the chord inside the
/// sphere of radius `length + slack` about the joint, at or behind the surface; the farthest
/// chord point from `end`, scaled by `reach / length` (the hand or foot beyond the end turns
/// with it), bounds how far the limb's envelope moves. The tightest over the rays (the end
/// lies on every one); `None` without a ray that meets the sphere behind its surface.
pub fn ray_reach<'a>(
    joint: &Point3<f64>,
    end: &Point3<f64>,
    reach: f64,
    rays: impl IntoIterator<Item = &'a RayObservation>,
    slack: f64,
) -> Option<f64> {
    let length = (end - joint).norm();
    if !(length > 1e-6 && reach.is_finite()) {
        return None;
    }
    let radius = length + slack;
    let scale = (reach / length).max(1.0);
    rays.into_iter()
        .filter_map(|r| {
            let u = r.direction.into_inner();
            let to = joint - r.origin;
            let tc = u.dot(&to);
            let across2 = to.norm_squared() - tc * tc;
            let h2 = radius * radius - across2;
            if h2 < 0.0 {
                return None;
            }
            let h = h2.sqrt();
            let (lo, hi) = ((tc - h).max(r.range.max(0.0)), tc + h);
            if lo > hi {
                return None;
            }
            let at = |t: f64| r.origin + u * t;
            Some((at(lo) - end).norm().max((at(hi) - end).norm()) * scale)
        })
        .reduce(f64::min)
}

/// The keypart paddings of a stream of estimates (see the module docs).
#[derive(Debug, Clone)]
pub struct PaddingEstimator {
    settings: PaddingSettings,
    margins: Vec<VecDeque<f64>>,
    anchors: [Option<Anchor>; Keypart::COUNT],
}

/// Where a keypart was last found plausible ([`PaddingEstimator::check_jumps`]).
#[derive(Debug, Clone, Copy)]
struct Anchor {
    time: f64,
    base: Point3<f64>,
    end: Point3<f64>,
    padding: f64,
}

impl Anchor {
    /// How far `c`'s ends lie from this reference's, the farther of the two.
    fn jump(&self, c: &crate::body::CylinderPose) -> f64 {
        (c.base - self.base).norm().max((c.end() - self.end).norm())
    }
}

/// The upper and lower arms: the parts [`PaddingEstimator::grow_unseen`] grows.
fn is_arm(part: Keypart) -> bool {
    matches!(
        part,
        Keypart::LeftUpperArm
            | Keypart::LeftLowerArm
            | Keypart::RightUpperArm
            | Keypart::RightLowerArm
    )
}

/// How far from `part`'s estimated axis the person's limb can lie, given the registered
/// keyparts of `estimate`: the lengths of `part` (with its hand or foot) and of its
/// unregistered ancestors up to the nearest registered one (or the torso, registered or
/// not), plus the distance from `part`'s joint to the joint where that chain leaves that
/// ancestor, plus the ancestor's own padding (the joint is where the ancestor is, which its
/// padding bounds: a jumped ancestor's covers where it was).
fn limb_reach(estimate: &TreeEstimate, part: Keypart) -> f64 {
    let pose = &estimate.pose;
    let extremity = BodyPose::EXTREMITY_LIMBS
        .iter()
        .position(|&p| p == part)
        .map_or(0.0, |i| pose.extremities[i].length);
    let mut reach = pose.cylinder(part).length + extremity;
    let mut top = part;
    while let Some(parent) = top.parent() {
        if parent.depth() == 0 || estimate.parts[parent.index()].status.registered() {
            break;
        }
        reach += pose.cylinder(parent).length;
        top = parent;
    }
    let ancestor = top.parent().map_or(0, Keypart::index);
    reach + (pose.cylinder(part).base - pose.cylinder(top).base).norm() + estimate.padding[ancestor]
}

/// The `q`-quantile (nearest rank) of `v`, reordered; `None` if empty.
fn quantile(v: &mut [f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    let (_, x, _) = v.select_nth_unstable_by(i, f64::total_cmp);
    Some(*x)
}

impl PaddingEstimator {
    /// An estimator with nothing recorded.
    pub fn new(settings: PaddingSettings) -> Result<Self> {
        settings.validate()?;
        Ok(PaddingEstimator {
            settings,
            margins: vec![VecDeque::with_capacity(settings.window); Keypart::COUNT],
            anchors: [None; Keypart::COUNT],
        })
    }

    /// The current shape margin of `part`, metres.
    pub fn margin(&self, part: Keypart) -> f64 {
        let mut v: Vec<f64> = self.margins[part.index()].iter().copied().collect();
        quantile(&mut v, self.settings.margin_quantile).unwrap_or(self.settings.default_margin)
    }

    /// The estimate to report when a frame gives none (the torso could not be placed): the
    /// last estimate, made `age` seconds ago, with every padding grown by
    /// `person_speed · age` (at most `max_held`) and every keypart marked
    /// [`PartStatus::Absent`]. A person who is not seen is where they were, give or take how
    /// far they can have walked — never nowhere. Errors on a negative or non-finite age.
    pub fn hold(&self, last: &TreeEstimate, age: f64) -> Result<TreeEstimate> {
        if !(age.is_finite() && age >= 0.0) {
            return Err(HctError::InvalidSetting {
                name: "age",
                reason: format!("must be finite and >= 0, got {age}"),
            });
        }
        let mut held = last.clone();
        let grow = self.settings.person_speed * age;
        for (pad, part) in held.padding.iter_mut().zip(held.parts.iter_mut()) {
            *pad = (*pad + grow).min(self.settings.max_held.max(*pad));
            part.status = PartStatus::Absent;
        }
        Ok(held)
    }

    /// Whether the checks against the references are on (`jump_speed` finite); errors on
    /// a `time` that is not finite (named `what`) or is before a reference.
    fn references_hold_at(&self, time: f64, what: &'static str) -> Result<bool> {
        if !time.is_finite() {
            return Err(HctError::NonFinite { what });
        }
        if !self.settings.jump_speed.is_finite() {
            return Ok(false);
        }
        if let Some(a) = self.anchors.iter().flatten().find(|a| a.time > time) {
            return Err(HctError::InvalidSetting {
                name: "time",
                reason: format!("{time} is before a reference at {}", a.time),
            });
        }
        Ok(true)
    }

    /// Extension (issue 14): plausibility across frames. A keypart whose ends moved
    /// farther from where it was last found plausible than `jump_speed` allows in the time
    /// since (plus `jump_slack`) was placed on something else, or the last place was wrong:
    /// either way the person is in one of the two. Its padding grows to cover both — the
    /// distance its ends jumped, plus the old place's padding, plus how far the person can
    /// have moved since (at most `max_held`) — and the old place stays the reference until
    /// the new one is reachable from it. A plausible keypart becomes its own reference.
    /// Call it after [`update_with_rays`](Self::update_with_rays), with frame times that
    /// do not go back; returns which keypart was padded so. Only registered keyparts
    /// ([`PartStatus::Converged`], [`PartStatus::IterationLimit`]) are checked or become
    /// references. Errors on a time that is not finite or goes back past a reference.
    ///
    /// Why: three cameras once placed a whole arm 0.5 m from the person for two frames, its
    /// elbow and wrist consistent with each other and its cloud (someone else's points)
    /// well fitted, so no check within one frame could tell (separation error +228 mm).
    pub fn check_jumps(
        &mut self,
        estimate: &mut TreeEstimate,
        time: f64,
    ) -> Result<[bool; Keypart::COUNT]> {
        let s = self.settings;
        let mut jumped = [false; Keypart::COUNT];
        if !self.references_hold_at(time, "check_jumps time")? {
            return Ok(jumped);
        }
        for part in Keypart::ALL {
            let j = part.index();
            // Only a registration is a measurement: a keypart placed without one (absent,
            // supplemented, too few points) is a guess, padded as unregistered already, and
            // a guess that moves (a leg stood up under its hip) is neither evidence nor a
            // reference.
            if !estimate.parts[j].status.registered() {
                continue;
            }
            let c = &estimate.pose.cylinders[j];
            let (base, end) = (c.base, c.end());
            let here = Anchor {
                time,
                base,
                end,
                padding: estimate.padding[j],
            };
            let Some(a) = self.anchors[j] else {
                self.anchors[j] = Some(here);
                continue;
            };
            let reach = s.jump_speed * (time - a.time);
            let jump = a.jump(c);
            if jump <= reach + s.jump_slack {
                self.anchors[j] = Some(here);
                continue;
            }
            jumped[j] = true;
            let cover = (jump + a.padding + reach).min(s.max_held);
            estimate.padding[j] = estimate.padding[j].max(cover);
        }
        Ok(jumped)
    }

    /// Extension (issue 14): time since an arm was last seen. An upper or lower arm neither
    /// registered this frame nor with its end keypoint in `fused` is placed by a guess (its
    /// last angles on this frame's parent), while the person's arm moves on at up to
    /// `jump_speed` (ISO 13855's hand and arm speed): its padding grows to cover where the limb was last registered
    /// ([`check_jumps`](Self::check_jumps)'s reference) and how far it can have moved since
    /// — the distance from there to the guess, plus the reference's padding, plus
    /// `jump_speed` times the time since — but never past `max_held` nor past where the
    /// limb can reach: its chain's length from the nearest registered ancestor (a hand or
    /// foot included) plus how far the guess's joint lies from where the chain leaves that
    /// ancestor (every point within that reach of the chain's root lies that close to the
    /// guess's axis) plus that ancestor's padding. A limb never registered keeps its padding. Call it after
    /// [`check_jumps`](Self::check_jumps), with the same time; returns which limb was padded
    /// so; with an infinite `jump_speed` (no references) nothing grows. Errors on a time that
    /// is not finite or goes back past a reference.
    ///
    /// Why: seen by one camera from behind, an arm reaching forward is hidden by the torso
    /// for seconds, its elbow and wrist detected without confidence; the guess stays where
    /// the arm was while the hand reaches 0.5 m on (separation error +250 mm with the
    /// fixed `unregistered` padding). Legs are left at their padding: a shank hidden behind
    /// a table for a whole task grew to its full reach (0.7 m) above the table, and the arm
    /// waited (avoidance, multi-active, 25 trials per phase: 98 → 48 of 100 completed).
    pub fn grow_unseen(
        &mut self,
        estimate: &mut TreeEstimate,
        fused: &[Option<Point3<f64>>; Keypoint::COUNT],
        time: f64,
    ) -> Result<[bool; Keypart::COUNT]> {
        let s = self.settings;
        let mut grown = [false; Keypart::COUNT];
        if !self.references_hold_at(time, "grow_unseen time")? {
            return Ok(grown);
        }
        for part in Keypart::ALL {
            let j = part.index();
            let seen = estimate.parts[j].status.registered()
                || part
                    .end_keypoint()
                    .is_some_and(|k| fused[k.index()].is_some());
            if seen || !is_arm(part) {
                continue;
            }
            let Some(a) = self.anchors[j] else {
                continue;
            };
            let jump = a.jump(&estimate.pose.cylinders[j]);
            let cover = (jump + a.padding + s.jump_speed * (time - a.time))
                .min(s.max_held)
                .min(limb_reach(estimate, part));
            if cover > estimate.padding[j] {
                estimate.padding[j] = cover;
                grown[j] = true;
            }
        }
        Ok(grown)
    }

    /// Records this frame's clouds against the estimate and sets `estimate.padding`.
    /// `clouds` are the clouds the estimate was registered to, `fused` the fused keypoints.
    /// The disagreement of a keypoint is its distance from the fused one
    /// ([`PaddingEstimator::update_with_rays`] measures it against each camera's ray).
    pub fn update(
        &mut self,
        estimate: &mut TreeEstimate,
        clouds: &KeypartClouds,
        fused: &[Option<Point3<f64>>; Keypoint::COUNT],
    ) {
        self.update_with_rays(estimate, clouds, fused, &[]);
    }

    /// As [`PaddingEstimator::update`], but a keypoint some camera lifted disagrees with
    /// the tree by the confidence-weighted mean over those cameras of
    /// [`RayObservation::disagreement`] (across the ray, and along it only where the tree
    /// puts the keypoint in front of what the camera saw), not by its distance from the
    /// fused point. Why: a hip the detector guesses behind the hand that hides it is lifted
    /// onto the hand, 0.1–0.2 m in front of the hip, and the tree that the torso's cloud
    /// placed right was padded by that much (measured in the avoidance scene: a torso
    /// 15–50 mm from the truth padded 0.15–0.26 m). `rays` are this frame's
    /// ([`keypoint_rays`](crate::tree::refine::keypoint_rays)); a keypoint without a ray
    /// falls back to the fused point.
    pub fn update_with_rays(
        &mut self,
        estimate: &mut TreeEstimate,
        clouds: &KeypartClouds,
        fused: &[Option<Point3<f64>>; Keypoint::COUNT],
        rays: &[RayObservation],
    ) {
        self.update_with_pixel_rays(estimate, clouds, fused, rays, &[]);
    }

    /// As [`PaddingEstimator::update_with_rays`], and a limb registered without a cloud
    /// (fewer than `min_cloud` points) whose end keypoint was not fused but was detected
    /// (`pixel_rays`, [`pixel_rays`](crate::tree::refine::pixel_rays)) is padded at least
    /// by how far along a ray its end may be ([`ray_reach`], the sphere's radius the limb's
    /// length plus `jump_slack`, what the estimated joint may be off by): nothing but that
    /// ray holds it.
    /// Why: both cameras behind the person, a forearm hidden in front of the body, its
    /// wrist detected 5 px from the truth by one camera and lifted by none, was placed
    /// 0.3 m off and padded 0.25 m (separation error +78 mm).
    pub fn update_with_pixel_rays(
        &mut self,
        estimate: &mut TreeEstimate,
        clouds: &KeypartClouds,
        fused: &[Option<Point3<f64>>; Keypoint::COUNT],
        rays: &[RayObservation],
        pixel_rays: &[RayObservation],
    ) {
        let s = self.settings;
        for part in Keypart::ALL {
            let j = part.index();
            let registered = estimate.parts[j].status.registered();
            // A keypart registered but left with almost no cloud (its points were another
            // part's: the torso's under a forearm hidden behind it) has nothing but its
            // keypoints to hold it: at least as uncertain as an unregistered one, unless two
            // or more cameras lifted its end keypoint (a forearm whose points were removed
            // with the robot's beside it, its wrist seen from both sides).
            let end_views = part.end_keypoint().map(|k| {
                let seen = rays.iter().filter(|r| r.keypoint == k).count();
                if rays.is_empty() {
                    usize::from(fused[k.index()].is_some())
                } else {
                    seen
                }
            });
            let cloudless = registered
                && s.min_cloud > 0
                && clouds.get(part).len() < s.min_cloud
                && end_views.is_none_or(|n| n < 2);
            let mut this_frame = 0.0f64;
            if registered {
                // Outside the keypart's own cylinders and the connectors (a shoulder's
                // points in an upper arm's cloud lie in the shoulder girdle).
                let shapes: Vec<_> = estimate
                    .pose
                    .envelope()
                    .filter(|(_, owner)| *owner == part)
                    .map(|(c, _)| c)
                    .chain(
                        estimate
                            .pose
                            .connectors
                            .iter()
                            .zip(crate::body::BodyPose::CONNECTOR_PARTS)
                            .filter(|(_, owner)| *owner != part)
                            .map(|(c, _)| *c),
                    )
                    .collect();
                let mut outside: Vec<f64> = clouds
                    .get(part)
                    .iter()
                    .map(|p| {
                        shapes
                            .iter()
                            .map(|c| c.signed_distance(p))
                            .fold(f64::INFINITY, f64::min)
                            .max(0.0)
                    })
                    .collect();
                // This frame's own median outside distance: a keypart registered beside its
                // points moves it, a few foreign points in its cloud (a forearm reaching
                // across the torso's mask) do not.
                this_frame = quantile(&mut outside, 0.5).unwrap_or(0.0);
                if let Some(m) = quantile(&mut outside, s.cloud_quantile) {
                    let ring = &mut self.margins[j];
                    if ring.len() == s.window {
                        ring.pop_front();
                    }
                    ring.push_back(m);
                }
            }
            let uncertainty = if registered {
                let cloud = clouds.get(part);
                let gated = matches!(part, Keypart::Torso | Keypart::Head);
                let gate2 = s.keypoint_gate * s.keypoint_gate;
                let on_cloud = |p: &Point3<f64>| {
                    !gated
                        || cloud.len() < MIN_REACH_POINTS
                        || cloud.iter().any(|c| (c - p).norm_squared() <= gate2)
                };
                let mut d: Vec<f64> = part
                    .keypoints()
                    .iter()
                    .filter_map(|k| {
                        let tree = estimate.pose.keypoint(*k);
                        let mut seen = rays.iter().filter(|r| r.keypoint == *k).peekable();
                        if seen.peek().is_none() {
                            return fused[k.index()].filter(on_cloud).map(|p| (p - tree).norm());
                        }
                        let (sum, weight) =
                            seen.filter(|r| on_cloud(&r.point()))
                                .fold((0.0, 0.0), |(s, w), r| {
                                    let c = r.confidence.max(1e-9);
                                    (s + c * r.disagreement(&tree), w + c)
                                });
                        (weight > 0.0).then(|| sum / weight)
                    })
                    .collect();
                // A limb's two keypoints: the larger. The head's five and the torso's four:
                // the median, so one keypoint lifted onto the wall (which the refinement's
                // robust loss already discounted) does not pad the whole keypart.
                let disagreement = if d.len() > 2 {
                    quantile(&mut d, 0.5).unwrap_or(0.0)
                } else {
                    d.iter().copied().fold(0.0, f64::max)
                };
                // An end the cameras did not see, or one inside the torso deeper than the
                // limb is thick: bodies do not interpenetrate, so such an end was lifted onto
                // an occluder (an arm in front of a person seen from behind) and the limb
                // may be anywhere its reach allows.
                let torso = &estimate.pose.cylinders[Keypart::Torso.index()];
                let end_unseen = part.end_keypoint().is_some_and(|k| {
                    fused[k.index()].is_none()
                        || (part.depth() > 0
                            && torso.signed_distance(&estimate.pose.keypoint(k))
                                < -estimate.pose.cylinders[j].radius)
                });
                // A rigid limb whose cloud reaches along it is pinned up to where the cloud
                // reaches: only the rest may turn, so the unseen end's term shrinks with
                // the share of the limb the cloud covers (its 90th-percentile reach along
                // the axis; fewer than `MIN_REACH_POINTS` points cover nothing).
                let unpinned = if end_unseen {
                    1.0 - cloud_reach(&estimate.pose.cylinders[j], cloud)
                } else {
                    0.0
                };
                // A torso whose shoulder and hip were fused on one side and nothing of the
                // other: nothing fixes its turn about that side (a person half out of the
                // image, or edge-on), so its far side may lie up to a torso's width from
                // where it is drawn. (One shoulder alone, the hips behind the table, is
                // placed at the previous turn, which tracking keeps, and is not padded so.)
                let one_side = part == Keypart::Torso && {
                    let seen = |k: Keypoint| fused[k.index()].is_some();
                    let left = seen(Keypoint::LeftShoulder) && seen(Keypoint::LeftHip);
                    let right = seen(Keypoint::RightShoulder) && seen(Keypoint::RightHip);
                    let none_left = !seen(Keypoint::LeftShoulder) && !seen(Keypoint::LeftHip);
                    let none_right = !seen(Keypoint::RightShoulder) && !seen(Keypoint::RightHip);
                    (left && none_right) || (right && none_left)
                };
                let turn = if one_side {
                    s.one_side * estimate.pose.cylinders[j].radius
                } else {
                    0.0
                };
                let registered_uncertainty = disagreement + s.unseen_end * unpinned + turn;
                if cloudless {
                    // The end along its detected rays, from the joint the limb hangs from.
                    let along = part
                        .end_keypoint()
                        .filter(|k| fused[k.index()].is_none())
                        .and_then(|k| {
                            let [parent, _] = part.keypoints() else {
                                return None;
                            };
                            let joint = estimate.pose.keypoint(*parent);
                            let end = estimate.pose.keypoint(k);
                            let reach = estimate
                                .pose
                                .envelope()
                                .filter(|(_, owner)| *owner == part)
                                .flat_map(|(c, _)| {
                                    [(c.base - joint).norm(), (c.end() - joint).norm()]
                                })
                                .fold(0.0, f64::max);
                            ray_reach(
                                &joint,
                                &end,
                                reach,
                                pixel_rays.iter().filter(|r| r.keypoint == k),
                                s.jump_slack,
                            )
                        });
                    registered_uncertainty
                        .max(s.unregistered)
                        .max(along.unwrap_or(0.0))
                } else {
                    registered_uncertainty
                }
            } else {
                s.unregistered
            };
            let mut margin = self
                .margin(part)
                .max(s.radius_margin[j] * estimate.pose.cylinders[j].radius);
            if s.frame_margin {
                // Half this frame's own cloud lies at least this far out: a keypart
                // registered off its points (a torso seen edge-on fitted a hand's breadth
                // behind them) shows it here first, where the window's median would hide one
                // bad frame. (The cloud's 90th percentile padded a torso 0.24 m for a
                // forearm reaching across its mask and held the arm: 97 of 100.)
                margin = margin.max(this_frame);
            }
            estimate.padding[j] = (margin + uncertainty).clamp(s.floor, s.max);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::{BodyModel, BodyState};
    use crate::tree::hierarchy::{NodeStatus, PartOutcome};

    fn estimate() -> (TreeEstimate, KeypartClouds) {
        let model = BodyModel::default();
        let state = BodyState::default();
        let pose = model.forward_kinematics(&state).unwrap();
        let mut clouds = KeypartClouds::default();
        for part in Keypart::ALL {
            let c = pose.cylinder(part);
            let rot = c.axis_rotation();
            for i in 0..100 {
                let a = i as f64 * 0.7;
                let z = (i as f64 + 0.5) / 100.0 * c.length;
                let local = nalgebra::Vector3::new(c.radius * a.cos(), c.radius * a.sin(), z);
                clouds.clouds[part.index()].push(c.base + rot * local);
            }
        }
        let outcome = PartOutcome {
            status: PartStatus::Converged,
            rms: 0.0,
            points: 100,
            iterations: 3,
        };
        (
            TreeEstimate {
                state,
                pose,
                nodes: [NodeStatus::Observed; Keypart::COUNT],
                parts: [outcome; Keypart::COUNT],
                padding: [0.0; Keypart::COUNT],
                limits: Default::default(),
            },
            clouds,
        )
    }

    /// One frame whose cloud lies 6 cm outside its cylinder, after a window of tight ones:
    /// the window's median margin does not move, but with `frame_margin` the padding
    /// reaches that frame's cloud; without, it stays the median's. A fifth of a cloud
    /// foreign and far out moves neither.
    #[test]
    fn a_frame_whose_cloud_lies_outside_is_padded_to_reach_it() {
        let (mut est, clouds) = estimate();
        let exact = est.pose.keypoints.map(Some);
        let j = Keypart::Torso.index();
        let c = est.pose.cylinders[j];
        let mut off = clouds.clone();
        // The torso's points pushed 6 cm out from its axis.
        for p in &mut off.clouds[j] {
            let t = (*p - c.base).dot(&c.axis);
            let foot = c.base + c.axis.into_inner() * t;
            let out = (*p - foot).normalize();
            *p += out * 0.06;
        }
        for frame_margin in [true, false] {
            let settings = PaddingSettings {
                frame_margin,
                ..Default::default()
            };
            let mut p = PaddingEstimator::new(settings).unwrap();
            for _ in 0..20 {
                p.update(&mut est, &clouds, &exact);
            }
            let tight = est.padding[j];
            // A fifth of the cloud foreign, 0.3 m out (a forearm across the torso's mask):
            // the median does not move, nor does the padding.
            let mut foreign = clouds.clone();
            let n = foreign.clouds[j].len() / 5;
            for p in foreign.clouds[j].iter_mut().take(n) {
                let t = (*p - c.base).dot(&c.axis);
                let foot = c.base + c.axis.into_inner() * t;
                *p += (*p - foot).normalize() * 0.3;
            }
            p.update(&mut est, &foreign, &exact);
            assert!(
                est.padding[j] < tight + 0.01,
                "{} vs {tight}",
                est.padding[j]
            );
            p.update(&mut est, &off, &exact);
            if frame_margin {
                assert!(est.padding[j] >= 0.06 - 1e-9, "{}", est.padding[j]);
            } else {
                assert!(
                    (est.padding[j] - tight).abs() < 1e-9,
                    "{} vs {tight}",
                    est.padding[j]
                );
            }
        }
    }

    /// A torso whose shoulder and hip were fused on one side and nothing of the other is
    /// padded by `one_side` radii more; a keypoint on each side, or a shoulder alone, adds
    /// nothing.
    #[test]
    fn a_torso_seen_on_one_side_only_is_padded_for_its_turn() {
        let (mut est, clouds) = estimate();
        let settings = PaddingSettings {
            floor: 0.0,
            ..Default::default()
        };
        let j = Keypart::Torso.index();
        let radius = est.pose.cylinders[j].radius;
        let exact = est.pose.keypoints.map(Some);
        let mut p = PaddingEstimator::new(settings).unwrap();
        p.update(&mut est, &clouds, &exact);
        let both = est.padding[j];
        let mut left_only = exact;
        for k in [Keypoint::RightShoulder, Keypoint::RightHip] {
            left_only[k.index()] = None;
        }
        p.update(&mut est, &clouds, &left_only);
        assert!((est.padding[j] - both - settings.one_side * radius).abs() < 1e-9);
        let mut right_only = exact;
        for k in [Keypoint::LeftShoulder, Keypoint::LeftHip] {
            right_only[k.index()] = None;
        }
        p.update(&mut est, &clouds, &right_only);
        assert!((est.padding[j] - both - settings.one_side * radius).abs() < 1e-9);
        // A shoulder on each side: the turn is fixed.
        let mut diagonal = exact;
        for k in [Keypoint::RightShoulder, Keypoint::LeftHip] {
            diagonal[k.index()] = None;
        }
        p.update(&mut est, &clouds, &diagonal);
        assert!(
            est.padding[j] < both + 0.05 * radius,
            "{} vs {both}",
            est.padding[j]
        );
        // A shoulder alone (the hips hidden): placed at the tracked turn, not padded for it.
        let mut shoulder = exact;
        for k in [
            Keypoint::RightShoulder,
            Keypoint::LeftHip,
            Keypoint::RightHip,
        ] {
            shoulder[k.index()] = None;
        }
        p.update(&mut est, &clouds, &shoulder);
        assert!(
            est.padding[j] < both + 0.05 * radius,
            "{} vs {both}",
            est.padding[j]
        );
    }

    /// A keypart registered but left with fewer cloud points than `min_cloud` is padded
    /// as unregistered; with `min_cloud = 0`, enough points, or its end keypoint lifted by
    /// two cameras, as registered.
    #[test]
    fn a_keypart_left_without_its_cloud_is_padded_as_unregistered() {
        let (mut est, clouds) = estimate();
        let exact = est.pose.keypoints.map(Some);
        let j = Keypart::RightLowerArm.index();
        let mut few = clouds.clone();
        few.clouds[j].truncate(MIN_REACH_POINTS - 1);
        let settings = PaddingSettings::default();
        let mut p = PaddingEstimator::new(settings).unwrap();
        p.update(&mut est, &clouds, &exact);
        let full = est.padding[j];
        p.update(&mut est, &few, &exact);
        let margin = p
            .margin(Keypart::RightLowerArm)
            .max(settings.radius_margin[j] * est.pose.cylinders[j].radius);
        assert!((est.padding[j] - (margin + settings.unregistered)).abs() < 1e-12);
        assert!(est.padding[j] > full + 0.2);
        let mut never = PaddingEstimator::new(PaddingSettings {
            min_cloud: 0,
            ..settings
        })
        .unwrap();
        never.update(&mut est, &few, &exact);
        assert!(est.padding[j] < full + 0.05, "{} vs {full}", est.padding[j]);
        // Its wrist lifted by two cameras (exactly): registered as it is; by one: not.
        let w = est.pose.keypoint(Keypoint::RightWrist);
        let ray = |origin: Point3<f64>| RayObservation {
            keypoint: Keypoint::RightWrist,
            origin,
            direction: nalgebra::Unit::new_normalize(w - origin),
            range: (w - origin).norm(),
            confidence: 0.8,
        };
        let two = [
            ray(w + nalgebra::Vector3::new(2.0, 0.0, 0.5)),
            ray(w + nalgebra::Vector3::new(0.0, 2.0, 0.5)),
        ];
        p.update_with_rays(&mut est, &few, &exact, &two);
        assert!(est.padding[j] < full + 0.05, "{} vs {full}", est.padding[j]);
        p.update_with_rays(&mut est, &few, &exact, &two[..1]);
        assert!(est.padding[j] > full + 0.2);
    }

    /// A head's and a torso's fused keypoints lifted far from their own clouds (onto the
    /// wall) do not pad them; near the cloud they do; a limb counts its keypoints wherever
    /// they are; a head with too few cloud points counts them too.
    #[test]
    fn keypoints_far_from_the_cloud_do_not_pad_the_head_or_torso() {
        let (mut est, clouds) = estimate();
        // No floor: the differences below are the disagreements themselves. A head with a
        // small cloud stays registered here (`min_cloud` has its own test).
        let settings = PaddingSettings {
            floor: 0.0,
            min_cloud: 0,
            ..Default::default()
        };
        let mut p = PaddingEstimator::new(settings).unwrap();
        let exact = est.pose.keypoints.map(Some);
        p.update(&mut est, &clouds, &exact);
        let base = est.padding;
        let away = nalgebra::Vector3::new(0.5, 0.0, 0.0);
        let mut fused = exact;
        for k in [
            Keypoint::Nose,
            Keypoint::LeftEye,
            Keypoint::RightEye,
            Keypoint::LeftShoulder,
            Keypoint::RightShoulder,
            Keypoint::LeftHip,
            Keypoint::LeftElbow,
        ] {
            fused[k.index()] = Some(est.pose.keypoint(k) + away);
        }
        p.update(&mut est, &clouds, &fused);
        for part in [Keypart::Head, Keypart::Torso] {
            let j = part.index();
            assert!((est.padding[j] - base[j]).abs() < 1e-9, "{part:?}");
        }
        let elbow = Keypart::LeftUpperArm.index();
        assert!(est.padding[elbow] > base[elbow] + 0.4);
        // 4 cm off: near the cloud, counted (the head's median of five moves by 4 cm).
        let near = nalgebra::Vector3::new(0.04, 0.0, 0.0);
        let mut fused = exact;
        for k in [Keypoint::Nose, Keypoint::LeftEye, Keypoint::RightEye] {
            fused[k.index()] = Some(est.pose.keypoint(k) + near);
        }
        p.update(&mut est, &clouds, &fused);
        let h = Keypart::Head.index();
        assert!(
            (est.padding[h] - base[h] - 0.04).abs() < 1e-6,
            "{}",
            est.padding[h]
        );
        // A head cloud too small to judge by: every keypoint counts.
        let mut few = clouds.clone();
        few.clouds[h].truncate(MIN_REACH_POINTS - 1);
        let mut fused = exact;
        for k in [Keypoint::Nose, Keypoint::LeftEye, Keypoint::RightEye] {
            fused[k.index()] = Some(est.pose.keypoint(k) + away);
        }
        p.update(&mut est, &few, &fused);
        assert!(est.padding[h] > base[h] + 0.4);
    }

    /// A limb's keypoint lifted onto an occluder in front of it (along the camera's ray)
    /// pads the limb by that distance through the fused point, not through the ray; moved
    /// across the ray, or behind the tree's keypoint (the tree in front of what the camera
    /// saw), it pads the limb either way.
    #[test]
    fn a_keypoint_lifted_onto_an_occluder_in_front_does_not_pad_through_its_ray() {
        let (mut est, clouds) = estimate();
        let settings = PaddingSettings {
            floor: 0.0,
            ..Default::default()
        };
        let mut p = PaddingEstimator::new(settings).unwrap();
        let exact = est.pose.keypoints.map(Some);
        p.update(&mut est, &clouds, &exact);
        let base = est.padding;
        let k = Keypoint::LeftElbow;
        let j = Keypart::LeftUpperArm.index();
        let truth = est.pose.keypoint(k);
        let origin = truth + nalgebra::Vector3::new(2.0, 0.5, 0.3);
        let direction = nalgebra::Unit::new_normalize(truth - origin);
        let ray = |range: f64, lateral: f64| {
            let side = direction.cross(&nalgebra::Vector3::z()).normalize();
            let seen = origin + direction.into_inner() * range + side * lateral;
            RayObservation {
                keypoint: k,
                origin,
                direction: nalgebra::Unit::new_normalize(seen - origin),
                range: (seen - origin).norm(),
                confidence: 0.6,
            }
        };
        let dist = (truth - origin).norm();
        for (range, lateral, expect) in [
            (dist - 0.15, 0.0, 0.0),
            (dist + 0.15, 0.0, 0.15),
            (dist, 0.05, 0.05),
        ] {
            let r = ray(range, lateral);
            let mut fused = exact;
            fused[k.index()] = Some(r.point());
            p.update_with_rays(&mut est, &clouds, &fused, &[r]);
            let with_rays = est.padding[j] - base[j];
            assert!(
                (with_rays - expect).abs() < 2e-3,
                "{range} {lateral}: {with_rays}"
            );
            p.update(&mut est, &clouds, &fused);
            let plain = est.padding[j] - base[j];
            let off = (r.point() - truth).norm();
            assert!((plain - off).abs() < 1e-6, "{plain} vs {off}");
        }
    }

    #[test]
    fn an_exact_fit_gets_its_radius_margin_and_an_unseen_end_more() {
        let (mut est, clouds) = estimate();
        let settings = PaddingSettings::default();
        let mut p = PaddingEstimator::new(settings).unwrap();
        let mut fused = est.pose.keypoints.map(Some);
        fused[Keypoint::LeftWrist.index()] = None;
        p.update(&mut est, &clouds, &fused);
        for part in Keypart::ALL {
            let pad = est.padding[part.index()];
            // The cloud lies on the cylinder: the learned margin is 0, the radius floor rules.
            let floor = (settings.radius_margin[part.index()] * est.pose.cylinder(part).radius)
                .max(settings.floor);
            let expected = if part == Keypart::LeftLowerArm {
                // The cloud covers the forearm: only the 10 % it does not reach may turn.
                let reach = cloud_reach(est.pose.cylinder(part), clouds.get(part));
                assert!((reach - 0.9).abs() < 0.02, "{reach}");
                let margin = settings.radius_margin[part.index()] * est.pose.cylinder(part).radius;
                (margin + settings.unseen_end * (1.0 - reach)).max(settings.floor)
            } else {
                floor
            };
            assert!(
                (pad - expected).abs() < 1e-6,
                "{part:?} {pad} vs {expected}"
            );
        }
        // Without the radius floor an exact fit gets the least padding.
        let bare = PaddingSettings {
            radius_margin: [0.0; Keypart::COUNT],
            ..settings
        };
        let mut q = PaddingEstimator::new(bare).unwrap();
        q.update(&mut est, &clouds, &fused);
        assert!(est.padding[Keypart::Torso.index()] < settings.floor + 1e-6);
        // A keypart placed without registration is uncertain by `unregistered`.
        est.parts[Keypart::Head.index()].status = PartStatus::Supplemented;
        p.update(&mut est, &clouds, &fused);
        assert!(est.padding[Keypart::Head.index()] >= settings.unregistered);
    }

    /// A limb's cloud pins it where it reaches: a cloud over the base third leaves about
    /// two thirds of the unseen end's term, too few points or none leave all of it.
    #[test]
    fn an_unseen_end_is_padded_by_what_the_cloud_does_not_reach() {
        let (mut est, mut clouds) = estimate();
        let part = Keypart::LeftLowerArm;
        let c = *est.pose.cylinder(part);
        let base_third: Vec<Point3<f64>> = clouds
            .get(part)
            .iter()
            .copied()
            .filter(|p| (p - c.base).dot(&c.axis) < c.length / 3.0)
            .collect();
        let reach = cloud_reach(&c, &base_third);
        assert!((reach - 0.3).abs() < 0.02, "{reach}");
        assert_eq!(cloud_reach(&c, &base_third[..MIN_REACH_POINTS - 1]), 0.0);
        assert_eq!(cloud_reach(&c, &[]), 0.0);
        let settings = PaddingSettings::default();
        let mut fused = est.pose.keypoints.map(Some);
        fused[Keypoint::LeftWrist.index()] = None;
        clouds.clouds[part.index()] = base_third;
        PaddingEstimator::new(settings)
            .unwrap()
            .update(&mut est, &clouds, &fused);
        let margin = settings.radius_margin[part.index()] * c.radius;
        let pad = est.padding[part.index()];
        let expected = (margin + settings.unseen_end * (1.0 - reach)).max(settings.floor);
        assert!((pad - expected).abs() < 1e-6, "{pad} vs {expected}");
    }

    #[test]
    fn a_held_estimate_grows_at_walking_speed_and_bad_input_is_an_error() {
        let (mut est, clouds) = estimate();
        let p = PaddingEstimator::new(PaddingSettings::default()).unwrap();
        est.padding = [0.05; Keypart::COUNT];
        let held = p.hold(&est, 0.25).unwrap();
        assert!(held
            .padding
            .iter()
            .all(|x| (x - (0.05 + 1.6 * 0.25)).abs() < 1e-12));
        assert!(held.parts.iter().all(|o| o.status == PartStatus::Absent));
        assert_eq!(held.pose, est.pose);
        let long = p.hold(&est, 100.0).unwrap();
        assert!(long.padding.iter().all(|x| (*x - 1.5).abs() < 1e-12));
        assert!(p.hold(&est, -1.0).is_err() && p.hold(&est, f64::NAN).is_err());
        let _ = clouds;
        for bad in [
            PaddingSettings {
                window: 0,
                ..PaddingSettings::default()
            },
            PaddingSettings {
                cloud_quantile: 1.5,
                ..PaddingSettings::default()
            },
            PaddingSettings {
                floor: 1.0,
                max: 0.5,
                ..PaddingSettings::default()
            },
            PaddingSettings {
                unseen_end: f64::NAN,
                ..PaddingSettings::default()
            },
            PaddingSettings {
                one_side: -1.0,
                ..PaddingSettings::default()
            },
            PaddingSettings {
                one_side: f64::NAN,
                ..PaddingSettings::default()
            },
        ] {
            assert!(PaddingEstimator::new(bad).is_err());
        }
    }

    /// The estimate moved rigidly by `d`.
    fn moved(est: &TreeEstimate, d: nalgebra::Vector3<f64>) -> TreeEstimate {
        let mut e = est.clone();
        e.state.torso_position += d;
        e.pose = BodyModel::default().forward_kinematics(&e.state).unwrap();
        e
    }

    /// A body walking at less than the jump speed is never padded; one keypart (every
    /// keypart here: the whole body) jumping 0.5 m in a 0.1 s frame is, by enough to hold
    /// its old place grown by its old padding; the old place stays the reference until the
    /// new one is reachable from it, then the new one is; times that are not finite or go
    /// back are errors.
    #[test]
    fn a_keypart_that_jumps_is_padded_to_cover_where_it_was() {
        let (base, _) = estimate();
        let settings = PaddingSettings::default();
        let mut pad = PaddingEstimator::new(settings).unwrap();
        let v = nalgebra::Vector3::new(0.9 * settings.jump_speed, 0.0, 0.0);
        let mut last = base.clone();
        for f in 0..10 {
            let t = f as f64 * 0.1;
            let mut e = moved(&base, v * t);
            e.padding = [0.03; Keypart::COUNT];
            let jumped = pad.check_jumps(&mut e, t).unwrap();
            assert_eq!(jumped, [false; Keypart::COUNT], "frame {f}");
            assert_eq!(e.padding, [0.03; Keypart::COUNT]);
            last = e;
        }
        // 0.5 m sideways in 0.1 s.
        let t = 1.0;
        let mut e = moved(&last, nalgebra::Vector3::new(0.0, 0.5, 0.0) + v * 0.1);
        e.padding = [0.03; Keypart::COUNT];
        let jumped = pad.check_jumps(&mut e, t).unwrap();
        assert_eq!(jumped, [true; Keypart::COUNT]);
        for part in Keypart::ALL {
            let j = part.index();
            let (old, new) = (&last.pose.cylinders[j], &e.pose.cylinders[j]);
            // Points on the old cylinder's padded surface lie inside the new padded one.
            for i in 0..64 {
                let a = i as f64 * 0.7;
                let z = (i as f64 + 0.5) / 64.0 * old.length;
                let r = old.radius + last.padding[j];
                let local = nalgebra::Vector3::new(r * a.cos(), r * a.sin(), z);
                let p = old.base + old.axis_rotation() * local;
                assert!(new.signed_distance(&p) <= e.padding[j] + 1e-9, "{part:?}");
            }
        }
        // Still there 0.1 s later: still measured from the old place, still padded.
        let mut again = e.clone();
        again.padding = [0.03; Keypart::COUNT];
        assert_eq!(
            pad.check_jumps(&mut again, t + 0.1).unwrap(),
            [true; Keypart::COUNT]
        );
        // Once the new place is reachable from the old (0.53 m at 2 m/s plus 0.1 m slack:
        // 0.22 s after the old one) it is the reference, and staying there is plausible.
        let mut later = e.clone();
        later.padding = [0.03; Keypart::COUNT];
        assert_eq!(
            pad.check_jumps(&mut later, t + 0.3).unwrap(),
            [false; Keypart::COUNT]
        );
        assert_eq!(later.padding, [0.03; Keypart::COUNT]);
        let mut stay = later.clone();
        assert_eq!(
            pad.check_jumps(&mut stay, t + 0.4).unwrap(),
            [false; Keypart::COUNT]
        );
        // Bad times.
        assert!(pad.check_jumps(&mut stay, f64::NAN).is_err());
        assert!(pad.check_jumps(&mut stay, t).is_err());
        // Infinitely fast people: never padded.
        let mut free = PaddingEstimator::new(PaddingSettings {
            jump_speed: f64::INFINITY,
            ..settings
        })
        .unwrap();
        let mut a = base.clone();
        free.check_jumps(&mut a, 0.0).unwrap();
        let mut b = moved(&base, nalgebra::Vector3::new(0.0, 3.0, 0.0));
        assert_eq!(
            free.check_jumps(&mut b, 0.1).unwrap(),
            [false; Keypart::COUNT]
        );
        for bad in [0.0, -1.0, f64::NAN] {
            assert!(PaddingEstimator::new(PaddingSettings {
                jump_speed: bad,
                ..settings
            })
            .is_err());
        }
    }

    /// A forearm registered at t = 0, then for a second neither registered nor placed by a
    /// fused wrist, is padded by how far it can have moved (the guess's distance from the
    /// reference, its padding, 2 m/s since), never past its reach from the registered
    /// elbow (forearm and hand, and the upper arm's padding); with its wrist fused, or registered, it is not; a limb
    /// never registered keeps its padding; a bad time is an error.
    #[test]
    fn an_unseen_limb_is_padded_by_how_far_it_can_have_moved() {
        let (base, _) = estimate();
        let settings = PaddingSettings::default();
        let mut pad = PaddingEstimator::new(settings).unwrap();
        let mut first = base.clone();
        first.padding = [0.03; Keypart::COUNT];
        pad.check_jumps(&mut first, 0.0).unwrap();
        let part = Keypart::LeftLowerArm;
        let j = part.index();
        let wrist = Keypoint::LeftWrist.index();
        let mut fused = base.pose.keypoints.map(Some);
        fused[wrist] = None;
        let unseen = |t: f64| {
            let mut e = base.clone();
            e.padding = [0.03; Keypart::COUNT];
            e.parts[j].status = PartStatus::TooFewPoints;
            (e, t)
        };
        let (mut e, t) = unseen(0.1);
        pad.check_jumps(&mut e, t).unwrap();
        let grown = pad.grow_unseen(&mut e, &fused, t).unwrap();
        let mut expect = [false; Keypart::COUNT];
        expect[j] = true;
        assert_eq!(grown, expect);
        assert!((e.padding[j] - (0.03 + settings.jump_speed * 0.1)).abs() < 1e-12);
        // A second later: the forearm's reach from its registered elbow bounds it (with the
        // upper arm's padding: the elbow is where the upper arm is).
        let (mut e, t) = unseen(1.1);
        pad.grow_unseen(&mut e, &fused, t).unwrap();
        let upper = Keypart::LeftUpperArm.index();
        let reach = e.pose.cylinders[j].length + e.pose.extremities[0].length + e.padding[upper];
        assert!(
            (e.padding[j] - reach).abs() < 1e-12,
            "{} vs {reach}",
            e.padding[j]
        );
        // Its wrist fused, or the forearm registered: seen, not grown.
        let (mut e, t) = unseen(1.1);
        assert_eq!(
            pad.grow_unseen(&mut e, &base.pose.keypoints.map(Some), t)
                .unwrap(),
            [false; Keypart::COUNT]
        );
        let mut e = base.clone();
        e.padding = [0.03; Keypart::COUNT];
        assert_eq!(
            pad.grow_unseen(&mut e, &fused, 1.1).unwrap(),
            [false; Keypart::COUNT]
        );
        // Never registered: nothing to grow from.
        let mut fresh = PaddingEstimator::new(settings).unwrap();
        let (mut e, t) = unseen(1.1);
        assert_eq!(
            fresh.grow_unseen(&mut e, &fused, t).unwrap(),
            [false; Keypart::COUNT]
        );
        assert!(pad.grow_unseen(&mut e, &fused, f64::NAN).is_err());
        assert!(pad.grow_unseen(&mut e, &fused, -1.0).is_err());
    }

    /// A forearm left without its cloud and its wrist unfused, but detected on a ray that
    /// meets the elbow's sphere far from the drawn wrist, is padded to reach along the ray;
    /// with the wrist fused, or without the ray, it keeps the unregistered padding.
    #[test]
    fn a_cloudless_limb_is_padded_along_its_ends_ray() {
        let (mut est, mut clouds) = estimate();
        let part = Keypart::LeftLowerArm;
        clouds.clouds[part.index()].clear();
        let elbow = est.pose.keypoint(Keypoint::LeftElbow);
        let wrist = est.pose.keypoint(Keypoint::LeftWrist);
        let length = (wrist - elbow).norm();
        // The true wrist swung forward by 90°, seen from 2 m in front of it.
        let truth = elbow + nalgebra::Vector3::x() * length;
        let origin = truth + nalgebra::Vector3::new(2.0, 0.0, 0.0);
        let ray = RayObservation {
            keypoint: Keypoint::LeftWrist,
            origin,
            direction: nalgebra::Unit::new_normalize(truth - origin),
            range: 0.0,
            confidence: 0.3,
        };
        let mut fused = est.pose.keypoints.map(Some);
        fused[Keypoint::LeftWrist.index()] = None;
        let settings = PaddingSettings::default();
        let mut pad = PaddingEstimator::new(settings).unwrap();
        pad.update_with_pixel_rays(&mut est, &clouds, &fused, &[], &[ray]);
        let moved = (truth - wrist).norm();
        assert!(
            est.padding[part.index()] >= moved,
            "{} < {moved}",
            est.padding[part.index()]
        );
        let mut without = est.clone();
        pad.update_with_pixel_rays(&mut without, &clouds, &fused, &[], &[]);
        assert!(without.padding[part.index()] < moved);
        assert!(without.padding[part.index()] >= settings.unregistered);
        let mut seen = est.clone();
        fused[Keypoint::LeftWrist.index()] = Some(wrist);
        pad.update_with_pixel_rays(&mut seen, &clouds, &fused, &[], &[ray]);
        assert!(seen.padding[part.index()] < moved);
    }
}
