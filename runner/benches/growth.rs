//! How a learner's cost grows with what it has learned (issue 19, item 4): the wall time of one
//! iteration, averaged over the 1,000 iterations before 1,000, 10,000, 25,000, 100,000 and
//! 250,000, and the resident memory per stored record, for SGIM-PB on the simulation setup and
//! goal babbling on the planar arm. No evaluation, no record: the learner's own steps only.
//!
//!     cargo bench -p runner --bench growth [-- --max N] [--only sgim-pb|goal-babbling]
//!
//! Run on one core (`taskset -c 0`) to compare two versions side by side. Prints a table.

use agents::{AlgorithmConfig, Learner};
use common::Setup;
use std::path::Path;
use std::time::Instant;

const CHECKPOINTS: [usize; 5] = [1_000, 10_000, 25_000, 100_000, 250_000];
const WINDOW: usize = 1_000;

fn rss_bytes() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    Some(kb * 1024.0)
}

fn grow(name: &str, setup: &str, algorithm: &str, max: usize) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let setup = Setup::load(&root.join(setup)).unwrap();
    let teachers = teachers::build_teachers(&setup).unwrap();
    let algorithm = AlgorithmConfig::shipped(algorithm).unwrap();
    let base = rss_bytes().unwrap_or(0.0);
    let mut learner = Learner::new(setup.world().clone(), algorithm, &teachers, None, 1).unwrap();
    let mut window_start = Instant::now();
    for i in 1..=max {
        learner.step().unwrap();
        if CHECKPOINTS.contains(&(i + WINDOW)) {
            window_start = Instant::now();
        }
        if CHECKPOINTS.contains(&i) {
            let us = window_start.elapsed().as_secs_f64() * 1e6 / WINDOW as f64;
            let records = learner.memory().records().len().max(1);
            let per_record = rss_bytes().map(|r| (r - base).max(0.0) / records as f64);
            println!(
                "| {name} | {i} | {us:.1} | {records} | {} |",
                per_record.map_or("-".into(), |b| format!("{b:.0}"))
            );
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| args.windows(2).find(|w| w[0] == flag).map(|w| w[1].clone());
    let bench = args.iter().any(|a| a == "--bench");
    // `cargo test --benches` runs this without --bench: a short smoke run.
    let max: usize = value("--max")
        .map(|m| m.parse().expect("--max N"))
        .unwrap_or(if bench { 250_000 } else { 1_000 });
    assert!(
        CHECKPOINTS.contains(&max),
        "--max is one of {CHECKPOINTS:?}"
    );
    let only = value("--only");
    let child = args.iter().any(|a| a == "--child");
    if !child {
        println!("| learner | iterations | us per iteration (last 1,000) | records | resident bytes per record |");
        println!("|---|---|---|---|---|");
    }
    let runs = [
        ("sgim-pb", "configs/setups/simulation.toml", "SGIM-PB"),
        (
            "goal-babbling",
            "configs/setups/planar-arm.toml",
            "GoalBabbling",
        ),
    ];
    for (name, setup, algorithm) in runs {
        match &only {
            Some(o) if o == name => grow(name, setup, algorithm, max),
            Some(_) => {}
            // Each learner in a process of its own: memory freed by one would otherwise count
            // as resident for the next.
            None => {
                let ok = std::process::Command::new(std::env::current_exe().unwrap())
                    .args(&args[1..])
                    .args(["--only", name, "--child"])
                    .status()
                    .unwrap()
                    .success();
                assert!(ok, "{name} failed");
            }
        }
    }
}
