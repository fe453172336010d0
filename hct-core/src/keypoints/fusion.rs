//! Multi-camera keypoint fusion: Eq. 8–10 of the paper's source numbering (the issues'
//! Eq. 9–11).
//!
//! * Eq. 8: `p̄*_k = argmin Σ_i c_{k,i} ‖T_{C_i}^W p̂_k^{C_i} − p̂*_k‖²` over the cameras that
//!   see keypoint `k`; [`fusion_cost`] evaluates the objective.
//! * Eq. 9: its closed form, the confidence-weighted mean of the world-frame points.
//! * Eq. 10: `c*_k = (1 − e^{−N_k}) / (1 + e^{−N_k}) · mean_i c_{k,i}`
//!   ([`effectiveness_factor`] is the first factor, `= tanh(N_k / 2)`).
//!
//! In homogeneous coordinates the fourth components of both terms are 1, so the cost is the
//! plain Euclidean one. A set of observations whose confidences are all zero has no weighted
//! mean: the fuser reports the keypoint absent (`None`) rather than dividing by zero.

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use hct_geom::error::{ensure_confidence, ensure_finite, Result};

/// One camera's lifted keypoint, already in the world frame (`T_{C_i}^W p̄_k^{C_i}`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KeypointObservation {
    /// Index of the camera that made it.
    pub camera: usize,
    /// World-frame position.
    pub position: Point3<f64>,
    /// The camera's confidence `c_{k,i}`.
    pub confidence: f64,
}

/// A fused keypoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FusedKeypoint {
    /// World-frame position `p̄*_k`.
    pub position: Point3<f64>,
    /// Fused confidence `c*_k` (Eq. 10).
    pub confidence: f64,
    /// `N_k`, the number of cameras that contributed.
    pub views: usize,
}

impl FusedKeypoint {
    /// The mean confidence of the cameras that placed it: `c*_k / tanh(N_k / 2)`, Eq. 10
    /// without its effectiveness factor (one camera and three judged alike); 0 without views.
    pub fn view_confidence(&self) -> f64 {
        let e = effectiveness_factor(self.views);
        if e > 0.0 {
            self.confidence / e
        } else {
            0.0
        }
    }
}

/// Combines one keypoint's observations from several cameras.
pub trait KeypointFuser {
    /// The fused keypoint, or `Ok(None)` when the observations cannot place it (none given,
    /// or all with zero weight). Errors on a non-finite position or a confidence outside
    /// `[0, 1]`.
    fn fuse(&self, observations: &[KeypointObservation]) -> Result<Option<FusedKeypoint>>;
}

/// The paper's fuser: Eq. 9 for the position, Eq. 10 for the confidence.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ConfidenceWeightedFusion;

impl KeypointFuser for ConfidenceWeightedFusion {
    fn fuse(&self, observations: &[KeypointObservation]) -> Result<Option<FusedKeypoint>> {
        validate(observations)?;
        let total: f64 = observations.iter().map(|o| o.confidence).sum();
        if observations.is_empty() || total <= 0.0 {
            return Ok(None);
        }
        let weighted = observations
            .iter()
            .fold(nalgebra::Vector3::zeros(), |acc, o| {
                acc + o.position.coords * o.confidence
            });
        let n = observations.len();
        Ok(Some(FusedKeypoint {
            position: Point3::from(weighted / total),
            confidence: effectiveness_factor(n) * (total / n as f64),
            views: n,
        }))
    }
}

fn validate(observations: &[KeypointObservation]) -> Result<()> {
    for o in observations {
        ensure_finite("keypoint observation", o.position.coords.as_slice())?;
        ensure_confidence("keypoint observation", o.confidence)?;
    }
    Ok(())
}

/// The objective of Eq. 8 at candidate point `p`: `Σ_i c_{k,i} ‖p_i − p‖²`.
pub fn fusion_cost(p: &Point3<f64>, observations: &[KeypointObservation]) -> f64 {
    observations
        .iter()
        .map(|o| o.confidence * (o.position - p).norm_squared())
        .sum()
}

/// `(1 − e^{−N}) / (1 + e^{−N}) = tanh(N / 2)`, in `(0, 1)` for `N ≥ 1`, increasing, → 1.
pub fn effectiveness_factor(n: usize) -> f64 {
    // tanh(N / 2) for the camera counts a rig has, without a libm call per keypoint;
    // `effectiveness_table_is_tanh` checks every entry.
    const TABLE: [f64; 9] = [
        0.0,
        0.462_117_157_260_009_76,
        0.761_594_155_955_764_9,
        0.905_148_253_644_866_6,
        0.964_027_580_075_816_9,
        0.986_614_298_151_430_3,
        0.995_054_753_686_730_5,
        0.998_177_897_611_198_6,
        0.999_329_299_739_067_5,
    ];
    TABLE
        .get(n)
        .copied()
        .unwrap_or_else(|| (0.5 * n as f64).tanh())
}

/// Eq. 10: the fused confidence of `N = confidences.len()` views; `None` for no views.
/// Errors on a confidence outside `[0, 1]`.
pub fn fused_confidence(confidences: &[f64]) -> Result<Option<f64>> {
    for &c in confidences {
        ensure_confidence("fused confidence input", c)?;
    }
    if confidences.is_empty() {
        return Ok(None);
    }
    let n = confidences.len();
    let mean = confidences.iter().sum::<f64>() / n as f64;
    Ok(Some(effectiveness_factor(n) * mean))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(camera: usize, x: f64, c: f64) -> KeypointObservation {
        KeypointObservation {
            camera,
            position: Point3::new(x, 0.0, 1.0),
            confidence: c,
        }
    }

    #[test]
    fn weighted_mean_and_confidence() {
        let f = ConfidenceWeightedFusion
            .fuse(&[obs(0, 0.0, 0.75), obs(1, 1.0, 0.25)])
            .unwrap()
            .unwrap();
        assert!((f.position.x - 0.25).abs() < 1e-12);
        assert_eq!(f.views, 2);
        let expected = (1.0 - (-2.0f64).exp()) / (1.0 + (-2.0f64).exp()) * 0.5;
        assert!((f.confidence - expected).abs() < 1e-12);
    }

    #[test]
    fn view_confidence_is_the_cameras_mean_whatever_their_number() {
        for n in 1..=5 {
            let o: Vec<_> = (0..n).map(|i| obs(i, i as f64, 0.8)).collect();
            let f = ConfidenceWeightedFusion.fuse(&o).unwrap().unwrap();
            assert!((f.view_confidence() - 0.8).abs() < 1e-12, "{n} views");
        }
        let none = FusedKeypoint {
            position: Point3::origin(),
            confidence: 0.5,
            views: 0,
        };
        assert_eq!(none.view_confidence(), 0.0);
    }

    #[test]
    fn effectiveness_table_is_tanh() {
        for n in 0..40 {
            let exact = (1.0 - (-(n as f64)).exp()) / (1.0 + (-(n as f64)).exp());
            assert!((effectiveness_factor(n) - exact).abs() < 1e-15, "N = {n}");
        }
    }

    #[test]
    fn absent_and_bad_inputs() {
        assert_eq!(ConfidenceWeightedFusion.fuse(&[]).unwrap(), None);
        assert_eq!(
            ConfidenceWeightedFusion
                .fuse(&[obs(0, 0.0, 0.0), obs(1, 1.0, 0.0)])
                .unwrap(),
            None
        );
        assert!(ConfidenceWeightedFusion
            .fuse(&[obs(0, f64::NAN, 0.5)])
            .is_err());
        assert!(ConfidenceWeightedFusion.fuse(&[obs(0, 0.0, 1.5)]).is_err());
        assert!(fused_confidence(&[-0.1]).is_err());
        assert_eq!(fused_confidence(&[]).unwrap(), None);
    }
}
