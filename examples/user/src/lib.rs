//! A user's parts for hct's seams: a depth sampler and a fuser for the keypoint pipeline,
//! a planner for the planner interface. See the crate's README.

use hct_core::depth::{DepthImage, DepthSampler};
use hct_core::error::{HctError, Result as CoreResult};
use hct_core::fusion::{FusedKeypoint, KeypointFuser, KeypointObservation};
use hct_core::rng::SplitMix64;
use hct_plan::prelude::*;
use nalgebra::Point2;

/// The first quartile of the valid depths within `radius` pixels of the keypoint: the near
/// side of what the disc sees, so a keypoint on the body's edge takes the body's depth.
#[derive(Debug, Clone, Copy)]
pub struct NearQuartile {
    /// Disc radius, pixels.
    pub radius: f64,
}

impl DepthSampler for NearQuartile {
    fn sample(&self, depth: &DepthImage, pixel: &Point2<f64>) -> CoreResult<Option<f64>> {
        if !(self.radius.is_finite() && self.radius > 0.0 && self.radius <= 64.0) {
            return Err(HctError::InvalidSetting {
                name: "radius",
                reason: format!("must be in (0, 64] pixels, got {}", self.radius),
            });
        }
        if !(pixel.x.is_finite() && pixel.y.is_finite()) {
            return Err(HctError::NonFinite {
                what: "keypoint pixel",
            });
        }
        let r = self.radius.ceil() as i64;
        let (u0, v0) = (pixel.x.round() as i64, pixel.y.round() as i64);
        let mut seen: Vec<f32> = Vec::new();
        for v in v0 - r..=v0 + r {
            for u in u0 - r..=u0 + r {
                let inside = ((u - u0).pow(2) + (v - v0).pow(2)) as f64 <= self.radius.powi(2);
                if inside && u >= 0 && v >= 0 {
                    // `depth` is `None` off the image and for an invalid depth (0, NaN).
                    seen.extend(depth.depth(u as u32, v as u32));
                }
            }
        }
        seen.sort_by(f32::total_cmp);
        Ok(seen.get(seen.len() / 4).map(|&d| f64::from(d)))
    }
}

/// The most confident camera's point (the first of equals), with its confidence.
#[derive(Debug, Clone, Copy)]
pub struct MostConfident;

impl KeypointFuser for MostConfident {
    fn fuse(&self, observations: &[KeypointObservation]) -> CoreResult<Option<FusedKeypoint>> {
        let best = observations
            .iter()
            .filter(|o| o.confidence > 0.0)
            .reduce(|a, b| if b.confidence > a.confidence { b } else { a });
        Ok(best.map(|o| FusedKeypoint {
            position: o.position,
            confidence: o.confidence,
            views: 1,
        }))
    }
}

/// Straight to a goal, else through one random via state (seeded), until told to stop.
pub struct ViaPoint {
    /// Seed of the via states.
    pub seed: u64,
}

impl Planner for ViaPoint {
    fn name(&self) -> &str {
        "via_point"
    }

    fn solve(
        &mut self,
        p: &Problem,
        v: &Validity<'_>,
        stop: &dyn Termination,
    ) -> Result<PlanResult> {
        let mut s = PlanSession::start(p, v)?;
        let goals = match s.valid_goals() {
            Ok(goals) => goals,
            Err(outcome) => return Ok(outcome),
        };
        let mut rng = SplitMix64::new(self.seed);
        let mut via: Option<Vec<f64>> = None;
        while !s.should_stop(stop) {
            s.iterate();
            for g in &goals {
                let path: Vec<Vec<f64>> = std::iter::once(p.start.clone())
                    .chain(via.clone())
                    .chain(std::iter::once(g.clone()))
                    .collect();
                if path.windows(2).all(|w| s.motion_valid(&w[0], &w[1])) {
                    return Ok(s.finish(PlanStatus::ExactSolution, path));
                }
            }
            let q: Vec<f64> = p.bounds.iter().map(|&(lo, hi)| rng.range(lo, hi)).collect();
            via = s.state_valid(&q).then_some(q);
        }
        Ok(s.finish(PlanStatus::Timeout, Vec::new()))
    }
}
