//! The algorithms of the paper as configurations of one learner (never separate code paths):
//! which strategies it has, which teachers it may ask, how it chooses goals and strategies, and the
//! learner's parameters (docs/design.md#the-learner).
//!
//! The shipped algorithms are configs/algorithms/*.toml, compiled into the binary so that
//! `--algorithm SGIM-PB` works from any folder; a path to a TOML file of the same form works too.

use crate::regression::Lwlr;
use common::config;
use common::teacher::TeacherKind;
use common::ConfigError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The autonomous strategies of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Autonomous {
    /// Goal-directed action optimisation.
    Action,
    /// Goal-directed procedure optimisation.
    Procedure,
}

/// How the learner picks its goal and strategy each episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ChoiceMode {
    /// Roulette wheel on the interest map (SAGG-RIAC regions).
    Interest,
    /// Uniformly: a random space, a random goal, a random strategy.
    Random,
}

/// Where a learner may ask its teachers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TeacherOffer {
    /// In every outcome space: the learner does not know the teachers' domains and learns from
    /// its interest map which teacher pays for which space (paper, sections 2.4 and 5.4); a
    /// teacher asked outside its domain refuses (docs/learner.md, "Teachers outside their
    /// domain").
    #[default]
    EverySpace,
    /// Each teacher only in its own domain (the learner is told the domains; before issue 15).
    OwnDomain,
}

/// Strategy costs K(sigma).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Costs {
    pub autonomous: f64,
    pub procedure_teacher: f64,
    pub action_teacher: f64,
}

impl Default for Costs {
    fn default() -> Self {
        Costs {
            autonomous: 1.0,
            procedure_teacher: 5.0,
            action_teacher: 10.0,
        }
    }
}

/// The learner's parameters; their defaults and why: docs/design.md#learner-parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearnerParams {
    /// Neighbours of a local regression (M itself searches the whole memory).
    pub k: usize,
    /// perf = d * gamma^n.
    pub gamma: f64,
    /// Depth bound of the inverse model's recursion through procedures.
    pub max_depth: usize,
    /// Random actions have 1..=random_length_max primitives.
    pub random_length_max: usize,
    /// p_random = clamp(d_nn / p_random_distance, p_random_min, 1).
    pub p_random_min: f64,
    pub p_random_distance: f64,
    /// Standard deviation of the noise on action parameters (normalised units) in local exploration.
    pub action_noise: f64,
    /// Standard deviation of the noise on subgoals (normalised units) in local procedure exploration.
    pub procedure_noise: f64,
    /// Noise around a teacher's demonstration (actions, normalised parameters).
    pub mimic_action_noise: f64,
    /// Noise around a teacher's demonstrated subgoals (normalised units).
    pub mimic_procedure_noise: f64,
    /// Local regression ([`crate::regression`]) on the k nearest neighbours instead of the best
    /// record alone, before the noise.
    pub regression: bool,
    /// Width of the regression's Gaussian weights on outcomes (normalised units).
    pub regression_sigma: f64,
    /// Width of its weights on what produced them: the RMS distance of a neighbour's parameters
    /// (or normalised subgoals) from those of M's best record.
    pub regression_sigma_output: f64,
    /// Ridge on the regression's slopes, relative to its total weight.
    pub regression_ridge: f64,
    /// Interest also for every outcome the episode reached, not only for its goal (the paper's
    /// hindsight, 3.3.2); false for comparison.
    pub hindsight: bool,
    /// Competence cap.
    pub d_thres: f64,
    pub costs: Costs,
    /// Interest of (region, strategy) = mean of its last `window` values.
    pub window: usize,
    /// A region holding more than `split` points splits.
    pub split: usize,
    /// Probability of a uniform (region, strategy) choice instead of the roulette wheel.
    pub uniform: f64,
}

impl Default for LearnerParams {
    fn default() -> Self {
        LearnerParams {
            k: 5,
            gamma: 1.2,
            max_depth: 4,
            random_length_max: 5,
            p_random_min: 0.05,
            p_random_distance: 0.1,
            action_noise: 0.03,
            procedure_noise: 0.03,
            mimic_action_noise: 0.02,
            mimic_procedure_noise: 0.02,
            regression: true,
            regression_sigma: 0.1,
            regression_sigma_output: 0.1,
            regression_ridge: 1e-3,
            hindsight: true,
            d_thres: 5.0,
            costs: Costs::default(),
            window: 20,
            split: 100,
            uniform: 0.1,
        }
    }
}

impl LearnerParams {
    /// The local regression these parameters set.
    pub fn lwlr(&self) -> Lwlr {
        Lwlr {
            sigma: self.regression_sigma,
            sigma_output: self.regression_sigma_output,
            ridge: self.regression_ridge,
        }
    }
}

/// One algorithm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlgorithmConfig {
    pub name: String,
    #[serde(default)]
    pub autonomous: Vec<Autonomous>,
    /// Teachers it may ask, by kind...
    #[serde(default)]
    pub teacher_kinds: Vec<TeacherKind>,
    /// ...and by name (a name absent from the setup is an error).
    #[serde(default)]
    pub teacher_names: Vec<String>,
    pub choice: ChoiceMode,
    /// SGIM-TL: a transferred procedure dataset is required at start.
    #[serde(default)]
    pub transfer: bool,
    /// The Teachers baseline: the memory holds every action teacher's demonstrations, and the
    /// learner does not learn.
    #[serde(default)]
    pub preload_action_teachers: bool,
    /// A cost per teacher name, instead of its kind's (the fleet's live-transfer teacher has its
    /// own).
    #[serde(default)]
    pub teacher_costs: std::collections::BTreeMap<String, f64>,
    /// Where its mimicry strategies are offered (every space by default).
    #[serde(default)]
    pub teacher_offer: TeacherOffer,
    #[serde(default)]
    pub params: LearnerParams,
}

/// The shipped algorithms: (name, file text).
pub const SHIPPED: &[(&str, &str)] = &[
    (
        "RandomAction",
        include_str!("../../configs/algorithms/random-action.toml"),
    ),
    ("IM-PB", include_str!("../../configs/algorithms/im-pb.toml")),
    (
        "SGIM-ACTS",
        include_str!("../../configs/algorithms/sgim-acts.toml"),
    ),
    (
        "SGIM-PB",
        include_str!("../../configs/algorithms/sgim-pb.toml"),
    ),
    (
        "Teachers",
        include_str!("../../configs/algorithms/teachers.toml"),
    ),
    (
        "SGIM-TL",
        include_str!("../../configs/algorithms/sgim-tl.toml"),
    ),
    (
        "GoalBabbling",
        include_str!("../../configs/algorithms/goal-babbling.toml"),
    ),
];

impl AlgorithmConfig {
    /// A shipped algorithm by name (case-insensitive). Reading an algorithm file is the
    /// caller's (`runner::algorithm_file`): this crate does no I/O.
    pub fn shipped(name: &str) -> Result<AlgorithmConfig, ConfigError> {
        match SHIPPED.iter().find(|(n, _)| n.eq_ignore_ascii_case(name)) {
            Some((n, text)) => AlgorithmConfig::from_toml(
                &PathBuf::from(format!("configs/algorithms/{n} (built in)")),
                text,
            ),
            None => {
                let known: Vec<&str> = SHIPPED.iter().map(|(n, _)| *n).collect();
                Err(ConfigError::invalid(
                    name,
                    "algorithm",
                    format!(
                        "unknown algorithm `{name}`: one of {} or a .toml file",
                        known.join(", ")
                    ),
                ))
            }
        }
    }

    /// An algorithm file's text, parsed and validated (`file` names it in errors).
    pub fn from_toml(file: &Path, text: &str) -> Result<AlgorithmConfig, ConfigError> {
        let a: AlgorithmConfig = config::parse_toml(file, text)?;
        a.validate(file)?;
        Ok(a)
    }

    pub fn validate(&self, file: &Path) -> Result<(), ConfigError> {
        let p = &self.params;
        let pos = |f: &str, v: f64| config::positive(file, &format!("params.{f}"), v);
        pos("gamma", p.gamma)?;
        pos("p_random_distance", p.p_random_distance)?;
        pos("d_thres", p.d_thres)?;
        pos("regression_sigma", p.regression_sigma)?;
        pos("regression_sigma_output", p.regression_sigma_output)?;
        pos("costs.autonomous", p.costs.autonomous)?;
        pos("costs.procedure_teacher", p.costs.procedure_teacher)?;
        pos("costs.action_teacher", p.costs.action_teacher)?;
        for (name, c) in &self.teacher_costs {
            config::positive(file, &format!("teacher_costs.{name}"), *c)?;
        }
        for (f, v) in [
            ("action_noise", p.action_noise),
            ("procedure_noise", p.procedure_noise),
            ("mimic_action_noise", p.mimic_action_noise),
            ("mimic_procedure_noise", p.mimic_procedure_noise),
            ("regression_ridge", p.regression_ridge),
        ] {
            config::finite(file, &format!("params.{f}"), v)?;
            if v < 0.0 {
                return Err(ConfigError::invalid(
                    file,
                    format!("params.{f}"),
                    "must be >= 0",
                ));
            }
        }
        for (f, v) in [("p_random_min", p.p_random_min), ("uniform", p.uniform)] {
            config::finite(file, &format!("params.{f}"), v)?;
            if !(0.0..=1.0).contains(&v) {
                return Err(ConfigError::invalid(
                    file,
                    format!("params.{f}"),
                    "must be within [0, 1]",
                ));
            }
        }
        for (f, v) in [
            ("k", p.k),
            ("random_length_max", p.random_length_max),
            ("window", p.window),
            ("split", p.split),
        ] {
            if v == 0 {
                return Err(ConfigError::invalid(
                    file,
                    format!("params.{f}"),
                    "must be at least 1",
                ));
            }
        }
        let has_teachers = !self.teacher_kinds.is_empty() || !self.teacher_names.is_empty();
        if self.autonomous.is_empty() && !has_teachers && !self.preload_action_teachers {
            return Err(ConfigError::invalid(
                file,
                "autonomous",
                "an algorithm needs at least one strategy",
            ));
        }
        if self.preload_action_teachers && (!self.autonomous.is_empty() || has_teachers) {
            return Err(ConfigError::invalid(
                file,
                "preload_action_teachers",
                "the Teachers baseline does not learn: it takes no strategies",
            ));
        }
        if self.transfer && !self.autonomous.contains(&Autonomous::Procedure) {
            return Err(ConfigError::invalid(
                file,
                "transfer",
                "a transferred procedure dataset serves procedure exploration: add \"procedure\" to autonomous",
            ));
        }
        Ok(())
    }
}
