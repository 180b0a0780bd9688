//! The learner's side of a record: the simulated clock and each episode's encoding, done while
//! the episode is still in the learner's cache.

use super::batch::{EncodedBatch, PendingWrite, TraceJob};
use super::messages::{self, AnswerMsg, EpisodeMsg, RequestMsg};
use super::recording_teacher::AnsweredRequest;
use common::teacher::Procedure;
use common::{Action, Episode, Space, World};

/// One second of simulated time: an episode's log time when it is not replayed in 3D.
pub(super) const SECOND_NS: u64 = 1_000_000_000;

/// One episode as the record sees it, whether a learner's or a given action's.
pub(super) struct EpisodeView<'a> {
    pub iteration: usize,
    pub goal: Option<(Space, &'a [f64])>,
    pub strategy: &'a str,
    pub kind: &'static str,
    pub teacher: Option<&'a str>,
    pub teacher_failed: Option<&'a str>,
    pub action: &'a Action,
    pub procedure: Option<&'a Procedure>,
    pub episode: &'a Episode,
}

/// A trajectory step's duration on the arm, in nanoseconds of log time.
pub(super) fn dt_ns(arm: &common::embodiment::YumiArm) -> u64 {
    (arm.spec().dmp.dt * 1e9).round().max(1.0) as u64
}

/// The learner's side: the simulated clock, and the episodes' encoding, done on the learner's
/// thread because handing the writer the episodes themselves costs more.
pub(super) struct EpisodeEncoder {
    pub world: World,
    /// Whether traced episodes are replayed (a YuMi world and `trace_every > 0`).
    replays: bool,
    trace_every: usize,
    pub clock_ns: u64,
    /// One primitive's duration on the robot.
    primitive_ns: u64,
}

impl EpisodeEncoder {
    pub(super) fn new(world: World, trace_every: usize) -> EpisodeEncoder {
        let yumi = world.embodiment().as_yumi();
        let primitive_ns = yumi.map_or(SECOND_NS, |arm| {
            let dmp = arm.spec().dmp;
            dt_ns(arm) * dmp.steps() as u64
        });
        EpisodeEncoder {
            replays: yumi.is_some() && trace_every > 0,
            world,
            trace_every,
            clock_ns: 0,
            primitive_ns,
        }
    }

    /// An iteration without an episode (a learner that does not explore: Teachers): the clock
    /// moves on a second as for an episode, so that each evaluation keeps its iteration's time
    /// rather than every one coming at 0.
    pub(super) fn idle(&mut self) {
        self.clock_ns += SECOND_NS;
    }

    /// Encodes an episode and the demonstration requests it made into `out`, with its replay
    /// when it is traced, and moves the clock past it.
    pub(super) fn episode(
        &mut self,
        v: &EpisodeView,
        answered: &[AnsweredRequest],
        out: &mut EncodedBatch,
    ) {
        let t0 = self.clock_ns;
        let traced = self.replays && v.iteration.is_multiple_of(self.trace_every.max(1));
        self.clock_ns += if traced {
            // Room for every primitive at real speed, and a second to look at the end.
            v.action.len() as u64 * self.primitive_ns + SECOND_NS
        } else {
            SECOND_NS
        };
        let final_outcomes = v.episode.final_outcomes();
        out.push(
            messages::EPISODES,
            t0,
            &EpisodeMsg {
                iteration: v.iteration,
                space: v.goal.map(|g| g.0),
                goal: v.goal.map(|g| messages::Dec5(g.1)),
                strategy: v.strategy,
                strategy_kind: v.kind,
                teacher: v.teacher,
                teacher_failed: v.teacher_failed,
                length: v.action.len(),
                primitives: messages::PrimitivesMsg(v.action),
                procedure: v.procedure.map(messages::ProcedureMsg),
                steps: messages::StepsMsg(v.episode),
                outcomes: messages::OutcomesMsg(&final_outcomes),
                goal_distance: v
                    .goal
                    .and_then(|(s, g)| messages::goal_distance(&self.world, v.episode, s, g))
                    .map(|d| d as f32),
                collided: v.episode.collided(),
            },
        );
        for request in answered {
            out.push(
                messages::TEACHER_REQUESTS,
                t0,
                &RequestMsg {
                    iteration: v.iteration,
                    teacher: &request.teacher,
                    space: request.space,
                    goal: messages::Dec5(&request.goal),
                },
            );
            out.push(
                messages::TEACHER_ANSWERS,
                t0,
                &AnswerMsg::new(
                    v.iteration,
                    &request.teacher,
                    request.space,
                    &request.answer,
                ),
            );
        }
        if traced {
            out.writes.push(PendingWrite::Trace(TraceJob {
                t0,
                action: v.action.clone(),
                goal: v.goal.map(|(s, g)| (s, g.to_vec())),
                label: match v.goal {
                    Some((s, _)) => format!("episode {} · {s} goal · {}", v.iteration, v.strategy),
                    None => format!("action · {} primitives", v.action.len()),
                },
            }));
        }
        out.episodes += 1;
    }
}
