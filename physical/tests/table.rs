//! The table process's rules are the world's: fed the world's own joint trajectory, the
//! kinematic table makes the world's steps (to rounding); and its reports cross the wire unchanged.

use common::table::CancelRule;
use common::wire::{self, JointSamples, Message, TableReport};
use common::{Action, Setup};
use physical::table_process::{KinematicTable, TableSource};
use rand::{Rng, SeedableRng};

#[test]
fn fed_the_worlds_trajectory_the_table_makes_the_worlds_steps() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let setup = Setup::load(&root.join("configs/setups/physical.toml")).unwrap();
    let world = setup.world().clone();
    let mut table = KinematicTable::new(world.clone()).unwrap();
    let per_primitive = world.clone().with_cancel_rule(CancelRule::LaterPrimitives);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let (mut touches, mut episodes) = (0, 0);
    for episode in 1..=300u64 {
        let n = rng.random_range(1..=4);
        let p: Vec<f64> = (0..n * world.primitive_dim())
            .map(|_| rng.random_range(-1.0..=1.0))
            .collect();
        let action = Action::new(world.primitive_dim(), p).unwrap();
        // The table reports each primitive as it ends: the world's steps before its episode
        // rule (a whole-action cancel, applied by the driver once the action is over).
        let (expected, traces) = per_primitive.execute_traced(&action, &mut rng).unwrap();
        table.reset(episode);
        let mut q = world.embodiment().start_state();
        for (i, (step, trace)) in expected.steps.iter().zip(&traces).enumerate() {
            let collision = step.cancelled == Some(common::world::Cancel::Collision);
            let mut joints = vec![q.clone()];
            if !collision {
                joints.extend(trace.iter().cloned());
            }
            let samples = joints.len() as u64;
            let _ = table.joints(&JointSamples {
                robot: "yumi".into(),
                episode,
                primitive: i as u32,
                first: 0,
                joints,
            });
            let got = table
                .end_primitive(episode, i as u32, samples, collision)
                .unwrap();
            // The same rules; the kinematics differ by rounding only (the world advances its
            // sines and cosines incrementally along the trajectory).
            let at = format!("episode {episode}, primitive {i}: {got:?} against {step:?}");
            assert_eq!(got.effect, step.effect, "{at}");
            assert_eq!(got.cancelled, step.cancelled, "{at}");
            assert_eq!(got.touch.is_some(), step.touch.is_some(), "{at}");
            let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9);
            if let (Some(a), Some(b)) = (got.touch, step.touch) {
                assert!(close(&a, &b), "{at}");
            }
            for (a, b) in got.objects.iter().zip(&step.objects) {
                assert!(close(a, b), "{at}");
            }
            for ((sa, a), (sb, b)) in got.outcomes.iter().zip(step.outcomes.iter()) {
                assert_eq!(sa, sb, "{at}");
                assert!(close(a.as_slice(), b.as_slice()), "{at}");
            }
            touches += usize::from(step.touch.is_some());
            // The next primitive starts where the world stopped this one.
            let _ = world.embodiment().run_primitive(
                &mut q,
                action.primitives().nth(i).unwrap(),
                &mut rng,
                None,
            );
            let r = TableReport::from_step(7, "yumi", episode, i as u32, &got);
            let back = wire::decode(&wire::encode(&Message::TableReport(r.clone())).unwrap());
            assert_eq!(back.unwrap(), Message::TableReport(r));
            if step.cancelled.is_some() {
                break;
            }
        }
        episodes += 1;
    }
    assert!(touches > 10, "{touches} touches in {episodes} episodes");
}
