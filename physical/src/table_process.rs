//! `sgim table`: the interactive table as its own process.
//!
//! It owns the table's state (where the objects are, what was touched, the sounds) and tells
//! the robot's driver, over zenoh, what happened during each primitive, as the real interactive
//! table reports its touches to the robot. The interface ([`TableSource`]) is what a bridge to a
//! real table implements; the shipped implementation, [`KinematicTable`], computes touches from
//! the arm's joint feedback (the URDF's forward kinematics) with the simulated world's own rules
//! ([`common::table::TableConfig::crossing`] for where the tip meets the top,
//! [`common::World::step_after`] for what a touch does): no second copy of the table's logic.
//!
//! Keys (docs/protocol.md): it subscribes to `sgim/robots/ROBOT/joints` (JointSamples), answers
//! `sgim/tables/ROBOT/command` (TableCommand: Reset, EndPrimitive; reply TableReport or
//! Error), publishes each touch as it happens on `sgim/tables/ROBOT/touches` (TableReport), and
//! holds the liveliness token `sgim/tables/ROBOT` while it serves.

use crate::error::PhysicalError;
use common::embodiment::{PrimitiveEnd, YumiArm};
use common::table::TableState;
use common::wire::{
    self, keys, ErrorCode, JointSamples, Message, TableCommand, TableReport, TableRequest,
};
use common::world::{Cancel, Step};
use common::World;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use zenoh::qos::CongestionControl;
use zenoh::query::Query;
use zenoh::{Session, Wait};

/// The primitive number of a reset's report.
pub const RESET_PRIMITIVE: u32 = u32::MAX;

/// Why the table cannot answer a command (yet).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TableError {
    #[error(
        "primitive {primitive} of episode {episode}: {got} of {expected} joint samples so far"
    )]
    Waiting {
        episode: u64,
        primitive: u32,
        got: u64,
        expected: u64,
    },
    #[error("a command for episode {got}, the table is at episode {current}")]
    Episode { got: u64, current: u64 },
}

/// What a table does, whatever senses its touches: the interface of a bridge to a real
/// interactive table.
pub trait TableSource: Send {
    /// Objects back to their initial places, no touch, no sound: episode `episode` starts.
    fn reset(&mut self, episode: u64) -> Step;
    /// Joint samples of the arm (the shipped table senses touches through them; a real table
    /// may ignore them). Returns the step of a touch if one happened.
    fn joints(&mut self, samples: &JointSamples) -> Option<Step>;
    /// The primitive has ended after `samples` samples: its step (the touch's, or one in the
    /// air, or a cancelled one when the driver reports its plan collided).
    fn end_primitive(
        &mut self,
        episode: u64,
        primitive: u32,
        samples: u64,
        collision: bool,
    ) -> Result<Step, TableError>;
}

/// The shipped table: touches from the arm's joint feedback through the URDF's kinematics.
pub struct KinematicTable {
    world: World,
    arm: YumiArm,
    state: TableState,
    episode: u64,
    primitive: u32,
    samples: u64,
    prev_tip: Option<[f64; 3]>,
    touched: Option<Step>,
    /// Once a primitive was cancelled, the later ones are too.
    cancelled: bool,
}

impl KinematicTable {
    pub fn new(world: World) -> Result<KinematicTable, PhysicalError> {
        let arm = world
            .embodiment()
            .as_yumi()
            .ok_or_else(|| PhysicalError::Setup("the table process needs a YuMi setup".into()))?
            .clone();
        Ok(KinematicTable {
            state: TableState::new(world.table()),
            world,
            arm,
            episode: 0,
            primitive: RESET_PRIMITIVE,
            samples: 0,
            prev_tip: None,
            touched: None,
            cancelled: false,
        })
    }

    fn start_primitive(&mut self, primitive: u32) {
        self.primitive = primitive;
        self.samples = 0;
        self.prev_tip = None;
        self.touched = None;
    }
}

impl TableSource for KinematicTable {
    fn reset(&mut self, episode: u64) -> Step {
        self.state = TableState::new(self.world.table());
        self.episode = episode;
        self.cancelled = false;
        self.start_primitive(RESET_PRIMITIVE);
        self.world.step_after(&mut self.state, PrimitiveEnd::Air)
    }

    fn joints(&mut self, m: &JointSamples) -> Option<Step> {
        if m.episode != self.episode {
            return None;
        }
        if m.primitive != self.primitive {
            self.start_primitive(m.primitive);
        }
        if m.first != self.samples {
            // The stream is ordered; a gap is a bug of the sender: count what came.
            tracing::warn!(
                "joint samples from {} while {} were expected",
                m.first,
                self.samples
            );
        }
        let mut touch = None;
        for q in &m.joints {
            self.samples += 1;
            if q.len() != self.arm.chain().dof() {
                continue;
            }
            let tip = self.arm.tip_position(q);
            if let (Some(prev), None, false) = (self.prev_tip, &self.touched, self.cancelled) {
                if let Some(p) = self.world.table().crossing(prev, tip) {
                    let step = self
                        .world
                        .step_after(&mut self.state, PrimitiveEnd::Touch(p));
                    self.cancelled = step.cancelled.is_some();
                    self.touched = Some(step.clone());
                    touch = Some(step);
                }
            }
            self.prev_tip = Some(tip);
        }
        touch
    }

    fn end_primitive(
        &mut self,
        episode: u64,
        primitive: u32,
        samples: u64,
        collision: bool,
    ) -> Result<Step, TableError> {
        if episode != self.episode {
            return Err(TableError::Episode {
                got: episode,
                current: self.episode,
            });
        }
        if primitive != self.primitive {
            if samples > 0 {
                return Err(TableError::Waiting {
                    episode,
                    primitive,
                    got: 0,
                    expected: samples,
                });
            }
            self.start_primitive(primitive);
        }
        if self.samples < samples {
            return Err(TableError::Waiting {
                episode,
                primitive,
                got: self.samples,
                expected: samples,
            });
        }
        let step = if self.cancelled && self.touched.is_none() {
            self.world.cancelled_step(&self.state, Cancel::Earlier)
        } else if collision {
            self.cancelled = true;
            self.world.cancelled_step(&self.state, Cancel::Collision)
        } else if let Some(s) = self.touched.take() {
            s
        } else {
            self.world.step_after(&mut self.state, PrimitiveEnd::Air)
        };
        // The next primitive starts afresh.
        self.start_primitive(primitive.wrapping_add(1));
        Ok(step)
    }
}

enum Event {
    Joints(JointSamples),
    Query(Query),
}

/// What the table process served.
#[derive(Debug, Default, Clone, serde::Serialize)]
pub struct TableStats {
    pub resets: u64,
    pub primitives: u64,
    pub touches: u64,
    pub samples: u64,
    pub refused: u64,
    pub timeouts: u64,
}

/// Serves `table` for robot `robot` on `session` until `stop` is set. A command waiting for
/// joint samples is answered once they are in, or refused (Error Timeout) after `wait`.
pub fn serve(
    session: &Session,
    robot: &str,
    table: &mut dyn TableSource,
    wait: Duration,
    stop: &AtomicBool,
    on_ready: impl FnOnce(),
) -> Result<TableStats, PhysicalError> {
    let (tx, rx) = mpsc::channel::<Event>();
    let joints_key = keys::robot_joints(robot)?;
    let t = tx.clone();
    let _sub = session
        .declare_subscriber(&joints_key)
        .callback(move |s| match wire::decode(&s.payload().to_bytes()) {
            Ok(Message::JointSamples(j)) => {
                let _ = t.send(Event::Joints(j));
            }
            Ok(_) => tracing::warn!("a frame on the joints key that is not JointSamples"),
            Err(e) => tracing::warn!("refused joint samples: {e}"),
        })
        .wait()
        .map_err(|e| PhysicalError::zenoh(&joints_key, e))?;
    let command_key = keys::table_command(robot)?;
    let _queryable = session
        .declare_queryable(&command_key)
        .callback(move |q| {
            let _ = tx.send(Event::Query(q));
        })
        .wait()
        .map_err(|e| PhysicalError::zenoh(&command_key, e))?;
    let touches_key = keys::table_touches(robot)?;
    let touches = session
        .declare_publisher(touches_key.clone())
        .congestion_control(CongestionControl::Block)
        .wait()
        .map_err(|e| PhysicalError::zenoh(&touches_key, e))?;
    let token_key = keys::table_token(robot)?;
    let _token = session
        .liveliness()
        .declare_token(&token_key)
        .wait()
        .map_err(|e| PhysicalError::zenoh(&token_key, e))?;
    on_ready();

    let mut stats = TableStats::default();
    let mut pending: Vec<(Query, TableCommand, Instant)> = Vec::new();
    while !stop.load(Ordering::SeqCst) {
        match rx.recv_timeout(Duration::from_millis(10)) {
            Ok(Event::Joints(j)) => {
                stats.samples += j.joints.len() as u64;
                if let Some(step) = table.joints(&j) {
                    stats.touches += 1;
                    let r = TableReport::from_step(0, robot, j.episode, j.primitive, &step);
                    match wire::encode(&Message::TableReport(r)) {
                        Ok(frame) => {
                            if let Err(e) = touches.put(frame).wait() {
                                tracing::warn!("publishing a touch: {e}");
                            }
                        }
                        Err(e) => tracing::warn!("a touch report does not encode: {e}"),
                    }
                }
            }
            Ok(Event::Query(q)) => match fleet::exchange::decode(q.payload()) {
                Ok(Message::TableCommand(c)) if c.robot == robot => {
                    pending.push((q, c, Instant::now()));
                }
                Ok(other) => {
                    stats.refused += 1;
                    let m = fleet::exchange::refusal(
                        fleet::exchange::request_id(&other),
                        ErrorCode::Malformed,
                        format!("this is the table of {robot}: expected its TableCommand"),
                    );
                    fleet::exchange::reply(&q, &m);
                }
                Err(e) => {
                    stats.refused += 1;
                    fleet::exchange::reply(
                        &q,
                        &fleet::exchange::refusal(0, e.code(), e.to_string()),
                    );
                }
            },
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        // Commands in order: each waits for the samples it names.
        while let Some((q, c, since)) = pending.first() {
            let answer = match c.command {
                TableRequest::Reset => {
                    stats.resets += 1;
                    let step = table.reset(c.episode);
                    Some(Message::TableReport(TableReport::from_step(
                        c.request_id,
                        robot,
                        c.episode,
                        RESET_PRIMITIVE,
                        &step,
                    )))
                }
                TableRequest::EndPrimitive {
                    primitive,
                    samples,
                    collision,
                } => match table.end_primitive(c.episode, primitive, samples, collision) {
                    Ok(step) => {
                        stats.primitives += 1;
                        Some(Message::TableReport(TableReport::from_step(
                            c.request_id,
                            robot,
                            c.episode,
                            primitive,
                            &step,
                        )))
                    }
                    Err(e @ TableError::Episode { .. }) => {
                        stats.refused += 1;
                        Some(fleet::exchange::refusal(
                            c.request_id,
                            ErrorCode::Malformed,
                            e.to_string(),
                        ))
                    }
                    Err(e) if since.elapsed() > wait => {
                        stats.timeouts += 1;
                        Some(fleet::exchange::refusal(
                            c.request_id,
                            ErrorCode::Timeout,
                            e.to_string(),
                        ))
                    }
                    Err(_) => None,
                },
            };
            match answer {
                Some(m) => {
                    fleet::exchange::reply(q, &m);
                    pending.remove(0);
                }
                None => break,
            }
        }
    }
    Ok(stats)
}
