//! A teacher reached through the broker: what a fleet learner's mimicry strategies ask. It
//! implements the same [`Teacher`] trait as the in-process teachers, so the learner does not know
//! the difference; a request that fails (no broker, no live teacher, a timeout, an answer that
//! does not fit this robot) is a [`TeacherError::Unavailable`], after which the learner explores
//! alone and credits the teacher no interest.

use crate::exchange;
use common::outcome::Bounds;
use common::teacher::{check_request, Demo, Teacher, TeacherError, TeacherInfo};
use common::wire::{keys, DemoRequest, Message};
use common::{Space, World};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Session;

/// How long an agent waits for each kind of answer (docs/protocol.md, "Timeouts").
#[derive(Debug, Clone, Copy)]
pub struct Timeouts {
    pub demo: Duration,
    /// How long the learner polls for a demonstration before it sleeps on it (its core stays
    /// its own: see `exchange::first_reply`); zero: it sleeps at once.
    pub demo_spin: Duration,
    pub dataset: Duration,
    pub repertoire: Duration,
}

/// The default of [`Timeouts::demo_spin`]: longer than nearly every answer on a loopback or
/// LAN fleet (a median of 0.3 to 0.6 ms, a p99 of 1 to 2 ms), short against the 200 ms timeout.
pub const DEMO_SPIN: Duration = Duration::from_millis(5);

impl Default for Timeouts {
    fn default() -> Self {
        Timeouts {
            demo: Duration::from_millis(200),
            demo_spin: DEMO_SPIN,
            dataset: Duration::from_secs(2),
            repertoire: Duration::from_secs(2),
        }
    }
}

/// A teacher's failed requests are logged at most once per this interval (the first at once,
/// then one line with the number left unsaid): a teacher that answers garbage at every request
/// must not flood the log, nor go unnoticed.
pub const COMPLAIN_EVERY: Duration = Duration::from_secs(10);

/// How far (normalised) a demonstration's outcome or subgoal may lie beyond its space's bounds
/// (docs/protocol.md, "Outcome spaces") before it is refused: rounding only.
const RANGE_SLACK: f64 = 1e-9;

/// The failed requests of one teacher since its last warning.
#[derive(Debug, Default)]
struct Complaints {
    last: Option<Instant>,
    unsaid: u64,
    /// Failed requests since its last answer: its next answer says it is back.
    since_answer: u64,
}

/// What a learner's remote requests did, over all its remote teachers.
#[derive(Debug, Default)]
pub struct RequestStats {
    counts: Mutex<RequestCounts>,
}

/// The counts of [`RequestStats`] at one moment: summary.json's `fleet.requests`.
#[derive(Debug, Default, Clone, serde::Serialize)]
pub struct RequestCounts {
    pub requests: u64,
    pub answered: u64,
    pub failed: u64,
    /// The failed requests by why: `no_reply` (nothing within the timeout), `bad_answer` (an
    /// answer that does not fit the request or this robot), `bad_frame` (one that does not
    /// decode), `transport` (zenoh could not send), `zenoh_error` (an error reply of zenoh's),
    /// or the code of the `Error` the broker or teacher answered (`NoTeacher`, `Timeout`...).
    pub failures: std::collections::BTreeMap<String, u64>,
    /// Wall time of every request, answered or not (microseconds).
    pub max_us: u64,
    pub total_us: u64,
}

impl RequestStats {
    fn note(&self, failure: Option<&str>, us: u64) {
        let mut s = self.counts.lock().unwrap_or_else(|p| p.into_inner());
        s.requests += 1;
        match failure {
            None => s.answered += 1,
            Some(why) => {
                s.failed += 1;
                *s.failures.entry(why.to_string()).or_default() += 1;
            }
        }
        s.max_us = s.max_us.max(us);
        s.total_us += us;
    }

    pub fn snapshot(&self) -> RequestCounts {
        self.counts
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }
}

/// One teacher of the fleet, asked by name through the broker.
pub struct RemoteTeacher {
    info: TeacherInfo,
    /// Its name in the fleet (what the broker routes by).
    fleet_name: String,
    /// The ordinary session (repertoires: large frames).
    session: Session,
    /// The session of demonstration requests (low-latency: small frames only).
    requests: Session,
    learner: String,
    /// The learner's spaces and their bounds, which answers must fit.
    spaces: Vec<(Space, Bounds)>,
    primitive_dim: usize,
    timeouts: Timeouts,
    next_id: AtomicU64,
    stats: Arc<RequestStats>,
    complaints: Mutex<Complaints>,
    /// Declared once on the broker's demo key; `None` if it could not be (asked plainly then).
    querier: Option<zenoh::query::Querier<'static>>,
}

impl RemoteTeacher {
    /// `info` is what the learner's setup says of the teacher, `fleet_name` its name in the
    /// fleet; answers are checked against `world` (its spaces and its primitives' size).
    /// Demonstrations are asked on `requests` (a low-latency session,
    /// [`crate::session::open_low_latency`], or `session` itself), the repertoire on `session`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        info: TeacherInfo,
        fleet_name: String,
        session: Session,
        requests: Session,
        learner: &str,
        world: &World,
        timeouts: Timeouts,
        stats: Arc<RequestStats>,
    ) -> RemoteTeacher {
        let querier = exchange::querier(&requests, keys::broker_demo(), timeouts.demo)
            .map_err(|e| tracing::warn!("{e}"))
            .ok();
        RemoteTeacher {
            querier,
            info,
            fleet_name,
            session,
            requests,
            learner: learner.to_string(),
            spaces: world
                .spaces()
                .iter()
                .map(|s| (*s, world.bounds(*s)))
                .collect(),
            primitive_dim: world.primitive_dim(),
            timeouts,
            next_id: AtomicU64::new(1),
            stats,
            complaints: Mutex::default(),
        }
    }

    fn unavailable(&self, reason: impl Into<String>) -> TeacherError {
        TeacherError::Unavailable {
            teacher: self.info.name.clone(),
            reason: reason.into(),
        }
    }

    /// A demo that this learner's world can carry out, whose outcome and subgoals lie within
    /// their spaces' ranges.
    fn fits(&self, d: &Demo) -> Result<(), String> {
        let within = |what: &str, s: Space, x: &[f64]| -> Result<(), String> {
            let Some((_, b)) = self.spaces.iter().find(|(t, _)| *t == s) else {
                return Err(format!("{what} in {s}, which this setup lacks"));
            };
            if x.len() != s.dims() {
                return Err(format!(
                    "{what} in {s} of {} values, not {}",
                    x.len(),
                    s.dims()
                ));
            }
            if !b.contains(x, RANGE_SLACK) {
                return Err(format!(
                    "{what} {x:?} outside {s}'s range {:?}..{:?}",
                    &b.low[..s.dims()],
                    &b.high[..s.dims()]
                ));
            }
            Ok(())
        };
        within("an outcome", d.space(), d.outcome())?;
        match d {
            Demo::Action { action, .. } if action.dim() != self.primitive_dim => Err(format!(
                "primitives of {} parameters, this robot's have {}",
                action.dim(),
                self.primitive_dim
            )),
            Demo::Procedure { procedure, .. } => {
                for (s, g) in procedure.spaces.iter().zip(&procedure.subgoals) {
                    within("a subgoal", *s, g)?;
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }

    /// Logs a failed request: at once the first time, then at most every [`COMPLAIN_EVERY`].
    fn complain(&self, e: &TeacherError) {
        let mut c = self.complaints.lock().unwrap_or_else(|p| p.into_inner());
        c.since_answer += 1;
        if c.last.is_some_and(|t| t.elapsed() < COMPLAIN_EVERY) {
            c.unsaid += 1;
            return;
        }
        match std::mem::take(&mut c.unsaid) {
            0 => tracing::warn!("{e}"),
            n => tracing::warn!(
                "{e} (and {n} more failed requests to it in the last {} s)",
                COMPLAIN_EVERY.as_secs()
            ),
        }
        c.last = Some(Instant::now());
    }

    /// An answer: after failed requests, says that the teacher answers again.
    fn answered(&self) {
        let mut c = self.complaints.lock().unwrap_or_else(|p| p.into_inner());
        if c.since_answer > 0 {
            tracing::info!(
                "teacher {} answers again, after {} failed requests",
                self.info.name,
                c.since_answer
            );
            *c = Complaints::default();
        }
    }

    /// A request's failure: its kind (for [`RequestCounts::failures`]) and the error.
    fn failure(&self, kind: &str, reason: impl Into<String>) -> (String, TeacherError) {
        (kind.to_string(), self.unavailable(reason))
    }

    fn ask(&self, space: Space, goal: &[f64]) -> Result<Demo, (String, TeacherError)> {
        let request_id = self.next_id.fetch_add(1, Ordering::Relaxed);
        let m = Message::DemoRequest(DemoRequest {
            request_id,
            learner: self.learner.clone(),
            space,
            goal: goal.to_vec(),
            kind: Some(self.info.kind),
            teacher: Some(self.fleet_name.clone()),
        });
        let t = &self.timeouts;
        let reply = match &self.querier {
            Some(q) => exchange::ask_querier(q, &m, t.demo, t.demo_spin),
            None => exchange::ask_polling(
                &self.requests,
                &keys::broker_demo(),
                &m,
                t.demo,
                t.demo_spin,
            ),
        }
        .map_err(|e| {
            let kind = match &e {
                crate::FleetError::Refused { what, .. } if what == "nothing" => "no_reply",
                crate::FleetError::Refused { .. } => "zenoh_error",
                crate::FleetError::Wire(_) => "bad_frame",
                _ => "transport",
            };
            self.failure(kind, e.to_string())
        })?;
        match reply {
            Message::DemoReply(r) if r.request_id == request_id && r.space == space => {
                let d = r
                    .to_demo()
                    .map_err(|e| self.failure("bad_answer", e.to_string()))?;
                self.fits(&d).map_err(|e| self.failure("bad_answer", e))?;
                Ok(d)
            }
            Message::Error(e) => Err(self.failure(
                &format!("{:?}", e.code),
                format!("{:?}: {}", e.code, e.message),
            )),
            other => Err(self.failure(
                "bad_answer",
                format!(
                    "answered {} (request {request_id} for {space})",
                    exchange::message_name(&other)
                ),
            )),
        }
    }
}

impl Teacher for RemoteTeacher {
    fn info(&self) -> &TeacherInfo {
        &self.info
    }

    fn demonstrate(&self, space: Space, goal: &[f64]) -> Result<Demo, TeacherError> {
        check_request(&self.info, space, goal)?;
        let t = Instant::now();
        let r = self.ask(space, goal);
        let us = t.elapsed().as_micros().min(u64::MAX as u128) as u64;
        self.stats
            .note(r.as_ref().err().map(|(kind, _)| kind.as_str()), us);
        match r {
            Ok(d) => {
                self.answered();
                Ok(d)
            }
            Err((_, e)) => {
                self.complain(&e);
                Err(e)
            }
        }
    }

    /// Asked of the teacher directly (the Teachers baseline preloads it at start); empty, with a
    /// warning, when the teacher does not answer.
    fn repertoire(&self) -> Vec<Demo> {
        let fetch = || -> Result<Vec<Demo>, String> {
            let key = keys::teacher_repertoire(&self.fleet_name).map_err(|e| e.to_string())?;
            match exchange::ask(
                &self.session,
                &key,
                &Message::Repertoire(common::wire::Repertoire {
                    teacher: self.info.name.clone(),
                    demos: Vec::new(),
                }),
                self.timeouts.repertoire,
            )
            .map_err(|e| e.to_string())?
            {
                Message::Repertoire(r) => r
                    .demos
                    .iter()
                    .map(|d| {
                        let d = d.to_demo().map_err(|e| e.to_string())?;
                        self.fits(&d)?;
                        Ok(d)
                    })
                    .collect(),
                other => Err(format!("answered {}", exchange::message_name(&other))),
            }
        };
        fetch().unwrap_or_else(|e| {
            tracing::warn!("repertoire of teacher {}: {e}", self.info.name);
            Vec::new()
        })
    }
}
