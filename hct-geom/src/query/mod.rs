//! Every distance and ray query between hct's primitives, in one place (as parry keeps its
//! pair queries under `query/`): the kernels that the shapes' methods, the collision world,
//! the occupancy map, the simulator's renderer and the synthetic frames call.
//!
//! | query | function |
//! |---|---|
//! | segment–segment distance, closest points | [`segment_segment_distance`], [`segment_segment_closest`] |
//! | segment–box distance | [`segment_box_distance`] |
//! | point–box signed distance (in the box's frame) | [`point_box_signed_distance`] |
//! | capsule–capsule, point–capsule | [`Capsule::distance`](crate::shape::Capsule::distance), [`Capsule::signed_distance`](crate::shape::Capsule::signed_distance) (on the segment kernels) |
//! | capsule–solid, capsule–cylinder | [`capsule_solid_distance`], [`capsule_cylinder_distance`] (convex minimisation along the axis: [`segment_min`]) |
//! | ray–capped cylinder | [`ray_capped_cylinder`] |
//! | ray–solid, point–solid | [`Solid::ray_hit`](crate::shape::Solid::ray_hit), [`RayCaster`](crate::shape::RayCaster), [`Solid::signed_distance`](crate::shape::Solid::signed_distance) |

mod convex;
mod point;
mod ray;
mod segment;

pub use convex::{capsule_cylinder_distance, capsule_solid_distance, segment_min};
pub use point::point_box_signed_distance;
pub use ray::ray_capped_cylinder;
pub use segment::{segment_box_distance, segment_segment_closest, segment_segment_distance};
