//! The physical robot's files for tests (tests/physical.rs, tests/multihost.rs): the EGM
//! driver's and the simulated controller's, on UDP ports of 127.0.0.1.

use super::Scratch;
use std::net::UdpSocket;

pub fn udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// How far the arm may lag its reference here. The debug build (`cargo test`) on a shared
/// two-core machine answers the controller (250 Hz, run 10 to 20 times faster than real time)
/// late at times, and the arm then lags its reference: by 0.350 to 0.359 rad in these tests'
/// logs at first, past the shipped 0.35 rad; later by 0.70 to 0.72 rad in tests/multihost.rs's
/// physical host, and 0.706 rad once in tests/physical.rs within a whole `.ci/run`. Refusals
/// that test nothing here: no test of these files expects one from the lag.
pub const DIVERGENCE_RAD: f64 = 1.5;

/// The driver's EGM file, with `safety` lines replacing the defaults' where given.
pub fn egm_file(
    dir: &Scratch,
    driver_port: u16,
    velocity_fraction: f64,
    watchdog_ms: f64,
) -> String {
    let text = std::fs::read_to_string(super::root().join("configs/egm/physical.toml"))
        .unwrap()
        .replace("127.0.0.1:6510", &format!("127.0.0.1:{driver_port}"))
        .replace("127.0.0.1:6512", &format!("127.0.0.1:{}", udp_port()))
        .replace(
            "velocity_fraction = 0.9",
            &format!("velocity_fraction = {velocity_fraction}"),
        )
        .replace(
            "watchdog_ms = 100.0",
            &format!("watchdog_ms = {watchdog_ms}"),
        )
        .replace(
            "divergence_rad = 0.35",
            &format!("divergence_rad = {DIVERGENCE_RAD}"),
        );
    dir.write("egm.toml", &text)
}

/// The simulated controller's file: the right arm only, `extra` lines appended at the top.
pub fn sim_file(dir: &Scratch, sim_port: u16, driver_port: u16, extra: &str) -> String {
    let text = format!(
        "rate_hz = 250.0\n{extra}\nseed = 7\n\
         [[channels]]\narm = \"right\"\nlisten = \"127.0.0.1:{sim_port}\"\n\
         sensor = \"127.0.0.1:{driver_port}\"\n\
         start = [0.42, -1.48, -1.21, 0.75, 0.8, 0.45, 1.21]\n"
    );
    dir.write("sim.toml", &text)
}

/// The EGM and controller files of a fleet test: free ports, a controller 20 times faster than
/// real time.
pub fn fleet_files(dir: &Scratch) -> (String, String) {
    let (driver_port, sim_port) = (udp_port(), udp_port());
    let egm = egm_file(dir, driver_port, 0.9, 200.0);
    let sim = sim_file(
        dir,
        sim_port,
        driver_port,
        "speed = 20.0\nlatency_ms = 8.0\nlag_ms = 20.0",
    );
    (egm, sim)
}
