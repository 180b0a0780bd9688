//! Faults on loopback: the broker killed and restarted during a run, a zenoh link cut and
//! restored between a learner and the router, a teacher gone with requests pending. Each time
//! the learner goes on with its autonomous strategies, reconnects, and loses no record.

mod support;

use common::wire::{self, Message, TeacherAnnouncement};
use std::time::{Duration, Instant};
use support::fleet::*;
use support::procs::{endpoint, free_port};
use support::proxy::Proxy;
use support::Scratch;
use zenoh::Wait;

/// How long past the agent's demonstration timeout (200 ms) a request may take before the test
/// calls it hung: scheduling on a loaded 2-core machine, not the protocol.
const SLACK: Duration = Duration::from_millis(400);

#[test]
fn the_broker_killed_and_restarted_loses_no_record() {
    let dir = Scratch::new("faults-broker");
    let ep = endpoint(free_port());
    let mut b = broker(&dir, &ep);
    let _t = teacher(&dir, &ep, "teachers", &[]);
    let s = session(&ep);
    wait_registry(&s, |l| l.len() == 8, READY);
    drop(s);
    let mut a = long_agent(&dir, &ep);
    wait_iterations(&mut a, 2000);
    b.kill();
    let at_kill = last_iteration(&a);
    wait_iterations(&mut a, at_kill + 2000); // learning alone
    let mut b = broker(&dir, &ep);
    let s = session(&ep);
    let back = wait_registry(&s, |l| l.len() == 8, Duration::from_secs(30));
    eprintln!("teachers routable again {back:?} after the broker's restart");
    let at_restart = last_iteration(&a);
    wait_iterations(&mut a, at_restart + 4000);
    assert!(a.terminate(READY), "agent:\n{}", a.log_text());
    assert!(b.terminate(READY), "broker:\n{}", b.log_text());
    no_record_lost(&dir, "right");
    let agent = json(&dir.0.join("right/summary.json"));
    let req = &agent["fleet"]["requests"];
    assert!(req["failed"].as_u64().unwrap() > 0, "{req}");
    // The restarted broker routed requests again.
    let after = json(&dir.0.join("broker/summary.json"));
    assert!(after["answered"].as_u64().unwrap() > 0, "{after}");
}

#[test]
fn a_cut_link_is_restored_and_loses_no_record() {
    let dir = Scratch::new("faults-link");
    let port = free_port();
    let ep = endpoint(port);
    let mut b = broker(&dir, &ep);
    let _t = teacher(&dir, &ep, "teachers", &[]);
    let s = session(&ep);
    wait_registry(&s, |l| l.len() == 8, READY);
    let proxy = Proxy::start(port);
    let mut a = long_agent(&dir, &endpoint(proxy.port));
    wait_iterations(&mut a, 2000);
    proxy.cut();
    let at_cut = last_iteration(&a);
    wait_iterations(&mut a, at_cut + 2000);
    proxy.restore();
    let at_restore = last_iteration(&a);
    // zenoh reconnects on its retry schedule (up to seconds); the agent says when a teacher
    // answers again (a line more than before the restore).
    let said = |a: &support::procs::Proc| a.log_text().matches("answers again").count();
    let before = said(&a);
    let t = Instant::now();
    while said(&a) == before {
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "no teacher answers within 30 s of the restore:\n{}",
            a.log_text()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let back = last_iteration(&a);
    wait_iterations(&mut a, back + 3000);
    assert!(a.terminate(READY), "agent:\n{}", a.log_text());
    assert!(b.terminate(READY), "broker:\n{}", b.log_text());
    no_record_lost(&dir, "right");
    let agent = json(&dir.0.join("right/summary.json"));
    assert!(agent["fleet"]["requests"]["failed"].as_u64().unwrap() > 0);
    // The logged iterations lag the run by up to 1,000 (the agent logs every 1,000): these
    // windows lie surely within the cut, and surely after the restore.
    let answered = answered_iterations(&dir, "right");
    let during = answered
        .iter()
        .filter(|&&i| i >= at_cut + 1000 && i < at_restore)
        .count();
    let after = answered.iter().filter(|&&i| i >= at_restore + 1000).count();
    assert_eq!(during, 0, "no teacher answers through a cut link");
    assert!(
        after > 0,
        "the learner uses its teachers again once the link is back: {} answered episodes, none after {}",
        answered.len(),
        at_restore + 1000
    );
}

/// A teacher of the test's own (raw zenoh) that holds every request and never answers, then
/// goes away with requests pending: the broker answers Timeout after 150 ms (and counts it),
/// the learner falls back, no request waits past its own 200 ms by more than [`SLACK`], and no
/// record is lost.
#[test]
fn a_teacher_gone_with_requests_pending_hangs_no_request() {
    let dir = Scratch::new("faults-teacher");
    let ep = endpoint(free_port());
    let mut b = broker(&dir, &ep);
    let _t = teacher(&dir, &ep, "teachers", &["--only", "ActionTeacher0"]);
    let s = session(&ep);
    wait_registry(&s, |l| l.len() == 1, READY);
    let mute = session(&ep);
    let held: std::sync::Arc<std::sync::Mutex<Vec<zenoh::query::Query>>> = Default::default();
    let h = held.clone();
    let _info = mute
        .declare_queryable("sgim/teachers/simulation.ProceduralTeacher1/info")
        .callback(|q| {
            let a = TeacherAnnouncement {
                name: "simulation.ProceduralTeacher1".into(),
                kind: common::teacher::TeacherKind::Procedure,
                domains: vec![common::Space::Omega1],
            };
            let f = wire::encode(&Message::TeacherAnnouncement(a)).unwrap();
            q.reply(q.key_expr().clone(), f).wait().unwrap();
        })
        .wait()
        .unwrap();
    let _demo = mute
        .declare_queryable("sgim/teachers/simulation.ProceduralTeacher1/demo")
        .callback(move |q| h.lock().unwrap().push(q))
        .wait()
        .unwrap();
    let token = mute
        .liveliness()
        .declare_token("sgim/teachers/simulation.ProceduralTeacher1")
        .wait()
        .unwrap();
    wait_registry(&s, |l| l.len() == 2, READY);
    let mut a = long_agent(&dir, &ep);
    let t = Instant::now();
    while held.lock().unwrap().is_empty() {
        assert!(t.elapsed() < READY, "the learner never asked");
        std::thread::sleep(Duration::from_millis(5));
    }
    // Gone, with a request pending.
    drop(token);
    mute.close().wait().unwrap();
    let at = last_iteration(&a);
    wait_iterations(&mut a, at + 3000);
    assert!(a.terminate(READY), "agent:\n{}", a.log_text());
    let agent = json(&dir.0.join("right/summary.json"));
    let req = &agent["fleet"]["requests"];
    assert!(
        agent["teacher_failures"]["ProceduralTeacher1"]
            .as_u64()
            .unwrap()
            > 0
    );
    assert!(
        agent["teacher_requests"]["ActionTeacher0"]
            .as_u64()
            .unwrap()
            > 0
    );
    let bound = Duration::from_millis(200) + SLACK;
    assert!(
        req["max_us"].as_u64().unwrap() < bound.as_micros() as u64,
        "no request past {bound:?}: {req}"
    );
    drop(held);
    assert!(b.terminate(READY), "broker:\n{}", b.log_text());
    let broker = json(&dir.0.join("broker/summary.json"));
    assert!(
        broker["timeouts"].as_u64().unwrap() > 0,
        "the held requests were the broker's timeouts: {broker}"
    );
    no_record_lost(&dir, "right");
}
