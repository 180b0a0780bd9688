//! `sgim report`, the report at the end of `sgim experiment`, and `sgim record`: every figure is
//! there in PNG and SVG, index.html references only files that exist, bad folders and files are
//! refused without a panic.

mod support;

use serde_json::Value;
use std::path::Path;
use support::{ok, refused, root, sgim, Scratch};

const FIGURES: [&str; 9] = [
    "evaluation",
    "evaluation_per_space",
    "execution",
    "execution_per_space",
    "strategies",
    "tasks",
    "choices",
    "hierarchy",
    "action_sizes",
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
        assert!(
            report.join(r).is_file(),
            "index.html refers to {r}, which does not exist"
        );
    }
    refs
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
            "setup = {:?}\nalgorithms = [\"SGIM-PB\", \"IM-PB\"]\nruns = 2\niterations = 400\nevaluate_every = 100\nseed = 1\nexecution_sample = 5\n\n[record]\ntrace_every = 200\n",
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
    assert!(tests.starts_with("a,b,space,u,p,exact,a_lower,p_holm\n"));
    assert!(tests.contains("SGIM-PB,IM-PB,all,"), "{tests}");
    let finals = std::fs::read_to_string(report.join("final_errors.csv")).unwrap();
    assert!(finals.contains("coverage,SGIM-PB,all,"), "{finals}");
    for run in ["SGIM-PB-0", "SGIM-PB-1", "IM-PB-0", "IM-PB-1"] {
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
