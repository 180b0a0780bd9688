//! Issue 18, item 4: the live view. `sgim run --live` and `sgim agent --live` serve what the
//! record writes to Foxglove over its WebSocket protocol while they learn.
//!
//! The clients: tests/viewer/live-client.js, Foxglove's own client of the protocol
//! (@foxglove/ws-protocol) that checks every channel with Lichtblick's parser as
//! tests/viewer/check-record.js checks a file (it needs node and `npm ci` in tests/viewer, as
//! tests/viewer.rs: SKIPPED without them, unless `SGIM_REQUIRE_VIEWER` is set); and, in the
//! test that a live view changes nothing, a client written here with tungstenite that
//! subscribes to every channel and then never reads (the slowest client there is).

mod support;

use std::net::TcpStream;
use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};
use support::fleet::{broker, json, session, teacher, wait_registry, READY, SIMULATION};
use support::procs::{endpoint, free_port, Proc};
use support::viewer::TOPICS;
use support::{ok, refused, root, sgim, Scratch};

/// node with the live client's packages (tests/viewer/live-client.js), or a skip.
fn node() -> Option<PathBuf> {
    support::viewer::node(&[
        "@foxglove/ws-protocol",
        "ws",
        "@foxglove/schemas",
        "typescript",
    ])
}

/// The line with the address, as src/commands/live.rs prints it.
const ANNOUNCE: &str = "sgim live view: ws://";

/// A learner far longer than a test lets it run, evaluating and replaying often so that every
/// channel comes soon: the test kills it.
const LONG_RUN: [&str; 10] = [
    "--algorithm",
    "SGIM-PB",
    "--iterations",
    "10000000",
    "--evaluate-every",
    "200",
    "--execution-sample",
    "5",
    "--trace-every",
    "50",
];

/// The live view's address in `p`'s log, waited for (bounded by READY).
fn live_url(p: &mut Proc) -> String {
    p.wait_log(ANNOUNCE, READY);
    let log = p.log_text();
    let at = log.find(ANNOUNCE).expect("waited for") + "sgim live view: ".len();
    log[at..]
        .split_whitespace()
        .next()
        .expect("an address")
        .to_string()
}

/// Connects tests/viewer/live-client.js to `url` and asserts that every topic of `topics`
/// delivered a message the viewer shows; `p` (the server) is named in the failure.
fn watch(node: &PathBuf, url: &str, topics: &[&str], p: &Proc) {
    let mut cmd = Command::new(node);
    cmd.arg(root().join("tests/viewer/live-client.js"))
        .arg(url)
        .args(["--timeout-ms", "90000"]);
    for t in topics {
        cmd.arg("--topic").arg(t);
    }
    let out = cmd.output().expect("node runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stdout}{stderr}");
    assert!(
        out.status.success(),
        "the live view of {} did not deliver every channel:\n{stderr}\n----- its log -----\n{}",
        p.name,
        p.log_text()
    );
    for t in topics {
        assert!(
            stdout
                .lines()
                .any(|l| l.starts_with(&format!("{t}: ")) && !l.contains(" 0 messages")),
            "{t} delivered: {stdout}"
        );
    }
}

#[test]
fn a_run_is_watched_live_on_every_channel() {
    let Some(node) = node() else { return };
    let dir = Scratch::new("live-run");
    let out = dir.path("run");
    let mut args = vec!["run", "--setup", SIMULATION, "--seed", "1"];
    args.extend(LONG_RUN);
    args.extend(["--checkpoint-every", "0", "--out", &out]);
    args.extend(["--live", "127.0.0.1:0"]);
    let mut run = Proc::start("run", &dir.0, &args);
    let url = live_url(&mut run);
    assert!(url.starts_with("ws://127.0.0.1:"), "loopback: {url}");
    watch(&node, &url, &TOPICS, &run);
    run.kill();
}

#[test]
fn an_agent_is_watched_live_on_every_channel() {
    let Some(node) = node() else { return };
    let dir = Scratch::new("live-agent");
    let ep = endpoint(free_port());
    let _b = broker(&dir, &ep);
    let _t = teacher(&dir, &ep, "teachers", &[]);
    let s = session(&ep);
    wait_registry(&s, |l| l.len() == 8, READY);
    drop(s);
    let out = dir.path("right");
    let mut args = vec![
        "agent", "--name", "right", "--setup", SIMULATION, "--seed", "3",
    ];
    args.extend(LONG_RUN);
    args.extend(["--checkpoint-every", "0", "--out", &out, "--connect", &ep]);
    args.extend(["--live", "127.0.0.1:0"]);
    let mut agent = Proc::start("agent", &dir.0, &args);
    agent.wait_ready(READY);
    // The agent's ready line names the address too (what `sgim fleet` logs per agent).
    let ready = agent
        .stdout()
        .into_iter()
        .find(|l| l.contains("\"ready\""))
        .expect("a ready line");
    let url = live_url(&mut agent);
    assert!(ready.contains(&url), "{ready} names {url}");
    watch(&node, &url, &TOPICS, &agent);
    agent.kill();
}

#[test]
fn a_fleet_agent_is_watched_live_on_the_address_of_its_fleet_file() {
    // `live_view` in an agent's section of a fleet file: that agent's `sgim agent --live`.
    let Some(node) = node() else { return };
    let dir = Scratch::new("live-fleet");
    let configs = root().join("configs");
    let port = free_port();
    let file = dir.write(
        "fleet.toml",
        &format!(
            r#"[network]
zenoh_router = "{c}/zenoh/router.json5"
zenoh_client = "{c}/zenoh/client.json5"
endpoint = "{ep}"

[[teachers]]
name = "teachers"
setup = "{c}/setups/simulation.toml"

[[agents]]
name = "right"
setup = "{c}/setups/simulation.toml"
algorithm = "SGIM-PB"
iterations = 10000000
seed = 1
evaluate_every = 200
execution_sample = 5
live_view = "127.0.0.1:{port}"
"#,
            c = configs.display(),
            ep = endpoint(free_port()),
        ),
    );
    let out = dir.path("out");
    let mut fleet = Stopped(Proc::start(
        "fleet",
        &dir.0,
        &["fleet", &file, "--out", &out],
    ));
    let fleet = &mut fleet.0;
    // The agent's own log, which `sgim fleet` keeps in OUT/logs/right.log, names the address.
    let log = PathBuf::from(&out).join("logs/right.log");
    let end = Instant::now() + READY;
    let announced = format!("{ANNOUNCE}127.0.0.1:{port}");
    while !std::fs::read_to_string(&log).is_ok_and(|t| t.contains(&announced)) {
        assert!(
            fleet.child.as_mut().unwrap().try_wait().unwrap().is_none(),
            "the fleet exited:\n{}",
            fleet.log_text()
        );
        assert!(
            Instant::now() < end,
            "no {announced} in {}:\n{}",
            log.display(),
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // A fleet's agents replay every 1,000th episode (the default): a few seconds apart here.
    watch(&node, &format!("ws://127.0.0.1:{port}"), &TOPICS, fleet);
}

/// `sgim fleet`, stopped with SIGTERM when dropped (a failed test included), so that it stops
/// its broker, teachers and agents: SIGKILL would leave them running.
struct Stopped(Proc);

impl Drop for Stopped {
    fn drop(&mut self) {
        self.0.terminate(Duration::from_secs(60));
    }
}

/// A tungstenite client that subscribes to each channel as it is advertised until it has
/// `channels`, and then reads nothing: its queue fills, and the server must drop for it rather
/// than wait.
fn stuck_client(addr: &str, channels: usize) -> tungstenite::WebSocket<TcpStream> {
    let end = Instant::now() + READY;
    let stream = loop {
        match TcpStream::connect(addr) {
            Ok(s) => break s,
            Err(e) => assert!(Instant::now() < end, "connecting to {addr}: {e}"),
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    stream
        .set_read_timeout(Some(Duration::from_secs(30)))
        .unwrap();
    let mut request =
        tungstenite::client::IntoClientRequest::into_client_request(format!("ws://{addr}"))
            .unwrap();
    request.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        "foxglove.websocket.v1".parse().unwrap(),
    );
    let (mut ws, response) = tungstenite::client(request, stream).expect("handshake");
    assert_eq!(
        response.headers()["Sec-WebSocket-Protocol"],
        "foxglove.websocket.v1"
    );
    let mut subscribed = 0;
    while subscribed < channels {
        let tungstenite::Message::Text(text) = ws.read().expect("serverInfo and advertise") else {
            continue;
        };
        let v: serde_json::Value = serde_json::from_str(text.as_str()).unwrap();
        if v["op"] == "advertise" {
            let subs: Vec<_> = v["channels"]
                .as_array()
                .unwrap()
                .iter()
                .map(|c| serde_json::json!({"id": c["id"], "channelId": c["id"]}))
                .collect();
            subscribed += subs.len();
            let request = serde_json::json!({"op": "subscribe", "subscriptions": subs});
            ws.send(tungstenite::Message::text(request.to_string()))
                .unwrap();
        }
    }
    ws
}

/// The files a run writes that its seed decides: every CSV file and the record.
fn outputs(dir: &str) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "csv" || x == "mcap"))
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&p).unwrap())
        })
        .collect();
    files.sort();
    files
}

#[test]
fn a_live_view_changes_nothing_of_the_run() {
    // The same seed with and without --live, the latter with a client that subscribes to
    // everything and never reads: the same CSV files and record, byte for byte, and the
    // messages it could not take dropped (counted), never waited for.
    let dir = Scratch::new("live-same");
    let args = |out: &str| -> Vec<String> {
        [
            "run",
            "--setup",
            SIMULATION,
            "--algorithm",
            "SGIM-PB",
            "--iterations",
            "1000",
            "--evaluate-every",
            "500",
            "--execution-sample",
            "5",
            "--trace-every",
            "10",
            "--checkpoint-every",
            "0",
            "--seed",
            "4",
            "--out",
            out,
        ]
        .iter()
        .map(|a| a.to_string())
        .collect()
    };
    let plain = dir.path("plain");
    let a: Vec<String> = args(&plain);
    ok(&sgim(&a.iter().map(String::as_str).collect::<Vec<_>>()));

    let live = dir.path("live");
    let mut b = args(&live);
    b.extend(["--live".to_string(), "127.0.0.1:0".to_string()]);
    let b: Vec<&str> = b.iter().map(String::as_str).collect();
    let mut run = Proc::start("run", &dir.0, &b);
    let url = live_url(&mut run);
    // Every channel but /interest_map, which comes with the first evaluation.
    let _client = stuck_client(url.trim_start_matches("ws://"), TOPICS.len() - 1);
    assert!(
        run.wait_exit(Duration::from_secs(300)),
        "{}",
        run.log_text()
    );
    let (with, without) = (outputs(&live), outputs(&plain));
    assert!(without.iter().any(|(n, _)| n == "evaluation.csv"));
    assert!(without.iter().any(|(n, _)| n == "run.mcap"));
    assert_eq!(
        with.iter().map(|f| &f.0).collect::<Vec<_>>(),
        without.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for ((name, x), (_, y)) in with.iter().zip(&without) {
        assert!(x == y, "{name} differs with --live");
    }
    let summary = json(&PathBuf::from(&live).join("summary.json"));
    let stats = &summary["live"];
    eprintln!("the live view, with a client that never reads: {stats}");
    assert_eq!(stats["clients"], 1, "{stats}");
    assert!(stats["dropped"].as_u64().unwrap() > 0, "{stats}");
    assert!(json(&PathBuf::from(&plain).join("summary.json"))["live"].is_null());
}

#[test]
fn a_bad_live_address_or_no_record_is_refused() {
    let dir = Scratch::new("live-refused");
    let out = dir.path("never");
    let base = [
        "run",
        "--setup",
        SIMULATION,
        "--algorithm",
        "SGIM-PB",
        "--iterations",
        "10",
        "--out",
        out.as_str(),
    ];
    let with = |extra: &[&'static str]| -> Vec<&str> {
        base.iter().copied().chain(extra.iter().copied()).collect()
    };
    refused(&with(&["--live", "localhost"]), &["--live"]);
    refused(
        &with(&["--live", "127.0.0.1:0", "--no-record"]),
        &["--live", "--no-record"],
    );
    // A port already taken: the flag and the address are named.
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let args: Vec<&str> = base
        .iter()
        .copied()
        .chain(["--live", addr.as_str()])
        .collect();
    refused(&args, &["--live", &addr]);
    assert!(!std::path::Path::new(&out).exists(), "nothing was run");
}
