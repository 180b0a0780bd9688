use anyhow::{Context, Result};
use indicatif::{MultiProgress, ProgressBar};
use runner::experiment::{Experiment, JobProgress, Shard};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Mutex;

#[derive(clap::Args)]
pub struct Args {
    /// The experiment file (configs/experiments/*.toml).
    file: PathBuf,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Writes no run.mcap in the runs' folders (overrides the file's `[record]`).
    #[arg(long)]
    no_record: bool,
    /// Makes no report (OUT/report/) at the end.
    #[arg(long)]
    no_report: bool,
    /// Runs only shard I of N (I in 0..N) of the (algorithm, run) pairs: pair k (algorithm
    /// index x runs + run) goes to shard k mod N, with the seed it has in the whole experiment.
    /// For a cluster's job array; `sgim report` then reads the N shards' folders together.
    /// A shard makes no report of its own.
    #[arg(long, value_name = "I/N")]
    shard: Option<Shard>,
}

struct Bars {
    multi: MultiProgress,
    bars: Mutex<HashMap<usize, ProgressBar>>,
}

impl JobProgress for Bars {
    fn start(&self, job: usize, label: &str, total: usize) {
        let b = self.multi.add(super::progress::bar(label, total));
        self.bars
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(job, b);
    }
    fn update(&self, job: usize, done: usize) {
        if let Some(b) = self
            .bars
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(&job)
        {
            b.set_position(done as u64);
        }
    }
    fn finish(&self, job: usize) {
        if let Some(b) = self
            .bars
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(&job)
        {
            b.finish_and_clear();
        }
    }
}

pub fn run(a: Args) -> Result<()> {
    let mut exp = Experiment::load(&a.file)?;
    if a.no_record {
        exp.config.record.enabled = false;
    }
    let bars = Bars {
        multi: MultiProgress::new(),
        bars: Mutex::new(HashMap::new()),
    };
    let (outputs, table) =
        exp.run_shard(&a.out, &bars, a.shard)
            .with_context(|| match a.shard {
                Some(s) => format!("experiment {}, shard {s}", a.file.display()),
                None => format!("experiment {}", a.file.display()),
            })?;
    let spaces: Vec<String> = table
        .first()
        .map(|r| r.1.iter().map(|c| c.0.clone()).collect())
        .unwrap_or_default();
    match a.shard {
        Some(s) => println!(
            "shard {s}: {} of the {} (algorithm, run) pairs; final error (coverage, mean ± std over this shard's runs, {} iterations):",
            outputs.len(),
            exp.pairs(),
            exp.config.iterations
        ),
        None => println!(
            "final error (coverage, mean ± std over {} runs, {} iterations):",
            exp.config.runs, exp.config.iterations
        ),
    }
    print!("{:<14}", "algorithm");
    for s in &spaces {
        print!("{s:>16}");
    }
    println!();
    for (alg, row) in &table {
        print!("{alg:<14}");
        for (_, st) in row {
            print!("{:>16}", format!("{:.3} ± {:.3}", st.mean, st.std));
        }
        println!();
    }
    if a.shard.is_some() {
        println!(
            "the whole experiment's report: sgim report over the {} shards' folders (or their parent folder)",
            a.shard.map_or(1, |s| s.count)
        );
    } else if !a.no_report {
        let r = super::report::report(&a.out, &a.out.join("report"))?;
        println!("report: {}", r.out.join("index.html").display());
    }
    println!("results in {}", a.out.display());
    Ok(())
}
