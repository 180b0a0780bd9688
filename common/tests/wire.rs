//! The wire protocol: every message round-trips; other versions, wrong dimensions, NaN, truncated,
//! oversized and random frames are refused with an error, never a panic; the byte layout is the one
//! docs/protocol.md gives.

use common::teacher::TeacherKind;
use common::wire::*;
use common::Space;
use proptest::prelude::*;

fn samples() -> Vec<Message> {
    vec![
        Message::DemoRequest(DemoRequest {
            request_id: 7,
            learner: "right-arm".into(),
            space: Space::Omega1,
            goal: vec![0.3, -0.1],
            kind: Some(TeacherKind::Procedure),
            teacher: None,
        }),
        Message::DemoReply(DemoReply {
            request_id: 7,
            teacher: "ActionTeacher0".into(),
            space: Space::Omega0,
            outcome: vec![0.4, 0.0],
            demo: DemoBody::Action {
                primitive_dim: 2,
                params: vec![0.5, -0.25, 1.0, -1.0],
            },
        }),
        Message::DemoReply(DemoReply {
            request_id: 8,
            teacher: "ProceduralTeacher3".into(),
            space: Space::Omega3,
            outcome: vec![0.2, 0.1, 0.4, -0.2],
            demo: DemoBody::Procedure {
                spaces: [Space::Omega1, Space::Omega2],
                subgoals: [vec![0.2, 0.1], vec![0.4, -0.2]],
            },
        }),
        Message::Error(ErrorReply {
            request_id: 9,
            code: ErrorCode::NoTeacher,
            message: "no live teacher of omega5".into(),
        }),
        Message::TeacherAnnouncement(TeacherAnnouncement {
            name: "ActionTeacher34".into(),
            kind: TeacherKind::Action,
            domains: vec![Space::Omega3, Space::Omega4],
        }),
        Message::ProcedureRecords(ProcedureRecords {
            learner: "right-arm".into(),
            setup: "simulation".into(),
            run: "learner right-arm setup simulation algorithm SGIM-PB seed 1".into(),
            records: vec![ProcedureRecordMsg {
                seq: 0,
                spaces: [Space::Omega0, Space::Omega0],
                subgoals: [vec![0.25, -0.1], vec![0.3, 0.2]],
                len: 2,
                outcomes: vec![
                    (Space::Omega0, vec![0.3, 0.2]),
                    (Space::Omega1, vec![0.3, 0.2]),
                ],
            }],
        }),
        Message::DatasetQuery(DatasetQuery {
            request_id: 10,
            learner: "right-arm".into(),
            from_seq: 5,
            max_records: 1000,
        }),
        Message::DatasetAck(DatasetAck {
            learner: "right-arm".into(),
            next_seq: 1200,
            gap: true,
            refused: String::new(),
        }),
        Message::TeacherList(TeacherList {
            teachers: vec![TeacherAnnouncement {
                name: "simulation.ProceduralTeacher1".into(),
                kind: TeacherKind::Procedure,
                domains: vec![Space::Omega1],
            }],
        }),
        Message::Repertoire(Repertoire {
            teacher: "simulation.ActionTeacher0".into(),
            demos: vec![DemoReply {
                request_id: 0,
                teacher: "simulation.ActionTeacher0".into(),
                space: Space::Omega0,
                outcome: vec![0.4, 0.0],
                demo: DemoBody::Action {
                    primitive_dim: 2,
                    params: vec![0.5, -0.25],
                },
            }],
        }),
    ]
}

#[test]
fn every_message_round_trips() {
    for m in samples() {
        let f = encode(&m).unwrap();
        assert_eq!(decode(&f).unwrap(), m);
    }
}

#[test]
fn the_layout_is_the_documented_one() {
    // docs/protocol.md, "A worked example".
    let m = Message::DemoRequest(DemoRequest {
        request_id: 7,
        learner: "L".into(),
        space: Space::Omega1,
        goal: vec![0.5, -1.0],
        kind: None,
        teacher: Some("T".into()),
    });
    let mut want: Vec<u8> = vec![2, 0]; // version 2
    want.extend(0u32.to_le_bytes()); // Message::DemoRequest
    want.extend(7u64.to_le_bytes()); // request_id
    want.extend(1u64.to_le_bytes()); // learner: length...
    want.push(b'L'); // ...and UTF-8 bytes
    want.extend(1u32.to_le_bytes()); // space omega1
    want.extend(2u64.to_le_bytes()); // goal: length
    want.extend(0.5f64.to_le_bytes());
    want.extend((-1.0f64).to_le_bytes());
    want.push(0); // kind: None
    want.push(1); // teacher: Some
    want.extend(1u64.to_le_bytes());
    want.push(b'T');
    assert_eq!(encode(&m).unwrap(), want);
}

#[test]
fn another_version_is_refused() {
    let mut f = encode(&samples()[0]).unwrap();
    // Version 1, the one before `run` and `refused`.
    f[0] = 1;
    assert!(matches!(
        decode(&f),
        Err(WireError::Version {
            got: 1,
            expected: 2
        })
    ));
    assert_eq!(decode(&f).unwrap_err().code(), ErrorCode::Version);
}

#[test]
fn wrong_dimensions_and_nan_are_refused() {
    let mut m = samples()[0].clone();
    if let Message::DemoRequest(r) = &mut m {
        r.goal = vec![0.1, 0.2, 0.3];
    }
    assert!(matches!(
        encode(&m),
        Err(WireError::Dimensions {
            got: 3,
            expected: 2,
            ..
        })
    ));
    if let Message::DemoRequest(r) = &mut m {
        r.goal = vec![0.1, f64::NAN];
    }
    assert!(matches!(encode(&m), Err(WireError::NotFinite(_))));
    // A frame built by someone else with a wrong size is refused on decode too.
    let good = encode(&samples()[0]).unwrap();
    let mut bad = good.clone();
    // goal length field: after version 2, tag 4, id 8, learner 8+9, space 4.
    let at = 2 + 4 + 8 + 8 + "right-arm".len() + 4;
    bad[at..at + 8].copy_from_slice(&1u64.to_le_bytes());
    bad.drain(at + 16..at + 24); // the goal's second value
    assert!(matches!(
        decode(&bad),
        Err(WireError::Dimensions {
            got: 1,
            expected: 2,
            ..
        })
    ));
}

#[test]
fn truncated_trailing_and_oversized_frames_are_refused() {
    for m in samples() {
        let f = encode(&m).unwrap();
        for n in 0..f.len() {
            assert!(decode(&f[..n]).is_err(), "prefix of {n} bytes of {m:?}");
        }
        let mut longer = f.clone();
        longer.push(0);
        assert!(matches!(decode(&longer), Err(WireError::Trailing(1))));
    }
    let huge = vec![0u8; MAX_FRAME_BYTES + 1];
    assert!(matches!(decode(&huge), Err(WireError::TooLarge { .. })));
    // A length field claiming more than the limit is refused without allocating it.
    let mut f = encode(&samples()[0]).unwrap();
    f[2 + 4 + 8..2 + 4 + 8 + 8].copy_from_slice(&u64::MAX.to_le_bytes());
    assert!(decode(&f).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn random_frames_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        let mut f = vec![1u8, 0];
        f.extend(bytes);
        let _ = decode(&f);
    }

    #[test]
    fn corrupted_frames_never_panic(i in 0usize..10, flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..6)) {
        let mut f = encode(&samples()[i]).unwrap();
        for (at, v) in flips {
            let n = f.len();
            f[at % n] = v;
        }
        if let Ok(m) = decode(&f) {
            prop_assert!(m.validate().is_ok());
        }
    }
}

/// One frame of every message type, as docs/protocol.md's "Golden frames" shows them.
fn golden() -> Vec<Message> {
    use common::table::TouchEffect;
    use common::wire::{JointSamples, TableCommand, TableReport, TableRequest};
    let procedure = DemoBody::Procedure {
        spaces: [Space::Omega0, Space::Omega0],
        subgoals: [vec![0.25, -0.1], vec![0.5, 0.25]],
    };
    let yumi_action = DemoBody::Action {
        primitive_dim: 14,
        params: [0.5, -0.5].repeat(7),
    };
    let announcement = TeacherAnnouncement {
        name: "T".into(),
        kind: TeacherKind::Procedure,
        domains: vec![Space::Omega1],
    };
    vec![
        Message::DemoRequest(DemoRequest {
            request_id: 7,
            learner: "L".into(),
            space: Space::Omega1,
            goal: vec![0.5, 0.25],
            kind: None,
            teacher: Some("T".into()),
        }),
        Message::DemoReply(DemoReply {
            request_id: 7,
            teacher: "T".into(),
            space: Space::Omega1,
            outcome: vec![0.5, 0.25],
            demo: procedure.clone(),
        }),
        Message::DemoReply(DemoReply {
            request_id: 8,
            teacher: "A".into(),
            space: Space::Omega0,
            outcome: vec![0.3, 0.1],
            demo: yumi_action.clone(),
        }),
        Message::Error(ErrorReply {
            request_id: 7,
            code: ErrorCode::NotMyDomain,
            message: "T does not teach omega3".into(),
        }),
        Message::TeacherAnnouncement(announcement.clone()),
        Message::ProcedureRecords(ProcedureRecords {
            learner: "L".into(),
            setup: "simulation".into(),
            run: "learner L setup simulation algorithm SGIM-PB seed 1 iterations 100".into(),
            records: vec![ProcedureRecordMsg {
                seq: 0,
                spaces: [Space::Omega0, Space::Omega0],
                subgoals: [vec![0.25, -0.1], vec![0.5, 0.25]],
                len: 2,
                outcomes: vec![
                    (Space::Omega0, vec![0.5, 0.25]),
                    (Space::Omega1, vec![0.5, 0.25]),
                ],
            }],
        }),
        Message::DatasetQuery(DatasetQuery {
            request_id: 3,
            learner: "L".into(),
            from_seq: 0,
            max_records: 2000,
        }),
        Message::TeacherList(TeacherList {
            teachers: vec![announcement],
        }),
        Message::Repertoire(Repertoire {
            teacher: "A".into(),
            demos: vec![DemoReply {
                request_id: 0,
                teacher: "A".into(),
                space: Space::Omega0,
                outcome: vec![0.3, 0.1],
                demo: yumi_action,
            }],
        }),
        Message::DatasetAck(DatasetAck {
            learner: "L".into(),
            next_seq: 1,
            gap: false,
            refused: String::new(),
        }),
        Message::JointSamples(JointSamples {
            robot: "R".into(),
            episode: 1,
            primitive: 0,
            first: 0,
            joints: vec![vec![0.5; 7]],
        }),
        Message::TableCommand(TableCommand {
            request_id: 4,
            robot: "R".into(),
            episode: 1,
            command: TableRequest::EndPrimitive {
                primitive: 0,
                samples: 25,
                collision: false,
            },
        }),
        Message::TableReport(TableReport {
            request_id: 4,
            robot: "R".into(),
            episode: 1,
            primitive: 0,
            touch: Some([0.3, 0.1]),
            effect: Some(TouchEffect::Touch),
            cancelled: None,
            objects: vec![[0.25, -0.1], [0.45, 0.1]],
            outcomes: vec![(Space::Omega0, vec![0.3, 0.1])],
        }),
    ]
}

/// docs/protocol.md shows a frame of every message type, byte for byte: a writer in another
/// language checks its encoder against them (and a change of the layout must change the doc).
#[test]
fn every_message_type_has_its_golden_frame_in_the_protocol_doc() {
    let doc = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/protocol.md"),
    )
    .unwrap();
    let section = doc
        .split("## Golden frames")
        .nth(1)
        .expect("docs/protocol.md has a Golden frames section");
    let section = section.split("\n## ").next().unwrap();
    let mut variants = std::collections::BTreeSet::new();
    for m in golden() {
        let f = encode(&m).unwrap();
        assert_eq!(decode(&f).unwrap(), m);
        variants.insert(u32::from_le_bytes(f[2..6].try_into().unwrap()));
        let hex: String = f.iter().map(|b| format!("{b:02x}")).collect();
        assert!(
            section.lines().any(|l| l.trim() == hex),
            "docs/protocol.md, Golden frames, lacks {m:?}:\n    {hex}"
        );
    }
    assert_eq!(
        variants,
        (0..12).collect(),
        "one frame of each of the 12 messages"
    );
}
