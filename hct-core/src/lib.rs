//! # hct-core
//!
//! The perception core of **hct** (hierarchically connected tree): the COCO-17 body model and
//! its 24-DOF tree of cylinder keyparts, cameras, and keypoint state estimation from RGB-D
//! frames seen by several cameras, after Ying, Huang & Dong, *Multi-View Active Sensing for
//! Human-Robot Interaction via Hierarchically Connected Tree*.
//!
//! | module | paper |
//! |---|---|
//! | [`body`] | section 3.1, Table 1: keypoints, keyparts, the tree, body model, forward kinematics |
//! | [`camera`] | Eq. 7 (back-projection), projection, field of view |
//! | [`heatmap`] | Eq. 2–4: heatmap argmax and confidence, crop transform |
//! | [`presence`] | Eq. 5 and 11: sliding-window presence |
//! | [`depth`] | Eq. 6: depth slice |
//! | [`fusion`] | Eq. 8–10: confidence-weighted multi-camera fusion |
//! | [`keypart`] | Eq. 11–13: mask keypoints, trapezoids, depth-ordered label images, cloud extraction |
//! | [`cloud`] | voxel filter, pass-through, Euclidean clustering, robot-point removal |
//! | [`pipeline`] | Algorithm 1, lines 1–13: composable stages behind traits |
//! | [`icp`] | Eq. 1: ICP of a keypart cloud to its cylinder, closed-form rigid update |
//! | [`robot`] | URDF/SRDF robots: kinematic tree, limits, forward kinematics, capsule envelopes |
//! | [`geometry`], [`mesh`] | capsules and bounding-capsule fitting; STL meshes |
//! | [`tree`] | section 4.1: supplementation, hierarchical estimation with joint constraints and limits |
//! | [`synth`] | seeded synthetic frames for examples, tests and benches |
//!
//! Equation numbers follow the paper's LaTeX source order; `spec/equations.md` maps each to
//! its function and property test, and gives the issues' numbering (one higher) beside it.
//!
//! ```
//! use hct_core::{pipeline::{CameraView, KeypointEstimator}, synth};
//! let mut rng = synth::SplitMix64::new(1);
//! let cameras = synth::camera_rig(2)?;
//! let pose = synth::default_pose(&synth::random_person(&mut rng))?;
//! let depth: Vec<_> = cameras.iter().map(|c| synth::render_depth(c, &pose, 0.0)).collect::<Result<_, _>>()?;
//! let dets: Vec<_> = cameras.iter().map(|c| synth::detections(c, &pose, 0.9, 0.5, &mut rng)).collect::<Result<_, _>>()?;
//! let mut est = KeypointEstimator::paper(2)?;
//! let views: Vec<_> = (0..2).map(|i| CameraView { camera: &cameras[i], depth: &depth[i], detections: &dets[i] }).collect();
//! let mut frame = est.estimate(&views)?;
//! for _ in 0..4 { frame = est.estimate(&views)?; } // fill the presence window
//! assert!(frame.fused[0].is_some(), "the nose is seen");
//! # Ok::<(), hct_core::HctError>(())
//! ```

pub mod body;
pub mod camera;
pub mod cloud;
pub mod depth;
pub mod error;
pub mod fusion;
pub mod geometry;
pub mod heatmap;
pub mod icp;
pub mod keypart;
pub mod math;
pub mod mesh;
pub mod mount;
pub mod pipeline;
pub mod presence;
pub mod robot;
pub mod synth;
pub mod tree;

pub use error::{HctError, Result};
