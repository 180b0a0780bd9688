use anyhow::Result;
use common::embodiment::Embodiment;
use common::{Action, Setup};
use rand::Rng;
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The setup file.
    #[arg(long)]
    setup: PathBuf,
    /// Number of random single-primitive actions.
    #[arg(long, default_value_t = 10_000)]
    count: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Random primitives from the start pose: the rate of touches, collisions and air, and where the
/// touches land. Tells whether random exploration reaches the table often enough.
pub fn run(a: Args) -> Result<()> {
    let setup = Setup::load(&a.setup)?;
    let world = setup.world();
    let dim = world.primitive_dim();
    let mut rng = common::seeded_rng(a.seed);
    let (mut touch, mut collision, mut air) = (0usize, 0usize, 0usize);
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    let mut contacts: std::collections::BTreeMap<String, usize> = Default::default();
    for _ in 0..a.count {
        let params: Vec<f64> = (0..dim).map(|_| rng.random_range(-1.0..=1.0)).collect();
        let action = Action::new(dim, params)?;
        let ep = world.execute(&action, &mut rng)?;
        let s = &ep.steps[0];
        if let Some(p) = s.touch {
            touch += 1;
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        } else if s.cancelled.is_some() {
            collision += 1;
            if let Some(arm) = world.embodiment().as_yumi() {
                // Run the primitive again on the arm alone to name what collided.
                let mut q = arm.start_state();
                arm.run_primitive(&mut q, action.primitive(0), &mut rng, None);
                if let Some(c) = arm.collision_at(&q) {
                    *contacts
                        .entry(format!("{} / {}", c.shape, c.obstacle))
                        .or_default() += 1;
                }
            }
        } else {
            air += 1;
        }
    }
    let n = a.count.max(1) as f64;
    super::print_json(&json!({
        "setup": setup.name, "count": a.count,
        "touch_rate": touch as f64 / n, "collision_rate": collision as f64 / n, "air_rate": air as f64 / n,
        "touch_x": [lo[0], hi[0]], "touch_y": [lo[1], hi[1]],
        "collisions": contacts,
    }))
}
