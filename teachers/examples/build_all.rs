//! Builds every teacher of a setup and prints how long it took, how close the demos get to
//! their targets and how far they spread:
//! `cargo run --release -p teachers --example build_all -- configs/setups/simulation.toml`
use common::teacher::Teacher;
use common::Setup;
use std::path::Path;
use teachers::Built;

fn main() {
    let path = std::env::args()
        .nth(1)
        .unwrap_or("configs/setups/simulation.toml".into());
    let setup = match Setup::load(Path::new(&path)) {
        Ok(s) => s,
        Err(e) => return eprintln!("error: {e}"),
    };
    let t0 = std::time::Instant::now();
    let built = match teachers::build_all(&setup) {
        Ok(b) => b,
        Err(e) => return eprintln!("error: {e}"),
    };
    println!("{}: all teachers built in {:?}", setup.name, t0.elapsed());
    for b in &built.all {
        match b {
            Built::Action(t) => {
                let a = t.accuracy();
                println!(
                    "{:<18} {:>3} demos ({} plans tried): touch error mean {:.2} mm, max {:.2} mm; \
                     outcome error (normalised) mean {:.4}, max {:.4}",
                    t.info().name,
                    t.demos().len(),
                    t.tried(),
                    a.touch_mean * 1e3,
                    a.touch_max * 1e3,
                    a.outcome_mean,
                    a.outcome_max
                );
                for space in &t.info().domains {
                    let pts: Vec<&[f64]> = t
                        .demos()
                        .iter()
                        .filter_map(|d| d.outcomes.get(*space).map(|o| o.as_slice()))
                        .collect();
                    let ranges: Vec<String> = (0..space.dims())
                        .map(|k| {
                            let lo = pts.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min);
                            let hi = pts.iter().map(|p| p[k]).fold(f64::NEG_INFINITY, f64::max);
                            format!("[{lo:.2}, {hi:.2}]")
                        })
                        .collect();
                    println!("    {space} spans {}", ranges.join(" x "));
                }
            }
            Built::Procedural(t) => println!(
                "{:<18} {}, {} demos listed",
                t.info().name,
                if t.is_rule() {
                    "construction rule"
                } else {
                    "limited repertoire"
                },
                t.repertoire().len()
            ),
        }
    }
}
