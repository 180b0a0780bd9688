use anyhow::{Context, Result};
use common::teacher::{Demo, TeacherKind};
use common::Setup;
use serde_json::{json, Value};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The setup file (configs/setups/*.toml).
    #[arg(long)]
    setup: PathBuf,
    /// Where to write every teacher's repertoire (JSON).
    #[arg(long)]
    out: PathBuf,
}

/// Builds every teacher of a setup and writes their repertoires: the action teachers' demos with
/// their primitives, the procedural teachers' procedures (a sample of a construction rule's
/// answers). Prints a one-line summary.
pub fn run(a: Args) -> Result<()> {
    let setup = Setup::load(&a.setup)?;
    let started = std::time::Instant::now();
    let teachers = teachers::build_teachers(&setup)?;
    let seconds = started.elapsed().as_secs_f64();
    let mut demos_total = 0;
    let list: Vec<Value> = teachers
        .iter()
        .map(|t| {
            let info = t.info();
            let demos: Vec<Value> = t.repertoire().iter().map(demo_json).collect();
            demos_total += demos.len();
            json!({
                "name": info.name,
                "kind": match info.kind {
                    TeacherKind::Action => "action",
                    TeacherKind::Procedure => "procedure",
                },
                "domains": info.domains,
                "demos": demos,
            })
        })
        .collect();
    let text = serde_json::to_string(&json!({"teachers": list}))?;
    std::fs::write(&a.out, text).with_context(|| format!("{}: cannot write", a.out.display()))?;
    super::print_json(&json!({
        "setup": setup.name,
        "out": a.out,
        "teachers": teachers.len(),
        "demos": demos_total,
        "build_seconds": seconds,
    }))
}

fn demo_json(d: &Demo) -> Value {
    match d {
        Demo::Action {
            space,
            outcome,
            action,
        } => json!({
            "space": space,
            "outcome": outcome,
            "primitives": action.primitives().collect::<Vec<_>>(),
        }),
        Demo::Procedure {
            space,
            outcome,
            procedure,
        } => json!({
            "space": space,
            "outcome": outcome,
            "procedure": procedure,
        }),
    }
}
