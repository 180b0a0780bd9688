//! Opening a zenoh session from a json5 file of configs/zenoh/, with the endpoints a command line
//! or a fleet file overrides.
//!
//! Multicast scouting is always switched off: a fleet names its endpoints (on a shared machine
//! scouting would send packets beyond loopback, and across machines explicit endpoints are what
//! a user configures anyway). The scouting delay is 0 so that a router opens at once.

use crate::error::FleetError;
use std::path::Path;
use zenoh::{Config, Session, Wait};

/// Where a process listens and whom it dials; empty lists keep the file's values.
#[derive(Debug, Clone, Default)]
pub struct Endpoints {
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    /// Authentication and access control (none: an open fleet).
    pub security: Option<Security>,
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
    let bad = |message: String| FleetError::Config {
        file: file.to_path_buf(),
        message,
    };
    if !file.is_file() {
        return Err(bad("no such zenoh configuration file".into()));
    }
    let text = common::config::read_text_limited(file, common::config::MAX_CONFIG_BYTES)
        .map_err(|e| bad(format!("cannot read: {e}")))?;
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
    Ok(c)
}

/// Opens a session (about 1 to 5 ms on loopback).
pub fn open(file: &Path, endpoints: &Endpoints) -> Result<Session, FleetError> {
    let c = config(file, endpoints)?;
    zenoh::open(c)
        .wait()
        .map_err(|e| FleetError::zenoh(format!("opening a session from {}", file.display()), e))
}
