use super::net::{self, NetArgs};
use anyhow::{Context, Result};
use std::path::PathBuf;
use std::time::Duration;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    net: NetArgs,
    /// Output folder: datasets/ (one MCAP file per learner dataset) and summary.json at the end.
    #[arg(long)]
    out: PathBuf,
    /// How long a forwarded demonstration request waits for its teacher (ms).
    #[arg(long, default_value_t = 150)]
    forward_timeout_ms: u64,
    /// How long the registry waits for a new teacher's announcement (ms).
    #[arg(long, default_value_t = 1000)]
    info_timeout_ms: u64,
    /// How many times it asks a new teacher for its announcement (waits of 0.1, 0.2, 0.4 s...
    /// between tries) before it gives up and says so.
    #[arg(long, default_value_t = 6)]
    info_tries: u32,
    /// Failed requests in a row after which a teacher leaves the round robin of requests that
    /// name no teacher (it stays routable if no other expert is live).
    #[arg(long, default_value_t = 3)]
    bench_after: u32,
    /// How long such a teacher stays out of the round robin before it is tried again (ms).
    #[arg(long, default_value_t = 5000)]
    bench_ms: u64,
}

pub fn run(a: Args) -> Result<()> {
    net::init_logs();
    let stop = net::stop_flag()?;
    let session = a.net.open("configs/zenoh/router.json5")?;
    let config = broker::BrokerConfig {
        store: a.out.join("datasets"),
        forward_timeout: Duration::from_millis(a.forward_timeout_ms),
        info_timeout: Duration::from_millis(a.info_timeout_ms),
        info_tries: a.info_tries.max(1),
        bench: broker::registry::Bench {
            after: a.bench_after.max(1),
            time: Duration::from_millis(a.bench_ms),
        },
    };
    let b = broker::Broker::start(&session, config).context("starting the broker")?;
    net::ready(
        "broker",
        serde_json::json!({ "zid": session.zid().to_string() }),
    )?;
    net::wait_for(&stop);
    let stats = b.stop().context("stopping the broker")?;
    let summary = serde_json::to_value(&stats)?;
    std::fs::write(
        a.out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )
    .with_context(|| format!("writing {}", a.out.join("summary.json").display()))?;
    tracing::info!("broker stopped");
    Ok(())
}
