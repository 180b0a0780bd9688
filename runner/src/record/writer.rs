//! The writer's side of a record: it writes the learner's batches into the file and replays the
//! traced episodes in 3D, on a thread of its own during a run.

use super::batch::{EncodedBatch, EvaluationJob, PendingWrite, TraceJob};
use super::encoder::dt_ns;
use super::mcap_file::{McapFile, RecordSummary};
use super::messages::{self, EvaluationMsg};
use super::scene::{self, Scene, TableView};
use super::RecordError;
use common::World;
use std::sync::mpsc::{Receiver, Sender};

/// The writer's side: the file and the 3D scene, so that compressing, writing and replaying stay
/// off the learner's thread.
pub(super) struct RecordWriter {
    file: McapFile,
    world: World,
    /// The 3D scene, for a YuMi world that replays episodes.
    scene: Option<Scene>,
    /// Episodes replayed so far.
    traced: usize,
}

impl RecordWriter {
    pub(super) fn new(file: McapFile, world: World, trace_every: usize) -> RecordWriter {
        let yumi = world.embodiment().as_yumi();
        RecordWriter {
            scene: yumi.filter(|_| trace_every > 0).map(Scene::new),
            file,
            world,
            traced: 0,
        }
    }

    /// Writes everything `batch` holds, in its order, and leaves it without writes.
    pub(super) fn write(&mut self, batch: &mut EncodedBatch) -> Result<(), RecordError> {
        for pending in batch.writes.drain(..) {
            match pending {
                PendingWrite::Encoded {
                    topic,
                    t,
                    start,
                    end,
                } => self.file.write_encoded(topic, t, &batch.data[start..end])?,
                PendingWrite::Trace(job) => self.trace(&job)?,
                PendingWrite::Evaluation(ev) => self.evaluation(&ev)?,
            }
        }
        Ok(())
    }

    /// The 3D replay of one episode, `dt` per trajectory step. The action is executed again
    /// with its trajectories (the YuMi's world draws no random numbers, so this is the same
    /// episode).
    fn trace(&mut self, job: &TraceJob) -> Result<(), RecordError> {
        let Some(arm) = self.world.embodiment().as_yumi() else {
            return Ok(());
        };
        let Some(scene) = self.scene.as_mut() else {
            return Ok(());
        };
        let dt = dt_ns(arm);
        let (episode, traces) = self
            .world
            .execute_traced(&job.action, &mut common::seeded_rng(0))?;
        fn view<'a>(
            job: &'a TraceJob,
            objects: &'a [[f64; 2]],
            held: Option<usize>,
            touches: &'a [[f64; 2]],
        ) -> TableView<'a> {
            TableView {
                objects,
                held,
                touches,
                goal: job.goal.as_ref().map(|(s, g)| (*s, g.as_slice())),
                label: &job.label,
            }
        }
        let initial = common::table::TableState::new(self.world.table()).objects;
        let mut touches: Vec<[f64; 2]> = Vec::new();
        let mut held: Option<usize> = None;
        let mut t = job.t0;
        self.file.write(
            scene::TABLE,
            t,
            &scene.table_update(t, &view(job, &initial, None, &[])),
            true,
        )?;
        scene.pose(arm, &arm.spec().start);
        self.file.write(scene::TF, t, &scene.transforms(t), true)?;
        self.file
            .write(scene::ARM, t, &scene.arm_update(t, held), true)?;
        for (k, trace) in traces.iter().enumerate() {
            for q in trace {
                t += dt;
                scene.pose(arm, q);
                self.file.write(scene::TF, t, &scene.transforms(t), true)?;
            }
            let Some(step) = episode.steps.get(k) else {
                break;
            };
            if let Some(p) = step.touch {
                touches.push(p);
            }
            let before = held;
            match step.effect {
                Some(common::table::TouchEffect::Pick(i)) => held = Some(i),
                Some(common::table::TouchEffect::Place(_)) => held = None,
                _ => {}
            }
            if held != before {
                self.file
                    .write(scene::ARM, t, &scene.arm_update(t, held), true)?;
            }
            self.file.write(
                scene::TABLE,
                t,
                &scene.table_update(t, &view(job, &step.objects, held, &touches)),
                true,
            )?;
        }
        self.traced += 1;
        Ok(())
    }

    fn evaluation(&mut self, e: &EvaluationJob) -> Result<(), RecordError> {
        self.file.write(
            messages::EVALUATION,
            e.t,
            &EvaluationMsg {
                iteration: e.iteration,
                coverage: messages::errors_map(&e.coverage),
                execution: messages::errors_map(&e.execution),
            },
            false,
        )?;
        self.file.add_interest_map(&e.map.strategies)?;
        self.file.write(messages::INTEREST_MAP, e.t, &e.map, false)
    }

    /// Closes the file.
    pub(super) fn finish(self) -> Result<RecordSummary, RecordError> {
        self.file.finish(self.traced)
    }
}

/// The writer thread's body: writes every batch it receives until the recorder hangs up, then
/// closes the file.
pub(super) fn write_loop(
    mut writer: RecordWriter,
    rx: Receiver<EncodedBatch>,
    recycle: Sender<EncodedBatch>,
) -> Result<RecordSummary, RecordError> {
    let mut result = Ok(());
    // On an error, keep draining the channel so that the learner never blocks on a full queue;
    // the error comes back from `finish`.
    for mut batch in rx {
        if result.is_ok() {
            result = writer.write(&mut batch);
        }
        // Emptied batches go back to the learner's side: its buffers are reused, never
        // allocated (and their pages faulted in) again.
        batch.clear();
        let _ = recycle.send(batch);
    }
    result?;
    writer.finish()
}
