//! The fleet broker (`sgim broker`): the teacher registry ([`registry`]), the router of
//! demonstration requests (`router`), the dataset store ([`store`]) with its batch and live
//! queries, and the live-transfer teacher ([`live`]). Every key it serves is in
//! `common::wire::keys`; docs/protocol.md says what each carries.
//!
//! Everything runs in zenoh's callbacks, none of which waits: a forwarded request is a get whose
//! reply callback answers the learner, and whose end without a reply (the teacher's timeout)
//! answers `Error Timeout`. [`Broker::start`] declares one callback per key, each a function of
//! this file (or of `router`), all sharing one `state::Shared`.

mod config;
pub mod live;
pub mod registry;
mod router;
mod state;
pub mod store;

pub use config::BrokerConfig;
use config::FIRST_RETRY;

use common::wire::{self, keys, DatasetAck, ErrorCode, Message, ProcedureRecords, TeacherList};
use fleet::exchange;
use registry::Registry;
use serde::Serialize;
use state::{Counters, Outgoing, Shared};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use store::{Appended, Store, StoreError};
use thiserror::Error;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Subscriber;
use zenoh::qos::CongestionControl;
use zenoh::query::{Query, Queryable, Reply};
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Session, Wait};

#[derive(Debug, Error)]
pub enum BrokerError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("zenoh: {what}: {message}")]
    Zenoh { what: String, message: String },
}

impl BrokerError {
    /// `what` could not be set up at start (a zenoh declaration, or the output thread).
    fn zenoh(what: &str, e: impl std::fmt::Display) -> BrokerError {
        BrokerError::Zenoh {
            what: what.to_string(),
            message: e.to_string(),
        }
    }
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
    /// Requests that named no teacher, sent on to another expert after one failed them.
    pub failovers: u64,
    pub no_teacher: u64,
    pub live_answered: u64,
    pub dataset_queries: u64,
    /// Frames refused (malformed, another version, wrong dimensions, NaN...), on every key.
    pub bad_frames: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct DatasetStats {
    pub setup: String,
    /// The run whose records these are.
    pub run: String,
    pub records: usize,
    #[serde(flatten)]
    pub totals: Appended,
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
            .spawn(move || send_outgoing(&s2, out_rx))
            .map_err(|e| BrokerError::zenoh("starting the output thread", e))?;
        let registry = Registry::new(config.bench);
        let shared = Arc::new(Shared {
            session: session.clone(),
            config,
            out: Mutex::new(out),
            registry,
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
                .callback(move |sample| teacher_token(&s, &sample))
                .wait()
                .map_err(|e| BrokerError::zenoh("liveliness subscriber", e))?,
        );

        let s = shared.clone();
        queryables.push(
            session
                .declare_queryable(keys::broker_demo())
                .callback(move |q| router::route(&s, q))
                .wait()
                .map_err(|e| BrokerError::zenoh("demo queryable", e))?,
        );

        let s = shared.clone();
        queryables.push(
            session
                .declare_queryable(keys::broker_teachers())
                .callback(move |q| teachers_query(&s, &q))
                .wait()
                .map_err(|e| BrokerError::zenoh("teachers queryable", e))?,
        );

        let s = shared.clone();
        subscribers.push(
            session
                .declare_subscriber(keys::all_dataset_records())
                .callback(move |sample| dataset_records(&s, &sample))
                .wait()
                .map_err(|e| BrokerError::zenoh("records subscriber", e))?,
        );

        let s = shared.clone();
        queryables.push(
            session
                .declare_queryable(keys::all_dataset_queries())
                .callback(move |q| dataset_query(&s, &q))
                .wait()
                .map_err(|e| BrokerError::zenoh("dataset queryable", e))?,
        );

        // Readiness for whoever waits on the broker: declared last.
        let token = session
            .liveliness()
            .declare_token(format!("{}/broker", keys::ROOT))
            .wait()
            .map_err(|e| BrokerError::zenoh("liveliness token", e))?;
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
                            run: d.run.clone(),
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
            failovers: get(&c.failovers),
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

/// The output thread: what must not be sent from inside zenoh's callbacks (`Shared::out`).
fn send_outgoing(session: &Session, queue: mpsc::Receiver<Outgoing>) {
    for o in queue {
        match o {
            Outgoing::Reply(q, m) => router::demo_reply(&q, &m),
            Outgoing::Forward(f) => router::forward(f),
            Outgoing::Put(key, m) => {
                let sent = wire::encode(&m).map_err(|e| e.to_string()).and_then(|f| {
                    session
                        .put(&key, f)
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
}

/// A teacher's liveliness token came or went: the registry follows the teachers from these alone.
fn teacher_token(s: &Arc<Shared>, sample: &Sample) {
    let Some(name) = registry::name_of_token(sample.key_expr().as_str()) else {
        return;
    };
    match sample.kind() {
        SampleKind::Put => {
            s.registry.arrived(name);
            ask_announcement(s, name, 1);
        }
        SampleKind::Delete => s.registry.left(name),
    }
}

/// Asks a new teacher who it is (try number `attempt`); the registry routes to it once it has
/// answered. A query that ends without its announcement (no queryable yet: a teacher may declare
/// its token first; an error; a timeout) is asked again after a wait that doubles, up to
/// `info_tries` times, each failure logged; then the broker says it gives up on the teacher.
fn ask_announcement(s: &Arc<Shared>, name: &str, attempt: u32) {
    let Ok(key) = keys::teacher_info(name) else {
        return;
    };
    let asking = Asking {
        shared: s.clone(),
        name: name.to_string(),
        attempt,
        why: Mutex::new("no reply".into()),
    };
    let r = s
        .session
        .get(&key)
        .timeout(s.config.info_timeout)
        .callback(move |reply: Reply| {
            let (s2, name2) = (&asking.shared, &asking.name);
            let why = match reply.result() {
                Ok(sample) => match wire::decode(&sample.payload().to_bytes()) {
                    Ok(Message::TeacherAnnouncement(a)) => {
                        s2.registry.announced(name2, a);
                        return;
                    }
                    Ok(m) => {
                        let m = exchange::message_name(&m);
                        s2.bad_frame(&format!("teacher {name2}'s announcement"), &m);
                        format!("it answered {m}")
                    }
                    Err(e) => {
                        s2.bad_frame(&format!("teacher {name2}'s announcement"), &e);
                        e.to_string()
                    }
                },
                Err(e) => String::from_utf8_lossy(&e.payload().to_bytes()).into_owned(),
            };
            *asking.why.lock().unwrap_or_else(|p| p.into_inner()) = why;
        })
        .wait();
    if let Err(e) = r {
        tracing::warn!("asking teacher {name} for its announcement: {e}");
    }
}

/// One announcement query, alive until zenoh ends it: then, if the teacher is still live and
/// unannounced, the next try.
struct Asking {
    shared: Arc<Shared>,
    name: String,
    attempt: u32,
    /// What the last reply was, if it was not the announcement.
    why: Mutex<String>,
}

impl Drop for Asking {
    fn drop(&mut self) {
        let s = &self.shared;
        if !s.registry.awaiting(&self.name) {
            return;
        }
        let why = self.why.lock().unwrap_or_else(|p| p.into_inner()).clone();
        let tries = s.config.info_tries;
        if self.attempt >= tries {
            tracing::warn!(
                "teacher {}: no announcement after {tries} tries ({why}): not routed until its \
                 token is declared again",
                self.name
            );
            return;
        }
        let wait = FIRST_RETRY * 2u32.saturating_pow(self.attempt - 1);
        tracing::info!(
            "teacher {}: no announcement yet ({why}, try {} of {tries}): asking again in {} ms",
            self.name,
            self.attempt,
            wait.as_millis()
        );
        let (s, name, next) = (s.clone(), self.name.clone(), self.attempt + 1);
        // Not from zenoh's callback thread, which must not sleep.
        std::thread::spawn(move || {
            std::thread::sleep(wait);
            if s.registry.awaiting(&name) {
                ask_announcement(&s, &name, next);
            }
        });
    }
}

/// The teachers the broker routes to now: what `sgim fleet` waits on before it starts agents.
fn teachers_query(s: &Shared, q: &Query) {
    let list = TeacherList {
        teachers: s.registry.live(),
    };
    exchange::reply(q, &Message::TeacherList(list));
}

/// A learner's new records, stored (fsynced), then acknowledged: it knows what to resend.
fn dataset_records(s: &Shared, sample: &Sample) {
    let key = sample.key_expr().as_str();
    let learner = keys::learner_in(key, "datasets", "records");
    match exchange::decode(Some(sample.payload())) {
        Ok(Message::ProcedureRecords(b)) if Some(b.learner.as_str()) == learner => {
            let learner = b.learner.clone();
            let mut store = s.store();
            let (gap, refused) = match store.append(b) {
                Ok(a) => (a.refused > 0, String::new()),
                // Nothing of the batch stored: the learner is told why, and stops.
                Err(StoreError::Conflict { message, .. }) => {
                    tracing::error!("dataset {learner}: refused: {message}");
                    (false, message)
                }
                Err(e) => {
                    tracing::error!("dataset {learner}: {e}");
                    return;
                }
            };
            let next_seq = store
                .datasets
                .get(&learner)
                .map_or(0, |d| d.records.len() as u64);
            drop(store);
            if let Ok(key) = keys::dataset_ack(&learner) {
                let ack = DatasetAck {
                    learner,
                    next_seq,
                    gap,
                    refused,
                };
                s.send(Outgoing::Put(key, Message::DatasetAck(ack)));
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
            run: ds.run.clone(),
            records: ds.batch(d.from_seq, d.max_records as usize).to_vec(),
        },
        None => ProcedureRecords {
            learner: d.learner.clone(),
            setup: String::new(),
            run: String::new(),
            records: Vec::new(),
        },
    };
    drop(store);
    exchange::reply(q, &Message::ProcedureRecords(m));
}
