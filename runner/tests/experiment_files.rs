//! Every experiment file the repository ships loads: its setup, and its algorithms, named or
//! given as files relative to the experiment file (not to the working folder, which for this
//! test is runner/).

use runner::experiment::Experiment;
use std::path::{Path, PathBuf};

fn experiment_files() -> Vec<PathBuf> {
    let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let mut out = Vec::new();
    for folder in ["experiments", "ablations"] {
        for e in std::fs::read_dir(configs.join(folder)).unwrap() {
            let p = e.unwrap().path();
            let text = std::fs::read_to_string(&p).unwrap();
            let is_experiment = text.lines().any(|l| l.starts_with("algorithms ="));
            if p.extension().is_some_and(|x| x == "toml") && is_experiment {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

#[test]
fn every_shipped_experiment_file_loads() {
    let files = experiment_files();
    assert!(files.len() >= 9, "{files:?}");
    for f in &files {
        if let Err(e) = Experiment::load(f) {
            panic!("{}: {e}", f.display());
        }
    }
}
