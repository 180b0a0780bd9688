//! The teacher registry: who teaches which outcome spaces, kept from zenoh liveliness. A teacher
//! that declares its token is asked for its announcement (again, a bounded number of times, if
//! it has not answered: the broker's `ask_announcement`) and routable as soon as it answers
//! (milliseconds on loopback); one whose token goes (its process died, its session closed, or
//! its lease ran out) is dropped at once.
//!
//! A request that names no teacher goes round robin over the live experts of its space; a
//! teacher that fails [`Bench::after`] requests in a row (a bad answer, an error of its own, no
//! answer in time) is benched: left out of the round robin for [`Bench::time`], unless no other
//! expert is live. After that it is routed again, and its first answer puts it back for good
//! (one more failure benches it again at once).

use common::teacher::TeacherKind;
use common::wire::{keys, DemoRequest, ErrorCode, TeacherAnnouncement};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// When a failing teacher is left out of the round robin (`sgim broker --bench-after`,
/// `--bench-ms`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Bench {
    /// Failed requests in a row that bench a teacher.
    pub after: u32,
    /// How long it stays benched.
    pub time: Duration,
}

impl Default for Bench {
    fn default() -> Self {
        Bench {
            after: 3,
            time: Duration::from_secs(5),
        }
    }
}

/// How a teacher's requests have gone lately.
#[derive(Debug, Default)]
struct Health {
    failures_in_a_row: u32,
    benched_until: Option<Instant>,
}

#[derive(Debug, Default)]
pub struct Registry {
    /// Live teachers by name; `None` until the announcement has come.
    teachers: Mutex<BTreeMap<String, Option<TeacherAnnouncement>>>,
    health: Mutex<BTreeMap<String, Health>>,
    bench: Bench,
    next: AtomicUsize,
}

/// The teacher's name in a liveliness token's key, `sgim/teachers/NAME`.
pub fn name_of_token(key: &str) -> Option<&str> {
    let prefix = format!("{}/teachers/", keys::ROOT);
    key.strip_prefix(&prefix)
        .filter(|n| keys::check_name(n).is_ok())
}

impl Registry {
    pub fn new(bench: Bench) -> Registry {
        Registry {
            bench,
            ..Registry::default()
        }
    }

    fn health(&self) -> std::sync::MutexGuard<'_, BTreeMap<String, Health>> {
        self.health.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Whether the teacher is benched now.
    fn benched(&self, name: &str, now: Instant) -> bool {
        self.health()
            .get(name)
            .and_then(|h| h.benched_until)
            .is_some_and(|t| now < t)
    }

    /// How a forwarded request went: an answer puts the teacher back in the round robin, a
    /// failure counts toward benching it.
    pub fn report(&self, name: &str, answered: bool) {
        let mut all = self.health();
        let h = all.entry(name.to_string()).or_default();
        if answered {
            if h.benched_until.take().is_some() {
                tracing::info!("teacher {name} answers again: back in the round robin");
            }
            h.failures_in_a_row = 0;
            return;
        }
        h.failures_in_a_row += 1;
        let now = Instant::now();
        let due = h.benched_until.is_none_or(|t| now >= t);
        if h.failures_in_a_row >= self.bench.after && due {
            h.benched_until = Some(now + self.bench.time);
            tracing::warn!(
                "teacher {name} failed {} requests in a row: left out of the round robin for {} ms \
                 (unless no other expert is live), then tried again",
                h.failures_in_a_row,
                self.bench.time.as_millis()
            );
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, BTreeMap<String, Option<TeacherAnnouncement>>> {
        self.teachers.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A token appeared: the teacher is not routed until its announcement comes.
    pub fn arrived(&self, name: &str) {
        self.lock().entry(name.to_string()).or_insert(None);
        tracing::info!("teacher {name}'s token appeared: asking for its announcement");
    }

    /// Whether the teacher's token is there and its announcement has not come (what an
    /// announcement query retries on).
    pub fn awaiting(&self, name: &str) -> bool {
        matches!(self.lock().get(name), Some(None))
    }

    /// A token went.
    pub fn left(&self, name: &str) {
        self.lock().remove(name);
        self.health().remove(name);
        tracing::info!("teacher {name} left");
    }

    /// Its announcement arrived (ignored if the teacher left meanwhile, or names another).
    pub fn announced(&self, name: &str, a: TeacherAnnouncement) {
        if a.name != name {
            tracing::warn!("teacher {name} announced itself as {}: ignored", a.name);
            return;
        }
        if let Some(e) = self.lock().get_mut(name) {
            if e.is_none() {
                tracing::info!(
                    "teacher {name} is live: {:?} teacher of {:?}",
                    a.kind,
                    a.domains
                );
            }
            *e = Some(a);
        }
    }

    /// The routable teachers, in name order.
    pub fn live(&self) -> Vec<TeacherAnnouncement> {
        self.lock().values().flatten().cloned().collect()
    }

    /// The teacher a request goes to: the named one, or in turn each live expert of its space
    /// (and kind, if given) but those in `tried` (they failed this request already), the benched
    /// ones only when every other has been tried or is benched too.
    pub fn route(&self, r: &DemoRequest, tried: &[String]) -> Result<String, (ErrorCode, String)> {
        let teachers = self.lock();
        let kind_ok = |k: TeacherKind| r.kind.is_none_or(|want| want == k);
        if let Some(name) = &r.teacher {
            return match teachers.get(name) {
                Some(Some(a)) if !kind_ok(a.kind) => Err((
                    ErrorCode::NoTeacher,
                    format!("teacher {name} is an {:?} teacher", a.kind),
                )),
                Some(Some(a)) if !a.domains.contains(&r.space) => Err((
                    ErrorCode::NotMyDomain,
                    format!("teacher {name} does not teach {}", r.space),
                )),
                Some(Some(_)) => Ok(name.clone()),
                _ => Err((ErrorCode::NoTeacher, format!("teacher {name} is not live"))),
            };
        }
        let experts: Vec<&String> = teachers
            .iter()
            .filter_map(|(n, a)| a.as_ref().map(|a| (n, a)))
            .filter(|(_, a)| kind_ok(a.kind) && a.domains.contains(&r.space))
            .map(|(n, _)| n)
            .filter(|n| !tried.contains(n))
            .collect();
        if experts.is_empty() {
            return Err((
                ErrorCode::NoTeacher,
                format!("no live teacher of {} ({:?})", r.space, r.kind),
            ));
        }
        let now = Instant::now();
        let fit: Vec<&String> = experts
            .iter()
            .copied()
            .filter(|n| !self.benched(n, now))
            .collect();
        let choice = if fit.is_empty() { &experts } else { &fit };
        let i = self.next.fetch_add(1, Ordering::Relaxed) % choice.len();
        Ok(choice[i].clone())
    }
}
