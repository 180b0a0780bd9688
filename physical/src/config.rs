//! The EGM files (configs/egm/): the driver's and table's side ([`EgmConfig`]) and the
//! simulated controller's ([`SimConfig`]). Every value a user may change is here, validated at
//! load with errors that name the file and the field.

use common::config::{finite, load_toml, positive};
use common::ConfigError;
use serde::Deserialize;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// One EGM channel: an arm's UDP link (EGM speaks to one mechanical unit per channel).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelFile {
    /// "right" or "left".
    pub arm: String,
    /// Where this PC receives the arm's feedback (the controller's UDPUC device's remote
    /// address and port).
    pub listen: String,
}

/// Limits every reference is checked against (docs/physical-robot.md, "Safety").
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyFile {
    /// References move each joint at most this fraction of its URDF velocity limit.
    pub velocity_fraction: f64,
    /// References stay this far (rad) inside each joint's URDF range.
    pub position_margin_rad: f64,
    /// Streaming stops when no feedback arrives for this long (ms, wall time).
    pub watchdog_ms: f64,
    /// How long the first feedback of a connection may take (ms, wall time).
    pub connect_timeout_ms: f64,
    /// The action is aborted when a measured joint is farther than this (rad) from the last
    /// reference sent.
    pub divergence_rad: f64,
}

/// How primitives and resets are streamed.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionFile {
    /// A primitive has ended once every joint is within this (rad) of where it stops.
    pub settle_rad: f64,
    /// At most this many controller cycles of settling, then the primitive times out.
    pub settle_cycles: u64,
    /// A primitive whose plan touches the table holds its last reference (just below the top)
    /// at most this many cycles for the table to report the touch.
    pub touch_wait_cycles: u64,
    /// Joint speed (rad/s) of the move back to the start pose before every action (at most the
    /// velocity limits times velocity_fraction).
    pub reset_speed: f64,
    /// A primitive whose DMP is faster than the velocity limits is played slower (the same
    /// path in joint space, so the same touch) by up to this factor; beyond it, refused.
    /// 1: never slowed.
    pub max_slowdown: f64,
}

/// How the driver talks to its table process.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableLinkFile {
    /// How long the table may take to answer a command (ms).
    pub timeout_ms: f64,
    /// Joint samples per JointSamples message (1: every feedback as it comes).
    pub samples_per_message: usize,
}

/// configs/egm/physical.toml: the EGM driver's and the table process's settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EgmFile {
    /// The robot's name in the fleet's keys (sgim/robots/ROBOT, sgim/tables/ROBOT).
    pub robot: String,
    /// The arm the setup's learner drives: one of the channels.
    pub arm: String,
    /// The controller's EGM rate (Hz): one feedback and one reference per cycle (RAPID's
    /// \SampleRate is its period, 4 ms at 250 Hz).
    pub rate_hz: f64,
    pub channels: Vec<ChannelFile>,
    pub safety: SafetyFile,
    pub motion: MotionFile,
    pub table: TableLinkFile,
}

/// The validated EGM settings.
#[derive(Debug, Clone)]
pub struct EgmConfig {
    pub file: PathBuf,
    pub robot: String,
    pub arm: String,
    pub rate_hz: f64,
    /// This arm's channel: where the driver listens.
    pub listen: SocketAddr,
    pub safety: SafetyFile,
    pub motion: MotionFile,
    pub table: TableLinkFile,
}

fn ms(v: f64) -> Duration {
    Duration::try_from_secs_f64(v / 1e3).unwrap_or(Duration::MAX)
}

fn address(path: &Path, field: &str, text: &str) -> Result<SocketAddr, ConfigError> {
    text.parse().map_err(|e| {
        ConfigError::invalid(
            path,
            field,
            format!("`{text}` is not an IP address and port: {e}"),
        )
    })
}

fn arm(path: &Path, field: &str, a: &str) -> Result<(), ConfigError> {
    if a == "right" || a == "left" {
        Ok(())
    } else {
        Err(ConfigError::invalid(
            path,
            field,
            format!("`{a}` is neither right nor left"),
        ))
    }
}

impl EgmConfig {
    pub fn load(path: &Path) -> Result<EgmConfig, ConfigError> {
        let f: EgmFile = load_toml(path)?;
        EgmConfig::from_file(path, f)
    }

    pub fn from_file(path: &Path, f: EgmFile) -> Result<EgmConfig, ConfigError> {
        common::wire::keys::check_name(&f.robot)
            .map_err(|e| ConfigError::invalid(path, "robot", e.to_string()))?;
        arm(path, "arm", &f.arm)?;
        positive(path, "rate_hz", f.rate_hz)?;
        let mut listen = None;
        for (i, c) in f.channels.iter().enumerate() {
            arm(path, &format!("channels[{i}].arm"), &c.arm)?;
            let a = address(path, &format!("channels[{i}].listen"), &c.listen)?;
            if f.channels[..i].iter().any(|d| d.arm == c.arm) {
                return Err(ConfigError::invalid(
                    path,
                    format!("channels[{i}].arm"),
                    format!("a second channel for the {} arm", c.arm),
                ));
            }
            if c.arm == f.arm {
                listen = Some(a);
            }
        }
        let listen = listen.ok_or_else(|| {
            ConfigError::invalid(
                path,
                "channels",
                format!("no channel for the {} arm (field `arm`)", f.arm),
            )
        })?;
        let s = &f.safety;
        positive(path, "safety.velocity_fraction", s.velocity_fraction)?;
        if s.velocity_fraction > 1.0 {
            return Err(ConfigError::invalid(
                path,
                "safety.velocity_fraction",
                "at most 1 (the URDF's velocity limits)",
            ));
        }
        finite(path, "safety.position_margin_rad", s.position_margin_rad)?;
        if s.position_margin_rad < 0.0 {
            return Err(ConfigError::invalid(
                path,
                "safety.position_margin_rad",
                "must be >= 0",
            ));
        }
        positive(path, "safety.watchdog_ms", s.watchdog_ms)?;
        positive(path, "safety.connect_timeout_ms", s.connect_timeout_ms)?;
        positive(path, "safety.divergence_rad", s.divergence_rad)?;
        let m = &f.motion;
        positive(path, "motion.settle_rad", m.settle_rad)?;
        positive(path, "motion.reset_speed", m.reset_speed)?;
        finite(path, "motion.max_slowdown", m.max_slowdown)?;
        if m.max_slowdown < 1.0 {
            return Err(ConfigError::invalid(
                path,
                "motion.max_slowdown",
                "at least 1 (1: never slowed)",
            ));
        }
        for (field, v) in [
            ("motion.settle_cycles", m.settle_cycles),
            ("motion.touch_wait_cycles", m.touch_wait_cycles),
        ] {
            if v == 0 {
                return Err(ConfigError::invalid(path, field, "at least 1"));
            }
        }
        positive(path, "table.timeout_ms", f.table.timeout_ms)?;
        if f.table.samples_per_message == 0 {
            return Err(ConfigError::invalid(
                path,
                "table.samples_per_message",
                "at least 1",
            ));
        }
        Ok(EgmConfig {
            file: path.to_path_buf(),
            robot: f.robot,
            arm: f.arm,
            rate_hz: f.rate_hz,
            listen,
            safety: f.safety,
            motion: f.motion,
            table: f.table,
        })
    }

    pub fn watchdog(&self) -> Duration {
        ms(self.safety.watchdog_ms)
    }

    pub fn connect_timeout(&self) -> Duration {
        ms(self.safety.connect_timeout_ms)
    }

    pub fn table_timeout(&self) -> Duration {
        ms(self.table.timeout_ms)
    }
}

/// One simulated arm: the controller's side of a channel.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimChannelFile {
    pub arm: String,
    /// The controller's own UDP address.
    pub listen: String,
    /// Where it sends feedback: the PC's (the driver's `listen`).
    pub sensor: String,
    /// The arm's joints at power-on, chain order (rad).
    pub start: Vec<f64>,
}

/// configs/egm/sim.toml: `sgim egm-sim`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimFile {
    /// Feedback messages per simulated second.
    pub rate_hz: f64,
    /// Simulated seconds per wall second (1: real time; more: a faster-than-real controller
    /// for tests, latency and lag being in simulated time).
    pub speed: f64,
    /// Dead time (ms, simulated) between a reference's arrival and its use.
    pub latency_ms: f64,
    /// Time constant (ms, simulated) of the first-order lag by which each joint follows its
    /// reference (0: none).
    pub lag_ms: f64,
    /// Probability that a feedback message is not sent (a lost packet).
    #[serde(default)]
    pub drop_probability: f64,
    /// Probability that a feedback message is held back and sent after the next one.
    #[serde(default)]
    pub reorder_probability: f64,
    /// Seed of the losses and reorderings.
    #[serde(default)]
    pub seed: u64,
    /// Stop answering (send nothing more) after this many cycles: a dead controller, for
    /// testing the driver's watchdog.
    #[serde(default)]
    pub mute_after_cycles: Option<u64>,
    pub channels: Vec<SimChannelFile>,
}

#[derive(Debug, Clone)]
pub struct SimChannel {
    pub arm: String,
    pub listen: SocketAddr,
    pub sensor: SocketAddr,
    pub start: Vec<f64>,
}

#[derive(Debug, Clone)]
pub struct SimConfig {
    pub file: PathBuf,
    pub rate_hz: f64,
    pub speed: f64,
    pub latency_ms: f64,
    pub lag_ms: f64,
    pub drop_probability: f64,
    pub reorder_probability: f64,
    pub seed: u64,
    pub mute_after_cycles: Option<u64>,
    pub channels: Vec<SimChannel>,
}

impl SimConfig {
    pub fn load(path: &Path) -> Result<SimConfig, ConfigError> {
        let f: SimFile = load_toml(path)?;
        SimConfig::from_file(path, f)
    }

    pub fn from_file(path: &Path, f: SimFile) -> Result<SimConfig, ConfigError> {
        positive(path, "rate_hz", f.rate_hz)?;
        positive(path, "speed", f.speed)?;
        for (field, v) in [("latency_ms", f.latency_ms), ("lag_ms", f.lag_ms)] {
            finite(path, field, v)?;
            if v < 0.0 {
                return Err(ConfigError::invalid(path, field, "must be >= 0"));
            }
        }
        for (field, v) in [
            ("drop_probability", f.drop_probability),
            ("reorder_probability", f.reorder_probability),
        ] {
            finite(path, field, v)?;
            if !(0.0..1.0).contains(&v) {
                return Err(ConfigError::invalid(path, field, "must be in [0, 1)"));
            }
        }
        if f.channels.is_empty() {
            return Err(ConfigError::invalid(path, "channels", "at least one arm"));
        }
        let mut channels = Vec::new();
        for (i, c) in f.channels.iter().enumerate() {
            arm(path, &format!("channels[{i}].arm"), &c.arm)?;
            if c.start.len() != crate::joints::DOF || !c.start.iter().all(|x| x.is_finite()) {
                return Err(ConfigError::invalid(
                    path,
                    format!("channels[{i}].start"),
                    format!(
                        "{} finite joint angles (rad, chain order)",
                        crate::joints::DOF
                    ),
                ));
            }
            channels.push(SimChannel {
                arm: c.arm.clone(),
                listen: address(path, &format!("channels[{i}].listen"), &c.listen)?,
                sensor: address(path, &format!("channels[{i}].sensor"), &c.sensor)?,
                start: c.start.clone(),
            });
        }
        Ok(SimConfig {
            file: path.to_path_buf(),
            rate_hz: f.rate_hz,
            speed: f.speed,
            latency_ms: f.latency_ms,
            lag_ms: f.lag_ms,
            drop_probability: f.drop_probability,
            reorder_probability: f.reorder_probability,
            seed: f.seed,
            mute_after_cycles: f.mute_after_cycles,
            channels,
        })
    }
}
