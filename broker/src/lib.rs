//! The fleet broker (`sgim broker`): the teacher registry ([`registry`]), the router of
//! demonstration requests (this file), the dataset store ([`store`]) with its batch and live
//! queries, and the live-transfer teacher ([`live`]). Every key it serves is in
//! `common::wire::keys`; docs/protocol.md says what each carries.
//!
//! Everything runs in zenoh's callbacks, none of which waits: a forwarded request is a get whose
//! reply callback answers the learner, and whose end without a reply (the teacher's timeout)
//! answers `Error Timeout`.

pub mod live;
pub mod registry;
pub mod store;

use common::wire::{
    self, keys, DatasetAck, DemoRequest, ErrorCode, Message, ProcedureRecords, TeacherList,
    LIVE_TRANSFER_TEACHER,
};
use fleet::exchange;
use registry::Registry;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;
use store::{Appended, Store, StoreError};
use thiserror::Error;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Subscriber;
use zenoh::qos::CongestionControl;
use zenoh::query::{Query, Queryable, Reply};
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

#[derive(Debug, Clone)]
pub struct BrokerConfig {
    /// Folder of the dataset files.
    pub store: PathBuf,
    /// How long a forwarded request waits for its teacher.
    pub forward_timeout: Duration,
    /// How long the registry waits for a new teacher's announcement.
    pub info_timeout: Duration,
}

#[derive(Debug, Error)]
pub enum BrokerError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("zenoh: {what}: {message}")]
    Zenoh { what: String, message: String },
}

fn zerr(what: &str, e: impl std::fmt::Display) -> BrokerError {
    BrokerError::Zenoh {
        what: what.to_string(),
        message: e.to_string(),
    }
}

#[derive(Debug, Default)]
struct Counters {
    requests: AtomicU64,
    answered: AtomicU64,
    teacher_errors: AtomicU64,
    timeouts: AtomicU64,
    no_teacher: AtomicU64,
    live_answered: AtomicU64,
    dataset_queries: AtomicU64,
    bad_frames: AtomicU64,
}

/// What the broker did, for its summary.json.
#[derive(Debug, Clone, Serialize)]
pub struct BrokerStats {
    pub live_teachers: Vec<String>,
    pub datasets: BTreeMap<String, DatasetStats>,
    pub demo_requests: u64,
    pub answered: u64,
    pub teacher_errors: u64,
    pub timeouts: u64,
    pub no_teacher: u64,
    pub live_answered: u64,
    pub dataset_queries: u64,
    /// Frames refused (malformed, another version, wrong dimensions, NaN...), on every key.
    pub bad_frames: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct DatasetStats {
    pub setup: String,
    pub records: usize,
    #[serde(flatten)]
    pub totals: Appended,
}

struct Shared {
    session: Session,
    config: BrokerConfig,
    /// Timeout replies and acknowledgements go out from their own thread: a timeout reply is
    /// made when zenoh drops a finished get's callback, with its own locks held, and replying
    /// from there deadlocks the session; acknowledgements follow fsyncs, off zenoh's threads.
    out: Mutex<mpsc::Sender<Outgoing>>,
    registry: Registry,
    store: Mutex<Store>,
    counters: Counters,
    /// One querier per teacher's demo key, declared at its first request.
    queriers: Mutex<BTreeMap<String, Arc<zenoh::query::Querier<'static>>>>,
}

enum Outgoing {
    Reply(Query, Message),
    Put(String, Message),
}

impl Shared {
    fn send(&self, o: Outgoing) {
        let out = self.out.lock().unwrap_or_else(|p| p.into_inner());
        let _ = out.send(o);
    }

    fn store(&self) -> std::sync::MutexGuard<'_, Store> {
        self.store.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn bad_frame(&self, what: &str, e: &dyn std::fmt::Display) {
        self.counters.bad_frames.fetch_add(1, Ordering::Relaxed);
        tracing::warn!("refused {what}: {e}");
    }
}

/// A running broker; [`Broker::stop`] finishes its files.
pub struct Broker {
    shared: Arc<Shared>,
    _queryables: Vec<Queryable<()>>,
    _subscribers: Vec<Subscriber<()>>,
    _token: LivelinessToken,
}

impl Broker {
    pub fn start(session: &Session, config: BrokerConfig) -> Result<Broker, BrokerError> {
        let store = Store::open(&config.store)?;
        let (out, out_rx) = mpsc::channel::<Outgoing>();
        let s2 = session.clone();
        std::thread::Builder::new()
            .name("broker-out".into())
            .spawn(move || {
                for o in out_rx {
                    match o {
                        Outgoing::Reply(q, m) => demo_reply(&q, &m),
                        Outgoing::Put(key, m) => {
                            let sent = wire::encode(&m).map_err(|e| e.to_string()).and_then(|f| {
                                s2.put(&key, f)
                                    .congestion_control(CongestionControl::Block)
                                    .wait()
                                    .map_err(|e| e.to_string())
                            });
                            if let Err(e) = sent {
                                tracing::warn!("put on {key}: {e}");
                            }
                        }
                    }
                }
            })
            .map_err(|e| zerr("starting the output thread", e))?;
        let shared = Arc::new(Shared {
            session: session.clone(),
            config,
            out: Mutex::new(out),
            registry: Registry::default(),
            store: Mutex::new(store),
            counters: Counters::default(),
            queriers: Mutex::default(),
        });
        let mut queryables = Vec::new();
        let mut subscribers = Vec::new();

        let s = shared.clone();
        subscribers.push(
            session
                .liveliness()
                .declare_subscriber(keys::teacher_tokens())
                .history(true)
                .callback(move |sample| {
                    let Some(name) = registry::name_of_token(sample.key_expr().as_str()) else {
                        return;
                    };
                    match sample.kind() {
                        SampleKind::Put => {
                            s.registry.arrived(name);
                            ask_announcement(&s, name);
                        }
                        SampleKind::Delete => s.registry.left(name),
                    }
                })
                .wait()
                .map_err(|e| zerr("liveliness subscriber", e))?,
        );

        let s = shared.clone();
        queryables.push(
            session
                .declare_queryable(keys::broker_demo())
                .callback(move |q| route(&s, q))
                .wait()
                .map_err(|e| zerr("demo queryable", e))?,
        );

        let s = shared.clone();
        queryables.push(
            session
                .declare_queryable(keys::broker_teachers())
                .callback(move |q| {
                    let list = TeacherList {
                        teachers: s.registry.live(),
                    };
                    exchange::reply(&q, &Message::TeacherList(list));
                })
                .wait()
                .map_err(|e| zerr("teachers queryable", e))?,
        );

        let s = shared.clone();
        subscribers.push(
            session
                .declare_subscriber(keys::all_dataset_records())
                .callback(move |sample| {
                    let key = sample.key_expr().as_str();
                    let learner = keys::learner_in(key, "datasets", "records");
                    match exchange::decode(Some(sample.payload())) {
                        Ok(Message::ProcedureRecords(b)) if Some(b.learner.as_str()) == learner => {
                            let learner = b.learner.clone();
                            let mut store = s.store();
                            match store.append(b) {
                                Ok(a) => {
                                    let next_seq = store.datasets[&learner].records.len() as u64;
                                    drop(store);
                                    if let Ok(key) = keys::dataset_ack(&learner) {
                                        let ack = DatasetAck {
                                            learner,
                                            next_seq,
                                            gap: a.refused > 0,
                                        };
                                        s.send(Outgoing::Put(key, Message::DatasetAck(ack)));
                                    }
                                }
                                Err(e) => tracing::error!("dataset {learner}: {e}"),
                            }
                        }
                        Ok(m) => s.bad_frame(
                            &format!("a frame on {key}"),
                            &format!(
                                "{} (a ProcedureRecords of the key's learner expected)",
                                exchange::message_name(&m)
                            ),
                        ),
                        Err(e) => s.bad_frame(&format!("a frame on {key}"), &e),
                    }
                })
                .wait()
                .map_err(|e| zerr("records subscriber", e))?,
        );

        let s = shared.clone();
        queryables.push(
            session
                .declare_queryable(keys::all_dataset_queries())
                .callback(move |q| dataset_query(&s, &q))
                .wait()
                .map_err(|e| zerr("dataset queryable", e))?,
        );

        // Readiness for whoever waits on the broker: declared last.
        let token = session
            .liveliness()
            .declare_token(format!("{}/broker", keys::ROOT))
            .wait()
            .map_err(|e| zerr("liveliness token", e))?;
        Ok(Broker {
            shared,
            _queryables: queryables,
            _subscribers: subscribers,
            _token: token,
        })
    }

    pub fn stats(&self) -> BrokerStats {
        let c = &self.shared.counters;
        let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
        let store = self.shared.store();
        BrokerStats {
            live_teachers: self
                .shared
                .registry
                .live()
                .into_iter()
                .map(|a| a.name)
                .collect(),
            datasets: store
                .datasets
                .iter()
                .map(|(k, d)| {
                    (
                        k.clone(),
                        DatasetStats {
                            setup: d.setup.clone(),
                            records: d.records.len(),
                            totals: d.totals,
                        },
                    )
                })
                .collect(),
            demo_requests: get(&c.requests),
            answered: get(&c.answered),
            teacher_errors: get(&c.teacher_errors),
            timeouts: get(&c.timeouts),
            no_teacher: get(&c.no_teacher),
            live_answered: get(&c.live_answered),
            dataset_queries: get(&c.dataset_queries),
            bad_frames: get(&c.bad_frames),
        }
    }

    /// Stops serving and finishes every dataset file.
    pub fn stop(self) -> Result<BrokerStats, BrokerError> {
        let stats = self.stats();
        let shared = self.shared.clone();
        drop(self);
        shared.store().finish()?;
        Ok(stats)
    }
}

/// Asks a new teacher who it is; the registry routes to it once it has answered.
fn ask_announcement(s: &Arc<Shared>, name: &str) {
    let Ok(key) = keys::teacher_info(name) else {
        return;
    };
    let (s2, name2) = (s.clone(), name.to_string());
    let r = s
        .session
        .get(&key)
        .timeout(s.config.info_timeout)
        .callback(move |reply: Reply| match reply.result() {
            Ok(sample) => match wire::decode(&sample.payload().to_bytes()) {
                Ok(Message::TeacherAnnouncement(a)) => s2.registry.announced(&name2, a),
                Ok(m) => s2.bad_frame(
                    &format!("teacher {name2}'s announcement"),
                    &exchange::message_name(&m),
                ),
                Err(e) => s2.bad_frame(&format!("teacher {name2}'s announcement"), &e),
            },
            Err(e) => tracing::warn!(
                "teacher {name2}'s announcement: {}",
                String::from_utf8_lossy(&e.payload().to_bytes())
            ),
        })
        .wait();
    if let Err(e) = r {
        tracing::warn!("asking teacher {name} for its announcement: {e}");
    }
}

/// Every reply on the broker's demo key: within [`wire::MAX_DEMO_FRAME_BYTES`], so that it
/// crosses a learner's low-latency link (an answer over it is an Error TooLarge).
fn demo_reply(q: &Query, m: &Message) {
    exchange::reply_bounded(q, m, wire::MAX_DEMO_FRAME_BYTES)
}

/// A learner's demonstration request, answered by a teacher, the live-transfer teacher, or an
/// error.
fn route(s: &Arc<Shared>, q: Query) {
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
    let teacher = match s.registry.route(&r) {
        Ok(t) => t,
        Err((code, msg)) => {
            s.counters.no_teacher.fetch_add(1, Ordering::Relaxed);
            return demo_reply(&q, &exchange::refusal(r.request_id, code, msg));
        }
    };
    let Ok(key) = keys::teacher_demo(&teacher) else {
        return;
    };
    let frame = q
        .payload()
        .map(|p| p.to_bytes().to_vec())
        .unwrap_or_default();
    let pending = Pending {
        query: Mutex::new(Some(q)),
        request_id: r.request_id,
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
    request_id: u64,
    teacher: String,
    shared: Arc<Shared>,
}

impl Pending {
    fn take(&self) -> Option<Query> {
        self.query.lock().unwrap_or_else(|p| p.into_inner()).take()
    }

    fn answer(&self, reply: Reply) {
        let Some(q) = self.take() else { return };
        let c = &self.shared.counters;
        let m = match reply.result() {
            Ok(sample) => match wire::decode(&sample.payload().to_bytes()) {
                Ok(Message::DemoReply(d)) if d.request_id == self.request_id => {
                    c.answered.fetch_add(1, Ordering::Relaxed);
                    Message::DemoReply(d)
                }
                Ok(Message::Error(e)) => {
                    c.teacher_errors.fetch_add(1, Ordering::Relaxed);
                    Message::Error(e)
                }
                Ok(m) => {
                    let e = format!(
                        "teacher {} answered {} to request {}",
                        self.teacher,
                        exchange::message_name(&m),
                        self.request_id
                    );
                    self.shared.bad_frame("a teacher's answer", &e);
                    exchange::refusal(self.request_id, ErrorCode::Internal, e)
                }
                Err(e) => {
                    self.shared.bad_frame("a teacher's answer", &e);
                    exchange::refusal(
                        self.request_id,
                        ErrorCode::Internal,
                        format!("teacher {}: {e}", self.teacher),
                    )
                }
            },
            Err(e) => exchange::refusal(
                self.request_id,
                ErrorCode::Internal,
                format!(
                    "teacher {}: {}",
                    self.teacher,
                    String::from_utf8_lossy(&e.payload().to_bytes())
                ),
            ),
        };
        demo_reply(&q, &m);
    }
}

impl Drop for Pending {
    fn drop(&mut self) {
        if let Some(q) = self.take() {
            self.shared
                .counters
                .timeouts
                .fetch_add(1, Ordering::Relaxed);
            let ms = self.shared.config.forward_timeout.as_millis();
            let m = exchange::refusal(
                self.request_id,
                ErrorCode::Timeout,
                format!("teacher {} did not answer within {ms} ms", self.teacher),
            );
            self.shared.send(Outgoing::Reply(q, m));
        }
    }
}

/// A batch of a learner's dataset (empty past its end, or for a learner never heard of).
fn dataset_query(s: &Arc<Shared>, q: &Query) {
    s.counters.dataset_queries.fetch_add(1, Ordering::Relaxed);
    let key = q.key_expr().as_str();
    let learner = keys::learner_in(key, "broker/datasets", "");
    let d = match exchange::decode(q.payload()) {
        Ok(Message::DatasetQuery(d)) if Some(d.learner.as_str()) == learner => d,
        Ok(m) => {
            let e = format!(
                "expected a DatasetQuery for the key's learner, got {}",
                exchange::message_name(&m)
            );
            s.bad_frame("a dataset query", &e);
            return exchange::reply(
                q,
                &exchange::refusal(exchange::request_id(&m), ErrorCode::Malformed, e),
            );
        }
        Err(e) => {
            s.bad_frame("a dataset query", &e);
            return exchange::reply(q, &exchange::refusal(0, e.code(), e.to_string()));
        }
    };
    let store = s.store();
    let m = match store.datasets.get(&d.learner) {
        Some(ds) => ProcedureRecords {
            learner: d.learner.clone(),
            setup: ds.setup.clone(),
            records: ds.batch(d.from_seq, d.max_records as usize).to_vec(),
        },
        None => ProcedureRecords {
            learner: d.learner.clone(),
            setup: String::new(),
            records: Vec::new(),
        },
    };
    drop(store);
    exchange::reply(q, &Message::ProcedureRecords(m));
}
