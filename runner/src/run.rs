//! One run: a learner of one algorithm in one setup for N iterations, evaluated every E, built
//! with [`Run`]: what it is given (a transferred dataset, a recorder, checkpoints, a checkpoint to
//! resume, a hook, an output folder) is said once, and the same loop runs for `sgim run`,
//! `sgim experiment`, the fleet agent and the physical agent.
//!
//! ```no_run
//! # fn demo(ctx: &runner::RunContext, spec: &runner::RunSpec) -> Result<(), runner::RunError> {
//! let done = runner::Run::new(ctx, spec).into_folder(std::path::Path::new("out")).execute()?;
//! println!("{} iterations", done.output.iterations);
//! # Ok(()) }
//! ```

use crate::checkpoint::{self, Checkpoint, CheckpointError, RunIdentity};
use crate::context::{RunContext, RunRows, RunSpec};
use crate::error::RunError;
use crate::outputs::{self, RunOutput};
use crate::record::{RecordConfig, Recorder, RunMeta};
use agents::evaluation;
use agents::testbench::Goal;
use agents::{Learner, ProcedureRecord, Route};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The default [`CheckpointConfig::share`]: a crash loses at most a tenth of a long run, whose
/// checkpoints then cost a bounded share of it.
pub const DEFAULT_CHECKPOINT_SHARE: f64 = 0.1;

/// Where and how often a run writes its checkpoint ([`crate::checkpoint`]).
#[derive(Debug, Clone, Default)]
pub struct CheckpointConfig {
    /// The folder of `checkpoint.bin` (a run's output folder).
    pub dir: PathBuf,
    /// With `share` 0, a checkpoint after every multiple of `every` iterations; otherwise once
    /// `every` iterations, and `share` of the iterations done, have passed since the last one
    /// ([`CheckpointConfig::due`]). `every` 0: only when the hook stops the run. And one when
    /// the hook stops the run (SIGINT, SIGTERM). Never after the last iteration.
    pub every: usize,
    /// At least 0 and below 1. A checkpoint holds the whole memory, so that one every `every`
    /// iterations would cost a long run more an iteration the longer it runs: spaced by a share
    /// of the iterations done (past `every / share` iterations), their cost an iteration stays
    /// bounded, and a crash loses at most that share of the run.
    pub share: f64,
    /// Stored with the checkpoint for the caller (`sgim run` keeps its flags there).
    pub args: Vec<(String, String)>,
}

impl CheckpointConfig {
    /// Whether a checkpoint is due after iteration `it`, the last one written (or resumed
    /// from) after iteration `last` (0 for none).
    pub fn due(&self, it: usize, last: usize) -> bool {
        if self.every == 0 {
            return false;
        }
        // NaN as 0: every `every` iterations.
        if self.share.is_nan() || self.share <= 0.0 {
            return it.is_multiple_of(self.every);
        }
        let since = it.saturating_sub(last);
        since >= self.every && since as f64 >= self.share * it as f64
    }

    /// `share` checked: at least 0 and below 1 (at 1, no checkpoint would be due after the
    /// first).
    pub fn check_share(share: f64) -> Result<f64, String> {
        if (0.0..1.0).contains(&share) {
            Ok(share)
        } else {
            Err(format!(
                "the checkpoints' share of the iterations done must be at least 0 and below 1, \
                 not {share}"
            ))
        }
    }
}

/// What checkpointing cost a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CheckpointStats {
    pub written: usize,
    pub last_bytes: u64,
    pub last_write_seconds: f64,
    pub write_seconds: f64,
    /// The iterations done by the checkpoint this run resumed from.
    pub resumed_from: Option<usize>,
}

/// A finished run: its output, what checkpointing cost, and its summary.json object (written
/// into the run's folder when it has one; the caller may add fields and write it again).
#[derive(Debug)]
pub struct Finished {
    pub output: RunOutput,
    pub checkpoints: CheckpointStats,
    pub summary: Value,
}

/// How a run is recorded.
enum Recording<'a> {
    Off,
    /// A recorder the caller made and finishes (an experiment's).
    Given(&'a mut Recorder),
    /// run.mcap (or a resumed run's part) in the run's folder, made and finished by the run.
    InFolder(RecordConfig),
}

/// The hook a run calls after every iteration: it sees the learner (a fleet agent publishes its
/// new procedure records from there) and stops the run by returning false; the run then ends at
/// that iteration, evaluated, with its outputs complete for the iterations done.
pub type Hook<'a> = &'a mut dyn FnMut(&Learner, usize) -> bool;

/// One run, built up then executed: `Run::new(ctx, spec)`, the options it needs, `.execute()`.
pub struct Run<'a> {
    ctx: &'a RunContext,
    spec: &'a RunSpec,
    transfer: Option<&'a [ProcedureRecord]>,
    recording: Recording<'a>,
    checkpoints: Option<&'a CheckpointConfig>,
    resume: Option<Checkpoint>,
    hook: Option<Hook<'a>>,
    progress: Option<&'a mut dyn FnMut(usize)>,
    folder: Option<&'a Path>,
}

impl<'a> Run<'a> {
    /// A run of `spec` with `ctx`: not recorded, not checkpointed, into no folder.
    pub fn new(ctx: &'a RunContext, spec: &'a RunSpec) -> Run<'a> {
        Run {
            ctx,
            spec,
            transfer: None,
            recording: Recording::Off,
            checkpoints: None,
            resume: None,
            hook: None,
            progress: None,
            folder: None,
        }
    }

    /// SGIM-TL's transferred procedure dataset (refused by algorithms that take none).
    pub fn transfer(mut self, records: Option<&'a [ProcedureRecord]>) -> Self {
        self.transfer = records;
        self
    }

    /// Records into `recorder`, which the caller created and finishes, so that recording errors
    /// stay its own.
    pub fn recorder(mut self, recorder: &'a mut Recorder) -> Self {
        self.recording = Recording::Given(recorder);
        self
    }

    /// Records into the run's folder ([`Run::into_folder`]) as `config` says (not at all when
    /// it is disabled); summary.json then has a `record` section.
    pub fn record(mut self, config: &RecordConfig) -> Self {
        self.recording = match config.enabled {
            true => Recording::InFolder(config.clone()),
            false => Recording::Off,
        };
        self
    }

    /// Writes checkpoints as `config` says (`None`: none).
    pub fn checkpoints(mut self, config: Option<&'a CheckpointConfig>) -> Self {
        self.checkpoints = config;
        self
    }

    /// Goes on from a checkpoint, refused if another run wrote it. A resumed run ends with the
    /// outputs of an uninterrupted one.
    pub fn resume(mut self, checkpoint: Option<Checkpoint>) -> Self {
        self.resume = checkpoint;
        self
    }

    /// Called after every iteration; see [`Hook`].
    pub fn hook(mut self, hook: Hook<'a>) -> Self {
        self.hook = Some(hook);
        self
    }

    /// Called with the iterations done, every 100 iterations and at the last.
    pub fn progress(mut self, progress: &'a mut dyn FnMut(usize)) -> Self {
        self.progress = Some(progress);
        self
    }

    /// Writes the run's files into `dir`: its CSV files, summary.json and, when recorded there,
    /// run.mcap. A run that completes its iterations removes its checkpoint (its outputs are
    /// final); a stopped one keeps it.
    pub fn into_folder(mut self, dir: &'a Path) -> Self {
        self.folder = Some(dir);
        self
    }

    /// Runs it.
    pub fn execute(mut self) -> Result<Finished, RunError> {
        let Some(dir) = self.folder else {
            if matches!(self.recording, Recording::InFolder(_)) {
                return Err(RunError::RecordWithoutFolder);
            }
            let (output, checkpoints) = self.iterate(None)?;
            let summary = outputs::summary(&output);
            return Ok(Finished {
                output,
                checkpoints,
                summary,
            });
        };
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| RunError::Io { path, source }
        };
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let resumed_from = self.resume.as_ref().map(|c| c.done);
        let ((output, stats), record) = match std::mem::replace(&mut self.recording, Recording::Off)
        {
            Recording::InFolder(config) => {
                let file = dir.join(outputs::record_file(resumed_from));
                let mut recorder = Recorder::create(
                    &file,
                    self.ctx.setup.world(),
                    &record_meta(self.ctx, self.spec),
                    &config,
                )?;
                let r = match self.iterate(Some(&mut recorder)) {
                    Ok(r) => r,
                    // A checkpoint refused before the first iteration: no record part of a
                    // run that never went on is left in the folder.
                    Err(
                        e @ RunError::Checkpoint(
                            CheckpointError::OtherRun { .. } | CheckpointError::Unfit(_),
                        ),
                    ) => {
                        drop(recorder);
                        let _ = std::fs::remove_file(&file);
                        return Err(e);
                    }
                    Err(e) => return Err(e),
                };
                (r, Some(recorder.finish()?))
            }
            other => {
                self.recording = other;
                (self.iterate(None)?, None)
            }
        };
        outputs::write_outputs(dir, std::slice::from_ref(&output)).map_err(io(dir))?;
        let mut s = outputs::summary(&output);
        if let Some(r) = &record {
            s["record"] = json!({
                "file": r.path,
                "bytes": r.bytes,
                "traced_episodes": r.traced_episodes,
                "writer_cpu_seconds": r.writer_cpu_seconds,
                "learner_seconds": r.learner_seconds,
            });
        }
        if let Some(cfg) = self.checkpoints {
            let file = checkpoint::path_in(&cfg.dir);
            let complete = output.iterations == self.spec.iterations;
            if complete {
                match std::fs::remove_file(&file) {
                    Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                        return Err(RunError::Io {
                            path: file,
                            source: e,
                        })
                    }
                    _ => {}
                }
            }
            s["checkpoints"] = json!({
                "file": if complete { Value::Null } else { json!(file) },
                "every": cfg.every,
                "share": cfg.share,
                "written": stats.written,
                "last_bytes": stats.last_bytes,
                "last_write_seconds": stats.last_write_seconds,
                "write_seconds": stats.write_seconds,
                "resumed_from": stats.resumed_from,
            });
        } else if let Some(done) = resumed_from {
            s["checkpoints"] = json!({ "resumed_from": done });
        }
        outputs::write_summary(dir, &s)?;
        Ok(Finished {
            output,
            checkpoints: stats,
            summary: s,
        })
    }

    /// The learner made, started fresh or from the checkpoint, and run to its last iteration (or
    /// until the hook stops it). `folder_recorder`: the recorder [`Run::execute`] made in the
    /// folder, used in place of a given one.
    fn iterate(
        &mut self,
        folder_recorder: Option<&mut Recorder>,
    ) -> Result<(RunOutput, CheckpointStats), RunError> {
        let start = Instant::now();
        let (ctx, spec) = (self.ctx, self.spec);
        let mut recorder: Option<&mut Recorder> = match folder_recorder {
            Some(r) => Some(r),
            None => match &mut self.recording {
                Recording::Given(r) => Some(&mut **r),
                _ => None,
            },
        };
        let mut learner = new_learner(ctx, spec, self.transfer, recorder.as_deref())?;
        let identity = (self.checkpoints.is_some() || self.resume.is_some())
            .then(|| RunIdentity::of(ctx, spec, self.transfer, &learner));
        let sample = ctx.testbench.sample(spec.execution_sample);
        let mut stats = CheckpointStats::default();
        let (mut rows, first) = match self.resume.take() {
            Some(c) => {
                if let Some(identity) = &identity {
                    c.identity.check(identity)?;
                }
                let done = c.done;
                learner.restore(c.learner).map_err(CheckpointError::Unfit)?;
                if let Some(r) = recorder.as_deref_mut() {
                    r.start(&learner);
                }
                stats.resumed_from = Some(done);
                (c.rows, done)
            }
            None => {
                if let Some(r) = recorder.as_deref_mut() {
                    r.start(&learner);
                }
                let mut rows = RunRows::new(spec);
                evaluate(
                    ctx,
                    &sample,
                    &learner,
                    0,
                    &mut rows,
                    recorder.as_deref_mut(),
                );
                (rows, 0)
            }
        };

        let every = spec.evaluate_every.max(1);
        let n = spec.iterations;
        let strategy_names: Vec<std::sync::Arc<str>> = (learner.strategies().iter())
            .map(|s| s.name.as_str().into())
            .collect();
        let mut done = first;
        let mut last_checkpoint = first;
        for it in first + 1..=n {
            if let Some(report) = learner.step()? {
                rows.choices.push((
                    report.iteration,
                    report.space,
                    strategy_names[report.strategy].clone(),
                    report.teacher_failed.clone().unwrap_or_default(),
                ));
                if let Some(r) = recorder.as_deref_mut() {
                    r.episode(&report);
                }
            } else if let Some(r) = recorder.as_deref_mut() {
                r.idle();
            }
            done = it;
            if let Some(p) = self.progress.as_deref_mut() {
                if it.is_multiple_of(100) || it == n {
                    p(it);
                }
            }
            let go_on = match self.hook.as_deref_mut() {
                Some(h) => h(&learner, it),
                None => true,
            };
            let due = it % every == 0 || it == n || spec.evaluate_at.binary_search(&it).is_ok();
            if due {
                evaluate(
                    ctx,
                    &sample,
                    &learner,
                    it,
                    &mut rows,
                    recorder.as_deref_mut(),
                );
            }
            // A stopped run's checkpoint is written before its extra evaluation, so that the
            // resumed run's rows and evaluation generator are an uninterrupted run's.
            if let (Some(cfg), Some(identity)) = (self.checkpoints, &identity) {
                if it < n && (cfg.due(it, last_checkpoint) || !go_on) {
                    let t = Instant::now();
                    let path = checkpoint::path_in(&cfg.dir);
                    let bytes = checkpoint::write(&path, identity, &cfg.args, &learner, &rows, it)?;
                    let secs = t.elapsed().as_secs_f64();
                    stats.written += 1;
                    stats.last_bytes = bytes;
                    stats.last_write_seconds = secs;
                    stats.write_seconds += secs;
                    last_checkpoint = it;
                }
            }
            if !go_on {
                if !due {
                    evaluate(
                        ctx,
                        &sample,
                        &learner,
                        it,
                        &mut rows,
                        recorder.as_deref_mut(),
                    );
                }
                break;
            }
        }
        let routes = evaluation::routes(&learner, &ctx.testbench.goals);
        let learner_stats = learner.stats().clone();
        let output = RunOutput {
            algorithm: spec.algorithm.name.clone(),
            run: spec.run,
            seed: spec.seed,
            iterations: done,
            setup: ctx.setup.name.clone(),
            choice: spec.algorithm.choice,
            evaluations: rows.evaluations,
            executions: rows.executions,
            choices: rows.choices,
            hierarchy: routes
                .hierarchy
                .into_iter()
                .map(|((s, p), c)| {
                    let label = p.map_or("none".into(), |(a, b)| Route::Procedure(a, b).label());
                    (s, label, c)
                })
                .collect(),
            routes: routes
                .routes
                .into_iter()
                .map(|((s, r), c)| (s, r.label(), c))
                .collect(),
            action_sizes: routes
                .sizes
                .into_iter()
                .map(|((s, n), c)| (s, n, c))
                .collect(),
            procedures: learner.memory().procedures().to_vec(),
            transferred_procedures: learner_stats.transferred_procedures,
            teacher_requests: learner_stats.teacher_requests.into_iter().collect(),
            teacher_refusals: learner_stats.teacher_refusals.into_iter().collect(),
            teacher_failures: learner_stats.teacher_failures.into_iter().collect(),
            wall_seconds: start.elapsed().as_secs_f64(),
        };
        Ok((output, stats))
    }
}

/// What the record needs to know of a run.
pub fn record_meta(ctx: &RunContext, spec: &RunSpec) -> RunMeta {
    RunMeta {
        setup: ctx.setup.name.clone(),
        algorithm: spec.algorithm.name.clone(),
        run: spec.run,
        seed: spec.seed,
        iterations: spec.iterations,
        evaluate_every: spec.evaluate_every,
    }
}

fn new_learner(
    ctx: &RunContext,
    spec: &RunSpec,
    transfer: Option<&[ProcedureRecord]>,
    recorder: Option<&Recorder>,
) -> Result<Learner, RunError> {
    // A recorded run asks its teachers through wrappers that note each exchange; the answers,
    // and so the run, are the same.
    let teachers = match recorder {
        Some(r) => r.teachers(&ctx.teachers),
        None => ctx.teachers.clone(),
    };
    let driver = match &ctx.driver {
        Some(f) => f()?,
        None => ctx.setup.driver()?,
    };
    Ok(Learner::new_with_driver(
        ctx.setup.world().clone(),
        spec.algorithm.clone(),
        &teachers,
        transfer,
        spec.seed,
        driver,
    )?)
}

fn evaluate(
    ctx: &RunContext,
    sample: &[&Goal],
    learner: &Learner,
    it: usize,
    rows: &mut RunRows,
    recorder: Option<&mut Recorder>,
) {
    let coverage = evaluation::coverage(learner, &ctx.testbench.goals);
    let execution = evaluation::execution(learner, sample.iter().copied(), &mut rows.eval_rng);
    if let Some(r) = recorder {
        r.evaluation(it, &coverage, &execution, learner);
    }
    rows.evaluations.push((it, coverage));
    rows.executions.push((it, execution));
}

#[cfg(test)]
mod tests {
    use super::CheckpointConfig;

    /// The iterations before `n` after which a checkpoint is due.
    fn due(every: usize, share: f64, n: usize) -> Vec<usize> {
        let cfg = CheckpointConfig {
            every,
            share,
            ..CheckpointConfig::default()
        };
        let mut last = 0;
        let mut at = Vec::new();
        for it in 1..n {
            if cfg.due(it, last) {
                at.push(it);
                last = it;
            }
        }
        at
    }

    #[test]
    fn checkpoints_are_due_every_c_then_by_a_share_of_the_iterations_done() {
        assert_eq!(due(50, 0.0, 300), [50, 100, 150, 200, 250]);
        assert_eq!(due(50, 0.25, 600), [50, 100, 150, 200, 267, 356, 475]);
        assert!(due(0, 0.25, 600).is_empty());
        // A share that is not a number is taken as 0.
        assert_eq!(due(50, f64::NAN, 300), [50, 100, 150, 200, 250]);
        // The default past ten times C: a tenth of the iterations done apart.
        let at = due(5000, super::DEFAULT_CHECKPOINT_SHARE, 250_000);
        assert_eq!(
            at[..11],
            [5000, 10000, 15000, 20000, 25000, 30000, 35000, 40000, 45000, 50000, 55556]
        );
        assert_eq!(at.len(), 25);
        assert_eq!(CheckpointConfig::check_share(0.1), Ok(0.1));
        for bad in [-0.1, 1.0, 1.5, f64::NAN, f64::INFINITY] {
            assert!(CheckpointConfig::check_share(bad).is_err(), "{bad}");
        }
    }
}
