//! A secured fleet on loopback: user/password on every link and the broker's access control.
//! A session without credentials (or with a wrong password) is refused; a learner cannot
//! announce itself as a teacher nor write into another learner's dataset; members doing their
//! own part work.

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

fn records(learner: &str) -> Vec<u8> {
    wire::encode(&Message::ProcedureRecords(ProcedureRecords {
        learner: learner.into(),
        setup: "simulation".into(),
        run: "the right arm's".into(),
        records: vec![ProcedureRecordMsg {
            seq: 0,
            spaces: [Space::Omega0, Space::Omega0],
            subgoals: [vec![0.25, -0.1], vec![0.3, 0.2]],
            len: 2,
            outcomes: vec![(Space::Omega0, vec![0.3, 0.2])],
        }],
    }))
    .unwrap()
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

    // A learner posing as a teacher: its token and queryables never reach the registry.
    let right = open_as(&ep, &creds, Some("right")).unwrap();
    let _token = right
        .liveliness()
        .declare_token(keys::teacher_token("Impostor").unwrap())
        .wait()
        .unwrap();
    let _info = right
        .declare_queryable(keys::teacher_info("Impostor").unwrap())
        .callback(|_| {})
        .wait()
        .unwrap();
    // ... and writing into the left arm's dataset, then into its own.
    for learner in ["left", "right"] {
        right
            .put(keys::dataset_records(learner).unwrap(), records(learner))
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
    // Well after its own record landed, the registry still lists only the real teacher.
    std::thread::sleep(Duration::from_millis(500));
    let live = fleet::launch::live_teachers(&watcher).unwrap();
    assert_eq!(live, ["simulation.ActionTeacher0".to_string()]);
    // A learner of the fleet learns with its teachers and stores its records as usual.
    let mut a = Proc::start(
        "agent",
        &dir.0,
        &[
            "agent",
            "--name",
            "left",
            "--setup",
            SIMULATION,
            "--algorithm",
            "SGIM-PB",
            "--iterations",
            "1000",
            "--seed",
            "5",
            "--out",
            &dir.path("left"),
            "--connect",
            &ep,
            "--no-record",
            "--credentials",
            &creds,
            "--user",
            "left",
            PATIENT_AGENT[0],
            PATIENT_AGENT[1],
        ],
    );
    a.wait_ready(READY);
    assert!(
        a.wait_exit(Duration::from_secs(120)),
        "agent:\n{}",
        a.log_text()
    );
    let agent = json(&dir.0.join("left/summary.json"));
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

    assert!(t.terminate(READY));
    assert!(b.terminate(READY), "broker:\n{}", b.log_text());
    let summary = json(&dir.0.join("broker/summary.json"));
    // The left arm's dataset holds its own records only, never the one the right arm pushed.
    assert_eq!(
        summary["datasets"]["left"]["records"].as_u64().unwrap(),
        procedures
    );
    assert_eq!(summary["datasets"]["left"]["refused"], 0, "{summary}");
    assert_eq!(summary["datasets"]["right"]["records"], 1);
}
