//! What every fleet process is told about the network, and how it waits to be stopped.

use anyhow::{Context, Result};
use fleet::session::Source;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(clap::Args, Clone)]
pub struct NetArgs {
    /// The zenoh configuration (json5; multicast scouting is always off). Default: the
    /// repository's configs/zenoh/client.json5, or router.json5 for the broker, built into the
    /// binary (so that it starts from any folder).
    #[arg(long)]
    pub zenoh: Option<PathBuf>,
    /// Listens on this endpoint (e.g. tcp/127.0.0.1:7447); repeatable; overrides the file.
    #[arg(long)]
    pub listen: Vec<String>,
    /// Connects to this endpoint (the broker's router); repeatable; overrides the file.
    #[arg(long)]
    pub connect: Vec<String>,
    /// A secured fleet's credentials: a file of user:password lines (the broker's router checks
    /// clients against it; a member takes its own line).
    #[arg(long)]
    pub credentials: Option<PathBuf>,
    /// This member's user name in the credentials file.
    #[arg(long)]
    pub user: Option<String>,
    /// The broker only: the fleet's members by role (TOML: learners, teachers, observers), from
    /// which it builds the router's access control.
    #[arg(long)]
    pub members: Option<PathBuf>,
    /// TLS (boxed: it keeps the commands' arguments small).
    #[command(flatten)]
    pub tls: Box<TlsArgs>,
}

/// TLS on the fleet's `tls/HOST:PORT` links (docs/fleet.md, "Security").
#[derive(clap::Args, Clone)]
pub struct TlsArgs {
    /// TLS (tls/HOST:PORT endpoints): the CA certificate (PEM) this process trusts; the broker
    /// with --tls-mutual checks its clients' certificates against it.
    #[arg(long)]
    pub tls_ca: Option<PathBuf>,
    /// TLS: this process's certificate (PEM): the broker's on its tls/ listen endpoints; a
    /// member's with --tls-mutual.
    #[arg(long, requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// TLS: the private key (PEM) of --tls-cert.
    #[arg(long, requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// Mutual TLS: the broker accepts only clients with a certificate signed by --tls-ca; a
    /// member presents its --tls-cert. Every process of the fleet takes it.
    #[arg(long)]
    pub tls_mutual: bool,
}

impl TlsArgs {
    fn tls(&self) -> Option<fleet::session::Tls> {
        (self.tls_ca.is_some() || self.tls_cert.is_some() || self.tls_mutual).then(|| {
            fleet::session::Tls {
                ca: self.tls_ca.clone(),
                cert: self.tls_cert.clone(),
                key: self.tls_key.clone(),
                mutual: self.tls_mutual,
            }
        })
    }
}

impl NetArgs {
    pub fn open(&self, default_file: &str) -> Result<zenoh::Session> {
        let (source, endpoints) = self.resolve(default_file)?;
        fleet::session::open_source(&source, &endpoints)
            .with_context(|| format!("opening the zenoh session of {}", source.name().display()))
    }

    /// A second session of the same file and flags on zenoh's low-latency transport: an
    /// agent's demonstration requests (fleet::session::open_low_latency).
    pub fn open_low_latency(&self, default_file: &str) -> Result<zenoh::Session> {
        let (source, endpoints) = self.resolve(default_file)?;
        fleet::session::open_low_latency_source(&source, &endpoints).with_context(|| {
            format!(
                "opening the low-latency zenoh session of {}",
                source.name().display()
            )
        })
    }

    /// The configuration (`--zenoh`, else the built-in `default_file`) and the endpoints.
    fn resolve(&self, default_file: &str) -> Result<(Source, fleet::Endpoints)> {
        let file = match &self.zenoh {
            Some(f) => Source::File(f.clone()),
            None => Source::built_in(default_file)
                .with_context(|| format!("{default_file} is not a built-in zenoh configuration"))?,
        };
        let security = match (&self.credentials, &self.user, &self.members) {
            (None, None, None) => None,
            (Some(c), None, Some(m)) => Some(fleet::session::Security::Router {
                credentials: c.clone(),
                members: fleet::security::Members::load(m)?,
            }),
            (Some(c), Some(u), None) => Some(fleet::session::Security::Member {
                credentials: c.clone(),
                user: u.clone(),
            }),
            _ => anyhow::bail!(
                "security: the broker takes --credentials and --members; every other process \
                 --credentials and --user"
            ),
        };
        let endpoints = fleet::Endpoints {
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            security,
            tls: self.tls.tls(),
        };
        Ok((file, endpoints))
    }
}

/// Logs to stderr (RUST_LOG sets the level; default info for sgim's crates, warn for zenoh).
pub fn init_logs() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new("warn,zenoh=error,sgim=info,broker=info,fleet=info")
    });
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .try_init();
}

/// A flag that SIGINT or SIGTERM sets.
pub fn stop_flag() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::SeqCst))
        .context("installing the SIGINT/SIGTERM handler")?;
    Ok(stop)
}

/// Blocks until the flag is set.
pub fn wait_for(stop: &AtomicBool) {
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// Tells whoever started this process that it serves: one JSON line on stdout.
pub fn ready(what: &str, detail: serde_json::Value) -> Result<()> {
    super::print_json(&serde_json::json!({ "ready": what, "detail": detail }))
}
