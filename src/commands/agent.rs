use super::net::{self, NetArgs};
use anyhow::Result;
use fleet::agent::{AgentError, AgentSpec};
use fleet::remote_teacher::Timeouts;
use runner::record::RecordConfig;
use std::path::PathBuf;
use std::time::Duration;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    net: NetArgs,
    /// This learner's name in the fleet (its dataset's name).
    #[arg(long)]
    name: String,
    /// The setup file (configs/setups/*.toml): right arm, left arm or physical.
    #[arg(long)]
    setup: PathBuf,
    /// RandomAction, IM-PB, SGIM-ACTS, SGIM-PB, Teachers, SGIM-TL, GoalBabbling, or an algorithm file.
    #[arg(long)]
    algorithm: String,
    #[arg(long)]
    iterations: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder (the same files as `sgim run`).
    #[arg(long)]
    out: PathBuf,
    /// SGIM-TL: fetch this learner's dataset from the broker before the first iteration.
    #[arg(long)]
    transfer_from: Option<String>,
    /// Also ask the broker's LiveTransfer teacher (the other learners' datasets).
    #[arg(long)]
    live_transfer: bool,
    /// The LiveTransfer strategy's cost (default: the algorithm's procedural-teacher cost).
    #[arg(long)]
    live_transfer_cost: Option<f64>,
    /// A teacher of the fleet beyond the setup's, as NAME:KIND:SPACE,SPACE (e.g.
    /// MyTeacher:procedure:omega3); repeatable. Asked under NAME.
    #[arg(long, value_parser = fleet::fleet_file::parse_teacher)]
    extra_teacher: Vec<common::teacher::TeacherInfo>,
    /// Publishes new procedure records every N iterations.
    #[arg(long, default_value_t = 100)]
    publish_every: usize,
    #[arg(long, default_value_t = 1000)]
    evaluate_every: usize,
    #[arg(long, default_value_t = 50)]
    execution_sample: usize,
    /// How long a demonstration request waits (ms), then the learner explores alone.
    #[arg(long, default_value_t = 200)]
    demo_timeout_ms: u64,
    /// How long the learner polls for a demonstration (us) before it sleeps on it: its core
    /// stays its own (docs/fleet.md, "Latency"); 0: it sleeps at once.
    #[arg(long, default_value_t = fleet::remote_teacher::DEMO_SPIN.as_micros() as u64)]
    demo_spin_us: u64,
    /// How long each dataset batch waits (ms).
    #[arg(long, default_value_t = 2000)]
    dataset_timeout_ms: u64,
    /// Records per dataset batch.
    #[arg(long, default_value_t = 2000)]
    dataset_batch: u32,
    /// Writes no run.mcap.
    #[arg(long)]
    no_record: bool,
    #[arg(long, default_value_t = runner::record::DEFAULT_TRACE_EVERY)]
    trace_every: usize,
    /// Runs the actions on a YuMi through ABB EGM with this file's settings
    /// (configs/egm/physical.toml; docs/physical-robot.md) instead of the setup's driver.
    #[arg(long)]
    egm: Option<PathBuf>,
    /// Writes OUT/checkpoint.bin every C iterations and when stopped by SIGINT/SIGTERM; 0: never.
    #[arg(long, default_value_t = 5000)]
    checkpoint_every: usize,
    /// And no sooner than this share of the iterations done after the last checkpoint (0 to 1;
    /// 0: every C iterations exactly), as `sgim run`'s.
    #[arg(long, default_value_t = runner::DEFAULT_CHECKPOINT_SHARE, value_parser = super::run::checkpoint_share)]
    checkpoint_share: f64,
    /// Goes on from DIR/checkpoint.bin: give the interrupted agent's flags again (checked
    /// against the checkpoint).
    #[arg(long, value_name = "DIR")]
    resume: Option<PathBuf>,
    #[command(flatten)]
    live: super::live::LiveArgs,
}

pub fn run(a: Args) -> Result<()> {
    net::init_logs();
    let stop = net::stop_flag()?;
    let session = a.net.open("configs/zenoh/client.json5")?;
    // The learner's demonstration requests go on a low-latency session of their own (small
    // frames only; docs/fleet.md, "Latency").
    let requests = a.net.open_low_latency("configs/zenoh/client.json5")?;
    let live = a.live.start(!a.no_record)?;
    let spec = AgentSpec {
        name: a.name,
        setup: a.setup,
        algorithm: a.algorithm,
        iterations: a.iterations,
        seed: a.seed,
        evaluate_every: a.evaluate_every,
        execution_sample: a.execution_sample,
        transfer_from: a.transfer_from,
        live_transfer: a.live_transfer,
        live_transfer_cost: a.live_transfer_cost,
        extra_teachers: a.extra_teacher,
        publish_every: a.publish_every,
        timeouts: Timeouts {
            demo: Duration::from_millis(a.demo_timeout_ms),
            demo_spin: Duration::from_micros(a.demo_spin_us),
            dataset: Duration::from_millis(a.dataset_timeout_ms),
            ..Timeouts::default()
        },
        dataset_batch: a.dataset_batch,
        record: RecordConfig {
            enabled: !a.no_record,
            trace_every: a.trace_every,
            live: live.clone(),
        },
        out: a.out,
    };
    let live_url = live.as_ref().map(|l| format!("ws://{}", l.local_addr()));
    net::ready(
        "agent",
        serde_json::json!({ "name": spec.name, "live": live_url }),
    )?;
    let driver = a
        .egm
        .map(|f| physical::egm_driver::factory(&f, &spec.setup, &session))
        .transpose()?;
    let checkpoints = fleet::agent::AgentCheckpoints {
        every: a.checkpoint_every,
        share: a.checkpoint_share,
        resume: a.resume,
    };
    let mut summary = fleet::agent::run_agent_checkpointed(
        &session,
        &requests,
        &spec,
        driver,
        &stop,
        &checkpoints,
    )
    .map_err(with_flags)?;
    super::live::finish(live.as_ref(), &mut summary);
    summary["peak_rss_mb"] = serde_json::json!(super::progress::peak_rss_mb());
    runner::outputs::write_summary(&spec.out, &summary)?;
    super::print_json(&summary)
}

/// The library's error, with the flags that set what it is about.
fn with_flags(e: AgentError) -> anyhow::Error {
    let flags = match &e {
        AgentError::TransferSourceMissing(_) => "give --transfer-from LEARNER",
        AgentError::TransferSourceUnused(_) => "drop --transfer-from",
        AgentError::ZeroInterval => "--iterations, --evaluate-every and --publish-every",
        AgentError::ExtraTeacherSpace { .. } | AgentError::ExtraTeacherName(_) => "--extra-teacher",
        _ => return e.into(),
    };
    anyhow::anyhow!("{e} ({flags})")
}
