//! The world's contract: kinematics from the URDF, the table's rules through whole actions,
//! collisions, and outcomes that stay in their bounds.

use common::embodiment::{Embodiment, PrimitiveEnd};
use common::robot::RobotModel;
use common::table::CancelRule;
use common::world::Cancel;
use common::{Action, Setup, Space};
use proptest::prelude::*;
use rand::Rng;
use std::path::{Path, PathBuf};

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs")
}

fn setup(name: &str) -> Setup {
    Setup::load(&configs().join(format!("setups/{name}.toml"))).expect("shipped setup loads")
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn tip(model: &RobotModel, side: &str, q: &[f64]) -> [f64; 3] {
    let p = model
        .chain("yumi_body", &format!("yumi_tip_{side}"))
        .unwrap()
        .tip_position(q);
    [p.x, p.y, p.z]
}

#[test]
fn start_pose_puts_the_tips_where_the_kinematics_facts_say() {
    let model = RobotModel::load(&configs().join("robots/yumi.urdf")).unwrap();
    let right = tip(&model, "r", &[0.42, -1.48, -1.21, 0.75, 0.8, 0.45, 1.21]);
    let left = tip(&model, "l", &[-0.42, -1.48, 1.21, 0.75, -0.8, 0.45, 1.21]);
    assert!(
        dist(right, [0.418, -0.26, 0.284]) < 0.005,
        "right tip {right:?}"
    );
    assert!(
        dist(left, [0.418, 0.26, 0.284]) < 0.005,
        "left tip {left:?}"
    );
}

#[test]
fn left_arm_mirrors_the_right_at_random_poses() {
    let model = RobotModel::load(&configs().join("robots/yumi.urdf")).unwrap();
    let chain = model.chain("yumi_body", "yumi_tip_r").unwrap();
    let limits = chain.limits();
    let mut rng = common::seeded_rng(7);
    for _ in 0..200 {
        let q: Vec<f64> = limits
            .iter()
            .map(|l| rng.random_range(l.lower..l.upper))
            .collect();
        let sign = [-1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0];
        let ql: Vec<f64> = q.iter().zip(sign).map(|(a, s)| a * s).collect();
        let r = tip(&model, "r", &q);
        let l = tip(&model, "l", &ql);
        let mirrored = [r[0], -r[1], r[2]];
        assert!(
            dist(mirrored, l) < 0.005,
            "q = {q:?}: right {r:?}, left {l:?}"
        );
    }
}

#[test]
fn start_pose_is_collision_free_in_every_yumi_setup() {
    for name in ["simulation", "left-arm", "physical"] {
        let s = setup(name);
        let arm = s.world().embodiment().as_yumi().unwrap();
        assert_eq!(arm.collision_at(&arm.start_state()), None, "{name}");
    }
}

/// Random primitives from `state` until one ends as `want` says; deterministic for a seed.
fn find_primitive(
    arm: &dyn Embodiment,
    state: &[f64],
    seed: u64,
    want: impl Fn(&PrimitiveEnd) -> bool,
) -> (Vec<f64>, Vec<f64>) {
    let mut rng = common::seeded_rng(seed);
    for _ in 0..200_000 {
        let p: Vec<f64> = (0..arm.primitive_dim())
            .map(|_| rng.random_range(-1.0..=1.0))
            .collect();
        let mut q = state.to_vec();
        if want(&arm.run_primitive(&mut q, &p, &mut rng, None)) {
            return (p, q);
        }
    }
    panic!("no such primitive found");
}

#[test]
fn a_collision_cancels_the_whole_action_or_under_the_old_rule_the_rest() {
    let s = setup("simulation");
    let world = s.world();
    let arm = world.embodiment();
    let (p1, after1) = find_primitive(arm, &arm.start_state(), 1, |e| {
        matches!(e, PrimitiveEnd::Touch(_))
    });
    let (p2, _) = find_primitive(arm, &after1, 2, |e| *e == PrimitiveEnd::Collision);
    let (p3, _) = find_primitive(arm, &arm.start_state(), 3, |e| *e == PrimitiveEnd::Air);
    let action = Action::from_primitives(arm.primitive_dim(), &[p1, p2, p3]).unwrap();

    // The paper's rule, the default: the action reaches nothing, the touch before included.
    assert_eq!(world.table().cancel_rule, CancelRule::WholeAction);
    let ep = world.execute(&action, &mut common::seeded_rng(0)).unwrap();
    assert_eq!(ep.steps.len(), 3);
    assert_eq!(ep.steps[0].cancelled, Some(Cancel::Later));
    assert!(ep.steps[0].touch.is_some(), "the touch happened");
    assert!(ep.steps.iter().all(|s| s.outcomes.is_empty()));
    assert_eq!(ep.steps[1].cancelled, Some(Cancel::Collision));
    assert_eq!(ep.steps[2].cancelled, Some(Cancel::Earlier));
    assert!(ep.completed().is_empty());
    assert!(ep.final_outcomes().is_empty());
    assert_eq!(ep.primitives_run(), 2, "the arm ran up to the collision");

    // The rule of setups with cancel_rule = "later_primitives": the steps before keep theirs.
    let old = world.clone().with_cancel_rule(CancelRule::LaterPrimitives);
    let ep = old.execute(&action, &mut common::seeded_rng(0)).unwrap();
    assert!(ep.steps[0].cancelled.is_none());
    assert!(
        ep.steps[0].outcomes.get(Space::Omega0).is_some(),
        "the touch is kept"
    );
    assert_eq!(ep.steps[1].cancelled, Some(Cancel::Collision));
    assert!(ep.steps[1].outcomes.is_empty());
    assert_eq!(ep.steps[2].cancelled, Some(Cancel::Earlier));
    assert_eq!(ep.completed().len(), 1);
    assert_eq!(ep.final_outcomes(), ep.steps[0].outcomes);
    assert_eq!(ep.primitives_run(), 2);
}

#[test]
fn the_planar_arm_touches_where_its_hand_is() {
    let s = setup("planar-arm");
    let arm = s.world().embodiment().as_planar().unwrap();
    let lengths: f64 = arm.lengths().iter().sum();
    assert!((lengths - 1.0).abs() < 1e-12);
    assert!(arm.lengths()[0] / arm.lengths()[1] - 1.5 < 1e-12);
    // The first joint at pi/6, the others straight: the hand at (cos 30deg, sin 30deg).
    let action = Action::new(7, vec![0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
    let ep = s
        .world()
        .execute(&action, &mut common::seeded_rng(3))
        .unwrap();
    let t = ep.steps[0].touch.expect("the hand is on the table");
    let want = arm.hand(&arm.angles(action.primitive(0)));
    assert!(
        (want[0] - 0.866).abs() < 1e-3 && (want[1] - 0.5).abs() < 1e-3,
        "{want:?}"
    );
    assert!(
        (t[0] - want[0]).abs() < 0.1 && (t[1] - want[1]).abs() < 0.1,
        "noise is small: {t:?}"
    );
    assert_ne!(t, want, "the touch carries noise");
    let again = s
        .world()
        .execute(&action, &mut common::seeded_rng(3))
        .unwrap();
    assert_eq!(ep, again, "the noise is seeded");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Outcomes stay within their spaces' bounds and are never NaN, whatever the action.
    #[test]
    fn outcomes_are_finite_and_within_bounds(
        name in prop::sample::select(vec!["simulation", "physical", "left-arm", "planar-arm"]),
        len in 1usize..6,
        seed in any::<u64>(),
    ) {
        let s = setup(name);
        let world = s.world();
        let mut rng = common::seeded_rng(seed);
        let dim = world.primitive_dim();
        let params: Vec<f64> = (0..dim * len).map(|_| rng.random_range(-1.0..=1.0)).collect();
        let ep = world.execute(&Action::new(dim, params).unwrap(), &mut rng).unwrap();
        prop_assert_eq!(ep.steps.len(), len);
        for step in &ep.steps {
            for (space, o) in step.outcomes.iter() {
                prop_assert!(world.has_space(space));
                prop_assert_eq!(o.len(), space.dims());
                prop_assert!(o.as_slice().iter().all(|v| v.is_finite()), "{:?}", o);
                prop_assert!(world.bounds(space).contains(o.as_slice(), 1e-9), "{} {:?}", space, o);
            }
        }
    }
}

/// The fuzz job's first find (docs/reliability.md; issue 16, item 10): a planar setup with
/// `robot.joints = 4294967296` made the process allocate 32 GiB and abort. It is refused, with
/// the file and the field named.
#[test]
fn a_setup_with_four_billion_joints_is_refused_not_an_abort() {
    let shipped = std::fs::read_to_string(configs().join("setups/planar-arm.toml")).unwrap();
    assert!(shipped.contains("joints = 7\n"));
    let dir = std::env::temp_dir().join(format!("sgim-joints-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("planar-arm.toml");
    std::fs::write(
        &file,
        shipped.replace("joints = 7\n", "joints = 4294967296\n"),
    )
    .unwrap();
    let e = match Setup::load(&file) {
        Ok(_) => panic!("a setup of 4,294,967,296 joints was accepted"),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains("robot.joints") && e.contains("planar-arm.toml"),
        "{e}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}
