//! The learner on small fixed-seed runs: memory and inverse model, determinism, learning progress,
//! transfer datasets.

use agents::AlgorithmConfig;
use agents::Learner;
use agents::Memory;
use common::{Action, Outcome, Outcomes, Setup, Space};
use runner::{outputs, Run, RunContext, RunSpec};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

fn setup_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../configs/setups/{name}.toml"))
}

/// A setup with its teachers and testbench, built once per test binary.
fn context(name: &str) -> &'static RunContext {
    static CONTEXTS: OnceLock<Mutex<HashMap<String, &'static RunContext>>> = OnceLock::new();
    let mut map = CONTEXTS.get_or_init(Default::default).lock().unwrap();
    map.entry(name.to_string()).or_insert_with(|| {
        let setup = Setup::load(&setup_path(name)).unwrap();
        Box::leak(Box::new(RunContext::of(setup).unwrap()))
    })
}

fn spec(algorithm: &str, iterations: usize, seed: u64) -> RunSpec {
    RunSpec {
        algorithm: AlgorithmConfig::shipped(algorithm).unwrap(),
        run: 0,
        iterations,
        seed,
        evaluate_every: iterations / 4,
        evaluate_at: Vec::new(),
        execution_sample: 10,
    }
}

/// An empty memory with the planar arm's bounds and gamma = 1.2.
fn planar_memory() -> Memory {
    let setup = Setup::load(&setup_path("planar-arm")).unwrap();
    let world = setup.world();
    Memory::new(Space::ALL.map(|s| world.bounds(s)), 1.2)
}

/// The outcomes of a step that touched (x, y).
fn at(x: f64, y: f64) -> Outcomes {
    let mut o = Outcomes::default();
    o.set(Space::Omega0, Some(Outcome::new(&[x, y])));
    o
}

#[test]
fn the_inverse_model_returns_the_stored_action_nearest_in_perf() {
    let mut memory = planar_memory();
    let a1 = Action::new(7, vec![0.1; 7]).unwrap();
    let a2 = Action::new(7, vec![0.2; 14]).unwrap();
    memory.add_episode(&a1, &[at(0.5, 0.5)]);
    // Two primitives: the second step ends at x = 0.511 (x spans 1.5 m, so d = |dx| / 1.5).
    memory.add_episode(&a2, &[at(0.0, 0.0), at(0.511, 0.5)]);
    // Goal x = 0.5058: the two-primitive action is nearer (0.0052 against 0.0058) but its perf
    // 0.0052 * 1.44 loses to 0.0058 * 1.2: length counts.
    let plan = agents::inverse_model::inverse(&memory, Space::Omega0, &[0.5058, 0.5], 4).unwrap();
    assert_eq!(plan.action, a1);
    // Goal x = 0.52: 0.009 * 1.44 beats 0.02 * 1.2.
    let plan = agents::inverse_model::inverse(&memory, Space::Omega0, &[0.52, 0.5], 4).unwrap();
    assert_eq!(plan.action, a2);
    let plan = agents::inverse_model::inverse(&memory, Space::Omega0, &[0.0, 0.01], 4).unwrap();
    assert_eq!(plan.action, a2.prefix(1));
    assert_eq!(memory.records().len(), 3);
}

#[test]
fn an_outcome_reached_again_no_shorter_is_not_stored_again() {
    let mut memory = planar_memory();
    let a = |n: usize| Action::new(7, vec![0.1; 7 * n]).unwrap();
    memory.add_episode(&a(1), &[at(0.5, 0.5)]);
    assert_eq!(memory.reached(Space::Omega0), 1);
    // Replayed (a procedure's noise-free sub-action), then continued: the copy is not indexed.
    memory.add_episode(&a(2), &[at(0.5, 0.5), at(0.2, 0.3)]);
    assert_eq!(memory.reached(Space::Omega0), 2);
    // Reached again by a longer step: not indexed either.
    memory.add_episode(&a(3), &[at(0.0, 0.0), at(0.1, 0.1), at(0.2, 0.3)]);
    assert_eq!(memory.reached(Space::Omega0), 4);
    // By a shorter one: indexed, and M takes it.
    memory.add_episode(&a(1), &[at(0.2, 0.3)]);
    assert_eq!(memory.reached(Space::Omega0), 5);
    let best = memory.best_action(Space::Omega0, &[0.2, 0.3]).unwrap();
    assert_eq!((best.len, best.distance), (1, 0.0));
    // Every step still has its record (a longer step's action needs its prefix).
    assert_eq!(memory.records().len(), 7);
}

#[test]
fn a_seed_fixes_a_run_byte_for_byte() {
    for (setup, alg) in [("planar-arm", "GoalBabbling"), ("simulation", "SGIM-PB")] {
        let ctx = context(setup);
        let s = spec(alg, 200, 11);
        let a = Run::new(ctx, &s).execute().unwrap().output;
        let b = Run::new(ctx, &s).execute().unwrap().output;
        assert_eq!(
            outputs::csv_files(std::slice::from_ref(&a)),
            outputs::csv_files(&[b]),
            "{setup} {alg}"
        );
        let c = Run::new(ctx, &spec(alg, 200, 12)).execute().unwrap().output;
        assert_ne!(
            outputs::csv_files(&[a])[0],
            outputs::csv_files(&[c])[0],
            "another seed, another run"
        );
    }
}

#[test]
fn goal_babbling_lowers_the_planar_arm_error() {
    let ctx = context("planar-arm");
    let out = Run::new(ctx, &spec("GoalBabbling", 1000, 3))
        .execute()
        .unwrap()
        .output;
    let first = out.evaluations.first().unwrap().1.all;
    let last = out.evaluations.last().unwrap().1.all;
    assert_eq!(first, 5.0, "nothing reached before the first episode");
    assert!(
        last < 0.1,
        "after 1,000 episodes the hand reaches near every goal: {last}"
    );
    let exec = out.executions.last().unwrap().1.all;
    assert!(
        exec < 0.2,
        "and M's actions get near when executed (the hand is noisy): {exec}"
    );
}

#[test]
fn transfer_datasets_round_trip_and_bad_ones_are_refused() {
    let ctx = context("simulation");
    let out = Run::new(ctx, &spec("SGIM-PB", 300, 5))
        .execute()
        .unwrap()
        .output;
    assert!(!out.procedures.is_empty(), "SGIM-PB carried out procedures");
    let dir = std::env::temp_dir().join(format!("sgim-transfer-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("p.mcap");
    runner::transfer::write(&file, "simulation", ctx.setup.world(), &out.procedures).unwrap();
    let left = Setup::load(&setup_path("left-arm")).unwrap();
    let back = runner::transfer::read(&file, "left-arm", left.world()).unwrap();
    assert_eq!(back.len(), out.procedures.len());
    assert!(
        back == out.procedures,
        "the left arm reads the right arm's dataset, bit for bit"
    );
    // Another table: refused.
    let planar = Setup::load(&setup_path("planar-arm")).unwrap();
    let e = runner::transfer::read(&file, "planar-arm", planar.world())
        .unwrap_err()
        .to_string();
    assert!(e.contains("does not fit"), "{e}");
    // A torn file: refused.
    let bytes = std::fs::read(&file).unwrap();
    let torn = dir.join("torn.mcap");
    std::fs::write(&torn, &bytes[..bytes.len() / 2]).unwrap();
    assert!(runner::transfer::read(&torn, "simulation", ctx.setup.world()).is_err());
    std::fs::write(&torn, b"garbage").unwrap();
    assert!(runner::transfer::read(&torn, "simulation", ctx.setup.world()).is_err());
    std::fs::remove_dir_all(&dir).ok();
    // SGIM-TL uses it; SGIM-PB refuses it; SGIM-TL without it is refused.
    let tl = Run::new(ctx, &spec("SGIM-TL", 50, 5))
        .transfer(Some(&back))
        .execute()
        .unwrap()
        .output;
    assert_eq!(tl.transferred_procedures, back.len());
    assert!(Run::new(ctx, &spec("SGIM-PB", 50, 5))
        .transfer(Some(&back))
        .execute()
        .map(|f| f.output)
        .is_err());
    assert!(Run::new(ctx, &spec("SGIM-TL", 50, 5))
        .execute()
        .map(|f| f.output)
        .is_err());
}

#[test]
fn the_teachers_baseline_does_not_learn() {
    let ctx = context("simulation");
    let out = Run::new(ctx, &spec("Teachers", 100, 1))
        .execute()
        .unwrap()
        .output;
    let errs: Vec<f64> = out.evaluations.iter().map(|e| e.1.all).collect();
    assert!(errs.windows(2).all(|w| w[0] == w[1]), "{errs:?}");
    assert!(errs[0] < 5.0, "it knows the action teachers' demos");
    assert!(out.choices.is_empty());
}

#[test]
fn a_learner_names_a_missing_teacher() {
    let ctx = context("planar-arm");
    let e = Learner::new(
        ctx.setup.world().clone(),
        AlgorithmConfig::shipped("SGIM-PB").unwrap(),
        &ctx.teachers,
        None,
        0,
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("ActionTeacher0"), "{e}");
}

/// Every teacher is offered in every space (paper, 2.4 and 5.4): asked outside its domain, a
/// teacher refuses; the refusal is counted, named in the choices, and learnt as one interest
/// value of zero for the teacher (the episode itself explores alone). With `teacher_offer =
/// "own_domain"` no teacher is asked outside its domain.
#[test]
fn teachers_are_offered_in_every_space_and_refuse_outside_their_domain() {
    let ctx = context("simulation");
    let domains: HashMap<String, Vec<Space>> = ctx
        .teachers
        .iter()
        .map(|t| (t.info().name.clone(), t.info().domains.clone()))
        .collect();
    let out = Run::new(ctx, &spec("SGIM-PB", 1500, 3))
        .execute()
        .unwrap()
        .output;
    let mut refused = 0;
    let mut answered = 0;
    for (it, space, strategy, unanswered) in &out.choices {
        if !unanswered.is_empty() {
            refused += 1;
            assert!(
                !domains[unanswered].contains(space),
                "{it}: {unanswered} refused {space}"
            );
            assert_eq!(
                &**strategy, "autonomous_action",
                "{it}: the episode explored alone"
            );
        } else if let Some(d) = domains.get(&**strategy) {
            answered += 1;
            assert!(d.contains(space), "{it}: {strategy} answered for {space}");
        }
    }
    assert!(
        refused > 0 && answered > 0,
        "{refused} refused, {answered} answered"
    );
    let counted: usize = out.teacher_refusals.iter().map(|r| r.1).sum();
    assert_eq!(counted, refused);
    assert!(
        out.teacher_failures.is_empty(),
        "{:?}",
        out.teacher_failures
    );

    let mut own = spec("SGIM-PB", 1500, 3);
    own.algorithm.teacher_offer = agents::algorithm::TeacherOffer::OwnDomain;
    let out = Run::new(ctx, &own).execute().unwrap().output;
    assert!(out.teacher_refusals.is_empty());
    assert!(out.choices.iter().all(|c| c.3.is_empty()));
    assert!(out.choices.iter().any(|c| domains.contains_key(&*c.2)));
}

/// A refusal is the refusing teacher's lesson: its strategy gets one interest value (of zero)
/// in the goal's space, the only one the episode gives it (the episode explores alone and
/// credits autonomous action exploration).
#[test]
fn a_refusal_adds_one_value_of_zero_for_the_teacher() {
    let ctx = context("simulation");
    let world = ctx.setup.world();
    let mut learner = Learner::new(
        world.clone(),
        AlgorithmConfig::shipped("SGIM-PB").unwrap(),
        &ctx.teachers,
        None,
        3,
    )
    .unwrap();
    // Per space: regions, and each strategy's interest values over them.
    let counts = |l: &Learner| -> Vec<(usize, Vec<usize>)> {
        world
            .spaces()
            .iter()
            .map(|&sp| {
                let regions = l.interest_map().regions(sp);
                let per = (0..l.strategies().len())
                    .map(|s| regions.iter().map(|r| r.samples(s)).sum())
                    .collect();
                (regions.len(), per)
            })
            .collect()
    };
    let (mut added, mut refusals) = (0, 0);
    for _ in 0..2000 {
        let before = counts(&learner);
        let r = learner.step().unwrap().unwrap();
        let after = counts(&learner);
        // A split rebuilds its regions' values from their points: no count to compare.
        if !r.teacher_refused || before.iter().zip(&after).any(|(b, a)| b.0 != a.0) {
            continue;
        }
        refusals += 1;
        let name = r.teacher_failed.as_deref().unwrap();
        let t = learner
            .strategies()
            .iter()
            .position(|s| s.name == name)
            .unwrap();
        for (i, &sp) in world.spaces().iter().enumerate() {
            let (b, a) = (before[i].1[t], after[i].1[t]);
            if sp != r.space {
                assert_eq!(
                    a, b,
                    "iteration {}: {name} got a value in {sp}",
                    r.iteration
                );
            } else if a == b + 1 {
                added += 1;
            } else {
                // Only a full window (its oldest value dropped) keeps the count.
                assert_eq!(a, b, "iteration {}: {name} in {sp}", r.iteration);
                assert!(
                    b >= learner.config().params.window,
                    "iteration {}",
                    r.iteration
                );
            }
        }
    }
    assert!(refusals > 0, "no refusal in 2,000 iterations");
    assert!(added > 0, "no refusal added a value ({refusals} refusals)");
}

/// `hindsight = false` (the ablation's): an episode adds one interest value, for its goal (two
/// when a refused teacher's zero comes first); with hindsight, episodes that reach outcomes
/// add one more for each (paper, 3.3.2).
#[test]
fn without_hindsight_only_the_goal_gets_an_interest_value() {
    let ctx = context("simulation");
    let world = ctx.setup.world();
    let points = |l: &Learner| -> usize {
        world
            .spaces()
            .iter()
            .map(|&sp| {
                l.interest_map()
                    .regions(sp)
                    .iter()
                    .map(|r| r.len())
                    .sum::<usize>()
            })
            .sum()
    };
    for hindsight in [false, true] {
        let mut algorithm = AlgorithmConfig::shipped("SGIM-PB").unwrap();
        algorithm.params.hindsight = hindsight;
        let mut learner = Learner::new(world.clone(), algorithm, &ctx.teachers, None, 3).unwrap();
        let mut more = 0;
        for _ in 0..1000 {
            let before = points(&learner);
            let r = learner.step().unwrap().unwrap();
            let added = points(&learner) - before;
            let goal_only = 1 + usize::from(r.teacher_refused);
            if hindsight {
                more += usize::from(added > goal_only);
            } else {
                assert_eq!(added, goal_only, "{r:?}");
            }
        }
        if hindsight {
            assert!(
                more > 100,
                "hindsight added values in {more} episodes of 1,000"
            );
        }
    }
}
