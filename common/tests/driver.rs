//! The robot drivers' contract: the simulator without latency or noise is the world itself, noise
//! is reproducible from the seed, and a bad `[driver]` section is refused naming file and field.

use common::driver::{DriverError, RobotDriver, SimulatedDriver, SimulatorParams};
use common::{Action, ConfigError, Setup};
use rand::Rng;
use std::path::{Path, PathBuf};
use std::time::Duration;

fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs")
}

fn setup(name: &str) -> Setup {
    Setup::load(&configs().join(format!("setups/{name}.toml"))).expect("shipped setup loads")
}

/// `count` random actions of 1 to 4 primitives, from `seed`.
fn actions(setup: &Setup, count: usize, seed: u64) -> Vec<Action> {
    let dim = setup.world().primitive_dim();
    let mut rng = common::seeded_rng(seed);
    (0..count)
        .map(|_| {
            let len = rng.random_range(1..=4);
            let params = (0..len * dim)
                .map(|_| rng.random_range(-1.0..=1.0))
                .collect();
            Action::new(dim, params).unwrap()
        })
        .collect()
}

#[test]
fn the_simulator_without_latency_or_noise_is_the_world() {
    for name in ["simulation", "physical", "planar-arm"] {
        let s = setup(name);
        let world = s.world().clone();
        let mut driver = SimulatedDriver::new(world.clone());
        // One generator through many episodes: the driver must draw exactly what the world does.
        let (mut a, mut b) = (common::seeded_rng(7), common::seeded_rng(7));
        for action in actions(&s, 200, 1) {
            let want = world.execute(&action, &mut a).unwrap();
            let got = driver.execute(&action, &mut b).unwrap();
            assert_eq!(got, want, "{name}");
        }
        assert_eq!(a.random::<u64>(), b.random::<u64>(), "{name}: same draws");
    }
}

#[test]
fn a_setup_without_a_driver_section_runs_the_plain_simulator() {
    let s = setup("simulation");
    assert!(!std::fs::read_to_string(&s.file)
        .unwrap()
        .contains("[driver]"));
    assert_eq!(
        s.config.driver.simulator_params(),
        SimulatorParams::default()
    );
    let mut driver = s.driver().unwrap();
    let (mut a, mut b) = (common::seeded_rng(3), common::seeded_rng(3));
    for action in actions(&s, 50, 2) {
        assert_eq!(
            driver.execute(&action, &mut a).unwrap(),
            s.world().execute(&action, &mut b).unwrap()
        );
    }
}

#[test]
fn joint_noise_changes_outcomes_reproducibly() {
    let s = setup("simulation");
    let noisy = SimulatorParams {
        latency: Duration::ZERO,
        joint_noise: 0.01,
    };
    let run = |seed: u64| {
        let mut d = SimulatedDriver::with_params(s.world().clone(), noisy);
        let mut rng = common::seeded_rng(seed);
        actions(&s, 300, 5)
            .iter()
            .map(|a| d.execute(a, &mut rng).unwrap())
            .collect::<Vec<_>>()
    };
    let exact: Vec<_> = {
        let mut rng = common::seeded_rng(11);
        actions(&s, 300, 5)
            .iter()
            .map(|a| s.world().execute(a, &mut rng).unwrap())
            .collect()
    };
    let first = run(11);
    assert_eq!(first, run(11), "a seed fixes the noisy episodes");
    assert_ne!(first, run(12), "another seed, other noise");
    let changed = first.iter().zip(&exact).filter(|(n, e)| n != e).count();
    assert!(changed > 0, "noise changes some episodes");
    // Noise moves touches a little; it does not make another robot.
    let mut moved = Vec::new();
    for (n, e) in first.iter().zip(&exact) {
        for (sn, se) in n.steps.iter().zip(&e.steps) {
            if let (Some(p), Some(q)) = (sn.touch, se.touch) {
                moved.push((p[0] - q[0]).hypot(p[1] - q[1]));
            }
        }
    }
    moved.sort_by(f64::total_cmp);
    assert!(!moved.is_empty());
    let median = moved[moved.len() / 2];
    assert!(
        median > 0.0 && median < 0.05,
        "median touch shift {median} m"
    );
}

#[test]
fn the_physical_setup_drives_the_simulator_without_latency() {
    let s = setup("physical");
    let d = &s.config.driver;
    assert_eq!(d.kind, "simulator");
    assert_eq!(d.latency_ms, 0.0, "tests stay fast");
    // 0 so that the README's measured physical figures stay those of the shipped file.
    assert_eq!(d.joint_noise, 0.0);
    let describe = s.driver().unwrap().describe();
    assert!(describe.contains("simulator"), "{describe}");
}

/// physical.toml with `[driver]` lines replaced, written to a temporary file.
fn physical_with(tag: &str, driver: &str) -> PathBuf {
    let original = configs().join("setups/physical.toml");
    let text = std::fs::read_to_string(&original).unwrap();
    let urdf = configs().join("robots/yumi.urdf");
    let head = text.split("\n[driver]").next().unwrap().replace(
        "\"../robots/yumi.urdf\"",
        &format!("{:?}", urdf.display().to_string()),
    );
    let dir = std::env::temp_dir().join(format!("sgim-driver-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{tag}.toml"));
    std::fs::write(&path, format!("{head}\n[driver]\n{driver}\n")).unwrap();
    path
}

fn refused(tag: &str, driver: &str) -> (PathBuf, String, String) {
    let path = physical_with(tag, driver);
    let Err(e) = Setup::load(&path) else {
        panic!("{tag}: accepted");
    };
    let message = e.to_string();
    match e {
        ConfigError::Invalid { field, .. } => (path, field, message),
        _ => panic!("{tag}: not a field error: {message}"),
    }
}

#[test]
fn the_edited_copy_loads_when_the_driver_is_good() {
    let path = physical_with(
        "good",
        "kind = \"simulator\"\nlatency_ms = 2.5\njoint_noise = 0.0",
    );
    let s = Setup::load(&path).unwrap();
    let p = s.config.driver.simulator_params();
    assert_eq!(p.latency, Duration::from_micros(2500));
    assert_eq!(p.joint_noise, 0.0);
    // Only the kind: the rest defaults to 0.
    let path = physical_with("kind-only", "kind = \"simulator\"");
    let s = Setup::load(&path).unwrap();
    assert_eq!(
        s.config.driver.simulator_params(),
        SimulatorParams::default()
    );
}

#[test]
fn a_bad_driver_section_is_refused_naming_file_and_field() {
    for (tag, driver, field) in [
        ("negative-latency", "latency_ms = -1.0", "driver.latency_ms"),
        ("nan-latency", "latency_ms = nan", "driver.latency_ms"),
        ("inf-latency", "latency_ms = inf", "driver.latency_ms"),
        ("huge-latency", "latency_ms = 1e12", "driver.latency_ms"),
        ("negative-noise", "joint_noise = -0.1", "driver.joint_noise"),
        ("nan-noise", "joint_noise = nan", "driver.joint_noise"),
        ("unknown-kind", "kind = \"egm\"", "driver.kind"),
    ] {
        let (path, got, message) = refused(tag, driver);
        assert_eq!(got, field, "{tag}: {message}");
        assert!(
            message.contains(&path.display().to_string()),
            "{tag}: {message}"
        );
        assert!(message.contains(field), "{tag}: {message}");
    }
    let (_, _, message) = refused("unknown-kind-2", "kind = \"egm\"");
    assert!(
        message.contains("simulator"),
        "lists the known kinds: {message}"
    );
}

#[test]
fn an_unknown_field_in_the_driver_section_is_refused_naming_the_file() {
    let path = physical_with("unknown-field", "latency = 3.0");
    let message = Setup::load(&path).unwrap_err().to_string();
    assert!(message.contains(&path.display().to_string()), "{message}");
    assert!(message.contains("latency"), "{message}");
}

#[test]
fn only_refusals_and_timeouts_cancel_a_single_episode() {
    let refused = DriverError::Refused {
        primitive: 0,
        reason: "joint 3 near its limit".into(),
    };
    let timeout = DriverError::Timeout {
        primitive: 1,
        after_ms: 3000,
    };
    assert!(refused.cancels_episode() && timeout.cancels_episode());
    assert!(!DriverError::Link("socket closed".into()).cancels_episode());
    assert!(!DriverError::World(common::WorldError::Empty).cancels_episode());
    let unknown = common::driver::from_config(
        "egm",
        setup("planar-arm").world(),
        SimulatorParams::default(),
    );
    assert!(matches!(unknown, Err(DriverError::UnknownKind { .. })));
}
