//! Setup files (configs/setups/*.toml): the robot, the table and the outcome spaces of an
//! experiment. Validated at load; every error names the file and the field.

use crate::config::{self, finite, interval, positive};
use crate::dmp::DmpParams;
use crate::driver::{self, DriverError, RobotDriver, SimulatorParams};
use crate::embodiment::yumi::{BoxShape, CapsuleShape, ParamMap, YumiSpec};
use crate::embodiment::{Embodiment, PlanarArm, YumiArm};
use crate::error::ConfigError;
use crate::outcome::Space;
use crate::robot::RobotModel;
use crate::table::TableConfig;
use crate::teacher::TeacherKind;
use crate::world::World;
use rapier3d::parry::math::Vector;
use rapier3d::parry::shape::Cuboid;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

/// The file format of a setup.
/// Bounds on a setup's sizes, so that a typo cannot make a process allocate without end.
pub const MAX_PLANAR_JOINTS: usize = 1000;
pub const MAX_TESTBENCH_GOALS: usize = 10_000_000;
pub const MAX_TEACHER_DEMOS: usize = 10_000_000;
pub const MAX_DMP_STEPS: usize = 1_000_000;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetupFile {
    /// A short name (recorded in every output; a transfer dataset names the setup it came from).
    pub name: String,
    /// The outcome spaces given to the learner, e.g. ["omega0", "omega1"].
    pub spaces: Vec<String>,
    pub table: TableConfig,
    pub robot: RobotFile,
    /// The teachers available in this setup (paper, section 4.3).
    #[serde(default)]
    pub teachers: Vec<TeacherSpec>,
    /// The evaluation's goals.
    pub testbench: TestbenchSpec,
    /// What runs the learner's actions (default: the simulator, no latency, no noise).
    #[serde(default)]
    pub driver: DriverFile,
}

/// The `[driver]` section: what runs the learner's actions ([`crate::driver`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriverFile {
    /// One of [`driver::KINDS`]: "simulator" (the setup's world).
    #[serde(default = "simulator")]
    pub kind: String,
    /// Simulator: real time each primitive takes, in milliseconds (>= 0).
    #[serde(default)]
    pub latency_ms: f64,
    /// Simulator: standard deviation of the Gaussian noise on each joint's goal angle, radians
    /// (>= 0).
    #[serde(default)]
    pub joint_noise: f64,
}

fn simulator() -> String {
    "simulator".to_string()
}

impl Default for DriverFile {
    fn default() -> Self {
        DriverFile {
            kind: simulator(),
            latency_ms: 0.0,
            joint_noise: 0.0,
        }
    }
}

impl DriverFile {
    /// The simulator's settings (validated at load).
    pub fn simulator_params(&self) -> SimulatorParams {
        SimulatorParams {
            latency: Duration::try_from_secs_f64(self.latency_ms / 1e3).unwrap_or_default(),
            joint_noise: self.joint_noise,
        }
    }
}

/// One teacher of a setup.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeacherSpec {
    pub name: String,
    pub kind: TeacherKind,
    /// The outcome spaces it teaches.
    pub domains: Vec<String>,
    /// Size of its repertoire: required for action teachers; for a procedural teacher, a limited
    /// repertoire (physical setup) instead of its construction rule.
    #[serde(default)]
    pub demos: Option<usize>,
    /// Primitives per demonstrated action (action teachers; default: 1 for omega0, 2 for omega1
    /// and omega2, 4 for omega3 and omega4).
    #[serde(default)]
    pub primitives: Option<usize>,
    /// Seed of the teacher's own construction of its repertoire.
    #[serde(default)]
    pub seed: u64,
    /// For a limited procedural repertoire: the action teacher whose demos' subgoals it reuses.
    #[serde(default)]
    pub from: Option<String>,
}

/// The testbench: goals spread uniformly over the reachable part of each space.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TestbenchSpec {
    /// Number of goals in all, split evenly over the setup's spaces.
    pub goals: usize,
    pub seed: u64,
}

/// The embodiment of a setup.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
#[allow(clippy::large_enum_variant)] // read once per run
pub enum RobotFile {
    Yumi(YumiFile),
    Planar(PlanarFile),
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct YumiFile {
    /// The URDF, relative to the setup file.
    pub urdf: PathBuf,
    pub base_link: String,
    /// The end effector's link (the fingertip, or the bottom of the hand).
    pub tip_link: String,
    /// Start pose, chain order (radians).
    pub start: Vec<f64>,
    /// Lowest goal angle per joint, chain order; the URDF's lower limits when absent.
    #[serde(default)]
    pub goal_low: Option<Vec<f64>>,
    /// Highest goal angle per joint; the URDF's upper limits when absent.
    #[serde(default)]
    pub goal_high: Option<Vec<f64>>,
    /// Forcing weights range over [-weight_max, weight_max].
    pub weight_max: f64,
    #[serde(default)]
    pub dmp: DmpParams,
    /// Capsules between consecutive link origins.
    #[serde(default)]
    pub capsules: Vec<CapsuleFile>,
    /// Boxes attached to links (the hand).
    #[serde(default)]
    pub boxes: Vec<BoxFile>,
    /// The robot's own body, an axis-aligned box in the base frame.
    pub body_box: BodyBox,
    /// Height of the floor (the robot's foot plane) in the base frame.
    pub floor_z: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CapsuleFile {
    /// The capsule runs from this link's origin...
    pub link: String,
    /// ...to this link's origin (default: the next link of the chain).
    #[serde(default)]
    pub to: Option<String>,
    pub radius: f64,
    /// Test against the robot's body too (false for the links mounted on it).
    #[serde(default = "against_body_by_default")]
    pub body: bool,
}

/// Shapes are tested against the robot's body unless a setup says `body = false`.
fn against_body_by_default() -> bool {
    true
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxFile {
    pub link: String,
    /// Centre in the link's frame.
    pub center: [f64; 3],
    pub half_extents: [f64; 3],
    #[serde(default = "against_body_by_default")]
    pub body: bool,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyBox {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanarFile {
    pub joints: usize,
    pub ratio: f64,
    /// Joint angles range over [-angle_max, angle_max] (radians).
    pub angle_max: f64,
    /// Standard deviation of the Gaussian noise on the hand's position.
    pub noise: f64,
}

/// A loaded, validated setup.
#[derive(Debug, Clone)]
pub struct Setup {
    pub file: PathBuf,
    pub name: String,
    pub config: SetupFile,
    world: World,
}

impl Setup {
    /// Loads and validates a setup file, building its world.
    pub fn load(path: &Path) -> Result<Setup, ConfigError> {
        let config: SetupFile = config::load_toml(path)?;
        Setup::from_config(path, config)
    }

    /// Validates a parsed setup; `path` resolves relative paths and names the file in errors.
    pub fn from_config(path: &Path, config: SetupFile) -> Result<Setup, ConfigError> {
        let spaces = parse_spaces(path, &config.spaces)?;
        validate_table(path, &config.table, &spaces)?;
        validate_teachers(path, &config.teachers, &spaces)?;
        validate_driver(path, &config.driver)?;
        if config.testbench.goals > MAX_TESTBENCH_GOALS {
            return Err(ConfigError::invalid(
                path,
                "testbench.goals",
                format!(
                    "{} goals: at most {MAX_TESTBENCH_GOALS}",
                    config.testbench.goals
                ),
            ));
        }
        if config.testbench.goals < spaces.len() {
            return Err(ConfigError::invalid(
                path,
                "testbench.goals",
                "needs at least one goal per space",
            ));
        }
        let embodiment: Arc<dyn Embodiment> = match &config.robot {
            RobotFile::Yumi(y) => Arc::new(build_yumi(path, y, &config.table)?),
            RobotFile::Planar(p) => {
                if p.joints == 0 || p.joints > MAX_PLANAR_JOINTS {
                    return Err(ConfigError::invalid(
                        path,
                        "robot.joints",
                        format!("{} joints: 1 to {MAX_PLANAR_JOINTS}", p.joints),
                    ));
                }
                positive(path, "robot.ratio", p.ratio)?;
                positive(path, "robot.angle_max", p.angle_max)?;
                finite(path, "robot.noise", p.noise)?;
                if p.noise < 0.0 {
                    return Err(ConfigError::invalid(path, "robot.noise", "must be >= 0"));
                }
                Arc::new(PlanarArm::new(
                    p.joints,
                    p.ratio,
                    p.angle_max,
                    p.noise,
                    config.table.clone(),
                ))
            }
        };
        let world = World::new(embodiment, config.table.clone(), spaces);
        Ok(Setup {
            file: path.to_path_buf(),
            name: config.name.clone(),
            config,
            world,
        })
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// The robot driver of the `[driver]` section, on this setup's world (the simulator, without
    /// latency or noise, when the section is absent). A real robot's driver may fail to connect.
    pub fn driver(&self) -> Result<Box<dyn RobotDriver>, DriverError> {
        let d = &self.config.driver;
        driver::from_config(&d.kind, &self.world, d.simulator_params())
    }
}

fn validate_driver(path: &Path, d: &DriverFile) -> Result<(), ConfigError> {
    if !driver::KINDS.contains(&d.kind.as_str()) {
        return Err(ConfigError::invalid(
            path,
            "driver.kind",
            format!(
                "unknown driver `{}` (known: {})",
                d.kind,
                driver::KINDS.join(", ")
            ),
        ));
    }
    for (field, v) in [
        ("driver.latency_ms", d.latency_ms),
        ("driver.joint_noise", d.joint_noise),
    ] {
        finite(path, field, v)?;
        if v < 0.0 {
            return Err(ConfigError::invalid(
                path,
                field,
                format!("{v} must be >= 0"),
            ));
        }
    }
    // An hour per primitive is a typo (and a sleep that long would stall the run for good).
    if d.latency_ms > 3.6e6 {
        return Err(ConfigError::invalid(
            path,
            "driver.latency_ms",
            format!("{} ms per primitive is more than an hour", d.latency_ms),
        ));
    }
    Ok(())
}

fn parse_spaces(path: &Path, names: &[String]) -> Result<Vec<Space>, ConfigError> {
    if names.is_empty() {
        return Err(ConfigError::invalid(
            path,
            "spaces",
            "needs at least one outcome space",
        ));
    }
    let mut spaces = Vec::new();
    for (i, n) in names.iter().enumerate() {
        let s = Space::parse(n).ok_or_else(|| {
            ConfigError::invalid(
                path,
                format!("spaces[{i}]"),
                format!("unknown outcome space `{n}` (omega0..omega5)"),
            )
        })?;
        if spaces.contains(&s) {
            return Err(ConfigError::invalid(
                path,
                format!("spaces[{i}]"),
                format!("`{n}` is listed twice"),
            ));
        }
        spaces.push(s);
    }
    spaces.sort();
    Ok(spaces)
}

fn validate_teachers(
    path: &Path,
    teachers: &[TeacherSpec],
    spaces: &[Space],
) -> Result<(), ConfigError> {
    for (i, t) in teachers.iter().enumerate() {
        let field = |f: &str| format!("teachers[{i}].{f}");
        if teachers[..i].iter().any(|u| u.name == t.name) {
            return Err(ConfigError::invalid(
                path,
                field("name"),
                format!("`{}` is used twice", t.name),
            ));
        }
        if t.domains.is_empty() {
            return Err(ConfigError::invalid(
                path,
                field("domains"),
                "a teacher needs at least one domain",
            ));
        }
        for (k, d) in t.domains.iter().enumerate() {
            let s = Space::parse(d).ok_or_else(|| {
                ConfigError::invalid(
                    path,
                    format!("teachers[{i}].domains[{k}]"),
                    format!("unknown outcome space `{d}`"),
                )
            })?;
            if !spaces.contains(&s) {
                return Err(ConfigError::invalid(
                    path,
                    format!("teachers[{i}].domains[{k}]"),
                    format!("{s} is not among this setup's spaces"),
                ));
            }
        }
        match (t.kind, t.demos) {
            (TeacherKind::Action, None) => {
                return Err(ConfigError::invalid(
                    path,
                    field("demos"),
                    "an action teacher needs a repertoire size",
                ))
            }
            (_, Some(n)) if n == 0 || n > MAX_TEACHER_DEMOS => {
                return Err(ConfigError::invalid(
                    path,
                    field("demos"),
                    format!("{n} demonstrations: 1 to {MAX_TEACHER_DEMOS}"),
                ))
            }
            _ => {}
        }
        if t.primitives == Some(0) {
            return Err(ConfigError::invalid(
                path,
                field("primitives"),
                "must be at least 1",
            ));
        }
        if let Some(from) = &t.from {
            if !teachers
                .iter()
                .any(|u| &u.name == from && u.kind == TeacherKind::Action)
            {
                return Err(ConfigError::invalid(
                    path,
                    field("from"),
                    format!("no action teacher named `{from}`"),
                ));
            }
        }
    }
    Ok(())
}

impl TeacherSpec {
    /// The domains, parsed (validated at load).
    pub fn spaces(&self) -> Vec<Space> {
        self.domains
            .iter()
            .filter_map(|d| Space::parse(d))
            .collect()
    }
}

fn validate_table(path: &Path, t: &TableConfig, spaces: &[Space]) -> Result<(), ConfigError> {
    finite(path, "table.z", t.z)?;
    interval(path, "table.x", t.x)?;
    interval(path, "table.y", t.y)?;
    positive(path, "table.thickness", t.thickness)?;
    positive(path, "table.object_radius", t.object_radius)?;
    match t.objects.len() {
        0 => {
            if let Some(s) = spaces.iter().find(|s| **s != Space::Omega0) {
                return Err(ConfigError::invalid(
                    path,
                    "table.objects",
                    format!("space {s} needs the two objects"),
                ));
            }
        }
        2 => {
            for (i, o) in t.objects.iter().enumerate() {
                finite(path, &format!("table.objects[{i}]"), o[0])?;
                finite(path, &format!("table.objects[{i}]"), o[1])?;
                if !t.contains(*o) {
                    return Err(ConfigError::invalid(
                        path,
                        format!("table.objects[{i}]"),
                        "is not on the table",
                    ));
                }
            }
            let d = (t.objects[0][0] - t.objects[1][0]).hypot(t.objects[0][1] - t.objects[1][1]);
            if d < 2.0 * t.object_radius {
                return Err(ConfigError::invalid(
                    path,
                    "table.objects",
                    "the two disks overlap",
                ));
            }
        }
        n => {
            return Err(ConfigError::invalid(
                path,
                "table.objects",
                format!("{n} objects: the table has none or two (blue, green)"),
            ))
        }
    }
    if t.maintained_sound != spaces.contains(&Space::Omega5) {
        return Err(ConfigError::invalid(
            path,
            "table.maintained_sound",
            "must be true exactly when omega5 is among the spaces",
        ));
    }
    Ok(())
}

fn check_len(path: &Path, field: &str, v: &[f64], n: usize) -> Result<(), ConfigError> {
    if v.len() != n {
        return Err(ConfigError::invalid(
            path,
            field,
            format!("has {} values, the chain has {n} joints", v.len()),
        ));
    }
    for (i, x) in v.iter().enumerate() {
        finite(path, &format!("{field}[{i}]"), *x)?;
    }
    Ok(())
}

fn build_yumi(path: &Path, y: &YumiFile, table: &TableConfig) -> Result<YumiArm, ConfigError> {
    let urdf = config::relative_to(path, &y.urdf);
    let model = RobotModel::load(&urdf)?;
    let chain = model
        .chain(&y.base_link, &y.tip_link)
        .map_err(|e| match e {
            ConfigError::Urdf { file, message } => ConfigError::Urdf {
                file,
                message: format!(
                    "{message} (from {} field `robot.base_link`/`robot.tip_link`)",
                    path.display()
                ),
            },
            other => other,
        })?;
    let dof = chain.dof();
    let limits = chain.limits();
    check_len(path, "robot.start", &y.start, dof)?;
    for (j, (q, l)) in y.start.iter().zip(&limits).enumerate() {
        if *q < l.lower || *q > l.upper {
            return Err(ConfigError::invalid(
                path,
                format!("robot.start[{j}]"),
                format!("{q} is outside the URDF limits [{}, {}]", l.lower, l.upper),
            ));
        }
    }
    let goal_low = y
        .goal_low
        .clone()
        .unwrap_or_else(|| limits.iter().map(|l| l.lower).collect());
    let goal_high = y
        .goal_high
        .clone()
        .unwrap_or_else(|| limits.iter().map(|l| l.upper).collect());
    check_len(path, "robot.goal_low", &goal_low, dof)?;
    check_len(path, "robot.goal_high", &goal_high, dof)?;
    for j in 0..dof {
        let (lo, hi, l) = (goal_low[j], goal_high[j], limits[j]);
        if !(lo < hi) || lo < l.lower - 1e-9 || hi > l.upper + 1e-9 {
            return Err(ConfigError::invalid(
                path,
                format!("robot.goal_low[{j}]/goal_high[{j}]"),
                format!(
                    "[{lo}, {hi}] must be an interval within the URDF limits [{}, {}]",
                    l.lower, l.upper
                ),
            ));
        }
    }
    finite(path, "robot.weight_max", y.weight_max)?;
    if y.weight_max < 0.0 {
        return Err(ConfigError::invalid(
            path,
            "robot.weight_max",
            "must be >= 0",
        ));
    }
    positive(path, "robot.dmp.tau", y.dmp.tau)?;
    positive(path, "robot.dmp.dt", y.dmp.dt)?;
    if y.dmp.tau / y.dmp.dt > MAX_DMP_STEPS as f64 {
        return Err(ConfigError::invalid(
            path,
            "robot.dmp.dt",
            format!("tau / dt is over {MAX_DMP_STEPS} integration steps per primitive"),
        ));
    }
    positive(path, "robot.dmp.k", y.dmp.k)?;
    positive(path, "robot.dmp.alpha", y.dmp.alpha)?;
    if let Some(d) = y.dmp.d {
        positive(path, "robot.dmp.d", d)?;
    }
    let frame = |field: &str, link: &str| -> Result<usize, ConfigError> {
        chain.link_index(link).ok_or_else(|| {
            ConfigError::invalid(
                path,
                field,
                format!(
                    "link `{link}` is not on the chain {} -> {}",
                    y.base_link, y.tip_link
                ),
            )
        })
    };
    let mut capsules = Vec::new();
    for (i, c) in y.capsules.iter().enumerate() {
        let field = format!("robot.capsules[{i}]");
        let from = frame(&format!("{field}.link"), &c.link)?;
        let to = match &c.to {
            Some(l) => frame(&format!("{field}.to"), l)?,
            None if from + 1 < chain.joints().len() => from + 1,
            None => {
                return Err(ConfigError::invalid(
                    path,
                    format!("{field}.to"),
                    "the tip link has no next link: name `to`",
                ))
            }
        };
        positive(path, &format!("{field}.radius"), c.radius)?;
        capsules.push(CapsuleShape {
            name: c.link.clone(),
            from,
            to,
            radius: c.radius as f32,
            against_body: c.body,
        });
    }
    let mut boxes = Vec::new();
    for (i, b) in y.boxes.iter().enumerate() {
        let field = format!("robot.boxes[{i}]");
        let f = frame(&format!("{field}.link"), &b.link)?;
        for k in 0..3 {
            finite(path, &format!("{field}.center"), b.center[k])?;
            positive(path, &format!("{field}.half_extents"), b.half_extents[k])?;
        }
        boxes.push(BoxShape {
            name: format!("{} box", b.link),
            frame: f,
            offset: nalgebra::Vector3::from(b.center),
            cuboid: Cuboid::new(Vector::new(
                b.half_extents[0] as f32,
                b.half_extents[1] as f32,
                b.half_extents[2] as f32,
            )),
            against_body: b.body,
        });
    }
    for k in 0..3 {
        interval(
            path,
            "robot.body_box",
            [y.body_box.min[k], y.body_box.max[k]],
        )?;
    }
    finite(path, "robot.floor_z", y.floor_z)?;
    let arm = YumiArm::new(YumiSpec {
        chain,
        start: y.start.clone(),
        params: ParamMap {
            goal_low,
            goal_high,
            weight_max: y.weight_max,
        },
        dmp: y.dmp,
        capsules,
        boxes,
        body: (y.body_box.min, y.body_box.max),
        floor_z: y.floor_z,
        table: table.clone(),
    });
    if let Some(c) = arm.collision_at(&y.start) {
        return Err(ConfigError::invalid(
            path,
            "robot.start",
            format!(
                "the start pose collides: {} enters the {}",
                c.shape, c.obstacle
            ),
        ));
    }
    Ok(arm)
}
