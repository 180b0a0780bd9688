//! The fleet on loopback: every process is a real `sgim` process on 127.0.0.1 with a free port
//! and multicast scouting off; processes are waited for until they say they serve, and killed
//! (with their logs printed) when a test fails.

mod support;

use common::wire::{
    self, keys, DemoRequest, ErrorCode, Message, ProcedureRecordMsg, ProcedureRecords,
};
use common::Space;
use std::time::{Duration, Instant};
use support::fleet::*;
use support::procs::{endpoint, free_port, Proc};
use support::Scratch;
use zenoh::Wait;

#[test]
fn the_local_fleet_learns_and_transfers_end_to_end() {
    let dir = Scratch::new("fleet-local");
    let out = dir.path("out");
    let ep = endpoint(free_port());
    let out = run_fleet(
        &dir,
        &[
            "fleet",
            "configs/fleet/local.toml",
            "--out",
            &out,
            "--iterations",
            "300",
            "--endpoint",
            &ep,
            "--evaluate-every",
            "100",
        ],
        &["broker", "right", "left"],
    );
    let right = json(&out.join("right/summary.json"));
    let left = json(&out.join("left/summary.json"));
    let broker = json(&out.join("broker/summary.json"));
    let stored = broker["datasets"]["right"]["records"].as_u64().unwrap();
    let (_, setup, run, on_disk) =
        broker::store::read_dataset(&out.join("broker/datasets/right.mcap")).unwrap();
    assert_eq!(setup, "simulation");
    assert!(
        run.contains("learner right") && run.contains("seed"),
        "{run}"
    );
    assert!(stored > 0);
    assert_eq!(on_disk.len() as u64, stored);
    assert_eq!(right["procedures"].as_u64().unwrap(), stored);
    assert_eq!(
        right["fleet"]["published_records"].as_u64().unwrap(),
        stored
    );
    assert_eq!(left["transferred_procedures"].as_u64().unwrap(), stored);
    for s in [&right, &left] {
        assert_eq!(s["iterations"], 300);
        let req = &s["fleet"]["requests"];
        assert!(req["answered"].as_u64().unwrap() > 0, "{req}");
        assert_eq!(req["failed"], 0, "{req}");
    }
    assert!(broker["answered"].as_u64().unwrap() > 0);
    assert_eq!(broker["timeouts"], 0);
    assert_eq!(broker["bad_frames"], 0);
    // With every teacher answering, the fleet's right arm is the one-process run of its seed,
    // bit for bit.
    let single = dir.path("single");
    support::ok(&support::sgim(&[
        "run",
        "--setup",
        SIMULATION,
        "--algorithm",
        "SGIM-PB",
        "--iterations",
        "300",
        "--seed",
        "1",
        "--evaluate-every",
        "100",
        "--no-record",
        "--out",
        &single,
    ]));
    support::same_results(
        &out.join("right"),
        &dir.0.join("single"),
        "the fleet against one process",
    );
    // The agents write what `sgim run` writes, run.mcap included.
    for f in ["evaluation.csv", "choices.csv", "hierarchy.csv", "run.mcap"] {
        assert!(out.join("left").join(f).is_file(), "{f}");
    }
}

#[test]
fn a_killed_teacher_leaves_the_registry_and_the_learner_goes_on() {
    let dir = Scratch::new("fleet-kill");
    let ep = endpoint(free_port());
    let _b = broker(&dir, &ep);
    let mut t = teacher(&dir, &ep, "teachers", &[]);
    let s = session(&ep);
    wait_registry(&s, |l| l.len() == 8, READY);
    let mut a = long_agent(&dir, &ep);
    wait_iterations(&mut a, 2000);
    t.kill();
    let gone = wait_registry(&s, |l| l.is_empty(), Duration::from_secs(15));
    eprintln!("registry emptied {gone:?} after the kill");
    let at_kill = last_iteration(&a);
    wait_iterations(&mut a, at_kill + 3000);
    assert!(a.terminate(READY), "agent:\n{}", a.log_text());
    let summary = json(&dir.0.join("right/summary.json"));
    let req = &summary["fleet"]["requests"];
    assert!(req["answered"].as_u64().unwrap() > 0, "{req}");
    assert!(req["failed"].as_u64().unwrap() > 0, "{req}");
    // No request waited much past its 200 ms timeout (a loose bound: the machine is shared).
    assert!(req["max_us"].as_u64().unwrap() < 2_000_000, "{req}");
    assert_eq!(summary["fleet"]["stopped_early"], true);
    let failures: u64 = summary["teacher_failures"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(failures, req["failed"].as_u64().unwrap());
}

#[test]
fn a_teacher_started_during_a_run_is_found_and_used() {
    let dir = Scratch::new("fleet-new");
    let ep = endpoint(free_port());
    let _b = broker(&dir, &ep);
    let mut a = long_agent(&dir, &ep);
    wait_iterations(&mut a, 2000);
    let _t = teacher(
        &dir,
        &ep,
        "teachers",
        &[
            "--only",
            "ProceduralTeacher1",
            "--only",
            "ProceduralTeacher3",
        ],
    );
    let s = session(&ep);
    let found = wait_registry(&s, |l| l.len() == 2, Duration::from_secs(5));
    eprintln!("new teachers routable {found:?} after they said they serve");
    let at_start = last_iteration(&a);
    wait_iterations(&mut a, at_start + 4000);
    assert!(a.terminate(READY), "agent:\n{}", a.log_text());
    let summary = json(&dir.0.join("right/summary.json"));
    let req = &summary["fleet"]["requests"];
    assert!(
        req["failed"].as_u64().unwrap() > 0,
        "before the teachers came: {req}"
    );
    let answered = |n: &str| {
        summary["teacher_requests"][n].as_u64().unwrap_or(0)
            - summary["teacher_failures"][n].as_u64().unwrap_or(0)
            - summary["teacher_refusals"][n].as_u64().unwrap_or(0)
    };
    assert!(
        answered("ProceduralTeacher1") + answered("ProceduralTeacher3") > 0,
        "{summary}"
    );
    assert_eq!(answered("ProceduralTeacher2"), 0, "it never came");
}

fn error_code(m: &Message) -> ErrorCode {
    match m {
        Message::Error(e) => e.code,
        other => panic!("expected an Error, got {other:?}"),
    }
}

#[test]
fn bad_frames_get_error_replies_and_every_process_keeps_serving() {
    let dir = Scratch::new("fleet-protocol");
    let ep = endpoint(free_port());
    let mut b = broker(&dir, &ep);
    let _t = teacher(&dir, &ep, "teachers", &[]);
    let s = session(&ep);
    wait_registry(&s, |l| l.len() == 8, READY);

    let request = |space: Space, goal: Vec<f64>| {
        wire::encode(&Message::DemoRequest(DemoRequest {
            request_id: 1,
            learner: "L".into(),
            space,
            goal,
            kind: None,
            teacher: None,
        }))
        .unwrap()
    };
    let good = request(Space::Omega1, vec![0.3, -0.1]);
    // The space field sits after version (2), variant (4), request id (8), learner (8 + 1).
    let mut wrong_dims = request(Space::Omega3, vec![0.3, -0.1, 0.3, -0.1]);
    assert_eq!(wrong_dims[23], 3);
    wrong_dims[23] = 1;
    let mut nan = good.clone();
    let n = nan.len();
    // The goal's last value sits before the two one-byte `None`s of kind and teacher.
    nan[n - 10..n - 2].copy_from_slice(&f64::NAN.to_le_bytes());
    let mut version = good.clone();
    version[0] = 1;
    let teacher_key = keys::teacher_demo("simulation.ProceduralTeacher1").unwrap();
    let mut bad_frames = 0;
    for key in [keys::broker_demo(), teacher_key.clone()] {
        assert_eq!(
            error_code(&raw_ask(&s, &key, version.clone())),
            ErrorCode::Version
        );
        assert_eq!(
            error_code(&raw_ask(&s, &key, wrong_dims.clone())),
            ErrorCode::Dimensions
        );
        assert_eq!(
            error_code(&raw_ask(&s, &key, nan.clone())),
            ErrorCode::NotFinite
        );
        assert_eq!(
            error_code(&raw_ask(&s, &key, vec![2, 0, 9, 9])),
            ErrorCode::Malformed
        );
        match raw_ask(&s, &key, good.clone()) {
            Message::DemoReply(r) => assert_eq!(r.space, Space::Omega1),
            other => panic!("{key}: expected a DemoReply, got {other:?}"),
        }
        if key == keys::broker_demo() {
            bad_frames += 4;
        }
    }
    // Malformed dataset queries, and records of wrong dimensions among good ones.
    let q = keys::dataset_query("x").unwrap();
    assert_eq!(
        error_code(&raw_ask(&s, &q, vec![0xff; 40])),
        ErrorCode::Version
    );
    bad_frames += 1;
    let publish = |frame: Vec<u8>| {
        s.put(keys::dataset_records("x").unwrap(), frame)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .unwrap()
    };
    let record = |seq: u64| ProcedureRecordMsg {
        seq,
        spaces: [Space::Omega0, Space::Omega0],
        subgoals: [vec![0.25, -0.1], vec![0.3, 0.2]],
        len: 2,
        outcomes: vec![(Space::Omega0, vec![0.3, 0.2])],
    };
    let batch = |records| ProcedureRecords {
        learner: "x".into(),
        setup: "simulation".into(),
        run: "a test".into(),
        records,
    };
    publish(wire::encode(&Message::ProcedureRecords(batch(vec![record(0)]))).unwrap());
    let mut bad = wire::encode(&Message::ProcedureRecords(batch(vec![record(1)]))).unwrap();
    let len = bad.len();
    bad[len - 8..].copy_from_slice(&f64::INFINITY.to_le_bytes());
    publish(bad);
    publish(vec![2, 0, 4, 0, 0]);
    bad_frames += 2;
    publish(
        wire::encode(&Message::ProcedureRecords(batch(vec![
            record(1),
            record(2),
        ])))
        .unwrap(),
    );
    let t = Instant::now();
    let got = loop {
        let got = fleet::dataset::fetch(&s, "x", 100, Duration::from_secs(2)).unwrap();
        if got.len() == 3 || t.elapsed() > Duration::from_secs(10) {
            break got;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    assert_eq!(got.iter().map(|r| r.seq).collect::<Vec<_>>(), vec![0, 1, 2]);

    // The live-transfer teacher answers from the other learners' records, never one's own.
    let live = |learner: &str| {
        wire::encode(&Message::DemoRequest(DemoRequest {
            request_id: 5,
            learner: learner.into(),
            space: Space::Omega0,
            goal: vec![0.29, 0.21],
            kind: None,
            teacher: Some(wire::LIVE_TRANSFER_TEACHER.into()),
        }))
        .unwrap()
    };
    match raw_ask(&s, &keys::broker_demo(), live("y")) {
        Message::DemoReply(r) => {
            assert_eq!(r.teacher, wire::LIVE_TRANSFER_TEACHER);
            assert_eq!(r.outcome, vec![0.3, 0.2]);
            assert!(matches!(r.demo, wire::DemoBody::Procedure { .. }));
        }
        other => panic!("expected a live demonstration, got {other:?}"),
    }
    assert_eq!(
        error_code(&raw_ask(&s, &keys::broker_demo(), live("x"))),
        ErrorCode::NoTeacher
    );
    assert!(b.terminate(READY), "broker:\n{}", b.log_text());
    let summary = json(&dir.0.join("broker/summary.json"));
    assert_eq!(summary["bad_frames"], bad_frames, "{summary}");
    assert_eq!(summary["datasets"]["x"]["records"], 3);
}

/// A teacher written from docs/protocol.md alone (raw zenoh and frames, none of sgim's teacher
/// code), added to a learner with `--extra-teacher`: the broker routes to it and the learner
/// uses its demonstrations.
#[test]
fn a_new_kind_of_teacher_process_joins_the_fleet() {
    let dir = Scratch::new("fleet-extra");
    let ep = endpoint(free_port());
    let _b = broker_with(&dir, &ep, &PATIENT_BROKER);
    let s = session(&ep);
    let _info = announce_omega1(&s, "MyTeacher");
    let served = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let count = served.clone();
    let _demo = s
        .declare_queryable("sgim/teachers/MyTeacher/demo")
        .callback(move |q| {
            let Ok(Message::DemoRequest(r)) = wire::decode(&q.payload().unwrap().to_bytes()) else {
                panic!("the broker forwards requests as they came");
            };
            count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let m = wire::encode(&omega1_procedure(&r, "MyTeacher")).unwrap();
            q.reply(q.key_expr().clone(), m).wait().unwrap();
        })
        .wait()
        .unwrap();
    let _token = s
        .liveliness()
        .declare_token("sgim/teachers/MyTeacher")
        .wait()
        .unwrap();
    wait_registry(
        &s,
        |l| l == ["MyTeacher".to_string()],
        Duration::from_secs(5),
    );
    let (_agent, summary) = run_agent_asking(&dir, &ep, "MyTeacher:procedure:omega1");
    let asked = summary["teacher_requests"]["MyTeacher"]
        .as_u64()
        .unwrap_or(0);
    assert!(asked > 0, "{summary}");
    assert_eq!(
        summary["teacher_failures"]["MyTeacher"]
            .as_u64()
            .unwrap_or(0),
        0
    );
    // Offered in every space, it was asked outside omega1 too: those requests were refused by
    // the learner's remote teacher before anything was sent (docs/learner.md), as in one process.
    let refused = summary["teacher_refusals"]["MyTeacher"]
        .as_u64()
        .unwrap_or(0);
    assert!(refused > 0, "{summary}");
    assert_eq!(
        served.load(std::sync::atomic::Ordering::Relaxed),
        asked - refused
    );
}

/// A teacher whose procedures lead off the table: the agent refuses every such answer, counts
/// it as the teacher's failure and says why in its log, rate-limited (docs/protocol.md,
/// "Outcome spaces").
#[test]
fn answers_outside_a_space_are_refused_and_logged() {
    let dir = Scratch::new("fleet-far");
    let ep = endpoint(free_port());
    let _b = broker_with(&dir, &ep, &PATIENT_BROKER);
    let s = session(&ep);
    let _info = announce_omega1(&s, "FarTeacher");
    let served = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let count = served.clone();
    let _demo = s
        .declare_queryable("sgim/teachers/FarTeacher/demo")
        .callback(move |q| {
            let Ok(Message::DemoRequest(r)) = wire::decode(&q.payload().unwrap().to_bytes()) else {
                panic!("the broker forwards requests as they came");
            };
            let n = count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let mut m = omega1_procedure(&r, "FarTeacher");
            if let Message::DemoReply(d) = &mut m {
                if let common::wire::DemoBody::Procedure { subgoals, .. } = &mut d.demo {
                    subgoals[(n % 2) as usize] = if n.is_multiple_of(3) {
                        vec![50.0, -50.0]
                    } else {
                        vec![1e6, 1e6]
                    };
                }
            }
            let m = wire::encode(&m).unwrap();
            q.reply(q.key_expr().clone(), m).wait().unwrap();
        })
        .wait()
        .unwrap();
    let _token = s
        .liveliness()
        .declare_token("sgim/teachers/FarTeacher")
        .wait()
        .unwrap();
    wait_registry(
        &s,
        |l| l == ["FarTeacher".to_string()],
        Duration::from_secs(5),
    );
    let (a, summary) = run_agent_asking(&dir, &ep, "FarTeacher:procedure:omega1");
    let served = served.load(std::sync::atomic::Ordering::Relaxed);
    let failed = summary["teacher_failures"]["FarTeacher"]
        .as_u64()
        .unwrap_or(0);
    assert!(served > 1, "{summary}");
    assert_eq!(
        failed, served,
        "every answer off the table refused: {summary}"
    );
    let log = a.log_text();
    let warned = log
        .lines()
        .filter(|l| l.contains("WARN") && l.contains("FarTeacher") && l.contains("outside omega0"))
        .count();
    assert!(warned >= 1, "the refusal is logged:\n{log}");
    assert!(
        warned < served as usize,
        "rate-limited: {warned} warnings for {served} answers"
    );
}

/// The Teachers baseline preloads every action teacher's repertoire: through the network, from
/// the teacher processes, it is the one-process baseline bit for bit.
#[test]
fn the_teachers_baseline_preloads_repertoires_over_the_network() {
    let dir = Scratch::new("fleet-teachers-baseline");
    let ep = endpoint(free_port());
    let _b = broker(&dir, &ep);
    let _t = teacher(&dir, &ep, "teachers", &[]);
    let s = session(&ep);
    wait_registry(&s, |l| l.len() == 8, READY);
    let common = [
        "--setup",
        SIMULATION,
        "--algorithm",
        "Teachers",
        "--iterations",
        "200",
    ];
    let mut a = Proc::start(
        "agent",
        &dir.0,
        &[
            &[
                "agent",
                "--name",
                "tb",
                "--connect",
                &ep,
                "--out",
                &dir.path("fleet"),
                "--evaluate-every",
                "100",
                "--no-record",
            ][..],
            &common[..],
        ]
        .concat(),
    );
    a.wait_ready(READY);
    assert!(
        a.wait_exit(Duration::from_secs(120)),
        "agent:\n{}",
        a.log_text()
    );
    support::ok(&support::sgim(
        &[
            &[
                "run",
                "--out",
                &dir.path("single"),
                "--evaluate-every",
                "100",
                "--no-record",
            ][..],
            &common[..],
        ]
        .concat(),
    ));
    let a = std::fs::read(dir.0.join("fleet/evaluation.csv")).unwrap();
    let b = std::fs::read(dir.0.join("single/evaluation.csv")).unwrap();
    assert!(a == b, "the baseline differs over the network");
}

/// The fleet's processes start from any folder: their default zenoh configurations are built
/// into the binary (issue 16, item 6); a `--zenoh` file that does not exist is still an error
/// that names it.
#[test]
fn broker_and_teacher_start_outside_the_repository() {
    let dir = Scratch::new("fleet-elsewhere");
    let elsewhere = dir.0.join("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    let ep = endpoint(free_port());
    let out = dir.path("broker");
    let mut b = Proc::start_in(
        "broker",
        &dir.0,
        &["broker", "--listen", &ep, "--out", &out],
        &elsewhere,
    );
    b.wait_ready(READY);
    let setup = support::root().join(SIMULATION);
    let setup = setup.to_str().unwrap();
    let mut t = Proc::start_in(
        "teachers",
        &dir.0,
        &[
            "teacher",
            "--setup",
            setup,
            "--only",
            "ActionTeacher0",
            "--connect",
            &ep,
        ],
        &elsewhere,
    );
    t.wait_ready(READY);
    let s = session(&ep);
    wait_registry(
        &s,
        |l| l == ["simulation.ActionTeacher0".to_string()],
        READY,
    );
    drop(s);
    assert!(t.terminate(READY), "teachers:\n{}", t.log_text());
    assert!(b.terminate(READY), "broker:\n{}", b.log_text());
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_sgim"))
        .args([
            "broker",
            "--listen",
            &ep,
            "--out",
            &out,
            "--zenoh",
            "no/such.json5",
        ])
        .current_dir(&elsewhere)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("no/such.json5") && err.contains("no such zenoh configuration file"),
        "{err}"
    );
}

/// Issue 16, item 1: a broker restarted on a folder that holds an earlier run's dataset (a
/// second `docker compose up`, `sgim fleet` into the same --out) refuses another run's records
/// under that name: the agent stops with an error that says so, and the old dataset is kept as
/// it was, never passed off as the new run's.
#[test]
fn a_new_run_under_an_old_name_is_refused_and_the_old_dataset_kept() {
    let dir = Scratch::new("fleet-stale");
    let ep = endpoint(free_port());
    let agent = |seed: &str, out: &str| {
        support::sgim(&[
            "agent",
            "--name",
            "right",
            "--setup",
            SIMULATION,
            "--algorithm",
            "IM-PB",
            "--iterations",
            "300",
            "--seed",
            seed,
            "--out",
            &dir.path(out),
            "--connect",
            &ep,
            "--no-record",
            "--evaluate-every",
            "300",
        ])
    };
    let dataset = dir.0.join("broker/datasets/right.mcap");
    let mut b = broker(&dir, &ep);
    support::ok(&agent("1", "first"));
    assert!(b.terminate(READY), "broker:\n{}", b.log_text());
    let (_, _, run, before) = broker::store::read_dataset(&dataset).unwrap();
    assert!(!before.is_empty());
    assert!(run.contains("seed 1"), "{run}");

    let mut b = broker(&dir, &ep);
    let o = agent("2", "second");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "the second run was accepted:\n{err}");
    assert!(
        err.contains("refused learner right's procedure records") && err.contains(&run),
        "{err}"
    );
    let summary = json(&dir.0.join("second/summary.json"));
    assert!(summary["fleet"]["refused"].is_string(), "{summary}");
    assert!(b.terminate(READY), "broker:\n{}", b.log_text());
    let broker_summary = json(&dir.0.join("broker/summary.json"));
    assert!(
        broker_summary["datasets"]["right"]["conflicts"]
            .as_u64()
            .unwrap()
            > 0,
        "{broker_summary}"
    );
    let (_, _, run_after, after) = broker::store::read_dataset(&dataset).unwrap();
    assert_eq!(
        (run_after, after),
        (run, before),
        "the first run's dataset is as it was"
    );
}

/// Issue 16, item 3: a teacher that answers after the broker's forward timeout makes the
/// broker answer `Error Timeout` (zenoh ends the forwarded query with a "Timeout" error reply,
/// which was passed on as Internal), counted in the broker's timeouts.
#[test]
fn a_teacher_too_slow_for_the_broker_is_a_timeout() {
    let dir = Scratch::new("fleet-slow");
    let ep = endpoint(free_port());
    let mut b = broker_with(&dir, &ep, &["--forward-timeout-ms", "100"]);
    let s = session(&ep);
    let _info = announce_omega1(&s, "Slow");
    let _demo = s
        .declare_queryable("sgim/teachers/Slow/demo")
        .callback(|q| {
            // Answers, but five times the broker's timeout late.
            std::thread::spawn(move || {
                std::thread::sleep(Duration::from_millis(500));
                let Ok(Message::DemoRequest(r)) = wire::decode(&q.payload().unwrap().to_bytes())
                else {
                    return;
                };
                let m = wire::encode(&omega1_procedure(&r, "Slow")).unwrap();
                let _ = q.reply(q.key_expr().clone(), m).wait();
            });
        })
        .wait()
        .unwrap();
    let _token = s
        .liveliness()
        .declare_token("sgim/teachers/Slow")
        .wait()
        .unwrap();
    wait_registry(&s, |l| l == ["Slow".to_string()], Duration::from_secs(5));
    let ask = wire::encode(&Message::DemoRequest(DemoRequest {
        request_id: 3,
        learner: "L".into(),
        space: Space::Omega1,
        goal: vec![0.3, -0.1],
        kind: None,
        teacher: Some("Slow".into()),
    }))
    .unwrap();
    for _ in 0..3 {
        match raw_ask(&s, &keys::broker_demo(), ask.clone()) {
            Message::Error(e) => {
                assert_eq!(e.code, ErrorCode::Timeout, "{e:?}");
                assert_eq!(e.request_id, 3);
            }
            other => panic!("expected an Error Timeout, got {other:?}"),
        }
    }
    assert!(b.terminate(READY), "broker:\n{}", b.log_text());
    let summary = json(&dir.0.join("broker/summary.json"));
    assert_eq!(summary["timeouts"], 3, "{summary}");
}

/// Issue 16, item 4: a teacher that declares its liveliness token before its queryables is
/// routed once they are there (the broker asks again for its announcement, and says so).
#[test]
fn a_teacher_that_declares_its_token_first_is_routed() {
    let dir = Scratch::new("fleet-token-first");
    let ep = endpoint(free_port());
    let mut b = broker(&dir, &ep);
    let s = session(&ep);
    let _token = s
        .liveliness()
        .declare_token("sgim/teachers/Early")
        .wait()
        .unwrap();
    // The broker's first query found nothing to answer it.
    b.wait_log("teacher Early: no announcement yet", READY);
    let _info = announce_omega1(&s, "Early");
    wait_registry(&s, |l| l == ["Early".to_string()], Duration::from_secs(10));
    b.wait_log("teacher Early is live", READY);
    assert!(b.terminate(READY), "broker:\n{}", b.log_text());
}

/// Issue 16, item 2: of two experts of omega1, one answers garbage. A request that names no
/// teacher goes on to the other when one fails it, and a teacher that keeps failing leaves the
/// round robin (docs/fleet.md, "Failing teachers").
#[test]
fn a_failing_teacher_does_not_fail_requests() {
    let dir = Scratch::new("fleet-failover");
    let ep = endpoint(free_port());
    let mut b = broker_with(&dir, &ep, &PATIENT_BROKER);
    let s = session(&ep);
    let _good_info = announce_omega1(&s, "Good");
    let _bad_info = announce_omega1(&s, "Bad");
    let _good = s
        .declare_queryable("sgim/teachers/Good/demo")
        .callback(|q| {
            let Ok(Message::DemoRequest(r)) = wire::decode(&q.payload().unwrap().to_bytes()) else {
                return;
            };
            let m = wire::encode(&omega1_procedure(&r, "Good")).unwrap();
            q.reply(q.key_expr().clone(), m).wait().unwrap();
        })
        .wait()
        .unwrap();
    let bad_served = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let count = bad_served.clone();
    let _bad = s
        .declare_queryable("sgim/teachers/Bad/demo")
        .callback(move |q| {
            count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            q.reply(q.key_expr().clone(), b"not a frame".to_vec())
                .wait()
                .unwrap();
        })
        .wait()
        .unwrap();
    let _tokens: Vec<_> = ["Good", "Bad"]
        .iter()
        .map(|n| {
            s.liveliness()
                .declare_token(format!("sgim/teachers/{n}"))
                .wait()
                .unwrap()
        })
        .collect();
    wait_registry(
        &s,
        |l| l == ["Bad".to_string(), "Good".to_string()],
        Duration::from_secs(5),
    );
    let asked = 30;
    for id in 0..asked {
        let ask = wire::encode(&Message::DemoRequest(DemoRequest {
            request_id: id,
            learner: "L".into(),
            space: Space::Omega1,
            goal: vec![0.3, -0.1],
            kind: None,
            teacher: None,
        }))
        .unwrap();
        match raw_ask(&s, &keys::broker_demo(), ask) {
            Message::DemoReply(r) => {
                assert_eq!((r.request_id, r.teacher.as_str()), (id, "Good"));
            }
            other => panic!("request {id}: expected Good's answer, got {other:?}"),
        }
    }
    let bad = bad_served.load(std::sync::atomic::Ordering::Relaxed);
    assert!(
        (1..=3).contains(&bad),
        "benched after 3 failures in a row (5 s), Bad was asked {bad} times"
    );
    assert!(b.terminate(READY), "broker:\n{}", b.log_text());
    assert!(
        b.log_text()
            .contains("teacher Bad failed 3 requests in a row"),
        "{}",
        b.log_text()
    );
    let summary = json(&dir.0.join("broker/summary.json"));
    assert_eq!(summary["failovers"], bad, "{summary}");
    assert_eq!(summary["answered"], asked, "{summary}");
}
