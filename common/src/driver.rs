//! Robot drivers: what runs an action on a robot, simulated or real.
//!
//! A learner never calls [`World::execute`] itself: it hands each episode's action to a
//! [`RobotDriver`], which runs it from the reset state and returns the [`Episode`]. The world
//! stays the learner's description of the robot (primitive size, outcome spaces, bounds); the
//! driver is the robot.
//!
//! The shipped driver is [`SimulatedDriver`]: the setup's [`World`], optionally slowed down like a
//! real arm ([`SimulatorParams::latency`]) and made imprecise like one
//! ([`SimulatorParams::joint_noise`]). With both at 0 it is exactly [`World::execute`], bit for
//! bit. A real YuMi driver (ABB Externally Guided Motion: each primitive's DMP joint trajectory
//! streamed to the controller over UDP, a table process reporting touches) implements the same
//! trait, gets a `kind` in the setup's `[driver]` section and a branch in [`from_config`]; see
//! docs/world.md, "Robot drivers".

use crate::action::Action;
use crate::error::WorldError;
use crate::world::{Episode, World};
use rand::RngCore;
use rand_distr::{Distribution, Normal};
use std::time::Duration;
use thiserror::Error;

/// Why a driver did not return an episode.
///
/// [`DriverError::Refused`] and [`DriverError::Timeout`] are what a real robot does now and then:
/// they cancel one action and the run goes on ([`DriverError::cancels_episode`]). The others stop
/// the run.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum DriverError {
    /// The action does not fit this robot (wrong primitive size...): a bug of whoever built it.
    #[error("the world refused an action: {0}")]
    World(#[from] WorldError),
    /// The robot or its controller would not run the action (joint limits, a safety check, a
    /// protective stop). Nothing was reached.
    #[error("the robot refused primitive {primitive} of the action: {reason}")]
    Refused { primitive: usize, reason: String },
    /// A primitive did not finish (or the table did not answer) in time. Nothing is kept of the
    /// action.
    #[error("primitive {primitive} of the action did not finish within {after_ms} ms")]
    Timeout { primitive: usize, after_ms: u64 },
    /// The link to the robot is lost (socket error, controller down): no further action can run.
    #[error("lost the link to the robot: {0}")]
    Link(String),
    /// No driver of this kind is built in.
    #[error("no robot driver of kind `{kind}` (known: {known})", known = KINDS.join(", "))]
    UnknownKind { kind: String },
}

impl DriverError {
    /// Whether this error cancels only the action at hand (the learner records it as reaching
    /// nothing and goes on), rather than ending the run.
    pub fn cancels_episode(&self) -> bool {
        matches!(
            self,
            DriverError::Refused { .. } | DriverError::Timeout { .. }
        )
    }

    /// A short name of the kind of error, for counters.
    pub fn kind(&self) -> &'static str {
        match self {
            DriverError::World(_) => "world",
            DriverError::Refused { .. } => "refused",
            DriverError::Timeout { .. } => "timeout",
            DriverError::Link(_) => "link",
            DriverError::UnknownKind { .. } => "unknown_kind",
        }
    }
}

/// Builds the robot driver of a run's learner: drivers that need more than the setup (a real
/// robot's over the network) are made by the caller, once per run.
pub type DriverFactory =
    std::sync::Arc<dyn Fn() -> Result<Box<dyn RobotDriver>, DriverError> + Send + Sync>;

/// What runs actions on a robot.
///
/// `execute` runs `action` (a sequence of primitives, already validated as an [`Action`]) from
/// the reset state: the arm at its start pose and the table's objects at their initial places
/// (a real driver moves the arm back and waits for the table to be reset before starting). It
/// returns one [`crate::world::Step`] per primitive, as [`World::execute`] does. Any randomness
/// (noise) must be drawn from `rng`, so that a seed still fixes a run.
///
/// `Send` so that a learner can run on any thread of an experiment.
pub trait RobotDriver: Send {
    /// Executes an action from the reset state.
    fn execute(&mut self, action: &Action, rng: &mut dyn RngCore) -> Result<Episode, DriverError>;

    /// A one-line description for logs and summaries, e.g. "simulator (latency 0 ms, joint
    /// noise 0 rad)".
    fn describe(&self) -> String;
}

/// The drivers a setup's `[driver] kind` may name.
pub const KINDS: &[&str] = &["simulator"];

/// The simulator's settings (the setup's `[driver]` section, validated).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SimulatorParams {
    /// Real time each executed primitive takes (the driver sleeps). A real YuMi primitive lasts
    /// the DMP's duration (1 s in the shipped setups) plus the controller's round trips.
    pub latency: Duration,
    /// Standard deviation (radians) of the Gaussian noise added to each joint's goal angle of
    /// every primitive, before it runs.
    ///
    /// Why on the joint goals and not on the outcomes: a real arm's error is in where it goes
    /// (calibration offsets, tracking error of the streamed trajectory, friction), and everything
    /// after that follows physically from the motion: the touch, a collision, which object moves
    /// and where, the sound. Noise on the joints goes through the kinematics and the table's
    /// rules, so a perturbed movement can miss, collide or push a different object, and the
    /// episode stays consistent (the objects are where the perturbed touch put them). Noise added
    /// to the outcomes afterwards would model a sensor, not an arm, and would contradict the
    /// table's state. The learner keeps the action it commanded, as it would with a real robot.
    ///
    /// The perturbed goal parameter is clamped to the setup's goal range ([-1, 1] normalised),
    /// like a controller clamping a command to its limits.
    pub joint_noise: f64,
}

/// Where each primitive's joint goals sit among its parameters, and how many radians one unit of
/// normalised parameter is.
#[derive(Debug, Clone)]
struct GoalMap {
    /// (parameter index within a primitive, radians per normalised unit)
    goals: Vec<(usize, f64)>,
}

impl GoalMap {
    fn of(world: &World) -> GoalMap {
        let e = world.embodiment();
        let goals = if let Some(arm) = e.as_yumi() {
            // Parameters per joint j are (w_j, g_j): goal at 2j + 1.
            let m = arm.param_map();
            (0..m.goal_low.len())
                .map(|j| (2 * j + 1, (m.goal_high[j] - m.goal_low[j]) / 2.0))
                .collect()
        } else if let Some(arm) = e.as_planar() {
            // Every parameter is a joint angle, p * angle_max.
            let a = arm.angles(&vec![1.0; e.primitive_dim()]);
            a.into_iter().enumerate().collect()
        } else {
            // An embodiment of unknown layout: every parameter, in normalised units.
            (0..e.primitive_dim()).map(|i| (i, 1.0)).collect()
        };
        GoalMap { goals }
    }
}

/// The setup's world as a robot: [`World::execute`], with optional latency and joint noise.
#[derive(Debug, Clone)]
pub struct SimulatedDriver {
    world: World,
    params: SimulatorParams,
    goals: GoalMap,
    noise: Option<Normal<f64>>,
}

impl SimulatedDriver {
    /// The world itself: no latency, no noise; episodes are exactly [`World::execute`]'s.
    pub fn new(world: World) -> SimulatedDriver {
        SimulatedDriver::with_params(world, SimulatorParams::default())
    }

    /// The world with latency and joint noise. A negative or non-finite `joint_noise` counts
    /// as none (the setup loader refuses them first).
    pub fn with_params(world: World, params: SimulatorParams) -> SimulatedDriver {
        let noise = (params.joint_noise > 0.0)
            .then(|| Normal::new(0.0, params.joint_noise).ok())
            .flatten();
        SimulatedDriver {
            goals: GoalMap::of(&world),
            world,
            params,
            noise,
        }
    }

    pub fn params(&self) -> SimulatorParams {
        self.params
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// The action as the arm really runs it: every joint goal moved by the noise, drawn from
    /// `rng` in order (primitive by primitive, joint by joint).
    fn perturb(
        &self,
        action: &Action,
        noise: &Normal<f64>,
        rng: &mut dyn RngCore,
    ) -> Result<Action, WorldError> {
        let dim = action.dim();
        let mut params = action.params().to_vec();
        for prim in params.chunks_mut(dim) {
            for &(i, scale) in &self.goals.goals {
                if let Some(p) = prim.get_mut(i) {
                    let d = noise.sample(rng);
                    if scale > 0.0 {
                        *p = (*p + d / scale).clamp(-1.0, 1.0);
                    }
                }
            }
        }
        Action::new(dim, params)
    }
}

impl RobotDriver for SimulatedDriver {
    fn execute(&mut self, action: &Action, rng: &mut dyn RngCore) -> Result<Episode, DriverError> {
        let episode = match &self.noise {
            // No draw at all without noise: the run is today's World::execute, bit for bit.
            None => self.world.execute(action, rng)?,
            Some(n) => {
                let real = self.perturb(action, n, rng)?;
                self.world.execute(&real, rng)?
            }
        };
        if !self.params.latency.is_zero() {
            // The arm stops at the first cancelled primitive: later ones take no time.
            for _ in 0..episode.primitives_run() {
                std::thread::sleep(self.params.latency);
            }
        }
        Ok(episode)
    }

    fn describe(&self) -> String {
        format!(
            "simulator (latency {} ms, joint noise {} rad)",
            self.params.latency.as_secs_f64() * 1e3,
            self.params.joint_noise
        )
    }
}

/// A driver of kind `kind` (one of [`KINDS`]) for `world`, with the simulator's settings.
/// The setup loader validates both first; [`crate::Setup::driver`] is the usual way in.
pub fn from_config(
    kind: &str,
    world: &World,
    simulator: SimulatorParams,
) -> Result<Box<dyn RobotDriver>, DriverError> {
    match kind {
        "simulator" => Ok(Box::new(SimulatedDriver::with_params(
            world.clone(),
            simulator,
        ))),
        // A real YuMi driver plugs in here, e.g. "egm" => Ok(Box::new(EgmDriver::connect(..)?)),
        // connection failures as DriverError::Link.
        other => Err(DriverError::UnknownKind {
            kind: other.to_string(),
        }),
    }
}
