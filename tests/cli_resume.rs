//! `sgim run --resume DIR`: a run killed with SIGKILL (or stopped with SIGTERM) and resumed from
//! its checkpoint ends with the CSV files of an uninterrupted run of the same seed, byte for
//! byte; another run's flags and a corrupt checkpoint are refused cleanly.

mod support;

use std::path::Path;
use std::time::{Duration, Instant};
use support::procs::Proc;
use support::{ok, refused, sgim, Scratch};

fn args(out: &str) -> Vec<String> {
    [
        "run",
        "--setup",
        "configs/setups/simulation.toml",
        "--algorithm",
        "SGIM-PB",
        "--iterations",
        "3000",
        "--seed",
        "5",
        "--evaluate-every",
        "500",
        "--execution-sample",
        "10",
        "--checkpoint-every",
        "400",
        "--no-record",
        "--out",
        out,
    ]
    .into_iter()
    .map(String::from)
    .collect()
}

fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

/// Starts the run into `out` and waits until its first checkpoint exists.
fn start_until_checkpoint(name: &str, dir: &Path, out: &str) -> Proc {
    let mut p = Proc::start(name, dir, &strs(&args(out)));
    let file = Path::new(out).join("checkpoint.bin");
    let end = Instant::now() + Duration::from_secs(120);
    while !file.exists() {
        if let Some(s) = p.child.as_mut().unwrap().try_wait().unwrap() {
            panic!(
                "the run exited ({s}) before its first checkpoint:\n{}",
                p.log_text()
            );
        }
        assert!(Instant::now() < end, "no checkpoint:\n{}", p.log_text());
        std::thread::sleep(Duration::from_millis(10));
    }
    p
}

#[test]
fn a_killed_run_resumed_ends_as_an_uninterrupted_one() {
    let s = Scratch::new("resume");
    let whole = s.path("whole");
    ok(&sgim(&strs(&args(&whole))));
    assert!(
        !Path::new(&whole).join("checkpoint.bin").exists(),
        "a completed run removes its checkpoint"
    );

    // SIGKILL: nothing is finished, the last checkpoint is all there is.
    let killed = s.path("killed");
    let mut p = start_until_checkpoint("killed", &s.0, &killed);
    p.kill();
    assert!(Path::new(&killed).join("checkpoint.bin").exists());
    ok(&sgim(&["run", "--resume", &killed]));
    support::same_results(
        Path::new(&whole),
        Path::new(&killed),
        "killed and resumed, against the uninterrupted run",
    );
    assert!(!Path::new(&killed).join("checkpoint.bin").exists());

    // SIGTERM: the run stops after its iteration, checkpointed, and says how to go on.
    let stopped = s.path("stopped");
    let mut p = start_until_checkpoint("stopped", &s.0, &stopped);
    assert!(
        !p.terminate(Duration::from_secs(60)),
        "a stopped run exits non-zero"
    );
    let log = p.log_text();
    assert!(log.contains("go on with `sgim run --resume"), "{log}");
    assert!(!log.contains("panicked"), "{log}");

    // Another run's flags, and a corrupt checkpoint, are refused.
    refused(
        &["run", "--resume", &stopped, "--seed", "6"],
        &["--seed 6 differs from the checkpoint's 5"],
    );
    refused(
        &["run", "--resume", &stopped, "--algorithm", "IM-PB"],
        &["--algorithm IM-PB differs from the checkpoint's SGIM-PB"],
    );
    let corrupt = s.path("corrupt");
    std::fs::create_dir_all(&corrupt).unwrap();
    let mut bytes = std::fs::read(format!("{stopped}/checkpoint.bin")).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 1;
    std::fs::write(format!("{corrupt}/checkpoint.bin"), &bytes).unwrap();
    refused(&["run", "--resume", &corrupt], &["corrupt checkpoint"]);
    std::fs::write(format!("{corrupt}/checkpoint.bin"), &bytes[..at]).unwrap();
    refused(&["run", "--resume", &corrupt], &["truncated checkpoint"]);
    refused(
        &["run", "--resume", &s.path("nowhere")],
        &["cannot read the checkpoint", "a run that completes removes"],
    );

    // The same flags given again are fine, and the checkpoints' spacing may change.
    let mut again = args(&stopped);
    again.extend(["--resume", &stopped, "--checkpoint-share", "0.5"].map(String::from));
    ok(&sgim(&strs(&again)));
    support::same_results(
        Path::new(&whole),
        Path::new(&stopped),
        "stopped and resumed, against the uninterrupted run",
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{stopped}/summary.json")).unwrap())
            .unwrap();
    assert_eq!(
        summary["checkpoints"]["share"], 0.5,
        "the share given at resume"
    );
}
