//! A run's files: the CSV files (evaluation.csv, execution.csv, choices.csv, hierarchy.csv,
//! routes.csv, action_sizes.csv), summary.json and the name of its record. The same rows
//! concatenate into an experiment's files, and `reports` reads them back.

use crate::error::RunError;
use agents::evaluation::MeanErrors;
use agents::ProcedureRecord;
use common::Space;
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::Path;

/// Everything a run produced.
#[derive(Debug, Clone)]
pub struct RunOutput {
    pub algorithm: String,
    pub run: usize,
    pub seed: u64,
    pub iterations: usize,
    pub setup: String,
    /// How the algorithm chooses its goals and strategies (the report draws no task choices
    /// for one that draws them at random).
    pub choice: agents::algorithm::ChoiceMode,
    /// (iteration, coverage errors)
    pub evaluations: Vec<(usize, MeanErrors)>,
    /// (iteration, execution errors)
    pub executions: Vec<(usize, MeanErrors)>,
    pub choices: Vec<crate::context::ChoiceRow>,
    /// (space, procedural space M's procedure search chooses or `none`, goals)
    pub hierarchy: Vec<(Space, String, usize)>,
    /// (space, route label: `action` or a procedural space, goals)
    pub routes: Vec<(Space, String, usize)>,
    /// (space, size, count)
    pub action_sizes: Vec<(Space, usize, usize)>,
    pub procedures: Vec<ProcedureRecord>,
    pub transferred_procedures: usize,
    pub teacher_requests: Vec<(String, usize)>,
    pub teacher_refusals: Vec<(String, usize)>,
    pub teacher_failures: Vec<(String, usize)>,
    pub wall_seconds: f64,
}

fn errors_rows(out: &mut String, r: &RunOutput, rows: &[(usize, MeanErrors)]) {
    for (it, e) in rows {
        let _ = writeln!(out, "{},{},{},all,{}", r.algorithm, r.run, it, e.all);
        for (s, v) in &e.per_space {
            let _ = writeln!(out, "{},{},{},{},{}", r.algorithm, r.run, it, s, v);
        }
    }
}

/// The CSV files of runs, by file name, header first.
pub fn csv_files(runs: &[RunOutput]) -> Vec<(&'static str, String)> {
    let mut evaluation = String::from("algorithm,run,iteration,space,error\n");
    let mut execution = evaluation.clone();
    let mut choices = String::from("algorithm,run,iteration,space,strategy,unanswered\n");
    let mut hierarchy = String::from("algorithm,run,space,procedure_space,count\n");
    let mut routes = String::from("algorithm,run,space,route,count\n");
    let mut sizes = String::from("algorithm,run,space,size,count\n");
    for r in runs {
        errors_rows(&mut evaluation, r, &r.evaluations);
        errors_rows(&mut execution, r, &r.executions);
        // A row an iteration: written piece by piece, the run's columns once (the same text as
        // `writeln!` of the six, at a quarter of its cost).
        let prefix = format!("{},{},", r.algorithm, r.run);
        let mut number = itoa::Buffer::new();
        for (it, s, st, unanswered) in &r.choices {
            for piece in [prefix.as_str(), number.format(*it), ",", s.name(), ","] {
                choices.push_str(piece);
            }
            for piece in [st, ",", unanswered.as_str(), "\n"] {
                choices.push_str(piece);
            }
        }
        for (file, rows) in [(&mut hierarchy, &r.hierarchy), (&mut routes, &r.routes)] {
            for (s, route, c) in rows {
                let _ = writeln!(file, "{},{},{},\"{}\",{}", r.algorithm, r.run, s, route, c);
            }
        }
        for (s, n, c) in &r.action_sizes {
            let _ = writeln!(sizes, "{},{},{},{},{}", r.algorithm, r.run, s, n, c);
        }
    }
    vec![
        ("evaluation.csv", evaluation),
        ("execution.csv", execution),
        ("choices.csv", choices),
        ("hierarchy.csv", hierarchy),
        ("routes.csv", routes),
        ("action_sizes.csv", sizes),
    ]
}

fn errors_json(e: Option<&MeanErrors>) -> Value {
    let mut m = serde_json::Map::new();
    if let Some(e) = e {
        m.insert("all".into(), json!(e.all));
        for (s, v) in &e.per_space {
            m.insert(s.name().into(), json!(v));
        }
    }
    Value::Object(m)
}

fn counts_json(c: &[(String, usize)]) -> Value {
    Value::Object(c.iter().map(|(k, v)| (k.clone(), json!(v))).collect())
}

/// summary.json of one run.
pub fn summary(r: &RunOutput) -> Value {
    json!({
        "algorithm": r.algorithm,
        "run": r.run,
        "setup": r.setup,
        "iterations": r.iterations,
        "seed": r.seed,
        "choice": r.choice,
        "wall_seconds": r.wall_seconds,
        "final_error": errors_json(r.evaluations.last().map(|e| &e.1)),
        "final_execution_error": errors_json(r.executions.last().map(|e| &e.1)),
        "transferred_procedures": r.transferred_procedures,
        "procedures": r.procedures.len(),
        "teacher_requests": counts_json(&r.teacher_requests),
        "teacher_refusals": counts_json(&r.teacher_refusals),
        "teacher_failures": counts_json(&r.teacher_failures),
    })
}

/// Writes a run's (or several runs') files into `dir`.
pub fn write_outputs(dir: &Path, runs: &[RunOutput]) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    for (name, text) in csv_files(runs) {
        std::fs::write(dir.join(name), text)?;
    }
    Ok(())
}

/// The record file of a run: `run.mcap`, or for a run resumed from a checkpoint of `done`
/// iterations a new part, `run.from-DONE.mcap` (the killed run's record stays as it was).
pub fn record_file(resumed_from: Option<usize>) -> String {
    match resumed_from {
        None => "run.mcap".into(),
        Some(done) => format!("run.from-{done}.mcap"),
    }
}

/// Writes summary.json into `dir`.
pub fn write_summary(dir: &Path, summary: &Value) -> Result<(), RunError> {
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(summary).expect("a JSON value serialises");
    std::fs::write(&path, text).map_err(|source| RunError::Io { path, source })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// choices.csv's rows, written piece by piece, are the text of `writeln!` of their columns.
    #[test]
    fn choices_rows_are_their_columns_joined() {
        let run = RunOutput {
            algorithm: "SGIM-PB".into(),
            run: 12,
            seed: 0,
            iterations: 3,
            setup: "simulation".into(),
            choice: agents::algorithm::ChoiceMode::Interest,
            evaluations: Vec::new(),
            executions: Vec::new(),
            choices: vec![
                (0, Space::Omega0, "autonomous_action".into(), String::new()),
                (
                    1_234_567,
                    Space::Omega4,
                    "mimic_action:t1".into(),
                    "t1".into(),
                ),
            ],
            hierarchy: Vec::new(),
            routes: Vec::new(),
            action_sizes: Vec::new(),
            procedures: Vec::new(),
            transferred_procedures: 0,
            teacher_requests: Vec::new(),
            teacher_refusals: Vec::new(),
            teacher_failures: Vec::new(),
            wall_seconds: 0.0,
        };
        let files = csv_files(std::slice::from_ref(&run));
        let (_, choices) = files.iter().find(|(n, _)| *n == "choices.csv").unwrap();
        let mut want = String::from("algorithm,run,iteration,space,strategy,unanswered\n");
        for (it, s, st, unanswered) in &run.choices {
            let _ = writeln!(
                want,
                "{},{},{},{},{},{}",
                run.algorithm, run.run, it, s, st, unanswered
            );
        }
        assert_eq!(choices, &want);
    }
}
