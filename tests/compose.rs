//! docker-compose.yml and the Dockerfile, checked without a container engine (these machines
//! have none that can start a container, and no registry to pull base images from).
//!
//! - The services run here as the processes their containers would start: every service's
//!   command (and entrypoint) as the file writes it, with only its volume (`/data`), its
//!   container-local `/tmp`, its endpoints (a free port on 127.0.0.1 for the broker's
//!   `tcp/0.0.0.0:7447` and the clients' `tcp/broker:7447`) and its iteration count mapped,
//!   started in the order its `depends_on` asks, health being the file's own healthchecks, until
//!   the service the README's `docker compose up --exit-code-from S S` names has completed; twice
//!   on the same volume, the second up being a new run.
//! - What a container needs: every path the services use is in the image's layout (the
//!   Dockerfile's final stage: its WORKDIR, what it copies, the volume, the base's /tmp), the
//!   agents wait for the teachers of their setups, the services run as the host's user, and the
//!   image's build is the README's for a machine without Docker, its dependencies in a layer of
//!   their own that builds the workspace's whole dependency graph (the stub steps are run here
//!   and `cargo metadata` resolves them).
//!
//! What fails here is the compose file or the Dockerfile no longer saying what the CLI, the
//! configs, the workspace and the README mean.

mod support;

use serde_yaml::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};
use support::fleet::{json, READY};
use support::procs::{endpoint, free_port, Proc};
use support::{copy_tree, root, Scratch};

/// The compose network's names, as docker-compose.yml and configs/zenoh/client-docker.json5
/// write them.
const ROUTER_LISTEN: &str = "tcp/0.0.0.0:7447";
const ROUTER_CONNECT: &str = "tcp/broker:7447";
const CLIENT_CONFIG: &str = "configs/zenoh/client-docker.json5";
/// The results volume: the host folder and where the services see it.
const HOST_VOLUME: &str = "./results/compose";
const VOLUME: &str = "/data";
/// A container's own scratch folder (the base image's, writable by any user).
const CONTAINER_TMP: &str = "/tmp";
/// The user every service runs as: the host's, from the variables the README's command sets
/// (default: the image's own user, the Dockerfile's `useradd --uid`).
const USER: &str = "${SGIM_UID:-1000}:${SGIM_GID:-1000}";
const IMAGE_UID: &str = "1000";
/// The shell a service's script runs in (`entrypoint: ["sh", "-c"]`).
const SHELL: [&str; 2] = ["sh", "-c"];
/// Where the earlier runs' results go (docker-compose.yml's `new-run`).
const EARLIER: &str = "earlier";
const ITERATIONS: &str = "300";
/// The whole compose fleet at 300 iterations an agent takes a few seconds; this bounds a hang.
const LIMIT: Duration = Duration::from_secs(300);
/// The broker's time to write its summary after SIGTERM (compose's `stop_signal`).
const STOP: Duration = Duration::from_secs(30);

#[derive(Debug, PartialEq, Clone, Copy)]
enum Condition {
    Started,
    Healthy,
    CompletedSuccessfully,
}

#[derive(Debug)]
struct Service {
    /// `entrypoint:`, when the service replaces the image's.
    entrypoint: Option<Vec<String>>,
    args: Vec<String>,
    depends_on: Vec<(String, Condition)>,
    /// The CMD-SHELL healthcheck's command.
    healthcheck: Option<String>,
    user: Option<String>,
    volumes: Vec<String>,
}

impl Service {
    /// The program it runs: `sgim` (the image's entrypoint) or a shell script.
    fn is_sgim(&self) -> bool {
        self.entrypoint.is_none()
    }

    /// The sgim subcommand (`broker`, `teacher`, `agent`), or "" for a script.
    fn kind(&self) -> &str {
        if self.is_sgim() {
            &self.args[0]
        } else {
            ""
        }
    }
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

fn compose_text() -> String {
    std::fs::read_to_string(root().join("docker-compose.yml")).unwrap()
}

/// The services of a compose file's text, merge keys (`<<: *client`) applied.
fn services_of(text: &str) -> BTreeMap<String, Service> {
    let mut doc: Value = serde_yaml::from_str(text).unwrap();
    doc.apply_merge().unwrap();
    let mut out = BTreeMap::new();
    for (name, s) in doc["services"].as_mapping().expect("services").iter() {
        let name = name.as_str().unwrap().to_string();
        let args = strings(&s["command"], &format!("{name}.command"));
        let entrypoint = s
            .get("entrypoint")
            .map(|e| strings(e, &format!("{name}.entrypoint")));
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
        let user = s.get("user").and_then(Value::as_str).map(String::from);
        let volumes = s
            .get("volumes")
            .map(|v| strings(v, &format!("{name}.volumes")))
            .unwrap_or_default();
        out.insert(
            name,
            Service {
                entrypoint,
                args,
                depends_on,
                healthcheck,
                user,
                volumes,
            },
        );
    }
    out
}

fn services() -> BTreeMap<String, Service> {
    services_of(&compose_text())
}

/// A command string as the container gets it: compose replaces `$$` by `$` and would
/// interpolate (with the host's environment) any other `$`, which a command must not rely on.
fn unescaped(s: &str, what: &str) -> String {
    let mut out = String::new();
    let mut chars = s.chars().peekable();
    while let Some(c) = chars.next() {
        if c == '$' {
            assert_eq!(
                chars.next(),
                Some('$'),
                "{what}: a single `$` is compose's interpolation, not the shell's: write `$$`"
            );
        }
        out.push(c);
    }
    out
}

/// Where the containers' folders are, as run here: the volume, and the folder holding each
/// service's own `/tmp` (`tmp/NAME`).
struct Mapping {
    volume: PathBuf,
    tmp: PathBuf,
}

impl Mapping {
    /// `path` in the container as run here; `None` for a path outside the mapped folders.
    fn path(&self, path: &str, name: &str) -> Option<String> {
        if let Some(rest) = under(path, VOLUME) {
            return Some(format!("{}{rest}", self.volume.display()));
        }
        let rest = under(path, CONTAINER_TMP)?;
        Some(format!("{}{rest}", self.tmp.join(name).display()))
    }

    /// Every occurrence of the containers' folders in a script, mapped (in one pass: a mapped
    /// path is not mapped again).
    fn script(&self, script: &str, name: &str) -> String {
        let mut out = String::new();
        let mut rest = script;
        loop {
            let next = [VOLUME, CONTAINER_TMP]
                .iter()
                .filter_map(|at| whole_path_at(rest, at).map(|i| (i, *at)))
                .min();
            let Some((i, at)) = next else {
                out.push_str(rest);
                return out;
            };
            out.push_str(&rest[..i]);
            out.push_str(&self.path(at, name).unwrap());
            rest = &rest[i + at.len()..];
        }
    }

    /// A service's `args` as run here: paths mapped, the router on `ep`, the client config
    /// pointing there, and `ITERATIONS` iterations.
    fn args(&self, name: &str, args: &[String], ep: &str, client: &str) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for a in args {
            let m = if out.last().map(String::as_str) == Some("--iterations") {
                ITERATIONS.to_string()
            } else if a == ROUTER_LISTEN {
                ep.to_string()
            } else if a == CLIENT_CONFIG {
                client.to_string()
            } else if let Some(p) = self.path(a, name) {
                p
            } else {
                a.clone()
            };
            out.push(m);
        }
        out
    }
}

/// Where the folder `at` first starts a path in `text` (not inside another word or path:
/// `/data` in `/data/broker` but not in `/data/broker/datasets`'s `/datasets`).
fn whole_path_at(text: &str, at: &str) -> Option<usize> {
    let path_char = |c: char| c.is_alphanumeric() || "/_-.".contains(c);
    let mut from = 0;
    while let Some(i) = text[from..].find(at).map(|i| i + from) {
        let before = text[..i].chars().next_back();
        let after = text[i + at.len()..].chars().next();
        if !before.is_some_and(path_char) && !after.is_some_and(|c| c != '/' && path_char(c)) {
            return Some(i);
        }
        from = i + at.len();
    }
    None
}

/// The rest of `path` after the folder `at` (`/data/right` under `/data` → `/right`).
fn under<'a>(path: &'a str, at: &str) -> Option<&'a str> {
    let rest = path.strip_prefix(at)?;
    (rest.is_empty() || rest.starts_with('/')).then_some(rest)
}

fn value_of<'a>(args: &'a [String], flag: &str) -> Option<&'a str> {
    let i = args.iter().position(|a| a == flag)?;
    args.get(i + 1).map(String::as_str)
}

/// Every service `name` waits for, directly or through others.
fn waits_for(services: &BTreeMap<String, Service>, name: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut todo = vec![name.to_string()];
    while let Some(n) = todo.pop() {
        for (d, _) in &services[&n].depends_on {
            if seen.insert(d.clone()) {
                todo.push(d.clone());
            }
        }
    }
    seen
}

/// The README's `docker compose up` line: (its text, the service of `--exit-code-from`).
fn documented_up() -> (String, String) {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let line = readme
        .lines()
        .map(str::trim)
        .find(|l| l.contains("docker compose up") && l.contains("--exit-code-from"))
        .expect("README.md gives the `docker compose up ... --exit-code-from S S` command")
        .to_string();
    let words: Vec<&str> = line.split_whitespace().collect();
    let i = words.iter().position(|w| *w == "--exit-code-from").unwrap();
    let target = words[i + 1].to_string();
    assert_eq!(
        words.last(),
        Some(&target.as_str()),
        "{line}: ups only {target} (and what it waits for), so that compose watches it alone and ends when it ends"
    );
    for var in ["SGIM_UID=$(id -u)", "SGIM_GID=$(id -g)"] {
        assert!(line.contains(var), "{line}: sets {var}");
    }
    (line, target)
}

// ---------------------------------------------------------------------------------------------
// The Dockerfile.

/// One instruction of a Dockerfile: its keyword and the rest, continuation lines joined.
fn instructions(text: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut cur = String::new();
    for line in text.lines() {
        let l = line.trim();
        if cur.is_empty() && (l.is_empty() || l.starts_with('#')) {
            continue;
        }
        if let Some(body) = l.strip_suffix('\\') {
            cur.push_str(body);
            cur.push(' ');
            continue;
        }
        cur.push_str(l);
        let (k, rest) = cur.split_once(' ').unwrap_or((&cur, ""));
        out.push((k.to_uppercase(), rest.trim().to_string()));
        cur.clear();
    }
    out
}

/// The instructions of each stage (FROM ... up to the next FROM).
fn stages(text: &str) -> Vec<Vec<(String, String)>> {
    let mut out: Vec<Vec<(String, String)>> = Vec::new();
    for i in instructions(text) {
        if i.0 == "FROM" {
            out.push(Vec::new());
        }
        out.last_mut().expect("a FROM first").push(i);
    }
    out
}

/// A COPY's flags, sources and destination.
fn copy_parts(rest: &str) -> (Vec<&str>, Vec<&str>, &str) {
    let words: Vec<&str> = rest.split_whitespace().collect();
    let (flags, paths): (Vec<&str>, Vec<&str>) = words.iter().partition(|w| w.starts_with("--"));
    let (dest, sources) = paths.split_last().expect("COPY SRC... DEST");
    (flags, sources.to_vec(), dest)
}

/// An image path, WORKDIR-relative paths resolved.
fn absolute(workdir: &str, p: &str) -> String {
    let p = p.trim_start_matches("./");
    if p.starts_with('/') {
        p.to_string()
    } else if p.is_empty() || p == "." {
        workdir.to_string()
    } else {
        format!("{}/{p}", workdir.trim_end_matches('/'))
    }
}

/// The final stage's layout: WORKDIR, USER, ENTRYPOINT, and what each COPY puts where (image
/// path → the source: `context:PATH` or `STAGE:PATH`).
struct Image {
    workdir: String,
    user: Option<String>,
    entrypoint: Vec<String>,
    copies: Vec<(String, String)>,
    runs: Vec<String>,
}

fn image() -> Image {
    let text = std::fs::read_to_string(root().join("Dockerfile")).unwrap();
    let last = stages(&text).pop().unwrap();
    let mut img = Image {
        workdir: "/".into(),
        user: None,
        entrypoint: Vec::new(),
        copies: Vec::new(),
        runs: Vec::new(),
    };
    for (k, rest) in &last {
        match k.as_str() {
            "WORKDIR" => img.workdir = absolute(&img.workdir, rest),
            "USER" => img.user = Some(rest.clone()),
            "RUN" => img.runs.push(rest.clone()),
            "ENTRYPOINT" => img.entrypoint = serde_json::from_str(rest).unwrap(),
            "COPY" => {
                let (flags, sources, dest) = copy_parts(rest);
                let from = flags
                    .iter()
                    .find_map(|f| f.strip_prefix("--from="))
                    .unwrap_or("context");
                for s in sources {
                    img.copies
                        .push((absolute(&img.workdir, dest), format!("{from}:{s}")));
                }
            }
            _ => {}
        }
    }
    img
}

impl Image {
    /// Where `path` (absolute, in the image) comes from: the repository file it is a copy of.
    fn repository_file(&self, path: &str) -> Option<PathBuf> {
        self.copies.iter().find_map(|(dest, src)| {
            let src = src.strip_prefix("context:")?;
            let rest = under(path, dest)?;
            Some(root().join(src).join(rest.trim_start_matches('/')))
        })
    }
}

/// The build stage's `cargo build` commands, in order.
fn cargo_builds(stage: &[(String, String)]) -> Vec<String> {
    stage
        .iter()
        .filter(|(k, _)| k == "RUN")
        .flat_map(|(_, r)| r.split("&&").map(str::trim))
        .filter(|r| r.starts_with("cargo build"))
        .map(String::from)
        .collect()
}

/// The workspace's members, from the root Cargo.toml.
fn members() -> Vec<String> {
    let text = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with("members"))
        .unwrap();
    let list = &line[line.find('[').unwrap() + 1..line.find(']').unwrap()];
    list.split(',')
        .map(|m| m.trim().trim_matches('"').to_string())
        .filter(|m| !m.is_empty())
        .collect()
}

/// The packages a workspace's dependency graph holds (name and version), from `cargo metadata`.
fn resolved(dir: &Path) -> BTreeSet<String> {
    metadata(dir)["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| format!("{} {}", p["name"], p["version"]))
        .collect()
}

/// The source files of the workspace's own targets that are not there.
fn missing_targets(dir: &Path) -> Vec<String> {
    metadata(dir)["packages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["source"].is_null())
        .flat_map(|p| p["targets"].as_array().unwrap().iter())
        .filter_map(|t| t["src_path"].as_str())
        .filter(|f| !Path::new(f).is_file())
        .map(String::from)
        .collect()
}

fn metadata(dir: &Path) -> serde_json::Value {
    let out = Command::new(env!("CARGO"))
        .args(["metadata", "--locked", "--offline", "--format-version", "1"])
        .current_dir(dir)
        .env_remove("CARGO_TARGET_DIR")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "cargo metadata in {}: {}",
        dir.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn the_compose_files_paths_and_endpoints_are_the_images_and_the_repositorys() {
    let img = image();
    let client = std::fs::read_to_string(root().join(CLIENT_CONFIG)).unwrap();
    assert!(client.contains(ROUTER_CONNECT), "{CLIENT_CONFIG}: {client}");
    assert_eq!(img.entrypoint, ["sgim"], "the image runs sgim");
    // sgim on the PATH, built by the build stage.
    assert!(
        img.copies
            .iter()
            .any(|(d, s)| d == "/usr/local/bin/sgim" && s.ends_with("/target/release/sgim")),
        "the image's /usr/local/bin/sgim is the build stage's release binary: {:?}",
        img.copies
    );
    let services = services();
    for (name, s) in &services {
        // The volume is the results folder, at the path the services use.
        assert_eq!(
            s.volumes,
            [format!("{HOST_VOLUME}:{VOLUME}")],
            "{name}: its volume"
        );
        let mut paths: Vec<String> = Vec::new();
        let mut commands: Vec<&String> = s.args.iter().collect();
        commands.extend(s.entrypoint.iter().flatten());
        for c in &commands {
            unescaped(c, &format!("{name}.command"));
        }
        if s.is_sgim() {
            paths.extend(
                s.args
                    .iter()
                    .filter(|a| a.starts_with("configs/") || a.starts_with('/'))
                    .cloned(),
            );
        } else {
            assert_eq!(s.entrypoint.as_deref(), Some(&SHELL.map(String::from)[..]));
        }
        if let Some(h) = &s.healthcheck {
            paths.extend(
                h.split_whitespace()
                    .filter(|w| w.starts_with('/'))
                    .map(String::from),
            );
        }
        for p in &paths {
            let abs = absolute(&img.workdir, p);
            if under(&abs, VOLUME).is_some() || under(&abs, CONTAINER_TMP).is_some() {
                continue; // the volume, and the base image's /tmp
            }
            let file = img.repository_file(&abs).unwrap_or_else(|| {
                panic!("{name}: {p} is {abs} in the image, where the Dockerfile copies nothing")
            });
            assert!(
                file.is_file(),
                "{name}: {p} is {} in the repository, which does not exist",
                file.display()
            );
        }
        match s.kind() {
            "broker" => assert_eq!(value_of(&s.args, "--listen"), Some(ROUTER_LISTEN), "{name}"),
            "" => {}
            _ => assert_eq!(value_of(&s.args, "--zenoh"), Some(CLIENT_CONFIG), "{name}"),
        }
    }
}

#[test]
fn the_services_wait_for_what_they_use_and_run_as_the_hosts_user() {
    let services = services();
    let img = image();
    // A user of the image's own, not root; the services run as the host's.
    let user = img.user.as_deref().expect("the image sets a USER");
    assert!(user != "root" && user != "0", "USER {user}");
    assert!(
        img.runs.iter().any(|r| r.contains("useradd")
            && r.contains(&format!("--uid {IMAGE_UID}"))
            && r.split_whitespace().any(|w| w == user)),
        "the image creates its user {user} with uid {IMAGE_UID}: {:?}",
        img.runs
    );
    for (name, s) in &services {
        assert_eq!(
            s.user.as_deref(),
            Some(USER),
            "{name}: runs as the host's user"
        );
        for (d, c) in &s.depends_on {
            let dep = services
                .get(d)
                .unwrap_or_else(|| panic!("{name} waits for {d}, which is not a service"));
            if *c == Condition::Healthy {
                assert!(
                    dep.healthcheck.is_some(),
                    "{name} waits for {d}'s health, which it has not"
                );
            }
        }
    }
    // The run's first service moves the earlier results away; every other waits for it.
    let firsts: Vec<&String> = services
        .iter()
        .filter(|(_, s)| s.depends_on.is_empty())
        .map(|(n, _)| n)
        .collect();
    assert_eq!(firsts.len(), 1, "one first service: {firsts:?}");
    let first = firsts[0];
    assert!(!services[first].is_sgim(), "{first}: the new run's script");
    for name in services.keys().filter(|n| *n != first) {
        assert!(
            waits_for(&services, name).contains(first),
            "{name} starts after {first}"
        );
    }
    // Every teacher service is healthy once it serves: its healthcheck tests its ready file.
    let teachers: BTreeMap<&str, &String> = services
        .iter()
        .filter(|(_, s)| s.kind() == "teacher")
        .map(|(n, s)| (value_of(&s.args, "--setup").unwrap(), n))
        .collect();
    for name in teachers.values() {
        let s = &services[*name];
        let ready =
            value_of(&s.args, "--ready-file").unwrap_or_else(|| panic!("{name}: --ready-file"));
        let check = s
            .healthcheck
            .as_deref()
            .unwrap_or_else(|| panic!("{name}: a healthcheck"));
        assert_eq!(check, format!("test -f {ready}"), "{name}");
        assert!(
            under(ready, CONTAINER_TMP).is_some(),
            "{name}: {ready} is the container's own, not the shared volume's"
        );
    }
    // Every agent waits for the broker's health and its setup's teachers' health.
    let broker = services
        .iter()
        .find(|(_, s)| s.kind() == "broker")
        .map(|(n, _)| n.as_str())
        .unwrap();
    let agents: Vec<&String> = services
        .iter()
        .filter(|(_, s)| s.kind() == "agent")
        .map(|(n, _)| n)
        .collect();
    assert!(agents.len() >= 2, "{agents:?}");
    for a in &agents {
        let s = &services[*a];
        let setup = value_of(&s.args, "--setup").unwrap();
        let t = teachers
            .get(setup)
            .unwrap_or_else(|| panic!("{a}: no teachers for {setup}"));
        for needed in [broker, t.as_str()] {
            assert!(
                s.depends_on
                    .contains(&(needed.to_string(), Condition::Healthy)),
                "{a} waits for {needed} to be healthy: {:?}",
                s.depends_on
            );
        }
        if let Some(from) = value_of(&s.args, "--transfer-from") {
            let source = agents
                .iter()
                .find(|b| value_of(&services[**b].args, "--name") == Some(from))
                .unwrap_or_else(|| panic!("{a}: no agent {from}"));
            assert!(
                s.depends_on
                    .contains(&(source.to_string(), Condition::CompletedSuccessfully)),
                "{a} starts from {from}'s whole dataset: it waits for {source} to complete"
            );
        }
    }
    // The documented `up` ends with a service that waits for every agent's success.
    let (line, target) = documented_up();
    let t = services
        .get(&target)
        .unwrap_or_else(|| panic!("{line}: no service {target}"));
    for a in &agents {
        assert!(
            t.depends_on
                .contains(&(a.to_string(), Condition::CompletedSuccessfully)),
            "{target} ({line}) waits for {a} to complete successfully"
        );
    }
    let compose = compose_text();
    assert!(
        compose.contains(&line),
        "docker-compose.yml gives the README's command: {line}"
    );
}

#[test]
fn the_images_build_is_the_readmes_with_its_dependencies_in_a_layer_of_their_own() {
    let text = std::fs::read_to_string(root().join("Dockerfile")).unwrap();
    let stages = stages(&text);
    let build = &stages[0];
    let builds = cargo_builds(build);
    assert_eq!(
        builds.len(),
        2,
        "a dependencies' build, then the real one: {builds:?}"
    );
    assert_eq!(
        builds[0], builds[1],
        "the dependencies are built as the real build builds them (or they are built for nothing)"
    );
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    assert!(
        readme.contains(&format!("`{}`", builds[1])),
        "README.md gives the image's build for a machine without Docker: `{}`",
        builds[1]
    );
    // What is copied before the dependencies' build: the manifests, the lock file and the
    // patched crates, nothing of the project's sources.
    let deps_build = build
        .iter()
        .position(|(k, r)| k == "RUN" && r.contains(&builds[0]))
        .unwrap();
    let mut before: Vec<String> = Vec::new();
    for (k, r) in &build[..deps_build] {
        if k == "COPY" {
            let (_, sources, _) = copy_parts(r);
            before.extend(sources.iter().map(|s| s.to_string()));
        }
    }
    let mut needed = vec!["Cargo.toml".to_string(), "Cargo.lock".to_string()];
    needed.extend(members().iter().map(|m| format!("{m}/Cargo.toml")));
    needed.push("vendor".into());
    for n in &needed {
        assert!(
            before.contains(n),
            "{n} is copied before the dependencies' build: {before:?}"
        );
    }
    for b in &before {
        assert!(
            needed.contains(b),
            "{b} is copied before the dependencies' build: a change to it would rebuild them"
        );
    }
    let all = build.iter().position(|(k, r)| k == "COPY" && r == ". .");
    assert!(
        all.is_some_and(|i| i > deps_build),
        "the sources are copied after the dependencies' build"
    );
    // The stub steps, run here on the copied files: cargo resolves the same dependencies as
    // the workspace's (a crate or a declared bench without its stub fails here).
    let s = Scratch::new("dockerfile-deps");
    for (k, r) in &build[..deps_build] {
        match k.as_str() {
            "COPY" => {
                let (_, sources, dest) = copy_parts(r);
                for src in sources {
                    let to = s.0.join(dest.trim_start_matches("./"));
                    let to = if dest.ends_with('/') || sources_len(r) > 1 {
                        to.join(Path::new(src).file_name().unwrap())
                    } else {
                        to
                    };
                    copy_tree(&root().join(src), &to);
                }
            }
            "RUN" => {
                let st = Command::new(SHELL[0])
                    .args([SHELL[1], r])
                    .current_dir(&s.0)
                    .status()
                    .unwrap();
                assert!(st.success(), "RUN {r}");
            }
            _ => {}
        }
    }
    assert_eq!(resolved(&s.0), resolved(&root()));
    let missing = missing_targets(&s.0);
    assert!(
        missing.is_empty(),
        "targets without their stub: {missing:?}"
    );
    // cargo metadata does not look for the targets' files; a build does, first: the same build
    // asked for a binary no target has stops there, after every manifest and target is read.
    let mut words: Vec<String> = builds[0]
        .split_whitespace()
        .skip(1)
        .map(String::from)
        .collect();
    let bin = words
        .iter()
        .position(|w| w == "--bin")
        .expect("the build names its binary");
    let real_bin = std::mem::replace(&mut words[bin + 1], NO_SUCH_BIN.into());
    words.push("--offline".into());
    let out = Command::new(env!("CARGO"))
        .args(&words)
        .current_dir(&s.0)
        .env("CARGO_TARGET_DIR", s.0.join("target"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("no bin target named `{NO_SUCH_BIN}`"))
            && err.lines().any(|l| l.trim() == real_bin),
        "the stubbed workspace builds `{real_bin}`: cargo {words:?}: {err}"
    );
}

/// A binary name no target has (see above).
const NO_SUCH_BIN: &str = "no-such-binary-stub-check";

fn sources_len(copy: &str) -> usize {
    copy_parts(copy).1.len()
}

// ---------------------------------------------------------------------------------------------
// The services, run.

/// One `docker compose up` of `target` on the volume `dir`: every service it waits for, in
/// order, until it has completed; then the others are stopped as compose stops them (SIGTERM).
fn up(
    services: &BTreeMap<String, Service>,
    target: &str,
    m: &Mapping,
    logs: &Path,
    ep: &str,
    client: &str,
) {
    let wanted = {
        let mut w = waits_for(services, target);
        w.insert(target.to_string());
        w
    };
    let mut procs: BTreeMap<String, Proc> = BTreeMap::new();
    let mut started: BTreeMap<String, Instant> = BTreeMap::new();
    let mut healthy: Vec<String> = Vec::new();
    let mut completed: Vec<String> = Vec::new();
    let t = Instant::now();
    while !completed.iter().any(|c| c == target) {
        assert!(
            t.elapsed() < LIMIT,
            "compose fleet not done within {LIMIT:?}: started {:?}, healthy {healthy:?}, completed {completed:?}",
            procs.keys().collect::<Vec<_>>()
        );
        for name in &wanted {
            let s = &services[name];
            if procs.contains_key(name) {
                continue;
            }
            let ready = s.depends_on.iter().all(|(d, c)| match c {
                Condition::Started => procs.contains_key(d),
                Condition::Healthy => healthy.contains(d),
                Condition::CompletedSuccessfully => completed.contains(d),
            });
            if ready {
                std::fs::create_dir_all(m.tmp.join(name)).unwrap();
                let p = if s.is_sgim() {
                    let args = m.args(name, &s.args, ep, client);
                    let args: Vec<&str> = args.iter().map(String::as_str).collect();
                    Proc::start(name, logs, &args)
                } else {
                    let script = m.script(&unescaped(&s.args[0], name), name);
                    Proc::start_program(name, logs, Path::new(SHELL[0]), &[SHELL[1], &script])
                };
                procs.insert(name.clone(), p);
                started.insert(name.clone(), Instant::now());
            }
        }
        for (name, p) in procs.iter_mut() {
            let s = &services[name];
            if let Some(check) = &s.healthcheck {
                if !healthy.contains(name) {
                    let check = m.script(check, name);
                    let ok = Command::new(SHELL[0])
                        .args([SHELL[1], &check])
                        .status()
                        .unwrap();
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
    for (name, p) in procs.iter_mut() {
        if !completed.contains(name) {
            assert!(
                p.terminate(STOP),
                "{name} did not stop cleanly:\n{}",
                p.log_text()
            );
        }
    }
}

#[test]
fn every_compose_service_runs_twice_on_one_volume_each_up_a_new_run() {
    let services = services();
    let (_, target) = documented_up();
    let s = Scratch::new("compose");
    let m = Mapping {
        volume: s.0.join("volume"),
        tmp: s.0.join("tmp"),
    };
    std::fs::create_dir_all(&m.volume).unwrap();
    let ep = endpoint(free_port());
    let client = s.write(
        "client-docker.json5",
        &std::fs::read_to_string(root().join(CLIENT_CONFIG))
            .unwrap()
            .replace(ROUTER_CONNECT, &ep),
    );
    let agents: Vec<&String> = services
        .iter()
        .filter(|(_, s)| s.kind() == "agent")
        .map(|(n, _)| n)
        .collect();
    let broker = services
        .iter()
        .find(|(_, s)| s.kind() == "broker")
        .map(|(n, _)| n.clone())
        .unwrap();
    // A service's --out, in the volume as run here or in a folder that replaced it.
    let out_in = |name: &str, volume: &Path| {
        let at = Mapping {
            volume: volume.to_path_buf(),
            tmp: m.tmp.clone(),
        };
        PathBuf::from(
            value_of(&at.args(name, &services[name].args, &ep, &client), "--out").unwrap(),
        )
    };
    let check_run = || {
        let stored = json(&out_in(&broker, &m.volume).join("summary.json"));
        assert_eq!(stored["bad_frames"], 0);
        for a in &agents {
            let args = &services[*a].args;
            let summary = json(&out_in(a, &m.volume).join("summary.json"));
            assert_eq!(
                summary["iterations"].as_u64(),
                ITERATIONS.parse().ok(),
                "{a}"
            );
            let name = value_of(args, "--name").unwrap();
            // This broker stored every record of this run (on an old folder it would hold the
            // earlier run's and store none of these).
            let d = &stored["datasets"][name];
            assert!(d["records"].as_u64().unwrap() > 0, "{a}: {d}");
            assert_eq!(d["stored"], d["records"], "{a}: {d}");
            if let Some(from) = value_of(args, "--transfer-from") {
                let records = stored["datasets"][from]["records"].as_u64().unwrap();
                assert_eq!(
                    summary["transferred_procedures"].as_u64(),
                    Some(records),
                    "{a}"
                );
            }
        }
    };
    let logs = s.0.join("logs-1");
    std::fs::create_dir_all(&logs).unwrap();
    up(&services, &target, &m, &logs, &ep, &client);
    check_run();
    let first_agent = std::fs::read(out_in(agents[0], &m.volume).join("evaluation.csv")).unwrap();
    let first_broker =
        std::fs::read_to_string(out_in(&broker, &m.volume).join("summary.json")).unwrap();

    // The second up on the same volume: a new run, the first's results kept aside, whole.
    let logs = s.0.join("logs-2");
    std::fs::create_dir_all(&logs).unwrap();
    up(&services, &target, &m, &logs, &ep, &client);
    check_run();
    let earlier: Vec<PathBuf> = std::fs::read_dir(m.volume.join(EARLIER))
        .expect("the second up keeps the first's results in earlier/")
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(earlier.len(), 1, "{earlier:?}");
    let kept = &earlier[0];
    assert_eq!(
        std::fs::read(out_in(agents[0], kept).join("evaluation.csv")).unwrap(),
        first_agent,
        "{}: the first run's files, as they were",
        kept.display()
    );
    assert_eq!(
        std::fs::read_to_string(out_in(&broker, kept).join("summary.json")).unwrap(),
        first_broker
    );
}
