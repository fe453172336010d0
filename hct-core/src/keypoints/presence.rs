//! The sliding-window presence test of Eq. 5 (the issues' Eq. 6); Eq. 11 (keypart presence)
//! reuses it with the keypart's maximum keypoint confidence.
//!
//! `E = (sgn(Σ_{m=0}^{M} γ^m c_{[t_{n−m}]} − α) + 1) / 2`.
//!
//! The window holds the last `M + 1` confidences (the current one at `m = 0`). Two points the
//! paper leaves open, decided here:
//! * `sgn(0) = 0` would give `E = ½`. hct reads presence as *strictly* above the threshold:
//!   a score equal to `α` is absent.
//! * Before `M + 1` frames have been seen, the missing (older) entries count as 0, so a
//!   keypoint must earn its presence from real observations.

use serde::{Deserialize, Serialize};

use hct_geom::error::{ensure_confidence, HctError, Result};

/// Settings of the presence window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PresenceSettings {
    /// `M`: the window holds `M + 1` confidences. At least 1.
    pub window: usize,
    /// `γ ∈ (0, 1)`: forgetting factor.
    pub gamma: f64,
    /// `α ∈ (0, M)`: threshold on the weighted sum.
    pub alpha: f64,
}

impl Default for PresenceSettings {
    /// `M = 4`, `γ = 0.8`, `α = 1.5`: a keypoint seen with a steady confidence above 0.446 is
    /// present (see [`PresenceSettings::steady_state_threshold`]); one good frame alone
    /// (c = 1) is not.
    fn default() -> Self {
        PresenceSettings {
            window: 4,
            gamma: 0.8,
            alpha: 1.5,
        }
    }
}

impl PresenceSettings {
    /// Errors unless `M ≥ 1`, `γ ∈ (0, 1)` and `α ∈ (0, M)`.
    pub fn validate(&self) -> Result<()> {
        if self.window == 0 {
            return Err(HctError::InvalidSetting {
                name: "window",
                reason: "M must be at least 1".to_owned(),
            });
        }
        if !(self.gamma > 0.0 && self.gamma < 1.0) {
            return Err(HctError::InvalidSetting {
                name: "gamma",
                reason: format!("γ must be in (0, 1), got {}", self.gamma),
            });
        }
        if !(self.alpha > 0.0 && self.alpha < self.window as f64) {
            return Err(HctError::InvalidSetting {
                name: "alpha",
                reason: format!("α must be in (0, M = {}), got {}", self.window, self.alpha),
            });
        }
        Ok(())
    }

    /// `Σ_{m=0}^{M} γ^m`, the score of a window full of ones.
    pub fn full_weight(&self) -> f64 {
        (0..=self.window).map(|m| self.gamma.powi(m as i32)).sum()
    }

    /// The constant confidence above which a keypoint is present once the window is full:
    /// `α / Σ γ^m`.
    pub fn steady_state_threshold(&self) -> f64 {
        self.alpha / self.full_weight()
    }
}

/// The decision of Eq. 5 for a weighted score: present iff `score > α`.
pub fn presence_decision(score: f64, alpha: f64) -> bool {
    score > alpha
}

/// The window of one keypoint (or keypart) in one camera.
#[derive(Debug, Clone, PartialEq)]
pub struct PresenceWindow {
    settings: PresenceSettings,
    /// Ring buffer of `M + 1` confidences; `head` is the newest.
    values: Vec<f64>,
    head: usize,
}

impl PresenceWindow {
    /// An empty window (all entries 0). Errors on invalid settings.
    pub fn new(settings: PresenceSettings) -> Result<Self> {
        settings.validate()?;
        Ok(PresenceWindow {
            settings,
            values: vec![0.0; settings.window + 1],
            head: 0,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &PresenceSettings {
        &self.settings
    }

    /// Pushes the current frame's confidence. Errors (and changes nothing) unless it lies in
    /// `[0, 1]`.
    pub fn push(&mut self, confidence: f64) -> Result<()> {
        ensure_confidence("presence window input", confidence)?;
        self.head = if self.head + 1 == self.values.len() {
            0
        } else {
            self.head + 1
        };
        self.values[self.head] = confidence;
        Ok(())
    }

    /// `Σ_{m=0}^{M} γ^m c_{[t_{n−m}]}`.
    pub fn score(&self) -> f64 {
        // Newest first: head, head − 1, ..., 0, then the top of the ring down to head + 1.
        let (up_to_head, after_head) = self.values.split_at(self.head + 1);
        let mut weight = 1.0;
        let mut sum = 0.0;
        for &c in up_to_head.iter().rev().chain(after_head.iter().rev()) {
            sum += weight * c;
            weight *= self.settings.gamma;
        }
        sum
    }

    /// `E ∈ {0, 1}` as a bool.
    pub fn is_present(&self) -> bool {
        presence_decision(self.score(), self.settings.alpha)
    }

    /// Empties the window (all entries 0).
    pub fn reset(&mut self) {
        self.values.iter_mut().for_each(|v| *v = 0.0);
        self.head = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_are_validated() {
        assert!(PresenceSettings::default().validate().is_ok());
        let bad = [
            PresenceSettings {
                window: 0,
                ..Default::default()
            },
            PresenceSettings {
                gamma: 1.0,
                ..Default::default()
            },
            PresenceSettings {
                gamma: 0.0,
                ..Default::default()
            },
            PresenceSettings {
                alpha: 0.0,
                ..Default::default()
            },
            PresenceSettings {
                alpha: 4.0,
                ..Default::default()
            },
            PresenceSettings {
                alpha: f64::NAN,
                ..Default::default()
            },
        ];
        for s in bad {
            assert!(PresenceWindow::new(s).is_err(), "{s:?}");
        }
    }

    #[test]
    fn window_weights_newest_first() {
        let s = PresenceSettings {
            window: 2,
            gamma: 0.5,
            alpha: 1.0,
        };
        let mut w = PresenceWindow::new(s).unwrap();
        for c in [0.9, 0.1, 0.2, 0.4] {
            w.push(c).unwrap();
        }
        // newest 0.4, then 0.2, then 0.1; 0.9 has left the window
        assert!((w.score() - (0.4 + 0.5 * 0.2 + 0.25 * 0.1)).abs() < 1e-12);
        assert!(w.push(1.2).is_err());
        assert!(w.push(f64::NAN).is_err());
        assert!((w.score() - (0.4 + 0.5 * 0.2 + 0.25 * 0.1)).abs() < 1e-12);
    }
}
