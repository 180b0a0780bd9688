//! The fleet's zenoh adapters around the learner and the teachers (docs/protocol.md, docs/fleet.md).
//!
//! - [`session`]: opening a session from configs/zenoh/*.json5, multicast scouting always off.
//! - [`exchange`]: decoding frames, replying, asking with a timeout.
//! - [`teacher_server`]: a teacher process serves in-process teachers (`sgim teacher`).
//! - [`remote_teacher`]: the [`common::teacher::Teacher`] a fleet learner asks, through the broker.
//! - [`dataset`]: a learner's procedure records streamed to the broker, and fetched back (SGIM-TL;
//!   the `agent` feature too).
//! - [`agent`]: a learner agent (`sgim agent`), with the same outputs as `sgim run` (the
//!   `agent` feature, on by default: the broker and the physical robot's processes go without it).
//! - [`security`]: user/password authentication and the members' access control.
//! - [`fleet_file`]: fleet files (configs/fleet/), read and checked.
//! - [`launch`]: `sgim fleet`, which starts every process of a fleet file.
//!
//! The broker itself is the `broker` crate.

#[cfg(feature = "agent")]
pub mod agent;
#[cfg(feature = "agent")]
pub mod dataset;
pub mod error;
pub mod exchange;
pub mod fleet_file;
pub mod launch;
pub mod remote_teacher;
pub mod security;
pub mod session;
pub mod teacher_server;

pub use error::FleetError;
pub use session::Endpoints;
