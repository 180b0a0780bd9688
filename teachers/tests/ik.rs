//! Inverse kinematics and the reachable table, on the shipped setups.

use common::embodiment::Embodiment;
use common::Setup;
use rand::Rng;
use std::path::Path;
use teachers::ik::{reach_grid, table_grid, Ik, IkError, IkTarget, ReachMap, REACH_TOLERANCE};

fn setup(name: &str) -> Setup {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../configs/setups/{name}.toml"));
    Setup::load(&path).expect("shipped setup loads")
}

#[test]
fn ik_reaches_random_reachable_points_to_5_mm() {
    for name in ["simulation", "left-arm", "physical"] {
        let s = setup(name);
        let arm = s.world().embodiment().as_yumi().expect("a YuMi arm");
        let table = s.world().table().clone();
        let step = 0.05;
        let grid = table_grid(&table, step);
        let poses = reach_grid(arm, &grid);
        let mut ik = Ik::new(arm.chain());
        let mut rng = common::seeded_rng(7);
        let mut tested = 0;
        while tested < 40 {
            let p = [
                rng.random_range(table.x[0]..=table.x[1]),
                rng.random_range(table.y[0]..=table.y[1]),
            ];
            // Seeded from the nearest reachable node's pose, as the grid itself is solved.
            let i = ((p[0] - table.x[0]) / step).round() as usize;
            let k = ((p[1] - table.y[0]) / step).round() as usize;
            let Some(seed) = poses[i.min(grid.len() - 1)][k.min(grid[0].len() - 1)].clone() else {
                continue;
            };
            tested += 1;
            for vertical in [true, false] {
                let target = IkTarget {
                    position: [p[0], p[1], table.z + 0.01],
                    vertical,
                };
                let sol = ik.solve(&target, &seed).unwrap();
                let tip = arm.tip_position(&sol.q);
                let err = ((tip[0] - p[0]).powi(2)
                    + (tip[1] - p[1]).powi(2)
                    + (tip[2] - table.z - 0.01).powi(2))
                .sqrt();
                assert!(err < 0.005, "{name}: {p:?} vertical {vertical}: {err} m");
                assert!((err - sol.position_error).abs() < 1e-9);
                if vertical {
                    assert!(sol.orientation_error < 0.05, "{name}: {p:?}: hand tilted");
                }
                let limits = arm.chain().limits();
                for (q, l) in sol.q.iter().zip(&limits) {
                    assert!(*q >= l.lower && *q <= l.upper, "{name}: joint limits");
                }
            }
        }
    }
}

#[test]
fn ik_respects_tighter_bounds() {
    let s = setup("simulation");
    let arm = s.world().embodiment().as_yumi().unwrap();
    let pm = arm.param_map();
    let mut ik = Ik::with_bounds(arm.chain(), &pm.goal_low, &pm.goal_high).unwrap();
    let target = IkTarget {
        position: [0.35, 0.0, 0.14],
        vertical: true,
    };
    let sol = ik.solve(&target, &arm.start_state()).unwrap();
    for j in 0..sol.q.len() {
        assert!(sol.q[j] >= pm.goal_low[j] && sol.q[j] <= pm.goal_high[j]);
    }
}

#[test]
fn bad_ik_input_is_an_error() {
    let s = setup("simulation");
    let arm = s.world().embodiment().as_yumi().unwrap();
    let mut ik = Ik::new(arm.chain());
    let ok = IkTarget {
        position: [0.3, 0.0, 0.2],
        vertical: false,
    };
    assert!(matches!(
        ik.solve(&ok, &[0.0; 3]),
        Err(IkError::SeedSize {
            got: 3,
            expected: 7
        })
    ));
    let nan = IkTarget {
        position: [f64::NAN, 0.0, 0.2],
        vertical: true,
    };
    assert_eq!(ik.solve(&nan, &arm.start_state()), Err(IkError::NotFinite));
    let mut seed = arm.start_state();
    seed[2] = f64::INFINITY;
    assert_eq!(ik.solve(&ok, &seed), Err(IkError::NotFinite));
    assert!(matches!(
        Ik::with_bounds(arm.chain(), &[0.0; 7], &[1.0; 6]),
        Err(IkError::BoundsSize { .. })
    ));
    let mut hi = vec![1.0; 7];
    hi[4] = -1.0;
    assert!(matches!(
        Ik::with_bounds(arm.chain(), &[0.0; 7], &hi),
        Err(IkError::BadBounds { joint: 4, .. })
    ));
}

#[test]
fn reachable_points_are_deterministic_reachable_and_cover_most_of_the_table() {
    let s = setup("simulation");
    let world = s.world();
    let arm = world.embodiment().as_yumi().unwrap();
    let a = teachers::reachable_table_points(world, 0.05);
    let b = teachers::reachable_table_points(world, 0.05);
    assert_eq!(a, b, "deterministic");
    let all = table_grid(world.table(), 0.05).concat().len();
    assert!(
        a.len() * 10 >= all * 7,
        "{} of {all} points reachable",
        a.len()
    );
    // Every point returned has a collision-free hand-vertical pose (the grid's own answer).
    let grid = table_grid(world.table(), 0.05);
    let poses = reach_grid(arm, &grid);
    for (p, q) in grid.concat().iter().zip(poses.concat()) {
        assert_eq!(a.contains(p), q.is_some());
        if let Some(q) = q {
            assert!(arm.collision_at(&q).is_none());
            let tip = arm.tip_position(&q);
            assert!((tip[0] - p[0]).hypot(tip[1] - p[1]) <= REACH_TOLERANCE);
        }
    }
    // The near corner by the body is beyond the hand's box; the middle of the table is not.
    let map = ReachMap::new(world, 0.05);
    assert!(map.contains([0.35, -0.1]));
    assert!(!map.contains([0.15, 0.0]));
    assert!(!map.contains([0.6, 0.0]), "off the table");
}

#[test]
fn the_left_arm_mirrors_the_right() {
    let right = teachers::reachable_table_points(setup("simulation").world(), 0.05);
    let left = teachers::reachable_table_points(setup("left-arm").world(), 0.05);
    let mirrored = right
        .iter()
        .filter(|p| {
            left.iter()
                .any(|q| (q[0] - p[0]).abs() < 1e-9 && (q[1] + p[1]).abs() < 1e-9)
        })
        .count();
    assert!(
        mirrored * 10 >= right.len() * 9,
        "{mirrored} of {}",
        right.len()
    );
}

#[test]
fn planar_reach_is_the_disk_of_its_length() {
    let s = setup("planar-arm");
    let pts = teachers::reachable_table_points(s.world(), 0.1);
    assert!(!pts.is_empty());
    for p in &pts {
        assert!(p[0].hypot(p[1]) <= 1.0 + 1e-12);
    }
    let all = table_grid(s.world().table(), 0.1).concat();
    let inside = all.iter().filter(|p| p[0].hypot(p[1]) <= 1.0).count();
    assert_eq!(pts.len(), inside);
}

#[test]
fn a_bad_step_gives_no_points() {
    let s = setup("planar-arm");
    for step in [0.0, -0.1, f64::NAN, f64::INFINITY] {
        assert!(teachers::reachable_table_points(s.world(), step).is_empty());
    }
}
