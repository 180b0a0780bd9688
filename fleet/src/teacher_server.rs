//! A teacher process's side of the protocol: it serves in-process teachers (the same ones
//! `sgim run` asks) on the network. Each teacher holds a liveliness token while it serves, so the
//! broker's registry sees it arrive and leave, and answers its info, demo and repertoire
//! queryables. Answers are computed in zenoh's callbacks: a demonstration is a lookup of
//! microseconds.
//!
//! Every demo query is counted as served or refused (a refusal is logged at warn level with its
//! reason). The info and repertoire queryables take no request: a query's payload, whatever it
//! is, is not decoded, and the query is answered and counted (docs/protocol.md).

use crate::error::FleetError;
use crate::exchange::{self, Counters};
use common::teacher::{Teacher, TeacherError};
use common::wire::{keys, DemoReply, ErrorCode, Message, Repertoire, TeacherAnnouncement};
use serde::Serialize;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use zenoh::liveliness::LivelinessToken;
use zenoh::query::Queryable;
use zenoh::{Session, Wait};

/// A teacher's name in the fleet: its setup's name, a dot, its name in the setup
/// (`simulation.ActionTeacher0`), since the teachers of different setups share names but
/// demonstrate for different arms.
pub fn fleet_name(setup: &str, teacher: &str) -> String {
    format!("{setup}.{teacher}")
}

/// The error code that tells a requester why a teacher refused.
pub fn error_code(e: &TeacherError) -> ErrorCode {
    match e {
        TeacherError::NotMyDomain { .. } => ErrorCode::NotMyDomain,
        TeacherError::GoalSize { .. } => ErrorCode::Dimensions,
        TeacherError::NotFinite => ErrorCode::NotFinite,
        TeacherError::Unavailable { .. } => ErrorCode::Internal,
    }
}

/// What a teacher server answered, over all its teachers.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct ServerCounts {
    /// Demo queries answered with a demonstration.
    pub served: u64,
    /// Demo queries refused with an Error reply: bad frames (malformed, another version, wrong
    /// dimensions, NaN...), other messages, and requests the teacher cannot answer.
    pub refused: u64,
    /// Info queries answered (their payloads are ignored).
    pub info_queries: u64,
    /// Repertoire queries answered (their payloads are ignored).
    pub repertoire_queries: u64,
}

/// Teachers being served; dropping it withdraws them.
pub struct TeacherServer {
    names: Vec<String>,
    counters: Arc<Counters>,
    info_queries: Arc<AtomicU64>,
    repertoire_queries: Arc<AtomicU64>,
    // Held: dropping a token or a queryable undeclares it.
    _tokens: Vec<LivelinessToken>,
    _queryables: Vec<Queryable<()>>,
}

impl TeacherServer {
    /// Serves `teachers` of setup `setup` on `session`, each under its fleet name
    /// ([`fleet_name`]). Each is announced only once its queryables are declared, so that the
    /// broker never routes to a teacher that cannot answer yet.
    pub fn start(
        session: &Session,
        setup: &str,
        teachers: &[Arc<dyn Teacher>],
    ) -> Result<TeacherServer, FleetError> {
        let counters = Arc::new(Counters::default());
        let info_queries = Arc::new(AtomicU64::new(0));
        let repertoire_queries = Arc::new(AtomicU64::new(0));
        let mut queryables = Vec::new();
        let mut tokens = Vec::new();
        let mut names = Vec::new();
        for t in teachers {
            let name = fleet_name(setup, &t.info().name);
            keys::check_name(&name)?;
            names.push(name.clone());
            let mut info = t.info().clone();
            info.name = name.clone();
            let announcement = Message::TeacherAnnouncement(TeacherAnnouncement::from_info(&info));
            let key = keys::teacher_info(&name)?;
            let n = info_queries.clone();
            queryables.push(
                session
                    .declare_queryable(&key)
                    .callback(move |q| {
                        n.fetch_add(1, Ordering::Relaxed);
                        exchange::reply(&q, &announcement)
                    })
                    .wait()
                    .map_err(|e| FleetError::zenoh(format!("queryable {key}"), e))?,
            );

            let key = keys::teacher_demo(&name)?;
            let (teacher, c, n) = (t.clone(), counters.clone(), name.clone());
            queryables.push(
                session
                    .declare_queryable(&key)
                    .callback(move |q| {
                        let answer =
                            answer(teacher.as_ref(), &n, exchange::decode(q.payload()), &c);
                        exchange::reply(&q, &answer);
                    })
                    .wait()
                    .map_err(|e| FleetError::zenoh(format!("queryable {key}"), e))?,
            );

            let key = keys::teacher_repertoire(&name)?;
            let repertoire = Message::Repertoire(Repertoire {
                teacher: name.clone(),
                demos: t
                    .repertoire()
                    .iter()
                    .map(|d| DemoReply::from_demo(0, &name, d))
                    .collect(),
            });
            let n = repertoire_queries.clone();
            queryables.push(
                session
                    .declare_queryable(&key)
                    .callback(move |q| {
                        n.fetch_add(1, Ordering::Relaxed);
                        exchange::reply(&q, &repertoire)
                    })
                    .wait()
                    .map_err(|e| FleetError::zenoh(format!("queryable {key}"), e))?,
            );

            let key = keys::teacher_token(&name)?;
            tokens.push(
                session
                    .liveliness()
                    .declare_token(&key)
                    .wait()
                    .map_err(|e| FleetError::zenoh(format!("liveliness token {key}"), e))?,
            );
        }
        Ok(TeacherServer {
            names,
            counters,
            info_queries,
            repertoire_queries,
            _tokens: tokens,
            _queryables: queryables,
        })
    }

    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// (demonstrations served, requests refused) so far.
    pub fn counts(&self) -> (u64, u64) {
        self.counters.get()
    }

    /// Every count so far.
    pub fn all_counts(&self) -> ServerCounts {
        let (served, refused) = self.counters.get();
        ServerCounts {
            served,
            refused,
            info_queries: self.info_queries.load(Ordering::Relaxed),
            repertoire_queries: self.repertoire_queries.load(Ordering::Relaxed),
        }
    }
}

/// A teacher's answer to one demo frame.
fn answer(
    teacher: &dyn Teacher,
    name: &str,
    frame: Result<Message, common::wire::WireError>,
    c: &Counters,
) -> Message {
    let r = match frame {
        Ok(Message::DemoRequest(r)) => r,
        Ok(other) => {
            let e = format!(
                "expected a DemoRequest, got {}",
                exchange::message_name(&other)
            );
            c.refuse("a demo query", &e);
            return exchange::refusal(exchange::request_id(&other), ErrorCode::Malformed, e);
        }
        Err(e) => {
            c.refuse("a demo query", &e);
            return exchange::refusal(0, e.code(), e.to_string());
        }
    };
    match teacher.demonstrate(r.space, &r.goal) {
        Ok(demo) => {
            c.serve();
            Message::DemoReply(DemoReply::from_demo(r.request_id, name, &demo))
        }
        Err(e) => {
            c.refuse("a demo request", &e);
            exchange::refusal(r.request_id, error_code(&e), e.to_string())
        }
    }
}
