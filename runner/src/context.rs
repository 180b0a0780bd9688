//! What a run is given ([`RunContext`], shared by the runs of an experiment), what it is
//! ([`RunSpec`]), and the rows it accumulates besides its learner ([`RunRows`]): the three things a
//! checkpoint fingerprints or keeps, apart from the loop that runs ([`crate::run`]).

use agents::evaluation::MeanErrors;
use agents::{AlgorithmConfig, Testbench, TestbenchError};
use common::teacher::Teacher;
use common::{DriverFactory, Setup, Space};
use std::sync::Arc;

/// What a run is given, shared by the runs of an experiment.
pub struct RunContext {
    /// The robot driver, when it is not the setup's own (`Setup::driver`): drivers that need
    /// more than the setup, such as a real robot's over the network, come from here.
    pub driver: Option<DriverFactory>,
    pub setup: Setup,
    pub teachers: Vec<Arc<dyn Teacher>>,
    pub testbench: Arc<Testbench>,
}

/// Why a setup's [`RunContext`] could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ContextError {
    #[error(transparent)]
    Teachers(#[from] teachers::BuildError),
    #[error(transparent)]
    Testbench(#[from] TestbenchError),
}

impl RunContext {
    /// A setup's context: its teachers built, the testbench made with them, and the setup's own
    /// driver.
    pub fn of(setup: Setup) -> Result<RunContext, ContextError> {
        let teachers = teachers::build_teachers(&setup)?;
        let testbench = Arc::new(Testbench::build(&setup, &teachers)?);
        Ok(RunContext {
            driver: None,
            setup,
            teachers,
            testbench,
        })
    }
}

/// One run's settings.
#[derive(Debug, Clone)]
pub struct RunSpec {
    pub algorithm: AlgorithmConfig,
    /// The `run` column: the run's number within its algorithm.
    pub run: usize,
    pub iterations: usize,
    pub seed: u64,
    pub evaluate_every: usize,
    /// Iterations evaluated besides every `evaluate_every` (early ones, where a transferred
    /// dataset's advantage shows), increasing.
    pub evaluate_at: Vec<usize>,
    /// Goals per space evaluated in execution mode.
    pub execution_sample: usize,
}

/// One row of choices.csv: the iteration, the goal's space, the strategy whose episode it was
/// (its name shared by all its rows: no copy of it an iteration; written to a checkpoint as a
/// string), and the teacher the learner chose that gave no demonstration ("" when none: see
/// docs/records.md, choices.csv).
pub type ChoiceRow = (usize, Space, std::sync::Arc<str>, String);

/// The rows a run accumulates besides its learner (its evaluations, executions and choices), and
/// the evaluation's own generator: what a checkpoint keeps of the run itself.
pub struct RunRows {
    pub(crate) evaluations: Vec<(usize, MeanErrors)>,
    pub(crate) executions: Vec<(usize, MeanErrors)>,
    pub(crate) choices: Vec<ChoiceRow>,
    /// Evaluating draws from this generator, never the learner's: evaluating changes no run.
    pub(crate) eval_rng: common::Rng,
}

impl RunRows {
    /// No rows yet, for a run of `spec`.
    pub(crate) fn new(spec: &RunSpec) -> RunRows {
        RunRows {
            evaluations: Vec::new(),
            executions: Vec::new(),
            choices: Vec::with_capacity(spec.iterations),
            eval_rng: common::seeded_rng(spec.seed ^ 0x5eed_e7a1),
        }
    }
}
