use agents::algorithm::AlgorithmConfig;
use agents::record::RecordConfig;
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
        driver: None,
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
    let record = RecordConfig {
        enabled: !a.no_record,
        trace_every: a.trace_every,
    };
    let n = a.iterations;
    let mut hook = |_: &agents::learner::Learner, it: usize| {
        if it.is_multiple_of(100) || it == n {
            bar.set_position(it as u64);
        }
        true
    };
    let (out, mut summary) = run::run_into_folder(
        &a.out,
        &ctx,
        &spec,
        transfer.as_deref(),
        Some(&record),
        &mut hook,
    )?;
    bar.finish_and_clear();
    summary["peak_rss_mb"] = serde_json::json!(super::progress::peak_rss_mb());
    run::write_summary(&a.out, &summary)?;
    if let Some(f) = &a.export_procedures {
        agents::transfer::write(f, &ctx.setup.name, ctx.setup.world(), &out.procedures)?;
    }
    super::print_json(&summary)
}
