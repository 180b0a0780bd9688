//! A learner agent of the fleet (`sgim agent`): the same run as `sgim run` (same learner, same
//! outputs in its folder), with its teachers reached through the broker, its procedure records
//! published as it learns, and for SGIM-TL its transferred dataset fetched from the broker before
//! its first iteration.
//!
//! The evaluation's testbench is built from the setup's teachers in this process, exactly as
//! `sgim run` builds it, so that a fleet run and a one-process run are measured on the same goals;
//! the learner itself only ever asks the remote teachers.

use crate::dataset::{self, DatasetPublisher};
use crate::error::FleetError;
use crate::remote_teacher::{RemoteTeacher, RequestStats, Timeouts};
use crate::teacher_server::fleet_name;
use agents::{Learner, ProcedureRecord, Testbench, TestbenchError};
use common::teacher::{Teacher, TeacherInfo, TeacherKind};
use common::wire::LIVE_TRANSFER_TEACHER;
use common::DriverFactory;
use common::Setup;
use runner::checkpoint::{self, CheckpointError};
use runner::record::RecordConfig;
use runner::{outputs, CheckpointConfig, Run, RunContext, RunError, RunSpec};
use serde_json::{json, Value};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;
use thiserror::Error;
use zenoh::Session;

/// Everything an agent is told (the `sgim agent` flags).
#[derive(Debug, Clone)]
pub struct AgentSpec {
    /// The learner's name in the fleet (its dataset's name).
    pub name: String,
    pub setup: PathBuf,
    /// A shipped algorithm's name or an algorithm file.
    pub algorithm: String,
    pub iterations: usize,
    pub seed: u64,
    pub evaluate_every: usize,
    pub execution_sample: usize,
    /// SGIM-TL: the learner whose dataset the broker hands over at start.
    pub transfer_from: Option<String>,
    /// Ask the broker's live-transfer teacher (other learners' datasets) too.
    pub live_transfer: bool,
    /// Its strategy cost (default: the algorithm's procedural-teacher cost).
    pub live_transfer_cost: Option<f64>,
    /// Teachers of the fleet beyond the setup's (a new teacher process, in any language): each
    /// is asked under its fleet name, and its strategy is kept if the algorithm asks teachers of
    /// its kind or names it.
    pub extra_teachers: Vec<TeacherInfo>,
    /// Publish new procedure records every N iterations.
    pub publish_every: usize,
    pub timeouts: Timeouts,
    /// Records per dataset batch fetched at start.
    pub dataset_batch: u32,
    pub record: RecordConfig,
    pub out: PathBuf,
}

#[derive(Debug, Error)]
pub enum AgentError {
    #[error(transparent)]
    Fleet(#[from] FleetError),
    #[error(transparent)]
    Config(#[from] common::ConfigError),
    #[error(transparent)]
    Teachers(#[from] teachers::BuildError),
    #[error(transparent)]
    Testbench(#[from] TestbenchError),
    #[error(transparent)]
    Run(#[from] RunError),
    #[error("the checkpoint is learner {found}'s, not {expected}'s")]
    OtherLearner { found: String, expected: String },
    #[error("algorithm {0} needs a learner to transfer from")]
    TransferSourceMissing(String),
    #[error(
        "algorithm {0} does not use a transferred dataset: it takes no learner to transfer from"
    )]
    TransferSourceUnused(String),
    #[error(
        "an agent's iterations, evaluation interval and publishing interval must be at least 1"
    )]
    ZeroInterval,
    #[error("extra teacher {teacher}: {space} is not a space of setup {setup}")]
    ExtraTeacherSpace {
        teacher: String,
        space: common::Space,
        setup: String,
    },
    #[error("extra teacher {0}: the setup has a teacher of that name")]
    ExtraTeacherName(String),
    #[error("the broker holds no record of learner `{0}`: is it in the fleet, and has it run?")]
    NoDataset(String),
    /// `--resume DIR` and DIR's checkpoint cannot be read (none, truncated, corrupt...).
    #[error(
        "resuming from {} (a run that completes removes its checkpoint)",
        dir.display()
    )]
    Resume {
        dir: PathBuf,
        #[source]
        source: CheckpointError,
    },
}

/// Runs the agent to its last iteration, or until `stop` is set (SIGINT/SIGTERM): the outputs
/// are then complete for the iterations done. Returns summary.json's object.
///
/// Its demonstration requests go on `requests` (a low-latency session of the same fleet,
/// [`crate::session::open_low_latency`], or `session` itself), everything else on `session`.
pub fn run_agent(
    session: &Session,
    requests: &Session,
    spec: &AgentSpec,
    stop: &AtomicBool,
) -> Result<Value, AgentError> {
    run_agent_checkpointed(
        session,
        requests,
        spec,
        None,
        stop,
        &AgentCheckpoints::default(),
    )
}

/// An agent's checkpoints (`sgim agent --checkpoint-every C --resume DIR`).
#[derive(Debug, Clone, Default)]
pub struct AgentCheckpoints {
    /// OUT/checkpoint.bin every `every` iterations and when stopped; 0: never.
    pub every: usize,
    /// And no sooner than this share of the iterations done after the last one
    /// ([`runner::CheckpointConfig::share`]).
    pub share: f64,
    /// Goes on from DIR/checkpoint.bin, refused unless this agent's run (setup, algorithm, seed,
    /// iterations, teachers...) wrote it. Its procedure records are published again from the
    /// first (the broker skips the sequence numbers it holds).
    pub resume: Option<PathBuf>,
}

/// [`run_agent`] with its robot driver given (`None`: the setup's own) and checkpoints, or
/// resumed from one.
pub fn run_agent_checkpointed(
    session: &Session,
    requests: &Session,
    spec: &AgentSpec,
    driver: Option<DriverFactory>,
    stop: &AtomicBool,
    checkpoints: &AgentCheckpoints,
) -> Result<Value, AgentError> {
    let resume = match &checkpoints.resume {
        Some(dir) => Some(
            checkpoint::read(&checkpoint::path_in(dir)).map_err(|source| AgentError::Resume {
                dir: dir.clone(),
                source,
            })?,
        ),
        None => None,
    };
    if let Some(l) = resume.as_ref().and_then(|c| c.arg("learner")) {
        if l != spec.name {
            return Err(AgentError::OtherLearner {
                found: l.to_string(),
                expected: spec.name.clone(),
            });
        }
    }
    common::wire::keys::check_name(&spec.name).map_err(FleetError::from)?;
    let setup = Setup::load(&spec.setup)?;
    let mut algorithm = runner::algorithm_file::resolve(&spec.algorithm)?;
    match (algorithm.transfer, &spec.transfer_from) {
        (true, None) => return Err(AgentError::TransferSourceMissing(algorithm.name)),
        (false, Some(_)) => return Err(AgentError::TransferSourceUnused(algorithm.name)),
        _ => {}
    }
    if spec.iterations == 0 || spec.evaluate_every == 0 || spec.publish_every == 0 {
        return Err(AgentError::ZeroInterval);
    }
    let world = setup.world().clone();

    // The evaluation's fixture, as `sgim run` builds it.
    let local = teachers::build_teachers(&setup)?;
    let testbench = Arc::new(Testbench::build(&setup, &local)?);

    let stats = Arc::new(RequestStats::default());
    let remote = |info: TeacherInfo, fleet_name: String| -> Arc<dyn Teacher> {
        Arc::new(RemoteTeacher::new(
            info,
            fleet_name,
            session.clone(),
            requests.clone(),
            &spec.name,
            &world,
            spec.timeouts,
            stats.clone(),
        ))
    };
    // The setup's teachers, as the learner knows them: asked by name through the broker.
    let mut remote_teachers: Vec<Arc<dyn Teacher>> = local
        .iter()
        .map(|t| remote(t.info().clone(), fleet_name(&setup.name, &t.info().name)))
        .collect();
    for t in &spec.extra_teachers {
        common::wire::keys::check_name(&t.name).map_err(FleetError::from)?;
        if let Some(s) = t.domains.iter().find(|s| !world.has_space(**s)) {
            return Err(AgentError::ExtraTeacherSpace {
                teacher: t.name.clone(),
                space: *s,
                setup: setup.name.clone(),
            });
        }
        if remote_teachers.iter().any(|r| r.info().name == t.name) {
            return Err(AgentError::ExtraTeacherName(t.name.clone()));
        }
        remote_teachers.push(remote(t.clone(), t.name.clone()));
    }
    if spec.live_transfer {
        remote_teachers.push(remote(
            TeacherInfo {
                name: LIVE_TRANSFER_TEACHER.into(),
                kind: TeacherKind::Procedure,
                domains: world.spaces().to_vec(),
            },
            LIVE_TRANSFER_TEACHER.into(),
        ));
        if let Some(c) = spec.live_transfer_cost {
            algorithm
                .teacher_costs
                .insert(LIVE_TRANSFER_TEACHER.into(), c);
        }
        algorithm.validate(&spec.setup)?;
    }

    let fetch_start = Instant::now();
    let transfer = match &spec.transfer_from {
        Some(from) => {
            let msgs = dataset::fetch(session, from, spec.dataset_batch, spec.timeouts.dataset)?;
            if msgs.is_empty() {
                return Err(AgentError::NoDataset(from.clone()));
            }
            Some(to_transfer(from, &msgs, &world)?)
        }
        None => None,
    };
    let fetch_seconds = fetch_start.elapsed().as_secs_f64();

    let ctx = RunContext {
        driver,
        setup,
        teachers: remote_teachers,
        testbench,
    };
    let run_spec = RunSpec {
        algorithm,
        run: 0,
        iterations: spec.iterations,
        seed: spec.seed,
        evaluate_every: spec.evaluate_every,
        evaluate_at: Vec::new(),
        execution_sample: spec.execution_sample,
    };
    // The run's identity: what a resumed run keeps and another run does not share.
    let run_id = format!(
        "learner {} setup {} algorithm {} seed {} iterations {}",
        spec.name, ctx.setup.name, run_spec.algorithm.name, spec.seed, spec.iterations
    );
    let mut publisher = DatasetPublisher::new(session, &spec.name, &ctx.setup.name, &run_id)?;
    let mut publish_error: Option<FleetError> = None;
    let n = spec.iterations;
    let mut hook = |learner: &Learner, it: usize| {
        if it.is_multiple_of(spec.publish_every) || it == n {
            match publisher.publish(learner.memory().procedures()) {
                Ok(_) => {}
                // The broker keeps another run's records under this name: learning on would
                // store nothing. The run stops (its files are written) and the agent fails.
                Err(e @ FleetError::DatasetRefused { .. }) => {
                    tracing::error!("{e}");
                    publish_error = Some(e);
                    return false;
                }
                Err(e) => {
                    // Kept going: the records stay in memory and go with the next batch.
                    tracing::warn!("{e}");
                    publish_error = Some(e);
                }
            }
        }
        if it.is_multiple_of(1000) {
            tracing::info!("{}: iteration {it}", spec.name);
        }
        !stop.load(Ordering::Relaxed)
    };
    let checkpoint_config = (checkpoints.every > 0).then(|| CheckpointConfig {
        dir: spec.out.clone(),
        every: checkpoints.every,
        share: checkpoints.share,
        args: vec![("learner".into(), spec.name.clone())],
    });
    let done = Run::new(&ctx, &run_spec)
        .transfer(transfer.as_deref())
        .record(&spec.record)
        .hook(&mut hook)
        .checkpoints(checkpoint_config.as_ref())
        .resume(resume)
        .into_folder(&spec.out)
        .execute()?;
    let (out, mut summary) = (done.output, done.summary);
    // The last records, and the broker's acknowledgement of all of them (bounded: a broker that
    // is gone leaves them unacknowledged, which the summary says).
    let acked = match publisher.finish(&out.procedures, spec.timeouts.dataset) {
        Ok(acked) => acked,
        Err(e @ FleetError::DatasetRefused { .. }) => {
            summary["fleet"] = json!({
                "learner": spec.name,
                "run": run_id,
                "refused": e.to_string(),
                "stopped_early": out.iterations < spec.iterations,
            });
            outputs::write_summary(&spec.out, &summary)?;
            return Err(e.into());
        }
        Err(e) => return Err(e.into()),
    };
    summary["fleet"] = json!({
        "learner": spec.name,
        "run": run_id,
        "published_records": publisher.sent(),
        "acknowledged_records": acked,
        "resends": publisher.resends(),
        "transfer_from": spec.transfer_from,
        "transfer_fetch_seconds": fetch_seconds,
        "live_transfer": spec.live_transfer,
        "requests": stats.snapshot(),
        "stopped_early": out.iterations < spec.iterations,
        "last_publish_error": publish_error.map(|e| e.to_string()),
    });
    outputs::write_summary(&spec.out, &summary)?;
    Ok(summary)
}

/// Records for a learner in `world`: every space they name must be one of its spaces.
pub fn to_transfer(
    learner: &str,
    records: &[common::wire::ProcedureRecordMsg],
    world: &common::World,
) -> Result<Vec<ProcedureRecord>, FleetError> {
    records
        .iter()
        .map(|r| {
            let lacking = r
                .spaces
                .iter()
                .chain(r.outcomes.iter().map(|(s, _)| s))
                .find(|s| !world.has_space(**s));
            if let Some(s) = lacking {
                return Err(FleetError::Wire(common::wire::WireError::Invalid(format!(
                    "dataset {learner}: record {} is in {s}, which this setup does not have",
                    r.seq
                ))));
            }
            let (procedure, len, outcomes) = r.parts();
            Ok(ProcedureRecord {
                procedure,
                len,
                outcomes,
            })
        })
        .collect()
}
