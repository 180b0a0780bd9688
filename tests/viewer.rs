//! Issue 18, item 3: a run's record opened as an open-source Foxglove-compatible viewer opens it.
//! tests/viewer/check-record.js reads the file with @mcap/core and Lichtblick's own decompressors,
//! passes every channel to Lichtblick's parseChannel (the open-source Foxglove Studio's, which
//! drops a topic whose schema it refuses), deserializes every message with it and checks it
//! against the datatypes the viewer made, compares the 3D channels' schemas with Foxglove's
//! published ones, and resolves every plot path the README and docs/records.md give
//! (tests/viewer/README.md).
//!
//! It needs node (`SGIM_NODE`, else `node` on the PATH) and tests/viewer's packages (`npm ci` in
//! tests/viewer; .ci/run does it). Without them the test says SKIPPED and does nothing, unless
//! `SGIM_REQUIRE_VIEWER` is set (CI sets it), when it fails.

mod support;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use support::viewer::TOPICS;
use support::{ok, root, sgim, Scratch};

/// node with the record checker's packages (tests/viewer/check-record.js), or a skip.
fn node() -> Option<PathBuf> {
    support::viewer::node(&["@mcap/core", "@foxglove/schemas", "typescript"])
}

/// The plot paths the README and docs/records.md give: backquoted `/topic.field...` of a
/// record's topic (`.omega3`, given there as a sibling of `.all`, is written out).
fn documented_plot_paths() -> Vec<String> {
    let mut paths = vec!["/evaluation.coverage.omega3".to_string()];
    for doc in ["README.md", "docs/records.md"] {
        let text = std::fs::read_to_string(root().join(doc)).unwrap();
        for quoted in text.split('`').skip(1).step_by(2) {
            let Some(topic_end) = quoted.find(['.', '[']) else {
                continue;
            };
            if TOPICS.contains(&&quoted[..topic_end]) && !paths.iter().any(|p| p == quoted) {
                paths.push(quoted.to_string());
            }
        }
    }
    paths
}

/// Runs the viewer's check on `file` with `paths`: messages per topic from its report.
fn check(node: &Path, file: &str, paths: &[String]) -> BTreeMap<String, u64> {
    let mut cmd = Command::new(node);
    cmd.arg(root().join("tests/viewer/check-record.js"))
        .arg(file);
    for p in paths {
        cmd.arg("--path").arg(p);
    }
    let out = cmd.output().expect("node runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stdout}{stderr}");
    assert!(
        out.status.success(),
        "the viewer would drop or could not show part of {file}:\n{stderr}"
    );
    // Lines `TOPIC: loaded (SCHEMA, N messages, 0 with problems)`.
    stdout
        .lines()
        .filter_map(|l| {
            let (topic, rest) = l.split_once(": loaded (")?;
            let n = rest.split(", ").nth(1)?.strip_suffix(" messages")?;
            Some((topic.to_string(), n.parse().ok()?))
        })
        .collect()
}

#[test]
fn every_channel_of_a_run_opens_in_the_viewer() {
    let Some(node) = node() else { return };
    let paths = documented_plot_paths();
    assert!(
        paths
            .iter()
            .any(|p| p.starts_with("/interest_map.") && p.contains("mean_interest")),
        "docs/records.md gives an interest plot path: {paths:?}"
    );
    let s = Scratch::new("viewer");
    let run = s.path("run");
    ok(&sgim(&[
        "run",
        "--setup",
        "configs/setups/simulation.toml",
        "--algorithm",
        "SGIM-PB",
        "--iterations",
        "300",
        "--evaluate-every",
        "100",
        "--trace-every",
        "100",
        "--checkpoint-every",
        "0",
        "--seed",
        "1",
        "--out",
        &run,
    ]));
    let counts = check(&node, &s.path("run/run.mcap"), &paths);
    for t in TOPICS {
        assert!(
            counts.get(t).is_some_and(|&n| n > 0),
            "{t} loads with messages: {counts:?}"
        );
    }
}

#[test]
fn a_recorded_action_opens_in_the_viewer() {
    // A given action has no goal: its episode's space and goal are absent, not null.
    let Some(node) = node() else { return };
    let s = Scratch::new("viewer-action");
    let action = s.write(
        "action.json",
        r#"{"primitives": [[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], [0.2, -0.5, 0.1, 0.3, 0, 0, 0, 0.4, 0, 0, 0, 0, 0, 0]]}"#,
    );
    let file = s.path("a.mcap");
    ok(&sgim(&[
        "record",
        "--setup",
        "configs/setups/simulation.toml",
        "--action",
        &action,
        "--out",
        &file,
    ]));
    let counts = check(&node, &file, &[]);
    for t in ["/episodes", "/scene/arm", "/scene/table", "/tf"] {
        assert!(
            counts.get(t).is_some_and(|&n| n > 0),
            "{t} loads with messages: {counts:?}"
        );
    }
}

#[test]
fn a_planar_arm_run_opens_in_the_viewer() {
    // Another world's spaces and another learner's strategies: the schemas declare theirs.
    let Some(node) = node() else { return };
    let s = Scratch::new("viewer-planar");
    let run = s.path("run");
    ok(&sgim(&[
        "run",
        "--setup",
        "configs/setups/planar-arm.toml",
        "--algorithm",
        "GoalBabbling",
        "--iterations",
        "200",
        "--evaluate-every",
        "100",
        "--checkpoint-every",
        "0",
        "--seed",
        "2",
        "--out",
        &run,
    ]));
    let counts = check(&node, &s.path("run/run.mcap"), &[]);
    for t in ["/episodes", "/evaluation", "/interest_map"] {
        assert!(
            counts.get(t).is_some_and(|&n| n > 0),
            "{t} loads with messages: {counts:?}"
        );
    }
}
