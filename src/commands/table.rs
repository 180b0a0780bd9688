//! `sgim table`: the interactive table as its own process (physical::table_process).

use super::net::{self, NetArgs};
use anyhow::Result;
use common::Setup;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    net: NetArgs,
    /// The physical robot's EGM file (configs/egm/physical.toml): the robot's name, the table's
    /// wait for joint samples.
    #[arg(long)]
    config: PathBuf,
    /// The setup whose table and arm this is (configs/setups/physical.toml).
    #[arg(long)]
    setup: PathBuf,
}

pub fn run(a: Args) -> Result<()> {
    net::init_logs();
    let stop = net::stop_flag()?;
    let cfg = physical::EgmConfig::load(&a.config)?;
    let setup = Setup::load(&a.setup)?;
    let mut table = physical::table_process::KinematicTable::new(setup.world().clone())?;
    let session = a.net.open("configs/zenoh/client.json5")?;
    let robot = cfg.robot.clone();
    let stats = physical::table_process::serve(
        &session,
        &cfg.robot,
        &mut table,
        cfg.table_timeout(),
        &stop,
        || {
            let _ = net::ready("table", serde_json::json!({ "robot": robot }));
        },
    )?;
    super::print_json(&serde_json::json!({ "table": stats }))
}
