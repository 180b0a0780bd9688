//! Fleet processes and checks that several test files share.

use super::procs::Proc;
use super::{root, Scratch};
use serde_json::Value;
use std::path::Path;
use std::time::{Duration, Instant};

pub const READY: Duration = Duration::from_secs(60);
pub const SIMULATION: &str = "configs/setups/simulation.toml";

pub fn json(path: &Path) -> Value {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// A session of the test itself, a client of the broker at `ep`.
pub fn session(ep: &str) -> zenoh::Session {
    fleet::session::open(
        &root().join("configs/zenoh/client.json5"),
        &fleet::Endpoints {
            listen: vec![],
            connect: vec![ep.to_string()],
            ..Default::default()
        },
    )
    .unwrap()
}

/// Waits until the broker's registry satisfies `cond`; returns how long it took.
pub fn wait_registry(
    s: &zenoh::Session,
    cond: impl Fn(&[String]) -> bool,
    limit: Duration,
) -> Duration {
    let t = Instant::now();
    loop {
        let live = fleet::launch::live_teachers(s).unwrap_or_default();
        if cond(&live) {
            return t.elapsed();
        }
        assert!(
            t.elapsed() < limit,
            "registry still {live:?} after {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The last "iteration N" an agent logged.
pub fn last_iteration(p: &Proc) -> usize {
    p.log_text()
        .lines()
        .filter_map(|l| l.rsplit("iteration ").next()?.trim().parse().ok())
        .max()
        .unwrap_or(0)
}

pub fn wait_iterations(p: &mut Proc, n: usize) {
    let t = Instant::now();
    while last_iteration(p) < n {
        assert!(
            t.elapsed() < READY,
            "agent stuck at {}:\n{}",
            last_iteration(p),
            p.log_text()
        );
        if let Some(s) = p.child.as_mut().unwrap().try_wait().unwrap() {
            panic!("agent exited ({s}):\n{}", p.log_text());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Timeouts that a loaded machine never reaches, for the tests that require every
/// demonstration request answered: they guard access control, links or routing, not latency.
/// The defaults (the broker forwards for 150 ms, the agent waits 200 ms) are what a fleet runs
/// with; on CI's two cores, with debug builds of broker, teacher and agent beside other tests,
/// one request of tests/security.rs once waited longer and counted as a teacher failure.
/// The broker's must stay below the agent's, so that a teacher's silence reaches the agent as
/// the broker's error rather than as its own timeout.
pub const PATIENT_BROKER: [&str; 2] = ["--forward-timeout-ms", "15000"];
pub const PATIENT_AGENT: [&str; 2] = ["--demo-timeout-ms", "20000"];

/// Learner `learner`'s records all reached the broker's disk: its summary's procedures, the records it
/// had acknowledged, and the broker's dataset (read back from its file) agree.
pub fn no_record_lost(dir: &Scratch, learner: &str) {
    let agent = json(&dir.0.join(learner).join("summary.json"));
    eprintln!("agent: {}", agent["fleet"]);
    let procedures = agent["procedures"].as_u64().unwrap();
    assert!(procedures > 0);
    assert_eq!(
        agent["fleet"]["acknowledged_records"].as_u64().unwrap(),
        procedures,
        "{}",
        agent["fleet"]
    );
    let (_, _, _, stored) = broker::store::read_dataset(
        &dir.0
            .join("broker/datasets")
            .join(format!("{learner}.mcap")),
    )
    .unwrap();
    assert_eq!(stored.len() as u64, procedures);
    assert!(stored.iter().enumerate().all(|(i, r)| r.seq == i as u64));
}

/// The iterations of learner `learner`'s run in `dir` at which a teacher's demonstration was imitated (an
/// episode whose strategy is a teacher's: one that got no answer counts as autonomous action,
/// choices.csv's `unanswered` naming the teacher).
pub fn answered_iterations(dir: &Scratch, learner: &str) -> Vec<usize> {
    let text = std::fs::read_to_string(dir.0.join(learner).join("choices.csv")).unwrap();
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let teacher = !f[4].starts_with("autonomous_");
            teacher.then(|| f[2].parse().unwrap())
        })
        .collect()
}

pub fn broker(dir: &Scratch, ep: &str) -> Proc {
    broker_with(dir, ep, &[])
}

/// [`broker`] with more arguments (say [`PATIENT_BROKER`]).
pub fn broker_with(dir: &Scratch, ep: &str, extra: &[&str]) -> Proc {
    let out = dir.path("broker");
    let mut args = vec!["broker", "--listen", ep, "--out", &out];
    args.extend_from_slice(extra);
    let mut b = Proc::start("broker", &dir.0, &args);
    b.wait_ready(READY);
    b
}

pub fn teacher(dir: &Scratch, ep: &str, name: &str, extra: &[&str]) -> Proc {
    let mut args = vec!["teacher", "--setup", SIMULATION, "--connect", ep];
    args.extend_from_slice(extra);
    let mut t = Proc::start(name, &dir.0, &args);
    t.wait_ready(READY);
    t
}

/// What the fleet tests' agents share: learner `name` of the simulation setup running
/// `algorithm` for `iterations` from `seed`, writing to `dir/name`, a client of `ep`, no record;
/// then `extra`.
pub struct AgentSpec<'a> {
    pub name: &'a str,
    pub algorithm: &'a str,
    pub iterations: &'a str,
    pub seed: &'a str,
    pub extra: &'a [&'a str],
}

impl AgentSpec<'_> {
    /// Its `sgim agent` arguments.
    pub fn args(&self, dir: &Scratch, ep: &str) -> Vec<String> {
        let mut args: Vec<String> = [
            "agent",
            "--name",
            self.name,
            "--setup",
            SIMULATION,
            "--algorithm",
            self.algorithm,
            "--iterations",
            self.iterations,
            "--seed",
            self.seed,
            "--out",
            &dir.path(self.name),
            "--connect",
            ep,
            "--no-record",
        ]
        .iter()
        .map(|a| a.to_string())
        .collect();
        args.extend(self.extra.iter().map(|a| a.to_string()));
        args
    }

    /// Started, and waited for until it serves.
    pub fn start(&self, dir: &Scratch, ep: &str) -> Proc {
        let args = self.args(dir, ep);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let mut a = Proc::start("agent", &dir.0, &args);
        a.wait_ready(READY);
        a
    }

    /// Run to its end (two minutes at most); its summary.
    pub fn finish(&self, a: &mut Proc, dir: &Scratch) -> Value {
        assert!(
            a.wait_exit(Duration::from_secs(120)),
            "agent:\n{}",
            a.log_text()
        );
        json(&dir.0.join(self.name).join("summary.json"))
    }
}

/// A right-arm SGIM-PB agent far longer than the test lets it run: the test stops it.
pub fn long_agent(dir: &Scratch, ep: &str) -> Proc {
    AgentSpec {
        name: "right",
        algorithm: "SGIM-PB",
        iterations: "10000000",
        seed: "3",
        extra: &["--evaluate-every", "1000000", "--execution-sample", "5"],
    }
    .start(dir, ep)
}

/// Runs `sgim fleet ARGS` (its `--out` folder being `dir/out`) and asserts it succeeded, showing
/// the logs of `processes` otherwise. Returns the output folder.
pub fn run_fleet(dir: &Scratch, args: &[&str], processes: &[&str]) -> std::path::PathBuf {
    let r = super::sgim(args);
    let out = dir.0.join("out");
    let logs: Vec<String> = processes
        .iter()
        .map(|n| {
            let log = std::fs::read_to_string(out.join("logs").join(format!("{n}.log")));
            format!("{n}: {}", log.unwrap_or_default())
        })
        .collect();
    assert!(
        r.status.success(),
        "stderr: {}\n{}",
        String::from_utf8_lossy(&r.stderr),
        logs.join("\n")
    );
    out
}

/// Sends a raw frame to a queryable and decodes the first reply.
pub fn raw_ask(s: &zenoh::Session, key: &str, frame: Vec<u8>) -> common::wire::Message {
    use zenoh::Wait;
    let replies = s
        .get(key)
        .payload(frame)
        .timeout(Duration::from_secs(2))
        .wait()
        .unwrap();
    let reply = replies.recv().expect("a reply");
    let sample = reply.result().expect("an ok reply");
    common::wire::decode(&sample.payload().to_bytes()).unwrap()
}

/// Runs to its end an SGIM-PB agent `right` of 3,000 iterations (seed 4), with patient timeouts,
/// that may also ask the teacher `extra` (`NAME:KIND:SPACES`); returns it (for its log) and its
/// summary.
pub fn run_agent_asking(dir: &Scratch, ep: &str, extra: &str) -> (Proc, Value) {
    let spec = AgentSpec {
        name: "right",
        algorithm: "SGIM-PB",
        iterations: "3000",
        seed: "4",
        extra: &["--extra-teacher", extra, PATIENT_AGENT[0], PATIENT_AGENT[1]],
    };
    let mut a = spec.start(dir, ep);
    let summary = spec.finish(&mut a, dir);
    (a, summary)
}

/// The `info` queryable of a teacher served by the test's own session: a procedural teacher of
/// omega1 named `name`.
pub fn announce_omega1(s: &zenoh::Session, name: &'static str) -> zenoh::query::Queryable<()> {
    use common::teacher::TeacherKind;
    use common::wire::{Message, TeacherAnnouncement};
    use common::Space;
    use zenoh::Wait;
    s.declare_queryable(format!("sgim/teachers/{name}/info"))
        .callback(move |q| {
            let a = TeacherAnnouncement {
                name: name.into(),
                kind: TeacherKind::Procedure,
                domains: vec![Space::Omega1],
            };
            let m = common::wire::encode(&Message::TeacherAnnouncement(a)).unwrap();
            q.reply(q.key_expr().clone(), m).wait().unwrap();
        })
        .wait()
        .unwrap()
}

/// What such a teacher demonstrates for an omega1 goal: push the first object to the goal,
/// then touch the goal (omega1 through omega0).
pub fn omega1_procedure(r: &common::wire::DemoRequest, teacher: &str) -> common::wire::Message {
    use common::wire::{DemoBody, DemoReply, Message};
    use common::Space;
    Message::DemoReply(DemoReply {
        request_id: r.request_id,
        teacher: teacher.into(),
        space: r.space,
        outcome: r.goal.clone(),
        demo: DemoBody::Procedure {
            spaces: [Space::Omega0, Space::Omega0],
            subgoals: [vec![0.25, -0.10], r.goal.clone()],
        },
    })
}
