//! Kinematics of the `urdf` robot plugin: a serial chain read from a URDF file, from a
//! chosen base link to a chosen tip link (plus an optional tool offset), with its state
//! joints and limits, and the pose and Jacobian of the tool and of any link of the chain,
//! evaluated without allocation. See [`model::UrdfChain`].

mod chain;
mod error;
mod kinematics;
mod math;
pub mod model;
mod plugin;

pub use model::{FrameOut, JointInfo, JointKind, TipOffset, UrdfChain, UrdfError};
