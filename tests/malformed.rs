//! A live fleet flooded with malformed frames: a broker and a teacher process on 127.0.0.1 get
//! 2,000 bad frames on each of their queryables and on the broker's dataset subscriber (garbage,
//! truncated, another version, NaN and infinite numbers, wrong dimensions, trailing bytes, huge
//! lengths, over the 1 MiB limit). Every refusal must get the Error reply of its code, every
//! process must keep serving, and the counts the processes write when stopped (the broker's
//! summary.json, the teacher's --summary file) and the refusals they log must match what was sent.

mod support;

use common::teacher::TeacherKind;
use common::wire::{
    self, keys, DatasetQuery, DemoRequest, Message, ProcedureRecordMsg, ProcedureRecords,
    MAX_FRAME_BYTES,
};
use common::Space;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;
use std::time::{Duration, Instant};
use support::procs::{endpoint, free_port, Proc};
use support::{root, Scratch};
use zenoh::Wait;

const READY: Duration = Duration::from_secs(60);
/// Bad frames per key.
const BAD: usize = 2000;
/// One bad frame in this many is over the frame limit (1 MiB each: the traffic stays bounded).
const OVERSIZE_EVERY: usize = 400;
const TEACHER: &str = "simulation.ProceduralTeacher1";

fn json(path: &std::path::Path) -> Value {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

fn demo_request(id: u64) -> Message {
    Message::DemoRequest(DemoRequest {
        request_id: id,
        learner: "L".into(),
        space: Space::Omega1,
        goal: vec![0.3, -0.1],
        kind: Some(TeacherKind::Procedure),
        teacher: Some(TEACHER.into()),
    })
}

fn dataset_query() -> Message {
    Message::DatasetQuery(DatasetQuery {
        request_id: 3,
        learner: "x".into(),
        from_seq: 0,
        max_records: 100,
    })
}

fn records(seqs: std::ops::Range<u64>) -> Message {
    Message::ProcedureRecords(ProcedureRecords {
        learner: "x".into(),
        setup: "simulation".into(),
        run: "a test".into(),
        records: seqs
            .map(|seq| ProcedureRecordMsg {
                seq,
                spaces: [Space::Omega0, Space::Omega0],
                subgoals: [vec![0.25, -0.1], vec![0.3, 0.2]],
                len: 2,
                outcomes: vec![(Space::Omega0, vec![0.3, 0.2])],
            })
            .collect(),
    })
}

/// A frame that `wire::decode` refuses, made from the valid frame `good` in one of eight ways.
fn malformed(rng: &mut ChaCha8Rng, good: &[u8], i: usize) -> Vec<u8> {
    loop {
        let mut f = good.to_vec();
        let n = f.len();
        match i % 8 {
            0 if i.is_multiple_of(OVERSIZE_EVERY) => f.resize(MAX_FRAME_BYTES + 1, 0),
            0 => {
                let len = rng.random_range(0..64);
                f = (0..len).map(|_| rng.random()).collect();
            }
            1 => f.truncate(rng.random_range(0..n)),
            2 => f[0] = rng.random_range(2..=255),
            3 => {
                // A NaN or infinite f64 at an 8-byte offset past the header.
                let x = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][rng.random_range(0..3)];
                let at = rng.random_range(6..n.saturating_sub(8).max(7));
                f[at..at + 8].copy_from_slice(&x.to_le_bytes());
            }
            4 => {
                // A space index made another one (dimensions 2, 2, 2, 4, 3, 4) or out of range.
                let at = rng.random_range(2..n);
                f[at] = rng.random_range(0..8);
            }
            5 => f.extend((0..rng.random_range(1..16)).map(|_| rng.random::<u8>())),
            6 => {
                // A huge length or count.
                let at = rng.random_range(2..n.saturating_sub(8).max(3));
                let huge = [u64::MAX, 1 << 40, u32::MAX as u64][rng.random_range(0..3)];
                f[at..at + 8].copy_from_slice(&huge.to_le_bytes());
            }
            _ => {
                for _ in 0..rng.random_range(1..4) {
                    let at = rng.random_range(0..n);
                    f[at] ^= 1 << rng.random_range(0..8);
                }
            }
        }
        if wire::decode(&f).is_err() {
            return f;
        }
    }
}

/// Sends `frame` to the queryable `key` and decodes its first reply.
fn ask(s: &zenoh::Session, key: &str, frame: Vec<u8>) -> Message {
    let replies = s
        .get(key)
        .payload(frame)
        .timeout(Duration::from_secs(5))
        .wait()
        .unwrap();
    let reply = replies.recv().unwrap_or_else(|_| panic!("{key}: no reply"));
    let sample = reply.result().expect("an ok reply");
    wire::decode(&sample.payload().to_bytes()).unwrap()
}

fn wait_dataset(s: &zenoh::Session, n: usize) {
    let t = Instant::now();
    loop {
        let got = fleet::dataset::fetch(s, "x", 100, Duration::from_secs(2)).unwrap();
        if got.len() == n {
            return;
        }
        assert!(t.elapsed() < READY, "dataset x has {} records", got.len());
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Lines of a log that record one refusal each.
fn refusals_logged(p: &Proc) -> usize {
    p.log_text()
        .lines()
        .filter(|l| l.contains(" refused a "))
        .count()
}

#[test]
fn thousands_of_malformed_frames_are_refused_counted_and_every_process_keeps_serving() {
    let started = Instant::now();
    let dir = Scratch::new("malformed");
    let ep = endpoint(free_port());
    let mut b = Proc::start(
        "broker",
        &dir.0,
        &["broker", "--listen", &ep, "--out", &dir.path("broker")],
    );
    b.wait_ready(READY);
    let mut t = Proc::start(
        "teacher",
        &dir.0,
        &[
            "teacher",
            "--setup",
            "configs/setups/simulation.toml",
            "--only",
            "ProceduralTeacher1",
            "--connect",
            &ep,
            "--summary",
            &dir.path("teacher.json"),
        ],
    );
    t.wait_ready(READY);
    let s = fleet::session::open(
        &root().join("configs/zenoh/client.json5"),
        &fleet::Endpoints {
            listen: vec![],
            connect: vec![ep.clone()],
            ..Default::default()
        },
    )
    .unwrap();
    let wait = Instant::now();
    while fleet::launch::live_teachers(&s).unwrap_or_default() != [TEACHER.to_string()] {
        assert!(
            wait.elapsed() < READY,
            "the broker never routed to {TEACHER}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }

    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let demo = wire::encode(&demo_request(1)).unwrap();
    let query = wire::encode(&dataset_query()).unwrap();
    let batch = wire::encode(&records(0..3)).unwrap();
    let teacher_demo = keys::teacher_demo(TEACHER).unwrap();
    let mut oversize = 0;
    // Queryables that decode their queries: each bad frame gets the Error of its refusal.
    for (key, good) in [
        (keys::broker_demo(), &demo),
        (keys::dataset_query("x").unwrap(), &query),
        (teacher_demo.clone(), &demo),
    ] {
        for i in 0..BAD {
            let f = malformed(&mut rng, good, i);
            oversize += usize::from(f.len() > MAX_FRAME_BYTES);
            let code = wire::decode(&f).unwrap_err().code();
            match ask(&s, &key, f) {
                Message::Error(e) => assert_eq!(e.code, code, "{key}, frame {i}: {e:?}"),
                other => panic!("{key}, frame {i}: expected an Error, got {other:?}"),
            }
        }
    }
    // Queryables that take no request: the payload is ignored and the query answered.
    for (key, good) in [
        (keys::broker_teachers(), &demo),
        (keys::teacher_info(TEACHER).unwrap(), &demo),
        (keys::teacher_repertoire(TEACHER).unwrap(), &demo),
    ] {
        for i in 0..BAD {
            let f = malformed(&mut rng, good, i);
            match ask(&s, &key, f) {
                Message::TeacherList(l) => assert_eq!(l.teachers.len(), 1),
                Message::TeacherAnnouncement(a) => assert_eq!(a.name, TEACHER),
                Message::Repertoire(r) => assert_eq!(r.teacher, TEACHER),
                other => panic!("{key}, frame {i}: got {other:?}"),
            }
        }
    }
    // The dataset subscriber: bad batches, then a good one, which arrives after them.
    let records_key = keys::dataset_records("x").unwrap();
    for i in 0..BAD {
        let f = malformed(&mut rng, &batch, i);
        s.put(&records_key, f)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .unwrap();
    }
    s.put(&records_key, batch.clone())
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .unwrap();
    wait_dataset(&s, 3);
    eprintln!(
        "{} bad frames ({oversize} over 1 MiB) and their replies in {:?}",
        7 * BAD,
        started.elapsed()
    );

    // Everyone still serves valid requests.
    for key in [keys::broker_demo(), teacher_demo] {
        match ask(&s, &key, demo.clone()) {
            Message::DemoReply(r) => {
                assert_eq!((r.space, r.teacher.as_str()), (Space::Omega1, TEACHER))
            }
            other => panic!("{key}: expected a DemoReply, got {other:?}"),
        }
    }
    assert!(matches!(
        ask(&s, &keys::teacher_info(TEACHER).unwrap(), Vec::new()),
        Message::TeacherAnnouncement(_)
    ));
    assert!(matches!(
        ask(&s, &keys::teacher_repertoire(TEACHER).unwrap(), Vec::new()),
        Message::Repertoire(_)
    ));
    assert_eq!(
        fleet::launch::live_teachers(&s).unwrap(),
        [TEACHER.to_string()]
    );

    // The counts they write when stopped, and the refusals they logged, match what was sent.
    assert!(b.terminate(READY), "broker:\n{}", b.log_text());
    assert!(t.terminate(READY), "teacher:\n{}", t.log_text());
    let broker = json(&dir.0.join("broker/summary.json"));
    let bad = 3 * BAD as u64; // demo and dataset queries, record batches
    assert_eq!(broker["bad_frames"], bad, "{broker}");
    assert_eq!(broker["datasets"]["x"]["records"], 3, "{broker}");
    assert_eq!(refusals_logged(&b), bad as usize);
    let teacher = json(&dir.0.join("teacher.json"));
    let c = &teacher["counts"];
    assert_eq!(c["refused"], BAD as u64, "{teacher}");
    assert_eq!(c["served"], 2, "{teacher}");
    assert_eq!(c["repertoire_queries"], BAD as u64 + 1, "{teacher}");
    // The broker asks a new teacher's info once it sees its token (at most once more if it
    // sees the token both in its history and as a new one).
    let info = c["info_queries"].as_u64().unwrap();
    assert!(
        (BAD as u64 + 2..=BAD as u64 + 3).contains(&info),
        "{teacher}"
    );
    assert_eq!(refusals_logged(&t), BAD);
    eprintln!(
        "broker: {broker}\nteacher: {teacher}\ntotal {:?}",
        started.elapsed()
    );
}
