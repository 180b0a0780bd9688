use super::net::{self, NetArgs};
use anyhow::{bail, Context, Result};
use common::Setup;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    net: NetArgs,
    /// The setup whose teachers this process serves.
    #[arg(long)]
    setup: PathBuf,
    /// Serves only this teacher (repeatable; default: all the setup's teachers).
    #[arg(long)]
    only: Vec<String>,
    /// Writes the counts (served, refused, info and repertoire queries) to this JSON file when
    /// stopped.
    #[arg(long)]
    summary: Option<PathBuf>,
    /// Writes this file (the ready line's JSON) once the teachers serve, and removes it when
    /// stopped: what a container's healthcheck tests (docker-compose.yml).
    #[arg(long)]
    ready_file: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    net::init_logs();
    let stop = net::stop_flag()?;
    let setup = Setup::load(&a.setup)?;
    let mut all = teachers::build_teachers(&setup).context("building the setup's teachers")?;
    if !a.only.is_empty() {
        for n in &a.only {
            if !all.iter().any(|t| &t.info().name == n) {
                bail!(
                    "--only {n}: setup {} has no such teacher (it has {})",
                    setup.name,
                    all.iter()
                        .map(|t| t.info().name.clone())
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
        }
        all.retain(|t| a.only.contains(&t.info().name));
    }
    let session = a.net.open("configs/zenoh/client.json5")?;
    let server = fleet::teacher_server::TeacherServer::start(&session, &setup.name, &all)?;
    let detail = serde_json::json!({ "teachers": server.names() });
    if let Some(path) = &a.ready_file {
        let text = serde_json::json!({ "ready": "teacher", "detail": detail }).to_string();
        std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    net::ready("teacher", detail)?;
    net::wait_for(&stop);
    if let Some(path) = &a.ready_file {
        if let Err(e) = std::fs::remove_file(path) {
            tracing::warn!("removing {}: {e}", path.display());
        }
    }
    let c = server.all_counts();
    tracing::info!(
        "teachers stopped: {} demonstrations served, {} requests refused",
        c.served,
        c.refused
    );
    if let Some(path) = &a.summary {
        let summary = serde_json::json!({ "teachers": server.names(), "counts": c });
        let text = serde_json::to_string_pretty(&summary)?;
        std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
