//! docker-compose.yml's services, run here as the processes their containers would start (these
//! machines have no Docker to run them, and no registry to pull its base images from): every
//! service's command as the file writes it, with only its volume (`/data`), its endpoints (a
//! free port on 127.0.0.1 for the broker's `tcp/0.0.0.0:7447` and the clients' `tcp/broker:7447`)
//! and its iteration count mapped, started in the order its `depends_on` asks, the broker's
//! health being the file's own healthcheck. What fails here is the compose file no longer
//! saying what the CLI and the configs mean.

mod support;

use serde_yaml::Value;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};
use support::fleet::{json, READY};
use support::procs::{endpoint, free_port, Proc};
use support::{root, Scratch};

/// The compose network's names, as docker-compose.yml and configs/zenoh/client-docker.json5
/// write them.
const ROUTER_LISTEN: &str = "tcp/0.0.0.0:7447";
const ROUTER_CONNECT: &str = "tcp/broker:7447";
const CLIENT_CONFIG: &str = "configs/zenoh/client-docker.json5";
const VOLUME: &str = "/data";
const ITERATIONS: &str = "300";
/// The whole compose fleet at 300 iterations an agent takes a few seconds; this bounds a hang.
const LIMIT: Duration = Duration::from_secs(300);
/// The broker's time to write its summary after SIGTERM (compose's `stop_signal`).
const STOP: Duration = Duration::from_secs(30);

#[derive(Debug, PartialEq)]
enum Condition {
    Started,
    Healthy,
    CompletedSuccessfully,
}

#[derive(Debug)]
struct Service {
    args: Vec<String>,
    depends_on: Vec<(String, Condition)>,
    /// The CMD-SHELL healthcheck's command.
    healthcheck: Option<String>,
}

fn strings(v: &Value, what: &str) -> Vec<String> {
    v.as_sequence()
        .unwrap_or_else(|| panic!("{what}: a list"))
        .iter()
        .map(|s| {
            s.as_str()
                .unwrap_or_else(|| panic!("{what}: strings"))
                .to_string()
        })
        .collect()
}

/// The services of docker-compose.yml, merge keys (`<<: *client`) applied.
fn services() -> BTreeMap<String, Service> {
    let text = std::fs::read_to_string(root().join("docker-compose.yml")).unwrap();
    let mut doc: Value = serde_yaml::from_str(&text).unwrap();
    doc.apply_merge().unwrap();
    let mut out = BTreeMap::new();
    for (name, s) in doc["services"].as_mapping().expect("services").iter() {
        let name = name.as_str().unwrap().to_string();
        let args = strings(&s["command"], &format!("{name}.command"));
        let depends_on = match s.get("depends_on") {
            None => Vec::new(),
            Some(Value::Sequence(names)) => names
                .iter()
                .map(|n| (n.as_str().unwrap().to_string(), Condition::Started))
                .collect(),
            Some(Value::Mapping(m)) => m
                .iter()
                .map(|(n, c)| {
                    let cond = match c["condition"].as_str() {
                        Some("service_healthy") => Condition::Healthy,
                        Some("service_completed_successfully") => Condition::CompletedSuccessfully,
                        Some("service_started") | None => Condition::Started,
                        Some(other) => panic!("{name}: depends_on condition {other}"),
                    };
                    (n.as_str().unwrap().to_string(), cond)
                })
                .collect(),
            Some(other) => panic!("{name}.depends_on: {other:?}"),
        };
        let healthcheck = s.get("healthcheck").map(|h| {
            let test = strings(&h["test"], &format!("{name}.healthcheck.test"));
            assert_eq!(test[0], "CMD-SHELL", "{name}: a CMD-SHELL healthcheck");
            test[1].clone()
        });
        out.insert(
            name,
            Service {
                args,
                depends_on,
                healthcheck,
            },
        );
    }
    out
}

/// `args` as run here: the volume in `dir`, the router on `ep`, the client config pointing there,
/// and `ITERATIONS` iterations.
fn mapped(args: &[String], dir: &Path, ep: &str, client: &str) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for a in args {
        let m = if out.last().map(String::as_str) == Some("--iterations") {
            ITERATIONS.to_string()
        } else if a == ROUTER_LISTEN {
            ep.to_string()
        } else if a == CLIENT_CONFIG {
            client.to_string()
        } else if let Some(rest) = in_volume(a) {
            format!("{}{rest}", dir.display())
        } else {
            a.clone()
        };
        out.push(m);
    }
    out
}

/// The rest of `path` after the volume's mount point (`/data/right` → `/right`).
fn in_volume(path: &str) -> Option<&str> {
    let rest = path.strip_prefix(VOLUME)?;
    (rest.is_empty() || rest.starts_with('/')).then_some(rest)
}

fn value_of<'a>(args: &'a [String], flag: &str) -> Option<&'a str> {
    let i = args.iter().position(|a| a == flag)?;
    args.get(i + 1).map(String::as_str)
}

#[test]
fn the_compose_files_paths_and_endpoints_are_the_repositorys() {
    let dockerfile = std::fs::read_to_string(root().join("Dockerfile")).unwrap();
    assert!(
        dockerfile.contains("COPY configs ./configs") && dockerfile.contains("WORKDIR /sgim"),
        "the image must hold configs/ where the services' relative paths point"
    );
    let client = std::fs::read_to_string(root().join(CLIENT_CONFIG)).unwrap();
    assert!(client.contains(ROUTER_CONNECT), "{CLIENT_CONFIG}: {client}");
    for (name, s) in services() {
        for a in s.args.iter().filter(|a| a.starts_with("configs/")) {
            assert!(root().join(a).is_file(), "{name}: {a} is not in configs/");
        }
        if s.args[0] == "broker" {
            assert_eq!(value_of(&s.args, "--listen"), Some(ROUTER_LISTEN), "{name}");
        } else {
            assert_eq!(value_of(&s.args, "--zenoh"), Some(CLIENT_CONFIG), "{name}");
        }
    }
}

#[test]
fn every_compose_service_runs_and_the_left_arm_starts_from_the_right_arms_dataset() {
    let services = services();
    let dir = Scratch::new("compose");
    let ep = endpoint(free_port());
    let client = dir.write(
        "client-docker.json5",
        &std::fs::read_to_string(root().join(CLIENT_CONFIG))
            .unwrap()
            .replace(ROUTER_CONNECT, &ep),
    );
    // Every agent's setup has its teachers among the services.
    let teacher_setups: Vec<&str> = services
        .values()
        .filter(|s| s.args[0] == "teacher")
        .filter_map(|s| value_of(&s.args, "--setup"))
        .collect();
    let agents: Vec<&String> = services
        .iter()
        .filter(|(_, s)| s.args[0] == "agent")
        .map(|(n, _)| n)
        .collect();
    assert!(agents.len() >= 2, "{agents:?}");
    for a in &agents {
        let setup = value_of(&services[*a].args, "--setup").unwrap();
        assert!(
            teacher_setups.contains(&setup),
            "{a}: no teachers for {setup}"
        );
    }

    let mut procs: BTreeMap<String, Proc> = BTreeMap::new();
    let mut started: BTreeMap<String, Instant> = BTreeMap::new();
    let mut healthy: Vec<String> = Vec::new();
    let mut completed: Vec<String> = Vec::new();
    let t = Instant::now();
    while !agents.iter().all(|a| completed.contains(a)) {
        assert!(
            t.elapsed() < LIMIT,
            "compose fleet not done within {LIMIT:?}: started {:?}, healthy {healthy:?}, completed {completed:?}",
            procs.keys().collect::<Vec<_>>()
        );
        for (name, s) in &services {
            if procs.contains_key(name) {
                continue;
            }
            let ready = s.depends_on.iter().all(|(d, c)| match c {
                Condition::Started => procs.contains_key(d),
                Condition::Healthy => healthy.contains(d),
                Condition::CompletedSuccessfully => completed.contains(d),
            });
            if ready {
                let args = mapped(&s.args, &dir.0, &ep, &client);
                let args: Vec<&str> = args.iter().map(String::as_str).collect();
                procs.insert(name.clone(), Proc::start(name, &dir.0, &args));
                started.insert(name.clone(), Instant::now());
            }
        }
        for (name, p) in procs.iter_mut() {
            let s = &services[name];
            if let Some(check) = &s.healthcheck {
                if !healthy.contains(name) {
                    let check =
                        check.replace(&format!("{VOLUME}/"), &format!("{}/", dir.0.display()));
                    let ok = Command::new("sh").args(["-c", &check]).status().unwrap();
                    if ok.success() {
                        healthy.push(name.clone());
                    } else {
                        assert!(
                            started[name].elapsed() < READY,
                            "{name} not healthy ({check}) within {READY:?}:\n{}",
                            p.log_text()
                        );
                    }
                }
            }
            if completed.contains(name) {
                continue;
            }
            if let Some(status) = p.child.as_mut().unwrap().try_wait().unwrap() {
                assert!(
                    status.success(),
                    "{name} exited ({status}):\n{}",
                    p.log_text()
                );
                completed.push(name.clone());
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }

    let broker = services
        .iter()
        .find(|(_, s)| s.args[0] == "broker")
        .map(|(n, _)| n.clone())
        .unwrap();
    let broker_out = value_of(
        &mapped(&services[&broker].args, &dir.0, &ep, &client),
        "--out",
    )
    .unwrap()
    .to_string();
    assert!(
        procs.get_mut(&broker).unwrap().terminate(STOP),
        "the broker did not stop cleanly"
    );
    let stored = json(&Path::new(&broker_out).join("summary.json"));
    for a in &agents {
        let args = mapped(&services[*a].args, &dir.0, &ep, &client);
        let out = Path::new(value_of(&args, "--out").unwrap()).join("summary.json");
        let s = json(&out);
        assert_eq!(s["iterations"].as_u64(), ITERATIONS.parse().ok(), "{a}");
        if let Some(from) = value_of(&args, "--transfer-from") {
            let records = stored["datasets"][from]["records"].as_u64().unwrap();
            assert!(records > 0, "{a}: the broker stored nothing of {from}");
            assert_eq!(s["transferred_procedures"].as_u64(), Some(records), "{a}");
        }
    }
    assert_eq!(stored["bad_frames"], 0);
}
