//! Opening a zenoh session from a json5 file of configs/zenoh/, with the endpoints a command line
//! or a fleet file overrides. The files of configs/zenoh/ a process defaults to are built into
//! the binary ([`BUILT_IN`], [`Source::BuiltIn`]): `sgim broker`, `teacher` and `agent` start from
//! any folder; `--zenoh FILE` reads a file instead.
//!
//! Multicast scouting is always switched off: a fleet names its endpoints (on a shared machine
//! scouting would send packets beyond loopback, and across machines explicit endpoints are what
//! a user configures anyway). The scouting delay is 0 so that a router opens at once.
//!
//! Latency: [`use_fleet_runtime`] sets how zenoh's runtimes share threads, and
//! [`open_low_latency`] opens the session of a learner's demonstration requests on zenoh's
//! low-latency transport (docs/fleet.md, "Latency").
//!
//! TLS ([`Tls`]): `tls/HOST:PORT` endpoints with PEM files, given here or in the json5 file's
//! `transport.link.tls`; every file named there is checked before zenoh sees it, so a missing or
//! unreadable certificate is an error naming the file and the field.

use crate::error::FleetError;
use std::path::{Path, PathBuf};
use zenoh::{Config, Session, Wait};

/// The zenoh configurations of configs/zenoh/ that the fleet's processes default to, built into
/// the binary: (their path in the repository, their text).
pub const BUILT_IN: [(&str, &str); 2] = [
    (
        "configs/zenoh/client.json5",
        include_str!("../../configs/zenoh/client.json5"),
    ),
    (
        "configs/zenoh/router.json5",
        include_str!("../../configs/zenoh/router.json5"),
    ),
];

/// Where a zenoh configuration comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// A json5 file, read when the session opens.
    File(PathBuf),
    /// One of [`BUILT_IN`]: its path in the repository and its text.
    BuiltIn {
        name: &'static str,
        text: &'static str,
    },
}

impl Source {
    /// The built-in configuration whose repository path is `name`.
    pub fn built_in(name: &str) -> Option<Source> {
        BUILT_IN
            .iter()
            .find(|(n, _)| *n == name)
            .map(|&(name, text)| Source::BuiltIn { name, text })
    }

    /// How errors name it.
    pub fn name(&self) -> PathBuf {
        match self {
            Source::File(p) => p.clone(),
            Source::BuiltIn { name, .. } => PathBuf::from(format!("{name} (built in)")),
        }
    }

    fn text(&self) -> Result<String, FleetError> {
        let bad = |message: String| FleetError::Config {
            file: self.name(),
            message,
        };
        match self {
            Source::File(file) => {
                if !file.is_file() {
                    return Err(bad("no such zenoh configuration file".into()));
                }
                common::config::read_text_limited(file, common::config::MAX_CONFIG_BYTES)
                    .map_err(|e| bad(format!("cannot read: {e}")))
            }
            Source::BuiltIn { text, .. } => Ok(text.to_string()),
        }
    }
}

/// Where a process listens and whom it dials; empty lists keep the file's values.
#[derive(Debug, Clone, Default)]
pub struct Endpoints {
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    /// Authentication and access control (none: an open fleet).
    pub security: Option<Security>,
    /// TLS files for `tls/` endpoints (none: the json5 file's `transport.link.tls`, if any).
    pub tls: Option<Tls>,
}

/// TLS on a process's links, as PEM files (docs/fleet.md, "Security").
///
/// The same certificate serves both sides: zenoh's `listen_*` fields (on `tls/` listen
/// endpoints) and, with `mutual`, its `connect_*` fields.
#[derive(Debug, Clone, Default)]
pub struct Tls {
    /// The CA certificate this process trusts (`root_ca_certificate`): a client checks the
    /// router's certificate against it; a router with `mutual` checks its clients' against it.
    pub ca: Option<PathBuf>,
    /// This process's certificate chain (`listen_certificate`, and `connect_certificate` with
    /// `mutual`).
    pub cert: Option<PathBuf>,
    /// The private key of `cert` (`listen_private_key`, `connect_private_key`).
    pub key: Option<PathBuf>,
    /// Mutual TLS (`enable_mtls`): a router asks every client for a certificate signed by `ca`;
    /// a client presents `cert`.
    pub mutual: bool,
}

/// zenoh's `transport.link.tls` file fields, and what each must hold.
const TLS_FILES: [(&str, Pem); 5] = [
    ("root_ca_certificate", Pem::Certificate),
    ("listen_certificate", Pem::Certificate),
    ("listen_private_key", Pem::Key),
    ("connect_certificate", Pem::Certificate),
    ("connect_private_key", Pem::Key),
];

#[derive(Clone, Copy)]
enum Pem {
    Certificate,
    Key,
}

impl Tls {
    /// Writes these files into `c`'s `transport.link.tls` (absolute paths).
    fn apply(&self, c: &mut Config, file: &Path) -> Result<(), FleetError> {
        let bad = |message: String| FleetError::Config {
            file: file.to_path_buf(),
            message,
        };
        if self.cert.is_some() != self.key.is_some() {
            return Err(bad(
                "TLS: a certificate and its private key go together (give both or neither)".into(),
            ));
        }
        if self.mutual && (self.ca.is_none() || self.cert.is_none()) {
            return Err(bad(
                "mutual TLS needs the CA certificate, this process's certificate and its key"
                    .into(),
            ));
        }
        let mut set = |field: &str, path: &Path| {
            let abs = std::fs::canonicalize(path).map_err(|e| FleetError::Config {
                file: path.to_path_buf(),
                message: format!("transport.link.tls.{field}: {e}"),
            })?;
            let value =
                serde_json::to_string(&abs.display().to_string()).expect("a string serialises");
            c.insert_json5(&format!("transport/link/tls/{field}"), &value)
                .map_err(|e| FleetError::Config {
                    file: path.to_path_buf(),
                    message: format!("transport.link.tls.{field}: {e}"),
                })
        };
        if let Some(ca) = &self.ca {
            set("root_ca_certificate", ca)?;
        }
        if let (Some(cert), Some(key)) = (&self.cert, &self.key) {
            set("listen_certificate", cert)?;
            set("listen_private_key", key)?;
            if self.mutual {
                set("connect_certificate", cert)?;
                set("connect_private_key", key)?;
            }
        }
        c.insert_json5("transport/link/tls/enable_mtls", &self.mutual.to_string())
            .map_err(|e| bad(format!("transport.link.tls.enable_mtls: {e}")))
    }
}

/// The string value of `key` in `c` (None when unset).
fn get_string(c: &Config, key: &str) -> Option<String> {
    let v: serde_json::Value = serde_json::from_str(&c.get_json(key).ok()?).ok()?;
    v.as_str().map(str::to_string)
}

/// Every `tls/` endpoint under `key` (a list, or one list per mode).
fn tls_endpoints(c: &Config, key: &str) -> Vec<String> {
    fn walk(v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::String(s) if s.starts_with("tls/") => out.push(s.clone()),
            serde_json::Value::Array(a) => a.iter().for_each(|v| walk(v, out)),
            serde_json::Value::Object(o) => o.values().for_each(|v| walk(v, out)),
            _ => {}
        }
    }
    let mut out = Vec::new();
    if let Some(v) = c
        .get_json(key)
        .ok()
        .and_then(|j| serde_json::from_str::<serde_json::Value>(&j).ok())
    {
        walk(&v, &mut out);
    }
    out
}

/// Checks the TLS part of a finished configuration: each file of `transport.link.tls` is
/// readable and holds a PEM block of its kind; a `tls/` listen endpoint has its certificate and
/// key; mutual TLS has every file it needs.
fn check_tls(c: &Config, file: &Path) -> Result<(), FleetError> {
    for (field, kind) in TLS_FILES {
        let Some(path) = get_string(c, &format!("transport/link/tls/{field}")) else {
            continue;
        };
        let bad = |message: String| FleetError::Config {
            file: PathBuf::from(&path),
            message: format!("transport.link.tls.{field}: {message}"),
        };
        let text =
            common::config::read_text_limited(Path::new(&path), common::config::MAX_CONFIG_BYTES)
                .map_err(|e| bad(format!("cannot read: {e}")))?;
        let holds = match kind {
            Pem::Certificate => text.contains("-----BEGIN CERTIFICATE-----"),
            Pem::Key => text
                .lines()
                .any(|l| l.starts_with("-----BEGIN ") && l.ends_with("PRIVATE KEY-----")),
        };
        if !holds {
            return Err(bad(match kind {
                Pem::Certificate => "no PEM certificate (-----BEGIN CERTIFICATE-----) in it".into(),
                Pem::Key => "no PEM private key (-----BEGIN ... PRIVATE KEY-----) in it".into(),
            }));
        }
    }
    let has = |field: &str| get_string(c, &format!("transport/link/tls/{field}")).is_some();
    if let Some(ep) = tls_endpoints(c, "listen/endpoints").first() {
        if !has("listen_certificate") || !has("listen_private_key") {
            return Err(FleetError::Config {
                file: file.to_path_buf(),
                message: format!(
                    "listen endpoint {ep}: TLS needs transport.link.tls.listen_certificate and \
                     listen_private_key"
                ),
            });
        }
    }
    let mutual = c.get_json("transport/link/tls/enable_mtls").ok().as_deref() == Some("true");
    if mutual && !has("root_ca_certificate") {
        return Err(FleetError::Config {
            file: file.to_path_buf(),
            message: "mutual TLS (transport.link.tls.enable_mtls) needs root_ca_certificate".into(),
        });
    }
    if mutual
        && !tls_endpoints(c, "connect/endpoints").is_empty()
        && (!has("connect_certificate") || !has("connect_private_key"))
    {
        return Err(FleetError::Config {
            file: file.to_path_buf(),
            message:
                "mutual TLS on a connect endpoint needs transport.link.tls.connect_certificate \
                      and connect_private_key"
                    .into(),
        });
    }
    Ok(())
}

/// A process's part in a secured fleet (docs/fleet.md, "Security").
#[derive(Debug, Clone)]
pub enum Security {
    /// The broker's router: the credentials dictionary and the members file.
    Router {
        credentials: std::path::PathBuf,
        members: crate::security::Members,
    },
    /// Any other process: its user name, its password from the credentials file.
    Member {
        credentials: std::path::PathBuf,
        user: String,
    },
}

fn json_list(v: &[String]) -> String {
    serde_json::to_string(v).expect("a list of strings serialises")
}

/// The zenoh configuration of json5 `file` (at most [`common::config::MAX_CONFIG_BYTES`]) with
/// `endpoints` applied.
pub fn config(file: &Path, endpoints: &Endpoints) -> Result<Config, FleetError> {
    config_of(&Source::File(file.to_path_buf()), endpoints)
}

/// [`config`] from any [`Source`].
pub fn config_of(source: &Source, endpoints: &Endpoints) -> Result<Config, FleetError> {
    let name = source.name();
    let file = name.as_path();
    let bad = |message: String| FleetError::Config {
        file: file.to_path_buf(),
        message,
    };
    let text = source.text()?;
    let mut c = Config::from_json5(&text).map_err(|e| bad(format!("not a zenoh config: {e}")))?;
    let mut set = |key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| bad(format!("{key} = {value}: {e}")))
    };
    set("scouting/multicast/enabled", "false".into())?;
    set("scouting/delay", "0".into())?;
    if !endpoints.listen.is_empty() {
        set("listen/endpoints", json_list(&endpoints.listen))?;
    }
    if !endpoints.connect.is_empty() {
        set("connect/endpoints", json_list(&endpoints.connect))?;
    }
    match &endpoints.security {
        Some(Security::Router {
            credentials,
            members,
        }) => crate::security::secure_router(&mut c, credentials, members)?,
        Some(Security::Member { credentials, user }) => {
            crate::security::secure_member(&mut c, credentials, user)?
        }
        None => {}
    }
    if let Some(tls) = &endpoints.tls {
        tls.apply(&mut c, file)?;
    }
    check_tls(&c, file)?;
    Ok(c)
}

/// Opens a session (about 1 to 5 ms on loopback).
pub fn open(file: &Path, endpoints: &Endpoints) -> Result<Session, FleetError> {
    open_source(&Source::File(file.to_path_buf()), endpoints)
}

/// [`open`] from any [`Source`].
pub fn open_source(source: &Source, endpoints: &Endpoints) -> Result<Session, FleetError> {
    open_config(config_of(source, endpoints)?, &source.name())
}

fn open_config(c: Config, file: &Path) -> Result<Session, FleetError> {
    zenoh::open(c)
        .wait()
        .map_err(|e| FleetError::zenoh(format!("opening a session from {}", file.display()), e))
}

/// [`open`] on zenoh's low-latency transport: each frame is written to the socket by the thread
/// that sends it, with no transmission task to wake (a demonstration request one per 2 ms on
/// loopback: about a fifth faster). The link is low-latency only if the router asks for it too
/// (configs/zenoh/router.json5 does); otherwise it is an ordinary one. QoS is off on it, as
/// zenoh requires.
///
/// The low-latency transport does not fragment: a frame it receives over 64 KiB closes the
/// link. So such a session carries only a learner's demonstration requests, whose replies the
/// broker keeps under [`common::wire::MAX_DEMO_FRAME_BYTES`]; datasets and records go on the
/// ordinary session.
pub fn open_low_latency(file: &Path, endpoints: &Endpoints) -> Result<Session, FleetError> {
    open_low_latency_source(&Source::File(file.to_path_buf()), endpoints)
}

/// [`open_low_latency`] from any [`Source`].
pub fn open_low_latency_source(
    source: &Source,
    endpoints: &Endpoints,
) -> Result<Session, FleetError> {
    let name = source.name();
    let file = name.as_path();
    let mut c = config_of(source, endpoints)?;
    for (key, value) in [
        ("transport/unicast/lowlatency", "true"),
        ("transport/unicast/qos/enabled", "false"),
    ] {
        c.insert_json5(key, value).map_err(|e| FleetError::Config {
            file: file.to_path_buf(),
            message: format!("{key} = {value}: {e}"),
        })?;
    }
    open_config(c, file)
}

/// How the fleet's processes run zenoh's runtimes (zenoh's `ZENOH_RUNTIME` variable, RON): its
/// acceptor and application runtimes handed over to its rx runtime, so that a socket is polled
/// by the runtime whose task reads it and a frame received wakes one thread, not two (a
/// demonstration request one per 2 ms through the broker: about 15 % faster on loopback). The
/// tx runtime stays its own: zenoh deadlocks when its rx and tx tasks share one.
pub const FLEET_RUNTIME: &str = "(acc: (handover: rx), app: (handover: rx))";

/// Sets `ZENOH_RUNTIME` to [`FLEET_RUNTIME`] unless the user set it. Call it first thing in
/// `main`, before any thread starts: zenoh reads the variable once, at its first use.
pub fn use_fleet_runtime() {
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        std::env::set_var("ZENOH_RUNTIME", FLEET_RUNTIME);
    }
}
