//! `sgim egm-sim`: a simulated YuMi controller speaking EGM on UDP (physical::egm_sim).

use super::net;
use anyhow::{Context, Result};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The controller's settings (configs/egm/sim.toml): rate, speed, latency, lag, each arm's
    /// UDP addresses and start pose.
    #[arg(long)]
    config: PathBuf,
}

pub fn run(a: Args) -> Result<()> {
    net::init_logs();
    let stop = net::stop_flag()?;
    let cfg = physical::SimConfig::load(&a.config)?;
    let sim = physical::egm_sim::start(&cfg).context("starting the simulated controller")?;
    let channels: Vec<String> = sim.addresses.iter().map(|a| a.to_string()).collect();
    net::ready(
        "egm-sim",
        serde_json::json!({ "channels": channels, "rate_hz": cfg.rate_hz, "speed": cfg.speed }),
    )?;
    net::wait_for(&stop);
    let stats = sim.stop();
    super::print_json(&serde_json::json!({ "egm_sim": stats }))
}
