//! Keypoint state estimation (paper section 4.2; Algorithm 1, lines 1–13).
//!
//! | module | paper |
//! |---|---|
//! | [`detector`] | line 2: frames, the detector seam, heatmap decoding through a crop |
//! | [`heatmap`] | Eq. 2–4: heatmap argmax and confidence, crop transform |
//! | [`presence`] | Eq. 5 and 11: sliding-window presence |
//! | [`depth`] | Eq. 6: depth slice |
//! | [`fusion`] | Eq. 8–10: confidence-weighted multi-camera fusion |
//! | [`estimator`] | lines 1–13 composed: presence, depth, lift (Eq. 7), fusion |
//! | [`pointing`] | extension: an active camera's pointing refined against the static cell |

pub mod depth;
pub mod detector;
pub mod estimator;
pub mod fusion;
pub mod heatmap;
pub mod pointing;
pub mod presence;
