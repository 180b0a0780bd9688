//! `sgim run`, `sgim experiment` and `sgim teachers`: their outputs, their determinism, and their
//! refusals of bad input before any learning starts.

mod support;

use serde_json::Value;
use std::path::Path;
use support::{ok, refused, root, sgim, sgim_with_env, Scratch};

fn read(p: &str) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{p}: {e}"))
}

#[test]
fn a_run_writes_its_files_and_a_seed_fixes_them() {
    let s = Scratch::new("run");
    let args = |out: &str| {
        vec![
            "run",
            "--setup",
            "configs/setups/planar-arm.toml",
            "--algorithm",
            "GoalBabbling",
            "--iterations",
            "300",
            "--seed",
            "4",
            "--evaluate-every",
            "100",
            "--out",
            out,
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>()
    };
    let (a, b) = (s.path("a"), s.path("b"));
    for out in [&a, &b] {
        let v = args(out);
        ok(&sgim(&v.iter().map(String::as_str).collect::<Vec<_>>()));
    }
    support::same_results(Path::new(&a), Path::new(&b), "two runs of the same seed");
    assert!(
        read(&format!("{a}/evaluation.csv")).starts_with("algorithm,run,iteration,space,error\n")
    );
    assert!(read(&format!("{a}/choices.csv"))
        .starts_with("algorithm,run,iteration,space,strategy,unanswered\n"));
    assert!(read(&format!("{a}/hierarchy.csv"))
        .starts_with("algorithm,run,space,procedure_space,count\n"));
    assert!(read(&format!("{a}/routes.csv")).starts_with("algorithm,run,space,route,count\n"));
    assert!(read(&format!("{a}/action_sizes.csv")).starts_with("algorithm,run,space,size,count\n"));
    let eval = read(&format!("{a}/evaluation.csv"));
    assert_eq!(
        eval.lines().count(),
        1 + 4 * 2,
        "iterations 0, 100, 200, 300; all and omega0"
    );
    assert_eq!(read(&format!("{a}/choices.csv")).lines().count(), 301);
    let summary: Value = serde_json::from_str(&read(&format!("{a}/summary.json"))).unwrap();
    for k in [
        "algorithm",
        "setup",
        "iterations",
        "seed",
        "wall_seconds",
        "final_error",
        "transferred_procedures",
        "teacher_requests",
        "teacher_refusals",
        "teacher_failures",
    ] {
        assert!(summary.get(k).is_some(), "summary.json has {k}");
    }
    assert!(summary["final_error"]["all"].as_f64().unwrap() < 5.0);
    assert!(summary["final_error"]["omega0"].is_number());
}

#[test]
fn bad_runs_are_refused_before_learning() {
    let s = Scratch::new("bad");
    let out = s.path("out");
    refused(
        &[
            "run",
            "--setup",
            "configs/setups/simulation.toml",
            "--algorithm",
            "SGIM-XX",
            "--iterations",
            "10",
            "--out",
            &out,
        ],
        &["SGIM-XX", "SGIM-PB"],
    );
    refused(
        &[
            "run",
            "--setup",
            "configs/setups/simulation.toml",
            "--algorithm",
            "SGIM-TL",
            "--iterations",
            "10",
            "--out",
            &out,
        ],
        &["SGIM-TL", "--transfer"],
    );
    // A dataset of the planar arm's table does not fit the YuMi's.
    let ds = s.path("planar.mcap");
    ok(&sgim(&[
        "run",
        "--setup",
        "configs/setups/planar-arm.toml",
        "--algorithm",
        "GoalBabbling",
        "--iterations",
        "20",
        "--out",
        &s.path("p"),
        "--export-procedures",
        &ds,
    ]));
    refused(
        &[
            "run",
            "--setup",
            "configs/setups/simulation.toml",
            "--algorithm",
            "SGIM-TL",
            "--iterations",
            "10",
            "--out",
            &out,
            "--transfer",
            &ds,
        ],
        &["planar.mcap"],
    );
    for share in ["1", "-0.5", "NaN"] {
        let flag = format!("--checkpoint-share={share}");
        refused(
            &[
                "run",
                "--setup",
                "configs/setups/simulation.toml",
                "--algorithm",
                "SGIM-PB",
                "--iterations",
                "10",
                "--out",
                &out,
                &flag,
            ],
            &["--checkpoint-share", "at least 0 and below 1"],
        );
    }
    let junk = s.path("junk.mcap");
    std::fs::write(&junk, b"\x89MCAP0\r\n not really").unwrap();
    refused(
        &[
            "run",
            "--setup",
            "configs/setups/simulation.toml",
            "--algorithm",
            "SGIM-TL",
            "--iterations",
            "10",
            "--out",
            &out,
            "--transfer",
            &junk,
        ],
        &["junk.mcap"],
    );
    assert!(!Path::new(&out).exists(), "nothing was learnt nor written");
}

#[test]
fn inconsistent_experiments_are_refused() {
    let s = Scratch::new("exp");
    let setup = root().join("configs/setups/planar-arm.toml");
    let base = format!(
        "setup = {:?}\nruns = 1\niterations = 10\nevaluate_every = 5\nseed = 1\n",
        setup.to_string_lossy()
    );
    let cases = [
        (
            "tl.toml",
            format!("{base}algorithms = [\"SGIM-TL\"]\n"),
            vec!["tl.toml", "transfer"],
        ),
        (
            "unknown.toml",
            format!("{base}algorithms = [\"Nope\"]\n"),
            vec!["unknown.toml", "algorithms[0]", "Nope"],
        ),
        (
            "zero.toml",
            format!(
                "{}algorithms = [\"GoalBabbling\"]\n",
                base.replace("runs = 1", "runs = 0")
            ),
            vec!["zero.toml", "runs"],
        ),
        (
            "extra.toml",
            format!("{base}algorithms = [\"GoalBabbling\"]\n[transfer]\nfile = \"x.mcap\"\n"),
            vec!["extra.toml", "transfer"],
        ),
        (
            "field.toml",
            format!("{base}algorithms = [\"GoalBabbling\"]\ncolour = 1\n"),
            vec!["field.toml", "colour"],
        ),
    ];
    for (name, text, needles) in cases {
        let f = s.path(name);
        std::fs::write(&f, text).unwrap();
        refused(&["experiment", &f, "--out", &s.path("o")], &needles);
    }
}

#[test]
fn an_experiment_concatenates_its_runs() {
    let s = Scratch::new("concat");
    let setup = root().join("configs/setups/planar-arm.toml");
    let f = s.path("e.toml");
    std::fs::write(
        &f,
        format!(
            "setup = {:?}\nalgorithms = [\"GoalBabbling\", \"RandomAction\"]\nruns = 2\niterations = 50\nevaluate_every = 25\nseed = 3\n",
            setup.to_string_lossy()
        ),
    )
    .unwrap();
    let out = s.path("o");
    let o = sgim(&["experiment", &f, "--out", &out]);
    ok(&o);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("GoalBabbling") && stdout.contains("RandomAction"),
        "{stdout}"
    );
    let eval = read(&format!("{out}/evaluation.csv"));
    assert_eq!(
        eval.lines().count(),
        1 + 2 * 2 * 3 * 2,
        "header, 2 algorithms x 2 runs x 3 evaluations x 2 rows"
    );
    for f in support::RESULT_FILES {
        assert!(Path::new(&format!("{out}/{f}")).exists());
        assert!(Path::new(&format!("{out}/runs/GoalBabbling-1/{f}")).exists());
    }
    let summary: Value = serde_json::from_str(&read(&format!("{out}/summary.json"))).unwrap();
    assert!(summary["final_error"]["GoalBabbling"]["all"]["mean"].is_number());
}

#[test]
fn teachers_write_their_repertoires() {
    let s = Scratch::new("teachers");
    let f = s.path("t.json");
    ok(&sgim(&[
        "teachers",
        "--setup",
        "configs/setups/simulation.toml",
        "--out",
        &f,
    ]));
    let v: Value = serde_json::from_str(&read(&f)).unwrap();
    let teachers = v["teachers"].as_array().unwrap();
    let t0 = teachers
        .iter()
        .find(|t| t["name"] == "ActionTeacher0")
        .unwrap();
    assert_eq!(t0["kind"], "action");
    assert_eq!(t0["demos"].as_array().unwrap().len(), 11);
    assert_eq!(
        t0["demos"][0]["primitives"][0].as_array().unwrap().len(),
        14
    );
    let p1 = teachers
        .iter()
        .find(|t| t["name"] == "ProceduralTeacher1")
        .unwrap();
    assert_eq!(p1["kind"], "procedure");
    assert_eq!(
        p1["demos"][0]["procedure"]["spaces"],
        serde_json::json!(["omega0", "omega0"])
    );
}

/// The threshold of 2 MB pages (runner/src/pages.rs) is read before any learning: a value that
/// is not a number of MB stops the command, naming the variable.
#[test]
fn a_bad_huge_pages_threshold_is_refused() {
    let s = Scratch::new("pages");
    let out = s.path("out");
    let args = ["run", "--setup", "configs/setups/planar-arm.toml"];
    let more = [
        "--algorithm",
        "GoalBabbling",
        "--iterations",
        "10",
        "--out",
        &out,
    ];
    let run = sgim_with_env(
        &[&args[..], &more].concat(),
        &[("SGIM_HUGE_PAGES_MB", "lots")],
    );
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && !err.contains("panicked"), "{err}");
    assert!(
        err.contains("SGIM_HUGE_PAGES_MB") && err.contains("lots"),
        "{err}"
    );
    assert!(!Path::new(&out).exists(), "nothing was learnt nor written");
}

/// A learning `sgim` runs without 2 MB pages while its memory is under the threshold: the
/// kernel's view of the process (`THP_enabled` in /proc/PID/status, where the kernel shows it;
/// the test is skipped where the kernel does not show it).
#[cfg(target_os = "linux")]
#[test]
fn a_small_learner_runs_without_huge_pages() {
    use std::time::{Duration, Instant};
    let s = Scratch::new("pages-live");
    let out = s.path("out");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_sgim"))
        .args(["run", "--setup", "configs/setups/planar-arm.toml"])
        .args(["--algorithm", "GoalBabbling", "--iterations", "100000000"])
        .args(["--no-record", "--checkpoint-every", "0", "--out", &out])
        .env("SGIM_HUGE_PAGES_MB", "100000")
        .env_remove("MIMALLOC_ALLOW_THP")
        .current_dir(root())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("sgim starts");
    let status = format!("/proc/{}/status", child.id());
    // The flag is set before anything is learnt; the status may show the kernel's default for
    // a moment after exec.
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut seen = None;
    while Instant::now() < deadline {
        let text = std::fs::read_to_string(&status).unwrap_or_default();
        seen = text
            .lines()
            .find_map(|l| l.strip_prefix("THP_enabled:").map(|v| v.trim().to_string()));
        if seen.as_deref() == Some("0") || seen.is_none() && !text.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().ok();
    let output = child.wait_with_output().expect("sgim ends");
    match seen.as_deref() {
        None => eprintln!("skipped: this kernel does not show THP_enabled"),
        Some("0") => {}
        Some(v) => panic!(
            "THP_enabled: {v}; stderr: {}",
            String::from_utf8_lossy(&output.stderr)
        ),
    }
}
