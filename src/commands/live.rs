//! `--live`: the record's messages served to Foxglove while `sgim run` or `sgim agent` learns
//! (runner/src/record/live.rs; docs/records.md, "Live view").

use anyhow::{bail, Context, Result};
use runner::record::LiveServer;
use std::net::SocketAddr;
use std::time::Duration;

/// The flag, the same on every command that has it.
#[derive(clap::Args, Debug, Clone)]
pub struct LiveArgs {
    /// Serves what the record writes, live, to Foxglove over its WebSocket protocol on ADDR
    /// (connect Foxglove to ws://ADDR). Without ADDR: 127.0.0.1:8765, loopback only; port 0: a
    /// free port, printed on stderr. Needs the record (not with --no-record).
    #[arg(long, value_name = "ADDR", num_args = 0..=1,
          default_missing_value = runner::record::live::DEFAULT_ADDR)]
    pub live: Option<SocketAddr>,
}

/// The line on stderr that gives the live view's address, `sgim live view: ws://ADDR`: what a
/// user opens in Foxglove, and what a test waits for.
pub const ANNOUNCE: &str = "sgim live view: ";

impl LiveArgs {
    /// Starts the server when asked, before any learning, and says where it listens.
    pub fn start(&self, recording: bool) -> Result<Option<LiveServer>> {
        let Some(addr) = self.live else {
            return Ok(None);
        };
        if !recording {
            bail!(
                "--live serves the record's messages, and --no-record writes none: drop one of them"
            );
        }
        let server = LiveServer::bind(addr).with_context(|| format!("--live {addr}"))?;
        let bound = server.local_addr();
        eprintln!(
            "{ANNOUNCE}ws://{bound} (Foxglove: Open connection, Foxglove WebSocket, this URL)"
        );
        if !bound.ip().is_loopback() {
            eprintln!(
                "warning: --live {addr} is reachable from other machines, without authentication"
            );
        }
        Ok(Some(server))
    }
}

/// At the end of a run: lets the clients receive what is queued for them (a second at most),
/// and adds what the server did to the summary.
pub fn finish(server: Option<&LiveServer>, summary: &mut serde_json::Value) {
    let Some(server) = server else { return };
    server.drain(Duration::from_secs(1));
    let stats = server.stats();
    summary["live"] = serde_json::json!({
        "address": format!("ws://{}", server.local_addr()),
        "clients": stats.clients,
        "sent": stats.sent,
        "dropped": stats.dropped,
    });
}
