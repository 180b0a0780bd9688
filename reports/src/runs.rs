//! What the report reads from the run folders beside the CSV files (a run's folder, or each
//! `runs/ALG-R/` of an experiment's): each run's summary.json, for how its algorithm chooses its
//! goals, and its record's `/interest_map` snapshots (run.mcap, and the parts of a resumed run,
//! run.from-N.mcap). Neither is needed: a folder from before summary.json said `choice`, or one
//! made with `--no-record`, only leaves out what needs them, and a file that cannot be read is
//! named on the page rather than failing the report.

use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The record's channel of interest-map snapshots (runner::record::messages::INTEREST_MAP).
pub const INTEREST_TOPIC: &str = "/interest_map";

/// One evaluation's interest map for one space and strategy: the mean over the space's regions
/// of the strategy's interest (the record's `mean_interest`).
#[derive(Debug, Clone, PartialEq)]
pub struct InterestRow {
    pub algorithm: String,
    pub run: usize,
    pub iteration: usize,
    pub space: String,
    pub strategy: String,
    pub interest: f64,
}

/// What the run folders hold besides the CSV files.
#[derive(Debug, Clone, Default)]
pub struct Runs {
    /// Each algorithm's `choice` (`interest` or `random`), from its runs' summary.json.
    pub choice: BTreeMap<String, String>,
    /// Every interest-map snapshot of every recorded run, by algorithm, run, iteration, space
    /// and strategy.
    pub interest: Vec<InterestRow>,
    /// Files that could not be read, each with why.
    pub problems: Vec<String>,
}

impl Runs {
    /// Whether `algorithm` draws its goal spaces at random rather than by interest (false when
    /// its summaries do not say).
    pub fn draws_spaces_at_random(&self, algorithm: &str) -> bool {
        self.choice.get(algorithm).is_some_and(|c| c == "random")
    }
}

/// A run folder's summary.json: (algorithm, run, choice).
fn summary(dir: &Path) -> Result<Option<(String, usize, Option<String>)>, String> {
    let file = dir.join("summary.json");
    let Ok(text) = std::fs::read_to_string(&file) else {
        return Ok(None);
    };
    let v: Value =
        serde_json::from_str(&text).map_err(|e| format!("{}: not JSON: {e}", file.display()))?;
    match (v["algorithm"].as_str(), v["run"].as_u64()) {
        (Some(a), Some(r)) => Ok(Some((
            a.to_string(),
            r as usize,
            v["choice"].as_str().map(str::to_string),
        ))),
        _ => Ok(None),
    }
}

/// The folders of runs under `dir`: `dir` itself when it is a run's, else every `runs/*` that
/// has a summary.json, in name order.
fn run_folders(dir: &Path) -> Vec<PathBuf> {
    if matches!(summary(dir), Ok(Some(_))) {
        return vec![dir.to_path_buf()];
    }
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir.join("runs"))
        .map(|entries| {
            entries
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.join("summary.json").is_file())
                .collect()
        })
        .unwrap_or_default();
    out.sort();
    out
}

/// A run folder's record files in order: run.mcap, then the parts of its resumptions by the
/// iteration they went on from.
fn record_files(dir: &Path) -> Vec<PathBuf> {
    let mut parts: Vec<(usize, PathBuf)> = std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .flatten()
                .filter_map(|e| {
                    let name = e.file_name().to_string_lossy().into_owned();
                    let from = if name == "run.mcap" {
                        Some(0)
                    } else {
                        name.strip_prefix("run.from-")
                            .and_then(|r| r.strip_suffix(".mcap"))
                            .and_then(|n| n.parse::<usize>().ok())
                    };
                    from.map(|f| (f, e.path()))
                })
                .collect()
        })
        .unwrap_or_default();
    parts.sort();
    parts.into_iter().map(|p| p.1).collect()
}

/// (space, strategy, mean interest over the space's regions).
type SpaceInterest = (String, String, f64);

/// One `/interest_map` message reduced to (iteration, [(space, strategy, mean interest)]): the
/// mean over each space's regions of each strategy's interest (`regions[].interest`, in the
/// order of `strategies`), or the message's own `mean_interest` where it has no regions.
fn reduce(v: &Value) -> Option<(usize, Vec<SpaceInterest>)> {
    let iteration = v["iteration"].as_u64()? as usize;
    let strategies: Vec<&str> = v["strategies"]
        .as_array()?
        .iter()
        .filter_map(Value::as_str)
        .collect();
    let mut out = Vec::new();
    for sp in v["spaces"].as_array()? {
        let space = sp["space"].as_str()?;
        let regions = sp["regions"].as_array().map_or(&[][..], Vec::as_slice);
        for (i, st) in strategies.iter().enumerate() {
            let mean = if regions.is_empty() {
                sp["mean_interest"][*st].as_f64()
            } else {
                let sum: Option<f64> = regions.iter().map(|r| r["interest"][i].as_f64()).sum();
                sum.map(|s| s / regions.len() as f64)
            };
            if let Some(m) = mean {
                out.push((space.to_string(), st.to_string(), m));
            }
        }
    }
    Some((iteration, out))
}

/// The `/interest_map` messages of one record file, through its chunk index when it has one
/// (only the chunks holding the channel are decompressed), else read from the start (a record
/// cut short by a killed run has no index: what it holds up to the cut is read).
fn interest_messages(file: &Path) -> Result<Vec<Value>, String> {
    let at = |e: &dyn std::fmt::Display| format!("{}: {e}", file.display());
    let bytes = std::fs::read(file).map_err(|e| at(&e))?;
    let parse = |m: mcap::Message| -> Option<Value> {
        (m.channel.topic == INTEREST_TOPIC)
            .then(|| serde_json::from_slice(&m.data).ok())
            .flatten()
    };
    let mut out = Vec::new();
    match mcap::Summary::read(&bytes) {
        Ok(Some(summary)) if !summary.chunk_indexes.is_empty() => {
            let ids: Vec<u16> = summary
                .channels
                .values()
                .filter(|c| c.topic == INTEREST_TOPIC)
                .map(|c| c.id)
                .collect();
            for index in summary.chunk_indexes.iter().filter(|i| {
                ids.iter()
                    .any(|id| i.message_index_offsets.contains_key(id))
            }) {
                for m in summary.stream_chunk(&bytes, index).map_err(|e| at(&e))? {
                    out.extend(parse(m.map_err(|e| at(&e))?));
                }
            }
        }
        _ => {
            let stream = mcap::MessageStream::new(&bytes).map_err(|e| at(&e))?;
            for m in stream {
                match m {
                    Ok(m) => out.extend(parse(m)),
                    // Cut short: keep what came before.
                    Err(_) => break,
                }
            }
        }
    }
    Ok(out)
}

/// Reads what the run folders under `dir` hold besides the CSV files.
pub fn read(dir: &Path) -> Runs {
    let mut runs = Runs::default();
    // (algorithm, run, iteration, space, strategy) -> interest: a later part of a resumed run
    // replaces what an earlier one recorded of the same iteration.
    let mut interest: BTreeMap<(String, usize, usize, String, String), f64> = BTreeMap::new();
    for folder in run_folders(dir) {
        let (algorithm, run, choice) = match summary(&folder) {
            Ok(Some(s)) => s,
            Ok(None) => continue,
            Err(e) => {
                runs.problems.push(e);
                continue;
            }
        };
        if let Some(c) = choice {
            runs.choice.insert(algorithm.clone(), c);
        }
        for file in record_files(&folder) {
            match interest_messages(&file) {
                Ok(messages) => {
                    for (iteration, rows) in messages.iter().filter_map(reduce) {
                        for (space, strategy, v) in rows {
                            interest
                                .insert((algorithm.clone(), run, iteration, space, strategy), v);
                        }
                    }
                }
                Err(e) => runs.problems.push(e),
            }
        }
    }
    runs.interest = interest
        .into_iter()
        .map(
            |((algorithm, run, iteration, space, strategy), interest)| InterestRow {
                algorithm,
                run,
                iteration,
                space,
                strategy,
                interest,
            },
        )
        .collect();
    runs
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn a_snapshot_reduces_to_the_mean_interest_over_regions() {
        let v = json!({
            "iteration": 100,
            "strategies": ["autonomous_action", "T1"],
            "spaces": [
                {"space": "omega0", "regions": [
                    {"interest": [0.2, 0.0]}, {"interest": [0.4, 0.1]}
                ]},
                {"space": "omega1", "regions": [], "mean_interest": {"autonomous_action": 0.5}}
            ]
        });
        let (it, rows) = reduce(&v).unwrap();
        assert_eq!(it, 100);
        assert_eq!(rows.len(), 3);
        assert_eq!(rows[0].0, "omega0");
        assert!((rows[0].2 - 0.3).abs() < 1e-12);
        assert!((rows[1].2 - 0.05).abs() < 1e-12);
        assert_eq!(rows[2], ("omega1".into(), "autonomous_action".into(), 0.5));
        assert!(reduce(&json!({"iteration": 1})).is_none());
    }

    #[test]
    fn a_resumed_run_reads_its_parts_in_order() {
        let dir = std::env::temp_dir().join(format!("sgim-reports-parts-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for name in [
            "run.from-10000.mcap",
            "run.mcap",
            "run.from-5000.mcap",
            "x.mcap",
        ] {
            std::fs::write(dir.join(name), b"").unwrap();
        }
        let names: Vec<String> = record_files(&dir)
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            ["run.mcap", "run.from-5000.mcap", "run.from-10000.mcap"]
        );
        std::fs::remove_dir_all(dir).unwrap();
    }
}
