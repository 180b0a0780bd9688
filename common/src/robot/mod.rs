//! Robots described by URDF files: parsing ([`urdf`]) and forward kinematics ([`kinematics`]).
//!
//! A new embodiment is a new URDF and a config naming its base and tip links: no code change.

pub mod kinematics;
pub mod urdf;

pub use kinematics::{Chain, ChainJoint, Frame, JointLimits};
pub use urdf::RobotModel;
