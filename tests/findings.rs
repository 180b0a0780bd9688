//! The paper's findings at a small scale, with fixed seeds (docs/design.md#the-papers-findings).
//! The error comparisons held for 10 of 10 runs of configs/experiments/paper-simulation.toml at
//! 8,000 iterations before issue 15; with issue 15's learner (teachers chosen by the learner
//! included) SGIM-PB's overall error at 8,000 is below SGIM-ACTS's in 6 of those 10 runs, the
//! curves crossing between 5,000 and 10,000 (README, "What it shows"): seeds 1 and 2 are two of
//! the six, so this checks the finding on them, not its robustness. The hierarchy's omega1 was
//! checked on these two seeds.

use agents::{AlgorithmConfig, Testbench};
use common::{Setup, Space};
use runner::{Run, RunContext, RunOutput, RunSpec};
use std::path::Path;
use std::sync::Arc;

fn error(out: &RunOutput, space: Option<Space>) -> f64 {
    let e = &out.evaluations.last().unwrap().1;
    match space {
        None => e.all,
        Some(s) => e.per_space.iter().find(|p| p.0 == s).map(|p| p.1).unwrap(),
    }
}

#[test]
fn sgim_pb_ends_lowest_and_random_actions_never_reach_the_complex_spaces() {
    let setup =
        Setup::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/setups/simulation.toml"))
            .unwrap();
    let teachers = teachers::build_teachers(&setup).unwrap();
    let testbench = Arc::new(Testbench::build(&setup, &teachers).unwrap());
    let ctx = RunContext {
        driver: None,
        setup,
        teachers,
        testbench,
    };
    for seed in [1, 2] {
        let go = |name: &str| {
            let spec = RunSpec {
                algorithm: AlgorithmConfig::shipped(name).unwrap(),
                run: 0,
                iterations: 8000,
                seed,
                evaluate_every: 8000,
                evaluate_at: Vec::new(),
                execution_sample: 0,
            };
            Run::new(&ctx, &spec).execute().unwrap().output
        };
        let (pb, acts, impb, random) = (
            go("SGIM-PB"),
            go("SGIM-ACTS"),
            go("IM-PB"),
            go("RandomAction"),
        );
        for s in [Space::Omega3, Space::Omega4] {
            assert_eq!(
                error(&random, Some(s)),
                5.0,
                "seed {seed}: random actions never reach {s}"
            );
            assert!(
                error(&pb, Some(s)) < error(&acts, Some(s)),
                "seed {seed}: SGIM-PB beats SGIM-ACTS on {s}"
            );
        }
        assert!(
            error(&pb, None) < error(&acts, None),
            "seed {seed}: SGIM-PB ends below SGIM-ACTS"
        );
        assert!(
            error(&pb, None) < error(&impb, None),
            "seed {seed}: SGIM-PB ends below IM-PB"
        );
        assert!(
            error(&pb, None) < error(&random, None),
            "seed {seed}: SGIM-PB ends below RandomAction"
        );
        // The hierarchy as the paper measures it (5.1.1): for omega1's goals, M's procedure
        // search chooses (omega0, omega0) most (at 8,000 iterations omega3 and omega4 are not
        // yet (omega1, omega2) on every seed: README, "What it shows").
        let most = pb
            .hierarchy
            .iter()
            .filter(|(s, _, _)| *s == Space::Omega1)
            .max_by_key(|(_, _, c)| *c)
            .map(|(_, p, _)| p.as_str());
        assert_eq!(
            most,
            Some("omega0,omega0"),
            "seed {seed}: {:?}",
            pb.hierarchy
        );
    }
}
