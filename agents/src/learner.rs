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
use crate::interest_map::{Choice, InterestMap};
use crate::inverse_model::{inverse, Plan};
use crate::memory::{best, Memory};
use crate::strategy::{strategies, Strategy, StrategyError, StrategyKind};
use common::driver::{DriverError, RobotDriver, SimulatedDriver};
use common::outcome::{Bounds, N_SPACES};
use common::teacher::{Demo, Procedure, Teacher, TeacherError, TeacherKind};
use common::{Action, Episode, Outcomes, Space, World, WorldError};
use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use std::collections::BTreeMap;
use std::sync::Arc;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum LearnerError {
    #[error(transparent)]
    Strategy(#[from] StrategyError),
    #[error("algorithm {0} needs a transferred procedure dataset (--transfer FILE)")]
    TransferMissing(String),
    #[error("algorithm {0} does not use a transferred dataset (only SGIM-TL-like algorithms do)")]
    TransferUnused(String),
    #[error("the world refused an action: {0}")]
    World(#[from] WorldError),
    #[error("teacher {teacher}: {source}")]
    Teacher {
        teacher: String,
        #[source]
        source: TeacherError,
    },
    #[error("algorithm {0} has no strategy for any of this setup's spaces")]
    NoStrategy(String),
    #[error("robot driver: {0}")]
    Driver(DriverError),
}

/// A driver's world refusal is the world's (as when the learner called the world itself); any
/// other driver error is the driver's.
impl From<DriverError> for LearnerError {
    fn from(e: DriverError) -> Self {
        match e {
            DriverError::World(w) => LearnerError::World(w),
            other => LearnerError::Driver(other),
        }
    }
}

/// A transferred procedure record (SGIM-TL): a procedure, the length of the action it became on
/// the robot that carried it out, and what it reached.
pub use crate::memory::ProcedureRecord as TransferRecord;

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
    pub action: Action,
    pub procedure: Option<Procedure>,
    /// One step per primitive; no steps when the driver cancelled the action.
    pub episode: Episode,
    /// Why the driver cancelled the action (a refusal or a timeout of the robot), if it did.
    pub driver_failed: Option<DriverError>,
}

/// Counters a run reports.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LearnerStats {
    pub teacher_requests: BTreeMap<String, usize>,
    pub teacher_failures: BTreeMap<String, usize>,
    pub transferred_procedures: usize,
    /// Actions the driver cancelled, by kind of error ("refused", "timeout").
    pub driver_failures: BTreeMap<String, usize>,
}

pub struct Learner {
    world: World,
    driver: Box<dyn RobotDriver>,
    config: AlgorithmConfig,
    p: LearnerParams,
    rng: common::Rng,
    memory: Memory,
    strategies: Vec<Strategy>,
    teachers: Vec<Arc<dyn Teacher>>,
    map: InterestMap,
    iteration: usize,
    stats: LearnerStats,
}

/// What a checkpoint keeps of a learner (borrowed when written; see [`crate::checkpoint`]):
/// its iteration, generator, counters, memory and interest map. Its world, driver, strategies
/// and teachers come from the run's setup and algorithm again.
#[derive(serde::Serialize)]
pub(crate) struct LearnerStateRef<'a> {
    iteration: usize,
    rng: crate::checkpoint::RngState,
    stats: &'a LearnerStats,
    memory: crate::memory::MemoryRef<'a>,
    map: &'a InterestMap,
}

/// A learner's state read from a checkpoint, for [`Learner::restore`].
#[derive(serde::Deserialize)]
pub struct LearnerState {
    iteration: usize,
    rng: crate::checkpoint::RngState,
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

fn clamp_unit(v: f64) -> f64 {
    v.clamp(-1.0, 1.0)
}

impl Learner {
    /// A learner of `config` in `world`, with the setup's `teachers` (it keeps those its algorithm
    /// may ask) and, for SGIM-TL, a transferred dataset. Its actions run on the simulator of
    /// `world`, without latency or noise (exactly [`World::execute`]).
    pub fn new(
        world: World,
        config: AlgorithmConfig,
        teachers: &[Arc<dyn Teacher>],
        transfer: Option<&[TransferRecord]>,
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
        transfer: Option<&[TransferRecord]>,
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
        let p = config.params;
        let map = InterestMap::new(world.spaces(), allowed, p.window, p.split, p.uniform);
        let mut learner = Learner {
            memory: Memory::new(all_bounds(&world), p.gamma),
            world,
            driver,
            p,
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

    /// Whether the learner learns at all (the Teachers baseline does not).
    pub fn learns(&self) -> bool {
        !self.config.preload_action_teachers
    }

    /// What a checkpoint keeps of this learner.
    pub(crate) fn state(&self) -> LearnerStateRef<'_> {
        LearnerStateRef {
            iteration: self.iteration,
            rng: crate::checkpoint::RngState::of(&self.rng),
            stats: &self.stats,
            memory: self.memory.state(),
            map: &self.map,
        }
    }

    /// Continues from a checkpoint's state: this learner, built for the same run (setup,
    /// algorithm, teachers, transferred dataset), takes its iteration, generator, counters,
    /// memory (its transferred records stay its own) and interest map. An error says what does
    /// not fit, and leaves the learner as it was or partly restored: do not use it then.
    pub fn restore(&mut self, state: LearnerState) -> Result<(), String> {
        let transferred = self.stats.transferred_procedures;
        if state.stats.transferred_procedures != transferred {
            return Err(format!(
                "it was given {} transferred procedures, this run {transferred}",
                state.stats.transferred_procedures
            ));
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
        inverse(&self.memory, space, goal, self.p.k, self.p.max_depth)
    }

    /// One episode. `None` for a learner that does not learn.
    pub fn step(&mut self) -> Result<Option<EpisodeReport>, LearnerError> {
        if !self.learns() {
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
        let (action, procedure, used, failed) = self.build_action(space, &goal, strategy)?;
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
            teacher_failed: failed,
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

    /// The action of an episode, the procedure behind it if any, the strategy really used
    /// (`None`: no strategy to credit) and the teacher whose request failed, if one did.
    #[allow(clippy::type_complexity)]
    fn build_action(
        &mut self,
        space: Space,
        goal: &[f64],
        strategy: usize,
    ) -> Result<(Action, Option<Procedure>, Option<usize>, Option<String>), LearnerError> {
        let kind = self.strategies[strategy].kind;
        let demo = match kind {
            StrategyKind::AutonomousAction => {
                return Ok((
                    self.goal_directed_action(space, goal),
                    None,
                    Some(strategy),
                    None,
                ))
            }
            StrategyKind::AutonomousProcedure => {
                let proc_ = self.goal_directed_procedure(space, goal);
                let action = self.carry_out(&proc_);
                return Ok((action, Some(proc_), Some(strategy), None));
            }
            StrategyKind::MimicAction(t) | StrategyKind::MimicProcedure(t) => {
                let teacher = self.teachers[t].clone();
                let name = teacher.info().name.clone();
                *self.stats.teacher_requests.entry(name.clone()).or_default() += 1;
                match teacher.demonstrate(space, goal) {
                    Ok(d) => d,
                    Err(_) => {
                        // A failed request earns the teacher no interest: explore alone instead.
                        *self.stats.teacher_failures.entry(name.clone()).or_default() += 1;
                        let fallback = self
                            .strategies
                            .iter()
                            .position(|s| s.kind == StrategyKind::AutonomousAction);
                        return Ok((
                            self.goal_directed_action(space, goal),
                            None,
                            fallback,
                            Some(name),
                        ));
                    }
                }
            }
        };
        match demo {
            Demo::Action { action, .. } if action.dim() == self.world.primitive_dim() => {
                let noisy = self.perturb_action(&action, self.p.mimic_action_noise);
                Ok((noisy, None, Some(strategy), None))
            }
            Demo::Procedure { procedure, .. } => {
                let noisy = self.perturb_procedure(&procedure, self.p.mimic_procedure_noise);
                let action = self.carry_out(&noisy);
                Ok((action, Some(noisy), Some(strategy), None))
            }
            Demo::Action { action, .. } => Err(LearnerError::Teacher {
                teacher: self.strategies[strategy].name.clone(),
                source: TeacherError::Unavailable {
                    teacher: self.strategies[strategy].name.clone(),
                    reason: format!(
                        "demonstrated primitives of {} parameters, this robot's have {}",
                        action.dim(),
                        self.world.primitive_dim()
                    ),
                },
            }),
        }
    }

    fn p_random(&self, nearest: Option<f64>) -> f64 {
        nearest.map_or(1.0, |d| {
            (d / self.p.p_random_distance).clamp(self.p.p_random_min, 1.0)
        })
    }

    fn random_action(&mut self, max_len: usize) -> Action {
        let dim = self.world.primitive_dim();
        let len = self.rng.random_range(1..=max_len.max(1));
        let params: Vec<f64> = (0..len * dim)
            .map(|_| self.rng.random_range(-1.0..=1.0))
            .collect();
        Action::new(dim, params).expect("random parameters are whole primitives within [-1, 1]")
    }

    fn perturb_action(&mut self, a: &Action, sigma: f64) -> Action {
        if sigma <= 0.0 {
            return a.clone();
        }
        let n = Normal::new(0.0, sigma).expect("sigma is validated finite and > 0");
        let params: Vec<f64> = a
            .params()
            .iter()
            .map(|v| clamp_unit(v + n.sample(&mut self.rng)))
            .collect();
        Action::new(a.dim(), params).expect("clamped parameters stay valid")
    }

    /// Goal-directed action optimisation: a random action with probability p_random, else local
    /// regression around the nearest actions of the best length.
    fn goal_directed_action(&mut self, space: Space, goal: &[f64]) -> Action {
        let p = self.p_random(self.memory.nearest_distance(space, goal));
        if self.rng.random::<f64>() < p {
            return self.random_action(self.p.random_length_max);
        }
        let cands = self.memory.nearest_actions(space, goal, self.p.k);
        let Some(b) = best(&cands) else {
            return self.random_action(self.p.random_length_max);
        };
        let len = self.memory.record(b.id).len;
        let same: Vec<_> = cands
            .iter()
            .filter(|c| self.memory.record(c.id).len == len)
            .copied()
            .collect();
        let base = if self.p.regression && same.len() > space.dims() + 1 {
            self.regress(space, goal, &same)
                .unwrap_or_else(|| self.memory.action_of(self.memory.record(b.id)))
        } else {
            self.memory.action_of(self.memory.record(b.id))
        };
        self.perturb_action(&base, self.p.action_noise)
    }

    /// Weighted linear regression from the neighbours' normalised outcomes to their parameters,
    /// evaluated at the goal (weights 1 / (d + 0.01)).
    fn regress(
        &self,
        space: Space,
        goal: &[f64],
        cands: &[crate::memory::Candidate],
    ) -> Option<Action> {
        let d = space.dims();
        let rec0 = self.memory.record(cands[0].id);
        let a0 = self.memory.action_of(rec0);
        let (n, m) = (cands.len(), a0.params().len());
        let mut x = DMatrix::<f64>::zeros(n, d + 1);
        let mut y = DMatrix::<f64>::zeros(n, m);
        for (i, c) in cands.iter().enumerate() {
            let r = self.memory.record(c.id);
            let on = c.outcome;
            let w = (1.0 / (c.distance + 0.01)).sqrt();
            x[(i, 0)] = w;
            for j in 0..d {
                x[(i, j + 1)] = w * on[j];
            }
            let a = self.memory.action_of(r);
            for (k, v) in a.params().iter().enumerate() {
                y[(i, k)] = w * v;
            }
        }
        // Ridge-regularised normal equations: neighbours often lie on a line.
        let xt = x.transpose();
        let mut xtx = &xt * &x;
        for j in 0..=d {
            xtx[(j, j)] += 1e-3;
        }
        let beta = xtx.cholesky()?.solve(&(&xt * &y));
        let gn = self.memory.normalise(space, goal);
        let mut q = DVector::<f64>::zeros(d + 1);
        q[0] = 1.0;
        for j in 0..d {
            q[j + 1] = gn[j];
        }
        let pred = beta.transpose() * q;
        let params: Vec<f64> = pred
            .iter()
            .map(|v| if v.is_finite() { clamp_unit(*v) } else { 0.0 })
            .collect();
        Action::new(a0.dim(), params).ok()
    }

    fn random_procedure(&mut self) -> Procedure {
        let spaces = self.world.spaces();
        let s1 = spaces[self.rng.random_range(0..spaces.len())];
        let s2 = spaces[self.rng.random_range(0..spaces.len())];
        let mut goal_in = |s: Space| -> Vec<f64> {
            let n: Vec<f64> = (0..s.dims())
                .map(|_| self.rng.random_range(0.0..1.0))
                .collect();
            self.world.bounds(s).denormalise(&n)[..s.dims()].to_vec()
        };
        let g1 = goal_in(s1);
        let g2 = goal_in(s2);
        Procedure {
            spaces: [s1, s2],
            subgoals: [g1, g2],
        }
    }

    fn perturb_procedure(&mut self, p: &Procedure, sigma: f64) -> Procedure {
        let mut out = p.clone();
        if sigma <= 0.0 {
            return out;
        }
        let n = Normal::new(0.0, sigma).expect("sigma is validated finite and > 0");
        for (s, g) in out.spaces.iter().zip(out.subgoals.iter_mut()) {
            let b = self.world.bounds(*s);
            let mut gn = b.normalise(g);
            for v in gn[..s.dims()].iter_mut() {
                *v = (*v + n.sample(&mut self.rng)).clamp(0.0, 1.0);
            }
            *g = b.denormalise(&gn)[..s.dims()].to_vec();
        }
        out
    }

    /// Goal-directed procedure optimisation: a random procedure with probability p_random, else
    /// the best nearby procedure's subgoals plus noise (own records and, for SGIM-TL, the
    /// transferred ones).
    fn goal_directed_procedure(&mut self, space: Space, goal: &[f64]) -> Procedure {
        let use_tr = self.config.transfer;
        let p = self.p_random(self.memory.nearest_procedure_distance(space, goal, use_tr));
        if self.rng.random::<f64>() < p {
            return self.random_procedure();
        }
        let own = best(&self.memory.nearest_procedures(space, goal, self.p.k));
        let tr = if use_tr {
            best(&self.memory.nearest_transferred(space, goal, self.p.k))
        } else {
            None
        };
        let chosen = match (own, tr) {
            (Some(a), Some(b)) if b.perf < a.perf => {
                Some(self.memory.transferred_procedure(b.id).procedure.clone())
            }
            (Some(a), _) => Some(self.memory.procedure(a.id).procedure.clone()),
            (None, Some(b)) => Some(self.memory.transferred_procedure(b.id).procedure.clone()),
            (None, None) => None,
        };
        match chosen {
            Some(pr) => self.perturb_procedure(&pr, self.p.procedure_noise),
            None => self.random_procedure(),
        }
    }

    /// Carries out a procedure: M(subgoal 1) then M(subgoal 2); a subgoal whose space holds
    /// nothing yet is tried with a random primitive.
    fn carry_out(&mut self, p: &Procedure) -> Action {
        let depth = self.p.max_depth.saturating_sub(1);
        let mut parts = Vec::with_capacity(2);
        for (s, g) in p.spaces.iter().zip(&p.subgoals) {
            match inverse(&self.memory, *s, g, self.p.k, depth) {
                Some(plan) => parts.push(plan.action),
                None => parts.push(self.random_action(1)),
            }
        }
        parts[0].concat(&parts[1])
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
        let d_thres = self.p.d_thres;
        let steps: Vec<Outcomes> = episode.completed().iter().map(|s| s.outcomes).collect();
        // Every distinct outcome reached (a space's outcome repeats across steps until it changes),
        // with the competence it had before this episode.
        let mut reached: Vec<(Space, Vec<f64>, f64)> = Vec::new();
        let mut prev = Outcomes::default();
        for o in &steps {
            for (s, out) in o.iter() {
                if prev.get(s) != Some(out) {
                    let c = competence(self.memory.nearest_distance(s, out.as_slice()), d_thres);
                    reached.push((s, out.as_slice().to_vec(), c));
                }
            }
            prev = *o;
        }
        let goal_before = competence(self.memory.nearest_distance(space, goal), d_thres);
        let bounds = self.world.bounds(space);
        let goal_reached = steps
            .iter()
            .filter_map(|o| o.get(space))
            .map(|o| bounds.distance(o.as_slice(), goal))
            .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.min(d))));
        let goal_after = goal_before.max(competence(goal_reached, d_thres));

        self.memory.add_episode(action, &steps);
        // A procedure that reached nothing can never be found again, and one whose action was
        // cancelled would be carried out into the same cancellation: neither is stored.
        if let (Some(p), Some(last)) = (procedure, steps.last()) {
            if !last.is_empty() && steps.len() == action.len() {
                self.memory.add_procedure(p.clone(), action.len(), *last);
            }
        }
        let Some(strategy) = strategy else {
            return;
        };
        let cost = self.strategies[strategy].cost;
        let gn = bounds.normalise(goal);
        self.map.add(
            space,
            &gn[..space.dims()],
            strategy,
            interest(goal_before, goal_after, cost),
        );
        for (s, o, before) in reached {
            if self.world.has_space(s) {
                let on = self.world.bounds(s).normalise(&o);
                self.map
                    .add(s, &on[..s.dims()], strategy, interest(before, 0.0, cost));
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
        let config = AlgorithmConfig::resolve("IM-PB").unwrap();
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
        let config = AlgorithmConfig::resolve("IM-PB").unwrap();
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
