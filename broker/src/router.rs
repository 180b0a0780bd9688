//! The router of demonstration requests: a learner's request on the broker's demo key goes to the
//! live-transfer teacher, or to the teacher the registry picks as a get whose reply callback
//! answers the learner; the get's end without a reply (the teacher's timeout) answers
//! `Error Timeout`. A request that names no teacher and that its teacher fails quickly (a bad
//! answer or an error of its own, within half the forward timeout) goes on to the next expert
//! not tried yet; every outcome is reported to the registry, which benches teachers that keep
//! failing ([`crate::registry`]).

use crate::live;
use crate::state::{Outgoing, Shared};
use common::wire::{self, keys, DemoRequest, ErrorCode, Message, LIVE_TRANSFER_TEACHER};
use fleet::exchange;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::Instant;
use zenoh::query::{Query, Reply};
use zenoh::Wait;

/// Every reply on the broker's demo key: within [`wire::MAX_DEMO_FRAME_BYTES`], so that it
/// crosses a learner's low-latency link (an answer over it is an Error TooLarge).
pub(crate) fn demo_reply(q: &Query, m: &Message) {
    exchange::reply_bounded(q, m, wire::MAX_DEMO_FRAME_BYTES)
}

/// A learner's demonstration request, answered by a teacher, the live-transfer teacher, or an
/// error.
pub(crate) fn route(s: &Arc<Shared>, q: Query) {
    s.counters.requests.fetch_add(1, Ordering::Relaxed);
    let r: DemoRequest = match exchange::decode(q.payload()) {
        Ok(Message::DemoRequest(r)) => r,
        Ok(m) => {
            let e = format!("expected a DemoRequest, got {}", exchange::message_name(&m));
            s.bad_frame("a demo query", &e);
            return demo_reply(
                &q,
                &exchange::refusal(exchange::request_id(&m), ErrorCode::Malformed, e),
            );
        }
        Err(e) => {
            s.bad_frame("a demo query", &e);
            return demo_reply(&q, &exchange::refusal(0, e.code(), e.to_string()));
        }
    };
    if r.teacher.as_deref() == Some(LIVE_TRANSFER_TEACHER) {
        let answer = live::demonstrate(&s.store(), &r);
        let m = match answer {
            Ok(d) => {
                s.counters.live_answered.fetch_add(1, Ordering::Relaxed);
                Message::DemoReply(d)
            }
            Err((code, msg)) => {
                s.counters.no_teacher.fetch_add(1, Ordering::Relaxed);
                exchange::refusal(r.request_id, code, msg)
            }
        };
        return demo_reply(&q, &m);
    }
    let frame = q
        .payload()
        .map(|p| p.to_bytes().to_vec())
        .unwrap_or_default();
    forward(Forward {
        shared: s.clone(),
        query: q,
        request: r,
        frame,
        tried: Vec::new(),
        failure: None,
    });
}

/// A request on its way to a teacher: the first, or the next after `tried` failed it.
pub(crate) struct Forward {
    shared: Arc<Shared>,
    query: Query,
    request: DemoRequest,
    /// The request's frame as the learner sent it (forwarded unchanged).
    frame: Vec<u8>,
    tried: Vec<String>,
    /// What the last of them answered: the answer when no expert is left to ask.
    failure: Option<Message>,
}

/// Sends a request to the teacher the registry picks, or answers why there is none.
pub(crate) fn forward(f: Forward) {
    let s = f.shared;
    let teacher = match s.registry.route(&f.request, &f.tried) {
        Ok(t) => t,
        Err((code, msg)) => {
            let m = match f.failure {
                // Every expert failed this request: the last one's answer says why.
                Some(m) => m,
                None => {
                    s.counters.no_teacher.fetch_add(1, Ordering::Relaxed);
                    exchange::refusal(f.request.request_id, code, msg)
                }
            };
            return demo_reply(&f.query, &m);
        }
    };
    let Ok(key) = keys::teacher_demo(&teacher) else {
        return;
    };
    let frame = f.frame.clone();
    let pending = Pending {
        query: Mutex::new(Some(f.query)),
        request: f.request,
        frame: f.frame,
        tried: f.tried,
        sent: Instant::now(),
        teacher,
        shared: s.clone(),
    };
    // The callback owns `pending`: when the get ends (a reply, or the timeout) it is dropped,
    // and a query still unanswered then gets `Error Timeout`.
    let querier = {
        let mut qs = s.queriers.lock().unwrap_or_else(|p| p.into_inner());
        match qs.get(&key) {
            Some(q) => Some(q.clone()),
            None => match exchange::querier(&s.session, key.clone(), s.config.forward_timeout) {
                Ok(q) => {
                    let q = Arc::new(q);
                    qs.insert(key.clone(), q.clone());
                    Some(q)
                }
                Err(e) => {
                    tracing::warn!("{e}");
                    None
                }
            },
        }
    };
    let sent = match querier {
        Some(q) => q
            .get()
            .payload(frame)
            .callback(move |reply: Reply| pending.answer(reply))
            .wait(),
        None => s
            .session
            .get(&key)
            .payload(frame)
            .consolidation(zenoh::query::ConsolidationMode::None)
            .timeout(s.config.forward_timeout)
            .callback(move |reply: Reply| pending.answer(reply))
            .wait(),
    };
    if let Err(e) = sent {
        tracing::warn!("forwarding to {key}: {e}");
    }
}

/// A learner's query forwarded to a teacher, waiting for its answer.
struct Pending {
    query: Mutex<Option<Query>>,
    request: DemoRequest,
    frame: Vec<u8>,
    /// The teachers that failed this request before this one.
    tried: Vec<String>,
    sent: Instant,
    teacher: String,
    shared: Arc<Shared>,
}

/// What a teacher's reply was.
enum Answer {
    /// Its demonstration, or an error of the request's own (a bad goal): passed on.
    Given(Message),
    /// A failure of the teacher (a bad answer, an error of its own): passed on unless another
    /// expert can be asked.
    Failed(Message),
    /// No answer in time.
    Late,
}

impl Pending {
    fn take(&self) -> Option<Query> {
        self.query.lock().unwrap_or_else(|p| p.into_inner()).take()
    }

    fn answer(&self, reply: Reply) {
        let Some(q) = self.take() else { return };
        let s = &self.shared;
        let request_id = self.request.request_id;
        let answer = match reply.result() {
            Ok(sample) => match wire::decode(&sample.payload().to_bytes()) {
                Ok(Message::DemoReply(d)) if d.request_id == request_id => {
                    Answer::Given(Message::DemoReply(d))
                }
                Ok(Message::Error(e)) => {
                    s.counters.teacher_errors.fetch_add(1, Ordering::Relaxed);
                    match e.code {
                        ErrorCode::Internal | ErrorCode::TooLarge | ErrorCode::Timeout => {
                            Answer::Failed(Message::Error(e))
                        }
                        _ => Answer::Given(Message::Error(e)),
                    }
                }
                Ok(m) => {
                    let e = format!(
                        "teacher {} answered {} to request {request_id}",
                        self.teacher,
                        exchange::message_name(&m),
                    );
                    s.bad_frame("a teacher's answer", &e);
                    Answer::Failed(exchange::refusal(request_id, ErrorCode::Internal, e))
                }
                Err(e) => {
                    s.bad_frame("a teacher's answer", &e);
                    Answer::Failed(exchange::refusal(
                        request_id,
                        ErrorCode::Internal,
                        format!("teacher {}: {e}", self.teacher),
                    ))
                }
            },
            // zenoh ends a query unanswered within its timeout with this error reply: the
            // teacher was too slow, which is a Timeout, not an Internal error.
            Err(e) if e.payload().to_bytes().as_ref() == ZENOH_TIMEOUT => Answer::Late,
            Err(e) => Answer::Failed(exchange::refusal(
                request_id,
                ErrorCode::Internal,
                format!(
                    "teacher {}: {}",
                    self.teacher,
                    String::from_utf8_lossy(&e.payload().to_bytes())
                ),
            )),
        };
        let m = match answer {
            Answer::Given(m) => {
                if matches!(m, Message::DemoReply(_)) {
                    s.counters.answered.fetch_add(1, Ordering::Relaxed);
                }
                s.registry.report(&self.teacher, true);
                m
            }
            Answer::Late => self.timed_out(),
            Answer::Failed(m) => {
                s.registry.report(&self.teacher, false);
                let early = self.sent.elapsed() < s.config.forward_timeout / 2;
                if self.request.teacher.is_none() && early {
                    s.counters.failovers.fetch_add(1, Ordering::Relaxed);
                    let mut tried = self.tried.clone();
                    tried.push(self.teacher.clone());
                    // Not from inside zenoh's callback: the output thread sends it on.
                    return s.send(Outgoing::Forward(Forward {
                        shared: s.clone(),
                        query: q,
                        request: self.request.clone(),
                        frame: self.frame.clone(),
                        tried,
                        failure: Some(m),
                    }));
                }
                m
            }
        };
        demo_reply(&q, &m);
    }

    /// The Timeout refusal of a request its teacher did not answer in time, counted (and
    /// reported to the registry as the teacher's failure).
    fn timed_out(&self) -> Message {
        let s = &self.shared;
        s.counters.timeouts.fetch_add(1, Ordering::Relaxed);
        s.registry.report(&self.teacher, false);
        let ms = s.config.forward_timeout.as_millis();
        exchange::refusal(
            self.request.request_id,
            ErrorCode::Timeout,
            format!("teacher {} did not answer within {ms} ms", self.teacher),
        )
    }
}

/// The payload of the error reply zenoh 1.x gives a query whose timeout expired.
const ZENOH_TIMEOUT: &[u8] = b"Timeout";

impl Drop for Pending {
    fn drop(&mut self) {
        if let Some(q) = self.take() {
            let m = self.timed_out();
            self.shared.send(Outgoing::Reply(q, m));
        }
    }
}
