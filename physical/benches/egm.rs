//! The EGM streaming loop on loopback, at a real controller's pace (250 Hz, `speed` 1): the
//! period jitter of the references the driver sends (median and p99 of |period - 4 ms|), and the
//! wall time of one primitive through EGM against the same primitive in the pure simulator.
//! Prints its figures; asserts nothing. `cargo bench -p physical --bench egm`

use common::{Action, RobotDriver, Setup};
use physical::config::{EgmConfig, SimConfig};
use rand::{Rng, SeedableRng};
use std::net::UdpSocket;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

fn port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let setup = Setup::load(&root.join("configs/setups/physical.toml")).unwrap();
    let world = setup.world().clone();
    let dir = std::env::temp_dir().join(format!("sgim-egm-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (driver_port, sim_port) = (port(), port());
    let egm = std::fs::read_to_string(root.join("configs/egm/physical.toml"))
        .unwrap()
        .replace("127.0.0.1:6510", &format!("127.0.0.1:{driver_port}"))
        .replace("127.0.0.1:6512", &format!("127.0.0.1:{}", port()));
    let egm_path = dir.join("egm.toml");
    std::fs::write(&egm_path, egm).unwrap();
    let sim = format!(
        "rate_hz = 250.0\nspeed = 1.0\nlatency_ms = 8.0\nlag_ms = 20.0\n[[channels]]\narm = \"right\"\n\
         listen = \"127.0.0.1:{sim_port}\"\nsensor = \"127.0.0.1:{driver_port}\"\n\
         start = [0.42, -1.48, -1.21, 0.75, 0.8, 0.45, 1.21]\n"
    );
    let sim_path = dir.join("sim.toml");
    std::fs::write(&sim_path, sim).unwrap();
    let cfg = EgmConfig::load(&egm_path).unwrap();
    let controller = physical::egm_sim::start(&SimConfig::load(&sim_path).unwrap()).unwrap();

    let ep = format!("tcp/127.0.0.1:{}", port());
    let router = fleet::session::open(
        &root.join("configs/zenoh/router.json5"),
        &fleet::Endpoints {
            listen: vec![ep.clone()],
            ..Default::default()
        },
    )
    .unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let (s, w, r, st) = (
        router.clone(),
        world.clone(),
        cfg.robot.clone(),
        stop.clone(),
    );
    let (tx, rx) = std::sync::mpsc::channel();
    let table = std::thread::spawn(move || {
        let mut t = physical::table_process::KinematicTable::new(w).unwrap();
        physical::table_process::serve(&s, &r, &mut t, Duration::from_secs(2), &st, || {
            let _ = tx.send(());
        })
        .unwrap()
    });
    rx.recv().unwrap();
    let mut driver = physical::EgmDriver::connect(&cfg, &world, &router).unwrap();

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let mut primitives = Vec::new();
    while primitives.len() < 5 {
        let p: Vec<f64> = (0..world.primitive_dim())
            .map(|_| rng.random_range(-1.0..=1.0))
            .collect();
        let a = Action::new(world.primitive_dim(), p).unwrap();
        let ep = world.execute(&a, &mut rng).unwrap();
        if ep.steps[0].cancelled.is_none() {
            primitives.push(a);
        }
    }
    let dt = 1.0 / cfg.rate_hz;
    let mut jitter: Vec<f64> = Vec::new();
    for a in &primitives {
        // Simulator
        let t = Instant::now();
        let n = 1000;
        for _ in 0..n {
            std::hint::black_box(world.execute(a, &mut rng).unwrap());
        }
        let sim_us = t.elapsed().as_secs_f64() / n as f64 * 1e6;
        // Through EGM (the reset to the start pose included, as in every action)
        driver.record_send_times(true);
        let t = Instant::now();
        let ep = driver.execute(a, &mut rng);
        let egm_s = t.elapsed().as_secs_f64();
        let times = driver.take_send_times();
        for w in times.windows(2) {
            jitter.push(((w[1] - w[0]).as_secs_f64() - dt).abs() * 1e3);
        }
        let mut q = world.embodiment().start_state();
        world.embodiment().as_yumi().unwrap();
        let _ = world
            .embodiment()
            .run_primitive(&mut q, a.params(), &mut rng, None);
        println!(
            "primitive: {:?}; through EGM {:.3} s (reset and settling included), simulator {:.1} us; {} references",
            ep.map(|e| e.steps[0].touch.is_some()).map_err(|e| e.to_string()),
            egm_s,
            sim_us,
            times.len()
        );
    }
    jitter.sort_by(f64::total_cmp);
    let pct = |p: f64| jitter[((jitter.len() - 1) as f64 * p) as usize];
    println!(
        "streaming period jitter at {} Hz on loopback over {} periods: median {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        cfg.rate_hz,
        jitter.len(),
        pct(0.5),
        pct(0.99),
        jitter.last().copied().unwrap_or(0.0)
    );
    println!("driver: {:?}", driver.stats);
    stop.store(true, std::sync::atomic::Ordering::SeqCst);
    let _ = table.join();
    let _ = controller.stop();
    let _ = std::fs::remove_dir_all(&dir);
}
