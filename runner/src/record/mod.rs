//! A run's record: `run.mcap` beside its CSV files, for looking at a learning run in Foxglove
//! rather than reading it.
//!
//! Channels (JSON messages, a jsonschema per channel, zstd chunks):
//! - `/episodes`: every episode's goal, space, strategy, teacher, primitives, procedure, every
//!   step's touch, effect and the outcomes it reached or changed, and what the action reached;
//! - `/evaluation`: the coverage and execution errors at every evaluation, overall and per space;
//! - `/interest_map`: a snapshot of the interest map at every evaluation (regions, their bounds
//!   and their interest per strategy);
//! - `/teachers/requests` and `/teachers/answers`: every demonstration request and its answer;
//! - for a YuMi setup, on a subset of the episodes ([`RecordConfig::trace_every`]), the 3D replay
//!   channels of [`scene`] (`/scene/arm`, `/scene/table`, `/tf`).
//!
//! Log times are simulated time: an episode takes one second, and an episode replayed in 3D
//! takes one DMP duration per primitive (1 s in the setups) plus a second, its trajectory
//! steps `dt` apart (0.01 s), so that Foxglove plays the replays at real speed. Times start at
//! 0 and never come from the clock: one seed gives one file.
//!
//! The learner's loop does no I/O here. [`Recorder`] writes each episode's JSON into an
//! in-memory batch while the episode is still in the learner's cache (a few microseconds), and
//! hands full batches to a writer thread that compresses, writes and replays the traced
//! episodes in 3D. Handing over the episode reports themselves was measured to cost 40 % more
//! CPU: the writer then reads another core's fresh data and frees its allocations
//! (docs/records.md). Teacher
//! exchanges are caught by wrapping the run's teachers ([`Recorder::teachers`]), so the learner
//! knows nothing of the record.

pub mod messages;
pub mod scene;

use agents::evaluation::MeanErrors;
use agents::interest_map::InterestMap;
use agents::learner::{EpisodeReport, Learner};
use agents::strategy::{Strategy, StrategyKind};
use common::teacher::{Demo, Procedure, Teacher, TeacherError, TeacherInfo};
use common::{Action, Episode, Setup, Space, World, WorldError};
use messages::{
    AnswerMsg, EpisodeMsg, EvaluationMsg, InterestMapMsg, RegionMsg, RequestMsg, SpaceMapMsg,
};
use scene::{Scene, TableView};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{channel, sync_channel, Receiver, Sender, SyncSender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use thiserror::Error;

/// Bumped whenever a channel's message layout changes.
pub const FORMAT_VERSION: u32 = 1;

/// The 3D replay's default: one episode in 1,000 (25 of a 25,000-iteration run, 10 of each
/// quickstart run). Replays are a third of a record's bytes at one in 500; see docs/records.md
/// for the measured sizes and costs.
pub const DEFAULT_TRACE_EVERY: usize = 1000;

/// Episodes handed to the writer thread at once: waking a thread costs tens of microseconds on a
/// busy machine (measured: 35 us per episode when each was sent alone), a batch pays it once.
const BATCH: usize = 64;
/// Batches queued for the writer thread before the learner waits for it.
const QUEUE: usize = 16;

#[derive(Debug, Error)]
pub enum RecordError {
    #[error("{file}: cannot create: {source}")]
    Create {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: cannot write the MCAP record: {message}")]
    Mcap { file: PathBuf, message: String },
    #[error("{file}: the recording thread stopped: {message}")]
    Thread { file: PathBuf, message: String },
    #[error("the recorded action: {0}")]
    World(#[from] WorldError),
}

/// Whether and how runs are recorded: the `[record]` table of an experiment file, or the flags
/// `--no-record` and `--trace-every` of `sgim run`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordConfig {
    /// Write run.mcap in each run's folder.
    pub enabled: bool,
    /// The 3D replay channels for every Nth episode (iterations 0, N, 2N, ...); 0: none.
    pub trace_every: usize,
}

impl Default for RecordConfig {
    fn default() -> Self {
        RecordConfig {
            enabled: true,
            trace_every: DEFAULT_TRACE_EVERY,
        }
    }
}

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

/// What a finished record holds.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordSummary {
    pub path: PathBuf,
    pub bytes: u64,
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
    pub traced_episodes: usize,
    /// CPU time of the writer thread (Linux; `None` elsewhere): what recording costs a machine
    /// whose cores are all busy.
    pub writer_cpu_seconds: Option<f64>,
    /// Time the learner's thread spent handing items to the recorder, waits on a full queue
    /// included: what recording costs a run when a core is free for the writer.
    pub learner_seconds: f64,
}

/// This thread's CPU time from /proc (Linux), in seconds.
fn thread_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    // Fields after the command name (which may hold spaces) : state is field 3, utime 14, stime 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    // USER_HZ is 100 on every Linux this project runs on.
    Some(ticks / 100.0)
}

/// One demonstration request and its answer.
#[derive(Debug, Clone)]
pub struct Exchange {
    pub teacher: String,
    pub space: Space,
    pub goal: Vec<f64>,
    pub answer: Result<Demo, String>,
}

/// A teacher that notes every request and answer for the record, and otherwise is its inner
/// teacher.
struct RecordingTeacher {
    inner: Arc<dyn Teacher>,
    log: Arc<Mutex<Vec<Exchange>>>,
}

impl Teacher for RecordingTeacher {
    fn info(&self) -> &TeacherInfo {
        self.inner.info()
    }

    fn demonstrate(&self, space: Space, goal: &[f64]) -> Result<Demo, TeacherError> {
        let answer = self.inner.demonstrate(space, goal);
        let e = Exchange {
            teacher: self.inner.info().name.clone(),
            space,
            goal: goal.to_vec(),
            answer: answer.clone().map_err(|e| e.to_string()),
        };
        self.log.lock().unwrap_or_else(|p| p.into_inner()).push(e);
        answer
    }

    fn repertoire(&self) -> Vec<Demo> {
        self.inner.repertoire()
    }
}

fn mcap_err(file: &Path, e: impl std::fmt::Display) -> RecordError {
    RecordError::Mcap {
        file: file.to_path_buf(),
        message: e.to_string(),
    }
}

/// The MCAP file and its channels.
struct Sink {
    w: mcap::Writer<BufWriter<std::fs::File>>,
    path: PathBuf,
    /// (topic, channel id, messages written)
    channels: Vec<(&'static str, u16, u32)>,
    buf: Vec<u8>,
}

impl Sink {
    fn create(
        path: &Path,
        topics: &[&'static str],
        metadata: BTreeMap<String, String>,
    ) -> Result<Sink, RecordError> {
        let file = std::fs::File::create(path).map_err(|source| RecordError::Create {
            file: path.to_path_buf(),
            source,
        })?;
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            // One thread per record: zstd's own workers would take the cores the runs use.
            .compression_threads(0)
            .compression_level(1)
            .create(BufWriter::new(file))
            .map_err(|e| mcap_err(path, e))?;
        let mut channels = Vec::new();
        for &topic in topics {
            let (name, schema) = messages::schema(topic)
                .or_else(|| scene::schema(topic))
                .ok_or_else(|| mcap_err(path, format!("no schema for {topic}")))?;
            let text = serde_json::to_vec(&schema).map_err(|e| mcap_err(path, e))?;
            let sid = w
                .add_schema(name, "jsonschema", &text)
                .map_err(|e| mcap_err(path, e))?;
            let cid = w
                .add_channel(sid, topic, "json", &BTreeMap::new())
                .map_err(|e| mcap_err(path, e))?;
            channels.push((topic, cid, 0));
        }
        w.write_metadata(&mcap::records::Metadata {
            name: "sgim.run".into(),
            metadata,
        })
        .map_err(|e| mcap_err(path, e))?;
        Ok(Sink {
            w,
            path: path.to_path_buf(),
            channels,
            buf: Vec::with_capacity(4096),
        })
    }

    /// Writes a message already encoded as JSON.
    fn write_raw(&mut self, topic: &str, t_ns: u64, data: &[u8]) -> Result<(), RecordError> {
        let Some(ch) = self.channels.iter_mut().find(|c| c.0 == topic) else {
            return Ok(());
        };
        self.w
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: ch.1,
                    sequence: ch.2,
                    log_time: t_ns,
                    publish_time: t_ns,
                },
                data,
            )
            .map_err(|e| mcap_err(&self.path, e))?;
        ch.2 += 1;
        Ok(())
    }

    /// Writes a message: coordinates to five decimals (`short`, the 3D channels), or every
    /// number in full (evaluations).
    fn write<T: Serialize>(
        &mut self,
        topic: &str,
        t_ns: u64,
        msg: &T,
        short: bool,
    ) -> Result<(), RecordError> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        let encoded = if short {
            messages::to_writer(&mut buf, msg)
        } else {
            serde_json::to_writer(&mut buf, msg)
        };
        let r = encoded
            .map_err(|e| mcap_err(&self.path, e))
            .and_then(|()| self.write_raw(topic, t_ns, &buf));
        self.buf = buf;
        r
    }

    fn finish(mut self, traced_episodes: usize) -> Result<RecordSummary, RecordError> {
        self.w.finish().map_err(|e| mcap_err(&self.path, e))?;
        drop(self.w);
        let bytes = std::fs::metadata(&self.path).map_or(0, |m| m.len());
        Ok(RecordSummary {
            path: self.path,
            bytes,
            messages: self
                .channels
                .iter()
                .map(|c| (c.0.to_string(), c.2 as u64))
                .collect(),
            traced_episodes,
            writer_cpu_seconds: thread_cpu_seconds(),
            learner_seconds: 0.0,
        })
    }
}

/// One episode as the record sees it, whether a learner's or a given action's.
struct EpisodeView<'a> {
    iteration: usize,
    goal: Option<(Space, &'a [f64])>,
    strategy: &'a str,
    kind: &'static str,
    teacher: Option<&'a str>,
    teacher_failed: Option<&'a str>,
    action: &'a Action,
    procedure: Option<&'a Procedure>,
    episode: &'a Episode,
}

fn kind_name(k: StrategyKind) -> &'static str {
    match k {
        StrategyKind::AutonomousAction => "autonomous_action",
        StrategyKind::AutonomousProcedure => "autonomous_procedure",
        StrategyKind::MimicAction(_) => "action_teacher",
        StrategyKind::MimicProcedure(_) => "procedural_teacher",
    }
}

/// Simulated time given to an episode that is not replayed in 3D.
const SECOND: u64 = 1_000_000_000;

/// An episode to replay in 3D, from `t0`.
struct TraceJob {
    t0: u64,
    action: Action,
    goal: Option<(Space, Vec<f64>)>,
    label: String,
}

struct EvaluationItem {
    t: u64,
    iteration: usize,
    coverage: MeanErrors,
    execution: MeanErrors,
    map: InterestMapMsg,
}

/// What a batch holds, in log-time order.
enum Entry {
    /// A message encoded in the batch's `data[start..end]`.
    Msg {
        topic: &'static str,
        t: u64,
        start: usize,
        end: usize,
    },
    Trace(TraceJob),
    Evaluation(EvaluationItem),
}

/// Messages encoded by the learner's side, and the work left for the writer.
struct Batch {
    data: Vec<u8>,
    entries: Vec<Entry>,
    episodes: usize,
}

impl Default for Batch {
    fn default() -> Self {
        // Room for a batch of long procedural episodes without growing.
        Batch {
            data: Vec::with_capacity(BATCH * 4096),
            entries: Vec::with_capacity(2 * BATCH),
            episodes: 0,
        }
    }
}

impl Batch {
    fn push<T: Serialize>(&mut self, topic: &'static str, t: u64, msg: &T) {
        let start = self.data.len();
        // Writing JSON into a Vec fails only for maps with non-string keys, which no message
        // has: such a message would be dropped, never half-written.
        if messages::to_writer(&mut self.data, msg).is_ok() {
            self.entries.push(Entry::Msg {
                topic,
                t,
                start,
                end: self.data.len(),
            });
        } else {
            self.data.truncate(start);
        }
    }
}

/// The learner's side: the simulated clock and the episodes' encoding.
struct Encoder {
    world: World,
    /// Whether traced episodes are replayed (a YuMi world and `trace_every > 0`).
    replays: bool,
    trace_every: usize,
    clock_ns: u64,
    /// One primitive's duration on the robot.
    primitive_ns: u64,
}

impl Encoder {
    fn new(world: World, trace_every: usize) -> Encoder {
        let yumi = world.embodiment().as_yumi();
        let primitive_ns = yumi.map_or(SECOND, |arm| {
            let dmp = arm.spec().dmp;
            dt_ns(arm) * dmp.steps() as u64
        });
        Encoder {
            replays: yumi.is_some() && trace_every > 0,
            world,
            trace_every,
            clock_ns: 0,
            primitive_ns,
        }
    }

    fn episode(&mut self, v: &EpisodeView, exchanges: &[Exchange], out: &mut Batch) {
        let t0 = self.clock_ns;
        let traced = self.replays && v.iteration.is_multiple_of(self.trace_every.max(1));
        self.clock_ns += if traced {
            // Room for every primitive at real speed, and a second to look at the end.
            v.action.len() as u64 * self.primitive_ns + SECOND
        } else {
            SECOND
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
                procedure: v.procedure,
                steps: messages::StepsMsg(v.episode),
                outcomes: messages::OutcomesMsg(&final_outcomes),
                goal_distance: v
                    .goal
                    .and_then(|(s, g)| messages::goal_distance(&self.world, v.episode, s, g))
                    .map(|d| d as f32),
                collided: v.episode.collided(),
            },
        );
        for e in exchanges {
            out.push(
                messages::TEACHER_REQUESTS,
                t0,
                &RequestMsg {
                    iteration: v.iteration,
                    teacher: &e.teacher,
                    space: e.space,
                    goal: messages::Dec5(&e.goal),
                },
            );
            out.push(
                messages::TEACHER_ANSWERS,
                t0,
                &AnswerMsg::new(v.iteration, &e.teacher, e.space, &e.answer),
            );
        }
        if traced {
            out.entries.push(Entry::Trace(TraceJob {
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

fn dt_ns(arm: &common::embodiment::YumiArm) -> u64 {
    (arm.spec().dmp.dt * 1e9).round().max(1.0) as u64
}

/// The writer's side: the file and the 3D scene.
struct Track {
    sink: Sink,
    world: World,
    scene: Option<Scene>,
    traced: usize,
}

impl Track {
    fn new(sink: Sink, world: World, trace_every: usize) -> Track {
        let yumi = world.embodiment().as_yumi();
        Track {
            scene: yumi.filter(|_| trace_every > 0).map(Scene::new),
            sink,
            world,
            traced: 0,
        }
    }

    fn write(&mut self, batch: &mut Batch) -> Result<(), RecordError> {
        for e in batch.entries.drain(..) {
            match e {
                Entry::Msg {
                    topic,
                    t,
                    start,
                    end,
                } => self.sink.write_raw(topic, t, &batch.data[start..end])?,
                Entry::Trace(job) => self.trace(&job)?,
                Entry::Evaluation(ev) => self.evaluation(&ev)?,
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
        self.sink.write(
            scene::TABLE,
            t,
            &scene.table_update(t, &view(job, &initial, None, &[])),
            true,
        )?;
        scene.pose(arm, &arm.spec().start);
        self.sink.write(scene::TF, t, &scene.transforms(t), true)?;
        self.sink
            .write(scene::ARM, t, &scene.arm_update(t, held), true)?;
        for (k, trace) in traces.iter().enumerate() {
            for q in trace {
                t += dt;
                scene.pose(arm, q);
                self.sink.write(scene::TF, t, &scene.transforms(t), true)?;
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
                self.sink
                    .write(scene::ARM, t, &scene.arm_update(t, held), true)?;
            }
            self.sink.write(
                scene::TABLE,
                t,
                &scene.table_update(t, &view(job, &step.objects, held, &touches)),
                true,
            )?;
        }
        self.traced += 1;
        Ok(())
    }

    fn evaluation(&mut self, e: &EvaluationItem) -> Result<(), RecordError> {
        self.sink.write(
            messages::EVALUATION,
            e.t,
            &EvaluationMsg {
                iteration: e.iteration,
                coverage: messages::errors_map(&e.coverage),
                execution: messages::errors_map(&e.execution),
            },
            false,
        )?;
        self.sink.write(messages::INTEREST_MAP, e.t, &e.map, false)
    }
}

fn learner_topics(with_scene: bool) -> Vec<&'static str> {
    let mut t = vec![
        messages::EPISODES,
        messages::EVALUATION,
        messages::INTEREST_MAP,
        messages::TEACHER_REQUESTS,
        messages::TEACHER_ANSWERS,
    ];
    if with_scene {
        t.extend([scene::ARM, scene::TABLE, scene::TF]);
    }
    t
}

fn write_loop(
    mut track: Track,
    rx: Receiver<Batch>,
    recycle: Sender<Batch>,
) -> Result<RecordSummary, RecordError> {
    let mut result = Ok(());
    // On an error, keep draining the channel so that the learner never blocks on a full queue;
    // the error comes back from `finish`.
    for mut batch in rx {
        if result.is_ok() {
            result = track.write(&mut batch);
        }
        // Emptied batches go back to the learner's side: its buffers are reused, never
        // allocated (and their pages faulted in) again.
        batch.data.clear();
        batch.entries.clear();
        batch.episodes = 0;
        let _ = recycle.send(batch);
    }
    result?;
    let traced = track.traced;
    track.sink.finish(traced)
}

/// Records one run into an MCAP file, from a writer thread of its own.
pub struct Recorder {
    path: PathBuf,
    encoder: Encoder,
    tx: Option<SyncSender<Batch>>,
    recycled: Receiver<Batch>,
    thread: Option<JoinHandle<Result<RecordSummary, RecordError>>>,
    log: Arc<Mutex<Vec<Exchange>>>,
    /// (name, kind) of the learner's strategies, by index.
    strategies: Vec<(String, StrategyKind)>,
    pending: Batch,
    busy: std::time::Duration,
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
        let mut md = BTreeMap::new();
        md.insert("format".into(), FORMAT_VERSION.to_string());
        md.insert("setup".into(), meta.setup.clone());
        md.insert("algorithm".into(), meta.algorithm.clone());
        md.insert("run".into(), meta.run.to_string());
        md.insert("seed".into(), meta.seed.to_string());
        md.insert("iterations".into(), meta.iterations.to_string());
        md.insert("evaluate_every".into(), meta.evaluate_every.to_string());
        md.insert("trace_every".into(), config.trace_every.to_string());
        md.insert(
            "spaces".into(),
            world
                .spaces()
                .iter()
                .map(|s| s.name())
                .collect::<Vec<_>>()
                .join(","),
        );
        let sink = Sink::create(path, &learner_topics(with_scene), md)?;
        let track = Track::new(sink, world.clone(), config.trace_every);
        let (tx, rx) = sync_channel(QUEUE);
        let (recycle, recycled) = channel();
        let thread = std::thread::Builder::new()
            .name("sgim-record".into())
            .spawn(move || write_loop(track, rx, recycle))
            .map_err(|e| RecordError::Thread {
                file: path.to_path_buf(),
                message: e.to_string(),
            })?;
        Ok(Recorder {
            path: path.to_path_buf(),
            encoder: Encoder::new(world.clone(), config.trace_every),
            tx: Some(tx),
            recycled,
            thread: Some(thread),
            log: Arc::new(Mutex::new(Vec::new())),
            strategies: Vec::new(),
            pending: Batch::default(),
            busy: std::time::Duration::ZERO,
        })
    }

    /// The run's teachers, wrapped so that every request and answer reaches the record.
    pub fn teachers(&self, teachers: &[Arc<dyn Teacher>]) -> Vec<Arc<dyn Teacher>> {
        teachers
            .iter()
            .map(|t| {
                Arc::new(RecordingTeacher {
                    inner: t.clone(),
                    log: self.log.clone(),
                }) as Arc<dyn Teacher>
            })
            .collect()
    }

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
        let exchanges = std::mem::take(&mut *self.log.lock().unwrap_or_else(|p| p.into_inner()));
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
        let v = EpisodeView {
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
        self.encoder.episode(&v, &exchanges, &mut self.pending);
        if self.pending.episodes >= BATCH {
            self.flush();
        }
        self.busy += start.elapsed();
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
        let map = snapshot(
            iteration,
            learner.interest_map(),
            learner.strategies(),
            &self.encoder.world,
        );
        self.pending.entries.push(Entry::Evaluation(EvaluationItem {
            t: self.encoder.clock_ns,
            iteration,
            coverage: coverage.clone(),
            execution: execution.clone(),
            map,
        }));
        self.busy += start.elapsed();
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
        summary.learner_seconds = self.busy.as_secs_f64();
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

/// The interest map's regions, bounds in each space's units.
pub fn snapshot(
    iteration: usize,
    map: &InterestMap,
    strategies: &[Strategy],
    world: &World,
) -> InterestMapMsg {
    let spaces = world
        .spaces()
        .iter()
        .map(|&s| {
            let b = world.bounds(s);
            let d = s.dims();
            let regions: Vec<RegionMsg> = map
                .regions(s)
                .iter()
                .map(|r| RegionMsg {
                    low: b.denormalise(&r.low)[..d]
                        .iter()
                        .map(|&v| v as f32)
                        .collect(),
                    high: b.denormalise(&r.high)[..d]
                        .iter()
                        .map(|&v| v as f32)
                        .collect(),
                    points: r.len(),
                    interest: (0..strategies.len())
                        .map(|i| r.interest(i) as f32)
                        .collect(),
                })
                .collect();
            let n = regions.len().max(1) as f64;
            let mean_interest = strategies
                .iter()
                .enumerate()
                .map(|(i, st)| {
                    let sum: f64 = regions.iter().map(|r| r.interest[i] as f64).sum();
                    (st.name.clone(), sum / n)
                })
                .collect();
            SpaceMapMsg {
                space: s,
                region_count: regions.len(),
                mean_interest,
                regions,
            }
        })
        .collect();
    InterestMapMsg {
        iteration,
        strategies: strategies.iter().map(|s| s.name.clone()).collect(),
        spaces,
    }
}

/// Records one action of a setup, executed from the reset state, with its 3D replay when the
/// setup's arm is a YuMi: what `sgim record` writes.
pub fn record_action(
    path: &Path,
    setup: &Setup,
    action: &Action,
    seed: u64,
) -> Result<(Episode, RecordSummary), RecordError> {
    let world = setup.world();
    let episode = world.execute(action, &mut common::seeded_rng(seed))?;
    let with_scene = world.embodiment().as_yumi().is_some();
    let mut md = BTreeMap::new();
    md.insert("format".into(), FORMAT_VERSION.to_string());
    md.insert("setup".into(), setup.name.clone());
    md.insert("seed".into(), seed.to_string());
    let topics: Vec<&'static str> = if with_scene {
        vec![messages::EPISODES, scene::ARM, scene::TABLE, scene::TF]
    } else {
        vec![messages::EPISODES]
    };
    let sink = Sink::create(path, &topics, md)?;
    let mut track = Track::new(sink, world.clone(), 1);
    let mut encoder = Encoder::new(world.clone(), 1);
    let mut batch = Batch::default();
    encoder.episode(
        &EpisodeView {
            iteration: 0,
            goal: None,
            strategy: "given",
            kind: "given",
            teacher: None,
            teacher_failed: None,
            action,
            procedure: None,
            episode: &episode,
        },
        &[],
        &mut batch,
    );
    track.write(&mut batch)?;
    let traced = track.traced;
    let summary = track.sink.finish(traced)?;
    Ok((episode, summary))
}
