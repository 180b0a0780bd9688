//! Action teachers (paper, section 4.3): experts of some outcome spaces that demonstrate whole
//! actions, from a small repertoire built by the teacher itself.
//!
//! A repertoire is built deterministically from the teacher's seed:
//! 1. A pool of feasible plans, each a sequence of table points to touch: Omega0, one touch;
//!    Omega1 (Omega2), the blue (green) object's start, then its target; Omega3 and Omega4, blue's
//!    start and target, then green's. Targets are reachable (the [`ReachMap`]) and follow the
//!    table's rules with a margin (placed disks keep 2R + 1 cm apart), checked by running the
//!    table's own state machine over the plan, which also gives the outcomes each plan aims at.
//! 2. Plans are taken in farthest-point order of those outcomes, normalised, over all the
//!    teacher's domains at once (one four-primitive action gives an Omega3 and an Omega4 outcome:
//!    ActionTeacher34 spreads both).
//! 3. Each touch is made by one primitive ([`TouchPlanner`]) from where the previous one left the
//!    arm; the whole action is then executed again from the reset state with `World::execute`,
//!    and the demo records the outcomes it really reaches. Plans that miss a touch, or whose
//!    execution the table cancels, are dropped and the next plan is tried.
//!
//! `demonstrate(space, goal)` answers with the demo whose outcome in `space` is nearest to the
//! goal (normalised distance).

use crate::error::BuildError;
use crate::ik::ReachMap;
use crate::placement::Placements;
use crate::primitive::TouchPlanner;
use crate::spread::{self, Spreader};
use common::outcome::Bounds;
use common::setup::TeacherSpec;
use common::table::TableState;
use common::teacher::{check_request, Demo, Teacher, TeacherInfo, TeacherKind};
use common::{Action, Outcomes, Rng, Space, World};
use rand::seq::SliceRandom;
use rand::Rng as _;

/// Extra distance (m) between the disks beyond 2R in the targets: a touch a few millimetres off
/// must not block the table.
pub const TARGET_MARGIN: f64 = 0.01;

/// A touch that misses its target by more than this (m) fails the plan (the plan is dropped).
pub const TOUCH_TOLERANCE: f64 = 0.01;

/// Plans in the pool, per demonstration wanted (at least `MIN_POOL`).
const POOL_PER_DEMO: usize = 40;
const MIN_POOL: usize = 1000;

/// Plans tried per region (the most central first) before leaving it to the fallback.
const TRIES_PER_REGION: usize = 4;

/// Plans tried by the fallback, per demonstration still missing, before the teacher gives up.
const TRIES_PER_DEMO: usize = 8;

/// What the teacher's actions do: the shape of their plans.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Task {
    /// Touch a point (Omega0).
    Touch,
    /// Move object i (0 blue, 1 green) to a target (Omega1, Omega2).
    Move(usize),
    /// Move blue, then green (Omega3, Omega4, or Omega1 and Omega2 together).
    MoveBoth,
}

impl Task {
    /// The task of a set of domains: the least that reaches an outcome in each.
    pub fn for_domains(domains: &[Space]) -> Option<Task> {
        let has = |s| domains.contains(&s);
        if has(Space::Omega5) {
            return None;
        }
        Some(
            if has(Space::Omega3)
                || has(Space::Omega4)
                || (has(Space::Omega1) && has(Space::Omega2))
            {
                Task::MoveBoth
            } else if has(Space::Omega1) {
                Task::Move(0)
            } else if has(Space::Omega2) {
                Task::Move(1)
            } else {
                Task::Touch
            },
        )
    }

    /// Primitives its plans need: one per touch.
    pub fn primitives(self) -> usize {
        match self {
            Task::Touch => 1,
            Task::Move(_) => 2,
            Task::MoveBoth => 4,
        }
    }
}

/// One demonstration of an action teacher, with what it aimed at and what it reached.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionDemo {
    pub action: Action,
    /// The table point each primitive aims at.
    pub targets: Vec<[f64; 2]>,
    /// Where each primitive really touches (from the world's execution).
    pub touches: Vec<[f64; 2]>,
    /// What the episode had reached after each primitive.
    pub steps: Vec<Outcomes>,
    /// What the whole action reaches.
    pub outcomes: Outcomes,
    /// What touching exactly the targets would reach.
    pub planned: Outcomes,
}

impl ActionDemo {
    /// Distance (m) from each touch to its target.
    pub fn touch_errors(&self) -> impl Iterator<Item = f64> + '_ {
        self.targets
            .iter()
            .zip(&self.touches)
            .map(|(t, p)| (t[0] - p[0]).hypot(t[1] - p[1]))
    }
}

/// How close a teacher's demos get to their targets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Accuracy {
    /// Mean and largest distance (m) from a touch to its target, over every primitive.
    pub touch_mean: f64,
    pub touch_max: f64,
    /// Mean and largest normalised distance from a demo's outcome to the one it aimed at, over
    /// every demo and domain.
    pub outcome_mean: f64,
    pub outcome_max: f64,
}

/// What building teachers of one world shares, computed once: the reach map, the touch planner
/// (the goal grid of its IK), and the targets map.
#[derive(Debug, Clone)]
pub struct Workspace<'w> {
    world: &'w World,
    reach: ReachMap,
    /// The reachable points where the planner can also aim (an IK goal within the setup's goal
    /// ranges): where teachers put their targets and subgoals.
    targets: ReachMap,
    planner: Option<TouchPlanner<'w>>,
}

/// Spacing (m) of the reach map the teachers use.
pub const REACH_STEP: f64 = 0.02;

impl<'w> Workspace<'w> {
    pub fn new(world: &'w World) -> Workspace<'w> {
        let reach = ReachMap::new(world, REACH_STEP);
        let planner = world.embodiment().as_yumi().map(TouchPlanner::new);
        let targets = match &planner {
            Some(p) => reach.restricted(|node| p.can_aim(node)),
            None => reach.clone(),
        };
        Workspace {
            world,
            reach,
            targets,
            planner,
        }
    }

    pub fn world(&self) -> &'w World {
        self.world
    }

    /// The reachable part of the table (hand vertical, no collision).
    pub fn reach(&self) -> &ReachMap {
        &self.reach
    }

    /// Where teachers put targets: reachable, and aimable within the goal ranges.
    pub fn targets(&self) -> &ReachMap {
        &self.targets
    }
}

/// A deterministic seed per teacher: the spec's seed mixed with the teacher's name (FNV-1a), so
/// that teachers left at the default seed still draw different targets.
pub fn teacher_seed(spec: &TeacherSpec) -> u64 {
    common::fingerprint::fnv1a(spec.name.as_bytes()) ^ spec.seed
}

/// Parses a spec's domains, naming the teacher on error.
pub(crate) fn parse_domains(spec: &TeacherSpec) -> Result<Vec<Space>, BuildError> {
    spec.domains
        .iter()
        .map(|d| {
            Space::parse(d).ok_or_else(|| BuildError::UnknownDomain {
                teacher: spec.name.clone(),
                name: d.clone(),
            })
        })
        .collect()
}

/// A spec checked for an action teacher: what every build does first, and what
/// [`crate::build_all`] checks for every teacher before the expensive work.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionSpec {
    pub domains: Vec<Space>,
    pub task: Task,
    /// Demos wanted.
    pub wanted: usize,
    /// Primitives per action.
    pub primitives: usize,
}

impl ActionSpec {
    pub fn check(world: &World, spec: &TeacherSpec) -> Result<ActionSpec, BuildError> {
        let name = &spec.name;
        let domains = parse_domains(spec)?;
        let task = Task::for_domains(&domains).ok_or_else(|| BuildError::UnsupportedDomain {
            teacher: name.clone(),
            kind: "action",
            space: Space::Omega5,
        })?;
        let wanted = spec.demos.ok_or_else(|| BuildError::MissingDemos {
            teacher: name.clone(),
        })?;
        if world.embodiment().as_yumi().is_none() {
            return Err(BuildError::NeedsYumi {
                teacher: name.clone(),
            });
        }
        if task != Task::Touch && world.table().objects.len() != 2 {
            let space = domains
                .iter()
                .copied()
                .find(|s| *s != Space::Omega0)
                .unwrap_or(Space::Omega1);
            return Err(BuildError::NoObjects {
                teacher: name.clone(),
                space,
            });
        }
        let primitives = spec.primitives.unwrap_or(task.primitives());
        if primitives < task.primitives() {
            let space = *domains.iter().max().unwrap_or(&Space::Omega0);
            return Err(BuildError::TooFewPrimitives {
                teacher: name.clone(),
                space,
                primitives,
                needed: task.primitives(),
            });
        }
        Ok(ActionSpec {
            domains,
            task,
            wanted,
            primitives,
        })
    }
}

/// A plan: the points to touch, which of them must pick an object (a looser tolerance: within
/// R/2 of the centre picks it), and the outcomes it aims at.
#[derive(Debug, Clone)]
struct Plan {
    targets: Vec<[f64; 2]>,
    picks: Vec<bool>,
    planned: Outcomes,
}

/// An action teacher with its repertoire.
#[derive(Debug, Clone)]
pub struct ActionTeacher {
    info: TeacherInfo,
    demos: Vec<ActionDemo>,
    bounds: Vec<(Space, Bounds)>,
    tried: usize,
}

impl ActionTeacher {
    /// Builds the teacher of `spec` for `world` (computing its own reach map and planner: use
    /// [`ActionTeacher::build_in`] to share them between teachers).
    pub fn build(world: &World, spec: &TeacherSpec) -> Result<ActionTeacher, BuildError> {
        ActionTeacher::build_in(&Workspace::new(world), spec)
    }

    /// Builds the teacher of `spec` with a shared workspace.
    pub fn build_in(ws: &Workspace<'_>, spec: &TeacherSpec) -> Result<ActionTeacher, BuildError> {
        let world = ws.world;
        let ActionSpec {
            domains,
            task,
            wanted,
            primitives,
        } = ActionSpec::check(world, spec)?;
        let name = spec.name.clone();
        let planner = ws.planner.clone().ok_or_else(|| BuildError::NeedsYumi {
            teacher: name.clone(),
        })?;
        let seed = teacher_seed(spec);
        let mut rng = common::seeded_rng(seed);
        let placements = Placements::new(world.table(), ws.targets.clone(), TARGET_MARGIN);
        let bounds: Vec<(Space, Bounds)> = domains.iter().map(|s| (*s, world.bounds(*s))).collect();
        let pool_size = (POOL_PER_DEMO * wanted).max(MIN_POOL);
        let mut pool = plan_pool(&placements, task, primitives, &domains, pool_size, &mut rng);
        pool.shuffle(&mut rng);
        let pool_features: Vec<Vec<f64>> =
            pool.iter().map(|p| features(&p.planned, &bounds)).collect();
        let regions = spread::clusters(&pool_features, wanted, &mut rng);
        let mut spreader = Spreader::new(pool_features);
        let mut builder = DemoBuilder {
            teacher: &name,
            world,
            planner,
            domains: &domains,
        };
        let mut demos = Vec::with_capacity(wanted);
        let mut tried = 0;
        let mut attempt = |i: usize, spreader: &mut Spreader, tried: &mut usize| {
            *tried += 1;
            spreader.mark_used(i);
            let mut demo_rng = common::seeded_rng(
                seed.wrapping_add((i as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15)),
            );
            builder.build(&pool[i], &mut demo_rng)
        };
        // One demo per region: its most central plan that works.
        for members in &regions {
            for &i in members.iter().take(TRIES_PER_REGION) {
                if let Some(demo) = attempt(i, &mut spreader, &mut tried)? {
                    spreader.cover(&features(&demo.outcomes, &bounds));
                    demos.push(demo);
                    break;
                }
            }
        }
        // Regions where nothing worked: the plans farthest from every demo, until enough.
        let max_tries = tried + TRIES_PER_DEMO * (wanted - demos.len().min(wanted)) + 10;
        while demos.len() < wanted && tried < max_tries {
            let Some(i) = spreader.take_farthest() else {
                break;
            };
            if let Some(demo) = attempt(i, &mut spreader, &mut tried)? {
                spreader.cover(&features(&demo.outcomes, &bounds));
                demos.push(demo);
            }
        }
        if demos.len() < wanted {
            return Err(BuildError::NotEnoughDemos {
                teacher: name,
                built: demos.len(),
                wanted,
                tried,
            });
        }
        Ok(ActionTeacher {
            info: TeacherInfo {
                name,
                kind: TeacherKind::Action,
                domains,
            },
            demos,
            bounds,
            tried,
        })
    }

    pub fn demos(&self) -> &[ActionDemo] {
        &self.demos
    }

    /// Plans tried to build the repertoire (the demos plus the plans dropped).
    pub fn tried(&self) -> usize {
        self.tried
    }

    /// How close the demos get to their targets.
    pub fn accuracy(&self) -> Accuracy {
        let touches: Vec<f64> = self.demos.iter().flat_map(|d| d.touch_errors()).collect();
        let mut outcomes = Vec::new();
        for d in &self.demos {
            for (s, b) in &self.bounds {
                if let (Some(o), Some(p)) = (d.outcomes.get(*s), d.planned.get(*s)) {
                    outcomes.push(b.distance(o.as_slice(), p.as_slice()));
                }
            }
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        Accuracy {
            touch_mean: mean(&touches),
            touch_max: max(&touches),
            outcome_mean: mean(&outcomes),
            outcome_max: max(&outcomes),
        }
    }

    fn bounds_of(&self, space: Space) -> Option<&Bounds> {
        self.bounds
            .iter()
            .find(|(s, _)| *s == space)
            .map(|(_, b)| b)
    }
}

/// Normalised outcomes of the teacher's domains, concatenated: where farthest-point sampling
/// measures how spread the plans are.
fn features(o: &Outcomes, bounds: &[(Space, Bounds)]) -> Vec<f64> {
    let mut f = Vec::new();
    for (s, b) in bounds {
        if let Some(v) = o.get(*s) {
            f.extend_from_slice(&b.normalise(v.as_slice())[..s.dims()]);
        } else {
            f.extend(std::iter::repeat_n(f64::NAN, s.dims()));
        }
    }
    f
}

/// Feasible plans for a task: random reachable targets, the table's rules checked by running
/// its state machine over them. Extra primitives (a `primitives` above the task's own) are
/// touches of free places before the task, away from both objects.
fn plan_pool(
    placements: &Placements,
    task: Task,
    primitives: usize,
    domains: &[Space],
    size: usize,
    rng: &mut Rng,
) -> Vec<Plan> {
    let nodes = placements.reach().points();
    if nodes.is_empty() {
        return Vec::new();
    }
    let table = placements.table();
    let random_point =
        |rng: &mut Rng| placements.jitter(nodes[rng.random_range(0..nodes.len())], rng);
    let starts = table.objects.clone();
    let free_from = |p: [f64; 2]| {
        starts
            .iter()
            .all(|o| (p[0] - o[0]).hypot(p[1] - o[1]) >= table.object_radius + TARGET_MARGIN)
    };
    let mut pool = Vec::with_capacity(size);
    let mut tries = 0;
    while pool.len() < size && tries < 50 * size {
        tries += 1;
        let mut targets = Vec::with_capacity(primitives);
        let mut picks = Vec::with_capacity(primitives);
        let mut ok = true;
        for _ in task.primitives()..primitives {
            let p = random_point(rng);
            ok &= free_from(p);
            targets.push(p);
            picks.push(false);
        }
        match task {
            Task::Touch => {
                targets.push(random_point(rng));
                picks.push(false);
            }
            Task::Move(i) => {
                let p = random_point(rng);
                ok &= placements.point_feasible(p, &[starts[1 - i]]);
                targets.extend([starts[i], p]);
                picks.extend([true, false]);
            }
            Task::MoveBoth => {
                let b = random_point(rng);
                let g = random_point(rng);
                ok &= placements.pair_feasible(b, g);
                targets.extend([starts[0], b, starts[1], g]);
                picks.extend([true, false, true, false]);
            }
        }
        if !ok {
            continue;
        }
        let mut state = TableState::new(table);
        if targets.iter().any(|t| state.touch(table, *t).is_err()) {
            continue;
        }
        let planned = state.outcomes();
        if domains.iter().all(|s| planned.get(*s).is_some()) {
            pool.push(Plan {
                targets,
                picks,
                planned,
            });
        }
    }
    pool
}

/// Turns plans into checked demonstrations.
struct DemoBuilder<'a, 'w> {
    teacher: &'a str,
    world: &'w World,
    planner: TouchPlanner<'w>,
    domains: &'a [Space],
}

impl DemoBuilder<'_, '_> {
    /// The demo of a plan, or `None` when a touch misses or the world cancels the action.
    fn build(&mut self, plan: &Plan, rng: &mut Rng) -> Result<Option<ActionDemo>, BuildError> {
        let pick_tolerance = self.world.table().object_radius / 2.0;
        let mut state = common::embodiment::Embodiment::start_state(self.planner.arm());
        let mut params = Vec::new();
        for (t, pick) in plan.targets.iter().zip(&plan.picks) {
            let Some(tp) = self.planner.plan(&state, *t, rng) else {
                return Ok(None);
            };
            if tp.error
                > if *pick {
                    pick_tolerance
                } else {
                    TOUCH_TOLERANCE
                }
            {
                return Ok(None);
            }
            params.extend_from_slice(&tp.params);
            state = tp.end_state;
        }
        let refused = |source| BuildError::World {
            teacher: self.teacher.to_string(),
            source,
        };
        let action = Action::new(self.world.primitive_dim(), params).map_err(refused)?;
        let episode = self.world.execute(&action, rng).map_err(refused)?;
        if episode.completed().len() != episode.steps.len() {
            return Ok(None);
        }
        let touches: Option<Vec<[f64; 2]>> = episode.steps.iter().map(|s| s.touch).collect();
        let Some(touches) = touches else {
            return Ok(None);
        };
        let outcomes = episode.final_outcomes();
        if !self.domains.iter().all(|s| outcomes.get(*s).is_some()) {
            return Ok(None);
        }
        Ok(Some(ActionDemo {
            action,
            targets: plan.targets.clone(),
            touches,
            steps: episode.steps.iter().map(|s| s.outcomes).collect(),
            outcomes,
            planned: plan.planned,
        }))
    }
}

impl Teacher for ActionTeacher {
    fn info(&self) -> &TeacherInfo {
        &self.info
    }

    fn demonstrate(
        &self,
        space: Space,
        goal: &[f64],
    ) -> Result<Demo, common::teacher::TeacherError> {
        check_request(&self.info, space, goal)?;
        let unavailable = || common::teacher::TeacherError::Unavailable {
            teacher: self.info.name.clone(),
            reason: format!("no demonstration reaches {space}"),
        };
        let bounds = self.bounds_of(space).ok_or_else(unavailable)?;
        let (demo, outcome) = self
            .demos
            .iter()
            .filter_map(|d| d.outcomes.get(space).map(|o| (d, *o)))
            .min_by(|a, b| {
                bounds
                    .distance(a.1.as_slice(), goal)
                    .total_cmp(&bounds.distance(b.1.as_slice(), goal))
            })
            .ok_or_else(unavailable)?;
        Ok(Demo::Action {
            space,
            outcome: outcome.as_slice().to_vec(),
            action: demo.action.clone(),
        })
    }

    fn repertoire(&self) -> Vec<Demo> {
        let mut out = Vec::with_capacity(self.demos.len() * self.info.domains.len());
        for d in &self.demos {
            for s in &self.info.domains {
                if let Some(o) = d.outcomes.get(*s) {
                    out.push(Demo::Action {
                        space: *s,
                        outcome: o.as_slice().to_vec(),
                        action: d.action.clone(),
                    });
                }
            }
        }
        out
    }
}
