//! Fleet files (configs/fleet/*.toml): what a fleet is made of (its network, broker, teachers,
//! services and agents), read and checked before any process starts; [`crate::launch`] starts
//! them.

use crate::error::FleetError;
use common::wire::keys;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetFile {
    pub network: Network,
    #[serde(default)]
    pub broker: BrokerSection,
    #[serde(default)]
    pub teachers: Vec<TeacherSection>,
    /// Other processes started after the teachers and before the agents (the physical robot's
    /// controller simulator and table).
    #[serde(default)]
    pub services: Vec<ServiceSection>,
    pub agents: Vec<AgentSection>,
}

/// A process of a kind of [`SERVICE_KINDS`]: `egm-sim` (`sgim egm-sim --config FILE`) or
/// `table` (`sgim table --config FILE --setup SETUP`, a client of the broker).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServiceSection {
    pub name: String,
    pub kind: String,
    /// egm-sim: its controller file (configs/egm/sim.toml); table: the robot's EGM file
    /// (configs/egm/physical.toml).
    pub config: PathBuf,
    /// table: the setup whose table and arm it is.
    pub setup: Option<PathBuf>,
}

/// The kinds of `[[services]]`.
pub const SERVICE_KINDS: &[&str] = &["egm-sim", "table"];

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Network {
    /// The broker's zenoh config (a router).
    pub zenoh_router: PathBuf,
    /// Every other process's zenoh config (clients of the router).
    pub zenoh_client: PathBuf,
    /// Where the broker listens and the others connect.
    pub endpoint: String,
    /// How long a process may take to say it serves (s).
    #[serde(default = "default_ready_seconds")]
    pub ready_seconds: f64,
    /// Grace between SIGTERM and SIGKILL at the end (s).
    #[serde(default = "default_grace_seconds")]
    pub grace_seconds: f64,
}

fn default_ready_seconds() -> f64 {
    60.0
}
fn default_grace_seconds() -> f64 {
    10.0
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BrokerSection {
    pub forward_timeout_ms: Option<u64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeacherSection {
    pub name: String,
    pub setup: PathBuf,
    /// Serve only these teachers of the setup.
    #[serde(default)]
    pub only: Vec<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentSection {
    pub name: String,
    pub setup: PathBuf,
    pub algorithm: String,
    pub iterations: usize,
    #[serde(default)]
    pub seed: u64,
    pub transfer_from: Option<String>,
    #[serde(default)]
    pub live_transfer: bool,
    pub live_transfer_cost: Option<f64>,
    pub publish_every: Option<usize>,
    /// Teachers beyond the setup's, as NAME:KIND:SPACE,SPACE (`sgim agent --extra-teacher`).
    #[serde(default)]
    pub extra_teachers: Vec<String>,
    pub evaluate_every: Option<usize>,
    pub execution_sample: Option<usize>,
    pub demo_timeout_ms: Option<u64>,
    /// `sgim agent --demo-spin-us`.
    pub demo_spin_us: Option<u64>,
    #[serde(default = "record_by_default")]
    pub record: bool,
    /// Serves the agent's record live to Foxglove on this address (`sgim agent --live`), e.g.
    /// "127.0.0.1:8766": each agent its own port; port 0 picks a free one, named in the agent's
    /// log. Off when absent.
    pub live_view: Option<std::net::SocketAddr>,
    /// Agents that must have finished before this one starts (SGIM-TL from their datasets).
    #[serde(default)]
    pub after: Vec<String>,
    /// Runs its actions on a YuMi through ABB EGM with this file's settings (`sgim agent
    /// --egm`), instead of the setup's driver.
    pub egm: Option<PathBuf>,
}

/// Agents record their runs unless a fleet file says `record = false`.
fn record_by_default() -> bool {
    true
}

impl FleetFile {
    /// Reads and checks a fleet file; its paths become relative to the file's folder.
    pub fn load(path: &Path) -> Result<FleetFile, FleetError> {
        let bad = |message: String| FleetError::Config {
            file: path.to_path_buf(),
            message,
        };
        let text = common::config::read_text_limited(path, common::config::MAX_CONFIG_BYTES)
            .map_err(|e| bad(format!("cannot read: {e}")))?;
        let mut f: FleetFile = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
        let base = path.parent().unwrap_or(Path::new("."));
        let rebase = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        };
        rebase(&mut f.network.zenoh_router);
        rebase(&mut f.network.zenoh_client);
        for t in &mut f.teachers {
            rebase(&mut t.setup);
        }
        for a in &mut f.agents {
            rebase(&mut a.setup);
            if let Some(e) = a.egm.as_mut() {
                rebase(e);
            }
        }
        for (i, v) in f.services.iter_mut().enumerate() {
            rebase(&mut v.config);
            if let Some(s) = v.setup.as_mut() {
                rebase(s);
            }
            if !SERVICE_KINDS.contains(&v.kind.as_str()) {
                return Err(bad(format!(
                    "services[{i}].kind: `{}` is not one of {}",
                    v.kind,
                    SERVICE_KINDS.join(", ")
                )));
            }
            if v.kind == "table" && v.setup.is_none() {
                return Err(bad(format!("services[{i}].setup: a table needs its setup")));
            }
            for (field, p) in [("config", Some(&v.config)), ("setup", v.setup.as_ref())] {
                if let Some(p) = p.filter(|p| !p.is_file()) {
                    return Err(bad(format!(
                        "services[{i}].{field}: no file {}",
                        p.display()
                    )));
                }
            }
        }
        for (i, a) in f.agents.iter().enumerate() {
            if let Some(p) = a.egm.as_ref().filter(|p| !p.is_file()) {
                return Err(bad(format!("agents[{i}].egm: no file {}", p.display())));
            }
        }
        let mut names: Vec<&str> = vec!["broker", "logs"];
        for (i, n) in f
            .teachers
            .iter()
            .map(|t| ("teachers", &t.name))
            .chain(f.services.iter().map(|v| ("services", &v.name)))
            .chain(f.agents.iter().map(|a| ("agents", &a.name)))
            .enumerate()
        {
            keys::check_name(n.1).map_err(|e| bad(format!("{}[..].name: {e}", n.0)))?;
            if names.contains(&n.1.as_str()) {
                return Err(bad(format!(
                    "{}[..].name: `{}` is taken (names are folders of the output)",
                    n.0, n.1
                )));
            }
            names.push(n.1);
            let _ = i;
        }
        for (i, a) in f.agents.iter().enumerate() {
            for d in &a.after {
                if !f.agents[..i].iter().any(|b| &b.name == d) {
                    return Err(bad(format!(
                        "agents[{i}].after: `{d}` is not an agent listed before {}",
                        a.name
                    )));
                }
            }
            if let Some(from) = &a.transfer_from {
                if !f.agents.iter().any(|b| &b.name == from && b.name != a.name) {
                    return Err(bad(format!(
                        "agents[{i}].transfer_from: `{from}` is not another agent of this fleet"
                    )));
                }
            }
            for (k, t) in a.extra_teachers.iter().enumerate() {
                parse_teacher(t)
                    .map_err(|e| bad(format!("agents[{i}].extra_teachers[{k}]: {e}")))?;
            }
            if a.iterations == 0 {
                return Err(bad(format!("agents[{i}].iterations: at least 1")));
            }
        }
        for (field, p) in [
            ("network.zenoh_router", &f.network.zenoh_router),
            ("network.zenoh_client", &f.network.zenoh_client),
        ] {
            if !p.is_file() {
                return Err(bad(format!("{field}: no file {}", p.display())));
            }
        }
        for (i, p) in f
            .teachers
            .iter()
            .map(|t| &t.setup)
            .chain(f.agents.iter().map(|a| &a.setup))
            .enumerate()
        {
            if !p.is_file() {
                return Err(bad(format!("setup #{i}: no file {}", p.display())));
            }
        }
        Ok(f)
    }
}

/// An extra teacher from its command-line form `NAME:KIND:SPACE,SPACE...`
/// (e.g. `MyTeacher:procedure:omega3,omega4`).
pub fn parse_teacher(text: &str) -> Result<common::teacher::TeacherInfo, String> {
    let parts: Vec<&str> = text.split(':').collect();
    let [name, kind, spaces] = parts[..] else {
        return Err(format!("`{text}`: expected NAME:KIND:SPACE,SPACE..."));
    };
    let kind = match kind {
        "action" => common::teacher::TeacherKind::Action,
        "procedure" => common::teacher::TeacherKind::Procedure,
        k => {
            return Err(format!(
                "`{text}`: kind `{k}` is neither action nor procedure"
            ))
        }
    };
    let domains = spaces
        .split(',')
        .map(|s| {
            common::Space::parse(s.trim())
                .ok_or_else(|| format!("`{text}`: `{s}` is not an outcome space (omega0..omega5)"))
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(common::teacher::TeacherInfo {
        name: name.to_string(),
        kind,
        domains,
    })
}
