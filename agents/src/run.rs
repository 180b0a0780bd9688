//! One run: a learner of one algorithm in one setup for N iterations, evaluated every E, and its
//! outputs (evaluation.csv, execution.csv, choices.csv, hierarchy.csv, action_sizes.csv,
//! summary.json, and with a [`Recorder`] run.mcap). The same rows concatenate into an
//! experiment's files.

use crate::algorithm::AlgorithmConfig;
use crate::checkpoint::{self, Checkpoint, CheckpointError, RunIdentity};
use crate::evaluation::{self, Errors};
use crate::learner::{Learner, LearnerError, TransferRecord};
use crate::record::{Recorder, RunMeta};
use crate::testbench::Testbench;
use common::teacher::Teacher;
use common::{Setup, Space};
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// Builds the robot driver a run's learner executes its actions with.
pub type DriverFactory =
    Arc<dyn Fn() -> Result<Box<dyn common::RobotDriver>, common::DriverError> + Send + Sync>;

/// What a run is given, shared by the runs of an experiment.
pub struct RunContext {
    /// The robot driver, when it is not the setup's own (`Setup::driver`): drivers that need
    /// more than the setup, such as a real robot's over the network, come from here.
    pub driver: Option<DriverFactory>,
    pub setup: Setup,
    pub teachers: Vec<Arc<dyn Teacher>>,
    pub testbench: Arc<Testbench>,
}

/// One run's settings.
#[derive(Debug, Clone)]
pub struct RunSpec {
    pub algorithm: AlgorithmConfig,
    /// The `run` column: the run's number within its algorithm.
    pub run: usize,
    pub iterations: usize,
    pub seed: u64,
    pub evaluate_every: usize,
    /// Goals per space evaluated in execution mode.
    pub execution_sample: usize,
}

/// Everything a run produced.
#[derive(Debug, Clone)]
pub struct RunOutput {
    pub algorithm: String,
    pub run: usize,
    pub seed: u64,
    pub iterations: usize,
    pub setup: String,
    /// (iteration, coverage errors)
    pub evaluations: Vec<(usize, Errors)>,
    /// (iteration, execution errors)
    pub executions: Vec<(usize, Errors)>,
    /// (iteration, goal space, strategy name)
    pub choices: Vec<(usize, Space, String)>,
    /// (space, route label, count)
    pub hierarchy: Vec<(Space, String, usize)>,
    /// (space, size, count)
    pub action_sizes: Vec<(Space, usize, usize)>,
    pub procedures: Vec<TransferRecord>,
    pub transferred_procedures: usize,
    pub teacher_requests: Vec<(String, usize)>,
    pub teacher_failures: Vec<(String, usize)>,
    pub wall_seconds: f64,
}

/// Runs one learner. `progress` is called with the iterations done so far.
pub fn run(
    ctx: &RunContext,
    spec: &RunSpec,
    transfer: Option<&[TransferRecord]>,
    progress: &mut dyn FnMut(usize),
) -> Result<RunOutput, LearnerError> {
    run_hooked(
        ctx,
        spec,
        transfer,
        &mut progress_hook(spec, progress),
        None,
    )
}

/// A hook that reports progress every 100 iterations and never stops the run.
fn progress_hook<'a>(
    spec: &RunSpec,
    progress: &'a mut dyn FnMut(usize),
) -> impl FnMut(&Learner, usize) -> bool + 'a {
    let n = spec.iterations;
    move |_, it| {
        if it.is_multiple_of(100) || it == n {
            progress(it);
        }
        true
    }
}

/// [`run`], recording every episode, evaluation, interest-map snapshot and teacher exchange in
/// `recorder` (which the caller creates and finishes, so that recording errors stay its own).
pub fn run_recorded(
    ctx: &RunContext,
    spec: &RunSpec,
    transfer: Option<&[TransferRecord]>,
    progress: &mut dyn FnMut(usize),
    recorder: &mut Recorder,
) -> Result<RunOutput, LearnerError> {
    run_hooked(
        ctx,
        spec,
        transfer,
        &mut progress_hook(spec, progress),
        Some(recorder),
    )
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

/// The run's progress besides its learner: what a checkpoint keeps of it.
pub(crate) struct Progress {
    pub(crate) evaluations: Vec<(usize, Errors)>,
    pub(crate) executions: Vec<(usize, Errors)>,
    pub(crate) choices: Vec<(usize, Space, String)>,
    /// The evaluation's own generator: evaluating never changes the learning.
    pub(crate) eval_rng: common::Rng,
}

/// Where and how often a run writes its checkpoint ([`crate::checkpoint`]).
#[derive(Debug, Clone, Default)]
pub struct CheckpointConfig {
    /// The folder of `checkpoint.bin` (a run's output folder).
    pub dir: PathBuf,
    /// A checkpoint after every `every` iterations (0: only when the hook stops the run), and
    /// one when the hook stops the run (SIGINT, SIGTERM). Never after the last iteration.
    pub every: usize,
    /// Stored with the checkpoint for the caller (`sgim run` keeps its flags there).
    pub args: Vec<(String, String)>,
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

fn new_learner(
    ctx: &RunContext,
    spec: &RunSpec,
    transfer: Option<&[TransferRecord]>,
    recorder: Option<&Recorder>,
) -> Result<Learner, LearnerError> {
    // A recorded run asks its teachers through wrappers that note each exchange; the answers,
    // and so the run, are the same.
    let teachers = match recorder {
        Some(r) => r.teachers(&ctx.teachers),
        None => ctx.teachers.clone(),
    };
    Learner::new_with_driver(
        ctx.setup.world().clone(),
        spec.algorithm.clone(),
        &teachers,
        transfer,
        spec.seed,
        match &ctx.driver {
            Some(f) => f()?,
            None => ctx.setup.driver()?,
        },
    )
}

fn evaluate(
    ctx: &RunContext,
    sample: &[&crate::testbench::Goal],
    learner: &Learner,
    it: usize,
    progress: &mut Progress,
    recorder: Option<&mut Recorder>,
) {
    let coverage = evaluation::coverage(learner, &ctx.testbench.goals);
    let execution = evaluation::execution(learner, sample.iter().copied(), &mut progress.eval_rng);
    if let Some(r) = recorder {
        r.evaluation(it, &coverage, &execution, learner);
    }
    progress.evaluations.push((it, coverage));
    progress.executions.push((it, execution));
}

/// A fresh run's progress: evaluated at iteration 0.
fn fresh_progress(
    ctx: &RunContext,
    spec: &RunSpec,
    sample: &[&crate::testbench::Goal],
    learner: &Learner,
    recorder: Option<&mut Recorder>,
) -> Progress {
    let mut p = Progress {
        evaluations: Vec::new(),
        executions: Vec::new(),
        choices: Vec::with_capacity(spec.iterations),
        eval_rng: common::seeded_rng(spec.seed ^ 0x5eed_e7a1),
    };
    evaluate(ctx, sample, learner, 0, &mut p, recorder);
    p
}

/// The run itself. `hook` sees the learner after every iteration (a fleet agent publishes its new
/// procedure records from there) and stops the run by returning false: the run then ends at that
/// iteration, evaluated, with its outputs complete for the iterations done.
pub fn run_hooked(
    ctx: &RunContext,
    spec: &RunSpec,
    transfer: Option<&[TransferRecord]>,
    hook: &mut dyn FnMut(&Learner, usize) -> bool,
    mut recorder: Option<&mut Recorder>,
) -> Result<RunOutput, LearnerError> {
    let start = Instant::now();
    let learner = new_learner(ctx, spec, transfer, recorder.as_deref())?;
    if let Some(r) = recorder.as_deref_mut() {
        r.start(&learner);
    }
    let sample = ctx.testbench.sample(spec.execution_sample);
    let progress = fresh_progress(ctx, spec, &sample, &learner, recorder.as_deref_mut());
    let never = &mut |_: &Learner, _: &Progress, _: usize| Ok(());
    run_loop::<LearnerError>(
        ctx, spec, &sample, learner, progress, 0, start, hook, recorder, never, None,
    )
}

/// [`run_hooked`] with checkpoints (`checkpoints`), or going on from one (`resume`, refused if
/// another run wrote it). A resumed run ends with the same outputs as an uninterrupted one.
pub fn run_resumable(
    ctx: &RunContext,
    spec: &RunSpec,
    transfer: Option<&[TransferRecord]>,
    hook: &mut dyn FnMut(&Learner, usize) -> bool,
    mut recorder: Option<&mut Recorder>,
    checkpoints: Option<&CheckpointConfig>,
    resume: Option<Checkpoint>,
) -> Result<(RunOutput, CheckpointStats), RunError> {
    let start = Instant::now();
    let mut learner = new_learner(ctx, spec, transfer, recorder.as_deref())?;
    let identity = RunIdentity::of(ctx, spec, transfer, &learner);
    let sample = ctx.testbench.sample(spec.execution_sample);
    let mut stats = CheckpointStats::default();
    let (progress, first) = match resume {
        Some(c) => {
            c.identity.check(&identity)?;
            let done = c.done;
            learner.restore(c.learner).map_err(CheckpointError::Unfit)?;
            if let Some(r) = recorder.as_deref_mut() {
                r.start(&learner);
            }
            stats.resumed_from = Some(done);
            (c.progress, done)
        }
        None => {
            if let Some(r) = recorder.as_deref_mut() {
                r.start(&learner);
            }
            let p = fresh_progress(ctx, spec, &sample, &learner, recorder.as_deref_mut());
            (p, 0)
        }
    };
    let out = match checkpoints {
        None => {
            let never = &mut |_: &Learner, _: &Progress, _: usize| Ok(());
            run_loop::<RunError>(
                ctx, spec, &sample, learner, progress, first, start, hook, recorder, never, None,
            )?
        }
        Some(cfg) => {
            let path = checkpoint::path_in(&cfg.dir);
            let mut save = |l: &Learner, p: &Progress, done: usize| -> Result<(), RunError> {
                let t = Instant::now();
                let bytes = checkpoint::write(&path, &identity, &cfg.args, l, p, done)?;
                let secs = t.elapsed().as_secs_f64();
                stats.written += 1;
                stats.last_bytes = bytes;
                stats.last_write_seconds = secs;
                stats.write_seconds += secs;
                Ok(())
            };
            run_loop::<RunError>(
                ctx,
                spec,
                &sample,
                learner,
                progress,
                first,
                start,
                hook,
                recorder,
                &mut save,
                Some(cfg.every),
            )?
        }
    };
    Ok((out, stats))
}

/// The iterations after `first` (done already): each one's episode, hook, evaluation when due,
/// and checkpoint (`checkpoint_every`: `None` never; `Some(C)` every C iterations, 0 for none,
/// and when the hook stops the run). A stopped run's checkpoint is written before its extra
/// evaluation, so that the resumed run's rows and evaluation generator are an uninterrupted
/// run's.
#[allow(clippy::too_many_arguments)]
fn run_loop<E: From<LearnerError>>(
    ctx: &RunContext,
    spec: &RunSpec,
    sample: &[&crate::testbench::Goal],
    mut learner: Learner,
    mut progress: Progress,
    first: usize,
    start: Instant,
    hook: &mut dyn FnMut(&Learner, usize) -> bool,
    mut recorder: Option<&mut Recorder>,
    save: &mut dyn FnMut(&Learner, &Progress, usize) -> Result<(), E>,
    checkpoint_every: Option<usize>,
) -> Result<RunOutput, E> {
    let every = spec.evaluate_every.max(1);
    let mut done = first;
    for it in first + 1..=spec.iterations {
        if let Some(report) = learner.step()? {
            progress.choices.push((
                report.iteration,
                report.space,
                learner.strategies()[report.strategy].name.clone(),
            ));
            if let Some(r) = recorder.as_deref_mut() {
                r.episode(&report);
            }
        }
        done = it;
        let go_on = hook(&learner, it);
        let due = it % every == 0 || it == spec.iterations;
        if due {
            evaluate(
                ctx,
                sample,
                &learner,
                it,
                &mut progress,
                recorder.as_deref_mut(),
            );
        }
        if let Some(c) = checkpoint_every {
            if it < spec.iterations && ((c > 0 && it % c == 0) || !go_on) {
                save(&learner, &progress, it)?;
            }
        }
        if !go_on {
            if !due {
                evaluate(
                    ctx,
                    sample,
                    &learner,
                    it,
                    &mut progress,
                    recorder.as_deref_mut(),
                );
            }
            break;
        }
    }
    let (hierarchy, sizes) = evaluation::routes(&learner, &ctx.testbench.goals);
    let stats = learner.stats().clone();
    Ok(RunOutput {
        algorithm: spec.algorithm.name.clone(),
        run: spec.run,
        seed: spec.seed,
        iterations: done,
        setup: ctx.setup.name.clone(),
        evaluations: progress.evaluations,
        executions: progress.executions,
        choices: progress.choices,
        hierarchy: hierarchy
            .into_iter()
            .map(|((s, r), c)| (s, r.label(), c))
            .collect(),
        action_sizes: sizes.into_iter().map(|((s, n), c)| (s, n, c)).collect(),
        procedures: learner.memory().procedures().to_vec(),
        transferred_procedures: stats.transferred_procedures,
        teacher_requests: stats.teacher_requests.into_iter().collect(),
        teacher_failures: stats.teacher_failures.into_iter().collect(),
        wall_seconds: start.elapsed().as_secs_f64(),
    })
}

fn errors_rows(out: &mut String, r: &RunOutput, rows: &[(usize, Errors)]) {
    for (it, e) in rows {
        let _ = writeln!(out, "{},{},{},all,{}", r.algorithm, r.run, it, e.all);
        for (s, v) in &e.per_space {
            let _ = writeln!(out, "{},{},{},{},{}", r.algorithm, r.run, it, s, v);
        }
    }
}

/// The CSV files of runs, by file name, header first.
pub fn csv_files(runs: &[RunOutput]) -> Vec<(&'static str, String)> {
    let mut evaluation = String::from("algorithm,run,iteration,space,error\n");
    let mut execution = evaluation.clone();
    let mut choices = String::from("algorithm,run,iteration,space,strategy\n");
    let mut hierarchy = String::from("algorithm,run,space,procedure_space,count\n");
    let mut sizes = String::from("algorithm,run,space,size,count\n");
    for r in runs {
        errors_rows(&mut evaluation, r, &r.evaluations);
        errors_rows(&mut execution, r, &r.executions);
        for (it, s, st) in &r.choices {
            let _ = writeln!(choices, "{},{},{},{},{}", r.algorithm, r.run, it, s, st);
        }
        for (s, route, c) in &r.hierarchy {
            let _ = writeln!(
                hierarchy,
                "{},{},{},\"{}\",{}",
                r.algorithm, r.run, s, route, c
            );
        }
        for (s, n, c) in &r.action_sizes {
            let _ = writeln!(sizes, "{},{},{},{},{}", r.algorithm, r.run, s, n, c);
        }
    }
    vec![
        ("evaluation.csv", evaluation),
        ("execution.csv", execution),
        ("choices.csv", choices),
        ("hierarchy.csv", hierarchy),
        ("action_sizes.csv", sizes),
    ]
}

fn errors_json(e: Option<&Errors>) -> Value {
    let mut m = serde_json::Map::new();
    if let Some(e) = e {
        m.insert("all".into(), json!(e.all));
        for (s, v) in &e.per_space {
            m.insert(s.name().into(), json!(v));
        }
    }
    Value::Object(m)
}

fn counts_json(c: &[(String, usize)]) -> Value {
    Value::Object(c.iter().map(|(k, v)| (k.clone(), json!(v))).collect())
}

/// summary.json of one run.
pub fn summary(r: &RunOutput) -> Value {
    json!({
        "algorithm": r.algorithm,
        "run": r.run,
        "setup": r.setup,
        "iterations": r.iterations,
        "seed": r.seed,
        "wall_seconds": r.wall_seconds,
        "final_error": errors_json(r.evaluations.last().map(|e| &e.1)),
        "final_execution_error": errors_json(r.executions.last().map(|e| &e.1)),
        "transferred_procedures": r.transferred_procedures,
        "procedures": r.procedures.len(),
        "teacher_requests": counts_json(&r.teacher_requests),
        "teacher_failures": counts_json(&r.teacher_failures),
    })
}

/// Writes a run's (or several runs') files into `dir`.
pub fn write_outputs(dir: &Path, runs: &[RunOutput]) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    for (name, text) in csv_files(runs) {
        std::fs::write(dir.join(name), text)?;
    }
    Ok(())
}

/// Why a run in its folder failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Learner(#[from] LearnerError),
    #[error(transparent)]
    Record(#[from] crate::record::RecordError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("writing {path}: {source}")]
    Io {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// A run with its outputs in `dir`, as `sgim run` and a fleet agent write them: the CSV files,
/// run.mcap (unless `record` is `None`) and summary.json, whose object is returned (the caller
/// may add fields and write it again).
pub fn run_into_folder(
    dir: &Path,
    ctx: &RunContext,
    spec: &RunSpec,
    transfer: Option<&[TransferRecord]>,
    record: Option<&crate::record::RecordConfig>,
    hook: &mut dyn FnMut(&Learner, usize) -> bool,
) -> Result<(RunOutput, Value), RunError> {
    run_into_folder_resumable(dir, ctx, spec, transfer, record, hook, None, None)
}

/// The record file of a run: `run.mcap`, or for a run resumed from a checkpoint of `done`
/// iterations a new part, `run.from-DONE.mcap` (the killed run's record stays as it was).
pub fn record_file(resumed_from: Option<usize>) -> String {
    match resumed_from {
        None => "run.mcap".into(),
        Some(done) => format!("run.from-{done}.mcap"),
    }
}

/// [`run_into_folder`] with checkpoints, or going on from one. A run that completes its
/// iterations removes its checkpoint (its outputs are final); a stopped one keeps it.
/// summary.json then has a `checkpoints` section.
#[allow(clippy::too_many_arguments)]
pub fn run_into_folder_resumable(
    dir: &Path,
    ctx: &RunContext,
    spec: &RunSpec,
    transfer: Option<&[TransferRecord]>,
    record: Option<&crate::record::RecordConfig>,
    hook: &mut dyn FnMut(&Learner, usize) -> bool,
    checkpoints: Option<&CheckpointConfig>,
    resume: Option<Checkpoint>,
) -> Result<(RunOutput, Value), RunError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| RunError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let resumed_from = resume.as_ref().map(|c| c.done);
    let ((out, stats), record) = match record {
        Some(config) if config.enabled => {
            let file = dir.join(record_file(resumed_from));
            let mut recorder =
                Recorder::create(&file, ctx.setup.world(), &record_meta(ctx, spec), config)?;
            let r = match run_resumable(
                ctx,
                spec,
                transfer,
                hook,
                Some(&mut recorder),
                checkpoints,
                resume,
            ) {
                Ok(r) => r,
                // A checkpoint refused before the first iteration: no record part of a run
                // that never went on is left in the folder.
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
        _ => (
            run_resumable(ctx, spec, transfer, hook, None, checkpoints, resume)?,
            None,
        ),
    };
    write_outputs(dir, std::slice::from_ref(&out)).map_err(io(dir))?;
    let mut s = summary(&out);
    if let Some(r) = &record {
        s["record"] = json!({
            "file": r.path,
            "bytes": r.bytes,
            "traced_episodes": r.traced_episodes,
            "writer_cpu_seconds": r.writer_cpu_seconds,
            "learner_seconds": r.learner_seconds,
        });
    }
    if let Some(cfg) = checkpoints {
        let file = checkpoint::path_in(&cfg.dir);
        let complete = out.iterations == spec.iterations;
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
            "written": stats.written,
            "last_bytes": stats.last_bytes,
            "last_write_seconds": stats.last_write_seconds,
            "write_seconds": stats.write_seconds,
            "resumed_from": stats.resumed_from,
        });
    } else if let Some(done) = resumed_from {
        s["checkpoints"] = json!({ "resumed_from": done });
    }
    write_summary(dir, &s)?;
    Ok((out, s))
}

/// Writes summary.json into `dir`.
pub fn write_summary(dir: &Path, summary: &Value) -> Result<(), RunError> {
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(summary).expect("a JSON value serialises");
    std::fs::write(&path, text).map_err(|source| RunError::Io { path, source })
}
