//! The fuzz job: every decoder of sgim fed mutated valid inputs for a bounded time.
//!
//!     cargo bench -p fuzz --bench fuzz -- --seconds 120 [--only NAME]... [--seed S] [--save-panics DIR]
//!
//! `--save-panics DIR` writes each target's first panicking input to DIR/TARGET.bin, to keep as
//! a regression test (the corrupt MCAP file of `broker/tests/data/` came from it).
//! (`FUZZ_SECONDS` sets the default of 10 s per target.) It prints a table (decoder, cases,
//! refused, accepted, panics, seconds) and exits non-zero on a panic or a refused seed. Run
//! without `--bench` (`cargo test --benches`), each target only runs its seeds and 20 cases.
//! Decoders that take a path read their input from a file of a scratch copy of `configs/`, so
//! that relative paths (a setup's URDF, an experiment's setup) resolve and size limits apply.

use agents::ProcedureRecord;
use common::config::{MAX_ACTION_FILE_BYTES, MAX_CONFIG_BYTES, MAX_URDF_BYTES};
use common::outcome::{Outcome, Outcomes};
use common::robot::RobotModel;
use common::teacher::{Procedure, TeacherKind};
use common::wire::{self, *};
use common::{Setup, Space};
use fleet::fleet_file::FleetFile;
use fuzz::{Figures, Target};
use rand::{Rng, SeedableRng};
use runner::experiment::Experiment;
use runner::{RunContext, RunSpec};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let p = e.path();
        if p.is_dir() {
            copy_dir(&p, &to.join(e.file_name()));
        } else {
            std::fs::copy(&p, to.join(e.file_name())).unwrap();
        }
    }
}

fn files(dir: &Path, ext: &str) -> Vec<Vec<u8>> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == ext))
        .collect();
    v.sort();
    v.iter().map(|p| std::fs::read(p).unwrap()).collect()
}

/// A target whose decoder reads the file `path`.
fn file_target(
    name: &'static str,
    seeds: Vec<Vec<u8>>,
    limit: u64,
    text: bool,
    path: PathBuf,
    decode: impl Fn(&Path) -> Result<(), String> + 'static,
) -> Target {
    let decode = std::rc::Rc::new(decode);
    let (d, p) = (decode.clone(), path.clone());
    let seed = seeds[0].clone();
    Target {
        name,
        seeds,
        limit: Some(limit as usize),
        text,
        run: Box::new(move |bytes| {
            std::fs::write(&path, bytes).map_err(|e| format!("writing the case: {e}"))?;
            decode(&path)
        }),
        // A valid file made sparse past the limit: refused by its size, never read whole.
        oversize: Some(Box::new(move |n| {
            std::fs::write(&p, &seed).map_err(|e| format!("writing the case: {e}"))?;
            let f = std::fs::OpenOptions::new()
                .write(true)
                .open(&p)
                .map_err(err)?;
            f.set_len(n as u64).map_err(err)?;
            d(&p)
        })),
    }
}

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

fn wire_seeds() -> Vec<Vec<u8>> {
    let record = |seq| ProcedureRecordMsg {
        seq,
        spaces: [Space::Omega0, Space::Omega0],
        subgoals: [vec![0.25, -0.1], vec![0.3, 0.2]],
        len: 2,
        outcomes: vec![
            (Space::Omega0, vec![0.3, 0.2]),
            (Space::Omega1, vec![0.3, 0.1]),
        ],
    };
    let action = DemoReply {
        request_id: 3,
        teacher: "simulation.ActionTeacher0".into(),
        space: Space::Omega0,
        outcome: vec![0.3, 0.1],
        demo: DemoBody::Action {
            primitive_dim: 14,
            params: (0..28).map(|i| (i as f64 / 14.0) - 1.0).collect(),
        },
    };
    let procedure = DemoReply {
        request_id: 4,
        teacher: "simulation.ProceduralTeacher1".into(),
        space: Space::Omega3,
        outcome: vec![0.3, 0.1, 0.4, -0.2],
        demo: DemoBody::Procedure {
            spaces: [Space::Omega1, Space::Omega2],
            subgoals: [vec![0.3, 0.1], vec![0.4, -0.2]],
        },
    };
    let ann = TeacherAnnouncement {
        name: "simulation.ActionTeacher0".into(),
        kind: TeacherKind::Action,
        domains: vec![Space::Omega0, Space::Omega1],
    };
    [
        Message::DemoRequest(DemoRequest {
            request_id: 7,
            learner: "L".into(),
            space: Space::Omega1,
            goal: vec![0.5, -1.0],
            kind: None,
            teacher: Some("T".into()),
        }),
        Message::DemoRequest(DemoRequest {
            request_id: 8,
            learner: "right".into(),
            space: Space::Omega4,
            goal: vec![0.5, -1.0, 0.2],
            kind: Some(TeacherKind::Procedure),
            teacher: None,
        }),
        Message::DemoReply(action.clone()),
        Message::DemoReply(procedure.clone()),
        Message::Error(ErrorReply {
            request_id: 9,
            code: ErrorCode::Timeout,
            message: "no reply".into(),
        }),
        Message::TeacherAnnouncement(ann.clone()),
        Message::ProcedureRecords(ProcedureRecords {
            learner: "right".into(),
            setup: "simulation".into(),
            run: "fuzz".into(),
            records: (0..3).map(record).collect(),
        }),
        Message::DatasetQuery(DatasetQuery {
            request_id: 10,
            learner: "right".into(),
            from_seq: 0,
            max_records: 2000,
        }),
        Message::TeacherList(TeacherList {
            teachers: vec![ann.clone(), ann],
        }),
        Message::Repertoire(Repertoire {
            teacher: "simulation.ActionTeacher0".into(),
            demos: vec![action, procedure],
        }),
    ]
    .iter()
    .map(|m| wire::encode(m).unwrap())
    .collect()
}

fn transfer_records() -> Vec<ProcedureRecord> {
    (0..6)
        .map(|i| {
            let x = 0.2 + 0.05 * i as f64;
            let mut outcomes = Outcomes::default();
            outcomes.set(Space::Omega0, Some(Outcome::new(&[x, 0.1])));
            if i % 2 == 0 {
                outcomes.set(Space::Omega1, Some(Outcome::new(&[x, -0.1])));
            }
            ProcedureRecord {
                procedure: Procedure {
                    spaces: [Space::Omega0, Space::Omega0],
                    subgoals: vec![vec![0.25, -0.1], vec![x, 0.1]].try_into().unwrap(),
                },
                len: 1 + i,
                outcomes,
            }
        })
        .collect()
}

/// The channel, schema and messages of an MCAP file.
struct McapLayout {
    topic: String,
    encoding: String,
    metadata: BTreeMap<String, String>,
    schema: (String, String, Vec<u8>),
    messages: Vec<Vec<u8>>,
}

fn layout(bytes: &[u8]) -> McapLayout {
    let mut l = None;
    let mut messages = Vec::new();
    for m in mcap::MessageStream::new(bytes).unwrap() {
        let m = m.unwrap();
        if l.is_none() {
            let s = m.channel.schema.as_ref().unwrap();
            l = Some(McapLayout {
                topic: m.channel.topic.clone(),
                encoding: m.channel.message_encoding.clone(),
                metadata: m.channel.metadata.clone(),
                schema: (s.name.clone(), s.encoding.clone(), s.data.to_vec()),
                messages: Vec::new(),
            });
        }
        messages.push(m.data.to_vec());
    }
    let mut l = l.unwrap();
    l.messages = messages;
    l
}

/// A valid MCAP file of `layout`'s channel whose messages are the lines of `lines`.
fn write_mcap(path: &Path, layout: &McapLayout, lines: &[u8]) -> Result<(), String> {
    let f = std::fs::File::create(path).map_err(err)?;
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .create(std::io::BufWriter::new(f))
        .map_err(err)?;
    let (n, e, d) = &layout.schema;
    let schema = w.add_schema(n, e, d).map_err(err)?;
    let channel = w
        .add_channel(schema, &layout.topic, &layout.encoding, &layout.metadata)
        .map_err(err)?;
    for (i, data) in lines.split(|&b| b == b'\n').enumerate() {
        let h = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: i as u32,
            log_time: i as u64,
            publish_time: i as u64,
        };
        w.write_to_known_channel(&h, data).map_err(err)?;
    }
    w.finish().map_err(err)?;
    Ok(())
}

/// A small checkpoint (SGIM-PB on setup `setup`, 60 iterations, stopped at 30) and the run that
/// resumes it.
fn checkpoint_run(setup: &Path, scratch: &Path) -> (Vec<u8>, std::rc::Rc<(RunContext, RunSpec)>) {
    let ctx = RunContext::of(Setup::load(setup).unwrap()).unwrap();
    let spec = RunSpec {
        algorithm: agents::AlgorithmConfig::shipped("SGIM-PB").unwrap(),
        run: 0,
        iterations: 60,
        seed: 1,
        evaluate_every: 20,
        evaluate_at: Vec::new(),
        execution_sample: 5,
    };
    let dir = scratch.join("checkpoint");
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = runner::CheckpointConfig {
        dir: dir.clone(),
        ..Default::default()
    };
    runner::Run::new(&ctx, &spec)
        .hook(&mut |_, it| it < 30)
        .checkpoints(Some(&cfg))
        .execute()
        .unwrap();
    let bytes = std::fs::read(runner::checkpoint::path_in(&dir)).unwrap();
    (bytes, std::rc::Rc::new((ctx, spec)))
}

fn targets(scratch: &Path) -> Vec<Target> {
    let cfg = scratch.join("configs");
    copy_dir(&root().join("configs"), &cfg);
    let mut t = Vec::new();

    t.push(Target {
        name: "wire frame",
        seeds: wire_seeds(),
        limit: Some(wire::MAX_FRAME_BYTES),
        text: false,
        run: Box::new(|b| wire::decode(b).map(|_| ()).map_err(err)),
        oversize: None,
    });
    t.push(file_target(
        "setup TOML",
        files(&cfg.join("setups"), "toml"),
        MAX_CONFIG_BYTES,
        true,
        cfg.join("setups/fuzz.toml"),
        |p| Setup::load(p).map(|_| ()).map_err(err),
    ));
    t.push(file_target(
        "URDF",
        files(&cfg.join("robots"), "urdf"),
        MAX_URDF_BYTES,
        true,
        cfg.join("robots/fuzz.urdf"),
        |p| {
            let m = RobotModel::load(p).map_err(err)?;
            for tip in ["yumi_tip_r", "yumi_tip_l"] {
                m.chain("yumi_body", tip).map_err(err)?;
            }
            Ok(())
        },
    ));
    t.push(file_target(
        "algorithm TOML",
        files(&cfg.join("algorithms"), "toml"),
        MAX_CONFIG_BYTES,
        true,
        cfg.join("algorithms/fuzz.toml"),
        |p| {
            runner::algorithm_file::resolve(p.to_str().unwrap())
                .map(|_| ())
                .map_err(err)
        },
    ));
    t.push(file_target(
        "experiment TOML",
        files(&cfg.join("experiments"), "toml"),
        MAX_CONFIG_BYTES,
        true,
        cfg.join("experiments/fuzz.toml"),
        |p| Experiment::load(p).map(|_| ()).map_err(err),
    ));
    t.push(file_target(
        "fleet TOML",
        files(&cfg.join("fleet"), "toml"),
        MAX_CONFIG_BYTES,
        true,
        cfg.join("fleet/fuzz.toml"),
        |p| FleetFile::load(p).map(|_| ()).map_err(err),
    ));
    t.push(file_target(
        "zenoh json5",
        files(&cfg.join("zenoh"), "json5"),
        MAX_CONFIG_BYTES,
        true,
        cfg.join("zenoh/fuzz.json5"),
        |p| {
            fleet::session::config(p, &fleet::Endpoints::default())
                .map(|_| ())
                .map_err(err)
        },
    ));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let actions: Vec<Vec<u8>> = (1..=5)
        .map(|k| {
            let p: Vec<Vec<f64>> = (0..k)
                .map(|_| (0..14).map(|_| rng.random_range(-1.0..=1.0)).collect())
                .collect();
            serde_json::to_vec_pretty(&serde_json::json!({ "primitives": p })).unwrap()
        })
        .collect();
    t.push(file_target(
        "action JSON",
        actions,
        MAX_ACTION_FILE_BYTES,
        true,
        scratch.join("action.json"),
        |p| {
            common::action::ActionFile::load(p, 14)
                .map(|_| ())
                .map_err(err)
        },
    ));

    // SGIM-TL datasets: as files (container mutations), and as valid containers of mutated
    // records (the records' JSON mutated, one message a line).
    let setup = Setup::load(&cfg.join("setups/simulation.toml")).unwrap();
    let seed_file = scratch.join("transfer-seed.mcap");
    runner::transfer::write(&seed_file, "simulation", setup.world(), &transfer_records()).unwrap();
    let transfer_seed = std::fs::read(&seed_file).unwrap();
    let transfer_layout = layout(&transfer_seed);
    let world = std::rc::Rc::new(setup);
    let w = world.clone();
    t.push(file_target(
        "SGIM-TL dataset MCAP",
        vec![transfer_seed],
        common::config::MAX_DATASET_BYTES,
        false,
        scratch.join("transfer.mcap"),
        move |p| {
            runner::transfer::read(p, "simulation", w.world())
                .map(|_| ())
                .map_err(err)
        },
    ));
    let path = scratch.join("transfer-records.mcap");
    let w = world.clone();
    t.push(Target {
        name: "SGIM-TL dataset records",
        seeds: vec![transfer_layout.messages.join(&b'\n')],
        limit: None,
        text: true,
        run: Box::new(move |b| {
            write_mcap(&path, &transfer_layout, b)?;
            runner::transfer::read(&path, "simulation", w.world())
                .map(|_| ())
                .map_err(err)
        }),
        oversize: None,
    });

    // Checkpoints: whole files mutated (most refused by their checksum; the seeds a fresh
    // checkpoint and version 3's fixture), and valid files of mutated payloads (the header made
    // again for each), decoded and, when accepted, resumed for one iteration, so that the
    // learner's own checks of what it restores are fuzzed too.
    let (ckpt, resume) = checkpoint_run(&cfg.join("setups/simulation.toml"), scratch);
    let v3 = std::fs::read(root().join("runner/tests/fixtures/checkpoint-v3.bin")).unwrap();
    t.push(Target {
        name: "checkpoint file",
        seeds: vec![ckpt.clone(), v3],
        limit: None,
        text: false,
        run: Box::new(|b| {
            runner::checkpoint::decode(Path::new("fuzz.bin"), b)
                .map(|_| ())
                .map_err(err)
        }),
        oversize: None,
    });
    t.push(Target {
        name: "checkpoint payload",
        seeds: vec![ckpt[runner::checkpoint::HEADER..].to_vec()],
        limit: None,
        text: false,
        run: Box::new(move |payload| {
            let file = runner::checkpoint::framed(payload);
            let c = runner::checkpoint::decode(Path::new("fuzz.bin"), &file).map_err(err)?;
            let (ctx, spec) = &*resume;
            runner::Run::new(ctx, spec)
                .resume(Some(c))
                .hook(&mut |_, _| false)
                .execute()
                .map(|_| ())
                .map_err(err)
        }),
        oversize: None,
    });

    // The broker's datasets, likewise.
    let store_dir = scratch.join("store");
    let mut store = broker::store::Store::open(&store_dir).unwrap();
    let records = match &wire::decode(&wire_seeds()[6]).unwrap() {
        Message::ProcedureRecords(r) => r.clone(),
        _ => unreachable!(),
    };
    store.append(records).unwrap();
    store.finish().unwrap();
    drop(store);
    let dataset_seed = std::fs::read(store_dir.join("right.mcap")).unwrap();
    let dataset_layout = layout(&dataset_seed);
    t.push(file_target(
        "broker dataset MCAP",
        vec![dataset_seed],
        common::config::MAX_DATASET_BYTES,
        false,
        scratch.join("right.mcap"),
        |p| broker::store::read_dataset(p).map(|_| ()).map_err(err),
    ));
    let path = scratch.join("records/right.mcap");
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    t.push(Target {
        name: "broker dataset records",
        seeds: vec![dataset_layout.messages.join(&b'\n')],
        limit: None,
        text: true,
        run: Box::new(move |b| {
            write_mcap(&path, &dataset_layout, b)?;
            broker::store::read_dataset(&path).map(|_| ()).map_err(err)
        }),
        oversize: None,
    });
    t
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let bench = args.iter().any(|a| a == "--bench");
    let value = |flag: &str| -> Vec<String> {
        args.windows(2)
            .filter(|w| w[0] == flag)
            .map(|w| w[1].clone())
            .collect()
    };
    let seconds: f64 = value("--seconds")
        .last()
        .cloned()
        .or_else(|| std::env::var("FUZZ_SECONDS").ok())
        .map(|s| s.parse().expect("--seconds N"))
        .unwrap_or(10.0);
    let seed: u64 = value("--seed")
        .last()
        .map(|s| s.parse().expect("--seed S"))
        .unwrap_or(1);
    let only = value("--only");
    let save = value("--save-panics").last().map(std::path::PathBuf::from);
    let (budget, min_cases) = if bench {
        (Duration::from_secs_f64(seconds), 0)
    } else {
        (Duration::ZERO, 20)
    };
    let scratch = std::env::temp_dir().join(format!("sgim-fuzz-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    std::fs::create_dir_all(&scratch).unwrap();
    // Made before panics are silenced, so that a failure to make a seed says what it was.
    let targets = targets(&scratch);
    // Panics are caught and counted; their messages would flood the output.
    fuzz::quiet_panics();
    let mut all: Vec<Figures> = Vec::new();
    for (i, mut t) in targets.into_iter().enumerate() {
        if !only.is_empty() && !only.iter().any(|o| t.name.contains(o.as_str())) {
            continue;
        }
        // Named first: an abort (out of memory) is not caught, and stops the job here.
        eprintln!("{}...", t.name);
        let f = fuzz::run(&mut t, budget, min_cases, seed.wrapping_add(i as u64));
        eprintln!(
            "{}: {} cases, {} refused, {} accepted, {} panics{}",
            f.name,
            f.cases,
            f.refused,
            f.accepted,
            f.panics,
            f.first_panic
                .as_ref()
                .map(|p| format!(" (first: {p})"))
                .unwrap_or_default()
        );
        if let (Some(dir), Some(input)) = (&save, &f.first_panic_input) {
            let file = dir.join(format!("{}.bin", f.name.replace(' ', "-")));
            std::fs::create_dir_all(dir).unwrap();
            std::fs::write(&file, input).unwrap();
            eprintln!(
                "{}: first panicking input saved to {}",
                f.name,
                file.display()
            );
        }
        all.push(f);
    }
    let _ = std::fs::remove_dir_all(&scratch);
    println!("{}", fuzz::table(&all));
    let bad: Vec<&Figures> = all
        .iter()
        .filter(|f| f.panics > 0 || f.seeds_refused > 0)
        .collect();
    for f in &bad {
        println!(
            "{}: {} panics, {} seeds refused{}",
            f.name,
            f.panics,
            f.seeds_refused,
            f.first_panic
                .as_ref()
                .map(|p| format!("; first panic: {p}"))
                .unwrap_or_default()
        );
    }
    if !bad.is_empty() {
        std::process::exit(1);
    }
}
