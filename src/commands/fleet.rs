use super::net;
use anyhow::{Context, Result};
use fleet::fleet_file::FleetFile;
use fleet::launch::Overrides;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The fleet file (configs/fleet/*.toml).
    file: PathBuf,
    /// Output folder: one folder per agent (like `sgim run`), broker/, logs/, fleet.json.
    #[arg(long)]
    out: PathBuf,
    /// Every agent's iterations, instead of the file's.
    #[arg(long)]
    iterations: Option<usize>,
    /// The broker's endpoint, instead of the file's (e.g. tcp/127.0.0.1:17447).
    #[arg(long)]
    endpoint: Option<String>,
    /// Every agent evaluates every N iterations, instead of the file's.
    #[arg(long)]
    evaluate_every: Option<usize>,
}

pub fn run(a: Args) -> Result<()> {
    net::init_logs();
    let stop = net::stop_flag()?;
    let file = FleetFile::load(&a.file)?;
    let exe = std::env::current_exe().context("finding the sgim executable")?;
    let overrides = Overrides {
        iterations: a.iterations,
        endpoint: a.endpoint,
        evaluate_every: a.evaluate_every,
    };
    let v = fleet::launch::run_fleet(&file, &overrides, &exe, &a.out, &stop)
        .with_context(|| format!("fleet {}", a.file.display()))?;
    super::print_json(&v)
}
