//! The fleet's wire protocol (docs/protocol.md): every message that crosses the network, its
//! encoding, and the key expressions it travels on ([`keys`]).
//!
//! A frame is the protocol version (u16, little endian) followed by one [`Message`] encoded with
//! bincode 2 in its fixed-integer little-endian configuration, a layout simple enough to write by
//! hand in another language. Receivers check the version, the size limit, every dimension and
//! every number before using a message. bincode is kept behind [`encode`] and [`decode`] so that
//! changing the codec is this one file.

pub mod keys;
mod messages;

pub use messages::*;

use crate::outcome::Space;
use thiserror::Error;

/// Bumped whenever a message's layout changes.
pub const PROTOCOL_VERSION: u16 = 2;
/// The name under which the broker answers as a procedural teacher drawn from the other
/// learners' live datasets.
pub const LIVE_TRANSFER_TEACHER: &str = "LiveTransfer";
/// Largest frame accepted (1 MiB); a dataset is sent in batches below it.
pub const MAX_FRAME_BYTES: usize = 1 << 20;

/// The largest reply to a demonstration request the broker sends (a DemoReply or an Error on
/// `sgim/broker/demo`): learners ask on zenoh's low-latency transport, which carries no frame
/// over 64 KiB, and zenoh's own headers need the rest. A teacher's answer over it reaches the
/// learner as an Error TooLarge.
pub const MAX_DEMO_FRAME_BYTES: usize = 60_000;

/// Why a frame was refused.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum WireError {
    #[error("frame of {0} bytes is shorter than its 2-byte version")]
    Truncated(usize),
    #[error("frame of {got} bytes exceeds the limit of {limit}")]
    TooLarge { got: usize, limit: usize },
    #[error("protocol version {got}, this process speaks {expected}")]
    Version { got: u16, expected: u16 },
    #[error("malformed message: {0}")]
    Malformed(String),
    #[error("{0} bytes left over after the message")]
    Trailing(usize),
    #[error("{what} in {space} has {got} values, {space} has {expected} dimensions")]
    Dimensions {
        what: String,
        space: Space,
        got: usize,
        expected: usize,
    },
    #[error("{0} has a value that is not a finite number")]
    NotFinite(String),
    #[error("{0}")]
    Invalid(String),
}

impl WireError {
    /// The error code an error reply carries for this refusal.
    pub fn code(&self) -> ErrorCode {
        match self {
            WireError::Version { .. } => ErrorCode::Version,
            WireError::Dimensions { .. } => ErrorCode::Dimensions,
            WireError::NotFinite(_) => ErrorCode::NotFinite,
            WireError::TooLarge { .. } => ErrorCode::TooLarge,
            _ => ErrorCode::Malformed,
        }
    }
}

fn config() -> impl bincode::config::Config {
    bincode::config::standard()
        .with_little_endian()
        .with_fixed_int_encoding()
        .with_limit::<MAX_FRAME_BYTES>()
}

/// Encodes a message into a frame (after validating it: nothing invalid leaves a process).
pub fn encode(m: &Message) -> Result<Vec<u8>, WireError> {
    m.validate()?;
    let mut out = PROTOCOL_VERSION.to_le_bytes().to_vec();
    let body = bincode::serde::encode_to_vec(m, config())
        .map_err(|e| WireError::Malformed(e.to_string()))?;
    out.extend_from_slice(&body);
    if out.len() > MAX_FRAME_BYTES {
        return Err(WireError::TooLarge {
            got: out.len(),
            limit: MAX_FRAME_BYTES,
        });
    }
    Ok(out)
}

/// Decodes and validates a frame.
pub fn decode(frame: &[u8]) -> Result<Message, WireError> {
    if frame.len() > MAX_FRAME_BYTES {
        return Err(WireError::TooLarge {
            got: frame.len(),
            limit: MAX_FRAME_BYTES,
        });
    }
    if frame.len() < 2 {
        return Err(WireError::Truncated(frame.len()));
    }
    let version = u16::from_le_bytes([frame[0], frame[1]]);
    if version != PROTOCOL_VERSION {
        return Err(WireError::Version {
            got: version,
            expected: PROTOCOL_VERSION,
        });
    }
    let (m, used): (Message, usize) = bincode::serde::decode_from_slice(&frame[2..], config())
        .map_err(|e| WireError::Malformed(e.to_string()))?;
    if used != frame.len() - 2 {
        return Err(WireError::Trailing(frame.len() - 2 - used));
    }
    m.validate()?;
    Ok(m)
}
