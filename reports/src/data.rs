//! The CSV files a run or an experiment writes (runner::outputs::csv_files), read back. Headers are
//! checked, and every error names the file and the line.

use crate::ReportError;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// One row of evaluation.csv or execution.csv.
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorRow {
    pub algorithm: String,
    pub run: usize,
    pub iteration: usize,
    /// `all` or a space name.
    pub space: String,
    pub error: f64,
}

/// One row of choices.csv: what an episode chose.
#[derive(Debug, Clone, PartialEq)]
pub struct ChoiceRow {
    pub algorithm: String,
    pub run: usize,
    pub iteration: usize,
    pub space: String,
    /// The strategy whose episode it was.
    pub strategy: String,
    /// The teacher the learner chose that gave no demonstration (empty when none; the episode
    /// then explored alone, as `strategy` says). Files from before issue 15 have no such column.
    pub unanswered: String,
}

impl ChoiceRow {
    /// The teacher the learner chose for this episode, answered or not: an imitation choice.
    pub fn teacher(&self) -> Option<&str> {
        if !self.unanswered.is_empty() {
            Some(&self.unanswered)
        } else if self.strategy.starts_with("autonomous_") {
            None
        } else {
            Some(&self.strategy)
        }
    }
}

/// One row of hierarchy.csv or routes.csv. hierarchy.csv: how many testbench goals of a space
/// the final inverse model's procedure search answers with the procedural space `omegaI,omegaJ`
/// (`none`: no procedure stored). routes.csv: how many it reaches through a route (`action`, or
/// a procedure of `omegaI,omegaJ`).
#[derive(Debug, Clone, PartialEq)]
pub struct RouteRow {
    pub algorithm: String,
    pub run: usize,
    pub space: String,
    pub route: String,
    pub count: usize,
}

/// One row of action_sizes.csv.
#[derive(Debug, Clone, PartialEq)]
pub struct SizeRow {
    pub algorithm: String,
    pub run: usize,
    pub space: String,
    pub size: usize,
    pub count: usize,
}

/// Everything a report is made from.
#[derive(Debug, Clone, Default)]
pub struct Data {
    pub evaluation: Vec<ErrorRow>,
    pub execution: Vec<ErrorRow>,
    pub choices: Vec<ChoiceRow>,
    pub hierarchy: Vec<RouteRow>,
    /// Empty for a folder written before routes.csv existed.
    pub routes: Vec<RouteRow>,
    pub sizes: Vec<SizeRow>,
    /// Algorithms in the order they first appear in evaluation.csv.
    pub algorithms: Vec<String>,
    /// The setup's spaces (those evaluated), in space order.
    pub spaces: Vec<String>,
}

/// The rows of hierarchy.csv or routes.csv (`column`: the route's column), none if it is absent.
fn route_rows(dir: &Path, name: &str, column: &str) -> Result<Vec<RouteRow>, ReportError> {
    let file = dir.join(name);
    rows(dir, name, &format!("algorithm,run,space,{column},count"))?
        .unwrap_or_default()
        .into_iter()
        .map(|(line, f)| {
            Ok(RouteRow {
                algorithm: f[0].clone(),
                run: parse(&file, line, "run", &f[1])?,
                space: f[2].clone(),
                route: f[3].clone(),
                count: parse(&file, line, "count", &f[4])?,
            })
        })
        .collect()
}

/// Splits a CSV line; fields may be quoted (hierarchy.csv quotes its routes).
fn fields(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            c => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// A file's rows: (line number, fields).
type Rows = Vec<(usize, Vec<String>)>;

/// The rows of `name` under `dir` (each split into fields), after its header; `None` when the
/// file is absent.
fn rows(dir: &Path, name: &str, header: &str) -> Result<Option<Rows>, ReportError> {
    rows_of(dir, name, &[header])
}

/// [`rows`] of a file that may have any of `headers` (a file's older layouts).
fn rows_of(dir: &Path, name: &str, headers: &[&str]) -> Result<Option<Rows>, ReportError> {
    let file = dir.join(name);
    if !file.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&file).map_err(|source| ReportError::Read {
        file: file.clone(),
        source,
    })?;
    let mut lines = text.lines();
    let first = lines.next().unwrap_or_default();
    let Some(header) = headers.iter().find(|h| first.trim() == **h) else {
        return Err(ReportError::Csv {
            file,
            line: 1,
            message: format!("header is `{first}`, expected `{}`", headers.join("` or `")),
        });
    };
    let n = header.split(',').count();
    let mut out = Vec::new();
    for (i, l) in lines.enumerate() {
        if l.trim().is_empty() {
            continue;
        }
        let f = fields(l);
        if f.len() != n {
            return Err(ReportError::Csv {
                file,
                line: i + 2,
                message: format!("{} fields, expected {n}", f.len()),
            });
        }
        out.push((i + 2, f));
    }
    Ok(Some(out))
}

fn parse<T: std::str::FromStr>(
    file: &Path,
    line: usize,
    what: &str,
    v: &str,
) -> Result<T, ReportError> {
    v.trim().parse().map_err(|_| ReportError::Csv {
        file: file.to_path_buf(),
        line,
        message: format!("{what} `{v}` is not a number"),
    })
}

fn errors(dir: &Path, name: &str) -> Result<Option<Vec<ErrorRow>>, ReportError> {
    let file = dir.join(name);
    let Some(rows) = rows(dir, name, "algorithm,run,iteration,space,error")? else {
        return Ok(None);
    };
    rows.into_iter()
        .map(|(line, f)| {
            let error: f64 = parse(&file, line, "error", &f[4])?;
            if !error.is_finite() {
                return Err(ReportError::Csv {
                    file: file.clone(),
                    line,
                    message: format!("error `{}` is not finite", f[4]),
                });
            }
            Ok(ErrorRow {
                algorithm: f[0].clone(),
                run: parse(&file, line, "run", &f[1])?,
                iteration: parse(&file, line, "iteration", &f[2])?,
                space: f[3].clone(),
                error,
            })
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Some)
}

/// What a shard's summary.json says of it (`sgim experiment --shard`).
#[derive(Debug, Clone)]
struct ShardInfo {
    dir: PathBuf,
    identity: String,
    experiment: String,
    index: usize,
    count: usize,
    algorithms: Vec<String>,
    pairs: Vec<String>,
}

impl ShardInfo {
    /// The shard's summary, `None` when `dir` is not a shard's folder.
    fn read(dir: &Path) -> Result<Option<ShardInfo>, ReportError> {
        let file = dir.join("summary.json");
        if !file.is_file() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&file).map_err(|source| ReportError::Read {
            file: file.clone(),
            source,
        })?;
        let bad = |message: String| ReportError::Csv {
            file: file.clone(),
            line: 1,
            message,
        };
        let v: Value = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        let Some(shard) = v.get("shard") else {
            return Ok(None);
        };
        let number = |v: &Value, what: &str| {
            v.as_u64()
                .and_then(|n| usize::try_from(n).ok())
                .ok_or_else(|| bad(format!("`{what}` is not a count")))
        };
        let names = |v: &Value, what: &str| -> Result<Vec<String>, ReportError> {
            v.as_array()
                .and_then(|a| a.iter().map(|x| x.as_str().map(String::from)).collect())
                .ok_or_else(|| bad(format!("`{what}` is not a list of names")))
        };
        Ok(Some(ShardInfo {
            dir: dir.to_path_buf(),
            identity: v["identity"]
                .as_str()
                .ok_or_else(|| bad("no `identity`".into()))?
                .to_string(),
            experiment: v["experiment"].as_str().unwrap_or_default().to_string(),
            index: number(&shard["index"], "shard.index")?,
            count: number(&shard["count"], "shard.count")?,
            algorithms: names(&v["algorithms"], "algorithms")?,
            pairs: names(&shard["pairs"], "shard.pairs")?,
        }))
    }
}

/// The folders under `dir` that are shards, by name.
fn shard_folders(dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let entries = std::fs::read_dir(dir).map_err(|source| ReportError::Read {
        file: dir.to_path_buf(),
        source,
    })?;
    let mut out = Vec::new();
    for e in entries {
        let e = e.map_err(|source| ReportError::Read {
            file: dir.to_path_buf(),
            source,
        })?;
        let p = e.path();
        if p.is_dir() && ShardInfo::read(&p)?.is_some() {
            out.push(p);
        }
    }
    out.sort();
    Ok(out)
}

impl Data {
    /// Reads a run's or an experiment's folder: one with evaluation.csv, or the parent folder of
    /// an experiment's shards (`sgim experiment --shard I/N` into its subfolders), read together
    /// as [`Data::read_shards`] does.
    pub fn read(dir: &Path) -> Result<Data, ReportError> {
        if dir.is_dir() && !dir.join("evaluation.csv").exists() {
            let shards = shard_folders(dir)?;
            if !shards.is_empty() {
                return Data::read_shards(&shards);
            }
        }
        Data::read_one(dir)
    }

    /// Reads the folders of every shard of one experiment together: the same data as the
    /// unsharded experiment's folder, rows in its order (algorithm as the experiment file lists
    /// them, then run). Refused: a folder that is not a shard, shards of different experiments
    /// (their identities differ) or of different counts, a shard or a pair given twice, and a
    /// shard missing.
    pub fn read_shards(dirs: &[PathBuf]) -> Result<Data, ReportError> {
        let mut infos: Vec<ShardInfo> = Vec::new();
        for d in dirs {
            let info =
                ShardInfo::read(d)?.ok_or_else(|| ReportError::NotAShard { dir: d.clone() })?;
            for o in &infos {
                let mismatch = |message: String| ReportError::Shards {
                    dir: info.dir.clone(),
                    other: o.dir.clone(),
                    message,
                };
                if o.identity != info.identity {
                    return Err(mismatch(format!(
                        "shards of different experiments ({} with identity {} against {} with identity {}: another file, setup, algorithm or version)",
                        info.experiment, info.identity, o.experiment, o.identity
                    )));
                }
                if o.count != info.count {
                    return Err(mismatch(format!(
                        "shards of {} and of {}: the same experiment split two ways",
                        info.count, o.count
                    )));
                }
                if let Some(p) = info.pairs.iter().find(|p| o.pairs.contains(p)) {
                    return Err(mismatch(format!(
                        "both hold {p} (shard {} of {} given twice?)",
                        info.index, info.count
                    )));
                }
                if o.index == info.index {
                    return Err(mismatch(format!(
                        "both are shard {} of {}",
                        info.index, info.count
                    )));
                }
            }
            infos.push(info);
        }
        let Some(first) = infos.first() else {
            return Err(ReportError::MissingShards {
                count: 0,
                missing: "every shard".into(),
                given: "none".into(),
            });
        };
        let count = first.count;
        let missing: Vec<String> = (0..count)
            .filter(|i| !infos.iter().any(|s| s.index == *i))
            .map(|i| format!("{i}/{count}"))
            .collect();
        if !missing.is_empty() {
            return Err(ReportError::MissingShards {
                count,
                missing: missing.join(", "),
                given: infos
                    .iter()
                    .map(|s| format!("{} ({}/{count})", s.dir.display(), s.index))
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        let order = first.algorithms.clone();
        let mut all = Data::default();
        for s in &infos {
            let d = Data::read_one(&s.dir)?;
            all.evaluation.extend(d.evaluation);
            all.execution.extend(d.execution);
            all.choices.extend(d.choices);
            all.hierarchy.extend(d.hierarchy);
            all.routes.extend(d.routes);
            all.sizes.extend(d.sizes);
        }
        // The unsharded order: by (algorithm, run), each pair's rows as its shard wrote them.
        let rank = |a: &str, run: usize| (order.iter().position(|o| o == a), run);
        all.evaluation.sort_by_key(|r| rank(&r.algorithm, r.run));
        all.execution.sort_by_key(|r| rank(&r.algorithm, r.run));
        all.choices.sort_by_key(|r| rank(&r.algorithm, r.run));
        all.hierarchy.sort_by_key(|r| rank(&r.algorithm, r.run));
        all.routes.sort_by_key(|r| rank(&r.algorithm, r.run));
        all.sizes.sort_by_key(|r| rank(&r.algorithm, r.run));
        all.index();
        Ok(all)
    }

    /// Fills `algorithms` and `spaces` from the evaluation rows.
    fn index(&mut self) {
        self.algorithms.clear();
        self.spaces.clear();
        for r in &self.evaluation {
            if !self.algorithms.contains(&r.algorithm) {
                self.algorithms.push(r.algorithm.clone());
            }
            if r.space != "all" && !self.spaces.contains(&r.space) {
                self.spaces.push(r.space.clone());
            }
        }
        self.spaces.sort();
    }

    /// Reads one run's or experiment's folder. evaluation.csv must be there; the other files
    /// are optional (their figures are then left out).
    fn read_one(dir: &Path) -> Result<Data, ReportError> {
        let evaluation = errors(dir, "evaluation.csv")?.ok_or_else(|| ReportError::NotAResult {
            dir: dir.to_path_buf(),
        })?;
        let execution = errors(dir, "execution.csv")?.unwrap_or_default();
        let file = dir.join("choices.csv");
        let choices = rows_of(
            dir,
            "choices.csv",
            &[
                "algorithm,run,iteration,space,strategy,unanswered",
                "algorithm,run,iteration,space,strategy",
            ],
        )?
        .unwrap_or_default()
        .into_iter()
        .map(|(line, f)| {
            Ok(ChoiceRow {
                algorithm: f[0].clone(),
                run: parse(&file, line, "run", &f[1])?,
                iteration: parse(&file, line, "iteration", &f[2])?,
                space: f[3].clone(),
                strategy: f[4].clone(),
                unanswered: f.get(5).cloned().unwrap_or_default(),
            })
        })
        .collect::<Result<Vec<_>, ReportError>>()?;
        let hierarchy = route_rows(dir, "hierarchy.csv", "procedure_space")?;
        let routes = route_rows(dir, "routes.csv", "route")?;
        let file = dir.join("action_sizes.csv");
        let sizes = rows(dir, "action_sizes.csv", "algorithm,run,space,size,count")?
            .unwrap_or_default()
            .into_iter()
            .map(|(line, f)| {
                Ok(SizeRow {
                    algorithm: f[0].clone(),
                    run: parse(&file, line, "run", &f[1])?,
                    space: f[2].clone(),
                    size: parse(&file, line, "size", &f[3])?,
                    count: parse(&file, line, "count", &f[4])?,
                })
            })
            .collect::<Result<Vec<_>, ReportError>>()?;
        if evaluation.is_empty() {
            return Err(ReportError::Csv {
                file: dir.join("evaluation.csv"),
                line: 2,
                message: "no evaluation rows".into(),
            });
        }
        let mut data = Data {
            evaluation,
            execution,
            choices,
            hierarchy,
            routes,
            sizes,
            algorithms: Vec::new(),
            spaces: Vec::new(),
        };
        data.index();
        Ok(data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoted_fields_keep_their_commas() {
        assert_eq!(
            fields("SGIM-PB,0,omega3,\"omega1,omega2\",12"),
            vec!["SGIM-PB", "0", "omega3", "omega1,omega2", "12"]
        );
    }
}
