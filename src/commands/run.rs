use anyhow::{bail, Context, Result};
use common::Setup;
use runner::checkpoint::{self, Checkpoint};
use runner::record::RecordConfig;
use runner::{outputs, CheckpointConfig, Run, RunContext, RunSpec};
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::atomic::Ordering;

#[derive(clap::Args)]
pub struct Args {
    /// The setup file (configs/setups/*.toml).
    #[arg(long, required_unless_present = "resume")]
    setup: Option<PathBuf>,
    /// RandomAction, IM-PB, SGIM-ACTS, SGIM-PB, Teachers, SGIM-TL, GoalBabbling, or an algorithm file.
    #[arg(long, required_unless_present = "resume")]
    algorithm: Option<String>,
    #[arg(long, required_unless_present = "resume")]
    iterations: Option<usize>,
    /// The seed [default: 0].
    #[arg(long)]
    seed: Option<u64>,
    /// Output folder (with --resume: DIR by default).
    #[arg(long, required_unless_present = "resume")]
    out: Option<PathBuf>,
    /// SGIM-TL's transferred procedure dataset (an MCAP file from --export-procedures).
    #[arg(long)]
    transfer: Option<PathBuf>,
    /// Writes this run's procedure records as an MCAP dataset for a later --transfer.
    #[arg(long)]
    export_procedures: Option<PathBuf>,
    /// Evaluate every E iterations [default: 1000].
    #[arg(long)]
    evaluate_every: Option<usize>,
    /// Goals per space evaluated in execution mode [default: 50].
    #[arg(long)]
    execution_sample: Option<usize>,
    /// Writes no run.mcap (the record of every episode, evaluation and teacher exchange).
    #[arg(long)]
    no_record: bool,
    /// The record's 3D replay (YuMi setups) for every Nth episode; 0: none [default: 1000].
    #[arg(long)]
    trace_every: Option<usize>,
    /// Writes OUT/checkpoint.bin every C iterations and when stopped by SIGINT/SIGTERM; 0: never
    /// [default: 5000; at 25,000 SGIM-PB iterations a checkpoint is 24 MB and 0.03 s].
    #[arg(long)]
    checkpoint_every: Option<usize>,
    /// And no sooner than this share of the iterations done after the last checkpoint, so that
    /// a long run's checkpoints (each holds the whole memory) cost it a bounded share; 0: every
    /// C iterations exactly [default: 0.1].
    #[arg(long, value_parser = checkpoint_share)]
    checkpoint_share: Option<f64>,
    /// Goes on from DIR/checkpoint.bin (after a kill, a signal or a crash). The run's flags are
    /// the checkpoint's; any given again must match (--no-record, --trace-every,
    /// --checkpoint-every, --checkpoint-share, --export-procedures and --out may change).
    #[arg(long, value_name = "DIR")]
    resume: Option<PathBuf>,
    #[command(flatten)]
    live: super::live::LiveArgs,
}

/// The run's flags once the checkpoint's are merged in.
struct Flags {
    setup: PathBuf,
    algorithm: String,
    iterations: usize,
    seed: u64,
    out: PathBuf,
    transfer: Option<PathBuf>,
    export_procedures: Option<PathBuf>,
    evaluate_every: usize,
    execution_sample: usize,
    no_record: bool,
    trace_every: usize,
    checkpoint_every: usize,
    checkpoint_share: f64,
}

/// `--checkpoint-share`, checked where it is parsed.
pub(super) fn checkpoint_share(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{e}"))?;
    CheckpointConfig::check_share(v)
}

/// A path as stored in a checkpoint: absolute, so that a run resumed from another folder finds
/// its files.
fn absolute(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf())
}

/// An algorithm's name, or its file's absolute path.
fn algorithm_key(a: &str) -> String {
    if Path::new(a).is_file() {
        absolute(Path::new(a)).to_string_lossy().into_owned()
    } else {
        a.to_string()
    }
}

/// A flag of the run itself: given, taken from the checkpoint, or both and equal.
fn same<T: FromStr>(
    c: Option<&Checkpoint>,
    name: &str,
    given: Option<T>,
    key: impl Fn(&T) -> String,
) -> Result<Option<T>> {
    let Some(c) = c else {
        return Ok(given);
    };
    match (given, c.arg(name)) {
        (None, None) => Ok(None),
        (Some(_), None) => bail!("--{name}: the checkpointed run had none; drop it"),
        (None, Some(s)) => match s.parse::<T>() {
            Ok(v) => Ok(Some(v)),
            Err(_) => bail!("the checkpoint's --{name} `{s}` does not parse"),
        },
        (Some(g), Some(s)) if key(&g) == s => Ok(Some(g)),
        (Some(g), Some(s)) => bail!(
            "--{name} {} differs from the checkpoint's {s}: drop it to take the checkpoint's",
            key(&g)
        ),
    }
}

/// A flag that may change at resume: given, else the checkpoint's, else none.
fn either<T: FromStr>(c: Option<&Checkpoint>, name: &str, given: Option<T>) -> Option<T> {
    given.or_else(|| c.and_then(|c| c.arg(name)).and_then(|s| s.parse().ok()))
}

fn flags(a: Args, c: Option<&Checkpoint>) -> Result<Flags> {
    let path_key = |p: &PathBuf| absolute(p).to_string_lossy().into_owned();
    let num = |v: &usize| v.to_string();
    let setup = same(c, "setup", a.setup, path_key)?;
    let algorithm = same(c, "algorithm", a.algorithm, |s| algorithm_key(s))?;
    let iterations = same(c, "iterations", a.iterations, num)?;
    let seed = same(c, "seed", a.seed, |v| v.to_string())?.unwrap_or(0);
    let transfer = same(c, "transfer", a.transfer, path_key)?;
    let evaluate_every = same(c, "evaluate-every", a.evaluate_every, num)?.unwrap_or(1000);
    let execution_sample = same(c, "execution-sample", a.execution_sample, num)?.unwrap_or(50);
    let (Some(setup), Some(algorithm), Some(iterations)) = (setup, algorithm, iterations) else {
        bail!("the checkpoint does not say its run's --setup, --algorithm and --iterations");
    };
    let out = match (a.out, c.and(a.resume.as_ref())) {
        (Some(o), _) => o,
        (None, Some(dir)) => dir.clone(),
        (None, None) => bail!("--out DIR is needed"),
    };
    Ok(Flags {
        setup,
        algorithm,
        iterations,
        seed,
        out,
        transfer,
        export_procedures: either(c, "export-procedures", a.export_procedures),
        evaluate_every,
        execution_sample,
        no_record: a.no_record || either(c, "no-record", None::<bool>).unwrap_or(false),
        trace_every: either(c, "trace-every", a.trace_every)
            .unwrap_or(runner::record::DEFAULT_TRACE_EVERY),
        checkpoint_every: either(c, "checkpoint-every", a.checkpoint_every).unwrap_or(5000),
        checkpoint_share: either(c, "checkpoint-share", a.checkpoint_share)
            .unwrap_or(runner::DEFAULT_CHECKPOINT_SHARE),
    })
}

/// The flags stored with each checkpoint (paths absolute).
fn stored(f: &Flags) -> Vec<(String, String)> {
    let mut v = vec![
        ("setup", absolute(&f.setup).to_string_lossy().into_owned()),
        ("algorithm", algorithm_key(&f.algorithm)),
        ("iterations", f.iterations.to_string()),
        ("seed", f.seed.to_string()),
        ("evaluate-every", f.evaluate_every.to_string()),
        ("execution-sample", f.execution_sample.to_string()),
        ("no-record", f.no_record.to_string()),
        ("trace-every", f.trace_every.to_string()),
        ("checkpoint-every", f.checkpoint_every.to_string()),
        ("checkpoint-share", f.checkpoint_share.to_string()),
    ];
    if let Some(t) = &f.transfer {
        v.push(("transfer", absolute(t).to_string_lossy().into_owned()));
    }
    if let Some(e) = &f.export_procedures {
        // Not created yet: its folder made absolute.
        let p = match (e.parent(), e.file_name()) {
            (Some(d), Some(n)) if !d.as_os_str().is_empty() => absolute(d).join(n),
            _ => absolute(Path::new(".")).join(e),
        };
        v.push(("export-procedures", p.to_string_lossy().into_owned()));
    }
    v.into_iter().map(|(k, s)| (k.to_string(), s)).collect()
}

pub fn run(a: Args) -> Result<()> {
    let resume = match &a.resume {
        Some(dir) => {
            let file = checkpoint::path_in(dir);
            let c = checkpoint::read(&file).with_context(|| {
                format!(
                    "resuming from {} (a run that completes removes its checkpoint)",
                    dir.display()
                )
            })?;
            Some((c, file))
        }
        None => None,
    };
    let live_args = a.live.clone();
    let f = flags(a, resume.as_ref().map(|r| &r.0))?;
    if f.iterations == 0 || f.evaluate_every == 0 {
        bail!("--iterations and --evaluate-every must be at least 1");
    }
    let setup = Setup::load(&f.setup)?;
    let algorithm = runner::algorithm_file::resolve(&f.algorithm)?;
    let transfer = match &f.transfer {
        Some(file) => Some(runner::transfer::read(file, &setup.name, setup.world())?),
        None => None,
    };
    // Checked before any teacher is built or anything learnt.
    match (algorithm.transfer, transfer.is_some()) {
        (true, false) => bail!("algorithm {} needs --transfer FILE", algorithm.name),
        (false, true) => bail!(
            "algorithm {} does not use a transferred dataset: drop --transfer",
            algorithm.name
        ),
        _ => {}
    }
    let live = live_args.start(!f.no_record)?;
    // SIGINT and SIGTERM stop the run after its current iteration, checkpointed.
    let stop = super::net::stop_flag()?;
    let ctx = RunContext::of(setup).context("building the setup's teachers and testbench")?;
    let spec = RunSpec {
        algorithm,
        run: 0,
        iterations: f.iterations,
        seed: f.seed,
        evaluate_every: f.evaluate_every,
        evaluate_at: Vec::new(),
        execution_sample: f.execution_sample,
    };
    let bar = super::progress::bar(
        &format!("{} seed {}", spec.algorithm.name, spec.seed),
        f.iterations,
    );
    if let Some((c, _)) = &resume {
        bar.set_position(c.done as u64);
    }
    let record = RecordConfig {
        enabled: !f.no_record,
        trace_every: f.trace_every,
        live: live.clone(),
    };
    let checkpoints = (f.checkpoint_every > 0).then(|| CheckpointConfig {
        dir: f.out.clone(),
        every: f.checkpoint_every,
        share: f.checkpoint_share,
        args: stored(&f),
    });
    let n = f.iterations;
    let mut hook = |_: &agents::Learner, it: usize| {
        if it.is_multiple_of(100) || it == n {
            bar.set_position(it as u64);
        }
        !stop.load(Ordering::SeqCst)
    };
    let (resume, resume_file) = match resume {
        Some((c, file)) => (Some(c), Some(file)),
        None => (None, None),
    };
    let done = Run::new(&ctx, &spec)
        .transfer(transfer.as_deref())
        .record(&record)
        .hook(&mut hook)
        .checkpoints(checkpoints.as_ref())
        .resume(resume)
        .into_folder(&f.out)
        .execute()
        .with_context(|| match &resume_file {
            Some(file) => format!("resuming from {}", file.display()),
            None => format!("running into {}", f.out.display()),
        })?;
    let (out, mut summary) = (done.output, done.summary);
    bar.finish_and_clear();
    super::live::finish(live.as_ref(), &mut summary);
    summary["peak_rss_mb"] = serde_json::json!(super::progress::peak_rss_mb());
    outputs::write_summary(&f.out, &summary)?;
    if let Some(file) = &f.export_procedures {
        runner::transfer::write(file, &ctx.setup.name, ctx.setup.world(), &out.procedures)?;
    }
    super::print_json(&summary)?;
    if out.iterations < f.iterations {
        match &checkpoints {
            Some(_) => bail!(
                "stopped at iteration {} of {}: outputs written for the iterations done; \
                 go on with `sgim run --resume {}`",
                out.iterations,
                f.iterations,
                f.out.display()
            ),
            None => bail!(
                "stopped at iteration {} of {}: outputs written for the iterations done \
                 (no checkpoint: --checkpoint-every 0)",
                out.iterations,
                f.iterations
            ),
        }
    }
    Ok(())
}
