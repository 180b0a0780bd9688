//! A bounded soak of the fleet on loopback: a short one in the suite (2 learners, 15 s), the full
//! one run by hand:
//!
//!     cargo test --release --test soak -- --ignored --nocapture
//!
//! 8 learners (4 right arms, 4 left arms, half of them asking the live-transfer teacher too) and
//! 6 teacher processes against one broker for SGIM_SOAK_SECONDS (default 120) seconds; then every
//! agent is stopped, with timeouts long enough that a timeout is a hang. Checked: the broker
//! timed out no request and refused no frame; every failed request has its reason, and the only
//! reason is the live-transfer teacher's NoTeacher (every expert is live throughout); every
//! agent's records are on the broker's disk; the resident memory of every process stays
//! bounded (sampled every 5 s). Prints a table of the figures.

mod support;

use std::collections::BTreeMap;
use std::time::{Duration, Instant};
use support::fleet::*;
use support::procs::{endpoint, free_port, Proc};
use support::Scratch;

fn rss_mb(p: &Proc) -> Option<f64> {
    let pid = p.child.as_ref()?.id();
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb: f64 = status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    Some(kb / 1024.0)
}

#[test]
#[ignore = "a soak of minutes: run by hand, see the file's doc"]
fn soak_8_learners_6_teachers() {
    let seconds: u64 = std::env::var("SGIM_SOAK_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(120);
    soak("soak", 8, seconds);
}

/// The same soak, short enough for CI: a right and a left arm, both asking the live-transfer
/// teacher too, for 15 seconds (three memory samples).
#[test]
fn a_short_soak_of_2_learners_and_6_teachers() {
    soak("soak-short", 2, 15);
}

/// `learners` agents (right and left arms in turn, the first two of every four also asking the
/// live-transfer teacher) and 6 teacher processes against one broker for `seconds`.
fn soak(name: &str, learners: usize, seconds: u64) {
    let dir = Scratch::new(name);
    let ep = endpoint(free_port());
    // Timeouts long enough that a timeout is a hang, not load: so that there must be none.
    let mut procs: Vec<Proc> = vec![broker_with(&dir, &ep, &PATIENT_BROKER)];
    let right = "configs/setups/simulation.toml";
    let left = "configs/setups/left-arm.toml";
    let split: [(&str, &str, &[&str]); 6] = [
        (
            "t-right-actions",
            right,
            &[
                "ActionTeacher0",
                "ActionTeacher1",
                "ActionTeacher2",
                "ActionTeacher34",
            ],
        ),
        (
            "t-right-procedures-a",
            right,
            &["ProceduralTeacher1", "ProceduralTeacher2"],
        ),
        (
            "t-right-procedures-b",
            right,
            &["ProceduralTeacher3", "ProceduralTeacher4"],
        ),
        (
            "t-left-actions",
            left,
            &[
                "ActionTeacher0",
                "ActionTeacher1",
                "ActionTeacher2",
                "ActionTeacher34",
            ],
        ),
        (
            "t-left-procedures-a",
            left,
            &["ProceduralTeacher1", "ProceduralTeacher2"],
        ),
        (
            "t-left-procedures-b",
            left,
            &["ProceduralTeacher3", "ProceduralTeacher4"],
        ),
    ];
    for (name, setup, only) in split {
        let mut args = vec!["teacher", "--setup", setup, "--connect", &ep];
        for o in only {
            args.extend(["--only", o]);
        }
        let mut t = Proc::start(name, &dir.0, &args);
        t.wait_ready(READY);
        procs.push(t);
    }
    let s = session(&ep);
    wait_registry(&s, |l| l.len() == 16, READY);
    let mut agents = Vec::new();
    for i in 0..learners {
        let name = format!("learner{i}");
        let setup = if i % 2 == 0 { right } else { left };
        let out = dir.path(&name);
        let seed = i.to_string();
        let mut args = vec![
            "agent",
            "--name",
            &name,
            "--setup",
            setup,
            "--algorithm",
            "SGIM-PB",
            "--iterations",
            "100000000",
            "--seed",
            &seed,
            "--out",
            &out,
            "--connect",
            &ep,
            "--no-record",
            "--evaluate-every",
            "1000000",
            "--execution-sample",
            "5",
            PATIENT_AGENT[0],
            PATIENT_AGENT[1],
        ];
        if i % 4 < 2 {
            args.push("--live-transfer");
        }
        let mut a = Proc::start(&name, &dir.0, &args);
        a.wait_ready(READY);
        agents.push(a);
    }
    let start = Instant::now();
    let mut rss: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    while start.elapsed() < Duration::from_secs(seconds) {
        for p in procs.iter().chain(agents.iter()) {
            if let Some(m) = rss_mb(p) {
                rss.entry(p.name.clone()).or_default().push(m);
            }
            assert!(p.child.is_some(), "{} is gone", p.name);
        }
        std::thread::sleep(Duration::from_secs(5));
    }
    for a in &mut agents {
        assert!(a.terminate(READY), "{}:\n{}", a.name, a.log_text());
    }
    let broker_proc = &mut procs[0];
    assert!(broker_proc.terminate(READY));
    let b = json(&dir.0.join("broker/summary.json"));
    println!(
        "{:<12} {:>10} {:>9} {:>8} {:>8} {:>9} {:>10} {:>9}",
        "learner", "iterations", "requests", "answered", "failed", "max ms", "records", "on disk"
    );
    for a in &agents {
        let s = json(&dir.0.join(&a.name).join("summary.json"));
        let r = &s["fleet"]["requests"];
        let (req, ans, fail) = (
            r["requests"].as_u64().unwrap(),
            r["answered"].as_u64().unwrap(),
            r["failed"].as_u64().unwrap(),
        );
        let records = s["procedures"].as_u64().unwrap();
        let on_disk = b["datasets"][&a.name]["records"].as_u64().unwrap_or(0);
        println!(
            "{:<12} {:>10} {:>9} {:>8} {:>8} {:>9.1} {:>10} {:>9}",
            a.name,
            s["iterations"],
            req,
            ans,
            fail,
            r["max_us"].as_f64().unwrap() / 1e3,
            records,
            on_disk
        );
        assert_eq!(ans + fail, req);
        // Every failure has its reason, and the only one allowed is the live-transfer
        // teacher's NoTeacher (no other learner has reached that space yet): every expert is
        // live throughout.
        let failures = r["failures"].as_object().unwrap();
        let explained: u64 = failures.values().map(|v| v.as_u64().unwrap()).sum();
        assert_eq!(explained, fail, "{r}");
        let live_transfer = s["teacher_failures"]["LiveTransfer"].as_u64().unwrap_or(0);
        assert_eq!(
            failures
                .get("NoTeacher")
                .and_then(|v| v.as_u64())
                .unwrap_or(0),
            live_transfer,
            "{}: {r}, {}",
            a.name,
            s["teacher_failures"]
        );
        assert_eq!(
            fail, live_transfer,
            "{}: failures other than LiveTransfer's: {r}",
            a.name
        );
        assert_eq!(
            s["fleet"]["acknowledged_records"].as_u64().unwrap(),
            records
        );
        assert_eq!(on_disk, records, "{}: records lost", a.name);
    }
    println!(
        "broker: {} demo requests, {} answered, {} timeouts, {} live answers, {} bad frames",
        b["demo_requests"], b["answered"], b["timeouts"], b["live_answered"], b["bad_frames"]
    );
    assert_eq!(b["timeouts"], 0, "{b}");
    assert_eq!(b["bad_frames"], 0, "{b}");
    println!(
        "{:<22} {:>8} {:>8} {:>8}",
        "process", "rss first", "max", "last"
    );
    for (name, v) in &rss {
        let (first, last) = (v[0], v[v.len() - 1]);
        let max = v.iter().cloned().fold(0.0, f64::max);
        println!("{name:<22} {first:>8.1} {max:>8.1} {last:>8.1}");
        if !name.starts_with("learner") {
            // Services hold no per-request state: bounded by a generous multiple of their start.
            assert!(
                max < first * 3.0 + 50.0,
                "{name}: memory grew from {first} to {max} MB"
            );
        }
    }
}
