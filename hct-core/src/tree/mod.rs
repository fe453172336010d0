//! The hierarchically connected tree (paper section 4.1; Algorithm 1, lines 22–28):
//! supplementation, hierarchical estimation under joint constraints ([`hierarchy`], whose
//! items are re-exported here), the joint refinement of all 24 DOF after it ([`refine`]),
//! the whole keypart stage of one frame ([`sense`]), and how far the person may lie outside
//! each estimated keypart ([`uncertainty`]), and where a person the presence windows do not
//! hold yet can be ([`tentative`]).

pub mod hierarchy;
pub mod ray_start;
pub mod refine;
pub mod sense;
pub mod tentative;
pub mod uncertainty;

pub use hierarchy::*;
