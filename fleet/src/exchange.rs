//! The few moves every fleet process makes with frames: decode a payload, reply to a query, ask
//! and wait for one answer. Counting refusals is part of replying: every process reports them.

use crate::error::FleetError;
use common::wire::{self, ErrorCode, ErrorReply, Message, WireError};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use zenoh::bytes::ZBytes;
// Replies are delivered as they come (ConsolidationMode::None): zenoh's default (Latest) holds
// every reply until the query's end, which costs a learner one more round trip per request.
use zenoh::query::{ConsolidationMode, Query, QueryTarget};
use zenoh::{Session, Wait};

/// A decoded and validated frame.
pub fn decode(payload: Option<&ZBytes>) -> Result<Message, WireError> {
    match payload {
        None => Err(WireError::Truncated(0)),
        Some(p) => wire::decode(&p.to_bytes()),
    }
}

/// An Error message.
pub fn refusal(request_id: u64, code: ErrorCode, message: impl Into<String>) -> Message {
    Message::Error(ErrorReply {
        request_id,
        code,
        message: message.into(),
    })
}

/// Replies `m` to `query` on the query's key. A reply that cannot be encoded becomes an Internal
/// error reply: a query is always answered.
pub fn reply(query: &Query, m: &Message) {
    reply_bounded(query, m, wire::MAX_FRAME_BYTES)
}

/// [`reply`] with frames of at most `max` bytes: a reply over it becomes an Error TooLarge (what
/// the broker does on `sgim/broker/demo`, whose askers may be on zenoh's low-latency transport).
pub fn reply_bounded(query: &Query, m: &Message, max: usize) {
    let id = request_id(m);
    let frame = match wire::encode(m) {
        Ok(f) if f.len() <= max => f,
        Ok(f) => wire::encode(&refusal(
            id,
            ErrorCode::TooLarge,
            format!(
                "the {} answering request {id} is {} bytes, over the {max} of this reply",
                message_name(m),
                f.len()
            ),
        ))
        .expect("an error reply encodes"),
        Err(e) => wire::encode(&refusal(id, ErrorCode::Internal, e.to_string()))
            .expect("an error reply encodes"),
    };
    if let Err(e) = query.reply(query.key_expr().clone(), frame).wait() {
        tracing::warn!("replying on {}: {e}", query.key_expr());
    }
}

/// The request id a message carries (0 for those without one).
pub fn request_id(m: &Message) -> u64 {
    match m {
        Message::DemoRequest(r) => r.request_id,
        Message::DemoReply(r) => r.request_id,
        Message::Error(r) => r.request_id,
        Message::DatasetQuery(r) => r.request_id,
        _ => 0,
    }
}

/// Counters of what a process served and refused, for its summary.
#[derive(Debug, Default)]
pub struct Counters {
    pub served: AtomicU64,
    pub refused: AtomicU64,
}

impl Counters {
    pub fn serve(&self) {
        self.served.fetch_add(1, Ordering::Relaxed);
    }

    /// Counts and logs a refused input.
    pub fn refuse(&self, what: &str, e: &dyn std::fmt::Display) {
        self.refused.fetch_add(1, Ordering::Relaxed);
        tracing::warn!("refused {what}: {e}");
    }

    pub fn get(&self) -> (u64, u64) {
        (
            self.served.load(Ordering::Relaxed),
            self.refused.load(Ordering::Relaxed),
        )
    }
}

/// Sends `m` to the queryable of `key` and waits at most `timeout` for its first reply.
pub fn ask(
    session: &Session,
    key: &str,
    m: &Message,
    timeout: Duration,
) -> Result<Message, FleetError> {
    ask_polling(session, key, m, timeout, Duration::ZERO)
}

/// [`ask`], polling for the reply during `spin` before sleeping on it (what a learner does for a
/// demonstration: see `first_reply`).
pub fn ask_polling(
    session: &Session,
    key: &str,
    m: &Message,
    timeout: Duration,
    spin: Duration,
) -> Result<Message, FleetError> {
    let frame = wire::encode(m)?;
    let start = Instant::now();
    let replies = session
        .get(key)
        .payload(frame)
        .target(QueryTarget::BestMatching)
        .consolidation(ConsolidationMode::None)
        .timeout(timeout)
        .wait()
        .map_err(|e| FleetError::zenoh(format!("get {key}"), e))?;
    first_reply(key, replies, start, timeout, spin)
}

/// [`ask_polling`] through a querier declared once (what a learner asks many times: it saves the
/// key's resolution on every request).
pub fn ask_querier(
    querier: &zenoh::query::Querier<'static>,
    m: &Message,
    timeout: Duration,
    spin: Duration,
) -> Result<Message, FleetError> {
    let key = querier.key_expr().as_str();
    let frame = wire::encode(m)?;
    let start = Instant::now();
    let replies = querier
        .get()
        .payload(frame)
        .wait()
        .map_err(|e| FleetError::zenoh(format!("get {key}"), e))?;
    first_reply(key, replies, start, timeout, spin)
}

/// A querier on `key` with the timeout of its every get.
pub fn querier(
    session: &Session,
    key: String,
    timeout: Duration,
) -> Result<zenoh::query::Querier<'static>, FleetError> {
    session
        .declare_querier(key.clone())
        .target(QueryTarget::BestMatching)
        .consolidation(ConsolidationMode::None)
        .timeout(timeout)
        .wait()
        .map_err(|e| FleetError::zenoh(format!("querier {key}"), e))
}

/// The first reply of `replies`, polled for during `spin` before the thread sleeps on it: a
/// thread that sleeps on each answer leaves its core idle, a virtual machine's host hands the
/// core to others, and the learner comes back to cold caches (measured: docs/fleet.md,
/// "Latency"). The wait ends at `start` + `timeout` whatever zenoh does: its own query timeout
/// is a task of its runtime, and the learner's bound on its wait should not depend on when
/// that task runs (tests/multihost.rs checks the bound across delayed and lossy links).
fn first_reply(
    key: &str,
    replies: zenoh::handlers::FifoChannelHandler<zenoh::query::Reply>,
    start: Instant,
    timeout: Duration,
    spin: Duration,
) -> Result<Message, FleetError> {
    // Polled first (yielding the core to whatever else is runnable on it), then waited for.
    let got = loop {
        match replies.try_recv() {
            Ok(Some(r)) => break Ok(r),
            Ok(None) if start.elapsed() < spin => std::thread::yield_now(),
            Ok(None) => {
                break replies
                    .recv_deadline(start + timeout)
                    .and_then(|r| r.ok_or_else(|| "the deadline passed".into()))
            }
            Err(e) => break Err(e),
        }
    };
    match got {
        Ok(reply) => match reply.result() {
            Ok(sample) => Ok(wire::decode(&sample.payload().to_bytes())?),
            Err(e) => Err(FleetError::Refused {
                peer: key.to_string(),
                what: "an error".into(),
                message: String::from_utf8_lossy(&e.payload().to_bytes()).into_owned(),
            }),
        },
        Err(_) => Err(FleetError::Refused {
            peer: key.to_string(),
            what: "nothing".into(),
            message: format!("no reply within {} ms", timeout.as_millis()),
        }),
    }
}

/// A message's name, for error texts.
pub fn message_name(m: &Message) -> &'static str {
    match m {
        Message::DemoRequest(_) => "DemoRequest",
        Message::DemoReply(_) => "DemoReply",
        Message::Error(_) => "Error",
        Message::TeacherAnnouncement(_) => "TeacherAnnouncement",
        Message::ProcedureRecords(_) => "ProcedureRecords",
        Message::DatasetQuery(_) => "DatasetQuery",
        Message::TeacherList(_) => "TeacherList",
        Message::Repertoire(_) => "Repertoire",
        Message::DatasetAck(_) => "DatasetAck",
        Message::JointSamples(_) => "JointSamples",
        Message::TableCommand(_) => "TableCommand",
        Message::TableReport(_) => "TableReport",
    }
}
