//! The physical YuMi on loopback: the EGM driver against `sgim egm-sim` (and against a
//! controller written here when a test needs to see every reference), the table as its own
//! `sgim table` process, and the physical fleet end to end. Every socket is on 127.0.0.1 with a
//! free port; processes are waited for until they serve and killed when a test ends.

mod support;

use common::driver::{DriverError, RobotDriver};
use common::embodiment::{Embodiment, PrimitiveEnd};
use common::{Action, Setup};
use physical::{EgmConfig, EgmDriver};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use std::time::{Duration, Instant};
use support::egm::{egm_file, fleet_files, sim_file, udp_port};
use support::procs::{endpoint, free_port, Proc};
use support::Scratch;

const SETUP: &str = "configs/setups/physical.toml";
const READY: Duration = Duration::from_secs(60);

/// A broker (the zenoh router), `sgim table` and `sgim egm-sim` on loopback.
struct Rig {
    dir: Scratch,
    egm: String,
    session: zenoh::Session,
    _procs: Vec<Proc>,
}

fn rig(name: &str, sim_extra: &str) -> Rig {
    let dir = Scratch::new(name);
    let ep = endpoint(free_port());
    let (driver_port, sim_port) = (udp_port(), udp_port());
    let egm = egm_file(&dir, driver_port, 0.9, 100.0);
    let sim = sim_file(&dir, sim_port, driver_port, sim_extra);
    let mut broker = Proc::start(
        "broker",
        &dir.0,
        &["broker", "--listen", &ep, "--out", &dir.path("broker")],
    );
    broker.wait_ready(READY);
    let mut table = Proc::start(
        "table",
        &dir.0,
        &[
            "table",
            "--config",
            &egm,
            "--setup",
            SETUP,
            "--connect",
            &ep,
        ],
    );
    table.wait_ready(READY);
    let mut egm_sim = Proc::start("egm-sim", &dir.0, &["egm-sim", "--config", &sim]);
    egm_sim.wait_ready(READY);
    let session = fleet::session::open(
        &support::root().join("configs/zenoh/client.json5"),
        &fleet::Endpoints {
            listen: vec![],
            connect: vec![ep],
            ..Default::default()
        },
    )
    .unwrap();
    Rig {
        dir,
        egm,
        session,
        _procs: vec![broker, table, egm_sim],
    }
}

fn setup() -> Setup {
    Setup::load(&support::root().join(SETUP)).unwrap()
}

/// Seeded random one-primitive actions until one ends as `want` (Touch or Air) in the world.
fn primitive_ending(setup: &Setup, touch: bool, seed: u64) -> Action {
    let world = setup.world();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..100_000 {
        let p: Vec<f64> = (0..world.primitive_dim())
            .map(|_| rng.random_range(-1.0..=1.0))
            .collect();
        let a = Action::new(world.primitive_dim(), p).unwrap();
        let ep = world.execute(&a, &mut rng).unwrap();
        let s = &ep.steps[0];
        if s.cancelled.is_none() && s.touch.is_some() == touch {
            return a;
        }
    }
    panic!("no such primitive");
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn a_primitive_through_egm_sim_ends_where_the_world_predicts_with_the_same_touch() {
    let _real_time = support::one_at_a_time();
    let r = rig(
        "egm-primitive",
        "speed = 10.0\nlatency_ms = 8.0\nlag_ms = 20.0",
    );
    let setup = setup();
    let world = setup.world().clone();
    let arm = world.embodiment().as_yumi().unwrap().clone();
    let cfg = EgmConfig::load(Path::new(&r.egm)).unwrap();
    let mut driver = EgmDriver::connect(&cfg, &world, &r.session).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for (k, touch) in [(0, true), (1, false), (2, true), (3, false)] {
        let action = primitive_ending(&setup, touch, 100 + k);
        let expected = world.execute(&action, &mut rng).unwrap();
        let got = driver.execute(&action, &mut rng).unwrap();
        let (e, g) = (&expected.steps[0], &got.steps[0]);
        // Where the world stops the arm (from its exact start pose).
        let mut q = arm.start_state();
        let end = arm.run_primitive(&mut q, action.params(), &mut rng, None);
        assert_eq!(matches!(end, PrimitiveEnd::Touch(_)), touch);
        let off = dist(driver.measured(), &q);
        assert!(
            off < 5e-3,
            "primitive {k}: ends {off} rad from the world's pose"
        );
        assert_eq!(g.cancelled, e.cancelled, "primitive {k}");
        assert_eq!(g.effect, e.effect, "primitive {k}");
        assert_eq!(g.objects.len(), e.objects.len());
        match (e.touch, g.touch) {
            (Some(a), Some(b)) => {
                let d = (a[0] - b[0]).hypot(a[1] - b[1]);
                assert!(d < 0.005, "primitive {k}: touch {d} m from the world's");
            }
            (None, None) => {}
            other => panic!("primitive {k}: touches differ: {other:?}"),
        }
        assert_eq!(
            g.outcomes.get(common::Space::Omega0).is_some(),
            e.outcomes.get(common::Space::Omega0).is_some()
        );
    }
    assert_eq!(driver.stats.refused, 0);
    let _ = &r.dir;
}

#[test]
fn the_physical_fleet_learns_end_to_end_through_egm() {
    let _real_time = support::one_at_a_time();
    let dir = Scratch::new("physical-fleet");
    let (egm, sim) = fleet_files(&dir);
    let root = support::root();
    let p = |f: &str| root.join(f).display().to_string();
    let fleet = format!(
        "[network]\nzenoh_router = \"{}\"\nzenoh_client = \"{}\"\nendpoint = \"tcp/127.0.0.1:7447\"\n\
         [[teachers]]\nname = \"teachers-physical\"\nsetup = \"{}\"\n\
         [[services]]\nname = \"egm-sim\"\nkind = \"egm-sim\"\nconfig = \"{sim}\"\n\
         [[services]]\nname = \"table\"\nkind = \"table\"\nconfig = \"{egm}\"\nsetup = \"{}\"\n\
         [[agents]]\nname = \"physical\"\nsetup = \"{}\"\nalgorithm = \"SGIM-PB\"\n\
         iterations = 200\nseed = 3\negm = \"{egm}\"\n",
        p("configs/zenoh/router.json5"),
        p("configs/zenoh/client.json5"),
        p(SETUP),
        p(SETUP),
        p(SETUP),
    );
    let file = dir.write("fleet.toml", &fleet);
    let out = dir.path("out");
    let ep = endpoint(free_port());
    let started = Instant::now();
    let out = support::fleet::run_fleet(
        &dir,
        &[
            "fleet",
            &file,
            "--out",
            &out,
            "--endpoint",
            &ep,
            "--evaluate-every",
            "100",
        ],
        &["physical", "table", "egm-sim"],
    );
    let logs = |n: &str| {
        std::fs::read_to_string(out.join("logs").join(format!("{n}.log"))).unwrap_or_default()
    };
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.0.join("out/physical/summary.json")).unwrap(),
    )
    .unwrap();
    let agent_log = logs("physical");
    let tail: String = agent_log
        .lines()
        .rev()
        .take(5)
        .collect::<Vec<_>>()
        .join("\n");
    eprintln!("the agent's log ends with:\n{tail}");
    assert_eq!(summary["iterations"], 200, "{summary}");
    assert!(dir.0.join("out/physical/evaluation.csv").is_file());
    // It learnt through the arm: touches reached (omega0), its records published.
    let e0 = summary["final_error"]["omega0"].as_f64().unwrap();
    assert!(e0 < 1.0, "omega0 error {e0}: {summary}");
    assert!(summary["fleet"]["published_records"].as_u64().unwrap() > 0);
    eprintln!(
        "physical fleet, 200 iterations through EGM: {:.1} s; summary: {summary}",
        started.elapsed().as_secs_f64()
    );
}

#[test]
fn a_controller_that_stops_answering_trips_the_watchdog() {
    let _real_time = support::one_at_a_time();
    // The controller answers for 1 s of its time (0.1 s of wall time), then sends nothing.
    let r = rig(
        "egm-watchdog",
        "speed = 10.0\nlatency_ms = 8.0\nlag_ms = 20.0\nmute_after_cycles = 250",
    );
    let setup = setup();
    let cfg = EgmConfig::load(Path::new(&r.egm)).unwrap();
    let mut driver = EgmDriver::connect(&cfg, setup.world(), &r.session).unwrap();
    let action = primitive_ending(&setup, true, 5);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let started = Instant::now();
    let mut tripped = 0;
    for _ in 0..3 {
        match driver.execute(&action, &mut rng) {
            Err(e @ DriverError::Timeout { .. }) => {
                assert!(e.cancels_episode());
                tripped += 1;
            }
            Ok(_) => {}
            Err(e) => panic!("expected the watchdog, got {e}"),
        }
    }
    assert!(tripped >= 2, "the watchdog tripped {tripped} times");
    assert!(started.elapsed() < Duration::from_secs(20));
}

#[test]
fn lost_and_reordered_feedback_do_not_crash_the_driver() {
    let _real_time = support::one_at_a_time();
    let r = rig(
        "egm-lossy",
        "speed = 10.0\nlatency_ms = 8.0\nlag_ms = 20.0\ndrop_probability = 0.1\nreorder_probability = 0.1",
    );
    let setup = setup();
    let cfg = EgmConfig::load(Path::new(&r.egm)).unwrap();
    let mut driver = EgmDriver::connect(&cfg, setup.world(), &r.session).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut done = 0;
    for k in 0..4 {
        let action = primitive_ending(&setup, k % 2 == 0, 200 + k);
        match driver.execute(&action, &mut rng) {
            Ok(ep) => {
                done += 1;
                assert_eq!(ep.steps.len(), 1);
            }
            Err(e) => assert!(e.cancels_episode(), "{e}"),
        }
    }
    assert!(done >= 3, "{:?}", driver.stats);
    assert!(driver.stats.lost > 0, "{:?}", driver.stats);
    assert!(driver.stats.stale > 0, "{:?}", driver.stats);
}

#[test]
fn a_reference_beyond_the_velocity_limits_is_refused_before_it_is_sent() {
    let _real_time = support::one_at_a_time();
    let r = rig(
        "egm-refused",
        "speed = 10.0\nlatency_ms = 8.0\nlag_ms = 20.0",
    );
    let setup = setup();
    let text = std::fs::read_to_string(&r.egm)
        .unwrap()
        .replace("max_slowdown = 8.0", "max_slowdown = 1.0");
    let file = r.dir.write("strict.toml", &text);
    let cfg = EgmConfig::load(Path::new(&file)).unwrap();
    let mut driver = EgmDriver::connect(&cfg, setup.world(), &r.session).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    // 99.7 % of random primitives are faster than the limits (docs/physical-robot.md).
    let action = primitive_ending(&setup, true, 9);
    let before = driver.stats.primitives;
    match driver.execute(&action, &mut rng) {
        Err(DriverError::Refused { primitive, reason }) => {
            assert_eq!(primitive, 0);
            assert!(reason.contains("refused before sending"), "{reason}");
            assert!(reason.contains("rad/s"), "{reason}");
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    assert_eq!(driver.stats.primitives, before + 1);
    // The arm did not move: it is still at its start pose, within the settling tolerance.
    let start = setup.world().embodiment().start_state();
    assert!(dist(driver.measured(), &start) < 2e-3);
}
