//! The learning channels of a run's record: one JSON message type per channel, and the jsonschema
//! that describes it. Foxglove reads the schema to offer every field to its plot and table panels,
//! so the layouts stay flat and named (`coverage.all`, `goal_distance`, ...) rather than nested
//! in arrays of pairs.
//!
//! Foxglove's JSON Schema parser (Lichtblick's `parseJsonSchema`, which tests/viewer runs on every
//! channel) takes only a subset of JSON Schema, and drops a topic whose schema leaves it: each
//! field has one `type` (no `["string", "null"]`), an array has `items` of a scalar or object
//! type (no array of arrays), and an object's fields are its `properties` (`additionalProperties`
//! is ignored, so a map offers no field). The schemas here keep to it and still describe the
//! messages exactly: a field that may be missing is absent from the message, never `null`; a
//! vector of vectors is an array of objects (`primitives[i].parameters`); and a map keyed by
//! space or strategy declares a property per space of the world or strategy of the learner,
//! which is why [`schema`] takes them.

use agents::evaluation::MeanErrors;
use common::teacher::{Demo, Procedure};
use common::world::Cancel;
use common::{Action, Episode, Outcomes, Space, World};
use serde::Serialize;
use serde_json::{json, Value};
use std::collections::BTreeMap;

/// Topics of the learning channels.
pub const EPISODES: &str = "/episodes";
pub const EVALUATION: &str = "/evaluation";
pub const INTEREST_MAP: &str = "/interest_map";
pub const TEACHER_REQUESTS: &str = "/teachers/requests";
pub const TEACHER_ANSWERS: &str = "/teachers/answers";

/// The record's number format: `f64` values written to five decimals, as fixed-point numbers
/// made with integer arithmetic (`-0.46749`, `0.25`, `3`). The coordinates the record holds
/// (metres, sound parameters, normalised primitive parameters) are of order 1: five decimals are
/// 10 micrometres on the table and 1e-5 of a parameter's range, far below the learner's
/// exploration noise (0.02). Short numbers written fast are most of what keeps the record within
/// its budget of a run's time (docs/records.md). `f32` values keep their shortest form, for the
/// few small quantities (distances, interests) that need their significant digits.
pub struct Dec5Formatter;

impl serde_json::ser::Formatter for Dec5Formatter {
    fn write_f64<W: ?Sized + std::io::Write>(&mut self, w: &mut W, v: f64) -> std::io::Result<()> {
        write_dec5(w, v)
    }
}

/// Writes `v` to five decimals, trailing zeros trimmed; `null` for a value that is not finite
/// (as serde_json does).
pub fn write_dec5<W: ?Sized + std::io::Write>(w: &mut W, v: f64) -> std::io::Result<()> {
    if !v.is_finite() {
        return w.write_all(b"null");
    }
    let scaled = v * 1e5;
    if scaled.abs() >= 1e15 {
        use serde_json::ser::Formatter;
        return serde_json::ser::CompactFormatter.write_f64(w, v);
    }
    // Half away from zero by truncation: `f64::round` is a libm call on the default x86 target.
    let n = if scaled >= 0.0 {
        (scaled + 0.5) as i64
    } else {
        (scaled - 0.5) as i64
    };
    let u = n.unsigned_abs();
    let (int, frac) = (u / 100_000, u % 100_000);
    let mut buf = [0u8; 32];
    let mut len = 0;
    if n < 0 {
        buf[0] = b'-';
        len = 1;
    }
    let mut digits = [0u8; 20];
    let mut k = 0;
    let mut x = int;
    loop {
        digits[k] = b'0' + (x % 10) as u8;
        k += 1;
        x /= 10;
        if x == 0 {
            break;
        }
    }
    for d in digits[..k].iter().rev() {
        buf[len] = *d;
        len += 1;
    }
    if frac > 0 {
        buf[len] = b'.';
        len += 1;
        let mut f = frac;
        let mut places = 5;
        while f % 10 == 0 {
            f /= 10;
            places -= 1;
        }
        for p in (0..places).rev() {
            buf[len + p] = b'0' + (f % 10) as u8;
            f /= 10;
        }
        len += places;
    }
    w.write_all(&buf[..len])
}

/// Serialises `msg` into `buf` in the record's number format.
pub fn to_writer<T: Serialize + ?Sized>(buf: &mut Vec<u8>, msg: &T) -> serde_json::Result<()> {
    let mut ser = serde_json::Serializer::with_formatter(buf, Dec5Formatter);
    msg.serialize(&mut ser)
}

/// Coordinates, written to five decimals by [`Dec5Formatter`].
pub struct Dec5<'a>(pub &'a [f64]);

impl Serialize for Dec5<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.0.serialize(s)
    }
}

/// What a touch did, as one word (`pick:blue`, `place:green`, `touch`, `maintain`).
pub fn effect_label(e: &common::table::TouchEffect) -> &'static str {
    use common::table::TouchEffect as E;
    // The table has no objects or exactly two (validated at load): blue, then green.
    match e {
        E::Touch => "touch",
        E::Pick(0) => "pick:blue",
        E::Pick(_) => "pick:green",
        E::Place(0) => "place:blue",
        E::Place(_) => "place:green",
        E::Maintain => "maintain",
    }
}

/// Why a step was cancelled, as one word (`collision`, `blocked:overlap`, `earlier`).
pub fn cancel_label(c: &Cancel) -> &'static str {
    use common::table::Blocked;
    match c {
        Cancel::Collision => "collision",
        Cancel::Blocked(Blocked::OtherObject) => "blocked:other_object",
        Cancel::Blocked(Blocked::Overlap) => "blocked:overlap",
        Cancel::Earlier => "earlier",
        Cancel::Later => "later",
    }
}

/// Every outcome of a step, by space name; serialised in place (the writer allocates nothing
/// per step: long procedural actions have dozens).
pub struct OutcomesMsg<'a>(pub &'a Outcomes);

impl Serialize for OutcomesMsg<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(None)?;
        for (space, o) in self.0.iter() {
            m.serialize_entry(space.name(), &Dec5(o.as_slice()))?;
        }
        m.end()
    }
}

/// The outcomes a step reached or changed: those not reached before it, or reached before with
/// other values (a step's full outcomes are the previous step's updated with these, so that long
/// procedural actions do not repeat every outcome at every step).
pub struct NewOutcomesMsg<'a> {
    pub before: Option<&'a Outcomes>,
    pub now: &'a Outcomes,
}

impl NewOutcomesMsg<'_> {
    fn is_empty(&self) -> bool {
        self.now
            .iter()
            .all(|(s, o)| self.before.and_then(|b| b.get(s)) == Some(o))
    }
}

impl Serialize for NewOutcomesMsg<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(None)?;
        for (space, o) in self.now.iter() {
            if self.before.and_then(|b| b.get(space)) != Some(o) {
                m.serialize_entry(space.name(), &Dec5(o.as_slice()))?;
            }
        }
        m.end()
    }
}

/// Spaces whose outcome a (completed) step lost: the maintained sound ends when an object
/// moves again.
pub struct LostMsg<'a> {
    pub before: &'a Outcomes,
    pub now: &'a Outcomes,
}

impl LostMsg<'_> {
    fn is_empty(&self) -> bool {
        self.before.iter().all(|(s, _)| self.now.get(s).is_some())
    }
}

impl Serialize for LostMsg<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let mut seq = s.serialize_seq(None)?;
        for (space, _) in self.before.iter() {
            if self.now.get(space).is_none() {
                seq.serialize_element(space.name())?;
            }
        }
        seq.end()
    }
}

/// One step of an episode (after one primitive). Where the objects lie follows from the
/// effects and the outcomes (omega1, omega2), and the 3D replay draws them: not repeated here.
/// Fields that are mostly empty are left out when empty.
#[derive(Serialize)]
pub struct StepMsg<'a> {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub touch: Option<Dec5<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub effect: Option<&'static str>,
    /// Why the step reached nothing; the steps after a cancelled one are cancelled (`earlier`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cancelled: Option<&'static str>,
    #[serde(skip_serializing_if = "NewOutcomesMsg::is_empty")]
    pub new_outcomes: NewOutcomesMsg<'a>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lost_outcomes: Option<LostMsg<'a>>,
}

/// An episode's steps, serialised in place.
pub struct StepsMsg<'a>(pub &'a Episode);

impl Serialize for StepsMsg<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let empty = Outcomes::default();
        let mut seq = s.serialize_seq(Some(self.0.steps.len()))?;
        let mut before: Option<&Outcomes> = None;
        for st in &self.0.steps {
            let lost = match (st.cancelled, before) {
                (None, Some(b)) => Some(LostMsg {
                    before: b,
                    now: &st.outcomes,
                })
                .filter(|l| !l.is_empty()),
                _ => None,
            };
            seq.serialize_element(&StepMsg {
                touch: st.touch.as_ref().map(|t| Dec5(t)),
                effect: st.effect.as_ref().map(effect_label),
                cancelled: st.cancelled.as_ref().map(cancel_label),
                new_outcomes: NewOutcomesMsg {
                    before,
                    now: if st.cancelled.is_some() {
                        &empty
                    } else {
                        &st.outcomes
                    },
                },
                lost_outcomes: lost,
            })?;
            if st.cancelled.is_none() {
                before = Some(&st.outcomes);
            }
        }
        seq.end()
    }
}

/// One primitive of an action: `{"parameters": [...]}` (an object rather than a bare vector, for
/// the viewer's parser takes no array of arrays).
#[derive(Serialize)]
pub struct PrimitiveMsg<'a> {
    pub parameters: Dec5<'a>,
}

/// An action's primitives, serialised in place.
pub struct PrimitivesMsg<'a>(pub &'a Action);

impl Serialize for PrimitivesMsg<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let mut seq = s.serialize_seq(Some(self.0.len()))?;
        for p in self.0.primitives() {
            seq.serialize_element(&PrimitiveMsg {
                parameters: Dec5(p),
            })?;
        }
        seq.end()
    }
}

/// One subgoal of a procedure: its space and the goal in it.
#[derive(Serialize)]
pub struct SubgoalMsg<'a> {
    pub space: Space,
    pub goal: Dec5<'a>,
}

/// A procedure as `{"subgoals": [{"space", "goal"}, {"space", "goal"}]}`: M(subgoals[0].goal),
/// then M(subgoals[1].goal).
pub struct ProcedureMsg<'a>(pub &'a Procedure);

impl Serialize for ProcedureMsg<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let p = self.0;
        let subgoals = [0, 1].map(|i| SubgoalMsg {
            space: p.spaces[i],
            goal: Dec5(&p.subgoals[i]),
        });
        let mut m = s.serialize_struct("ProcedureMsg", 1)?;
        m.serialize_field("subgoals", &subgoals)?;
        m.end()
    }
}

/// One message of `/episodes`. Optional fields are absent when they have no value (the viewer's
/// parser takes no `null` type).
#[derive(Serialize)]
pub struct EpisodeMsg<'a> {
    pub iteration: usize,
    /// The goal's space (none for a recorded action that had no goal).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub space: Option<Space>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub goal: Option<Dec5<'a>>,
    pub strategy: &'a str,
    /// `autonomous_action`, `autonomous_procedure`, `action_teacher`, `procedural_teacher` or
    /// `given` (a recorded action).
    pub strategy_kind: &'static str,
    /// The teacher mimicked, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub teacher: Option<&'a str>,
    /// The teacher whose request failed (the episode then explored alone).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub teacher_failed: Option<&'a str>,
    /// Number of primitives of the action.
    pub length: usize,
    pub primitives: PrimitivesMsg<'a>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub procedure: Option<ProcedureMsg<'a>>,
    pub steps: StepsMsg<'a>,
    /// What the whole action reached: the last completed step's outcomes.
    pub outcomes: OutcomesMsg<'a>,
    /// Nearest normalised distance from the goal to what the episode reached in its space;
    /// absent when it reached nothing there.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub goal_distance: Option<f32>,
    pub collided: bool,
}

/// The nearest normalised distance from `goal` to the episode's outcomes in `space`.
pub fn goal_distance(world: &World, episode: &Episode, space: Space, goal: &[f64]) -> Option<f64> {
    let b = world.bounds(space);
    episode
        .completed()
        .iter()
        .filter_map(|s| s.outcomes.get(space))
        .map(|o| b.distance(o.as_slice(), goal))
        .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.min(d))))
}

/// MeanErrors as a flat object: `{"all": e, "omega0": e0, ...}`.
pub fn errors_map(e: &MeanErrors) -> BTreeMap<&'static str, f64> {
    let mut m = BTreeMap::new();
    m.insert("all", e.all);
    for (s, v) in &e.per_space {
        m.insert(s.name(), *v);
    }
    m
}

/// One message of `/evaluation`.
#[derive(Serialize)]
pub struct EvaluationMsg {
    pub iteration: usize,
    pub coverage: BTreeMap<&'static str, f64>,
    pub execution: BTreeMap<&'static str, f64>,
}

/// One region of the interest map, bounds in the space's own units.
#[derive(Debug, Clone, Serialize)]
pub struct RegionMsg {
    pub low: Vec<f32>,
    pub high: Vec<f32>,
    pub points: usize,
    /// Interest per strategy, in the order of the message's `strategies`.
    pub interest: Vec<f32>,
}

/// One space of the interest map.
#[derive(Debug, Clone, Serialize)]
pub struct SpaceMapMsg {
    pub space: Space,
    pub region_count: usize,
    /// Mean over the space's regions of each strategy's interest (what to plot over time).
    pub mean_interest: BTreeMap<String, f64>,
    pub regions: Vec<RegionMsg>,
}

/// One message of `/interest_map`: a snapshot at an evaluation.
#[derive(Debug, Clone, Serialize)]
pub struct InterestMapMsg {
    pub iteration: usize,
    /// The learner's strategies: the order of every region's `interest`.
    pub strategies: Vec<String>,
    pub spaces: Vec<SpaceMapMsg>,
}

/// One message of `/teachers/requests`.
#[derive(Serialize)]
pub struct RequestMsg<'a> {
    pub iteration: usize,
    pub teacher: &'a str,
    pub space: Space,
    pub goal: Dec5<'a>,
}

/// One message of `/teachers/answers`: `error` for a refusal, the others for a demonstration,
/// each absent when it has no value.
#[derive(Serialize)]
pub struct AnswerMsg<'a> {
    pub iteration: usize,
    pub teacher: &'a str,
    pub space: Space,
    pub ok: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// `action` or `procedure`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kind: Option<&'static str>,
    /// The outcome the demonstration reaches.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outcome: Option<Dec5<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub primitives: Option<PrimitivesMsg<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub procedure: Option<ProcedureMsg<'a>>,
}

impl<'a> AnswerMsg<'a> {
    pub fn new(
        iteration: usize,
        teacher: &'a str,
        space: Space,
        answer: &'a Result<Demo, String>,
    ) -> Self {
        let mut m = AnswerMsg {
            iteration,
            teacher,
            space,
            ok: answer.is_ok(),
            error: None,
            kind: None,
            outcome: None,
            primitives: None,
            procedure: None,
        };
        match answer {
            Ok(Demo::Action {
                outcome, action, ..
            }) => {
                m.kind = Some("action");
                m.outcome = Some(Dec5(outcome));
                m.primitives = Some(PrimitivesMsg(action));
            }
            Ok(Demo::Procedure {
                outcome, procedure, ..
            }) => {
                m.kind = Some("procedure");
                m.outcome = Some(Dec5(outcome));
                m.procedure = Some(ProcedureMsg(procedure));
            }
            Err(e) => m.error = Some(e.clone()),
        }
        m
    }
}

fn numbers() -> Value {
    json!({"type": "array", "items": {"type": "number"}})
}

/// An object with one property per name, each of schema `each`, none required: a map whose keys
/// are known (the world's spaces, the learner's strategies) in a form the viewer's parser reads.
fn keyed<'a>(names: impl IntoIterator<Item = &'a str>, each: &Value, description: &str) -> Value {
    let properties: serde_json::Map<String, Value> = names
        .into_iter()
        .map(|n| (n.to_string(), each.clone()))
        .collect();
    json!({"type": "object", "description": description, "properties": properties})
}

fn space_names(spaces: &[Space]) -> impl Iterator<Item = &'static str> + '_ {
    spaces.iter().map(|s| s.name())
}

fn primitives_schema() -> Value {
    json!({"type": "array", "description": "The action's primitives, in order", "items": {
        "type": "object",
        "properties": {"parameters": numbers()},
        "required": ["parameters"],
    }})
}

fn procedure_schema() -> Value {
    json!({
        "type": "object",
        "description": "A procedure: M(subgoals[0].goal), then M(subgoals[1].goal)",
        "properties": {
            "subgoals": {"type": "array", "items": {
                "type": "object",
                "properties": {"space": {"type": "string"}, "goal": numbers()},
                "required": ["space", "goal"],
            }},
        },
        "required": ["subgoals"],
    })
}

fn errors_schema(what: &str, spaces: &[Space]) -> Value {
    let mut s = keyed(
        std::iter::once("all").chain(space_names(spaces)),
        &json!({"type": "number"}),
        &format!("Mean {what} error over every goal (`all`) and per space (those the testbench has goals in)"),
    );
    s["required"] = json!(["all"]);
    s
}

/// What a schema is made for: the world's spaces (the keys of outcomes and errors) and the
/// learner's strategies (the keys of an interest map's `mean_interest`).
#[derive(Debug, Clone, Copy)]
pub struct SchemaKeys<'a> {
    pub spaces: &'a [Space],
    pub strategies: &'a [String],
}

/// The jsonschema of each learning channel, by topic: (schema name, schema).
pub fn schema(topic: &str, keys: SchemaKeys) -> Option<(&'static str, Value)> {
    let outcomes = |description: &str| keyed(space_names(keys.spaces), &numbers(), description);
    let s = match topic {
        EPISODES => (
            "sgim.Episode",
            json!({
                "title": "sgim.Episode",
                "description": "One episode: the goal, the strategy, the action and every step's outcomes. space and goal are absent for a given action (sgim record), teacher when no teacher was mimicked, teacher_failed when no request failed, procedure when the action is not a procedure's, goal_distance when the action reached nothing in the goal's space",
                "type": "object",
                "properties": {
                    "iteration": {"type": "integer", "minimum": 0},
                    "space": {"type": "string"},
                    "goal": numbers(),
                    "strategy": {"type": "string"},
                    "strategy_kind": {"type": "string"},
                    "teacher": {"type": "string"},
                    "teacher_failed": {"type": "string"},
                    "length": {"type": "integer", "minimum": 0},
                    "primitives": primitives_schema(),
                    "procedure": procedure_schema(),
                    "steps": {"type": "array", "items": {
                        "type": "object",
                        "description": "One step per primitive. touch, effect, cancelled, new_outcomes and lost_outcomes are absent when there was none. new_outcomes: the outcomes this step reached or changed; the outcomes after a step are those after the step before, updated with its new_outcomes, less its lost_outcomes (a cancelled step reaches nothing)",
                        "properties": {
                            "touch": numbers(),
                            "effect": {"type": "string"},
                            "cancelled": {"type": "string"},
                            "new_outcomes": outcomes("The outcomes this step reached or changed, by space"),
                            "lost_outcomes": {"type": "array", "items": {"type": "string"}},
                        },
                    }},
                    "outcomes": outcomes("What the whole action reached, by space"),
                    "goal_distance": {"type": "number"},
                    "collided": {"type": "boolean"},
                },
                "required": ["iteration", "strategy", "strategy_kind", "length", "primitives",
                    "steps", "outcomes", "collided"],
            }),
        ),
        EVALUATION => (
            "sgim.Evaluation",
            json!({
                "title": "sgim.Evaluation",
                "description": "Testbench errors after `iteration` episodes",
                "type": "object",
                "properties": {
                    "iteration": {"type": "integer", "minimum": 0},
                    "coverage": errors_schema("coverage", keys.spaces),
                    "execution": errors_schema("execution", keys.spaces),
                },
                "required": ["iteration", "coverage", "execution"],
            }),
        ),
        INTEREST_MAP => {
            let mut mean = keyed(
                keys.strategies.iter().map(String::as_str),
                &json!({"type": "number"}),
                "Mean over the space's regions of each strategy's interest",
            );
            mean["required"] = json!(keys.strategies);
            (
                "sgim.InterestMap",
                json!({
                    "title": "sgim.InterestMap",
                    "description": "The interest map at an evaluation: per space, its regions (bounds in the space's units) and their interest per strategy (in the order of `strategies`), and the mean interest of each strategy over the space's regions",
                    "type": "object",
                    "properties": {
                        "iteration": {"type": "integer", "minimum": 0},
                        "strategies": {"type": "array", "items": {"type": "string"}},
                        "spaces": {"type": "array", "items": {
                            "type": "object",
                            "properties": {
                                "space": {"type": "string"},
                                "region_count": {"type": "integer", "minimum": 0},
                                "mean_interest": mean,
                                "regions": {"type": "array", "items": {
                                    "type": "object",
                                    "properties": {
                                        "low": numbers(),
                                        "high": numbers(),
                                        "points": {"type": "integer", "minimum": 0},
                                        "interest": numbers(),
                                    },
                                    "required": ["low", "high", "points", "interest"],
                                }},
                            },
                            "required": ["space", "region_count", "mean_interest", "regions"],
                        }},
                    },
                    "required": ["iteration", "strategies", "spaces"],
                }),
            )
        }
        TEACHER_REQUESTS => (
            "sgim.TeacherRequest",
            json!({
                "title": "sgim.TeacherRequest",
                "description": "A demonstration request to a teacher",
                "type": "object",
                "properties": {
                    "iteration": {"type": "integer", "minimum": 0},
                    "teacher": {"type": "string"},
                    "space": {"type": "string"},
                    "goal": numbers(),
                },
                "required": ["iteration", "teacher", "space", "goal"],
            }),
        ),
        TEACHER_ANSWERS => (
            "sgim.TeacherAnswer",
            json!({
                "title": "sgim.TeacherAnswer",
                "description": "A teacher's answer: its demonstration (kind, outcome, and primitives for an action or procedure for a procedure), or why it gave none (error); the fields of the other case are absent",
                "type": "object",
                "properties": {
                    "iteration": {"type": "integer", "minimum": 0},
                    "teacher": {"type": "string"},
                    "space": {"type": "string"},
                    "ok": {"type": "boolean"},
                    "error": {"type": "string"},
                    "kind": {"type": "string"},
                    "outcome": numbers(),
                    "primitives": primitives_schema(),
                    "procedure": procedure_schema(),
                },
                "required": ["iteration", "teacher", "space", "ok"],
            }),
        ),
        _ => return None,
    };
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dec5(v: f64) -> String {
        let mut b = Vec::new();
        write_dec5(&mut b, v).unwrap();
        String::from_utf8(b).unwrap()
    }

    #[test]
    fn five_decimals_trimmed() {
        assert_eq!(dec5(0.0), "0");
        assert_eq!(dec5(-0.0), "0");
        assert_eq!(dec5(1.0), "1");
        assert_eq!(dec5(-1.0), "-1");
        assert_eq!(dec5(0.25), "0.25");
        assert_eq!(dec5(-0.467488), "-0.46749");
        assert_eq!(dec5(0.000004), "0");
        assert_eq!(dec5(0.000006), "0.00001");
        assert_eq!(dec5(-0.000006), "-0.00001");
        assert_eq!(dec5(123.456789), "123.45679");
        assert_eq!(dec5(0.1 + 0.2), "0.3");
        assert_eq!(dec5(f64::NAN), "null");
        assert_eq!(dec5(f64::INFINITY), "null");
        assert_eq!(dec5(1e300), "1e+300");
    }

    #[test]
    fn every_written_number_parses_back_within_half_a_unit() {
        let mut x = 0.123_456_789_f64;
        for _ in 0..10_000 {
            x = (x * 7919.0 + 0.31).fract() * 20.0 - 10.0;
            let back: f64 = dec5(x).parse().unwrap();
            assert!((back - x).abs() <= 0.5e-5 + 1e-12, "{x} -> {back}");
        }
    }
}
