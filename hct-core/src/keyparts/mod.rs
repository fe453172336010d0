//! Keyparts (paper sections 3.3 and 4.3; Algorithm 1, lines 14–21): masks, label images and
//! clouds per camera, the clouds' preprocessing, and ICP of a cloud to its cylinder.
//!
//! | module | paper |
//! |---|---|
//! | [`masks`] | Eq. 12–13: mask keypoints and trapezoids |
//! | [`labels`] | label images in depth order, cloud extraction |
//! | [`cloud`] | voxel filter, pass-through, Euclidean clustering, robot-point removal |
//! | [`icp`] | Eq. 1: ICP of a keypart cloud to its cylinder |

pub mod cloud;
pub mod icp;
pub mod labels;
pub mod masks;
