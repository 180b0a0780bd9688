//! One learner (paper, Algorithm 1): each episode it chooses a goal and a strategy from its
//! interest map, builds an action (directly, or through a procedure), executes it from the reset
//! state, stores every step in its memory and updates the interest map with the progress made on
//! the goal and on every outcome reached (hindsight).
//!
//! Actions run through a [`RobotDriver`] (the simulator by default, [`Learner::new_with_driver`]
//! or [`Learner::set_driver`] for another). A driver's refusal or timeout cancels that one action:
//! the episode reaches nothing, is reported with [`EpisodeReport::driver_failed`], and the run
//! goes on; any other driver error ends the run.

use crate::algorithm::{AlgorithmConfig, ChoiceMode, LearnerParams};
use crate::competence::{competence, interest};
use crate::error::LearnerError;
use crate::error::StateError;
use crate::interest_map::{Choice, InterestMap};
use crate::inverse_model::{inverse, inverse_solved, Plan, Solved};
use crate::memory::Memory;
use crate::memory::ProcedureRecord;
use crate::stats::LearnerStats;
use crate::strategy::{
    autonomous_action, autonomous_procedure, mimic_action, mimic_procedure, strategies, Attempt,
    Explorer, Strategy, StrategyKind,
};
use common::driver::{DriverError, RobotDriver, SimulatedDriver};
use common::outcome::{Bounds, N_SPACES};
use common::teacher::{Demo, Procedure, Teacher, TeacherKind};
use common::RngState;
use common::{Action, Episode, Outcomes, Space, World};
use std::sync::Arc;

/// What one episode did.
#[derive(Debug, Clone)]
pub struct EpisodeReport {
    pub iteration: usize,
    pub space: Space,
    pub goal: Vec<f64>,
    /// Index into [`Learner::strategies`] of the strategy used (a failed teacher request falls
    /// back to autonomous action exploration).
    pub strategy: usize,
    pub teacher_failed: Option<String>,
    /// `teacher_failed` refused: the goal was outside its domain.
    pub teacher_refused: bool,
    pub action: Action,
    pub procedure: Option<Procedure>,
    /// One step per primitive; no steps when the driver cancelled the action.
    pub episode: Episode,
    /// Why the driver cancelled the action (a refusal or a timeout of the robot), if it did.
    pub driver_failed: Option<DriverError>,
}

pub struct Learner {
    world: World,
    driver: Box<dyn RobotDriver>,
    config: AlgorithmConfig,
    params: LearnerParams,
    rng: common::Rng,
    memory: Memory,
    strategies: Vec<Strategy>,
    teachers: Vec<Arc<dyn Teacher>>,
    map: InterestMap,
    iteration: usize,
    stats: LearnerStats,
}

/// What a checkpoint keeps of a learner (borrowed when written; the runner crate's `checkpoint`
/// module writes it):
/// its iteration, generator, counters, memory and interest map. Its world, driver, strategies
/// and teachers come from the run's setup and algorithm again.
#[derive(serde::Serialize)]
pub struct LearnerStateRef<'a> {
    iteration: usize,
    rng: RngState,
    stats: &'a LearnerStats,
    memory: crate::memory::MemoryRef<'a>,
    map: &'a InterestMap,
}

/// A learner's state read from a checkpoint, for [`Learner::restore`].
#[derive(serde::Deserialize)]
pub struct LearnerState {
    iteration: usize,
    rng: RngState,
    stats: LearnerStats,
    memory: crate::memory::MemoryState,
    map: InterestMap,
}

impl LearnerState {
    pub fn iteration(&self) -> usize {
        self.iteration
    }
}

fn all_bounds(world: &World) -> [Bounds; N_SPACES] {
    Space::ALL.map(|s| world.bounds(s))
}

impl Learner {
    /// A learner of `config` in `world`, with the setup's `teachers` (it keeps those its algorithm
    /// may ask) and, for SGIM-TL, a transferred dataset. Its actions run on the simulator of
    /// `world`, without latency or noise (exactly [`World::execute`]).
    pub fn new(
        world: World,
        config: AlgorithmConfig,
        teachers: &[Arc<dyn Teacher>],
        transfer: Option<&[ProcedureRecord]>,
        seed: u64,
    ) -> Result<Learner, LearnerError> {
        let driver = Box::new(SimulatedDriver::new(world.clone()));
        Learner::new_with_driver(world, config, teachers, transfer, seed, driver)
    }

    /// [`Learner::new`] with its actions run by `driver` (e.g. [`common::Setup::driver`]),
    /// the Teachers baseline's preloaded demonstrations included.
    pub fn new_with_driver(
        world: World,
        config: AlgorithmConfig,
        teachers: &[Arc<dyn Teacher>],
        transfer: Option<&[ProcedureRecord]>,
        seed: u64,
        driver: Box<dyn RobotDriver>,
    ) -> Result<Learner, LearnerError> {
        let (strategies, chosen) = strategies(&config, teachers)?;
        let allowed: Vec<Vec<bool>> = world
            .spaces()
            .iter()
            .map(|&s| strategies.iter().map(|st| st.serves(s)).collect())
            .collect();
        if !config.preload_action_teachers && !allowed.iter().any(|a| a.iter().any(|&x| x)) {
            return Err(LearnerError::NoStrategy(config.name.clone()));
        }
        let params = config.params;
        let map = InterestMap::new(
            world.spaces(),
            allowed,
            params.window,
            params.split,
            params.uniform,
        );
        let mut learner = Learner {
            memory: Memory::new(all_bounds(&world), params.gamma),
            world,
            driver,
            params,
            rng: common::seeded_rng(seed),
            strategies,
            teachers: chosen,
            map,
            iteration: 0,
            stats: LearnerStats::default(),
            config,
        };
        match (learner.config.transfer, transfer) {
            (true, None) => return Err(LearnerError::TransferMissing(learner.config.name.clone())),
            (false, Some(_)) => {
                return Err(LearnerError::TransferUnused(learner.config.name.clone()))
            }
            (true, Some(records)) => {
                for r in records {
                    learner.memory.add_transferred(r.clone());
                }
                learner.stats.transferred_procedures = records.len();
            }
            (false, None) => {}
        }
        if learner.config.preload_action_teachers {
            for t in teachers
                .iter()
                .filter(|t| t.info().kind == TeacherKind::Action)
            {
                for demo in t.repertoire() {
                    if let Demo::Action { action, .. } = demo {
                        // A demonstration the robot cancels is not learnt.
                        let Ok(ep) = learner.run_action(&action)? else {
                            continue;
                        };
                        let steps: Vec<Outcomes> =
                            ep.completed().iter().map(|s| s.outcomes).collect();
                        learner.memory.add_episode(&action, &steps);
                    }
                }
            }
        }
        Ok(learner)
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// Runs the following episodes' actions on `driver` instead. (Demonstrations preloaded by
    /// [`Learner::new`] ran on the simulator: use [`Learner::new_with_driver`] for those too.)
    pub fn set_driver(&mut self, driver: Box<dyn RobotDriver>) {
        self.driver = driver;
    }

    /// Builder form of [`Learner::set_driver`].
    pub fn with_driver(mut self, driver: Box<dyn RobotDriver>) -> Learner {
        self.set_driver(driver);
        self
    }

    pub fn driver(&self) -> &dyn RobotDriver {
        self.driver.as_ref()
    }

    pub fn memory(&self) -> &Memory {
        &self.memory
    }

    pub fn strategies(&self) -> &[Strategy] {
        &self.strategies
    }

    pub fn interest_map(&self) -> &InterestMap {
        &self.map
    }

    pub fn iteration(&self) -> usize {
        self.iteration
    }

    pub fn stats(&self) -> &LearnerStats {
        &self.stats
    }

    pub fn config(&self) -> &AlgorithmConfig {
        &self.config
    }

    /// Whether the learner explores at all: the Teachers baseline only holds its action
    /// teachers' demonstrations, and its episodes do nothing.
    pub fn explores(&self) -> bool {
        !self.config.preload_action_teachers
    }

    /// What a checkpoint keeps of this learner.
    pub fn state(&self) -> LearnerStateRef<'_> {
        LearnerStateRef {
            iteration: self.iteration,
            rng: RngState::of(&self.rng),
            stats: &self.stats,
            memory: self.memory.state(),
            map: &self.map,
        }
    }

    /// Continues from a checkpoint's state: this learner, built for the same run (setup,
    /// algorithm, teachers, transferred dataset), takes its iteration, generator, counters,
    /// memory (its transferred records stay its own) and interest map. An error says what does
    /// not fit, and leaves the learner as it was or partly restored: do not use it then.
    pub fn restore(&mut self, state: LearnerState) -> Result<(), StateError> {
        let transferred = self.stats.transferred_procedures;
        if state.stats.transferred_procedures != transferred {
            return Err(StateError::TransferredCount {
                saved: state.stats.transferred_procedures,
                this: transferred,
            });
        }
        self.map.restore(state.map)?;
        self.memory
            .restore(state.memory, self.world.primitive_dim())?;
        self.rng = state.rng.to_rng();
        self.iteration = state.iteration;
        self.stats = state.stats;
        Ok(())
    }

    /// M(goal), exploiting the memory.
    pub fn inverse(&self, space: Space, goal: &[f64]) -> Option<Plan> {
        inverse(&self.memory, space, goal, self.params.max_depth)
    }

    /// M(goal), reusing the subgoals `solved` holds (goal after goal of a testbench).
    pub fn inverse_solved(&self, space: Space, goal: &[f64], solved: &mut Solved) -> Option<Plan> {
        inverse_solved(&self.memory, space, goal, self.params.max_depth, solved)
    }

    /// M(goal) and the procedural space its procedure search chooses, searched once.
    pub fn inverse_and_procedure_space(
        &self,
        space: Space,
        goal: &[f64],
        solved: &mut Solved,
    ) -> (Option<Plan>, Option<(Space, Space)>) {
        crate::inverse_model::inverse_and_procedure_space(
            &self.memory,
            space,
            goal,
            self.params.max_depth,
            solved,
        )
    }

    /// One episode. `None` for a learner that does not learn.
    pub fn step(&mut self) -> Result<Option<EpisodeReport>, LearnerError> {
        if !self.explores() {
            self.iteration += 1;
            return Ok(None);
        }
        let choice = match self.config.choice {
            ChoiceMode::Random => self.map.choose_uniform(&mut self.rng),
            ChoiceMode::Interest if self.iteration == 0 => self.map.choose_uniform(&mut self.rng),
            ChoiceMode::Interest => self.map.choose(&mut self.rng),
        }
        .ok_or_else(|| LearnerError::NoStrategy(self.config.name.clone()))?;
        let Choice {
            space,
            goal: goal_n,
            strategy,
        } = choice;
        let bounds = self.world.bounds(space);
        let goal = bounds.denormalise(&goal_n)[..space.dims()].to_vec();
        let (
            Attempt {
                action,
                procedure,
                teacher_failed,
                teacher_refused,
            },
            used,
        ) = self.attempt(space, &goal, strategy)?;
        if teacher_refused {
            // The refusal is the teacher's episode: zero progress at its cost, for the goal.
            self.map.add(space, &goal_n[..space.dims()], strategy, 0.0);
        }
        let (episode, driver_failed) = match self.run_action(&action)? {
            Ok(ep) => (ep, None),
            // The robot cancelled this action: it reached nothing, which is learnt like a
            // collision at its first primitive (no progress on the goal).
            Err(e) => (Episode { steps: Vec::new() }, Some(e)),
        };
        self.learn_from(space, &goal, used, &action, procedure.as_ref(), &episode);
        let report = EpisodeReport {
            iteration: self.iteration,
            space,
            goal,
            strategy: used.unwrap_or(strategy),
            teacher_failed,
            teacher_refused,
            action,
            procedure,
            episode,
            driver_failed,
        };
        self.iteration += 1;
        Ok(Some(report))
    }

    /// Runs an action on the driver. The inner error is a cancellation of this action alone
    /// (counted in the stats); the outer one ends the run.
    fn run_action(
        &mut self,
        action: &Action,
    ) -> Result<Result<Episode, DriverError>, LearnerError> {
        match self.driver.execute(action, &mut self.rng) {
            Ok(ep) => Ok(Ok(ep)),
            Err(e) if e.cancels_episode() => {
                *self
                    .stats
                    .driver_failures
                    .entry(e.kind().to_string())
                    .or_default() += 1;
                Ok(Err(e))
            }
            Err(e) => Err(e.into()),
        }
    }

    /// The episode's attempt by the chosen strategy, and the strategy really used (`None`: no
    /// strategy to credit, when a failed teacher request fell back to a learner without
    /// autonomous action exploration).
    fn attempt(
        &mut self,
        space: Space,
        goal: &[f64],
        strategy: usize,
    ) -> Result<(Attempt, Option<usize>), LearnerError> {
        let st = &self.strategies[strategy];
        let teacher = match st.kind {
            StrategyKind::MimicAction(t) | StrategyKind::MimicProcedure(t) => {
                Some((&self.teachers[t], st.name.as_str()))
            }
            _ => None,
        };
        let mut explorer = Explorer {
            world: &self.world,
            memory: &self.memory,
            params: &self.params,
            rng: &mut self.rng,
            use_transferred: self.config.transfer,
            teacher,
            stats: &mut self.stats,
        };
        let attempt = match st.kind {
            StrategyKind::AutonomousAction => {
                autonomous_action::attempt(&mut explorer, space, goal)
            }
            StrategyKind::AutonomousProcedure => {
                autonomous_procedure::attempt(&mut explorer, space, goal)
            }
            StrategyKind::MimicAction(_) => mimic_action::attempt(&mut explorer, space, goal),
            StrategyKind::MimicProcedure(_) => mimic_procedure::attempt(&mut explorer, space, goal),
        }?;
        let used = match attempt.teacher_failed {
            None => Some(strategy),
            Some(_) => self
                .strategies
                .iter()
                .position(|s| s.kind == StrategyKind::AutonomousAction),
        };
        Ok((attempt, used))
    }

    /// Memory and interest-map updates after an episode.
    fn learn_from(
        &mut self,
        space: Space,
        goal: &[f64],
        strategy: Option<usize>,
        action: &Action,
        procedure: Option<&Procedure>,
        episode: &Episode,
    ) {
        let d_thres = self.params.d_thres;
        // Asked first: the strategy has just asked for the goal's nearest outcome, which the
        // index remembers until it is asked another point (the same answer, one search less).
        let goal_before = competence(self.memory.nearest_distance(space, goal), d_thres);
        let steps = episode.completed();
        let outcomes = || steps.iter().map(|s| &s.outcomes);
        let bounds = self.world.bounds(space);
        let goal_reached = outcomes()
            .filter_map(|o| o.get(space))
            .map(|o| bounds.distance(o.as_slice(), goal))
            .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.min(d))));
        let goal_after = goal_before.max(competence(goal_reached, d_thres));
        // The interest map's updates first, while the memory is as it was before the episode
        // (each outcome reached is credited with the competence it had then).
        if let Some(strategy) = strategy {
            let cost = self.strategies[strategy].cost;
            let gn = bounds.normalise(goal);
            self.map.add(
                space,
                &gn[..space.dims()],
                strategy,
                interest(goal_before, goal_after, cost),
            );
            if self.params.hindsight {
                // Every distinct outcome reached (a space's outcome repeats across steps
                // until it changes).
                let mut prev = Outcomes::default();
                for o in outcomes() {
                    for (s, out) in o.iter() {
                        if prev.get(s) == Some(out) || !self.world.has_space(s) {
                            continue;
                        }
                        let before = self.memory.nearest_distance(s, out.as_slice());
                        let before = competence(before, d_thres);
                        let on = self.world.bounds(s).normalise(out.as_slice());
                        self.map
                            .add(s, &on[..s.dims()], strategy, interest(before, 0.0, cost));
                    }
                    prev = *o;
                }
            }
        }
        self.memory.add_episode(action, outcomes());
        // A procedure that reached nothing can never be found again, and one whose action was
        // cancelled would be carried out into the same cancellation: neither is stored.
        if let (Some(procedure), Some(last)) = (procedure, steps.last().map(|s| &s.outcomes)) {
            if !last.is_empty() && steps.len() == action.len() {
                self.memory
                    .add_procedure(procedure.clone(), action.len(), *last);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::Setup;
    use std::path::Path;

    fn planar() -> Setup {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/setups/planar-arm.toml");
        Setup::load(&path).unwrap()
    }

    fn learner(setup: &Setup) -> Learner {
        let config = AlgorithmConfig::shipped("IM-PB").unwrap();
        Learner::new(setup.world().clone(), config, &[], None, 4).unwrap()
    }

    /// The simulator, refusing every 3rd action and timing out every 7th, or losing its link.
    struct Flaky {
        inner: SimulatedDriver,
        calls: usize,
        lose_link: bool,
    }

    impl RobotDriver for Flaky {
        fn execute(
            &mut self,
            action: &Action,
            rng: &mut dyn rand::RngCore,
        ) -> Result<Episode, DriverError> {
            self.calls += 1;
            if self.lose_link {
                return Err(DriverError::Link("controller unreachable".into()));
            }
            if self.calls.is_multiple_of(3) {
                return Err(DriverError::Refused {
                    primitive: 0,
                    reason: "protective stop".into(),
                });
            }
            if self.calls.is_multiple_of(7) {
                return Err(DriverError::Timeout {
                    primitive: action.len() - 1,
                    after_ms: 2000,
                });
            }
            self.inner.execute(action, rng)
        }

        fn describe(&self) -> String {
            "flaky simulator".into()
        }
    }

    #[test]
    fn refusals_and_timeouts_cancel_one_episode_and_the_run_goes_on() {
        let setup = planar();
        let mut l = learner(&setup).with_driver(Box::new(Flaky {
            inner: SimulatedDriver::new(setup.world().clone()),
            calls: 0,
            lose_link: false,
        }));
        assert_eq!(l.driver().describe(), "flaky simulator");
        let (mut refused, mut timeouts, mut reached) = (0, 0, 0);
        for _ in 0..210 {
            let r = l.step().unwrap().unwrap();
            match &r.driver_failed {
                Some(DriverError::Refused { .. }) => refused += 1,
                Some(DriverError::Timeout { .. }) => timeouts += 1,
                Some(e) => panic!("{e}"),
                None => reached += 1,
            }
            if r.driver_failed.is_some() {
                assert!(r.episode.steps.is_empty());
                assert!(r.episode.final_outcomes().is_empty());
            }
        }
        assert_eq!((refused, timeouts, reached), (70, 20, 120));
        assert_eq!(l.stats().driver_failures["refused"], 70);
        assert_eq!(l.stats().driver_failures["timeout"], 20);
        assert_eq!(l.iteration(), 210);
        assert!(l
            .memory()
            .nearest_distance(Space::Omega0, &[0.5, 0.0])
            .is_some());
    }

    #[test]
    fn a_lost_link_ends_the_run_with_a_typed_error() {
        let setup = planar();
        let mut l = learner(&setup);
        l.set_driver(Box::new(Flaky {
            inner: SimulatedDriver::new(setup.world().clone()),
            calls: 0,
            lose_link: true,
        }));
        match l.step() {
            Err(LearnerError::Driver(DriverError::Link(m))) => {
                assert_eq!(m, "controller unreachable")
            }
            other => panic!("{:?}", other.map(|r| r.map(|r| r.iteration))),
        }
    }

    #[test]
    fn new_and_the_setups_default_driver_run_alike() {
        let setup = planar();
        let mut a = learner(&setup);
        let config = AlgorithmConfig::shipped("IM-PB").unwrap();
        let driver = setup.driver().unwrap();
        let mut b =
            Learner::new_with_driver(setup.world().clone(), config, &[], None, 4, driver).unwrap();
        for _ in 0..100 {
            let (ra, rb) = (a.step().unwrap().unwrap(), b.step().unwrap().unwrap());
            assert_eq!(ra.action, rb.action);
            assert_eq!(ra.episode, rb.episode);
        }
    }
}
