//! The `sgim fk` and `sgim world` commands, and their refusals of bad input.

mod support;

use serde_json::Value;
use std::process::Output;
use support::{refused, root, sgim, Scratch};

fn ok_json(out: Output) -> Value {
    support::ok(&out);
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

#[test]
fn fk_prints_the_tip_in_the_body_frame() {
    let v = ok_json(sgim(&[
        "fk",
        "--urdf",
        "configs/robots/yumi.urdf",
        "--arm",
        "right",
        "--joints",
        "0.42,-1.48,-1.21,0.75,0.8,0.45,1.21",
    ]));
    let tip: Vec<f64> = v["tip"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let want = [0.418, -0.26, 0.284];
    let d: f64 = tip
        .iter()
        .zip(want)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(d < 0.005, "{tip:?}");
}

#[test]
fn world_prints_one_step_per_primitive() {
    let dir = Scratch::new("steps");
    let prim = vec!["0.0"; 14].join(",");
    let action = dir.write(
        "a.json",
        &format!("{{\"primitives\": [[{prim}], [{prim}]]}}"),
    );
    let v = ok_json(sgim(&[
        "world",
        "--setup",
        "configs/setups/simulation.toml",
        "--action",
        &action,
    ]));
    let steps = v["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 2);
    for s in steps {
        assert!(s["collision"].is_boolean());
        assert!(s["touch"].is_null() || s["touch"].as_array().unwrap().len() == 2);
        assert_eq!(s["objects"].as_array().unwrap().len(), 2);
        assert!(s["outcomes"].is_object());
    }
}

#[test]
fn bad_urdfs_are_refused_with_the_file_and_the_link() {
    let dir = Scratch::new("urdf");
    let text = std::fs::read_to_string(root().join("configs/robots/yumi.urdf")).unwrap();
    let missing = dir.write(
        "missing.urdf",
        &text.replace("<link name=\"yumi_link_4_r\"/>", ""),
    );
    refused(
        &[
            "fk",
            "--urdf",
            &missing,
            "--arm",
            "right",
            "--joints",
            "0,0,0,0,0,0,0",
        ],
        &["missing.urdf", "yumi_link_4_r"],
    );
    // The right arm's tip is not below the left arm's first link: no serial chain.
    let urdf = root().join("configs/robots/yumi.urdf");
    refused(
        &[
            "fk",
            "--urdf",
            urdf.to_str().unwrap(),
            "--arm",
            "right",
            "--base",
            "yumi_link_1_l",
            "--joints",
            "0,0,0,0,0,0,0",
        ],
        &["no serial chain", "yumi_link_1_l"],
    );
    let nolimit = dir.write(
        "nolimit.urdf",
        &text.replacen(
            "<limit lower=\"-2.94088\" upper=\"2.94088\" effort=\"300\" velocity=\"3.141593\"/>",
            "",
            1,
        ),
    );
    refused(
        &[
            "fk",
            "--urdf",
            &nolimit,
            "--arm",
            "right",
            "--joints",
            "0,0,0,0,0,0,0",
        ],
        &["yumi_joint_1_r", "limit"],
    );
    refused(
        &[
            "fk",
            "--urdf",
            urdf.to_str().unwrap(),
            "--arm",
            "right",
            "--joints",
            "0,0,0",
        ],
        &["3 values", "7 joints"],
    );
}

#[test]
fn bad_setups_are_refused_with_the_file_and_the_field() {
    let dir = Scratch::new("setup");
    let text = std::fs::read_to_string(root().join("configs/setups/simulation.toml")).unwrap();
    let urdf = root().join("configs/robots/yumi.urdf");
    let text = text.replace("../robots/yumi.urdf", urdf.to_str().unwrap());
    let prim = vec!["0.0"; 14].join(",");
    let action = dir.write("a.json", &format!("{{\"primitives\": [[{prim}]]}}"));
    let cases = [
        (
            "unknown.toml",
            text.replace("thickness = 0.25", "thickness = 0.25\ncolour = \"red\""),
            vec!["unknown.toml", "colour"],
        ),
        (
            "radius.toml",
            text.replace("object_radius = 0.04", "object_radius = -0.04"),
            vec!["radius.toml", "table.object_radius"],
        ),
        (
            "space.toml",
            text.replace("\"omega4\"]", "\"omega9\"]"),
            vec!["space.toml", "spaces[4]", "omega9"],
        ),
        (
            "start.toml",
            text.replace("start = [0.42,", "start = [0.42, 0.1,"),
            vec!["start.toml", "robot.start"],
        ),
        (
            "link.toml",
            text.replace("link = \"yumi_link_5_r\"", "link = \"yumi_link_9_r\""),
            vec!["link.toml", "robot.capsules[4].link"],
        ),
        (
            "tip.toml",
            text.replace("tip_link = \"yumi_tip_r\"", "tip_link = \"nowhere\""),
            vec!["nowhere"],
        ),
    ];
    for (name, body, needles) in cases {
        let setup = dir.write(name, &body);
        refused(&["world", "--setup", &setup, "--action", &action], &needles);
    }
}

#[test]
fn bad_actions_are_refused_with_the_primitive() {
    let dir = Scratch::new("action");
    let prim = vec!["0.0"; 14].join(",");
    let short = vec!["0.0"; 13].join(",");
    let cases = [
        (
            "short.json",
            format!("{{\"primitives\": [[{prim}], [{short}]]}}"),
            vec!["short.json", "primitive 1", "13 parameters"],
        ),
        (
            "range.json",
            format!("{{\"primitives\": [[{prim}], [2.0,{short}]]}}"),
            vec!["primitive 1", "outside [-1, 1]"],
        ),
        (
            "nan.json",
            format!("{{\"primitives\": [[NaN,{short}]]}}"),
            vec!["nan.json"],
        ),
        (
            "inf.json",
            format!("{{\"primitives\": [[1e999,{short}]]}}"),
            vec!["inf.json"],
        ),
        (
            "empty.json",
            "{\"primitives\": []}".to_string(),
            vec!["at least one primitive"],
        ),
        ("garbage.json", "{\"prim".to_string(), vec!["garbage.json"]),
    ];
    for (name, body, needles) in cases {
        let action = dir.write(name, &body);
        refused(
            &[
                "world",
                "--setup",
                "configs/setups/simulation.toml",
                "--action",
                &action,
            ],
            &needles,
        );
    }
}
