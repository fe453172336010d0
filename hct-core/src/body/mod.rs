//! The human body model (paper section 3.1, Table 1): the 17 COCO keypoints, the 10 keyparts
//! and their tree, the cylinder model, the 24-DOF state and its forward kinematics; and the
//! person-specific model estimated online from the fused keypoints ([`shape`]).

mod model;
pub mod shape;

pub use model::*;
pub use shape::{BodyShapeEstimator, ShapeSettings};
