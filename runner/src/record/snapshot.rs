//! The interest map as the `/interest_map` channel's message.

use super::messages::{InterestMapMsg, RegionMsg, SpaceMapMsg};
use agents::interest_map::InterestMap;
use agents::strategy::Strategy;
use common::World;

/// The interest map's regions, bounds in each space's units.
pub fn interest_map_snapshot(
    iteration: usize,
    map: &InterestMap,
    strategies: &[Strategy],
    world: &World,
) -> InterestMapMsg {
    let spaces = world
        .spaces()
        .iter()
        .map(|&s| {
            let b = world.bounds(s);
            let d = s.dims();
            let regions: Vec<RegionMsg> = map
                .regions(s)
                .iter()
                .map(|r| RegionMsg {
                    low: b.denormalise(&r.low)[..d]
                        .iter()
                        .map(|&v| v as f32)
                        .collect(),
                    high: b.denormalise(&r.high)[..d]
                        .iter()
                        .map(|&v| v as f32)
                        .collect(),
                    points: r.len(),
                    interest: (0..strategies.len())
                        .map(|i| r.interest(i) as f32)
                        .collect(),
                })
                .collect();
            let n = regions.len().max(1) as f64;
            let mean_interest = strategies
                .iter()
                .enumerate()
                .map(|(i, st)| {
                    let sum: f64 = regions.iter().map(|r| r.interest[i] as f64).sum();
                    (st.name.clone(), sum / n)
                })
                .collect();
            SpaceMapMsg {
                space: s,
                region_count: regions.len(),
                mean_interest,
                regions,
            }
        })
        .collect();
    InterestMapMsg {
        iteration,
        strategies: strategies.iter().map(|s| s.name.clone()).collect(),
        spaces,
    }
}
