//! One run: a learner of one algorithm in one setup for N iterations, evaluated every E, and its
//! outputs (evaluation.csv, execution.csv, choices.csv, hierarchy.csv, action_sizes.csv,
//! summary.json, and with a [`Recorder`] run.mcap). The same rows concatenate into an
//! experiment's files.

use crate::algorithm::AlgorithmConfig;
use crate::evaluation::{self, Errors};
use crate::learner::{Learner, LearnerError, TransferRecord};
use crate::record::{Recorder, RunMeta};
use crate::testbench::Testbench;
use common::teacher::Teacher;
use common::{Setup, Space};
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::Path;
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
    // A recorded run asks its teachers through wrappers that note each exchange; the answers,
    // and so the run, are the same.
    let teachers = match recorder.as_deref() {
        Some(r) => r.teachers(&ctx.teachers),
        None => ctx.teachers.clone(),
    };
    let mut learner = Learner::new_with_driver(
        ctx.setup.world().clone(),
        spec.algorithm.clone(),
        &teachers,
        transfer,
        spec.seed,
        match &ctx.driver {
            Some(f) => f()?,
            None => ctx.setup.driver()?,
        },
    )?;
    if let Some(r) = recorder.as_deref_mut() {
        r.start(&learner);
    }
    // The evaluation's own generator: evaluating never changes the learning.
    let mut eval_rng = common::seeded_rng(spec.seed ^ 0x5eed_e7a1);
    let sample = ctx.testbench.sample(spec.execution_sample);
    let mut evaluations = Vec::new();
    let mut executions = Vec::new();
    let mut choices = Vec::with_capacity(spec.iterations);
    let every = spec.evaluate_every.max(1);
    let mut evaluate =
        |learner: &Learner, it: usize, rng: &mut common::Rng, recorder: Option<&mut Recorder>| {
            let coverage = evaluation::coverage(learner, &ctx.testbench.goals);
            let execution = evaluation::execution(learner, sample.iter().copied(), rng);
            if let Some(r) = recorder {
                r.evaluation(it, &coverage, &execution, learner);
            }
            evaluations.push((it, coverage));
            executions.push((it, execution));
        };
    evaluate(&learner, 0, &mut eval_rng, recorder.as_deref_mut());
    let mut done = 0;
    for it in 1..=spec.iterations {
        if let Some(report) = learner.step()? {
            choices.push((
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
        if it % every == 0 || it == spec.iterations || !go_on {
            evaluate(&learner, it, &mut eval_rng, recorder.as_deref_mut());
        }
        if !go_on {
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
        evaluations,
        executions,
        choices,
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
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| RunError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let (out, record) = match record {
        Some(config) if config.enabled => {
            let mut recorder = Recorder::create(
                &dir.join("run.mcap"),
                ctx.setup.world(),
                &record_meta(ctx, spec),
                config,
            )?;
            let out = run_hooked(ctx, spec, transfer, hook, Some(&mut recorder))?;
            (out, Some(recorder.finish()?))
        }
        _ => (run_hooked(ctx, spec, transfer, hook, None)?, None),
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
    write_summary(dir, &s)?;
    Ok((out, s))
}

/// Writes summary.json into `dir`.
pub fn write_summary(dir: &Path, summary: &Value) -> Result<(), RunError> {
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(summary).expect("a JSON value serialises");
    std::fs::write(&path, text).map_err(|source| RunError::Io { path, source })
}
