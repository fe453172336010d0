//! Following the sensed person over frames: each keypart's velocity, and the person
//! predicted ahead (the paper's future work: "a per-joint velocity").
//!
//! Each keypart's two axis ends are followed by an alpha–beta filter (position gain `α`,
//! velocity gain `β`): the first velocity is the first finite difference, after that the
//! filter's prediction residual corrects both, so a constant velocity is followed exactly
//! and the frame-to-frame jitter of an estimate (a leg behind a table moves by centimetres
//! between frames while standing still) reaches the velocity only scaled by `β`. A part's
//! velocity is the faster of its two ends' (the monitor then bounds the whole part by it). A
//! part seen for the first time, or again after `max_gap`, has no velocity until its next
//! frame.

use hct_geom::query::segment_segment_distance;
use hct_geom::shape::Cylinder;
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{invalid, Result};
use crate::person::{PersonEstimate, PersonPart};

/// Tracker settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerSettings {
    /// The filter's position gain `α`, (0, 1].
    pub alpha: f64,
    /// The filter's velocity gain `β`, (0, 1].
    pub beta: f64,
    /// A part unseen for longer than this is followed afresh, seconds.
    pub max_gap: f64,
    /// Speeds above this are measurement glitches and are clamped to it, m/s.
    pub max_speed: f64,
}

impl Default for TrackerSettings {
    fn default() -> Self {
        TrackerSettings {
            alpha: 0.5,
            beta: 0.1,
            max_gap: 0.35,
            max_speed: 3.0,
        }
    }
}

impl TrackerSettings {
    /// Errors naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [("tracker.alpha", self.alpha), ("tracker.beta", self.beta)] {
            if !(v > 0.0 && v <= 1.0) {
                return invalid(name, "must lie in (0, 1]");
            }
        }
        if !(self.max_gap.is_finite() && self.max_gap > 0.0) {
            return invalid("tracker.max_gap", "must be finite and > 0");
        }
        if !(self.max_speed.is_finite() && self.max_speed > 0.0) {
            return invalid("tracker.max_speed", "must be finite and > 0");
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy)]
struct Track {
    time: f64,
    ends: [Point3<f64>; 2],
    velocity: Option<[Vector3<f64>; 2]>,
}

/// Per-keypart velocities of the sensed person.
#[derive(Debug, Clone)]
pub struct PersonTracker {
    settings: TrackerSettings,
    tracks: Vec<Option<Track>>,
}

impl PersonTracker {
    /// A tracker. Errors on bad settings.
    pub fn new(settings: TrackerSettings) -> Result<Self> {
        settings.validate()?;
        Ok(PersonTracker {
            settings,
            tracks: Vec::new(),
        })
    }

    /// Feeds part `i`'s cylinder at `time` (`None`: not seen this frame) and returns every
    /// part's velocity. Errors on a time that goes back or a non-finite cylinder.
    pub fn update(
        &mut self,
        time: f64,
        parts: &[Option<Cylinder>],
    ) -> Result<Vec<Option<Vector3<f64>>>> {
        if !time.is_finite() {
            return invalid("tracker.time", "must be finite");
        }
        if self.tracks.len() != parts.len() {
            self.tracks = vec![None; parts.len()];
        }
        let s = self.settings;
        for (track, part) in self.tracks.iter_mut().zip(parts) {
            let Some(c) = part else {
                if track.is_some_and(|t| time - t.time > s.max_gap) {
                    *track = None;
                }
                continue;
            };
            let ends = [c.base, c.end()];
            if !ends.iter().all(|p| p.coords.iter().all(|x| x.is_finite())) {
                return invalid("tracker.parts", "a cylinder is not finite");
            }
            *track = Some(match *track {
                Some(t) if time < t.time => {
                    return invalid("tracker.time", format!("{time} is before {}", t.time))
                }
                Some(t) if time - t.time <= s.max_gap && time > t.time => {
                    let dt = time - t.time;
                    let clamp = |v: Vector3<f64>| {
                        let n = v.norm();
                        if n > s.max_speed {
                            v * (s.max_speed / n)
                        } else {
                            v
                        }
                    };
                    match t.velocity {
                        // Alpha–beta: predict, then correct by the residual.
                        Some(old) => {
                            let mut filtered = t.ends;
                            let mut velocity = old;
                            for k in 0..2 {
                                let predicted = t.ends[k] + old[k] * dt;
                                let r = ends[k] - predicted;
                                filtered[k] = predicted + r * s.alpha;
                                velocity[k] = clamp(old[k] + r * (s.beta / dt));
                            }
                            Track {
                                time,
                                ends: filtered,
                                velocity: Some(velocity),
                            }
                        }
                        None => Track {
                            time,
                            ends,
                            velocity: Some([0, 1].map(|k| clamp((ends[k] - t.ends[k]) / dt))),
                        },
                    }
                }
                Some(t) if time == t.time => Track { ends, ..t },
                _ => Track {
                    time,
                    ends,
                    velocity: None,
                },
            });
        }
        Ok(self.velocities())
    }

    /// Every part's velocity (the faster end's), `None` where not tracked.
    pub fn velocities(&self) -> Vec<Option<Vector3<f64>>> {
        self.tracks
            .iter()
            .map(|t| {
                t.and_then(|t| t.velocity).map(|[a, b]| {
                    if a.norm_squared() >= b.norm_squared() {
                        a
                    } else {
                        b
                    }
                })
            })
            .collect()
    }

    /// Forgets every track (the person left, or the estimate was reset).
    pub fn reset(&mut self) {
        self.tracks.clear();
    }
}

/// Keeps every part's bound no looser than the last frame's bound allows, and never one
/// that the last bound rules out.
///
/// A part's padded cylinder is a bound on where the person is. If part `i` was inside its
/// padded cylinder at `t₀` and moves no faster than `max_speed`, it is at `t` inside that
/// same cylinder padded by `max_speed · (t − t₀)` more — also a bound. So each frame:
///
/// * a new bound that does not even touch the carried one (their capsules apart: a torso
///   registered to the wrong cloud, a limb folded the wrong way, confidently) contradicts
///   it — both cannot hold, and the carried one follows from the last by the speed limit —
///   so the carried bound is reported; it grows every frame until it reaches the new
///   estimate, which is then taken again (an estimate that was wrong before is left at
///   `max_speed`);
/// * a part whose new padding exceeds the carried one (a one-frame misfit: a head keypoint
///   lifted onto the wall, a leg behind a table) is reported at the carried bound.
///
/// By induction every reported bound is as sound as the first estimate it came from, and a
/// glitch costs the arm `max_speed · dt` of margin instead of the glitch's size. A part's
/// velocity is kept from the new estimate.
#[derive(Debug, Clone)]
pub struct BoundCarrier {
    /// The speed no part exceeds, m/s (ISO 13855's hand approach, 2.0 m/s, by default).
    pub max_speed: f64,
    last: Option<PersonEstimate>,
}

impl Default for BoundCarrier {
    fn default() -> Self {
        BoundCarrier {
            max_speed: 2.0,
            last: None,
        }
    }
}

impl BoundCarrier {
    /// A carrier for parts no faster than `max_speed`. Errors on a speed that is not finite
    /// and > 0.
    pub fn new(max_speed: f64) -> Result<Self> {
        if !(max_speed.is_finite() && max_speed > 0.0) {
            return invalid("bound_carrier.max_speed", "must be finite and > 0");
        }
        Ok(BoundCarrier {
            max_speed,
            last: None,
        })
    }

    /// `estimate` with each part at the tighter of its own bound and the last reported
    /// one grown by `max_speed` times the time between them, or at the latter where the two
    /// do not touch (the last one only where the part count is the same); remembers what
    /// it returns. Errors on a malformed estimate or a time that goes back.
    pub fn apply(&mut self, estimate: &PersonEstimate) -> Result<PersonEstimate> {
        estimate.validate()?;
        let mut out = estimate.clone();
        if let Some(last) = &self.last {
            let dt = estimate.time - last.time;
            if dt < 0.0 {
                return invalid(
                    "bound_carrier.time",
                    format!("{} is before {}", estimate.time, last.time),
                );
            }
            if last.parts.len() == out.parts.len() {
                for (p, l) in out.parts.iter_mut().zip(&last.parts) {
                    let carried = l.padding + self.max_speed * dt;
                    let (a, b) = (&l.cylinder, &p.cylinder);
                    let apart = segment_segment_distance(&a.base, &a.end(), &b.base, &b.end())
                        > a.radius + carried + b.radius + p.padding;
                    if apart || carried < p.padding {
                        p.cylinder = l.cylinder;
                        p.padding = carried;
                    }
                }
            }
        }
        self.last = Some(out.clone());
        Ok(out)
    }

    /// Forgets the last bound (the person left, or the estimate was reset).
    pub fn reset(&mut self) {
        self.last = None;
    }
}

/// `estimate` moved on by `dt` seconds at its parts' velocities; each part's padding grows
/// by `speed_uncertainty · dt` (untracked parts stay where they are and grow by
/// `untracked_speed · dt`).
pub fn predict(
    estimate: &PersonEstimate,
    dt: f64,
    speed_uncertainty: f64,
    untracked_speed: f64,
) -> PersonEstimate {
    let parts = estimate
        .parts
        .iter()
        .map(|p| {
            let (shift, grow) = match p.velocity {
                Some(v) => (v * dt, speed_uncertainty * dt.abs()),
                None => (Vector3::zeros(), untracked_speed * dt.abs()),
            };
            PersonPart {
                cylinder: Cylinder {
                    base: p.cylinder.base + shift,
                    ..p.cylinder
                },
                padding: p.padding + grow,
                velocity: p.velocity,
            }
        })
        .collect();
    PersonEstimate {
        time: estimate.time + dt,
        parts,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn cyl(base: Point3<f64>) -> Cylinder {
        Cylinder {
            base,
            axis: Vector3::x_axis(),
            radius: 0.04,
            length: 0.25,
        }
    }

    proptest! {
        /// On constant-velocity motion the tracked velocity is the motion's, from the
        /// second frame on, and the prediction lands where the part will be.
        #[test]
        fn constant_velocity_is_followed_and_predicted(
            vx in -1.5f64..1.5, vy in -1.5f64..1.5, vz in -1.5f64..1.5,
            dt in 0.02f64..0.2, frames in 2usize..12,
        ) {
            let v = Vector3::new(vx, vy, vz);
            prop_assume!(v.norm() < 2.9);
            let mut tr = PersonTracker::new(TrackerSettings::default()).unwrap();
            let p0 = Point3::new(0.5, 0.1, 1.0);
            let mut vel = Vec::new();
            for k in 0..frames {
                let t = k as f64 * dt;
                vel = tr.update(t, &[Some(cyl(p0 + v * t))]).unwrap();
            }
            let got = vel[0].unwrap();
            prop_assert!((got - v).norm() < 1e-9, "{got:?} vs {v:?}");
            let t_last = (frames - 1) as f64 * dt;
            let est = PersonEstimate {
                time: t_last,
                parts: vec![PersonPart { cylinder: cyl(p0 + v * t_last), padding: 0.01, velocity: Some(got) }],
            };
            let ahead = predict(&est, 0.3, 0.1, 1.6);
            let truth = p0 + v * (t_last + 0.3);
            prop_assert!((ahead.parts[0].cylinder.base - truth).norm() < 1e-9);
            prop_assert!((ahead.parts[0].padding - 0.04).abs() < 1e-12);
        }
    }

    /// A part standing still with centimetre jitter reads as slow, not as moving.
    #[test]
    fn jitter_of_a_still_part_is_damped() {
        let mut tr = PersonTracker::new(TrackerSettings::default()).unwrap();
        let mut rng = hct_geom::rng::SplitMix64::new(3);
        let mut worst: f64 = 0.0;
        for k in 0..100 {
            let p = Point3::new(0.05 * rng.normal(), 0.05 * rng.normal(), 1.0);
            let v = tr.update(k as f64 * 0.1, &[Some(cyl(p))]).unwrap();
            if k > 20 {
                worst = worst.max(v[0].map_or(0.0, |v| v.norm()));
            }
        }
        // Raw differences of 5 cm jitter at 10 Hz are ~0.7 m/s.
        assert!(worst < 0.35, "{worst}");
    }

    proptest! {
        /// A carried bound is never looser than the new one unless the two do not touch
        /// (then it is the last one grown), grows by at most `max_speed · dt` from the
        /// last, and, where the last bound is kept, contains a point that moved no faster
        /// than `max_speed` from inside it.
        #[test]
        fn carried_bounds_are_tight_and_sound(
            pad0 in 0.0f64..0.3, pad1 in 0.0f64..0.8, dt in 0.0f64..0.3,
            dx in -1.0f64..1.0, dy in -1.0f64..1.0, dz in -1.0f64..1.0, r in 0.0f64..1.0,
            jump in 0.0f64..1.0,
        ) {
            let mut carrier = BoundCarrier::default();
            let part = |c: Cylinder, padding| PersonPart { cylinder: c, padding, velocity: None };
            let c0 = cyl(Point3::new(0.5, 0.0, 1.0));
            let first = PersonEstimate { time: 1.0, parts: vec![part(c0, pad0)] };
            prop_assert_eq!(carrier.apply(&first).unwrap(), first.clone());
            // The new estimate, perhaps a glitch somewhere else.
            let c1 = cyl(Point3::new(0.5 + jump, 0.0, 1.0));
            let second = PersonEstimate { time: 1.0 + dt, parts: vec![part(c1, pad1)] };
            let out = carrier.apply(&second).unwrap();
            let got = out.parts[0];
            let apart = segment_segment_distance(&c0.base, &c0.end(), &c1.base, &c1.end())
                > c0.radius + pad0 + 2.0 * dt + c1.radius + pad1;
            if apart {
                // The new bound is ruled out by the last: the carried one is reported.
                prop_assert!(got.cylinder == c0 && (got.padding - (pad0 + 2.0 * dt)).abs() < 1e-12);
            } else {
                prop_assert!(got.padding <= pad1 + 1e-12);
            }
            prop_assert!(got.padding <= pad0 + 2.0 * dt + 1e-12 || got.cylinder == c1);
            // A point on the part's surface at the first frame, moved at ≤ 2 m/s.
            let d = Vector3::new(dx, dy, dz);
            prop_assume!(d.norm() > 1e-6);
            let start = c0.base + Vector3::new(0.1, 0.0, c0.radius + pad0 * r);
            let moved = start + d.normalize() * (2.0 * dt * r);
            if got.cylinder == c0 {
                prop_assert!(c0.signed_distance(&moved) <= got.padding + 1e-9);
            }
        }
    }

    /// A confident estimate that jumps where the last bound rules it out is not taken: the
    /// carried bound is reported and grows at `max_speed` until it reaches the new place.
    #[test]
    fn a_jump_the_last_bound_rules_out_is_not_taken_until_reached() {
        let mut carrier = BoundCarrier::default();
        let part = |c: Cylinder| PersonPart {
            cylinder: c,
            padding: 0.02,
            velocity: None,
        };
        let here = cyl(Point3::new(0.5, 0.0, 1.0));
        let there = cyl(Point3::new(0.5, 0.9, 1.0));
        let at = |t: f64, c| PersonEstimate {
            time: t,
            parts: vec![part(c)],
        };
        carrier.apply(&at(0.0, here)).unwrap();
        let mut switched = None;
        for k in 1..10 {
            let t = 0.1 * k as f64;
            let got = carrier.apply(&at(t, there)).unwrap().parts[0];
            if got.cylinder == there {
                switched = Some(k);
                break;
            }
            assert_eq!(got.cylinder, here);
            assert!((got.padding - (0.02 + 2.0 * t)).abs() < 1e-9);
        }
        // 0.9 m apart, radii 0.04 each, paddings 0.02 and 0.02 + 2t: they touch once
        // 2t ≥ 0.9 − 0.12, at t = 0.4 s.
        assert_eq!(switched, Some(4));
    }

    #[test]
    fn carrier_rejects_time_going_back_and_bad_speed() {
        let mut carrier = BoundCarrier::new(1.6).unwrap();
        let e = |t| PersonEstimate {
            time: t,
            parts: Vec::new(),
        };
        carrier.apply(&e(1.0)).unwrap();
        assert!(carrier.apply(&e(0.5)).is_err());
        carrier.reset();
        assert!(carrier.apply(&e(0.5)).is_ok());
        assert!(BoundCarrier::new(f64::NAN).is_err());
        assert!(BoundCarrier::new(0.0).is_err());
    }

    #[test]
    fn first_sight_and_gaps_have_no_velocity_and_time_cannot_go_back() {
        let mut tr = PersonTracker::new(TrackerSettings::default()).unwrap();
        let c = cyl(Point3::origin());
        assert_eq!(tr.update(0.0, &[Some(c)]).unwrap(), vec![None]);
        assert!(tr.update(0.1, &[Some(c)]).unwrap()[0].is_some());
        assert!(tr.update(0.05, &[Some(c)]).is_err());
        tr.update(0.2, &[None]).unwrap();
        // Seen again after a gap longer than max_gap: followed afresh.
        assert_eq!(tr.update(1.0, &[Some(c)]).unwrap(), vec![None]);
        let bad = TrackerSettings {
            alpha: 0.0,
            ..TrackerSettings::default()
        };
        assert!(PersonTracker::new(bad).is_err());
    }
}
