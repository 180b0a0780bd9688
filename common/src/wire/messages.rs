//! The fleet's messages. Field order is the wire order (docs/protocol.md gives every byte).

use super::WireError;
use crate::action::Action;
use crate::outcome::{Outcome, Outcomes, Space};
use crate::teacher::{Demo, Procedure, TeacherInfo, TeacherKind};
use serde::{Deserialize, Serialize};

/// Every message of the protocol; its variant index is the frame's message type.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Message {
    /// 0: a learner asks for a demonstration (to the broker, or to a named teacher).
    DemoRequest(DemoRequest),
    /// 1: a teacher's answer.
    DemoReply(DemoReply),
    /// 2: a refusal, with its reason.
    Error(ErrorReply),
    /// 3: who a teacher is.
    TeacherAnnouncement(TeacherAnnouncement),
    /// 4: a batch of a learner's procedure records.
    ProcedureRecords(ProcedureRecords),
    /// 5: a request for a learner's dataset from a sequence number on.
    DatasetQuery(DatasetQuery),
    /// 6: the broker's registry: the live teachers.
    TeacherList(TeacherList),
    /// 7: a teacher's whole repertoire (the Teachers baseline preloads it).
    Repertoire(Repertoire),
    /// 8: the broker's acknowledgement of a learner's records: every record before `next_seq` is
    /// on disk.
    DatasetAck(DatasetAck),
    /// 9: a robot's measured joint angles, in order (the physical robot's driver to its table).
    JointSamples(JointSamples),
    /// 10: a robot's driver to its table: reset, or a primitive has ended.
    TableCommand(TableCommand),
    /// 11: the table's state after a touch or a primitive (its reply to a TableCommand, and what
    /// it publishes when a touch happens).
    TableReport(TableReport),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoRequest {
    /// Chosen by the requester; echoed by the reply.
    pub request_id: u64,
    pub learner: String,
    pub space: Space,
    pub goal: Vec<f64>,
    /// Action or procedure teachers only (`None`: either).
    pub kind: Option<TeacherKind>,
    /// A named teacher (`None`: any live expert of the space).
    pub teacher: Option<String>,
}

/// A demonstration's content.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum DemoBody {
    /// 0: primitives of `primitive_dim` parameters each, flat.
    Action {
        primitive_dim: u32,
        params: Vec<f64>,
    },
    /// 1: a procedure.
    Procedure {
        spaces: [Space; 2],
        subgoals: [Vec<f64>; 2],
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoReply {
    pub request_id: u64,
    pub teacher: String,
    pub space: Space,
    /// What the demonstration reaches in `space`.
    pub outcome: Vec<f64>,
    pub demo: DemoBody,
}

/// Why a request was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ErrorCode {
    /// 0: another protocol version.
    Version,
    /// 1: the frame does not decode.
    Malformed,
    /// 2: a vector has the wrong size for its space.
    Dimensions,
    /// 3: NaN or infinite value.
    NotFinite,
    /// 4: the frame exceeds the size limit.
    TooLarge,
    /// 5: no live teacher for the request.
    NoTeacher,
    /// 6: the teacher does not teach that space.
    NotMyDomain,
    /// 7: the teacher did not answer in time.
    Timeout,
    /// 8: anything else (the message says what).
    Internal,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorReply {
    pub request_id: u64,
    pub code: ErrorCode,
    pub message: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TeacherAnnouncement {
    pub name: String,
    pub kind: TeacherKind,
    pub domains: Vec<Space>,
}

/// One procedure record of a learner's dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProcedureRecordMsg {
    /// 0, 1, 2... per learner: gaps and duplicates show.
    pub seq: u64,
    pub spaces: [Space; 2],
    pub subgoals: [Vec<f64>; 2],
    /// Primitives of the action the procedure became.
    pub len: u32,
    /// What it reached, one entry per space, in space order.
    pub outcomes: Vec<(Space, Vec<f64>)>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProcedureRecords {
    pub learner: String,
    /// The learner's setup name (a dataset of another table does not transfer).
    pub setup: String,
    /// The identity of the run that made the records (an agent's: its name, setup, algorithm,
    /// seed and iterations): a dataset holds one run's records, and the broker refuses another
    /// run's under the same learner name. Empty in a reply, or unknown.
    pub run: String,
    pub records: Vec<ProcedureRecordMsg>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetQuery {
    pub request_id: u64,
    pub learner: String,
    pub from_seq: u64,
    pub max_records: u32,
}

/// Records 0..next_seq of `learner` are stored and synced to disk. `gap`: the last batch began
/// after next_seq (records were lost on the way, or the broker restarted): resend from next_seq.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetAck {
    pub learner: String,
    pub next_seq: u64,
    pub gap: bool,
    /// Empty, or why the broker refused the batch: the dataset under that name is another
    /// run's, or a record repeats a stored sequence number with other content. Nothing of the
    /// batch was stored; the learner stops publishing and says so.
    pub refused: String,
}

/// The live teachers the broker routes to, in name order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TeacherList {
    pub teachers: Vec<TeacherAnnouncement>,
}

/// Every demonstration of a teacher's repertoire (request_id 0 in each).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Repertoire {
    pub teacher: String,
    pub demos: Vec<DemoReply>,
}

fn check_values(what: &str, space: Space, v: &[f64]) -> Result<(), WireError> {
    if v.len() != space.dims() {
        return Err(WireError::Dimensions {
            what: what.to_string(),
            space,
            got: v.len(),
            expected: space.dims(),
        });
    }
    if !v.iter().all(|x| x.is_finite()) {
        return Err(WireError::NotFinite(what.to_string()));
    }
    Ok(())
}

fn check_procedure(spaces: &[Space; 2], subgoals: &[Vec<f64>; 2]) -> Result<(), WireError> {
    for (k, (s, g)) in spaces.iter().zip(subgoals).enumerate() {
        check_values(&format!("subgoal {k}"), *s, g)?;
    }
    Ok(())
}

impl Message {
    /// Dimensions and numbers: what bincode cannot check.
    pub fn validate(&self) -> Result<(), WireError> {
        match self {
            Message::DemoRequest(r) => check_values("goal", r.space, &r.goal),
            Message::DemoReply(r) => r.validate(),
            Message::Error(_)
            | Message::DatasetQuery(_)
            | Message::DatasetAck(_)
            | Message::TableCommand(_) => Ok(()),
            Message::JointSamples(j) => j.validate(),
            Message::TableReport(r) => r.validate(),
            Message::TeacherAnnouncement(a) => a.validate(),
            Message::TeacherList(l) => l.teachers.iter().try_for_each(|a| a.validate()),
            Message::Repertoire(r) => r.demos.iter().try_for_each(|d| d.validate()),
            Message::ProcedureRecords(b) => {
                for r in &b.records {
                    check_procedure(&r.spaces, &r.subgoals)?;
                    if r.len == 0 {
                        return Err(WireError::Invalid(format!(
                            "record {}: an action of no primitive",
                            r.seq
                        )));
                    }
                    for (s, v) in &r.outcomes {
                        check_values(&format!("record {} outcome", r.seq), *s, v)?;
                    }
                }
                Ok(())
            }
        }
    }
}

impl DemoReply {
    /// Its outcome's and its demonstration's sizes and numbers.
    pub fn validate(&self) -> Result<(), WireError> {
        let r = self;
        check_values("outcome", r.space, &r.outcome)?;
        match &r.demo {
            DemoBody::Action {
                primitive_dim,
                params,
            } => {
                let d = *primitive_dim as usize;
                if d == 0 || params.is_empty() || params.len() % d != 0 {
                    return Err(WireError::Invalid(format!(
                        "action of {} parameters is not whole primitives of {d}",
                        params.len()
                    )));
                }
                if !params
                    .iter()
                    .all(|x| x.is_finite() && (-1.0..=1.0).contains(x))
                {
                    return Err(WireError::NotFinite(
                        "action parameters (or outside [-1, 1])".into(),
                    ));
                }
                Ok(())
            }
            DemoBody::Procedure { spaces, subgoals } => check_procedure(spaces, subgoals),
        }
    }

    /// The wire form of a teacher's demonstration.
    pub fn from_demo(request_id: u64, teacher: &str, demo: &Demo) -> DemoReply {
        let body = match demo {
            Demo::Action { action, .. } => DemoBody::Action {
                primitive_dim: action.dim() as u32,
                params: action.params().to_vec(),
            },
            Demo::Procedure { procedure, .. } => DemoBody::Procedure {
                spaces: procedure.spaces,
                subgoals: procedure.subgoals.clone(),
            },
        };
        DemoReply {
            request_id,
            teacher: teacher.to_string(),
            space: demo.space(),
            outcome: demo.outcome().to_vec(),
            demo: body,
        }
    }

    /// Back to a demonstration (the reply was validated when decoded).
    pub fn to_demo(&self) -> Result<Demo, WireError> {
        Ok(match &self.demo {
            DemoBody::Action {
                primitive_dim,
                params,
            } => Demo::Action {
                space: self.space,
                outcome: self.outcome.clone(),
                action: Action::new(*primitive_dim as usize, params.clone())
                    .map_err(|e| WireError::Invalid(e.to_string()))?,
            },
            DemoBody::Procedure { spaces, subgoals } => Demo::Procedure {
                space: self.space,
                outcome: self.outcome.clone(),
                procedure: Procedure {
                    spaces: *spaces,
                    subgoals: subgoals.clone(),
                },
            },
        })
    }
}

impl TeacherAnnouncement {
    pub fn validate(&self) -> Result<(), WireError> {
        if self.domains.is_empty() {
            return Err(WireError::Invalid(format!(
                "teacher {} announces no domain",
                self.name
            )));
        }
        Ok(())
    }

    pub fn from_info(info: &TeacherInfo) -> TeacherAnnouncement {
        TeacherAnnouncement {
            name: info.name.clone(),
            kind: info.kind,
            domains: info.domains.clone(),
        }
    }
}

impl ProcedureRecordMsg {
    pub fn new(
        seq: u64,
        procedure: &Procedure,
        len: usize,
        outcomes: &Outcomes,
    ) -> ProcedureRecordMsg {
        ProcedureRecordMsg {
            seq,
            spaces: procedure.spaces,
            subgoals: procedure.subgoals.clone(),
            len: len.min(u32::MAX as usize) as u32,
            outcomes: outcomes
                .iter()
                .map(|(s, o)| (s, o.as_slice().to_vec()))
                .collect(),
        }
    }

    /// The procedure, its action's length and what it reached (validated when decoded).
    pub fn parts(&self) -> (Procedure, usize, Outcomes) {
        let mut o = Outcomes::default();
        for (s, v) in &self.outcomes {
            if v.len() == s.dims() {
                o.set(*s, Some(Outcome::new(v)));
            }
        }
        (
            Procedure {
                spaces: self.spaces,
                subgoals: self.subgoals.clone(),
            },
            self.len as usize,
            o,
        )
    }
}

/// Joint angles measured on a robot (radians, the URDF chain's order), numbered from 0 per
/// primitive: `first` is the number of `joints[0]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointSamples {
    pub robot: String,
    pub episode: u64,
    pub primitive: u32,
    pub first: u64,
    pub joints: Vec<Vec<f64>>,
}

impl JointSamples {
    pub fn validate(&self) -> Result<(), WireError> {
        let n = self.joints.first().map_or(0, Vec::len);
        if self.joints.iter().any(|q| q.len() != n || q.is_empty()) {
            return Err(WireError::Invalid(
                "joint samples of different or no joints".into(),
            ));
        }
        if !self.joints.iter().flatten().all(|x| x.is_finite()) {
            return Err(WireError::NotFinite("joint samples".into()));
        }
        Ok(())
    }
}

/// What a robot's driver asks its table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum TableRequest {
    /// 0: put the objects back, forget touches and sounds: episode `episode` starts.
    Reset,
    /// 1: primitive `primitive` has ended after `samples` joint samples (the table answers once
    /// it has them all); `collision`: the driver did not run it, its plan collided.
    EndPrimitive {
        primitive: u32,
        samples: u64,
        collision: bool,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableCommand {
    pub request_id: u64,
    pub robot: String,
    pub episode: u64,
    pub command: TableRequest,
}

/// The table after a primitive (or a reset: primitive u32::MAX, nothing touched): the step it
/// makes, as [`crate::world::Step`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableReport {
    pub request_id: u64,
    pub robot: String,
    pub episode: u64,
    pub primitive: u32,
    pub touch: Option<[f64; 2]>,
    pub effect: Option<crate::table::TouchEffect>,
    pub cancelled: Option<crate::world::Cancel>,
    /// Object centres (blue, green).
    pub objects: Vec<[f64; 2]>,
    /// Every outcome reached so far in the setup's spaces, in space order.
    pub outcomes: Vec<(Space, Vec<f64>)>,
}

impl TableReport {
    pub fn validate(&self) -> Result<(), WireError> {
        let pts = self.touch.iter().chain(&self.objects).flatten();
        if !pts.copied().all(f64::is_finite) {
            return Err(WireError::NotFinite("table report".into()));
        }
        for (s, v) in &self.outcomes {
            check_values("table outcome", *s, v)?;
        }
        Ok(())
    }

    /// The report of a step.
    pub fn from_step(
        request_id: u64,
        robot: &str,
        episode: u64,
        primitive: u32,
        step: &crate::world::Step,
    ) -> TableReport {
        TableReport {
            request_id,
            robot: robot.to_string(),
            episode,
            primitive,
            touch: step.touch,
            effect: step.effect,
            cancelled: step.cancelled,
            objects: step.objects.clone(),
            outcomes: step
                .outcomes
                .iter()
                .map(|(s, o)| (s, o.as_slice().to_vec()))
                .collect(),
        }
    }

    /// Back to a step (validated when decoded).
    pub fn to_step(&self) -> crate::world::Step {
        let mut o = Outcomes::default();
        for (s, v) in &self.outcomes {
            if v.len() == s.dims() {
                o.set(*s, Some(Outcome::new(v)));
            }
        }
        crate::world::Step {
            touch: self.touch,
            effect: self.effect,
            cancelled: self.cancelled,
            objects: self.objects.clone(),
            outcomes: o,
        }
    }
}
