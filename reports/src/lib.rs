//! Reports: the paper's figures and tables from the CSV files of a run or an experiment folder,
//! as PNG and SVG plots and an `index.html` that shows them with their captions.
//!
//! A crate of its own (rather than a module of the `sgim` binary) so that its plotting
//! dependencies build only here, its errors are typed like every library's, and its tests read
//! CSV files with no learner involved. It reads the files `runner::outputs::csv_files` writes and
//! nothing else: a report can be made again, from results of any age, without rerunning.
//!
//! - [`data`]: the CSV files, read back with their headers checked;
//! - [`runs`]: what the run folders hold besides the CSV files: how each algorithm chooses
//!   (summary.json) and the interest map at every evaluation (run.mcap's `/interest_map`);
//! - [`stats`]: mean, standard deviation and quartiles over runs, the Mann-Whitney U test
//!   (exact with ties for small samples) and Holm's correction;
//! - [`error`]: [`ReportError`], what can go wrong;
//! - [`figures`]: evaluation over iterations (all goals and per space, coverage and execution),
//!   strategy and task choices over time, histograms of (space, strategy) choices, the discovered
//!   hierarchy with the ground truth marked, action sizes per space, the interest map over time;
//! - this module: the tables of final errors, tests and teacher shares, and the page.

pub mod data;
pub mod error;
pub mod figures;
pub mod runs;
pub mod stats;

pub use error::ReportError;

use data::{Data, ErrorRow};
use figures::Figure;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// An algorithm's final errors in one space, over its runs.
#[derive(Debug, Clone, PartialEq)]
pub struct FinalError {
    pub algorithm: String,
    /// `all` or a space name.
    pub space: String,
    pub mean: f64,
    pub std: f64,
    /// One value per run: the error at the run's last evaluation.
    pub values: Vec<f64>,
}

/// How often an algorithm's learners chose one teacher for the goals of one space, among all
/// their imitation choices there (answered or not): the paper's "teacher most requested" per
/// space (sections 5.3.1 and 5.4), summed over runs.
#[derive(Debug, Clone, PartialEq)]
pub struct TeacherShare {
    pub algorithm: String,
    pub space: String,
    pub teacher: String,
    /// Episodes that chose this teacher for this space.
    pub choices: usize,
    /// `choices` over every imitation choice of the algorithm for this space.
    pub share: f64,
    /// Of `choices`, those the teacher gave no demonstration for.
    pub unanswered: usize,
}

/// The teacher shares of every algorithm that imitates, in the order of the algorithms, then
/// of the spaces, then of the teachers' names.
pub fn teacher_shares(data: &Data) -> Vec<TeacherShare> {
    // Keyed by the algorithm's and the space's places in `data` first, for the order.
    let pos = |v: &[String], x: &str| v.iter().position(|y| y == x).unwrap_or(v.len());
    // (algorithm's place, space's place, algorithm, space, teacher) -> (choices, unanswered)
    type Key<'a> = (usize, usize, &'a str, &'a str, &'a str);
    let mut counts: BTreeMap<Key, (usize, usize)> = BTreeMap::new();
    let mut totals: BTreeMap<(&str, &str), usize> = BTreeMap::new();
    for c in &data.choices {
        if let Some(t) = c.teacher() {
            let (a, s) = (c.algorithm.as_str(), c.space.as_str());
            let key = (pos(&data.algorithms, a), pos(&data.spaces, s), a, s, t);
            let e = counts.entry(key).or_default();
            e.0 += 1;
            e.1 += usize::from(!c.unanswered.is_empty());
            *totals.entry((a, s)).or_default() += 1;
        }
    }
    counts
        .into_iter()
        .map(|((_, _, a, s, t), (n, unanswered))| TeacherShare {
            algorithm: a.to_string(),
            space: s.to_string(),
            teacher: t.to_string(),
            choices: n,
            share: n as f64 / totals[&(a, s)] as f64,
            unanswered,
        })
        .collect()
}

/// A Mann-Whitney U test of two algorithms' final errors in one space.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    pub a: String,
    pub b: String,
    pub space: String,
    pub test: stats::MannWhitney,
    /// `test.p` after Holm's correction across every comparison of the report.
    pub p_holm: f64,
    /// Runs of `a` and of `b`.
    pub runs: (usize, usize),
    /// Whether `a`'s median final error is below `b`'s.
    pub a_lower: bool,
}

/// The smallest two-sided p an exact test of samples of n1 and n2 values can give: 2 / C(n1 +
/// n2, n1), when the samples are apart with no ties (ties only raise it).
pub fn smallest_exact_p(n1: usize, n2: usize) -> f64 {
    // C(n1 + n2, n1) as a product of ratios, each step an exact binomial.
    let c = (1..=n1).fold(1.0, |c, k| c * (n2 + k) as f64 / k as f64);
    (2.0 / c).min(1.0)
}

/// What a report holds, as written.
#[derive(Debug, Clone)]
pub struct Report {
    pub out: PathBuf,
    pub figures: Vec<Figure>,
    pub final_errors: Vec<FinalError>,
    pub comparisons: Vec<Comparison>,
    /// Figures the data could not support, and why.
    pub left_out: Vec<String>,
}

fn register_font() -> Result<(), ReportError> {
    static FONT: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *FONT.get_or_init(|| {
        plotters::style::register_font(
            "sans-serif",
            plotters::style::FontStyle::Normal,
            dejavu::sans::regular(),
        )
        .is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(ReportError::Font)
    }
}

/// Each run's error at its last evaluation, per algorithm and space ("all" first).
pub fn final_errors(
    rows: &[ErrorRow],
    algorithms: &[String],
    spaces: &[String],
) -> Vec<FinalError> {
    let mut last: BTreeMap<(&str, usize), usize> = BTreeMap::new();
    for r in rows {
        let e = last.entry((&r.algorithm, r.run)).or_default();
        *e = (*e).max(r.iteration);
    }
    let mut out = Vec::new();
    for a in algorithms {
        for s in std::iter::once(&"all".to_string()).chain(spaces) {
            let values: Vec<f64> = rows
                .iter()
                .filter(|r| {
                    &r.algorithm == a
                        && &r.space == s
                        && last.get(&(r.algorithm.as_str(), r.run)) == Some(&r.iteration)
                })
                .map(|r| r.error)
                .collect();
            if values.is_empty() {
                continue;
            }
            let (mean, std) = stats::mean_std(&values);
            out.push(FinalError {
                algorithm: a.clone(),
                space: s.clone(),
                mean,
                std,
                values,
            });
        }
    }
    out
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        s[n / 2]
    } else {
        (s[n / 2 - 1] + s[n / 2]) / 2.0
    }
}

/// Mann-Whitney tests between every pair of algorithms, per space, their p-values corrected
/// together (Holm): the report's table is one family of tests.
pub fn comparisons(finals: &[FinalError], algorithms: &[String]) -> Vec<Comparison> {
    let mut out = Vec::new();
    for (i, a) in algorithms.iter().enumerate() {
        for b in &algorithms[i + 1..] {
            for fa in finals.iter().filter(|f| &f.algorithm == a) {
                let Some(fb) = finals
                    .iter()
                    .find(|f| &f.algorithm == b && f.space == fa.space)
                else {
                    continue;
                };
                if let Some(test) = stats::mann_whitney(&fa.values, &fb.values) {
                    out.push(Comparison {
                        a: a.clone(),
                        b: b.clone(),
                        space: fa.space.clone(),
                        test,
                        p_holm: test.p,
                        runs: (fa.values.len(), fb.values.len()),
                        a_lower: median(&fa.values) < median(&fb.values),
                    });
                }
            }
        }
    }
    let p: Vec<f64> = out.iter().map(|c| c.test.p).collect();
    for (c, adjusted) in out.iter_mut().zip(stats::holm(&p)) {
        c.p_holm = adjusted;
    }
    out
}

fn write_file(file: PathBuf, text: &str) -> Result<(), ReportError> {
    std::fs::write(&file, text).map_err(|source| ReportError::Write { file, source })
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Makes the report of the run or experiment folder `dir` into `out`: every figure the data
/// supports (PNG and SVG), final_errors.csv, mann_whitney.csv and index.html.
pub fn write(dir: &Path, out: &Path) -> Result<Report, ReportError> {
    write_data(dir, Data::read(dir)?, out)
}

/// [`write`] of the folders of every shard of one experiment, read together
/// ([`Data::read_shards`]); `label` names them in index.html.
pub fn write_shards(dirs: &[PathBuf], label: &Path, out: &Path) -> Result<Report, ReportError> {
    write_data(label, Data::read_shards(dirs)?, out)
}

fn write_data(dir: &Path, data: Data, out: &Path) -> Result<Report, ReportError> {
    let run_files = runs::read(dir);
    register_font()?;
    std::fs::create_dir_all(out).map_err(|source| ReportError::Write {
        file: out.to_path_buf(),
        source,
    })?;
    let mut figures = Vec::new();
    let mut left_out = Vec::new();
    figures.extend(figures::evaluation(
        out,
        &data,
        &data.evaluation,
        "coverage",
    )?);
    let exec = figures::evaluation(out, &data, &data.execution, "execution")?;
    if exec.is_empty() {
        left_out.push("execution errors: execution.csv is empty or absent".into());
    }
    figures.extend(exec);
    let over_time = figures::choices_over_time(out, &data, &run_files)?;
    if over_time.len() == 1 {
        left_out.push(
            "task choices over time: every algorithm that chose draws its goal spaces at random"
                .into(),
        );
    }
    for (name, f) in [
        (
            "strategy and task choices: no learning algorithm's choices (choices.csv)",
            over_time,
        ),
        (
            "(space, strategy) histograms: no choices (choices.csv)",
            figures::choice_histograms(out, &data)?,
        ),
        (
            "discovered hierarchy: no algorithm stores a procedure for a complex space (hierarchy.csv)",
            figures::hierarchy(out, &data)?,
        ),
        (
            "action sizes: action_sizes.csv is empty or absent",
            figures::action_sizes(out, &data)?,
        ),
        (
            "interest map over time: no run of an algorithm that chooses by interest has a record with /interest_map (run.mcap; --no-record writes none)",
            figures::interest_map(out, &data, &run_files)?,
        ),
    ] {
        if f.is_empty() {
            left_out.push(name.to_string());
        }
        figures.extend(f);
    }
    for p in &run_files.problems {
        left_out.push(format!("unreadable, skipped: {p}"));
    }
    let finals = final_errors(&data.evaluation, &data.algorithms, &data.spaces);
    let exec_finals = final_errors(&data.execution, &data.algorithms, &data.spaces);
    let tests = comparisons(&finals, &data.algorithms);
    if data.algorithms.len() < 2 {
        left_out.push("significance tests: they need two algorithms".into());
    }
    let mut csv = String::from("kind,algorithm,space,mean,std,runs\n");
    for (kind, fs) in [("coverage", &finals), ("execution", &exec_finals)] {
        for f in fs {
            let _ = writeln!(
                csv,
                "{kind},{},{},{},{},{}",
                f.algorithm,
                f.space,
                f.mean,
                f.std,
                f.values.len()
            );
        }
    }
    write_file(out.join("final_errors.csv"), &csv)?;
    let mut csv = String::from("a,b,space,u,p,exact,a_lower,p_holm\n");
    for c in &tests {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{}",
            c.a, c.b, c.space, c.test.u, c.test.p, c.test.exact, c.a_lower, c.p_holm
        );
    }
    write_file(out.join("mann_whitney.csv"), &csv)?;
    let shares = teacher_shares(&data);
    let mut csv = String::from("algorithm,space,teacher,choices,share,unanswered\n");
    for t in &shares {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{}",
            t.algorithm, t.space, t.teacher, t.choices, t.share, t.unanswered
        );
    }
    write_file(out.join("teacher_shares.csv"), &csv)?;
    let html = page(
        dir,
        &data,
        &figures,
        &finals,
        &exec_finals,
        &tests,
        &shares,
        &left_out,
    );
    write_file(out.join("index.html"), &html)?;
    Ok(Report {
        out: out.to_path_buf(),
        figures,
        final_errors: finals,
        comparisons: tests,
        left_out,
    })
}

fn finals_table(html: &mut String, finals: &[FinalError], data: &Data) {
    let spaces: Vec<String> = std::iter::once("all".to_string())
        .chain(data.spaces.iter().cloned())
        .filter(|s| finals.iter().any(|f| &f.space == s))
        .collect();
    html.push_str("<table><tr><th>algorithm</th><th>runs</th>");
    for s in &spaces {
        let _ = write!(html, "<th>{}</th>", escape(s));
    }
    html.push_str("</tr>\n");
    for a in &data.algorithms {
        let row: Vec<&FinalError> = finals.iter().filter(|f| &f.algorithm == a).collect();
        let Some(first) = row.first() else { continue };
        let _ = write!(
            html,
            "<tr><td>{}</td><td>{}</td>",
            escape(a),
            first.values.len()
        );
        for s in &spaces {
            match row.iter().find(|f| &f.space == s) {
                Some(f) => {
                    // The lowest mean of the column in bold.
                    let best = finals
                        .iter()
                        .filter(|g| &g.space == s)
                        .all(|g| g.mean >= f.mean);
                    let cell = format!("{:.4} ± {:.4}", f.mean, f.std);
                    if best {
                        let _ = write!(html, "<td><b>{cell}</b></td>");
                    } else {
                        let _ = write!(html, "<td>{cell}</td>");
                    }
                }
                None => html.push_str("<td></td>"),
            }
        }
        html.push_str("</tr>\n");
    }
    html.push_str("</table>\n");
}

/// Per algorithm, the share of each teacher among the imitation choices of each space.
fn shares_table(h: &mut String, shares: &[TeacherShare]) {
    h.push_str("<h2>Teachers chosen</h2>\n<p>For the goals of each outcome space, the share of each teacher among the imitation choices, over every run (the paper's sections 5.3.1 and 5.4: the teacher most requested for a space should be its expert). A choice counts whether the teacher answered or not; in parentheses, the part of them it gave no demonstration for (it refuses a goal outside its domain; a fleet teacher may also fail). <b>Bold</b>: the most chosen teacher of the space. Also in <a href=\"teacher_shares.csv\">teacher_shares.csv</a>.</p>\n");
    let mut algorithms: Vec<&str> = Vec::new();
    for t in shares {
        if !algorithms.contains(&t.algorithm.as_str()) {
            algorithms.push(&t.algorithm);
        }
    }
    for a in algorithms {
        let of: Vec<&TeacherShare> = shares.iter().filter(|t| t.algorithm == a).collect();
        let mut spaces: Vec<&str> = Vec::new();
        let mut teachers: Vec<&str> = Vec::new();
        for t in &of {
            if !spaces.contains(&t.space.as_str()) {
                spaces.push(&t.space);
            }
            if !teachers.contains(&t.teacher.as_str()) {
                teachers.push(&t.teacher);
            }
        }
        teachers.sort_unstable();
        let _ = write!(h, "<h3>{}</h3>\n<table><tr><th>teacher</th>", escape(a));
        for s in &spaces {
            let _ = write!(h, "<th>{}</th>", escape(s));
        }
        h.push_str("</tr>\n");
        for teacher in &teachers {
            let _ = write!(h, "<tr><td>{}</td>", escape(teacher));
            for s in &spaces {
                let best = of
                    .iter()
                    .filter(|t| t.space == *s)
                    .map(|t| t.choices)
                    .max()
                    .unwrap_or(0);
                match of.iter().find(|t| t.space == *s && t.teacher == *teacher) {
                    Some(t) => {
                        let cell = format!(
                            "{:.0} % ({:.0} %)",
                            100.0 * t.share,
                            100.0 * t.unanswered as f64 / t.choices as f64
                        );
                        if t.choices == best {
                            let _ = write!(h, "<td><b>{cell}</b></td>");
                        } else {
                            let _ = write!(h, "<td>{cell}</td>");
                        }
                    }
                    None => h.push_str("<td></td>"),
                }
            }
            h.push_str("</tr>\n");
        }
        h.push_str("</table>\n");
    }
}

/// The significance level of the report's table: a comparison is shown in bold when its
/// Holm-adjusted p is below it.
pub const ALPHA: f64 = 0.05;

/// A p-value with 2 significant digits: 0.31, 0.0079, 1.1e-5.
fn p_text(p: f64) -> String {
    if p >= 0.001 {
        let digits = (1.0 - p.log10().floor()).max(2.0) as usize;
        format!("{p:.digits$}")
    } else {
        format!("{p:.1e}")
    }
}

/// What the table of tests holds and how to read it, with the smallest p-values its samples
/// allow.
fn significance_text(h: &mut String, tests: &[Comparison]) {
    let m = tests.len();
    let floor = tests
        .iter()
        .filter(|t| t.test.exact)
        .map(|t| smallest_exact_p(t.runs.0, t.runs.1))
        .fold(f64::INFINITY, f64::min);
    let _ = write!(
        h,
        "<p>Two-sided Mann-Whitney U tests of the final coverage errors between every pair of algorithms, per space. p is exact when n1 n2 &le; {max}: U's distribution over every split of the pooled runs, counted with the pooled sample's ties (an algorithm stuck at 5 in a space ties all its runs there), twice its smaller tail at the observed U; above that, the normal approximation with tie and continuity corrections, marked. The {m} tests of the table are one family: <b>Holm</b> is p after Holm's step-down correction across all of them (the i-th smallest p of m multiplied by m - i + 1, never below the one before), which keeps the chance of any false finding in the table below the level. <b>Bold</b>: Holm-adjusted p &lt; {ALPHA}, with the algorithm of the lower median named. ",
        max = stats::EXACT_MAX,
    );
    if floor.is_finite() {
        let holm_floor = (floor * m as f64).min(1.0);
        let _ = write!(
            h,
            "With these runs no exact p can be below {} (2 / C(n1 + n2, n1), samples apart with no ties: 0.0079 for 5 runs each, 1.1e-5 for 10), so no Holm-adjusted p below {}",
            p_text(floor),
            p_text(holm_floor)
        );
        if holm_floor >= ALPHA {
            let _ = write!(
                h,
                ": no difference can reach the level here, however large; more runs can"
            );
        }
        h.push_str(". ");
    }
    h.push_str("Also in <a href=\"mann_whitney.csv\">mann_whitney.csv</a> (p_holm).</p>\n");
}

#[allow(clippy::too_many_arguments)]
fn page(
    dir: &Path,
    data: &Data,
    figures: &[Figure],
    finals: &[FinalError],
    exec_finals: &[FinalError],
    tests: &[Comparison],
    shares: &[TeacherShare],
    left_out: &[String],
) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>SGIM report: {src}</title>
<style>
body {{ font-family: sans-serif; max-width: 1200px; margin: 2em auto; padding: 0 1em; color: #222; }}
figure {{ margin: 2em 0; }} img {{ max-width: 100%; border: 1px solid #ddd; }}
figcaption {{ color: #444; margin-top: .5em; }}
table {{ border-collapse: collapse; margin: 1em 0; }} td, th {{ border: 1px solid #ccc; padding: .3em .6em; text-align: right; }}
th {{ background: #f4f4f4; }} td:first-child {{ text-align: left; }}
</style></head><body>
<h1>SGIM report</h1>
<p>From <code>{src}</code>: {algs}; outcome spaces {spaces}. Each figure links to its SVG.</p>
"#,
        src = escape(&dir.display().to_string()),
        algs = escape(&data.algorithms.join(", ")),
        spaces = escape(&data.spaces.join(", ")),
    );
    h.push_str("<h2>Final errors</h2>\n<p>Coverage error at each run's last evaluation (the paper's measure), mean ± standard deviation over runs; the lowest of each column in bold. Also in <a href=\"final_errors.csv\">final_errors.csv</a>.</p>\n");
    finals_table(&mut h, finals, data);
    if !exec_finals.is_empty() {
        h.push_str("<p>Execution error (the inverse model's actions executed) at the last evaluation:</p>\n");
        finals_table(&mut h, exec_finals, data);
    }
    h.push_str("<h2>Significance</h2>\n");
    if tests.is_empty() {
        h.push_str("<p>No test: they need two algorithms with final errors.</p>\n");
    } else {
        significance_text(&mut h, tests);
        let spaces: Vec<String> = std::iter::once("all".to_string())
            .chain(data.spaces.iter().cloned())
            .filter(|s| tests.iter().any(|t| &t.space == s))
            .collect();
        h.push_str("<table><tr><th>pair</th>");
        for s in &spaces {
            let _ = write!(h, "<th>{}</th>", escape(s));
        }
        h.push_str("</tr>\n");
        let mut pairs: Vec<(&str, &str)> = Vec::new();
        for t in tests {
            if !pairs.contains(&(t.a.as_str(), t.b.as_str())) {
                pairs.push((&t.a, &t.b));
            }
        }
        for (a, b) in pairs {
            let _ = write!(h, "<tr><td>{} vs {}</td>", escape(a), escape(b));
            for s in &spaces {
                match tests.iter().find(|t| t.a == a && t.b == b && &t.space == s) {
                    Some(t) => {
                        let lower = if t.a_lower { a } else { b };
                        let cell = format!(
                            "U = {}, p = {}{}, Holm {}",
                            t.test.u,
                            p_text(t.test.p),
                            if t.test.exact {
                                ""
                            } else {
                                " (normal approx.)"
                            },
                            p_text(t.p_holm)
                        );
                        if t.p_holm < ALPHA {
                            let _ = write!(h, "<td><b>{cell}</b> ({} lower)</td>", escape(lower));
                        } else {
                            let _ = write!(h, "<td>{cell}</td>");
                        }
                    }
                    None => h.push_str("<td></td>"),
                }
            }
            h.push_str("</tr>\n");
        }
        h.push_str("</table>\n");
    }
    if !shares.is_empty() {
        shares_table(&mut h, shares);
    }
    h.push_str("<h2>Figures</h2>\n");
    for f in figures {
        let _ = writeln!(
            h,
            "<figure id=\"{stem}\"><h3>{title}</h3><a href=\"{stem}.svg\"><img src=\"{stem}.png\" alt=\"{title}\"></a><figcaption>{caption}</figcaption></figure>",
            stem = escape(&f.stem),
            title = escape(&f.title),
            caption = escape(&f.caption),
        );
    }
    if !left_out.is_empty() {
        h.push_str("<h2>Left out</h2>\n<ul>\n");
        for l in left_out {
            let _ = writeln!(h, "<li>{}</li>", escape(l));
        }
        h.push_str("</ul>\n");
    }
    h.push_str("</body></html>\n");
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    fn folder(name: &str, choices: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("sgim-reports-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("evaluation.csv"),
            "algorithm,run,iteration,space,error\nA,0,0,all,1\nA,0,0,omega1,1\nA,0,0,omega3,1\n",
        )
        .unwrap();
        std::fs::write(dir.join("choices.csv"), choices).unwrap();
        dir
    }

    #[test]
    fn teacher_shares_count_answered_and_refused_choices_per_space() {
        let dir = folder(
            "shares",
            "algorithm,run,iteration,space,strategy,unanswered\n\
             A,0,1,omega1,T1,\n\
             A,0,2,omega1,T1,\n\
             A,0,3,omega1,autonomous_action,T3\n\
             A,0,4,omega1,autonomous_action,\n\
             A,1,1,omega3,T3,\n\
             A,1,2,omega3,autonomous_procedure,\n",
        );
        let shares = teacher_shares(&Data::read(&dir).unwrap());
        let got: Vec<(&str, &str, usize, usize)> = shares
            .iter()
            .map(|t| {
                (
                    t.space.as_str(),
                    t.teacher.as_str(),
                    t.choices,
                    t.unanswered,
                )
            })
            .collect();
        assert_eq!(
            got,
            [
                ("omega1", "T1", 2, 0),
                ("omega1", "T3", 1, 1),
                ("omega3", "T3", 1, 0)
            ]
        );
        assert!((shares[0].share - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(shares[2].share, 1.0);
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn choices_from_before_the_unanswered_column_still_read() {
        let dir = folder(
            "old-choices",
            "algorithm,run,iteration,space,strategy\nA,0,1,omega1,T1\n",
        );
        let shares = teacher_shares(&Data::read(&dir).unwrap());
        assert_eq!(shares.len(), 1);
        assert_eq!((shares[0].choices, shares[0].unanswered), (1, 0));
        std::fs::remove_dir_all(dir).unwrap();
    }
}
