//! `sgim report DIR --out OUT`: the paper's figures and tables from a run's or an experiment's
//! folder, as PNG and SVG plots and OUT/index.html.

use anyhow::{Context, Result};
use serde_json::json;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// A run's or an experiment's output folder (with its evaluation.csv).
    dir: PathBuf,
    /// Where to write the report (default: DIR/report).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Writes the report of `dir` into `out` and says what it holds.
pub fn report(dir: &Path, out: &Path) -> Result<reports::Report> {
    reports::write(dir, out).with_context(|| format!("report of {}", dir.display()))
}

pub fn run(a: Args) -> Result<()> {
    let out = a.out.clone().unwrap_or_else(|| a.dir.join("report"));
    let r = report(&a.dir, &out)?;
    super::print_json(&json!({
        "index": r.out.join("index.html"),
        "figures": r.figures.iter().map(|f| &f.stem).collect::<Vec<_>>(),
        "tests": r.comparisons.len(),
        "left_out": r.left_out,
    }))
}
