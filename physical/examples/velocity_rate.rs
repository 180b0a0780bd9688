//! How many random primitives of a setup a real arm would refuse: the share whose DMP joint
//! trajectory exceeds a fraction of the URDF's velocity limits somewhere.
//! `cargo run -p physical --release --example velocity_rate -- configs/setups/physical.toml 0.9`

use common::embodiment::{Embodiment, Trajectory};
use rand::{Rng, SeedableRng};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let setup = common::Setup::load(std::path::Path::new(
        args.get(1).map_or("configs/setups/physical.toml", |s| s),
    ))?;
    let fraction: f64 = args.get(2).map_or(Ok(0.9), |s| s.parse())?;
    let arm = setup
        .world()
        .embodiment()
        .as_yumi()
        .ok_or("not a YuMi setup")?;
    let limits = arm.chain().limits();
    let dt = arm.spec().dmp.dt;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let n = 10_000;
    let mut refused = 0;
    let mut peak_ratio = Vec::new();
    for _ in 0..n {
        let p: Vec<f64> = (0..14).map(|_| rng.random_range(-1.0..=1.0)).collect();
        let mut q = arm.start_state();
        let mut prev = q.clone();
        let mut t = Trajectory::new();
        arm.run_primitive(&mut q, &p, &mut rng, Some(&mut t));
        let mut worst: f64 = 0.0;
        for s in &t {
            for (j, (a, b)) in prev.iter().zip(s).enumerate() {
                worst = worst.max((b - a).abs() / dt / limits[j].velocity);
            }
            prev = s.clone();
        }
        peak_ratio.push(worst);
        if worst > fraction {
            refused += 1;
        }
    }
    peak_ratio.sort_by(f64::total_cmp);
    println!(
        "{} of {n} random primitives exceed {fraction} x the velocity limits; peak speed / limit: median {:.2}, p90 {:.2}",
        refused,
        peak_ratio[n / 2],
        peak_ratio[n * 9 / 10]
    );
    Ok(())
}
