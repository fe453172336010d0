//! # hct-geom
//!
//! Geometry and the robot for **hct**: what perception (`hct-core`), planning (`hct-plan`),
//! the gaze scheduler (`hct-gaze`) and the simulated cell (`hct-sim`) share, with nothing of
//! perception in it, so a planner builds without compiling ICP or the cloud code.
//!
//! | module | contents |
//! |---|---|
//! | [`shape`] | [`Capsule`](shape::Capsule); [`Solid`](shape::Solid) (round cone, ellipsoid, box) and its per-origin [`RayCaster`](shape::RayCaster) |
//! | [`query`] | every distance and ray query: segment–segment, segment–box, ray–capped cylinder |
//! | [`fit`] | the bounding capsule(s) of a vertex set, containment checked |
//! | [`mesh`] | triangle meshes from STL |
//! | [`robot`] | URDF/SRDF robots: kinematic tree, limits, forward kinematics, capsule envelopes; the JAKA Zu7 |
//! | [`camera`] | pinhole intrinsics, posed cameras, projection and back-projection (the paper's Eq. 7) |
//! | [`mount`] | pan-tilt mounts: pose from pan/tilt, aiming, rate- and acceleration-limited steps |
//! | [`math`] | float-to-integer rounding without UB or silent wrap |
//! | [`rng`] | the seeded generator every random choice in hct draws from |
//! | [`error`] | [`HctError`], the shared bad-input error |
//!
//! ```
//! use hct_geom::{query::segment_segment_distance, shape::Capsule};
//! use nalgebra::Point3;
//! let a = Capsule::new(Point3::origin(), Point3::new(1.0, 0.0, 0.0), 0.1)?;
//! let b = Capsule::new(Point3::new(0.5, 1.0, 0.0), Point3::new(0.5, 2.0, 0.0), 0.2)?;
//! assert!((a.distance(&b) - 0.7).abs() < 1e-12);
//! let d = segment_segment_distance(&a.a, &a.b, &b.a, &b.b);
//! assert!((d - 1.0).abs() < 1e-12);
//! # Ok::<(), hct_geom::HctError>(())
//! ```

pub mod camera;
pub mod error;
pub mod fit;
pub mod math;
pub mod mesh;
pub mod mount;
pub mod query;
pub mod rng;
pub mod robot;
pub mod shape;

pub use error::{HctError, Result};
