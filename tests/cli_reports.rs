//! `sgim report`, the report at the end of `sgim experiment`, and `sgim record`: every figure is
//! there in PNG and SVG, index.html references only files that exist and are not empty, every
//! table of the page and every CSV file of the report parses, bad folders and files are refused
//! without a panic.

mod support;

use serde_json::Value;
use std::path::Path;
use support::{ok, refused, root, sgim, Scratch};

const FIGURES: [&str; 10] = [
    "evaluation",
    "evaluation_per_space",
    "execution",
    "execution_per_space",
    "strategies",
    "tasks",
    "choices",
    "hierarchy",
    "action_sizes",
    "interest_map",
];

/// Every `src="..."` and `href="..."` of a page, relative to its folder, exists; returns them.
fn references_exist(report: &Path) -> Vec<String> {
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    let mut refs = Vec::new();
    for attr in ["src=\"", "href=\""] {
        let mut rest = html.as_str();
        while let Some(i) = rest.find(attr) {
            rest = &rest[i + attr.len()..];
            let end = rest.find('"').unwrap();
            refs.push(rest[..end].to_string());
            rest = &rest[end..];
        }
    }
    for r in &refs {
        assert!(
            !r.contains("://"),
            "{r}: the report refers to nothing outside"
        );
        let len = std::fs::metadata(report.join(r))
            .unwrap_or_else(|e| panic!("index.html refers to {r}, which does not exist: {e}"))
            .len();
        assert!(len > 0, "index.html refers to {r}, which is empty");
    }
    refs
}

/// The text of an HTML fragment without its tags and with its entities read.
fn text(html: &str) -> String {
    let mut out = String::new();
    let mut in_tag = false;
    for c in html.chars() {
        match c {
            '<' => in_tag = true,
            '>' => in_tag = false,
            c if !in_tag => out.push(c),
            _ => {}
        }
    }
    out.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&amp;", "&")
        .trim()
        .to_string()
}

/// Every `<table>` of a page as rows of cell texts, after checking that each row has as many
/// cells as the header.
fn tables(html: &str) -> Vec<Vec<Vec<String>>> {
    let mut out = Vec::new();
    for t in html.split("<table>").skip(1) {
        let t = &t[..t.find("</table>").expect("a table ends")];
        let rows: Vec<Vec<String>> = t
            .split("<tr>")
            .skip(1)
            .map(|row| {
                let row = &row[..row.find("</tr>").expect("a row ends")];
                row.split("<t")
                    .skip(1)
                    .map(|cell| {
                        let body = &cell[cell.find('>').unwrap() + 1..];
                        let end = body.find("</td>").or_else(|| body.find("</th>")).unwrap();
                        text(&body[..end])
                    })
                    .collect()
            })
            .collect();
        assert!(rows.len() >= 2, "a table has a header and a row: {t}");
        for r in &rows {
            assert_eq!(
                r.len(),
                rows[0].len(),
                "{r:?} against the header {:?}",
                rows[0]
            );
        }
        out.push(rows);
    }
    out
}

fn number(s: &str) -> f64 {
    s.trim()
        .parse()
        .unwrap_or_else(|_| panic!("`{s}` is not a number"))
}

/// A cell of the tests' table: (U, p, Holm-adjusted p).
fn test_cell(cell: &str) -> (f64, f64, f64) {
    // "U = 0, p = 0.33, Holm 1.00" with " (normal approx.)" after p, and " (A lower)" in bold.
    let cell = cell.replace(" (normal approx.)", "");
    let parts: Vec<&str> = cell.split(", ").collect();
    assert_eq!(parts.len(), 3, "{cell}");
    let u = number(parts[0].strip_prefix("U = ").unwrap());
    let p = number(parts[1].strip_prefix("p = ").unwrap());
    let holm = parts[2].strip_prefix("Holm ").unwrap();
    let holm = number(holm.split(" (").next().unwrap());
    (u, p, holm)
}

/// Every row of a CSV file of the report, after checking its header and field counts.
fn csv(report: &Path, name: &str, header: &str) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(report.join(name)).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(header), "{name}");
    let n = header.split(',').count();
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    assert!(!rows.is_empty(), "{name} has rows");
    for r in &rows {
        assert_eq!(r.len(), n, "{name}: {r:?}");
    }
    rows
}

/// Every table of the page and every CSV file of the report parses, and their values agree.
fn tables_parse(report: &Path, algorithms: &[&str]) {
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    let all = tables(&html);
    // Final coverage errors, final execution errors, the tests, one table of teacher shares
    // per algorithm that imitates.
    assert!(all.len() >= 3, "{} tables", all.len());
    for finals in &all[..2] {
        assert_eq!(finals[0][..2], ["algorithm", "runs"]);
        assert_eq!(finals.len(), 1 + algorithms.len());
        for row in &finals[1..] {
            assert!(algorithms.contains(&row[0].as_str()), "{row:?}");
            assert_eq!(number(&row[1]), 2.0);
            for cell in &row[2..] {
                let (m, s) = cell.split_once(" ± ").unwrap_or_else(|| panic!("{cell}"));
                let (m, s) = (number(m), number(s));
                assert!((0.0..=5.0).contains(&m) && s >= 0.0, "{cell}");
            }
        }
    }
    let tests = &all[2];
    assert_eq!(tests[0][0], "pair");
    let pairs = algorithms.len() * (algorithms.len() - 1) / 2;
    assert_eq!(tests.len(), 1 + pairs);
    for row in &tests[1..] {
        for cell in &row[1..] {
            let (u, p, holm) = test_cell(cell);
            assert!((0.0..=2.0).contains(&u), "2 runs each: U <= 2 ({cell})");
            // 2 runs each: no p below 2 / C(4, 2), shown with 2 digits (0.33).
            assert!((0.33..=1.0).contains(&p), "{cell}");
            assert!(holm >= p && holm <= 1.0, "{cell}");
        }
    }
    for shares in &all[3..] {
        assert_eq!(shares[0][0], "teacher");
        for cell in shares[1..].iter().flat_map(|r| &r[1..]) {
            if cell.is_empty() {
                continue;
            }
            // "53 % (2 %)"
            let (share, refused) = cell.split_once(" % (").unwrap_or_else(|| panic!("{cell}"));
            assert!((0.0..=100.0).contains(&number(share)), "{cell}");
            let refused = number(refused.strip_suffix(" %)").unwrap());
            assert!((0.0..=100.0).contains(&refused), "{cell}");
        }
    }
    for row in csv(
        report,
        "final_errors.csv",
        "kind,algorithm,space,mean,std,runs",
    ) {
        assert!(row[0] == "coverage" || row[0] == "execution", "{row:?}");
        assert!(algorithms.contains(&row[1].as_str()), "{row:?}");
        assert!(number(&row[3]) >= 0.0 && number(&row[4]) >= 0.0);
        assert_eq!(number(&row[5]), 2.0);
    }
    let mw = csv(
        report,
        "mann_whitney.csv",
        "a,b,space,u,p,exact,a_lower,p_holm",
    );
    assert_eq!(mw.len(), (tests.len() - 1) * (tests[0].len() - 1));
    for row in mw {
        let (p, holm) = (number(&row[4]), number(&row[7]));
        assert!(p > 0.0 && p <= 1.0 && holm >= p && holm <= 1.0, "{row:?}");
        assert_eq!(row[5], "true", "2 runs each: exact");
        assert!(row[6] == "true" || row[6] == "false");
    }
    for row in csv(
        report,
        "teacher_shares.csv",
        "algorithm,space,teacher,choices,share,unanswered",
    ) {
        assert!(number(&row[3]) >= number(&row[5]), "{row:?}");
        assert!((0.0..=1.0).contains(&number(&row[4])), "{row:?}");
    }
}

fn figure_files_are_pictures(report: &Path, stem: &str) {
    let png = std::fs::read(report.join(format!("{stem}.png"))).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "{stem}.png is a PNG");
    let svg = std::fs::read_to_string(report.join(format!("{stem}.svg"))).unwrap();
    assert!(svg.starts_with("<svg"), "{stem}.svg is an SVG");
}

#[test]
fn an_experiment_ends_with_its_report_and_its_records() {
    let s = Scratch::new("report-exp");
    let setup = root().join("configs/setups/simulation.toml");
    let f = s.write(
        "e.toml",
        &format!(
            "setup = {:?}\nalgorithms = [\"SGIM-PB\", \"IM-PB\", \"RandomAction\", \"Teachers\"]\nruns = 2\niterations = 400\nevaluate_every = 100\nseed = 1\nexecution_sample = 5\n\n[record]\ntrace_every = 200\n",
            setup.to_string_lossy()
        ),
    );
    let out = s.path("o");
    let o = sgim(&["experiment", &f, "--out", &out]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stdout).contains("report/index.html"));
    let report = Path::new(&out).join("report");
    for stem in FIGURES {
        figure_files_are_pictures(&report, stem);
    }
    let refs = references_exist(&report);
    for stem in FIGURES {
        assert!(
            refs.contains(&format!("{stem}.png")) && refs.contains(&format!("{stem}.svg")),
            "index.html shows {stem}"
        );
    }
    let tests = std::fs::read_to_string(report.join("mann_whitney.csv")).unwrap();
    assert!(tests.contains("SGIM-PB,IM-PB,all,"), "{tests}");
    tables_parse(&report, &["SGIM-PB", "IM-PB", "RandomAction", "Teachers"]);
    // Where an algorithm has no panel, the caption says why: Teachers chooses nothing, and
    // RandomAction draws its goal spaces at random, so the tasks figure leaves it out.
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    let caption = |stem: &str| {
        let at = html.find(&format!("<figure id=\"{stem}\">")).unwrap();
        let rest = &html[at..];
        text(&rest[rest.find("<figcaption>").unwrap()..rest.find("</figcaption>").unwrap()])
    };
    assert!(
        caption("strategies").contains("No panel for Teachers"),
        "{}",
        caption("strategies")
    );
    let tasks = caption("tasks");
    assert!(
        tasks.contains("No panel for RandomAction: it draws its goal space uniformly at random")
            && tasks.contains("Teachers"),
        "{tasks}"
    );
    let interest = caption("interest_map");
    assert!(
        interest.contains("No panel for RandomAction") && interest.contains("Teachers"),
        "{interest}"
    );
    assert!(
        html.contains("no Holm-adjusted p below 1.00"),
        "the page states the floor"
    );
    // Each run's summary.json has the record section `sgim run` writes, and how it chooses.
    for (run, choice) in [("SGIM-PB-0", "interest"), ("Teachers-1", "random")] {
        let file = Path::new(&out).join("runs").join(run).join("summary.json");
        let v: Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
        for k in [
            "file",
            "bytes",
            "traced_episodes",
            "writer_cpu_seconds",
            "learner_seconds",
        ] {
            assert!(v["record"].get(k).is_some(), "{run}: record.{k} in {v}");
        }
        assert!(v["record"]["bytes"].as_u64().unwrap() > 0);
        assert_eq!(v["choice"], choice, "{run}");
    }
    let finals = std::fs::read_to_string(report.join("final_errors.csv")).unwrap();
    assert!(finals.contains("coverage,SGIM-PB,all,"), "{finals}");
    for run in ["SGIM-PB-0", "SGIM-PB-1", "IM-PB-0", "Teachers-1"] {
        let mcap = Path::new(&out).join("runs").join(run).join("run.mcap");
        let bytes = std::fs::read(&mcap).unwrap_or_else(|e| panic!("{}: {e}", mcap.display()));
        assert!(
            bytes.starts_with(b"\x89MCAP0\r\n"),
            "{run}/run.mcap is MCAP"
        );
    }
    // --no-record --no-report: neither.
    let out2 = s.path("o2");
    ok(&sgim(&[
        "experiment",
        &f,
        "--out",
        &out2,
        "--no-record",
        "--no-report",
    ]));
    assert!(!Path::new(&out2).join("report").exists());
    assert!(!Path::new(&out2).join("runs/SGIM-PB-0/run.mcap").exists());
    assert!(Path::new(&out2)
        .join("runs/SGIM-PB-0/evaluation.csv")
        .exists());
}

#[test]
fn a_run_folder_reports_what_its_data_supports() {
    let s = Scratch::new("report-run");
    let run = s.path("run");
    ok(&sgim(&[
        "run",
        "--setup",
        "configs/setups/planar-arm.toml",
        "--algorithm",
        "GoalBabbling",
        "--iterations",
        "300",
        "--evaluate-every",
        "100",
        "--seed",
        "2",
        "--out",
        &run,
    ]));
    let rep = s.path("rep");
    let o = sgim(&["report", &run, "--out", &rep]);
    ok(&o);
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    let figures: Vec<&str> = v["figures"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_str)
        .collect();
    for stem in [
        "evaluation",
        "evaluation_per_space",
        "strategies",
        "tasks",
        "choices",
        "action_sizes",
    ] {
        assert!(figures.contains(&stem), "{stem} in {figures:?}");
        figure_files_are_pictures(Path::new(&rep), stem);
    }
    assert!(
        !figures.contains(&"hierarchy"),
        "the planar arm has no complex space"
    );
    let left_out = v["left_out"].to_string();
    assert!(
        left_out.contains("hierarchy") && left_out.contains("two algorithms"),
        "{left_out}"
    );
    references_exist(Path::new(&rep));
    // The default folder is DIR/report.
    ok(&sgim(&["report", &run]));
    assert!(Path::new(&run).join("report/index.html").is_file());
}

#[test]
fn bad_folders_are_refused() {
    let s = Scratch::new("report-bad");
    refused(
        &["report", &s.path("nothing-here")],
        &["nothing-here", "evaluation.csv"],
    );
    std::fs::create_dir_all(s.path("bad")).unwrap();
    s.write(
        "bad/evaluation.csv",
        "algorithm,run,iteration,space,error\nA,0,zero,all,1.0\n",
    );
    refused(
        &["report", &s.path("bad")],
        &["evaluation.csv", "line 2", "zero"],
    );
    s.write("bad/evaluation.csv", "something,else\n");
    refused(&["report", &s.path("bad")], &["evaluation.csv", "header"]);
    s.write(
        "bad/evaluation.csv",
        "algorithm,run,iteration,space,error\nA,0,1,all,NaN\n",
    );
    refused(
        &["report", &s.path("bad")],
        &["evaluation.csv", "not finite"],
    );
}

#[test]
fn sgim_record_writes_one_action_with_its_replay() {
    let s = Scratch::new("record");
    let action = s.write(
        "a.json",
        r#"{"primitives": [[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], [0.2, -0.5, 0.1, 0.3, 0, 0, 0, 0.4, 0, 0, 0, 0, 0, 0]]}"#,
    );
    let out = s.path("a.mcap");
    let o = sgim(&[
        "record",
        "--setup",
        "configs/setups/simulation.toml",
        "--action",
        &action,
        "--out",
        &out,
    ]);
    ok(&o);
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["replayed_in_3d"], true);
    assert_eq!(v["messages"]["/episodes"], 1);
    assert!(v["messages"]["/tf"].as_u64().unwrap() > 1);
    assert!(std::fs::read(&out).unwrap().starts_with(b"\x89MCAP0\r\n"));
    let short = s.write("short.json", r#"{"primitives": [[0, 0, 0]]}"#);
    refused(
        &[
            "record",
            "--setup",
            "configs/setups/simulation.toml",
            "--action",
            &short,
            "--out",
            &out,
        ],
        &["short.json"],
    );
    refused(
        &[
            "record",
            "--setup",
            "configs/setups/simulation.toml",
            "--action",
            &action,
            "--out",
            &s.path("no/such/folder/a.mcap"),
        ],
        &["a.mcap"],
    );
}
