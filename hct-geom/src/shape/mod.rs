//! The shapes hct reasons about: capsules (robot links, obstacles' broad phase), cylinders
//! (the body model's keyparts) and solids (round cones, ellipsoids, boxes: the simulated cell's bodies).

mod capsule;
mod cylinder;
mod solid;

pub use capsule::Capsule;
pub use cylinder::Cylinder;
pub use solid::{RayCaster, Solid};
