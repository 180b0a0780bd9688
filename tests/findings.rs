//! The paper's findings at a small scale, with fixed seeds (docs/design.md#the-papers-findings):
//! 10,000 iterations of seeds 1, 2 and 3 (runs 0 to 2 of configs/experiments/paper-simulation.toml).
//! At that scale, in the README's experiment ("What it shows"), SGIM-PB is below SGIM-ACTS
//! overall in 8 of the 10 runs (the curves cross between 8,000 and 10,000), so that comparison is
//! asserted for a majority of the three seeds (seed 2 is one of the two exceptions); the others
//! (RandomAction never reaches omega3 and omega4, SGIM-PB below IM-PB and RandomAction and below
//! SGIM-ACTS on omega3 and omega4, omega1's goals searched through (omega0, omega0)) for each.

use agents::AlgorithmConfig;
use common::{Setup, Space};
use runner::{Run, RunContext, RunOutput, RunSpec};
use std::path::Path;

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
    let ctx = RunContext::of(setup).unwrap();
    let mut below_acts = 0;
    for seed in [1, 2, 3] {
        let go = |name: &str| {
            let spec = RunSpec {
                algorithm: AlgorithmConfig::shipped(name).unwrap(),
                run: 0,
                iterations: 10000,
                seed,
                evaluate_every: 10000,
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
        if error(&pb, None) < error(&acts, None) {
            below_acts += 1;
        }
        assert!(
            error(&pb, None) < error(&impb, None),
            "seed {seed}: SGIM-PB ends below IM-PB"
        );
        assert!(
            error(&pb, None) < error(&random, None),
            "seed {seed}: SGIM-PB ends below RandomAction"
        );
        // The hierarchy as the paper measures it (5.1.1): for omega1's goals, M's procedure
        // search chooses (omega0, omega0) most (omega3 and omega4 are measured on the README's
        // full runs only).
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
    assert!(
        below_acts >= 2,
        "SGIM-PB ends below SGIM-ACTS on {below_acts} of 3 seeds"
    );
}
