//! The fleet over TLS on loopback, with a CA and certificates the test makes itself (rcgen).
//!
//! - A broker listening on `tls/127.0.0.1:PORT` only, with user/password and access control: a
//!   teacher and an agent connecting over TLS with the CA work as over TCP (the agent learns with
//!   its teacher's demonstrations, its records are on the broker's disk); a client that trusts
//!   another CA is refused, as a session and as an `sgim teacher` (which exits with an error), and
//!   so is a plain TCP client of the TLS port, though both give the right password.
//! - Mutual TLS: the broker admits a client with a certificate of its CA, and refuses one without
//!   a certificate and one whose certificate another CA signed.
//! - A missing or unreadable certificate, a file that is no PEM certificate, a `tls/` listen
//!   endpoint without a certificate: clear errors naming the file and the field, before zenoh.

mod support;

use fleet::session::{Security, Tls};
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, KeyPair,
    KeyUsagePurpose,
};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use support::fleet::*;
use support::procs::{free_port, Proc};
use support::{refused, root, Scratch};

/// A certificate authority of the test: its certificate (written to `NAME-ca.pem`) and key.
struct Ca {
    cert: rcgen::Certificate,
    key: KeyPair,
    pem: PathBuf,
}

impl Ca {
    fn new(dir: &Scratch, name: &str) -> Ca {
        let mut p = CertificateParams::new(Vec::<String>::new()).unwrap();
        p.distinguished_name
            .push(DnType::CommonName, format!("{name} test CA"));
        p.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        p.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
        let key = KeyPair::generate().unwrap();
        let cert = p.self_signed(&key).unwrap();
        let pem = dir.write(&format!("{name}-ca.pem"), &cert.pem()).into();
        Ca { cert, key, pem }
    }

    /// A certificate for `localhost` and 127.0.0.1 signed by this CA, server and client use:
    /// (certificate file, key file).
    fn issue(&self, dir: &Scratch, name: &str) -> (PathBuf, PathBuf) {
        let mut p =
            CertificateParams::new(vec!["localhost".to_string(), "127.0.0.1".into()]).unwrap();
        p.distinguished_name.push(DnType::CommonName, name);
        p.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        let key = KeyPair::generate().unwrap();
        let cert = p.signed_by(&key, &self.cert, &self.key).unwrap();
        (
            dir.write(&format!("{name}.pem"), &cert.pem()).into(),
            dir.write(&format!("{name}.key"), &key.serialize_pem())
                .into(),
        )
    }
}

/// The tests' logs, with zenoh's link events: a TLS link that breaks says why.
const LINK_LOG: &str =
    "warn,zenoh=error,zenoh_transport::unicast::universal::link=debug,fleet=info,broker=info";

/// What zenoh 1.10.2's TLS link logged when its race closed a link (see the first test).
const TLS_RACE: &str = "handshake not complete";

fn tls_endpoint(port: u16) -> String {
    format!("tls/127.0.0.1:{port}")
}

/// A session of the test, a client of the broker at `ep`, with these TLS files and credentials.
fn open_as(
    ep: &str,
    tls: Option<Tls>,
    creds: Option<(&str, &str)>,
) -> Result<zenoh::Session, String> {
    fleet::session::open(
        &root().join("configs/zenoh/client.json5"),
        &fleet::Endpoints {
            listen: vec![],
            connect: vec![ep.to_string()],
            security: creds.map(|(c, u)| Security::Member {
                credentials: c.into(),
                user: u.into(),
            }),
            tls,
        },
    )
    .map_err(|e| e.to_string())
}

fn trusting(ca: &Ca) -> Option<Tls> {
    Some(Tls {
        ca: Some(ca.pem.clone()),
        ..Default::default()
    })
}

/// What a finished `sgim` process did.
struct Ended {
    status: std::process::ExitStatus,
    stdout: String,
    stderr: String,
}

/// Runs `sgim ARGS` with `RUST_LOG=rust_log` to its end (at most `limit`; stderr kept in
/// `dir/NAME.log`).
fn run_to_end(dir: &Scratch, name: &str, args: &[&str], rust_log: &str, limit: Duration) -> Ended {
    let log = dir.0.join(format!("{name}.log"));
    let mut child = Command::new(env!("CARGO_BIN_EXE_sgim"))
        .args(args)
        .current_dir(root())
        .env("RUST_LOG", rust_log)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("sgim starts");
    let mut out = child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut out, &mut s);
        s
    });
    let end = Instant::now() + limit;
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if Instant::now() > end {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "{name} still runs after {limit:?}:\n{}",
                std::fs::read_to_string(&log).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    Ended {
        status,
        stdout: reader.join().unwrap(),
        stderr: std::fs::read_to_string(&log).unwrap_or_default(),
    }
}

/// Runs `sgim ARGS`, which must fail to join the fleet: it exits non-zero (within [`READY`])
/// without its ready line. Returns its stderr, zenoh's warnings included (they say why).
fn refused_member(dir: &Scratch, name: &str, args: &[&str]) -> String {
    let e = run_to_end(dir, name, args, "warn", READY);
    let err = e.stderr;
    assert!(!e.status.success(), "{name} joined the fleet:\n{err}");
    assert!(
        !e.stdout.contains("\"ready\""),
        "{name} said ready:\n{}",
        e.stdout
    );
    assert!(!err.contains("panicked"), "{name} panicked:\n{err}");
    assert!(err.contains("opening the zenoh session"), "{name}:\n{err}");
    err
}

fn p(path: &std::path::Path) -> String {
    path.to_string_lossy().into_owned()
}

#[test]
fn a_fleet_over_tls_learns_and_strangers_are_refused() {
    let t0 = Instant::now();
    let dir = Scratch::new("tls");
    let ca = Ca::new(&dir, "fleet");
    let stranger_ca = Ca::new(&dir, "stranger");
    let (cert, key) = ca.issue(&dir, "broker");
    let creds = dir.write(
        "credentials.txt",
        "left:l3ft-secret\nteachers:t3ach-secret\nwatcher:w4tch-secret\n",
    );
    let members = dir.write(
        "members.toml",
        "learners = [\"left\"]\nteachers = [\"teachers\"]\nobservers = [\"watcher\"]\n",
    );
    let port = free_port();
    let ep = tls_endpoint(port);
    let mut b = Proc::start_logging(
        "broker",
        &dir.0,
        &[
            "broker",
            "--listen",
            &ep,
            "--out",
            &dir.path("broker"),
            "--tls-cert",
            &p(&cert),
            "--tls-key",
            &p(&key),
            "--credentials",
            &creds,
            "--members",
            &members,
            PATIENT_BROKER[0],
            PATIENT_BROKER[1],
        ],
        LINK_LOG,
    );
    b.wait_ready(READY);
    let ca_pem = p(&ca.pem);
    let over_tls = [
        "--connect",
        &ep,
        "--tls-ca",
        &ca_pem,
        "--credentials",
        &creds,
    ];
    let mut teacher_args = vec!["teacher", "--setup", SIMULATION, "--only", "ActionTeacher0"];
    teacher_args.extend_from_slice(&over_tls);
    teacher_args.extend_from_slice(&["--user", "teachers"]);
    let mut t = Proc::start_logging("teachers", &dir.0, &teacher_args, LINK_LOG);
    t.wait_ready(READY);

    let watcher = open_as(&ep, trusting(&ca), Some((&creds, "watcher")))
        .unwrap_or_else(|e| panic!("a watcher over TLS: {e}\nbroker:\n{}", b.log_text()));
    let took = wait_registry(
        &watcher,
        |l| l == ["simulation.ActionTeacher0".to_string()],
        READY,
    );
    eprintln!("teacher routable over TLS after {took:?}");

    // Strangers with the right password: a teacher that trusts another CA (it refuses the
    // broker's certificate), one that dials the TLS port over plain TCP (the broker hangs up).
    let stranger_pem = p(&stranger_ca.pem);
    let tcp = format!("tcp/127.0.0.1:{port}");
    let stranger = |connect: &str, tls: &[&str]| {
        let mut v = vec![
            "teacher",
            "--setup",
            SIMULATION,
            "--only",
            "ActionTeacher1",
            "--credentials",
            &creds,
            "--user",
            "teachers",
            "--connect",
        ];
        v.push(connect);
        v.extend_from_slice(tls);
        v.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    let run = |name: &str, args: Vec<String>| {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        refused_member(&dir, name, &args)
    };
    let err = run("other-ca", stranger(&ep, &["--tls-ca", &stranger_pem]));
    assert!(
        err.contains("invalid peer certificate: UnknownIssuer"),
        "{err}"
    );
    let err = run("plain-tcp", stranger(&tcp, &[]));
    assert!(
        err.contains(&format!("Unable to connect to {tcp}")),
        "{err}"
    );
    // The same as sessions of the test.
    assert!(open_as(&ep, trusting(&stranger_ca), Some((&creds, "watcher"))).is_err());
    assert!(open_as(&tcp, None, Some((&creds, "watcher"))).is_err());
    let live = fleet::launch::live_teachers(&watcher).unwrap();
    assert_eq!(live, ["simulation.ActionTeacher0".to_string()]);

    // A learner over TLS learns with its teacher and stores its records as over TCP.
    let mut agent_args = vec![
        "agent",
        "--name",
        "left",
        "--setup",
        SIMULATION,
        "--algorithm",
        "SGIM-PB",
        "--iterations",
        "400",
        "--seed",
        "5",
        "--no-record",
        "--user",
        "left",
        PATIENT_AGENT[0],
        PATIENT_AGENT[1],
    ];
    agent_args.extend_from_slice(&over_tls);
    let out = dir.path("left");
    agent_args.extend_from_slice(&["--out", &out]);
    // zenoh's link events at debug: a TLS link that drops says so (see below).
    let a = run_to_end(
        &dir,
        "agent",
        &agent_args,
        LINK_LOG,
        Duration::from_secs(120),
    );
    assert!(a.status.success(), "agent: {}\n{}", a.status, a.stderr);
    let agent = json(&dir.0.join("left/summary.json"));
    let count = |what: &str| agent[what]["ActionTeacher0"].as_u64().unwrap_or(0);
    let (requests, failures) = (count("teacher_requests"), count("teacher_failures"));
    // Every request answered. zenoh 1.10.2's own TLS link read and wrote one rustls connection
    // from two tasks at once (upstream issue eclipse-zenoh/zenoh#2557): here about one run of
    // this test in six lost a link for a few milliseconds ("TX task failed: handshake not
    // complete"; its requests failed over), and one in some seventy crashed the agent. The
    // workspace's vendor/zenoh-link-tls fixes it: a failure here would show that again.
    assert!(requests > 0, "{agent}");
    assert_eq!(failures, 0, "{agent}\n{}", a.stderr);
    for log in [a.stderr.clone(), b.log_text(), t.log_text()] {
        assert!(!log.contains(TLS_RACE), "{log}");
    }
    let procedures = agent["procedures"].as_u64().unwrap();
    assert_eq!(
        agent["fleet"]["acknowledged_records"].as_u64().unwrap(),
        procedures
    );
    drop(watcher);
    assert!(t.terminate(READY), "teachers:\n{}", t.log_text());
    assert!(b.terminate(READY), "broker:\n{}", b.log_text());
    let summary = json(&dir.0.join("broker/summary.json"));
    assert_eq!(
        summary["datasets"]["left"]["records"].as_u64().unwrap(),
        procedures
    );
    eprintln!(
        "over TLS: {requests} demonstrations, {procedures} records stored; test {:?}",
        t0.elapsed()
    );
}

#[test]
fn mutual_tls_admits_only_clients_with_a_certificate_of_the_ca() {
    let dir = Scratch::new("mtls");
    let ca = Ca::new(&dir, "fleet");
    let stranger_ca = Ca::new(&dir, "stranger");
    let (server_cert, server_key) = ca.issue(&dir, "broker");
    let (client_cert, client_key) = ca.issue(&dir, "member");
    let (stranger_cert, stranger_key) = stranger_ca.issue(&dir, "stranger");
    let ep = tls_endpoint(free_port());
    let ca_pem = p(&ca.pem);
    let mut b = Proc::start(
        "broker",
        &dir.0,
        &[
            "broker",
            "--listen",
            &ep,
            "--out",
            &dir.path("broker"),
            "--tls-ca",
            &ca_pem,
            "--tls-cert",
            &p(&server_cert),
            "--tls-key",
            &p(&server_key),
            "--tls-mutual",
        ],
    );
    b.wait_ready(READY);
    let member = |cert: &PathBuf, key: &PathBuf| Tls {
        ca: Some(ca.pem.clone()),
        cert: Some(cert.clone()),
        key: Some(key.clone()),
        mutual: true,
    };
    // A teacher process with its certificate serves; a session with one sees it.
    let (c, k) = (p(&client_cert), p(&client_key));
    let mut t = Proc::start(
        "teachers",
        &dir.0,
        &[
            "teacher",
            "--setup",
            SIMULATION,
            "--only",
            "ActionTeacher0",
            "--connect",
            &ep,
            "--tls-ca",
            &ca_pem,
            "--tls-cert",
            &c,
            "--tls-key",
            &k,
            "--tls-mutual",
        ],
    );
    t.wait_ready(READY);
    let s = open_as(&ep, Some(member(&client_cert, &client_key)), None)
        .unwrap_or_else(|e| panic!("a member with its certificate: {e}\n{}", b.log_text()));
    wait_registry(
        &s,
        |l| l == ["simulation.ActionTeacher0".to_string()],
        READY,
    );
    // No certificate (it trusts the CA, but presents nothing), a certificate of another CA.
    let (sc, sk) = (p(&stranger_cert), p(&stranger_key));
    let member_args = |tls: &[&str]| {
        let mut v = vec![
            "teacher",
            "--setup",
            SIMULATION,
            "--only",
            "ActionTeacher1",
            "--connect",
            &ep,
            "--tls-ca",
            &ca_pem,
        ];
        v.extend_from_slice(tls);
        v.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    let run = |name: &str, args: Vec<String>| {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        refused_member(&dir, name, &args)
    };
    let err = run("no-certificate", member_args(&[]));
    assert!(err.contains("CertificateRequired"), "{err}");
    let err = run(
        "other-ca-certificate",
        member_args(&["--tls-cert", &sc, "--tls-key", &sk, "--tls-mutual"]),
    );
    assert!(err.contains("UnknownCA"), "{err}");
    assert!(open_as(&ep, trusting(&ca), None).is_err());
    assert!(open_as(&ep, Some(member(&stranger_cert, &stranger_key)), None).is_err());
    let live = fleet::launch::live_teachers(&s).unwrap();
    assert_eq!(live, ["simulation.ActionTeacher0".to_string()]);
    drop(s);
    assert!(t.terminate(READY), "teachers:\n{}", t.log_text());
    assert!(b.terminate(READY), "broker:\n{}", b.log_text());
}

#[test]
fn tls_files_are_checked_before_zenoh_sees_them() {
    let dir = Scratch::new("tls-files");
    let ca = Ca::new(&dir, "fleet");
    let (cert, key) = ca.issue(&dir, "broker");
    let not_pem = dir.write("not-a-certificate.pem", "hello\n");
    let ep = tls_endpoint(free_port());
    let out = dir.path("broker");
    let (cert, key) = (p(&cert), p(&key));
    let missing = dir.path("missing.pem");
    let broker = |extra: &[&str]| {
        let mut args = vec!["broker", "--listen", &ep, "--out", &out];
        args.extend_from_slice(extra);
        args.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    let check = |extra: &[&str], needles: &[&str]| {
        let args = broker(extra);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        refused(&args, needles);
    };
    check(
        &["--tls-cert", &missing, "--tls-key", &key],
        &["missing.pem", "listen_certificate"],
    );
    check(
        &["--tls-cert", &cert, "--tls-key", &not_pem],
        &[
            "not-a-certificate.pem",
            "listen_private_key",
            "no PEM private key",
        ],
    );
    check(
        &["--tls-ca", &not_pem, "--tls-cert", &cert, "--tls-key", &key],
        &[
            "not-a-certificate.pem",
            "root_ca_certificate",
            "no PEM certificate",
        ],
    );
    check(
        &[],
        &["listen endpoint tls/127.0.0.1", "listen_certificate"],
    );
    check(
        &["--tls-cert", &cert, "--tls-key", &key, "--tls-mutual"],
        &["mutual TLS"],
    );
    check(&["--tls-cert", &cert], &["--tls-key"]);
}
