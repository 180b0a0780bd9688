//! Experiments (configs/experiments/*.toml): algorithms x runs of one setup, run in parallel on the
//! available cores, each run single-threaded and seeded (run r of every algorithm has seed
//! `seed + r`), optionally with a transfer source run whose procedures feed SGIM-TL. Each run is
//! recorded in its folder (runs/ALG-R/run.mcap) unless the file's `[record]` says otherwise.
//!
//! An experiment can be split across machines ([`Shard`]): shard I of N runs the (algorithm, run)
//! pairs numbered k = algorithm index x runs + run with k mod N = I, each with the seed it has in
//! the whole experiment, so a pair's files are the same whichever shard runs it. Each shard's
//! summary.json names the experiment ([`identity`]), the shard and its pairs, which
//! `sgim report` checks when it reads the shards' folders together.

use crate::algorithm_file;
use crate::context::{RunContext, RunSpec};
use crate::error::RunError;
use crate::outputs;
use crate::outputs::RunOutput;
use crate::record::RecordConfig;
use crate::run::Run;
use agents::evaluation::MeanErrors;
use agents::{AlgorithmConfig, ProcedureRecord};
use common::fingerprint::fnv1a;
use common::{config, ConfigError, Setup, Space};
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use thiserror::Error;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentFile {
    /// The setup, relative to the experiment file.
    pub setup: PathBuf,
    pub algorithms: Vec<String>,
    pub runs: usize,
    pub iterations: usize,
    pub evaluate_every: usize,
    /// Iterations evaluated besides every `evaluate_every`, increasing, within `iterations`.
    #[serde(default)]
    pub evaluate_at: Vec<usize>,
    pub seed: u64,
    /// Goals per space evaluated in execution mode.
    #[serde(default = "default_sample")]
    pub execution_sample: usize,
    /// Parallel runs; 0: one per available core.
    #[serde(default)]
    pub threads: usize,
    /// Where SGIM-TL's transferred dataset comes from.
    #[serde(default)]
    pub transfer: Option<TransferSource>,
    /// Each run's record (run.mcap in its folder): on by default.
    #[serde(default)]
    pub record: RecordConfig,
}

fn default_sample() -> usize {
    50
}

/// A transfer source: a dataset file, or a run made first to produce one.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransferSource {
    /// An existing dataset (MCAP, from `sgim run --export-procedures`), relative to the file.
    #[serde(default)]
    pub file: Option<PathBuf>,
    /// Or a source run: its setup (relative), algorithm, iterations and seed.
    #[serde(default)]
    pub setup: Option<PathBuf>,
    #[serde(default)]
    pub algorithm: Option<String>,
    #[serde(default)]
    pub iterations: Option<usize>,
    #[serde(default)]
    pub seed: Option<u64>,
}

#[derive(Debug, Error)]
pub enum ExperimentError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Context(#[from] crate::context::ContextError),
    #[error(transparent)]
    Transfer(#[from] crate::transfer::TransferError),
    #[error("{algorithm} run {run}: {source}")]
    Run {
        algorithm: String,
        run: usize,
        #[source]
        source: RunError,
    },
    #[error("--shard {shard}: the experiment has {pairs} (algorithm, run) pairs, so this shard would run none; give N at most {pairs}")]
    EmptyShard { shard: Shard, pairs: usize },
    #[error("{dir}: cannot write the results: {source}")]
    Write {
        dir: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// One share of an experiment's (algorithm, run) pairs: `index` of `count`, `index` in
/// `0..count` (as a Slurm array's `--array=0-(N-1)` and a Kubernetes indexed Job's
/// `JOB_COMPLETION_INDEX` number them). Pair k goes to shard k mod `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

/// A `--shard` value that is not `I/N` with `I` in `0..N`.
#[derive(Debug, Error, PartialEq)]
pub enum ShardError {
    #[error("`{0}` is not I/N (e.g. 0/4: the first of 4 shards)")]
    Format(String),
    #[error("`{0}`: N must be at least 1")]
    NoShards(String),
    #[error("`{value}`: I must be in 0..{count} (shards are numbered from 0)")]
    Index { value: String, count: usize },
}

impl std::str::FromStr for Shard {
    type Err = ShardError;
    fn from_str(s: &str) -> Result<Shard, ShardError> {
        let format = || ShardError::Format(s.to_string());
        let (i, n) = s.split_once('/').ok_or_else(format)?;
        let index: usize = i.trim().parse().map_err(|_| format())?;
        let count: usize = n.trim().parse().map_err(|_| format())?;
        if count == 0 {
            return Err(ShardError::NoShards(s.to_string()));
        }
        if index >= count {
            return Err(ShardError::Index {
                value: s.to_string(),
                count,
            });
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// Whether pair number `k` (algorithm index x runs + run) is this shard's.
    pub fn holds(&self, k: usize) -> bool {
        k % self.count == self.index
    }
}

/// Reports the progress of an experiment's runs (progress bars, logs...).
pub trait JobProgress: Sync {
    fn start(&self, job: usize, label: &str, total: usize);
    fn update(&self, job: usize, done: usize);
    fn finish(&self, job: usize);
}

/// A validated experiment.
pub struct Experiment {
    pub file: PathBuf,
    pub config: ExperimentFile,
    pub setup: Setup,
    pub algorithms: Vec<AlgorithmConfig>,
    source: Option<Source>,
}

#[allow(clippy::large_enum_variant)] // one per experiment
enum Source {
    File(PathBuf),
    Run { setup: Box<Setup>, spec: RunSpec },
}

/// Mean and standard deviation over runs.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Stat {
    pub mean: f64,
    pub std: f64,
}

fn stat(v: &[f64]) -> Stat {
    let n = v.len().max(1) as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    Stat {
        mean,
        std: var.sqrt(),
    }
}

/// Final errors per algorithm, per space ("all" first).
pub type FinalTable = Vec<(String, Vec<(String, Stat)>)>;

/// One run into its folder `dir`, as `sgim run` writes one: its CSV files, summary.json (with
/// its `record` section when recorded) and run.mcap when the experiment records.
fn one_run(
    ctx: &RunContext,
    spec: &RunSpec,
    transfer: Option<&[ProcedureRecord]>,
    progress: &mut dyn FnMut(usize),
    record: &RecordConfig,
    dir: &Path,
) -> Result<RunOutput, ExperimentError> {
    Run::new(ctx, spec)
        .transfer(transfer)
        .progress(progress)
        .record(record)
        .into_folder(dir)
        .execute()
        .map(|f| f.output)
        .map_err(|source| ExperimentError::Run {
            algorithm: spec.algorithm.name.clone(),
            run: spec.run,
            source,
        })
}

/// A run's folder in an experiment.
pub fn run_dir(out: &Path, algorithm: &str, run: usize) -> PathBuf {
    out.join("runs").join(format!("{algorithm}-{run}"))
}

impl Experiment {
    pub fn load(path: &Path) -> Result<Experiment, ExperimentError> {
        let config: ExperimentFile = config::load_toml(path)?;
        let bad = |field: &str, m: String| ConfigError::invalid(path, field, m);
        for (f, v) in [
            ("runs", config.runs),
            ("iterations", config.iterations),
            ("evaluate_every", config.evaluate_every),
        ] {
            if v == 0 {
                return Err(bad(f, "must be at least 1".into()).into());
            }
        }
        if let Some(w) = config.evaluate_at.windows(2).find(|w| w[0] >= w[1]) {
            return Err(bad(
                "evaluate_at",
                format!("must increase ({} then {})", w[0], w[1]),
            )
            .into());
        }
        if let Some(&it) = config
            .evaluate_at
            .iter()
            .find(|&&it| it == 0 || it > config.iterations)
        {
            return Err(bad(
                "evaluate_at",
                format!(
                    "iteration {it} is outside 1..={} (iteration 0 is always evaluated)",
                    config.iterations
                ),
            )
            .into());
        }
        if config.algorithms.is_empty() {
            return Err(bad("algorithms", "lists no algorithm".into()).into());
        }
        let setup = Setup::load(&config::relative_to(path, &config.setup))?;
        let mut algorithms = Vec::new();
        for (i, name) in config.algorithms.iter().enumerate() {
            let a = algorithm_file::resolve_in(path, name)
                .map_err(|e| bad(&format!("algorithms[{i}]"), e.to_string()))?;
            if algorithms
                .iter()
                .any(|b: &AlgorithmConfig| b.name == a.name)
            {
                return Err(bad(
                    &format!("algorithms[{i}]"),
                    format!("{} is listed twice", a.name),
                )
                .into());
            }
            algorithms.push(a);
        }
        let wants_transfer = algorithms.iter().any(|a| a.transfer);
        let source =
            match (&config.transfer, wants_transfer) {
                (None, true) => {
                    return Err(bad(
                        "transfer",
                        "an algorithm needs a transferred dataset but [transfer] is missing".into(),
                    )
                    .into())
                }
                (Some(_), false) => {
                    return Err(bad(
                        "transfer",
                        "given, but no algorithm uses a transferred dataset".into(),
                    )
                    .into())
                }
                (None, false) => None,
                (Some(t), true) => Some(match (&t.file, &t.setup) {
                    (Some(f), None) => Source::File(config::relative_to(path, f)),
                    (None, Some(s)) => {
                        let src_setup = Setup::load(&config::relative_to(path, s))?;
                        let name = t.algorithm.clone().ok_or_else(|| {
                            bad(
                                "transfer.algorithm",
                                "a source run needs its algorithm".into(),
                            )
                        })?;
                        let algorithm = algorithm_file::resolve_in(path, &name)
                            .map_err(|e| bad("transfer.algorithm", e.to_string()))?;
                        if algorithm.transfer {
                            return Err(bad(
                                "transfer.algorithm",
                                "a source run cannot itself need a transfer".into(),
                            )
                            .into());
                        }
                        let iterations = t.iterations.ok_or_else(|| {
                            bad(
                                "transfer.iterations",
                                "a source run needs its iterations".into(),
                            )
                        })?;
                        Source::Run {
                            setup: Box::new(src_setup),
                            spec: RunSpec {
                                algorithm,
                                run: 0,
                                iterations,
                                seed: t.seed.unwrap_or(config.seed),
                                evaluate_every: config.evaluate_every.max(iterations / 10).max(1),
                                evaluate_at: Vec::new(),
                                execution_sample: 0,
                            },
                        }
                    }
                    _ => return Err(bad(
                        "transfer",
                        "give either `file` or a source run (`setup`, `algorithm`, `iterations`)"
                            .into(),
                    )
                    .into()),
                }),
            };
        Ok(Experiment {
            file: path.to_path_buf(),
            config,
            setup,
            algorithms,
            source,
        })
    }

    /// What the experiment computes, as a hash: its file's settings (not `threads` nor
    /// `[record]`, which change no result), its setup's and its algorithms', and this
    /// program's version. Shards of one experiment have the same; `sgim report` refuses to
    /// read shards together whose identities differ.
    pub fn identity(&self) -> String {
        let mut config = self.config.clone();
        config.threads = 0;
        config.record = RecordConfig::default();
        let what = json!({
            "experiment": config,
            "setup": self.setup.config,
            "algorithms": self.algorithms,
            "version": env!("CARGO_PKG_VERSION"),
        });
        format!("{:016x}", fnv1a(what.to_string().as_bytes()))
    }

    /// The number of (algorithm, run) pairs.
    pub fn pairs(&self) -> usize {
        self.algorithms.len() * self.config.runs
    }

    /// Runs everything and writes `out`: the concatenated CSV files, each run's folder under
    /// runs/, and summary.json with the table of final errors.
    pub fn run(
        &self,
        out: &Path,
        progress: &dyn JobProgress,
    ) -> Result<(Vec<RunOutput>, FinalTable), ExperimentError> {
        self.run_shard(out, progress, None)
    }

    /// [`Experiment::run`] of `shard`'s pairs only (all of them when `None`): `out` gets their
    /// folders, their concatenated CSV files and a summary.json that names the shard.
    pub fn run_shard(
        &self,
        out: &Path,
        progress: &dyn JobProgress,
        shard: Option<Shard>,
    ) -> Result<(Vec<RunOutput>, FinalTable), ExperimentError> {
        if let Some(shard) = shard {
            if shard.count > self.pairs() {
                return Err(ExperimentError::EmptyShard {
                    shard,
                    pairs: self.pairs(),
                });
            }
        }
        let write_err = |source| ExperimentError::Write {
            dir: out.to_path_buf(),
            source,
        };
        std::fs::create_dir_all(out).map_err(write_err)?;
        let ctx = RunContext::of(self.setup.clone())?;
        let c = &self.config;
        let mut jobs: Vec<RunSpec> = Vec::new();
        for (i, a) in self.algorithms.iter().enumerate() {
            for r in 0..c.runs {
                // The seed is the pair's, whichever shard runs it.
                if shard.is_some_and(|s| !s.holds(i * c.runs + r)) {
                    continue;
                }
                jobs.push(RunSpec {
                    algorithm: a.clone(),
                    run: r,
                    iterations: c.iterations,
                    seed: c.seed.wrapping_add(r as u64),
                    evaluate_every: c.evaluate_every,
                    evaluate_at: c.evaluate_at.clone(),
                    execution_sample: c.execution_sample,
                });
            }
        }
        let needs_transfer = jobs.iter().any(|j| j.algorithm.transfer);
        let transfer: Option<Vec<ProcedureRecord>> = match &self.source {
            None => None,
            // A shard without SGIM-TL's pairs makes no source run.
            Some(_) if !needs_transfer => None,
            Some(Source::File(f)) => Some(crate::transfer::read(
                f,
                &self.setup.name,
                self.setup.world(),
            )?),
            Some(Source::Run { setup, spec }) => {
                let src_ctx = RunContext::of((**setup).clone())?;
                let job = jobs.len();
                progress.start(
                    job,
                    &format!("source {} ({})", spec.algorithm.name, setup.name),
                    spec.iterations,
                );
                let dir = out.join("transfer-source");
                let o = one_run(
                    &src_ctx,
                    spec,
                    None,
                    &mut |d| progress.update(job, d),
                    &c.record,
                    &dir,
                )?;
                progress.finish(job);
                outputs::write_outputs(&dir, std::slice::from_ref(&o)).map_err(write_err)?;
                let file = dir.join("procedures.mcap");
                crate::transfer::write(&file, &setup.name, setup.world(), &o.procedures)?;
                Some(crate::transfer::read(
                    &file,
                    &self.setup.name,
                    self.setup.world(),
                )?)
            }
        };
        let threads = if c.threads == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            c.threads
        };
        let next = AtomicUsize::new(0);
        let results: Mutex<Vec<Option<Result<RunOutput, ExperimentError>>>> =
            Mutex::new((0..jobs.len()).map(|_| None).collect());
        std::thread::scope(|scope| {
            for _ in 0..threads.min(jobs.len()) {
                scope.spawn(|| loop {
                    let j = next.fetch_add(1, Ordering::SeqCst);
                    let Some(spec) = jobs.get(j) else { break };
                    progress.start(
                        j,
                        &format!("{} run {}", spec.algorithm.name, spec.run),
                        spec.iterations,
                    );
                    let tr = if spec.algorithm.transfer {
                        transfer.as_deref()
                    } else {
                        None
                    };
                    let dir = run_dir(out, &spec.algorithm.name, spec.run);
                    let r = one_run(
                        &ctx,
                        spec,
                        tr,
                        &mut |d| progress.update(j, d),
                        &c.record,
                        &dir,
                    );
                    progress.finish(j);
                    let failed = r.is_err();
                    results.lock().unwrap_or_else(|e| e.into_inner())[j] = Some(r);
                    if failed {
                        // Stop handing out work: the experiment fails as a whole.
                        next.store(jobs.len(), Ordering::SeqCst);
                    }
                });
            }
        });
        let mut outputs = Vec::new();
        for r in results
            .into_inner()
            .unwrap_or_else(|e| e.into_inner())
            .into_iter()
            .flatten()
        {
            outputs.push(r?);
        }
        outputs::write_outputs(out, &outputs).map_err(write_err)?;
        let table = final_table(&outputs);
        let mut summary = json!({
            "experiment": self.file,
            "identity": self.identity(),
            "setup": self.setup.name,
            "algorithms": self.algorithms.iter().map(|a| &a.name).collect::<Vec<_>>(),
            "runs": c.runs,
            "iterations": c.iterations,
            "final_error": table_json(&table),
            "wall_seconds": outputs.iter().map(|o| (format!("{}-{}", o.algorithm, o.run), json!(o.wall_seconds))).collect::<serde_json::Map<_, _>>(),
        });
        if let Some(s) = shard {
            summary["shard"] = json!({
                "index": s.index,
                "count": s.count,
                "pairs": outputs.iter().map(|o| format!("{}-{}", o.algorithm, o.run)).collect::<Vec<_>>(),
            });
        }
        std::fs::write(
            out.join("summary.json"),
            serde_json::to_string_pretty(&summary).unwrap_or_default(),
        )
        .map_err(write_err)?;
        Ok((outputs, table))
    }
}

fn table_json(table: &FinalTable) -> serde_json::Value {
    let rows = table.iter().map(|(a, v)| {
        let cells = v
            .iter()
            .map(|(s, st)| (s.clone(), json!({"mean": st.mean, "std": st.std})));
        (a.clone(), serde_json::Value::Object(cells.collect()))
    });
    serde_json::Value::Object(rows.collect())
}

/// Mean and standard deviation of the final coverage errors per algorithm and space.
pub fn final_table(outputs: &[RunOutput]) -> FinalTable {
    let mut by: BTreeMap<String, Vec<&MeanErrors>> = BTreeMap::new();
    let mut order: Vec<String> = Vec::new();
    for o in outputs {
        if let Some((_, e)) = o.evaluations.last() {
            if !by.contains_key(&o.algorithm) {
                order.push(o.algorithm.clone());
            }
            by.entry(o.algorithm.clone()).or_default().push(e);
        }
    }
    order
        .into_iter()
        .map(|a| {
            let errs = &by[&a];
            let mut row = vec![(
                "all".to_string(),
                stat(&errs.iter().map(|e| e.all).collect::<Vec<_>>()),
            )];
            for s in Space::ALL {
                let v: Vec<f64> = errs
                    .iter()
                    .filter_map(|e| e.per_space.iter().find(|p| p.0 == s).map(|p| p.1))
                    .collect();
                if !v.is_empty() {
                    row.push((s.name().to_string(), stat(&v)));
                }
            }
            (a, row)
        })
        .collect()
}
