//! How the broker's cost grows with the fleet (issue 17, item 2): N learner agents, paced as
//! physical robots are (one episode every `--period-ms`), against one `sgim broker` and one
//! `sgim teacher` process (the real binaries, started for each N, on 127.0.0.1 with multicast
//! scouting off). Printed per N: the broker's CPU share and resident memory, demonstration
//! requests per second and their latency (p50, p99, max, from the agents' side), dataset
//! records stored per second (acknowledged by the broker, which acknowledges only what it has
//! fsynced), and the broker's memory and disk per stored record.
//!
//! `cargo bench --bench scale -- --agents 10,50,100,200 --period-ms 100` (about 3 minutes;
//! docs/fleet.md, "Scaling out", has the figures). `--publish-every 0` keeps the records until
//! the end (the store out of the run, to tell its cost from the requests'); `--fill-records`
//! sizes the separate measure of memory and disk per record.
//!
//! What an agent is here. 200 learner processes do not fit on 2 cores, and what the broker sees
//! of a learner is only its traffic; so each agent is a paced client that sends exactly what a
//! real agent sends, with the fleet crate's own client code: two zenoh sessions, as `sgim agent`
//! opens them (an ordinary one, and a low-latency one for its demonstration requests), a
//! `RemoteTeacher` per setup teacher (the requests, their checks, their timeouts) and a
//! `DatasetPublisher` (its records every `--publish-every` episodes, acknowledged and resent as
//! in `sgim agent`). What it sends is replayed from a real learner: before the first N the bench
//! runs the algorithm in this process for `--trace-iterations` iterations with the setup's
//! teachers, and notes at each iteration the demonstrations it asked (teacher, space, goal) and
//! the procedure records it made. Agent i replays that trace from its own place in it (agents do
//! not ask the same goals at the same moment) and cycles it when it reaches its end. Left out:
//! the learner's own computing, which costs the broker nothing, and its polling for an answer
//! (`--demo-spin-us`, 0 by default: 200 polling clients would take the cores the broker is
//! measured on).

use agents::{Learner, ProcedureRecord, Testbench};
use clap::Parser;
use common::teacher::{Demo, Teacher, TeacherError, TeacherInfo};
use common::{Setup, Space};
use fleet::dataset::DatasetPublisher;
use fleet::remote_teacher::{RemoteTeacher, RequestStats, Timeouts};
use fleet::Endpoints;
use runner::{Run, RunContext, RunSpec};
use std::io::{BufRead, BufReader};
use std::ops::Range;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

#[derive(Parser, Debug)]
#[command(about = "The broker against N paced learner agents (docs/fleet.md, \"Scaling out\")")]
struct Args {
    /// The fleet sizes measured, in turn, each against a broker and a teacher process of its own.
    #[arg(long, value_delimiter = ',', default_value = "10,50,100,200")]
    agents: Vec<usize>,
    /// One episode per agent every this many ms: a YuMi primitive takes about 1,000; a shorter
    /// period stresses the broker with the traffic of a larger fleet.
    #[arg(long, default_value_t = 100)]
    period_ms: u64,
    /// Seconds of episodes before the measured window (connections warmed, first publishes).
    #[arg(long, default_value_t = 5.0)]
    warmup_s: f64,
    /// The measured window, seconds.
    #[arg(long, default_value_t = 20.0)]
    seconds: f64,
    /// Each agent publishes its new records every this many episodes (`sgim agent
    /// --publish-every`); 0: only at the end (the dataset store out of the run).
    #[arg(long, default_value_t = 100)]
    publish_every: usize,
    /// The setup the agents learn in and the teacher process serves.
    #[arg(long, default_value = "configs/setups/simulation.toml")]
    setup: PathBuf,
    /// The algorithm whose traffic is replayed.
    #[arg(long, default_value = "SGIM-PB")]
    algorithm: String,
    /// Iterations of the learner run whose requests and records the agents replay.
    #[arg(long, default_value_t = 5000)]
    trace_iterations: usize,
    /// Its seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// An agent's demonstration timeout (`sgim agent --demo-timeout-ms`).
    #[arg(long, default_value_t = 200)]
    demo_timeout_ms: u64,
    /// How long an agent polls for an answer before it sleeps on it (`sgim agent
    /// --demo-spin-us`; 0 here: see the file's documentation).
    #[arg(long, default_value_t = 0)]
    demo_spin_us: u64,
    /// How long an agent waits at the end for the broker to acknowledge its last records (s).
    #[arg(long, default_value_t = 10.0)]
    finish_s: f64,
    /// Records one publisher stores into a broker of its own at the end, as fast as the broker
    /// acknowledges them: the broker's memory and disk per stored record, and its store's pace,
    /// apart from the fleet's traffic (0: not measured).
    #[arg(long, default_value_t = 100_000)]
    fill_records: usize,
    /// The fill's batches, records (an agent's batch holds one publishing period's records;
    /// the publisher sends at most 1,000 a frame).
    #[arg(long, default_value_t = 1000)]
    fill_batch: usize,
    /// Keeps each N's broker folder (datasets, summary.json) and logs under this folder;
    /// otherwise they go to a temporary folder, removed at the end.
    #[arg(long)]
    keep: Option<PathBuf>,
    /// Passed by `cargo bench`; ignored.
    #[arg(long, hide = true)]
    bench: bool,
}

impl Args {
    /// Episodes an agent does in a run (warm-up and window).
    fn run_episodes(&self) -> usize {
        ((self.warmup_s + self.seconds) * 1e3 / self.period_ms.max(1) as f64).ceil() as usize + 1
    }
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A client session of the shipped configuration, connected to the broker's router at `ep`.
fn client(ep: &str) -> zenoh::Session {
    fleet::session::open(
        &root().join("configs/zenoh/client.json5"),
        &Endpoints {
            connect: vec![ep.to_string()],
            ..Default::default()
        },
    )
    .unwrap_or_else(|e| panic!("a client session to {ep}: {e}"))
}

fn in_root(p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        root().join(p)
    }
}

/// No run.mcap for the trace's run.
const NO_RECORD: runner::RecordConfig = runner::RecordConfig {
    enabled: false,
    trace_every: 0,
    live: None,
};

/// What one iteration of the traced learner sent the fleet's way.
struct TraceEpisode {
    /// The demonstrations it asked: (index of the teacher in the setup's list, space, goal).
    demos: Vec<(usize, Space, Vec<f64>)>,
    /// The procedure records it made (indices into [`Trace::records`]).
    records: Range<usize>,
}

/// A real learner's run, iteration by iteration, as the agents replay it.
struct Trace {
    episodes: Vec<TraceEpisode>,
    records: Vec<ProcedureRecord>,
    /// The setup's teachers, in the order of [`TraceEpisode::demos`]' indices.
    teachers: Vec<TeacherInfo>,
}

/// A demonstration the traced learner asked: (its episode, the teacher's index, space, goal).
type Asked = (usize, usize, Space, Vec<f64>);

/// A teacher of the traced run that notes every demonstration asked of it, with the iteration.
struct Noting {
    inner: Arc<dyn Teacher>,
    index: usize,
    /// Iterations done so far (the hook's count): the request belongs to the next one.
    done: Arc<AtomicUsize>,
    asked: Arc<Mutex<Vec<Asked>>>,
}

impl Teacher for Noting {
    fn info(&self) -> &TeacherInfo {
        self.inner.info()
    }

    fn demonstrate(&self, space: Space, goal: &[f64]) -> Result<Demo, TeacherError> {
        // A request outside the teacher's domains is refused before anything is sent, by the
        // remote teacher as here: it is no traffic.
        if common::teacher::check_request(self.inner.info(), space, goal).is_ok() {
            let episode = self.done.load(Ordering::Relaxed);
            let mut asked = self.asked.lock().unwrap();
            asked.push((episode, self.index, space, goal.to_vec()));
        }
        self.inner.demonstrate(space, goal)
    }

    fn repertoire(&self) -> Vec<Demo> {
        self.inner.repertoire()
    }
}

/// Runs the learner once in this process and notes what it would have sent.
fn trace(setup: &Setup, a: &Args) -> Trace {
    let local = teachers::build_teachers(setup).unwrap();
    let testbench = Arc::new(Testbench::build(setup, &local).unwrap());
    let done = Arc::new(AtomicUsize::new(0));
    let asked = Arc::new(Mutex::new(Vec::new()));
    let ctx = RunContext {
        driver: None,
        setup: setup.clone(),
        teachers: local
            .iter()
            .enumerate()
            .map(|(index, t)| {
                Arc::new(Noting {
                    inner: t.clone(),
                    index,
                    done: done.clone(),
                    asked: asked.clone(),
                }) as Arc<dyn Teacher>
            })
            .collect(),
        testbench,
    };
    let n = a.trace_iterations.max(1);
    let spec = RunSpec {
        algorithm: runner::algorithm_file::resolve(&a.algorithm).unwrap(),
        run: 0,
        iterations: n,
        seed: a.seed,
        evaluate_every: n,
        evaluate_at: Vec::new(),
        execution_sample: 5,
    };
    // Records made by the end of each iteration.
    let mut made = Vec::with_capacity(n);
    let mut hook = |l: &Learner, it: usize| {
        done.store(it, Ordering::Relaxed);
        made.push(l.memory().procedures().len());
        true
    };
    let out = Run::new(&ctx, &spec)
        .record(&NO_RECORD)
        .hook(&mut hook)
        .execute()
        .unwrap()
        .output;
    let mut episodes: Vec<TraceEpisode> = (0..made.len())
        .map(|e| TraceEpisode {
            demos: Vec::new(),
            records: if e == 0 { 0 } else { made[e - 1] }..made[e],
        })
        .collect();
    for (e, t, s, g) in asked.lock().unwrap().drain(..) {
        if let Some(ep) = episodes.get_mut(e) {
            ep.demos.push((t, s, g));
        }
    }
    Trace {
        episodes,
        records: out.procedures,
        teachers: local.iter().map(|t| t.info().clone()).collect(),
    }
}

/// A started `sgim` process, killed if still running when dropped.
struct Proc {
    name: String,
    child: Child,
}

impl Proc {
    /// Starts `sgim ARGS`, stderr into `log`, and waits for its `{"ready": ...}` line.
    fn start(name: &str, args: &[&str], log: &Path) -> Proc {
        let mut command = Command::new(env!("CARGO_BIN_EXE_sgim"));
        // SAFETY: prctl(2) only, between fork and exec: if the bench dies (killed, out of
        // memory) its processes get SIGTERM instead of serving on as orphans.
        unsafe {
            command.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let mut child = command
            .args(args)
            .current_dir(root())
            .env("RUST_LOG", "warn,zenoh=error")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name}: {e}"));
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = mpsc::channel();
        // Read to its end, so that the process never blocks on a full pipe.
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if line.contains("\"ready\"") {
                    let _ = tx.send(line);
                }
            }
        });
        let p = Proc {
            name: name.to_string(),
            child,
        };
        if rx.recv_timeout(Duration::from_secs(60)).is_err() {
            panic!(
                "{name} did not say it was ready (its log: {})",
                log.display()
            );
        }
        p
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    /// SIGTERM, then waits for it to finish its files (at most `limit`; killed after).
    fn stop(mut self, limit: Duration) -> bool {
        // SAFETY: a plain kill(2) of our own child's pid.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        let t = Instant::now();
        while t.elapsed() < limit {
            if let Ok(Some(s)) = self.child.try_wait() {
                return s.success();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        eprintln!("{} did not stop within {limit:?}: killed", self.name);
        false
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A process's CPU time (user + system, all its threads), seconds, from /proc/PID/stat.
fn cpu_seconds(pid: &str) -> f64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let after = s.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<f64> = after
        .split_whitespace()
        .map(|x| x.parse().unwrap_or(0.0))
        .collect();
    // Fields 14 and 15 of the line (utime, stime); the first after ')' is field 3.
    let ticks = f.get(11).unwrap_or(&0.0) + f.get(12).unwrap_or(&0.0);
    // SAFETY: sysconf reads a constant.
    ticks / unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64
}

/// A process's resident memory (VmRSS), bytes.
fn rss_bytes(pid: &str) -> f64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(0.0, |kb| kb * 1024.0)
}

/// The machine's CPU time, busy and in all, over every core (/proc/stat), seconds of ticks.
fn machine_ticks() -> (f64, f64) {
    let s = std::fs::read_to_string("/proc/stat").unwrap_or_default();
    let f: Vec<f64> = s
        .lines()
        .next()
        .unwrap_or_default()
        .split_whitespace()
        .skip(1)
        .map(|x| x.parse().unwrap_or(0.0))
        .collect();
    let total: f64 = f.iter().take(8).sum();
    let idle = f.get(3).unwrap_or(&0.0) + f.get(4).unwrap_or(&0.0);
    (total - idle, total)
}

/// A TCP port free on 127.0.0.1 now, below the kernel's ephemeral range (where zenoh's
/// outgoing connections take theirs), searched from a place of this process's own.
fn free_port() -> u16 {
    let first_ephemeral = std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<u16>().ok())
        .unwrap_or(32768);
    let (low, span) = (10000u32, u32::from(first_ephemeral.max(10001)) - 10000);
    let start = std::process::id().wrapping_mul(7919) % span;
    (0..span)
        .map(|i| (low + (start + i) % span) as u16)
        .find(|p| std::net::TcpListener::bind(("127.0.0.1", *p)).is_ok())
        .expect("a free port on 127.0.0.1")
}

/// One paced agent: what `sgim agent` opens and sends, without its learner.
struct Agent {
    name: String,
    /// Kept open for the agent's whole life, as `sgim agent` keeps them.
    _sessions: (zenoh::Session, zenoh::Session),
    teachers: Vec<RemoteTeacher>,
    stats: Arc<RequestStats>,
    publisher: Arc<Mutex<DatasetPublisher>>,
    records: Vec<ProcedureRecord>,
    /// Where in the trace it starts, and where in its publishing period.
    offset: usize,
    publish_phase: usize,
}

/// When an agent's episodes happen: every agent shares it; agent i is `phase` into each period.
#[derive(Clone, Copy)]
struct Clock {
    start: Instant,
    period: Duration,
    window: (Instant, Instant),
}

/// How long an agent holds its publisher at a time while it waits for its last
/// acknowledgements.
const FINISH_TURN: Duration = Duration::from_millis(20);

/// What an agent saw in the measured window, and after.
#[derive(Default)]
struct Seen {
    latencies_us: Vec<f64>,
    failed: u64,
    episodes: u64,
    /// Episodes that began more than a period after their time (the agent fell behind).
    late: u64,
    max_late: Duration,
    made: usize,
    acked: usize,
    /// Resends before the end, and in all (at the end every agent finishes at once: more
    /// batches wait for their fsync together than at any moment of the run).
    resends_in_run: usize,
    resends: usize,
}

impl Agent {
    fn open(i: usize, n: usize, ep: &str, setup: &Setup, trace: &Trace, a: &Args) -> Agent {
        let name = format!("scale{i}");
        let endpoints = Endpoints {
            connect: vec![ep.to_string()],
            ..Default::default()
        };
        let client = root().join("configs/zenoh/client.json5");
        let fail = |e| panic!("agent {i} of {n}: its sessions: {e}");
        let session = fleet::session::open(&client, &endpoints).unwrap_or_else(fail);
        let requests = fleet::session::open_low_latency(&client, &endpoints).unwrap_or_else(fail);
        let stats = Arc::new(RequestStats::default());
        let timeouts = Timeouts {
            demo: Duration::from_millis(a.demo_timeout_ms),
            demo_spin: Duration::from_micros(a.demo_spin_us),
            ..Timeouts::default()
        };
        let teachers = trace
            .teachers
            .iter()
            .map(|info| {
                RemoteTeacher::new(
                    info.clone(),
                    fleet::teacher_server::fleet_name(&setup.name, &info.name),
                    session.clone(),
                    requests.clone(),
                    &name,
                    setup.world(),
                    timeouts,
                    stats.clone(),
                )
            })
            .collect();
        let run = format!(
            "learner {name} setup {} algorithm {} (replayed by the scale bench)",
            setup.name, a.algorithm
        );
        let publisher = DatasetPublisher::new(&session, &name, &setup.name, &run).unwrap();
        Agent {
            name,
            _sessions: (session, requests),
            teachers,
            stats,
            publisher: Arc::new(Mutex::new(publisher)),
            records: Vec::new(),
            offset: i * trace.episodes.len() / n,
            publish_phase: i * a.publish_every / n,
        }
    }

    /// Its episodes, one per period from its phase, until the window ends; then its last
    /// records, acknowledged within `finish`.
    fn drive(
        &mut self,
        trace: &Trace,
        clock: Clock,
        phase: Duration,
        window_sampled: &std::sync::Barrier,
        a: &Args,
    ) -> Seen {
        let mut seen = Seen::default();
        // 0: records only at the end (the store out of the run).
        let every = match a.publish_every {
            0 => usize::MAX,
            e => e,
        };
        // As if it had been learning before: the records of the episodes since its last
        // publish (`publish_phase` of them) are waiting for its first, so that every publish
        // carries `every` episodes' records from the first on (the stored rate is the steady
        // one without a warm-up of `every` periods).
        let l = trace.episodes.len();
        // Not when its first publish falls after the run (a publishing period longer than the
        // run): those records would only be held, and a period of millions, held, is out of
        // memory.
        let first_publish = every.saturating_sub(self.publish_phase + 1);
        let held = if first_publish < a.run_episodes() {
            self.publish_phase
        } else {
            0
        };
        for k in (1..=held).rev() {
            let before = &trace.episodes[(self.offset + l - k % l) % l];
            self.records
                .extend_from_slice(&trace.records[before.records.clone()]);
        }
        for e in 0.. {
            let due = clock.start + phase + clock.period * e as u32;
            if due >= clock.window.1 {
                break;
            }
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
            let late = Instant::now().saturating_duration_since(due);
            let measured = due >= clock.window.0;
            let step = &trace.episodes[(self.offset + e) % trace.episodes.len()];
            for (t, space, goal) in &step.demos {
                let before = self.stats.snapshot().requests;
                let t0 = Instant::now();
                let r = self.teachers[*t].demonstrate(*space, goal);
                // Only what went on the network (the trace holds nothing else, but a request the
                // remote teacher refuses locally would not be traffic).
                if measured && self.stats.snapshot().requests > before {
                    seen.latencies_us.push(t0.elapsed().as_secs_f64() * 1e6);
                    seen.failed += u64::from(r.is_err());
                }
            }
            self.records
                .extend_from_slice(&trace.records[step.records.clone()]);
            if (e + self.publish_phase + 1).is_multiple_of(every) {
                let mut p = self.publisher.lock().unwrap();
                if let Err(err) = p.publish(&self.records) {
                    eprintln!("{}: publishing: {err}", self.name);
                }
            }
            if measured {
                seen.episodes += 1;
                seen.late += u64::from(late > clock.period);
                seen.max_late = seen.max_late.max(late);
            }
        }
        // Its last records wait until the bench has sampled the window's end: they are stored
        // after it.
        seen.resends_in_run = self.publisher.lock().unwrap().resends();
        window_sampled.wait();
        // Finished in short turns, so that the bench's sampling of the acknowledgements (which
        // locks the publisher) is never held up for long.
        let end = Instant::now() + Duration::from_secs_f64(a.finish_s);
        loop {
            let mut p = self.publisher.lock().unwrap();
            seen.acked = p
                .finish(&self.records, FINISH_TURN)
                .unwrap_or_else(|e| panic!("{}: {e}", self.name));
            seen.resends = p.resends();
            if seen.acked >= self.records.len() || Instant::now() > end {
                break;
            }
        }
        seen.made = self.records.len();
        seen
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// One N's figures.
struct Row {
    n: usize,
    connect_s: f64,
    episodes_per_s: f64,
    requests_per_s: f64,
    failed: u64,
    p50_us: f64,
    p99_us: f64,
    max_us: f64,
    records_per_s: f64,
    broker_cpu: f64,
    teacher_cpu: f64,
    agents_cpu: f64,
    machine_busy: f64,
    rss_idle: f64,
    rss_connected: f64,
    rss_end: f64,
    /// The broker's resident memory's growth over the window, bytes.
    rss_growth: f64,
    disk_per_record: f64,
    stored: usize,
    late: u64,
    max_late_ms: f64,
    resends: usize,
    resends_in_run: usize,
    /// Failed requests by why, over the whole run (warm-up and end included).
    failures: std::collections::BTreeMap<String, u64>,
}

fn measure(n: usize, setup: &Setup, trace: &Trace, a: &Args, scratch: &Path) -> Row {
    let dir = scratch.join(format!("n{n}"));
    std::fs::create_dir_all(&dir).unwrap();
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let out = dir.join("broker");
    let broker = Proc::start(
        "sgim broker",
        &["broker", "--listen", &ep, "--out", out.to_str().unwrap()],
        &dir.join("broker.log"),
    );
    let bpid = broker.pid().to_string();
    let rss_idle = rss_bytes(&bpid);
    let setup_file = in_root(&a.setup);
    let teacher = Proc::start(
        "sgim teacher",
        &[
            "teacher",
            "--setup",
            setup_file.to_str().unwrap(),
            "--connect",
            &ep,
            "--summary",
            dir.join("teacher.json").to_str().unwrap(),
        ],
        &dir.join("teacher.log"),
    );
    let tpid = teacher.pid().to_string();
    // The broker routes to the teachers once each has announced itself.
    let probe = client(&ep);
    let t = Instant::now();
    while fleet::launch::live_teachers(&probe)
        .unwrap_or_default()
        .len()
        < trace.teachers.len()
    {
        assert!(t.elapsed() < Duration::from_secs(30), "teachers not routed");
        std::thread::sleep(Duration::from_millis(20));
    }
    drop(probe);

    let t = Instant::now();
    let mut agents: Vec<Agent> = (0..n)
        .map(|i| Agent::open(i, n, &ep, setup, trace, a))
        .collect();
    let connect_s = t.elapsed().as_secs_f64();
    let rss_connected = rss_bytes(&bpid);

    let period = Duration::from_millis(a.period_ms.max(1));
    let start = Instant::now() + Duration::from_millis(200);
    let from = start + Duration::from_secs_f64(a.warmup_s);
    let clock = Clock {
        start,
        period,
        window: (from, from + Duration::from_secs_f64(a.seconds)),
    };
    let publishers: Vec<_> = agents.iter().map(|g| g.publisher.clone()).collect();
    let acked = || -> usize { publishers.iter().map(|p| p.lock().unwrap().acked()).sum() };
    let me = std::process::id().to_string();
    let sample = || {
        (
            Instant::now(),
            cpu_seconds(&bpid),
            cpu_seconds(&tpid),
            cpu_seconds(&me),
            machine_ticks(),
            rss_bytes(&bpid),
            acked(),
        )
    };
    let window_sampled = std::sync::Barrier::new(n + 1);
    let (seen, s0, s1) = std::thread::scope(|scope| {
        let handles: Vec<_> = agents
            .iter_mut()
            .enumerate()
            .map(|(i, g)| {
                let phase = period * i as u32 / n as u32;
                let window_sampled = &window_sampled;
                scope.spawn(move || g.drive(trace, clock, phase, window_sampled, a))
            })
            .collect();
        std::thread::sleep(clock.window.0.saturating_duration_since(Instant::now()));
        let s0 = sample();
        std::thread::sleep(clock.window.1.saturating_duration_since(Instant::now()));
        let s1 = sample();
        window_sampled.wait();
        let seen: Vec<Seen> = handles.into_iter().map(|h| h.join().unwrap()).collect();
        (seen, s0, s1)
    });
    let wall = s1.0.duration_since(s0.0).as_secs_f64();
    let made: usize = seen.iter().map(|s| s.made).sum();
    let all_acked: usize = seen.iter().map(|s| s.acked).sum();
    let asked: u64 = agents.iter().map(|g| g.stats.snapshot().requests).sum();
    let mut failures = std::collections::BTreeMap::<String, u64>::new();
    for g in &agents {
        for (why, k) in g.stats.snapshot().failures {
            *failures.entry(why).or_default() += k;
        }
    }
    drop(agents);
    let stopped = broker.stop(Duration::from_secs(30));
    let _ = teacher.stop(Duration::from_secs(10));
    let summary: serde_json::Value = std::fs::read_to_string(out.join("summary.json"))
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or_default();
    let stored: usize = summary["datasets"].as_object().map_or(0, |d| {
        d.values()
            .filter_map(|v| v["records"].as_u64())
            .sum::<u64>() as usize
    });
    let disk: u64 = std::fs::read_dir(out.join("datasets"))
        .map(|d| {
            d.filter_map(|e| e.ok()?.metadata().ok())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0);
    assert!(stopped, "the broker did not stop cleanly");
    assert_eq!(
        all_acked, made,
        "every record made was acknowledged by the broker"
    );
    assert_eq!(
        stored, made,
        "the broker's summary counts every record made"
    );
    if summary["demo_requests"].as_u64() != Some(asked) {
        eprintln!(
            "N {n}: the agents sent {asked} requests, the broker counted {}",
            summary["demo_requests"]
        );
    }
    let mut lat: Vec<f64> = seen.iter().flat_map(|s| s.latencies_us.clone()).collect();
    lat.sort_by(f64::total_cmp);
    let (busy, total) = ((s1.4).0 - (s0.4).0, (s1.4).1 - (s0.4).1);
    let window_records = s1.6 - s0.6;
    Row {
        n,
        connect_s,
        episodes_per_s: seen.iter().map(|s| s.episodes).sum::<u64>() as f64 / wall,
        requests_per_s: lat.len() as f64 / wall,
        failed: seen.iter().map(|s| s.failed).sum(),
        p50_us: percentile(&lat, 0.5),
        p99_us: percentile(&lat, 0.99),
        max_us: lat.last().copied().unwrap_or(f64::NAN),
        records_per_s: window_records as f64 / wall,
        broker_cpu: (s1.1 - s0.1) / wall,
        teacher_cpu: (s1.2 - s0.2) / wall,
        agents_cpu: (s1.3 - s0.3) / wall,
        machine_busy: if total > 0.0 { busy / total } else { f64::NAN },
        rss_idle,
        rss_connected,
        rss_end: s1.5,
        rss_growth: s1.5 - s0.5,
        disk_per_record: disk as f64 / stored.max(1) as f64,
        stored,
        late: seen.iter().map(|s| s.late).sum(),
        max_late_ms: seen
            .iter()
            .map(|s| s.max_late.as_secs_f64() * 1e3)
            .fold(0.0, f64::max),
        resends: seen.iter().map(|s| s.resends).sum(),
        resends_in_run: seen.iter().map(|s| s.resends_in_run).sum(),
        failures,
    }
}

/// The fill (`--fill-records`): the broker's resident memory and disk per stored record, and its
/// store's pace with one publisher.
fn fill(setup: &Setup, trace: &Trace, a: &Args, scratch: &Path) {
    let dir = scratch.join("fill");
    std::fs::create_dir_all(&dir).unwrap();
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let out = dir.join("broker");
    let broker = Proc::start(
        "sgim broker",
        &["broker", "--listen", &ep, "--out", out.to_str().unwrap()],
        &dir.join("broker.log"),
    );
    let bpid = broker.pid().to_string();
    let session = client(&ep);
    let records: Vec<ProcedureRecord> = trace
        .records
        .iter()
        .cycle()
        .take(a.fill_records)
        .cloned()
        .collect();
    let mut p =
        DatasetPublisher::new(&session, "fill", &setup.name, "the scale bench's fill").unwrap();
    let (rss0, cpu0) = (rss_bytes(&bpid), cpu_seconds(&bpid));
    let t = Instant::now();
    let batch = a.fill_batch.max(1);
    for end in (batch..records.len()).step_by(batch) {
        p.publish(&records[..end]).unwrap();
    }
    let acked = p
        .finish(&records, Duration::from_secs_f64(a.finish_s))
        .unwrap();
    let s = t.elapsed().as_secs_f64();
    let (rss1, cpu1) = (rss_bytes(&bpid), cpu_seconds(&bpid));
    let resends = p.resends();
    drop(p);
    drop(session);
    assert!(
        broker.stop(Duration::from_secs(30)),
        "the broker did not stop cleanly"
    );
    let disk: u64 = std::fs::read_dir(out.join("datasets"))
        .map(|d| {
            d.filter_map(|e| e.ok()?.metadata().ok())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0);
    println!(
        "fill: {acked} of {} records stored in {s:.2} s ({:.0} records/s, batches of {}, each \
         fsynced; broker CPU {:.2} s; {} resends); broker resident {:.1} -> {:.1} MB: {:.0} bytes per \
         record; on disk {:.0} bytes per record",
        records.len(),
        acked as f64 / s,
        batch.min(fleet::dataset::PUBLISH_BATCH),
        cpu1 - cpu0,
        resends,
        rss0 / 1e6,
        rss1 / 1e6,
        (rss1 - rss0) / acked.max(1) as f64,
        disk as f64 / acked.max(1) as f64
    );
}

fn main() {
    let a = Args::parse();
    fleet::session::use_fleet_runtime();
    let setup = Setup::load(&in_root(&a.setup)).unwrap();
    let t = Instant::now();
    let trace = trace(&setup, &a);
    let demos: usize = trace.episodes.iter().map(|e| e.demos.len()).sum();
    println!(
        "trace: {} {} iterations (seed {}) in {:.1} s: {demos} demonstration requests (one per \
         {:.1} episodes), {} procedure records ({:.2} per episode)",
        a.algorithm,
        trace.episodes.len(),
        a.seed,
        t.elapsed().as_secs_f64(),
        trace.episodes.len() as f64 / demos.max(1) as f64,
        trace.records.len(),
        trace.records.len() as f64 / trace.episodes.len().max(1) as f64
    );
    println!(
        "one episode per agent every {} ms, records published every {} episodes; {} s warm-up, \
         {} s measured; machine: {} cores, load average {}",
        a.period_ms,
        a.publish_every,
        a.warmup_s,
        a.seconds,
        // SAFETY: sysconf reads a constant. (Not available_parallelism: the bench may run
        // under taskset, and the figure is the machine's.)
        unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) },
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" ")
    );
    let scratch = a.keep.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("sgim-bench-scale-{}", std::process::id()))
    });
    let mut rows = Vec::new();
    for &n in &a.agents {
        let r = measure(n.max(1), &setup, &trace, &a, &scratch);
        println!(
            "N {}: {:.0} episodes/s, {:.0} requests/s (p50 {:.0} us, p99 {:.0} us, max {:.0} us, {} failed), \
             {:.0} records/s stored; broker {:.1} % of a core, {:.1} MB resident ({:.1} idle, \
             {:.1} with the agents connected); teacher {:.1} %, agents {:.1} %, machine {:.0} % \
             busy; {} late episodes (max {:.0} ms late), {} resends during the run and {} at \
             the end; broker resident +{:.1} MB over the window; connected in {:.1} s; \
             failures {:?}",
            r.n,
            r.episodes_per_s,
            r.requests_per_s,
            r.p50_us,
            r.p99_us,
            r.max_us,
            r.failed,
            r.records_per_s,
            r.broker_cpu * 100.0,
            r.rss_end / 1e6,
            r.rss_idle / 1e6,
            r.rss_connected / 1e6,
            r.teacher_cpu * 100.0,
            r.agents_cpu * 100.0,
            r.machine_busy * 100.0,
            r.late,
            r.max_late_ms,
            r.resends_in_run,
            r.resends - r.resends_in_run,
            r.rss_growth / 1e6,
            r.connect_s,
            r.failures
        );
        rows.push(r);
    }
    println!();
    println!(
        "| N | requests/s | p50 us | p99 us | max us | failed | records/s stored | broker CPU % \
         of a core | broker RSS MB (idle / connected / end) | RSS per agent kB | disk per record B \
         | teacher CPU % | agents' CPU % | machine busy % | late episodes |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {} | {:.0} | {:.0} | {:.0} | {:.0} | {} | {:.0} | {:.1} | {:.1} / {:.1} / {:.1} | \
             {:.0} | {:.0} | {:.1} | {:.1} | {:.0} | {} |",
            r.n,
            r.requests_per_s,
            r.p50_us,
            r.p99_us,
            r.max_us,
            r.failed,
            r.records_per_s,
            r.broker_cpu * 100.0,
            r.rss_idle / 1e6,
            r.rss_connected / 1e6,
            r.rss_end / 1e6,
            (r.rss_connected - r.rss_idle) / r.n as f64 / 1e3,
            r.disk_per_record,
            r.teacher_cpu * 100.0,
            r.agents_cpu * 100.0,
            r.machine_busy * 100.0,
            r.late
        );
    }
    let stored: usize = rows.iter().map(|r| r.stored).sum();
    println!("{stored} records stored in all");
    if a.fill_records > 0 {
        fill(&setup, &trace, &a, &scratch);
    }
    if a.keep.is_none() {
        let _ = std::fs::remove_dir_all(&scratch);
    }
}
