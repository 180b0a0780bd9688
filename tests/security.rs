//! A secured fleet on loopback: user/password on every link and the broker's access control.
//! A session without credentials (or with a wrong password) is refused; a learner cannot
//! announce itself as a teacher (a complete one, which a teacher member's session gets listed)
//! nor write into another learner's dataset (checked by the dataset's content); members doing
//! their own part work.

mod support;

use common::wire::{self, keys, Message, ProcedureRecordMsg, ProcedureRecords};
use common::Space;
use fleet::session::Security;
use std::time::{Duration, Instant};
use support::fleet::*;
use support::procs::{endpoint, free_port, Proc};
use support::{root, Scratch};
use zenoh::Wait;

fn open_as(ep: &str, creds: &str, user: Option<&str>) -> Result<zenoh::Session, String> {
    fleet::session::open(
        &root().join("configs/zenoh/client.json5"),
        &fleet::Endpoints {
            listen: vec![],
            connect: vec![ep.to_string()],
            security: user.map(|u| Security::Member {
                credentials: creds.into(),
                user: u.into(),
            }),
            tls: None,
        },
    )
    .map_err(|e| e.to_string())
}

/// The run identity the left arm's agent below has (fleet::agent: deterministic, so a forger
/// can know it).
const LEFT_RUN: &str = "learner left setup simulation algorithm SGIM-PB seed 5 iterations 1000";

/// A forged record: subgoals and outcomes no learner reaches exactly, under `run`.
fn forged(learner: &str, run: &str) -> Vec<u8> {
    wire::encode(&Message::ProcedureRecords(ProcedureRecords {
        learner: learner.into(),
        setup: "simulation".into(),
        run: run.into(),
        records: vec![ProcedureRecordMsg {
            seq: 0,
            spaces: [Space::Omega0, Space::Omega0],
            subgoals: [vec![0.2525, -0.1], vec![0.3, 0.2]],
            len: 2,
            outcomes: vec![(Space::Omega0, vec![0.3, 0.2])],
        }],
    }))
    .unwrap()
}

/// A teacher served by a test's session, complete: its info answers a valid announcement and
/// its demo valid demonstrations; then its token. What a member teacher declares and a learner
/// must not be able to.
fn serve_teacher(s: &zenoh::Session, name: &'static str) -> Vec<Box<dyn std::any::Any>> {
    let info = announce_omega1(s, name);
    let demo = s
        .declare_queryable(keys::teacher_demo(name).unwrap())
        .callback(move |q| {
            let Some(Ok(Message::DemoRequest(r))) =
                q.payload().map(|p| wire::decode(&p.to_bytes()))
            else {
                return;
            };
            let m = wire::encode(&omega1_procedure(&r, name)).unwrap();
            let _ = q.reply(q.key_expr().clone(), m).wait();
        })
        .wait()
        .unwrap();
    let token = s
        .liveliness()
        .declare_token(keys::teacher_token(name).unwrap())
        .wait()
        .unwrap();
    vec![Box::new(info), Box::new(demo), Box::new(token)]
}

#[test]
fn strangers_are_refused_and_members_keep_to_their_part() {
    let dir = Scratch::new("security");
    let creds = dir.write(
        "credentials.txt",
        "right:r1ght-secret\nleft:l3ft-secret\nteachers:t3ach-secret\nwatcher:w4tch-secret\nwrong:nope\n",
    );
    let members = dir.write(
        "members.toml",
        "learners = [\"right\", \"left\"]\nteachers = [\"teachers\"]\nobservers = [\"watcher\"]\n",
    );
    let bad_creds = dir.write("bad.txt", "right:not-the-password\n");
    let ep = endpoint(free_port());
    let mut b = Proc::start(
        "broker",
        &dir.0,
        &[
            "broker",
            "--listen",
            &ep,
            "--out",
            &dir.path("broker"),
            "--credentials",
            &creds,
            "--members",
            &members,
            PATIENT_BROKER[0],
            PATIENT_BROKER[1],
        ],
    );
    b.wait_ready(READY);
    let mut t = Proc::start(
        "teachers",
        &dir.0,
        &[
            "teacher",
            "--setup",
            SIMULATION,
            "--only",
            "ActionTeacher0",
            "--connect",
            &ep,
            "--credentials",
            &creds,
            "--user",
            "teachers",
        ],
    );
    t.wait_ready(READY);

    // Strangers: no credentials, a wrong password, a user of the dictionary who is no member.
    assert!(
        open_as(&ep, &creds, None).is_err(),
        "a session without credentials"
    );
    assert!(
        open_as(&ep, &bad_creds, Some("right")).is_err(),
        "a wrong password"
    );

    let watcher = open_as(&ep, &creds, Some("watcher")).unwrap();
    wait_registry(
        &watcher,
        |l| l == ["simulation.ActionTeacher0".to_string()],
        READY,
    );

    // A teacher member serving a teacher from its own session is listed: the control, which
    // shows that what the impostor below declares would be routed if access control let it.
    let teachers = open_as(&ep, &creds, Some("teachers")).unwrap();
    let _honest = serve_teacher(&teachers, "Honest");
    let both = [
        "Honest".to_string(),
        "simulation.ActionTeacher0".to_string(),
    ];
    wait_registry(&watcher, |l| l == both, READY);
    // A learner posing as a teacher, in every other way a real one: never listed.
    let right = open_as(&ep, &creds, Some("right")).unwrap();
    let _impostor = serve_teacher(&right, "Impostor");
    // ... and writing into the left arm's dataset, before it starts, under its run's identity
    // (a record of its own would be refused as a conflict once the left arm's are stored), then
    // into its own.
    for (learner, run) in [("left", LEFT_RUN), ("right", "the right arm's")] {
        right
            .put(
                keys::dataset_records(learner).unwrap(),
                forged(learner, run),
            )
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .unwrap();
    }
    let t0 = Instant::now();
    let own = loop {
        let got = fleet::dataset::fetch(&right, "right", 10, Duration::from_secs(2)).unwrap();
        if !got.is_empty() || t0.elapsed() > Duration::from_secs(10) {
            break got;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(own.len(), 1, "a learner writes its own dataset");
    // Well after its own record landed, the registry still lists only the real teachers.
    std::thread::sleep(Duration::from_millis(500));
    let live = fleet::launch::live_teachers(&watcher).unwrap();
    assert_eq!(live, both);
    // A learner of the fleet learns with its teachers and stores its records as usual.
    let left = AgentSpec {
        name: "left",
        algorithm: "SGIM-PB",
        iterations: "1000",
        seed: "5",
        extra: &[
            "--credentials",
            &creds,
            "--user",
            "left",
            PATIENT_AGENT[0],
            PATIENT_AGENT[1],
        ],
    };
    let mut a = left.start(&dir, &ep);
    let agent = left.finish(&mut a, &dir);
    assert!(
        agent["teacher_requests"]["ActionTeacher0"]
            .as_u64()
            .unwrap()
            > 0
    );
    assert_eq!(
        agent["teacher_failures"]["ActionTeacher0"]
            .as_u64()
            .unwrap_or(0),
        0
    );
    let procedures = agent["procedures"].as_u64().unwrap();
    assert_eq!(
        agent["fleet"]["acknowledged_records"].as_u64().unwrap(),
        procedures
    );

    assert_eq!(agent["fleet"]["run"], LEFT_RUN);

    assert!(t.terminate(READY));
    assert!(b.terminate(READY), "broker:\n{}", b.log_text());
    let summary = json(&dir.0.join("broker/summary.json"));
    assert_eq!(summary["datasets"]["left"]["refused"], 0, "{summary}");
    assert_eq!(summary["datasets"]["right"]["records"], 1);
    // The left arm's dataset holds its own records, by content: its run's, numbered 0.. in
    // order, none of them the record the right arm forged.
    let (learner, _, run, records) =
        broker::store::read_dataset(&dir.0.join("broker/datasets/left.mcap")).unwrap();
    assert_eq!((learner.as_str(), run.as_str()), ("left", LEFT_RUN));
    assert_eq!(records.len() as u64, procedures);
    let Message::ProcedureRecords(f) = wire::decode(&forged("left", LEFT_RUN)).unwrap() else {
        unreachable!()
    };
    for (i, r) in records.iter().enumerate() {
        assert_eq!(r.seq, i as u64);
        assert_ne!(
            r.subgoals, f.records[0].subgoals,
            "record {i} is the forged one"
        );
    }
}
