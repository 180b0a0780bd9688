//! `sgim experiment --shard I/N` and `sgim report` over the shards: a 2-way split of a small
//! experiment writes, pair by pair, the CSV files the unsharded experiment writes; the report of
//! the shards read together (their parent folder, or the folders themselves in any order) is the
//! report of the whole; bad shards and mismatched folders are refused with errors that say why.

mod support;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use support::{copy_tree, ok, refused, root, sgim, Scratch};

/// Two algorithms x 3 runs: 6 pairs, so that each of 2 shards holds pairs of both algorithms
/// and of several runs (pair k = algorithm x 3 + run goes to shard k mod 2).
fn experiment(seed: u64, algorithms: &str, runs: usize, iterations: usize) -> String {
    format!(
        "setup = {:?}\nalgorithms = [{algorithms}]\nruns = {runs}\niterations = {iterations}\nevaluate_every = 100\nseed = {seed}\nexecution_sample = 5\n",
        root().join("configs/setups/simulation.toml").to_string_lossy()
    )
}

const SHARDS: usize = 2;

/// The experiment run whole and in 2 shards, once for every test of this file.
struct Fixture {
    scratch: Scratch,
    file: String,
    whole: PathBuf,
    /// The shards' parent folder: shard-0/, shard-1/.
    parts: PathBuf,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let scratch = Scratch::new("shards");
        let file = scratch.write("e.toml", &experiment(7, "\"SGIM-PB\", \"IM-PB\"", 3, 300));
        let whole = scratch.0.join("whole");
        ok(&sgim(&[
            "experiment",
            &file,
            "--out",
            &whole.to_string_lossy(),
            "--no-record",
            "--no-report",
        ]));
        let parts = scratch.0.join("parts");
        for i in 0..SHARDS {
            let out = parts.join(format!("shard-{i}"));
            let o = sgim(&[
                "experiment",
                &file,
                "--out",
                &out.to_string_lossy(),
                "--no-record",
                "--shard",
                &format!("{i}/{SHARDS}"),
            ]);
            ok(&o);
            assert!(
                !out.join("report").exists(),
                "a shard makes no report of its own"
            );
        }
        Fixture {
            scratch,
            file,
            whole,
            parts,
        }
    })
}

/// The CSV files of every run folder under `dir`/runs, by run and file name.
fn run_csvs(dir: &Path) -> BTreeMap<(String, String), Vec<u8>> {
    let mut out = BTreeMap::new();
    for run in std::fs::read_dir(dir.join("runs")).unwrap() {
        let run = run.unwrap().path();
        for f in std::fs::read_dir(&run).unwrap() {
            let f = f.unwrap().path();
            if f.extension().is_some_and(|e| e == "csv") {
                let key = (
                    run.file_name().unwrap().to_string_lossy().into_owned(),
                    f.file_name().unwrap().to_string_lossy().into_owned(),
                );
                out.insert(key, std::fs::read(&f).unwrap());
            }
        }
    }
    out
}

#[test]
fn a_sharded_experiment_writes_the_unsharded_experiments_runs() {
    let f = fixture();
    let whole = run_csvs(&f.whole);
    let runs: Vec<&String> = whole.keys().map(|k| &k.0).collect();
    assert!(runs.contains(&&"SGIM-PB-2".to_string()), "{runs:?}");
    let mut sharded: BTreeMap<(String, String), Vec<u8>> = BTreeMap::new();
    for i in 0..SHARDS {
        let shard = run_csvs(&f.parts.join(format!("shard-{i}")));
        let algorithms: Vec<&str> = shard
            .keys()
            .map(|k| k.0.rsplit_once('-').unwrap().0)
            .collect();
        assert!(
            algorithms.contains(&"SGIM-PB") && algorithms.contains(&"IM-PB"),
            "shard {i} holds pairs of both algorithms: {algorithms:?}"
        );
        for (k, v) in shard {
            assert!(
                sharded.insert(k.clone(), v).is_none(),
                "{k:?} is in two shards"
            );
        }
    }
    assert_eq!(
        whole.keys().collect::<Vec<_>>(),
        sharded.keys().collect::<Vec<_>>(),
        "the shards hold every pair of the whole, once"
    );
    for (k, v) in &whole {
        assert!(sharded[k] == *v, "{k:?}: the shard's file differs");
    }
}

/// The files of a report that do not name the folder it was made from.
fn report_files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv" || e == "svg"))
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect()
}

#[test]
fn the_report_over_the_shards_is_the_report_over_the_whole() {
    let f = fixture();
    let s = &f.scratch;
    let whole = s.path("report-whole");
    ok(&sgim(&[
        "report",
        &f.whole.to_string_lossy(),
        "--out",
        &whole,
    ]));
    let expected = report_files(Path::new(&whole));
    assert!(
        expected.contains_key("final_errors.csv") && expected.contains_key("evaluation.svg"),
        "{:?}",
        expected.keys()
    );
    // The parent folder, and the shards' folders given in another order.
    let parent = s.path("report-parent");
    ok(&sgim(&[
        "report",
        &f.parts.to_string_lossy(),
        "--out",
        &parent,
    ]));
    let listed = s.path("report-listed");
    ok(&sgim(&[
        "report",
        &f.parts.join("shard-1").to_string_lossy(),
        &f.parts.join("shard-0").to_string_lossy(),
        "--out",
        &listed,
    ]));
    for rep in [parent, listed] {
        let got = report_files(Path::new(&rep));
        assert_eq!(
            got.keys().collect::<Vec<_>>(),
            expected.keys().collect::<Vec<_>>(),
            "{rep}"
        );
        for (name, bytes) in &expected {
            assert!(got[name] == *bytes, "{rep}/{name} differs from the whole's");
        }
    }
}

#[test]
fn bad_shards_are_refused() {
    let f = fixture();
    for bad in ["3/2", "2/2", "0/0", "x", "1", "1/x", "-1/2", "1/2/3", ""] {
        refused(
            &[
                "experiment",
                &f.file,
                "--out",
                &f.scratch.path("unused"),
                &format!("--shard={bad}"),
            ],
            &["--shard", &format!("`{bad}`")],
        );
    }
    assert!(!Path::new(&f.scratch.path("unused")).exists());
    // More shards than pairs: some would run nothing.
    refused(
        &[
            "experiment",
            &f.file,
            "--out",
            &f.scratch.path("seven"),
            "--shard",
            "0/7",
        ],
        &["--shard 0/7", "6 (algorithm, run) pairs"],
    );
    let shard = |i: usize| {
        f.parts
            .join(format!("shard-{i}"))
            .to_string_lossy()
            .into_owned()
    };
    let out = f.scratch.path("refused");
    // A shard given twice, a shard missing, several folders without --out.
    refused(
        &["report", &shard(0), &shard(1), &shard(0), "--out", &out],
        &["both hold SGIM-PB-0"],
    );
    // A parent folder holding only shard 1 of 2 (one shard's folder given alone is reported as
    // it is).
    let partial = f.scratch.0.join("partial");
    copy_tree(&f.parts.join("shard-1"), &partial.join("shard-1"));
    refused(
        &["report", &partial.to_string_lossy(), "--out", &out],
        &["0/2 missing"],
    );
    refused(&["report", &shard(0), &shard(1)], &["--out"]);
    // A folder that is not a shard.
    refused(
        &[
            "report",
            &shard(0),
            &f.whole.to_string_lossy(),
            "--out",
            &out,
        ],
        &["not a shard"],
    );
    // A shard of another experiment (another seed): its identity differs.
    let other = f.scratch.write(
        "other.toml",
        &experiment(8, "\"SGIM-PB\", \"IM-PB\"", 3, 300),
    );
    let other_out = f.scratch.path("other-shard-1");
    ok(&sgim(&[
        "experiment",
        &other,
        "--out",
        &other_out,
        "--no-record",
        "--shard",
        "1/2",
    ]));
    refused(
        &["report", &shard(0), &other_out, "--out", &out],
        &["different experiments", "other.toml", "e.toml"],
    );
    // Another split of the same experiment.
    let third = f.scratch.path("third-of-3");
    ok(&sgim(&[
        "experiment",
        &f.file,
        "--out",
        &third,
        "--no-record",
        "--shard",
        "2/3",
    ]));
    refused(
        &["report", &shard(0), &shard(1), &third, "--out", &out],
        &["shards of 3 and of 2"],
    );
    assert!(!Path::new(&out).exists(), "nothing written when refused");
}
