//! The fleet's figures on loopback, printed (a bench script, not criterion: each figure is a
//! distribution or a side-by-side ratio). The broker and the simulation setup's teachers run in
//! processes of their own, as `sgim fleet` runs them (this bench started again with
//! `SGIM_BENCH_ROLE`); the learner runs in this one; they talk over TCP on 127.0.0.1 (multicast
//! scouting off).
//!
//! `cargo bench -p broker --bench fleet` (about 5 minutes). Figures:
//! 1. a demonstration request through the broker: median, mean, p99, max over 5,000 back to back
//!    and over 1,000 one per 2 ms (a learner's rate: the threads asleep between requests); and
//!    straight to the teacher, for comparison, and the same path over plain TCP (the machine's
//!    floor: [`plain_tcp`]), interleaved with them; and the learner asking its teacher directly,
//!    with no router or broker: a peer session of the learner's dialing a teacher process in
//!    zenoh's peer mode (on ordinary links, and on the low-latency transport), and over plain TCP
//!    (two processes, two hops);
//! 2. the batch transfer of a 25,000-iteration dataset: records per second;
//! 3. a learner in the fleet against the same learner in one process, same seed, 25,000
//!    iterations (`SGIM_BENCH_ITERATIONS`), each run in a process started for it (as `sgim run`
//!    and `sgim agent` are), alternated over 5 rounds (`SGIM_BENCH_ROUNDS`), split
//!    into the fleet agent's waiting (less the one-process learner's time in its teachers) and
//!    the rest (the agent computing slower or faster: the machine's noise, mostly).
//!
//! `SGIM_BENCH_ZENOH_DIR=DIR` takes the zenoh files from DIR instead of configs/zenoh (to compare
//! transport settings), `SGIM_BENCH_ONLY_REQUESTS=1` stops after figure 1,
//! `SGIM_BENCH_ONLY_LEARNER=1` runs figure 3 alone, `SGIM_BENCH_TEACHER_LL=1` serves the teachers
//! on zenoh's low-latency transport (faster back to back, slower one per 2 ms: docs/fleet.md,
//! "Latency"), `SGIM_BENCH_PUBLISH_EVERY=N` has the fleet agent publish its records every N
//! iterations (100, as `sgim agent`). zenoh's runtimes are the fleet's
//! (`fleet::session::FLEET_RUNTIME`) unless `ZENOH_RUNTIME` says otherwise.

#[path = "fleet/plain_tcp.rs"]
mod plain_tcp;

use agents::Testbench;
use broker::{Broker, BrokerConfig};
use common::wire::{keys, DemoRequest, Message, TeacherList};
use common::{Setup, Space};
use fleet::agent::AgentSpec;
use fleet::dataset::{self, DatasetPublisher};
use fleet::remote_teacher::Timeouts;
use fleet::teacher_server::TeacherServer;
use fleet::Endpoints;
use rand::Rng;
use runner::{Run, RunContext, RunSpec};
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::Wait;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The zenoh configs' folder: configs/zenoh, or `SGIM_BENCH_ZENOH_DIR` (to compare transport
/// settings side by side without editing the shipped files).
fn zenoh_dir() -> PathBuf {
    std::env::var_os("SGIM_BENCH_ZENOH_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("configs/zenoh"))
}

fn open(file: &str, listen: Vec<String>, connect: Vec<String>) -> zenoh::Session {
    fleet::session::open(
        &zenoh_dir().join(file),
        &Endpoints {
            listen,
            connect,
            ..Default::default()
        },
    )
    .unwrap()
}

/// The setup every part of the bench runs, as `sgim fleet` runs configs/fleet/local.toml's
/// right arm: its file and the setup.
fn simulation() -> (PathBuf, Setup) {
    let path = root().join("configs/setups/simulation.toml");
    let setup = Setup::load(&path).unwrap();
    (path, setup)
}

/// No run.mcap: the bench measures learning, not recording.
const NO_RECORD: runner::RecordConfig = runner::RecordConfig {
    enabled: false,
    trace_every: 0,
    live: None,
};

/// A client session to `ep` on the low-latency transport, as `sgim agent` opens for its
/// demonstration requests.
fn open_low_latency(ep: &str) -> zenoh::Session {
    fleet::session::open_low_latency(
        &zenoh_dir().join("client.json5"),
        &Endpoints {
            connect: vec![ep.to_string()],
            ..Default::default()
        },
    )
    .unwrap()
}

/// A peer session (zenoh's peer-to-peer mode: no router) listening on `listen` and dialing
/// `connect`, both on 127.0.0.1 and nothing else (not the file's endpoints nor zenoh's default
/// peer listener on every interface), with client.json5's other settings, multicast and gossip
/// scouting off; on the low-latency transport if `low_latency` (as [`open_low_latency`]).
fn open_peer(listen: &[String], connect: &[String], low_latency: bool) -> zenoh::Session {
    let endpoints = |e: &[String]| {
        assert!(e.iter().all(|e| e.starts_with("tcp/127.0.0.1:")), "{e:?}");
        serde_json::to_string(e).unwrap()
    };
    let file = zenoh_dir().join("client.json5");
    let mut c = fleet::session::config(&file, &Endpoints::default()).unwrap();
    let mut set = vec![
        ("mode", "\"peer\"".to_string()),
        ("listen/endpoints", endpoints(listen)),
        ("connect/endpoints", endpoints(connect)),
        ("scouting/gossip/enabled", "false".into()),
    ];
    if low_latency {
        set.push(("transport/unicast/lowlatency", "true".into()));
        set.push(("transport/unicast/qos/enabled", "false".into()));
    }
    for (key, value) in set {
        c.insert_json5(key, &value).unwrap();
    }
    zenoh::open(c).wait().unwrap()
}

/// This thread's CPU time (seconds), from /proc/thread-self/schedstat: what tells a fleet
/// agent's extra time spent working from its time asleep on its requests. `None` off Linux.
fn thread_cpu() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    Some(s.split_whitespace().next()?.parse::<f64>().ok()? / 1e9)
}

/// A process of the fleet started by this bench; killed when dropped.
struct Role(std::process::Child);

impl Drop for Role {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts this bench again as the fleet's `role` (broker or teachers) on endpoint `ep`, and
/// waits for its readiness line.
fn spawn_role(role: &str, ep: &str, scratch: &Path) -> Role {
    let mut child = Command::new(std::env::current_exe().unwrap())
        .env("SGIM_BENCH_ROLE", role)
        .env("SGIM_BENCH_ENDPOINT", ep)
        .env("SGIM_BENCH_SCRATCH", scratch)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let mut line = String::new();
    let stdout = child.stdout.take().unwrap();
    let _ = std::io::BufReader::new(stdout).read_line(&mut line);
    let role_process = Role(child);
    assert_eq!(line.trim(), "ready", "the {role} process did not start");
    role_process
}

/// The child's side of [`spawn_role`]: serves until its stdin closes (the bench ended, or died).
fn serve(role: &str) {
    let ep = std::env::var("SGIM_BENCH_ENDPOINT").unwrap();
    let scratch = PathBuf::from(std::env::var_os("SGIM_BENCH_SCRATCH").unwrap());
    if let Some(kind) = role.strip_prefix("learner-") {
        let round = env_or("SGIM_BENCH_ROUND", 0);
        let r = learner_child(kind, round, &ep, &scratch);
        println!("{}", serde_json::to_string(&r).unwrap());
        return;
    }
    if let Some(tcp_role) = role.strip_prefix("tcp-") {
        // Serves until the bench kills it (or a peer hangs up).
        let r = match tcp_role {
            "broker" => plain_tcp::serve_broker(&ep),
            _ => {
                let (_, setup) = simulation();
                let teachers = teachers::build_teachers(&setup).unwrap();
                if tcp_role == "direct" {
                    plain_tcp::serve_teachers_direct(&ep, &setup.name, &teachers)
                } else {
                    plain_tcp::serve_teachers(&ep, &setup.name, &teachers)
                }
            }
        };
        match r {
            Err(e) if !plain_tcp::is_hang_up(&e) => eprintln!("plain TCP {tcp_role}: {e}"),
            _ => {}
        }
        return;
    }
    let session;
    let _serving: Box<dyn std::any::Any> = match role {
        "broker" => {
            session = open("router.json5", vec![ep], vec![]);
            Box::new(
                Broker::start(
                    &session,
                    BrokerConfig {
                        store: scratch.join("datasets"),
                        forward_timeout: Duration::from_millis(150),
                        info_timeout: Duration::from_secs(1),
                        info_tries: 6,
                        bench: Default::default(),
                    },
                )
                .unwrap(),
            )
        }
        "teachers" | "peer" | "peer-ll" => {
            let (_, setup) = simulation();
            let teachers = teachers::build_teachers(&setup).unwrap();
            session = match role {
                // No router: the learner's peer session dials this one.
                "peer" | "peer-ll" => open_peer(&[ep], &[], role == "peer-ll"),
                _ if std::env::var_os("SGIM_BENCH_TEACHER_LL").is_some() => open_low_latency(&ep),
                _ => open("client.json5", vec![], vec![ep]),
            };
            Box::new(TeacherServer::start(&session, &setup.name, &teachers).unwrap())
        }
        other => panic!("SGIM_BENCH_ROLE={other}: broker, teachers, peer or peer-ll"),
    };
    println!("ready");
    let mut line = String::new();
    while std::io::stdin().read_line(&mut line).is_ok_and(|n| n > 0) {
        line.clear();
    }
}

/// An in-process teacher that adds up the time its demonstrations take: the one-process
/// learner's share of what a fleet agent waits for (the teacher computes the same answers there).
struct Timed {
    inner: Arc<dyn common::teacher::Teacher>,
    nanos: Arc<std::sync::atomic::AtomicU64>,
}

impl common::teacher::Teacher for Timed {
    fn info(&self) -> &common::teacher::TeacherInfo {
        self.inner.info()
    }

    fn demonstrate(
        &self,
        space: Space,
        goal: &[f64],
    ) -> Result<common::teacher::Demo, common::teacher::TeacherError> {
        let t = Instant::now();
        let r = self.inner.demonstrate(space, goal);
        self.nanos.fetch_add(
            t.elapsed().as_nanos() as u64,
            std::sync::atomic::Ordering::Relaxed,
        );
        r
    }

    fn repertoire(&self) -> Vec<common::teacher::Demo> {
        self.inner.repertoire()
    }
}

/// One learner run of figure 3, as its process reports it.
#[derive(serde::Serialize, serde::Deserialize)]
struct LearnerRun {
    /// The run's wall time (summary.json's `wall_seconds`).
    wall: f64,
    /// Time waiting on demonstration requests (the fleet agent's), seconds.
    waiting: f64,
    requests: u64,
    max_us: u64,
    /// Time in the in-process teachers (the one-process learner's), seconds.
    teaching: f64,
    /// The learner thread's CPU time, fixture (teachers, testbench) included; 0 off Linux.
    cpu: f64,
    final_error: f64,
}

/// Runs `kind` (`one-process` or `fleet`) in a process of its own (this bench started again),
/// and returns what it reports.
fn learner_run(kind: &str, round: usize, ep: &str, scratch: &Path) -> LearnerRun {
    let out = Command::new(std::env::current_exe().unwrap())
        .env("SGIM_BENCH_ROLE", format!("learner-{kind}"))
        .env("SGIM_BENCH_ENDPOINT", ep)
        .env("SGIM_BENCH_SCRATCH", scratch)
        .env("SGIM_BENCH_ROUND", round.to_string())
        .stderr(Stdio::inherit())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "the {kind} learner failed: {stdout}");
    serde_json::from_str(stdout.lines().last().unwrap_or_default())
        .unwrap_or_else(|e| panic!("the {kind} learner's report: {e}: {stdout}"))
}

/// The child's side of [`learner_run`]: the one-process learner, or the fleet agent with the
/// broker at `ep`. Both build the same fixture (teachers and testbench), so that their CPU times
/// compare like with like.
fn learner_child(kind: &str, round: usize, ep: &str, scratch: &Path) -> LearnerRun {
    let iterations = env_or("SGIM_BENCH_ITERATIONS", 25_000);
    let (setup_path, setup) = simulation();
    let t0 = thread_cpu();
    let cpu = || t0.zip(thread_cpu()).map_or(0.0, |(a, b)| b - a);
    if kind == "fleet" {
        let session = open("client.json5", vec![], vec![ep.to_string()]);
        let requests = open_low_latency(ep);
        let agent = AgentSpec {
            name: format!("bench{round}"),
            setup: setup_path,
            algorithm: "SGIM-PB".into(),
            iterations,
            seed: 1,
            evaluate_every: iterations,
            execution_sample: 5,
            transfer_from: None,
            live_transfer: false,
            live_transfer_cost: None,
            extra_teachers: Vec::new(),
            publish_every: env_or("SGIM_BENCH_PUBLISH_EVERY", 100),
            timeouts: Timeouts::default(),
            dataset_batch: 2000,
            record: NO_RECORD,
            out: scratch.join(format!("agent{round}")),
        };
        let s =
            fleet::agent::run_agent(&session, &requests, &agent, &AtomicBool::new(false)).unwrap();
        let asked = &s["fleet"]["requests"];
        assert_eq!(asked["failed"], 0);
        return LearnerRun {
            wall: s["wall_seconds"].as_f64().unwrap(),
            waiting: asked["total_us"].as_f64().unwrap_or(0.0) / 1e6,
            requests: asked["requests"].as_u64().unwrap_or(0),
            max_us: asked["max_us"].as_u64().unwrap_or(0),
            teaching: 0.0,
            cpu: cpu(),
            final_error: s["final_error"]["all"].as_f64().unwrap(),
        };
    }
    let (ctx, in_teachers) = timed_context(&setup);
    // Through the entry point `sgim run` and the agent both take.
    let folder = scratch.join(format!("one{round}"));
    let spec = spec(iterations);
    let o = Run::new(&ctx, &spec)
        .record(&NO_RECORD)
        .into_folder(&folder)
        .execute()
        .unwrap()
        .output;
    LearnerRun {
        wall: o.wall_seconds,
        waiting: 0.0,
        requests: 0,
        max_us: 0,
        teaching: in_teachers.load(std::sync::atomic::Ordering::Relaxed) as f64 / 1e9,
        cpu: cpu(),
        final_error: o.evaluations.last().unwrap().1.all,
    }
}

/// A one-process run's context: the setup's teachers, each [`Timed`] into the counter returned,
/// and its testbench.
fn timed_context(setup: &Setup) -> (RunContext, Arc<std::sync::atomic::AtomicU64>) {
    let teachers = teachers::build_teachers(setup).unwrap();
    let testbench = Arc::new(Testbench::build(setup, &teachers).unwrap());
    let in_teachers = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let ctx = RunContext {
        driver: None,
        setup: setup.clone(),
        teachers: teachers
            .iter()
            .map(|t| {
                Arc::new(Timed {
                    inner: t.clone(),
                    nanos: in_teachers.clone(),
                }) as Arc<dyn common::teacher::Teacher>
            })
            .collect(),
        testbench,
    };
    (ctx, in_teachers)
}

/// The SGIM-PB run of figures 2 and 3: seed 1, evaluated at its end only.
fn spec(iterations: usize) -> RunSpec {
    RunSpec {
        algorithm: agents::AlgorithmConfig::shipped("SGIM-PB").unwrap(),
        run: 0,
        iterations,
        seed: 1,
        evaluate_every: iterations,
        evaluate_at: Vec::new(),
        execution_sample: 5,
    }
}

/// How figure 1 sends a request.
enum Way {
    /// To the broker's demo key, as a learner asks.
    Broker,
    /// To the teacher's demo key (through the router, not the broker's routing).
    Teacher,
    /// The same path over plain TCP ([`plain_tcp`]).
    PlainTcp,
    /// To the teacher's demo key on a teacher process of its own that the learner's peer session
    /// dials: zenoh's peer-to-peer mode, no router, no broker (on the low-latency transport,
    /// both sides, if `true`).
    Peer(bool),
    /// Straight to a teacher process over plain TCP ([`plain_tcp::serve_teachers_direct`]).
    DirectTcp,
}

/// A free TCP port on 127.0.0.1.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The number in environment variable `name`, or `default`.
fn env_or(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    fleet::session::use_fleet_runtime();
    if let Ok(role) = std::env::var("SGIM_BENCH_ROLE") {
        return serve(&role);
    }
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let scratch = std::env::temp_dir().join(format!("sgim-bench-fleet-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    let broker = spawn_role("broker", &ep, &scratch);
    let teacher_process = spawn_role("teachers", &ep, &scratch);
    let (_, setup) = simulation();
    let teachers = teachers::build_teachers(&setup).unwrap();
    let learner = open("client.json5", vec![], vec![ep.clone()]);
    // A learner's demonstration requests go on a low-latency session of their own, as
    // `sgim agent` opens it, and are polled for as a learner does.
    let requests = open_low_latency(&ep);
    let t = Instant::now();
    while fleet::launch::live_teachers(&learner)
        .unwrap_or_default()
        .len()
        < teachers.len()
    {
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "teachers not registered"
        );
        std::thread::sleep(Duration::from_millis(10));
    }

    // 1. Demonstration requests, both ways interleaved (one request each in turn, so that the
    // machine's load weighs on both alike).
    let mut rng = common::seeded_rng(7);
    let world = setup.world();
    let tcp_addr = format!("127.0.0.1:{}", free_port());
    let tcp_roles = [
        spawn_role("tcp-broker", &tcp_addr, &scratch),
        spawn_role("tcp-teachers", &tcp_addr, &scratch),
    ];
    let mut tcp = plain_tcp::Learner::connect(&tcp_addr).unwrap();
    // The learner asking its teacher directly: a teacher process in zenoh's peer mode listening
    // on a port of its own, dialed by a peer session of the learner's (one pair on ordinary
    // links, one on the low-latency transport), and the same over plain TCP.
    let peer_eps: [String; 2] = std::array::from_fn(|_| format!("tcp/127.0.0.1:{}", free_port()));
    let peer_roles = [
        spawn_role("peer", &peer_eps[0], &scratch),
        spawn_role("peer-ll", &peer_eps[1], &scratch),
    ];
    let peers = [
        open_peer(&[], &peer_eps[..1], false),
        open_peer(&[], &peer_eps[1..], true),
    ];
    let direct_addr = format!("127.0.0.1:{}", free_port());
    let direct_role = spawn_role("tcp-direct", &direct_addr, &scratch);
    let mut direct = plain_tcp::Learner::connect(&direct_addr).unwrap();
    // Each peer answers once the teachers' queryables have reached the learner's session.
    for peer in &peers {
        let key = keys::teacher_info(&format!("{}.ActionTeacher1", setup.name)).unwrap();
        let t = Instant::now();
        while fleet::exchange::ask(
            peer,
            &key,
            &Message::TeacherList(TeacherList { teachers: vec![] }),
            Duration::from_millis(200),
        )
        .is_err()
        {
            assert!(t.elapsed() < Duration::from_secs(10), "no peer teacher");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    let ways = [
        ("through the broker", Way::Broker),
        ("straight to the teacher", Way::Teacher),
        ("over plain TCP, same path", Way::PlainTcp),
        ("direct, zenoh peer to peer", Way::Peer(false)),
        ("direct, zenoh peer to peer, low-latency", Way::Peer(true)),
        ("direct, plain TCP", Way::DirectTcp),
    ];
    // Back to back (the threads stay awake), then as a learner asks: one request per 2 ms of
    // work in between (about an SGIM-PB learner's rate), so that each finds the threads asleep.
    let only_learner = std::env::var_os("SGIM_BENCH_ONLY_LEARNER").is_some();
    for (n, gap, how) in [
        (5500u64, Duration::ZERO, "back to back"),
        (1100, Duration::from_millis(2), "one per 2 ms"),
    ] {
        if only_learner {
            break;
        }
        let mut lat = vec![Vec::new(); ways.len()];
        for i in 0..n {
            let (name, space) = if i % 2 == 0 {
                ("ProceduralTeacher3", Space::Omega3)
            } else {
                ("ActionTeacher1", Space::Omega1)
            };
            let b = world.bounds(space);
            let goal: Vec<f64> = (0..space.dims())
                .map(|d| rng.random_range(b.low[d]..=b.high[d]))
                .collect();
            let fleet_name = format!("{}.{name}", setup.name);
            for (w, (_, way)) in ways.iter().enumerate() {
                let m = Message::DemoRequest(DemoRequest {
                    request_id: i,
                    learner: "bench".into(),
                    space,
                    goal: goal.clone(),
                    kind: None,
                    teacher: Some(fleet_name.clone()),
                });
                let busy = Instant::now();
                while busy.elapsed() < gap {
                    std::hint::spin_loop();
                }
                let t = Instant::now();
                let ask = |session: &zenoh::Session, key: &str| {
                    fleet::exchange::ask_polling(
                        session,
                        key,
                        &m,
                        Duration::from_millis(200),
                        fleet::remote_teacher::DEMO_SPIN,
                    )
                    .unwrap()
                };
                let r = match way {
                    Way::Broker => ask(&requests, &keys::broker_demo()),
                    Way::Teacher => ask(&requests, &keys::teacher_demo(&fleet_name).unwrap()),
                    Way::PlainTcp => tcp.ask(&m, fleet::remote_teacher::DEMO_SPIN).unwrap(),
                    Way::Peer(ll) => ask(
                        &peers[*ll as usize],
                        &keys::teacher_demo(&fleet_name).unwrap(),
                    ),
                    Way::DirectTcp => direct.ask(&m, fleet::remote_teacher::DEMO_SPIN).unwrap(),
                };
                let us = t.elapsed().as_secs_f64() * 1e6;
                assert!(matches!(r, Message::DemoReply(_)), "{r:?}");
                if i >= n / 11 {
                    lat[w].push(us); // the first eleventh warms up
                }
            }
        }
        for ((label, ..), lat) in ways.iter().zip(&mut lat) {
            lat.sort_by(f64::total_cmp);
            println!(
                "demo request {label}, {how}: n {} median {:.0} us, mean {:.0} us, \
                 p99 {:.0} us, max {:.0} us",
                lat.len(),
                percentile(lat, 0.5),
                lat.iter().sum::<f64>() / lat.len() as f64,
                percentile(lat, 0.99),
                lat[lat.len() - 1]
            );
        }
    }

    drop((tcp, tcp_roles, direct, direct_role, peers, peer_roles));
    if std::env::var_os("SGIM_BENCH_ONLY_REQUESTS").is_some() {
        return;
    }
    // 2. The batch transfer of a 25,000-iteration dataset.
    if !only_learner {
        batch_transfer(&timed_context(&setup).0, &spec(25_000), &learner);
    }
    // 3. The same learner in the fleet and in one process, alternated, each run in a process
    // of its own started for it (as `sgim run` and `sgim agent` are: a learner in a process
    // that ran others before it carries their heap).
    let iterations = env_or("SGIM_BENCH_ITERATIONS", 25_000);
    let mut single = Vec::new();
    let mut fleet = Vec::new();
    // Per round: the fleet agent's waiting less the one-process learner's time in its teachers,
    // over the one-process run (the part of the ratio that is not the machine's noise).
    let mut net = Vec::new();
    // And the rest of the difference: the fleet agent computing slower or faster (the noise).
    let mut rest = Vec::new();
    let rounds = env_or("SGIM_BENCH_ROUNDS", 5);
    for round in 0..rounds {
        // Every other round the fleet runs first: the order's own effect cancels out.
        let (one, agent) = if round % 2 == 0 {
            let a = learner_run("one-process", round, &ep, &scratch);
            (a, learner_run("fleet", round, &ep, &scratch))
        } else {
            let b = learner_run("fleet", round, &ep, &scratch);
            (learner_run("one-process", round, &ep, &scratch), b)
        };
        assert_eq!(
            agent.final_error, one.final_error,
            "the fleet agent learns what the one-process learner learns"
        );
        let (waiting, teaching) = (agent.waiting, one.teaching);
        single.push(one.wall);
        fleet.push(agent.wall);
        println!(
            "  round {round} ({} first): one process {:.3} s, fleet agent {:.3} s, of which {:.3} s \
             waiting on {} requests (mean {:.0} us, max {} us); the learner thread's CPU (with \
             the fixture) {:.3} s and {:.3} s",
            if round % 2 == 0 { "one process" } else { "fleet" },
            one.wall,
            agent.wall,
            waiting,
            agent.requests,
            waiting * 1e6 / agent.requests.max(1) as f64,
            agent.max_us,
            one.cpu,
            agent.cpu,
        );
        println!(
            "    the one-process learner spent {teaching:.3} s in its teachers: the fleet's waiting \
             costs {:.3} s more, {:.1} % of the one-process run",
            waiting - teaching,
            (waiting - teaching) / one.wall * 100.0
        );
        net.push((waiting - teaching) / one.wall);
        rest.push((agent.wall - waiting - one.wall + teaching) / one.wall);
    }
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let per_it = |v: &[f64]| median(v) / iterations as f64 * 1e6;
    // Each round's fleet run against the one-process run just before it: the pairs share the
    // machine's load of the moment.
    let paired: Vec<f64> = fleet.iter().zip(&single).map(|(f, s)| f / s).collect();
    println!(
        "SGIM-PB, {iterations} iterations, seed 1, {rounds} rounds alternated: one process {:.1} us/iteration, \
         fleet agent {:.1} us/iteration (medians): ratio {:.3}; paired ratios {:?}, median {:.3}",
        per_it(&single),
        per_it(&fleet),
        per_it(&fleet) / per_it(&single),
        paired.iter().map(|r| (r * 1000.0).round() / 1000.0).collect::<Vec<_>>(),
        median(&paired)
    );
    println!(
        "the fleet's waiting, less the one-process learner's time in its teachers: median {:.1} % \
         of the one-process run; the rest of the difference (computing): median {:+.1} %",
        median(&net) * 100.0,
        median(&rest) * 100.0
    );
    drop(teacher_process);
    drop(broker);
    let _ = std::fs::remove_dir_all(&scratch);
}

/// Figure 2: a 25,000-iteration learner's dataset published, stored, and fetched 5 times.
fn batch_transfer(ctx: &RunContext, spec: &RunSpec, learner: &zenoh::Session) {
    let setup = &ctx.setup;
    let world = setup.world();
    let out = Run::new(ctx, spec).execute().unwrap().output;
    let mut publisher = DatasetPublisher::new(learner, "right", &setup.name, "the bench").unwrap();
    let t = Instant::now();
    publisher.publish(&out.procedures).unwrap();
    let published = t.elapsed().as_secs_f64();
    let n = out.procedures.len();
    let t = Instant::now();
    // Stored: the broker acknowledges what it has synced to disk.
    while publisher.acked() < n {
        assert!(t.elapsed() < Duration::from_secs(30), "records not stored");
        std::thread::sleep(Duration::from_millis(1));
    }
    let stored = published + t.elapsed().as_secs_f64();
    let mut rates = Vec::new();
    for _ in 0..5 {
        let t = Instant::now();
        let got = dataset::fetch(learner, "right", 2000, Duration::from_secs(2)).unwrap();
        let s = t.elapsed().as_secs_f64();
        assert_eq!(got.len(), n);
        let transfer = fleet::agent::to_transfer("right", &got, world).unwrap();
        assert_eq!(transfer.len(), n);
        rates.push(n as f64 / s);
    }
    rates.sort_by(f64::total_cmp);
    println!(
        "batch transfer of a 25,000-iteration dataset ({n} procedure records): median {:.0} records/s \
         (min {:.0}); published and stored in {:.1} ms ({:.0} records/s)",
        rates[2],
        rates[0],
        stored * 1e3,
        n as f64 / stored
    );
}
