//! The teacher registry: who teaches which outcome spaces, kept from zenoh liveliness. A teacher
//! that declares its token is asked for its announcement (again, a bounded number of times, if
//! it has not answered: the broker's `ask_announcement`) and routable as soon as it answers
//! (milliseconds on loopback); one whose token goes (its process died, its session closed, or
//! its lease ran out) is dropped at once.

use common::teacher::TeacherKind;
use common::wire::{keys, DemoRequest, ErrorCode, TeacherAnnouncement};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

#[derive(Debug, Default)]
pub struct Registry {
    /// Live teachers by name; `None` until the announcement has come.
    teachers: Mutex<BTreeMap<String, Option<TeacherAnnouncement>>>,
    next: AtomicUsize,
}

/// The teacher's name in a liveliness token's key, `sgim/teachers/NAME`.
pub fn name_of_token(key: &str) -> Option<&str> {
    let prefix = format!("{}/teachers/", keys::ROOT);
    key.strip_prefix(&prefix)
        .filter(|n| keys::check_name(n).is_ok())
}

impl Registry {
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
    /// (and kind, if given).
    pub fn route(&self, r: &DemoRequest) -> Result<String, (ErrorCode, String)> {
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
            .collect();
        if experts.is_empty() {
            return Err((
                ErrorCode::NoTeacher,
                format!("no live teacher of {} ({:?})", r.space, r.kind),
            ));
        }
        let i = self.next.fetch_add(1, Ordering::Relaxed) % experts.len();
        Ok(experts[i].clone())
    }
}
