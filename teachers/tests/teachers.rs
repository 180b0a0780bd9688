//! The teachers of every shipped setup: repertoire sizes, demos that really reach what they
//! claim, nearest answers, the construction rules, and requests that are errors.
//!
//! Each setup's teachers are built once per test binary (about 0.3 s each in release mode, much
//! longer in debug mode).

use common::setup::TeacherSpec;
use common::teacher::{Demo, Teacher, TeacherKind};
use common::{Setup, Space};
use rand::Rng;
use std::path::Path;
use std::sync::OnceLock;
use teachers::{BuildError, Built, Teachers};

fn setup_path(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../configs/setups/{name}.toml"))
}

fn setup(name: &str) -> &'static Setup {
    static SETUPS: OnceLock<Vec<(String, Setup)>> = OnceLock::new();
    let all = SETUPS.get_or_init(|| {
        ["simulation", "left-arm", "physical", "planar-arm"]
            .iter()
            .map(|n| {
                (
                    n.to_string(),
                    Setup::load(&setup_path(n)).expect("setup loads"),
                )
            })
            .collect()
    });
    &all.iter()
        .find(|(n, _)| n == name)
        .expect("a shipped setup")
        .1
}

fn built(name: &str) -> &'static Teachers {
    static SIM: OnceLock<Teachers> = OnceLock::new();
    static LEFT: OnceLock<Teachers> = OnceLock::new();
    static PHYS: OnceLock<Teachers> = OnceLock::new();
    let cell = match name {
        "simulation" => &SIM,
        "left-arm" => &LEFT,
        "physical" => &PHYS,
        other => panic!("no teachers cached for {other}"),
    };
    cell.get_or_init(|| teachers::build_all(setup(name)).expect("teachers build"))
}

fn teacher<'a>(t: &'a Teachers, name: &str) -> &'a Built {
    t.all
        .iter()
        .find(|b| b.as_teacher().info().name == name)
        .expect("teacher of the setup")
}

fn random_goal(s: &Setup, space: Space, rng: &mut common::Rng) -> Vec<f64> {
    let b = s.world().bounds(space);
    (0..space.dims())
        .map(|i| rng.random_range(b.low[i]..=b.high[i]))
        .collect()
}

#[test]
fn every_setup_builds_its_teachers_with_the_configured_sizes() {
    for name in ["simulation", "left-arm", "physical"] {
        let s = setup(name);
        let t = built(name);
        assert_eq!(t.all.len(), s.config.teachers.len());
        for (b, spec) in t.all.iter().zip(&s.config.teachers) {
            let info = b.as_teacher().info().clone();
            assert_eq!(info.name, spec.name, "{name}: the file's order");
            assert_eq!(info.kind, spec.kind);
            assert_eq!(info.domains, spec.spaces());
            let rep = b.as_teacher().repertoire();
            match b {
                Built::Action(a) => {
                    let n = spec.demos.unwrap();
                    assert_eq!(a.demos().len(), n, "{name}/{}", spec.name);
                    assert_eq!(rep.len(), n * info.domains.len(), "one demo per domain");
                    let k = spec.primitives.unwrap_or(match info.domains[0] {
                        Space::Omega0 => 1,
                        Space::Omega1 | Space::Omega2 => 2,
                        _ => 4,
                    });
                    assert!(a.demos().iter().all(|d| d.action.len() == k));
                }
                Built::Procedural(p) => match spec.demos {
                    Some(n) => {
                        assert!(!p.is_rule());
                        assert_eq!(rep.len(), n * info.domains.len(), "{name}/{}", spec.name);
                    }
                    None => {
                        assert!(p.is_rule());
                        assert_eq!(rep.len(), 20 * info.domains.len());
                    }
                },
            }
            for d in &rep {
                assert!(info.domains.contains(&d.space()));
                assert_eq!(d.outcome().len(), d.space().dims());
            }
        }
    }
    assert!(teachers::build_teachers(setup("planar-arm"))
        .unwrap()
        .is_empty());
}

#[test]
fn action_demos_reach_the_outcomes_they_claim() {
    for name in ["simulation", "physical"] {
        let s = setup(name);
        let mut rng = common::seeded_rng(0);
        for b in &built(name).all {
            let Built::Action(a) = b else { continue };
            for d in a.demos() {
                let ep = s.world().execute(&d.action, &mut rng).unwrap();
                assert_eq!(ep.completed().len(), d.action.len(), "nothing cancelled");
                let got = ep.final_outcomes();
                for space in &a.info().domains {
                    assert_eq!(
                        got.get(*space).map(|o| o.as_slice().to_vec()),
                        d.outcomes.get(*space).map(|o| o.as_slice().to_vec()),
                        "{name}/{}: {space}",
                        a.info().name
                    );
                }
                // And close to what they aimed at.
                assert!(
                    d.touch_errors().all(|e| e < 0.021),
                    "{:?}",
                    d.touch_errors().collect::<Vec<_>>()
                );
            }
            let acc = a.accuracy();
            assert!(acc.touch_mean < 0.003, "{name}/{}: {acc:?}", a.info().name);
        }
    }
}

#[test]
fn demos_spread_over_their_space() {
    // No two demos of a teacher land on the same outcome, and they span the space.
    let s = setup("simulation");
    for b in &built("simulation").all {
        let Built::Action(a) = b else { continue };
        for space in &a.info().domains {
            let bounds = s.world().bounds(*space);
            let pts: Vec<Vec<f64>> = a
                .demos()
                .iter()
                .map(|d| d.outcomes.get(*space).unwrap().as_slice().to_vec())
                .collect();
            for (i, p) in pts.iter().enumerate() {
                for q in &pts[..i] {
                    assert!(
                        bounds.distance(p, q) > 0.01,
                        "{}: duplicate demos",
                        a.info().name
                    );
                }
            }
            for k in 0..space.dims() {
                let lo = pts.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min);
                let hi = pts.iter().map(|p| p[k]).fold(f64::NEG_INFINITY, f64::max);
                let span = (hi - lo) / (bounds.high[k] - bounds.low[k]);
                assert!(
                    span > 0.3,
                    "{} {space} dim {k}: spans {span}",
                    a.info().name
                );
            }
        }
    }
}

#[test]
fn demonstrate_returns_the_nearest_demo() {
    for name in ["simulation", "physical"] {
        let s = setup(name);
        let mut rng = common::seeded_rng(11);
        for b in &built(name).all {
            let t = b.as_teacher();
            if matches!(b, Built::Procedural(p) if p.is_rule()) {
                continue;
            }
            let rep = t.repertoire();
            for space in t.info().domains.clone() {
                let bounds = s.world().bounds(space);
                for _ in 0..20 {
                    let goal = random_goal(s, space, &mut rng);
                    let d = t.demonstrate(space, &goal).unwrap();
                    assert_eq!(d.space(), space);
                    assert!(rep.contains(&d), "the answer is one of the repertoire");
                    let got = bounds.distance(d.outcome(), &goal);
                    for r in rep.iter().filter(|r| r.space() == space) {
                        assert!(got <= bounds.distance(r.outcome(), &goal) + 1e-12);
                    }
                }
            }
        }
    }
}

fn rule(name: &str) -> &'static teachers::ProceduralTeacher {
    match teacher(built("simulation"), name) {
        Built::Procedural(p) => p,
        Built::Action(_) => panic!("{name} is an action teacher"),
    }
}

fn procedure(d: &Demo) -> &common::teacher::Procedure {
    match d {
        Demo::Procedure { procedure, .. } => procedure,
        Demo::Action { .. } => panic!("a procedure expected"),
    }
}

#[test]
fn t1_and_t2_touch_the_objects_start_then_the_goal() {
    let table = setup("simulation").world().table().clone();
    for (name, space, i) in [
        ("ProceduralTeacher1", Space::Omega1, 0),
        ("ProceduralTeacher2", Space::Omega2, 1),
    ] {
        let t = rule(name);
        let goal = [0.33, -0.02];
        let d = t.demonstrate(space, &goal).unwrap();
        let p = procedure(&d);
        assert_eq!(p.spaces, [Space::Omega0, Space::Omega0]);
        assert_eq!(
            p.subgoals[0],
            table.objects[i].to_vec(),
            "the object's start"
        );
        assert_eq!(p.subgoals[1], goal.to_vec());
        assert_eq!(d.outcome(), goal);
        // A goal on the other object's start is answered with the nearest place that works.
        let other = table.objects[1 - i];
        let d = t.demonstrate(space, &other).unwrap();
        let g = &procedure(&d).subgoals[1];
        let r = (g[0] - other[0]).hypot(g[1] - other[1]);
        assert!(
            r >= 2.0 * table.object_radius - 1e-9 && r < 2.0 * table.object_radius + 0.03,
            "{r}"
        );
        // And one off the table, with a place on it.
        let d = t.demonstrate(space, &[0.9, -2.0]).unwrap();
        let g = &procedure(&d).subgoals[1];
        assert!(table.contains([g[0], g[1]]));
    }
}

#[test]
fn t3_splits_the_goal_in_its_halves() {
    let t = rule("ProceduralTeacher3");
    let goal = [0.30, -0.20, 0.40, 0.15];
    let d = t.demonstrate(Space::Omega3, &goal).unwrap();
    let p = procedure(&d);
    assert_eq!(p.spaces, [Space::Omega1, Space::Omega2]);
    assert_eq!(p.subgoals, [vec![0.30, -0.20], vec![0.40, 0.15]]);
    assert_eq!(d.outcome(), goal);
    // Green placed on blue is moved off it.
    let d = t
        .demonstrate(Space::Omega3, &[0.3, -0.2, 0.3, -0.2])
        .unwrap();
    let p = procedure(&d);
    let (b, g) = (&p.subgoals[0], &p.subgoals[1]);
    assert!((b[0] - g[0]).hypot(b[1] - g[1]) >= 0.08 - 1e-9);
}

#[test]
fn t4_objects_make_the_requested_sound() {
    let s = setup("simulation");
    let table = s.world().table().clone();
    let bounds = s.world().bounds(Space::Omega4);
    let t = rule("ProceduralTeacher4");
    let ws = teachers::Workspace::new(s.world());
    let map = ws.targets();
    let mut rng = common::seeded_rng(5);
    let mut exact = 0;
    for _ in 0..200 {
        // A sound that reachable, placeable objects make.
        let b = [rng.random_range(0.2..0.5), rng.random_range(-0.25..0.25)];
        let g = [rng.random_range(0.2..0.5), rng.random_range(-0.25..0.25)];
        let far = |p: [f64; 2], q: [f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]) > 0.1;
        if !(map.contains(b) && map.contains(g) && far(b, g) && far(b, table.objects[1])) {
            continue;
        }
        let sound = table.burst_sound(b, g);
        let d = t.demonstrate(Space::Omega4, &sound).unwrap();
        let p = procedure(&d);
        assert_eq!(p.spaces, [Space::Omega1, Space::Omega2]);
        let (bb, gg) = (
            [p.subgoals[0][0], p.subgoals[0][1]],
            [p.subgoals[1][0], p.subgoals[1][1]],
        );
        let back = table.burst_sound(bb, gg);
        assert!(
            bounds.distance(&back, &sound) < 0.01,
            "{sound:?} -> {back:?}"
        );
        assert!(
            bounds.distance(&back, d.outcome()) < 1e-12,
            "the outcome is the real sound"
        );
        exact += (bounds.distance(&back, &sound) < 1e-6) as usize;
        assert!(table.contains(bb) && table.contains(gg));
        assert!((bb[0] - gg[0]).hypot(bb[1] - gg[1]) >= 0.08 - 1e-9);
        let o = table.objects[1];
        assert!(
            (bb[0] - o[0]).hypot(bb[1] - o[1]) >= 0.08 - 1e-9,
            "blue off green's start"
        );
    }
    assert!(exact >= 30, "{exact} exact inversions");
    // Impossible sounds get the nearest feasible answer, still a valid placement.
    for sound in [[1.0, -1.0, 0.05], [-1.0, 1.0, 1.0], [1.0, 1.0, 1.0]] {
        let d = t.demonstrate(Space::Omega4, &sound).unwrap();
        let p = procedure(&d);
        let (bb, gg) = (
            [p.subgoals[0][0], p.subgoals[0][1]],
            [p.subgoals[1][0], p.subgoals[1][1]],
        );
        assert!(table.contains(bb) && table.contains(gg));
        assert!((bb[0] - gg[0]).hypot(bb[1] - gg[1]) >= 0.08 - 1e-9);
    }
}

#[test]
fn limited_procedural_teachers_reuse_the_action_demos() {
    let t = built("physical");
    for (proc_name, from) in [
        ("ProceduralTeacher1", "ActionTeacher1"),
        ("ProceduralTeacher3", "ActionTeacher3"),
        ("ProceduralTeacher4", "ActionTeacher4"),
    ] {
        let (Built::Procedural(p), Built::Action(a)) = (teacher(t, proc_name), teacher(t, from))
        else {
            panic!("kinds");
        };
        let rep = p.repertoire();
        assert_eq!(rep.len(), a.demos().len());
        for (d, ad) in rep.iter().zip(a.demos()) {
            let pr = procedure(d);
            let space = d.space();
            assert_eq!(d.outcome(), ad.outcomes.get(space).unwrap().as_slice());
            match space {
                Space::Omega1 => {
                    assert_eq!(pr.spaces, [Space::Omega0, Space::Omega0]);
                    assert_eq!(pr.subgoals[0], ad.touches[0].to_vec());
                    assert_eq!(pr.subgoals[1], ad.touches[1].to_vec());
                }
                _ => {
                    assert_eq!(pr.spaces, [Space::Omega1, Space::Omega2]);
                    assert_eq!(
                        pr.subgoals[0],
                        ad.outcomes.get(Space::Omega1).unwrap().as_slice()
                    );
                    assert_eq!(
                        pr.subgoals[1],
                        ad.outcomes.get(Space::Omega2).unwrap().as_slice()
                    );
                }
            }
        }
    }
}

#[test]
fn bad_requests_are_errors_not_panics() {
    use common::teacher::TeacherError as E;
    for b in &built("simulation").all {
        let t = b.as_teacher();
        let space = t.info().domains[0];
        let other = if space == Space::Omega0 {
            Space::Omega1
        } else {
            Space::Omega0
        };
        assert!(matches!(
            t.demonstrate(other, &vec![0.3; other.dims()]),
            Err(E::NotMyDomain { .. })
        ));
        assert!(matches!(
            t.demonstrate(space, &[0.3]),
            Err(E::GoalSize { got: 1, .. })
        ));
        assert!(matches!(
            t.demonstrate(space, &vec![0.3; space.dims() + 1]),
            Err(E::GoalSize { .. })
        ));
        let mut nan = vec![0.3; space.dims()];
        nan[0] = f64::NAN;
        assert_eq!(t.demonstrate(space, &nan), Err(E::NotFinite));
        nan[0] = f64::INFINITY;
        assert_eq!(t.demonstrate(space, &nan), Err(E::NotFinite));
        // Far outside the bounds is still answered.
        assert!(t.demonstrate(space, &vec![1e6; space.dims()]).is_ok());
    }
}

/// A setup whose teachers section is replaced by `specs`.
fn with_teachers(specs: Vec<TeacherSpec>) -> Setup {
    let base = setup("simulation");
    let mut config = base.config.clone();
    config.teachers = specs;
    Setup::from_config(&setup_path("simulation"), config).expect("valid setup")
}

fn action_spec(name: &str, domains: &[&str], demos: usize) -> TeacherSpec {
    TeacherSpec {
        name: name.into(),
        kind: TeacherKind::Action,
        domains: domains.iter().map(|d| d.to_string()).collect(),
        demos: Some(demos),
        primitives: None,
        seed: 3,
        from: None,
    }
}

#[test]
fn bad_specs_are_errors_naming_the_teacher() {
    let mut few = action_spec("Few", &["omega1"], 3);
    few.primitives = Some(1);
    let e = teachers::build_teachers(&with_teachers(vec![few]))
        .err()
        .unwrap();
    assert!(
        matches!(&e, BuildError::TooFewPrimitives { teacher, needed: 2, .. } if teacher == "Few"),
        "{e}"
    );
    assert!(e.to_string().contains("Few"));
    let mut proc0 = action_spec("Proc0", &["omega0"], 3);
    proc0.kind = TeacherKind::Procedure;
    proc0.demos = None;
    let e = teachers::build_teachers(&with_teachers(vec![proc0]))
        .err()
        .unwrap();
    assert!(
        matches!(&e, BuildError::UnsupportedDomain { teacher, space: Space::Omega0, .. } if teacher == "Proc0"),
        "{e}"
    );
}

#[test]
fn extra_primitives_touch_free_places_first_and_building_is_deterministic() {
    let mut spec = action_spec("Long", &["omega0"], 3);
    spec.primitives = Some(2);
    let s = with_teachers(vec![spec.clone()]);
    let a = teachers::ActionTeacher::build(s.world(), &spec).unwrap();
    assert_eq!(a.demos().len(), 3);
    let table = s.world().table();
    for d in a.demos() {
        assert_eq!(d.action.len(), 2);
        let first = d.touches[0];
        for o in &table.objects {
            assert!((first[0] - o[0]).hypot(first[1] - o[1]) > table.object_radius);
        }
    }
    let again = teachers::ActionTeacher::build(s.world(), &spec).unwrap();
    assert_eq!(a.demos(), again.demos(), "same seed, same repertoire");
    let mut other = spec.clone();
    other.seed = 4;
    let b = teachers::ActionTeacher::build(s.world(), &other).unwrap();
    assert_ne!(
        a.demos()[0].targets,
        b.demos()[0].targets,
        "another seed, other targets"
    );
}
