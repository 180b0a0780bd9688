//! `sgim egm-sim`: a simulated YuMi controller that plays the robot's side of EGM on UDP.
//!
//! Per arm (channel), every cycle of `1 / rate_hz` simulated seconds: it takes the joint
//! references (EgmSensor) that have arrived, uses the latest one that is at least `latency_ms`
//! old, moves each joint towards it with a first-order lag of time constant `lag_ms`, and sends
//! its joint feedback (EgmRobot: axes 1..6 in `joints`, axis 7 in `external_joints`, degrees)
//! to the sensor's address. Until the first reference it holds its start pose. `speed` runs
//! simulated time faster than the wall clock (tests); lost and reordered feedback packets are
//! simulated from a seeded generator, and `mute_after_cycles` makes a controller that stops
//! answering.

use crate::config::{SimChannel, SimConfig};
use crate::error::PhysicalError;
use crate::joints::{self, DOF};
use abbegm::msg::{
    egm_mci_state::MciStateType, egm_motor_state::MotorStateType, EgmClock, EgmFeedBack, EgmHeader,
    EgmMciState, EgmMotorState, EgmPlanned, EgmRobot, EgmSensor,
};
use prost::Message;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What one simulated arm did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct SimStats {
    pub arm: String,
    pub cycles: u64,
    /// References received and decoded.
    pub references: u64,
    /// Datagrams that were not a joint reference of 7 finite values.
    pub malformed: u64,
    pub dropped: u64,
    pub reordered: u64,
}

/// The running controller: one thread per arm.
pub struct SimHandle {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<SimStats>>,
    /// Each channel's bound address (the controller's).
    pub addresses: Vec<SocketAddr>,
}

impl SimHandle {
    /// Stops every arm and returns what each did.
    pub fn stop(self) -> Vec<SimStats> {
        self.stop.store(true, Ordering::SeqCst);
        self.threads
            .into_iter()
            .map(|t| t.join().unwrap_or_default())
            .collect()
    }
}

/// Binds every channel and starts its arm.
pub fn start(cfg: &SimConfig) -> Result<SimHandle, PhysicalError> {
    let stop = Arc::new(AtomicBool::new(false));
    let mut threads = Vec::new();
    let mut addresses = Vec::new();
    for (i, ch) in cfg.channels.iter().enumerate() {
        let socket = UdpSocket::bind(ch.listen).map_err(PhysicalError::io_error(format!(
            "binding {} ({} arm)",
            ch.listen, ch.arm
        )))?;
        socket
            .set_nonblocking(true)
            .map_err(PhysicalError::io_error("a non-blocking UDP socket"))?;
        addresses.push(
            socket
                .local_addr()
                .map_err(PhysicalError::io_error("the controller's address"))?,
        );
        let arm = Arm::new(cfg, ch, i as u64);
        let stop = stop.clone();
        threads.push(
            std::thread::Builder::new()
                .name(format!("egm-sim-{}", ch.arm))
                .spawn(move || arm.run(socket, &stop))
                .map_err(PhysicalError::io_error("starting an arm's thread"))?,
        );
    }
    Ok(SimHandle {
        stop,
        threads,
        addresses,
    })
}

struct Arm {
    channel: SimChannel,
    dt: f64,
    wall_period: Duration,
    latency_cycles: u64,
    /// Fraction of the remaining error closed per cycle.
    alpha: f64,
    drop_p: f64,
    reorder_p: f64,
    mute_after: Option<u64>,
    rng: ChaCha8Rng,
}

impl Arm {
    fn new(cfg: &SimConfig, ch: &SimChannel, index: u64) -> Arm {
        let dt = 1.0 / cfg.rate_hz;
        Arm {
            channel: ch.clone(),
            dt,
            wall_period: Duration::from_secs_f64(dt / cfg.speed),
            latency_cycles: (cfg.latency_ms / 1e3 / dt).round() as u64,
            alpha: if cfg.lag_ms > 0.0 {
                1.0 - (-dt / (cfg.lag_ms / 1e3)).exp()
            } else {
                1.0
            },
            drop_p: cfg.drop_probability,
            reorder_p: cfg.reorder_probability,
            mute_after: cfg.mute_after_cycles,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed.wrapping_add(index)),
        }
    }

    fn run(mut self, socket: UdpSocket, stop: &AtomicBool) -> SimStats {
        let mut stats = SimStats {
            arm: self.channel.arm.clone(),
            ..SimStats::default()
        };
        let mut q: Vec<f64> = self.channel.start.clone();
        let mut reference = q.clone();
        let mut pending: VecDeque<(u64, [f64; DOF])> = VecDeque::new();
        let mut held: Option<Vec<u8>> = None;
        let mut buf = vec![0u8; 2048];
        let t0 = Instant::now();
        let mut n: u64 = 0;
        while !stop.load(Ordering::SeqCst) {
            loop {
                match socket.recv_from(&mut buf) {
                    Ok((len, _)) => match decode_reference(&buf[..len]) {
                        Some(r) => {
                            stats.references += 1;
                            pending.push_back((n, r));
                        }
                        None => stats.malformed += 1,
                    },
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                    // ICMP port unreachable (no driver yet) shows as a receive error: go on.
                    Err(_) => break,
                }
            }
            while let Some(&(at, r)) = pending.front() {
                if at + self.latency_cycles <= n {
                    reference.copy_from_slice(&r);
                    pending.pop_front();
                } else {
                    break;
                }
            }
            for (x, r) in q.iter_mut().zip(&reference) {
                *x += self.alpha * (r - *x);
            }
            let muted = self.mute_after.is_some_and(|m| n >= m);
            if !muted {
                let frame = self.feedback(n, &q, &reference);
                if self.drop_p > 0.0 && self.rng.random::<f64>() < self.drop_p {
                    stats.dropped += 1;
                } else if let Some(old) = held.take() {
                    let _ = socket.send_to(&frame, self.channel.sensor);
                    let _ = socket.send_to(&old, self.channel.sensor);
                } else if self.reorder_p > 0.0 && self.rng.random::<f64>() < self.reorder_p {
                    stats.reordered += 1;
                    held = Some(frame);
                } else {
                    let _ = socket.send_to(&frame, self.channel.sensor);
                }
            }
            n += 1;
            stats.cycles = n;
            let deadline = t0 + self.wall_period.mul_f64(n as f64);
            let now = Instant::now();
            if deadline > now {
                std::thread::sleep(deadline - now);
            }
        }
        stats
    }

    fn feedback(&self, n: u64, q: &[f64], reference: &[f64]) -> Vec<u8> {
        let t = n as f64 * self.dt;
        let clock = EgmClock::new(t as u64, ((t.fract()) * 1e6) as u64);
        let (j, e) = joints::egm_joints(q);
        let (rj, re) = joints::egm_joints(reference);
        let msg = EgmRobot {
            header: Some(EgmHeader::data(n as u32, clock.as_timestamp_ms())),
            feed_back: Some(EgmFeedBack {
                joints: Some(j),
                cartesian: None,
                external_joints: Some(e),
                time: Some(clock),
            }),
            planned: Some(EgmPlanned {
                joints: Some(rj),
                cartesian: None,
                external_joints: Some(re),
                time: Some(clock),
            }),
            motor_state: Some(EgmMotorState {
                state: MotorStateType::MotorsOn as i32,
            }),
            mci_state: Some(EgmMciState {
                state: MciStateType::MciRunning as i32,
            }),
            mci_convergence_met: Some(false),
            ..EgmRobot::default()
        };
        msg.encode_to_vec()
    }
}

/// A joint reference (chain order, rad) from an EgmSensor datagram.
fn decode_reference(bytes: &[u8]) -> Option<[f64; DOF]> {
    let m = EgmSensor::decode(bytes).ok()?;
    let p = m.planned?;
    joints::from_egm(p.joints.as_ref(), p.external_joints.as_ref())
}
