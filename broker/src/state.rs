//! What every callback of a broker shares: its session, its configuration, the registry, the
//! store, the counters of its summary, and the queue of what goes out from its own thread.

use crate::config::BrokerConfig;
use crate::registry::Registry;
use crate::store::Store;
use common::wire::Message;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use zenoh::query::Query;
use zenoh::Session;

#[derive(Debug, Default)]
pub(crate) struct Counters {
    pub requests: AtomicU64,
    pub answered: AtomicU64,
    pub teacher_errors: AtomicU64,
    pub timeouts: AtomicU64,
    pub failovers: AtomicU64,
    pub no_teacher: AtomicU64,
    pub live_answered: AtomicU64,
    pub dataset_queries: AtomicU64,
    pub bad_frames: AtomicU64,
}

pub(crate) struct Shared {
    pub session: Session,
    pub config: BrokerConfig,
    /// Timeout replies and acknowledgements go out from their own thread: a timeout reply is
    /// made when zenoh drops a finished get's callback, with its own locks held, and replying
    /// from there deadlocks the session; acknowledgements follow fsyncs, off zenoh's threads.
    pub out: Mutex<mpsc::Sender<Outgoing>>,
    pub registry: Registry,
    pub store: Mutex<Store>,
    pub counters: Counters,
    /// One querier per teacher's demo key, declared at its first request.
    pub queriers: Mutex<BTreeMap<String, Arc<zenoh::query::Querier<'static>>>>,
}

pub(crate) enum Outgoing {
    Reply(Query, Message),
    Put(String, Message),
    /// A request sent on to another expert after one failed it.
    Forward(crate::router::Forward),
}

impl Shared {
    pub fn send(&self, o: Outgoing) {
        let out = self.out.lock().unwrap_or_else(|p| p.into_inner());
        let _ = out.send(o);
    }

    pub fn store(&self) -> std::sync::MutexGuard<'_, Store> {
        self.store.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub fn bad_frame(&self, what: &str, e: &dyn std::fmt::Display) {
        self.counters.bad_frames.fetch_add(1, Ordering::Relaxed);
        tracing::warn!("refused {what}: {e}");
    }
}
