//! The learner's handle on a run's record: it wraps the run's teachers, encodes each episode
//! and hands full batches to the writer thread.

use super::batch::{EncodedBatch, EvaluationJob, PendingWrite, BATCH_EPISODES};
use super::config::RecordConfig;
use super::encoder::{EpisodeEncoder, EpisodeView};
use super::mcap_file::{McapFile, RecordSummary};
use super::recording_teacher::{AnsweredRequests, RecordingTeacher};
use super::snapshot::interest_map_snapshot;
use super::writer::{write_loop, RecordWriter};
use super::{messages, scene, RecordError};
use agents::evaluation::MeanErrors;
use agents::learner::{EpisodeReport, Learner};
use agents::strategy::StrategyKind;
use common::teacher::Teacher;
use common::World;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{channel, sync_channel, Receiver, SyncSender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// Batches queued for the writer thread before the learner waits for it.
const QUEUED_BATCHES: usize = 16;

/// What a run is, written as the file's `sgim.run` metadata record.
#[derive(Debug, Clone)]
pub struct RunMeta {
    pub setup: String,
    pub algorithm: String,
    pub run: usize,
    pub seed: u64,
    pub iterations: usize,
    pub evaluate_every: usize,
}

/// A strategy's kind as `/episodes` names it.
fn kind_name(k: StrategyKind) -> &'static str {
    match k {
        StrategyKind::AutonomousAction => "autonomous_action",
        StrategyKind::AutonomousProcedure => "autonomous_procedure",
        StrategyKind::MimicAction(_) => "action_teacher",
        StrategyKind::MimicProcedure(_) => "procedural_teacher",
    }
}

/// The channels of a learning run's record made with the file; `/interest_map`'s comes with the
/// first evaluation, whose snapshot names the learner's strategies (its schema declares them).
fn learner_topics(with_scene: bool) -> Vec<&'static str> {
    let mut t = vec![
        messages::EPISODES,
        messages::EVALUATION,
        messages::TEACHER_REQUESTS,
        messages::TEACHER_ANSWERS,
    ];
    if with_scene {
        t.extend([scene::ARM, scene::TABLE, scene::TF]);
    }
    t
}

/// Records one run into an MCAP file, from a writer thread of its own.
pub struct Recorder {
    path: PathBuf,
    encoder: EpisodeEncoder,
    tx: Option<SyncSender<EncodedBatch>>,
    /// Batches the writer has emptied, for `pending` to reuse.
    recycled: Receiver<EncodedBatch>,
    thread: Option<JoinHandle<Result<RecordSummary, RecordError>>>,
    answered: AnsweredRequests,
    /// (name, kind) of the learner's strategies, by index.
    strategies: Vec<(String, StrategyKind)>,
    /// The batch being filled, handed over when it holds `BATCH_EPISODES` episodes.
    pending: EncodedBatch,
    /// Time spent in the recorder on the learner's thread.
    learner_time: std::time::Duration,
}

impl Recorder {
    /// Creates `path` (errors now, before any learning) and starts the writer thread.
    pub fn create(
        path: &Path,
        world: &World,
        meta: &RunMeta,
        config: &RecordConfig,
    ) -> Result<Recorder, RecordError> {
        let with_scene = world.embodiment().as_yumi().is_some() && config.trace_every > 0;
        let mut metadata = BTreeMap::new();
        metadata.insert("setup".into(), meta.setup.clone());
        metadata.insert("algorithm".into(), meta.algorithm.clone());
        metadata.insert("run".into(), meta.run.to_string());
        metadata.insert("seed".into(), meta.seed.to_string());
        metadata.insert("iterations".into(), meta.iterations.to_string());
        metadata.insert("evaluate_every".into(), meta.evaluate_every.to_string());
        metadata.insert("trace_every".into(), config.trace_every.to_string());
        metadata.insert(
            "spaces".into(),
            world
                .spaces()
                .iter()
                .map(|s| s.name())
                .collect::<Vec<_>>()
                .join(","),
        );
        let file = McapFile::create(
            path,
            &learner_topics(with_scene),
            world.spaces(),
            metadata,
            config.live.clone(),
        )?;
        let writer = RecordWriter::new(file, world.clone(), config.trace_every);
        let (tx, rx) = sync_channel(QUEUED_BATCHES);
        let (recycle, recycled) = channel();
        let thread = std::thread::Builder::new()
            .name("sgim-record".into())
            .spawn(move || write_loop(writer, rx, recycle))
            .map_err(|e| RecordError::Thread {
                file: path.to_path_buf(),
                message: e.to_string(),
            })?;
        Ok(Recorder {
            path: path.to_path_buf(),
            encoder: EpisodeEncoder::new(world.clone(), config.trace_every),
            tx: Some(tx),
            recycled,
            thread: Some(thread),
            answered: Arc::new(Mutex::new(Vec::new())),
            strategies: Vec::new(),
            pending: EncodedBatch::default(),
            learner_time: std::time::Duration::ZERO,
        })
    }

    /// The run's teachers, wrapped so that every request and answer reaches the record.
    pub fn teachers(&self, teachers: &[Arc<dyn Teacher>]) -> Vec<Arc<dyn Teacher>> {
        teachers
            .iter()
            .map(|t| {
                Arc::new(RecordingTeacher::new(t.clone(), self.answered.clone()))
                    as Arc<dyn Teacher>
            })
            .collect()
    }

    /// Hands the pending batch to the writer thread and starts another.
    fn flush(&mut self) {
        let fresh = self.recycled.try_recv().unwrap_or_default();
        let batch = std::mem::replace(&mut self.pending, fresh);
        // A closed channel means the thread stopped on an error, which `finish` returns.
        if let Some(tx) = &self.tx {
            if tx.send(batch).is_err() {
                self.tx = None;
            }
        }
    }

    /// Names the learner's strategies (before its first episode).
    pub fn start(&mut self, learner: &Learner) {
        self.strategies = learner
            .strategies()
            .iter()
            .map(|s| (s.name.clone(), s.kind))
            .collect();
    }

    /// Records an episode, with the teacher exchanges made since the last one.
    pub fn episode(&mut self, report: &EpisodeReport) {
        let start = std::time::Instant::now();
        let answered =
            std::mem::take(&mut *self.answered.lock().unwrap_or_else(|p| p.into_inner()));
        let unknown;
        let (name, kind) = match self.strategies.get(report.strategy) {
            Some((n, k)) => (n.as_str(), *k),
            None => {
                unknown = report.strategy.to_string();
                (unknown.as_str(), StrategyKind::AutonomousAction)
            }
        };
        let teacher = match kind {
            StrategyKind::MimicAction(_) | StrategyKind::MimicProcedure(_) => Some(name),
            _ => None,
        };
        let view = EpisodeView {
            iteration: report.iteration,
            goal: Some((report.space, &report.goal)),
            strategy: name,
            kind: kind_name(kind),
            teacher,
            teacher_failed: report.teacher_failed.as_deref(),
            action: &report.action,
            procedure: report.procedure.as_ref(),
            episode: &report.episode,
        };
        self.encoder.episode(&view, &answered, &mut self.pending);
        if self.pending.episodes >= BATCH_EPISODES {
            self.flush();
        }
        self.learner_time += start.elapsed();
    }

    /// Notes an iteration that made no episode (a learner that does not explore): one second
    /// of log time, as an episode's.
    pub fn idle(&mut self) {
        self.encoder.idle();
    }

    /// Records an evaluation and a snapshot of the interest map.
    pub fn evaluation(
        &mut self,
        iteration: usize,
        coverage: &MeanErrors,
        execution: &MeanErrors,
        learner: &Learner,
    ) {
        let start = std::time::Instant::now();
        let map = interest_map_snapshot(
            iteration,
            learner.interest_map(),
            learner.strategies(),
            &self.encoder.world,
        );
        self.pending
            .writes
            .push(PendingWrite::Evaluation(EvaluationJob {
                t: self.encoder.clock_ns,
                iteration,
                coverage: coverage.clone(),
                execution: execution.clone(),
                map,
            }));
        self.learner_time += start.elapsed();
    }

    /// Waits for the writer thread and closes the file.
    pub fn finish(mut self) -> Result<RecordSummary, RecordError> {
        self.close()
    }

    fn close(&mut self) -> Result<RecordSummary, RecordError> {
        self.flush();
        self.tx = None;
        let Some(thread) = self.thread.take() else {
            return Err(RecordError::Thread {
                file: self.path.clone(),
                message: "already finished".into(),
            });
        };
        let mut summary = thread.join().map_err(|_| RecordError::Thread {
            file: self.path.clone(),
            message: "the writer thread panicked".into(),
        })??;
        summary.learner_seconds = self.learner_time.as_secs_f64();
        Ok(summary)
    }
}

impl Drop for Recorder {
    /// A run that stops early (a learner error) still leaves a complete file of what it did.
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.close();
        }
    }
}
