//! Builds every teacher of a setup and prints how long it took and how accurate the demos are.
//! `cargo run --release -p teachers --example build_all -- configs/setups/simulation.toml`
use common::Setup;
use std::path::Path;
use teachers::Built;

fn main() {
    let path = std::env::args()
        .nth(1)
        .unwrap_or("configs/setups/simulation.toml".into());
    let setup = Setup::load(Path::new(&path)).expect("setup");
    let t0 = std::time::Instant::now();
    let ws = teachers::Workspace::new(setup.world());
    println!("workspace {:?}", t0.elapsed());
    let t0 = std::time::Instant::now();
    let built = teachers::build_all(&setup).expect("teachers");
    println!("all teachers {:?}", t0.elapsed());
    drop(ws);
    for b in &built.all {
        match b {
            Built::Action(t) => {
                let a = t.accuracy();
                println!("{:<18} {:>3} demos ({} tried): touch error mean {:.2} mm max {:.2} mm; outcome error mean {:.4} max {:.4}",
                    common::teacher::Teacher::info(t.as_ref()).name, t.demos().len(), t.tried(), a.touch_mean * 1e3, a.touch_max * 1e3, a.outcome_mean, a.outcome_max);
            }
            Built::Procedural(t) => println!(
                "{:<18} rule {}",
                common::teacher::Teacher::info(t.as_ref()).name,
                t.is_rule()
            ),
        }
    }
}
