//! The counters a learner keeps for its run's summary: teacher requests, refusals and failures,
//! the transferred dataset's size, the actions its robot driver cancelled.

use std::collections::BTreeMap;

/// Counters a run reports.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LearnerStats {
    pub teacher_requests: BTreeMap<String, usize>,
    /// Requests outside the teacher's domain, which it refused (not failures).
    pub teacher_refusals: BTreeMap<String, usize>,
    /// Requests that got no demonstration for another reason (unreachable, a bad answer).
    pub teacher_failures: BTreeMap<String, usize>,
    pub transferred_procedures: usize,
    /// Actions the driver cancelled, by kind of error ("refused", "timeout").
    pub driver_failures: BTreeMap<String, usize>,
}
