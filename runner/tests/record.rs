//! Run records read back with the mcap crate's reader: every channel has its schema, message
//! counts match the run, every message is JSON that has what its schema requires, a seed gives
//! one file byte for byte, and recording changes nothing of the run.

use agents::AlgorithmConfig;
use common::{Action, Setup};
use runner::record::{self, RecordConfig, Recorder};
use runner::{outputs, Run, RunContext, RunSpec};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn setup_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../configs/setups/{name}.toml"))
}

fn context(name: &str) -> RunContext {
    RunContext::of(Setup::load(&setup_path(name)).unwrap()).unwrap()
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sgim-record-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A subset of JSON Schema (type, properties, required, items), held to the rules of Foxglove's
/// JSON Schema parser (Lichtblick's parseJsonSchema, which tests/viewer runs itself): one type
/// per field, items for every array and no array of arrays, and an object holds only the
/// properties its schema declares (the parser ignores `additionalProperties`, so a panel would
/// not offer another). Returns the first violation.
fn validate(schema: &Value, v: &Value, at: &str) -> Result<(), String> {
    let Some(t) = schema.get("type").and_then(Value::as_str) else {
        return Err(format!(
            "{at}: the schema's type is not one string: {schema}"
        ));
    };
    let ok = match t {
        "object" => v.is_object(),
        "array" => v.is_array(),
        "string" => v.is_string(),
        "number" => v.is_number(),
        "integer" => v.is_i64() || v.is_u64(),
        "boolean" => v.is_boolean(),
        _ => false,
    };
    if !ok {
        return Err(format!("{at}: {v} is not of type {t}"));
    }
    if let Some(obj) = v.as_object() {
        for k in schema
            .get("required")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
            .filter_map(Value::as_str)
        {
            if !obj.contains_key(k) {
                return Err(format!("{at}: required field {k} is missing"));
            }
        }
        let props = schema.get("properties").and_then(Value::as_object);
        for (k, x) in obj {
            match props.and_then(|p| p.get(k)) {
                Some(s) => validate(s, x, &format!("{at}.{k}"))?,
                None => return Err(format!("{at}.{k}: not declared in the schema")),
            }
        }
    }
    if let Some(arr) = v.as_array() {
        let Some(items) = schema.get("items") else {
            return Err(format!("{at}: an array schema without items"));
        };
        if items.get("type").and_then(Value::as_str) == Some("array") {
            return Err(format!("{at}: an array of arrays"));
        }
        for (i, x) in arr.iter().enumerate() {
            validate(items, x, &format!("{at}[{i}]"))?;
        }
    }
    Ok(())
}

/// Every message of a record, by topic, after checking each channel's schema and each message
/// against it.
fn read_back(path: &Path) -> BTreeMap<String, Vec<(u64, Value)>> {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a summary section");
    for ch in summary.channels.values() {
        let schema = ch
            .schema
            .as_ref()
            .unwrap_or_else(|| panic!("{}: no schema", ch.topic));
        assert_eq!(schema.encoding, "jsonschema", "{}", ch.topic);
        assert_eq!(ch.message_encoding, "json", "{}", ch.topic);
        let s: Value = serde_json::from_slice(&schema.data).unwrap();
        assert_eq!(s["type"], "object", "{}", ch.topic);
    }
    let mut out: BTreeMap<String, Vec<(u64, Value)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema: Value =
            serde_json::from_slice(&m.channel.schema.as_ref().unwrap().data).unwrap();
        let v: Value = serde_json::from_slice(&m.data)
            .unwrap_or_else(|e| panic!("{}: not JSON: {e}", m.channel.topic));
        if let Err(e) = validate(&schema, &v, &m.channel.topic) {
            panic!("{e}");
        }
        out.entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, v));
    }
    out
}

fn spec(iterations: usize, seed: u64) -> RunSpec {
    RunSpec {
        algorithm: AlgorithmConfig::shipped("SGIM-PB").unwrap(),
        run: 0,
        iterations,
        seed,
        evaluate_every: 100,
        evaluate_at: Vec::new(),
        execution_sample: 5,
    }
}

fn recorded(
    ctx: &RunContext,
    spec: &RunSpec,
    path: &Path,
    trace_every: usize,
) -> (runner::RunOutput, record::RecordSummary) {
    let config = RecordConfig {
        enabled: true,
        trace_every,
        live: None,
    };
    let mut rec = Recorder::create(
        path,
        ctx.setup.world(),
        &runner::run::record_meta(ctx, spec),
        &config,
    )
    .unwrap();
    let out = Run::new(ctx, spec)
        .recorder(&mut rec)
        .execute()
        .unwrap()
        .output;
    (out, rec.finish().unwrap())
}

#[test]
fn a_recorded_run_reads_back_with_its_schemas_and_counts() {
    let ctx = context("simulation");
    let dir = scratch("run");
    let s = spec(300, 7);
    let path = dir.join("run.mcap");
    let (out, summary) = recorded(&ctx, &s, &path, 100);
    let topics = read_back(&path);
    for t in [
        "/episodes",
        "/evaluation",
        "/interest_map",
        "/teachers/requests",
        "/teachers/answers",
        "/scene/arm",
        "/scene/table",
        "/tf",
    ] {
        assert!(
            topics.contains_key(t),
            "{t} has messages: {:?}",
            topics.keys()
        );
    }
    let episodes = &topics["/episodes"];
    assert_eq!(episodes.len(), 300, "one message per episode");
    assert_eq!(summary.messages["/episodes"], 300);
    for (i, (_, e)) in episodes.iter().enumerate() {
        assert_eq!(e["iteration"], i);
        assert_eq!(e["strategy"], &*out.choices[i].2);
        assert_eq!(e["space"], out.choices[i].1.name());
        assert_eq!(
            e["steps"].as_array().unwrap().len(),
            e["length"].as_u64().unwrap() as usize
        );
        assert_eq!(
            e["primitives"].as_array().unwrap().len(),
            e["length"].as_u64().unwrap() as usize
        );
    }
    // Log times: one simulated second per episode, more for those replayed in 3D; increasing.
    assert!(episodes.windows(2).all(|w| w[1].0 > w[0].0));
    assert_eq!(episodes[2].0 - episodes[1].0, 1_000_000_000);
    assert_eq!(topics["/evaluation"].len(), out.evaluations.len());
    assert_eq!(topics["/interest_map"].len(), out.evaluations.len());
    for ((_, ev), (it, errs)) in topics["/evaluation"].iter().zip(&out.evaluations) {
        assert_eq!(ev["iteration"], *it);
        assert!((ev["coverage"]["all"].as_f64().unwrap() - errs.all).abs() < 1e-12);
    }
    let last_map = &topics["/interest_map"].last().unwrap().1;
    let spaces = last_map["spaces"].as_array().unwrap();
    assert_eq!(spaces.len(), ctx.setup.world().spaces().len());
    let strategies = last_map["strategies"].as_array().unwrap();
    assert_eq!(strategies[0], "autonomous_action");
    let region = &spaces[0]["regions"].as_array().unwrap()[0];
    assert_eq!(
        region["interest"].as_array().unwrap().len(),
        strategies.len()
    );
    for st in strategies {
        assert!(spaces[0]["mean_interest"][st.as_str().unwrap()].is_number());
    }
    // Fields without a value are absent, never null.
    for (_, e) in episodes {
        for k in ["teacher", "teacher_failed", "procedure", "goal_distance"] {
            assert!(!e.get(k).is_some_and(Value::is_null), "{k} null in {e}");
        }
    }
    assert!(episodes.iter().any(|(_, e)| e.get("procedure").is_some()));
    for (_, a) in &topics["/teachers/answers"] {
        let ok = a["ok"].as_bool().unwrap();
        assert_eq!(a.get("error").is_none(), ok, "{a}");
        assert_eq!(a.get("kind").is_some(), ok, "{a}");
    }
    let requests: usize = out.teacher_requests.iter().map(|r| r.1).sum();
    assert!(requests > 0, "SGIM-PB asked its teachers");
    assert_eq!(topics["/teachers/requests"].len(), requests);
    assert_eq!(topics["/teachers/answers"].len(), requests);
    let mimicked = episodes
        .iter()
        .filter(|(_, e)| e["teacher"].is_string())
        .count();
    let refused: usize = out.teacher_refusals.iter().map(|r| r.1).sum();
    assert!(out.teacher_failures.is_empty());
    assert_eq!(
        mimicked + refused,
        requests,
        "no request failed here: one per mimicry episode, besides the refused ones"
    );
    // 3D: iterations 0, 100 and 200 are replayed.
    assert_eq!(summary.traced_episodes, 3);
    let table = &topics["/scene/table"];
    let replayed_primitives: usize = [0, 100, 200]
        .iter()
        .map(|&i| episodes[i].1["length"].as_u64().unwrap() as usize)
        .sum();
    let cancelled_early: usize = [0, 100, 200]
        .iter()
        .map(|&i| {
            episodes[i].1["steps"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|s| s["cancelled"] == "earlier")
                .count()
        })
        .sum();
    assert_eq!(
        table.len(),
        3 + replayed_primitives - cancelled_early,
        "a table update per replay and per primitive run"
    );
    for (_, tf) in &topics["/tf"] {
        assert_eq!(
            tf["transforms"].as_array().unwrap().len(),
            8,
            "the right arm's links"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_seed_gives_one_record_and_recording_changes_nothing() {
    let ctx = context("planar-arm");
    let dir = scratch("seed");
    let s = RunSpec {
        algorithm: AlgorithmConfig::shipped("GoalBabbling").unwrap(),
        ..spec(200, 3)
    };
    let (a, sa) = recorded(&ctx, &s, &dir.join("a.mcap"), 50);
    let (_, sb) = recorded(&ctx, &s, &dir.join("b.mcap"), 50);
    assert_eq!(
        std::fs::read(dir.join("a.mcap")).unwrap(),
        std::fs::read(dir.join("b.mcap")).unwrap(),
        "byte for byte"
    );
    assert_eq!(sa.messages, sb.messages);
    assert_eq!(sa.traced_episodes, 0, "no 3D replay for the planar arm");
    let plain = Run::new(&ctx, &s).execute().unwrap().output;
    assert_eq!(
        outputs::csv_files(std::slice::from_ref(&a)),
        outputs::csv_files(&[plain])
    );
    let topics = read_back(&dir.join("a.mcap"));
    assert_eq!(topics["/episodes"].len(), 200);
    assert!(!topics.contains_key("/tf"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_recorded_action_replays_its_trajectory_over_the_table() {
    let setup = Setup::load(&setup_path("simulation")).unwrap();
    let world = setup.world();
    // A demonstration of ActionTeacher1: it picks the blue object and places it.
    let teachers = teachers::build_teachers(&setup).unwrap();
    let t1 = teachers
        .iter()
        .find(|t| t.info().name == "ActionTeacher1")
        .unwrap();
    let action: Action = match &t1.repertoire()[0] {
        common::teacher::Demo::Action { action, .. } => action.clone(),
        other => panic!("an action demo, not {other:?}"),
    };
    let dir = scratch("action");
    let path = dir.join("a.mcap");
    let (episode, summary) = record::record_action(&path, &setup, &action, 0).unwrap();
    let (_, traces) = world
        .execute_traced(&action, &mut common::seeded_rng(0))
        .unwrap();
    let steps: usize = traces.iter().map(Vec::len).sum();
    let topics = read_back(&path);
    assert_eq!(summary.traced_episodes, 1);
    assert_eq!(topics["/episodes"].len(), 1);
    let given = &topics["/episodes"][0].1;
    assert!(
        given.get("space").is_none() && given.get("goal").is_none(),
        "a given action has no goal: {given}"
    );
    assert_eq!(
        given["primitives"][0]["parameters"]
            .as_array()
            .unwrap()
            .len(),
        action.primitives().next().unwrap().len()
    );
    assert_eq!(
        topics["/tf"].len(),
        steps + 1,
        "the start pose and every step"
    );
    // dt = 0.01 s per step: real speed.
    let tf = &topics["/tf"];
    assert_eq!(tf[1].0 - tf[0].0, 10_000_000);
    assert_eq!(tf.last().unwrap().0 - tf[0].0, steps as u64 * 10_000_000);
    assert_eq!(topics["/scene/table"].len(), 1 + action.len());
    // Pick, then place: the arm's entities change twice after the first.
    assert_eq!(topics["/scene/arm"].len(), 3);
    // Each touch is drawn where the tip met the table, and the tip is there when it does.
    let touches: Vec<[f64; 2]> = episode.steps.iter().filter_map(|s| s.touch).collect();
    assert_eq!(touches.len(), 2);
    let last_table = &topics["/scene/table"].last().unwrap().1;
    let drawn = last_table["entities"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["id"] == "touches")
        .unwrap()["spheres"]
        .as_array()
        .unwrap()
        .clone();
    assert_eq!(drawn.len(), 2);
    for (d, t) in drawn.iter().zip(&touches) {
        let p = &d["pose"]["position"];
        assert!((p["x"].as_f64().unwrap() - t[0]).abs() < 1e-4);
        assert!((p["y"].as_f64().unwrap() - t[1]).abs() < 1e-4);
    }
    let end_of_first = traces[0].len();
    let tip = tf[end_of_first].1["transforms"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["child_frame_id"] == "yumi_tip_r")
        .unwrap()["translation"]
        .clone();
    let table_z = world.table().z;
    assert!(
        (tip["x"].as_f64().unwrap() - touches[0][0]).abs() < 0.01,
        "{tip}"
    );
    assert!(
        (tip["y"].as_f64().unwrap() - touches[0][1]).abs() < 0.01,
        "{tip}"
    );
    let dz = tip["z"].as_f64().unwrap() - table_z;
    // The trajectory's last step is the one that crossed the top (the arm then stops a step
    // above it): the tip is at the table, within a step's travel.
    assert!(
        dz.abs() < 0.02,
        "the tip is at the table when it touches: {dz}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_learner_that_does_not_explore_records_its_evaluations_at_their_iterations() {
    // The Teachers baseline makes no episode: its iterations still take a second each, so its
    // 4 evaluations are 100 s apart, not all at t = 0 (issue 18, item 5).
    let ctx = context("simulation");
    let dir = scratch("teachers");
    let s = RunSpec {
        algorithm: AlgorithmConfig::shipped("Teachers").unwrap(),
        ..spec(300, 3)
    };
    let path = dir.join("run.mcap");
    let (out, _) = recorded(&ctx, &s, &path, 100);
    assert!(out.choices.is_empty(), "Teachers makes no episode");
    let topics = read_back(&path);
    assert!(!topics.contains_key("/episodes"));
    for topic in ["/evaluation", "/interest_map"] {
        let times: Vec<(u64, u64)> = topics[topic]
            .iter()
            .map(|(t, v)| (*t, v["iteration"].as_u64().unwrap()))
            .collect();
        let expected: Vec<(u64, u64)> = [0, 100, 200, 300]
            .iter()
            .map(|&it| (it * 1_000_000_000, it))
            .collect();
        assert_eq!(times, expected, "{topic}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}
