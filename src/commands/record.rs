//! `sgim record`: one action of a setup, executed from the reset state, recorded as MCAP with its
//! 3D replay (YuMi setups), for Foxglove.

use anyhow::Result;
use common::action::ActionFile;
use common::Setup;
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The setup file (configs/setups/*.toml).
    #[arg(long)]
    setup: PathBuf,
    /// The action: {"primitives": [[p1, ..., pn], ...]}, parameters in [-1, 1].
    #[arg(long)]
    action: PathBuf,
    /// The MCAP file to write.
    #[arg(long)]
    out: PathBuf,
    /// Seed for the embodiment's noise (the planar arm's hand).
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

pub fn run(a: Args) -> Result<()> {
    let setup = Setup::load(&a.setup)?;
    let action = ActionFile::load(&a.action, setup.world().primitive_dim())?;
    let (episode, summary) = runner::record::record_action(&a.out, &setup, &action, a.seed)?;
    super::print_json(&json!({
        "file": summary.path,
        "bytes": summary.bytes,
        "messages": summary.messages,
        "replayed_in_3d": summary.traced_episodes > 0,
        "primitives": action.len(),
        "collided": episode.collided(),
        "outcomes": episode
            .final_outcomes()
            .iter()
            .map(|(s, o)| (s.name().to_string(), json!(o.as_slice())))
            .collect::<serde_json::Map<_, _>>(),
    }))
}
