//! The hierarchically connected tree (paper section 4.1; Algorithm 1, lines 22–28):
//! supplementation, hierarchical estimation under joint constraints ([`hierarchy`], whose
//! items are re-exported here), the joint refinement of all 24 DOF after it ([`refine`]),
//! and the whole keypart stage of one frame ([`sense`]).

pub mod hierarchy;
pub mod refine;
pub mod sense;

pub use hierarchy::*;
