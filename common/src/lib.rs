//! The shared world of sgim: everything every process (learner agents, teachers, the broker) agrees on.
//!
//! Map of the crate:
//! - [`robot`]: a robot description read from a URDF ([`robot::urdf`]) and forward kinematics of any
//!   serial chain in it ([`robot::kinematics`]).
//! - [`dmp`]: the action primitive of the paper, one dynamic movement primitive per joint.
//! - [`action`]: actions as sequences of primitives of any length, normalised to [-1, 1].
//! - [`outcome`]: the outcome spaces Omega0..Omega5, their bounds, normalisation and distance.
//! - [`table`]: the interactive table, independent of any robot: touches, pick and place, blocking,
//!   and the burst and maintained sounds.
//! - [`embodiment`]: what turns one primitive into at most one touch, or a collision: the YuMi arm
//!   ([`embodiment::yumi`]) and the planar arm of the goal-babbling literature ([`embodiment::planar`]).
//! - [`world`]: an embodiment and a table together; executes whole actions from the reset state.
//! - [`driver`]: what runs a learner's actions on a robot: the [`driver::RobotDriver`] trait and
//!   the simulator driver (the world, with optional latency and joint noise).
//! - [`teacher`]: what a teacher is to a learner: the [`teacher::Teacher`] trait and demonstrations.
//! - [`setup`]: setup files (configs/setups/*.toml), validated at load, that build a world.
//! - [`wire`]: the fleet's messages, their bincode frames and key expressions.
//! - [`config`]: loading TOML files with errors that name the file and the field.
//! - [`fingerprint`]: FNV-1a, the hash that is the same in every process, build and machine.
//! - [`rng`]: the one random generator of reproducible runs, and its state as a checkpoint keeps it.
//! - [`panic_guard`]: a parser of untrusted files (the mcap crate's) whose panics become errors.
//!
//! Nothing here does I/O in an inner loop: files are read once when a setup is loaded.

// `!(a < b)` is how validation rejects NaN along with wrong orders: keep it.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod action;
pub mod config;
pub mod dmp;
pub mod driver;
pub mod embodiment;
pub mod error;
pub mod fingerprint;
pub mod outcome;
pub mod panic_guard;
pub mod rng;
pub mod robot;
pub mod setup;
pub mod table;
pub mod teacher;
pub mod wire;
pub mod world;

pub use action::Action;
pub use driver::{DriverError, DriverFactory, RobotDriver, SimulatedDriver};
pub use error::{ConfigError, WorldError};
pub use outcome::{Outcome, Outcomes, Space};
pub use setup::Setup;
pub use world::{Episode, Step, World};

pub use rng::{seeded_rng, Rng, RngState};
