//! The teacher wrapper that lets the record see every demonstration request without the learner
//! knowing of it.

use common::teacher::{Demo, Teacher, TeacherError, TeacherInfo};
use common::Space;
use std::sync::{Arc, Mutex};

/// One demonstration request and its answer, kept until the episode that made it is recorded.
#[derive(Debug, Clone)]
pub(super) struct AnsweredRequest {
    pub teacher: String,
    pub space: Space,
    pub goal: Vec<f64>,
    pub answer: Result<Demo, String>,
}

/// The requests answered since the last recorded episode, shared by the run's wrapped teachers
/// and the recorder.
pub(super) type AnsweredRequests = Arc<Mutex<Vec<AnsweredRequest>>>;

/// A teacher that notes every request and answer for the record, and otherwise is its inner
/// teacher.
pub(super) struct RecordingTeacher {
    inner: Arc<dyn Teacher>,
    answered: AnsweredRequests,
}

impl RecordingTeacher {
    pub(super) fn new(inner: Arc<dyn Teacher>, answered: AnsweredRequests) -> RecordingTeacher {
        RecordingTeacher { inner, answered }
    }
}

impl Teacher for RecordingTeacher {
    fn info(&self) -> &TeacherInfo {
        self.inner.info()
    }

    fn demonstrate(&self, space: Space, goal: &[f64]) -> Result<Demo, TeacherError> {
        let answer = self.inner.demonstrate(space, goal);
        let request = AnsweredRequest {
            teacher: self.inner.info().name.clone(),
            space,
            goal: goal.to_vec(),
            answer: answer.clone().map_err(|e| e.to_string()),
        };
        self.answered
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(request);
        answer
    }

    fn repertoire(&self) -> Vec<Demo> {
        self.inner.repertoire()
    }
}
