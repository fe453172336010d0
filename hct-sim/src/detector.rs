//! A simulated keypoint detector that behaves like HRNet, behind hct-core's
//! [`HeatmapModel`] trait (so [`hct_core::pipeline::HeatmapDetector`] decodes its heatmaps
//! exactly as it would a network's).
//!
//! It is an oracle with HRNet's failure modes: it is told each frame's ground truth
//! ([`SimHeatmapModel::set_truth`]) and draws, per keypoint, a confidence by visibility —
//! high when visible, an "informed guess" (lower but sometimes above threshold) when
//! occluded by the body or the arm, near zero out of view, fading towards the image border
//! — pixel noise, and occasional left/right swaps. The heatmaps cover a top-down person crop
//! (bounding box of the in-image keypoints, 15 % margin, 3:4), HRNet's input.

use nalgebra::Point2;

use hct_core::body::Keypoint;
use hct_core::heatmap::{CropTransform, Heatmaps};
use hct_core::pipeline::{HeatmapModel, RgbdFrame};
use hct_core::{HctError, Result};
use hct_geom::rng::SplitMix64;

use crate::cell::{CameraTruth, FrameTruth, Visibility};
use crate::scene::DetectorSpec;

/// The simulated HRNet.
#[derive(Debug, Clone)]
pub struct SimHeatmapModel {
    spec: DetectorSpec,
    rng: SplitMix64,
    truth: Vec<CameraTruth>,
    /// Per camera, whether the truth set last was already detected.
    used: Vec<bool>,
}

impl SimHeatmapModel {
    /// A detector with `spec`'s behaviour, seeded.
    pub fn new(spec: DetectorSpec, seed: u64) -> Self {
        SimHeatmapModel {
            spec,
            rng: SplitMix64::new(seed ^ 0xDE7E_C70A),
            truth: Vec::new(),
            used: Vec::new(),
        }
    }

    /// This frame's ground truth (call before the detector runs on the frame). Each camera
    /// is detected once per truth: a second `infer` for a camera before the next
    /// `set_truth` is an error ([`HctError::Stale`]), not the last frame's keypoints again.
    pub fn set_truth(&mut self, truth: &FrameTruth) {
        self.truth.clone_from(&truth.cameras);
        self.used.clear();
        self.used.resize(truth.cameras.len(), false);
    }

    /// Per keypoint `(pixel, confidence)` as the network would report them, before heatmaps.
    fn draw(&mut self, t: &CameraTruth) -> [(Option<Point2<f64>>, f64); Keypoint::COUNT] {
        let k = t.actual.intrinsics();
        let s = self.spec;
        let mut out = [(None, 0.0); Keypoint::COUNT];
        for kp in Keypoint::ALL {
            let i = kp.index();
            let rng = &mut self.rng;
            let uniform = |r: [f64; 2], rng: &mut SplitMix64| rng.range(r[0], r[1].max(r[0]));
            let (conf, sigma) = match t.visibility[i] {
                Visibility::Visible => (
                    (s.visible_confidence[0] + s.visible_confidence[1] * rng.normal())
                        .clamp(0.0, 1.0),
                    s.pixel_sigma,
                ),
                Visibility::SelfOccluded | Visibility::Occluded => {
                    let p_guess = if t.visibility[i] == Visibility::SelfOccluded {
                        s.self_occluded_guess
                    } else {
                        s.external_occluded_guess
                    };
                    let c = if rng.uniform() < p_guess {
                        uniform(s.guess_confidence, rng)
                    } else {
                        uniform(s.occluded_confidence, rng)
                    };
                    (c, 2.0 * s.pixel_sigma)
                }
                Visibility::OutOfView => {
                    out[i] = (None, uniform(s.out_of_view_confidence, rng));
                    continue;
                }
            };
            let Some(px) = t.pixels[i] else {
                continue;
            };
            // Fade towards the border.
            let edge =
                px.x.min(px.y)
                    .min(k.width as f64 - 1.0 - px.x)
                    .min(k.height as f64 - 1.0 - px.y);
            let fade = if s.border > 0.0 {
                (edge / s.border).clamp(0.0, 1.0)
            } else {
                1.0
            };
            let noisy = Point2::new(px.x + sigma * rng.normal(), px.y + sigma * rng.normal());
            out[i] = (Some(noisy), conf * (0.1 + 0.9 * fade));
        }
        if self.rng.uniform() < s.swap_probability {
            const PAIRS: [(Keypoint, Keypoint); 6] = [
                (Keypoint::LeftShoulder, Keypoint::RightShoulder),
                (Keypoint::LeftElbow, Keypoint::RightElbow),
                (Keypoint::LeftWrist, Keypoint::RightWrist),
                (Keypoint::LeftHip, Keypoint::RightHip),
                (Keypoint::LeftKnee, Keypoint::RightKnee),
                (Keypoint::LeftAnkle, Keypoint::RightAnkle),
            ];
            let (a, b) = PAIRS[(self.rng.next_u64() % 6) as usize];
            out.swap(a.index(), b.index());
        }
        out
    }
}

impl HeatmapModel for SimHeatmapModel {
    fn infer(&mut self, camera: usize, frame: &RgbdFrame) -> Result<(Heatmaps, CropTransform)> {
        let truth = self
            .truth
            .get(camera)
            .cloned()
            .ok_or(HctError::DimensionMismatch {
                what: "simulated detector truth (call set_truth first)",
                expected: camera + 1,
                got: self.truth.len(),
            })?;
        // A camera detected twice on one truth: the caller skipped `set_truth` for a frame
        // and would get the last frame's keypoints. (Marked used once the detection
        // succeeds: a retry after an error reports that error again.)
        if self.used[camera] {
            return Err(HctError::Stale {
                what: "simulated detector truth",
                reason: format!(
                    "camera {camera} was already detected on it; call set_truth with each frame's truth"
                ),
            });
        }
        let (w, h) = (frame.depth.width() as f64, frame.depth.height() as f64);
        let drawn = self.draw(&truth);
        // The person crop: in-image keypoints' box, 15 % margin, widened to 3:4.
        let inside: Vec<Point2<f64>> = truth
            .pixels
            .iter()
            .zip(&truth.visibility)
            .filter(|(_, v)| **v != Visibility::OutOfView)
            .filter_map(|(p, _)| *p)
            .collect();
        let [hh, hw] = self.spec.heatmap;
        let crop = if inside.is_empty() {
            CropTransform::from_box(-0.5, -0.5, w, h, hw, hh)?
        } else {
            let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
            for p in &inside {
                x0 = x0.min(p.x);
                y0 = y0.min(p.y);
                x1 = x1.max(p.x);
                y1 = y1.max(p.y);
            }
            let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
            let mut bw = (x1 - x0).max(8.0) * 1.3;
            let mut bh = (y1 - y0).max(8.0) * 1.3;
            let aspect = hw as f64 / hh as f64;
            if bw / bh > aspect {
                bh = bw / aspect;
            } else {
                bw = bh * aspect;
            }
            CropTransform::from_box(cx - 0.5 * bw, cy - 0.5 * bh, bw, bh, hw, hh)?
        };
        let mut heat = Heatmaps::zeros(Keypoint::COUNT, hh, hw)?;
        for (i, (px, conf)) in drawn.iter().enumerate() {
            let centre = match px {
                Some(p) => crop.invert(p)?,
                // A spurious response somewhere in the crop.
                None => Point2::new(
                    self.rng.range(0.0, hw as f64 - 1.0),
                    self.rng.range(0.0, hh as f64 - 1.0),
                ),
            };
            if *conf > 0.0 {
                heat.splat_gaussian(i, centre, self.spec.sigma, *conf)?;
            }
        }
        self.used[camera] = true;
        Ok((heat, crop))
    }
}
