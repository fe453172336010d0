//! The human body model (paper section 3.1, Table 1): the 17 COCO keypoints, the 10 keyparts
//! and their tree, the cylinder model, the 24-DOF state and its forward kinematics.

mod model;

pub use model::*;
