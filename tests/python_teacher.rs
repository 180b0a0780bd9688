//! Issue 16, item 13: a teacher written in Python against docs/protocol.md
//! (examples/python-teacher/teacher.py, with the eclipse-zenoh package) joins a fleet; a fleet
//! agent asks it and uses its answers; then a second script (malformed.py) sends malformed
//! frames to the broker, to a Rust teacher process, to the Python teacher and on a records key,
//! every queryable answers each with an Error, and every process goes on serving.
//!
//! The interpreter is `SGIM_PYTHON` (.ci/run makes a virtual environment with
//! examples/python-teacher/requirements.txt and sets it). Without it the test says so and does
//! nothing, unless `SGIM_REQUIRE_PYTHON` is set (CI sets it), when it fails.

mod support;

use common::wire::{keys, DemoRequest, Message};
use common::Space;
use std::path::PathBuf;
use std::time::Duration;
use support::fleet::*;
use support::procs::{endpoint, free_port, Proc};
use support::Scratch;

fn python() -> Option<PathBuf> {
    match std::env::var_os("SGIM_PYTHON") {
        Some(p) => Some(PathBuf::from(p)),
        None if std::env::var_os("SGIM_REQUIRE_PYTHON").is_some() => {
            panic!("SGIM_REQUIRE_PYTHON is set but SGIM_PYTHON names no interpreter")
        }
        None => {
            eprintln!(
                "SKIPPED: set SGIM_PYTHON to a Python with eclipse-zenoh \
                 (examples/python-teacher/README.md) to run this test"
            );
            None
        }
    }
}

fn request(id: u64, teacher: &str) -> Vec<u8> {
    common::wire::encode(&Message::DemoRequest(DemoRequest {
        request_id: id,
        learner: "L".into(),
        space: Space::Omega1,
        goal: vec![0.4, 0.1],
        kind: None,
        teacher: Some(teacher.into()),
    }))
    .unwrap()
}

#[test]
fn a_python_teacher_is_asked_and_malformed_frames_are_refused() {
    let Some(py) = python() else { return };
    let dir = Scratch::new("python-teacher");
    let ep = endpoint(free_port());
    let mut b = broker_with(&dir, &ep, &PATIENT_BROKER);
    let mut t = Proc::start_program(
        "py-teacher",
        &dir.0,
        &py,
        &[
            "examples/python-teacher/teacher.py",
            "--connect",
            &ep,
            "--name",
            "PyTeacher",
        ],
    );
    t.wait_ready(READY);
    let mut rust_teacher = teacher(&dir, &ep, "teachers", &["--only", "ProceduralTeacher1"]);
    let s = session(&ep);
    wait_registry(
        &s,
        |l| l.contains(&"PyTeacher".to_string()) && l.len() == 2,
        Duration::from_secs(10),
    );

    let (_agent, summary) = run_agent_asking(&dir, &ep, "PyTeacher:procedure:omega1");
    let count = |what: &str| summary[what]["PyTeacher"].as_u64().unwrap_or(0);
    let answered =
        count("teacher_requests") - count("teacher_refusals") - count("teacher_failures");
    assert!(
        answered > 0,
        "the Python teacher's answers were used: {summary}"
    );
    assert_eq!(count("teacher_failures"), 0, "{summary}\n{}", t.log_text());

    let py_demo = keys::teacher_demo("PyTeacher").unwrap();
    let rust_demo = keys::teacher_demo("simulation.ProceduralTeacher1").unwrap();
    let mut m = Proc::start_program(
        "malformed",
        &dir.0,
        &py,
        &[
            "examples/python-teacher/malformed.py",
            "--connect",
            &ep,
            "--query",
            &keys::broker_demo(),
            "--query",
            &rust_demo,
            "--query",
            &py_demo,
            "--put",
            "sgim/datasets/right/records",
        ],
    );
    assert!(
        m.wait_exit(Duration::from_secs(120)),
        "malformed.py:\n{}",
        m.log_text()
    );
    let report: serde_json::Value = serde_json::from_str(
        m.stdout()
            .last()
            .unwrap_or_else(|| panic!("no report:\n{}", m.log_text())),
    )
    .unwrap();
    let sent = report["sent"].as_u64().unwrap();
    assert!(sent >= 40, "{report}");
    for key in [keys::broker_demo(), rust_demo.clone(), py_demo.clone()] {
        let codes = report["queries"][&key].as_object().unwrap();
        let errors: u64 = codes
            .iter()
            .filter(|(k, _)| k.starts_with("code "))
            .map(|(_, v)| v.as_u64().unwrap())
            .sum();
        assert_eq!(
            errors, sent,
            "{key}: every bad frame gets an Error: {codes:?}"
        );
    }

    // Everyone still serves: the broker routes to both teachers, and they answer.
    for (id, name) in [(1, "PyTeacher"), (2, "simulation.ProceduralTeacher1")] {
        match raw_ask(&s, &keys::broker_demo(), request(id, name)) {
            Message::DemoReply(r) => assert_eq!((r.request_id, r.space), (id, Space::Omega1)),
            other => panic!("{name} after the bad frames: {other:?}"),
        }
    }
    assert!(t.terminate(READY), "python teacher:\n{}", t.log_text());
    let stopped: serde_json::Value =
        serde_json::from_str(t.stdout().last().expect("its counts")).unwrap();
    assert_eq!(stopped["stopped"]["refused"], sent, "{stopped}");
    assert!(rust_teacher.terminate(READY));
    assert!(b.terminate(READY), "broker:\n{}", b.log_text());
    let broker = json(&dir.0.join("broker/summary.json"));
    assert!(
        broker["bad_frames"].as_u64().unwrap() >= 2 * sent,
        "the demo key's and the records key's bad frames: {broker}"
    );
}
