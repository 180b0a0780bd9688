//! Cost of executing one YuMi primitive: DMP integration, kinematics, touch and collision checks.
//! `cargo bench -p common --bench primitive`

use common::embodiment::Embodiment;
use common::Setup;
use criterion::{criterion_group, criterion_main, Criterion};
use rand::Rng;
use std::hint::black_box;
use std::path::Path;

fn primitive(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/setups/simulation.toml");
    let setup = Setup::load(&path).unwrap();
    let arm = setup.world().embodiment().as_yumi().unwrap();
    let mut rng = common::seeded_rng(0);
    let prims: Vec<Vec<f64>> = (0..512)
        .map(|_| {
            (0..arm.primitive_dim())
                .map(|_| rng.random_range(-1.0..=1.0))
                .collect()
        })
        .collect();
    let start = arm.start_state();
    let mut i = 0;
    c.bench_function("yumi_primitive", |b| {
        b.iter(|| {
            let mut q = start.clone();
            i = (i + 1) % prims.len();
            black_box(arm.run_primitive(&mut q, &prims[i], &mut rng, None))
        })
    });
    let world = setup.world();
    let action = common::Action::new(arm.primitive_dim(), prims[..4].concat()).unwrap();
    c.bench_function("yumi_action_4_primitives", |b| {
        b.iter(|| black_box(world.execute(&action, &mut rng).unwrap()))
    });
}

criterion_group!(benches, primitive);
criterion_main!(benches);
