//! `sgim fleet`: every process of a fleet file ([`crate::fleet_file`]) started as its own OS
//! process on this machine (the broker first, then the teachers, then the agents in the
//! order their `after` lists allow), each waited for until it says it serves, every agent
//! writing OUT/NAME/ like `sgim run`, and everything stopped at the end (SIGTERM, so that each
//! finishes its files; SIGKILL after a grace period). Each process's stderr is OUT/logs/NAME.log.

use crate::error::FleetError;
use crate::exchange;
use crate::fleet_file::{AgentSection, FleetFile};
use crate::session::{self, Endpoints};
use crate::teacher_server::fleet_name;
use common::wire::{keys, Message, TeacherList};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// What a command line may change in a fleet file.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// Every agent's iterations.
    pub iterations: Option<usize>,
    /// The endpoint (e.g. a free port on 127.0.0.1 for a test).
    pub endpoint: Option<String>,
    /// Evaluate every N iterations.
    pub evaluate_every: Option<usize>,
}

/// One started process.
struct Proc {
    name: String,
    child: Child,
    ready: mpsc::Receiver<Value>,
    started: Instant,
}

/// The `map_err` of an I/O failure while doing `what`.
fn io_error(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> FleetError {
    let what = what.into();
    move |source| FleetError::Io { what, source }
}

fn spawn(exe: &Path, name: &str, args: &[String], logs: &Path) -> Result<Proc, FleetError> {
    let log = std::fs::File::create(logs.join(format!("{name}.log")))
        .map_err(io_error(format!("creating the log of {name}")))?;
    let mut child = Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(log)
        .spawn()
        .map_err(io_error(format!("starting {name}")))?;
    let stdout = child.stdout.take().expect("stdout is piped");
    let (tx, rx) = mpsc::channel();
    let out_path = logs.join(format!("{name}.out"));
    std::thread::spawn(move || {
        let mut rest = std::fs::File::create(out_path).ok();
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Ok(v) = serde_json::from_str::<Value>(&line) {
                if v.get("ready").is_some() {
                    let _ = tx.send(v);
                    continue;
                }
            }
            if let Some(f) = rest.as_mut() {
                use std::io::Write;
                let _ = writeln!(f, "{line}");
            }
        }
    });
    Ok(Proc {
        name: name.to_string(),
        child,
        ready: rx,
        started: Instant::now(),
    })
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on a pid we started and have not reaped.
    unsafe {
        libc::kill(child.id() as i32, sig);
    }
}

fn log_tail(logs: &Path, name: &str) -> String {
    let text = std::fs::read_to_string(logs.join(format!("{name}.log"))).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(20)..].join("\n")
}

/// Waits for a process's ready line; fails early if it exits.
fn wait_ready(p: &mut Proc, limit: Duration, logs: &Path) -> Result<(), FleetError> {
    let end = Instant::now() + limit;
    loop {
        match p.ready.recv_timeout(Duration::from_millis(20)) {
            Ok(_) => return Ok(()),
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => {}
        }
        if let Ok(Some(status)) = p.child.try_wait() {
            return Err(FleetError::Dataset(format!(
                "{} exited ({status}) before it was ready; the end of its log:\n{}",
                p.name,
                log_tail(logs, &p.name)
            )));
        }
        if Instant::now() > end {
            return Err(FleetError::Dataset(format!(
                "{} was not ready within {} s; the end of its log:\n{}",
                p.name,
                limit.as_secs_f64(),
                log_tail(logs, &p.name)
            )));
        }
    }
}

/// Stops processes: SIGTERM, then SIGKILL after `grace`. Returns each one's exit code.
fn stop_all(procs: &mut [Proc], grace: Duration) -> BTreeMap<String, Option<i32>> {
    for p in procs.iter() {
        signal(&p.child, libc::SIGTERM);
    }
    let end = Instant::now() + grace;
    let mut codes = BTreeMap::new();
    for p in procs.iter_mut() {
        loop {
            match p.child.try_wait() {
                Ok(Some(s)) => {
                    codes.insert(p.name.clone(), s.code());
                    break;
                }
                Ok(None) if Instant::now() < end => std::thread::sleep(Duration::from_millis(20)),
                _ => {
                    tracing::warn!("{} did not stop within the grace period: killed", p.name);
                    let _ = p.child.kill();
                    let _ = p.child.wait();
                    codes.insert(p.name.clone(), None);
                    break;
                }
            }
        }
    }
    codes
}

/// Runs a fleet into `out`; `stop` (SIGINT/SIGTERM) stops it early, agents keeping what they
/// learnt. Returns OUT/fleet.json's object; an agent that failed is an error after all is
/// stopped.
pub fn run_fleet(
    file: &FleetFile,
    overrides: &Overrides,
    exe: &Path,
    out: &Path,
    stop: &AtomicBool,
) -> Result<Value, FleetError> {
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).map_err(io_error(format!("creating {}", logs.display())))?;
    let endpoint = overrides
        .endpoint
        .clone()
        .unwrap_or_else(|| file.network.endpoint.clone());
    let ready_limit = Duration::from_secs_f64(file.network.ready_seconds.max(0.1));
    let grace = Duration::from_secs_f64(file.network.grace_seconds.max(0.1));
    let path = |p: &Path| p.display().to_string();
    let client = |mut v: Vec<String>| {
        v.extend([
            "--zenoh".into(),
            path(&file.network.zenoh_client),
            "--connect".into(),
            endpoint.clone(),
        ]);
        v
    };
    let start = Instant::now();
    let mut services: Vec<Proc> = Vec::new();
    let result = (|| -> Result<Value, FleetError> {
        let mut args = vec![
            "broker".into(),
            "--zenoh".into(),
            path(&file.network.zenoh_router),
            "--listen".into(),
            endpoint.clone(),
            "--out".into(),
            path(&out.join("broker")),
        ];
        if let Some(t) = file.broker.forward_timeout_ms {
            args.extend(["--forward-timeout-ms".into(), t.to_string()]);
        }
        services.push(spawn(exe, "broker", &args, &logs)?);
        wait_ready(services.last_mut().expect("pushed"), ready_limit, &logs)?;

        let mut expected = Vec::new();
        for t in &file.teachers {
            let mut args = vec!["teacher".into(), "--setup".into(), path(&t.setup)];
            for o in &t.only {
                args.extend(["--only".into(), o.clone()]);
            }
            services.push(spawn(exe, &t.name, &client(args), &logs)?);
            let p = services.last_mut().expect("pushed");
            wait_ready(p, ready_limit, &logs)?;
            let setup =
                common::Setup::load(&t.setup).map_err(|e| FleetError::Dataset(e.to_string()))?;
            for spec in &setup.config.teachers {
                if t.only.is_empty() || t.only.contains(&spec.name) {
                    expected.push(fleet_name(&setup.name, &spec.name));
                }
            }
        }
        wait_registered(file, &endpoint, &expected, ready_limit)?;

        for v in &file.services {
            let mut args = vec![v.kind.clone(), "--config".into(), path(&v.config)];
            if let Some(s) = &v.setup {
                args.extend(["--setup".into(), path(s)]);
            }
            // The controller simulator speaks UDP only; the others are clients of the broker.
            let args = if v.kind == "egm-sim" {
                args
            } else {
                client(args)
            };
            services.push(spawn(exe, &v.name, &args, &logs)?);
            wait_ready(services.last_mut().expect("pushed"), ready_limit, &logs)?;
        }

        let mut agent_codes: BTreeMap<String, Value> = BTreeMap::new();
        let mut waiting: Vec<&AgentSection> = file.agents.iter().collect();
        let mut running: Vec<Proc> = Vec::new();
        let mut failed = Vec::new();
        while !waiting.is_empty() || !running.is_empty() {
            if stop.load(Ordering::SeqCst) {
                for p in &running {
                    signal(&p.child, libc::SIGTERM);
                }
                waiting.clear();
            }
            let mut i = 0;
            while i < waiting.len() {
                let a = waiting[i];
                let done = |n: &String| agent_codes.get(n).is_some_and(|c| c["code"] == 0);
                let dead = |n: &String| agent_codes.get(n).is_some_and(|c| c["code"] != 0);
                if a.after.iter().any(dead) {
                    failed.push(format!(
                        "{}: not started, as an agent it waits for failed",
                        a.name
                    ));
                    agent_codes.insert(a.name.clone(), json!({ "code": null, "started": false }));
                    waiting.remove(i);
                } else if a.after.iter().all(done) {
                    running.push(spawn(
                        exe,
                        &a.name,
                        &client(agent_args(a, overrides, out)),
                        &logs,
                    )?);
                    waiting.remove(i);
                } else {
                    i += 1;
                }
            }
            let mut k = 0;
            while k < running.len() {
                if let Ok(Some(status)) = running[k].child.try_wait() {
                    let p = running.remove(k);
                    let code = status.code();
                    if code != Some(0) {
                        failed.push(format!(
                            "{} exited with {status}; the end of its log:\n{}",
                            p.name,
                            log_tail(&logs, &p.name)
                        ));
                    }
                    tracing::info!("{} finished ({status})", p.name);
                    agent_codes.insert(
                        p.name.clone(),
                        json!({ "code": code, "seconds": p.started.elapsed().as_secs_f64() }),
                    );
                } else {
                    k += 1;
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let v = json!({
            "agents": agent_codes,
            "endpoint": endpoint,
            "seconds": start.elapsed().as_secs_f64(),
            "stopped_early": stop.load(Ordering::SeqCst),
        });
        if failed.is_empty() {
            Ok(v)
        } else {
            Err(FleetError::Dataset(failed.join("\n")))
        }
    })();
    let codes = stop_all(&mut services, grace);
    let mut v = result?;
    v["services"] = json!(codes);
    let text = serde_json::to_string_pretty(&v).expect("JSON serialises");
    std::fs::write(out.join("fleet.json"), text).map_err(io_error("writing fleet.json"))?;
    Ok(v)
}

fn agent_args(a: &AgentSection, o: &Overrides, out: &Path) -> Vec<String> {
    let mut v: Vec<String> = vec![
        "agent".into(),
        "--name".into(),
        a.name.clone(),
        "--setup".into(),
        a.setup.display().to_string(),
        "--algorithm".into(),
        a.algorithm.clone(),
        "--iterations".into(),
        o.iterations.unwrap_or(a.iterations).to_string(),
        "--seed".into(),
        a.seed.to_string(),
        "--out".into(),
        out.join(&a.name).display().to_string(),
    ];
    let mut opt = |flag: &str, value: Option<String>| {
        if let Some(x) = value {
            v.extend([flag.to_string(), x]);
        }
    };
    opt("--transfer-from", a.transfer_from.clone());
    opt("--egm", a.egm.as_ref().map(|p| p.display().to_string()));
    opt(
        "--live-transfer-cost",
        a.live_transfer_cost.map(|c| c.to_string()),
    );
    opt("--publish-every", a.publish_every.map(|c| c.to_string()));
    opt(
        "--evaluate-every",
        o.evaluate_every.or(a.evaluate_every).map(|c| c.to_string()),
    );
    opt(
        "--execution-sample",
        a.execution_sample.map(|c| c.to_string()),
    );
    opt(
        "--demo-timeout-ms",
        a.demo_timeout_ms.map(|c| c.to_string()),
    );
    opt("--demo-spin-us", a.demo_spin_us.map(|c| c.to_string()));
    opt("--live", a.live_view.map(|c| c.to_string()));
    for t in &a.extra_teachers {
        v.extend(["--extra-teacher".into(), t.clone()]);
    }
    if a.live_transfer {
        v.push("--live-transfer".into());
    }
    if !a.record {
        v.push("--no-record".into());
    }
    v
}

/// Waits until the broker's registry lists every expected teacher.
fn wait_registered(
    file: &FleetFile,
    endpoint: &str,
    expected: &[String],
    limit: Duration,
) -> Result<(), FleetError> {
    if expected.is_empty() {
        return Ok(());
    }
    let s = session::open(
        &file.network.zenoh_client,
        &Endpoints {
            listen: Vec::new(),
            connect: vec![endpoint.to_string()],
            ..Default::default()
        },
    )?;
    let end = Instant::now() + limit;
    loop {
        let listed = live_teachers(&s).unwrap_or_default();
        if expected.iter().all(|n| listed.contains(n)) {
            return Ok(());
        }
        if Instant::now() > end {
            return Err(FleetError::Dataset(format!(
                "the broker lists teachers {listed:?} after {} s, expected {expected:?}",
                limit.as_secs_f64()
            )));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The names of the teachers the broker routes to now.
pub fn live_teachers(session: &zenoh::Session) -> Result<Vec<String>, FleetError> {
    let m = exchange::ask(
        session,
        &keys::broker_teachers(),
        &Message::TeacherList(TeacherList { teachers: vec![] }),
        Duration::from_millis(500),
    )?;
    match m {
        Message::TeacherList(l) => Ok(l.teachers.into_iter().map(|t| t.name).collect()),
        other => Err(FleetError::Refused {
            peer: keys::broker_teachers(),
            what: exchange::message_name(&other).into(),
            message: "expected a TeacherList".into(),
        }),
    }
}
