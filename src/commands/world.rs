use anyhow::Result;
use common::action::ActionFile;
use common::Setup;
use serde_json::{json, Map, Value};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The setup file (configs/setups/*.toml).
    #[arg(long)]
    setup: PathBuf,
    /// The action: {"primitives": [[p1, ..., pn], ...]}, parameters in [-1, 1].
    #[arg(long)]
    action: PathBuf,
    /// Seed for the embodiment's noise (the planar arm's hand).
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

pub fn run(a: Args) -> Result<()> {
    let setup = Setup::load(&a.setup)?;
    let world = setup.world();
    let action = ActionFile::load(&a.action, world.primitive_dim())?;
    let mut rng = common::seeded_rng(a.seed);
    let episode = world.execute(&action, &mut rng)?;
    let steps: Vec<Value> = episode
        .steps
        .iter()
        .map(|s| {
            let mut outcomes = Map::new();
            for (space, o) in s.outcomes.iter() {
                outcomes.insert(space.name().into(), json!(o.as_slice()));
            }
            json!({
                "touch": s.touch,
                "collision": s.cancelled == Some(common::world::Cancel::Collision),
                "cancelled": s.cancelled,
                "effect": s.effect,
                "objects": s.objects,
                "outcomes": outcomes,
            })
        })
        .collect();
    super::print_json(&json!({"setup": setup.name, "steps": steps}))
}
