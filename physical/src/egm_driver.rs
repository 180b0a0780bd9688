//! The EGM robot driver: a [`RobotDriver`] that runs each action on a YuMi arm through ABB's
//! Externally Guided Motion, and asks the table process what each primitive did.
//!
//! Per action: the arm is streamed back to the setup's start pose (a joint-space line at
//! `motion.reset_speed`, or the action's own path reversed when the line would collide), the
//! table is reset, then for each primitive:
//! 1. the DMP joint trajectory is planned from the measured joints with the simulated world's
//!    own integrator and checks (`Embodiment::run_primitive`): a plan that collides is not run
//!    (the step is cancelled as a collision, exactly as in the world);
//! 2. the plan is resampled at the controller's rate and every reference is checked against the
//!    URDF's joint and velocity limits before anything is sent (a refusal cancels the action);
//! 3. one reference is sent per controller feedback (EGM is paced by the robot), the reference
//!    for feedback `seqno` being the plan at the time of that seqno, so that lost or reordered
//!    packets only skip or drop samples; each measured pose is published to the table;
//! 4. a plan that touches the table holds its last reference (just below the top) until the
//!    table reports the touch, then the arm settles where the world would stop it (its last pose
//!    above the top); the table's report of the primitive is the step.
//!
//! Safety: no feedback for `safety.watchdog_ms` stops streaming ([`DriverError::Timeout`]);
//! a measured joint farther than `safety.divergence_rad` from the last reference sent aborts
//! the action ([`DriverError::Refused`]); so does a controller whose motors are off or whose
//! EGM motion is stopped. Each refusal cancels only that action: the learner records it and goes
//! on.

use crate::config::EgmConfig;
use crate::joints;
use crate::safety::Limits;
use abbegm::msg::{
    egm_mci_state::MciStateType, egm_motor_state::MotorStateType, EgmClock, EgmHeader, EgmPlanned,
    EgmRobot, EgmSensor,
};
use abbegm::sync_peer::EgmPeer;
use common::action::Action;
use common::driver::{DriverError, RobotDriver};
use common::embodiment::{Embodiment, PrimitiveEnd, Trajectory, YumiArm};
use common::error::WorldError;
use common::wire::{self, keys, JointSamples, Message, TableCommand, TableRequest};
use common::world::{Cancel, Episode, Step};
use common::{Outcomes, World};
use prost::Message as _;
use rand::RngCore;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait};

/// What the driver counted.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct DriverStats {
    pub actions: u64,
    pub primitives: u64,
    /// Feedback messages used (one reference sent for each).
    pub cycles: u64,
    /// Feedback older than one already used (reordered): dropped.
    pub stale: u64,
    /// Datagrams that were not a controller's feedback.
    pub malformed: u64,
    /// Feedback sequence numbers never seen (lost packets).
    pub lost: u64,
    pub refused: u64,
    pub timeouts: u64,
    /// Plans that would collide, not run.
    pub collisions_avoided: u64,
    /// Resets that took the reversed path (the straight one collided).
    pub reversed_resets: u64,
    /// Primitives played slower than the DMP to stay within the velocity limits.
    pub slowed: u64,
}

/// Why streaming stopped early; becomes a [`DriverError`] with the primitive's index.
#[derive(Debug)]
enum Abort {
    Refused(String),
    Timeout(u64),
    Link(String),
}

impl Abort {
    fn at(self, primitive: usize) -> DriverError {
        match self {
            Abort::Refused(reason) => DriverError::Refused { primitive, reason },
            Abort::Timeout(after_ms) => DriverError::Timeout {
                primitive,
                after_ms,
            },
            Abort::Link(m) => DriverError::Link(m),
        }
    }
}

struct Feedback {
    seqno: u32,
    q: Vec<f64>,
}

/// How a stream of references ended.
#[derive(Debug, PartialEq)]
enum StreamEnd {
    Done,
    Touched,
}

/// The EGM driver of one arm.
pub struct EgmDriver {
    cfg: EgmConfig,
    world: World,
    arm: YumiArm,
    limits: Limits,
    /// The controller's period (s).
    dt: f64,
    peer: EgmPeer,
    controller: SocketAddr,
    last_seqno: u32,
    /// The last measured joints.
    q: Vec<f64>,
    last_ref: Vec<f64>,
    last_ref_seqno: u32,
    sensor_seqno: u32,
    session: Session,
    joints_pub: Publisher<'static>,
    touched: Arc<Mutex<Option<(u64, u32)>>>,
    _touch_sub: Subscriber<()>,
    table_key: String,
    episode: u64,
    request_id: u64,
    primitive: u32,
    batch: Vec<Vec<f64>>,
    batch_first: u64,
    samples: u64,
    /// The references of the current action, for a reversed reset.
    path: Vec<Vec<f64>>,
    send_times: Option<Vec<Instant>>,
    pub stats: DriverStats,
}

fn link(what: &str) -> impl FnOnce(String) -> DriverError + '_ {
    move |e| DriverError::Link(format!("{what}: {e}"))
}

impl EgmDriver {
    /// Binds this arm's channel, opens the table link on `session` and waits for the
    /// controller's first feedback (`safety.connect_timeout_ms`). Any failure is
    /// [`DriverError::Link`]: the run cannot start.
    pub fn connect(
        cfg: &EgmConfig,
        world: &World,
        session: &Session,
    ) -> Result<EgmDriver, DriverError> {
        let arm = world
            .embodiment()
            .as_yumi()
            .ok_or_else(|| DriverError::Link("the EGM driver needs a YuMi setup".into()))?
            .clone();
        let limits = Limits::new(&arm.chain().limits(), &cfg.safety);
        let peer = EgmPeer::bind(cfg.listen)
            .map_err(|e| DriverError::Link(format!("binding UDP {}: {e}", cfg.listen)))?;
        let joints_key =
            keys::robot_joints(&cfg.robot).map_err(|e| link("robot")(e.to_string()))?;
        let joints_pub = session
            .declare_publisher(joints_key.clone())
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(|e| link(&joints_key)(e.to_string()))?;
        let touched = Arc::new(Mutex::new(None));
        let t = touched.clone();
        let touches_key =
            keys::table_touches(&cfg.robot).map_err(|e| link("robot")(e.to_string()))?;
        let touch_sub = session
            .declare_subscriber(&touches_key)
            .callback(move |s| {
                if let Ok(Message::TableReport(r)) = wire::decode(&s.payload().to_bytes()) {
                    *t.lock().unwrap_or_else(|p| p.into_inner()) = Some((r.episode, r.primitive));
                }
            })
            .wait()
            .map_err(|e| link(&touches_key)(e.to_string()))?;
        let mut d = EgmDriver {
            table_key: keys::table_command(&cfg.robot).map_err(|e| link("robot")(e.to_string()))?,
            dt: 1.0 / cfg.rate_hz,
            cfg: cfg.clone(),
            world: world.clone(),
            arm,
            limits,
            peer,
            controller: cfg.listen,
            last_seqno: 0,
            q: Vec::new(),
            last_ref: Vec::new(),
            last_ref_seqno: 0,
            sensor_seqno: 0,
            session: session.clone(),
            joints_pub,
            touched,
            _touch_sub: touch_sub,
            episode: 0,
            request_id: 0,
            primitive: 0,
            batch: Vec::new(),
            batch_first: 0,
            samples: 0,
            path: Vec::new(),
            send_times: None,
            stats: DriverStats::default(),
        };
        let first = d
            .feedback(cfg.connect_timeout(), true)
            .map_err(|e| match e {
                Abort::Timeout(ms) => DriverError::Link(format!(
                    "no EGM feedback on {} within {ms} ms: is the controller's EGM running?",
                    cfg.listen
                )),
                other => other.at(0),
            })?;
        d.last_ref = first.q.clone();
        d.last_ref_seqno = first.seqno;
        d.q = first.q;
        Ok(d)
    }

    /// Keeps the wall time of every reference sent (for the benchmark's jitter).
    pub fn record_send_times(&mut self, on: bool) {
        self.send_times = on.then(Vec::new);
    }

    /// The wall times of the references sent since [`EgmDriver::record_send_times`].
    pub fn take_send_times(&mut self) -> Vec<Instant> {
        self.send_times.replace(Vec::new()).unwrap_or_default()
    }

    /// The last measured joints (chain order, rad).
    pub fn measured(&self) -> &[f64] {
        &self.q
    }

    /// The next fresh feedback: older sequence numbers (reordered packets) and undecodable
    /// datagrams are dropped and counted. No fresh feedback within `limit`: the watchdog.
    fn feedback(&mut self, limit: Duration, first: bool) -> Result<Feedback, Abort> {
        let end = Instant::now() + limit;
        let mut buf = [0u8; 2048];
        loop {
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(Abort::Timeout(limit.as_millis() as u64));
            }
            let socket = self.peer.socket();
            socket
                .set_read_timeout(Some(left))
                .map_err(|e| Abort::Link(format!("UDP socket: {e}")))?;
            let (n, from) = match socket.recv_from(&mut buf) {
                Ok(x) => x,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    continue
                }
                // An ICMP error of an earlier send shows here on Linux: the controller is not
                // listening now; keep waiting until the watchdog.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => continue,
                Err(e) => return Err(Abort::Link(format!("UDP receive: {e}"))),
            };
            let Ok(m) = EgmRobot::decode(&buf[..n]) else {
                self.stats.malformed += 1;
                continue;
            };
            let Some(seqno) = m.header.as_ref().and_then(|h| h.seqno) else {
                self.stats.malformed += 1;
                continue;
            };
            let Some(q) = m.feed_back.as_ref().and_then(joints::from_feedback) else {
                self.stats.malformed += 1;
                continue;
            };
            if !first {
                let ahead = seqno.wrapping_sub(self.last_seqno) as i32;
                if ahead <= 0 {
                    self.stats.stale += 1;
                    continue;
                }
                self.stats.lost += (ahead - 1) as u64;
            }
            if m.motor_state
                .is_some_and(|s| s.state == MotorStateType::MotorsOff as i32)
            {
                return Err(Abort::Refused("the controller's motors are off".into()));
            }
            if m.mci_state.is_some_and(|s| {
                s.state == MciStateType::MciError as i32
                    || s.state == MciStateType::MciStopped as i32
            }) {
                return Err(Abort::Refused(
                    "the controller's EGM motion is stopped or in error".into(),
                ));
            }
            self.controller = from;
            self.last_seqno = seqno;
            self.q = q.to_vec();
            self.stats.cycles += 1;
            return Ok(Feedback {
                seqno,
                q: q.to_vec(),
            });
        }
    }

    /// The next feedback, with the divergence check.
    fn cycle(&mut self) -> Result<Feedback, Abort> {
        let fb = self.feedback(self.cfg.watchdog(), false)?;
        let worst =
            fb.q.iter()
                .zip(&self.last_ref)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
        if worst > self.cfg.safety.divergence_rad {
            return Err(Abort::Refused(format!(
                "feedback diverged from the command by {worst:.3} rad (tolerance {} rad)",
                self.cfg.safety.divergence_rad
            )));
        }
        Ok(fb)
    }

    /// Sends a reference in answer to feedback `fb`, after checking it against the limits.
    fn send(&mut self, fb: &Feedback, q: &[f64]) -> Result<(), Abort> {
        let cycles = fb.seqno.wrapping_sub(self.last_ref_seqno).max(1) as f64;
        self.limits
            .check_step(&self.last_ref, q, self.dt * cycles)
            .map_err(|e| Abort::Refused(format!("reference refused before sending: {e}")))?;
        let (j, e) = joints::egm_joints(q);
        let t = fb.seqno as f64 * self.dt;
        let clock = EgmClock::new(t as u64, (t.fract() * 1e6) as u64);
        self.sensor_seqno = self.sensor_seqno.wrapping_add(1);
        let msg = EgmSensor {
            header: Some(EgmHeader::correction(
                self.sensor_seqno,
                clock.as_timestamp_ms(),
            )),
            planned: Some(EgmPlanned {
                joints: Some(j),
                cartesian: None,
                external_joints: Some(e),
                time: Some(clock),
            }),
            speed_ref: None,
        };
        match self.peer.send_to(&msg, &self.controller) {
            Ok(()) => {}
            // The controller's port is closed now (ICMP): the watchdog decides.
            Err(abbegm::SendError::Io(e)) if e.kind() == std::io::ErrorKind::ConnectionRefused => {}
            Err(e) => return Err(Abort::Link(format!("UDP send: {e}"))),
        }
        if let Some(t) = self.send_times.as_mut() {
            t.push(Instant::now());
        }
        self.last_ref.clear();
        self.last_ref.extend_from_slice(q);
        self.last_ref_seqno = fb.seqno;
        Ok(())
    }

    fn publish_sample(&mut self, q: &[f64]) {
        if self.batch.is_empty() {
            self.batch_first = self.samples;
        }
        self.batch.push(q.to_vec());
        self.samples += 1;
        if self.batch.len() >= self.cfg.table.samples_per_message {
            self.flush();
        }
    }

    fn flush(&mut self) {
        if self.batch.is_empty() {
            return;
        }
        let m = Message::JointSamples(JointSamples {
            robot: self.cfg.robot.clone(),
            episode: self.episode,
            primitive: self.primitive,
            first: self.batch_first,
            joints: std::mem::take(&mut self.batch),
        });
        match wire::encode(&m) {
            Ok(frame) => {
                if let Err(e) = self.joints_pub.put(frame).wait() {
                    tracing::warn!("publishing joint samples: {e}");
                }
            }
            Err(e) => tracing::warn!("joint samples do not encode: {e}"),
        }
    }

    fn touch_seen(&self) -> bool {
        *self.touched.lock().unwrap_or_else(|p| p.into_inner())
            == Some((self.episode, self.primitive))
    }

    /// Streams `path` (one reference per controller period), the reference for each feedback
    /// being the one of its time. With `publish`, each measured pose goes to the table and a
    /// reported touch ends the stream.
    fn stream(&mut self, path: &[Vec<f64>], publish: bool) -> Result<StreamEnd, Abort> {
        let mut base: Option<u32> = None;
        loop {
            let fb = self.cycle()?;
            if publish {
                self.publish_sample(&fb.q);
                if self.touch_seen() {
                    let hold = self.last_ref.clone();
                    self.send(&fb, &hold)?;
                    return Ok(StreamEnd::Touched);
                }
            }
            let b = *base.get_or_insert(fb.seqno);
            let k = fb.seqno.wrapping_sub(b) as usize;
            let Some(r) = path.get(k.min(path.len().saturating_sub(1))) else {
                let hold = self.last_ref.clone();
                self.send(&fb, &hold)?;
                return Ok(StreamEnd::Done);
            };
            let r = r.clone();
            self.send(&fb, &r)?;
            self.path.push(r);
            if k + 1 >= path.len() {
                return Ok(StreamEnd::Done);
            }
        }
    }

    /// Moves the reference towards `target` within the velocity limits and holds it, until the
    /// arm is within `motion.settle_rad` of it (`until_touch`: until the table reports a touch).
    /// Returns whether that happened within `max_cycles`.
    fn hold(
        &mut self,
        target: &[f64],
        max_cycles: u64,
        publish: bool,
        until_touch: bool,
    ) -> Result<bool, Abort> {
        for _ in 0..max_cycles {
            let fb = self.cycle()?;
            if publish {
                self.publish_sample(&fb.q);
            }
            if until_touch && self.touch_seen() {
                let hold = self.last_ref.clone();
                self.send(&fb, &hold)?;
                return Ok(true);
            }
            let cycles = fb.seqno.wrapping_sub(self.last_ref_seqno).max(1) as f64;
            let limits = &self.limits;
            let next: Vec<f64> = self
                .last_ref
                .iter()
                .zip(target)
                .enumerate()
                .map(|(j, (a, b))| {
                    let step = limits.speed(j) * self.dt * cycles;
                    a + (b - a).clamp(-step, step)
                })
                .collect();
            self.send(&fb, &next)?;
            let settled =
                fb.q.iter()
                    .zip(target)
                    .all(|(a, b)| (a - b).abs() < self.cfg.motion.settle_rad);
            if !until_touch && settled {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// Back to the start pose: a joint-space line at the reset speed, or the action's path
    /// reversed when the line would meet the table or the body.
    fn reset_arm(&mut self) -> Result<(), Abort> {
        let start = self.world.embodiment().start_state();
        let from = self.q.clone();
        let speeds: Vec<f64> = (0..start.len())
            .map(|j| self.limits.speed(j).min(self.cfg.motion.reset_speed))
            .collect();
        let n = from
            .iter()
            .zip(&start)
            .zip(&speeds)
            .map(|((a, b), v)| ((b - a).abs() / (v * self.dt)).ceil() as usize)
            .max()
            .unwrap_or(0)
            .max(1);
        let line: Vec<Vec<f64>> = (1..=n)
            .map(|k| {
                let s = k as f64 / n as f64;
                from.iter()
                    .zip(&start)
                    .map(|(a, b)| a + (b - a) * s)
                    .collect()
            })
            .collect();
        let collides = line.iter().any(|q| self.arm.collision_at(q).is_some());
        let path = if collides && !self.path.is_empty() {
            self.stats.reversed_resets += 1;
            let mut back: Vec<Vec<f64>> = self.path.iter().rev().cloned().collect();
            back.push(start.clone());
            back
        } else {
            line
        };
        self.path.clear();
        self.limits
            .check_path(&from, &path, self.dt)
            .map_err(|(i, e)| Abort::Refused(format!("reset reference {i}: {e}")))?;
        self.stream(&path, false)?;
        self.path.clear();
        let cycles = self.cfg.motion.settle_cycles;
        if !self.hold(&start, cycles, false, false)? {
            return Err(Abort::Timeout(
                (cycles as f64 * self.dt * 1e3).round() as u64
            ));
        }
        Ok(())
    }

    fn ask_table(&mut self, command: TableRequest) -> Result<Step, Abort> {
        self.request_id += 1;
        let m = Message::TableCommand(TableCommand {
            request_id: self.request_id,
            robot: self.cfg.robot.clone(),
            episode: self.episode,
            command,
        });
        let timeout = self.cfg.table_timeout();
        match fleet::exchange::ask(&self.session, &self.table_key, &m, timeout) {
            Ok(Message::TableReport(r)) if r.request_id == self.request_id => Ok(r.to_step()),
            Ok(Message::Error(e)) => Err(Abort::Refused(format!(
                "the table refused: {:?} {}",
                e.code, e.message
            ))),
            Ok(other) => Err(Abort::Refused(format!(
                "the table answered {}",
                fleet::exchange::message_name(&other)
            ))),
            Err(e) => {
                tracing::warn!("the table did not answer: {e}");
                Err(Abort::Timeout(timeout.as_millis() as u64))
            }
        }
    }

    /// The primitive's references at the controller's rate: the DMP's trajectory (sampled
    /// every `dmp_dt` from `from`) linearly interpolated at every controller period.
    fn resample(
        &self,
        from: &[f64],
        trace: &Trajectory,
        dmp_dt: f64,
        slowdown: f64,
    ) -> Vec<Vec<f64>> {
        let duration = trace.len() as f64 * dmp_dt * slowdown;
        let n = ((duration / self.dt).round() as usize).max(1);
        (1..=n)
            .map(|k| {
                let s = (k as f64 * self.dt / (dmp_dt * slowdown)).min(trace.len() as f64);
                let i = s.floor() as usize;
                let f = s - i as f64;
                let a: &[f64] = if i == 0 { from } else { &trace[i - 1] };
                match trace.get(i) {
                    Some(b) if f > 0.0 => a.iter().zip(b).map(|(x, y)| x + (y - x) * f).collect(),
                    _ => a.to_vec(),
                }
            })
            .collect()
    }

    fn run_primitive(
        &mut self,
        index: usize,
        prim: &[f64],
        rng: &mut dyn RngCore,
    ) -> Result<Step, Abort> {
        self.primitive = index as u32;
        self.samples = 0;
        self.batch.clear();
        self.stats.primitives += 1;
        let from = self.q.clone();
        let mut stop = from.clone();
        let mut trace = Trajectory::new();
        let end = self
            .arm
            .run_primitive(&mut stop, prim, rng, Some(&mut trace));
        if end == PrimitiveEnd::Collision || trace.is_empty() {
            self.stats.collisions_avoided += u64::from(end == PrimitiveEnd::Collision);
            return self.ask_table(TableRequest::EndPrimitive {
                primitive: self.primitive,
                samples: 0,
                collision: end == PrimitiveEnd::Collision,
            });
        }
        // Played slower when the DMP is faster than the limits: the same path, so the same
        // touch (the peak of the DMP's own samples, and a 1 % margin for interpolation).
        let dmp_dt = self.arm.spec().dmp.dt;
        let mut peak: f64 = 0.0;
        let mut prev = &from;
        for q in &trace {
            for (j, (a, b)) in prev.iter().zip(q).enumerate() {
                peak = peak.max((b - a).abs() / dmp_dt / self.limits.speed(j));
            }
            prev = q;
        }
        let slowdown = (peak * 1.01).clamp(1.0, self.cfg.motion.max_slowdown);
        if slowdown > 1.0 {
            self.stats.slowed += 1;
        }
        let refs = self.resample(&from, &trace, dmp_dt, slowdown);
        self.limits
            .check_path(&from, &refs, self.dt)
            .map_err(|(i, e)| {
                Abort::Refused(format!(
                    "reference {i} of {} refused before sending: {e}",
                    refs.len()
                ))
            })?;
        self.publish_sample(&from);
        let mut ended = self.stream(&refs, true)?;
        let touch_planned = matches!(end, PrimitiveEnd::Touch(_));
        if ended == StreamEnd::Done && touch_planned {
            let last = refs.last().cloned().unwrap_or_else(|| from.clone());
            if self.hold(&last, self.cfg.motion.touch_wait_cycles, true, true)? {
                ended = StreamEnd::Touched;
            }
        }
        // Where the world stops the arm: its last pose above the table for a planned touch,
        // the trajectory's end otherwise; an unplanned touch stops it where it was commanded.
        let target = if touch_planned || ended != StreamEnd::Touched {
            stop
        } else {
            self.last_ref.clone()
        };
        let cycles = self.cfg.motion.settle_cycles;
        if !self.hold(&target, cycles, true, false)? {
            return Err(Abort::Timeout(
                (cycles as f64 * self.dt * 1e3).round() as u64
            ));
        }
        self.flush();
        let samples = self.samples;
        self.ask_table(TableRequest::EndPrimitive {
            primitive: self.primitive,
            samples,
            collision: false,
        })
    }

    /// A fresh start after whatever the last action did: feedback queued meanwhile is dropped,
    /// and the reference becomes the measured pose (an aborted action left the arm holding
    /// wherever it was).
    fn resync(&mut self) -> Result<(), Abort> {
        let _ = self.peer.purge_recv_queue();
        let fb = self.feedback(self.cfg.watchdog(), false)?;
        self.last_ref = fb.q.clone();
        self.last_ref_seqno = fb.seqno;
        let hold = fb.q.clone();
        self.send(&fb, &hold)
    }

    fn run_action(
        &mut self,
        action: &Action,
        rng: &mut dyn RngCore,
    ) -> Result<Episode, DriverError> {
        self.resync().map_err(|e| e.at(0))?;
        self.reset_arm().map_err(|e| e.at(0))?;
        let reset = self.ask_table(TableRequest::Reset).map_err(|e| e.at(0))?;
        let mut objects = reset.objects;
        let mut steps = Vec::with_capacity(action.len());
        let mut cancelled = false;
        for (i, prim) in action.primitives().enumerate() {
            if cancelled {
                steps.push(Step {
                    touch: None,
                    effect: None,
                    cancelled: Some(Cancel::Earlier),
                    objects: objects.clone(),
                    outcomes: Outcomes::default(),
                });
                continue;
            }
            let step = self.run_primitive(i, prim, rng).map_err(|e| e.at(i))?;
            cancelled = step.cancelled.is_some();
            objects = step.objects.clone();
            steps.push(step);
        }
        Ok(self.world.episode(steps))
    }
}

impl RobotDriver for EgmDriver {
    fn execute(&mut self, action: &Action, rng: &mut dyn RngCore) -> Result<Episode, DriverError> {
        let dim = self.world.primitive_dim();
        if action.dim() != dim {
            return Err(DriverError::World(WorldError::PrimitiveSize {
                index: 0,
                got: action.dim(),
                expected: dim,
            }));
        }
        self.episode += 1;
        self.stats.actions += 1;
        let r = self.run_action(action, rng);
        match &r {
            Err(DriverError::Refused { .. }) => self.stats.refused += 1,
            Err(DriverError::Timeout { .. }) => self.stats.timeouts += 1,
            _ => {}
        }
        if let Err(e) = &r {
            tracing::warn!("action {} cancelled: {e}", self.episode);
        }
        r
    }

    fn describe(&self) -> String {
        format!(
            "EGM ({} arm of {}, UDP {}, {} Hz)",
            self.cfg.arm, self.cfg.robot, self.cfg.listen, self.cfg.rate_hz
        )
    }
}

/// The run's driver factory for `sgim agent --egm FILE`: the EGM file and the setup are loaded
/// (and validated) now, the driver connects when the run starts.
pub fn factory(
    egm_file: &std::path::Path,
    setup: &std::path::Path,
    session: &Session,
) -> Result<common::DriverFactory, crate::PhysicalError> {
    let cfg = EgmConfig::load(egm_file)?;
    let setup = common::Setup::load(setup)?;
    let world = setup.world().clone();
    if world.embodiment().as_yumi().is_none() {
        return Err(crate::PhysicalError::Setup(format!(
            "{}: the EGM driver needs a YuMi setup",
            setup.file.display()
        )));
    }
    let session = session.clone();
    Ok(Arc::new(move || {
        EgmDriver::connect(&cfg, &world, &session).map(|d| Box::new(d) as Box<dyn RobotDriver>)
    }))
}
