//! # hct-sim — the simulated HRI cell, hct's embedded default
//!
//! There is no camera or robot on a developer's machine or on CI, so hct ships a cell that
//! produces what the paper's rig produces (section 5), with ground truth: RGB-D cameras on
//! pan-tilt mounts ([`hct_core::mount`]) with the D435 depth error model, a JAKA Zu7 running
//! a pick-and-place cycle, and a human-shaped person (not the cylinder model) moving through
//! keyframed scenes. A simulated detector with HRNet's failure modes implements hct-core's
//! [`HeatmapModel`](hct_core::pipeline::HeatmapModel).
//!
//! Scenes are TOML files ([`scene::Scene`]); the paper's three are embedded
//! ([`scene::Scene::paper_scenes`]) and shipped in `hct-sim/scenes/`.
//!
//! ```no_run
//! use hct_sim::{cell::Cell, scene::Scene};
//! let scene = &Scene::paper_scenes()?[0];
//! let mut cell = Cell::new(scene, 7)?;
//! let frame = cell.step(&[])?; // time 0: depth per camera, ground truth
//! assert_eq!(frame.frames.len(), scene.cameras.len());
//! # Ok::<(), hct_sim::error::SimError>(())
//! ```

pub mod cell;
pub mod detector;
pub mod error;
pub mod person;
pub mod render;
pub mod scene;
pub use hct_geom::shape;

pub use error::{Result, SimError};
