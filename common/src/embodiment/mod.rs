//! Embodiments: what turns one primitive into at most one touch, or a collision.
//!
//! The table's rules live in [`crate::table`]; an embodiment only says where (and whether) its
//! end effector met the table top during a primitive.

pub mod planar;
pub mod yumi;

pub use planar::PlanarArm;
pub use yumi::YumiArm;

use rand::RngCore;

/// How one primitive ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PrimitiveEnd {
    /// The end effector touched the table top at (x, y); the primitive stopped there.
    Touch([f64; 2]),
    /// The primitive ended without meeting the table.
    Air,
    /// Some part of the arm entered the table, the robot's body or the floor: the action is cancelled.
    Collision,
}

/// Joint states visited during a primitive, one vector per integration step (for recording).
pub type Trajectory = Vec<Vec<f64>>;

/// A robot arm that executes primitives.
pub trait Embodiment: Send + Sync + std::fmt::Debug {
    /// Parameters per primitive.
    fn primitive_dim(&self) -> usize;

    /// Joint state at the start of every episode.
    fn start_state(&self) -> Vec<f64>;

    /// Runs one primitive (parameters normalised to [-1, 1], already validated) from `state`,
    /// which is updated to where the arm stops. `trace`, when given, receives the joint states.
    fn run_primitive(
        &self,
        state: &mut [f64],
        primitive: &[f64],
        rng: &mut dyn RngCore,
        trace: Option<&mut Trajectory>,
    ) -> PrimitiveEnd;

    /// The YuMi arm behind this embodiment, for users that need its kinematics (teachers' IK).
    fn as_yumi(&self) -> Option<&YumiArm> {
        None
    }

    /// The planar arm behind this embodiment.
    fn as_planar(&self) -> Option<&PlanarArm> {
        None
    }
}
