use agents::algorithm::AlgorithmConfig;
use agents::record::{RecordConfig, Recorder};
use agents::run::{self, RunContext, RunSpec};
use agents::testbench::Testbench;
use anyhow::{bail, Context, Result};
use common::Setup;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(clap::Args)]
pub struct Args {
    /// The setup file (configs/setups/*.toml).
    #[arg(long)]
    setup: PathBuf,
    /// RandomAction, IM-PB, SGIM-ACTS, SGIM-PB, Teachers, SGIM-TL, GoalBabbling, or an algorithm file.
    #[arg(long)]
    algorithm: String,
    #[arg(long)]
    iterations: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// SGIM-TL's transferred procedure dataset (an MCAP file from --export-procedures).
    #[arg(long)]
    transfer: Option<PathBuf>,
    /// Writes this run's procedure records as an MCAP dataset for a later --transfer.
    #[arg(long)]
    export_procedures: Option<PathBuf>,
    /// Evaluate every E iterations.
    #[arg(long, default_value_t = 1000)]
    evaluate_every: usize,
    /// Goals per space evaluated in execution mode.
    #[arg(long, default_value_t = 50)]
    execution_sample: usize,
    /// Writes no run.mcap (the record of every episode, evaluation and teacher exchange).
    #[arg(long)]
    no_record: bool,
    /// The record's 3D replay (YuMi setups) for every Nth episode; 0: none.
    #[arg(long, default_value_t = agents::record::DEFAULT_TRACE_EVERY)]
    trace_every: usize,
}

pub fn run(a: Args) -> Result<()> {
    if a.iterations == 0 || a.evaluate_every == 0 {
        bail!("--iterations and --evaluate-every must be at least 1");
    }
    let setup = Setup::load(&a.setup)?;
    let algorithm = AlgorithmConfig::resolve(&a.algorithm)?;
    let transfer = match &a.transfer {
        Some(f) => Some(agents::transfer::read(f, &setup.name, setup.world())?),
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
    let teachers = teachers::build_teachers(&setup).context("building the setup's teachers")?;
    let testbench = Arc::new(Testbench::build(&setup, &teachers)?);
    let ctx = RunContext {
        setup,
        teachers,
        testbench,
    };
    let spec = RunSpec {
        algorithm,
        run: 0,
        iterations: a.iterations,
        seed: a.seed,
        evaluate_every: a.evaluate_every,
        execution_sample: a.execution_sample,
    };
    let bar = super::progress::bar(
        &format!("{} seed {}", spec.algorithm.name, spec.seed),
        a.iterations,
    );
    let mut on_progress = |d: usize| bar.set_position(d as u64);
    let (out, record) = if a.no_record {
        let out = run::run(&ctx, &spec, transfer.as_deref(), &mut on_progress)?;
        (out, None)
    } else {
        std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
        let config = RecordConfig {
            enabled: true,
            trace_every: a.trace_every,
        };
        let mut recorder = Recorder::create(
            &a.out.join("run.mcap"),
            ctx.setup.world(),
            &run::record_meta(&ctx, &spec),
            &config,
        )?;
        let out = run::run_recorded(
            &ctx,
            &spec,
            transfer.as_deref(),
            &mut on_progress,
            &mut recorder,
        )?;
        (out, Some(recorder.finish()?))
    };
    bar.finish_and_clear();
    run::write_outputs(&a.out, std::slice::from_ref(&out))
        .with_context(|| format!("writing {}", a.out.display()))?;
    let mut summary = run::summary(&out);
    summary["peak_rss_mb"] = serde_json::json!(super::progress::peak_rss_mb());
    if let Some(r) = &record {
        summary["record"] = serde_json::json!({
            "file": r.path,
            "bytes": r.bytes,
            "traced_episodes": r.traced_episodes,
            "writer_cpu_seconds": r.writer_cpu_seconds,
            "learner_seconds": r.learner_seconds,
        });
    }
    std::fs::write(
        a.out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )
    .with_context(|| format!("writing {}", a.out.display()))?;
    if let Some(f) = &a.export_procedures {
        agents::transfer::write(f, &ctx.setup.name, ctx.setup.world(), &out.procedures)?;
    }
    super::print_json(&summary)
}
