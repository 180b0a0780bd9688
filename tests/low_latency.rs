//! A learner's demonstration requests on zenoh's low-latency transport, through a live broker
//! on 127.0.0.1: the link is negotiated low-latency, a teacher's answer over
//! `MAX_DEMO_FRAME_BYTES` reaches the learner as `Error TooLarge` (such a link carries no frame
//! over 64 KiB: sent as it is, it would close the link), and the link stays up (the next request
//! is answered).

mod support;

use common::action::Action;
use common::teacher::{check_request, Demo, Teacher, TeacherError, TeacherInfo, TeacherKind};
use common::wire::{keys, DemoRequest, ErrorCode, Message, MAX_DEMO_FRAME_BYTES};
use common::{Setup, Space};
use fleet::teacher_server::TeacherServer;
use std::sync::Arc;
use std::time::Duration;
use support::fleet::{session, wait_registry, READY, SIMULATION};
use support::procs::{endpoint, free_port, Proc};
use support::{root, Scratch};

/// An action teacher whose answers to goals of positive x are too long to cross a low-latency
/// link (`long` primitives), the others one primitive.
struct Verbose {
    info: TeacherInfo,
    primitive_dim: usize,
    long: usize,
}

impl Teacher for Verbose {
    fn info(&self) -> &TeacherInfo {
        &self.info
    }

    fn demonstrate(&self, space: Space, goal: &[f64]) -> Result<Demo, TeacherError> {
        check_request(&self.info, space, goal)?;
        let n = if goal[0] > 0.0 { self.long } else { 1 };
        Ok(Demo::Action {
            space,
            outcome: goal.to_vec(),
            action: Action::new(self.primitive_dim, vec![0.5; self.primitive_dim * n]).unwrap(),
        })
    }

    fn repertoire(&self) -> Vec<Demo> {
        Vec::new()
    }
}

fn request(id: u64, x: f64) -> Message {
    Message::DemoRequest(DemoRequest {
        request_id: id,
        learner: "L".into(),
        space: Space::Omega1,
        goal: vec![x, 0.0],
        kind: Some(TeacherKind::Action),
        teacher: Some("rogue.Verbose".into()),
    })
}

#[test]
fn an_answer_too_large_for_a_low_latency_link_is_an_error_and_the_link_stays_up() {
    let dir = Scratch::new("low-latency");
    let ep = endpoint(free_port());
    // zenoh's transport manager logs each new link with its `lowlatency` flag.
    let mut broker = Proc::start_logging(
        "broker",
        &dir.0,
        &["broker", "--listen", &ep, "--out", &dir.path("broker")],
        "warn,zenoh=error,zenoh_transport=debug,broker=info",
    );
    broker.wait_ready(READY);

    let setup = Setup::load(&root().join(SIMULATION)).unwrap();
    let primitive_dim = setup.world().primitive_dim();
    // Over the limit by a margin: 8 bytes per parameter.
    let long = MAX_DEMO_FRAME_BYTES / (8 * primitive_dim) + 100;
    let teacher: Arc<dyn Teacher> = Arc::new(Verbose {
        info: TeacherInfo {
            name: "Verbose".into(),
            kind: TeacherKind::Action,
            domains: vec![Space::Omega1],
        },
        primitive_dim,
        long,
    });
    let teacher_session = session(&ep);
    let _server = TeacherServer::start(&teacher_session, "rogue", &[teacher]).unwrap();
    wait_registry(
        &teacher_session,
        |l| l.iter().any(|t| t == "rogue.Verbose"),
        READY,
    );

    let requests = fleet::session::open_low_latency(
        &root().join("configs/zenoh/client.json5"),
        &fleet::Endpoints {
            connect: vec![ep.clone()],
            ..Default::default()
        },
    )
    .unwrap();
    let ask = |m: &Message| {
        fleet::exchange::ask_polling(
            &requests,
            &keys::broker_demo(),
            m,
            Duration::from_secs(2),
            fleet::remote_teacher::DEMO_SPIN,
        )
        .unwrap_or_else(|e| panic!("{e}\nbroker:\n{}", broker.log_text()))
    };
    for round in 0..3 {
        match ask(&request(2 * round + 1, 0.5)) {
            Message::Error(e) => {
                assert_eq!(e.code, ErrorCode::TooLarge, "{e:?}");
                assert!(e.message.contains("over the 60000"), "{}", e.message);
            }
            other => panic!("expected Error TooLarge, got {other:?}"),
        }
        match ask(&request(2 * round + 2, -0.5)) {
            Message::DemoReply(r) => assert_eq!(r.request_id, 2 * round + 2),
            other => panic!("expected the short answer, got {other:?}"),
        }
    }
    let log = broker.log_text();
    assert!(
        log.contains("lowlatency: true"),
        "the learner's link is not low-latency:\n{log}"
    );
    assert!(
        log.contains("lowlatency: false"),
        "the teacher's link should be an ordinary one:\n{log}"
    );
    assert!(broker.terminate(READY), "broker:\n{}", broker.log_text());
}
