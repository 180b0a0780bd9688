//! `sgim report DIR --out OUT`: the paper's figures and tables from a run's or an experiment's
//! folder, as PNG and SVG plots and OUT/index.html.

use anyhow::{bail, Context, Result};
use serde_json::json;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// A run's or an experiment's output folder (with its evaluation.csv); or the folder holding
    /// an experiment's shards (`sgim experiment --shard I/N --out DIR/shard-I`); or the shards'
    /// folders themselves, every one of them, read together.
    #[arg(required = true, num_args = 1..)]
    dirs: Vec<PathBuf>,
    /// Where to write the report (default: DIR/report; with several folders it must be given).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Writes the report of `dir` into `out` and says what it holds.
pub fn report(dir: &Path, out: &Path) -> Result<reports::Report> {
    reports::write(dir, out).with_context(|| format!("report of {}", dir.display()))
}

pub fn run(a: Args) -> Result<()> {
    let r = match (a.dirs.as_slice(), &a.out) {
        ([dir], out) => report(dir, &out.clone().unwrap_or_else(|| dir.join("report")))?,
        (dirs, Some(out)) => {
            let label = common_parent(dirs);
            reports::write_shards(dirs, &label, out).with_context(|| {
                format!(
                    "report of the shards {}",
                    dirs.iter()
                        .map(|d| d.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            })?
        }
        (_, None) => bail!(
            "several folders (the shards of an experiment) need --out OUT: where their report goes"
        ),
    };
    super::print_json(&json!({
        "index": r.out.join("index.html"),
        "figures": r.figures.iter().map(|f| &f.stem).collect::<Vec<_>>(),
        "tests": r.comparisons.len(),
        "left_out": r.left_out,
    }))
}

/// The deepest folder holding every one of `dirs` (what index.html names them by).
fn common_parent(dirs: &[PathBuf]) -> PathBuf {
    let mut parent = dirs[0].parent().map(Path::to_path_buf).unwrap_or_default();
    while !dirs.iter().all(|d| d.starts_with(&parent)) {
        match parent.parent() {
            Some(p) => parent = p.to_path_buf(),
            None => return dirs[0].clone(),
        }
    }
    if parent.as_os_str().is_empty() {
        PathBuf::from(".")
    } else {
        parent
    }
}
