//! The physical YuMi (docs/physical-robot.md): a robot driver that streams each primitive's DMP
//! joint trajectory to an ABB controller over Externally Guided Motion (EGM, protobuf over UDP,
//! through the `abbegm` crate), a simulated controller that plays the robot's side of EGM on
//! loopback, and the interactive table as its own process over zenoh.
//!
//! - [`joints`]: our chain order (1, 2, 7, 3, 4, 5, 6, radians) against ABB's (1..6, axis 7 as
//!   the external axis eax_a, degrees).
//! - [`config`]: the EGM files (configs/egm/), validated at load.
//! - [`safety`]: every reference checked against the URDF's joint and velocity limits.
//! - [`egm_driver`]: [`egm_driver::EgmDriver`], a `common::RobotDriver`.
//! - [`egm_sim`]: `sgim egm-sim`, the controller simulator.
//! - [`table_process`]: `sgim table`, the table's state and its touches from joint feedback.

pub mod config;
pub mod egm_driver;
pub mod egm_sim;
pub mod error;
pub mod joints;
pub mod safety;
pub mod table_process;

pub use config::{EgmConfig, SimConfig};
pub use egm_driver::EgmDriver;
pub use error::PhysicalError;
