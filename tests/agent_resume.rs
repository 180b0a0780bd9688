//! `sgim agent --resume DIR` end to end: a fleet agent SIGKILLed after its first checkpoint and
//! resumed ends with the CSV files of an uninterrupted agent of the same seed, byte for byte, and
//! the broker holds its dataset whole (as many records as the uninterrupted agent's, the same
//! records, numbered 0..n without a gap or a duplicate) although the resumed agent published its
//! records again from the first. Another run's flags are refused and leave the checkpoint as it
//! was.

mod support;

use std::path::Path;
use std::time::{Duration, Instant};
use support::fleet::*;
use support::procs::{endpoint, free_port, Proc};
use support::{refused, Scratch};

const ITERATIONS: usize = 10_000;
const CHECKPOINT_EVERY: usize = 2000;
const SEED: &str = "7";

/// How long a whole agent may take (a debug build on a loaded machine).
const RUN: Duration = Duration::from_secs(300);

/// The flags of agent `name` into `out`. Teachers get long timeouts: a request that timed out
/// would send the learner exploring alone, and its run would no longer be the run of its seed.
fn agent_args(name: &str, out: &str, ep: &str) -> Vec<String> {
    let iterations = ITERATIONS.to_string();
    let every = CHECKPOINT_EVERY.to_string();
    [
        "agent",
        "--name",
        name,
        "--setup",
        SIMULATION,
        "--algorithm",
        "SGIM-PB",
        "--iterations",
        &iterations,
        "--seed",
        SEED,
        "--evaluate-every",
        "1000",
        "--execution-sample",
        "10",
        "--checkpoint-every",
        &every,
        PATIENT_AGENT[0],
        PATIENT_AGENT[1],
        "--dataset-timeout-ms",
        "20000",
        "--no-record",
        "--out",
        out,
        "--connect",
        ep,
    ]
    .into_iter()
    .map(String::from)
    .collect()
}

fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

/// `args` with `flag`'s value replaced.
fn with(args: &[String], flag: &str, value: &str) -> Vec<String> {
    let mut v = args.to_vec();
    let i = v.iter().position(|a| a == flag).expect("the flag is there");
    v[i + 1] = value.to_string();
    v
}

fn run_to_end(name: &str, dir: &Scratch, args: &[String]) -> Proc {
    let mut p = Proc::start(name, &dir.0, &strs(args));
    let t = Instant::now();
    assert!(p.wait_exit(RUN), "{name} failed:\n{}", p.log_text());
    eprintln!("{name}: {:.1} s", t.elapsed().as_secs_f64());
    p
}

fn checkpoint_of(out: &str) -> std::path::PathBuf {
    Path::new(out).join("checkpoint.bin")
}

#[test]
fn a_killed_agent_resumed_ends_as_an_uninterrupted_one_and_its_dataset_is_whole() {
    let started = Instant::now();
    let dir = Scratch::new("agent-resume");
    let ep = endpoint(free_port());
    let mut b = broker_with(&dir, &ep, &PATIENT_BROKER);
    let _t = teacher(&dir, &ep, "teachers", &[]);
    let s = session(&ep);
    wait_registry(&s, |l| l.len() == 8, READY);
    drop(s);

    // A: the uninterrupted reference.
    let a_out = dir.path("A");
    let a_args = agent_args("A", &a_out, &ep);
    run_to_end("A", &dir, &a_args);
    assert!(
        !checkpoint_of(&a_out).exists(),
        "a completed agent removes its checkpoint"
    );

    // B: the same run under another name, SIGKILLed once its first checkpoint exists.
    let b_out = dir.path("B");
    let b_args = agent_args("B", &b_out, &ep);
    let mut killed = Proc::start("B-killed", &dir.0, &strs(&b_args));
    let file = checkpoint_of(&b_out);
    let end = Instant::now() + RUN;
    while !file.exists() {
        if let Some(s) = killed.child.as_mut().unwrap().try_wait().unwrap() {
            panic!(
                "B exited ({s}) before its first checkpoint:\n{}",
                killed.log_text()
            );
        }
        assert!(
            Instant::now() < end,
            "no checkpoint:\n{}",
            killed.log_text()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // Past it, so that the killed agent has published records that its resumed run makes again.
    killed.wait_log(&format!("B: iteration {}", CHECKPOINT_EVERY + 1000), RUN);
    killed.kill();
    assert!(
        !Path::new(&b_out).join("summary.json").exists(),
        "B was killed"
    );
    let checkpoint = std::fs::read(&file).unwrap();

    // Another run's flags are refused, and the checkpoint stays as it was.
    let resume = |args: &[String]| {
        let mut v = args.to_vec();
        v.extend(["--resume".to_string(), b_out.clone()]);
        v
    };
    refused(
        &strs(&resume(&with(&b_args, "--seed", "8"))),
        &["the checkpoint is of another run: its seed is 7, this run's is 8"],
    );
    refused(
        &strs(&resume(&with(&b_args, "--name", "C"))),
        &["the checkpoint is learner B's, not C's"],
    );
    refused(
        &strs(&resume(&with(&b_args, "--iterations", "4000"))),
        &["its iterations is 10000, this run's is 4000"],
    );
    refused(
        &strs(&resume(&with(&b_args, "--algorithm", "IM-PB"))),
        &["its algorithm is SGIM-PB, this run's is IM-PB"],
    );
    assert!(
        std::fs::read(&file).unwrap() == checkpoint,
        "a refused resume changed the checkpoint"
    );
    // Recording on (not part of the run's identity): refused all the same, nothing recorded.
    let recording: Vec<String> = with(&b_args, "--seed", "8")
        .into_iter()
        .filter(|a| a != "--no-record")
        .collect();
    refused(
        &strs(&resume(&recording)),
        &["its seed is 7, this run's is 8"],
    );
    assert!(
        std::fs::read(&file).unwrap() == checkpoint,
        "a refused resume changed the checkpoint"
    );
    let left: Vec<String> = std::fs::read_dir(&b_out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    eprintln!("B's folder after the refusals: {left:?}");
    assert!(!Path::new(&b_out).join("summary.json").exists());
    assert!(
        left.iter().all(|f| !f.ends_with(".mcap")),
        "a refused resume left a record: {left:?}"
    );

    // B resumed to its end.
    run_to_end("B-resumed", &dir, &resume(&b_args));
    assert!(!file.exists(), "a completed agent removes its checkpoint");
    support::same_results(
        Path::new(&a_out),
        Path::new(&b_out),
        "the killed and resumed agent against the uninterrupted one",
    );
    // Nothing is left to resume from.
    refused(
        &strs(&resume(&b_args)),
        &["cannot read the checkpoint", "a run that completes removes"],
    );

    // The summaries: the learner's counts are the whole run's, the fleet section this process's.
    let sa = json(&Path::new(&a_out).join("summary.json"));
    let sb = json(&Path::new(&b_out).join("summary.json"));
    eprintln!("A: {}\nB: {}", sa["fleet"], sb["fleet"]);
    for k in [
        "iterations",
        "procedures",
        "final_error",
        "final_execution_error",
        "teacher_requests",
        "teacher_failures",
    ] {
        assert_eq!(sa[k], sb[k], "summary's {k}");
    }
    assert_eq!(sb["iterations"], ITERATIONS);
    let procedures = sa["procedures"].as_u64().unwrap();
    assert!(procedures > 0);
    let resumed_from = sb["checkpoints"]["resumed_from"].as_u64().unwrap() as usize;
    assert!(
        (CHECKPOINT_EVERY..ITERATIONS).contains(&resumed_from)
            && resumed_from.is_multiple_of(CHECKPOINT_EVERY),
        "resumed from {resumed_from}"
    );
    assert!(sa["checkpoints"]["resumed_from"].is_null());
    assert!(sb["checkpoints"]["file"].is_null());
    for s in [&sa, &sb] {
        let f = &s["fleet"];
        assert_eq!(f["published_records"].as_u64(), Some(procedures), "{f}");
        assert_eq!(f["acknowledged_records"].as_u64(), Some(procedures), "{f}");
        assert_eq!(f["stopped_early"], false, "{f}");
        assert_eq!(f["requests"]["failed"], 0, "{f}");
        assert!(f["requests"]["answered"].as_u64().unwrap() > 0, "{f}");
    }
    // B's process asked only for the iterations after its checkpoint.
    assert!(
        sb["fleet"]["requests"]["answered"].as_u64() < sa["fleet"]["requests"]["answered"].as_u64()
    );

    // The broker's datasets: B's is A's, record for record, numbered 0..n; the records B
    // published again after its resume were skipped as duplicates, none refused for a gap.
    assert!(b.terminate(READY), "broker:\n{}", b.log_text());
    let broker = json(&dir.0.join("broker/summary.json"));
    let (da, db) = (&broker["datasets"]["A"], &broker["datasets"]["B"]);
    eprintln!("broker datasets: A {da}, B {db}");
    assert_eq!(da["records"].as_u64(), Some(procedures), "{da}");
    assert_eq!(db["records"].as_u64(), Some(procedures), "{db}");
    assert_eq!(db["stored"].as_u64(), Some(procedures), "{db}");
    assert!(db["duplicates"].as_u64().unwrap() > 0, "{db}");
    assert_eq!(db["refused"], 0, "{db}");
    assert_eq!(da["refused"], 0, "{da}");
    assert_eq!(broker["timeouts"], 0, "{broker}");
    assert_eq!(broker["bad_frames"], 0, "{broker}");
    let (la, _, _, ra) =
        broker::store::read_dataset(&dir.0.join("broker/datasets/A.mcap")).unwrap();
    let (lb, _, _, rb) =
        broker::store::read_dataset(&dir.0.join("broker/datasets/B.mcap")).unwrap();
    assert_eq!((la.as_str(), lb.as_str()), ("A", "B"));
    assert_eq!(ra.len() as u64, procedures);
    assert_eq!(rb.len() as u64, procedures);
    assert!(rb.iter().enumerate().all(|(i, r)| r.seq == i as u64));
    assert!(ra == rb, "B's stored records differ from A's");
    eprintln!(
        "agent resume test: {:.1} s",
        started.elapsed().as_secs_f64()
    );
}
